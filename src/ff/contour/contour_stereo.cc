#include "ff/contour/contour_stereo.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

#include "ff/core/error.h"

namespace ff::contour {
namespace {

using Entry = ContourStereoScratch::Entry;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
enum Move : unsigned char { kMatch = 0, kSkipLeft = 1, kSkipRight = 2 };

// Buckets the usable crossings of `contours` by scanline, sorted by x within each row.
void Bucket(const std::vector<Contour>& contours, int height, float min_abs_nx,
            std::vector<int>& row_start, std::vector<Entry>& entries, std::vector<int>& fill) {
  row_start.assign(height + 1, 0);
  for (const Contour& c : contours) {
    for (int i = 0; i < c.size(); ++i) {
      const int y = c.pixels[i].y();
      if (c.crossing[i] && std::abs(c.normals[i].x()) > min_abs_nx && y >= 0 && y < height) {
        ++row_start[y + 1];
      }
    }
  }
  for (int y = 0; y < height; ++y) row_start[y + 1] += row_start[y];
  entries.resize(row_start[height]);
  fill.assign(row_start.begin(), row_start.end() - 1);
  for (int ci = 0; ci < static_cast<int>(contours.size()); ++ci) {
    const Contour& c = contours[ci];
    for (int i = 0; i < c.size(); ++i) {
      const int y = c.pixels[i].y();
      if (!(c.crossing[i] && std::abs(c.normals[i].x()) > min_abs_nx && y >= 0 && y < height))
        continue;
      entries[fill[y]++] = Entry{c.points[i].x(),
                                 c.normals[i].x(),
                                 c.normals[i].y(),
                                 c.points[i].x() - c.centroid.x(),
                                 ci,
                                 i,
                                 c.bbox_height(),
                                 c.hole};
    }
  }
  for (int y = 0; y < height; ++y) {
    std::sort(entries.begin() + row_start[y], entries.begin() + row_start[y + 1],
              [](const Entry& a, const Entry& b) { return a.x < b.x; });
  }
}

}  // namespace

void ContourStereoOptions::Check() const {
  FF_CHECK(std::isfinite(lambda_occlusion) && lambda_occlusion > 0,
           "ContourStereoOptions: lambda_occlusion must be > 0");
  FF_CHECK(std::isfinite(normal_weight) && normal_weight >= 0 && std::isfinite(centroid_weight) &&
               centroid_weight >= 0 && std::isfinite(smooth_weight) && smooth_weight >= 0 &&
               std::isfinite(smooth_cap) && smooth_cap >= 0,
           "ContourStereoOptions: weights must be finite and >= 0");
  FF_CHECK(max_bbox_height_diff_px >= 0,
           "ContourStereoOptions: max_bbox_height_diff_px must be >= 0");
  FF_CHECK(std::isfinite(min_disparity_px) && std::isfinite(max_disparity_px) &&
               min_disparity_px < max_disparity_px,
           "ContourStereoOptions: need min_disparity_px < max_disparity_px");
  FF_CHECK(max_normal_angle_deg > 0 && max_normal_angle_deg <= 90,
           "ContourStereoOptions: max_normal_angle_deg must be in (0, 90]");
}

float MatchScanline(const Entry* P, int np, const Entry* Q, int nq, const ContourStereoOptions& o,
                    ContourStereoScratch& s, int* match) {
  const int W = nq + 1;
  const size_t n = static_cast<size_t>(np + 1) * W;
  if (s.cost.size() < n) {
    s.cost.resize(n);
    s.last_disparity.resize(n);
    s.move.resize(n);
  }
  float* C = s.cost.data();
  float* last = s.last_disparity.data();
  unsigned char* M = s.move.data();
  const float lambda = o.lambda_occlusion;
  // Boundary conditions of Eq. 3.1: a prefix against the empty list is all occlusions.
  C[0] = 0;
  last[0] = kNaN;
  M[0] = kMatch;
  for (int j = 1; j <= nq; ++j) {
    C[j] = j * lambda;
    last[j] = kNaN;
    M[j] = kSkipRight;
  }
  for (int i = 1; i <= np; ++i) {
    float* Ci = C + static_cast<size_t>(i) * W;
    const float* Cp = Ci - W;
    float* Li = last + static_cast<size_t>(i) * W;
    const float* Lp = Li - W;
    unsigned char* Mi = M + static_cast<size_t>(i) * W;
    Ci[0] = i * lambda;
    Li[0] = kNaN;
    Mi[0] = kSkipLeft;
    const Entry& p = P[i - 1];
    for (int j = 1; j <= nq; ++j) {
      float best = Cp[j] + lambda;  // P(i) occluded in the right view
      unsigned char mv = kSkipLeft;
      float ld = Lp[j];
      const float skip_right = Ci[j - 1] + lambda;  // Q(j) occluded in the left view
      if (skip_right < best) {
        best = skip_right;
        mv = kSkipRight;
        ld = Li[j - 1];
      }
      const Entry& q = Q[j - 1];
      const float d = p.x - q.x;
      if (d >= o.min_disparity_px && d <= o.max_disparity_px && p.hole == q.hole &&
          std::abs(p.bbox_height - q.bbox_height) <= o.max_bbox_height_diff_px) {
        const float ex = p.nx - q.nx, ey = p.ny - q.ny;  // unit normals: no overflow
        const float dn = std::sqrt(ex * ex + ey * ey);   // Eq. 3.2
        const float cm = o.normal_weight * dn + o.centroid_weight * std::abs(p.dist_c - q.dist_c);
        const float prev = Lp[j - 1];
        const float cs = std::isnan(prev) ? 0.f
                                          : std::min(o.smooth_weight * std::abs(d - prev),
                                                     o.smooth_cap);  // Eq. 3.3
        const float c3 = Cp[j - 1] + cm + cs;
        if (c3 < best) {
          best = c3;
          mv = kMatch;
          ld = d;
        }
      }
      Ci[j] = best;
      Mi[j] = mv;
      Li[j] = ld;
    }
  }
  // Backtracking (3.3.3) from (|P|, |Q|) to the origin.
  for (int i = 0; i < np; ++i) match[i] = -1;
  int i = np, j = nq;
  while (i > 0 && j > 0) {
    const unsigned char mv = M[static_cast<size_t>(i) * W + j];
    if (mv == kMatch) {
      match[i - 1] = j - 1;
      --i;
      --j;
    } else if (mv == kSkipLeft) {
      --i;
    } else {
      --j;
    }
  }
  return C[static_cast<size_t>(np) * W + nq];
}

void BucketCrossings(const std::vector<Contour>& contours, int view, int height,
                     const ContourStereoOptions& options, ContourStereoScratch& buckets) {
  options.Check();
  FF_CHECK(height > 0, "MatchContours: height must be positive");
  FF_CHECK(view == 0 || view == 1, "BucketCrossings: view must be 0 (left) or 1 (right)");
  const float min_abs_nx = static_cast<float>(
      std::cos(static_cast<double>(options.max_normal_angle_deg) * M_PI / 180.0));
  if (view == 0) {
    Bucket(contours, height, min_abs_nx, buckets.row_start_l, buckets.entries_l, buckets.fill_l);
  } else {
    Bucket(contours, height, min_abs_nx, buckets.row_start_r, buckets.entries_r, buckets.fill_r);
  }
}

void ResetDisparities(const std::vector<Contour>& left, ContourDisparities& out) {
  out.disparity.resize(left.size());
  for (size_t c = 0; c < left.size(); ++c) out.disparity[c].assign(left[c].size(), kNaN);
  out.matched = 0;
}

int MatchRows(const ContourStereoScratch& b, int y0, int y1, const ContourStereoOptions& options,
              ContourStereoScratch& dp, ContourDisparities& out) {
  const int height = static_cast<int>(b.row_start_l.size()) - 1;
  FF_CHECK(height > 0 && static_cast<int>(b.row_start_r.size()) == height + 1,
           "MatchRows: both views must be bucketed for the same height");
  FF_CHECK(0 <= y0 && y0 <= y1 && y1 <= height, "MatchRows: rows [", y0, ", ", y1,
           ") outside [0, ", height, ")");
  int matched = 0;
  std::vector<int>& match = dp.match;
  for (int y = y0; y < y1; ++y) {
    const int l0 = b.row_start_l[y], nl = b.row_start_l[y + 1] - l0;
    const int r0 = b.row_start_r[y], nr = b.row_start_r[y + 1] - r0;
    if (nl == 0 || nr == 0) continue;
    match.resize(nl);
    MatchScanline(b.entries_l.data() + l0, nl, b.entries_r.data() + r0, nr, options, dp,
                  match.data());
    for (int i = 0; i < nl; ++i) {
      if (match[i] < 0) continue;
      const Entry& p = b.entries_l[l0 + i];
      const Entry& q = b.entries_r[r0 + match[i]];
      out.disparity[p.contour][p.point] = p.x - q.x;
      ++matched;
    }
  }
  return matched;
}

int BalancedRowSplit(const ContourStereoScratch& b) {
  const int height = static_cast<int>(b.row_start_l.size()) - 1;
  FF_CHECK(height > 0 && static_cast<int>(b.row_start_r.size()) == height + 1,
           "BalancedRowSplit: both views must be bucketed for the same height");
  auto work = [&](int y) {
    return static_cast<int64_t>(b.row_start_l[y + 1] - b.row_start_l[y]) *
           (b.row_start_r[y + 1] - b.row_start_r[y]);
  };
  int64_t total = 0;
  for (int y = 0; y < height; ++y) total += work(y);
  int64_t sum = 0;
  int y = 0;
  while (y < height && 2 * sum < total) sum += work(y++);
  // Row y - 1 goes to the half that it unbalances less: the halves differ by at most its work.
  if (y > 0 && 2 * sum - total > total - 2 * (sum - work(y - 1))) --y;
  return y;
}

void MatchContours(const std::vector<Contour>& left, const std::vector<Contour>& right, int height,
                   const ContourStereoOptions& options, ContourStereoScratch& s,
                   ContourDisparities& out) {
  BucketCrossings(left, 0, height, options, s);
  BucketCrossings(right, 1, height, options, s);
  ResetDisparities(left, out);
  out.matched = MatchRows(s, 0, height, options, s, out);
}

}  // namespace ff::contour
