// Each post-processing rule of 3.3.4 on its own, then all four together.
#include "ff/contour/postprocess.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "ff/core/error.h"

namespace ff::contour {
namespace {

const float kNaN = std::nanf("");

TEST(PostProcess, InvalidatesPointsWhereTheContourRunsAlongTheScanline) {
  Contour c;
  const float angles_deg[] = {0, 45, 80, 84.5f, 85.5f, 90, 93, 180};  // 93 deg: 87 deg to the line
  for (float a : angles_deg) {
    const float r = a * static_cast<float>(M_PI) / 180;
    c.pixels.emplace_back(0, 0);
    c.points.emplace_back(0, 0);
    c.normals.emplace_back(std::cos(r), std::sin(r));  // angle of the normal to the scanline
    c.crossing.push_back(1);
  }
  std::vector<float> depth(c.size(), 0.5f);
  InvalidateAlongScanline(c, 85, depth);
  const bool invalid[] = {false, false, false, false, true, true, true, false};
  for (int i = 0; i < c.size(); ++i) EXPECT_EQ(std::isnan(depth[i]), invalid[i]) << angles_deg[i];
  std::vector<float> wrong(3, 0.5f);
  EXPECT_THROW(InvalidateAlongScanline(c, 85, wrong), Error);
}

TEST(PostProcess, InvalidatesOutliersAgainstContourNeighbours) {
  std::vector<float> depth(40, 0.400f);
  depth[10] = 0.4035f;  // 3.5 mm off: outlier
  depth[20] = 0.4025f;  // 2.5 mm off: kept
  depth[30] = kNaN;     // neighbours skip invalid points
  depth[31] = 0.39f;    // 10 mm off, next to a gap: still an outlier
  InvalidateOutliers(0.003f, 3, depth);
  EXPECT_TRUE(std::isnan(depth[10]));
  EXPECT_FLOAT_EQ(depth[20], 0.4025f);
  EXPECT_TRUE(std::isnan(depth[31]));
  EXPECT_FLOAT_EQ(depth[9], 0.4f);
  EXPECT_FLOAT_EQ(depth[11], 0.4f);
  EXPECT_FLOAT_EQ(depth[0], 0.4f);  // wraps around the closed contour
}

TEST(PostProcess, OutlierRuleMatchesTheMedianOfTheNeighbours) {
  // Against a direct reading of rule 2 (the upper median of the k valid neighbours on each
  // side, wrapping around), on random depths with gaps, for short contours and several k.
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0.395f, 0.405f);
  std::bernoulli_distribution gap(0.2);
  for (const int n : {3, 5, 9, 40, 301}) {
    for (const int k : {1, 2, 3, 5}) {
      std::vector<float> depth(n);
      for (float& d : depth) d = gap(rng) ? kNaN : u(rng);
      std::vector<int> valid;
      for (int i = 0; i < n; ++i) {
        if (!std::isnan(depth[i])) valid.push_back(i);
      }
      std::vector<float> expected = depth;
      const int nv = static_cast<int>(valid.size());
      if (nv >= 2) {
        const int kk = std::min(k, std::max(1, (nv - 1) / 2));
        for (int a = 0; a < nv; ++a) {
          std::vector<float> near;
          for (int s = 1; s <= kk; ++s) {
            near.push_back(depth[valid[((a - s) % nv + nv) % nv]]);
            near.push_back(depth[valid[(a + s) % nv]]);
          }
          std::sort(near.begin(), near.end());
          if (std::abs(depth[valid[a]] - near[near.size() / 2]) > 0.003f) {
            expected[valid[a]] = kNaN;
          }
        }
      }
      InvalidateOutliers(0.003f, k, depth);
      EXPECT_THROW(InvalidateOutliers(0.003f, 0, depth), Error);
      EXPECT_THROW(InvalidateOutliers(0.003f, 33, depth), Error);
      for (int i = 0; i < n; ++i) {
        if (std::isnan(expected[i])) {
          EXPECT_TRUE(std::isnan(depth[i])) << n << " " << k << " " << i;
        } else {
          EXPECT_EQ(depth[i], expected[i]) << n << " " << k << " " << i;
        }
      }
    }
  }
}

TEST(PostProcess, SlidingMeanAlongTheContour) {
  // Alternating depths average out; a linear ramp (away from the wrap) is unchanged; invalid
  // points stay invalid and do not count.
  std::vector<float> zigzag(100);
  for (int i = 0; i < 100; ++i) zigzag[i] = i % 2 ? 0.402f : 0.398f;
  SmoothAlongContour(25, zigzag);
  for (float v : zigzag) EXPECT_NEAR(v, 0.4f, 0.002f / 25 + 1e-6f);
  std::vector<float> ramp(200);
  for (int i = 0; i < 200; ++i) ramp[i] = 0.3f + 0.001f * i;
  ramp[100] = kNaN;
  SmoothAlongContour(25, ramp);
  for (int i = 13; i < 187; ++i) {
    if (i == 100) {
      EXPECT_TRUE(std::isnan(ramp[i]));
    } else if (std::abs(i - 100) > 12) {
      EXPECT_NEAR(ramp[i], 0.3f + 0.001f * i, 1e-5f) << i;
    }
  }
  // Brute force comparison with the window mean on random data.
  std::vector<float> r(60), ref(60);
  for (int i = 0; i < 60; ++i) r[i] = (i * 37 % 11) * 0.01f + (i % 7 == 0 ? kNaN : 0.f);
  for (int i = 0; i < 60; ++i) {
    double s = 0;
    int n = 0;
    for (int k = -12; k <= 12; ++k) {
      const float v = r[(i + k + 60) % 60];
      if (!std::isnan(v)) s += v, ++n;
    }
    ref[i] = std::isnan(r[i]) ? kNaN : static_cast<float>(s / n);
  }
  SmoothAlongContour(25, r);
  for (int i = 0; i < 60; ++i) {
    if (std::isnan(ref[i])) {
      EXPECT_TRUE(std::isnan(r[i]));
    } else {
      EXPECT_NEAR(r[i], ref[i], 1e-5f) << i;
    }
  }
}

TEST(PostProcess, FillsGapsByLinearInterpolationAlongTheContour) {
  std::vector<float> d = {0.4f, kNaN, kNaN, kNaN, 0.5f, 0.5f, kNaN, kNaN};
  ASSERT_TRUE(FillGaps(d));
  EXPECT_FLOAT_EQ(d[1], 0.425f);
  EXPECT_FLOAT_EQ(d[2], 0.45f);
  EXPECT_FLOAT_EQ(d[3], 0.475f);
  // The gap that wraps around: 0.5 at 5, then 6, 7, then 0.4 at index 0 (8).
  EXPECT_NEAR(d[6], 0.5f - 0.1f / 3, 1e-6f);
  EXPECT_NEAR(d[7], 0.5f - 0.2f / 3, 1e-6f);
  std::vector<float> none(5, kNaN);
  EXPECT_FALSE(FillGaps(none));
  EXPECT_TRUE(std::isnan(none[0]));
}

TEST(PostProcess, AllRulesTogether) {
  // A circle contour with depth 0.4 m: noisy, one outlier, near-horizontal points invalid.
  Contour c;
  const int n = 200;
  std::vector<float> depth(n);
  for (int i = 0; i < n; ++i) {
    const float a = 2 * static_cast<float>(M_PI) * i / n;
    c.pixels.emplace_back(0, 0);
    c.points.emplace_back(0, 0);
    c.normals.emplace_back(std::cos(a), std::sin(a));
    c.crossing.push_back(1);
    depth[i] = 0.4f + ((i * 7919) % 13 - 6) * 1e-4f;
  }
  depth[40] = 0.42f;
  PostProcessOptions o;
  // The depths before the smoothing are those of the two invalidation rules alone.
  std::vector<float> expected = depth, before;
  InvalidateAlongScanline(c, o.max_normal_angle_deg, expected);
  InvalidateOutliers(o.max_outlier_m, o.outlier_neighbours, expected);
  PostProcessContourDepth(c, o, depth, &before);
  ASSERT_EQ(before.size(), expected.size());
  EXPECT_TRUE(std::isnan(before[40]));  // the outlier
  for (int i = 0; i < n; ++i) {
    if (std::isnan(expected[i])) {
      EXPECT_TRUE(std::isnan(before[i])) << i;
    } else {
      EXPECT_EQ(before[i], expected[i]) << i;
    }
  }
  for (int i = 0; i < n; ++i) {
    ASSERT_FALSE(std::isnan(depth[i])) << i;
    EXPECT_NEAR(depth[i], 0.4f, 3e-4f) << i;
  }
  o.smooth_window = 24;
  EXPECT_THROW(PostProcessContourDepth(c, o, depth), Error);
}

}  // namespace
}  // namespace ff::contour
