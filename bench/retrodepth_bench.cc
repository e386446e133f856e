// RetroDepth's contour stereo against OpenCV's StereoSGBM on the same rectified 1024 x 512 IR
// pair: a hand (open, palm down) 40 cm from the cameras over the large retro-reflective sheet,
// the other widgets around it. The rig here has no lens distortion and no mounting rotation,
// so its raw pair is already rectified (calibration and remapping are measured apart, by
// `freeform retrodepth eval`). Items per second = stereo pairs per second.
#include <benchmark/benchmark.h>

#include <opencv2/calib3d.hpp>

#include "ff/core/image_cv.h"
#include "ff/retrodepth/depth_eval.h"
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
