#include "ff/io/trajectory.h"

#include <cmath>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"
#include "testing/testing.h"

namespace ff {
namespace {

Rigid3d Pose(double yaw_rad, double x, double y, double z) {
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ())),
                 Eigen::Vector3d(x, y, z));
}

TEST(Trajectory, RoundTrip) {
  const std::string dir = testing::ScratchDir("traj_rt");
  Trajectory t;
  for (int i = 0; i < 10; ++i)
    t.push_back({1305031102.160407 + i * 0.0333, Pose(0.1 * i, 0.01 * i, -0.5, 1.0 + i)});
  WriteTumTrajectory(dir + "/t.txt", t);
  const Trajectory b = ReadTumTrajectory(dir + "/t.txt");
  ASSERT_EQ(b.size(), t.size());
  for (std::size_t i = 0; i < t.size(); ++i) {
    EXPECT_NEAR(b[i].timestamp, t[i].timestamp, 1e-6);
    FF_EXPECT_POSE_NEAR(t[i].world_from_cam, b[i].world_from_cam, 1e-6, 1e-5);
  }
}

TEST(Trajectory, ParsesCommentsBlankLinesAndNormalisesQuaternions) {
  const std::string dir = testing::ScratchDir("traj_parse");
  WriteTextFileAtomic(dir + "/t.txt",
                      "# ground truth trajectory\n\n   \n"
                      "1.0 1 2 3 0 0 0 2\n"      // unnormalised identity
                      "2.0 0 0 0 0 0 1 0\r\n");  // 180 deg about z, CRLF
  const Trajectory t = ReadTumTrajectory(dir + "/t.txt");
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(t[0].world_from_cam.translation(), Eigen::Vector3d(1, 2, 3));
  EXPECT_NEAR(t[0].world_from_cam.rotation().w(), 1.0, 1e-12);
  EXPECT_NEAR(t[1].world_from_cam.angle(), M_PI, 1e-9);
}

TEST(Trajectory, ErrorsNameFileAndLine) {
  const std::string dir = testing::ScratchDir("traj_err");
  WriteTextFileAtomic(dir + "/t.txt", "# header\n1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n");
  try {
    ReadTumTrajectory(dir + "/t.txt");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(dir + "/t.txt:3:"), std::string::npos) << e.what();
  }
  WriteTextFileAtomic(dir + "/empty.txt", "# only a comment\n");
  EXPECT_THROW(ReadTumTrajectory(dir + "/empty.txt"), Error);
  WriteTextFileAtomic(dir + "/zero.txt", "1 0 0 0 0 0 0 0\n");
  EXPECT_THROW(ReadTumTrajectory(dir + "/zero.txt"), Error);
  EXPECT_THROW(ReadTumTrajectory(dir + "/missing.txt"), Error);
}

TEST(Trajectory, InterpolateMidpointSlerps) {
  Trajectory t = {{10.0, Pose(0.0, 0, 0, 0)}, {10.01, Pose(0.4, 1, 2, -4)}};
  const auto mid = InterpolatePose(t, 10.005, 0.02);
  ASSERT_TRUE(mid.has_value());
  FF_EXPECT_POSE_NEAR(Pose(0.2, 0.5, 1, -2), *mid, 1e-6, 1e-6);
  const auto quarter = InterpolatePose(t, 10.0025, 0.02);
  ASSERT_TRUE(quarter.has_value());
  FF_EXPECT_POSE_NEAR(Pose(0.1, 0.25, 0.5, -1), *quarter, 1e-6, 1e-6);
  // Exact sample.
  FF_EXPECT_POSE_NEAR(t[1].world_from_cam, *InterpolatePose(t, 10.01, 0.0), 1e-9, 1e-9);
}

TEST(Trajectory, InterpolateGapsAndEnds) {
  Trajectory t = {{0.0, Pose(0, 0, 0, 0)}, {0.01, Pose(0, 1, 0, 0)}, {0.2, Pose(0, 2, 0, 0)}};
  // Before the start / after the end: nearest within the gap, else nothing.
  EXPECT_TRUE(InterpolatePose(t, -0.015, 0.02).has_value());
  EXPECT_FALSE(InterpolatePose(t, -0.03, 0.02).has_value());
  EXPECT_NEAR(InterpolatePose(t, 0.21, 0.02)->translation().x(), 2.0, 1e-12);
  EXPECT_FALSE(InterpolatePose(t, 0.25, 0.02).has_value());
  // Inside the 190 ms hole: no interpolation; next to its ends the nearest sample.
  EXPECT_FALSE(InterpolatePose(t, 0.1, 0.02).has_value());
  EXPECT_NEAR(InterpolatePose(t, 0.02, 0.02)->translation().x(), 1.0, 1e-12);
  EXPECT_NEAR(InterpolatePose(t, 0.19, 0.02)->translation().x(), 2.0, 1e-12);
  EXPECT_FALSE(InterpolatePose({}, 0.0, 1.0).has_value());
}

}  // namespace
}  // namespace ff
