#include "ff/fusion/options_json.h"

#include "ff/io/json.h"

namespace ff {
FF_JSON_OPTIONS(BilateralOptions, radius_px, sigma_space_px, sigma_depth_m)
}  // namespace ff

namespace ff::fusion {
FF_JSON_OPTIONS(DepthOptions, min_depth_m, max_depth_m, undistort, bilateral, pyramid_max_diff_m,
                normal_max_jump_m)
FF_JSON_OPTIONS(TrackingOptions, base_level, iterations, max_distance_m, max_normal_angle_deg,
                min_inlier_ratio, max_condition, max_translation_m, max_rotation_deg,
                convergence_translation_m, convergence_rotation_deg)
FF_JSON_OPTIONS(VolumeOptions, resolution, size_m, front_distance_m)
FF_JSON_OPTIONS(IntegrationOptions, truncation_m, max_weight, integrate_color)
FF_JSON_OPTIONS(RaycastOptions, near_m, far_m, step_fraction, hint_margin_m, use_start_hint,
                vertex_normals)
FF_JSON_OPTIONS(FusionOptions, depth, tracking, volume, integration, raycast)

nlohmann::json ToJson(const FusionOptions& options) { return options; }

FusionOptions FusionOptionsFromJson(const nlohmann::json& j, const std::string& context) {
  return OptionsFromJson<FusionOptions>(j, context);
}

FusionOptions LoadFusionOptions(const std::string& path) {
  return LoadOptionsJson<FusionOptions>(path);
}

}  // namespace ff::fusion
