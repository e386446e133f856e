// KinectLight (thesis 3.7): the baseline that feeds RetroDepth's contour + fingertip pipeline
// with contours traced from Kinect depth maps instead of the IR stereo pair.
//
//  1. background: before the user comes, `background_frames` depth maps of the empty table are
//     taken and their per-pixel median kept, plus a plane fitted to them (the table / sheet);
//  2. segmentation: a pixel is foreground when its depth lies at least `min_height_m` in front
//     of the background there (ground-truth free: no object ids, only depth);
//  3. contour: the foreground mask is traced by ff::contour::TraceContours (the same tracer,
//     the same point order and normals as RetroDepth's passes);
//  4. lifting: Kinect depth at a silhouette is unreliable (edge fattening, flying pixels,
//     dropouts), so each contour point takes the median depth of the foreground pixels found
//     `inward_px` .. `inward_px + search_px` pixels inward along its normal; depths are then
//     smoothed and gaps filled along the contour (ff::contour post-processing rules 3-4) and the
//     points unprojected -> Contour3D, ready for FingertipCandidates (widgets.h).
//
// The simulated Kinect (`SimKinect`) renders exact depth with sim::DepthCamera and applies the
// Kinect v1 noise model (sim/kinect_noise.h). Camera frame: x right, y down, z forward; metres.
#pragma once

#include <cstdint>
#include <vector>

#include "ff/contour/contour.h"
#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"
#include "ff/retrodepth/pipeline.h"
#include "ff/retrodepth/widgets.h"
#include "ff/sim/depth_camera.h"
#include "ff/sim/kinect_noise.h"
#include "ff/sim/raycast.h"

namespace ff::retrodepth {

struct KinectLightOptions {
  int width = 640;    // Kinect v1 depth image, pixels
  int height = 480;   // pixels
  double fx = 575;    // focal length (fx = fy), pixels (about 58 deg horizontal field of view)
  sim::KinectNoiseOptions noise;  // the sensor's noise model (simulated Kinect only)
  int background_frames = 8;      // empty-table frames whose per-pixel median is the background
  float min_height_m = 0.006f;  // foreground: at least this far in front of the background (about
                                // 3 sigma of the noise plus one quantisation step at 1 m)
  int inward_px = 2;   // first pixel inward of the silhouette whose depth is trusted, px
  int search_px = 4;   // further pixels inward searched when that one has no depth, px
  int smooth_window = 9;       // sliding mean of the depth along the contour, points (odd)
  int min_contour_points = 40; // shorter foreground contours are noise, points
  uint64_t seed = 5;           // noise seed of the simulated Kinect
  Intrinsics intrinsics() const {
    return Intrinsics(fx, fx, 0.5 * (width - 1), 0.5 * (height - 1), width, height);
  }
  void Check() const;
};

/// The empty scene as the Kinect saw it: per-pixel median depth (0 = never valid) and the plane
/// fitted to it (camera frame; WidgetPlane: normal toward the camera).
struct KinectBackground {
  Image<float> depth;
  WidgetPlane plane;
};

/// Per-pixel median over `frames` (same size, 0 = invalid; a pixel valid in fewer than half the
/// frames stays 0) and a trimmed least-squares plane through the central half of the image
/// (two passes: points farther than 1 cm from the first fit are dropped).
KinectBackground BuildKinectBackground(const std::vector<Image<float>>& frames,
                                       const Intrinsics& K);

/// Step 2: mask = 255 where depth > 0, background > 0 and depth < background - min_height_m.
void SegmentForeground(ImageView<const float> depth, ImageView<const float> background,
                       float min_height_m, Image<uint8_t>& mask);

/// Step 4 for one traced contour of `mask`: depth from inward pixels, smoothing, filling, 3D.
/// `matched` is the number of points that found a depth (0: no depth, points NaN).
Contour3D LiftContour(const contour::Contour& c, ImageView<const float> depth,
                      ImageView<const uint8_t> mask, const Intrinsics& K,
                      const KinectLightOptions& options);

/// The KinectLight front end: depth map in, 3D foreground contours out (largest first).
class KinectLight {
 public:
  KinectLight(const KinectLightOptions& options, KinectBackground background);
  /// `depth`: the Kinect depth map (options.width x options.height, metres, 0 = invalid).
  void Process(ImageView<const float> depth, std::vector<Contour3D>& out);
  const KinectBackground& background() const { return background_; }
  const Image<uint8_t>& mask() const { return mask_; }
  const KinectLightOptions& options() const { return options_; }

 private:
  KinectLightOptions options_;
  KinectBackground background_;
  Image<uint8_t> mask_;
  std::vector<contour::Contour> contours_;
};

/// The simulated Kinect: exact depth from sim::DepthCamera plus the Kinect v1 noise model.
class SimKinect {
 public:
  explicit SimKinect(const KinectLightOptions& options);
  /// Renders `tracer` (in its current state) from world_from_cam; `frame` selects the noise.
  void Render(const sim::SceneTracer& tracer, const Rigid3d& world_from_cam, int64_t frame,
              Image<float>& depth);
  /// The background of KinectLight: `background_frames` renders of `tracer` (the empty scene).
  KinectBackground CaptureBackground(const sim::SceneTracer& tracer, const Rigid3d& world_from_cam);

 private:
  KinectLightOptions options_;
  sim::DepthCamera camera_;
  sim::RenderedView view_;
  sim::KinectNoiseScratch scratch_;
};

}  // namespace ff::retrodepth
