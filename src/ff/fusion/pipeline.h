// ff::fusion::Pipeline: KinectFusion on the CPU (thesis 5.2.3, Newcombe et al. 2011).
//
// process(frame) runs the thesis's four steps in order, each a free function:
//   1. depth map conversion    (depth_map.h: undistort, bilateral, pyramid, vertex/normal maps)
//   2. camera tracking         (icp.h: frame-to-model point-to-plane ICP, coarse to fine)
//   3. volumetric integration  (integrate.h: projective TSDF, running weighted average)
//   4. raycasting              (raycast.h: model maps for the next ICP, renders)
// The pipeline owns the state (volume, pose, model maps) and every buffer; after the first
// frame nothing is allocated per frame. World frame = the first camera's frame.
#pragma once

#include <cstdint>

#include "ff/core/image.h"
#include "ff/core/mesh.h"
#include "ff/core/rigid3.h"
#include "ff/fusion/depth_map.h"
#include "ff/fusion/icp.h"
#include "ff/fusion/integrate.h"
#include "ff/fusion/options.h"
#include "ff/fusion/raycast.h"
#include "ff/fusion/tsdf_volume.h"
#include "ff/sensor/frame.h"

namespace ff::fusion {

/// Wall-clock milliseconds per step of one frame.
struct StageTimes {
  double preprocess_ms = 0;
  double track_ms = 0;
  double integrate_ms = 0;
  double raycast_ms = 0;
  double total_ms = 0;
};

struct FrameResult {
  int64_t frame_index = 0;
  double timestamp = 0;
  TrackingResult tracking;       // state, pose, residual, inliers, condition
  bool integrated = false;       // the frame was fused into the volume
  IntegrationStats integration;
  StageTimes times;
};

class Pipeline {
 public:
  explicit Pipeline(const FusionOptions& options = FusionOptions());

  /// Runs the four steps on one frame. Throws ff::Error when the depth image does not match
  /// the frame's calibration; tracking failure is a reported state, not an exception.
  FrameResult process(const Frame& frame);

  /// Back to an empty volume; the next frame starts a new world frame.
  void Reset();

  const FusionOptions& options() const { return options_; }
  const TsdfVolume& volume() const { return volume_; }
  /// Model maps raycast from the current pose at ICP resolution (world frame).
  const ModelMaps& model() const { return model_; }
  /// The current (last good) camera pose.
  const Rigid3d& world_from_cam() const { return world_from_cam_; }
  /// The preprocessed measurement of the last frame.
  const DepthPyramid& measurement() const { return pyramid_; }
  int64_t frames_processed() const { return frames_; }
  bool initialized() const { return initialized_; }

  /// Raycasts the model from any pose and intrinsics (pinhole) into `maps`.
  void RaycastModel(const Rigid3d& world_from_cam, const Intrinsics& intrinsics,
                    ModelMaps& maps) const;
  /// Marching-cubes mesh of the model (world frame).
  Mesh ExtractMesh() const;

 private:
  FusionOptions options_;
  TsdfVolume volume_;
  DepthConverter converter_;
  DepthPyramid pyramid_;
  ModelMaps model_;
  Image<float> start_hint_;  // where each tracking ray should start (see Raycast)
  Image<Rgb8> color_;        // the frame's colour, undistorted like its depth
  Rigid3d world_from_cam_;
  bool initialized_ = false;
  int64_t frames_ = 0;
};

/// Where the volume goes for given options: its corner in the first camera's frame.
Eigen::Vector3f VolumeOrigin(const VolumeOptions& options);

}  // namespace ff::fusion
