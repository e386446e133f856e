// The IR stereo rig: retro-reflective widgets bright, skin and pens dark, the right camera's
// image shifted by the disparity f * B / z, deterministic noise, the pad's dent, bad options;
// adaptive supersampling: an edge pixel's value is the area its object covers.
#include "ff/sim/ir_stereo.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <vector>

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

TEST(IrStereo, EdgeSamplePatternIsMultiJittered) {
  for (int n : {1, 2, 4, 6, 7}) {
    const std::vector<Eigen::Vector2f> p = EdgeSamplePattern(n);
    ASSERT_EQ(p.size(), static_cast<size_t>(n * n));
    std::set<int> cells, columns, rows;
    for (const Eigen::Vector2f& q : p) {
      ASSERT_TRUE(q.x() > 0 && q.x() < 1 && q.y() > 0 && q.y() < 1);
      cells.insert(static_cast<int>(q.y() * n) * n + static_cast<int>(q.x() * n));
      columns.insert(static_cast<int>(q.x() * n * n));
      rows.insert(static_cast<int>(q.y() * n * n));
    }
    EXPECT_EQ(cells.size(), p.size()) << n;    // one per cell of the n x n grid
    EXPECT_EQ(columns.size(), p.size()) << n;  // one per column of the n^2 x n^2 grid
    EXPECT_EQ(rows.size(), p.size()) << n;     // and one per row
    EXPECT_EQ(p, EdgeSamplePattern(n));        // deterministic
  }
  EXPECT_THROW(EdgeSamplePattern(0), Error);
  EXPECT_THROW(EdgeSamplePattern(17), Error);
}

// Area of the unit pixel square centred on `centre` on the side n.(p - p0) > 0 of a line.
double CoveredArea(const Eigen::Vector2d& centre, const Eigen::Vector2d& n,
                   const Eigen::Vector2d& p0) {
  std::vector<Eigen::Vector2d> square = {centre + Eigen::Vector2d(-0.5, -0.5),
                                         centre + Eigen::Vector2d(0.5, -0.5),
                                         centre + Eigen::Vector2d(0.5, 0.5),
                                         centre + Eigen::Vector2d(-0.5, 0.5)};
  std::vector<Eigen::Vector2d> clipped;
  for (size_t i = 0; i < square.size(); ++i) {
    const Eigen::Vector2d& a = square[i];
    const Eigen::Vector2d& b = square[(i + 1) % square.size()];
    const double fa = n.dot(a - p0), fb = n.dot(b - p0);
    if (fa > 0) clipped.push_back(a);
    if ((fa > 0) != (fb > 0)) clipped.push_back(a + fa / (fa - fb) * (b - a));
  }
  double area = 0;
  for (size_t i = 0; i < clipped.size(); ++i) {
    const Eigen::Vector2d& a = clipped[i];
    const Eigen::Vector2d& b = clipped[(i + 1) % clipped.size()];
    area += a.x() * b.y() - b.x() * a.y();
  }
  return std::abs(area) / 2;
}

// A retro-reflective square 50 cm in front of the left camera, rotated by `angle` about the
// optical axis, whose left edge passes through pixel coordinates `edge`. Returns per pixel that
// the edge crosses in rows 44..84 (pixel whose square the line cuts) the rendered coverage (its
// value over the ambient, relative to the square's value 4 px inside) minus the true area.
std::vector<double> EdgeCoverageErrors(double angle, const Eigen::Vector2d& edge,
                                       int edge_supersampling) {
  IrStereoOptions o = SmallOptions();
  o.retro_gain = 50;  // about 200 grey levels at 50 cm: no saturation
  o.edge_supersampling = edge_supersampling;
  IrStereoRig rig(o);
  const Intrinsics& K = rig.left_intrinsics();
  const double z = 0.5, size = 0.2;
  const Eigen::Vector2d n(std::cos(angle), std::sin(angle));  // into the square
  const Eigen::Vector3d on_edge((edge.x() - K.cx) * z / K.fx, (edge.y() - K.cy) * z / K.fy, z);
  Scene scene;
  Material retro;
  retro.retro_reflective = true;
  scene.AddPlane(Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitZ())),
                         on_edge + Eigen::Vector3d(n.x(), n.y(), 0) * size / 2),
                 size, size, retro, 3);
  SceneTracer tracer(scene);
  Image<uint8_t> img;
  rig.RenderCamera(tracer, Rigid3d(), 0, 0, img);
  std::vector<double> errors;
  for (int y = 44; y <= 84; ++y) {
    for (int x = 0; x < img.width(); ++x) {
      const Eigen::Vector2d c(x, y);
      const double area = CoveredArea(c, n, edge);
      if (area <= 0 || area >= 1) continue;
      const Eigen::Vector2d inside = c + 4 * n;
      const double full =
          img(static_cast<int>(std::lround(inside.x())), static_cast<int>(std::lround(inside.y()))) -
          o.ambient;
      errors.push_back((img(x, y) - o.ambient) / full - area);
    }
  }
  return errors;
}

double MaxAbs(const std::vector<double>& v) {
  double m = 0;
  for (double e : v) m = std::max(m, std::abs(e));
  return m;
}

double MeanAbs(const std::vector<double>& v) {
  double s = 0;
  for (double e : v) s += std::abs(e);
  return v.empty() ? 0 : s / static_cast<double>(v.size());
}

TEST(IrStereo, EdgePixelsCoverTheirAreaFraction) {
  // A vertical edge at several sub-pixel offsets: pixel 140 spans x in [139.5, 140.5].
  double worst_plain = 0;
  for (double f : {0.05, 0.2, 0.35, 0.5, 0.65, 0.8, 0.95}) {
    const Eigen::Vector2d edge(139.5 + f, 64.0);
    const std::vector<double> adaptive = EdgeCoverageErrors(0, edge, 6);
    ASSERT_EQ(adaptive.size(), 41u) << f;  // one pixel per row
    // 6 x 6 multi-jittered rays: 36 distinct columns, so within 1 / 72 of the area (and the
    // 8-bit rounding).
    EXPECT_LT(MaxAbs(adaptive), 0.02) << "offset " << f;
    worst_plain = std::max(worst_plain, MaxAbs(EdgeCoverageErrors(0, edge, 0)));
  }
  // The 2 x 2 rays alone put the coverage on quarter steps: up to 0.2 off at these offsets.
  EXPECT_GT(worst_plain, 0.15);
  // A slanted edge (20 deg): every pixel it crosses within 0.1, and on average within 0.025.
  const std::vector<double> slanted = EdgeCoverageErrors(0.35, Eigen::Vector2d(140.3, 64.0), 6);
  ASSERT_GT(slanted.size(), 41u);
  EXPECT_LT(MaxAbs(slanted), 0.1);
  EXPECT_LT(MeanAbs(slanted), 0.025);
  const std::vector<double> slanted_plain =
      EdgeCoverageErrors(0.35, Eigen::Vector2d(140.3, 64.0), 0);
  EXPECT_GT(MeanAbs(slanted_plain), 2 * MeanAbs(slanted));
}

TEST(IrStereo, AdaptiveSupersamplingChangesOnlyEdgePixels) {
  Scene scene = RetroDepthTableScene();
  const Eigen::Vector2d c = LargeSheetCenter();
  scene.AddSphere(Eigen::Vector3d(c.x() + 0.06, c.y(), 0.75 + 0.15), 0.02, Material{}, 99);
  SceneTracer tracer(scene);
  IrStereoOptions o = SmallOptions();
  o.noise_sigma = 1.5;
  IrStereoRig adaptive(o);
  o.edge_supersampling = 0;
  IrStereoRig plain(o);
  const Rigid3d pose = RigAboveTable(0.75, 0.55, c);
  Image<uint8_t> a, a2, b;
  adaptive.RenderCamera(tracer, pose, 0, 3, a);
  adaptive.RenderCamera(tracer, pose, 0, 3, a2);
  plain.RenderCamera(tracer, pose, 0, 3, b);
  int changed = 0, repeat_differs = 0;
  for (int y = 0; y < a.height(); ++y) {
    for (int x = 0; x < a.width(); ++x) {
      changed += a(x, y) != b(x, y);
      repeat_differs += a(x, y) != a2(x, y);
    }
  }
  EXPECT_EQ(repeat_differs, 0);  // deterministic
  EXPECT_GT(changed, 50);        // the sheet's and the sphere's outlines
  EXPECT_LT(changed, static_cast<int>(a.size()) / 20);
  // Inside the sheet, away from every edge, the two renderers agree to the grey level.
  const Intrinsics& K = adaptive.left_intrinsics();
  EXPECT_EQ(a(static_cast<int>(K.cx) - 20, static_cast<int>(K.cy) + 15),
            b(static_cast<int>(K.cx) - 20, static_cast<int>(K.cy) + 15));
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
  o = IrStereoOptions{};
  o.edge_supersampling = 17;
  EXPECT_THROW(IrStereoRig{o}, Error);
  o = IrStereoOptions{};
  o.edge_threshold = -1;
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
