// Depth map processing shared by every depth pipeline (KinectFusion step 1, thesis 5.2.3):
// bilateral filter, discontinuity-aware pyramid, vertex and normal maps.
//
// Depth is float metres, 0 = invalid. Vertex maps hold camera-frame points (z = 0 marks an
// invalid vertex); normal maps hold unit normals (the zero vector marks an invalid normal).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "ff/core/image.h"
#include "ff/core/intrinsics.h"

namespace ff {

using VertexMap = Image<Eigen::Vector3f>;
using NormalMap = Image<Eigen::Vector3f>;

struct BilateralOptions {
  int radius_px = 3;              // window half-size, pixels (7x7 at 3)
  float sigma_space_px = 4.5f;    // spatial Gaussian sigma, pixels (Newcombe et al. 2011)
  float sigma_depth_m = 0.03f;    // range Gaussian sigma, metres
  void Check() const;
};

/// Edge-preserving smoothing of a depth map. Invalid pixels stay invalid and never contribute.
/// `dst` must have the size of `src` and must not alias it.
void BilateralFilterDepth(ImageView<const float> src, ImageView<float> dst,
                          const BilateralOptions& options);

/// Halves a depth map: each output pixel averages the valid pixels of its 2x2 block that lie
/// within `max_diff_m` of the block's first valid pixel (no averaging across depth edges).
/// `dst` is resized to (w / 2, h / 2).
void DownsampleDepth(ImageView<const float> src, Image<float>& dst, float max_diff_m);

/// Halves a depth map keeping each 2x2 block's nearest surface: the mean of the block's valid
/// samples within `max_diff_m` of its nearest one (0 where none is valid). At a silhouette the
/// result holds the nearer surface's depth, never a blend of it and what lies behind (which
/// DownsampleDepth with a wide threshold makes: points in the gap between a fingertip and the
/// surface under it). Throws ff::Error unless max_diff_m > 0.
void HalveDepthNearestSurface(ImageView<const float> src, float max_diff_m, Image<float>& dst);

/// Camera-frame vertex map from a depth map (same size as `depth`, z = 0 where invalid).
void ComputeVertexMap(ImageView<const float> depth, const Intrinsics& intrinsics,
                      ImageView<Eigen::Vector3f> vertices);

/// Normal map by central differences of the vertex map, oriented toward the camera (n.z < 0
/// for a camera-frame map). Zero where a neighbour is missing or the depth jumps by more than
/// `max_depth_jump_m` (silhouette edges).
void ComputeNormalMap(ImageView<const Eigen::Vector3f> vertices,
                      ImageView<Eigen::Vector3f> normals, float max_depth_jump_m = 0.05f);

/// The same for a vertex map in any frame (a raycast's world-frame map): `depth` (camera z,
/// 0 = missing) decides which neighbours exist and where the depth jumps, and the normals face
/// `camera`, the camera centre in the vertices' frame.
void ComputeNormalMap(ImageView<const Eigen::Vector3f> vertices, ImageView<const float> depth,
                      const Eigen::Vector3f& camera, ImageView<Eigen::Vector3f> normals,
                      float max_depth_jump_m);

}  // namespace ff
