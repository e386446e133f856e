#include "ff/retrodepth/pipeline.h"

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <exception>
#include <limits>

#include "ff/core/error.h"

namespace ff::retrodepth {
namespace {

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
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

void RetroDepth::LiftContour(std::vector<contour::Contour>& left,
                             const contour::ContourDisparities& disparities, int c,
                             Contour3D& o) const {
  const float fb = static_cast<float>(rectified_.fx * baseline_m_);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::swap(o.contour, left[c]);  // no copy: `left` is traced anew next time
  const std::vector<float>& d = disparities.disparity[c];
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

// One OpenMP team of (up to) two threads for the whole pair, so that the threads are woken once
// per pair (not per step) and the work is split where it is:
//  1. per view (thread = view): trace the bright contours (the widgets' outer borders), their
//     shrunk hulls, the dark contours inside them; bucket both passes' crossings by scanline;
//  2. (barrier) the DP of both passes, the rows split in two halves of equal DP work;
//  3. (barrier) post-processing and lifting, whole contours given to the less loaded thread.
// With one thread (e.g. inside another parallel region) the same steps run one after the other.
// A step that throws is carried out of the team (a body must not throw across OpenMP) and
// rethrown; the other steps are skipped.
void RetroDepth::Process(ImageView<const uint8_t> left, ImageView<const uint8_t> right,
                         RetroDepthFrame& out) {
  const int w = rectified_.width, h = rectified_.height;
  FF_CHECK(left.width() == w && left.height() == h && right.width() == w && right.height() == h,
           "RetroDepth: images are ", left.width(), "x", left.height(), " and ", right.width(), "x",
           right.height(), ", the rectified size is ", w, "x", h);
  contour::TraceOptions bright = options_.background;
  bright.outer_only = true;  // widgets are the outer borders; holes are the dark things on them
  std::exception_ptr error[2];
  std::atomic<bool> failed{false};
  int matched[2][2] = {{0, 0}, {0, 0}};  // [pass][thread]
  const auto t0 = std::chrono::steady_clock::now();
  auto t1 = t0;
  auto run = [&](int thread, auto&& step) {
    if (failed.load()) return;
    try {
      step();
    } catch (...) {
      error[thread] = std::current_exception();
      failed = true;
    }
  };
  const int team = std::min(2, omp_get_max_threads());  // one thread per view at most
#pragma omp parallel num_threads(team)
  {
    const int thread = omp_get_thread_num(), threads = omp_get_num_threads();
    // 1. Tracing, per view.
    for (int view = thread; view < 2; view += threads) {
      run(thread, [&] {
        const ImageView<const uint8_t> image = view == 0 ? left : right;
        tracer_[view].Trace(image, ImageView<const uint8_t>(), bright, bright_[view]);
        hulls_[view].Reset(w, h);
        for (const contour::Contour& c : bright_[view]) {
          hulls_[view].AddConvexHull(c, options_.hull_erode_px);
        }
        hulls_[view].Finish();
        tracer_[view].Trace(image, hulls_[view], options_.foreground, dark_[view]);
        contour::BucketCrossings(bright_[view], view, h, options_.stereo, buckets_[0]);
        contour::BucketCrossings(dark_[view], view, h, options_.stereo, buckets_[1]);
        if (view == 0) {
          contour::ResetDisparities(bright_[0], disparities_[0]);
          contour::ResetDisparities(dark_[0], disparities_[1]);
        }
      });
    }
#pragma omp barrier
    // 2. Contour stereo, both passes, rows split between the threads. Thread 0 also sizes the
    // output and hands out the contours of step 3 (largest first, to the less loaded thread).
    run(thread, [&] {
      if (thread == 0) {
        t1 = std::chrono::steady_clock::now();
        out.widgets.resize(bright_[0].size());
        out.foreground.resize(dark_[0].size());
        jobs_.clear();
        for (int pass = 0; pass < 2; ++pass) {
          const int n = static_cast<int>((pass == 0 ? bright_[0] : dark_[0]).size());
          for (int c = 0; c < n; ++c) jobs_.push_back(Job{pass, c, 0});
        }
        auto size = [&](const Job& j) {
          return (j.pass == 0 ? bright_[0] : dark_[0])[j.contour].size();
        };
        std::stable_sort(jobs_.begin(), jobs_.end(),
                         [&](const Job& a, const Job& b) { return size(a) > size(b); });
        int64_t load[2] = {0, 0};
        for (Job& j : jobs_) {
          j.thread = threads == 2 && load[1] < load[0] ? 1 : 0;
          load[j.thread] += size(j);
        }
      }
      for (int pass = 0; pass < 2; ++pass) {
        const int split = threads == 2 ? contour::BalancedRowSplit(buckets_[pass]) : h;
        const int y0 = thread == 0 ? 0 : split, y1 = thread == 0 ? split : h;
        matched[pass][thread] = contour::MatchRows(buckets_[pass], y0, y1, options_.stereo,
                                                   dp_[thread], disparities_[pass]);
      }
    });
#pragma omp barrier
    // 3. Post-processing and lifting, per contour.
    run(thread, [&] {
      for (const Job& j : jobs_) {
        if (j.thread != thread) continue;
        LiftContour(j.pass == 0 ? bright_[0] : dark_[0], disparities_[j.pass], j.contour,
                    (j.pass == 0 ? out.widgets : out.foreground)[j.contour]);
      }
    });
  }
  for (const std::exception_ptr& e : error) {
    if (e) std::rethrow_exception(e);
  }
  for (int pass = 0; pass < 2; ++pass) {
    disparities_[pass].matched = matched[pass][0] + matched[pass][1];
  }
  out.trace_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
  out.stereo_ms = MsSince(t1);
}

}  // namespace ff::retrodepth
