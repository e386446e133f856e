// RetroDepth's contour stereo against OpenCV's StereoSGBM on the same rectified 1024 x 512 IR
// pair: a hand (open, palm down) 40 cm from the cameras over the large retro-reflective sheet,
// the other widgets around it. The rig here has no lens distortion and no mounting rotation,
// so its raw pair is already rectified (calibration and remapping are measured apart, by
// `freeform retrodepth eval`). Items per second = stereo pairs per second.
//
// BM_RetroDepthStereoAndHands is the figure, stereo + classification per frame pair:
// both contour passes, then the hand classifier (hand_classifier.h: resampling, the forest on
// every point, pooling, the mirror pair's 3D cues, fingertip localisation) on the largest
// foreground contour. The classifier is trained once at start-up with the default training set
// (HandDataOptions, ~30 s) for this rig's rectified left camera, or loaded from the file named by
// the environment variable FF_BENCH_HAND_CLASSIFIER (a `freeform retrodepth train` output).
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>

#include <opencv2/calib3d.hpp>

#include "ff/core/image_cv.h"
#include "ff/retrodepth/depth_eval.h"
#include "ff/retrodepth/hand_classifier.h"
#include "ff/retrodepth/pipeline.h"
#include "ff/sim/hand.h"
#include "ff/sim/ir_stereo.h"
#include "ff/sim/raycast.h"

namespace {

using namespace ff;

struct Pair {
  sim::IrStereoOptions options;
  sim::IrStereoPair images;
  Intrinsics rectified;

  Pair() {
    options.distortion = Distortion{};
    options.right_rotation_rad.setZero();
    options.right_principal_shift.setZero();
    options.right_fx_scale = 1;
    const sim::IrStereoRig rig(options);
    rectified = rig.left_intrinsics();
    const sim::Scene scene = sim::RetroDepthTableScene();
    sim::SceneTracer tracer(scene);
    retrodepth::DepthEvalOptions eval;
    const sim::HandShape shape;
    const sim::HandSurface hand = sim::BuildHandSurface(
        shape, sim::ForwardKinematics(shape, retrodepth::DepthEvalHandPose(eval, 0)));
    tracer.SetHand(&hand);
    rig.Render(tracer, sim::RigAboveTable(0.75, eval.rig_height_m, sim::LargeSheetCenter()), 0,
               images);
  }
};

const Pair& ThePair() {
  static const Pair pair;
  return pair;
}

// The hand classifier for the bench's rig: trained here (default options, the rig's ideal
// calibration: already rectified) or loaded from $FF_BENCH_HAND_CLASSIFIER.
const retrodepth::HandClassifier& TheClassifier() {
  static const retrodepth::HandClassifier classifier = [] {
    const char* path = std::getenv("FF_BENCH_HAND_CLASSIFIER");
    if (path != nullptr && *path != '\0') return retrodepth::HandClassifier::Load(path);
    const Pair& p = ThePair();
    retrodepth::StereoCalibration calibration;
    calibration.left = calibration.right = calibration.rectified = p.rectified;
    calibration.baseline_m = p.options.baseline_m;
    calibration.right_from_left =
        Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-p.options.baseline_m, 0, 0));
    const auto t0 = std::chrono::steady_clock::now();
    retrodepth::HandClassifier c = retrodepth::TrainHandClassifier(
        retrodepth::HandDataOptions{}, retrodepth::HandClassifierOptions{}, calibration);
    std::fprintf(stderr, "bench_retrodepth: hand classifier trained in %.1f s\n",
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    return c;
  }();
  return classifier;
}

const retrodepth::Contour3D* LargestForeground(const retrodepth::RetroDepthFrame& frame) {
  const retrodepth::Contour3D* hand = nullptr;
  for (const retrodepth::Contour3D& c : frame.foreground) {
    if (c.valid() && (hand == nullptr || c.contour.size() > hand->contour.size())) hand = &c;
  }
  return hand;
}

void BM_RetroDepthContourStereo(benchmark::State& state) {
  const Pair& p = ThePair();
  retrodepth::RetroDepth retro(p.rectified, p.options.baseline_m);
  retrodepth::RetroDepthFrame frame;
  for (auto _ : state) {
    retro.Process(p.images.left, p.images.right, frame);
    benchmark::DoNotOptimize(frame.foreground.data());
  }
  size_t points = 0;
  for (const auto& c : frame.foreground) points += c.contour.size();
  state.counters["hand_contour_points"] = static_cast<double>(points);
  state.counters["widgets"] = static_cast<double>(frame.widgets.size());
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_RetroDepthContourStereo)->Unit(benchmark::kMillisecond)->UseRealTime();

// Stereo + classification of the hand contour on every pair (the issue's >= 500 pairs/s).
void BM_RetroDepthStereoAndHands(benchmark::State& state) {
  const Pair& p = ThePair();
  const retrodepth::HandClassifier& classifier = TheClassifier();
  retrodepth::RetroDepth retro(p.rectified, p.options.baseline_m);
  retrodepth::RetroDepthFrame frame;
  retrodepth::HandClassification hand;
  for (auto _ : state) {
    retro.Process(p.images.left, p.images.right, frame);
    const retrodepth::Contour3D* c = LargestForeground(frame);
    if (c == nullptr) {
      state.SkipWithError("no hand contour");
      break;
    }
    classifier.Classify(c->points, hand);
    benchmark::DoNotOptimize(hand.state);
    benchmark::DoNotOptimize(hand.fingertips.data());
  }
  state.counters["hand_state"] = hand.state;  // open_down_right = 5 with the default postures
  state.counters["fingertips"] = static_cast<double>(hand.fingertips.size());
  state.counters["resampled_points"] = hand.points;
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_RetroDepthStereoAndHands)->Unit(benchmark::kMillisecond)->UseRealTime();

// The classification alone, on the hand contour of the same pair.
void BM_HandClassification(benchmark::State& state) {
  const Pair& p = ThePair();
  const retrodepth::HandClassifier& classifier = TheClassifier();
  retrodepth::RetroDepth retro(p.rectified, p.options.baseline_m);
  retrodepth::RetroDepthFrame frame;
  retro.Process(p.images.left, p.images.right, frame);
  const retrodepth::Contour3D* c = LargestForeground(frame);
  if (c == nullptr) {
    state.SkipWithError("no hand contour");
    return;
  }
  retrodepth::HandClassification hand;
  for (auto _ : state) {
    classifier.Classify(c->points, hand);
    benchmark::DoNotOptimize(hand.fingertips.data());
  }
  state.counters["resampled_points"] = hand.points;
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_HandClassification)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_OpenCvStereoSGBM(benchmark::State& state) {
  const Pair& p = ThePair();
  // Disparity range down to 25 cm, 5 x 5 blocks, OpenCV's suggested penalties (as in the eval).
  const double fb = p.rectified.fx * p.options.baseline_m;
  const int num_disp = static_cast<int>(std::ceil(fb / 0.25 / 16.0)) * 16;
  cv::Ptr<cv::StereoSGBM> sgbm = cv::StereoSGBM::create(0, num_disp, 5, 8 * 25, 32 * 25, 1, 63, 10,
                                                        100, 2, cv::StereoSGBM::MODE_SGBM);
  cv::Mat disparity;
  for (auto _ : state) {
    sgbm->compute(ToMat(p.images.left), ToMat(p.images.right), disparity);
    benchmark::DoNotOptimize(disparity.data);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_OpenCvStereoSGBM)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
