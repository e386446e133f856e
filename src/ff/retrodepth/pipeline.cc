#include "ff/retrodepth/pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff::retrodepth {
namespace {

// Runs body(0) and body(1) on two threads (the left and right view); a body must not throw
// across OpenMP, so the first exception is carried out and rethrown here.
template <typename Body>
void ForBothViews(Body&& body) {
  std::exception_ptr error[2];
  ParallelFor(0, 2, [&](int view) {
    try {
      body(view);
    } catch (...) {
      error[view] = std::current_exception();
    }
  });
  for (const std::exception_ptr& e : error) {
    if (e) std::rethrow_exception(e);
  }
}

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// The hulls of all outer bright contours (`widget(i)`, i < count), added into one mask.
template <typename Widget>
void HullMask(int count, Widget&& widget, int w, int h, int erode_px, Image<uint8_t>& mask) {
  mask.resize(w, h);
  mask.fill(0);
  for (int i = 0; i < count; ++i) {
    const contour::Contour& c = widget(i);
    if (!c.hole) contour::ConvexHullMask(c, w, h, erode_px, mask, true);
  }
}

}  // namespace

void RetroDepthOptions::Check() const {
  background.Check();
  foreground.Check();
  FF_CHECK(!background.invert, "RetroDepthOptions: the background pass traces bright regions");
  FF_CHECK(foreground.invert,
           "RetroDepthOptions: the foreground pass traces dark regions (invert)");
  stereo.Check();
  post.Check();
  FF_CHECK(hull_erode_px >= 0 && hull_erode_px <= 32, "RetroDepthOptions: hull_erode_px in 0..32");
  FF_CHECK(min_matched_points >= 1, "RetroDepthOptions: min_matched_points must be >= 1");
}

RetroDepth::RetroDepth(const Intrinsics& rectified, double baseline_m,
                       const RetroDepthOptions& options)
    : rectified_(rectified), baseline_m_(baseline_m), options_(options) {
  rectified_.Check();
  FF_CHECK(std::isfinite(baseline_m) && baseline_m > 0, "RetroDepth: baseline_m must be > 0");
  options_.Check();
}

void RetroDepth::Pass(std::vector<contour::Contour>& left,
                      const std::vector<contour::Contour>& right, std::vector<Contour3D>& out) {
  contour::MatchContours(left, right, rectified_.height, options_.stereo, scratch_, disparities_);
  const float fb = static_cast<float>(rectified_.fx * baseline_m_);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  out.resize(left.size());
  for (size_t c = 0; c < left.size(); ++c) {
    Contour3D& o = out[c];
    std::swap(o.contour, left[c]);  // no copy: `left` is traced anew next time
    const std::vector<float>& d = disparities_.disparity[c];
    const int n = o.contour.size();
    o.depth_m.resize(n);
    o.matched = 0;
    for (int i = 0; i < n; ++i) {
      o.depth_m[i] = std::isnan(d[i]) ? nan : fb / d[i];
      o.matched += !std::isnan(d[i]);
    }
    if (o.matched < options_.min_matched_points) {
      o.matched = 0;
      std::fill(o.depth_m.begin(), o.depth_m.end(), nan);
      o.raw_depth_m = o.depth_m;
    } else {
      contour::PostProcessContourDepth(o.contour, options_.post, o.depth_m, &o.raw_depth_m);
    }
    o.points.resize(n);
    for (int i = 0; i < n; ++i) {
      const float z = o.depth_m[i];
      o.points[i] = std::isnan(z)
                        ? Eigen::Vector3f::Constant(nan)
                        : rectified_.unproject(o.contour.points[i].x(), o.contour.points[i].y(), z);
    }
  }
}

void RetroDepth::Process(ImageView<const uint8_t> left, ImageView<const uint8_t> right,
                         RetroDepthFrame& out) {
  const int w = rectified_.width, h = rectified_.height;
  FF_CHECK(left.width() == w && left.height() == h && right.width() == w && right.height() == h,
           "RetroDepth: images are ", left.width(), "x", left.height(), " and ", right.width(), "x",
           right.height(), ", the rectified size is ", w, "x", h);
  // 1. Background pass: the widgets.
  // The two views are traced concurrently (one per core; each trace is single-threaded).
  auto t0 = std::chrono::steady_clock::now();
  ForBothViews([&](int view) {
    contour::TraceContours(view == 0 ? left : right, ImageView<const uint8_t>(),
                           options_.background, view == 0 ? left_ : right_);
  });
  // Widgets are the outer borders; holes are where something dark covers them (foreground).
  auto outer = [](std::vector<contour::Contour>& v) {
    v.erase(std::remove_if(v.begin(), v.end(), [](const contour::Contour& c) { return c.hole; }),
            v.end());
  };
  outer(left_);
  outer(right_);
  Pass(left_, right_, out.widgets);
  out.background_ms = MsSince(t0);

  // 2. Foreground pass: dark silhouettes inside each widget's convex hull.
  t0 = std::chrono::steady_clock::now();
  ForBothViews([&](int view) {
    Image<uint8_t>& mask = view == 0 ? mask_left_ : mask_right_;
    if (view == 0) {  // the left view's widget contours went into out.widgets
      HullMask(
          static_cast<int>(out.widgets.size()),
          [&](int i) -> const contour::Contour& { return out.widgets[i].contour; }, w, h,
          options_.hull_erode_px, mask);
    } else {
      HullMask(
          static_cast<int>(right_.size()),
          [&](int i) -> const contour::Contour& { return right_[i]; }, w, h,
          options_.hull_erode_px, mask);
    }
    contour::TraceContours(view == 0 ? left : right, mask, options_.foreground,
                           view == 0 ? left_ : right_);
  });
  Pass(left_, right_, out.foreground);
  out.foreground_ms = MsSince(t0);
}

}  // namespace ff::retrodepth
