// Tests of the KinectFusion steps against analytic answers (test_scene.h).
#include <map>
#include <random>

#include <gtest/gtest.h>

#include "ff/fusion/icp.h"
#include "ff/fusion/integrate.h"
#include "ff/fusion/marching_cubes.h"
#include "ff/fusion/options_json.h"
#include "ff/io/ply.h"
#include "ff/fusion/pipeline.h"
#include "ff/fusion/raycast.h"
#include "ff/fusion/test_scene.h"
#include "testing/testing.h"

namespace ff::fusion {
namespace {

const Intrinsics kK(262.5, 262.5, 159.5, 119.5, 320, 240);

Frame MakeFrame(const Image<float>& depth, const Intrinsics& k, int64_t index) {
  Frame f;
  f.index = index;
  f.timestamp = index / 30.0;
  f.depth = depth;
  f.calibration.depth = k;
  f.calibration.color = k;
  return f;
}

TEST(Integrate, FrustumColumnRangeMatchesBruteForce) {
  const Intrinsics k(100, 100, 31.5, 23.5, 64, 48);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Vector3f a(u(rng), u(rng), u(rng) + 0.5f);
    const Eigen::Vector3f b = Eigen::Vector3f(u(rng), u(rng), u(rng)).normalized() * 0.02f;
    int k0, k1;
    FrustumColumnRange(a, b, k, 0.1f, 2.0f, 128, k0, k1);
    for (int kk = 0; kk < 128; ++kk) {
      const Eigen::Vector3f p = a + kk * b;
      const bool inside = p.z() >= 0.1f && p.z() <= 2.0f &&
                          k.project(p).x() >= -0.5f + 1e-3f && k.project(p).x() <= 63.5f - 1e-3f &&
                          k.project(p).y() >= -0.5f + 1e-3f && k.project(p).y() <= 47.5f - 1e-3f;
      const bool in_range = kk >= k0 && kk <= k1;
      if (inside) {
        EXPECT_TRUE(in_range) << "trial " << trial << " k " << kk;
      }
    }
  }
}

TEST(Integrate, PlaneZeroCrossingAtAnalyticDepth) {
  // A fronto-parallel plane at z = 1.2 seen from the origin: along every column that sees it,
  // the TSDF changes sign at z = 1.2 within half a voxel.
  testing::AnalyticScene scene;
  scene.planes.push_back({Eigen::Vector3d(0, 0, -1), -1.2});
  const Image<float> depth = scene.RenderDepth(kK, Rigid3d());
  TsdfVolume vol(Eigen::Vector3i(64, 64, 64), 0.02f, Eigen::Vector3f(-0.64f, -0.64f, 0.5f));
  IntegrationOptions opt;
  opt.truncation_m = 0.06f;
  IntegrateDepth(depth, kK, Rigid3d(), 1.2f, opt, vol);
  int checked = 0;
  for (int i = 20; i < 44; ++i)
    for (int j = 20; j < 44; ++j) {
      for (int k = 0; k + 1 < 64; ++k) {
        const uint32_t a = vol.at(i, j, k), b = vol.at(i, j, k + 1);
        if (VoxelWeight(a) == 0 || VoxelWeight(b) == 0) continue;
        const float fa = VoxelTsdf(a), fb = VoxelTsdf(b);
        if (fa > 0 && fb <= 0) {
          const float za = vol.VoxelCenter(i, j, k).z();
          const float z0 = za + fa / (fa - fb) * vol.voxel_size();
          EXPECT_NEAR(z0, 1.2f, 0.5f * vol.voxel_size()) << i << "," << j;
          ++checked;
        }
      }
    }
  EXPECT_EQ(checked, 24 * 24);
  EXPECT_GT(vol.NumOccupiedBlocks(), 0u);
}

TEST(Integrate, WeightIsCappedAndAverageConverges) {
  testing::AnalyticScene scene;
  scene.planes.push_back({Eigen::Vector3d(0, 0, -1), -1.0});
  const Image<float> depth = scene.RenderDepth(kK, Rigid3d());
  TsdfVolume vol(Eigen::Vector3i(32, 32, 32), 0.04f, Eigen::Vector3f(-0.64f, -0.64f, 0.4f));
  IntegrationOptions opt;
  opt.truncation_m = 0.12f;
  opt.max_weight = 5;
  for (int n = 0; n < 8; ++n) IntegrateDepth(depth, kK, Rigid3d(), 1.0f, opt, vol);
  const uint32_t v = vol.at(16, 16, 10);  // centre z = 0.4 + 10.5 * 0.04 = 0.82: 0.18 in front
  EXPECT_EQ(VoxelWeight(v), 5u);
  EXPECT_NEAR(VoxelTsdf(v), 1.0f, 1e-4);
  const uint32_t near = vol.at(16, 16, 14);  // z = 0.98: sdf = +0.02 along the axis ray
  const float expected = 0.02f * std::sqrt(1 + std::pow((16.5f * 0.04f - 0.64f) / 0.98f, 2.f) * 2) / 0.12f;
  EXPECT_NEAR(VoxelTsdf(near), expected, 2e-3);
}

TEST(Integrate, BrickBoundsSweepIsBitIdenticalToTheDenseSweep) {
  // The corner room fused from a moving camera, with holes (invalid pixels) and noise so some
  // bricks see invalid pixels, depth edges and free space: the brick-bounded sweep must leave
  // every voxel and every occupancy block exactly as the plain per-column sweep does.
  const testing::AnalyticScene scene = testing::CornerRoom();
  TsdfVolume dense(Eigen::Vector3i::Constant(128), 2.0f / 128, Eigen::Vector3f(-1, -1, 0.4f));
  TsdfVolume bricks = dense;
  IntegrationOptions opt;
  opt.max_weight = 6;  // some free space saturates within the sequence
  std::mt19937 rng(7);
  std::normal_distribution<float> noise(0.0f, 0.004f);
  std::uniform_int_distribution<int> hole(0, 19);
  std::size_t untouched = 0, free = 0, swept = 0, quads_untouched = 0, quads_free = 0,
              quads_swept = 0;
  for (int f = 0; f < 10; ++f) {
    const Eigen::Matrix3d R =
        Eigen::AngleAxisd(0.03 * f, Eigen::Vector3d::UnitY()).toRotationMatrix();
    const Rigid3d pose(R, Eigen::Vector3d(0.02 * f, -0.01 * f, 0.03 * f));
    Image<float> depth = scene.RenderDepth(kK, pose, 3.5);
    for (int y = 0; y < depth.height(); ++y)
      for (int x = 0; x < depth.width(); ++x) {
        if (depth(x, y) > 0) depth(x, y) += noise(rng);
        if ((x < 100 && hole(rng) == 0) || (x > 200 && x < 230 && y > 40 && y < 90))
          depth(x, y) = 0;  // scattered holes on the left, one large hole
      }
    float max_depth = 0;
    for (int y = 0; y < depth.height(); ++y)
      for (int x = 0; x < depth.width(); ++x) max_depth = std::max(max_depth, depth(x, y));
    const IntegrationStats a = IntegrateDepthDense(depth, kK, pose, max_depth, opt, dense);
    const IntegrationStats b = IntegrateDepth(depth, kK, pose, max_depth, opt, bricks);
    EXPECT_EQ(a.voxels_visited, b.voxels_visited);
    untouched += b.bricks_untouched;
    free += b.bricks_free;
    swept += b.bricks_swept;
    quads_untouched += b.quads_untouched;
    quads_free += b.quads_free;
    quads_swept += b.quads_swept;
    EXPECT_EQ(b.quads_untouched + b.quads_free + b.quads_swept, 4 * b.bricks_swept);
  }
  ASSERT_EQ(dense.num_voxels(), bricks.num_voxels());
  std::size_t differ = 0, seen = 0;
  for (std::size_t n = 0; n < dense.num_voxels(); ++n) {
    differ += dense.data()[n] != bricks.data()[n];
    seen += VoxelWeight(dense.data()[n]) > 0;
  }
  EXPECT_EQ(differ, 0u);
  EXPECT_GT(seen, dense.num_voxels() / 4);
  const Eigen::Vector3i bd = dense.block_dims();
  int blocks_differ = 0;
  for (int i = 0; i < bd.x(); ++i)
    for (int j = 0; j < bd.y(); ++j)
      for (int k = 0; k < bd.z(); ++k)
        blocks_differ += dense.block_occupied(i, j, k) != bricks.block_occupied(i, j, k);
  EXPECT_EQ(blocks_differ, 0);
  EXPECT_GT(dense.NumOccupiedBlocks(), 100u);
  // Every case ran: skipped bricks, free-space bricks, bricks bounded again by quads, and
  // their quads skipped, updated as free space and swept voxel by voxel.
  EXPECT_GT(untouched, 0u);
  EXPECT_GT(free, 0u);
  EXPECT_GT(swept, 0u);
  EXPECT_GT(quads_untouched, 0u);
  EXPECT_GT(quads_free, 0u);
  EXPECT_GT(quads_swept, 0u);
}

TEST(Raycast, CrossingGradientMatchesTrilinearCentralDifferences) {
  // The gradient from the shared 4x4x4 cross equals central differences of SampleTrilinearGrid
  // one voxel apart, including one-sided differences next to unobserved voxels and the grid's
  // faces.
  const testing::AnalyticScene scene = testing::CornerRoom();
  TsdfVolume vol(Eigen::Vector3i::Constant(64), 2.0f / 64, Eigen::Vector3f(-1, -1, 0.4f));
  IntegrationOptions opt;
  opt.truncation_m = 0.08f;
  IntegrateDepth(scene.RenderDepth(kK, Rigid3d(), 3.5), kK, Rigid3d(), 3.5f, opt, vol);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-0.5f, 63.5f);
  int compared = 0, one_sided = 0, refused = 0;
  for (int n = 0; n < 200000; ++n) {
    const Eigen::Vector3f g(u(rng), u(rng), u(rng));
    float fc;
    if (!vol.SampleTrilinearGrid(g, fc) || std::abs(fc) > 0.9f) continue;  // near surfaces
    Eigen::Vector3f expected;
    bool ok = true, sided = false;
    for (int a = 0; a < 3 && ok; ++a) {
      Eigen::Vector3f e = Eigen::Vector3f::Zero();
      e[a] = 1;
      float f1, f0;
      const bool ok1 = vol.SampleTrilinearGrid(g + e, f1), ok0 = vol.SampleTrilinearGrid(g - e, f0);
      if (ok1 && ok0) {
        expected[a] = f1 - f0;
      } else if (ok1 || ok0) {
        expected[a] = 2 * (ok1 ? f1 - fc : fc - f0);
        sided = true;
      } else {
        ok = false;
      }
    }
    Eigen::Vector3f got;
    const bool got_ok = CrossingGradient(vol, g, got);
    ASSERT_EQ(got_ok, ok) << g.transpose();
    if (!ok) {
      ++refused;
      continue;
    }
    EXPECT_LT((got - expected).cwiseAbs().maxCoeff(), 5e-5f) << g.transpose();
    ++compared;
    one_sided += sided;
  }
  EXPECT_GT(compared, 1000);
  EXPECT_GT(one_sided, 10);
  EXPECT_GT(refused + one_sided, 0);
}

// Fills a volume with the exact signed distance to a sphere (truncated), as if fused from
// every direction.
TsdfVolume SphereVolume(const Eigen::Vector3f& c, float r, float mu) {
  TsdfVolume vol(Eigen::Vector3i(64, 64, 64), 0.01f, Eigen::Vector3f(-0.32f, -0.32f, 0.68f));
  for (int i = 0; i < 64; ++i)
    for (int j = 0; j < 64; ++j) {
      for (int k = 0; k < 64; ++k) {
        const float sdf = (vol.VoxelCenter(i, j, k) - c).norm() - r;
        vol.at(i, j, k) = PackVoxel(std::max(-1.0f, std::min(1.0f, sdf / mu)), 10);
      }
      std::fill_n(vol.block_column(i, j), vol.block_dims().z(), uint8_t{1});
    }
  return vol;
}

TEST(Raycast, FusedSphereNormalsMatchAnalytic) {
  // Full Kinect resolution: a pixel spans 1.9 mm at 1 m, under the 5 mm voxels, so nearest-pixel
  // depth look-ups do not staircase the surface.
  const Intrinsics k(525, 525, 319.5, 239.5, 640, 480);
  // Fuse a sphere from 25 views, then check raycast points and normals against the sphere.
  const Eigen::Vector3d c(0, 0, 1.0);
  const double r = 0.2;
  testing::AnalyticScene scene;
  scene.spheres.push_back({c, r});
  TsdfVolume vol(Eigen::Vector3i(128, 128, 128), 0.005f, Eigen::Vector3f(-0.32f, -0.32f, 0.68f));
  IntegrationOptions opt;
  // A band of 8 voxels: views that see the surface obliquely (ray distance = distance / cos)
  // still stay unclamped inside the gradient stencil.
  opt.truncation_m = 0.04f;
  for (int v = 0; v < 25; ++v) {
    // A 5 x 5 grid of views 1 m from the centre, swinging up to 0.5 rad about x and y.
    const double ax = (v % 5 - 2) * 0.25, ay = (v / 5 - 2) * 0.25;
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(-ay, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(ax, Eigen::Vector3d::UnitX()))
                                  .toRotationMatrix();
    const Rigid3d pose(R, c - R * Eigen::Vector3d(0, 0, 1));
    const Image<float> depth = scene.RenderDepth(k, pose);
    IntegrateDepth(depth, k, pose, 1.3f, opt, vol);
  }
  // Both normal sources: the TSDF gradient at the crossing (renders) and the vertex map's
  // central differences (the tracking raycast's default).
  for (const bool vertex_normals : {false, true}) {
    SCOPED_TRACE(vertex_normals ? "vertex-map normals" : "gradient normals");
    RaycastOptions ro;
    ro.vertex_normals = vertex_normals;
    ModelMaps maps;
    Raycast(vol, k, Rigid3d(), opt.truncation_m, ro, maps);
    int n = 0;
    double worst_deg = 0, worst_mm = 0;
    std::vector<double> errors_deg;
    for (int y = 0; y < k.height; ++y)
      for (int x = 0; x < k.width; ++x) {
        if (maps.depth(x, y) <= 0) continue;
        const Eigen::Vector3d p = maps.vertices(x, y).cast<double>();
        const Eigen::Vector3d nt = (p - c).normalized();
        if (nt.dot(Eigen::Vector3d(0, 0, -1)) < 0.6) continue;  // skip the grazing rim (> 53 deg)
        const double deg =
            std::acos(std::min(1.0, nt.dot(maps.normals(x, y).cast<double>()))) * 180 / M_PI;
        worst_deg = std::max(worst_deg, deg);
        errors_deg.push_back(deg);
        worst_mm = std::max(worst_mm, std::abs((p - c).norm() - r) * 1000);
        ++n;
      }
    EXPECT_GT(n, 1000);
    std::sort(errors_deg.begin(), errors_deg.end());
    const double p50 = errors_deg[errors_deg.size() / 2];
    const double p90 = errors_deg[errors_deg.size() * 90 / 100];
    std::printf("%s normals: median %.2f deg, p90 %.2f, worst %.2f\n",
                vertex_normals ? "vertex-map" : "gradient", p50, p90, worst_deg);
    // Views that see a point obliquely clamp it sooner (the TSDF is a ray distance), which bends
    // the gradient near the rim of this raycast: 90 % of the normals are within 2 deg.
    // The vertex map's differences span two pixels (3.8 mm here, under a voxel), so they see
    // the zero crossing's small ripples a little more than the gradient's 2-voxel stencil.
    EXPECT_LT(p50, vertex_normals ? 1.5 : 1.0) << "worst " << worst_deg;
    EXPECT_LT(p90, vertex_normals ? 4.0 : 2.0) << "worst " << worst_deg;
    EXPECT_LT(worst_mm, 2.5);  // half a voxel
  }
}

TEST(Raycast, VertexNormalsFallBackToTheGradientAtDepthEdges) {
  // A box 30 cm in front of a wall: its outline is a depth edge all round. The vertex-map
  // normals must leave every hit as it is, agree with the gradient on the flat faces, and take
  // the gradient itself next to the edges and at the image border (no normal across a jump).
  const Intrinsics k(262.5, 262.5, 159.5, 119.5, 320, 240);
  testing::AnalyticScene scene;
  scene.planes.push_back({Eigen::Vector3d(0, 0, -1), -1.6});  // z = 1.6
  scene.boxes.push_back({Eigen::Vector3d(-0.2, -0.15, 1.2), Eigen::Vector3d(0.2, 0.15, 1.3)});
  TsdfVolume vol(Eigen::Vector3i(256, 256, 128), 0.0078125f, Eigen::Vector3f(-1.0f, -1.0f, 0.8f));
  IntegrationOptions opt;
  opt.truncation_m = 0.025f;
  for (int v = 0; v < 5; ++v) {
    const Rigid3d pose(Eigen::AngleAxisd(0.04 * (v - 2), Eigen::Vector3d::UnitY()).toRotationMatrix(),
                       Eigen::Vector3d(0.02 * (v - 2), 0, 0));
    IntegrateDepth(scene.RenderDepth(k, pose), k, pose, 2.0f, opt, vol);
  }
  RaycastOptions ro;
  ro.vertex_normals = false;
  ModelMaps grad, vert;
  Raycast(vol, k, Rigid3d(), opt.truncation_m, ro, grad);
  ro.vertex_normals = true;
  Raycast(vol, k, Rigid3d(), opt.truncation_m, ro, vert);
  const float jump = 4 * vol.voxel_size();
  int hits = 0, edge = 0, flat = 0;
  std::vector<double> flat_deg;
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      ASSERT_EQ(grad.depth(x, y), vert.depth(x, y)) << x << "," << y;
      if (grad.depth(x, y) <= 0) continue;
      ++hits;
      EXPECT_EQ(grad.vertices(x, y), vert.vertices(x, y));
      const float d = grad.depth(x, y);
      bool near_edge = x == 0 || y == 0 || x + 1 == k.width || y + 1 == k.height;
      for (const auto& o : {Eigen::Vector2i(-1, 0), Eigen::Vector2i(1, 0), Eigen::Vector2i(0, -1),
                            Eigen::Vector2i(0, 1)}) {
        if (near_edge) break;
        const float dn = grad.depth(x + o.x(), y + o.y());
        near_edge = !(dn > 0) || std::abs(dn - d) > jump;
      }
      const double deg =
          std::acos(std::min(1.0f, grad.normals(x, y).dot(vert.normals(x, y)))) * 180 / M_PI;
      if (near_edge) {
        ++edge;
        EXPECT_LT(deg, 0.05) << "edge pixel " << x << "," << y;  // the same gradient
      } else {
        ++flat;
        flat_deg.push_back(deg);
        // Unit length, facing the camera.
        EXPECT_NEAR(vert.normals(x, y).norm(), 1.0f, 1e-5f);
        EXPECT_LT(vert.normals(x, y).z(), -0.5f);  // the camera looks along +z
      }
    }
  EXPECT_GT(hits, 60000);
  EXPECT_GT(edge, 500);  // the box's outline and the border
  ASSERT_GT(flat, 50000);
  std::sort(flat_deg.begin(), flat_deg.end());
  EXPECT_LT(flat_deg[flat_deg.size() / 2], 0.5);  // flat faces: both are the face normal
  EXPECT_LT(flat_deg[flat_deg.size() * 95 / 100], 5.0);
}

TEST(Icp, JacobianMatchesNumericDifferentiation) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Vector3d p(u(rng), u(rng), 1.5 + u(rng));
    const Eigen::Vector3d q = p + 0.05 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    const Eigen::Vector3d n = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    const Vector6d J = PointToPlaneJacobian(p, n);
    for (int i = 0; i < 6; ++i) {
      Vector6d xi = Vector6d::Zero();
      const double h = 1e-6;
      xi[i] = h;
      const double rp = PointToPlaneResidual(Rigid3d::Exp(xi) * p, q, n);
      xi[i] = -h;
      const double rm = PointToPlaneResidual(Rigid3d::Exp(xi) * p, q, n);
      EXPECT_NEAR((rp - rm) / (2 * h), J[i], 1e-6) << "component " << i;
    }
  }
}

TEST(MarchingCubes, TablesAreClosedAndOriented) {
  // Every case's triangles use each crossing edge and no other; the complement case holds the
  // same number of triangles with reversed orientation for unambiguous cases.
  const MarchingCubesTables& t = GetMarchingCubesTables();
  EXPECT_TRUE(t.triangles[0].empty());
  EXPECT_TRUE(t.triangles[255].empty());
  EXPECT_EQ(t.triangles[1].size(), 1u);       // one corner: one triangle
  EXPECT_EQ(t.triangles[1 | 2].size(), 2u);   // an edge: a quad
  for (int mask = 1; mask < 255; ++mask) {
    bool crossing[12] = {}, used[12] = {};
    for (int e = 0; e < 12; ++e)
      crossing[e] = ((mask >> t.edge_corners[e][0]) & 1) != ((mask >> t.edge_corners[e][1]) & 1);
    for (const auto& tri : t.triangles[mask])
      for (int e : tri) used[e] = true;
    for (int e = 0; e < 12; ++e) EXPECT_EQ(crossing[e], used[e]) << "mask " << mask << " edge " << e;
  }
}

TEST(MarchingCubes, SphereMeshIsWatertightAccurateAndOutward) {
  const Eigen::Vector3f c(0.0f, 0.0f, 1.0f);
  const float r = 0.2f;
  const TsdfVolume vol = SphereVolume(c, r, 0.03f);
  const Mesh mesh = ExtractMesh(vol);
  ASSERT_GT(mesh.faces.size(), 1000u);
  std::map<std::pair<int, int>, int> directed;
  for (const auto& f : mesh.faces)
    for (int s = 0; s < 3; ++s) ++directed[{f[s], f[(s + 1) % 3]}];
  for (const auto& [edge, count] : directed) {
    EXPECT_EQ(count, 1);
    // Closed and consistently oriented: each directed edge has its reverse exactly once.
    EXPECT_EQ(directed.count({edge.second, edge.first}), 1u);
  }
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    EXPECT_NEAR((mesh.vertices[v] - c).norm(), r, 0.005f);
    EXPECT_GT(mesh.normals[v].dot((mesh.vertices[v] - c).normalized()), 0.98f);
  }
  // Triangle winding agrees with the outward normals.
  int outward = 0;
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3f n = (mesh.vertices[f[1]] - mesh.vertices[f[0]])
                                  .cross(mesh.vertices[f[2]] - mesh.vertices[f[0]]);
    outward += n.dot(mesh.vertices[f[0]] - c) > 0;
  }
  EXPECT_EQ(outward, static_cast<int>(mesh.faces.size()));
}

// A smooth path through the corner room: up to ~1 cm and ~0.6 deg per frame.
Rigid3d PathPose(int i) {
  const double s = i / 30.0;
  const Eigen::Vector3d t(0.15 * std::sin(1.3 * s), -0.05 * std::sin(2.1 * s), 0.1 * (1 - std::cos(0.9 * s)));
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(0.12 * std::sin(1.1 * s), Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(0.06 * std::sin(1.7 * s), Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
  return Rigid3d(R, t);
}

TEST(Pipeline, NoiseFreeSequenceTracksWithinOneMillimetre) {
  const testing::AnalyticScene scene = testing::CornerRoom();
  FusionOptions opt;
  opt.tracking.base_level = 0;  // 320x240 input: ICP at full resolution
  opt.volume.size_m = 2.56f;
  opt.volume.resolution = 256;
  opt.integration.truncation_m = 0.03f;
  opt.depth.undistort = false;
  Pipeline pipeline(opt);
  const Rigid3d world0 = PathPose(0);
  double worst_mm = 0, worst_deg = 0;
  for (int i = 0; i < 40; ++i) {
    const Rigid3d gt = PathPose(i);
    const FrameResult r = pipeline.process(MakeFrame(scene.RenderDepth(kK, gt), kK, i));
    ASSERT_EQ(r.tracking.state, TrackingState::kTracked) << "frame " << i << ": " << r.tracking.reason;
    const Rigid3d expected = world0.inverse() * gt;  // world = first camera
    worst_mm = std::max(worst_mm, ff::testing::TranslationErrorMm(expected, r.tracking.world_from_cam));
    worst_deg = std::max(worst_deg, ff::testing::RotationErrorDeg(expected, r.tracking.world_from_cam));
  }
  EXPECT_LT(worst_mm, 1.0);
  EXPECT_LT(worst_deg, 0.1);
}

TEST(Pipeline, ForeignFrameIsLostWithoutCorruptingTheModelAndTrackingRecovers) {
  const testing::AnalyticScene scene = testing::CornerRoom();
  testing::AnalyticScene other;  // a different place: a tilted wall and two balls
  other.planes.push_back({Eigen::Vector3d(0.3, 0.2, -1).normalized(), -1.1});
  other.spheres.push_back({Eigen::Vector3d(-0.2, 0.1, 0.8), 0.1});
  other.spheres.push_back({Eigen::Vector3d(0.25, -0.15, 0.9), 0.08});
  FusionOptions opt;
  opt.tracking.base_level = 0;
  opt.depth.undistort = false;
  Pipeline pipeline(opt);
  for (int i = 0; i < 10; ++i)
    ASSERT_EQ(pipeline.process(MakeFrame(scene.RenderDepth(kK, PathPose(i)), kK, i)).tracking.state,
              TrackingState::kTracked);
  const std::vector<uint32_t> before(pipeline.volume().data(),
                                     pipeline.volume().data() + pipeline.volume().num_voxels());
  const Rigid3d pose_before = pipeline.world_from_cam();
  for (int i = 10; i < 13; ++i) {
    const FrameResult r = pipeline.process(MakeFrame(other.RenderDepth(kK, Rigid3d()), kK, i));
    EXPECT_EQ(r.tracking.state, TrackingState::kLost) << "frame " << i;
    EXPECT_FALSE(r.integrated);
    EXPECT_FALSE(r.tracking.reason.empty());
    FF_EXPECT_POSE_NEAR(pose_before, r.tracking.world_from_cam, 1e-9, 1e-9);
  }
  // An empty frame (all depth invalid, e.g. a covered sensor) is lost too, not a crash.
  EXPECT_EQ(pipeline.process(MakeFrame(Image<float>(kK.width, kK.height, 0.0f), kK, 13)).tracking.state,
            TrackingState::kLost);
  // NaN depth is treated as invalid.
  Image<float> nan_depth = scene.RenderDepth(kK, PathPose(10));
  for (int x = 0; x < kK.width; ++x) nan_depth(x, 100) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_TRUE(std::equal(before.begin(), before.end(), pipeline.volume().data()));
  const FrameResult back = pipeline.process(MakeFrame(nan_depth, kK, 14));
  EXPECT_EQ(back.tracking.state, TrackingState::kTracked) << back.tracking.reason;
  // Default voxels are 11.7 mm: recovery lands within a fraction of one.
  FF_EXPECT_POSE_NEAR(PathPose(0).inverse() * PathPose(10), back.tracking.world_from_cam, 0.2, 5.0);
  for (int i = 11; i < 16; ++i) {
    const FrameResult r = pipeline.process(MakeFrame(scene.RenderDepth(kK, PathPose(i)), kK, 15 + i));
    EXPECT_EQ(r.tracking.state, TrackingState::kTracked);
  }
}

TEST(Pipeline, FusedColourReachesTheMesh) {
  // The corner room with paint: everything left of x = 0 red, right of it blue, seen from three
  // poses; the back wall's vertex colours follow the paint.
  const testing::AnalyticScene scene = testing::CornerRoom();
  FusionOptions opt;
  opt.integration.integrate_color = true;
  opt.tracking.base_level = 0;
  opt.depth.undistort = false;
  Pipeline pipeline(opt);
  for (int i = 0; i < 3; ++i) {
    const Rigid3d pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.01 * i, 0, 0));
    Frame f = MakeFrame(scene.RenderDepth(kK, pose), kK, i);
    f.color.resize(kK.width, kK.height);
    for (int y = 0; y < kK.height; ++y)
      for (int x = 0; x < kK.width; ++x) {
        const Eigen::Vector3f p = kK.unproject(x, y, f.depth(x, y)).cast<float>() +
                                  pose.translation().cast<float>();
        f.color(x, y) = p.x() < 0 ? Rgb8{200, 20, 20} : Rgb8{20, 20, 200};
      }
    ASSERT_EQ(pipeline.process(f).tracking.state, TrackingState::kTracked);
  }
  const Mesh mesh = pipeline.ExtractMesh();
  ASSERT_EQ(mesh.colors.size(), mesh.vertices.size());
  int checked = 0;
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    const float x = mesh.vertices[v].x();
    if (std::abs(mesh.vertices[v].z() - 2.2f) > 0.02f) continue;  // the back wall only
    if (std::abs(x) < 0.03f || std::abs(mesh.vertices[v].y()) > 0.3f || std::abs(x) > 0.5f) continue;
    const Rgb8 c = mesh.colors[v];
    if (x < 0) {
      EXPECT_GT(c.r, 150);
      EXPECT_LT(c.b, 60);
    } else {
      EXPECT_GT(c.b, 150);
      EXPECT_LT(c.r, 60);
    }
    ++checked;
  }
  EXPECT_GT(checked, 100);
}

TEST(Pipeline, WrongDepthSizeIsAClearError) {
  Pipeline pipeline;
  Frame f = MakeFrame(Image<float>(100, 80, 1.0f), kK, 0);
  EXPECT_THROW(pipeline.process(f), Error);
}

TEST(Options, CheckRejectsNonsense) {
  FusionOptions o;
  EXPECT_NO_THROW(o.Check());
  o.volume.resolution = 100;
  EXPECT_THROW(o.Check(), Error);
  o = FusionOptions();
  o.integration.truncation_m = 0.001f;  // under two voxels
  EXPECT_THROW(o.Check(), Error);
  o = FusionOptions();
  o.tracking.iterations = {0, 0, 0};
  EXPECT_THROW(o.Check(), Error);
}

TEST(MarchingCubes, MeshWrittenAsPlyReadsBack) {
  const Mesh mesh = ExtractMesh(SphereVolume(Eigen::Vector3f(0, 0, 1), 0.2f, 0.03f));
  const std::string path = ff::testing::ScratchDir("fusion_ply") + "/sphere.ply";
  WritePly(path, mesh);
  const Mesh back = ReadPly(path);
  ASSERT_EQ(back.vertices.size(), mesh.vertices.size());
  ASSERT_EQ(back.faces.size(), mesh.faces.size());
  ASSERT_EQ(back.normals.size(), mesh.normals.size());
  Eigen::Vector3f lo, hi, blo, bhi;
  ASSERT_TRUE(mesh.Bounds(lo, hi));
  ASSERT_TRUE(back.Bounds(blo, bhi));
  EXPECT_LT((lo - blo).norm() + (hi - bhi).norm(), 1e-6f);
  EXPECT_NEAR(hi.z() - lo.z(), 0.4f, 0.01f);  // the sphere's diameter
}

TEST(Options, JsonRoundTripAndUnknownKeys) {
  FusionOptions o;
  o.volume.resolution = 128;
  o.tracking.iterations = {6, 3, 2};
  o.integration.truncation_m = 0.04f;
  const FusionOptions back = FusionOptionsFromJson(ToJson(o), "test");
  EXPECT_EQ(back.volume.resolution, 128);
  EXPECT_EQ(back.tracking.iterations[2], 2);
  EXPECT_FLOAT_EQ(back.integration.truncation_m, 0.04f);
  EXPECT_EQ(ToJson(back), ToJson(o));
  nlohmann::json typo = ToJson(o);
  typo["volume"]["resolutoin"] = 64;
  EXPECT_THROW(FusionOptionsFromJson(typo, "typo.json"), Error);
  nlohmann::json bad = ToJson(o);
  bad["volume"]["resolution"] = 100;  // not a multiple of 8: Check() rejects it
  EXPECT_THROW(FusionOptionsFromJson(bad, "bad.json"), Error);
}

}  // namespace
}  // namespace ff::fusion
