#include "ff/eval/trajectory_metrics.h"

#include <cmath>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/io/trajectory.h"
#include "testing/testing.h"

namespace ff {
namespace {

Rigid3d RotZ(double deg, const Eigen::Vector3d& t) {
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(deg * M_PI / 180.0, Eigen::Vector3d::UnitZ())), t);
}

// A wiggly 3-D path, 30 Hz for 5 s, rotating as it goes.
Trajectory Path() {
  Trajectory t;
  for (int i = 0; i < 150; ++i) {
    const double s = i / 30.0;
    t.push_back({100.0 + s, Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * s, Eigen::Vector3d(1, 2, 3).normalized())),
                                    Eigen::Vector3d(std::sin(s), 0.5 * std::cos(2 * s), 0.2 * s))});
  }
  return t;
}

TEST(TrajectoryMetrics, IdentityIsZero) {
  const Trajectory gt = Path();
  const TrajectoryReport r = EvaluateTrajectory(gt, gt);
  EXPECT_EQ(r.num_matched, 150);
  EXPECT_NEAR(r.ate_rmse_m, 0, 1e-12);
  EXPECT_NEAR(r.ate_max_m, 0, 1e-12);
  EXPECT_GT(r.rpe_pairs, 100);
  EXPECT_NEAR(r.rpe_trans_rmse_mps, 0, 1e-9);
  EXPECT_NEAR(r.rpe_rot_rmse_degps, 0, 1e-5);
}

TEST(TrajectoryMetrics, RigidlyMovedCopyIsZeroAfterAlignment) {
  const Trajectory gt = Path();
  const Rigid3d estworld_from_gtworld(
      Eigen::Quaterniond(Eigen::AngleAxisd(2.0, Eigen::Vector3d(0.3, -1, 0.2).normalized())),
      Eigen::Vector3d(5, -3, 1));
  Trajectory est = gt;
  for (auto& p : est) p.world_from_cam = estworld_from_gtworld * p.world_from_cam;
  const TrajectoryReport r = EvaluateTrajectory(est, gt);
  EXPECT_NEAR(r.ate_rmse_m, 0, 1e-9);
  EXPECT_NEAR(r.rpe_trans_rmse_mps, 0, 1e-9);
  EXPECT_NEAR(r.rpe_rot_rmse_degps, 0, 1e-5);
  FF_EXPECT_POSE_NEAR(estworld_from_gtworld.inverse(), r.gtworld_from_estworld, 1e-6, 1e-6);
}

TEST(TrajectoryMetrics, KnownPerturbationGivesAnalyticRmse) {
  // Points of a 3x3x3 grid centred at the origin. Pushing two opposite corners radially
  // outwards by d keeps the centroid and leaves the cross-covariance symmetric, so the best
  // alignment stays the identity and ATE RMSE = sqrt(2 d^2 / N) exactly.
  Trajectory gt;
  int k = 0;
  for (int x = -1; x <= 1; ++x)
    for (int y = -1; y <= 1; ++y)
      for (int z = -1; z <= 1; ++z) gt.push_back({k++ * 0.1, Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(x, y, 0.5 * z))});
  Trajectory est = gt;
  const double d = 0.05;
  const Eigen::Vector3d c0 = gt.front().world_from_cam.translation();  // (-1, -1, -0.5)
  est.front().world_from_cam = Rigid3d(Eigen::Quaterniond::Identity(), c0 + d * c0.normalized());
  const Eigen::Vector3d c1 = gt.back().world_from_cam.translation();  // (1, 1, 0.5)
  est.back().world_from_cam = Rigid3d(Eigen::Quaterniond::Identity(), c1 + d * c1.normalized());
  const TrajectoryReport r = EvaluateTrajectory(est, gt);
  ASSERT_EQ(r.num_matched, 27);
  EXPECT_NEAR(r.ate_rmse_m, std::sqrt(2 * d * d / 27), 1e-12);
  EXPECT_NEAR(r.ate_mean_m, 2 * d / 27, 1e-12);
  EXPECT_NEAR(r.ate_max_m, d, 1e-12);
  EXPECT_NEAR(r.ate_median_m, 0, 1e-12);
  FF_EXPECT_POSE_NEAR(Rigid3d(), r.gtworld_from_estworld, 1e-9, 1e-9);
}

TEST(TrajectoryMetrics, TranslationalDriftOfKnownRate) {
  // GT moves along x at 1 m/s; the estimate drifts 0.1 m/s along y.
  Trajectory gt, est;
  for (int i = 0; i < 300; ++i) {
    const double t = i / 30.0;
    gt.push_back({t, Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(t, 0, 0))});
    est.push_back({t, Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(t, 0.1 * t, 0))});
  }
  const TrajectoryReport r = EvaluateTrajectory(est, gt);
  // 270 poses have a partner exactly 1 s later; 4 more near the end pair with the last pose
  // (0.87..0.97 s later, within the 15 % window tolerance).
  EXPECT_EQ(r.rpe_pairs, 274);
  EXPECT_NEAR(r.rpe_trans_rmse_mps, 0.1, 1e-9);
  EXPECT_NEAR(r.rpe_trans_mean_mps, 0.1, 1e-9);
  EXPECT_NEAR(r.rpe_rot_rmse_degps, 0, 1e-6);
  EXPECT_GT(r.ate_rmse_m, 0);  // a linear drift cannot be aligned away
}

TEST(TrajectoryMetrics, RotationalDriftOfKnownRate) {
  Trajectory gt, est;
  for (int i = 0; i < 200; ++i) {
    const double t = i / 20.0;
    gt.push_back({t, RotZ(0, Eigen::Vector3d::Zero())});
    est.push_back({t, RotZ(2.0 * t, Eigen::Vector3d::Zero())});  // 2 deg/s
  }
  TrajectoryEvalOptions o;
  o.rpe_delta_s = 0.5;
  const TrajectoryReport r = EvaluateTrajectory(est, gt, o);
  EXPECT_EQ(r.rpe_pairs, 191);  // 190 exact pairs + one 0.45 s pair at the end
  EXPECT_NEAR(r.rpe_rot_rmse_degps, 2.0, 1e-6);
  EXPECT_NEAR(r.rpe_rot_mean_degps, 2.0, 1e-6);
  EXPECT_NEAR(r.rpe_trans_rmse_mps, 0, 1e-12);
}

TEST(TrajectoryMetrics, InterpolatesGroundTruth) {
  // GT at 100 Hz along x at 1 m/s; estimates at 30 Hz in between samples.
  Trajectory gt, est;
  for (int i = 0; i <= 300; ++i) gt.push_back({i * 0.01, Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(i * 0.01, 0, 0))});
  for (int i = 0; i < 80; ++i) {
    const double t = 0.005 + i / 30.0;
    est.push_back({t, Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(t, 0, 0))});
  }
  const TrajectoryReport r = EvaluateTrajectory(est, gt);
  EXPECT_EQ(r.num_matched, 80);
  EXPECT_NEAR(r.ate_rmse_m, 0, 1e-9);
}

TEST(TrajectoryMetrics, TooFewMatchesIsAClearError) {
  const Trajectory gt = Path();
  Trajectory est = gt;
  for (auto& p : est) p.timestamp += 1000;  // another clock
  try {
    EvaluateTrajectory(est, gt);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("only 0 of 150"), std::string::npos) << e.what();
  }
  TrajectoryEvalOptions bad;
  bad.max_time_diff_s = -1;
  EXPECT_THROW(EvaluateTrajectory(gt, gt, bad), Error);
}

TEST(TrajectoryMetrics, ShortTrajectoryHasNoRpeAndJsonNull) {
  Trajectory gt;
  for (int i = 0; i < 5; ++i) gt.push_back({i * 0.1, RotZ(i, Eigen::Vector3d(i, i * i, 0))});
  const TrajectoryReport r = EvaluateTrajectory(gt, gt);  // 0.4 s < 1 s window
  EXPECT_EQ(r.rpe_pairs, 0);
  const nlohmann::json j = ToJson(r);
  EXPECT_TRUE(j["rpe"]["trans_rmse_mps"].is_null());
  EXPECT_EQ(j["poses_matched"], 5);
  EXPECT_EQ(j["ate_m"]["rmse"].get<double>(), 0.0);  // rounded to 1e-12: exactly 0
}

TEST(TrajectoryMetrics, AlignRigidRejectsReflection) {
  // A mirrored point set: the best proper rotation is not the reflection.
  std::vector<Eigen::Vector3d> src = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}};
  std::vector<Eigen::Vector3d> dst;
  for (const auto& p : src) dst.emplace_back(p.x(), p.y(), -p.z());
  const Rigid3d t = AlignRigid(src, dst);
  EXPECT_NEAR(t.rotation_matrix().determinant(), 1.0, 1e-9);
  EXPECT_THROW(AlignRigid({{0, 0, 0}}, {{0, 0, 0}}), Error);
}

TEST(TrajectoryMetrics, RealGroundTruthAgainstItself) {
  FF_REQUIRE_SHARED_DATA(tum, "tum_fr1_xyz");
  const Trajectory gt = ReadTumTrajectory(tum + "/groundtruth.txt");
  const TrajectoryReport r = EvaluateTrajectory(gt, gt);
  EXPECT_EQ(r.num_matched, 3000);
  EXPECT_NEAR(r.ate_rmse_m, 0, 1e-9);
  EXPECT_NEAR(r.rpe_trans_rmse_mps, 0, 1e-9);
}

}  // namespace
}  // namespace ff
