// Hand state / handedness / fingertip classification on contours of the simulated hand: the
// projected silhouette contour; fingertip labelling and localisation on toy contours; a forest
// trained on one seed's poses classifies another seed's poses (projected, and through the whole
// rendered stereo pipeline); file round trip; the pose-file reader; bad input.
#include "ff/retrodepth/hand_classifier.h"

#include <algorithm>
#include <cmath>
#include <fstream>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/sim/hand_sequence.h"
#include "testing/testing.h"

namespace ff::retrodepth {
namespace {

// The default rig's left camera (no distortion) hanging over the large sheet.
struct Camera {
  Intrinsics K;
  Rigid3d world_from_camera;
};
Camera TestCamera(const HandPlacementOptions& placement) {
  const sim::IrStereoRig rig;
  Camera c;
  c.K = rig.left_intrinsics();
  c.K.distortion = Distortion{};
  c.world_from_camera = sim::RigAboveTable(sim::RetroDepthSceneOptions{}.table_height_m,
                                           placement.rig_height_m, sim::LargeSheetCenter());
  return c;
}

// A small, quick forest for the tests.
HandClassifierOptions QuickOptions() {
  HandClassifierOptions o;
  o.forest.trees = 2;
  o.forest.max_depth = 20;
  o.forest.switch_depth = 14;
  o.forest.candidates = 80;
  return o;
}

// A toy "hand": a circle of radius 5 cm at z = 0.4 m with `spikes` evenly spaced fingers 3 cm
// long (apex at angle 2 pi k / spikes), sampled every ~1 mm.
std::vector<Eigen::Vector3f> StarContour(int spikes, std::vector<Eigen::Vector3f>* apices) {
  std::vector<Eigen::Vector3f> pts;
  const int n = 2000;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    double r = 0.05;
    for (int k = 0; k < spikes; ++k) {
      double d = std::remainder(a - 2 * M_PI * k / spikes, 2 * M_PI);
      const double w = 0.2;  // half-width of a spike, rad
      if (std::abs(d) < w) r += 0.03 * (1 - std::abs(d) / w);
    }
    pts.emplace_back(static_cast<float>(r * std::cos(a)), static_cast<float>(r * std::sin(a)),
                     0.4f);
  }
  if (apices) {
    apices->clear();
    for (int k = 0; k < spikes; ++k) {
      const double a = 2 * M_PI * k / spikes;
      apices->emplace_back(static_cast<float>(0.08 * std::cos(a)),
                           static_cast<float>(0.08 * std::sin(a)), 0.4f);
    }
  }
  return pts;
}

TEST(Fingertips, LabelsPointsAroundTheSilhouetteTip) {
  std::vector<Eigen::Vector3f> apices;
  const float step = 0.004f;
  const forest::Signal s = HandSignal(StarContour(5, &apices), step);
  std::array<Eigen::Vector3f, sim::kNumFingers> tips;
  for (int f = 0; f < 5; ++f) tips[f] = apices[f];
  tips[kTipRing] += Eigen::Vector3f(0, 0, -0.02f);  // 2 cm above its apex: hidden (curled)
  FingertipLabelOptions o;
  const std::vector<int> labels = LabelFingertips(s, step, tips, o);
  ASSERT_EQ(labels.size(), s.size());
  std::array<int, kNumFingertipLabels> count{};
  for (size_t i = 0; i < s.size(); ++i) {
    ++count[labels[i]];
    if (labels[i] == kTipReject) continue;
    // Labelled points lie within the radius of their finger's apex, and only there.
    EXPECT_LE((s[i] - tips[labels[i]]).norm(), o.tip_radius_m + 0.003f) << i;
  }
  for (int f : {kTipThumb, kTipIndex, kTipMiddle, kTipPinky}) {
    // +- 12 mm of arc at 4 mm steps: 5..7 points per finger.
    EXPECT_GE(count[f], 5) << f;
    EXPECT_LE(count[f], 7) << f;
  }
  EXPECT_EQ(count[kTipRing], 0);
  // Every point near a visible apex is labelled with that finger.
  for (size_t i = 0; i < s.size(); ++i) {
    for (int f : {kTipThumb, kTipIndex, kTipMiddle, kTipPinky}) {
      if ((s[i] - tips[f]).norm() < 0.004f) {
        EXPECT_EQ(labels[i], f) << i;
      }
    }
  }
  // Two tips on one apex: the nearer one takes the points.
  std::array<Eigen::Vector3f, sim::kNumFingers> two;
  for (auto& t : two) t.setConstant(NAN);
  two[kTipThumb] = apices[0];
  two[kTipIndex] = apices[0] + Eigen::Vector3f(0, 0.006f, 0);
  const std::vector<int> l2 = LabelFingertips(s, step, two, o);
  int thumb = 0, index = 0;
  for (size_t i = 0; i < s.size(); ++i) {
    thumb += l2[i] == kTipThumb, index += l2[i] == kTipIndex;
    if (l2[i] == kTipThumb) {
      EXPECT_LE(s[i].y(), 0.004f);  // thumb side of the apex
    }
    if (l2[i] == kTipIndex) {
      EXPECT_GE(s[i].y(), -0.001f);  // index side
    }
  }
  EXPECT_GT(thumb, 0);
  EXPECT_GT(index, 0);
  FingertipLabelOptions bad;
  bad.tip_radius_m = 0;
  EXPECT_THROW(LabelFingertips(s, step, tips, bad), Error);
}

TEST(Fingertips, LocatesTheSharpestPointOfEachFilteredRun) {
  std::vector<Eigen::Vector3f> apices;
  const forest::Signal s = HandSignal(StarContour(5, &apices), 0.004f);
  const int n = static_cast<int>(s.size());
  // Labels: +- 4 points around each apex carry that finger, shifted off-centre by 2 points so
  // the run's middle is not the tip; single-point noise elsewhere.
  std::vector<int> labels(n, kTipReject);
  std::vector<int> apex(5);
  for (int f = 0; f < 5; ++f) {
    float best = 1e9f;
    for (int i = 0; i < n; ++i) {
      if ((s[i] - apices[f]).norm() < best) best = (s[i] - apices[f]).norm(), apex[f] = i;
    }
    for (int k = -2; k <= 6; ++k) labels[((apex[f] + k) % n + n) % n] = f;
  }
  const int noise = (apex[0] + apex[1]) / 2;  // a lone "ring" label between thumb and index
  labels[noise] = kTipRing;
  labels[(apex[2] + 1) % n] = kTipPinky;  // a flipped label inside the middle finger's run
  const std::vector<float> prob(n, 0.9f);
  const std::vector<Fingertip> tips = LocateFingertips(s, labels, prob, 3, 2, 3);
  ASSERT_EQ(tips.size(), 5u);
  for (int f = 0; f < 5; ++f) {
    EXPECT_EQ(tips[f].finger, f);
    // The apex (largest turning angle), not the run's centre (apex + 2).
    const int d = std::abs(tips[f].signal_index - apex[f]);
    EXPECT_LE(std::min(d, n - d), 1) << f;
    EXPECT_LT((tips[f].position_m - apices[f]).norm(), 0.005f) << f;
    EXPECT_NEAR(tips[f].probability, 0.9, 1e-6);
  }
  // Without the mode filter the lone label survives as a one-point run only with min_run 1.
  EXPECT_EQ(LocateFingertips(s, labels, prob, 1, 2, 3).size(), 5u);
  std::vector<int> only_noise(n, kTipReject);
  only_noise[noise] = kTipRing;
  EXPECT_EQ(LocateFingertips(s, only_noise, prob, 1, 1, 3).size(), 1u);
  EXPECT_TRUE(LocateFingertips(s, only_noise, prob, 3, 1, 3).empty());
  // A run across the contour's start / end is one run.
  std::vector<int> wrap(n, kTipReject);
  for (int k = -3; k <= 3; ++k) wrap[(k + n) % n] = kTipIndex;
  const std::vector<Fingertip> w = LocateFingertips(s, wrap, prob, 3, 2, 3);
  ASSERT_EQ(w.size(), 1u);
  EXPECT_EQ(w[0].finger, kTipIndex);
  EXPECT_THROW(LocateFingertips(s, std::vector<int>(n - 1, kTipReject), prob, 3, 2, 3), Error);
  EXPECT_THROW(LocateFingertips(s, std::vector<int>(n, 7), prob, 3, 2, 3), Error);
}

// A flat toy "open hand" 40 cm from the camera, seen from above: an ellipse (6 x 10 cm, long
// axis up the image) in a plane tilted by `tilt` about the camera's x axis, with a thumb-like
// lobe on the image's +x side (or -x: `mirror`) that stands `thumb_height` off the plane
// toward the camera (> 0) or away from it, resampled every 4 mm.
forest::Signal ToyOpenHand(bool mirror, float thumb_height, float tilt) {
  std::vector<Eigen::Vector3f> pts;
  const Eigen::Matrix3f R = Eigen::AngleAxisf(tilt, Eigen::Vector3f::UnitX()).toRotationMatrix();
  const int n = 720;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    double x = 0.03 * std::cos(a), y = 0.05 * std::sin(a), h = 0;
    const double d = std::remainder(a - (mirror ? M_PI : 0.0), 2 * M_PI);  // toward +-x
    if (std::abs(d) < 0.15) {  // the lobe: 4 cm further out, raised smoothly
      const double k = 1 - std::abs(d) / 0.15;
      x += (mirror ? -1 : 1) * 0.04 * k;
      h = thumb_height * k;
    }
    // Plane z = 0.4 (camera at the origin looking along +z): toward the camera is -z.
    const Eigen::Vector3f local(static_cast<float>(x), static_cast<float>(y),
                                static_cast<float>(-h));
    pts.push_back(R * local + Eigen::Vector3f(0, 0, 0.4f));
  }
  return HandSignal(pts, 0.004f);
}

TEST(HandClassifier, HandFrameCuesOfAToyOpenHand) {
  for (bool mirror : {false, true}) {
    for (float height : {0.02f, -0.02f}) {
      const HandFrameCues flat = ComputeHandFrameCues(ToyOpenHand(mirror, height, 0));
      for (float tilt : {0.f, 0.35f}) {
        const forest::Signal s = ToyOpenHand(mirror, height, tilt);
        const HandFrameCues c = ComputeHandFrameCues(s);
        ASSERT_TRUE(c.valid);
        // The thumb is the point farthest from the hand's axis: the lobe's tip.
        ASSERT_GE(c.thumb, 0);
        const Eigen::Vector3f local = Eigen::AngleAxisf(-tilt, Eigen::Vector3f::UnitX()) *
                                      (s[c.thumb] - Eigen::Vector3f(0, 0, 0.4f));
        EXPECT_GT(std::abs(local.x()), 0.06f);
        // Its height over the palm plane has the lobe's sign and most of its size (the plane
        // through the contour leans a little toward the lobe).
        EXPECT_GT(c.thumb_height * height, 0) << mirror << " " << tilt;
        EXPECT_GT(std::abs(c.thumb_height), 0.01) << mirror << " " << tilt;
        // y' = z' x x' with z' toward the camera (-z) and x' up the image (-y): y' = -x.
        EXPECT_GT(mirror ? c.thumb_side : -c.thumb_side, 0.05) << mirror << " " << tilt;
        EXPECT_GT(c.palmar_skew * height, 0);
        // The frame moves with the hand: a tilted hand gives the same cues.
        EXPECT_NEAR(c.thumb_height, flat.thumb_height, 0.001) << mirror << " " << tilt;
        EXPECT_NEAR(c.thumb_side, flat.thumb_side, 0.001) << mirror << " " << tilt;
      }
    }
  }
  // A given thumb index is used as is; too short a contour gives no cues.
  const forest::Signal s = ToyOpenHand(false, 0.02f, 0);
  EXPECT_EQ(ComputeHandFrameCues(s, 3).thumb, 3);
  EXPECT_FALSE(ComputeHandFrameCues(forest::Signal(s.begin(), s.begin() + 10)).valid);
}

TEST(HandClassifier, ProjectedContourIsTheHandSilhouette) {
  HandDataOptions data;
  data.postures = {"open_down"};
  data.poses_per_state = 1;
  const Camera cam = TestCamera(data.placement);
  const std::vector<HandContourExample> ex =
      GenerateHandContours(data, cam.K, cam.world_from_camera);
  ASSERT_EQ(ex.size(), 2u);  // left and right
  for (const HandContourExample& e : ex) {
    ASSERT_GT(e.points.size(), 500u);
    float zmin = 1e9f, zmax = -1e9f, xmin = 1e9f, xmax = -1e9f;
    for (const Eigen::Vector3f& p : e.points) {
      ASSERT_TRUE(p.allFinite());
      zmin = std::min(zmin, p.z()), zmax = std::max(zmax, p.z());
      xmin = std::min(xmin, p.x()), xmax = std::max(xmax, p.x());
    }
    // The open hand lies about 40 (+- 2) cm from the camera; its rim spans < 6 cm in depth.
    EXPECT_GT(zmin, 0.35f);
    EXPECT_LT(zmax, 0.45f);
    EXPECT_LT(zmax - zmin, 0.06f);
    // Spread open hand: 9..25 cm across.
    EXPECT_GT(xmax - xmin, 0.09f);
    EXPECT_LT(xmax - xmin, 0.25f);
    // Consecutive points are neighbouring boundary pixels (a pixel is 0.6 mm at 40 cm).
    for (size_t i = 1; i < e.points.size(); ++i) {
      ASSERT_LT((e.points[i] - e.points[i - 1]).head<2>().norm(), 0.004f) << i;
    }
  }
  EXPECT_EQ(ex[0].side, sim::Handedness::kLeft);
  EXPECT_EQ(ex[1].side, sim::Handedness::kRight);
}

TEST(HandClassifier, ClassifiesUnseenProjectedPoses) {
  HandDataOptions train;
  train.poses_per_state = 12;
  const Camera cam = TestCamera(train.placement);
  const auto train_ex = GenerateHandContours(train, cam.K, cam.world_from_camera);
  ASSERT_EQ(train_ex.size(), 8u * 12u);
  HandClassifier c;
  c.Train(train_ex, train.postures, QuickOptions());
  ASSERT_EQ(c.states().size(), 8u);
  EXPECT_EQ(c.states()[7], "open_up_right");
  HandDataOptions test = train;
  test.seed = 777;
  test.poses_per_state = 4;
  test.placement.distance_jitter_m = 0;
  const auto test_ex = GenerateHandContours(test, cam.K, cam.world_from_camera);
  int state_ok = 0, side_ok = 0;
  for (const HandContourExample& e : test_ex) {
    const HandClassification h = c.Classify(e.points);
    ASSERT_GE(h.state, 0);
    double sum = 0;
    for (float v : h.state_distribution) sum += v;
    EXPECT_NEAR(sum, 1.0, 1e-4);
    state_ok += h.state == HandClassifier::StateIndex(e.posture, e.side);
    side_ok += h.side == e.side;
    EXPECT_EQ(h.side == sim::Handedness::kRight, h.state % 2 == 1);
  }
  EXPECT_GE(state_ok, static_cast<int>(0.9 * test_ex.size())) << state_ok << "/" << test_ex.size();
  // The open hands' second stage was learned: four outcomes, four states.
  const MirrorPairResolver& pair = c.resolver();
  EXPECT_TRUE(pair.enabled);
  EXPECT_EQ(pair.posture_a, 2);  // open_down
  EXPECT_EQ(pair.posture_b, 3);  // open_up
  EXPECT_EQ(pair.train_contours, 4 * 12);
  EXPECT_GE(pair.train_accuracy, 0.9);
  EXPECT_GE(side_ok, static_cast<int>(0.95 * test_ex.size())) << side_ok << "/" << test_ex.size();

  // Fingertips of the unseen open hands (all five tips on the silhouette): per point labels
  // mostly right, and located tips near the skeleton's.
  std::array<int, kNumFingertipLabels> n_true{}, n_ok{};
  int located = 0, near = 0;
  for (const HandContourExample& e : test_ex) {
    const HandClassification h = c.Classify(e.points);
    const forest::Signal sig = HandSignal(e.points, c.step_m());
    const std::vector<int> truth = LabelFingertips(sig, c.step_m(), e.fingertips, c.labels());
    ASSERT_EQ(truth.size(), h.point_labels.size());
    for (size_t i = 0; i < truth.size(); ++i) {
      ++n_true[truth[i]];
      n_ok[truth[i]] += truth[i] == h.point_labels[i];
    }
    if (train.postures[e.posture] != "open_down" && train.postures[e.posture] != "open_up") {
      continue;
    }
    for (const Fingertip& t : h.fingertips) {
      ++located;
      near += (t.position_m - e.fingertips[t.finger]).norm() < 0.015f;
      ASSERT_GE(t.index, 0);
      EXPECT_LT((e.points[t.index] - t.position_m).norm(), 0.004f);
    }
  }
  for (int l = 0; l < kNumFingertipLabels; ++l) {
    ASSERT_GT(n_true[l], 0) << FingertipLabelName(l);
    EXPECT_GE(static_cast<double>(n_ok[l]) / n_true[l], 0.4) << FingertipLabelName(l);
  }
  EXPECT_GE(static_cast<double>(n_ok[kTipReject]) / n_true[kTipReject], 0.85);
  EXPECT_GE(located, 16 * 4);  // 16 open hands, most of the 5 tips found
  EXPECT_GE(near, static_cast<int>(0.9 * located)) << near << "/" << located;

  // JSON round trip (text): identical predictions, labels and tips.
  const HandClassifier e =
      HandClassifier::FromJson(nlohmann::json::parse(c.ToJson().dump()), "round trip");
  for (const HandContourExample& ex : test_ex) {
    const HandClassification a = c.Classify(ex.points), b = e.Classify(ex.points);
    ASSERT_EQ(a.state, b.state);
    ASSERT_EQ(a.state_distribution, b.state_distribution);
    ASSERT_EQ(a.point_labels, b.point_labels);
    ASSERT_EQ(a.point_label_probability, b.point_label_probability);
    ASSERT_EQ(a.fingertips.size(), b.fingertips.size());
    for (size_t k = 0; k < a.fingertips.size(); ++k) {
      EXPECT_EQ(a.fingertips[k].finger, b.fingertips[k].finger);
      EXPECT_EQ(a.fingertips[k].index, b.fingertips[k].index);
    }
  }

  // A v2 file (no mirror-pair stage) still loads, without the stage.
  nlohmann::json v2 = c.ToJson();
  v2["format"] = "ff_hand_classifier_v2";
  v2.erase("mirror_pair");
  EXPECT_FALSE(HandClassifier::FromJson(v2, "v2").resolver().enabled);
  nlohmann::json bad = c.ToJson();
  bad["mirror_pair"]["state"] = {0, 1, 2, 3};  // pointing is not one of the pair's
  EXPECT_THROW(HandClassifier::FromJson(bad, "bad"), Error);

  // File round trip: the same pooled distributions.
  const std::string path = ff::testing::ScratchDir("hand_classifier") + "/hands.json";
  c.Save(path);
  const HandClassifier d = HandClassifier::Load(path);
  EXPECT_EQ(d.postures(), c.postures());
  for (int k = 0; k < 4; ++k) {
    const HandClassification a = c.Classify(test_ex[k * 7].points);
    const HandClassification b = d.Classify(test_ex[k * 7].points);
    EXPECT_EQ(a.state, b.state);
    for (size_t i = 0; i < a.state_distribution.size(); ++i) {
      EXPECT_NEAR(a.state_distribution[i], b.state_distribution[i], 1e-5f);
    }
  }
  // NaN points (no depth) are skipped; a contour too short to classify gives no state.
  std::vector<Eigen::Vector3f> with_nan = test_ex[0].points;
  for (size_t i = 0; i < with_nan.size(); i += 10) with_nan[i].setConstant(NAN);
  EXPECT_GE(c.Classify(with_nan).state, 0);
  EXPECT_EQ(c.Classify({Eigen::Vector3f(0, 0, 0.4f), Eigen::Vector3f(0.001f, 0, 0.4f)}).state, -1);

  // Classify into a reused result (the per-frame form) gives what a fresh result gets, also
  // after a contour too short to classify and one with NaN points; the per-point labels are the
  // reference walk of the trees' (Forest::Predict on the resampled contour).
  HandClassification reused;
  std::vector<std::vector<Eigen::Vector3f>> contours = {
      test_ex[0].points, {Eigen::Vector3f(0, 0, 0.4f), Eigen::Vector3f(0.001f, 0, 0.4f)},
      with_nan};
  for (int k = 1; k < 6; ++k) contours.push_back(test_ex[k * 5].points);
  for (const std::vector<Eigen::Vector3f>& points : contours) {
    c.Classify(points, reused);
    const HandClassification fresh = c.Classify(points);
    ASSERT_EQ(reused.state, fresh.state);
    EXPECT_EQ(reused.posture, fresh.posture);
    EXPECT_EQ(reused.resolved, fresh.resolved);
    EXPECT_EQ(reused.points, fresh.points);
    EXPECT_EQ(reused.state_distribution, fresh.state_distribution);
    EXPECT_EQ(reused.point_labels, fresh.point_labels);
    ASSERT_EQ(reused.fingertips.size(), fresh.fingertips.size());
    for (size_t t = 0; t < fresh.fingertips.size(); ++t) {
      EXPECT_EQ(reused.fingertips[t].index, fresh.fingertips[t].index);
      ASSERT_GE(fresh.fingertips[t].index, 0);
      EXPECT_TRUE(points[fresh.fingertips[t].index].allFinite());
      EXPECT_LT((points[fresh.fingertips[t].index] - fresh.fingertips[t].position_m).norm(),
                0.004f);
    }
    if (fresh.state < 0) continue;
    const forest::Signal sig = HandSignal(points, c.step_m());
    ASSERT_EQ(sig.size(), fresh.point_labels.size());
    for (size_t i = 0; i < sig.size(); ++i) {
      std::array<float, kNumFingertipLabels> tip{};
      c.forest().Predict(sig, static_cast<int>(i), nullptr, tip.data());
      EXPECT_EQ(fresh.point_labels[i],
                static_cast<int>(std::max_element(tip.begin(), tip.end()) - tip.begin()));
    }
  }
}

TEST(HandClassifier, ScoresRenderedPairsThroughThePipeline) {
  // Ideal rig (no distortion, no mounting error): the rectification is the identity.
  sim::IrStereoOptions sensor;
  sensor.distortion = Distortion{};
  sensor.right_rotation_rad.setZero();
  sensor.right_principal_shift.setZero();
  sensor.right_fx_scale = 1;
  const sim::IrStereoRig rig(sensor);
  StereoCalibration calib;
  calib.left = calib.right = calib.rectified = rig.left_intrinsics();
  calib.right_from_left = rig.left_from_right().inverse();
  calib.baseline_m = sensor.baseline_m;
  HandEvalOptions o;
  o.train.poses_per_state = 12;
  o.classifier = QuickOptions();
  o.test_poses_per_state = 1;
  const HandEvalResult r = EvaluateHandStates(o, calib, sensor, RetroDepthOptions{});
  EXPECT_EQ(r.trials, 8);
  EXPECT_EQ(r.classified, 8);
  EXPECT_EQ(r.training_contours, 96);
  int diagonal = 0, total = 0;
  for (int i = 0; i < 8; ++i) {
    for (int j = 0; j < 8; ++j) total += r.confusion[i][j];
    diagonal += r.confusion[i][i];
  }
  EXPECT_EQ(total, r.classified);
  EXPECT_NEAR(r.hand_state_accuracy, diagonal / 8.0, 1e-12);
  EXPECT_GE(r.hand_state_accuracy, 0.75);
  EXPECT_GE(r.handedness_accuracy, 0.875);
  const nlohmann::json j = ToJson(r);
  EXPECT_EQ(j.at("states").size(), 8u);
}

TEST(HandClassifier, ReadsTestPosesFromAPoseFile) {
  const std::string dir = ff::testing::ScratchDir("hand_poses");
  sim::HandSequence seq;
  seq.shape.side = sim::Handedness::kLeft;
  for (const char* name : {"pointing", "open_up"}) {
    sim::HandKeyframe kf;
    kf.t = static_cast<double>(seq.keyframes.size());
    kf.pose = sim::NamedPosture(name);
    kf.pose.angles[sim::kIndex][0] = 0.2;  // distinguishable from the named posture
    kf.pose.posture = name;
    seq.keyframes.push_back(kf);
  }
  sim::WriteHandSequenceJson(dir + "/ok.json", seq);
  const std::vector<std::string> postures = {"pointing", "pinching", "open_down", "open_up"};
  const HandPlacementOptions placement;
  const std::vector<HandTestPose> t = ReadHandTestPoses(dir + "/ok.json", postures, placement, 5);
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(t[0].posture, 0);
  EXPECT_EQ(t[1].posture, 3);
  EXPECT_EQ(t[1].shape.side, sim::Handedness::kLeft);
  EXPECT_NEAR(t[1].pose.angles[sim::kIndex][0], 0.2, 1e-9);
  // Placed as the generated open_up hands: palm up (hand +z = palmar points to world +z).
  const Eigen::Vector3d palmar = t[1].pose.world_from_hand.rotation() * Eigen::Vector3d::UnitZ();
  EXPECT_GT(palmar.z(), 0.9);
  const Eigen::Vector3d palmar0 = t[0].pose.world_from_hand.rotation() * Eigen::Vector3d::UnitZ();
  EXPECT_LT(palmar0.z(), -0.9);

  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir + "/" + name) << text;
    return dir + "/" + name;
  };
  auto message = [&](const std::string& path) -> std::string {
    try {
      ReadHandTestPoses(path, postures, placement, 5);
    } catch (const Error& e) {
      return e.what();
    }
    return "no error";
  };
  EXPECT_NE(message(dir + "/missing.json").find("missing.json"), std::string::npos);
  EXPECT_NE(message(write("corrupt.json", "{\"hand\": ")).find("corrupt.json"), std::string::npos);
  // A frame without a posture label, and one the classifier does not know.
  nlohmann::json j = sim::HandSequenceToJson(seq);
  j["frames"][1].erase("posture");
  EXPECT_NE(message(write("nolabel.json", j.dump())).find("frame 1 has no \"posture\""),
            std::string::npos);
  j = sim::HandSequenceToJson(seq);
  j["frames"][0]["posture"] = "fist";
  EXPECT_NE(message(write("fist.json", j.dump())).find("posture 'fist' is not a state"),
            std::string::npos);
  j = sim::HandSequenceToJson(seq);
  j["frames"] = nlohmann::json::array();
  EXPECT_NE(message(write("empty.json", j.dump())).find("empty.json"), std::string::npos);
  // The evaluation checks its files up front.
  HandEvalOptions e;
  e.poses_path = dir + "/fist.json";
  EXPECT_THROW(CheckHandEvalInputs(e), Error);
  e.poses_path = dir + "/ok.json";
  EXPECT_NO_THROW(CheckHandEvalInputs(e));
  e.forest_path = write("not_a_forest.json", "{\"format\": \"ff_forest_v1\"}");
  EXPECT_THROW(CheckHandEvalInputs(e), Error);
}

TEST(HandClassifier, RejectsBadInput) {
  HandClassifier c;
  EXPECT_THROW(c.Classify({}), Error);  // not trained
  HandDataOptions data;
  data.postures = {"no_such_posture"};
  EXPECT_THROW(data.Check(), Error);
  data = HandDataOptions{};
  data.placement.hand_distance_m = 0.6;  // below the table
  EXPECT_THROW(data.Check(), Error);
  HandClassifierOptions o;
  o.step_m = 0;
  EXPECT_THROW(o.Check(), Error);
  o = HandClassifierOptions{};
  EXPECT_THROW(c.Train({}, {"pointing"}, o), Error);  // no contours
  HandContourExample ex;
  ex.points = {Eigen::Vector3f(0, 0, 0.4f), Eigen::Vector3f(0.01f, 0, 0.4f)};
  EXPECT_THROW(c.Train({ex}, {"pointing"}, o), Error);  // too short
  ex.posture = 3;
  EXPECT_THROW(c.Train({ex}, {"pointing"}, o), Error);  // posture out of range
  EXPECT_THROW(HandClassifier::FromJson(nlohmann::json::object(), "h.json"), Error);
  EXPECT_THROW(
      HandClassifier::FromJson(
          {{"format", "ff_hand_classifier_v2"}, {"postures", {"pointing"}}, {"step_m", 0.004}},
          "h.json"),
      Error);  // no forest
  EXPECT_THROW(HandClassifier::Load("/nonexistent/hands.json"), Error);
  HandEvalOptions e;
  e.test_seed = e.train.seed;
  EXPECT_THROW(e.Check(), Error);
  o = HandClassifierOptions{};
  o.mode_window = 4;
  EXPECT_THROW(o.Check(), Error);
}

}  // namespace
}  // namespace ff::retrodepth
