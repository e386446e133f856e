#include "ff/core/intrinsics.h"

#include <gtest/gtest.h>

#include "ff/core/error.h"

namespace ff {
namespace {

TEST(Intrinsics, ProjectUnprojectRoundTrip) {
  const Intrinsics k(517.3, 516.5, 318.6, 255.3, 640, 480);
  for (float z : {0.5f, 1.0f, 4.0f}) {
    for (float u : {0.0f, 100.5f, 639.0f}) {
      const Eigen::Vector3f p = k.unproject(u, 200.0f, z);
      EXPECT_FLOAT_EQ(p.z(), z);
      const Eigen::Vector2f uv = k.project(p);
      EXPECT_NEAR(uv.x(), u, 1e-3);
      EXPECT_NEAR(uv.y(), 200.0f, 1e-3);
    }
  }
}

TEST(Intrinsics, PyramidLevelKeepsPixelCentres) {
  const Intrinsics k(500, 500, 319.5, 239.5, 640, 480);
  const Intrinsics k1 = k.level(1);
  EXPECT_EQ(k1.width, 320);
  EXPECT_EQ(k1.height, 240);
  EXPECT_DOUBLE_EQ(k1.fx, 250);
  EXPECT_DOUBLE_EQ(k1.cx, 159.5);  // the optical axis stays at the image centre
  const Intrinsics k2 = k.level(2);
  EXPECT_EQ(k2.width, 160);
  // A 3D point projects to the block that covers its level-0 pixel.
  const Eigen::Vector3f p(0.3f, -0.1f, 2.0f);
  const Eigen::Vector2f uv0 = k.project(p), uv2 = k2.project(p);
  EXPECT_NEAR((uv0.x() + 0.5f) / 4 - 0.5f, uv2.x(), 1e-4);
  EXPECT_NEAR((uv0.y() + 0.5f) / 4 - 0.5f, uv2.y(), 1e-4);
}

TEST(Intrinsics, DistortUndistortRoundTrip) {
  Intrinsics k(517.3, 516.5, 318.6, 255.3, 640, 480);
  k.distortion = {0.2624, -0.9531, -0.0054, 0.0026, 1.1633};
  for (double x : {-0.5, -0.1, 0.0, 0.2, 0.55})
    for (double y : {-0.4, 0.0, 0.3}) {
      const Eigen::Vector2d xy(x, y);
      EXPECT_LT((k.Undistort(k.Distort(xy)) - xy).norm(), 1e-6) << x << "," << y;
    }
}

TEST(Intrinsics, UndistortMapsIdentityWithoutDistortion) {
  const Intrinsics k(300, 300, 31.5, 23.5, 64, 48);
  Image<float> mx, my;
  k.UndistortMaps(mx, my);
  EXPECT_FLOAT_EQ(mx(10, 20), 10.0f);
  EXPECT_FLOAT_EQ(my(10, 20), 20.0f);
}

TEST(Intrinsics, CheckRejectsNonsense) {
  EXPECT_THROW(Intrinsics(0, 500, 320, 240, 640, 480).Check(), Error);
  EXPECT_THROW(Intrinsics(500, 500, 320, 240, 0, 480).Check(), Error);
  EXPECT_NO_THROW(Intrinsics(500, 500, 320, 240, 640, 480).Check());
}

}  // namespace
}  // namespace ff
