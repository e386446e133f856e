#include "ff/fusion/integrate.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#if defined(__AVX2__)
#include <immintrin.h>
#endif

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff::fusion {

namespace {

// Intersects [lo, hi] with {k : c0 + k c1 >= 0}.
inline void ClipLinear(float c0, float c1, float& lo, float& hi) {
  if (c1 > 0) {
    lo = std::max(lo, -c0 / c1);
  } else if (c1 < 0) {
    hi = std::min(hi, -c0 / c1);
  } else if (c0 < 0) {
    hi = -1;
    lo = 1;
  }
}


// Per-column constants of the sweep.
struct ColumnParams {
  float ax, ay, az;  // camera-frame centre of voxel k = 0
  float bx, by, bz;  // camera-frame step per k
  float fx, fy, cx, cy;
  int w, h;
  std::ptrdiff_t stride;
  float mu, inv_mu;
  int max_weight;
};

// The per-voxel update of Listing 3 (lines 2-14), written once; the AVX2 path below computes
// the same expressions eight voxels at a time.
inline uint32_t UpdateVoxel(const ColumnParams& c, const float* dep, int k, uint32_t old,
                            bool& near) {
  const float kf = static_cast<float>(k);
  const float px = c.ax + kf * c.bx, py = c.ay + kf * c.by, pz = c.az + kf * c.bz;
  const float inv_z = 1.0f / pz;
  const float xn = px * inv_z, yn = py * inv_z;
  int u = static_cast<int>(c.fx * xn + c.cx + 0.5f);
  int v = static_cast<int>(c.fy * yn + c.cy + 0.5f);
  u = std::min(std::max(u, 0), c.w - 1);
  v = std::min(std::max(v, 0), c.h - 1);
  const float d = dep[v * c.stride + u];
  // Signed distance along the ray through the voxel (positive in front of the surface).
  const float sdf = (d - pz) * std::sqrt(1.0f + xn * xn + yn * yn);
  const bool update = (d > 0.0f) & (sdf >= -c.mu);
  near = update & (sdf < c.mu);
  if (!update) return old;
  const float tsdf = std::min(1.0f, sdf * c.inv_mu);
  const int ow = static_cast<int>(old >> 16);
  const float ot = static_cast<float>(static_cast<int16_t>(old & 0xffffu)) * (1.0f / kTsdfScale);
  const int nw = std::min(ow + 1, c.max_weight);
  const float nt = (ot * static_cast<float>(ow) + tsdf) / static_cast<float>(ow + 1);
  const int ti = static_cast<int>(std::nearbyint(nt * kTsdfScale));
  return (static_cast<uint32_t>(ti) & 0xffffu) | (static_cast<uint32_t>(nw) << 16);
}

// Sweeps voxels k0..k1 of column (i, j). The column's voxels come in runs of 8 (one brick row):
// `vox` is the column's first voxel and consecutive runs are `brick_stride` apart. `blocks` is
// the column's row of occupancy blocks (one byte per brick along k): every block that receives
// a near-surface voxel is marked.
#if defined(__AVX2__) && defined(__FMA__)
// Listing 3's running average on eight packed voxels (int16 tsdf, uint16 weight) with new
// truncated values `tsdf`: the AVX2 twin of UpdateVoxel's arithmetic.
inline __m256i RunningAverage8(__m256i old, __m256 tsdf, __m256i maxw) {
  const __m256 one = _mm256_set1_ps(1.0f);
  const __m256i ow = _mm256_srli_epi32(old, 16);
  const __m256 ot = _mm256_mul_ps(
      _mm256_cvtepi32_ps(_mm256_srai_epi32(_mm256_slli_epi32(old, 16), 16)),
      _mm256_set1_ps(1.0f / kTsdfScale));
  const __m256i nw = _mm256_min_epi32(_mm256_add_epi32(ow, _mm256_set1_epi32(1)), maxw);
  const __m256 owf = _mm256_cvtepi32_ps(ow);
  const __m256 nt = _mm256_div_ps(_mm256_fmadd_ps(ot, owf, tsdf), _mm256_add_ps(owf, one));
  const __m256i ti = _mm256_cvtps_epi32(_mm256_mul_ps(nt, _mm256_set1_ps(kTsdfScale)));  // nearest even
  return _mm256_or_si256(_mm256_and_si256(ti, _mm256_set1_epi32(0xffff)),
                         _mm256_slli_epi32(nw, 16));
}
#endif

void IntegrateColumn(const ColumnParams& c, const float* dep, uint32_t* vox,
                     std::ptrdiff_t brick_stride, int k0, int k1, uint8_t* blocks) {
#if defined(__AVX2__) && defined(__FMA__)
  const __m256 ax = _mm256_set1_ps(c.ax), ay = _mm256_set1_ps(c.ay), az = _mm256_set1_ps(c.az);
  const __m256 bx = _mm256_set1_ps(c.bx), by = _mm256_set1_ps(c.by), bz = _mm256_set1_ps(c.bz);
  const __m256 fx = _mm256_set1_ps(c.fx), fy = _mm256_set1_ps(c.fy);
  const __m256 cxh = _mm256_set1_ps(c.cx + 0.5f), cyh = _mm256_set1_ps(c.cy + 0.5f);
  const __m256i zero_i = _mm256_setzero_si256();
  const __m256i wmax = _mm256_set1_epi32(c.w - 1), hmax = _mm256_set1_epi32(c.h - 1);
  const __m256i stride = _mm256_set1_epi32(static_cast<int>(c.stride));
  const __m256 one = _mm256_set1_ps(1.0f), zero = _mm256_setzero_ps();
  const __m256 mu = _mm256_set1_ps(c.mu), neg_mu = _mm256_set1_ps(-c.mu);
  const __m256 inv_mu = _mm256_set1_ps(c.inv_mu);
  const __m256i maxw = _mm256_set1_epi32(c.max_weight);
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  for (int kb = k0 & ~7; kb <= k1; kb += 8) {
    // Lanes outside [k0, k1] (first and last run) keep their voxel.
    const __m256i lane_k = _mm256_add_epi32(_mm256_set1_epi32(kb), lane);
    const __m256 in_range = _mm256_castsi256_ps(_mm256_andnot_si256(
        _mm256_or_si256(_mm256_cmpgt_epi32(_mm256_set1_epi32(k0), lane_k),
                        _mm256_cmpgt_epi32(lane_k, _mm256_set1_epi32(k1))),
        _mm256_set1_epi32(-1)));
    uint32_t* run = vox + (kb >> 3) * brick_stride;
    const __m256 kf = _mm256_cvtepi32_ps(lane_k);
    const __m256 px = _mm256_fmadd_ps(kf, bx, ax);
    const __m256 py = _mm256_fmadd_ps(kf, by, ay);
    const __m256 pz = _mm256_fmadd_ps(kf, bz, az);
    const __m256 inv_z = _mm256_div_ps(one, pz);
    const __m256 xn = _mm256_mul_ps(px, inv_z), yn = _mm256_mul_ps(py, inv_z);
    __m256i u = _mm256_cvttps_epi32(_mm256_fmadd_ps(fx, xn, cxh));
    __m256i v = _mm256_cvttps_epi32(_mm256_fmadd_ps(fy, yn, cyh));
    u = _mm256_min_epi32(_mm256_max_epi32(u, zero_i), wmax);
    v = _mm256_min_epi32(_mm256_max_epi32(v, zero_i), hmax);
    const __m256i idx = _mm256_add_epi32(_mm256_mullo_epi32(v, stride), u);
    const __m256 d = _mm256_i32gather_ps(dep, idx, 4);
    const __m256 ray = _mm256_sqrt_ps(_mm256_fmadd_ps(xn, xn, _mm256_fmadd_ps(yn, yn, one)));
    const __m256 sdf = _mm256_mul_ps(_mm256_sub_ps(d, pz), ray);
    const __m256 update = _mm256_and_ps(
        in_range, _mm256_and_ps(_mm256_cmp_ps(d, zero, _CMP_GT_OQ),
                                _mm256_cmp_ps(sdf, neg_mu, _CMP_GE_OQ)));
    const int update_bits = _mm256_movemask_ps(update);
    if (update_bits == 0) continue;
    const __m256 tsdf = _mm256_min_ps(one, _mm256_mul_ps(sdf, inv_mu));
    const __m256i old = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(run));
    const __m256i packed = RunningAverage8(old, tsdf, maxw);
    const __m256i out = _mm256_blendv_epi8(old, packed, _mm256_castps_si256(update));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(run), out);
    const int near_bits = _mm256_movemask_ps(_mm256_and_ps(update, _mm256_cmp_ps(sdf, mu, _CMP_LT_OQ)));
    if (near_bits != 0) {
      blocks[kb >> TsdfVolume::kBlockShift] = 1;  // the run is one brick
    }
  }
#else
  // Voxel k lives at vox[(k >> 3) * brick_stride + (k & 7)].
  const auto at = [&](int k) -> uint32_t& { return vox[(k >> 3) * brick_stride + (k & 7)]; };
  for (int k = k0; k <= k1; ++k) {
    bool near;
    at(k) = UpdateVoxel(c, dep, k, at(k), near);
    if (near) blocks[k >> TsdfVolume::kBlockShift] = 1;
  }
#endif
}

}  // namespace

void FrustumColumnRange(const Eigen::Vector3f& a, const Eigen::Vector3f& b,
                        const Intrinsics& intrinsics, float near_m, float far_m, int dim_z,
                        int& k0, int& k1) {
  const float fx = static_cast<float>(intrinsics.fx), fy = static_cast<float>(intrinsics.fy);
  const float cx = static_cast<float>(intrinsics.cx), cy = static_cast<float>(intrinsics.cy);
  const float umax = intrinsics.width - 0.5f, vmax = intrinsics.height - 0.5f;
  float lo = 0, hi = static_cast<float>(dim_z - 1);
  ClipLinear(a.z() - near_m, b.z(), lo, hi);                 // pz >= near
  ClipLinear(far_m - a.z(), -b.z(), lo, hi);                 // pz <= far
  ClipLinear(fx * a.x() + (cx + 0.5f) * a.z(), fx * b.x() + (cx + 0.5f) * b.z(), lo, hi);  // u >= -0.5
  ClipLinear((umax - cx) * a.z() - fx * a.x(), (umax - cx) * b.z() - fx * b.x(), lo, hi);  // u <= w-0.5
  ClipLinear(fy * a.y() + (cy + 0.5f) * a.z(), fy * b.y() + (cy + 0.5f) * b.z(), lo, hi);
  ClipLinear((vmax - cy) * a.z() - fy * a.y(), (vmax - cy) * b.z() - fy * b.y(), lo, hi);
  if (!(lo <= hi)) {
    k0 = 1;
    k1 = 0;
    return;
  }
  k0 = std::max(0, static_cast<int>(std::ceil(lo)));
  k1 = std::min(dim_z - 1, static_cast<int>(std::floor(hi)));
}

IntegrationStats IntegrateDepthDense(ImageView<const float> depth, const Intrinsics& intrinsics,
                                     const Rigid3d& world_from_cam, float max_depth_m,
                                     const IntegrationOptions& options, TsdfVolume& volume) {
  options.Check();
  FF_CHECK(depth.width() == intrinsics.width && depth.height() == intrinsics.height,
           "IntegrateDepthDense: depth is ", depth.width(), "x", depth.height(),
           ", intrinsics say ", intrinsics.width, "x", intrinsics.height);
  IntegrationStats stats;
  if (!(max_depth_m > 0)) return stats;
  const Eigen::Vector3i dims = volume.dims();
  const float vs = volume.voxel_size();
  const float mu = options.truncation_m;
  const Rigid3f cam_from_world = world_from_cam.inverse().cast<float>();
  const Eigen::Vector3f b = cam_from_world.rotation_matrix().col(2) * vs;
  const float fx = static_cast<float>(intrinsics.fx), fy = static_cast<float>(intrinsics.fy);
  const float cx = static_cast<float>(intrinsics.cx), cy = static_cast<float>(intrinsics.cy);
  const float far_m = max_depth_m + mu;
  constexpr float kNear = 0.05f;
  std::size_t visited = 0;
  // Chunks of 8 slabs: one block row each, so no two threads mark the same occupancy block.
#pragma omp parallel for schedule(dynamic, TsdfVolume::kBlockSize) reduction(+ : visited)
  for (int i = 0; i < dims.x(); ++i) {
    for (int j = 0; j < dims.y(); ++j) {
      const Eigen::Vector3f a = cam_from_world * volume.VoxelCenter(i, j, 0);
      int k0, k1;
      FrustumColumnRange(a, b, intrinsics, kNear, far_m, dims.z(), k0, k1);
      if (k0 > k1) continue;
      visited += static_cast<std::size_t>(k1 - k0 + 1);
      const ColumnParams c{a.x(), a.y(), a.z(), b.x(), b.y(), b.z(), fx, fy, cx, cy,
                           intrinsics.width, intrinsics.height, depth.stride(), mu, 1.0f / mu,
                           options.max_weight};
      IntegrateColumn(c, depth.data(), volume.data() + volume.Index(i, j, 0),
                      TsdfVolume::kBrickVoxels, k0, k1, volume.block_column(i, j));
    }
  }
  stats.voxels_visited = visited;
  return stats;
}

namespace {

// Per 8x8-pixel tile of the depth map: the nearest and farthest valid depth and whether any
// pixel is invalid. A brick's footprint in the image is covered by a few tiles, which bound the
// signed distances of all its voxels at once.
constexpr int kTileShift = 3;
struct DepthTile {
  float min_d;       // +inf when the tile has no valid pixel
  float max_d;       // 0 when the tile has no valid pixel
  int32_t invalid;   // the tile has an invalid pixel
};

void ComputeDepthTiles(ImageView<const float> depth, std::vector<DepthTile>& tiles, int& tiles_x,
                       int& tiles_y) {
  const int w = depth.width(), h = depth.height();
  tiles_x = (w + (1 << kTileShift) - 1) >> kTileShift;
  tiles_y = (h + (1 << kTileShift) - 1) >> kTileShift;
  if (tiles.size() < static_cast<std::size_t>(tiles_x) * tiles_y)
    tiles.resize(static_cast<std::size_t>(tiles_x) * tiles_y);  // grows once, then reused
  const int tx = tiles_x;
  ParallelFor(0, tiles_y, [&](int ty) {
    const int y0 = ty << kTileShift, y1 = std::min(h, y0 + (1 << kTileShift));
    for (int t = 0; t < tx; ++t) {
      const int x0 = t << kTileShift, x1 = std::min(w, x0 + (1 << kTileShift));
      float lo = std::numeric_limits<float>::infinity(), hi = 0;
      int invalid = 0;
      for (int y = y0; y < y1; ++y) {
        const float* row = depth.row(y);
        for (int x = x0; x < x1; ++x) {
          const float d = row[x];
          const bool valid = d > 0;
          invalid |= !valid;
          lo = valid ? std::min(lo, d) : lo;
          hi = valid ? std::max(hi, d) : hi;
        }
      }
      tiles[static_cast<std::size_t>(ty) * tx + t] = DepthTile{lo, hi, invalid};
    }
  });
}

// What a frame does to one brick, decided from bounds (conservatively: kMixed when unsure).
enum class BrickCase { kUntouched, kFree, kMixed };

#if defined(__AVX2__) && defined(__FMA__)
// The update of Listing 3 for a brick whose voxels all see free space (tsdf = 1, every voxel
// updated, none near the surface): the same arithmetic as IntegrateColumn's without the
// projection and the depth gather. Runs whose voxels do not change are not written back, and
// runs of saturated free space (tsdf 1, weight at the cap: `saturated`, when the update leaves
// such a voxel as it is, which FreeSpaceSaturated checks) are not even updated.
inline __m256i SaturatedFree(int max_weight) {
  return _mm256_set1_epi32(static_cast<int>(0x7fffu | (static_cast<uint32_t>(max_weight) << 16)));
}
bool FreeSpaceSaturated(int max_weight) {
  const __m256i sat = SaturatedFree(max_weight);
  const __m256i after = RunningAverage8(sat, _mm256_set1_ps(1.0f), _mm256_set1_epi32(max_weight));
  return _mm256_movemask_epi8(_mm256_cmpeq_epi32(after, sat)) == -1;
}
inline void IntegrateFreeRun(uint32_t* run, __m256 one, __m256i maxw, __m256i sat, bool skip_sat) {
  const __m256i old = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(run));
  if (skip_sat && _mm256_movemask_epi8(_mm256_cmpeq_epi32(old, sat)) == -1) return;
  const __m256i packed = RunningAverage8(old, one, maxw);
  if (_mm256_movemask_epi8(_mm256_cmpeq_epi32(packed, old)) != -1)
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(run), packed);
}
void IntegrateFreeBrick(uint32_t* brick, int max_weight, bool skip_sat) {
  const __m256 one = _mm256_set1_ps(1.0f);
  const __m256i maxw = _mm256_set1_epi32(max_weight), sat = SaturatedFree(max_weight);
  for (int r = 0; r < TsdfVolume::kBrickVoxels; r += 8)
    IntegrateFreeRun(brick + r, one, maxw, sat, skip_sat);
}
// The same for the 16 columns (8 voxels each) of one quad of a brick: columns li0..li0+3 by
// lj0..lj0+3.
void IntegrateFreeQuad(uint32_t* brick, int li0, int lj0, int max_weight, bool skip_sat) {
  const __m256 one = _mm256_set1_ps(1.0f);
  const __m256i maxw = _mm256_set1_epi32(max_weight), sat = SaturatedFree(max_weight);
  constexpr int B = TsdfVolume::kBlockSize;
  for (int li = li0; li < li0 + B / 2; ++li)
    for (int lj = lj0; lj < lj0 + B / 2; ++lj)
      IntegrateFreeRun(brick + (li * B + lj) * B, one, maxw, sat, skip_sat);
}
constexpr bool kHaveFreeBrick = true;

// The smallest and the largest of eight lanes.
inline float HorizontalMin(__m256 a) {
  __m128 m = _mm_min_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps(a, 1));
  m = _mm_min_ps(m, _mm_movehl_ps(m, m));
  m = _mm_min_ss(m, _mm_shuffle_ps(m, m, 1));
  return _mm_cvtss_f32(m);
}
inline float HorizontalMax(__m256 a) {
  __m128 m = _mm_max_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps(a, 1));
  m = _mm_max_ps(m, _mm_movehl_ps(m, m));
  m = _mm_max_ss(m, _mm_shuffle_ps(m, m, 1));
  return _mm_cvtss_f32(m);
}
#else
bool FreeSpaceSaturated(int) { return false; }
void IntegrateFreeBrick(uint32_t*, int, bool) {}
void IntegrateFreeQuad(uint32_t*, int, int, int, bool) {}
constexpr bool kHaveFreeBrick = false;  // the scalar build sweeps every brick per column
#endif

}  // namespace

IntegrationStats IntegrateDepth(ImageView<const float> depth, const Intrinsics& intrinsics,
                                const Rigid3d& world_from_cam, float max_depth_m,
                                const IntegrationOptions& options, TsdfVolume& volume) {
  options.Check();
  FF_CHECK(depth.width() == intrinsics.width && depth.height() == intrinsics.height,
           "IntegrateDepth: depth is ", depth.width(), "x", depth.height(), ", intrinsics say ",
           intrinsics.width, "x", intrinsics.height);
  IntegrationStats stats;
  if (!(max_depth_m > 0)) return stats;

  const Eigen::Vector3i bdims = volume.block_dims();
  const float vs = volume.voxel_size();
  const float mu = options.truncation_m;
  const float inv_mu = 1.0f / mu;
  const Rigid3f cam_from_world = world_from_cam.inverse().cast<float>();
  const Eigen::Matrix3f R = cam_from_world.rotation_matrix();
  const Eigen::Vector3f b = R.col(2) * vs;  // camera-frame step per k
  const float fx = static_cast<float>(intrinsics.fx), fy = static_cast<float>(intrinsics.fy);
  const float cx = static_cast<float>(intrinsics.cx), cy = static_cast<float>(intrinsics.cy);
  const int w = intrinsics.width, h = intrinsics.height;
  const float* dep = depth.data();
  const std::ptrdiff_t dstride = depth.stride();
  const int max_weight = options.max_weight;
  const bool skip_saturated = FreeSpaceSaturated(max_weight);
  const float far_m = max_depth_m + mu;
  constexpr float kNear = 0.05f;
  constexpr int B = TsdfVolume::kBlockSize;

  // Depth bounds per image tile (the buffer is kept between frames).
  static thread_local std::vector<DepthTile> tiles;
  int tiles_x = 0, tiles_y = 0;
  ComputeDepthTiles(depth, tiles, tiles_x, tiles_y);
  const DepthTile* tile = tiles.data();
  // Margins that absorb the rounding differences between the bounds and the per-voxel sweep.
  constexpr float kDepthMargin = 1e-3f;
  const float free_sdf = mu * 1.01f + kDepthMargin;  // beyond it a voxel's tsdf is exactly 1
  // Camera-frame offsets from a brick's first voxel centre to its other corner centres.
  const Eigen::Vector3f ci = R.col(0) * (vs * (B - 1)), cj = R.col(1) * (vs * (B - 1)),
                        ck = R.col(2) * (vs * (B - 1));

  // The same for a quad's 4 x 4 columns.
  const Eigen::Vector3f qi = R.col(0) * (vs * (B / 2 - 1)), qj = R.col(1) * (vs * (B / 2 - 1));

  // What the frame does to the box of voxel centres p0 + a ei + b ej + c ek (a, b, c in [0, 1];
  // camera frame), decided from bounds: kUntouched when no voxel can change, kFree when every
  // voxel is in the frustum (`in_frustum`), sees a valid pixel and lies in free space, else
  // kMixed.
  const auto Classify = [&](const Eigen::Vector3f& p0, const Eigen::Vector3f& ei,
                            const Eigen::Vector3f& ej, const Eigen::Vector3f& ek,
                            bool in_frustum) {
    // Bounds of the voxel centres in the camera frame and in the image (from the box's eight
    // corners: the margins below absorb the rounding).
    float zmin, zmax, umin, umax, vmin, vmax;
#if defined(__AVX2__) && defined(__FMA__)
    {
      // Corner c = p0 + (c & 1) ei + (c >> 1 & 1) ej + (c >> 2) ek in lane c.
      const __m256 m1 = _mm256_setr_ps(0, 1, 0, 1, 0, 1, 0, 1);
      const __m256 m2 = _mm256_setr_ps(0, 0, 1, 1, 0, 0, 1, 1);
      const __m256 m4 = _mm256_setr_ps(0, 0, 0, 0, 1, 1, 1, 1);
      const auto axis = [&](int a) {
        return _mm256_fmadd_ps(m4, _mm256_set1_ps(ek[a]),
                               _mm256_fmadd_ps(m2, _mm256_set1_ps(ej[a]),
                                               _mm256_fmadd_ps(m1, _mm256_set1_ps(ei[a]),
                                                               _mm256_set1_ps(p0[a]))));
      };
      const __m256 X = axis(0), Y = axis(1), Z = axis(2);
      zmin = HorizontalMin(Z);
      if (!(zmin > kNear * 0.5f)) return BrickCase::kMixed;
      zmax = HorizontalMax(Z);
      const __m256 inv_z = _mm256_div_ps(_mm256_set1_ps(1.0f), Z);
      const __m256 U = _mm256_fmadd_ps(_mm256_mul_ps(_mm256_set1_ps(fx), X), inv_z, _mm256_set1_ps(cx));
      const __m256 V = _mm256_fmadd_ps(_mm256_mul_ps(_mm256_set1_ps(fy), Y), inv_z, _mm256_set1_ps(cy));
      umin = HorizontalMin(U);
      umax = HorizontalMax(U);
      vmin = HorizontalMin(V);
      vmax = HorizontalMax(V);
    }
#else
    zmin = std::numeric_limits<float>::infinity();
    zmax = -zmin;
    umin = zmin, umax = -zmin, vmin = zmin, vmax = -zmin;
    for (int corner = 0; corner < 8; ++corner) {
      const Eigen::Vector3f p = p0 + ((corner & 1) ? ei : Eigen::Vector3f::Zero()) +
                                ((corner & 2) ? ej : Eigen::Vector3f::Zero()) +
                                ((corner & 4) ? ek : Eigen::Vector3f::Zero());
      zmin = std::min(zmin, p.z());
      zmax = std::max(zmax, p.z());
      const float inv_z = 1.0f / p.z();
      const float u = fx * p.x() * inv_z + cx, v = fy * p.y() * inv_z + cy;
      umin = std::min(umin, u);
      umax = std::max(umax, u);
      vmin = std::min(vmin, v);
      vmax = std::max(vmax, v);
    }
    if (!(zmin > kNear * 0.5f)) return BrickCase::kMixed;
#endif
    // Pixels the voxels can project to (one pixel of margin), clipped to the image.
    const int u0 = std::max(0, static_cast<int>(std::floor(umin + 0.5f)) - 1);
    const int u1 = std::min(w - 1, static_cast<int>(std::floor(umax + 0.5f)) + 1);
    const int v0 = std::max(0, static_cast<int>(std::floor(vmin + 0.5f)) - 1);
    const int v1 = std::min(h - 1, static_cast<int>(std::floor(vmax + 0.5f)) + 1);
    if (u0 > u1 || v0 > v1) return BrickCase::kUntouched;  // in-frustum voxels project inside
    float dmin = std::numeric_limits<float>::infinity(), dmax = 0;
    int invalid = 0;
    for (int ty = v0 >> kTileShift; ty <= (v1 >> kTileShift); ++ty)
      for (int tx = u0 >> kTileShift; tx <= (u1 >> kTileShift); ++tx) {
        const DepthTile& t = tile[static_cast<std::size_t>(ty) * tiles_x + tx];
        dmin = std::min(dmin, t.min_d);
        dmax = std::max(dmax, t.max_d);
        invalid |= t.invalid;
      }
    // No valid measurement, or every voxel more than mu behind it: nothing updates.
    if (dmax <= 0 || dmax < zmin - mu - kDepthMargin) return BrickCase::kUntouched;
    // Every voxel in the frustum and in free space.
    if (kHaveFreeBrick && !invalid && dmin > zmax + free_sdf && in_frustum) return BrickCase::kFree;
    return BrickCase::kMixed;
  };

  std::size_t visited = 0, untouched = 0, free = 0, swept = 0;
  std::size_t quads_untouched = 0, quads_free = 0, quads_swept = 0;
  // One x-row of bricks per task, so no two threads mark the same occupancy block.
#pragma omp parallel for schedule(dynamic, 1) \
    reduction(+ : visited, untouched, free, swept, quads_untouched, quads_free, quads_swept)
  for (int bi = 0; bi < bdims.x(); ++bi) {
    ColumnParams cols[B * B];
    int col_k0[B * B], col_k1[B * B];
    for (int bj = 0; bj < bdims.y(); ++bj) {
      // The 64 voxel columns of this brick column: their constants and frustum ranges.
      int min_k0 = std::numeric_limits<int>::max(), max_k1 = -1;
      int max_k0 = -1, min_k1 = std::numeric_limits<int>::max();
      for (int li = 0; li < B; ++li)
        for (int lj = 0; lj < B; ++lj) {
          const int i = bi * B + li, j = bj * B + lj, c = li * B + lj;
          const Eigen::Vector3f a = cam_from_world * volume.VoxelCenter(i, j, 0);
          int k0, k1;
          FrustumColumnRange(a, b, intrinsics, kNear, far_m, volume.dims().z(), k0, k1);
          cols[c] = ColumnParams{a.x(), a.y(), a.z(), b.x(), b.y(), b.z(), fx, fy, cx, cy, w, h,
                                 dstride, mu, inv_mu, max_weight};
          col_k0[c] = k0;
          col_k1[c] = k1;
          if (k0 > k1) {
            max_k0 = std::numeric_limits<int>::max();
            min_k1 = -1;
            continue;
          }
          visited += static_cast<std::size_t>(k1 - k0 + 1);
          min_k0 = std::min(min_k0, k0);
          max_k1 = std::max(max_k1, k1);
          max_k0 = std::max(max_k0, k0);
          min_k1 = std::min(min_k1, k1);
        }
      if (max_k1 < 0) continue;  // the whole brick column lies outside the frustum
      // The same frustum bounds per quad of the brick column (columns li0..li0+3 by
      // lj0..lj0+3, quad q: li0 = 4 (q & 1), lj0 = 4 (q >> 1)).
      int quad_max_k0[4], quad_min_k1[4];
      for (int q = 0; q < 4; ++q) {
        quad_max_k0[q] = -1;
        quad_min_k1[q] = std::numeric_limits<int>::max();
        for (int li = (q & 1) * B / 2; li < ((q & 1) + 1) * B / 2; ++li)
          for (int lj = (q >> 1) * B / 2; lj < ((q >> 1) + 1) * B / 2; ++lj) {
            const int c = li * B + lj;
            if (col_k0[c] > col_k1[c]) {
              quad_max_k0[q] = std::numeric_limits<int>::max();
              quad_min_k1[q] = -1;
            } else {
              quad_max_k0[q] = std::max(quad_max_k0[q], col_k0[c]);
              quad_min_k1[q] = std::min(quad_min_k1[q], col_k1[c]);
            }
          }
      }
      uint8_t* blocks = volume.block_column(bi * B, bj * B);
      for (int bk = min_k0 / B; bk <= max_k1 / B; ++bk) {
        const int kb0 = bk * B, kb1 = kb0 + B - 1;
        const Eigen::Vector3f p0 = cam_from_world * volume.VoxelCenter(bi * B, bj * B, kb0);
        BrickCase what = Classify(p0, ci, cj, ck, max_k0 <= kb0 && min_k1 >= kb1);
        if (what == BrickCase::kUntouched) {
          ++untouched;
          continue;
        }
        uint32_t* brick = volume.data() + volume.Index(bi * B, bj * B, kb0);
        if (what == BrickCase::kFree) {
          ++free;
          IntegrateFreeBrick(brick, max_weight, skip_saturated);
          continue;
        }
        ++swept;
        // A brick the bounds could not settle: its four quads of 4 x 4 columns (half the
        // footprint, so their tiles bound the depth more tightly) are bounded the same way,
        // and only the quads still unsettled are swept voxel by voxel.
        for (int q = 0; q < 4; ++q) {
          const int li0 = (q & 1) * B / 2, lj0 = (q >> 1) * B / 2;
          const Eigen::Vector3f pq = p0 + R.col(0) * (vs * li0) + R.col(1) * (vs * lj0);
          const BrickCase quad =
              Classify(pq, qi, qj, ck, quad_max_k0[q] <= kb0 && quad_min_k1[q] >= kb1);
          if (quad == BrickCase::kUntouched) {
            ++quads_untouched;
            continue;
          }
          if (quad == BrickCase::kFree) {
            ++quads_free;
            IntegrateFreeQuad(brick, li0, lj0, max_weight, skip_saturated);
            continue;
          }
          ++quads_swept;
          for (int li = li0; li < li0 + B / 2; ++li)
            for (int lj = lj0; lj < lj0 + B / 2; ++lj) {
              const int c = li * B + lj;
              const int k0 = std::max(col_k0[c], kb0), k1 = std::min(col_k1[c], kb1);
              if (k0 > k1) continue;
              // Column (li, lj) of the brick starts at offset (li * 8 + lj) * 8; its voxel k
              // sits at (k >> 3) * kBrickVoxels + (k & 7) from the column's voxel 0.
              uint32_t* vox = brick + c * B - static_cast<std::ptrdiff_t>(bk) * TsdfVolume::kBrickVoxels;
              IntegrateColumn(cols[c], dep, vox, TsdfVolume::kBrickVoxels, k0, k1, blocks);
            }
        }
      }
    }
  }
  stats.voxels_visited = visited;
  stats.bricks_untouched = untouched;
  stats.bricks_free = free;
  stats.bricks_swept = swept;
  stats.quads_untouched = quads_untouched;
  stats.quads_free = quads_free;
  stats.quads_swept = quads_swept;
  return stats;
}

void IntegrateColor(ImageView<const float> depth, ImageView<const Rgb8> color,
                    const Intrinsics& intrinsics, const Rigid3d& world_from_cam,
                    float truncation_m, TsdfVolume& volume) {
  FF_CHECK(color.width() == depth.width() && color.height() == depth.height(),
           "IntegrateColor: colour is ", color.width(), "x", color.height(), ", depth is ",
           depth.width(), "x", depth.height());
  FF_CHECK(depth.width() == intrinsics.width && depth.height() == intrinsics.height,
           "IntegrateColor: depth size does not match the intrinsics");
  volume.EnableColor();
  const Rigid3f cam_from_world = world_from_cam.inverse().cast<float>();
  const Eigen::Vector3i bd = volume.block_dims();
  constexpr int B = TsdfVolume::kBlockSize;
  uint32_t* colors = volume.color_data();
  // Occupied blocks only: colour lives on the surface. One x-row of blocks per task.
  ParallelForDynamic(0, bd.x(), 1, [&](int bi) {
    for (int bj = 0; bj < bd.y(); ++bj)
      for (int bk = 0; bk < bd.z(); ++bk) {
        if (!volume.block_occupied(bi, bj, bk)) continue;
        for (int li = 0; li < B; ++li)
          for (int lj = 0; lj < B; ++lj)
            for (int lk = 0; lk < B; ++lk) {
              const int i = bi * B + li, j = bj * B + lj, k = bk * B + lk;
              const Eigen::Vector3f p = cam_from_world * volume.VoxelCenter(i, j, k);
              if (p.z() <= 0) continue;
              const Eigen::Vector2f uv = intrinsics.project(p);
              const int u = static_cast<int>(uv.x() + 0.5f), v = static_cast<int>(uv.y() + 0.5f);
              if (u < 0 || v < 0 || u >= depth.width() || v >= depth.height()) continue;
              const float d = depth(u, v);
              if (!(d > 0) || std::abs(d - p.z()) > truncation_m) continue;
              const Rgb8 c = color(u, v);
              uint32_t& cv = colors[volume.Index(i, j, k)];
              const uint32_t w = cv >> 24;
              const auto avg = [w](uint32_t old, uint8_t now) {
                return (old * w + now + w / 2) / (w + 1) & 0xffu;
              };
              const uint32_t r = avg(cv & 0xff, c.r), g = avg((cv >> 8) & 0xff, c.g),
                             b = avg((cv >> 16) & 0xff, c.b);
              cv = r | (g << 8) | (b << 16) | (std::min<uint32_t>(w + 1, 255u) << 24);
            }
      }
  });
}

}  // namespace ff::fusion
