#include "ff/particles/particle_system.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>

#include <omp.h>

#ifdef __AVX2__
#include <immintrin.h>
#endif

#include "ff/core/error.h"
#include "ff/core/parallel.h"
#include "ff/core/timing.h"

namespace ff::particles {

void ParticleOptions::Check() const {
  auto positive = [](float v) { return v > 0 && std::isfinite(v); };
  auto non_negative = [](float v) { return v >= 0 && std::isfinite(v); };
  FF_CHECK(positive(radius_m), "ParticleOptions.radius_m must be positive, got ", radius_m);
  FF_CHECK(positive(spring), "ParticleOptions.spring must be positive, got ", spring);
  FF_CHECK(non_negative(damping), "ParticleOptions.damping must be >= 0, got ", damping);
  FF_CHECK(non_negative(shear), "ParticleOptions.shear must be >= 0, got ", shear);
  FF_CHECK(gravity_mps2.allFinite(), "ParticleOptions.gravity_mps2 must be finite");
  FF_CHECK(positive(dt_s), "ParticleOptions.dt_s must be positive, got ", dt_s);
  FF_CHECK(substeps >= 1 && substeps <= 1000, "ParticleOptions.substeps must be in [1, 1000], got ",
           substeps);
  FF_CHECK(positive(max_speed_mps), "ParticleOptions.max_speed_mps must be positive, got ",
           max_speed_mps);
  const float h = dt_s / substeps;
  if (solver == ContactSolver::kExplicit) {
    FF_CHECK(std::sqrt(spring) * h <= 0.5f, "ParticleOptions: sub-step ", h,
             " s is too long for spring ", spring, " (sqrt(spring) * dt / substeps = ",
             std::sqrt(spring) * h,
             " must be <= 0.5 for stable piles): raise substeps, lower spring or use the soft solver");
    FF_CHECK((damping + shear) * h <= 0.15f, "ParticleOptions: (damping + shear) * dt / substeps = ",
             (damping + shear) * h, " must be <= 0.15 for stable piles: raise substeps");
    FF_CHECK(max_speed_mps * h <= radius_m, "ParticleOptions: max_speed_mps * dt / substeps (",
             max_speed_mps * h, " m) exceeds the radius (", radius_m,
             " m): particles could tunnel; lower the speed or raise substeps");
    FF_CHECK(max_speed_mps < std::sqrt(spring) * radius_m, "ParticleOptions: max_speed_mps (",
             max_speed_mps, ") must stay below sqrt(spring) * radius_m (",
             std::sqrt(spring) * radius_m, "): a faster particle pushes through a contact");
  } else {
    FF_CHECK(solver == ContactSolver::kSoft, "ParticleOptions.solver: unknown solver ",
             static_cast<int>(solver));
    FF_CHECK(iterations >= 1 && iterations <= 100,
             "ParticleOptions.iterations must be in [1, 100], got ", iterations);
    // The soft solver stops the listed neighbours before they overlap, but a particle that is
    // not listed must not pass a sphere's centre within one sub-step.
    FF_CHECK(max_speed_mps * h <= 2 * radius_m, "ParticleOptions: max_speed_mps * dt / substeps (",
             max_speed_mps * h, " m) exceeds the diameter (", 2 * radius_m,
             " m): particles could tunnel; lower the speed or raise substeps");
  }
  FF_CHECK(non_negative(neighbour_skin_m) && neighbour_skin_m <= 2 * radius_m,
           "ParticleOptions.neighbour_skin_m must be in [0, 2 * radius_m], got ", neighbour_skin_m);
  FF_CHECK(non_negative(sleep_speed_mps), "ParticleOptions.sleep_speed_mps must be >= 0, got ",
           sleep_speed_mps);
  FF_CHECK(non_negative(sleep_time_s) && sleep_time_s <= 60,
           "ParticleOptions.sleep_time_s must be in [0, 60] s, got ", sleep_time_s);
  FF_CHECK(bounds_min_m.allFinite() && bounds_max_m.allFinite(),
           "ParticleOptions.bounds_min_m / bounds_max_m must be finite");
  FF_CHECK((bounds_max_m - bounds_min_m).minCoeff() >= 4 * radius_m,
           "ParticleOptions: bounds must be at least two diameters wide on every axis");
  FF_CHECK(max_dynamic >= 1 && max_dynamic <= (1 << 24),
           "ParticleOptions.max_dynamic must be in [1, 2^24], got ", max_dynamic);
  FF_CHECK(max_static >= 0 && max_static <= (1 << 26),
           "ParticleOptions.max_static must be in [0, 2^26], got ", max_static);
  FF_CHECK(max_foreground >= 0 && max_foreground <= (1 << 24),
           "ParticleOptions.max_foreground must be in [0, 2^24], got ", max_foreground);
  // The grid: one diameter plus the skin per cell over the bounds (throws when too large).
  GridGeometry::Make(bounds_min_m, bounds_max_m, 2 * radius_m + neighbour_skin_m);
}

ParticleOptions ParticleOptions::Soft() {
  ParticleOptions o;
  o.solver = ContactSolver::kSoft;
  o.substeps = 2;
  o.iterations = 4;
  o.spring = 2500;  // spring * h^2 = 0.7: see particle_system.h
  o.neighbour_skin_m = 0.006f;
  return o;
}

namespace {

struct ContactParams {
  float diameter, diameter2, spring, damping, shear;
};

// The acceleration of particle i from one neighbour j, the contact terms of the sub-step
// (scalar: the fast particles and the fallback without AVX2). Swapping i and j negates it exactly.
inline Eigen::Vector3f PairAccel(float px, float py, float pz, float vx, float vy, float vz, float qx,
                                 float qy, float qz, float wx, float wy, float wz,
                                 const ContactParams& c) {
  const float dx = qx - px, dy = qy - py, dz = qz - pz;
  const float d2 = dx * dx + dy * dy + dz * dz;
  if (!(d2 < c.diameter2 && d2 > 1e-16f)) return Eigen::Vector3f::Zero();
  const float inv = 1.0f / std::sqrt(d2);
  const float nx = dx * inv, ny = dy * inv, nz = dz * inv;
  const float overlap = c.diameter - d2 * inv;
  const float rvx = wx - vx, rvy = wy - vy, rvz = wz - vz;
  const float vn = rvx * nx + rvy * ny + rvz * nz;
  const float fn = -c.spring * overlap + (c.damping - c.shear) * vn;
  return {fn * nx + c.shear * rvx, fn * ny + c.shear * rvy, fn * nz + c.shear * rvz};
}

// A particle is fast when it would cross half the neighbour skin within this many sub-steps;
// fast particles are handled without lists while they are at most 1 / kFastFraction of all.
constexpr float kFastSubsteps = 4;
constexpr int kFastFraction = 32;
// Particles that moved half the skin between rebuilds join them while the fast ones are at
// most 1 / kMoverFraction of all (MoveFarToFastPath).
constexpr int kMoverFraction = 16;

// The contact sums of one particle over parts of its list, 8 entries at a time (AVX2; a scalar
// loop without). Template flags: kVelocity (the set has velocities; otherwise its particles
// are at rest: static, or dynamic and asleep), kScatter (the pair's reaction goes into
// react[j]: the dynamic pairs j > i, which j does not evaluate; entries whose packed w is
// negative, fast particles that FastPass handles, are left out, and sleeping ones, w positive,
// act on i but get no reaction), kAsleepOnly (only entries
// whose packed w is positive: neighbours j < i asleep, which do not evaluate the pair
// themselves).
struct ContactSums {
#ifdef __AVX2__
  __m256 px, py, pz, vx, vy, vz, diameter, diameter2, tiny, one, spring, normal, shear;
  __m256 sx, sy, sz;
  ContactSums(float x, float y, float z, float u, float v, float w, const ContactParams& c)
      : px(_mm256_set1_ps(x)), py(_mm256_set1_ps(y)), pz(_mm256_set1_ps(z)),
        vx(_mm256_set1_ps(u)), vy(_mm256_set1_ps(v)), vz(_mm256_set1_ps(w)),
        diameter(_mm256_set1_ps(c.diameter)), diameter2(_mm256_set1_ps(c.diameter2)),
        tiny(_mm256_set1_ps(1e-16f)), one(_mm256_set1_ps(1.0f)), spring(_mm256_set1_ps(c.spring)),
        normal(_mm256_set1_ps(c.damping - c.shear)), shear(_mm256_set1_ps(c.shear)),
        sx(_mm256_setzero_ps()), sy(_mm256_setzero_ps()), sz(_mm256_setzero_ps()) {}
  void Total(float& ax, float& ay, float& az) const {
    alignas(32) float lx[8], ly[8], lz[8];
    _mm256_store_ps(lx, sx);
    _mm256_store_ps(ly, sy);
    _mm256_store_ps(lz, sz);
    float tx = 0, ty = 0, tz = 0;
    for (int l = 0; l < 8; ++l) {
      tx += lx[l];
      ty += ly[l];
      tz += lz[l];
    }
    ax = tx;
    ay = ty;
    az = tz;
  }
  // Adds the lanes to (ax, ay, az) one by one, in lane order.
  void AddTo(float& ax, float& ay, float& az) const {
    alignas(32) float lx[8], ly[8], lz[8];
    _mm256_store_ps(lx, sx);
    _mm256_store_ps(ly, sy);
    _mm256_store_ps(lz, sz);
    for (int l = 0; l < 8; ++l) {
      ax += lx[l];
      ay += ly[l];
      az += lz[l];
    }
  }
#else
  float px, py, pz, vx, vy, vz;
  ContactParams c;
  float sx = 0, sy = 0, sz = 0;
  ContactSums(float x, float y, float z, float u, float v, float w, const ContactParams& p)
      : px(x), py(y), pz(z), vx(u), vy(v), vz(w), c(p) {}
  void Total(float& ax, float& ay, float& az) const {
    ax = sx;
    ay = sy;
    az = sz;
  }
  void AddTo(float& ax, float& ay, float& az) const {
    ax += sx;
    ay += sy;
    az += sz;
  }
#endif
};

#ifdef __AVX2__
// Lanes 0-7 of X, Y, Z, W: the (x, y, z, w) of P[j[0..7]] (eight aligned 16-byte loads and a
// 4 x 4 transpose in each 128-bit half).
inline void Load8(const float* P, const uint32_t* j, __m256& X, __m256& Y, __m256& Z, __m256& W) {
  auto at = [&](int l) { return _mm_load_ps(P + 4 * static_cast<std::size_t>(j[l])); };
  const __m256 r0 = _mm256_insertf128_ps(_mm256_castps128_ps256(at(0)), at(4), 1);
  const __m256 r1 = _mm256_insertf128_ps(_mm256_castps128_ps256(at(1)), at(5), 1);
  const __m256 r2 = _mm256_insertf128_ps(_mm256_castps128_ps256(at(2)), at(6), 1);
  const __m256 r3 = _mm256_insertf128_ps(_mm256_castps128_ps256(at(3)), at(7), 1);
  const __m256 t0 = _mm256_unpacklo_ps(r0, r1);  // x0 x1 y0 y1 | x4 x5 y4 y5
  const __m256 t1 = _mm256_unpackhi_ps(r0, r1);  // z0 z1 w0 w1 | z4 z5 w4 w5
  const __m256 t2 = _mm256_unpacklo_ps(r2, r3);
  const __m256 t3 = _mm256_unpackhi_ps(r2, r3);
  X = _mm256_shuffle_ps(t0, t2, _MM_SHUFFLE(1, 0, 1, 0));
  Y = _mm256_shuffle_ps(t0, t2, _MM_SHUFFLE(3, 2, 3, 2));
  Z = _mm256_shuffle_ps(t1, t3, _MM_SHUFFLE(1, 0, 1, 0));
  W = _mm256_shuffle_ps(t1, t3, _MM_SHUFFLE(3, 2, 3, 2));
}

// PairAccel's terms in eight lanes, added to s's sums: offsets d = p_j - p_i with squared
// lengths d2, the touching lanes `touch` (the others give exact zeros) and the relative
// velocities rv = v_j - v_i.
inline void PairTerms8(ContactSums& s, __m256 dx, __m256 dy, __m256 dz, __m256 d2, __m256 touch,
                       __m256 rvx, __m256 rvy, __m256 rvz, __m256& fx, __m256& fy, __m256& fz) {
  // 1 / |d| where touching, else 0.
  const __m256 inv = _mm256_and_ps(touch, _mm256_div_ps(s.one, _mm256_sqrt_ps(d2)));
  const __m256 nx = _mm256_mul_ps(dx, inv), ny = _mm256_mul_ps(dy, inv), nz = _mm256_mul_ps(dz, inv);
  const __m256 overlap = _mm256_and_ps(touch, _mm256_fnmadd_ps(d2, inv, s.diameter));
  const __m256 vn = _mm256_fmadd_ps(rvz, nz, _mm256_fmadd_ps(rvy, ny, _mm256_mul_ps(rvx, nx)));
  // spring + normal damping along n; shear on the tangential part (v - vn n).
  const __m256 fn = _mm256_fmsub_ps(s.normal, vn, _mm256_mul_ps(s.spring, overlap));
  const __m256 sh = _mm256_and_ps(touch, s.shear);
  fx = _mm256_fmadd_ps(fn, nx, _mm256_mul_ps(sh, rvx));
  fy = _mm256_fmadd_ps(fn, ny, _mm256_mul_ps(sh, rvy));
  fz = _mm256_fmadd_ps(fn, nz, _mm256_mul_ps(sh, rvz));
  s.sx = _mm256_add_ps(s.sx, fx);
  s.sy = _mm256_add_ps(s.sy, fy);
  s.sz = _mm256_add_ps(s.sz, fz);
}
#endif

// Adds the contact accelerations on the particle of `s` from the list entries nb[q0, q1) of
// the set with positions P (and velocities V when kVelocity); `safe` is a valid slot of the
// set that stands in for the lanes past q1 (masked out). The same terms as PairAccel.
// For the dynamic runs (kScatter or kAsleepOnly), `asleep` is set when an entry's w is (a
// sleeping neighbour).
template <bool kVelocity, bool kScatter, bool kAsleepOnly>
inline void ContactRun(ContactSums& s, const uint32_t* nb, uint32_t q0, uint32_t q1,
                       const void* P_, const void* V_, uint32_t safe, void* react_,
                       bool& asleep) {
  const float* P = static_cast<const float*>(P_);
  const float* V = static_cast<const float*>(V_);
  float* react = static_cast<float*>(react_);
#ifdef __AVX2__
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  for (uint32_t q = q0; q < q1; q += 8) {
    // Eight entries (the rows have 8 spare entries: reading past q1 stays in the row); the
    // lanes past q1 take `safe`.
    const __m256i valid_i =
        _mm256_cmpgt_epi32(_mm256_set1_epi32(static_cast<int>(std::min(q1 - q, 8u))), lane);
    alignas(32) uint32_t j[8];
    _mm256_store_si256(reinterpret_cast<__m256i*>(j),
                       _mm256_blendv_epi8(_mm256_set1_epi32(static_cast<int>(safe)),
                                          _mm256_loadu_si256(reinterpret_cast<const __m256i*>(nb + q)),
                                          valid_i));
    const __m256 valid = _mm256_castsi256_ps(valid_i);
    __m256 X, Y, Z, W;
    Load8(P, j, X, Y, Z, W);
    const __m256 dx = _mm256_sub_ps(X, s.px), dy = _mm256_sub_ps(Y, s.py), dz = _mm256_sub_ps(Z, s.pz);
    const __m256 d2 = _mm256_fmadd_ps(dz, dz, _mm256_fmadd_ps(dy, dy, _mm256_mul_ps(dx, dx)));
    __m256 touch = _mm256_and_ps(_mm256_and_ps(_mm256_cmp_ps(d2, s.diameter2, _CMP_LT_OQ),
                                               _mm256_cmp_ps(d2, s.tiny, _CMP_GT_OQ)),
                                 valid);
    if (kScatter || kAsleepOnly) {
      const __m256 sleeping = _mm256_and_ps(valid, _mm256_cmp_ps(W, _mm256_setzero_ps(), _CMP_GT_OQ));
      asleep |= _mm256_movemask_ps(sleeping) != 0;
      if (kAsleepOnly) touch = _mm256_and_ps(touch, sleeping);
      if (kScatter) touch = _mm256_and_ps(touch, _mm256_cmp_ps(W, _mm256_setzero_ps(), _CMP_GE_OQ));
    }
    const int mask = _mm256_movemask_ps(touch);
    if (mask == 0) continue;  // no lane touches: every term would be an exact zero
    __m256 rvx, rvy, rvz;  // v_j - v_i
    if (kVelocity) {
      __m256 VX, VY, VZ, VW;
      Load8(V, j, VX, VY, VZ, VW);
      rvx = _mm256_sub_ps(VX, s.vx);
      rvy = _mm256_sub_ps(VY, s.vy);
      rvz = _mm256_sub_ps(VZ, s.vz);
    } else {
      rvx = _mm256_sub_ps(_mm256_setzero_ps(), s.vx);
      rvy = _mm256_sub_ps(_mm256_setzero_ps(), s.vy);
      rvz = _mm256_sub_ps(_mm256_setzero_ps(), s.vz);
    }
    __m256 fx, fy, fz;
    PairTerms8(s, dx, dy, dz, d2, touch, rvx, rvy, rvz, fx, fy, fz);
    if (kScatter) {
      // Back to one (x, y, z, 0) per entry (e_k: entries k | k + 4), subtracted from every
      // lane's react row: the lanes not touching hold exact zeros (those past q1 point at
      // `safe`), so no branch on the mask. A sleeping neighbour's reaction is left out: it
      // would be dropped by the integration (the particle stays put), so its row stays zero
      // and the integration does not read it.
      const __m256 awake = _mm256_cmp_ps(W, _mm256_setzero_ps(), _CMP_EQ_OQ);
      const __m256 gx = _mm256_and_ps(fx, awake), gy = _mm256_and_ps(fy, awake),
                   gz = _mm256_and_ps(fz, awake);
      const __m256 u0 = _mm256_unpacklo_ps(gx, gy), u1 = _mm256_unpackhi_ps(gx, gy);
      const __m256 u2 = _mm256_unpacklo_ps(gz, _mm256_setzero_ps());
      const __m256 u3 = _mm256_unpackhi_ps(gz, _mm256_setzero_ps());
      const __m256 e0 = _mm256_shuffle_ps(u0, u2, _MM_SHUFFLE(1, 0, 1, 0));
      const __m256 e1 = _mm256_shuffle_ps(u0, u2, _MM_SHUFFLE(3, 2, 3, 2));
      const __m256 e2 = _mm256_shuffle_ps(u1, u3, _MM_SHUFFLE(1, 0, 1, 0));
      const __m256 e3 = _mm256_shuffle_ps(u1, u3, _MM_SHUFFLE(3, 2, 3, 2));
      auto sub = [&](uint32_t slot, __m128 f) {
        float* r = react + 4 * static_cast<std::size_t>(slot);
        _mm_store_ps(r, _mm_sub_ps(_mm_load_ps(r), f));
      };
      sub(j[0], _mm256_castps256_ps128(e0));
      sub(j[1], _mm256_castps256_ps128(e1));
      sub(j[2], _mm256_castps256_ps128(e2));
      sub(j[3], _mm256_castps256_ps128(e3));
      sub(j[4], _mm256_extractf128_ps(e0, 1));
      sub(j[5], _mm256_extractf128_ps(e1, 1));
      sub(j[6], _mm256_extractf128_ps(e2, 1));
      sub(j[7], _mm256_extractf128_ps(e3, 1));
    }
  }
#else
  (void)safe;
  for (uint32_t q = q0; q < q1; ++q) {
    const std::size_t j = nb[q];
    const float* pj = P + 4 * j;
    if (kScatter || kAsleepOnly) asleep |= pj[3] > 0;
    if (kAsleepOnly && !(pj[3] > 0)) continue;
    if (kScatter && pj[3] < 0) continue;  // fast: FastPass evaluates the pair
    const float wx = kVelocity ? V[4 * j] : 0.0f, wy = kVelocity ? V[4 * j + 1] : 0.0f,
                wz = kVelocity ? V[4 * j + 2] : 0.0f;
    const Eigen::Vector3f a =
        PairAccel(s.px, s.py, s.pz, s.vx, s.vy, s.vz, pj[0], pj[1], pj[2], wx, wy, wz, s.c);
    s.sx += a.x();
    s.sy += a.y();
    s.sz += a.z();
    if (kScatter && !(pj[3] > 0)) {  // not to a sleeping neighbour (see above)
      react[4 * j] -= a.x();
      react[4 * j + 1] -= a.y();
      react[4 * j + 2] -= a.z();
    }
  }
#endif
}

// The fast path's contact sums over one run of consecutive slots [b, e) of a set stored as
// arrays (SoA: X, Y, Z, and velocities VX, VY, VZ or none for a set at rest), added to s:
// calls touched(j, ajx, ajy, ajz) with the term of every slot j that touches (in slot order).
// Slots with skip[j] set are left out (skip may be null).
template <typename Touched>
inline void SoaRun(ContactSums& s, const float* X, const float* Y, const float* Z,
                   const float* VX, const float* VY, const float* VZ, const uint8_t* skip,
                   uint32_t b, uint32_t e, Touched&& touched) {
#ifdef __AVX2__
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  for (uint32_t j = b; j < e; j += 8) {
    const __m256i valid_i =
        _mm256_cmpgt_epi32(_mm256_set1_epi32(static_cast<int>(std::min(e - j, 8u))), lane);
    const __m256 dx = _mm256_sub_ps(_mm256_maskload_ps(X + j, valid_i), s.px);
    const __m256 dy = _mm256_sub_ps(_mm256_maskload_ps(Y + j, valid_i), s.py);
    const __m256 dz = _mm256_sub_ps(_mm256_maskload_ps(Z + j, valid_i), s.pz);
    const __m256 d2 = _mm256_fmadd_ps(dz, dz, _mm256_fmadd_ps(dy, dy, _mm256_mul_ps(dx, dx)));
    __m256 touch = _mm256_and_ps(_mm256_and_ps(_mm256_cmp_ps(d2, s.diameter2, _CMP_LT_OQ),
                                               _mm256_cmp_ps(d2, s.tiny, _CMP_GT_OQ)),
                                 _mm256_castsi256_ps(valid_i));
    int mask = _mm256_movemask_ps(touch);
    if (mask != 0 && skip != nullptr) {
      for (int l = 0; l < 8; ++l)
        if ((mask >> l & 1) && skip[j + static_cast<uint32_t>(l)]) mask &= ~(1 << l);
      const __m256i bits = _mm256_and_si256(_mm256_set1_epi32(mask),
                                            _mm256_sllv_epi32(_mm256_set1_epi32(1), lane));
      touch = _mm256_castsi256_ps(_mm256_cmpgt_epi32(bits, _mm256_setzero_si256()));
    }
    if (mask == 0) continue;
    __m256 rvx, rvy, rvz;  // v_j - v_i
    if (VX != nullptr) {
      rvx = _mm256_sub_ps(_mm256_maskload_ps(VX + j, valid_i), s.vx);
      rvy = _mm256_sub_ps(_mm256_maskload_ps(VY + j, valid_i), s.vy);
      rvz = _mm256_sub_ps(_mm256_maskload_ps(VZ + j, valid_i), s.vz);
    } else {
      rvx = _mm256_sub_ps(_mm256_setzero_ps(), s.vx);
      rvy = _mm256_sub_ps(_mm256_setzero_ps(), s.vy);
      rvz = _mm256_sub_ps(_mm256_setzero_ps(), s.vz);
    }
    __m256 fx, fy, fz;
    PairTerms8(s, dx, dy, dz, d2, touch, rvx, rvy, rvz, fx, fy, fz);
    alignas(32) float lx[8], ly[8], lz[8];
    _mm256_store_ps(lx, fx);
    _mm256_store_ps(ly, fy);
    _mm256_store_ps(lz, fz);
    for (int l = 0; l < 8; ++l)
      if (mask >> l & 1) touched(j + static_cast<uint32_t>(l), lx[l], ly[l], lz[l]);
  }
#else
  for (uint32_t j = b; j < e; ++j) {
    if (skip != nullptr && skip[j]) continue;
    const Eigen::Vector3f a =
        PairAccel(s.px, s.py, s.pz, s.vx, s.vy, s.vz, X[j], Y[j], Z[j], VX ? VX[j] : 0.0f,
                  VY ? VY[j] : 0.0f, VZ ? VZ[j] : 0.0f, s.c);
    if (a.isZero(0)) continue;
    s.sx += a.x();
    s.sy += a.y();
    s.sz += a.z();
    touched(j, a.x(), a.y(), a.z());
  }
#endif
}

// A wall on one axis: penetration pen > 0 (radius minus distance to the wall), `a` the axis
// velocity component, (t1, t2) the tangential components. Equivalent to a pair contact with a
// body at rest on the other side of the wall.
inline void Wall(float pen, float sign, float va, float vt1, float vt2, const ContactParams& c,
                 float& aa, float& at1, float& at2) {
  if (pen <= 0) return;
  aa += sign * c.spring * pen - c.damping * va;
  at1 -= c.shear * vt1;
  at2 -= c.shear * vt2;
}

// The six faces of the bounds [lo, hi] on a particle of radius r at p with velocity v.
inline void Walls(float r, const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, float px, float py,
                  float pz, float vx, float vy, float vz, const ContactParams& c, float& ax,
                  float& ay, float& az) {
  Wall(r - (px - lo.x()), 1, vx, vy, vz, c, ax, ay, az);
  Wall(r - (hi.x() - px), -1, vx, vy, vz, c, ax, ay, az);
  Wall(r - (py - lo.y()), 1, vy, vx, vz, c, ay, ax, az);
  Wall(r - (hi.y() - py), -1, vy, vx, vz, c, ay, ax, az);
  Wall(r - (pz - lo.z()), 1, vz, vx, vy, c, az, ax, ay);
  Wall(r - (hi.z() - pz), -1, vz, vx, vy, c, az, ax, ay);
}

#ifdef __AVX2__
// Left-packing permutations: lanes[m] lists the set lanes of the 8-bit mask m first.
struct PackTable {
  alignas(32) uint32_t lanes[256][8] = {};
  constexpr PackTable() {
    for (int m = 0; m < 256; ++m) {
      int c = 0;
      for (int l = 0; l < 8; ++l)
        if (m >> l & 1) lanes[m][c++] = static_cast<uint32_t>(l);
    }
  }
};
constexpr PackTable kPack;
#endif

#ifdef __AVX2__
// The lanes of slots j..j+7 (< e) within the cut-off (squared distance under vc) of (vx, vy, vz),
// as a bit mask; the tail's masked loads read nothing past e.
inline uint32_t InCut8(const float* SX, const float* SY, const float* SZ, uint32_t j, uint32_t e,
                       __m256 vx, __m256 vy, __m256 vz, __m256 vc, __m256i lane) {
  const uint32_t left = e - j;
  __m256 x, y, z;
  uint32_t valid = 0xffu;
  if (left >= 8) {
    x = _mm256_loadu_ps(SX + j);
    y = _mm256_loadu_ps(SY + j);
    z = _mm256_loadu_ps(SZ + j);
  } else {
    const __m256i m = _mm256_cmpgt_epi32(_mm256_set1_epi32(static_cast<int>(left)), lane);
    x = _mm256_maskload_ps(SX + j, m);
    y = _mm256_maskload_ps(SY + j, m);
    z = _mm256_maskload_ps(SZ + j, m);
    valid = (1u << left) - 1;
  }
  const __m256 dx = _mm256_sub_ps(x, vx), dy = _mm256_sub_ps(y, vy), dz = _mm256_sub_ps(z, vz);
  // (dx dx + dy dy) + dz dz with the contractions the scalar form compiles to.
  const __m256 d2 = _mm256_fmadd_ps(dz, dz, _mm256_fmadd_ps(dy, dy, _mm256_mul_ps(dx, dx)));
  return static_cast<uint32_t>(_mm256_movemask_ps(_mm256_cmp_ps(d2, vc, _CMP_LT_OQ))) & valid;
}

// Clears the lanes of `keep` whose slots j + lane are marked in `skip` (none when null).
inline uint32_t DropSkipped(uint32_t keep, const uint8_t* skip, uint32_t j) {
  if (skip)
    for (uint32_t t = keep; t != 0; t &= t - 1) {
      const int l = __builtin_ctz(t);
      if (skip[j + l]) keep &= ~(1u << l);
    }
  return keep;
}
#endif

// Appends to out, from `count` on and in slot order, every slot j in [b, e) of the set (SX, SY,
// SZ) with |p_j - p|^2 < cut2, j != self and !(skip && skip[j]); writes are clamped to
// position `limit` (past it the slots are only counted), and out must have room for limit + 8
// entries: the vector path stores 8 slots at a time and keeps the first `kept` of them.
inline void FilterRun(const float* SX, const float* SY, const float* SZ, uint32_t b, uint32_t e,
                      float px, float py, float pz, float cut2, uint32_t self, const uint8_t* skip,
                      uint32_t* out, uint32_t& count, uint32_t limit) {
#ifdef __AVX2__
  const __m256 vx = _mm256_set1_ps(px), vy = _mm256_set1_ps(py), vz = _mm256_set1_ps(pz);
  const __m256 vc = _mm256_set1_ps(cut2);
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  for (uint32_t j = b; j < e; j += 8) {
    uint32_t keep = InCut8(SX, SY, SZ, j, e, vx, vy, vz, vc, lane);
    if (self - j < 8) keep &= ~(1u << (self - j));
    keep = DropSkipped(keep, skip, j);
    const __m256i slots = _mm256_add_epi32(_mm256_set1_epi32(static_cast<int>(j)), lane);
    const __m256i perm = _mm256_load_si256(reinterpret_cast<const __m256i*>(kPack.lanes[keep]));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + std::min(count, limit)),
                        _mm256_permutevar8x32_epi32(slots, perm));
    count += static_cast<uint32_t>(__builtin_popcount(keep));
  }
#else
  // Branch-free (about half the candidates are kept, unpredictably): every slot is written at
  // the next free position and kept by advancing the count.
  for (uint32_t j = b; j < e; ++j) {
    const float dx = SX[j] - px, dy = SY[j] - py, dz = SZ[j] - pz;
    const bool keep = (dx * dx + dy * dy + dz * dz < cut2) & (j != self) & !(skip && skip[j]);
    out[std::min(count, limit)] = j;
    count += keep;
  }
#endif
}

// FilterRun for the dynamic set, split at slot `self` (excluded): the kept slots j > self go to
// out_up (from count_up on), those j < self to out_lo (from count_lo on), each in slot order;
// writes are clamped as in FilterRun (limit for both).
inline void FilterRunSplit(const float* SX, const float* SY, const float* SZ, uint32_t b, uint32_t e,
                           float px, float py, float pz, float cut2, uint32_t self,
                           const uint8_t* skip, uint32_t* out_up, uint32_t& count_up,
                           uint32_t* out_lo, uint32_t& count_lo, uint32_t limit) {
#ifdef __AVX2__
  const __m256 vx = _mm256_set1_ps(px), vy = _mm256_set1_ps(py), vz = _mm256_set1_ps(pz);
  const __m256 vc = _mm256_set1_ps(cut2);
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256i vself = _mm256_set1_epi32(static_cast<int>(self));
  for (uint32_t j = b; j < e; j += 8) {
    uint32_t keep = InCut8(SX, SY, SZ, j, e, vx, vy, vz, vc, lane);
    keep = DropSkipped(keep, skip, j);
    const __m256i slots = _mm256_add_epi32(_mm256_set1_epi32(static_cast<int>(j)), lane);
    const uint32_t above = static_cast<uint32_t>(
        _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(slots, vself))));
    const uint32_t below = static_cast<uint32_t>(
        _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(vself, slots))));
    const uint32_t up = keep & above, lo = keep & below;
    const __m256i pu = _mm256_load_si256(reinterpret_cast<const __m256i*>(kPack.lanes[up]));
    const __m256i pl = _mm256_load_si256(reinterpret_cast<const __m256i*>(kPack.lanes[lo]));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out_up + std::min(count_up, limit)),
                        _mm256_permutevar8x32_epi32(slots, pu));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out_lo + std::min(count_lo, limit)),
                        _mm256_permutevar8x32_epi32(slots, pl));
    count_up += static_cast<uint32_t>(__builtin_popcount(up));
    count_lo += static_cast<uint32_t>(__builtin_popcount(lo));
  }
#else
  for (uint32_t j = b; j < e; ++j) {
    const float dx = SX[j] - px, dy = SY[j] - py, dz = SZ[j] - pz;
    const bool keep = (dx * dx + dy * dy + dz * dz < cut2) & (j != self) & !(skip && skip[j]);
    out_up[std::min(count_up, limit)] = j;
    out_lo[std::min(count_lo, limit)] = j;
    count_up += keep & (j > self);
    count_lo += keep & (j < self);
  }
#endif
}

void CheckFinite(const std::vector<Eigen::Vector3f>& p, const char* what) {
  for (std::size_t i = 0; i < p.size(); ++i)
    FF_CHECK(p[i].allFinite(), what, ": point ", i, " is not finite");
}

}  // namespace

void ParticleSystem::FixedSet::Build(const GridGeometry& g, const Eigen::Vector3f& lo,
                                     const Eigen::Vector3f& hi,
                                     const std::vector<Eigen::Vector3f>& p,
                                     const std::vector<Eigen::Vector3f>* v) {
  kept.clear();
  for (std::size_t i = 0; i < p.size(); ++i)
    if ((p[i].array() >= lo.array()).all() && (p[i].array() <= hi.array()).all())
      kept.push_back(static_cast<uint32_t>(i));
  const int m = static_cast<int>(kept.size());
  box_lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  box_hi = -box_lo;
  for (uint32_t i : kept) {
    box_lo = box_lo.cwiseMin(p[i]);
    box_hi = box_hi.cwiseMax(p[i]);
  }
  cells.resize(m);
  ParallelFor(0, m, [&](int s) {
    const Eigen::Vector3f& q = p[kept[s]];
    cells[s] = g.CellOf(q.x(), q.y(), q.z());
  });
  table.Build(cells.data(), m);
  x.resize(m);
  y.resize(m);
  z.resize(m);
  if (v) {
    vx.resize(m);
    vy.resize(m);
    vz.resize(m);
  }
  const uint32_t* order = table.order();
  ParallelFor(0, m, [&](int s) {
    const uint32_t i = kept[order[s]];
    x[s] = p[i].x();
    y[s] = p[i].y();
    z[s] = p[i].z();
    if (v) {
      vx[s] = (*v)[i].x();
      vy[s] = (*v)[i].y();
      vz[s] = (*v)[i].z();
    }
  });
  Pack();
}

void ParticleSystem::FixedSet::Pack() {
  const int m = size();
  p4.resize(m);
  v4.resize(vx.empty() ? 0 : m);
  ParallelFor(0, m, [&](int s) {
    p4[s] = Float4{x[s], y[s], z[s], 0.0f};
    if (!vx.empty()) v4[s] = Float4{vx[s], vy[s], vz[s], 0.0f};
  });
}

ParticleSystem::ParticleSystem(const ParticleOptions& options) : options_(options) {
  options_.Check();
  skin_ = options_.neighbour_skin_m;
  grid_ = GridGeometry::Make(options_.bounds_min_m, options_.bounds_max_m,
                             2 * options_.radius_m + options_.neighbour_skin_m);
  const std::size_t n = static_cast<std::size_t>(options_.max_dynamic);
  for (auto* a : {&x_, &y_, &z_, &vx_, &vy_, &vz_, &tx_, &ty_, &tz_, &tvx_, &tvy_, &tvz_, &x0_,
                  &y0_, &z0_})
    a->resize(n);
  for (auto* a : {&id_, &tid_, &cells_, &still_, &tstill_, &list_dyn_, &list_static_, &list_fg_,
                  &list_up_})
    a->resize(n);
  if (options_.solver == ContactSolver::kExplicit) {
    // Parts of the contact pass: a few per thread (balanced by list lengths; each keeps its own
    // row of reactions).
    parts_ = std::max(1, NumThreads());
    part_.assign(parts_ + 1, 0);
    for (auto* a : {&p4_, &v4_, &own_}) a->resize(n);
    work_.resize(n);
    sleep_prefix_.resize(n + 1);
    awake_skip_.resize(n);
    react_.assign(n * static_cast<std::size_t>(parts_), Float4{});
  }
  wake_.assign(n, 0);
  moved_.assign(n, 0);
  fast_.assign(n, 0);
  for (auto* a : {&srow_, &tsrow_}) a->resize(n);
  scache_head_.assign(n, StaticCacheHead{});
  tscache_head_.assign(n, StaticCacheHead{});
  if (options_.solver == ContactSolver::kSoft) {
    for (auto* a : {&list_dyn_prev_, &list_static_prev_, &list_fg_prev_, &num_contacts_}) a->resize(n);
    row_.assign(n, UINT32_MAX);
    trow_.resize(n);
    wall_state_.resize(3 * n);
    twall_state_.resize(3 * n);
    const std::size_t nv = n + static_cast<std::size_t>(options_.max_foreground) + 1;
    for (auto& buffer : iv_)
      for (auto& a : buffer) a.assign(nv, 0.0f);
    for (auto& a : sv_) a.resize(n);
    split_.assign(nv, 0.0f);
  }
  fast_list_.reserve(n);
  movers_.reserve(n);
  fast_cells_.resize(n);
  fast_table_.Reset(grid_);
  fast_table_.Reserve(options_.max_dynamic);
  if (options_.sleep_speed_mps > 0) {
    const double h = static_cast<double>(options_.dt_s) / options_.substeps;
    sleep_substeps_ = static_cast<uint32_t>(
        std::max(2.0, std::ceil(static_cast<double>(options_.sleep_time_s) / h)));
  }
  table_.Reset(grid_);
  table_.Reserve(options_.max_dynamic);
  static_.table.Reset(grid_);
  fg_.table.Reset(grid_);
  fg_prev_.table.Reset(grid_);
  for (FixedSet* f : {&fg_, &fg_prev_}) {
    f->table.Reserve(options_.max_foreground);
    for (auto* a : {&f->x, &f->y, &f->z, &f->vx, &f->vy, &f->vz}) a->reserve(options_.max_foreground);
    f->cells.reserve(options_.max_foreground);
    f->kept.reserve(options_.max_foreground);
  }
}

int ParticleSystem::SetStatic(const std::vector<Eigen::Vector3f>& positions) {
  CheckFinite(positions, "ParticleSystem::SetStatic");
  FF_CHECK(positions.size() <= static_cast<std::size_t>(options_.max_static),
           "ParticleSystem::SetStatic: ", positions.size(), " points exceed max_static (",
           options_.max_static, ")");
  static_.Build(grid_, options_.bounds_min_m, options_.bounds_max_m, positions, nullptr);
  static_changed_ = true;  // static slots changed: no impulses carry over for them
  ++static_gen_;           // nor cached static neighbours
  std::fill_n(still_.begin(), n_, 0u);  // the support may have changed under sleeping particles
  rebuild_ = true;
  return static_.size();
}

void ParticleSystem::SetForeground(const std::vector<Eigen::Vector3f>& positions,
                                   const std::vector<Eigen::Vector3f>& velocities) {
  CheckFinite(positions, "ParticleSystem::SetForeground");
  CheckFinite(velocities, "ParticleSystem::SetForeground (velocities)");
  FF_CHECK(positions.size() == velocities.size(), "ParticleSystem::SetForeground: ",
           positions.size(), " positions but ", velocities.size(), " velocities");
  FF_CHECK(positions.size() <= static_cast<std::size_t>(options_.max_foreground),
           "ParticleSystem::SetForeground: ", positions.size(), " points exceed max_foreground (",
           options_.max_foreground, ")");
  std::swap(fg_, fg_prev_);
  fg_.Build(grid_, options_.bounds_min_m, options_.bounds_max_m, positions, &velocities);
  rebuild_ = true;
}

void ParticleSystem::SetForeground(const std::vector<Eigen::Vector3f>& positions, float frame_dt_s) {
  FF_CHECK(frame_dt_s > 0 && std::isfinite(frame_dt_s),
           "ParticleSystem::SetForeground: frame_dt_s must be positive, got ", frame_dt_s);
  CheckFinite(positions, "ParticleSystem::SetForeground");
  FF_CHECK(positions.size() <= static_cast<std::size_t>(options_.max_foreground),
           "ParticleSystem::SetForeground: ", positions.size(), " points exceed max_foreground (",
           options_.max_foreground, ")");
  std::swap(fg_, fg_prev_);
  fg_.Build(grid_, options_.bounds_min_m, options_.bounds_max_m, positions, nullptr);
  const int m = fg_.size();
  fg_.vx.resize(m);
  fg_.vy.resize(m);
  fg_.vz.resize(m);
  const FixedSet& prev = fg_prev_;
  const float d2max = 4 * options_.radius_m * options_.radius_m;
  const float inv_dt = 1.0f / frame_dt_s;
  ParallelFor(0, m, [&](int s) {
    const float px = fg_.x[s], py = fg_.y[s], pz = fg_.z[s];
    float best = d2max;
    float bx = px, by = py, bz = pz;  // no match: zero velocity
    if (prev.size() > 0)
      ForEachNeighbourRun(prev.table, px, py, pz, [&](uint32_t b, uint32_t e) {
        for (uint32_t j = b; j < e; ++j) {
          const float dx = prev.x[j] - px, dy = prev.y[j] - py, dz = prev.z[j] - pz;
          const float d2 = dx * dx + dy * dy + dz * dz;
          if (d2 < best) {
            best = d2;
            bx = prev.x[j];
            by = prev.y[j];
            bz = prev.z[j];
          }
        }
      });
    fg_.vx[s] = (px - bx) * inv_dt;
    fg_.vy[s] = (py - by) * inv_dt;
    fg_.vz[s] = (pz - bz) * inv_dt;
  });
  fg_.Pack();
  rebuild_ = true;
}

void ParticleSystem::ClearForeground() {
  const std::vector<Eigen::Vector3f> none;
  fg_.Build(grid_, options_.bounds_min_m, options_.bounds_max_m, none, &none);
  fg_prev_.Build(grid_, options_.bounds_min_m, options_.bounds_max_m, none, &none);
  rebuild_ = true;
}

void ParticleSystem::AddDynamic(const std::vector<Eigen::Vector3f>& positions,
                                const std::vector<Eigen::Vector3f>& velocities) {
  CheckFinite(positions, "ParticleSystem::AddDynamic");
  CheckFinite(velocities, "ParticleSystem::AddDynamic (velocities)");
  FF_CHECK(positions.size() == velocities.size(), "ParticleSystem::AddDynamic: ", positions.size(),
           " positions but ", velocities.size(), " velocities");
  FF_CHECK(static_cast<std::size_t>(n_) + positions.size() <=
               static_cast<std::size_t>(options_.max_dynamic),
           "ParticleSystem::AddDynamic: ", n_ + positions.size(), " particles exceed max_dynamic (",
           options_.max_dynamic, ")");
  const Eigen::Vector3f& lo = options_.bounds_min_m;
  const Eigen::Vector3f& hi = options_.bounds_max_m;
  for (std::size_t i = 0; i < positions.size(); ++i)
    FF_CHECK((positions[i].array() >= lo.array()).all() && (positions[i].array() <= hi.array()).all(),
             "ParticleSystem::AddDynamic: point ", i, " (", positions[i].transpose(),
             ") is outside the bounds");
  for (std::size_t i = 0; i < positions.size(); ++i, ++n_) {
    x_[n_] = positions[i].x();
    y_[n_] = positions[i].y();
    z_[n_] = positions[i].z();
    vx_[n_] = velocities[i].x();
    vy_[n_] = velocities[i].y();
    vz_[n_] = velocities[i].z();
    id_[n_] = next_id_++;
    srow_[n_] = static_cast<uint32_t>(n_);  // rows are slots at addition (none is ever removed)
    scache_head_[n_].gen = 0;               // no cached static neighbours
    still_[n_] = 0;  // awake, and it wakes its neighbours
    if (options_.solver == ContactSolver::kSoft) {
      row_[n_] = UINT32_MAX;  // no contacts yet
      for (int a = 0; a < 3; ++a) wall_state_[3 * n_ + a] = ContactState();
    }
  }
  Rebin();
  rebuild_ = true;
}

void ParticleSystem::Spawn(const Eigen::Vector3f& lo_in, const Eigen::Vector3f& hi_in, int count,
                           uint32_t seed) {
  FF_CHECK(count >= 0, "ParticleSystem::Spawn: count must be >= 0, got ", count);
  FF_CHECK(lo_in.allFinite() && hi_in.allFinite(), "ParticleSystem::Spawn: box must be finite");
  const float r = options_.radius_m, spacing = 2.1f * r;
  const Eigen::Vector3f lo = lo_in.cwiseMax(options_.bounds_min_m) + Eigen::Vector3f::Constant(r);
  const Eigen::Vector3f hi = hi_in.cwiseMin(options_.bounds_max_m) - Eigen::Vector3f::Constant(r);
  Eigen::Vector3i per_axis;
  for (int a = 0; a < 3; ++a)
    per_axis[a] = hi[a] >= lo[a] ? static_cast<int>(std::floor((hi[a] - lo[a]) / spacing)) + 1 : 0;
  const double capacity = static_cast<double>(per_axis.x()) * per_axis.y() * per_axis.z();
  FF_CHECK(capacity >= count, "ParticleSystem::Spawn: the box (clipped to the bounds) holds ",
           capacity, " particles at 1.05 diameters spacing, ", count, " were asked for");
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> jitter(-0.02f * r, 0.02f * r);
  std::vector<Eigen::Vector3f> p(count), v(count, Eigen::Vector3f::Zero());
  for (int n = 0; n < count; ++n) {
    const int ix = n % per_axis.x(), iy = (n / per_axis.x()) % per_axis.y();
    const int iz = n / (per_axis.x() * per_axis.y());
    p[n] = lo + spacing * Eigen::Vector3f(ix, iy, iz) +
           Eigen::Vector3f(jitter(rng), jitter(rng), jitter(rng));
    p[n] = p[n].cwiseMax(options_.bounds_min_m).cwiseMin(options_.bounds_max_m);
  }
  AddDynamic(p, v);
}

void ParticleSystem::ClearDynamic() {
  n_ = 0;
  table_.Build(cells_.data(), 0);
  fast_list_.clear();
  have_prev_lists_ = false;
  rebuild_ = true;
}

void ParticleSystem::Rebin() {
  ParallelFor(0, n_, [&](int i) { cells_[i] = grid_.CellOf(x_[i], y_[i], z_[i]); });
  table_.Build(cells_.data(), n_);
  const uint32_t* order = table_.order();
  ParallelFor(0, n_, [&](int s) {
    const uint32_t i = order[s];
    tx_[s] = x_[i];
    ty_[s] = y_[i];
    tz_[s] = z_[i];
    tvx_[s] = vx_[i];
    tvy_[s] = vy_[i];
    tvz_[s] = vz_[i];
    tid_[s] = id_[i];
    tstill_[s] = still_[i];
    tsrow_[s] = srow_[i];
    tscache_head_[s] = scache_head_[i];
  });
  std::swap(srow_, tsrow_);
  std::swap(scache_head_, tscache_head_);
  if (options_.solver == ContactSolver::kSoft) {
    ParallelFor(0, n_, [&](int s) {
      const uint32_t i = order[s];
      trow_[s] = row_[i];
      for (int a = 0; a < 3; ++a) twall_state_[3 * s + a] = wall_state_[3 * i + a];
    });
    std::swap(row_, trow_);
    std::swap(wall_state_, twall_state_);
  }
  std::swap(x_, tx_);
  std::swap(y_, ty_);
  std::swap(z_, tz_);
  std::swap(vx_, tvx_);
  std::swap(vy_, tvy_);
  std::swap(vz_, tvz_);
  std::swap(id_, tid_);
  std::swap(still_, tstill_);
}

uint32_t ParticleSystem::ListOf(int i, ListScratch& scratch, bool upper_only) {
  // The dynamic and foreground parts with the lists' present skin; the static part (cached
  // across rebuilds) always with the full one.
  const float cut = 2 * options_.radius_m + skin_, cut2 = cut * cut;
  const float static_cut = 2 * options_.radius_m + options_.neighbour_skin_m;
  const std::size_t cap = static_cast<std::size_t>(list_cap_);
  const uint32_t cap32 = static_cast<uint32_t>(list_cap_);
  const float px = x0_[i], py = y0_[i], pz = z0_[i];
  uint32_t* out = list_.data() + static_cast<std::size_t>(i) * list_stride();
  uint32_t count = 0;
  int ci, cj, ck;
  grid_.CellCoords(px, py, pz, ci, cj, ck);
  const uint32_t cell = grid_.CellId(ci, cj, ck);
  // Every slot of set (SX, SY, SZ) within the cut-off, from the runs around the cell (looked
  // up once per cell); past the capacity only counted.
  auto add = [&](const CellTable& table, NeighbourRuns& runs, uint32_t& runs_cell, const float* SX,
                 const float* SY, const float* SZ, const uint8_t* skip, uint32_t self, float c2) {
    if (runs_cell != cell) {
      runs.Gather(table, ci, cj, ck);
      runs_cell = cell;
    }
    for (int r = 0; r < runs.count; ++r)
      FilterRun(SX, SY, SZ, runs.begin[r], runs.end[r], px, py, pz, c2, self, skip, out, count,
                cap32);
  };
  // Dynamic neighbours at their build positions (x0_: the table bins those), so a list built
  // later for a woken particle is the one it would have got at the build. Fast particles
  // find their own pairs. First the slots after i, then those before it (the half list the
  // explicit sub-step evaluates for both sides, then the rest); the two sides of a pair test
  // the same distance (a - b = -(b - a) exactly), so j is in i's list exactly when i is in j's.
  if (scratch.dyn_cell != cell) {
    scratch.dyn.Gather(table_, ci, cj, ck);
    scratch.dyn_cell = cell;
  }
  {
    const uint8_t* skip = fast_list_.empty() ? nullptr : fast_.data();
    const NeighbourRuns& runs = scratch.dyn;
    const uint32_t self = static_cast<uint32_t>(i);
    uint32_t lo = 0;
    if (upper_only) {
      // The same slots j > i in the same order as the split's upper half, then the sleeping
      // slots j < i in slot order; the runs below i are scanned only where one sleeps (about
      // half the candidates are not looked at).
      for (int r = 0; r < runs.count; ++r) {
        const uint32_t b = std::max(runs.begin[r], self + 1);
        if (b < runs.end[r])
          FilterRun(x0_.data(), y0_.data(), z0_.data(), b, runs.end[r], px, py, pz, cut2, self,
                    skip, out, count, cap32);
      }
      list_up_[i] = count;
      if (lower_sleepers_) {
        const uint32_t* sleeping_below = sleep_prefix_.data();
        for (int r = 0; r < runs.count; ++r) {
          const uint32_t b = runs.begin[r], e = std::min(runs.end[r], self);
          if (b < e && sleeping_below[e] != sleeping_below[b])
            FilterRun(x0_.data(), y0_.data(), z0_.data(), b, e, px, py, pz, cut2, self,
                      awake_skip_.data(), out, count, cap32);
        }
      }
    } else {
      for (int r = 0; r < runs.count; ++r)
        FilterRunSplit(x0_.data(), y0_.data(), z0_.data(), runs.begin[r], runs.end[r], px, py,
                       pz, cut2, self, skip, out, count, scratch.lower, lo, cap32);
      list_up_[i] = count;
      if (count + lo <= cap32) std::copy_n(scratch.lower, lo, out + count);
      count += lo;
    }
  }
  const uint32_t nd = count;
  if (static_.size() > 0) {
    // The static neighbours cached within skin - skin_ / 2 of here (half the skin while the
    // lists have the full one) hold every static particle within 2r + skin_ / 2 of this build
    // position: all that can come within 2r of the particle before the next rebuild (it moves
    // less than skin_ / 2 until then). Extra entries cost only a distance test. Otherwise
    // query the grid (with the full skin) and cache the result.
    const std::size_t row = srow_[i];
    uint32_t* cached = scache_.data() + row * cap;
    StaticCacheHead& head = scache_head_[i];
    const float ex = px - head.x, ey = py - head.y, ez = pz - head.z;
    const float reuse = options_.neighbour_skin_m - 0.5f * skin_;
    if (head.gen == static_gen_ && scache_cap_ == list_cap_ && ex * ex + ey * ey + ez * ez < reuse * reuse) {
      const uint32_t m = head.n;
      // The explicit sub-step reads them from the cache row (the list keeps their room); the
      // soft solver keeps per-entry state and needs them in the list.
      if (count + m <= cap32 && options_.solver == ContactSolver::kSoft)
        std::copy_n(cached, m, out + count);
      count += m;
    } else {
      add(static_.table, scratch.fixed, scratch.static_cell, static_.x.data(), static_.y.data(),
          static_.z.data(), nullptr, UINT32_MAX, static_cut * static_cut);
      if (count <= cap && scache_cap_ == list_cap_) {
        std::copy(out + nd, out + count, cached);
        head.n = count - nd;
        head.x = px;
        head.y = py;
        head.z = pz;
        head.gen = static_gen_;
      }
    }
  }
  const uint32_t ns = count - nd;
  if (fg_.size() > 0 && fg_.Near(px, py, pz, cut))
    add(fg_.table, scratch.fg, scratch.fg_cell, fg_.x.data(), fg_.y.data(), fg_.z.data(), nullptr,
        UINT32_MAX, cut2);
  list_dyn_[i] = nd;
  list_static_[i] = ns;
  list_fg_[i] = count - nd - ns;
  if (options_.solver == ContactSolver::kSoft && count <= cap)
    std::fill_n(state_.begin() + static_cast<std::ptrdiff_t>(i * cap), count, ContactState());
  return count;
}

void ParticleSystem::BuildLists() {
  ++rebuilds_;
  const bool soft = options_.solver == ContactSolver::kSoft;
  if (soft) {  // keep the previous lists and their impulses for CarryContactState
    std::swap(list_, list_prev_);
    std::swap(state_, state_prev_);
    std::swap(list_dyn_, list_dyn_prev_);
    std::swap(list_static_, list_static_prev_);
    std::swap(list_fg_, list_fg_prev_);
    list_cap_prev_ = list_cap_;
  }
  std::copy_n(x_.begin(), n_, x0_.begin());
  std::copy_n(y_.begin(), n_, y0_.begin());
  std::copy_n(z_.begin(), n_, z0_.begin());
  list_age_ = 0;
  const float cut = 2 * options_.radius_m + skin_, cut2 = cut * cut;
  // Fast particles (they would cross half the skin within kFastSubsteps sub-steps) get no
  // list: FastPass queries the grid for them afresh, so they do not force rebuilds. Only while
  // they are few; in a general rush (a drop) everyone gets a list.
  const float h = options_.dt_s / options_.substeps;
  const float v_fast = 0.5f * skin_ / (kFastSubsteps * h);
  fast_list_.clear();
  for (int i = 0; i < n_; ++i) {
    const float v2 = vx_[i] * vx_[i] + vy_[i] * vy_[i] + vz_[i] * vz_[i];
    fast_[i] = !soft && skin_ > 0 && still_[i] < sleep_substeps_ &&
               v2 > v_fast * v_fast;
    if (fast_[i]) fast_list_.push_back(static_cast<uint32_t>(i));
  }
  if (static_cast<int>(fast_list_.size()) > n_ / kFastFraction) {
    for (uint32_t f : fast_list_) fast_[f] = 0;
    fast_list_.clear();
  }
  const bool has_fg = fg_.size() > 0;
  // Without a skin the lists last one sub-step, and of their lower halves (the pairs j < i)
  // only the sleeping neighbours are read before the next rebuild.
  upper_lists_ = !soft && skin_ == 0;
  lower_sleepers_ = upper_lists_ && options_.sleep_speed_mps > 0 && maybe_asleep_;
  if (lower_sleepers_) {
    uint32_t sleeping = 0;
    for (int s = 0; s < n_; ++s) {
      sleep_prefix_[s] = sleeping;
      const bool asleep = still_[s] >= sleep_substeps_;
      awake_skip_[s] = !asleep;
      sleeping += asleep;
    }
    sleep_prefix_[n_] = sleeping;
  }
  constexpr int kBatch = 128;  // particles per task (they share a ListScratch)
  for (;;) {
    const std::size_t cap = static_cast<std::size_t>(list_cap_);
    const std::size_t rows = static_cast<std::size_t>(n_);
    if (list_.size() < rows * list_stride()) list_.resize(rows * list_stride());
    if (scache_cap_ != list_cap_ || scache_.size() < rows * cap) {
      // A new row length (or more rows): the cached static neighbours are laid out anew.
      // (8 spare entries: the sub-step reads 8 at a time.)
      scache_.resize(std::max(scache_.size(), rows * cap + 8));
      scache_cap_ = list_cap_;
      ++static_gen_;
    }
    if (soft && state_.size() < rows * cap) state_.resize(rows * cap);
    if (lower_.size() < static_cast<std::size_t>(NumThreads()) * list_stride())
      lower_.resize(static_cast<std::size_t>(NumThreads()) * list_stride());
    std::atomic<uint32_t> most{0};
    ParallelForDynamic(0, (n_ + kBatch - 1) / kBatch, 1, [&](int batch) {
      ListScratch scratch;
      scratch.lower = lower_.data() + static_cast<std::size_t>(ThreadIndex()) * list_stride();
      const int end = std::min(n_, (batch + 1) * kBatch);
      for (int i = batch * kBatch; i < end; ++i) {
        list_dyn_[i] = list_static_[i] = list_fg_[i] = list_up_[i] = 0;
        if (fast_[i]) continue;
        // A sleeping particle needs no list (its awake neighbours' lists wake it; a woken
        // particle gets its list then), unless the foreground has come near it: then it wakes.
        if (still_[i] >= sleep_substeps_) {
          const float px = x_[i], py = y_[i], pz = z_[i];
          if (!has_fg || !fg_.Near(px, py, pz, cut)) continue;
          int ci, cj, ck;
          grid_.CellCoords(px, py, pz, ci, cj, ck);
          const uint32_t cell = grid_.CellId(ci, cj, ck);
          if (scratch.fg_cell != cell) {
            scratch.fg.Gather(fg_.table, ci, cj, ck);
            scratch.fg_cell = cell;
          }
          bool fg_near = false;
          for (int r = 0; r < scratch.fg.count; ++r)
            for (uint32_t j = scratch.fg.begin[r]; j < scratch.fg.end[r]; ++j) {
              const float dx = fg_.x[j] - px, dy = fg_.y[j] - py, dz = fg_.z[j] - pz;
              fg_near |= dx * dx + dy * dy + dz * dz < cut2;
            }
          if (!fg_near) continue;
          still_[i] = 1;  // awake, not moving
        }
        const uint32_t total = ListOf(i, scratch, upper_lists_);
        if (total > cap) {
          uint32_t m = most.load(std::memory_order_relaxed);
          while (total > m && !most.compare_exchange_weak(m, total, std::memory_order_relaxed)) {
          }
        }
      }
    });
    if (most.load() <= cap) break;
    // A denser neighbourhood than any before: grow the lists (with room to spare) and redo.
    const uint32_t m = most.load();
    list_cap_ = static_cast<int>((m + m / 4 + 15) / 16 * 16);
  }
  if (soft) CarryContactState();
}

ParticleSystem::StepConstants ParticleSystem::Constants() const {
  StepConstants k;
  k.r = options_.radius_m;
  k.max_speed = options_.max_speed_mps;
  k.max_speed2 = k.max_speed * k.max_speed;
  k.sleep_on = options_.sleep_speed_mps > 0;
  k.sleep_speed2 = options_.sleep_speed_mps * options_.sleep_speed_mps;
  k.sleep_n = sleep_substeps_;
  k.any_asleep = k.sleep_on && maybe_asleep_;
  const float half_skin = 0.5f * skin_;
  k.half_skin2 = half_skin * half_skin;
  k.g = options_.gravity_mps2;
  k.lo = options_.bounds_min_m;
  k.hi = options_.bounds_max_m;
  return k;
}

void ParticleSystem::FastPass(float h, bool& woke) {
  const StepConstants kc = Constants();
  const float r = kc.r;
  const ContactParams c{2 * r, 4 * r * r, options_.spring, options_.damping, options_.shear};
  const Eigen::Vector3f g = kc.g, lo = kc.lo, hi = kc.hi;
  const bool sleep_on = kc.sleep_on;
  const float sleep2 = kc.sleep_speed2;
  const uint32_t sleep_n = kc.sleep_n;
  const int m = static_cast<int>(fast_list_.size());
  // Bin the fast particles at their current positions (they are few: serial).
  for (int k = 0; k < m; ++k) {
    const uint32_t f = fast_list_[k];
    fast_cells_[k] = grid_.CellOf(x_[f], y_[f], z_[f]);
  }
  fast_table_.Build(fast_cells_.data(), m);
  const uint32_t* fast_order = fast_table_.order();
  std::atomic<bool> any_woke{false}, slow_enough{false};
  // In parts of the fast list (as many as the contact pass has): part p puts its reactions on
  // the slow particles into the contact pass's row p of reactions, so the sums do not depend
  // on which thread runs which part.
#pragma omp parallel num_threads(parts_)
  {
    const int threads = omp_get_num_threads();
    for (int part = omp_get_thread_num(); part < parts_; part += threads) {
      Float4* react = react_.data() + static_cast<std::size_t>(part) * options_.max_dynamic;
      const int k0 = static_cast<int>(static_cast<int64_t>(m) * part / parts_);
      const int k1 = static_cast<int>(static_cast<int64_t>(m) * (part + 1) / parts_);
      for (int k = k0; k < k1; ++k) {
        const uint32_t f = fast_list_[k];
        const float px = x_[f], py = y_[f], pz = z_[f], vx = vx_[f], vy = vy_[f], vz = vz_[f];
        // As in the listed sub-step, only a particle faster than the sleep speed wakes the
        // sleeping ones it touches (one put on this path for having moved half the skin may
        // be slow).
        const bool waker = !sleep_on || vx * vx + vy * vy + vz * vz >= sleep2;
        float ax = 0, ay = 0, az = 0;
        // The sums of one run of cells, added to (ax, ay, az).
        const auto run = [&](auto&& sum) {
          ContactSums sums(px, py, pz, vx, vy, vz, c);
          sum(sums);
          sums.AddTo(ax, ay, az);
        };
        // The reaction on a slow particle, or the wake of a sleeping one.
        const auto react_or_wake = [&](uint32_t j, float fx, float fy, float fz) {
          if (still_[j] >= sleep_n) {
            if (waker) {
              __atomic_store_n(&wake_[j], uint8_t{1}, __ATOMIC_RELAXED);
              any_woke.store(true, std::memory_order_relaxed);
            }
          } else {
            react[j].x -= fx;
            react[j].y -= fy;
            react[j].z -= fz;
          }
        };
        // Slow dynamic particles: binned at the last rebuild and within half the skin of it,
        // so the 27 cells (a diameter plus the skin wide) around the current position hold
        // every one that can touch. The reaction goes to the slow particle (equal and
        // opposite); a sleeping one acts as resting (its velocity is 0) and is woken.
        ForEachNeighbourRun(table_, px, py, pz, [&](uint32_t b, uint32_t e) {
          run([&](ContactSums& s) {
            SoaRun(s, x_.data(), y_.data(), z_.data(), vx_.data(), vy_.data(), vz_.data(),
                   fast_.data(), b, e, react_or_wake);
          });
        });
        const auto none = [](uint32_t, float, float, float) {};
        if (static_.size() > 0)
          ForEachNeighbourRun(static_.table, px, py, pz, [&](uint32_t b, uint32_t e) {
            run([&](ContactSums& s) {
              SoaRun(s, static_.x.data(), static_.y.data(), static_.z.data(), nullptr, nullptr,
                     nullptr, nullptr, b, e, none);
            });
          });
        if (fg_.size() > 0)
          ForEachNeighbourRun(fg_.table, px, py, pz, [&](uint32_t b, uint32_t e) {
            run([&](ContactSums& s) {
              SoaRun(s, fg_.x.data(), fg_.y.data(), fg_.z.data(), fg_.vx.data(), fg_.vy.data(),
                     fg_.vz.data(), nullptr, b, e, none);
            });
          });
        // Other fast particles: each side of a pair computes its own (exactly opposite) term.
        ForEachNeighbourRun(fast_table_, px, py, pz, [&](uint32_t b, uint32_t e) {
          for (uint32_t s = b; s < e; ++s) {
            const uint32_t j = fast_list_[fast_order[s]];
            if (j == f) continue;
            const Eigen::Vector3f a =
                PairAccel(px, py, pz, vx, vy, vz, x_[j], y_[j], z_[j], vx_[j], vy_[j], vz_[j], c);
            ax += a.x();
            ay += a.y();
            az += a.z();
          }
        });
        Walls(r, lo, hi, px, py, pz, vx, vy, vz, c, ax, ay, az);
        float nvx = vx + (g.x() + ax) * h, nvy = vy + (g.y() + ay) * h, nvz = vz + (g.z() + az) * h;
        const float s2 = ClampSpeed(kc, nvx, nvy, nvz);
        tvx_[f] = nvx;
        tvy_[f] = nvy;
        tvz_[f] = nvz;
        tx_[f] = std::clamp(px + nvx * h, lo.x(), hi.x());
        ty_[f] = std::clamp(py + nvy * h, lo.y(), hi.y());
        tz_[f] = std::clamp(pz + nvz * h, lo.z(), hi.z());
        // A fast particle does not fall asleep; once it has been slow for nearly the sleep
        // time, a rebuild gives it a list (and it may sleep from there).
        const bool slow = sleep_on && s2 < sleep2;
        const uint32_t next = slow ? std::min(still_[f] + 1, sleep_n - 1) : 0u;
        if (next == sleep_n - 1) slow_enough.store(true, std::memory_order_relaxed);
        tstill_[f] = next;
      }
    }
  }
  if (slow_enough.load()) rebuild_ = true;
  if (any_woke.load()) woke = true;
}

void ParticleSystem::Step() {
  const float h = options_.dt_s / options_.substeps;
  if (skin_ != options_.neighbour_skin_m) {  // each Step() starts with the full skin
    skin_ = options_.neighbour_skin_m;
    rebuild_ = true;
  }
  for (int s = 0; s < options_.substeps; ++s) {
    if (options_.solver == ContactSolver::kSoft)
      SoftSubStep(h);
    else
      SubStep(h);
  }
  time_s_ += options_.dt_s;
}

void ParticleSystem::BeginSubStep() {
  ++times_.substeps;
  if (!rebuild_) return;
  SteadyClock::time_point t = SteadyClock::now();
  Rebin();
  times_.rebin_ms += MillisecondsLap(t);
  BuildLists();
  times_.lists_ms += MillisecondsLap(t);
  rebuild_ = false;
}

void ParticleSystem::EndSubStep(bool woke, bool moved_far) {
  if (woke) {
    // The woken particles are awake (not moving) and get their lists now, from the build
    // positions; one that does not fit the capacity waits for a rebuild (it sits still
    // meanwhile: asleep for one more sub-step).
    std::atomic<bool> overflow{false};
    const uint32_t cap32 = static_cast<uint32_t>(list_cap_);
    ParallelFor(0, n_, [&](int i) {
      if (!wake_[i]) return;
      wake_[i] = 0;
      still_[i] = 1;
      ListScratch scratch;
      scratch.lower = lower_.data() + static_cast<std::size_t>(ThreadIndex()) * list_stride();
      if (ListOf(i, scratch) > cap32) overflow.store(true, std::memory_order_relaxed);
    });
    if (overflow.load()) rebuild_ = true;
  }
  if (moved_far) rebuild_ = true;
}

void ParticleSystem::SubStep(float h) {
  if (n_ == 0) return;
  BeginSubStep();
  SteadyClock::time_point t = SteadyClock::now();
  const StepConstants kc = Constants();
  std::atomic<bool> moved_far{false}, woke{false}, slept{false};
  if (!fast_list_.empty()) {
    bool fast_woke = false;
    FastPass(h, fast_woke);
    if (fast_woke) woke.store(true);
    times_.fast_ms += MillisecondsLap(t);
  }
  ContactPass(kc);
  times_.contact_ms += MillisecondsLap(t);
  IntegratePass(kc, h, moved_far, woke, slept);
  times_.integrate_ms += MillisecondsLap(t);
  std::swap(x_, tx_);
  std::swap(y_, ty_);
  std::swap(z_, tz_);
  std::swap(vx_, tvx_);
  std::swap(vy_, tvy_);
  std::swap(vz_, tvz_);
  std::swap(still_, tstill_);
  maybe_asleep_ = slept.load();
  // A few particles that moved half the skin go on the fast path instead of a rebuild of all.
  const bool rebuild = moved_far.load() && !MoveFarToFastPath();
  // Lists that lasted a single sub-step (everyone moving, as in a drop): for the rest of this
  // Step() lists without a skin, rebuilt every sub-step, which are half as long.
  ++list_age_;
  if (rebuild && list_age_ == 1 && skin_ > 0) skin_ = 0;
  // (Lists without a skin know only the sleepers of their build; they never see a later one,
  // since every sub-step with an awake particle rebuilds them: it "moved half of no skin".)
  EndSubStep(woke.load(), rebuild);
  times_.other_ms += MillisecondsLap(t);
}

bool ParticleSystem::MoveFarToFastPath() {
  if (skin_ <= 0) return false;
  const std::size_t limit = static_cast<std::size_t>(n_ / kMoverFraction);
  std::size_t count = fast_list_.size();
  movers_.clear();
  // The integration marked who moved half the skin (moved_; stale for the fast particles).
  const uint8_t* moved = moved_.data();
  for (int i = 0; i < n_; ++i) {
    if (i + 8 <= n_) {  // eight unmarked slots at a time
      uint64_t word;
      std::memcpy(&word, moved + i, sizeof word);
      if (word == 0) {
        i += 7;
        continue;
      }
    }
    if (!moved[i] || fast_[i]) continue;
    if (++count > limit) return false;
    movers_.push_back(static_cast<uint32_t>(i));
  }
  for (const uint32_t i : movers_) {
    fast_[i] = 1;
    fast_list_.push_back(i);
  }
  return true;
}

void ParticleSystem::ContactPass(const StepConstants& k) {
  const float r = k.r;
  const ContactParams c{2 * r, 4 * r * r, options_.spring, options_.damping, options_.shear};
  const uint32_t sleep_n = k.sleep_n;
  const bool any_fast = !fast_list_.empty();
  const uint32_t* STILL = still_.data();
  const uint8_t* FAST = fast_.data();
  // The state interleaved (w: 1 asleep, -1 fast, else 0), so that a neighbour is one aligned
  // load; and each particle's work below (1 when fast or asleep, else 8 plus its list entries).
  ParallelFor(0, n_, [&](int i) {
    const bool fast = any_fast && FAST[i], asleep = STILL[i] >= sleep_n;
    p4_[i] = Float4{x_[i], y_[i], z_[i], fast ? -1.0f : asleep ? 1.0f : 0.0f};
    v4_[i] = Float4{vx_[i], vy_[i], vz_[i], 0.0f};
    work_[i] = fast || asleep ? 1u : 8u + list_dyn_[i] + list_static_[i] + list_fg_[i];
  });
  // Parts of about equal work: each part's reactions go to its own row, so the sums are the
  // same whichever thread runs which part.
  {
    const uint32_t* W = work_.data();
    uint64_t total = 0;
    for (int i = 0; i < n_; ++i) total += W[i];
    part_[0] = 0;
    uint64_t sum = 0;
    int p = 1;
    for (int i = 0; i < n_ && p < parts_; ++i) {
      sum += W[i];
      while (p < parts_ && sum * static_cast<uint64_t>(parts_) >= total * static_cast<uint64_t>(p))
        part_[p++] = i + 1;
    }
    for (; p <= parts_; ++p) part_[p] = n_;
  }
  const Float4* P = p4_.data();
  const Float4* V = v4_.data();
  const Float4* SP = static_.p4.data();
  const Float4* FP = fg_.p4.data();
  const Float4* FV = fg_.v4.data();
  const std::size_t stride = list_stride();
  const bool lower = k.any_asleep;  // neighbours j < i asleep: only then i evaluates them
  const uint32_t* SC = scache_.data();
  const uint32_t* SROW = srow_.data();
  const std::size_t scap = static_cast<std::size_t>(scache_cap_);
#pragma omp parallel num_threads(parts_)
  {
    const int threads = omp_get_num_threads();
    for (int part = omp_get_thread_num(); part < parts_; part += threads) {
      Float4* react = react_.data() + static_cast<std::size_t>(part) * options_.max_dynamic;
      for (int i = part_[part]; i < part_[part + 1]; ++i) {
        if ((any_fast && FAST[i]) || STILL[i] >= sleep_n) continue;
        const Float4 p = P[i], v = V[i];
        ContactSums sums(p.x, p.y, p.z, v.x, v.y, v.z, c);
        const uint32_t* nb = list_.data() + static_cast<std::size_t>(i) * stride;
        const uint32_t nu = list_up_[i], nd = list_dyn_[i], ns = list_static_[i], nf = list_fg_[i];
        const uint32_t self = static_cast<uint32_t>(i);
        // The pairs j > i for both sides; of j < i only the sleeping ones (an awake j
        // evaluates the pair itself); the static and foreground neighbours.
        bool asleep = false;
        ContactRun<true, true, false>(sums, nb, 0, nu, P, V, self, react, asleep);
        if (lower) ContactRun<false, false, true>(sums, nb, nu, nd, P, nullptr, self, nullptr, asleep);
        if (ns > 0)  // from the cached static neighbours (what the list's static part holds)
          ContactRun<false, false, false>(sums, SC + static_cast<std::size_t>(SROW[i]) * scap, 0, ns,
                                          SP, nullptr, 0, nullptr, asleep);
        if (nf > 0)
          ContactRun<true, false, false>(sums, nb, nd + ns, nd + ns + nf, FP, FV, 0, nullptr, asleep);
        Float4& a = own_[i];
        sums.Total(a.x, a.y, a.z);
        a.w = asleep ? 1.0f : 0.0f;
      }
    }
  }
}

void ParticleSystem::IntegratePass(const StepConstants& kc, float h, std::atomic<bool>& moved_far,
                                   std::atomic<bool>& woke, std::atomic<bool>& slept) {
  const float r = kc.r;
  const ContactParams c{2 * r, 4 * r * r, options_.spring, options_.damping, options_.shear};
  const Eigen::Vector3f g = kc.g, lo = kc.lo, hi = kc.hi;
  const uint32_t sleep_n = kc.sleep_n;
  const bool any_fast = !fast_list_.empty();
  const std::size_t stride = list_stride();
  const std::size_t react_stride = static_cast<std::size_t>(options_.max_dynamic);
  const int parts = parts_;
  // Dynamic chunks: the awake particles, which cost the most, cluster in slot order.
  ParallelForDynamic(0, n_, 256, [&](int i) {
    // (Fast and sleeping particles get no reactions: their rows stay zero.)
    if (any_fast && fast_[i]) return;  // FastPass moved it
    const float px = x_[i], py = y_[i], pz = z_[i];
    const uint32_t still = still_[i];
    if (still >= sleep_n) {  // asleep: stays put (its awake neighbours wake it)
      tx_[i] = px;
      ty_[i] = py;
      tz_[i] = pz;
      tvx_[i] = tvy_[i] = tvz_[i] = 0.0f;
      tstill_[i] = still;
      moved_[i] = 0;
      Raise(slept);
      return;
    }
    // The reactions the parts put on i (summed in part order), cleared for the next sub-step.
    float rx = 0, ry = 0, rz = 0;
    for (int part = 0; part < parts; ++part) {
      Float4& e = react_[static_cast<std::size_t>(part) * react_stride + static_cast<std::size_t>(i)];
      rx += e.x;
      ry += e.y;
      rz += e.z;
      e = Float4{};
    }
    const float vx = vx_[i], vy = vy_[i], vz = vz_[i];
    // 1. The contacts: its own sums and the reactions of the pairs its neighbours evaluated.
    const Float4 own = own_[i];
    float ax = own.x + rx, ay = own.y + ry, az = own.z + rz;
    // The bounds as walls.
    Walls(r, lo, hi, px, py, pz, vx, vy, vz, c, ax, ay, az);
    // 2. Symplectic Euler with the speed clamp.
    float nvx = vx + (g.x() + ax) * h, nvy = vy + (g.y() + ay) * h, nvz = vz + (g.z() + az) * h;
    const float s2 = ClampSpeed(kc, nvx, nvy, nvz);
    const float nx = std::clamp(px + nvx * h, lo.x(), hi.x());
    const float ny = std::clamp(py + nvy * h, lo.y(), hi.y());
    const float nz = std::clamp(pz + nvz * h, lo.z(), hi.z());
    const uint32_t* nb = list_.data() + static_cast<std::size_t>(i) * stride;
    // (The wake scan only where the contact pass saw a sleeping neighbour in the list.)
    const uint32_t next =
        NextStill(kc, still, s2, nb, own.w != 0 ? list_dyn_[i] : 0u, list_fg_[i], woke);
    if (next >= sleep_n) {
      nvx = nvy = nvz = 0.0f;
      Raise(slept);
    }
    tvx_[i] = nvx;
    tvy_[i] = nvy;
    tvz_[i] = nvz;
    tx_[i] = nx;
    ty_[i] = ny;
    tz_[i] = nz;
    tstill_[i] = next;
    // 3. Moved half the skin since the lists were built: they may miss a contact soon.
    moved_[i] = CheckMoved(kc, i, nx, ny, nz, moved_far);
  });
}

std::vector<Eigen::Vector3f> ParticleSystem::Positions() const {
  std::vector<Eigen::Vector3f> p(n_);
  for (int i = 0; i < n_; ++i) p[i] = position(i);
  return p;
}

std::vector<Eigen::Vector3f> ParticleSystem::Velocities() const {
  std::vector<Eigen::Vector3f> v(n_);
  for (int i = 0; i < n_; ++i) v[i] = velocity(i);
  return v;
}

ParticleStats ParticleSystem::Stats() const {
  ParticleStats s;
  s.num_dynamic = n_;
  s.num_static = static_.size();
  s.num_foreground = fg_.size();
  const Eigen::Vector3d g = options_.gravity_mps2.cast<double>();
  double max2 = 0;
  for (int i = 0; i < n_; ++i) {
    const Eigen::Vector3d v = velocity(i).cast<double>();
    s.kinetic_energy += 0.5 * v.squaredNorm();
    s.potential_energy -= g.dot(position(i).cast<double>());
    s.momentum += v;
    max2 = std::max(max2, v.squaredNorm());
  }
  s.max_speed_mps = std::sqrt(max2);
  for (int i = 0; i < n_; ++i) s.num_asleep += asleep(i);
  return s;
}

void SampleVertexMap(ImageView<const Eigen::Vector3f> vertices_world, int stride,
                     std::vector<Eigen::Vector3f>& out) {
  FF_CHECK(stride >= 1, "SampleVertexMap: stride must be >= 1, got ", stride);
  out.clear();
  for (int y = 0; y < vertices_world.height(); y += stride) {
    const Eigen::Vector3f* row = vertices_world.row(y);
    for (int x = 0; x < vertices_world.width(); x += stride) {
      const Eigen::Vector3f& v = row[x];
      if (v.allFinite() && !v.isZero(0)) out.push_back(v);
    }
  }
}

}  // namespace ff::particles
