#include "ff/fusion/depth_map.h"

#include <algorithm>
#include <cmath>

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff::fusion {

namespace {

bool SameCalibration(const Intrinsics& a, const Intrinsics& b) {
  return a.fx == b.fx && a.fy == b.fy && a.cx == b.cx && a.cy == b.cy && a.width == b.width &&
         a.height == b.height && a.distortion.k1 == b.distortion.k1 &&
         a.distortion.k2 == b.distortion.k2 && a.distortion.p1 == b.distortion.p1 &&
         a.distortion.p2 == b.distortion.p2 && a.distortion.k3 == b.distortion.k3;
}

// Copies `src` into `dst`, dropping values outside [min, max] and non-finite values (NaN, inf
// from a broken source become invalid rather than poisoning the volume).
void ClipDepth(ImageView<const float> src, ImageView<float> dst, float min_m, float max_m) {
  ParallelFor(0, src.height(), [&](int y) {
    const float* s = src.row(y);
    float* d = dst.row(y);
    for (int x = 0; x < src.width(); ++x) {
      const float z = s[x];
      d[x] = (z >= min_m && z <= max_m) ? z : 0.0f;  // false for NaN
    }
  });
}

}  // namespace

void DepthConverter::Convert(ImageView<const float> raw_depth, const Intrinsics& intrinsics,
                             const DepthOptions& options, int first_level, int num_icp_levels,
                             DepthPyramid& out) {
  FF_CHECK(raw_depth.width() == intrinsics.width && raw_depth.height() == intrinsics.height,
           "depth image is ", raw_depth.width(), "x", raw_depth.height(),
           " but the calibration says ", intrinsics.width, "x", intrinsics.height);
  FF_CHECK(first_level >= 0 && num_icp_levels >= 1 && first_level + num_icp_levels <= kMaxLevels,
           "depth pyramid: bad level range");
  const int w = intrinsics.width, h = intrinsics.height;
  FF_CHECK((w >> (first_level + num_icp_levels - 1)) >= 8 &&
               (h >> (first_level + num_icp_levels - 1)) >= 8,
           "depth pyramid: image ", w, "x", h, " too small for ", first_level + num_icp_levels,
           " levels");

  // Clip to the sensor's trusted range, then undistort (nearest neighbour: no blending across
  // depth edges) so every later step works with a pinhole model.
  out.raw.resize(w, h);
  Intrinsics pinhole = intrinsics;
  pinhole.distortion = Distortion{};
  undistorted_ = options.undistort && !intrinsics.distortion.is_zero();
  if (undistorted_) {
    if (!have_maps_ || !SameCalibration(cached_, intrinsics)) {
      // Nearest-neighbour undistortion as a per-pixel source index, built once per calibration.
      Image<float> map_x, map_y;
      intrinsics.UndistortMaps(map_x, map_y);
      remap_index_.resize(w, h);
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const int sx = static_cast<int>(std::floor(map_x(x, y) + 0.5f));
          const int sy = static_cast<int>(std::floor(map_y(x, y) + 0.5f));
          remap_index_(x, y) = (sx >= 0 && sy >= 0 && sx < w && sy < h)
                                   ? static_cast<int32_t>(sy * raw_depth.stride() + sx)
                                   : -1;
        }
      cached_ = intrinsics;
      cached_stride_ = raw_depth.stride();
      have_maps_ = true;
    }
    FF_CHECK(raw_depth.stride() == cached_stride_, "depth conversion: the depth image's row stride changed");
    const float min_m = options.min_depth_m, max_m = options.max_depth_m;
    const float* src = raw_depth.data();
    ParallelFor(0, h, [&](int y) {
      const int32_t* idx = remap_index_.row(y);
      float* dst = out.raw.row(y);
      for (int x = 0; x < w; ++x) {
        const float z = idx[x] >= 0 ? src[idx[x]] : 0.0f;
        dst[x] = (z >= min_m && z <= max_m) ? z : 0.0f;  // false for NaN
      }
    });
  } else {
    ClipDepth(raw_depth, out.raw, options.min_depth_m, options.max_depth_m);
  }

  float max_depth = 0;
#pragma omp parallel for reduction(max : max_depth)
  for (int y = 0; y < h; ++y) {
    const float* r = out.raw.row(y);
    for (int x = 0; x < w; ++x) max_depth = std::max(max_depth, r[x]);
  }
  out.max_depth_m = max_depth;

  // Discontinuity-aware halving of the raw depth down to the first ICP level, the bilateral
  // filter there (the finer levels are never used by ICP, so filtering them would be wasted
  // work), then further halving of the filtered map.
  out.intrinsics[0] = pinhole;
  out.first_level = first_level;
  out.num_levels = first_level + num_icp_levels;
  for (int l = 1; l < out.num_levels; ++l) out.intrinsics[l] = pinhole.level(l);
  ImageView<const float> base = out.raw;
  for (int l = 1; l <= first_level; ++l) {
    DownsampleDepth(base, out.depth[l], options.pyramid_max_diff_m);
    base = out.depth[l];
  }
  Image<float>& filtered = first_level == 0 ? out.depth[0] : filtered_full_;
  filtered.resize(base.width(), base.height());
  BilateralFilterDepth(base, filtered, options.bilateral);
  if (first_level > 0) out.depth[first_level].swap(filtered_full_);
  for (int l = first_level + 1; l < out.num_levels; ++l)
    DownsampleDepth(out.depth[l - 1], out.depth[l], options.pyramid_max_diff_m);
  for (int l = first_level; l < out.num_levels; ++l) {
    const int lw = out.depth[l].width(), lh = out.depth[l].height();
    out.vertices[l].resize(lw, lh);
    out.normals[l].resize(lw, lh);
    ComputeVertexMap(out.depth[l], out.intrinsics[l], out.vertices[l]);
    ComputeNormalMap(out.vertices[l], out.normals[l], options.normal_max_jump_m);
  }
}

void DepthConverter::UndistortLikeDepth(ImageView<const Rgb8> color, Image<Rgb8>& out) const {
  out.resize(color.width(), color.height());
  if (!undistorted_) {
    for (int y = 0; y < color.height(); ++y) std::copy_n(color.row(y), color.width(), out.row(y));
    return;
  }
  FF_CHECK(color.width() == remap_index_.width() && color.height() == remap_index_.height() &&
               color.stride() == cached_stride_,
           "colour image ", color.width(), "x", color.height(), " does not match the depth image");
  const Rgb8* src = color.data();
  ParallelFor(0, color.height(), [&](int y) {
    const int32_t* idx = remap_index_.row(y);
    Rgb8* dst = out.row(y);
    for (int x = 0; x < color.width(); ++x) dst[x] = idx[x] >= 0 ? src[idx[x]] : Rgb8{};
  });
}

}  // namespace ff::fusion
