// Step 3 of KinectFusion (thesis 5.2.3, Listing 3): projective TSDF integration.
//
// Each (i, j) column of the grid is swept along z. The range of k whose voxel centres project
// inside the image and lie in front of the farthest measurement is solved analytically per column
// (the constraints are linear in k), so voxels outside the camera frustum cost nothing; the
// inner loop over that range is branch-free and vectorises (gathers from the depth map).
#pragma once

#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"
#include "ff/fusion/options.h"
#include "ff/fusion/tsdf_volume.h"

namespace ff::fusion {

struct IntegrationStats {
  std::size_t voxels_visited = 0;  // voxels whose centre fell inside the frustum range
};

/// Fuses one depth map (metres, 0 = invalid, pinhole `intrinsics`) taken from `world_from_cam`
/// into `volume` with a running weighted average capped at options.max_weight.
/// `max_depth_m` bounds the sweep (pass the frame's largest valid depth).
IntegrationStats IntegrateDepth(ImageView<const float> depth, const Intrinsics& intrinsics,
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
