#include "ff/io/sevenscenes.h"

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"
#include "testing/testing.h"

namespace ff {
namespace {

TEST(SevenScenes, PoseMatrix) {
  const std::string dir = testing::ScratchDir("7s_pose");
  WriteTextFileAtomic(dir + "/p.txt",
                      "0 -1 0 1.5\n1 0 0 -2\n0 0 1 0.25\n0 0 0 1\n");
  const Rigid3d p = ReadPoseMatrixTxt(dir + "/p.txt");
  EXPECT_NEAR((p * Eigen::Vector3d(1, 0, 0) - Eigen::Vector3d(1.5, -1, 0.25)).norm(), 0, 1e-12);
  WriteTextFileAtomic(dir + "/short.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n");
  EXPECT_THROW(ReadPoseMatrixTxt(dir + "/short.txt"), Error);
  WriteTextFileAtomic(dir + "/scaled.txt", "2 0 0 0\n0 2 0 0\n0 0 2 0\n0 0 0 1\n");
  EXPECT_THROW(ReadPoseMatrixTxt(dir + "/scaled.txt"), Error);
  WriteTextFileAtomic(dir + "/nan.txt", "1 0 0 x\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  EXPECT_THROW(ReadPoseMatrixTxt(dir + "/nan.txt"), Error);
}

TEST(SevenScenes, EmptyFolder) {
  const std::string dir = testing::ScratchDir("7s_empty");
  EXPECT_THROW(LoadSevenScenesSequence(dir), Error);
  EXPECT_THROW(LoadSevenScenesSequence(dir + "/missing"), Error);
}

TEST(SevenScenes, RealRedKitchen) {
  FF_REQUIRE_SHARED_DATA(dir, "sevenscenes_tsdf400");
  const SevenScenesSequence seq = LoadSevenScenesSequence(dir);
  ASSERT_EQ(seq.frame_numbers.size(), 400u);
  EXPECT_EQ(seq.frame_numbers.front(), 0);
  EXPECT_EQ(seq.frame_numbers.back(), 399);
  EXPECT_EQ(seq.depth_intrinsics.fx, 585);
  EXPECT_EQ(seq.depth_intrinsics.fy, 585);
  EXPECT_EQ(seq.depth_intrinsics.cx, 320);
  EXPECT_EQ(seq.depth_intrinsics.cy, 240);
  EXPECT_EQ(seq.depth_intrinsics.width, 640);
  EXPECT_DOUBLE_EQ(seq.Timestamp(30), 1.0);
  // Frame 0 pose, values from frame-000000.pose.txt.
  const Rigid3d p = ReadPoseMatrixTxt(seq.PosePath(0));
  EXPECT_NEAR(p.translation().x(), -3.404563400000000239e-01, 1e-12);
  EXPECT_NEAR(p.translation().y(), 1.646981800000000065e-02, 1e-12);
  EXPECT_NEAR(p.translation().z(), 2.965691699999999931e-01, 1e-12);
  EXPECT_NEAR(p.rotation_matrix()(0, 0), 9.093128999999999795e-01, 2e-4);
  EXPECT_NEAR(p.rotation_matrix()(1, 2), 4.527962600000000337e-02, 2e-4);
}

}  // namespace
}  // namespace ff
