#include "ff/contour/postprocess.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "ff/core/error.h"

namespace ff::contour {
namespace {
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
}  // namespace

void PostProcessOptions::Check() const {
  FF_CHECK(max_normal_angle_deg > 0 && max_normal_angle_deg <= 90,
           "PostProcessOptions: max_normal_angle_deg must be in (0, 90]");
  FF_CHECK(std::isfinite(max_outlier_m) && max_outlier_m > 0,
           "PostProcessOptions: max_outlier_m must be > 0");
  FF_CHECK(outlier_neighbours >= 1 && outlier_neighbours <= 32,
           "PostProcessOptions: outlier_neighbours must be in 1..32");
  FF_CHECK(smooth_window >= 1 && smooth_window % 2 == 1 && smooth_window <= 1001,
           "PostProcessOptions: smooth_window must be odd, 1..1001");
}

void InvalidateAlongScanline(const Contour& contour, float max_angle_deg,
                             std::vector<float>& depth) {
  FF_CHECK(static_cast<int>(depth.size()) == contour.size(),
           "InvalidateAlongScanline: ", depth.size(), " depths for ", contour.size(), " points");
  const float min_abs_nx = static_cast<float>(std::cos(max_angle_deg * M_PI / 180.0));
  for (int i = 0; i < contour.size(); ++i) {
    if (std::abs(contour.normals[i].x()) <= min_abs_nx) depth[i] = kNaN;
  }
}

void InvalidateOutliers(float max_diff_m, int neighbours, std::vector<float>& depth) {
  FF_CHECK(neighbours >= 1 && neighbours <= 32, "InvalidateOutliers: neighbours must be in 1..32");
  const int n = static_cast<int>(depth.size());
  // Per-thread buffers: no allocation per contour once they have grown.
  thread_local std::vector<int> valid;
  thread_local std::vector<float> keep;
  valid.clear();
  for (int i = 0; i < n; ++i) {
    if (!std::isnan(depth[i])) valid.push_back(i);
  }
  const int nv = static_cast<int>(valid.size());
  if (nv < 2) return;
  const int k = std::min(neighbours, (nv - 1) / 2 > 0 ? (nv - 1) / 2 : 1);
  keep.resize(nv);
  float near[64];  // 2 k <= 64 (PostProcessOptions::Check: outlier_neighbours <= 32)
  for (int a = 0; a < nv; ++a) {
    int m = 0;
    for (int s = 1; s <= k; ++s) {
      int before = a - s, after = a + s;
      if (before < 0) before += nv * ((-before + nv - 1) / nv);
      if (after >= nv) after %= nv;
      near[m++] = depth[valid[before]];
      near[m++] = depth[valid[after]];
    }
    // The upper median (element m / 2 in sorted order): 6 values (the default 3 + 3) by a
    // branch-free sorting network, more by insertion sort.
    if (m == 6) {
      auto cx = [&](int i, int j) {
        const float lo = std::min(near[i], near[j]), hi = std::max(near[i], near[j]);
        near[i] = lo, near[j] = hi;
      };
      cx(0, 5), cx(1, 3), cx(2, 4), cx(1, 2), cx(3, 4), cx(0, 3);
      cx(2, 5), cx(0, 1), cx(2, 3), cx(4, 5), cx(1, 2), cx(3, 4);
    } else {
      for (int i = 1; i < m; ++i) {
        const float v = near[i];
        int j = i - 1;
        for (; j >= 0 && near[j] > v; --j) near[j + 1] = near[j];
        near[j + 1] = v;
      }
    }
    keep[a] = std::abs(depth[valid[a]] - near[m / 2]) <= max_diff_m ? depth[valid[a]] : kNaN;
  }
  for (int a = 0; a < nv; ++a) depth[valid[a]] = keep[a];
}

void SmoothAlongContour(int window, std::vector<float>& depth) {
  const int n = static_cast<int>(depth.size());
  if (n == 0 || window <= 1) return;
  const int h = std::min(window / 2, (n - 1) / 2);
  // Running sum and count of valid depths over [i - h, i + h] (indices wrap): one add and one
  // subtract per point.
  auto at = [&](int i) { return depth[((i % n) + n) % n]; };
  double sum = 0;
  int count = 0;
  for (int i = -h; i <= h; ++i) {
    const float v = at(i);
    if (!std::isnan(v)) {
      sum += v;
      ++count;
    }
  }
  thread_local std::vector<float> out;  // per-thread: no allocation per contour
  out.resize(n);
  for (int i = 0; i < n; ++i) {
    out[i] = std::isnan(depth[i]) || count == 0 ? kNaN : static_cast<float>(sum / count);
    const float add = at(i + h + 1), sub = at(i - h);
    if (!std::isnan(add)) {
      sum += add;
      ++count;
    }
    if (!std::isnan(sub)) {
      sum -= sub;
      --count;
    }
  }
  std::copy(out.begin(), out.end(), depth.begin());
}

bool FillGaps(std::vector<float>& depth) {
  const int n = static_cast<int>(depth.size());
  int first = -1;
  for (int i = 0; i < n && first < 0; ++i) {
    if (!std::isnan(depth[i])) first = i;
  }
  if (first < 0) return false;
  // Walk once around the contour from the first valid point, interpolating each gap between
  // the valid points that bound it.
  int prev = first;
  for (int step = 1; step <= n; ++step) {
    const int i = (first + step) % n;
    if (std::isnan(depth[i])) continue;
    const int gap = (i - prev + n) % n;  // n when i == prev (a single valid point)
    const int len = gap == 0 ? n : gap;
    for (int s = 1; s < len; ++s) {
      const float t = static_cast<float>(s) / len;
      depth[(prev + s) % n] = (1 - t) * depth[prev] + t * depth[i];
    }
    prev = i;
  }
  return true;
}

void PostProcessContourDepth(const Contour& contour, const PostProcessOptions& options,
                             std::vector<float>& depth, std::vector<float>* before_smoothing) {
  options.Check();
  InvalidateAlongScanline(contour, options.max_normal_angle_deg, depth);
  InvalidateOutliers(options.max_outlier_m, options.outlier_neighbours, depth);
  if (before_smoothing) *before_smoothing = depth;
  SmoothAlongContour(options.smooth_window, depth);
  if (options.fill) FillGaps(depth);
}

}  // namespace ff::contour
