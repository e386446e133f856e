#include "ff/core/depth_processing.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace ff {
namespace {

const Intrinsics kK(100, 100, 31.5, 23.5, 64, 48);

// Depth of the plane n . x = d seen through kK.
Image<float> PlaneDepth(const Eigen::Vector3f& n, float d) {
  Image<float> depth(kK.width, kK.height);
  for (int y = 0; y < kK.height; ++y)
    for (int x = 0; x < kK.width; ++x) {
      const Eigen::Vector3f ray = kK.unproject(x, y, 1.0f);
      depth(x, y) = d / n.dot(ray);
    }
  return depth;
}

TEST(DepthProcessing, VertexAndNormalMapsOfAPlane) {
  const Eigen::Vector3f n = Eigen::Vector3f(0.2f, -0.3f, 1.0f).normalized();
  const Image<float> depth = PlaneDepth(n, 1.5f);
  VertexMap v(kK.width, kK.height);
  NormalMap nm(kK.width, kK.height);
  ComputeVertexMap(depth, kK, v);
  ComputeNormalMap(v, nm);
  EXPECT_NEAR(n.dot(v(10, 10)), 1.5f, 1e-5);
  for (int y = 1; y < kK.height - 1; ++y)
    for (int x = 1; x < kK.width - 1; ++x) EXPECT_NEAR(nm(x, y).dot(-n), 1.0f, 1e-4);
  EXPECT_EQ(nm(0, 5).norm(), 0.0f);  // border has no central difference
}

TEST(DepthProcessing, NormalsVanishAtDepthJumpsAndHoles) {
  Image<float> depth(16, 16, 1.0f);
  for (int y = 0; y < 16; ++y)
    for (int x = 8; x < 16; ++x) depth(x, y) = 2.0f;
  depth(4, 4) = 0.0f;
  VertexMap v(16, 16);
  NormalMap nm(16, 16);
  ComputeVertexMap(depth, kK, v);
  ComputeNormalMap(v, nm);
  EXPECT_EQ(nm(7, 5).norm(), 0.0f);
  EXPECT_EQ(nm(8, 5).norm(), 0.0f);
  EXPECT_EQ(nm(4, 5).norm(), 0.0f);
  EXPECT_EQ(v(4, 4).z(), 0.0f);
  EXPECT_NEAR(nm(3, 10).norm(), 1.0f, 1e-5);
}

TEST(DepthProcessing, WorldFrameNormalMapIsTheRotatedCameraFrameOne) {
  // A plane with a step (a depth jump) and a hole, seen from a camera at `t` rotated by R: the
  // world-frame overload (depth for the jumps, the camera centre for the facing) gives the
  // camera-frame normals rotated into the world, and zeros in the same places.
  Image<float> depth = PlaneDepth(Eigen::Vector3f(0.2f, -0.3f, 1.0f).normalized(), 1.5f);
  for (int y = 0; y < kK.height; ++y)
    for (int x = kK.width / 2; x < kK.width; ++x) depth(x, y) += 0.3f;
  depth(12, 9) = 0.0f;
  VertexMap cam(kK.width, kK.height), world(kK.width, kK.height);
  NormalMap n_cam(kK.width, kK.height), n_world(kK.width, kK.height);
  ComputeVertexMap(depth, kK, cam);
  ComputeNormalMap(cam, n_cam, 0.05f);
  const Eigen::Matrix3f R = Eigen::AngleAxisf(0.7f, Eigen::Vector3f(1, 2, 3).normalized()).toRotationMatrix();
  // The camera 3 m in front of the world origin, which lies behind the plane (1.5 m away): facing
  // the origin instead of the camera would flip every normal.
  const Eigen::Vector3f t = R * Eigen::Vector3f(0.1f, -0.2f, -3.0f);
  for (int y = 0; y < kK.height; ++y)
    for (int x = 0; x < kK.width; ++x) world(x, y) = depth(x, y) > 0 ? Eigen::Vector3f(R * cam(x, y) + t) : Eigen::Vector3f::Zero();
  ComputeNormalMap(world, depth, t, n_world, 0.05f);
  int zeros = 0;
  for (int y = 0; y < kK.height; ++y)
    for (int x = 0; x < kK.width; ++x) {
      if (n_cam(x, y).isZero()) {
        ++zeros;
        EXPECT_TRUE(n_world(x, y).isZero()) << x << "," << y;
      } else {
        EXPECT_LT((n_world(x, y) - R * n_cam(x, y)).norm(), 1e-4f) << x << "," << y;
      }
    }
  EXPECT_GT(zeros, 2 * (kK.width + kK.height));  // border, the step's two columns, the hole
}

TEST(DepthProcessing, BilateralSmoothsNoiseButKeepsEdges) {
  std::mt19937 rng(3);
  std::normal_distribution<float> noise(0.0f, 0.005f);
  Image<float> depth(64, 48), clean(64, 48);
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x) {
      clean(x, y) = x < 32 ? 1.0f : 1.5f;
      depth(x, y) = clean(x, y) + noise(rng);
    }
  depth(10, 10) = 0.0f;
  Image<float> out(64, 48);
  BilateralFilterDepth(depth, out, BilateralOptions{});
  double err_in = 0, err_out = 0;
  for (int y = 4; y < 44; ++y)
    for (int x = 4; x < 60; ++x) {
      if (x == 10 && y == 10) continue;
      err_in += std::abs(depth(x, y) - clean(x, y));
      err_out += std::abs(out(x, y) - clean(x, y));
    }
  EXPECT_LT(err_out, 0.5 * err_in);
  EXPECT_NEAR(out(31, 20), 1.0f, 0.01f);  // no bleeding across the 0.5 m edge
  EXPECT_NEAR(out(32, 20), 1.5f, 0.01f);
  EXPECT_EQ(out(10, 10), 0.0f);           // holes stay holes
}

TEST(DepthProcessing, BilateralEqualsThePerPixelFilter) {
  // The vectorised rows against the filter written out per pixel (same spatial weights and
  // range table), on a map with edges, holes, rows of holes and a width that is not a multiple
  // of eight, for several radii.
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0.0f, 0.01f);
  std::uniform_int_distribution<int> hole(0, 9);
  const int w = 77, h = 23;
  Image<float> depth(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      depth(x, y) = (x < 40 ? 1.0f : 1.06f) + 0.004f * y + noise(rng);
      if (hole(rng) == 0 || y == 7 || (x >= 50 && x < 60)) depth(x, y) = 0.0f;
    }
  for (int radius : {0, 1, 3, 5}) {
    BilateralOptions o;
    o.radius_px = radius;
    Image<float> out(w, h);
    BilateralFilterDepth(depth, out, o);
    const int side = 2 * radius + 1;
    const float range_max = 3.0f * o.sigma_depth_m;
    const float bin_scale = 255 / range_max;
    float max_err = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const float c = depth(x, y);
        float expected = 0;
        if (c > 0) {
          float sum = 0, wsum = 0;
          for (int yy = std::max(0, y - radius); yy <= std::min(h - 1, y + radius); ++yy)
            for (int xx = std::max(0, x - radius); xx <= std::min(w - 1, x + radius); ++xx) {
              const float d = depth(xx, yy), diff = std::abs(d - c);
              if (!(d > 0) || diff >= range_max) continue;
              const int dx = xx - x, dy = yy - y;
              const float spatial = std::exp(-(dx * dx + dy * dy) /
                                             (2 * o.sigma_space_px * o.sigma_space_px));
              const float r = static_cast<int>(diff * bin_scale) / bin_scale;
              const float range = std::exp(-r * r / (2 * o.sigma_depth_m * o.sigma_depth_m));
              sum += spatial * range * d;
              wsum += spatial * range;
            }
          expected = sum / wsum;
        }
        if (c > 0) {
          max_err = std::max(max_err, std::abs(out(x, y) - expected));
        } else {
          EXPECT_EQ(out(x, y), 0.0f) << x << "," << y;  // holes stay holes
        }
      }
    EXPECT_LT(max_err, 1e-5f) << "radius " << radius << " (window " << side << ")";
  }
}

TEST(DepthProcessing, DownsampleDoesNotAverageAcrossEdges) {
  Image<float> depth(4, 2);
  const float vals[8] = {1.0f, 1.02f, 3.0f, 0.0f, 1.0f, 2.0f, 3.0f, 3.0f};
  for (int i = 0; i < 8; ++i) depth(i % 4, i / 4) = vals[i];
  Image<float> half;
  DownsampleDepth(depth, half, 0.1f);
  ASSERT_EQ(half.width(), 2);
  EXPECT_NEAR(half(0, 0), (1.0f + 1.02f + 1.0f) / 3, 1e-6);  // 2.0 is across an edge
  EXPECT_NEAR(half(1, 0), 3.0f, 1e-6);                        // the hole does not count
}

}  // namespace
}  // namespace ff
