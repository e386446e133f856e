// The IR stereo rig: retro-reflective widgets bright, skin and pens dark, the right camera's
// image shifted by the disparity f * B / z, deterministic noise, the pad's dent, bad options.
#include "ff/sim/ir_stereo.h"

#include <cmath>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/sim/depth_camera.h"
#include "ff/sim/raycast.h"

namespace ff::sim {
namespace {

IrStereoOptions SmallOptions() {
  IrStereoOptions o;
  o.width = 256;
  o.height = 128;
  o.fx = 175;
  o.distortion = Distortion{};
  o.right_rotation_rad.setZero();
  o.right_principal_shift.setZero();
  o.right_fx_scale = 1.0;
  o.noise_sigma = 0;
  o.blur_sigma_px = 0;
  return o;
}

TEST(IrStereo, RetroReflectiveBrightSkinDarkTableDim) {
  RetroDepthSceneOptions so;
  Scene scene = RetroDepthTableScene(so);
  const Eigen::Vector2d c = LargeSheetCenter();
  scene.AddSphere(Eigen::Vector3d(c.x() + 0.06, c.y(), so.table_height_m + 0.15), 0.02, Material{},
                  99);
  SceneTracer tracer(scene);
  IrStereoRig rig(SmallOptions());
  const Rigid3d world_from_left = RigAboveTable(so.table_height_m, 0.55, c);
  Image<uint8_t> left;
  rig.RenderCamera(tracer, world_from_left, 0, 0, left);
  const Intrinsics& K = rig.left_intrinsics();
  // The sheet centre sits on the optical axis: bright (saturated); the table beyond it is dim.
  EXPECT_GT(left(static_cast<int>(K.cx), static_cast<int>(K.cy) + 10), 200);
  const int table_x = static_cast<int>(K.cx + K.fx * (kLargeSheetSizeX / 2 + 0.02) / 0.55);
  EXPECT_LT(left(table_x, static_cast<int>(K.cy)), 40);
  // The diffuse sphere (reflectance 0.8 at 40 cm) is darker than the sheet behind it.
  const int sphere_x = static_cast<int>(K.cx + K.fx * 0.06 / 0.40);
  EXPECT_LT(left(sphere_x, static_cast<int>(K.cy)), 120);
  EXPECT_GT(left(sphere_x, static_cast<int>(K.cy)), 20);
}

TEST(IrStereo, RightImageShiftedByDisparity) {
  Scene scene;
  Material retro;
  retro.retro_reflective = true;
  // A 10 cm retro-reflective square 50 cm in front of the left camera (camera looks along +z).
  scene.AddPlane(Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.03, 0, 0.5)), 0.1, 0.1,
                 retro, 3);
  SceneTracer tracer(scene);
  IrStereoRig rig(SmallOptions());
  IrStereoPair pair;
  rig.Render(tracer, Rigid3d(), 0, pair);
  // The left edge of the square along the middle row, sub-pixel from the 50 % crossing.
  auto left_edge = [](const Image<uint8_t>& img, int y) {
    const float t = 0.5f * (img(img.width() / 2, y) + img(2, y));
    for (int x = 1; x < img.width(); ++x) {
      if (img(x - 1, y) < t && img(x, y) >= t) {
        return x - 1 + (t - img(x - 1, y)) / static_cast<float>(img(x, y) - img(x - 1, y));
      }
    }
    return -1.f;
  };
  const int y = rig.left_intrinsics().height / 2;
  const float xl = left_edge(pair.left, y), xr = left_edge(pair.right, y);
  ASSERT_GT(xl, 0);
  ASSERT_GT(xr, 0);
  const double expected = rig.left_intrinsics().fx * 0.06 / 0.5;  // 21 px
  EXPECT_NEAR(xl - xr, expected, 0.3);
  EXPECT_NEAR(xl, rig.left_intrinsics().cx + rig.left_intrinsics().fx * (0.03 - 0.05) / 0.5, 0.3);
}

TEST(IrStereo, NoiseIsDeterministicPerSeedAndFrame) {
  Scene scene = RetroDepthTableScene();
  SceneTracer tracer(scene);
  IrStereoOptions o = SmallOptions();
  o.noise_sigma = 2;
  IrStereoRig rig(o);
  const Rigid3d pose = RigAboveTable(0.75, 0.55);
  Image<uint8_t> a, b, c;
  rig.RenderCamera(tracer, pose, 0, 5, a);
  rig.RenderCamera(tracer, pose, 0, 5, b);
  rig.RenderCamera(tracer, pose, 0, 6, c);
  int same_ab = 0, same_ac = 0;
  for (int y = 0; y < a.height(); ++y) {
    for (int x = 0; x < a.width(); ++x) {
      same_ab += a(x, y) == b(x, y);
      same_ac += a(x, y) == c(x, y);
    }
  }
  EXPECT_EQ(same_ab, static_cast<int>(a.size()));
  EXPECT_LT(same_ac, static_cast<int>(a.size()) * 0.9);
}

TEST(IrStereo, PadDentsUnderThePressingFingertip) {
  RetroDepthSceneOptions so;
  so.pad_dent_depth_m = 0.004;
  so.pad_dent_center = PadCenter();
  Scene dented = RetroDepthTableScene(so);
  Scene rest = RetroDepthTableScene();
  SceneTracer t_dented(dented), t_rest(rest);
  Intrinsics K(300, 300, 63.5, 63.5, 128, 128);
  DepthCamera camera(K);
  const Rigid3d pose = RigAboveTable(0.75, 0.4, PadCenter());
  RenderedView a, b;
  camera.Render(t_dented, pose, a, false);
  camera.Render(t_rest, pose, b, false);
  EXPECT_EQ(a.object_id(64, 64), kPadId);
  EXPECT_NEAR(b.depth(64, 64), 0.4 - kPadThicknessM, 1e-4);
  EXPECT_NEAR(a.depth(64, 64) - b.depth(64, 64), 0.004, 2e-4);
  // 3.6 cm from the dent the pad is at rest.
  EXPECT_NEAR(a.depth(64 + 28, 64), b.depth(64 + 28, 64), 1e-4);
}

TEST(IrStereo, CheckerboardHasBrightAndDarkSquares) {
  const double s = 0.03;
  Scene scene = CheckerboardScene(
      8, 6, s, Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-0.09, -0.06, 0.5)));
  SceneTracer tracer(scene);
  IrStereoRig rig(SmallOptions());
  Image<uint8_t> img;
  rig.RenderCamera(tracer, Rigid3d(), 0, 0, img);
  const Intrinsics& K = rig.left_intrinsics();
  // Square (i, j) centre in the board frame: ((i - 0.5) s, (j - 0.5) s); odd i + j is ink.
  auto pixel = [&](int i, int j) {
    const Eigen::Vector3f p(static_cast<float>(-0.09 + (i - 0.5) * s),
                            static_cast<float>(-0.06 + (j - 0.5) * s), 0.5f);
    const Eigen::Vector2f uv = K.project(p);
    return img(static_cast<int>(std::lround(uv.x())), static_cast<int>(std::lround(uv.y())));
  };
  EXPECT_GT(pixel(2, 2), 200);
  EXPECT_LT(pixel(3, 2), 30);
  EXPECT_LT(pixel(2, 3), 30);
  EXPECT_GT(pixel(3, 3), 200);
}

TEST(IrStereo, RejectsBadOptions) {
  IrStereoOptions o;
  o.baseline_m = 0;
  EXPECT_THROW(IrStereoRig{o}, Error);
  o = IrStereoOptions{};
  o.noise_sigma = std::nan("");
  EXPECT_THROW(IrStereoRig{o}, Error);
  o = IrStereoOptions{};
  o.supersampling = 0;
  EXPECT_THROW(IrStereoRig{o}, Error);
  RetroDepthSceneOptions so;
  so.pad_dent_depth_m = 0.05;
  EXPECT_THROW(RetroDepthTableScene(so), Error);
  Scene scene;
  EXPECT_THROW(AddStylus(scene, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()), Error);
  EXPECT_THROW(CheckerboardScene(2, 6, 0.03, Rigid3d()), Error);
}

}  // namespace
}  // namespace ff::sim
