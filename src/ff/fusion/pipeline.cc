#include "ff/fusion/pipeline.h"

#include "ff/core/error.h"
#include "ff/core/parallel.h"
#include "ff/core/timing.h"
#include "ff/fusion/marching_cubes.h"

namespace ff::fusion {

namespace {

using Clock = SteadyClock;
constexpr auto Ms = MillisecondsBetween;

}  // namespace

Eigen::Vector3f VolumeOrigin(const VolumeOptions& options) {
  const float half = 0.5f * options.size_m;
  return Eigen::Vector3f(-half, -half, options.front_distance_m);
}

Pipeline::Pipeline(const FusionOptions& options) : options_(options) {
  options_.Check();
  const float voxel = options_.volume.size_m / options_.volume.resolution;
  volume_ = TsdfVolume(Eigen::Vector3i::Constant(options_.volume.resolution), voxel,
                       VolumeOrigin(options_.volume));
}

void Pipeline::Reset() {
  volume_.Reset();
  world_from_cam_ = Rigid3d();
  initialized_ = false;
  frames_ = 0;
}

FrameResult Pipeline::process(const Frame& frame) {
  const auto t0 = Clock::now();
  FrameResult result;
  result.frame_index = frame.index;
  result.timestamp = frame.timestamp;
  const TrackingOptions& track = options_.tracking;
  const int icp_levels = static_cast<int>(track.iterations.size());

  // 1. Depth map conversion.
  converter_.Convert(frame.depth, frame.calibration.depth, options_.depth, track.base_level,
                     icp_levels, pyramid_);
  const auto t1 = Clock::now();
  result.times.preprocess_ms = Ms(t0, t1);
  ++frames_;

  // 2. Camera tracking (the first frame defines the world frame).
  if (!initialized_) {
    if (!(pyramid_.max_depth_m > 0)) {
      result.tracking.state = TrackingState::kLost;
      result.tracking.reason = "no valid depth to start from";
      result.tracking.world_from_cam = world_from_cam_;
      result.times.total_ms = Ms(t0, Clock::now());
      return result;
    }
    world_from_cam_ = Rigid3d();
    result.tracking.state = TrackingState::kTracked;
    result.tracking.world_from_cam = world_from_cam_;
    result.tracking.icp_world_from_cam = world_from_cam_;
    result.tracking.inlier_ratio = 1.0;
  } else {
    result.tracking = TrackCamera(pyramid_, model_, world_from_cam_, world_from_cam_, track);
  }
  const auto t2 = Clock::now();
  result.times.track_ms = Ms(t1, t2);

  if (result.tracking.state == TrackingState::kTracked) {
    world_from_cam_ = result.tracking.world_from_cam;
    // 3. Volumetric integration of the raw (undistorted, range-clipped) depth.
    result.integration = IntegrateDepth(pyramid_.raw, pyramid_.intrinsics[0], world_from_cam_,
                                        pyramid_.max_depth_m, options_.integration, volume_);
    result.integrated = true;
    initialized_ = true;
    // Colour, when asked for and the frame has colour registered to its depth.
    if (options_.integration.integrate_color && frame.has_color() &&
        frame.calibration.color_registered_to_depth &&
        frame.color.width() == frame.depth.width() && frame.color.height() == frame.depth.height()) {
      converter_.UndistortLikeDepth(frame.color, color_);
      IntegrateColor(pyramid_.raw, color_, pyramid_.intrinsics[0], world_from_cam_,
                     options_.integration.truncation_m, volume_);
    }
  }
  const auto t3 = Clock::now();
  result.times.integrate_ms = Ms(t2, t3);

  // 4. Raycast the model from the accepted pose for the next frame's ICP. When lost, the model
  // and the pose are unchanged, so the previous maps stay valid.
  if (result.integrated) {
    const int base = track.base_level;
    const Image<float>* hint = nullptr;
    if (options_.raycast.use_start_hint && !model_.depth.empty()) {
      ComputeRaycastHint(pyramid_.depth[base], model_.depth, start_hint_);
      hint = &start_hint_;
    }
    Raycast(volume_, pyramid_.intrinsics[base], world_from_cam_, options_.integration.truncation_m,
            options_.raycast, model_, hint);
  }
  const auto t4 = Clock::now();
  result.times.raycast_ms = Ms(t3, t4);
  result.times.total_ms = Ms(t0, t4);
  return result;
}

void Pipeline::RaycastModel(const Rigid3d& world_from_cam, const Intrinsics& intrinsics,
                            ModelMaps& maps) const {
  RaycastOptions render = options_.raycast;
  render.vertex_normals = false;  // shading shows the gradient's smoother normals
  Raycast(volume_, intrinsics, world_from_cam, options_.integration.truncation_m, render, maps);
}

Mesh Pipeline::ExtractMesh() const { return fusion::ExtractMesh(volume_); }

}  // namespace ff::fusion
