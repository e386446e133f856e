#include "ff/contour/contour.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "ff/core/error.h"
#include "ff/core/image_cv.h"

namespace ff::contour {

void TraceOptions::Check() const {
  FF_CHECK(threshold >= 1 && threshold <= 255, "TraceOptions: threshold must be in 1..255");
  FF_CHECK(min_points >= 3, "TraceOptions: min_points must be >= 3");
  FF_CHECK(normal_half_window >= 1 && normal_half_window <= 32,
           "TraceOptions: normal_half_window must be in 1..32");
}

void TraceContours(ImageView<const uint8_t> image, ImageView<const uint8_t> mask,
                   const TraceOptions& options, std::vector<Contour>& out) {
  options.Check();
  FF_CHECK(!image.empty(), "TraceContours: empty image");
  FF_CHECK(mask.empty() || (mask.width() == image.width() && mask.height() == image.height()),
           "TraceContours: mask is ", mask.width(), "x", mask.height(), ", image ", image.width(),
           "x", image.height());
  const int w = image.width();
  // With a mask only its bounding box is thresholded and traced; `bin` covers `roi`.
  cv::Rect roi(0, 0, w, image.height());
  if (!mask.empty()) {
    roi = cv::boundingRect(ToMat(mask));
    out.clear();
    if (roi.empty()) return;
  }
  const cv::Mat img = ToMat(image)(roi);
  cv::Mat bin;
  // Region = value >= threshold (bright) or value < threshold (dark).
  cv::threshold(img, bin, options.threshold - 1, 255,
                options.invert ? cv::THRESH_BINARY_INV : cv::THRESH_BINARY);
  if (!mask.empty()) cv::bitwise_and(bin, ToMat(mask)(roi), bin);
  auto inside = [&](int x, int y) {
    return roi.contains(cv::Point(x, y)) && bin.at<uint8_t>(y - roi.y, x - roi.x) != 0;
  };

  std::vector<std::vector<cv::Point>> traced;
  std::vector<cv::Vec4i> hierarchy;
  cv::findContours(bin, traced, hierarchy, cv::RETR_CCOMP, cv::CHAIN_APPROX_NONE, roi.tl());

  out.clear();
  const float level = options.threshold - 0.5f;  // the grey level between region and outside
  const int k = options.normal_half_window;
  for (size_t c = 0; c < traced.size(); ++c) {
    const std::vector<cv::Point>& pts = traced[c];
    const int n = static_cast<int>(pts.size());
    if (n < options.min_points) continue;
    Contour contour;
    contour.hole = hierarchy[c][3] >= 0;
    contour.pixels.resize(n);
    contour.points.resize(n);
    contour.normals.resize(n);
    contour.crossing.assign(n, 0);
    double area2 = 0;
    contour.min_x = contour.max_x = pts[0].x;
    contour.min_y = contour.max_y = pts[0].y;
    for (int i = 0; i < n; ++i) {
      const cv::Point& a = pts[i];
      const cv::Point& b = pts[(i + 1) % n];
      area2 += static_cast<double>(a.x) * b.y - static_cast<double>(b.x) * a.y;
      contour.pixels[i] = Eigen::Vector2i(a.x, a.y);
      contour.min_x = std::min(contour.min_x, a.x);
      contour.max_x = std::max(contour.max_x, a.x);
      contour.min_y = std::min(contour.min_y, a.y);
      contour.max_y = std::max(contour.max_y, a.y);
    }
    // With positive signed area the region lies to the left of the direction of travel, so
    // the outward normal is the tangent turned right; holes have the region outside.
    const float sign = (area2 >= 0 ? 1.f : -1.f) * (contour.hole ? -1.f : 1.f);
    Eigen::Vector2f sum(0, 0);
    for (int i = 0; i < n; ++i) {
      const cv::Point& p0 = pts[(i - k + n * 4) % n];
      const cv::Point& p1 = pts[(i + k) % n];
      Eigen::Vector2f t(static_cast<float>(p1.x - p0.x), static_cast<float>(p1.y - p0.y));
      Eigen::Vector2f normal(t.y(), -t.x());
      const float len = normal.norm();
      normal = len > 0 ? Eigen::Vector2f(sign * normal / len) : Eigen::Vector2f(1, 0);
      contour.normals[i] = normal;
      const int x = pts[i].x, y = pts[i].y;
      float xs = static_cast<float>(x);
      const int sx = normal.x() >= 0 ? 1 : -1;
      const int xn = x + sx;
      // A crossing needs a true edge: the outside neighbour on the other side of the threshold
      // (not merely outside the mask, as along a widget's hull for the dark pass).
      const bool outside =
          xn >= 0 && xn < w && !inside(xn, y) &&
          (options.invert ? image(xn, y) >= options.threshold : image(xn, y) < options.threshold);
      if (outside) {
        contour.crossing[i] = 1;
        if (options.subpixel) {
          const float g0 = image(x, y), g1 = image(xn, y);
          const float offset = g0 != g1 ? std::clamp((g0 - level) / (g0 - g1), 0.f, 1.f) : 0.5f;
          xs = static_cast<float>(x) + sx * offset;
        }
      }
      contour.points[i] = Eigen::Vector2f(xs, static_cast<float>(y));
      sum += contour.points[i];
    }
    contour.centroid = sum / static_cast<float>(n);
    out.push_back(std::move(contour));
  }
}

std::vector<Eigen::Vector2f> ConvexHull(const Contour& contour) {
  std::vector<cv::Point2f> pts(contour.points.size()), hull;
  for (size_t i = 0; i < pts.size(); ++i)
    pts[i] = cv::Point2f(contour.points[i].x(), contour.points[i].y());
  if (pts.size() >= 3) cv::convexHull(pts, hull, false, true);
  std::vector<Eigen::Vector2f> out(hull.size());
  for (size_t i = 0; i < hull.size(); ++i) out[i] = Eigen::Vector2f(hull[i].x, hull[i].y);
  return out;
}

void ConvexHullMask(const Contour& contour, int width, int height, int erode_px,
                    Image<uint8_t>& mask, bool accumulate) {
  FF_CHECK(width > 0 && height > 0, "ConvexHullMask: empty size");
  FF_CHECK(erode_px >= 0 && erode_px <= 64, "ConvexHullMask: erode_px must be in 0..64");
  if (!accumulate || mask.width() != width || mask.height() != height) {
    mask.resize(width, height);
    mask.fill(0);
  }
  std::vector<cv::Point> pts(contour.pixels.size()), hull;
  for (size_t i = 0; i < pts.size(); ++i)
    pts[i] = cv::Point(contour.pixels[i].x(), contour.pixels[i].y());
  if (pts.size() < 3) return;
  cv::convexHull(pts, hull);
  // Fill the hull inside its bounding box in a scratch image, shrink it, add it to the mask.
  const cv::Rect box = cv::boundingRect(hull) & cv::Rect(0, 0, width, height);
  if (box.empty()) return;
  for (cv::Point& p : hull) p -= box.tl();
  cv::Mat one(box.height, box.width, CV_8UC1, cv::Scalar(0));
  cv::fillConvexPoly(one, hull, cv::Scalar(255));
  if (erode_px > 0) {
    const cv::Mat kernel = cv::getStructuringElement(
        cv::MORPH_RECT, cv::Size(2 * erode_px + 1, 2 * erode_px + 1));  // separable: fast
    cv::erode(one, one, kernel, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  }
  cv::Mat m = ToMat(mask)(box);
  cv::bitwise_or(m, one, m);
}

}  // namespace ff::contour
