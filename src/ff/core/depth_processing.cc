#include "ff/core/depth_processing.h"

#include <cmath>
#include <vector>

#if defined(__AVX2__)
#include <immintrin.h>
#endif

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff {

void BilateralOptions::Check() const {
  FF_CHECK(radius_px >= 0 && radius_px <= 15, "bilateral: radius_px must be in [0, 15], got ",
           radius_px);
  FF_CHECK(sigma_space_px > 0 && sigma_depth_m > 0,
           "bilateral: sigma_space_px and sigma_depth_m must be positive");
}

void BilateralFilterDepth(ImageView<const float> src, ImageView<float> dst,
                          const BilateralOptions& options) {
  options.Check();
  FF_CHECK(src.width() == dst.width() && src.height() == dst.height(),
           "BilateralFilterDepth: size mismatch");
  const int r = options.radius_px;
  const int w = src.width(), h = src.height();
  // Spatial weights per offset, and range weights tabulated on a fine grid of |d| so the inner
  // loop does table look-ups instead of exp().
  const int side = 2 * r + 1;
  float spatial[31 * 31];
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx)
      spatial[(dy + r) * side + (dx + r)] =
          std::exp(-(dx * dx + dy * dy) / (2 * options.sigma_space_px * options.sigma_space_px));
  constexpr int kRangeBins = 256;
  const float range_max = 3.0f * options.sigma_depth_m;  // weights beyond 3 sigma are ~0
  const float bin_scale = (kRangeBins - 1) / range_max;
  float range_lut[kRangeBins];
  for (int i = 0; i < kRangeBins; ++i) {
    const float d = i / bin_scale;
    range_lut[i] = std::exp(-d * d / (2 * options.sigma_depth_m * options.sigma_depth_m));
  }

  // One output pixel, every tap in order (the image borders, and builds without AVX2).
  const auto filter_pixel = [&](int x, int y, int y0, int y1) {
    const float c = src(x, y);
    if (!(c > 0)) return 0.0f;
    const int x0 = std::max(0, x - r), x1 = std::min(w - 1, x + r);
    float sum = 0, wsum = 0;
    for (int yy = y0; yy <= y1; ++yy) {
      const float* row = src.row(yy);
      const float* sp = spatial + (yy - y + r) * side + (r - x);
      for (int xx = x0; xx <= x1; ++xx) {
        const float d = row[xx];
        const float diff = std::abs(d - c);
        if (d > 0 && diff < range_max) {
          const float wgt = sp[xx] * range_lut[static_cast<int>(diff * bin_scale)];
          sum += wgt * d;
          wsum += wgt;
        }
      }
    }
    return sum / wsum;  // wsum >= 1 (the centre pixel)
  };

  ParallelFor(0, h, [&](int y) {
    float* out = dst.row(y);
    const int y0 = std::max(0, y - r), y1 = std::min(h - 1, y + r);
    int x = 0;
#if defined(__AVX2__) && defined(__FMA__)
    // Eight output pixels at a time where the whole window lies inside the row: the same taps
    // in the same order per lane, range weights gathered from the table.
    for (; x < std::min(r, w); ++x) out[x] = filter_pixel(x, y, y0, y1);
    const __m256 zero = _mm256_setzero_ps();
    const __m256 abs_mask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
    const __m256 vmax = _mm256_set1_ps(range_max), vscale = _mm256_set1_ps(bin_scale);
    for (; x + 8 + r <= w; x += 8) {
      const __m256 c = _mm256_loadu_ps(src.row(y) + x);
      const __m256 centre_valid = _mm256_cmp_ps(c, zero, _CMP_GT_OQ);
      if (_mm256_movemask_ps(centre_valid) == 0) {
        _mm256_storeu_ps(out + x, zero);
        continue;
      }
      __m256 sum = zero, wsum = zero;
      for (int yy = y0; yy <= y1; ++yy) {
        const float* row = src.row(yy) + x - r;
        const float* sp = spatial + (yy - y + r) * side;
        for (int t = 0; t < side; ++t) {
          const __m256 d = _mm256_loadu_ps(row + t);
          const __m256 diff = _mm256_and_ps(_mm256_sub_ps(d, c), abs_mask);
          const __m256 use = _mm256_and_ps(_mm256_cmp_ps(d, zero, _CMP_GT_OQ),
                                           _mm256_cmp_ps(diff, vmax, _CMP_LT_OQ));
          const __m256i bin = _mm256_cvttps_epi32(_mm256_mul_ps(diff, vscale));
          const __m256 range = _mm256_mask_i32gather_ps(zero, range_lut, bin, use, 4);
          const __m256 wgt = _mm256_mul_ps(_mm256_set1_ps(sp[t]), range);  // 0 where unused
          sum = _mm256_fmadd_ps(wgt, d, sum);
          wsum = _mm256_add_ps(wsum, wgt);
        }
      }
      const __m256 res = _mm256_div_ps(sum, wsum);
      _mm256_storeu_ps(out + x, _mm256_blendv_ps(zero, res, centre_valid));
    }
#endif
    for (; x < w; ++x) out[x] = filter_pixel(x, y, y0, y1);
  });
}

namespace {

// Each output pixel averages the valid samples of its 2x2 block within max_diff_m of the
// block's reference sample, reference(v) (0 where the block has none valid).
template <typename Reference>
void HalveDepth(ImageView<const float> src, Image<float>& dst, float max_diff_m,
                Reference reference) {
  const int w = src.width() / 2, h = src.height() / 2;
  dst.resize(w, h);
  ParallelFor(0, h, [&](int y) {
    const float* r0 = src.row(2 * y);
    const float* r1 = src.row(2 * y + 1);
    float* out = dst.row(y);
    for (int x = 0; x < w; ++x) {
      const float v[4] = {r0[2 * x], r0[2 * x + 1], r1[2 * x], r1[2 * x + 1]};
      const float ref = reference(v);
      float sum = 0;
      int n = 0;
      for (float d : v)
        if (d > 0 && std::abs(d - ref) <= max_diff_m) {
          sum += d;
          ++n;
        }
      out[x] = n > 0 ? sum / n : 0.0f;
    }
  });
}

}  // namespace

void DownsampleDepth(ImageView<const float> src, Image<float>& dst, float max_diff_m) {
  HalveDepth(src, dst, max_diff_m, [](const float* v) {
    for (int k = 0; k < 4; ++k)
      if (v[k] > 0) return v[k];  // the block's first valid sample
    return 0.0f;
  });
}

void HalveDepthNearestSurface(ImageView<const float> src, float max_diff_m, Image<float>& dst) {
  FF_CHECK(max_diff_m > 0, "HalveDepthNearestSurface: max_diff_m must be positive");
  HalveDepth(src, dst, max_diff_m, [](const float* v) {
    float nearest = 0;
    for (int k = 0; k < 4; ++k)
      if (v[k] > 0 && (nearest == 0 || v[k] < nearest)) nearest = v[k];
    return nearest;
  });
}

void ComputeVertexMap(ImageView<const float> depth, const Intrinsics& intrinsics,
                      ImageView<Eigen::Vector3f> vertices) {
  FF_CHECK(depth.width() == vertices.width() && depth.height() == vertices.height(),
           "ComputeVertexMap: size mismatch");
  const float fx_inv = 1.0f / static_cast<float>(intrinsics.fx);
  const float fy_inv = 1.0f / static_cast<float>(intrinsics.fy);
  const float cx = static_cast<float>(intrinsics.cx), cy = static_cast<float>(intrinsics.cy);
  ParallelFor(0, depth.height(), [&](int y) {
    const float* d = depth.row(y);
    Eigen::Vector3f* v = vertices.row(y);
    const float yn = (y - cy) * fy_inv;
    for (int x = 0; x < depth.width(); ++x) {
      const float z = d[x] > 0 ? d[x] : 0.0f;
      v[x] = Eigen::Vector3f((x - cx) * fx_inv * z, yn * z, z);
    }
  });
}

namespace {

// Central-difference normals of `vertices`; depth(x, y) is the camera z of vertex (x, y) (0 =
// missing). The normals face `camera`; zero at the border, next to a missing neighbour and
// across a jump of more than max_jump.
template <typename Depth>
void CentralDifferenceNormals(ImageView<const Eigen::Vector3f> vertices, const Depth& depth,
                              const Eigen::Vector3f& camera, ImageView<Eigen::Vector3f> normals,
                              float max_jump) {
  FF_CHECK(normals.width() == vertices.width() && normals.height() == vertices.height(),
           "ComputeNormalMap: size mismatch");
  const int w = vertices.width(), h = vertices.height();
  ParallelFor(0, h, [&](int y) {
    Eigen::Vector3f* n = normals.row(y);
    if (y == 0 || y == h - 1) {
      for (int x = 0; x < w; ++x) n[x].setZero();
      return;
    }
    const Eigen::Vector3f* up = vertices.row(y - 1);
    const Eigen::Vector3f* mid = vertices.row(y);
    const Eigen::Vector3f* down = vertices.row(y + 1);
    n[0].setZero();
    n[w - 1].setZero();
    for (int x = 1; x < w - 1; ++x) {
      const float zc = depth(x, y);
      const float zl = depth(x - 1, y), zr = depth(x + 1, y), zu = depth(x, y - 1),
                  zd = depth(x, y + 1);
      if (zc <= 0 || zl <= 0 || zr <= 0 || zu <= 0 || zd <= 0 || std::abs(zl - zc) > max_jump ||
          std::abs(zr - zc) > max_jump || std::abs(zu - zc) > max_jump ||
          std::abs(zd - zc) > max_jump) {
        n[x].setZero();
        continue;
      }
      Eigen::Vector3f c = (mid[x + 1] - mid[x - 1]).cross(down[x] - up[x]);
      const float len = c.norm();
      if (len <= 0) {
        n[x].setZero();
        continue;
      }
      c /= len;
      if (c.dot(mid[x] - camera) > 0) c = -c;  // face the camera
      n[x] = c;
    }
  });
}

}  // namespace

void ComputeNormalMap(ImageView<const Eigen::Vector3f> vertices,
                      ImageView<Eigen::Vector3f> normals, float max_depth_jump_m) {
  CentralDifferenceNormals(
      vertices, [&](int x, int y) { return vertices(x, y).z(); }, Eigen::Vector3f::Zero(), normals,
      max_depth_jump_m);
}

void ComputeNormalMap(ImageView<const Eigen::Vector3f> vertices, ImageView<const float> depth,
                      const Eigen::Vector3f& camera, ImageView<Eigen::Vector3f> normals,
                      float max_depth_jump_m) {
  FF_CHECK(depth.width() == vertices.width() && depth.height() == vertices.height(),
           "ComputeNormalMap: depth size mismatch");
  CentralDifferenceNormals(
      vertices, [&](int x, int y) { return depth(x, y); }, camera, normals, max_depth_jump_m);
}

}  // namespace ff
