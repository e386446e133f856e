// Tests of the interaction layer: each step on small synthetic inputs, then end to end on a
// short simulated sequence with exact ground truth (a hand that reaches into a scanned desk and
// touches it).
#include <gtest/gtest.h>

#include <cmath>

#include "ff/core/depth_processing.h"
#include "ff/core/error.h"
#include "ff/fusion/integrate.h"
#include "ff/fusion/marching_cubes.h"
#include "ff/fusion/pipeline.h"
#include "ff/fusion/raycast.h"
#include "ff/fusion/test_scene.h"
#include "ff/interact/ar.h"
#include "ff/interact/foreground_volume.h"
#include "ff/interact/interaction_pipeline.h"
#include "ff/interact/objects.h"
#include "ff/interact/segmentation.h"
#include "ff/interact/touch.h"
#include "ff/interact/touch_eval.h"
#include "ff/sim/hand.h"
#include "ff/sim/raycast.h"
#include "ff/sim/scene.h"
#include "ff/sim/sim_source.h"

namespace ff::interact {
namespace {

const Intrinsics kSmall(100, 100, 39.5, 29.5, 80, 60);

// Model maps of the plane z = depth seen by an identity camera (world = camera).
fusion::ModelMaps PlaneModel(const Intrinsics& k, float depth) {
  fusion::ModelMaps m;
  m.intrinsics = k;
  m.depth = Image<float>(k.width, k.height, depth);
  m.vertices.resize(k.width, k.height);
  m.normals.resize(k.width, k.height);
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      m.vertices(x, y) = Eigen::Vector3f((x - k.cx) / k.fx * depth, (y - k.cy) / k.fy * depth, depth);
      m.normals(x, y) = Eigen::Vector3f(0, 0, -1);
    }
  return m;
}

VertexMap Vertices(const Image<float>& depth, const Intrinsics& k) {
  VertexMap v(k.width, k.height);
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      const float z = depth(x, y);
      v(x, y) = z > 0 ? Eigen::Vector3f((x - k.cx) / k.fx * z, (y - k.cy) / k.fy * z, z)
                      : Eigen::Vector3f::Zero();
    }
  return v;
}

TEST(Segmentation, GapMarksWhatLiesInFrontOfTheModel) {
  const fusion::ModelMaps model = PlaneModel(kSmall, 1.0f);
  Image<float> depth(kSmall.width, kSmall.height, 1.0f);
  for (int y = 20; y < 40; ++y)
    for (int x = 30; x < 50; ++x) depth(x, y) = 0.9f;
  depth(5, 5) = 0;
  Image<float> gap;
  ComputeModelGap(Vertices(depth, kSmall), Rigid3d(), model, gap);
  EXPECT_NEAR(gap(40, 30), 0.1f, 1e-5f);
  EXPECT_NEAR(gap(10, 50), 0.0f, 1e-5f);
  EXPECT_EQ(gap(5, 5), kGapNoMeasurement);
  // A camera moved 5 cm forward sees the same gaps (the model is projected, not indexed).
  const Rigid3d moved(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 0.05));
  Image<float> closer(kSmall.width, kSmall.height, 0.95f);
  for (int y = 0; y < kSmall.height; ++y)
    for (int x = 0; x < kSmall.width; ++x)
      if (x >= 30 && x < 50 && y >= 20 && y < 40) closer(x, y) = 0.85f;
  ComputeModelGap(Vertices(closer, kSmall), moved, model, gap);
  EXPECT_NEAR(gap(40, 30), 0.1f, 1e-4f);
  EXPECT_NEAR(gap(5, 50), 0.0f, 1e-4f);
}

TEST(Segmentation, ComponentsAreDepthAware) {
  Image<uint8_t> set(10, 4, 1);
  Image<float> depth(10, 4, 1.0f);
  for (int y = 0; y < 4; ++y)
    for (int x = 5; x < 10; ++x) depth(x, y) = 1.2f;  // a 20 cm step between columns 4 and 5
  Image<int32_t> labels;
  std::vector<int> sizes;
  ComponentScratch scratch;
  LabelComponents(set, depth, 0.05f, labels, sizes, scratch);
  ASSERT_EQ(sizes.size(), 2u);
  EXPECT_EQ(sizes[0], 20);
  EXPECT_EQ(sizes[1], 20);
  EXPECT_NE(labels(4, 0), labels(5, 0));
  LabelComponents(set, depth, 0.5f, labels, sizes, scratch);
  EXPECT_EQ(sizes.size(), 1u);
}

TEST(Segmentation, SeedsGrowByHysteresisAndNoiseIsDropped) {
  SegmentationOptions o;
  o.min_component_px = 20;
  const int w = 60, h = 40;
  Image<float> gap(w, h, 0.0f), depth(w, h, 1.0f);
  // A "hand": 10x10 strongly in front, with a 10x3 "fingertip" only weakly in front below it.
  for (int y = 10; y < 20; ++y)
    for (int x = 10; x < 20; ++x) {
      gap(x, y) = 0.05f;
      depth(x, y) = 0.95f;
    }
  for (int y = 20; y < 23; ++y)
    for (int x = 10; x < 20; ++x) {
      gap(x, y) = 0.5f * (o.grow_gap_m + o.seed_gap_m);
      depth(x, y) = 0.97f;
    }
  // Sensor noise: a 2x2 blob strongly in front, far from the hand.
  for (int y = 30; y < 32; ++y)
    for (int x = 50; x < 52; ++x) gap(x, y) = 0.05f;
  // A weak-only region (a surface slightly off the model) must not become foreground.
  for (int y = 30; y < 38; ++y)
    for (int x = 20; x < 40; ++x) gap(x, y) = o.grow_gap_m * 1.1f;
  ForegroundMask mask;
  ComponentScratch scratch;
  SegmentForeground(gap, depth, o, mask, scratch);
  EXPECT_EQ(mask.pixels, 130);
  EXPECT_EQ(mask.mask(15, 21), 1);  // grown into the fingertip
  EXPECT_EQ(mask.mask(50, 30), 0);  // noise dropped
  EXPECT_EQ(mask.mask(25, 33), 0);  // weak without seeds dropped
  ASSERT_EQ(mask.sizes.size(), 1u);
}

TEST(Segmentation, MaskHelpers) {
  Image<uint8_t> m(8, 8, 0), d, scratch;
  m(4, 4) = 1;
  DilateMask(m, 1, d, scratch);
  int n = 0;
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 8; ++x) n += d(x, y);
  EXPECT_EQ(n, 9);
  EXPECT_DOUBLE_EQ(MaskIou(m, d), 1.0 / 9.0);
  EXPECT_DOUBLE_EQ(MaskIou(m, m), 1.0);
  Image<float> depth(16, 16, 1.0f);
  ApplyMask(m, 1, /*keep_masked=*/false, depth);
  EXPECT_EQ(depth(8, 9), 0.0f);
  EXPECT_EQ(depth(7, 9), 1.0f);
  Image<float> keep(16, 16, 1.0f);
  ApplyMask(m, 1, /*keep_masked=*/true, keep);
  EXPECT_EQ(keep(9, 8), 1.0f);
  EXPECT_EQ(keep(0, 0), 0.0f);
  EXPECT_THROW(ApplyMask(m, 0, false, depth), Error);
}

// A synthetic fingertip patch over the plane z = 1 (camera looking along +z at it): heights
// below the touch distance make a candidate, 2 cm above makes none.
// On a curved surface the point seen through a fingertip is not the point it touches: the gap
// is measured to the nearest surface point (ComputeTouchMap's search), not along the ray.
// One foreground point p (camera = world) and nothing else: its pixel, the vertex map and
// the depth image of it.
struct SinglePoint {
  int u = 0, v = 0;
  VertexMap fg;
  Image<float> z;
  SinglePoint(const Intrinsics& k, const Eigen::Vector3f& p)
      : u(static_cast<int>(std::lround(k.fx * p.x() / p.z() + k.cx))),
        v(static_cast<int>(std::lround(k.fy * p.y() / p.z() + k.cy))),
        fg(k.width, k.height),
        z(k.width, k.height, 0.0f) {
    fg.fill(Eigen::Vector3f::Zero());
    fg(u, v) = p;
    z(u, v) = p.z();
  }
};

// At a fingertip's silhouette a 2x2 block holds the finger and the surface behind it. The
// tracking pyramid's halving averages them (points in the gap, which read as a touch); the
// touch map's keeps the nearer surface.
TEST(Touch, HalvingKeepsTheNearerSurface) {
  Image<float> src(6, 2, 0.0f);
  // Block 0: finger at 0.80 m over a surface 14 mm behind it.
  src(0, 0) = 0.800f;
  src(1, 0) = 0.814f;
  src(0, 1) = 0.814f;
  src(1, 1) = 0.802f;
  // Block 1: one surface with noise, and a hole.
  src(2, 0) = 0.900f;
  src(3, 0) = 0.902f;
  src(2, 1) = 0.0f;
  src(3, 1) = 0.904f;
  // Block 2: no valid sample.
  Image<float> nearest, blended;
  HalveDepthNearestSurface(src, 0.005f, nearest);
  DownsampleDepth(src, blended, 0.09f);
  ASSERT_EQ(nearest.width(), 3);
  ASSERT_EQ(nearest.height(), 1);
  EXPECT_NEAR(nearest(0, 0), 0.801f, 1e-6f);
  EXPECT_NEAR(blended(0, 0), 0.8075f, 1e-6f);  // half way into the gap
  EXPECT_NEAR(nearest(1, 0), 0.902f, 1e-6f);
  EXPECT_EQ(nearest(2, 0), 0.0f);
  EXPECT_THROW(HalveDepthNearestSurface(src, 0.0f, nearest), Error);
}

TEST(Touch, GapToACurvedSurfaceIsMeasuredToItsNearestPoint) {
  const Intrinsics k(500, 500, 39.5, 29.5, 80, 60);
  const Eigen::Vector3f c(0, 0, 1.0f);
  const float radius = 0.05f;
  fusion::ModelMaps bg;
  bg.intrinsics = k;
  bg.depth = Image<float>(k.width, k.height, 0.0f);
  bg.vertices.resize(k.width, k.height);
  bg.normals.resize(k.width, k.height);
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      bg.vertices(x, y) = bg.normals(x, y) = Eigen::Vector3f::Zero();
      const Eigen::Vector3f d = Eigen::Vector3f((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1).normalized();
      const float b = d.dot(c), disc = b * b - (c.squaredNorm() - radius * radius);
      if (disc < 0) continue;
      const Eigen::Vector3f hit = (b - std::sqrt(disc)) * d;
      bg.vertices(x, y) = hit;
      bg.depth(x, y) = hit.z();
      bg.normals(x, y) = (hit - c).normalized();
    }
  // A fingertip point 3 mm off the sphere where its surface turns away from the camera.
  const Eigen::Vector3f n = Eigen::Vector3f(0.9f, 0, -0.436f).normalized();
  const SinglePoint pt(k, c + (radius + 0.003f) * n);
  const int u = pt.u, v = pt.v;
  const VertexMap& fg = pt.fg;
  const Image<float>& z = pt.z;
  ASSERT_GT(bg.depth(u, v), 0.f);
  TouchOptions o;
  o.min_consistent_neighbours = 0;
  TouchMap map;
  ComputeTouchMap(fg, z, bg, o, map);
  EXPECT_NEAR(map.distance(u, v), 0.003f, 0.0005f);
  EXPECT_NEAR((map.surface_point(u, v) - (c + radius * n)).norm(), 0.f, 0.001f);
  EXPECT_EQ(map.touch(u, v), 1);
  // Along the ray (Listing 5 as printed) the same point reads several millimetres off.
  o.surface_search_px = 0;
  ComputeTouchMap(fg, z, bg, o, map);
  EXPECT_GT(std::abs(map.distance(u, v) - 0.003f), 0.002f);
}

// Why each pixel is or is not in the touch map: measured on the tangent plane, off it (the
// plane would be extrapolated: a surface seen steeply), or with no surface behind it.
TEST(Touch, TheTouchMapSaysWhyAPixelIsNotInIt) {
  fusion::ModelMaps bg = PlaneModel(kSmall, 1.0f);
  const int u = 30, v = 20;
  TouchOptions o;
  o.min_consistent_neighbours = 0;
  VertexMap fg(kSmall.width, kSmall.height);
  fg.fill(Eigen::Vector3f::Zero());
  Image<float> z(kSmall.width, kSmall.height, 0.0f);
  z(u, v) = 1.0f - 0.008f;
  fg(u, v) = bg.vertices(u, v) * z(u, v);
  TouchMap map;
  ComputeTouchMap(fg, z, bg, o, map);
  EXPECT_NEAR(map.distance(u, v), 0.008f, 1e-4f);  // the tangent plane
  EXPECT_EQ(map.reason(u, v), static_cast<uint8_t>(TouchPixel::kTouch));
  EXPECT_EQ(map.touch(u, v), 1);
  EXPECT_EQ(map.reason(0, 0), static_cast<uint8_t>(TouchPixel::kNoForeground));
  // Normals nearly along the image plane: the foot point lies 8 mm from the vertex.
  fusion::ModelMaps steep = bg;
  for (int y = 0; y < kSmall.height; ++y)
    for (int x = 0; x < kSmall.width; ++x)
      steep.normals(x, y) = Eigen::Vector3f(1, 0, 0.05f).normalized();
  ComputeTouchMap(fg, z, steep, o, map);
  EXPECT_EQ(map.reason(u, v), static_cast<uint8_t>(TouchPixel::kOffTangent));
  EXPECT_EQ(map.touch(u, v), 0);
  EXPECT_STREQ(TouchPixelName(TouchPixel::kOffTangent), "off_tangent");
  // 2 cm up: measured, too far.
  z(u, v) = 1.0f - 0.02f;
  fg(u, v) = bg.vertices(u, v) * z(u, v);
  ComputeTouchMap(fg, z, bg, o, map);
  EXPECT_EQ(map.reason(u, v), static_cast<uint8_t>(TouchPixel::kTooFar));
  // No surface behind the point: not measured.
  bg.depth(u, v) = 0;
  ComputeTouchMap(fg, z, bg, o, map);
  EXPECT_EQ(map.reason(u, v), static_cast<uint8_t>(TouchPixel::kNoBackground));
  EXPECT_EQ(map.touch(u, v), 0);
}

// A surface seen steeply (60 deg from the view axis) by one camera: the projective TSDF reads
// twice the true gap along the ray, the raycast's vertices lie far apart; the volume's distance
// (TSDF over its gradient) is the perpendicular gap, and the touch map falls back to it where
// the nearest vertex's tangent plane cannot be used.
TEST(Touch, SteepSurfacesAreMeasuredInTheVolume) {
  const double tilt = 60.0 * M_PI / 180.0;
  const Eigen::Vector3d n_d(std::sin(tilt), 0, -std::cos(tilt));  // facing the camera, tilted
  const Eigen::Vector3d c_d(0, 0, 1.0);
  fusion::testing::AnalyticScene scene;
  scene.planes.push_back({n_d, n_d.dot(c_d)});
  const Intrinsics k(300, 300, 79.5, 59.5, 160, 120);
  fusion::IntegrationOptions io;
  fusion::TsdfVolume volume(Eigen::Vector3i::Constant(64), 0.008f, Eigen::Vector3f(-0.256f, -0.256f, 0.75f));
  const Rigid3d pose = Rigid3d::Identity();
  for (int f = 0; f < 3; ++f)
    fusion::IntegrateDepth(scene.RenderDepth(k, pose), k, pose, 2.0f, io, volume);
  const Eigen::Vector3f n = n_d.cast<float>(), c = c_d.cast<float>();
  for (const float gap : {0.003f, 0.006f, 0.010f}) {
    const Eigen::Vector3f p = c + gap * n;  // n faces the camera
    float d = 0, raw = 0;
    Eigen::Vector3f normal;
    ASSERT_TRUE(VolumeSurfaceDistance(volume, p, d, normal)) << gap;
    EXPECT_NEAR(d, gap, 0.001f) << gap;
    EXPECT_GT(normal.dot(n), 0.99f) << gap;
    ASSERT_TRUE(volume.SampleTrilinear(p, raw));
    EXPECT_GT(raw * io.truncation_m, 1.6f * gap) << "the projective TSDF alone, along the ray";
  }
  // Beyond the truncation band, and in unobserved space, there is no distance.
  float d = 0;
  Eigen::Vector3f normal;
  EXPECT_FALSE(VolumeSurfaceDistance(volume, c + 0.05f * n, d, normal));
  EXPECT_FALSE(VolumeSurfaceDistance(volume, c - 0.08f * n, d, normal));

  // The touch map: a foreground point 4 mm off the surface whose nearest vertex's normal lies
  // nearly in the image plane (foot point far from the vertex: off the tangent plane).
  fusion::ModelMaps bg = PlaneModel(kSmall, 1.01f);
  for (int y = 0; y < kSmall.height; ++y)
    for (int x = 0; x < kSmall.width; ++x) bg.normals(x, y) = Eigen::Vector3f(1, 0, 0.05f).normalized();
  const SinglePoint pt(kSmall, c + 0.004f * n);
  const int u = pt.u, v = pt.v;
  const VertexMap& fg = pt.fg;
  const Image<float>& z = pt.z;
  TouchOptions o;
  o.min_consistent_neighbours = 0;
  TouchMap map;
  ComputeTouchMap(fg, z, bg, o, map);  // no volume: the raycast alone
  EXPECT_EQ(map.reason(u, v), static_cast<uint8_t>(TouchPixel::kOffTangent));
  ComputeTouchMap(fg, z, bg, o, map, &volume);  // the option is off by default
  EXPECT_EQ(map.reason(u, v), static_cast<uint8_t>(TouchPixel::kOffTangent));
  o.volume_distance_fallback = true;
  ComputeTouchMap(fg, z, bg, o, map, &volume);
  EXPECT_EQ(map.reason(u, v), static_cast<uint8_t>(TouchPixel::kTouch));
  EXPECT_NEAR(map.distance(u, v), 0.004f, 0.001f);
  EXPECT_NEAR((map.surface_point(u, v) - c).norm(), 0.0f, 0.0015f);
  // No background vertex behind the point either: the volume still measures it.
  bg.depth(u, v) = 0;
  ComputeTouchMap(fg, z, bg, o, map, &volume);
  EXPECT_EQ(map.reason(u, v), static_cast<uint8_t>(TouchPixel::kTouch));
  // Switched off: the raycast's reason stands.
  o.volume_distance_fallback = false;
  ComputeTouchMap(fg, z, bg, o, map, &volume);
  EXPECT_EQ(map.reason(u, v), static_cast<uint8_t>(TouchPixel::kNoBackground));
}

// A foreground patch over the plane model `bg` at 1 m: pixels [x0, x1) x [y0, y1), column x
// `height(x)` metres in front of the plane, one foreground component.
struct PatchOverPlane {
  VertexMap fg;
  Image<float> z;
  ForegroundMask mask;
  template <typename Height>
  PatchOverPlane(const fusion::ModelMaps& bg, int x0, int x1, int y0, int y1, Height height)
      : fg(kSmall.width, kSmall.height), z(kSmall.width, kSmall.height, 0.0f) {
    fg.fill(Eigen::Vector3f::Zero());
    mask.labels = Image<int32_t>(kSmall.width, kSmall.height, -1);
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x) {
        z(x, y) = 1.0f - height(x);
        fg(x, y) = bg.vertices(x, y) * z(x, y);
        mask.labels(x, y) = 0;
      }
    mask.sizes = {(x1 - x0) * (y1 - y0)};
  }
};

TEST(Touch, ContactPatchesBecomeCandidates) {
  const fusion::ModelMaps bg = PlaneModel(kSmall, 1.0f);
  TouchOptions o;
  o.min_contact_px = 4;
  o.max_tip_area_m2 = 1;  // a lone square patch: no finger to test
  o.min_tip_offset = 0;
  // 3 mm: touches; 11 mm: in the touch map (contact distance 12 mm) but too far to touch; 2 cm:
  // not in the touch map.
  for (float height : {0.003f, 0.011f, 0.02f}) {
    const PatchOverPlane patch(bg, 30, 36, 20, 26, [&](int) { return height; });
    const VertexMap& fg = patch.fg;
    const Image<float>& z = patch.z;
    const ForegroundMask& mask = patch.mask;
    TouchMap map;
    ComputeTouchMap(fg, z, bg, o, map);
    std::vector<input::TouchCandidate> c;
    TouchScratch scratch;
    ExtractTouchCandidates(map, z, mask, fg, kSmall, o, 2.0f, c, scratch);
    if (height < o.touch_distance_m) {
      ASSERT_EQ(c.size(), 1u) << "height " << height;
      EXPECT_NEAR(c[0].position.z(), 1.0f, 1e-4f);
      EXPECT_NEAR(c[0].height_m, height, 1e-4f);
      EXPECT_NEAR(c[0].pixel.x(), (32.5f + 0.5f) * 2 - 0.5f, 1e-3f);
      EXPECT_EQ(c[0].area_px, 36);
      EXPECT_EQ(scratch.diagnostics.candidates, 1);
    } else {
      EXPECT_TRUE(c.empty()) << "height " << height;
      EXPECT_EQ(scratch.diagnostics.too_far, height < o.contact_distance_m ? 1 : 0);
    }
    EXPECT_EQ(scratch.diagnostics.patches, height < o.contact_distance_m ? 1 : 0);
    // The same patch is 6 cm x 6 cm at 1 m: a palm, not a fingertip, for the default test.
    TouchOptions tip = o;
    tip.max_tip_area_m2 = TouchOptions().max_tip_area_m2;
    ExtractTouchCandidates(map, z, mask, fg, kSmall, tip, 2.0f, c, scratch);
    EXPECT_TRUE(c.empty()) << "height " << height;
    if (height < o.touch_distance_m) {
      EXPECT_EQ(scratch.diagnostics.too_wide, 1);
    }
  }
}

TEST(Touch, PositionIsTheLowestPartOfThePatch) {
  // A finger's patch slopes up from its pad: columns 30..36 at 8..14 mm over the plane at 1 m
  // (1 cm per pixel). Its 20th-percentile distance is 9 mm, so a 3.5 mm band keeps columns
  // 30..34 (mean column 32); the whole patch's mean is column 33.
  const fusion::ModelMaps bg = PlaneModel(kSmall, 1.0f);
  const PatchOverPlane patch(bg, 30, 37, 20, 24,
                             [](int x) { return 0.008f + 0.001f * static_cast<float>(x - 30); });
  const VertexMap& fg = patch.fg;
  const Image<float>& z = patch.z;
  const ForegroundMask& mask = patch.mask;
  TouchOptions o;
  o.min_contact_px = 4;
  o.max_tip_area_m2 = 1;
  o.min_tip_offset = 0;
  o.position_band_m = 0.0035f;
  TouchMap map;
  ComputeTouchMap(fg, z, bg, o, map);
  std::vector<input::TouchCandidate> c;
  TouchScratch scratch;
  ExtractTouchCandidates(map, z, mask, fg, kSmall, o, 2.0f, c, scratch);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_NEAR(c[0].height_m, 0.009f, 2e-4f);
  EXPECT_NEAR(c[0].position.x(), (32 - kSmall.cx) / kSmall.fx, 1.5e-3f);
  EXPECT_NEAR(c[0].position.z(), 1.0f, 1e-4f);
  // Seen from the camera at the origin, the contact lies behind the rim, away from the camera
  // along the plane: (2 / pi) x the fingertip radius.
  const Eigen::Vector3f rim = c[0].position, camera(0, 0, 0);
  ExtractTouchCandidates(map, z, mask, fg, kSmall, o, 2.0f, c, scratch, &camera);
  ASSERT_EQ(c.size(), 1u);
  const Eigen::Vector3f away = Eigen::Vector3f(rim.x(), rim.y(), 0).normalized();
  const Eigen::Vector3f want = rim + (2 / 3.14159265f) * o.fingertip_radius_m * away;
  EXPECT_LT((c[0].position - want).norm(), 1e-5f);
  EXPECT_NEAR(c[0].position.z(), 1.0f, 1e-4f) << "on the surface";
  o.fingertip_radius_m = 0;
  ExtractTouchCandidates(map, z, mask, fg, kSmall, o, 2.0f, c, scratch, &camera);
  EXPECT_LT((c[0].position - rim).norm(), 1e-6f);
  o.position_band_m = -1;  // the whole patch
  ExtractTouchCandidates(map, z, mask, fg, kSmall, o, 2.0f, c, scratch);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_NEAR(c[0].position.x(), (33 - kSmall.cx) / kSmall.fx, 1.5e-3f);
}

TEST(ForegroundVolume, AdaptiveWeightsFollowMotionAndAverageStillness) {
  ForegroundOptions o;
  o.resolution = 32;
  o.size_m = 0.32f;
  fusion::TsdfVolume vol(Eigen::Vector3i::Constant(32), 0.01f, Eigen::Vector3f(-0.16f, -0.16f, 0.84f));
  std::vector<float> change;
  const Intrinsics k = kSmall;
  auto plane = [&](float z) { return Image<float>(k.width, k.height, z); };
  // Still: a plane at 1 m observed 30 times -> the cap (max_weight) is reached.
  for (int i = 0; i < 30; ++i) IntegrateAdaptive(plane(1.0f), plane(1.0f), k, Rigid3d(), o, vol, change);
  const int i = 16, j = 16, k0 = 16;  // voxel centre z = 0.84 + 0.165 = 1.005
  EXPECT_EQ(fusion::VoxelWeight(vol.at(i, j, k0)), static_cast<uint32_t>(o.max_weight));
  // Moving: the plane jumps 2 cm per frame; the changing voxels keep low weights, so the zero
  // crossing follows the newest measurement closely.
  for (int f = 1; f <= 6; ++f) {
    const float z = 1.0f + 0.02f * f;
    IntegrateAdaptive(plane(z), plane(z), k, Rigid3d(), o, vol, change);
  }
  float tsdf;
  ASSERT_TRUE(vol.SampleTrilinear(Eigen::Vector3f(0, 0, 1.12f), tsdf));
  EXPECT_LT(std::abs(tsdf), 0.4f);  // near the newest surface
  EXPECT_LT(fusion::VoxelWeight(vol.at(i, j, 27)), static_cast<uint32_t>(o.max_weight) / 2);
  // The old surface was carved: in front of the new plane everything is free space.
  ASSERT_TRUE(vol.SampleTrilinear(Eigen::Vector3f(0, 0, 1.0f), tsdf));
  EXPECT_GT(tsdf, 0.2f);
}

TEST(Objects, RemovedObjectIsCutOutOfTheReference) {
  // Reference: a floor plane plus a box on it; current: the floor only.
  fusion::testing::AnalyticScene with, without;
  with.planes.push_back({Eigen::Vector3d(0, 0, -1), -1.2});  // z = 1.2
  without.planes = with.planes;
  with.boxes.push_back({Eigen::Vector3d(-0.1, -0.1, 1.05), Eigen::Vector3d(0.1, 0.1, 1.25)});
  const Intrinsics k(300, 300, 79.5, 59.5, 160, 120);
  fusion::IntegrationOptions io;
  fusion::TsdfVolume ref(Eigen::Vector3i::Constant(64), 0.01f, Eigen::Vector3f(-0.32f, -0.32f, 0.8f));
  fusion::TsdfVolume cur = ref;
  for (int f = 0; f < 5; ++f) {
    const Rigid3d pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.02 * f - 0.04, 0, 0));
    fusion::IntegrateDepth(with.RenderDepth(k, pose), k, pose, 2.0f, io, ref);
  }
  cur = ref;
  for (int f = 0; f < 20; ++f) {
    const Rigid3d pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.01 * (f % 5) - 0.02, 0, 0));
    fusion::IntegrateDepth(without.RenderDepth(k, pose), k, pose, 2.0f, io, cur);
  }
  std::vector<uint8_t> changed;
  const int n = ChangedVoxels(ref, cur, 0.15f, changed);
  EXPECT_GT(n, 200);
  fusion::TsdfVolume object;
  int voxels = 0;
  Eigen::Vector3f centroid;
  ASSERT_TRUE(CutOutObject(ref, changed, 2, 100, object, voxels, centroid));
  EXPECT_NEAR(centroid.x(), 0.0f, 0.02f);
  EXPECT_NEAR(centroid.y(), 0.0f, 0.02f);
  const Mesh mesh = fusion::ExtractMesh(object);
  ASSERT_GT(mesh.vertices.size(), 100u);
  // Every vertex lies on the box's front face or its sides (not on the floor far from it).
  int on_box = 0;
  for (const auto& v : mesh.vertices)
    on_box += std::abs(v.x()) < 0.13f && std::abs(v.y()) < 0.13f && v.z() < 1.21f;
  EXPECT_GT(on_box, 0.95 * mesh.vertices.size());
  // Nothing changed: nothing to cut.
  std::vector<uint8_t> none;
  EXPECT_EQ(ChangedVoxels(ref, ref, 0.15f, none), 0);
  EXPECT_FALSE(CutOutObject(ref, none, 2, 100, object, voxels, centroid));
}

// The built-in touch scripts place the index fingertip over one surface (the desk top, or the
// teapot's spherical body); wherever the fingertip comes within 3 mm of the scene, that must be
// the scripted surface, not another part of the scene (a teapot's handle or spout next to the
// contact would put the finger inside a solid and the episode's ground truth with it).
TEST(TouchEval, BuiltinScriptsTouchOnlyTheirSurface) {
  const sim::Scene desk = sim::BuiltinScene("desk");
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius = 0;
  for (const sim::SceneObject& o : desk.objects())
    if (o.name == "teapot" && !o.spheres.empty()) {
      centre = o.world_from_object * o.spheres[0].head<3>().cast<double>();
      radius = o.spheres[0][3];
    }
  ASSERT_GT(radius, 0);
  sim::SceneTracer tracer(desk);
  for (const TouchSequence& s : BuiltinTouchSequences()) {
    ASSERT_TRUE(s.sim.hand_sequence.has_value()) << s.name;
    const sim::HandSequence& seq = *s.sim.hand_sequence;
    int near = 0, elsewhere = 0;
    double worst_gap = 0;
    for (double t = 0; t <= seq.duration(); t += 1.0 / 30) {
      const sim::HandJoints j = sim::ForwardKinematics(seq.shape, seq.PoseAt(t));
      const double r = sim::FingertipRadius(seq.shape, sim::kIndex);
      const int tip = sim::FingerChain(sim::kIndex).back();
      const Eigen::Vector3d c =
          j.fingertips()[sim::kIndex] + r * (j.world_from_joint[tip].rotation() * Eigen::Vector3d::UnitZ());
      Eigen::Vector3d closest;
      const double d = tracer.ClosestSceneSurfacePoint(c, &closest, 0.1) - r;
      if (d > 0.003) continue;
      ++near;
      // Off the scripted surface by more than 1 mm: another object (or another part of it).
      const double off = s.surface == "curved" ? std::abs((closest - centre).norm() - radius)
                                               : std::abs(closest.z() - 0.75);
      if (off > 0.001) {
        ++elsewhere;
        worst_gap = std::max(worst_gap, off);
      }
    }
    EXPECT_GT(near, 30) << s.name << ": the script must touch its surface";
    EXPECT_EQ(elsewhere, 0) << s.name << ": the fingertip meets another surface (" << 1000 * worst_gap
                            << " mm off the scripted one)";
  }
}

TEST(InteractionOptions, RejectNonsense) {
  InteractionOptions o;
  o.segmentation.grow_gap_m = 0.05f;  // above the seed gap
  EXPECT_THROW(o.Check(), Error);
  o = InteractionOptions();
  o.foreground.resolution = 100;
  EXPECT_THROW(o.Check(), Error);
  o = InteractionOptions();
  o.touch.touch_percentile = 2;
  EXPECT_THROW(InteractionPipeline(fusion::FusionOptions(), o), Error);
}

// End to end: a static camera scans the desk, then a pointing hand reaches in and touches the
// desk top. Exact depth keeps the test deterministic and fast.
TEST(InteractionPipeline, HandIsSegmentedAndItsTouchFound) {
  sim::SimOptions so = sim::ParseSimUri("desk?path=static&noise=none&color=0");
  const Eigen::Vector3d p(0.15, 0.02, 0.75);
  so.path_options.target = p;
  so.path_options.radius_m = 0.5;
  so.path_options.height_m = 1.32;
  sim::HandSequence hand;
  const Eigen::Quaterniond rot =
      Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 4, Eigen::Vector3d::UnitY())) *
      Eigen::Quaterniond(Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitZ())) *
      Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()));
  sim::HandKeyframe away{0.0, sim::NamedPosture("pointing")};
  away.pose.world_from_hand = Rigid3d(rot, Eigen::Vector3d(-1.6, 0, 1.6));
  hand.keyframes.push_back(away);
  away.t = 0.7;
  hand.keyframes.push_back(away);
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  hand.keyframes.push_back({1.3, PlaceIndexFingertip(hand.shape, rot, p, up, 0.05)});
  hand.keyframes.push_back({1.7, PlaceIndexFingertip(hand.shape, rot, p, up, -0.001)});
  hand.keyframes.push_back({2.3, PlaceIndexFingertip(hand.shape, rot, p, up, -0.001)});
  so.hand_sequence = hand;
  so.frames = 69;
  sim::SimSource source(so);
  InteractionOptions io;
  io.objects.enabled = false;
  InteractionPipeline pipeline(fusion::FusionOptions(), io);
  Frame frame;
  Rigid3d pipeline_from_sim;
  int touched_frames = 0, touch_frames_gt = 0, segmented_frames = 0;
  double iou_sum = 0;
  while (source.Next(frame)) {
    const InteractionResult r = pipeline.process(frame);
    if (frame.index == 0) pipeline_from_sim = frame.gt_world_from_cam->inverse();
    ASSERT_EQ(r.background.tracking.state, fusion::TrackingState::kTracked) << frame.index;
    const sim::SimGroundTruth& gt = source.ground_truth();
    // Foreground IoU against the simulator's labels while the hand is in view.
    if (frame.index >= 45 && r.segmenting) {
      const Image<uint8_t>& m = pipeline.foreground_mask();
      Image<uint8_t> g(m.width(), m.height(), 0);
      for (int y = 0; y < m.height(); ++y)
        for (int x = 0; x < m.width(); ++x)
          g(x, y) = frame.gt_object_id(2 * x, 2 * y) == so.hand_object_id;
      iou_sum += MaskIou(m, g);
      ++segmented_frames;
    }
    if (gt.fingertip_distance_m[sim::kIndex] < 0.001) {
      ++touch_frames_gt;
      const Eigen::Vector3f want =
          (pipeline_from_sim * gt.fingertip_surface_point[sim::kIndex]).cast<float>();
      for (const input::TouchPoint& t : r.touches)
        if (t.state != input::TouchState::kUp && (t.position - want).norm() < 0.02f) {
          ++touched_frames;
          break;
        }
    }
    if (gt.fingertip_distance_m[sim::kIndex] > 0.02) {
      for (const input::TouchPoint& t : r.touches)
        EXPECT_NE(t.state, input::TouchState::kDown) << "false touch at frame " << frame.index;
    }
  }
  ASSERT_GT(segmented_frames, 10);
  EXPECT_GT(iou_sum / segmented_frames, 0.85);
  ASSERT_GT(touch_frames_gt, 10);
  // Every touching frame reports the touch once the tracker has confirmed it (which takes
  // frames_to_confirm frames of contact).
  EXPECT_GE(touched_frames, touch_frames_gt - (io.touch.tracker.frames_to_confirm - 1));
}

}  // namespace
}  // namespace ff::interact

namespace ff::interact {
namespace {

// A real wall (plane z = 1.2 m in front of the camera) fused into a volume, and its raycast.
struct RealWall {
  Intrinsics k{150, 150, 79.5, 59.5, 160, 120};
  fusion::TsdfVolume volume{Eigen::Vector3i::Constant(64), 0.02f, Eigen::Vector3f(-0.64f, -0.64f, 0.5f)};
  fusion::ModelMaps maps;
  float trunc = 0.05f;
  explicit RealWall(bool with_real_box = false) {
    fusion::testing::AnalyticScene s;
    s.planes.push_back({Eigen::Vector3d(0, 0, -1), -1.2});
    if (with_real_box) s.boxes.push_back({Eigen::Vector3d(0.25, -0.35, 0.75), Eigen::Vector3d(0.45, -0.15, 0.95)});
    fusion::IntegrationOptions io;
    io.truncation_m = trunc;
    for (int f = 0; f < 3; ++f) {
      const Rigid3d pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.01 * f, 0, 0));
      fusion::IntegrateDepth(s.RenderDepth(k, pose), k, pose, 2.0f, io, volume);
    }
    fusion::RaycastOptions ro;
    ro.use_start_hint = false;
    ro.vertex_normals = false;
    fusion::Raycast(volume, k, Rigid3d(), trunc, ro, maps);
  }
};

TEST(Ar, NearerWorldWinsEachPixel) {
  RealWall wall;
  ASSERT_GT(wall.maps.depth(80, 60), 1.15f);
  ArOptions o;
  o.shadows = false;
  o.light_position = Eigen::Vector3f(0, 0, 0);
  for (double z : {0.9, 1.5}) {
    std::vector<VirtualObject> objects(1);
    objects[0].mesh = SphereMesh(0.1f);
    objects[0].world_from_object = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, z));
    objects[0].color = Rgb8{255, 0, 0};
    VirtualMaps virt;
    RenderVirtual(objects, wall.k, Rigid3d(), virt);
    if (z < 1.2) {
      ASSERT_GT(virt.depth(80, 60), 0.f);
      EXPECT_NEAR(virt.depth(80, 60), z - 0.1, 0.005);
    }
    Image<Rgb8> out;
    Composite(wall.volume, wall.trunc, wall.maps, virt, objects, o, nullptr, out);
    const Rgb8 c = out(80, 60);
    if (z < 1.2) {
      EXPECT_GT(c.r, 150);  // the red sphere in front of the wall
      EXPECT_LT(c.g, 50);
    } else {
      EXPECT_EQ(c.r, c.g);  // the grey wall hides the sphere behind it
    }
  }
}

TEST(Ar, ShadowsFallBothWays) {
  // Virtual onto real: a box between a light at the camera and the wall darkens the wall
  // behind it, not beside it.
  {
    RealWall wall;
    ArOptions o;
    o.light_position = Eigen::Vector3f(0, 0, 0);
    o.reflections = false;
    std::vector<VirtualObject> objects(1);
    objects[0].mesh = CuboidMesh(Eigen::Vector3f(0.1f, 0.1f, 0.1f));
    objects[0].world_from_object = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.15, 0, 0.6));
    VirtualMaps virt;
    RenderVirtual(objects, wall.k, Rigid3d(), virt);
    // Move the light off the camera so the shadow lands beside the box's image.
    o.light_position = Eigen::Vector3f(-0.3f, 0, 0);
    Image<Rgb8> out;
    Composite(wall.volume, wall.trunc, wall.maps, virt, objects, o, nullptr, out);
    // The shadow on the wall: the ray from the light (-0.3, 0, 0) through the box centre meets
    // the wall (z = 1.2) at x = -0.3 + 2 * 0.45 = 0.6; take x = 0.58 -> u = 150 * 0.58 / 1.2 + 79.5.
    const int u = static_cast<int>(150 * 0.58 / 1.2 + 79.5);
    ASSERT_LT(u, 160);
    ASSERT_EQ(virt.depth(u, 60), 0.f);  // the box itself is not drawn there
    EXPECT_LT(out(u, 60).r, out(20, 60).r / 2 + 10) << "no shadow behind the box";
  }
  // Real onto virtual: a real box between the light and a virtual plate.
  {
    RealWall wall(/*with_real_box=*/true);
    ArOptions o;
    o.light_position = Eigen::Vector3f(0.35f, -0.25f, 0.0f);
    o.reflections = false;
    std::vector<VirtualObject> objects(1);
    objects[0].mesh = CuboidMesh(Eigen::Vector3f(0.5f, 0.5f, 0.01f));
    objects[0].world_from_object = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.35, -0.25, 1.1));
    VirtualMaps virt;
    RenderVirtual(objects, wall.k, Rigid3d(), virt);
    Image<Rgb8> out;
    Composite(wall.volume, wall.trunc, wall.maps, virt, objects, o, nullptr, out);
    // Seen from the light the real box shades the plate over x 0.204..0.496, y -0.396..-0.104;
    // the camera sees the plate past the box for x < 0.288. So the plate point (0.24, -0.25)
    // is visible and in shadow, (0.15, -0.05) visible and lit.
    auto pixel = [](double x, double y) {
      return Eigen::Vector2i(static_cast<int>(150 * x / 1.095 + 79.5), static_cast<int>(150 * y / 1.095 + 59.5));
    };
    const Eigen::Vector2i dark = pixel(0.24, -0.25), lit = pixel(0.15, -0.05);
    ASSERT_GT(virt.depth(dark.x(), dark.y()), 0.f);
    ASSERT_GT(virt.depth(lit.x(), lit.y()), 0.f);
    ASSERT_LT(virt.depth(dark.x(), dark.y()), wall.maps.depth(dark.x(), dark.y()));
    EXPECT_GT(out(lit.x(), lit.y()).b, 150);
    EXPECT_LT(out(dark.x(), dark.y()).b, out(lit.x(), lit.y()).b / 2) << "no shadow of the real box";
  }
}

}  // namespace
}  // namespace ff::interact
