// Step 3 of KinectFusion (thesis 5.2.3, Listing 3): projective TSDF integration.
//
// Each (i, j) column of the grid is swept along z. The range of k whose voxel centres project
// inside the image and lie in front of the farthest measurement is solved analytically per column
// (the constraints are linear in k), so voxels outside the camera frustum cost nothing; the
// inner loop over that range is branch-free and vectorises (gathers from the depth map).
// The sweep goes brick by brick, and each 8^3 brick is first bounded against the depth map
// (nearest / farthest valid depth of the 8x8-pixel tiles its footprint covers): a brick whose
// voxels all lie more than the truncation behind every measurement, or that sees no valid
// measurement, is left alone; a brick wholly in free space (every pixel valid and far enough
// behind it) gets the free-space update without the projection and the gather, and is not
// written back once saturated. A brick that is neither is bounded again as four quads of 4 x 4
// columns (half its footprint), and only the quads that are neither are swept. All of this is
// exact: the volume ends up bit-identical to the plain per-column sweep's (fusion_test checks
// this).
#pragma once

#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"
#include "ff/fusion/options.h"
#include "ff/fusion/tsdf_volume.h"

namespace ff::fusion {

struct IntegrationStats {
  std::size_t voxels_visited = 0;  // voxels whose centre fell inside the frustum range
  // Bricks (8^3 voxels) the frame reached, by how IntegrateDepth treated them (see above):
  std::size_t bricks_untouched = 0;  // bounds said no voxel changes: skipped
  std::size_t bricks_free = 0;       // wholly in free space: updated without the projection
  std::size_t bricks_swept = 0;      // bounded again by quads (surface, edges, invalid pixels)
  // The quads (4 x 4 columns of 8 voxels) of the swept bricks, by the same bounds:
  std::size_t quads_untouched = 0;
  std::size_t quads_free = 0;
  std::size_t quads_swept = 0;       // swept voxel by voxel
};

/// Fuses one depth map (metres, 0 = invalid, pinhole `intrinsics`) taken from `world_from_cam`
/// into `volume` with a running weighted average capped at options.max_weight.
/// `max_depth_m` bounds the sweep (pass the frame's largest valid depth).
IntegrationStats IntegrateDepth(ImageView<const float> depth, const Intrinsics& intrinsics,
                                const Rigid3d& world_from_cam, float max_depth_m,
                                const IntegrationOptions& options, TsdfVolume& volume);

/// The same update by the plain per-column sweep over every voxel in the frustum (no brick
/// bounds): the reference IntegrateDepth is checked against, bit for bit.
IntegrationStats IntegrateDepthDense(ImageView<const float> depth, const Intrinsics& intrinsics,
                                     const Rigid3d& world_from_cam, float max_depth_m,
                                     const IntegrationOptions& options, TsdfVolume& volume);

/// Fuses a colour image registered to `depth` (same size, same camera) into the volume's colour
/// channel: a running average (weight capped at 255) over voxels within the truncation band of
/// the measured surface. Only occupied blocks are visited. Enables colour on first use.
void IntegrateColor(ImageView<const float> depth, ImageView<const Rgb8> color,
                    const Intrinsics& intrinsics, const Rigid3d& world_from_cam,
                    float truncation_m, TsdfVolume& volume);

/// The range [k0, k1] of column (i, j) whose voxels may be updated, or k0 > k1 when none.
/// Exposed for tests.
void FrustumColumnRange(const Eigen::Vector3f& a, const Eigen::Vector3f& b,
                        const Intrinsics& intrinsics, float near_m, float far_m, int dim_z,
                        int& k0, int& k1);

}  // namespace ff::fusion
