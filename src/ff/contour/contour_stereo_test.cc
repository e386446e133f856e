// Contour stereo by dynamic programming: known disparities of synthetic contours are recovered
// (sub-pixel), two objects at different disparities on the same scanlines, occlusions, the
// bounding-box height constraint and the disparity range.
#include "ff/contour/contour_stereo.h"

#include <cmath>
#include <cstdint>

#include <gtest/gtest.h>

#include "ff/core/error.h"

namespace ff::contour {
namespace {

// Anti-aliased filled ellipses (8 x 8 samples per pixel) of value 230 on 10.
struct Blob {
  float cx, cy, rx, ry;
};
Image<uint8_t> Render(int w, int h, const std::vector<Blob>& blobs) {
  Image<uint8_t> img(w, h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      int in = 0;
      for (int sy = 0; sy < 8; ++sy) {
        for (int sx = 0; sx < 8; ++sx) {
          const float u = x - 0.4375f + 0.125f * sx, v = y - 0.4375f + 0.125f * sy;
          bool inside = false;
          for (const Blob& b : blobs) {
            const float a = (u - b.cx) / b.rx, c = (v - b.cy) / b.ry;
            inside = inside || a * a + c * c <= 1;
          }
          in += inside;
        }
      }
      img(x, y) = static_cast<uint8_t>(std::lround(10 + 220 * in / 64.0));
    }
  }
  return img;
}

TEST(ContourStereo, RecoversKnownSubpixelDisparities) {
  // Two blobs on the same scanlines at disparities 17.35 and 41.8 px.
  const std::vector<Blob> left = {{60, 60, 22, 35}, {170, 55, 30, 25}};
  const std::vector<Blob> right = {{60 - 17.35f, 60, 22, 35}, {170 - 41.8f, 55, 30, 25}};
  TraceOptions t;
  t.threshold = 120;
  std::vector<Contour> cl, cr;
  TraceContours(Render(240, 120, left), ImageView<const uint8_t>(), t, cl);
  TraceContours(Render(240, 120, right), ImageView<const uint8_t>(), t, cr);
  ASSERT_EQ(cl.size(), 2u);
  ASSERT_EQ(cr.size(), 2u);
  ContourStereoOptions o;
  ContourStereoScratch scratch;
  ContourDisparities d;
  MatchContours(cl, cr, 120, o, scratch, d);
  EXPECT_GT(d.matched, 150);
  for (size_t c = 0; c < cl.size(); ++c) {
    const float expected = cl[c].centroid.x() < 120 ? 17.35f : 41.8f;
    int n = 0, n_steep = 0;
    double sum_err = 0;
    for (int i = 0; i < cl[c].size(); ++i) {
      if (std::isnan(d.disparity[c][i])) continue;
      ++n;
      // Near the top and bottom the crossings are shallow and the linear interpolation across a
      // curved anti-aliased edge is biased; where the edge is steep the error is a fraction of
      // a pixel, and it averages out along the contour.
      const bool steep = std::abs(cl[c].normals[i].x()) > 0.5f;
      EXPECT_NEAR(d.disparity[c][i], expected, steep ? 0.25f : 0.6f) << c << " " << i;
      if (steep) {
        sum_err += d.disparity[c][i] - expected;
        ++n_steep;
      }
    }
    EXPECT_GT(n, 60);
    EXPECT_LT(std::abs(sum_err / n_steep), 0.05);
  }
}

TEST(ContourStereo, RowsSplitInTwoGiveTheSameDisparities) {
  const std::vector<Blob> left = {{60, 60, 22, 35}, {170, 55, 30, 25}, {120, 100, 15, 12}};
  const std::vector<Blob> right = {
      {60 - 17.35f, 60, 22, 35}, {170 - 41.8f, 55, 30, 25}, {120 - 9.5f, 100, 15, 12}};
  TraceOptions t;
  t.threshold = 120;
  std::vector<Contour> cl, cr;
  TraceContours(Render(240, 120, left), ImageView<const uint8_t>(), t, cl);
  TraceContours(Render(240, 120, right), ImageView<const uint8_t>(), t, cr);
  ContourStereoOptions o;
  ContourStereoScratch whole_scratch, buckets, dp[2];
  ContourDisparities whole, split;
  MatchContours(cl, cr, 120, o, whole_scratch, whole);
  BucketCrossings(cr, 1, 120, o, buckets);  // either view first
  BucketCrossings(cl, 0, 120, o, buckets);
  ResetDisparities(cl, split);
  const int y = BalancedRowSplit(buckets);
  EXPECT_GT(y, 20);
  EXPECT_LT(y, 100);
  // The halves' DP work (sum of |P| |Q| per row) differs by at most one row's.
  int64_t work[2] = {0, 0}, largest = 0;
  for (int r = 0; r < 120; ++r) {
    const int64_t w = static_cast<int64_t>(buckets.row_start_l[r + 1] - buckets.row_start_l[r]) *
                      (buckets.row_start_r[r + 1] - buckets.row_start_r[r]);
    work[r >= y] += w;
    largest = std::max(largest, w);
  }
  EXPECT_LE(std::abs(work[0] - work[1]), largest);
  split.matched = MatchRows(buckets, y, 120, o, dp[1], split);
  split.matched += MatchRows(buckets, 0, y, o, dp[0], split);
  EXPECT_EQ(split.matched, whole.matched);
  ASSERT_EQ(split.disparity.size(), whole.disparity.size());
  for (size_t c = 0; c < cl.size(); ++c) {
    for (int i = 0; i < cl[c].size(); ++i) {
      const float a = whole.disparity[c][i], b = split.disparity[c][i];
      EXPECT_TRUE((std::isnan(a) && std::isnan(b)) || a == b) << c << " " << i;
    }
  }
  EXPECT_THROW(MatchRows(buckets, 0, 121, o, dp[0], split), Error);
  EXPECT_THROW(BucketCrossings(cl, 2, 120, o, buckets), Error);
  ContourStereoScratch half;
  BucketCrossings(cl, 0, 120, o, half);
  EXPECT_THROW(MatchRows(half, 0, 10, o, dp[0], split), Error);  // right view not bucketed
}

ContourStereoScratch::Entry E(float x, float nx, int bbox = 40) {
  return {x, nx, std::sqrt(1 - nx * nx), 0.f, 0, 0, bbox, false};
}

TEST(ContourStereo, ScanlineOcclusionAndOrdering) {
  ContourStereoOptions o;
  o.centroid_weight = 0;
  ContourStereoScratch s;
  // Left: edges of two objects (left edge n = -1, right edge n = +1, then again); right: only
  // the second object is visible (the first is occluded / out of view).
  const ContourStereoScratch::Entry P[] = {E(20, -1), E(40, 1), E(80, -1), E(110, 1)};
  const ContourStereoScratch::Entry Q[] = {E(70, -1), E(100, 1)};
  int match[4];
  const float cost = MatchScanline(P, 4, Q, 2, o, s, match);
  EXPECT_EQ(match[0], -1);
  EXPECT_EQ(match[1], -1);
  EXPECT_EQ(match[2], 0);
  EXPECT_EQ(match[3], 1);
  EXPECT_NEAR(cost, 2 * o.lambda_occlusion, 1e-5);  // two occlusions, two perfect matches
  // Opposite normals never pair up: a left edge against a right edge is worse than occlusion.
  const ContourStereoScratch::Entry P2[] = {E(50, -1)};
  const ContourStereoScratch::Entry Q2[] = {E(40, 1)};
  MatchScanline(P2, 1, Q2, 1, o, s, match);
  EXPECT_EQ(match[0], -1);
}

TEST(ContourStereo, BoundingBoxHeightAndDisparityRange) {
  ContourStereoOptions o;
  ContourStereoScratch s;
  int match[1];
  const ContourStereoScratch::Entry P[] = {E(50, -1, 40)};
  const ContourStereoScratch::Entry Q_tall[] = {E(40, -1, 40 + o.max_bbox_height_diff_px + 1)};
  MatchScanline(P, 1, Q_tall, 1, o, s, match);
  EXPECT_EQ(match[0], -1);
  const ContourStereoScratch::Entry Q_ok[] = {E(40, -1, 40 + o.max_bbox_height_diff_px)};
  MatchScanline(P, 1, Q_ok, 1, o, s, match);
  EXPECT_EQ(match[0], 0);
  const ContourStereoScratch::Entry Q_neg[] = {E(55, -1, 40)};  // negative disparity
  MatchScanline(P, 1, Q_neg, 1, o, s, match);
  EXPECT_EQ(match[0], -1);
  o.max_disparity_px = 5;
  MatchScanline(P, 1, Q_ok, 1, o, s, match);  // d = 10 > 5
  EXPECT_EQ(match[0], -1);
}

TEST(ContourStereo, RejectsBadOptions) {
  ContourStereoOptions o;
  o.lambda_occlusion = 0;
  EXPECT_THROW(o.Check(), Error);
  o = ContourStereoOptions{};
  o.min_disparity_px = 10;
  o.max_disparity_px = 5;
  EXPECT_THROW(o.Check(), Error);
  o = ContourStereoOptions{};
  o.normal_weight = std::nanf("");
  EXPECT_THROW(o.Check(), Error);
}

}  // namespace
}  // namespace ff::contour
