// Touch on any surface (thesis 5.2.2, Listing 5, Figs. 5.10 and 5.16).
//
// The background volume holds the scene without the user (the foreground is masked out of its
// integration), so its raycast from the current camera sees *through* the hand to the surface
// below. Listing 5 walks each pixel's ray through the background: where the background's zero
// crossing lies within `contact_distance_m` of the foreground point on the same ray, that
// foreground point touches the surface. Here the gap is measured to the nearest background
// point instead, which is what "touching" means on a curved or oblique surface. Depth-aware connected components of the touch map drop
// noise and give one candidate per contact patch (its surface position and normal), which
// input::TouchTracker follows over time.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/fusion/raycast.h"
#include "ff/fusion/tsdf_volume.h"
#include "ff/input/touch_tracker.h"
#include "ff/interact/options.h"
#include "ff/interact/segmentation.h"

namespace ff::interact {

/// Why a pixel is or is not in the touch map (TouchMap::reason).
enum class TouchPixel : uint8_t {
  kTouch = 0,       // in the touch map
  kNoForeground,    // no foreground point here
  kNoBackground,    // the background raycast has no surface behind it
  kFlyer,           // too few foreground neighbours at a consistent depth (flying pixel)
  kNoSurface,       // no background vertex within surface_search_px
  kOffTangent,      // the foot point lies too far from the nearest vertex (max_tangent_offset_m)
  kTooFar,          // farther than contact_distance_m from the surface
};
constexpr int kNumTouchPixelKinds = 7;
/// "touch", "no_foreground", ... (the enumerator's name in snake case).
const char* TouchPixelName(TouchPixel kind);

/// The touch map of one frame (at the gap map's resolution).
struct TouchMap {
  Image<uint8_t> reason;                  // a TouchPixel per pixel
  Image<uint8_t> touch;                   // 1 = foreground point within contact distance
  Image<float> distance;                  // its distance to the background surface, m
                                          // (a large value where none / a flyer)
  Image<Eigen::Vector3f> surface_point;   // the foot of that distance on the surface, world
  Image<Eigen::Vector3f> surface_normal;  // the surface normal there
};

/// What became of one frame's contact patches (ExtractTouchCandidates), for diagnosis.
struct TouchDiagnostics {
  int patches = 0;        // touch-map components of at least min_contact_px
  int too_far = 0;        // its touch_percentile distance is touch_distance_m or more
  int no_component = 0;   // not on a foreground component
  int too_wide = 0;       // the foreground around it covers more than max_tip_area_m2
  int centred = 0;        // the foreground around it is not to one side (min_tip_offset)
  int candidates = 0;
};

/// Reused buffers of ExtractTouchCandidates (no allocation per frame once warm).
struct TouchScratch {
  TouchDiagnostics diagnostics;  // of the last call
  Image<int32_t> labels;  // touch-map components
  std::vector<int> sizes;
  ComponentScratch components;
  struct Patch {
    Eigen::Vector3d p = Eigen::Vector3d::Zero(), n = Eigen::Vector3d::Zero();
    Eigen::Vector3d q = Eigen::Vector3d::Zero();  // sum of the patch's foreground points
    Eigen::Vector2d px = Eigen::Vector2d::Zero();
    int component = -1;
    int offset = 0, filled = 0;  // its slice of `distances`
  };
  std::vector<Patch> patches;
  std::vector<float> distances;  // every patch's pixel distances, patch after patch
};

/// map.touch(u) = 1 where the foreground vertex (world; z = 0: none), which passes the
/// flying-pixel test, lies less than options.contact_distance_m from the background surface.
/// The distance is measured to the surface, not along the ray: the background raycast's vertex
/// nearest to the foreground point within options.surface_search_px pixels, and the distance
/// to its tangent plane (so a fingertip on a curved or oblique surface reads its true gap, not
/// the height above the point seen through it; surface_search_px = 0 takes the vertex on the
/// same ray, Listing 5 as printed). The background must have a surface behind the point, and
/// the foot point must lie within options.max_tangent_offset_m of the vertex. Where it does not
/// (or there is no vertex) and `volume` is given with options.volume_distance_fallback, the gap
/// is the background TSDF at the point over its gradient's length; the reason then records why the raycast could not be used only if
/// the volume cannot either.
void ComputeTouchMap(ImageView<const Eigen::Vector3f> foreground_world,
                     ImageView<const float> foreground_depth, const fusion::ModelMaps& background,
                     const TouchOptions& options, TouchMap& map,
                     const fusion::TsdfVolume* volume = nullptr);

/// The distance from `p` (world) to the zero crossing of `volume`'s TSDF (positive in front of
/// the surface) and the surface normal there: Newton steps along the trilinear TSDF's gradient
/// to the crossing, then the gap to its tangent plane (a projective TSDF seen obliquely reads
/// the distance along the ray; this is the perpendicular one). False outside the truncation
/// band (|tsdf| >= 0.95), next to unobserved voxels, or when no crossing is reached.
bool VolumeSurfaceDistance(const fusion::TsdfVolume& volume, const Eigen::Vector3f& p,
                           float& signed_distance_m, Eigen::Vector3f& normal);

/// One candidate per touch-map component of at least min_contact_px pixels that lies at the
/// narrow end of its foreground component (the fingertip test of TouchOptions, measured with
/// `intrinsics`, the touch map's camera) and whose touch_percentile distance is under
/// touch_distance_m: the mean surface point (foot point) and normal of the patch, its pixel
/// centroid scaled by `pixel_scale` (to full resolution), and that distance as height_m.
/// `foreground` (labels) and `foreground_world` (world points) give the components; without
/// labels every foreground point counts as the patch's component. With `camera_world` (the
/// camera centre, world frame) the position is moved from the seen rim to the contact under the
/// fingertip (TouchOptions::fingertip_radius_m); without it, it stays the patch's foot point.
void ExtractTouchCandidates(const TouchMap& map, ImageView<const float> depth,
                            const ForegroundMask& foreground,
                            ImageView<const Eigen::Vector3f> foreground_world,
                            const Intrinsics& intrinsics, const TouchOptions& options,
                            float pixel_scale, std::vector<input::TouchCandidate>& candidates,
                            TouchScratch& scratch, const Eigen::Vector3f* camera_world = nullptr);

}  // namespace ff::interact
