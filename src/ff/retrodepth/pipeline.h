// The RetroDepth online pipeline on a rectified IR stereo pair (thesis 3.3, Fig. 3.6):
//  1. background pass: threshold both images, trace the contours of the bright regions (the
//     retro-reflective widgets), contour stereo (ff::contour), post-processing -> 3D widget
//     silhouettes;
//  2. foreground pass: the convex hull of each widget contour (shrunk by hull_erode_px) masks
//     both images; inside it the dark regions (hands, pens) are traced, matched and
//     post-processed -> 3D silhouettes of the objects over the widgets.
// Output points are in the rectified left camera frame (x right, y down, z forward), metres.
// `RetroDepth::Process` keeps its buffers between frames.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "ff/contour/contour.h"
#include "ff/contour/contour_stereo.h"
#include "ff/contour/postprocess.h"
#include "ff/core/image.h"
#include "ff/core/intrinsics.h"

namespace ff::retrodepth {

struct RetroDepthOptions {
  // Bright widgets (grey >= 100) and dark silhouettes inside them, both with the edges put by
  // area (TraceOptions::area_subpixel: a fixed threshold would shift each view's edge by how
  // bright that camera sees the widget; docs/retrodepth.md, touch).
  contour::TraceOptions background{100, false, 40, 3, true, true};
  contour::TraceOptions foreground{100, true, 30, 3, true, true};
  contour::ContourStereoOptions stereo;
  contour::PostProcessOptions post;
  int hull_erode_px = 3;       // shrink each widget hull so its blurred rim stays outside, px
  int min_matched_points = 8;  // a contour with fewer matched points gets no depth
  void Check() const;
};

/// One contour with its depth: per point depth (metres, NaN where none could be given) and the
/// 3D point in the rectified left camera frame.
struct Contour3D {
  contour::Contour contour;
  std::vector<float> depth_m;
  // Each point's own depth before the smoothing along the contour and the gap filling (RetroDepth:
  // after the invalidation rules 1-2 of 3.3.4; KinectLight: its per-point depth), NaN = none.
  std::vector<float> raw_depth_m;
  std::vector<Eigen::Vector3f> points;  // rectified left camera frame; NaN where depth is NaN
  int matched = 0;                      // points matched by the stereo before post-processing
  bool valid() const { return matched > 0; }
};

struct RetroDepthFrame {
  std::vector<Contour3D> widgets;     // bright contours (outer borders of the widgets)
  std::vector<Contour3D> foreground;  // dark contours inside the widgets' hulls
  // Wall clock of the two phases of Process: tracing (both passes, both views, the hull masks)
  // and stereo (matching, post-processing and lifting, both passes).
  double trace_ms = 0, stereo_ms = 0;
};

class RetroDepth {
 public:
  /// `rectified`: the pinhole intrinsics of both rectified views; `baseline_m`: their distance.
  RetroDepth(const Intrinsics& rectified, double baseline_m, const RetroDepthOptions& options = {});

  /// Runs both passes on a rectified pair (both of the rectified size).
  void Process(ImageView<const uint8_t> left, ImageView<const uint8_t> right, RetroDepthFrame& out);

  const Intrinsics& rectified() const { return rectified_; }
  double baseline_m() const { return baseline_m_; }
  const RetroDepthOptions& options() const { return options_; }

 private:
  // Moves left contour `c` of a pass into `o` with its depths, post-processed and lifted.
  void LiftContour(std::vector<contour::Contour>& left, const contour::ContourDisparities& d,
                   int c, Contour3D& o) const;

  Intrinsics rectified_;
  double baseline_m_;
  RetroDepthOptions options_;
  // Per view (the views are traced on two threads): the tracer, the bright (widget) contours,
  // the widgets' shrunk hulls and the dark contours inside them.
  contour::ContourTracer tracer_[2];
  std::vector<contour::Contour> bright_[2], dark_[2];
  contour::SpanMask hulls_[2];
  // Per pass (0 widgets, 1 foreground): the bucketed crossings and the disparities; per thread
  // the DP buffers.
  contour::ContourStereoScratch buckets_[2], dp_[2];
  contour::ContourDisparities disparities_[2];
  struct Job {
    int pass, contour, thread;
  };
  std::vector<Job> jobs_;  // post-processing and lifting, one contour each
};

}  // namespace ff::retrodepth
