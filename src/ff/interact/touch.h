// Touch on any surface (thesis 5.2.2, Listing 5, Figs. 5.10 and 5.16).
//
// The background volume holds the scene without the user (the foreground is masked out of its
// integration), so its raycast from the current camera sees *through* the hand to the surface
// below. Listing 5 walks each pixel's ray through the background: where the background's zero
// crossing lies within `contact_distance_m` of the foreground point on the same ray, that
// foreground point touches the surface. Depth-aware connected components of the touch map drop
// noise and give one candidate per contact patch (its surface position and normal), which
// input::TouchTracker follows over time.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "ff/core/image.h"
#include "ff/fusion/raycast.h"
#include "ff/input/touch_tracker.h"
#include "ff/interact/options.h"
#include "ff/interact/segmentation.h"

namespace ff::interact {

/// touch(u) = 1 where the foreground vertex (world; z = 0: none), which passes the flying-pixel
/// test, lies less than options.contact_distance_m above the background surface seen through it
/// (the background raycast's vertex and normal at the same pixel). distance(u) gets that height
/// (metres; a large value where either is missing or the pixel is a flyer).
void ComputeTouchMap(ImageView<const Eigen::Vector3f> foreground_world,
                     ImageView<const float> foreground_depth, const fusion::ModelMaps& background,
                     const TouchOptions& options, Image<uint8_t>& touch, Image<float>& distance);

/// One candidate per touch-map component of at least min_contact_px pixels that reaches an
/// extremity of its foreground component and whose touch_percentile height is under
/// touch_distance_m: the mean background point and normal of the patch, its pixel centroid
/// scaled by `pixel_scale` (to full resolution), and that height as height_m.
/// `foreground` (labels) and `foreground_world` (world points) give the components that the
/// extremity test measures against.
void ExtractTouchCandidates(ImageView<const uint8_t> touch, ImageView<const float> distance,
                            ImageView<const float> depth, const fusion::ModelMaps& background,
                            const ForegroundMask& foreground,
                            ImageView<const Eigen::Vector3f> foreground_world,
                            const TouchOptions& options, float pixel_scale,
                            std::vector<input::TouchCandidate>& candidates,
                            Image<int32_t>& labels, ComponentScratch& scratch);

}  // namespace ff::interact
