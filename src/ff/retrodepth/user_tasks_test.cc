// The user tasks of thesis 3.7: the 95 % statistic on known samples, the simulated users'
// poses, the index fingertip choice, and a small run of both tasks for both systems.
#include "ff/retrodepth/user_tasks.h"

#include <cmath>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/sim/hand.h"

namespace ff::retrodepth {
namespace {

TEST(UserTasks, TargetSize95OnKnownSamples) {
  // |x| = 1..100 mm: the 95th value by nearest rank is 95 mm -> a 190 mm wide target.
  std::vector<Eigen::Vector3d> e;
  for (int i = 1; i <= 100; ++i) {
    const double s = i % 2 ? 1.0 : -1.0;
    e.emplace_back(s * i * 0.001, 0.002, -0.5 * i * 0.001);
  }
  const Eigen::Vector3d size = TargetSize95(e);
  EXPECT_NEAR(size.x(), 0.190, 1e-12);
  EXPECT_NEAR(size.y(), 0.004, 1e-12);
  EXPECT_NEAR(size.z(), 0.095, 1e-12);
  // 20 samples: rank ceil(19) = 19th -> the largest value is left out.
  std::vector<Eigen::Vector3d> f;
  for (int i = 1; i <= 20; ++i) f.emplace_back(i, 0, 0);
  EXPECT_DOUBLE_EQ(TargetSize95(f).x(), 38.0);
  f.resize(1);
  EXPECT_DOUBLE_EQ(TargetSize95(f).x(), 2.0);
  EXPECT_TRUE(std::isnan(TargetSize95({}).x()));
}

TEST(UserTasks, SimulatedUsersPutTheSilhouetteTipOnTheTarget) {
  UserTaskOptions o;
  const Eigen::Vector3d target(0.1, 0.2, 0.9);
  for (int key = 0; key < 5; ++key) {
    sim::HandShape shape;
    const sim::HandPose pose = PointingUserPose(target, false, 0, o, key, shape);
    const sim::HandJoints j = sim::ForwardKinematics(shape, pose);
    const Eigen::Vector3d tip = j.position(sim::kXrIndexTip);
    const Eigen::Vector3d d = (tip - j.position(sim::kXrIndexDistal)).normalized();
    const double r = j.radius_m[sim::kXrIndexTip];
    const Eigen::Vector3d centre = tip - r * d;
    const Eigen::Vector3d h = Eigen::Vector3d(d.x(), d.y(), 0).normalized();
    EXPECT_LT((centre + r * h - target).norm(), 1e-9) << key;
    EXPECT_LT(d.z(), 0) << "the finger points down";
    EXPECT_GT(d.y(), 0.5) << "away from the user";
  }
  // Touch: the fingertip sphere rests on the surface, nothing else goes below it.
  const double surface = 0.751;
  for (int key = 0; key < 5; ++key) {
    sim::HandShape shape;
    const sim::HandPose pose = PointingUserPose(target, true, surface, o, key, shape);
    const sim::HandJoints j = sim::ForwardKinematics(shape, pose);
    const Eigen::Vector3d tip = j.position(sim::kXrIndexTip);
    const Eigen::Vector3d d = (tip - j.position(sim::kXrIndexDistal)).normalized();
    const double r = j.radius_m[sim::kXrIndexTip];
    EXPECT_NEAR((tip - r * d).z() - r, surface, 1e-9) << key;
    for (int k = 0; k < sim::kNumHandJoints; ++k) {
      if (k == sim::kXrIndexTip) continue;  // on the sphere's front, below its centre
      EXPECT_GE(j.position(k).z() - j.radius_m[k], surface - 1e-9) << key << " joint " << k;
    }
  }
}

TEST(UserTasks, PointingFingertipIsTheCandidateFarthestFromTheArm) {
  Contour3D c;
  // A vertical strip of pixels: the arm at the bottom (y = 100), candidates at y = 10 and 60.
  for (int y = 0; y <= 100; ++y) {
    c.contour.pixels.emplace_back(5, y);
    c.contour.points.emplace_back(5.f, static_cast<float>(y));
  }
  c.contour.max_y = 100;
  EXPECT_EQ(PointingFingertip(c, {60, 10}, 5), 10);
  EXPECT_EQ(PointingFingertip(c, {}, 5), -1);
}

TEST(UserTasks, RejectsNonsenseOptions) {
  UserTaskOptions o;
  o.rig_height_m = 0.3;
  EXPECT_THROW(o.Check(), Error);
  o = UserTaskOptions{};
  o.cube_size_m = std::nan("");
  EXPECT_THROW(o.Check(), Error);
  o = UserTaskOptions{};
  o.touch_cols = 10;  // 45 cm of targets do not fit the sheet
  EXPECT_THROW(o.Check(), Error);
  o = UserTaskOptions{};
  o.acquisition_trials = 0;
  EXPECT_THROW(o.Check(), Error);
}

// Both tasks, one trial per target and four touch targets: every system finds the fingertip in
// most trials and its errors stay within a few centimetres.
TEST(UserTasks, SmallRunOfBothTasks) {
  const sim::IrStereoRig rig;
  CheckerboardOptions board;
  board.views = 10;
  const StereoCalibration calib = CalibrateSimulatedRig(rig, board);
  UserTaskOptions o;
  o.acquisition_trials = 1;
  o.touch_cols = 2;
  o.touch_rows = 2;
  o.touch_trials = 1;
  o.calibration_touches = 2;
  const UserTaskResult r = RunUserTasks(o, calib, rig.options(), RetroDepthOptions{});
  for (int s = 0; s < 2; ++s) {
    EXPECT_EQ(r.acquisition[s].trials, 27);
    EXPECT_EQ(r.touch[s].trials, 4);
    EXPECT_GE(r.acquisition[s].found, 24) << s;
    EXPECT_GE(r.touch[s].found, 3) << s;
    for (int a = 0; a < 3; ++a) {
      EXPECT_LT(r.acquisition[s].size95_m[a], 0.05) << s << " axis " << a;
      EXPECT_LT(r.touch[s].size95_m[a], 0.05) << s << " axis " << a;
    }
  }
  const nlohmann::json j = ToJson(r, o);
  EXPECT_TRUE(j["target_size_95_cm"]["retrodepth"].contains("x"));
  EXPECT_TRUE(j["touch_bounds_95_cm"]["kinectlight"].contains("z"));
  for (const char* system : {"retrodepth", "kinectlight"}) {
    const nlohmann::json& t = j["user_tasks"]["touch"][system];
    ASSERT_EQ(t["errors_mm"].size(), static_cast<size_t>(t["found"].get<int>())) << system;
    for (const auto& e : t["errors_mm"]) {
      EXPECT_GE(e[0].get<int>(), 0);
      EXPECT_LT(e[0].get<int>(), 4);
    }
  }
  const Image<Rgb8> plot = PlotUserTasks(r);
  EXPECT_EQ(plot.height(), 360);
  // Without the acquisition trials the touch trials keep their frames (noise draws): the same
  // touch errors.
  o.acquisition = false;
  const UserTaskResult t = RunUserTasks(o, calib, rig.options(), RetroDepthOptions{});
  for (int s = 0; s < 2; ++s) {
    EXPECT_EQ(t.acquisition[s].trials, 0);
    ASSERT_EQ(t.touch[s].errors.size(), r.touch[s].errors.size()) << s;
    for (size_t i = 0; i < t.touch[s].errors.size(); ++i) {
      EXPECT_EQ(t.touch[s].errors[i], r.touch[s].errors[i]) << s << " trial " << i;
    }
  }
}

// The per-trial touch errors in the JSON and their split into a per-target mean (where the
// target is) and the spread about it (trial to trial).
TEST(UserTasks, TouchErrorsSplitIntoPerTargetAndTrialParts) {
  UserTaskResult r;
  SystemTaskStats& s = r.touch[0];
  // Target 0: z = 1, 3 mm; target 1: z = 5, 7 mm (x, y = 0): means 2 and 6 mm, 2 mm apart from
  // their mean of 4 (between), 1 mm about each (within).
  const double z[4] = {0.001, 0.003, 0.005, 0.007};
  for (int k = 0; k < 4; ++k) {
    s.errors.emplace_back(0, 0, z[k]);
    s.targets.push_back(k / 2);
  }
  s.trials = s.found = 4;
  const nlohmann::json j = ToJson(r, UserTaskOptions{});
  const nlohmann::json& t = j["user_tasks"]["touch"]["retrodepth"];
  ASSERT_EQ(t["errors_mm"].size(), 4u);
  EXPECT_EQ(t["errors_mm"][3][0].get<int>(), 1);
  EXPECT_NEAR(t["errors_mm"][3][3].get<double>(), 7.0, 1e-9);
  const nlohmann::json& p = t["per_target"];
  EXPECT_NEAR(p["mean_error_mm"][0]["z"].get<double>(), 2.0, 1e-9);
  EXPECT_NEAR(p["mean_error_mm"][1]["z"].get<double>(), 6.0, 1e-9);
  EXPECT_NEAR(p["between_targets_sd_mm"]["z"].get<double>(), 2.0, 1e-9);
  EXPECT_NEAR(p["within_target_sd_mm"]["z"].get<double>(), 1.0, 1e-9);
  EXPECT_NEAR(p["within_target_sd_mm"]["x"].get<double>(), 0.0, 1e-12);
  // No found trial: no split.
  EXPECT_TRUE(j["user_tasks"]["touch"]["kinectlight"]["per_target"].is_null());
}

}  // namespace
}  // namespace ff::retrodepth
