#include "ff/fusion/options.h"

#include <cmath>

#include "ff/core/error.h"

namespace ff::fusion {

void DepthOptions::Check() const {
  FF_CHECK(min_depth_m >= 0 && max_depth_m > min_depth_m,
           "depth: need 0 <= min_depth_m < max_depth_m, got ", min_depth_m, " and ", max_depth_m);
  bilateral.Check();
  FF_CHECK(pyramid_max_diff_m > 0, "depth: pyramid_max_diff_m must be positive");
  FF_CHECK(normal_max_jump_m > 0, "depth: normal_max_jump_m must be positive");
}

void TrackingOptions::Check() const {
  FF_CHECK(base_level >= 0 && base_level <= 2, "tracking: base_level must be 0, 1 or 2, got ",
           base_level);
  int total = 0;
  for (int it : iterations) {
    FF_CHECK(it >= 0 && it <= 100, "tracking: iterations must be in [0, 100], got ", it);
    total += it;
  }
  FF_CHECK(total > 0, "tracking: at least one ICP iteration is needed");
  FF_CHECK(max_distance_m > 0, "tracking: max_distance_m must be positive");
  FF_CHECK(max_normal_angle_deg > 0 && max_normal_angle_deg <= 90,
           "tracking: max_normal_angle_deg must be in (0, 90]");
  FF_CHECK(min_inlier_ratio >= 0 && min_inlier_ratio < 1,
           "tracking: min_inlier_ratio must be in [0, 1)");
  FF_CHECK(max_condition > 1, "tracking: max_condition must exceed 1");
  FF_CHECK(max_translation_m > 0 && max_rotation_deg > 0,
           "tracking: max_translation_m and max_rotation_deg must be positive");
}

void VolumeOptions::Check() const {
  FF_CHECK(resolution >= 8 && resolution <= 1024 && resolution % 8 == 0,
           "volume: resolution must be a multiple of 8 in [8, 1024], got ", resolution);
  FF_CHECK(size_m > 0 && std::isfinite(size_m), "volume: size_m must be positive, got ", size_m);
  FF_CHECK(std::isfinite(front_distance_m), "volume: front_distance_m must be finite");
}

void IntegrationOptions::Check() const {
  FF_CHECK(truncation_m > 0, "integration: truncation_m must be positive, got ", truncation_m);
  FF_CHECK(max_weight >= 1 && max_weight <= 65535,
           "integration: max_weight must be in [1, 65535], got ", max_weight);
}

void RaycastOptions::Check() const {
  FF_CHECK(near_m > 0 && far_m > near_m, "raycast: need 0 < near_m < far_m");
  FF_CHECK(step_fraction > 0 && step_fraction <= 1, "raycast: step_fraction must be in (0, 1]");
  FF_CHECK(hint_margin_m > 0, "raycast: hint_margin_m must be positive");
}

void FusionOptions::Check() const {
  depth.Check();
  tracking.Check();
  volume.Check();
  integration.Check();
  raycast.Check();
  FF_CHECK(integration.truncation_m >= 2 * volume.size_m / volume.resolution,
           "integration: truncation_m (", integration.truncation_m,
           ") must span at least two voxels (", 2 * volume.size_m / volume.resolution, " m)");
}

}  // namespace ff::fusion
