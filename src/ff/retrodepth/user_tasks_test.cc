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
  const Image<Rgb8> plot = PlotUserTasks(r);
  EXPECT_EQ(plot.height(), 360);
}

}  // namespace
}  // namespace ff::retrodepth
