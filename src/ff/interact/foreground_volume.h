// The second, foreground volume (thesis 5.2.2, Fig. 5.14 e, Fig. 5.16): the segmented moving
// foreground (a user's hand and arm) is reconstructed apart from the background, tracked by an
// ICP of its own relative to the camera, and fused with per-voxel adaptive weights.
//
// Frames: the volume lives in a foreground frame `fg`, placed at the world frame when the
// foreground first appears (centred on it); ICP estimates fg_from_cam from the foreground
// measurement against the volume's raycast, so world_from_fg = world_from_cam * cam_from_fg
// follows the user's rigid motion. Adaptive weights: every voxel keeps a running mean of
// |TSDF change| per update (in units of the truncation); the cap of its running average falls
// from max_weight (still: forearm) to min_weight (fast: fingers), so changing parts follow the
// newest measurement while still parts average noise away.
#pragma once

#include <vector>

#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"
#include "ff/fusion/depth_map.h"
#include "ff/fusion/icp.h"
#include "ff/fusion/raycast.h"
#include "ff/fusion/tsdf_volume.h"
#include "ff/interact/options.h"

namespace ff::interact {

/// Adaptive-weight TSDF update of `volume` (frame fg) from a camera at fg_from_cam. Pixels of
/// `fg_depth` (> 0) are surface measurements; elsewhere `full_depth` (> 0) only carves free
/// space in front of what it measured (so voxels the foreground left become empty).
/// `change` holds the per-voxel running mean of |dTSDF| (volume.num_voxels() entries).
void IntegrateAdaptive(ImageView<const float> fg_depth, ImageView<const float> full_depth,
                       const Intrinsics& intrinsics, const Rigid3d& fg_from_cam,
                       const ForegroundOptions& options, fusion::TsdfVolume& volume,
                       std::vector<float>& change);

class ForegroundVolume {
 public:
  ForegroundVolume(const ForegroundOptions& options, const fusion::FusionOptions& fusion);

  /// One frame: `fg` is the conversion of the foreground-only depth (ICP levels as in
  /// `fusion.tracking`), `full_depth` the whole undistorted depth at full resolution,
  /// `world_from_cam` the background-tracked camera.
  void Process(const fusion::DepthPyramid& fg, ImageView<const float> full_depth,
               const Rigid3d& world_from_cam, int foreground_pixels);

  bool active() const { return active_; }
  /// The foreground's raycast at ICP base resolution, world frame (valid when active()).
  const fusion::ModelMaps& model_world() const { return model_world_; }
  const fusion::TsdfVolume& volume() const { return volume_; }
  const Rigid3d& world_from_fg() const { return world_from_fg_; }
  const fusion::TrackingResult& last_tracking() const { return tracking_; }
  void Reset();

 private:
  ForegroundOptions options_;
  fusion::FusionOptions fusion_;
  fusion::TsdfVolume volume_;
  std::vector<float> change_;
  fusion::ModelMaps model_;        // raycast in the fg frame (for the next ICP)
  fusion::ModelMaps model_world_;  // the same in the world frame
  Image<float> hint_;
  Rigid3d world_from_fg_;
  fusion::TrackingResult tracking_;
  bool active_ = false;
  int absent_frames_ = 0;
};

}  // namespace ff::interact
