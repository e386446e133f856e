#include "ff/contour/contour.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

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

struct ContourTracer::Scratch {
  std::vector<uint8_t> bin;      // the thresholded region of interest, contiguous rows
  std::vector<uint8_t> columns;  // without a mask: nonzero where a column holds region pixels
  std::vector<std::vector<cv::Point>> traced;
  std::vector<cv::Vec4i> hierarchy;
};

ContourTracer::ContourTracer() : scratch_(std::make_unique<Scratch>()) {}
ContourTracer::~ContourTracer() = default;
ContourTracer::ContourTracer(ContourTracer&&) noexcept = default;
ContourTracer& ContourTracer::operator=(ContourTracer&&) noexcept = default;

float EdgeByArea(ImageView<const uint8_t> image, int x, int y, int step, bool invert,
                 int max_walk, float min_contrast) {
  const int w = image.width();
  if (y < 0 || y >= image.height() || x < 0 || x >= w || x + step < 0 || x + step >= w) {
    return NAN;
  }
  // Signed so that the region's side is high: g(v) = v (bright region) or -v (dark region).
  const int sign = invert ? -1 : 1;
  auto g = [&](int xi) { return sign * static_cast<int>(image(xi, y)); };
  int in = x;  // innermost pixel: walk into the region while the level keeps rising
  for (int k = 0; k < max_walk; ++k) {
    const int next = in - step;
    if (next < 0 || next >= w || g(next) <= g(in)) break;
    in = next;
  }
  int out = x + step;  // outermost pixel: walk out while the level keeps falling
  for (int k = 0; k < max_walk; ++k) {
    const int next = out + step;
    if (next < 0 || next >= w || g(next) >= g(out)) break;
    out = next;
  }
  const float a = static_cast<float>(g(in)), b = static_cast<float>(g(out));
  if (!(a - b >= min_contrast)) return NAN;
  float sum = 0;
  for (int xi = in;; xi += step) {
    sum += std::clamp((g(xi) - b) / (a - b), 0.f, 1.f);
    if (xi == out) break;
  }
  return static_cast<float>(in) + step * (sum - 0.5f);
}

namespace {

// Traces `bin` (the region of `image` inside `roi`, nonzero = region) and fills `out` with the
// contours, their normals and sub-pixel crossings. `out`'s contours are reused.
void TraceBinary(ImageView<const uint8_t> image, const cv::Mat& bin, const cv::Rect& roi,
                 const TraceOptions& options, std::vector<std::vector<cv::Point>>& traced,
                 std::vector<cv::Vec4i>& hierarchy, std::vector<Contour>& out) {
  const int w = image.width();
  auto inside = [&](int x, int y) {
    return roi.contains(cv::Point(x, y)) && bin.at<uint8_t>(y - roi.y, x - roi.x) != 0;
  };
  cv::findContours(bin, traced, hierarchy, cv::RETR_CCOMP, cv::CHAIN_APPROX_NONE, roi.tl());

  const float level = options.threshold - 0.5f;  // the grey level between region and outside
  const int k = options.normal_half_window;
  size_t count = 0;
  for (size_t c = 0; c < traced.size(); ++c) {
    const std::vector<cv::Point>& pts = traced[c];
    const int n = static_cast<int>(pts.size());
    if (n < options.min_points || (options.outer_only && hierarchy[c][3] >= 0)) continue;
    if (out.size() <= count) out.emplace_back();
    Contour& contour = out[count++];
    contour.hole = hierarchy[c][3] >= 0;
    contour.pixels.resize(n);
    contour.points.resize(n);
    contour.normals.resize(n);
    contour.crossing.resize(n);
    double area2 = 0;
    contour.min_x = contour.max_x = pts[0].x;
    contour.min_y = contour.max_y = pts[0].y;
    for (int i = 0; i < n; ++i) {
      const cv::Point& a = pts[i];
      const cv::Point& b = pts[i + 1 < n ? i + 1 : 0];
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
    int i0 = -k, i1 = k;  // the tangent's ends, i -+ k around the closed contour
    while (i0 < 0) i0 += n;
    while (i1 >= n) i1 -= n;
    for (int i = 0; i < n; ++i) {
      const cv::Point& p0 = pts[i0];
      const cv::Point& p1 = pts[i1];
      if (++i0 == n) i0 = 0;
      if (++i1 == n) i1 = 0;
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
      contour.crossing[i] = outside ? 1 : 0;
      if (outside && options.subpixel) {
        const float g0 = image(x, y), g1 = image(xn, y);
        const float offset = g0 != g1 ? std::clamp((g0 - level) / (g0 - g1), 0.f, 1.f) : 0.5f;
        xs = static_cast<float>(x) + sx * offset;
        if (options.area_subpixel) {
          const float area = EdgeByArea(image, x, y, sx, options.invert);
          if (std::isfinite(area)) xs = area;
        }
      }
      contour.points[i] = Eigen::Vector2f(xs, static_cast<float>(y));
      sum += contour.points[i];
    }
    contour.centroid = sum / static_cast<float>(n);
  }
  out.resize(count);
}

// out[i] = 255 where in[i] is in the region (>= t, or < t when inverted), else 0 (vectorised:
// the bounds are locals and the pointers do not alias).
void ThresholdRun(const uint8_t* __restrict in, uint8_t* __restrict out, int n, uint8_t t,
                  bool invert) {
  if (invert) {
    for (int i = 0; i < n; ++i) out[i] = in[i] < t ? 255 : 0;
  } else {
    for (int i = 0; i < n; ++i) out[i] = in[i] >= t ? 255 : 0;
  }
}

// ThresholdRun over a whole row that also ORs the row into `columns` and says whether any pixel
// of the row is in the region.
bool ThresholdRowAny(const uint8_t* __restrict in, uint8_t* __restrict out,
                     uint8_t* __restrict columns, int n, uint8_t t, bool invert) {
  ThresholdRun(in, out, n, t, invert);
  uint8_t any = 0;
  for (int i = 0; i < n; ++i) {
    columns[i] |= out[i];
    any |= out[i];
  }
  return any != 0;
}

void CheckTraceInputs(ImageView<const uint8_t> image, const TraceOptions& options) {
  options.Check();
  FF_CHECK(!image.empty(), "TraceContours: empty image");
}

}  // namespace

void ContourTracer::Trace(ImageView<const uint8_t> image, ImageView<const uint8_t> mask,
                          const TraceOptions& options, std::vector<Contour>& out) {
  CheckTraceInputs(image, options);
  FF_CHECK(mask.empty() || (mask.width() == image.width() && mask.height() == image.height()),
           "TraceContours: mask is ", mask.width(), "x", mask.height(), ", image ", image.width(),
           "x", image.height());
  Scratch& s = *scratch_;
  if (mask.empty()) {
    // One pass: the threshold, and which rows and columns hold region pixels; only their
    // bounding box is traced (the same contours: the region lies inside it).
    const int w = image.width(), h = image.height();
    s.bin.resize(static_cast<size_t>(w) * h);
    s.columns.assign(w, 0);
    const uint8_t t = static_cast<uint8_t>(options.threshold);
    int y0 = h, y1 = -1;
    for (int y = 0; y < h; ++y) {
      if (ThresholdRowAny(image.row(y), s.bin.data() + static_cast<size_t>(y) * w,
                          s.columns.data(), w, t, options.invert)) {
        y0 = std::min(y0, y);
        y1 = y;
      }
    }
    if (y1 < 0) {
      out.clear();
      return;
    }
    int x0 = 0, x1 = w - 1;
    while (s.columns[x0] == 0) ++x0;
    while (s.columns[x1] == 0) --x1;
    const cv::Rect roi(x0, y0, x1 - x0 + 1, y1 - y0 + 1);
    const cv::Mat bin = cv::Mat(h, w, CV_8UC1, s.bin.data())(roi);
    TraceBinary(image, bin, roi, options, s.traced, s.hierarchy, out);
    return;
  }
  // With a mask only its bounding box is thresholded and traced; `bin` covers `roi`.
  const cv::Rect roi = cv::boundingRect(ToMat(mask));
  if (roi.empty()) {
    out.clear();
    return;
  }
  s.bin.resize(static_cast<size_t>(roi.area()));
  cv::Mat bin(roi.height, roi.width, CV_8UC1, s.bin.data());
  // Region = value >= threshold (bright) or value < threshold (dark).
  cv::threshold(ToMat(image)(roi), bin, options.threshold - 1, 255,
                options.invert ? cv::THRESH_BINARY_INV : cv::THRESH_BINARY);
  cv::bitwise_and(bin, ToMat(mask)(roi), bin);
  TraceBinary(image, bin, roi, options, s.traced, s.hierarchy, out);
}

void ContourTracer::Trace(ImageView<const uint8_t> image, const SpanMask& mask,
                          const TraceOptions& options, std::vector<Contour>& out) {
  CheckTraceInputs(image, options);
  FF_CHECK(mask.width() == image.width() && mask.height() == image.height(),
           "TraceContours: span mask is ", mask.width(), "x", mask.height(), ", image ",
           image.width(), "x", image.height());
  FF_CHECK(mask.finished(), "TraceContours: the span mask is not finished (SpanMask::Finish)");
  if (mask.empty()) {
    out.clear();
    return;
  }
  const std::vector<SpanMask::Span>& spans = mask.spans();
  const cv::Rect roi(mask.min_x(), spans.front().y, mask.max_x() - mask.min_x() + 1,
                     spans.back().y - spans.front().y + 1);
  Scratch& s = *scratch_;
  s.bin.resize(static_cast<size_t>(roi.area()));
  // One pass over the region of interest: 0 outside the spans, the threshold inside them.
  const uint8_t t = static_cast<uint8_t>(options.threshold);
  size_t k = 0;
  for (int y = roi.y; y < roi.y + roi.height; ++y) {
    uint8_t* b = s.bin.data() + static_cast<size_t>(y - roi.y) * roi.width - roi.x;  // b[x]
    const uint8_t* g = image.row(y);
    int x = roi.x;
    for (; k < spans.size() && spans[k].y == y; ++k) {
      const SpanMask::Span& span = spans[k];
      std::fill(b + x, b + span.x0, uint8_t{0});
      ThresholdRun(g + span.x0, b + span.x0, span.x1 - span.x0 + 1, t, options.invert);
      x = span.x1 + 1;
    }
    std::fill(b + x, b + roi.x + roi.width, uint8_t{0});
  }
  const cv::Mat bin(roi.height, roi.width, CV_8UC1, s.bin.data());
  TraceBinary(image, bin, roi, options, s.traced, s.hierarchy, out);
}

void TraceContours(ImageView<const uint8_t> image, ImageView<const uint8_t> mask,
                   const TraceOptions& options, std::vector<Contour>& out) {
  ContourTracer().Trace(image, mask, options, out);
}

void SpanMask::Reset(int width, int height) {
  FF_CHECK(width > 0 && height > 0, "SpanMask: empty size");
  width_ = width;
  height_ = height;
  spans_.clear();
  min_x_ = 0;
  max_x_ = -1;
  finished_ = true;
}

void SpanMask::AddConvexHull(const Contour& contour, int erode_px) {
  FF_CHECK(width_ > 0, "SpanMask: Reset before adding hulls");
  FF_CHECK(erode_px >= 0 && erode_px <= 64, "SpanMask: erode_px must be in 0..64");
  finished_ = false;
  if (contour.pixels.size() < 3) return;
  // The hull of the pixels is the hull of each row's leftmost and rightmost pixel (a traced
  // contour has pixels in every row of its bounding box); those come sorted by (y, x), so the
  // monotone chain needs no sort (cv::convexHull sorts all the contour's pixels). Collinear
  // points are dropped, as cv::convexHull drops them.
  const int y0 = contour.min_y, rows = contour.max_y - contour.min_y + 1;
  first_.assign(rows, std::numeric_limits<int>::max());
  last_.assign(rows, std::numeric_limits<int>::min());
  for (const Eigen::Vector2i& p : contour.pixels) {
    const int r = p.y() - y0;
    FF_CHECK(r >= 0 && r < rows, "SpanMask: a contour pixel outside the contour's bounding box");
    first_[r] = std::min(first_[r], p.x());
    last_[r] = std::max(last_[r], p.x());
  }
  points_.clear();
  for (int r = 0; r < rows; ++r) {
    if (first_[r] > last_[r]) continue;
    points_.push_back(first_[r]), points_.push_back(y0 + r);
    if (last_[r] != first_[r]) points_.push_back(last_[r]), points_.push_back(y0 + r);
  }
  const int np = static_cast<int>(points_.size() / 2);
  if (np < 3) return;
  // Andrew's monotone chain over the (y, x)-sorted points: one chain each side.
  hull_.resize(4 * static_cast<size_t>(np) + 4);
  auto cross = [&](int o, int a, int b) {  // (A - O) x (B - O), hull_ entries
    const int64_t ax = hull_[2 * a] - hull_[2 * o], ay = hull_[2 * a + 1] - hull_[2 * o + 1];
    const int64_t bx = hull_[2 * b] - hull_[2 * o], by = hull_[2 * b + 1] - hull_[2 * o + 1];
    return ax * by - ay * bx;
  };
  int nh = 0;
  auto push = [&](int i) {
    hull_[2 * nh] = points_[2 * i];
    hull_[2 * nh + 1] = points_[2 * i + 1];
    ++nh;
  };
  for (int i = 0; i < np; ++i) {  // one side
    push(i);
    while (nh >= 3 && cross(nh - 3, nh - 2, nh - 1) <= 0) {
      hull_[2 * (nh - 2)] = hull_[2 * (nh - 1)];
      hull_[2 * (nh - 2) + 1] = hull_[2 * (nh - 1) + 1];
      --nh;
    }
  }
  const int side = nh + 1;
  for (int i = np - 2; i >= 0; --i) {  // the other side, back to the first point
    push(i);
    while (nh >= side + 1 && cross(nh - 3, nh - 2, nh - 1) <= 0) {
      hull_[2 * (nh - 2)] = hull_[2 * (nh - 1)];
      hull_[2 * (nh - 2) + 1] = hull_[2 * (nh - 1) + 1];
      --nh;
    }
  }
  --nh;  // the last point is the first one again
  if (nh < 3) return;
  const cv::Mat hull(nh, 1, CV_32SC2, hull_.data());
  const cv::Rect box = cv::boundingRect(hull) & cv::Rect(0, 0, width_, height_);
  if (box.empty()) return;
  for (int i = 0; i < nh; ++i) hull_[2 * i] -= box.x, hull_[2 * i + 1] -= box.y;
  fill_.assign(static_cast<size_t>(box.area()), 0);
  cv::Mat one(box.height, box.width, CV_8UC1, fill_.data());
  cv::fillConvexPoly(one, hull, cv::Scalar(255));
  // Each row of the filled hull is one interval [first, last] (last < first: empty).
  first_.resize(box.height);
  last_.resize(box.height);
  for (int r = 0; r < box.height; ++r) {
    const uint8_t* row = fill_.data() + static_cast<size_t>(r) * box.width;
    const void* a = std::memchr(row, 255, box.width);
    if (a == nullptr) {
      first_[r] = 0;
      last_[r] = -1;
      continue;
    }
    first_[r] = static_cast<int>(static_cast<const uint8_t*>(a) - row);
    last_[r] = static_cast<int>(static_cast<const uint8_t*>(memrchr(row, 255, box.width)) - row);
  }
  // Erosion by the (2 e + 1) square, outside the box = background: pixel (x, r) stays when every
  // row r' in [r - e, r + e] lies in the box and holds [x - e, x + e].
  const int e = erode_px;
  for (int r = e; r + e < box.height; ++r) {
    int lo = std::numeric_limits<int>::min(), hi = std::numeric_limits<int>::max();
    for (int q = r - e; q <= r + e && lo <= hi; ++q) {
      lo = std::max(lo, first_[q] + e);
      hi = std::min(hi, last_[q] - e);
    }
    if (lo > hi) continue;
    spans_.push_back(Span{box.y + r, box.x + lo, box.x + hi});
  }
}

void SpanMask::Finish() {
  if (finished_) return;
  std::sort(spans_.begin(), spans_.end(), [](const Span& a, const Span& b) {
    return a.y != b.y ? a.y < b.y : a.x0 < b.x0;
  });
  size_t m = 0;
  for (size_t i = 0; i < spans_.size(); ++i) {
    if (m > 0 && spans_[m - 1].y == spans_[i].y && spans_[i].x0 <= spans_[m - 1].x1 + 1) {
      spans_[m - 1].x1 = std::max(spans_[m - 1].x1, spans_[i].x1);
    } else {
      spans_[m++] = spans_[i];
    }
  }
  spans_.resize(m);
  min_x_ = width_;
  max_x_ = -1;
  for (const Span& s : spans_) {
    min_x_ = std::min(min_x_, s.x0);
    max_x_ = std::max(max_x_, s.x1);
  }
  finished_ = true;
}

void SpanMask::Render(Image<uint8_t>& mask) const {
  FF_CHECK(finished_, "SpanMask::Render: not finished (SpanMask::Finish)");
  mask.resize(width_, height_);
  mask.fill(0);
  for (const Span& s : spans_) std::fill(mask.row(s.y) + s.x0, mask.row(s.y) + s.x1 + 1, 255);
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
