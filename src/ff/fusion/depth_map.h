// Step 1 of KinectFusion (thesis 5.2.3): depth map conversion.
//
// Raw depth (metres, 0 = invalid) -> range-clipped, undistorted depth for integration, and a
// pyramid of bilateral-filtered depth with camera-frame vertex and normal maps per level for ICP.
#pragma once

#include <array>

#include "ff/core/depth_processing.h"
#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/fusion/options.h"

namespace ff::fusion {

constexpr int kMaxLevels = 6;  // full resolution + up to five halvings

/// One frame's measurement pyramid. Level 0 is full resolution; levels [first_level,
/// first_level + num_icp_levels) carry vertex and normal maps.
struct DepthPyramid {
  Image<float> raw;                       // clipped (and undistorted) raw depth, full resolution
  // Halved per level; from first_level on bilateral-filtered (finer levels hold the unfiltered
  // halvings of `raw`, level 0 is empty unless first_level == 0).
  std::array<Image<float>, kMaxLevels> depth;
  std::array<VertexMap, kMaxLevels> vertices;  // camera frame, z = 0 invalid
  std::array<NormalMap, kMaxLevels> normals;   // camera frame, zero = invalid
  std::array<Intrinsics, kMaxLevels> intrinsics;  // pinhole (distortion removed) per level
  int first_level = 0;
  int num_levels = 0;  // levels with depth maps: first_level + num_icp_levels
  float max_depth_m = 0;  // largest valid raw depth (bounds the integration sweep)
};

/// Precomputed per-calibration state (undistortion maps). Rebuilt when the calibration changes.
class DepthConverter {
 public:
  /// Fills `out` from `raw_depth` (size must match `intrinsics`). `first_level` and
  /// `num_icp_levels` say which levels get vertex/normal maps.
  void Convert(ImageView<const float> raw_depth, const Intrinsics& intrinsics,
               const DepthOptions& options, int first_level, int num_icp_levels,
               DepthPyramid& out);

  /// Applies the last Convert()'s undistortion to a colour image registered to that depth
  /// image (same size), so colour and `DepthPyramid::raw` share the pinhole model.
  void UndistortLikeDepth(ImageView<const Rgb8> color, Image<Rgb8>& out) const;

 private:
  Intrinsics cached_;
  bool have_maps_ = false;   // remap_index_ is valid (the calibration has distortion)
  bool undistorted_ = false; // the last Convert() used remap_index_
  Image<int32_t> remap_index_;  // undistorted pixel -> source pixel index (-1: outside)
  std::ptrdiff_t cached_stride_ = 0;
  Image<float> filtered_full_;  // bilateral output, swapped into the pyramid
};

}  // namespace ff::fusion
