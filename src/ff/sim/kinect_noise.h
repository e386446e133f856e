// KinectNoise: a structured-light depth noise model in the manner of Kinect v1, applied to an
// exact rendered view. Kept apart from the scene so the same scene renders clean and noisy.
//
// The steps, in order, per pixel of exact depth z (metres, camera frame):
//  1. Emitter shadow: the IR emitter sits at `emitter_offset_m` in the camera frame; a point the
//     emitter cannot see (a second ray cast from the emitter is blocked) gets no pattern: hole.
//  2. Grazing angles: the speckle pattern smears when the surface turns away; the dropout
//     probability rises linearly from 0 at `grazing_start_rad` to 1 at `grazing_max_rad`
//     (angle between the surface normal and the viewing ray).
//  3. Depth discontinuities (block matching over a window): a background pixel within
//     `edge_radius_px` of a nearer surface takes the foreground depth with `edge_fatten_prob`
//     (edge fattening), a depth between both with `flying_pixel_prob` (flying pixels), or
//     becomes a hole with `edge_dropout_prob`.
//  4. Disparity noise and quantisation: disparity d = b * fx / z (b = |emitter offset|) gets
//     Gaussian noise and is rounded to 1 / `subpixel_steps` px; z = b * fx / d. The Gaussian's
//     sigma is chosen so that the total axial sigma (noise plus quantisation, q^2 / 12) equals
//     AxialSigma(z) = axial_sigma_at_1m * z^2 (Khoshelham & Elberink 2012: sigma_z ~ z^2).
//  5. Random dropouts with `dropout_prob`, then range limits [min_range_m, max_range_m].
// Deterministic: every random draw is a hash of (seed, frame index, pixel, draw), independent
// of thread scheduling, so the same seed gives the same image.
#pragma once

#include <cstdint>

#include <Eigen/Core>

#include "ff/core/image.h"
#include "ff/core/rigid3.h"
#include "ff/sim/depth_camera.h"
#include "ff/sim/raycast.h"

namespace ff::sim {

struct KinectNoiseOptions {
  // IR emitter position in the depth camera frame, metres (Kinect v1 baseline 7.5 cm).
  Eigen::Vector3d emitter_offset_m{0.075, 0.0, 0.0};
  // Total axial depth noise at 1 m, metres; grows with z^2 (Kinect v1: ~1.5 mm at 1 m).
  double axial_sigma_at_1m = 0.0015;
  // Disparity quantisation: steps per pixel (Kinect v1 reports 1/8 px).
  int subpixel_steps = 8;
  // Grazing-angle dropout ramp between these angles (normal vs viewing ray), radians.
  double grazing_start_rad = 70.0 * M_PI / 180.0;
  double grazing_max_rad = 85.0 * M_PI / 180.0;
  // Neighbourhood radius in which a nearer surface disturbs a pixel, pixels.
  int edge_radius_px = 2;
  // A neighbour counts as a nearer surface when at least this much closer (relative depth).
  double edge_jump_rel = 0.03;
  // At a discontinuity: probability of taking the foreground depth (edge fattening).
  double edge_fatten_prob = 0.5;
  // At a discontinuity: probability of a depth between foreground and background.
  double flying_pixel_prob = 0.15;
  // At a discontinuity: probability of a hole.
  double edge_dropout_prob = 0.15;
  // Uniform random dropout probability anywhere.
  double dropout_prob = 0.002;
  // Range limits, metres: outside is a hole (Kinect v1: 0.4 .. 8 m).
  double min_range_m = 0.4;
  double max_range_m = 8.0;
  // Switches for each step (tests turn single effects on).
  bool shadows = true;
  bool grazing_dropout = true;
  bool edge_effects = true;
  bool axial_noise = true;
  bool quantisation = true;

  /// The model's total axial sigma at depth z, metres.
  double AxialSigma(double z) const { return axial_sigma_at_1m * z * z; }
  void Check() const;
};

/// Scratch buffers reused between frames.
struct KinectNoiseScratch {
  Image<uint8_t> shadowed;
};

/// Writes the noisy depth of `exact` (rendered by `camera` from world_from_cam in `tracer`'s
/// current state) to `noisy`. `seed` and `frame_index` select the random draws.
void ApplyKinectNoise(const SceneTracer& tracer, const DepthCamera& camera,
                      const Rigid3d& world_from_cam, const RenderedView& exact,
                      const KinectNoiseOptions& options, uint64_t seed, int64_t frame_index,
                      Image<float>& noisy, KinectNoiseScratch& scratch);

}  // namespace ff::sim
