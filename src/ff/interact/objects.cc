#include "ff/interact/objects.h"

#include <algorithm>
#include <cmath>

#include "ff/core/error.h"
#include "ff/core/parallel.h"
#include "ff/fusion/marching_cubes.h"

namespace ff::interact {

using fusion::TsdfVolume;
using fusion::VoxelTsdf;
using fusion::VoxelWeight;

int ChangedVoxels(const TsdfVolume& reference, const TsdfVolume& current, float min_rise,
                  std::vector<uint8_t>& changed) {
  FF_CHECK(reference.dims() == current.dims(), "ChangedVoxels: volumes differ in size");
  const std::size_t n = reference.num_voxels();
  changed.assign(n, 0);
  const uint32_t* r = reference.data();
  const uint32_t* c = current.data();
  long count = 0;
#pragma omp parallel for reduction(+ : count) schedule(static)
  for (long i = 0; i < static_cast<long>(n); ++i) {
    if (VoxelWeight(r[i]) == 0 || VoxelWeight(c[i]) == 0) continue;
    const float tr = VoxelTsdf(r[i]), tc = VoxelTsdf(c[i]);
    if (tr < 0.3f && tc - tr >= min_rise) {
      changed[i] = 1;
      ++count;
    }
  }
  return static_cast<int>(count);
}

bool CutOutObject(const TsdfVolume& reference, const std::vector<uint8_t>& changed, int margin,
                  int min_voxels, TsdfVolume& object, int& voxels, Eigen::Vector3f& centroid) {
  const Eigen::Vector3i d = reference.dims();
  // Largest 6-connected cluster of changed voxels.
  std::vector<int32_t> label(changed.size(), -1);
  std::vector<Eigen::Vector3i> stack;
  int best = -1, best_size = 0, next = 0;
  for (int i = 0; i < d.x(); ++i)
    for (int j = 0; j < d.y(); ++j)
      for (int k = 0; k < d.z(); ++k) {
        const std::size_t idx = reference.Index(i, j, k);
        if (!changed[idx] || label[idx] >= 0) continue;
        const int id = next++;
        int size = 0;
        stack.assign(1, Eigen::Vector3i(i, j, k));
        label[idx] = id;
        while (!stack.empty()) {
          const Eigen::Vector3i p = stack.back();
          stack.pop_back();
          ++size;
          for (int a = 0; a < 3; ++a)
            for (int s : {-1, 1}) {
              Eigen::Vector3i q = p;
              q[a] += s;
              if (q[a] < 0 || q[a] >= d[a]) continue;
              const std::size_t qi = reference.Index(q.x(), q.y(), q.z());
              if (!changed[qi] || label[qi] >= 0) continue;
              label[qi] = id;
              stack.push_back(q);
            }
        }
        if (size > best_size) {
          best_size = size;
          best = id;
        }
      }
  voxels = best_size;
  if (best < 0 || best_size < min_voxels) return false;
  // Bounding box of the cluster plus the margin, rounded to whole 8^3 bricks.
  Eigen::Vector3i lo = d, hi = Eigen::Vector3i::Constant(-1);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (int i = 0; i < d.x(); ++i)
    for (int j = 0; j < d.y(); ++j)
      for (int k = 0; k < d.z(); ++k)
        if (label[reference.Index(i, j, k)] == best) {
          const Eigen::Vector3i p(i, j, k);
          lo = lo.cwiseMin(p);
          hi = hi.cwiseMax(p);
          sum += reference.VoxelCenter(i, j, k).cast<double>();
        }
  centroid = (sum / best_size).cast<float>();
  lo = (lo.array() - margin).max(0).matrix();
  hi = (hi.array() + margin).min(d.array() - 1).matrix();
  lo = (lo.array() / 8 * 8).matrix();
  const Eigen::Vector3i size = ((hi - lo).array() / 8 * 8 + 8).matrix();
  const Eigen::Vector3f origin =
      reference.origin() + lo.cast<float>() * reference.voxel_size();
  object = TsdfVolume(size, reference.voxel_size(), origin);
  // Keep reference voxels within `margin` of the cluster; the rest stays unobserved.
  for (int i = 0; i < size.x(); ++i)
    for (int j = 0; j < size.y(); ++j)
      for (int k = 0; k < size.z(); ++k) {
        const int gi = lo.x() + i, gj = lo.y() + j, gk = lo.z() + k;
        if (gi >= d.x() || gj >= d.y() || gk >= d.z()) continue;
        bool near = false;
        for (int a = -margin; a <= margin && !near; ++a)
          for (int b = -margin; b <= margin && !near; ++b)
            for (int c = -margin; c <= margin && !near; ++c) {
              const int x = gi + a, y = gj + b, z = gk + c;
              if (x < 0 || y < 0 || z < 0 || x >= d.x() || y >= d.y() || z >= d.z()) continue;
              near = label[reference.Index(x, y, z)] == best;
            }
        if (!near) continue;
        const uint32_t v = reference.at(gi, gj, gk);
        object.at(i, j, k) = v;
        if (VoxelWeight(v) > 0 && std::abs(VoxelTsdf(v)) < 1.0f)
          object.block_column(i, j)[k >> 3] = 1;
      }
  return true;
}

ObjectMonitor::ObjectMonitor(const ObjectOptions& options, const fusion::FusionOptions& fusion)
    : options_(options), fusion_(fusion) {
  options_.Check();
}

std::vector<ObjectMonitor::Event> ObjectMonitor::Process(ImageView<const float> gap,
                                                         ImageView<const float> depth,
                                                         const TsdfVolume& volume,
                                                         const fusion::DepthPyramid& frame,
                                                         const Rigid3d& world_from_cam,
                                                         int background_frames,
                                                         const Eigen::Vector3f* foreground_centroid) {
  std::vector<Event> events;
  for (TrackedObject& o : objects_) Track(o, frame, world_from_cam);
  if (!has_reference_) {
    if (background_frames >= options_.scan_frames) {
      reference_ = volume;
      has_reference_ = true;
    }
    return events;
  }
  // Removal map: the live surface lies behind the model.
  const int w = gap.width(), h = gap.height();
  removal_.resize(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float g = gap(x, y);
      removal_(x, y) = (g > kGapNoMeasurement && g < -options_.removed_gap_m) ? 1 : 0;
    }
  LabelComponents(removal_, depth, 0.05f, labels_, sizes_, scratch_);
  const int largest = sizes_.empty() ? 0 : *std::max_element(sizes_.begin(), sizes_.end());
  persisted_ = largest >= options_.min_region_px ? persisted_ + 1 : 0;
  if (persisted_ < options_.persist_frames ||
      static_cast<int>(objects_.size()) >= options_.max_objects)
    return events;
  persisted_ = 0;
  // The change persisted: find what left the reference, cut it out, start tracking it.
  ChangedVoxels(reference_, volume, 0.15f, changed_);
  TrackedObject object;
  Event e;
  const bool ok = CutOutObject(reference_, changed_, 2, 100, object.volume, e.voxels, e.centroid);
  reference_ = volume;  // the scene as it is now is the new reference
  if (!ok) return events;
  object.id = static_cast<int>(objects_.size()) + 1;
  object.mesh = fusion::ExtractMesh(object.volume);
  // Start tracking where the moving foreground is (the visible front of the object lies a few
  // centimetres off its centroid, within ICP's reach), else where it was.
  object.world_from_object = Rigid3d();
  if (foreground_centroid)
    object.world_from_object =
        Rigid3d(Eigen::Quaterniond::Identity(), (*foreground_centroid - e.centroid).cast<double>());
  e.object_id = object.id;
  objects_.push_back(std::move(object));
  events.push_back(e);
  return events;
}

void ObjectMonitor::Track(TrackedObject& o, const fusion::DepthPyramid& frame,
                          const Rigid3d& world_from_cam) {
  const int base = fusion_.tracking.base_level;
  const Rigid3d predicted = o.world_from_object.inverse() * world_from_cam;  // object_from_cam
  if (!o.model.depth.empty()) {
    const fusion::TrackingResult r =
        fusion::TrackCamera(frame, o.model, predicted, predicted, fusion_.tracking);
    o.tracked = r.state == fusion::TrackingState::kTracked &&
                r.residual_rms_m < options_.track_max_residual_m;
    o.residual_m = r.residual_rms_m;
    if (o.tracked) o.world_from_object = world_from_cam * r.world_from_cam.inverse();
  }
  const Rigid3d object_from_cam = o.world_from_object.inverse() * world_from_cam;
  fusion::RaycastOptions ro = fusion_.raycast;
  ro.use_start_hint = false;
  ro.vertex_normals = false;
  fusion::Raycast(o.volume, frame.intrinsics[base], object_from_cam,
                  fusion_.integration.truncation_m, ro, o.model);
}

}  // namespace ff::interact
