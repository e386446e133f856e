#include "ff/digits/image_steps.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <utility>

#include <opencv2/imgproc.hpp>

#include "ff/core/error.h"
#include "ff/core/image_cv.h"

namespace ff::digits {
namespace {

// Full-resolution pixel centre of downsampled pixel i.
inline double FullFromSmall(double i, int factor) { return (i + 0.5) * factor - 0.5; }
inline float SmallFromFull(double x, int factor) { return static_cast<float>((x + 0.5) / factor - 0.5); }

// Projects a camera-frame point into the distorted image, full resolution.
Eigen::Vector2d ProjectDistorted(const Intrinsics& K, const Eigen::Vector3d& p) {
  const Eigen::Vector2d d = K.Distort(Eigen::Vector2d(p.x() / p.z(), p.y() / p.z()));
  return {K.fx * d.x() + K.cx, K.fy * d.y() + K.cy};
}

}  // namespace

void SegmentationOptions::Check() const {
  FF_CHECK(factor >= 1 && factor <= 16, "segmentation: factor must be in [1, 16], got ", factor);
  FF_CHECK(hand_threshold_dn > 0, "segmentation: hand_threshold_dn must be > 0");
  FF_CHECK(min_valley_depth_px >= 0 && valley_match_px > 0, "segmentation: bad valley settings");
  FF_CHECK(seam_window_px >= 1 && seam_bend_cost >= 0, "segmentation: bad seam settings");
}

void LaserOptions::Check() const {
  FF_CHECK(threshold_dn >= 1 && threshold_dn <= 255, "laser: threshold_dn must be in [1, 255], got ", threshold_dn);
  FF_CHECK(min_pixels >= 1 && max_pixels >= min_pixels, "laser: need 1 <= min_pixels <= max_pixels");
  FF_CHECK(max_height_px >= 1 && max_height_thumb_px >= 1 && max_range_m > 0, "laser: bad blob shape / range limits");
  FF_CHECK(fan_bin_rad > 0 && fan_bin_rad <= 0.1, "laser: fan_bin_rad must be in (0, 0.1] rad, got ", fan_bin_rad);
}

void FingertipOptions::Check() const {
  FF_CHECK(fingertip_radius_m > 0, "fingertips: fingertip_radius_m must be > 0");
  FF_CHECK(min_radius_px >= 1 && max_radius_px >= min_radius_px && max_radius_px <= 16,
           "fingertips: need 1 <= min_radius_px <= max_radius_px <= 16");
  FF_CHECK(min_facing >= 0 && min_facing < 1 && max_score > 0, "fingertips: bad min_facing / max_score");
  FF_CHECK(min_end_width_px >= 1 && check_max_score > 0 && follow_half_width_px >= 1,
           "fingertips: bad min_end_width_px / check_max_score / follow_half_width_px");
  FF_CHECK(occlusion_width_ratio == 0 || (occlusion_width_ratio > 1 && std::isfinite(occlusion_width_ratio)),
           "fingertips: occlusion_width_ratio must be 0 (off) or > 1, got ", occlusion_width_ratio);
  FF_CHECK(occlusion_min_extra_px >= 0 && occlusion_run_rel >= 0 && occlusion_run_rel < 1,
           "fingertips: need occlusion_min_extra_px >= 0 and 0 <= occlusion_run_rel < 1");
}

int BrightRunWidth(const Image<float>& image, int x, int y, float threshold, int half_width) {
  if (y < 0 || y >= image.height() || image.width() == 0) return 0;
  const float* m = image.row(y);
  const int w = image.width();
  int c = -1;
  for (int d = 0; d <= half_width && c < 0; ++d) {
    if (x - d >= 0 && x - d < w && m[x - d] > threshold) c = x - d;
    else if (x + d >= 0 && x + d < w && m[x + d] > threshold) c = x + d;
  }
  if (c < 0) return 0;
  int lo = c, hi = c;
  while (lo > 0 && m[lo - 1] > threshold) --lo;
  while (hi + 1 < w && m[hi + 1] > threshold) ++hi;
  return hi - lo + 1;
}

namespace {

// o[i] = max(a[i] - b[i], 0) for n bytes (vectorises to a saturating subtract).
inline void SubtractSaturated(const uint8_t* a, const uint8_t* b, uint8_t* o, int n) {
  for (int i = 0; i < n; ++i) o[i] = static_cast<uint8_t>(std::max(a[i], b[i]) - b[i]);
}

// Columns per pass of the box filter: the column sums of one block of `factor` rows live on the
// stack (factor <= 16, so at most 1024 of them).
constexpr int kBoxChunk = 64;  // output columns

// out[x] = the mean of the factor x factor box whose column sums start at col[x * factor].
inline void BoxRow(const uint16_t* col, int n, int factor, float inv, float* out) {
  if (factor == 4) {
    for (int x = 0; x < n; ++x)
      out[x] = static_cast<float>(col[4 * x] + col[4 * x + 1] + col[4 * x + 2] + col[4 * x + 3]) * inv;
    return;
  }
  for (int x = 0; x < n; ++x) {
    int s = 0;
    for (int dx = 0; dx < factor; ++dx) s += col[x * factor + dx];
    out[x] = static_cast<float>(s) * inv;
  }
}

void CheckCycle(const Image<uint8_t>& ambient, const Image<uint8_t>& laser, const Image<uint8_t>& led) {
  FF_CHECK(!ambient.empty() && ambient.width() == laser.width() && ambient.height() == laser.height() &&
               ambient.width() == led.width() && ambient.height() == led.height(),
           "digits: the three frames of a cycle must have the same non-empty size, got ", ambient.width(), "x",
           ambient.height(), ", ", laser.width(), "x", laser.height(), ", ", led.width(), "x", led.height());
}

void CheckFactor(const Image<uint8_t>& led, int factor) {
  FF_CHECK(factor >= 1 && factor <= 16 && led.width() % factor == 0 && led.height() % factor == 0, "digits: image ",
           led.width(), "x", led.height(), " not divisible by the downsampling factor ", factor, " (1 .. 16)");
}

}  // namespace

void SubtractAmbient(const Image<uint8_t>& ambient, const Image<uint8_t>& laser, const Image<uint8_t>& led,
                     Image<uint8_t>& laser_out, Image<uint8_t>& led_out) {
  CheckCycle(ambient, laser, led);
  laser_out.resize(ambient.width(), ambient.height());
  led_out.resize(ambient.width(), ambient.height());
  const int w = ambient.width();
  for (int y = 0; y < ambient.height(); ++y) {
    SubtractSaturated(laser.row(y), ambient.row(y), laser_out.row(y), w);
    SubtractSaturated(led.row(y), ambient.row(y), led_out.row(y), w);
  }
}

namespace {

// Output row y of the box average by `factor`: the block of `factor` source rows summed per
// column (16-bit: at most 16 x 16 x 255), kBoxChunk output columns at a time, then the boxes.
void BoxBlockRow(const Image<uint8_t>& src, int y, int factor, float* out_row) {
  const int w = src.width() / factor;
  const float inv = 1.f / static_cast<float>(factor * factor);
  uint16_t col[kBoxChunk * 16];
  for (int x0 = 0; x0 < w; x0 += kBoxChunk) {
    const int n = std::min(kBoxChunk, w - x0), nf = n * factor;
    for (int dy = 0; dy < factor; ++dy) {
      const uint8_t* r = src.row(y * factor + dy) + x0 * factor;
      if (dy == 0)
        for (int i = 0; i < nf; ++i) col[i] = r[i];
      else
        for (int i = 0; i < nf; ++i) col[i] = static_cast<uint16_t>(col[i] + r[i]);
    }
    BoxRow(col, n, factor, inv, out_row + x0);
  }
}

}  // namespace

void DownsampleLed(const Image<uint8_t>& led, int factor, Image<float>& out) {
  CheckFactor(led, factor);
  const int w = led.width() / factor, h = led.height() / factor;
  out.resize(w, h);
  for (int y = 0; y < h; ++y) BoxBlockRow(led, y, factor, out.row(y));
}

void SubtractAmbientDownsample(const Image<uint8_t>& ambient, const Image<uint8_t>& laser, const Image<uint8_t>& led,
                               int factor, Image<uint8_t>& laser_out, Image<uint8_t>& led_out,
                               Image<float>& led_small) {
  CheckCycle(ambient, laser, led);
  CheckFactor(led, factor);
  const int W = ambient.width();
  laser_out.resize(W, ambient.height());
  led_out.resize(W, ambient.height());
  const int w = W / factor, h = ambient.height() / factor;
  led_small.resize(w, h);
  for (int y = 0; y < h; ++y) {
    // One block of `factor` rows: both subtractions row by row (still in cache), then the
    // boxes of the LED rows.
    for (int dy = 0; dy < factor; ++dy) {
      const int yy = y * factor + dy;
      SubtractSaturated(laser.row(yy), ambient.row(yy), laser_out.row(yy), W);
      SubtractSaturated(led.row(yy), ambient.row(yy), led_out.row(yy), W);
    }
    BoxBlockRow(led_out, y, factor, led_small.row(y));
  }
}

std::vector<Valley> FindValleys(const Image<float>& led_small, const SegmentationOptions& options,
                                Image<uint8_t>& mask) {
  const int w = led_small.width(), h = led_small.height();
  mask.resize(w, h);
  for (int y = 0; y < h; ++y) {
    const float* r = led_small.row(y);
    uint8_t* m = mask.row(y);
    for (int x = 0; x < w; ++x) m[x] = r[x] > options.hand_threshold_dn ? 255 : 0;
  }
  std::vector<Valley> valleys;
  cv::Mat m = ToMat(mask).clone();
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(m, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
  if (contours.empty()) return valleys;
  const auto largest = std::max_element(contours.begin(), contours.end(), [](const auto& a, const auto& b) {
    return cv::contourArea(a) < cv::contourArea(b);
  });
  const std::vector<cv::Point>& c = *largest;
  if (c.size() < 8) return valleys;
  std::vector<int> hull;
  cv::convexHull(c, hull, false, false);
  if (hull.size() < 3) return valleys;
  // convexityDefects needs the hull indices monotonic along the contour.
  std::sort(hull.begin(), hull.end());
  std::vector<cv::Vec4i> defects;
  try {
    cv::convexityDefects(c, hull, defects);
  } catch (const cv::Exception&) {
    return valleys;  // self-intersecting contour: no valleys this frame
  }
  // A hull edge can span several valleys (a short finger between two long ones lies below the
  // hull): walk the contour under each edge and keep every local maximum of the depth below the
  // edge that is separated from its neighbours by a rise of at least `drop` (a fingertip).
  const int nc = static_cast<int>(c.size());
  const double drop = std::max(options.min_valley_depth_px, 1.0);
  std::vector<double> dep;
  std::vector<int> maxima, minima;
  for (const cv::Vec4i& d : defects) {
    if (d[3] / 256.0 < options.min_valley_depth_px) continue;
    const Eigen::Vector2d a(c[d[0]].x, c[d[0]].y), b(c[d[1]].x, c[d[1]].y);
    const Eigen::Vector2d ab = b - a;
    const double len = ab.norm();
    if (len < 1e-6) continue;
    const int span = (d[1] - d[0] + nc) % nc;
    auto at = [&](int i) { return c[(d[0] + i) % nc]; };
    dep.resize(span + 1);
    for (int i = 0; i <= span; ++i) {
      const cv::Point p = at(i);
      dep[i] = std::abs(ab.x() * (p.y - a.y()) - ab.y() * (p.x - a.x())) / len;
    }
    // Hysteresis peak picking: alternate maxima and minima that differ by at least `drop`.
    maxima.clear();
    minima.clear();
    bool rising = true;
    double cur = dep[0];
    int arg = 0;
    for (int i = 1; i <= span; ++i) {
      if (rising) {
        if (dep[i] > cur) {
          cur = dep[i];
          arg = i;
        } else if (dep[i] < cur - drop) {
          maxima.push_back(arg);
          rising = false;
          cur = dep[i];
          arg = i;
        }
      } else {
        if (dep[i] < cur) {
          cur = dep[i];
          arg = i;
        } else if (dep[i] > cur + drop) {
          minima.push_back(arg);
          rising = true;
          cur = dep[i];
          arg = i;
        }
      }
    }
    if (rising && cur >= options.min_valley_depth_px) maxima.push_back(arg);
    for (std::size_t mi = 0; mi < maxima.size(); ++mi) {
      const int k = maxima[mi];
      if (dep[k] < options.min_valley_depth_px) continue;
      const cv::Point f = at(k);
      if (f.y >= h - 2 || f.x <= 1 || f.x >= w - 2) continue;  // frame borders are not valleys
      // A valley between two digits opens toward the fingertips: the contour rises on both sides.
      const int lo = mi == 0 ? 0 : minima[mi - 1], hi = mi < minima.size() ? minima[mi] : span;
      int min_before = f.y, min_after = f.y;
      for (int i = lo; i <= k; ++i) min_before = std::min(min_before, at(i).y);
      for (int i = k; i <= hi; ++i) min_after = std::min(min_after, at(i).y);
      if (min_before > f.y - drop || min_after > f.y - drop) continue;
      valleys.push_back({Eigen::Vector2i(f.x, f.y), dep[k]});
    }
  }
  return valleys;
}

SeamPrior PredictSeams(const std::array<FingerModel, kNumDigits>& models, const Intrinsics& K, int factor) {
  // Each digit at rest as an image segment from its pivot to its fingertip.
  std::array<Eigen::Vector2d, kNumDigits> base, tip;
  for (int f = 0; f < kNumDigits; ++f) {
    const FingerModel& m = models[f];
    const double b = f == sim::kThumb ? kThumbFkAbductionRad : 0.0;
    base[f] = ProjectDistorted(K, m.pivot);
    tip[f] = ProjectDistorted(K, m.TipAt(0, b).cast<double>());
  }
  std::array<int, kNumDigits> order;
  for (int f = 0; f < kNumDigits; ++f) order[f] = f;
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    return base[a].x() + tip[a].x() < base[b].x() + tip[b].x();
  });
  SeamPrior prior;
  prior.region_digit = order;
  for (int s = 0; s < kNumSeams; ++s) {
    const int l = order[s], r = order[s + 1];
    const Eigen::Vector2d p0 = 0.5 * (base[l] + base[r]), p1 = 0.5 * (tip[l] + tip[r]);
    const double x0 = SmallFromFull(p0.x(), factor), y0 = SmallFromFull(p0.y(), factor);
    const double x1 = SmallFromFull(p1.x(), factor), y1 = SmallFromFull(p1.y(), factor);
    const double slope = std::abs(y1 - y0) > 1e-3 ? (x1 - x0) / (y1 - y0) : 0.0;
    prior.line[s] = Eigen::Vector3d(x0, y0, std::clamp(slope, -2.0, 2.0));
  }
  return prior;
}

void CarveSeams(const Image<float>& img, const std::vector<Valley>& valleys, const SeamPrior& prior,
                const SegmentationOptions& options, SeamScratch& sc, Seams& seams) {
  const int w = img.width(), h = img.height();
  // 1-D horizontal Sobel: [-1 0 1] across, smoothed [1 2 1] down.
  Image<float>& sobel = sc.sobel;
  sobel.resize(w, h);
  double mean = 0;
  for (int y = 0; y < h; ++y) {
    const float* a = img.row(std::max(y - 1, 0));
    const float* b = img.row(y);
    const float* c = img.row(std::min(y + 1, h - 1));
    float* o = sobel.row(y);
    o[0] = o[w - 1] = 0;
    for (int x = 1; x < w - 1; ++x)
      o[x] = std::abs((a[x + 1] - a[x - 1]) + 2 * (b[x + 1] - b[x - 1]) + (c[x + 1] - c[x - 1]));
    // Four partial sums per row. On the pipeline's images (box means of a power-of-two factor:
    // multiples of 1 / factor^2, far below 2^53 in sum) every partial sum is exact, so the mean
    // does not depend on the order.
    double s4[4] = {0, 0, 0, 0};
    int x = 1;
    for (; x + 4 <= w - 1; x += 4)
      for (int k = 0; k < 4; ++k) s4[k] += o[x + k];
    for (; x < w - 1; ++x) s4[0] += o[x];
    mean += (s4[0] + s4[1]) + (s4[2] + s4[3]);
  }
  mean = std::max(mean / (static_cast<double>(w) * h), 1e-3);
  const float inv_mean = static_cast<float>(1.0 / mean);
  // Match valleys to the predicted gaps (greedy by distance, one valley per gap).
  std::array<int, kNumSeams> match;
  match.fill(-1);
  std::vector<SeamScratch::Pair>& pairs = sc.pairs;
  pairs.clear();
  for (int s = 0; s < kNumSeams; ++s)
    for (int v = 0; v < static_cast<int>(valleys.size()); ++v) {
      const Eigen::Vector3d& L = prior.line[s];
      const double xp = L.x() + L.z() * (valleys[v].point.y() - L.y());
      const double d = std::abs(valleys[v].point.x() - xp);
      if (d < options.valley_match_px) pairs.push_back({d, s, v});
    }
  std::sort(pairs.begin(), pairs.end(),
            [](const SeamScratch::Pair& a, const SeamScratch::Pair& b) { return a.dist < b.dist; });
  sc.used.assign(valleys.size(), 0);
  for (const SeamScratch::Pair& p : pairs)
    if (match[p.seam] < 0 && !sc.used[p.valley]) {
      match[p.seam] = p.valley;
      sc.used[p.valley] = 1;
    }
  seams.rows = h;
  seams.x.assign(static_cast<std::size_t>(kNumSeams) * h, 0.f);
  const int W = options.seam_window_px, K = 2 * W + 1;
  // acc rows are padded by kPad inf cells on both sides: a step from outside the previous row's
  // window reads inf, which never wins (the same as skipping it).
  constexpr int kPad = 4;
  const int KP = K + 2 * kPad;
  const float inf = std::numeric_limits<float>::infinity();
  sc.cost.resize(static_cast<std::size_t>(h) * K);
  sc.acc.assign(static_cast<std::size_t>(h) * KP, inf);
  sc.from.resize(static_cast<std::size_t>(h) * K);
  sc.center.resize(h);
  float* cost = sc.cost.data();
  int8_t* from = sc.from.data();
  int* center = sc.center.data();
  auto acc_row = [&](int y) { return sc.acc.data() + static_cast<std::size_t>(y) * KP + kPad; };
  const float bend = options.seam_bend_cost;
  for (int s = 0; s < kNumSeams; ++s) {
    const Eigen::Vector3d& L = prior.line[s];
    int ys;
    double xs;
    if (match[s] >= 0) {
      ys = valleys[match[s]].point.y();
      xs = valleys[match[s]].point.x();
    } else {
      ys = std::clamp(static_cast<int>(std::lround(L.y())), 0, h - 1);
      xs = L.x();
    }
    seams.from_valley[s] = match[s] >= 0;
    for (int y = 0; y < h; ++y) center[y] = static_cast<int>(std::lround(xs + L.z() * (y - ys)));
    for (int y = 0; y < h; ++y)
      for (int k = 0; k < K; ++k) {
        const int x = center[y] + k - W;
        const float dev = static_cast<float>(k - W) / static_cast<float>(W);
        cost[y * K + k] = (x < 1 || x >= w - 1) ? 1e6f : -sobel(x, y) * inv_mean + 0.5f * dev * dev;
      }
    // DP away from the start row in both directions: each step moves at most one column.
    for (int dir : {1, -1}) {
      const int y_end = dir > 0 ? h - 1 : 0;
      float* a0 = acc_row(ys);
      for (int k = 0; k < K; ++k) a0[k] = k == W ? 0.f : inf;
      for (int y = ys + dir; dir > 0 ? y <= y_end : y >= y_end; y += dir) {
        const int yp = y - dir;
        const float* ap = acc_row(yp);
        float* ay = acc_row(y);
        const float* cy = cost + static_cast<std::ptrdiff_t>(y) * K;
        int8_t* fy = from + static_cast<std::ptrdiff_t>(y) * K;
        // Column k of row y continues column k + shift + dx of row yp (dx = -1, 0, 1; ties: the
        // first in that order).
        const int shift = center[y] - center[yp];
        if (std::abs(shift) + 1 <= kPad) {
          for (int k = 0; k < K; ++k) {
            const float* q = ap + k + shift;
            const float vm = q[-1] + bend, v0 = q[0] + 0.f, vp = q[1] + bend;
            float best = inf;
            int8_t arg = 0;
            if (vm < best) {
              best = vm;
              arg = -1;
            }
            if (v0 < best) {
              best = v0;
              arg = 0;
            }
            if (vp < best) {
              best = vp;
              arg = 1;
            }
            ay[k] = best + cy[k];
            fy[k] = arg;
          }
        } else {
          for (int k = 0; k < K; ++k) {
            float best = inf;
            int8_t arg = 0;
            for (int dx = -1; dx <= 1; ++dx) {
              const int kp = k + shift + dx;
              if (kp < 0 || kp >= K) continue;
              const float v = ap[kp] + (dx != 0 ? bend : 0.f);
              if (v < best) {
                best = v;
                arg = static_cast<int8_t>(dx);
              }
            }
            ay[k] = best + cy[k];
            fy[k] = arg;
          }
        }
      }
      // Backtrack from the cheapest end.
      int k = W;
      if (ys != y_end) {
        float best = inf;
        const float* ae = acc_row(y_end);
        for (int kk = 0; kk < K; ++kk)
          if (ae[kk] < best) {
            best = ae[kk];
            k = kk;
          }
      }
      for (int y = y_end; dir > 0 ? y >= ys : y <= ys; y -= dir) {
        const int x = center[y] + k - W;
        seams.x[static_cast<std::size_t>(s) * h + y] = static_cast<float>(x);
        if (y == ys) break;
        const int xp = x + from[y * K + k];
        k = std::clamp(xp - (center[y - dir] - W), 0, K - 1);
      }
    }
  }
  // Keep the seams ordered left to right.
  for (int s = 1; s < kNumSeams; ++s)
    for (int y = 0; y < h; ++y) {
      float& x = seams.x[static_cast<std::size_t>(s) * h + y];
      x = std::max(x, seams.x[static_cast<std::size_t>(s - 1) * h + y] + 0.5f);
    }
}

Eigen::Vector2d UndistortPixel(const Intrinsics& K, const Eigen::Vector2d& px) {
  const Eigen::Vector2d xy = K.Undistort(Eigen::Vector2d((px.x() - K.cx) / K.fx, (px.y() - K.cy) / K.fy));
  return {K.fx * xy.x() + K.cx, K.fy * xy.y() + K.cy};
}

void DetectLaserPoints(const Image<uint8_t>& laser, const Seams& seams, const SeamPrior& prior, int factor,
                       const Intrinsics& K, const Plane& plane, const Eigen::Vector3d& laser_origin,
                       const std::array<FingerModel, kNumDigits>* models, const LaserOptions& options,
                       LaserScratch& sc, std::array<LaserPoint, kNumDigits>& out) {
  for (auto& p : out) p = LaserPoint();
  const int w = laser.width(), h = laser.height();
  const std::array<double, 11> rays_key = {static_cast<double>(w), static_cast<double>(h), K.fx, K.fy, K.cx, K.cy,
                                           K.distortion.k1, K.distortion.k2, K.distortion.p1, K.distortion.p2,
                                           K.distortion.k3};
  bool rays_changed = false;
  if (sc.rays.width() != w || sc.rays.height() != h || sc.rays_key != rays_key) {
    sc.rays.resize(w, h);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        sc.rays(x, y) = K.Undistort(Eigen::Vector2d((x - K.cx) / K.fx, (y - K.cy) / K.fy)).cast<float>();
    sc.rays_key = rays_key;
    rays_changed = true;
  }
  const Eigen::Vector3f nf = plane.normal.cast<float>();
  const float df = static_cast<float>(plane.d);
  // Digit of a laser pixel from its 3D point on the laser plane: the nearest finger principal
  // plane within reach, else "thumb" (checked per blob against the thumb's laser locus).
  std::array<Eigen::Vector3f, kNumDigits> lat_n, lat_p;
  if (models != nullptr)
    for (int d = 0; d < kNumDigits; ++d) {
      lat_n[d] = (*models)[d].lateral_normal.cast<float>();
      lat_p[d] = (*models)[d].pivot.cast<float>();
    }
  const float max_lat = static_cast<float>(options.max_digit_distance_m);
  // The pixel's ray met with the laser plane (false when parallel).
  auto pixel_point = [&](int x, int y, Eigen::Vector3f& p) {
    const Eigen::Vector2f r = sc.rays(x, y);
    const Eigen::Vector3f ray(r.x(), r.y(), 1.f);
    const float den = nf.dot(ray);
    if (std::abs(den) < 1e-9f) return false;
    p = (-df / den) * ray;
    return true;
  };
  // The digit of a pixel's 3D point p (from pixel_point).
  auto point_digit = [&](const Eigen::Vector3f& p) {
    int best = sim::kThumb;
    float best_d = max_lat;
    for (int d = sim::kIndex; d < kNumDigits; ++d) {
      const float dist = std::abs(lat_n[d].dot(p - lat_p[d]));
      if (dist < best_d) {
        best_d = dist;
        best = d;
      }
    }
    return best;
  };
  // The fan-angle bins (LaserOptions::fan_binned): uniform in tan(angle) about the apex, in the
  // plane's basis bu (the camera's z projected into the plane) and bv across.
  const double s_max = std::tan(80.0 * M_PI / 180.0);  // fan angles within +-80 deg of forward
  const double ds = options.fan_bin_rad;  // fan_bin_rad wide ahead, narrower off-axis
  const int n_bins = static_cast<int>(std::ceil(2 * s_max / ds));
  Eigen::Vector3d bu = Eigen::Vector3d::UnitZ() - plane.normal.z() * plane.normal;
  if (bu.norm() < 1e-6) bu = Eigen::Vector3d::UnitX() - plane.normal.x() * plane.normal;
  bu.normalize();
  const Eigen::Vector3d bv = plane.normal.cross(bu);
  // The per-pixel geometry (LaserScratch::PixelGeometry): the same computations, once.
  std::array<double, 52> geo_key{};
  {
    std::size_t i = 0;
    for (double v : rays_key) geo_key[i++] = v;
    for (int k = 0; k < 3; ++k) geo_key[i++] = plane.normal[k];
    geo_key[i++] = plane.d;
    for (int k = 0; k < 3; ++k) geo_key[i++] = laser_origin[k];
    geo_key[i++] = models != nullptr;
    if (models != nullptr)
      for (int d = 0; d < kNumDigits; ++d)
        for (int k = 0; k < 3; ++k) {
          geo_key[i++] = lat_n[d][k];
          geo_key[i++] = lat_p[d][k];
        }
    else
      i += 6 * kNumDigits;
    geo_key[i++] = max_lat;
    geo_key[i++] = options.fan_binned;
    geo_key[i++] = ds;
  }
  if (rays_changed || sc.geometry.width() != w || sc.geometry.height() != h || sc.geometry_key != geo_key) {
    sc.geometry.resize(w, h);
    const Eigen::Vector3f bu_f = bu.cast<float>(), bv_f = bv.cast<float>(), o_f = laser_origin.cast<float>();
    const float inv_ds = static_cast<float>(1.0 / ds), s_max_f = static_cast<float>(s_max);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        LaserScratch::PixelGeometry& g = sc.geometry(x, y);
        g = LaserScratch::PixelGeometry();
        g.on_plane = pixel_point(x, y, g.p);
        g.digit = static_cast<int8_t>(models != nullptr && g.on_plane ? point_digit(g.p) : sim::kThumb);
        if (!options.fan_binned || !g.on_plane) continue;
        const Eigen::Vector3f wv = g.p - o_f;
        const float fwd = wv.dot(bu_f);
        if (fwd <= 1e-6f) continue;  // behind the apex: no fan ray reaches it
        const float t = std::clamp(wv.dot(bv_f) / fwd, -s_max_f, s_max_f);
        g.fan_bin = std::min(static_cast<int>((t + s_max_f) * inv_ds), n_bins - 1);
      }
    sc.geometry_key = geo_key;
  }
  const int T = options.threshold_dn;
  const bool swar = T < 128;
  constexpr uint64_t kHigh = 0x8080808080808080ull, kOnes = 0x0101010101010101ull;
  const uint64_t swar_add = swar ? static_cast<uint64_t>(128 - T) * kOnes : 0;
  // Row runs of the binarised image, 8-connected to the previous row's runs (union-find).
  sc.runs.clear();
  sc.parent.clear();
  auto find = [&](int i) {
    while (sc.parent[i] != i) i = sc.parent[i] = sc.parent[sc.parent[i]];
    return i;
  };
  std::size_t prev_begin = 0, prev_end = 0;
  for (int y = 0; y < h; ++y) {
    const uint8_t* r = laser.row(y);
    const std::size_t row_begin = sc.runs.size();
    std::size_t p = prev_begin;
    for (int x = 0; x < w; ++x) {
      // Skip 8 dark pixels at a time (most of the image): a word has no byte >= T (< 128) when
      // no byte has its high bit set, neither itself nor after adding 128 - T (a carry out of a
      // byte only happens when that byte's own high bit is set, so no lit byte is missed).
      if (swar && (x & 7) == 0) {
        while (x + 32 <= w) {  // 32 at a time first
          uint64_t v[4];
          std::memcpy(v, r + x, 32);
          if ((((v[0] | (v[0] + swar_add)) | (v[1] | (v[1] + swar_add)) | (v[2] | (v[2] + swar_add)) |
                (v[3] | (v[3] + swar_add))) &
               kHigh) != 0)
            break;
          x += 32;
        }
        while (x + 8 <= w) {
          uint64_t v;
          std::memcpy(&v, r + x, 8);
          if (((v | (v + swar_add)) & kHigh) != 0) break;
          x += 8;
        }
        if (x >= w) break;
      }
      if (r[x] < T) continue;
      const int x0 = x;
      while (x < w && r[x] >= T) ++x;
      const int label = static_cast<int>(sc.runs.size());
      sc.runs.push_back({y, x0, x - 1, label});
      sc.parent.push_back(label);
      while (p < prev_end && sc.runs[p].x1 < x0 - 1) ++p;
      for (std::size_t q = p; q < prev_end && sc.runs[q].x0 <= x; ++q) {
        const int a = find(label), b = find(sc.runs[q].label);
        if (a != b) sc.parent[std::max(a, b)] = std::min(a, b);
      }
    }
    prev_begin = row_begin;
    prev_end = sc.runs.size();
  }
  if (sc.runs.empty()) return;
  // Blobs per (component, region): merged components are split at the seams.
  const std::size_t n_blobs = sc.runs.size() * kNumDigits;
  if (sc.blobs.size() < n_blobs) sc.blobs.resize(n_blobs);
  std::vector<int>& touched = sc.touched;
  touched.clear();
  // Per pixel its blob and 3D point are kept for the fan-binned second pass.
  sc.pixels.clear();
  for (const auto& run : sc.runs) {
    const int label = find(run.label);
    const int row_small = std::clamp(static_cast<int>((run.y + 0.5) / factor), 0, seams.rows - 1);
    const uint8_t* r = laser.row(run.y);
    const LaserScratch::PixelGeometry* geo = sc.geometry.row(run.y);
    for (int x = run.x0; x <= run.x1; ++x) {
      const LaserScratch::PixelGeometry& g = geo[x];
      const int region = models != nullptr ? g.digit : seams.Region(SmallFromFull(x, factor), row_small);
      const int key = label * kNumDigits + region;
      if (options.fan_binned && g.on_plane)
        sc.pixels.push_back({key, static_cast<float>(r[x] - T + 1), g.fan_bin, g.p});
      LaserScratch::Blob& b = sc.blobs[key];
      if (b.count == 0) {
        touched.push_back(key);
        b = LaserScratch::Blob();
        b.y_min = b.y_max = run.y;
        b.x_min = b.x_max = x;
      }
      const double wgt = r[x] - T + 1;
      b.sw += wgt;
      b.sx += wgt * x;
      b.sy += wgt * run.y;
      ++b.count;
      b.y_min = std::min(b.y_min, run.y);
      b.y_max = std::max(b.y_max, run.y);
      b.x_min = std::min(b.x_min, x);
      b.x_max = std::max(b.x_max, x);
    }
  }
  std::array<double, kNumDigits> best_dist;
  best_dist.fill(std::numeric_limits<double>::infinity());
  std::array<int, kNumDigits> chosen_label;  // the component each digit's point comes from
  chosen_label.fill(-1);
  for (int key : touched) {
    LaserScratch::Blob& b = sc.blobs[key];
    b.digit = -1;
    const int region = key % kNumDigits;
    const int count = b.count;
    if (count < options.min_pixels || count > options.max_pixels) continue;
    const int height = b.y_max - b.y_min + 1, width = b.x_max - b.x_min + 1;
    if (height > std::max(options.max_height_px, options.max_height_thumb_px) || width < 2) continue;
    const Eigen::Vector2d c(b.sx / b.sw, b.sy / b.sw);
    // Rectify the centroid, then intersect its ray with the laser plane (Fig. 7.6B).
    const Eigen::Vector2d u = UndistortPixel(K, c);
    const Eigen::Vector3d ray((u.x() - K.cx) / K.fx, (u.y() - K.cy) / K.fy, 1.0);
    const double den = plane.normal.dot(ray);
    if (std::abs(den) < 1e-9) continue;
    const double t = -plane.d / den;
    if (t <= 0) continue;
    const Eigen::Vector3d p = t * ray;
    if (p.norm() > options.max_range_m) continue;
    // Eq. 7.3 keeps the intersection nearest the laser along the fan.
    const double dist = (p - laser_origin).norm();
    int digit = models != nullptr ? region : prior.region_digit[region];
    if (models != nullptr) {
      // The pixels split merged components; the blob's 3D point decides its digit: the finger
      // whose reachable laser locus it fits best; the thumb only when no finger fits (its locus
      // over flexion x CMC abduction is a whole surface that passes near the fingers' loci, so
      // it would otherwise steal a curled finger's line).
      const double max_cost = 2 * options.max_digit_distance_m;
      double best_cost = max_cost;
      digit = -1;
      // DigitFitCost is its lateral distance plus an in-plane one (>= 0): the fingers are tried
      // nearest plane first, and one whose lateral distance alone exceeds the best cost so far
      // cannot win (the first, in digit order, of equal costs wins, as in digit order).
      std::array<std::pair<double, int>, kNumDigits - 1> by_lateral;
      for (int dd = sim::kIndex; dd < kNumDigits; ++dd) {
        const FingerModel& fm = (*models)[dd];
        by_lateral[dd - sim::kIndex] = {std::abs(fm.lateral_normal.dot(p - fm.pivot)), dd};
      }
      std::sort(by_lateral.begin(), by_lateral.end());
      for (const auto& [lateral, dd] : by_lateral) {
        if (lateral > best_cost) break;
        const double cost = DigitFitCost((*models)[dd], p);
        if (cost < best_cost || (cost == best_cost && digit >= 0 && dd < digit)) {
          best_cost = cost;
          digit = dd;
        }
      }
      if (digit < 0 && DigitFitCost((*models)[sim::kThumb], p) < max_cost) digit = sim::kThumb;
      if (digit < 0) continue;  // on no digit the calibration knows (palm, background)
    }
    // The thumb lies diagonally across the image (and its line's pixels near the index's
    // plane): its line may be taller than a finger's.
    if (height > (digit == sim::kThumb ? options.max_height_thumb_px : options.max_height_px)) continue;
    b.digit = digit;
    if (dist < best_dist[digit]) {
      best_dist[digit] = dist;
      chosen_label[digit] = key / kNumDigits;
      out[digit].valid = true;
      out[digit].centroid_px = c;
      out[digit].point_cam = p;
      out[digit].pixels = count;
    }
  }
  // Merge the parts of the chosen component that were given the same digit (a line crossing
  // another digit's plane is split there, then both parts fit the same digit).
  for (int d = 0; d < kNumDigits; ++d) {
    if (chosen_label[d] < 0) continue;
    double sw = 0, sx = 0, sy = 0;
    int count = 0, parts = 0;
    for (int key : touched) {
      const LaserScratch::Blob& b = sc.blobs[key];
      if (b.digit != d || key / kNumDigits != chosen_label[d]) continue;
      sw += b.sw;
      sx += b.sx;
      sy += b.sy;
      count += b.count;
      ++parts;
    }
    if (parts > 1) {
      out[d].centroid_px = Eigen::Vector2d(sx / sw, sy / sw);
      out[d].pixels = count;
      const Eigen::Vector2d u = UndistortPixel(K, out[d].centroid_px);
      const Eigen::Vector3d ray((u.x() - K.cx) / K.fx, (u.y() - K.cy) / K.fy, 1.0);
      const double den = plane.normal.dot(ray);
      if (std::abs(den) > 1e-9 && -plane.d / den > 0) out[d].point_cam = (-plane.d / den) * ray;
    }
  }
  // The fan-binned point (LaserOptions::fan_binned): a second pass over the chosen components'
  // pixels, binned by their fan angle about the apex. The bins are uniform in tan(angle) (one
  // division per pixel) and weigh their angular width: the same as uniform angle bins.
  const bool any = std::any_of(chosen_label.begin(), chosen_label.end(), [](int l) { return l >= 0; });
  if (options.fan_binned && any) {
    if (sc.fan_bins.size() != static_cast<std::size_t>(n_bins) * kNumDigits || sc.fan_bin_ds != ds) {
      sc.fan_bins.assign(static_cast<std::size_t>(n_bins) * kNumDigits, Eigen::Vector4d::Zero());
      sc.fan_bin_width.resize(n_bins);
      for (int k = 0; k < n_bins; ++k)
        sc.fan_bin_width[k] = std::atan(-s_max + (k + 1) * ds) - std::atan(-s_max + k * ds);
      sc.fan_bin_ds = ds;
    }
    sc.touched_bins.clear();
    for (const LaserScratch::Pixel& px : sc.pixels) {
      const int d = sc.blobs[px.key].digit;
      if (d < 0 || chosen_label[d] != px.key / kNumDigits || px.fan_bin < 0) continue;
      Eigen::Vector4d& acc = sc.fan_bins[static_cast<std::size_t>(d) * n_bins + px.fan_bin];
      if (acc.w() == 0) sc.touched_bins.push_back(d * n_bins + px.fan_bin);
      acc += Eigen::Vector4d(px.w * px.p.x(), px.w * px.p.y(), px.w * px.p.z(), px.w);
    }
    std::array<Eigen::Vector4d, kNumDigits> sum;
    sum.fill(Eigen::Vector4d::Zero());
    for (int k : sc.touched_bins) {
      Eigen::Vector4d& acc = sc.fan_bins[k];
      const Eigen::Vector3d q = acc.head<3>() / acc.w();
      // Irradiance ~ 1 / distance, times the bin's angular width.
      const double wgt = sc.fan_bin_width[k % n_bins] / std::max((q - laser_origin).norm(), 1e-3);
      sum[k / n_bins] += Eigen::Vector4d(wgt * q.x(), wgt * q.y(), wgt * q.z(), wgt);
      acc.setZero();
    }
    for (int d = 0; d < kNumDigits; ++d)
      if (chosen_label[d] >= 0 && sum[d].w() > 0) out[d].point_cam = sum[d].head<3>() / sum[d].w();
  }
  for (int key : touched) {
    sc.blobs[key].count = 0;  // reset for the next frame
    sc.blobs[key].digit = -1;
  }
}

void DetectFingertips(const Image<float>& led_small, const Image<uint8_t>& mask, const Seams& seams,
                      const SeamPrior& prior, const std::array<LaserPoint, kNumDigits>* laser, int factor, const Intrinsics& K, double led_k,
                      const FingertipOptions& options, FingertipScratch& sc, std::vector<Fingertip>& out) {
  out.clear();
  const int w = led_small.width(), h = led_small.height();
  // Unit rays of the downsampled grid (distorted pixel centres), computed once per size.
  if (sc.rays_for_width != w || sc.rays.height() != h) {
    sc.rays.resize(w, h);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const Eigen::Vector2d xy = K.Undistort(Eigen::Vector2d((FullFromSmall(x, factor) - K.cx) / K.fx,
                                                               (FullFromSmall(y, factor) - K.cy) / K.fy));
        sc.rays(x, y) = Eigen::Vector3f(static_cast<float>(xy.x()), static_cast<float>(xy.y()), 1.f).normalized();
      }
    sc.rays_for_width = w;
  }
  // Depth from the inverse-square law with the radial correction of the LED beam (7.6):
  // I = k cos(theta) / D^2 on the optical axis' cone  ->  D = sqrt(k cos(theta) / I).
  // Computed over the rows [y0, y1) and columns [x0, x1) asked for (region ends: a window).
  sc.depth.resize(w, h);
  sc.normal.resize(w, h);
  const Eigen::Vector3f none = Eigen::Vector3f::Zero();
  auto depth_rows = [&](int x0, int x1, int y0, int y1) {
    for (int y = std::max(0, y0); y < std::min(h, y1); ++y) {
      const float* I = led_small.row(y);
      const uint8_t* m = mask.row(y);
      float* D = sc.depth.row(y);
      const Eigen::Vector3f* r = sc.rays.row(y);
      for (int x = std::max(0, x0); x < std::min(w, x1); ++x)
        D[x] = m[x] ? std::sqrt(static_cast<float>(led_k) * r[x].z() / std::max(I[x], 0.5f)) : 0.f;
    }
  };
  // Normals from adjacent pixels of the depth map.
  auto normal_rows = [&](int x0, int x1, int y0, int y1) {
    for (int y = std::max(0, y0); y < std::min(h, y1); ++y)
      for (int x = std::max(0, x0); x < std::min(w, x1); ++x) {
        Eigen::Vector3f& n = sc.normal(x, y);
        n = none;
        if (x == 0 || y == 0 || x == w - 1 || y == h - 1) continue;
        const float d = sc.depth(x, y), dl = sc.depth(x - 1, y), dr = sc.depth(x + 1, y);
        const float du = sc.depth(x, y - 1), dd = sc.depth(x, y + 1);
        if (d == 0 || dl == 0 || dr == 0 || du == 0 || dd == 0) continue;
        const Eigen::Vector3f gx = dr * sc.rays(x + 1, y) - dl * sc.rays(x - 1, y);
        const Eigen::Vector3f gy = dd * sc.rays(x, y + 1) - du * sc.rays(x, y - 1);
        Eigen::Vector3f c = gx.cross(gy);
        const float len = c.norm();
        if (len <= 0) continue;
        c /= len;
        if (c.dot(sc.rays(x, y)) > 0) c = -c;  // face the camera
        n = c;
      }
  };
  // Template matching: a hemisphere's normals, radius from the fingertip size at the peak's depth.
  // Templates: a sphere of apparent radius Rs (any size: only Rs and f matter) rendered through
  // the same LED-depth and normal steps; the disc covers its inner 3/4 (the silhouette ring has
  // no normals).
  const double f_small = K.fx / factor;
  const float bucket = 0.25f;
  if (sc.templates_f != f_small) {
    sc.templates.clear();
    for (float Rs = static_cast<float>(options.min_radius_px); Rs <= options.max_radius_px + 1e-3f; Rs += bucket) {
      const int R = std::max(1, static_cast<int>(std::lround(0.75f * Rs)));
      const int n = 2 * R + 3;  // one extra pixel around for the differences
      const double t0 = f_small / Rs;  // sphere radius 1 at this distance looks Rs px wide
      std::vector<Eigen::Vector3d> P(static_cast<std::size_t>(n) * n, Eigen::Vector3d::Zero());
      std::vector<bool> ok(P.size(), false);
      for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
          const Eigen::Vector3d u = Eigen::Vector3d((i - R - 1) / f_small, (j - R - 1) / f_small, 1).normalized();
          const double bb = u.z() * t0, disc = bb * bb - t0 * t0 + 1.0;
          if (disc <= 0) continue;
          const double t = bb - std::sqrt(disc);
          const Eigen::Vector3d p = t * u, nrm = p - Eigen::Vector3d(0, 0, t0);
          const double c = -nrm.dot(u);
          if (c <= 1e-3) continue;
          P[j * n + i] = (t / std::sqrt(c)) * u;
          ok[j * n + i] = true;
        }
      std::vector<Eigen::Vector3f> tmpl(static_cast<std::size_t>(2 * R + 1) * (2 * R + 1), Eigen::Vector3f::Zero());
      for (int dy = -R; dy <= R; ++dy)
        for (int dx = -R; dx <= R; ++dx) {
          if (dx * dx + dy * dy > R * R) continue;
          const int i = dx + R + 1, j = dy + R + 1;
          if (!ok[j * n + i - 1] || !ok[j * n + i + 1] || !ok[(j - 1) * n + i] || !ok[(j + 1) * n + i]) continue;
          Eigen::Vector3d c = (P[j * n + i + 1] - P[j * n + i - 1]).cross(P[(j + 1) * n + i] - P[(j - 1) * n + i]);
          if (c.norm() <= 0) continue;
          c.normalize();
          if (c.dot(P[j * n + i]) > 0) c = -c;
          tmpl[(dy + R) * (2 * R + 1) + dx + R] = c.cast<float>();
        }
      sc.templates.push_back(std::move(tmpl));
    }
    sc.templates_f = f_small;
  }
  auto score_at = [&](int cx, int cy) -> double {
    const float d = sc.depth(cx, cy);
    const float Rs = std::clamp(static_cast<float>(f_small * options.fingertip_radius_m / d),
                                static_cast<float>(options.min_radius_px), static_cast<float>(options.max_radius_px));
    const int k = std::clamp(static_cast<int>(std::lround((Rs - options.min_radius_px) / bucket)), 0,
                             static_cast<int>(sc.templates.size()) - 1);
    const std::vector<Eigen::Vector3f>& tmpl = sc.templates[k];
    const float Rk = static_cast<float>(options.min_radius_px) + bucket * static_cast<float>(k);
    const int R = std::max(1, static_cast<int>(std::lround(0.75f * Rk)));
    double sum = 0;
    int count = 0;
    for (int dy = -R; dy <= R; ++dy)
      for (int dx = -R; dx <= R; ++dx) {
        const Eigen::Vector3f& t = tmpl[(dy + R) * (2 * R + 1) + dx + R];
        if (t.z() == 0) continue;
        ++count;
        const int x = cx + dx, y = cy + dy;
        if (x < 0 || y < 0 || x >= w || y >= h || sc.normal(x, y).z() == 0) {
          sum += 1.0;
          continue;
        }
        sum += (sc.normal(x, y) - t).squaredNorm();
      }
    return count ? sum / count : 4.0;
  };
  if (options.region_ends) {
    // Per finger region, the first row from the top with enough hand pixels: the fingertip's
    // silhouette; the fingertip centre lies one apparent radius below it (radius from the
    // region's width just below the end).
    std::array<int, kNumDigits> top;
    top.fill(-1);
    int open = 0;
    for (int r = 0; r < kNumDigits; ++r) open += prior.region_digit[r] != sim::kThumb;
    std::array<int, kNumDigits> count{};
    auto region_span = [&](int y, int r, int& x_lo, int& x_hi) {
      int n = 0;
      x_lo = w;
      x_hi = -1;
      const uint8_t* m = mask.row(y);
      for (int x = 0; x < w; ++x)
        if (m[x] && seams.Region(static_cast<float>(x), y) == r) {
          ++n;
          x_lo = std::min(x_lo, x);
          x_hi = std::max(x_hi, x);
        }
      return n;
    };
    for (int y = 1; y < h - 1 && open > 0; ++y) {
      count.fill(0);
      const uint8_t* m = mask.row(y);
      for (int x = 0; x < w; ++x)
        if (m[x]) ++count[seams.Region(static_cast<float>(x), y)];
      for (int r = 0; r < kNumDigits; ++r)
        if (top[r] < 0 && prior.region_digit[r] != sim::kThumb && count[r] >= options.min_end_width_px) {
          top[r] = y;
          --open;
        }
    }
    // Per region: its end (column, row in top), and whether it vanished behind another digit
    // (then the top of that digit, downsampled px).
    std::array<bool, kNumDigits> found{}, hidden{};
    std::array<double, kNumDigits> end_xs{};
    std::array<Eigen::Vector2d, kNumDigits> hidden_tops;
    for (int r = 0; r < kNumDigits; ++r) {
      const int digit = prior.region_digit[r];
      double end_x = 0;
      bool occluded = false;
      Eigen::Vector2d hidden_top = Eigen::Vector2d::Zero();
      const LaserPoint* lp = laser != nullptr && digit != sim::kThumb && (*laser)[digit].valid ? &(*laser)[digit] : nullptr;
      if (lp != nullptr) {
        // Follow the finger up from its laser line: per row, the centre of the hand pixels
        // within follow_half_width_px of the row below's centre, until none are left.
        double x = SmallFromFull(lp->centroid_px.x(), factor);
        int y = std::clamp(static_cast<int>(std::lround(SmallFromFull(lp->centroid_px.y(), factor))), 1, h - 2);
        int last = -1;
        const int W = options.follow_half_width_px;
        // The bright run through the finger, per row followed: a row whose run is much wider
        // than the mean so far is where another digit joins (in front of its end). The first
        // row only sets the brightness reference.
        double run_sum = 0, centre_sum = 0, vanish_x = 0;
        int runs = 0, centres = 0, vanish_row = -1;
        for (; y >= 1; --y) {
          const uint8_t* m = mask.row(y);
          const int x0 = std::max(0, static_cast<int>(std::lround(x)) - W);
          const int x1 = std::min(w - 1, static_cast<int>(std::lround(x)) + W);
          int n = 0, sum = 0;
          for (int xx = x0; xx <= x1; ++xx)
            if (m[xx]) {
              ++n;
              sum += xx;
            }
          if (n < options.min_end_width_px) break;
          if (options.occlusion_width_ratio > 0 && !occluded) {
            const int xc = std::clamp(static_cast<int>(std::lround(x)), 0, w - 1);
            if (centres > 0) {
              const float thr = static_cast<float>(options.occlusion_run_rel * centre_sum / centres);
              const int run = BrightRunWidth(led_small, xc, y, thr, W);
              if (runs >= 2) {
                const double mean = run_sum / runs;
                if (last >= 0 && run > options.occlusion_width_ratio * mean &&
                    run >= mean + options.occlusion_min_extra_px) {
                  // The finger vanishes here; the walk goes on over the digit in front of it,
                  // to that digit's top (the hidden end lies in between).
                  occluded = true;
                  vanish_row = last;
                  vanish_x = x;
                }
              }
              run_sum += run;
              ++runs;
            }
            centre_sum += led_small(xc, y);
            ++centres;
          }
          x = static_cast<double>(sum) / n;
          last = y;
        }
        if (last < 0) continue;
        if (occluded) {
          hidden_top = Eigen::Vector2d(x, last);
          top[r] = vanish_row;
          end_x = vanish_x;
        } else {
          top[r] = last;
          end_x = x;
        }
      } else {
        if (top[r] < 0) continue;
        // The end point: the middle of the region's top row (its upper edge), reported as is;
        // IK compares it with the top of the model's end sphere (fingertip or knuckle).
        int lo = 0, hi = 0;
        if (region_span(top[r], r, lo, hi) == 0) continue;
        end_x = 0.5 * (lo + hi);
      }
      found[r] = true;
      end_xs[r] = end_x;
      hidden[r] = occluded;
      hidden_tops[r] = hidden_top;
    }
    // A finger that vanished into a digit whose own end is where the walk over it ended ran
    // into a neighbouring finger beside it, not behind the digit in front of its end: its end is
    // that walk's end, as without the test.
    for (int r = 0; r < kNumDigits; ++r) {
      if (!found[r] || !hidden[r]) continue;
      for (int q = 0; q < kNumDigits; ++q)
        if (q != r && found[q] && !hidden[q] && std::abs(end_xs[q] - hidden_tops[r].x()) <= 2.0 &&
            std::abs(top[q] - hidden_tops[r].y()) <= 2.0) {
          hidden[r] = false;
          end_xs[r] = hidden_tops[r].x();
          top[r] = static_cast<int>(hidden_tops[r].y());
          break;
        }
    }
    for (int r = 0; r < kNumDigits; ++r) {
      if (!found[r]) continue;
      const double end_x = end_xs[r];
      if (hidden[r]) {
        // No fingertip to check there: the end is hidden behind the digit that joins.
        const int cx = std::clamp(static_cast<int>(std::lround(end_x)), 0, w - 1);
        depth_rows(cx, cx + 1, top[r], top[r] + 1);
        Fingertip t;
        t.valid = true;
        t.region_end = true;
        t.occluded = true;
        t.hidden_top_px = Eigen::Vector2d(FullFromSmall(hidden_tops[r].x(), factor),
                                          FullFromSmall(hidden_tops[r].y(), factor) - 0.5 * factor);
        t.peak_px = Eigen::Vector2d(FullFromSmall(end_x, factor), FullFromSmall(top[r], factor) - 0.5 * factor);
        t.depth_m = sc.depth(cx, top[r]);
        t.region_digit = prior.region_digit[r];
        out.push_back(t);
        continue;
      }
      // The template check is taken a little below the end, inside the fingertip.
      const int cx = static_cast<int>(std::lround(end_x));
      const int cy = std::min(h - 2, top[r] + options.min_radius_px);
      const int win = options.max_radius_px + 2;
      depth_rows(cx - win - 1, cx + win + 2, cy - win - 1, cy + win + 2);
      normal_rows(cx - win, cx + win + 1, cy - win, cy + win + 1);
      if (sc.depth(cx, cy) <= 0) continue;
      const double score = score_at(cx, cy);
      if (!(score <= options.check_max_score)) continue;
      Fingertip t;
      t.valid = true;
      t.region_end = true;
      t.score = score;
      t.peak_px = Eigen::Vector2d(FullFromSmall(end_x, factor), FullFromSmall(top[r], factor) - 0.5 * factor);
      t.depth_m = sc.depth(cx, cy);
      t.region_digit = prior.region_digit[r];
      out.push_back(t);
    }
    return;
  }
  depth_rows(0, w, 0, h);
  normal_rows(0, w, 0, h);
  // Scores at every other pixel facing the camera, then peaks by non-maximum suppression,
  // each refined on the full downsampled grid around it.
  const float inf = std::numeric_limits<float>::infinity();
  sc.score.resize(w, h);
  sc.score.fill(inf);
  auto facing = [&](int x, int y) {
    const Eigen::Vector3f& n = sc.normal(x, y);
    return n.z() != 0 && -n.dot(sc.rays(x, y)) >= options.min_facing;
  };
  for (int y = 1; y < h - 1; y += 2)
    for (int x = 1; x < w - 1; x += 2)
      if (facing(x, y)) sc.score(x, y) = static_cast<float>(score_at(x, y));
  struct Peak {
    float score;
    int x, y;
  };
  std::vector<Peak> peaks;
  const int S = options.suppression_px;
  for (int y = 1; y < h - 1; y += 2)
    for (int x = 1; x < w - 1; x += 2) {
      const float v = sc.score(x, y);
      if (!(v <= options.max_score)) continue;
      bool is_min = true;
      for (int dy = -S; dy <= S && is_min; ++dy)
        for (int dx = -S; dx <= S; ++dx) {
          const int xx = x + dx, yy = y + dy;
          if ((dx == 0 && dy == 0) || xx < 0 || yy < 0 || xx >= w || yy >= h) continue;
          const float u = sc.score(xx, yy);
          if (u < v || (u == v && (dy < 0 || (dy == 0 && dx < 0)))) {
            is_min = false;
            break;
          }
        }
      if (is_min) peaks.push_back({v, x, y});
    }
  std::sort(peaks.begin(), peaks.end(), [](const Peak& a, const Peak& b) { return a.score < b.score; });
  if (static_cast<int>(peaks.size()) > options.max_candidates) peaks.resize(options.max_candidates);
  for (Peak& p : peaks) {
    const int cx = p.x, cy = p.y;
    for (int y = std::max(1, cy - 1); y <= std::min(h - 2, cy + 1); ++y)
      for (int x = std::max(1, cx - 1); x <= std::min(w - 2, cx + 1); ++x) {
        if ((x == cx && y == cy) || !facing(x, y)) continue;
        const float v = static_cast<float>(score_at(x, y));
        if (v < p.score) {
          p.score = v;
          p.x = x;
          p.y = y;
        }
      }
    Fingertip t;
    t.valid = true;
    t.score = p.score;
    t.peak_px = Eigen::Vector2d(FullFromSmall(p.x, factor), FullFromSmall(p.y, factor));
    t.depth_m = sc.depth(p.x, p.y);
    t.region_digit = prior.region_digit[seams.Region(static_cast<float>(p.x), p.y)];
    out.push_back(t);
  }
}

}  // namespace ff::digits
