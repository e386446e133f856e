#include "ff/retrodepth/kinectlight.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "ff/contour/postprocess.h"
#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff::retrodepth {
namespace {

// Median of the foreground depths in the 3x3 window around (x, y); 0 when there are none.
float WindowMedian(ImageView<const float> depth, ImageView<const uint8_t> mask, int x, int y) {
  float v[9];
  int n = 0;
  for (int dy = -1; dy <= 1; ++dy) {
    for (int dx = -1; dx <= 1; ++dx) {
      const int u = x + dx, w = y + dy;
      if (u < 0 || w < 0 || u >= depth.width() || w >= depth.height()) continue;
      if (mask(u, w) && depth(u, w) > 0) v[n++] = depth(u, w);
    }
  }
  if (n == 0) return 0;
  std::nth_element(v, v + n / 2, v + n);
  return v[n / 2];
}

// Least-squares plane through `points` (camera frame) as a WidgetPlane.
WidgetPlane FitPlane(const std::vector<Eigen::Vector3f>& points) {
  Contour3D c;
  c.points = points;
  return FitWidgetPlane(c, 100);
}

}  // namespace

void KinectLightOptions::Check() const {
  FF_CHECK(width >= 16 && height >= 16 && width <= 4096 && height <= 4096,
           "KinectLightOptions: width and height must be in 16..4096");
  FF_CHECK(std::isfinite(fx) && fx > 1, "KinectLightOptions: fx must be > 1 px");
  noise.Check();
  FF_CHECK(background_frames >= 1 && background_frames <= 64,
           "KinectLightOptions: background_frames in 1..64");
  FF_CHECK(std::isfinite(min_height_m) && min_height_m > 0 && min_height_m < 0.2f,
           "KinectLightOptions: min_height_m must be in (0, 0.2) m");
  FF_CHECK(inward_px >= 0 && inward_px <= 16, "KinectLightOptions: inward_px in 0..16");
  FF_CHECK(search_px >= 0 && search_px <= 16, "KinectLightOptions: search_px in 0..16");
  FF_CHECK(smooth_window >= 1 && smooth_window % 2 == 1 && smooth_window <= 201,
           "KinectLightOptions: smooth_window must be odd, 1..201");
  FF_CHECK(min_contour_points >= 8, "KinectLightOptions: min_contour_points must be >= 8");
}

KinectBackground BuildKinectBackground(const std::vector<Image<float>>& frames,
                                       const Intrinsics& K) {
  FF_CHECK(!frames.empty(), "BuildKinectBackground: no frames");
  const int w = frames[0].width(), h = frames[0].height();
  FF_CHECK(w == K.width && h == K.height, "BuildKinectBackground: frames are ", w, "x", h,
           ", the intrinsics ", K.width, "x", K.height);
  for (const Image<float>& f : frames) {
    FF_CHECK(f.width() == w && f.height() == h, "BuildKinectBackground: frames differ in size");
  }
  KinectBackground bg;
  bg.depth.resize(w, h);
  const int n = static_cast<int>(frames.size());
  ParallelFor(0, h, [&](int y) {
    std::vector<float> v;
    v.reserve(n);
    for (int x = 0; x < w; ++x) {
      v.clear();
      for (const Image<float>& f : frames) {
        const float z = f(x, y);
        if (std::isfinite(z) && z > 0) v.push_back(z);
      }
      float z = 0;
      if (2 * static_cast<int>(v.size()) >= n && !v.empty()) {
        std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
        z = v[v.size() / 2];
      }
      bg.depth(x, y) = z;
    }
  });
  // Plane: every 4th pixel of the central half, then refit without the points off the plane
  // (objects standing on the table).
  std::vector<Eigen::Vector3f> pts;
  for (int y = h / 4; y < 3 * h / 4; y += 4) {
    for (int x = w / 4; x < 3 * w / 4; x += 4) {
      const float z = bg.depth(x, y);
      if (z > 0) pts.push_back(K.unproject(static_cast<float>(x), static_cast<float>(y), z));
    }
  }
  bg.plane = FitPlane(pts);
  if (bg.plane.valid) {
    std::vector<Eigen::Vector3f> inliers;
    for (const Eigen::Vector3f& p : pts) {
      if (std::abs(bg.plane.Distance(p)) < 0.01f) inliers.push_back(p);
    }
    bg.plane = FitPlane(inliers);
  }
  return bg;
}

void SegmentForeground(ImageView<const float> depth, ImageView<const float> background,
                       float min_height_m, Image<uint8_t>& mask) {
  FF_CHECK(depth.width() == background.width() && depth.height() == background.height(),
           "SegmentForeground: depth is ", depth.width(), "x", depth.height(), ", background ",
           background.width(), "x", background.height());
  mask.resize(depth.width(), depth.height());
  ParallelFor(0, depth.height(), [&](int y) {
    for (int x = 0; x < depth.width(); ++x) {
      const float z = depth(x, y), b = background(x, y);
      mask(x, y) = (z > 0 && b > 0 && z < b - min_height_m) ? 255 : 0;
    }
  });
}

Contour3D LiftContour(const contour::Contour& c, ImageView<const float> depth,
                      ImageView<const uint8_t> mask, const Intrinsics& K,
                      const KinectLightOptions& options) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  Contour3D out;
  out.contour = c;
  const int n = c.size();
  out.depth_m.assign(n, nan);
  out.matched = 0;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2f p = c.pixels[i].cast<float>();
    const Eigen::Vector2f in = -c.normals[i];
    for (int t = options.inward_px; t <= options.inward_px + options.search_px; ++t) {
      const Eigen::Vector2f q = p + in * static_cast<float>(t);
      const int x = static_cast<int>(std::lround(q.x())), y = static_cast<int>(std::lround(q.y()));
      if (x < 0 || y < 0 || x >= depth.width() || y >= depth.height() || !mask(x, y)) continue;
      const float z = WindowMedian(depth, mask, x, y);
      if (z > 0) {
        out.depth_m[i] = z;
        ++out.matched;
        break;
      }
    }
  }
  out.points.assign(n, Eigen::Vector3f::Constant(nan));
  out.raw_depth_m = out.depth_m;
  if (out.matched == 0) return out;
  contour::SmoothAlongContour(options.smooth_window, out.depth_m);
  contour::FillGaps(out.depth_m);
  for (int i = 0; i < n; ++i) {
    out.points[i] = K.unproject(c.points[i].x(), c.points[i].y(), out.depth_m[i]);
  }
  return out;
}

KinectLight::KinectLight(const KinectLightOptions& options, KinectBackground background)
    : options_(options), background_(std::move(background)) {
  options_.Check();
  FF_CHECK(background_.depth.width() == options_.width &&
               background_.depth.height() == options_.height,
           "KinectLight: the background is ", background_.depth.width(), "x",
           background_.depth.height(), ", the camera ", options_.width, "x", options_.height);
}

void KinectLight::Process(ImageView<const float> depth, std::vector<Contour3D>& out) {
  FF_CHECK(depth.width() == options_.width && depth.height() == options_.height,
           "KinectLight: depth map is ", depth.width(), "x", depth.height(), ", expected ",
           options_.width, "x", options_.height);
  // 2. Segmentation against the background.
  SegmentForeground(depth, background_.depth, options_.min_height_m, mask_);
  // 3. Contours of the foreground (outer borders only: the hand's silhouette).
  contour::TraceOptions trace;
  trace.threshold = 128;
  trace.min_points = options_.min_contour_points;
  contour::TraceContours(mask_, ImageView<const uint8_t>(), trace, contours_);
  contours_.erase(std::remove_if(contours_.begin(), contours_.end(),
                                 [](const contour::Contour& c) { return c.hole; }),
                  contours_.end());
  std::sort(contours_.begin(), contours_.end(),
            [](const contour::Contour& a, const contour::Contour& b) { return a.size() > b.size(); });
  // 4. Depth from inside the silhouette.
  const Intrinsics K = options_.intrinsics();
  out.clear();
  for (const contour::Contour& c : contours_) {
    Contour3D c3 = LiftContour(c, depth, mask_, K, options_);
    if (c3.matched > 0) out.push_back(std::move(c3));
  }
}

SimKinect::SimKinect(const KinectLightOptions& options)
    : options_(options), camera_((options.Check(), options.intrinsics())) {}

void SimKinect::Render(const sim::SceneTracer& tracer, const Rigid3d& world_from_cam,
                       int64_t frame, Image<float>& depth) {
  camera_.Render(tracer, world_from_cam, view_, false);
  sim::ApplyKinectNoise(tracer, camera_, world_from_cam, view_, options_.noise, options_.seed,
                        frame, depth, scratch_);
}

KinectBackground SimKinect::CaptureBackground(const sim::SceneTracer& tracer,
                                              const Rigid3d& world_from_cam) {
  std::vector<Image<float>> frames(options_.background_frames);
  // Negative frame indices: the background draws never repeat a user trial's noise.
  for (int i = 0; i < options_.background_frames; ++i) Render(tracer, world_from_cam, -1 - i, frames[i]);
  return BuildKinectBackground(frames, options_.intrinsics());
}

}  // namespace ff::retrodepth
