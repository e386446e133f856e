// Step 4 of KinectFusion (thesis 5.2.3, Listing 4): raycasting the TSDF.
//
// Rays march from the camera, jump over empty 8^3 blocks, take steps proportional to the TSDF
// in free space, and refine the zero crossing by linear interpolation of trilinear samples;
// normals come from the TSDF gradient at the crossing, or (RaycastOptions::vertex_normals, the
// tracking raycast's default) from central differences of the raycast's own vertex map, with
// the gradient only where a neighbour is missing or across a depth jump. Output: world-frame
// vertex and normal maps (the model that the next frame's ICP aligns to) and shaded renders
// from any pose.
#pragma once

#include <Eigen/Core>

#include "ff/core/depth_processing.h"
#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"
#include "ff/fusion/options.h"
#include "ff/fusion/tsdf_volume.h"

namespace ff::fusion {

/// The model as seen from one pose: world-frame points and normals (z = 0 / zero = no hit) and
/// the camera-frame depth of each hit (0 = no hit).
struct ModelMaps {
  VertexMap vertices;  // world frame
  NormalMap normals;   // world frame, unit, facing the camera
  Image<float> depth;  // camera-frame z, metres
  Intrinsics intrinsics;
  Rigid3d world_from_cam;
};

/// Casts one ray per pixel of `intrinsics` (pinhole) from `world_from_cam` into `volume`.
/// `truncation_m` must be the integration truncation (it scales the free-space steps).
/// `start_hint` (optional, same size as the output, depth in metres) says where each ray's
/// surface is expected (the live measurement, or the previous raycast): the ray then starts
/// `options.hint_margin_m` before it instead of at the volume's entry; 0 = no hint (march the
/// whole ray), negative = skip the ray (no hit). A surface more
/// than the margin in front of the hint is missed for that frame (the ray enters from behind
/// and reports no hit), so the pipeline passes the nearer of measurement and previous model.
void Raycast(const TsdfVolume& volume, const Intrinsics& intrinsics, const Rigid3d& world_from_cam,
             float truncation_m, const RaycastOptions& options, ModelMaps& out,
             const Image<float>* start_hint = nullptr);

/// The tracking raycast's start hint: per pixel the nearer of the live depth and the previous
/// raycast's depth (whichever exists); -1 (skip) where both are missing: ICP pairs each live
/// vertex with the model pixel it projects to, which lies within a pixel or two of a live
/// measurement or of last frame's model, so those rays would find nothing ICP uses.
void ComputeRaycastHint(ImageView<const float> live_depth, ImageView<const float> previous_depth,
                        Image<float>& hint);

/// The TSDF gradient (not normalised, per voxel) at grid position `g` (voxel centres at
/// integers, as TsdfVolume::SampleTrilinearGrid): central differences of trilinear samples one
/// voxel apart along each axis. Where one side is unobserved (a steep or curved surface: the
/// voxels a voxel or two behind it lie beyond the truncation band and were never integrated),
/// a one-sided difference from `g` itself stands in, so such surfaces do not come out as holes.
/// False when some axis has neither (the raycast then falls back to voxel differences).
bool CrossingGradient(const TsdfVolume& volume, const Eigen::Vector3f& g, Eigen::Vector3f& gradient);

/// Phong shading of model maps with a light at the camera (grey material), 8-bit RGB.
void ShadePhong(const ModelMaps& maps, Image<Rgb8>& out);
/// Normals as colours ((n + 1) / 2), the usual KinectFusion debug view.
void ShadeNormals(const ModelMaps& maps, Image<Rgb8>& out);

}  // namespace ff::fusion
