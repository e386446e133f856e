// KinectLight: segmentation against the background, lifting contour depth from inside the
// silhouette, and the fingertip of a rendered pointing hand.
#include "ff/retrodepth/kinectlight.h"

#include <cmath>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/retrodepth/user_tasks.h"
#include "ff/sim/hand.h"
#include "ff/sim/ir_stereo.h"

namespace ff::retrodepth {
namespace {

// A 1 m plane with a 20 x 10 px box 0.9 m away; the box's border pixels carry "flying" depths
// halfway between the two.
Image<float> BoxDepth(int w, int h, Image<float>* background) {
  Image<float> d;
  d.resize(w, h);
  d.fill(1.0f);
  if (background) *background = d;
  for (int y = 20; y < 30; ++y) {
    for (int x = 30; x < 50; ++x) {
      const bool rim = y == 20 || y == 29 || x == 30 || x == 49;
      d(x, y) = rim ? 0.95f : 0.9f;
    }
  }
  return d;
}

TEST(KinectLight, SegmentsWhatLiesInFrontOfTheBackground) {
  Image<float> bg;
  const Image<float> d = BoxDepth(80, 60, &bg);
  Image<uint8_t> mask;
  SegmentForeground(d, bg, 0.006f, mask);
  int n = 0;
  for (int y = 0; y < 60; ++y) {
    for (int x = 0; x < 80; ++x) n += mask(x, y) != 0;
  }
  EXPECT_EQ(n, 20 * 10);
  EXPECT_EQ(mask(40, 25), 255);
  EXPECT_EQ(mask(10, 10), 0);
  // A hole in the background or the depth is never foreground.
  bg(40, 25) = 0;
  SegmentForeground(d, bg, 0.006f, mask);
  EXPECT_EQ(mask(40, 25), 0);
  Image<float> small;
  small.resize(10, 10);
  EXPECT_THROW(SegmentForeground(d, small, 0.006f, mask), Error);
}

TEST(KinectLight, LiftsContourDepthFromInsideTheSilhouette) {
  KinectLightOptions o;
  o.width = 80;
  o.height = 60;
  o.min_contour_points = 8;
  o.inward_px = 3;  // 3 px inward along a diagonal normal still clears the 1 px rim
  Image<float> bg;
  const Image<float> d = BoxDepth(80, 60, &bg);
  KinectBackground background;
  background.depth = bg;
  KinectLight kl(o, background);
  std::vector<Contour3D> out;
  kl.Process(d, out);
  ASSERT_EQ(out.size(), 1u);
  // The rim says 0.95 m; inside, the box is at 0.9 m.
  for (float z : out[0].depth_m) EXPECT_NEAR(z, 0.9f, 1e-5f);
  EXPECT_EQ(out[0].matched, out[0].contour.size());
  const Eigen::Vector3f p = out[0].points[0];
  const Intrinsics K = o.intrinsics();
  const Eigen::Vector2f px = K.project(p);
  EXPECT_NEAR(px.x(), out[0].contour.points[0].x(), 1e-3f);
  EXPECT_NEAR(px.y(), out[0].contour.points[0].y(), 1e-3f);
  // With the inward search off, the rim's flying depths come through.
  o.inward_px = 0;
  o.search_px = 0;
  KinectLight rim(o, background);
  rim.Process(d, out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_GT(out[0].depth_m[0], 0.91f);
}

TEST(KinectLight, RejectsBadInput) {
  KinectLightOptions o;
  o.smooth_window = 4;
  EXPECT_THROW(o.Check(), Error);
  o = KinectLightOptions{};
  o.min_height_m = std::nanf("");
  EXPECT_THROW(o.Check(), Error);
  o = KinectLightOptions{};
  KinectBackground bg;
  bg.depth.resize(320, 240);
  EXPECT_THROW(KinectLight(o, bg), Error);  // background of another size
  bg.depth.resize(640, 480);
  KinectLight kl(o, bg);
  Image<float> d;
  d.resize(320, 240);
  std::vector<Contour3D> out;
  EXPECT_THROW(kl.Process(d, out), Error);
  EXPECT_THROW(BuildKinectBackground({}, o.intrinsics()), Error);
}

// A pointing hand 75 cm below the Kinect, rendered with the Kinect noise model: the fingertip
// found through the shared fingertip code lies near the silhouette tip.
TEST(KinectLight, FindsTheFingertipOfARenderedPointingHand) {
  const sim::RetroDepthSceneOptions so;
  const sim::Scene scene = sim::RetroDepthTableScene(so);
  sim::SceneTracer tracer(scene);
  const Eigen::Vector2d c = sim::LargeSheetCenter();
  const Rigid3d world_from_cam = sim::RigAboveTable(so.table_height_m, 1.0, c);
  KinectLightOptions o;
  SimKinect kinect(o);
  KinectLight kl(o, kinect.CaptureBackground(tracer, world_from_cam));
  ASSERT_TRUE(kl.background().plane.valid);
  // The table plane lies 1 m below the camera (the sheet 1 mm higher).
  EXPECT_NEAR(kl.background().plane.Distance(Eigen::Vector3f::Zero()), 1.0f, 0.004f);

  UserTaskOptions user;
  const Eigen::Vector3d target(c.x() + 0.03, c.y(), so.table_height_m + 0.15);
  int found = 0;
  for (int trial = 0; trial < 3; ++trial) {
    sim::HandShape shape;
    const sim::HandPose pose = PointingUserPose(target, false, 0, user, trial, shape);
    const sim::HandSurface surface = sim::BuildHandSurface(shape, sim::ForwardKinematics(shape, pose));
    tracer.SetHand(&surface);
    Image<float> depth;
    kinect.Render(tracer, world_from_cam, trial, depth);
    std::vector<Contour3D> contours;
    kl.Process(depth, contours);
    Eigen::Vector3f tip;
    if (!FindPointingFingertip(contours, user.fingertips, user.arm_band_px, tip)) continue;
    ++found;
    const Eigen::Vector3d tip_world = world_from_cam * tip.cast<double>();
    EXPECT_NEAR(tip_world.x(), target.x(), 0.012) << trial;
    EXPECT_NEAR(tip_world.y(), target.y(), 0.012) << trial;
    EXPECT_NEAR(tip_world.z(), target.z(), 0.015) << trial;
  }
  tracer.SetHand(nullptr);
  EXPECT_EQ(found, 3);
}

}  // namespace
}  // namespace ff::retrodepth
