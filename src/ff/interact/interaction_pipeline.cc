#include "ff/interact/interaction_pipeline.h"

#include "ff/core/depth_processing.h"
#include "ff/core/error.h"
#include "ff/core/parallel.h"
#include "ff/core/timing.h"
#include "ff/fusion/icp.h"
#include "ff/fusion/integrate.h"
#include "ff/fusion/raycast.h"

namespace ff::interact {
namespace {

using Clock = SteadyClock;
constexpr auto Ms = MillisecondsBetween;

}  // namespace

void SegmentationOptions::Check() const {
  FF_CHECK(warmup_frames >= 1, "segmentation.warmup_frames must be >= 1");
  FF_CHECK(seed_gap_m > 0 && grow_gap_m > 0 && grow_gap_m <= seed_gap_m,
           "segmentation: need 0 < grow_gap_m <= seed_gap_m (got ", grow_gap_m, ", ", seed_gap_m, ")");
  FF_CHECK(max_depth_jump_m > 0, "segmentation.max_depth_jump_m must be positive");
  FF_CHECK(min_component_px >= 1, "segmentation.min_component_px must be >= 1");
  FF_CHECK(dilate_px >= 0 && dilate_px <= 32, "segmentation.dilate_px must lie in 0..32");
  FF_CHECK(min_consistent_neighbours >= 0 && min_consistent_neighbours <= 4,
           "segmentation.min_consistent_neighbours must lie in 0..4");
  FF_CHECK(neighbour_depth_m > 0, "segmentation.neighbour_depth_m must be positive");
}

void ForegroundOptions::Check() const {
  FF_CHECK(resolution >= 16 && resolution <= 512 && resolution % 8 == 0,
           "foreground.resolution must be a multiple of 8 in 16..512 (got ", resolution, ")");
  FF_CHECK(size_m > 0.05f && size_m <= 4, "foreground.size_m must lie in (0.05, 4] m");
  FF_CHECK(truncation_m > 0, "foreground.truncation_m must be positive");
  FF_CHECK(max_weight >= 1 && min_weight >= 1 && min_weight <= max_weight && max_weight < 65535,
           "foreground: need 1 <= min_weight <= max_weight");
  FF_CHECK(change_for_min_weight > 0, "foreground.change_for_min_weight must be positive");
  FF_CHECK(change_smoothing >= 0 && change_smoothing < 1, "foreground.change_smoothing in [0, 1)");
  FF_CHECK(min_pixels >= 1, "foreground.min_pixels must be >= 1");
}

void TouchOptions::Check() const {
  FF_CHECK(contact_distance_m > 0 && touch_distance_m > 0 && neighbour_depth_m > 0,
           "touch: distances must be positive");
  FF_CHECK(touch_percentile >= 0 && touch_percentile <= 1, "touch.touch_percentile in [0, 1]");
  FF_CHECK(max_tangent_offset_m > 0, "touch.max_tangent_offset_m must be positive");
  FF_CHECK(surface_search_px >= 0 && surface_search_px <= 16,
           "touch.surface_search_px in 0..16, got ", surface_search_px);
  FF_CHECK(min_consistent_neighbours >= 0 && min_consistent_neighbours <= 4,
           "touch.min_consistent_neighbours in 0..4");
  FF_CHECK(min_contact_px >= 1, "touch.min_contact_px must be >= 1");
  FF_CHECK(tip_radius_m > 0 && max_tip_area_m2 > 0, "touch.tip_radius_m and max_tip_area_m2 must be positive");
  FF_CHECK(min_tip_offset >= 0 && min_tip_offset <= 1, "touch.min_tip_offset in [0, 1]");
  FF_CHECK(max_depth_jump_m > 0, "touch.max_depth_jump_m must be positive");
  FF_CHECK(halving_max_diff_m > 0, "touch.halving_max_diff_m must be positive");
  tracker.Check();
}

void ObjectOptions::Check() const {
  FF_CHECK(scan_frames >= 1, "objects.scan_frames must be >= 1");
  FF_CHECK(removed_gap_m > 0, "objects.removed_gap_m must be positive");
  FF_CHECK(min_region_px >= 1 && persist_frames >= 1, "objects: min_region_px, persist_frames >= 1");
  FF_CHECK(max_objects >= 0, "objects.max_objects must be >= 0");
  FF_CHECK(track_max_residual_m > 0, "objects.track_max_residual_m must be positive");
}

void InteractionOptions::Check() const {
  segmentation.Check();
  foreground.Check();
  touch.Check();
  objects.Check();
}

InteractionPipeline::InteractionPipeline(const fusion::FusionOptions& fusion,
                                         const InteractionOptions& options)
    : fusion_(fusion),
      options_(options),
      foreground_((options.Check(), options.foreground), fusion),
      tracker_(options.touch.tracker),
      objects_(options.objects, fusion) {
  fusion_.Check();
  // Touch needs the background under a fingertip even on steep, curved surfaces.
  if (options_.touch.fill_steep_background) fusion_.raycast.nearest_fallback = true;
  // Touch points carry the surface normal: the TSDF gradient's, at every crossing.
  fusion_.raycast.vertex_normals = false;
  const float voxel = fusion_.volume.size_m / fusion_.volume.resolution;
  volume_ = fusion::TsdfVolume(Eigen::Vector3i::Constant(fusion_.volume.resolution), voxel,
                               fusion::VolumeOrigin(fusion_.volume));
}

InteractionResult InteractionPipeline::process(const Frame& frame) {
  InteractionResult result;
  process(frame, result);
  return result;
}

void InteractionPipeline::process(const Frame& frame, InteractionResult& result) {
  const auto t0 = Clock::now();
  // Start from a fresh result, keeping the vectors' storage.
  result.background = fusion::FrameResult();
  result.segmenting = false;
  result.foreground_pixels = 0;
  result.touches.clear();
  result.candidates.clear();
  result.segmented.clear();
  result.times = InteractionTimes();
  fusion::FrameResult& core = result.background;
  core.frame_index = frame.index;
  core.timestamp = frame.timestamp;
  const fusion::TrackingOptions& track = fusion_.tracking;
  const int levels = static_cast<int>(track.iterations.size());
  const int base = track.base_level;

  // 1. Depth map conversion of the whole measurement.
  converter_.Convert(frame.depth, frame.calibration.depth, fusion_.depth, base, levels, pyramid_);
  const auto t1 = Clock::now();
  core.times.preprocess_ms = Ms(t0, t1);
  const bool segment = initialized_ && background_frames_ >= options_.segmentation.warmup_frames;
  result.segmenting = segment;

  // 2. Camera tracking on the background only.
  if (!initialized_) {
    if (!(pyramid_.max_depth_m > 0)) {
      core.tracking.reason = "no valid depth to start from";
      core.times.total_ms = Ms(t0, Clock::now());
      return;
    }
    core.tracking.state = fusion::TrackingState::kTracked;
    core.tracking.inlier_ratio = 1.0;
    world_from_cam_ = Rigid3d();
  } else {
    full_vertices_ = pyramid_.vertices[base];
    if (segment && !track_mask_.empty()) {
      // Remove last frame's foreground from every ICP level.
      for (int l = base; l < base + levels; ++l) {
        const int s = l - base;
        VertexMap& v = pyramid_.vertices[l];
        NormalMap& n = pyramid_.normals[l];
        for (int y = 0; y < v.height(); ++y)
          for (int x = 0; x < v.width(); ++x)
            if (track_mask_(std::min(track_mask_.width() - 1, x << s),
                            std::min(track_mask_.height() - 1, y << s))) {
              v(x, y) = Eigen::Vector3f::Zero();
              n(x, y) = Eigen::Vector3f::Zero();
            }
      }
    }
    core.tracking = fusion::TrackCamera(pyramid_, model_, world_from_cam_, world_from_cam_, track);
    if (segment) pyramid_.vertices[base] = full_vertices_;  // later steps see everything
  }
  core.tracking.world_from_cam =
      core.tracking.state == fusion::TrackingState::kTracked ? core.tracking.world_from_cam
                                                             : world_from_cam_;
  const bool tracked = core.tracking.state == fusion::TrackingState::kTracked;
  if (tracked) world_from_cam_ = core.tracking.world_from_cam;
  const auto t2 = Clock::now();
  core.times.track_ms = Ms(t1, t2);

  // 3. Segmentation from the ICP outliers at the tracked pose.
  bg_depth_ = pyramid_.raw;
  mask_.pixels = 0;
  if (segment) {
    ComputeModelGap(pyramid_.vertices[base], world_from_cam_, model_, gap_);
    SegmentForeground(gap_, pyramid_.depth[base], options_.segmentation, mask_, scratch_);
    DilateMask(mask_.mask, options_.segmentation.dilate_px, track_mask_, dilate_scratch_);
    ApplyMask(track_mask_, base, /*keep_masked=*/false, bg_depth_);
  } else {
    const int bw = pyramid_.depth[base].width(), bh = pyramid_.depth[base].height();
    mask_.mask.resize(bw, bh);
    mask_.mask.fill(0);
    track_mask_.resize(0, 0);
  }
  result.foreground_pixels = mask_.pixels;
  const auto t3 = Clock::now();
  result.times.segmentation_ms = Ms(t2, t3);

  // 4. Background integration without the foreground, and its raycast from this pose.
  if (tracked) {
    core.integration = fusion::IntegrateDepth(bg_depth_, pyramid_.intrinsics[0], world_from_cam_,
                                              pyramid_.max_depth_m, fusion_.integration, volume_);
    core.integrated = true;
    initialized_ = true;
    ++background_frames_;
  }
  const auto t4 = Clock::now();
  core.times.integrate_ms = Ms(t3, t4);
  if (core.integrated) {
    const Image<float>* hint = nullptr;
    if (fusion_.raycast.use_start_hint && !model_.depth.empty()) {
      fusion::ComputeRaycastHint(pyramid_.depth[base], model_.depth, hint_);
      hint = &hint_;
    }
    fusion::Raycast(volume_, pyramid_.intrinsics[base], world_from_cam_,
                    fusion_.integration.truncation_m, fusion_.raycast, model_, hint);
  }
  const auto t5 = Clock::now();
  core.times.raycast_ms = Ms(t4, t5);

  // 5. The foreground: live vertices in the world, and its own volume. Touch measures them on
  // the raw depth halved to the base level without blending across edges (TouchOptions::
  // nearest_surface_halving); the mask stays the tracking level's.
  const VertexMap* live_ptr = &pyramid_.vertices[base];
  if (options_.touch.nearest_surface_halving && base > 0) {
    ImageView<const float> level = pyramid_.raw;
    for (int l = 1; l <= base; ++l) {
      Image<float>& halved = touch_depth_[l % 2];
      HalveDepthNearestSurface(level, options_.touch.halving_max_diff_m, halved);
      level = halved;
    }
    touch_vertices_.resize(level.width(), level.height());
    ComputeVertexMap(level, pyramid_.intrinsics[base], touch_vertices_);
    live_ptr = &touch_vertices_;
  }
  const VertexMap& live = *live_ptr;
  fg_world_.resize(live.width(), live.height());
  const Rigid3f wc = world_from_cam_.cast<float>();
  for (int y = 0; y < live.height(); ++y)
    for (int x = 0; x < live.width(); ++x)
      fg_world_(x, y) = (mask_.mask(x, y) && live(x, y).z() > 0) ? (wc * live(x, y)).eval()
                                                                  : Eigen::Vector3f::Zero();
  if (segment && options_.foreground.enabled) {
    fg_depth_ = pyramid_.raw;
    ApplyMask(mask_.mask, base, /*keep_masked=*/true, fg_depth_);
    fg_converter_.Convert(fg_depth_, pyramid_.intrinsics[0], fusion_.depth, base, levels,
                          fg_pyramid_);
    foreground_.Process(fg_pyramid_, pyramid_.raw, world_from_cam_, mask_.pixels);
  }
  const auto t6 = Clock::now();
  result.times.foreground_ms = Ms(t5, t6);

  // 6. Touch (Listing 5) against the background seen through the foreground.
  if (segment && core.integrated) {
    const bool use_volume = !options_.touch.use_live_foreground && foreground_.active();
    const VertexMap& fgv = use_volume ? foreground_.model_world().vertices : fg_world_;
    Image<float>& fg_z = fg_z_;  // reused: no allocation per frame
    fg_z.resize(fgv.width(), fgv.height());
    for (int y = 0; y < fgv.height(); ++y)
      for (int x = 0; x < fgv.width(); ++x)
        fg_z(x, y) = use_volume ? foreground_.model_world().depth(x, y)
                                : (fg_world_(x, y).isZero() ? 0.f : live(x, y).z());
    ComputeTouchMap(fgv, fg_z, model_, options_.touch, touch_map_, &volume_);
    const Eigen::Vector3f camera_world = world_from_cam_.translation().cast<float>();
    ExtractTouchCandidates(touch_map_, fg_z, mask_, fg_world_, pyramid_.intrinsics[base],
                           options_.touch,
                           static_cast<float>(1 << base), result.candidates, touch_scratch_,
                           &camera_world);
    result.touches = tracker_.Update(result.candidates, frame.timestamp);
  } else if (tracker_.active() > 0) {
    result.touches = tracker_.Flush(frame.timestamp);
  }
  const auto t7 = Clock::now();
  result.times.touch_ms = Ms(t6, t7);

  // 7. Objects removed from the scanned scene.
  if (options_.objects.enabled && segment && core.integrated) {
    Eigen::Vector3f centroid = Eigen::Vector3f::Zero();
    int n = 0;
    for (int y = 0; y < fg_world_.height(); ++y)
      for (int x = 0; x < fg_world_.width(); ++x)
        if (!fg_world_(x, y).isZero()) {
          centroid += fg_world_(x, y);
          ++n;
        }
    if (n > 0) centroid /= static_cast<float>(n);
    result.segmented = objects_.Process(gap_, pyramid_.depth[base], volume_, pyramid_,
                                        world_from_cam_, background_frames_,
                                        n > 0 ? &centroid : nullptr);
  }
  const auto t8 = Clock::now();
  result.times.objects_ms = Ms(t7, t8);
  core.times.total_ms = Ms(t0, t8);
}

}  // namespace ff::interact
