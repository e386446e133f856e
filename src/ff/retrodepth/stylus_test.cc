// The stylus over the large sheet, seen by an undistorted rig: its tip and axis from the
// foreground contour; a ball (round, no sharp peak) is not taken for a pen.
#include "ff/retrodepth/stylus.h"

#include <cmath>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/sim/ir_stereo.h"
#include "ff/sim/raycast.h"

namespace ff::retrodepth {
namespace {

sim::IrStereoOptions Undistorted() {
  sim::IrStereoOptions o;
  o.distortion = Distortion{};
  o.right_rotation_rad.setZero();
  o.right_principal_shift.setZero();
  o.right_fx_scale = 1;
  return o;
}

TEST(Stylus, TipAndAxisOfASimulatedPen) {
  const sim::IrStereoOptions ro = Undistorted();
  const sim::IrStereoRig rig(ro);
  sim::Scene scene = sim::RetroDepthTableScene();
  const Eigen::Vector2d c = sim::LargeSheetCenter();
  const Eigen::Vector3d tip_world(c.x() - 0.03, c.y() - 0.04, 0.75 + 0.08);
  const Eigen::Vector3d dir_world = Eigen::Vector3d(0.5, 0.6, 0.62).normalized();
  sim::AddStylus(scene, tip_world, dir_world, 0.12);
  sim::SceneTracer tracer(scene);
  const Rigid3d world_from_left = sim::RigAboveTable(0.75, 0.55, c);
  sim::IrStereoPair pair;
  rig.Render(tracer, world_from_left, 0, pair);
  RetroDepth retro(rig.left_intrinsics(), ro.baseline_m);
  RetroDepthFrame frame;
  retro.Process(pair.left, pair.right, frame);
  ASSERT_EQ(frame.foreground.size(), 1u);
  const StylusEstimate est = DetectStylus(frame.foreground[0], StylusOptions{});
  ASSERT_TRUE(est.found) << est.tip_angle_deg;
  // Compare in the left camera frame (the rectified frame of this rig).
  const Eigen::Vector3f tip_cam = (world_from_left.inverse() * tip_world).cast<float>();
  const Eigen::Vector3f dir_cam = (world_from_left.rotation().inverse() * dir_world).cast<float>();
  // The blurred, thresholded silhouette ends a little before the cone's apex and the depth is
  // smoothed along the contour, so the tip comes out a few mm back along the axis (~7 mm here).
  EXPECT_LT((est.tip - tip_cam).norm(), 0.010f)
      << est.tip.transpose() << " vs " << tip_cam.transpose();
  EXPECT_GT(est.direction.dot(dir_cam), std::cos(6.f * static_cast<float>(M_PI) / 180))
      << est.direction.transpose();
}

TEST(Stylus, ABallIsNotAPen) {
  const sim::IrStereoOptions ro = Undistorted();
  const sim::IrStereoRig rig(ro);
  sim::Scene scene = sim::RetroDepthTableScene();
  const Eigen::Vector2d c = sim::LargeSheetCenter();
  scene.AddSphere(Eigen::Vector3d(c.x(), c.y(), 0.9), 0.025, sim::Material{}, 99);
  sim::SceneTracer tracer(scene);
  sim::IrStereoPair pair;
  rig.Render(tracer, sim::RigAboveTable(0.75, 0.55, c), 0, pair);
  RetroDepth retro(rig.left_intrinsics(), ro.baseline_m);
  RetroDepthFrame frame;
  retro.Process(pair.left, pair.right, frame);
  ASSERT_EQ(frame.foreground.size(), 1u);
  EXPECT_FALSE(DetectStylus(frame.foreground[0], StylusOptions{}).found);
  StylusOptions bad;
  bad.k = 1;
  EXPECT_THROW(DetectStylus(frame.foreground[0], bad), Error);
}

}  // namespace
}  // namespace ff::retrodepth
