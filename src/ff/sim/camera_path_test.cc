// Camera paths: look-at frames, interpolation, generated path speeds, seeded hand-held walk.
#include "ff/sim/camera_path.h"

#include "ff/core/error.h"

#include <gtest/gtest.h>

#include "testing/testing.h"

namespace ff::sim {
namespace {

TEST(CameraPath, LookAtPutsTheTargetOnTheOpticalAxis) {
  const Eigen::Vector3d eye(1, -2, 1.5), target(0, 0.5, 0.8);
  const Rigid3d world_from_cam = LookAt(eye, target);
  const Eigen::Vector3d t_cam = world_from_cam.inverse() * target;
  EXPECT_NEAR(t_cam.x(), 0, 1e-12);
  EXPECT_NEAR(t_cam.y(), 0, 1e-12);
  EXPECT_GT(t_cam.z(), 0);
  // Camera y (down) points toward world -z.
  EXPECT_LT((world_from_cam.rotation() * Eigen::Vector3d::UnitY()).z(), 0);
}

TEST(CameraPath, InterpolatesBetweenKeyframes) {
  const Rigid3d a, b(Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY())),
                     Eigen::Vector3d(1, 0, 0));
  const CameraPath path({{1.0, b}, {0.0, a}});  // unsorted on purpose
  FF_EXPECT_POSE_NEAR(path.Pose(-1), a, 1e-9, 1e-9);
  FF_EXPECT_POSE_NEAR(path.Pose(0.5), Rigid3d::Interpolate(a, b, 0.5), 1e-9, 1e-9);
  FF_EXPECT_POSE_NEAR(path.Pose(3), b, 1e-9, 1e-9);
}

TEST(CameraPath, GeneratedPathsAreSmoothAndSeeded) {
  for (const char* kind : {"orbit", "handheld"}) {
    CameraPathOptions o;
    o.kind = kind;
    const CameraPath p = GenerateCameraPath(o, 300, 30);
    double max_mm = 0, max_deg = 0;
    for (std::size_t i = 1; i < p.keyframes().size(); ++i) {
      max_mm = std::max(max_mm, testing::TranslationErrorMm(p.keyframes()[i - 1].world_from_cam,
                                                            p.keyframes()[i].world_from_cam));
      max_deg = std::max(max_deg, testing::RotationErrorDeg(p.keyframes()[i - 1].world_from_cam,
                                                            p.keyframes()[i].world_from_cam));
    }
    EXPECT_LT(max_mm, 20) << kind;
    EXPECT_LT(max_deg, 2) << kind;
    EXPECT_GT(max_mm, 0.5) << kind;
  }
  CameraPathOptions h;
  h.kind = "handheld";
  h.seed = 1;
  const CameraPath a = GenerateCameraPath(h, 10, 30), b = GenerateCameraPath(h, 10, 30);
  h.seed = 2;
  const CameraPath c = GenerateCameraPath(h, 10, 30);
  FF_EXPECT_POSE_NEAR(a.Pose(0.2), b.Pose(0.2), 1e-9, 1e-9);
  EXPECT_GT(testing::TranslationErrorMm(a.Pose(0.2), c.Pose(0.2)), 1.0);
  CameraPathOptions bad;
  bad.kind = "spiral";
  EXPECT_THROW(bad.Check(), Error);
}

}  // namespace
}  // namespace ff::sim
