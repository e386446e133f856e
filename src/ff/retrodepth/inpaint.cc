#include "ff/retrodepth/inpaint.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "ff/core/error.h"

namespace ff::retrodepth {

void InpaintOptions::Check() const {
  FF_CHECK(max_iterations >= 0 && max_iterations <= 1000000,
           "InpaintOptions: max_iterations in 0..1e6");
  FF_CHECK(std::isfinite(tolerance_m) && tolerance_m > 0,
           "InpaintOptions: tolerance_m must be > 0");
  FF_CHECK(std::isfinite(sor) && sor > 0 && sor < 2, "InpaintOptions: sor must be in (0, 2)");
}

int InpaintSilhouette(const Contour3D& s, int width, int height, const InpaintOptions& options,
                      Image<float>& depth) {
  options.Check();
  FF_CHECK(width > 0 && height > 0, "InpaintSilhouette: empty image size");
  const contour::Contour& c = s.contour;
  FF_CHECK(static_cast<int>(s.depth_m.size()) == c.size(), "InpaintSilhouette: ", s.depth_m.size(),
           " depths for ", c.size(), " contour points");
  depth.resize(width, height);
  depth.fill(0.f);
  // Work inside the contour's bounding box (clipped to the image).
  const int x0 = std::max(0, c.min_x), y0 = std::max(0, c.min_y);
  const int x1 = std::min(width - 1, c.max_x), y1 = std::min(height - 1, c.max_y);
  FF_CHECK(c.size() >= 3 && x1 >= x0 && y1 >= y0, "InpaintSilhouette: contour outside the image");
  const int W = x1 - x0 + 1, H = y1 - y0 + 1;
  cv::Mat region(H, W, CV_8UC1, cv::Scalar(0));
  std::vector<cv::Point> poly(c.size());
  for (int i = 0; i < c.size(); ++i)
    poly[i] = cv::Point(c.pixels[i].x() - x0, c.pixels[i].y() - y0);
  cv::fillPoly(region, std::vector<std::vector<cv::Point>>{poly}, cv::Scalar(1));
  // 0 outside, 1 unknown inside, 2 fixed (a contour pixel with a depth).
  std::vector<uint8_t> state(static_cast<size_t>(W) * H);
  std::vector<double> z(static_cast<size_t>(W) * H, 0.0);  // double: SOR converges below float ulp
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) state[y * W + x] = region.at<uint8_t>(y, x);
  }
  int fixed = 0;
  for (int i = 0; i < c.size(); ++i) {
    const int x = c.pixels[i].x() - x0, y = c.pixels[i].y() - y0;
    if (x < 0 || y < 0 || x >= W || y >= H || std::isnan(s.depth_m[i])) continue;
    state[y * W + x] = 2;
    z[y * W + x] = s.depth_m[i];
    ++fixed;
  }
  FF_CHECK(fixed > 0, "InpaintSilhouette: no contour point has a depth");

  // Pull-push initialisation: level 0 holds the fixed values; each coarser level the weighted
  // mean of its 2 x 2 children; unknown pixels take their parent's value on the way back.
  if (options.pull_push) {
    std::vector<std::vector<float>> val{std::vector<float>(W * H)}, wt{std::vector<float>(W * H)};
    std::vector<int> ws{W}, hs{H};
    for (size_t k = 0; k < z.size(); ++k) {
      wt[0][k] = state[k] == 2 ? 1.f : 0.f;
      val[0][k] = state[k] == 2 ? static_cast<float>(z[k]) : 0.f;
    }
    while (ws.back() > 1 || hs.back() > 1) {
      const int pw = ws.back(), ph = hs.back(), cw = (pw + 1) / 2, ch = (ph + 1) / 2;
      std::vector<float> v(cw * ch, 0.f), w(cw * ch, 0.f);
      const std::vector<float>& pv = val.back();
      const std::vector<float>& pwt = wt.back();
      for (int y = 0; y < ph; ++y) {
        for (int x = 0; x < pw; ++x) {
          v[(y / 2) * cw + x / 2] += pv[y * pw + x] * pwt[y * pw + x];
          w[(y / 2) * cw + x / 2] += pwt[y * pw + x];
        }
      }
      for (int k = 0; k < cw * ch; ++k) v[k] = w[k] > 0 ? v[k] / w[k] : 0.f;
      for (float& x : w) x = std::min(x, 1.f);
      val.push_back(std::move(v));
      wt.push_back(std::move(w));
      ws.push_back(cw);
      hs.push_back(ch);
    }
    for (int l = static_cast<int>(val.size()) - 2; l >= 0; --l) {
      const int lw = ws[l], cw = ws[l + 1];
      for (int y = 0; y < hs[l]; ++y) {
        for (int x = 0; x < lw; ++x) {
          if (wt[l][y * lw + x] <= 0) val[l][y * lw + x] = val[l + 1][(y / 2) * cw + x / 2];
        }
      }
    }
    for (size_t k = 0; k < z.size(); ++k) {
      if (state[k] == 1) z[k] = val[0][k];
    }
  } else {
    double sum = 0;
    for (size_t k = 0; k < z.size(); ++k) sum += state[k] == 2 ? z[k] : 0.0;
    for (size_t k = 0; k < z.size(); ++k) {
      if (state[k] == 1) z[k] = sum / fixed;
    }
  }

  // Successive over-relaxation of the Laplace equation over the unknown pixels.
  int sweeps = 0;
  for (; sweeps < options.max_iterations; ++sweeps) {
    double max_change = 0;
    const double sor = options.sor;
    for (int y = 0; y < H; ++y) {
      for (int x = 0; x < W; ++x) {
        const int k = y * W + x;
        if (state[k] != 1) continue;
        double sum = 0;
        int n = 0;
        if (x > 0 && state[k - 1]) sum += z[k - 1], ++n;
        if (x + 1 < W && state[k + 1]) sum += z[k + 1], ++n;
        if (y > 0 && state[k - W]) sum += z[k - W], ++n;
        if (y + 1 < H && state[k + W]) sum += z[k + W], ++n;
        if (n == 0) continue;
        const double delta = sor * (sum / n - z[k]);
        z[k] += delta;
        max_change = std::max(max_change, std::abs(delta));
      }
    }
    if (max_change < options.tolerance_m) {
      ++sweeps;
      break;
    }
  }
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      if (state[y * W + x]) depth(x0 + x, y0 + y) = static_cast<float>(z[y * W + x]);
    }
  }
  return sweeps;
}

}  // namespace ff::retrodepth
