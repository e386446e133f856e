// Options of the KinectFusion pipeline (thesis 5.2.3), one struct per step, defaults here only.
//
// Units: metres, degrees where the name says so, counts. Each struct's Check() throws ff::Error
// naming the field. `FusionOptions` gathers them and round-trips through JSON (options_json.h).
#pragma once

#include <array>

#include <Eigen/Core>

#include "ff/core/depth_processing.h"

namespace ff::fusion {

/// Step 1: depth map conversion.
struct DepthOptions {
  float min_depth_m = 0.3f;          // nearer measurements are dropped (sensor minimum range)
  float max_depth_m = 4.0f;          // farther ones too (Kinect v1 noise grows with z^2)
  bool undistort = true;             // remove lens distortion when the calibration has it
  BilateralOptions bilateral;        // edge-preserving smoothing at the first ICP level (pixels of that level)
  float pyramid_max_diff_m = 0.09f;  // 3 sigma_depth: no averaging across edges when halving
  float normal_max_jump_m = 0.05f;   // no normals across depth jumps larger than this
  void Check() const;
};

/// Step 2: camera tracking by frame-to-model point-to-plane ICP.
struct TrackingOptions {
  int base_level = 1;  // finest pyramid level ICP runs at (0 = full resolution, 1 = half)
  std::array<int, 3> iterations = {10, 5, 4};  // ICP iterations, fine to coarse level
  float max_distance_m = 0.10f;      // reject correspondences farther apart (Newcombe 2011)
  float max_normal_angle_deg = 20;   // reject correspondences whose normals differ more
  float min_inlier_ratio = 0.5f;     // of the vertices that project onto the model; below -> lost
  float max_condition = 1e6f;        // largest / smallest eigenvalue of J^T J; above -> lost
  float max_translation_m = 0.15f;   // implausible jump per frame -> lost
  float max_rotation_deg = 20;       // implausible rotation per frame -> lost
  float convergence_translation_m = 1e-4f;  // stop iterating a level below this update
  float convergence_rotation_deg = 5e-3f;
  void Check() const;
};

/// Step 3: volumetric integration.
struct VolumeOptions {
  int resolution = 256;            // voxels per axis (multiple of 8, 128..512 typical)
  float size_m = 2.0f;             // edge of the cubic volume (7.8 mm voxels at 256^3): a desk
                                   // or a room corner seen from 0.5-2.5 m
  // The world frame is the first camera's frame (x right, y down, z forward). The volume is
  // centred on that camera's optical axis and its front face lies this far in front of it
  // (PCL KinFu's placement), so the first view looks into the middle of the volume.
  float front_distance_m = 0.4f;
  void Check() const;
};

struct IntegrationOptions {
  float truncation_m = 0.025f;     // mu: the TSDF band half-width (about 3 voxels)
  int max_weight = 64;             // running-average weight cap (adapts to slow change)
  bool integrate_color = false;    // also fuse registered colour (mesh.ply gets vertex colours)
  void Check() const;
};

/// Step 4: raycasting.
struct RaycastOptions {
  float near_m = 0.2f;             // rays start here
  float far_m = 6.0f;              // and give up here
  float step_fraction = 0.8f;      // free-space step = fraction * tsdf * truncation
  // Tracking raycasts start this far before the expected surface (nearer of the live depth and
  // the previous raycast); covers a frame's motion plus sensor noise.
  float hint_margin_m = 0.08f;
  bool use_start_hint = true;      // false: every ray marches from the volume's entry
  // Where the trilinear sample is undefined next to unobserved voxels (just behind a steep or
  // curved surface), march on the nearest voxel's value instead of stepping over: such surfaces
  // stop showing as holes, at some cost in the crossing's precision there (off for tracking;
  // the interaction layer turns it on, as touch needs the surface under a fingertip).
  bool nearest_fallback = false;
  // Normals from the raycast's own vertex map (central differences of the neighbouring hits;
  // the TSDF gradient only at depth edges and image borders) instead of the TSDF gradient at
  // every crossing: about 0.83 of the raycast's time. On for the tracking raycast (ICP's
  // point-to-plane normals, as InfiniTAM's tracker); renders (Pipeline::RaycastModel) and the
  // interaction layer's raycasts turn it off, their shading and touch normals use the
  // gradient's smoother normals.
  bool vertex_normals = true;
  void Check() const;
};

struct FusionOptions {
  DepthOptions depth;
  TrackingOptions tracking;
  VolumeOptions volume;
  IntegrationOptions integration;
  RaycastOptions raycast;
  void Check() const;
};

}  // namespace ff::fusion
