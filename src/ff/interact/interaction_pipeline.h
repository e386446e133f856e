// InteractionPipeline: KinectFusion with the interaction layer of thesis 5.2.2 (Fig. 5.14).
//
// process(frame) composes the fusion steps (ff::fusion's free functions) with the extensions:
//   1. depth map conversion of the whole measurement
//   2. camera tracking on the background: last frame's (dilated) foreground mask is removed
//      from the ICP input (d)
//   3. segmentation: ICP-outlier gap map at the tracked pose (b), seeds + hysteresis +
//      depth-aware components (c) -> this frame's foreground mask
//   4. background integration of the depth without the foreground, then its raycast
//   5. foreground volume: its own ICP, adaptive-weight fusion, raycast (e)
//   6. touch map (Listing 5) -> candidates -> tracked TouchPoint events
//   7. object monitor: removed objects are segmented, meshed and re-tracked (Fig. 5.5)
// Buffers are owned and reused. Before `warmup_frames` the pipeline is plain KinectFusion.
#pragma once

#include <vector>

#include "ff/core/image.h"
#include "ff/core/rigid3.h"
#include "ff/fusion/depth_map.h"
#include "ff/fusion/pipeline.h"
#include "ff/fusion/tsdf_volume.h"
#include "ff/input/events.h"
#include "ff/input/touch_tracker.h"
#include "ff/interact/foreground_volume.h"
#include "ff/interact/objects.h"
#include "ff/interact/options.h"
#include "ff/interact/segmentation.h"
#include "ff/interact/touch.h"
#include "ff/sensor/frame.h"

namespace ff::interact {

struct InteractionTimes {
  double segmentation_ms = 0;
  double foreground_ms = 0;
  double touch_ms = 0;
  double objects_ms = 0;
};

struct InteractionResult {
  fusion::FrameResult background;               // tracking, integration, times of the core
  bool segmenting = false;                      // past the warm-up
  int foreground_pixels = 0;                    // at ICP base resolution
  std::vector<input::TouchPoint> touches;       // this frame's touch events
  std::vector<input::TouchCandidate> candidates;  // before tracking
  std::vector<ObjectMonitor::Event> segmented;  // objects cut out in this frame
  InteractionTimes times;
};

class InteractionPipeline {
 public:
  InteractionPipeline(const fusion::FusionOptions& fusion, const InteractionOptions& options);

  InteractionResult process(const Frame& frame);
  /// The same into `result`, whose vectors keep their storage from frame to frame.
  void process(const Frame& frame, InteractionResult& result);

  const fusion::FusionOptions& fusion_options() const { return fusion_; }
  const InteractionOptions& options() const { return options_; }
  const fusion::TsdfVolume& volume() const { return volume_; }
  const fusion::ModelMaps& model() const { return model_; }  // background raycast, this pose
  const Rigid3d& world_from_cam() const { return world_from_cam_; }
  const ForegroundVolume& foreground() const { return foreground_; }
  const ObjectMonitor& objects() const { return objects_; }
  /// This frame's foreground mask at ICP base resolution (1 = foreground).
  const Image<uint8_t>& foreground_mask() const { return mask_.mask; }
  const ForegroundMask& foreground_components() const { return mask_; }
  /// This frame's touch map: distances, foot points, normals and why each pixel is in it or not.
  const TouchMap& touch_map() const { return touch_map_; }
  /// What became of this frame's contact patches (why each was or was not a candidate).
  const TouchDiagnostics& touch_diagnostics() const { return touch_scratch_.diagnostics; }
  /// The measurement pyramid of this frame (whole depth).
  const fusion::DepthPyramid& measurement() const { return pyramid_; }
  /// The live foreground vertices of this frame, world frame, base resolution (z = 0: none).
  const VertexMap& foreground_vertices() const { return fg_world_; }
  int base_level() const { return fusion_.tracking.base_level; }

 private:
  fusion::FusionOptions fusion_;
  InteractionOptions options_;
  fusion::TsdfVolume volume_;
  fusion::DepthConverter converter_, fg_converter_;
  fusion::DepthPyramid pyramid_, fg_pyramid_;
  fusion::ModelMaps model_;
  Image<float> hint_, gap_, bg_depth_, fg_depth_, fg_z_, touch_depth_[2];
  VertexMap touch_vertices_;
  Image<uint8_t> track_mask_, dilate_scratch_;
  TouchMap touch_map_;
  TouchScratch touch_scratch_;
  VertexMap full_vertices_, fg_world_;
  ForegroundMask mask_;
  ComponentScratch scratch_;
  ForegroundVolume foreground_;
  input::TouchTracker tracker_;
  ObjectMonitor objects_;
  Rigid3d world_from_cam_;
  bool initialized_ = false;
  int background_frames_ = 0;
};

}  // namespace ff::interact
