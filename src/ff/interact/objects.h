// Segmentation by moving an object (thesis 5.2.1, Fig. 5.5) and 6-DoF re-tracking of it
// (Fig. 5.1 right: the teapot re-registered with the real one).
//
// After the scene is scanned the model is frozen as a reference. Each frame, pixels where the
// live surface lies well *behind* the model (the model has a surface the camera now sees
// through) mark a removal; a large removal region that persists triggers a segmentation: the
// voxels that were on or behind the reference surface and have since been carved toward free
// space form the object. It is cut out of the reference into its own small volume, written as a
// mesh, and from then on tracked by ICP of its raycast against the live depth.
#pragma once

#include <string>
#include <vector>

#include "ff/core/image.h"
#include "ff/core/mesh.h"
#include "ff/core/rigid3.h"
#include "ff/fusion/depth_map.h"
#include "ff/fusion/icp.h"
#include "ff/fusion/raycast.h"
#include "ff/fusion/tsdf_volume.h"
#include "ff/interact/options.h"
#include "ff/interact/segmentation.h"

namespace ff::interact {

/// Voxels that held surface (|tsdf| < 0.3, or behind it) in `reference` and moved toward free
/// space by at least `min_rise` in `current`. Returns their count; `changed` is a voxel mask
/// (reference.num_voxels(), same indexing).
int ChangedVoxels(const fusion::TsdfVolume& reference, const fusion::TsdfVolume& current,
                  float min_rise, std::vector<uint8_t>& changed);

/// Cuts the largest connected cluster of changed voxels (dilated by `margin` voxels) out of
/// `reference` into a new, smaller volume in the same (world) frame; voxels outside it are
/// unobserved. Returns false when the cluster has fewer than `min_voxels` voxels.
bool CutOutObject(const fusion::TsdfVolume& reference, const std::vector<uint8_t>& changed,
                  int margin, int min_voxels, fusion::TsdfVolume& object, int& voxels,
                  Eigen::Vector3f& centroid);

/// One segmented object and its tracker.
struct TrackedObject {
  int id = 0;
  fusion::TsdfVolume volume;      // object frame = the world frame at the time of the cut
  Mesh mesh;                      // marching cubes of `volume`
  Rigid3d world_from_object;      // current pose estimate
  bool tracked = false;           // the last frame's ICP accepted the pose
  double residual_m = 0;
  fusion::ModelMaps model;        // raycast in the object frame
};

/// Watches the background for removed objects and tracks the ones it segmented.
class ObjectMonitor {
 public:
  ObjectMonitor(const ObjectOptions& options, const fusion::FusionOptions& fusion);

  struct Event {
    int object_id = 0;
    int voxels = 0;
    Eigen::Vector3f centroid = Eigen::Vector3f::Zero();
  };

  /// One frame. `gap` is the model gap map (segmentation.h) at ICP base resolution, `depth` the
  /// measured depth there, `volume` the background after this frame's integration, `frame` the
  /// full measurement pyramid, `background_frames` the number of frames fused so far.
  /// Returns the objects segmented in this frame.
  /// `foreground_centroid` (world, optional): where the moving foreground is; a new object's
  /// tracking starts there (the object has usually moved by the time its removal persisted).
  std::vector<Event> Process(ImageView<const float> gap, ImageView<const float> depth,
                             const fusion::TsdfVolume& volume, const fusion::DepthPyramid& frame,
                             const Rigid3d& world_from_cam, int background_frames,
                             const Eigen::Vector3f* foreground_centroid = nullptr);

  const std::vector<TrackedObject>& objects() const { return objects_; }
  bool has_reference() const { return has_reference_; }
  /// Pixels of this frame's removal map (1 = the model is seen through), base resolution.
  const Image<uint8_t>& removal_map() const { return removal_; }

 private:
  void Track(TrackedObject& object, const fusion::DepthPyramid& frame,
             const Rigid3d& world_from_cam);

  ObjectOptions options_;
  fusion::FusionOptions fusion_;
  fusion::TsdfVolume reference_;
  bool has_reference_ = false;
  int persisted_ = 0;
  Image<uint8_t> removal_;
  Image<int32_t> labels_;
  std::vector<int> sizes_;
  ComponentScratch scratch_;
  std::vector<uint8_t> changed_;
  std::vector<TrackedObject> objects_;
  Image<float> hint_;
};

}  // namespace ff::interact
