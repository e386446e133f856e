#include "ff/interact/foreground_volume.h"

#include <algorithm>
#include <cmath>

#include "ff/core/error.h"
#include "ff/core/parallel.h"
#include "ff/fusion/integrate.h"

namespace ff::interact {

void IntegrateAdaptive(ImageView<const float> fg_depth, ImageView<const float> full_depth,
                       const Intrinsics& K, const Rigid3d& fg_from_cam,
                       const ForegroundOptions& options, fusion::TsdfVolume& volume,
                       std::vector<float>& change) {
  FF_CHECK(fg_depth.width() == K.width && fg_depth.height() == K.height &&
               full_depth.width() == K.width && full_depth.height() == K.height,
           "IntegrateAdaptive: depth size does not match the intrinsics");
  if (change.size() != volume.num_voxels()) change.assign(volume.num_voxels(), 0.f);
  const Rigid3f cam_from_fg = fg_from_cam.inverse().cast<float>();
  const Eigen::Matrix3f R = cam_from_fg.rotation_matrix();
  const Eigen::Vector3f t = cam_from_fg.translation();
  const Eigen::Vector3i dims = volume.dims();
  const float vs = volume.voxel_size();
  const float trunc = options.truncation_m, inv_trunc = 1.0f / trunc;
  const float a = options.change_smoothing;
  const float wmax = options.max_weight, wmin = options.min_weight;
  const float inv_change = 1.0f / options.change_for_min_weight;
  const float fx = K.fx, fy = K.fy, cx = K.cx, cy = K.cy;
  const int w = K.width, h = K.height;
  ParallelForDynamic(0, dims.x(), 1, [&](int i) {
    for (int j = 0; j < dims.y(); ++j) {
      // Camera-frame position of voxel (i, j, 0) and the step along k.
      const Eigen::Vector3f p0 = R * volume.VoxelCenter(i, j, 0) + t;
      const Eigen::Vector3f dk = R.col(2) * vs;
      uint8_t* blocks = volume.block_column(i, j);
      for (int k = 0; k < dims.z(); ++k) {
        const Eigen::Vector3f p = p0 + static_cast<float>(k) * dk;
        if (!(p.z() > 0.05f)) continue;
        const int u = static_cast<int>(fx * p.x() / p.z() + cx + 0.5f);
        const int v = static_cast<int>(fy * p.y() / p.z() + cy + 0.5f);
        if (u < 0 || v < 0 || u >= w || v >= h) continue;
        float target;
        const float dfg = fg_depth(u, v);
        if (dfg > 0) {
          const float sdf = dfg - p.z();
          if (sdf < -trunc) continue;
          target = std::min(1.0f, sdf * inv_trunc);
          if (std::abs(target) < 1.0f) blocks[k >> 3] = 1;
        } else {
          const float dfull = full_depth(u, v);
          if (!(dfull > 0) || dfull - p.z() < trunc) continue;
          target = 1.0f;  // free space in front of a non-foreground measurement
        }
        const std::size_t idx = volume.Index(i, j, k);
        uint32_t& vox = volume.data()[idx];
        const float t0 = fusion::VoxelTsdf(vox);
        const uint32_t w0 = fusion::VoxelWeight(vox);
        if (w0 == 0 && target >= 1.0f) continue;  // nothing to carve where nothing was seen
        float& c = change[idx];
        if (w0 > 0) c = a * c + (1 - a) * std::abs(target - t0);
        const float cap = wmax - (wmax - wmin) * std::min(1.0f, c * inv_change);
        const float wold = std::min(static_cast<float>(w0), std::max(0.0f, cap - 1));
        const float tn = (t0 * wold + target) / (wold + 1);
        const uint32_t wn = static_cast<uint32_t>(std::lround(wold + 1));
        vox = fusion::PackVoxel(tn, std::max<uint32_t>(1, wn));
      }
    }
  });
}

ForegroundVolume::ForegroundVolume(const ForegroundOptions& options,
                                   const fusion::FusionOptions& fusion)
    : options_(options), fusion_(fusion) {
  options_.Check();
  volume_ = fusion::TsdfVolume(Eigen::Vector3i::Constant(options_.resolution),
                               options_.size_m / options_.resolution, Eigen::Vector3f::Zero());
}

void ForegroundVolume::Reset() {
  active_ = false;
  absent_frames_ = 0;
  volume_.Reset();
  std::fill(change_.begin(), change_.end(), 0.f);
  model_ = fusion::ModelMaps();
  model_world_ = fusion::ModelMaps();
}

void ForegroundVolume::Process(const fusion::DepthPyramid& fg, ImageView<const float> full_depth,
                               const Rigid3d& world_from_cam, int foreground_pixels) {
  const int base = fusion_.tracking.base_level;
  if (foreground_pixels < options_.min_pixels) {
    if (active_ && ++absent_frames_ > 15) Reset();
    model_world_.depth.fill(0.f);
    return;
  }
  absent_frames_ = 0;
  // Centroid of the foreground measurement (camera frame, base level).
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  int n = 0;
  const auto& verts = fg.vertices[base];
  for (int y = 0; y < verts.height(); ++y)
    for (int x = 0; x < verts.width(); ++x)
      if (verts(x, y).z() > 0) {
        centroid += verts(x, y).cast<double>();
        ++n;
      }
  if (n == 0) return;
  centroid /= n;
  const Eigen::Vector3d centroid_world = world_from_cam * centroid;

  Rigid3d fg_from_cam;
  if (!active_) {
    // Place the volume around the foreground: fg frame = world frame, volume centred on it.
    volume_.Reset();
    std::fill(change_.begin(), change_.end(), 0.f);
    world_from_fg_ = Rigid3d();
    const float half = 0.5f * options_.size_m;
    volume_ = fusion::TsdfVolume(volume_.dims(), volume_.voxel_size(),
                                 centroid_world.cast<float>() - Eigen::Vector3f::Constant(half));
    fg_from_cam = world_from_fg_.inverse() * world_from_cam;
    tracking_ = fusion::TrackingResult();
    active_ = true;
  } else {
    // Predict: the foreground stayed where it was in the world; refine by ICP.
    const Rigid3d predicted = world_from_fg_.inverse() * world_from_cam;
    fg_from_cam = predicted;
    if (options_.track && !model_.depth.empty()) {
      tracking_ = fusion::TrackCamera(fg, model_, predicted, predicted, fusion_.tracking);
      if (tracking_.state == fusion::TrackingState::kTracked) fg_from_cam = tracking_.world_from_cam;
    }
    world_from_fg_ = world_from_cam * fg_from_cam.inverse();
    // Re-centre when the foreground drifted out of the middle of the volume.
    const Eigen::Vector3f c_fg = (world_from_fg_.inverse() * centroid_world).cast<float>();
    const Eigen::Vector3f centre = volume_.origin() + 0.5f * volume_.extent();
    if ((c_fg - centre).cwiseAbs().maxCoeff() > 0.3f * options_.size_m) {
      active_ = false;
      Process(fg, full_depth, world_from_cam, foreground_pixels);
      return;
    }
  }
  // Integrate with adaptive weights, then raycast for the next ICP and for the world.
  IntegrateAdaptive(fg.raw, full_depth, fg.intrinsics[0], fg_from_cam, options_, volume_, change_);
  const Image<float>& live = fg.depth[base];
  hint_.resize(live.width(), live.height());
  for (int y = 0; y < live.height(); ++y)
    for (int x = 0; x < live.width(); ++x) hint_(x, y) = live(x, y) > 0 ? live(x, y) : -1.f;
  fusion::RaycastOptions ro = fusion_.raycast;
  ro.hint_margin_m = std::min(ro.hint_margin_m, 0.05f);
  ro.vertex_normals = false;  // the thin foreground (fingers) has edges everywhere
  fusion::Raycast(volume_, fg.intrinsics[base], fg_from_cam, options_.truncation_m, ro, model_,
                  &hint_);
  model_world_ = model_;
  const Rigid3f wf = world_from_fg_.cast<float>();
  for (int y = 0; y < model_.depth.height(); ++y)
    for (int x = 0; x < model_.depth.width(); ++x) {
      if (!(model_.depth(x, y) > 0)) continue;
      model_world_.vertices(x, y) = wf * model_.vertices(x, y);
      model_world_.normals(x, y) = wf.rotation() * model_.normals(x, y);
    }
  model_world_.world_from_cam = world_from_cam;
}

}  // namespace ff::interact
