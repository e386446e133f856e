// Hand state / handedness classification on contours of the simulated hand: the projected
// silhouette contour; a forest trained on one seed's poses classifies another seed's poses
// (projected, and through the whole rendered stereo pipeline); file round trip; bad input.
#include "ff/retrodepth/hand_classifier.h"

#include <cmath>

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
  o.forest.max_depth = 14;
  o.forest.switch_depth = 14;
  o.forest.candidates = 80;
  return o;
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
  EXPECT_GE(side_ok, static_cast<int>(0.95 * test_ex.size())) << side_ok << "/" << test_ex.size();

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
          {{"format", "ff_hand_classifier_v1"}, {"postures", {"pointing"}}, {"step_m", 0.004}},
          "h.json"),
      Error);  // no forest
  EXPECT_THROW(HandClassifier::Load("/nonexistent/hands.json"), Error);
  HandEvalOptions e;
  e.test_seed = e.train.seed;
  EXPECT_THROW(e.Check(), Error);
}

}  // namespace
}  // namespace ff::retrodepth
