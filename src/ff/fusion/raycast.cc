#include "ff/fusion/raycast.h"

#include <algorithm>
#include <cmath>

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff::fusion {

// All seven samples share the fractional weights of `gc`, and their 32 distinct voxels (a
// 4x4x4 cross around the cell) are loaded once, brick-local offsets per axis.
bool CrossingGradient(const TsdfVolume& vol, const Eigen::Vector3f& gc, Eigen::Vector3f& grad) {
  const int i = static_cast<int>(std::floor(gc.x()));
  const int j = static_cast<int>(std::floor(gc.y()));
  const int k = static_cast<int>(std::floor(gc.z()));
  const Eigen::Vector3i& dims = vol.dims();
  if (i < 1 || j < 1 || k < 1 || i + 2 >= dims.x() || j + 2 >= dims.y() || k + 2 >= dims.z()) {
    // Next to the grid's faces: the samples one by one (each checks its own bounds).
    float f_centre = 0;
    int have_centre = -1;  // sampled only when a one-sided difference needs it
    for (int a = 0; a < 3; ++a) {
      Eigen::Vector3f e = Eigen::Vector3f::Zero();
      e[a] = 1.0f;
      float f1 = 0, f0 = 0;
      const bool ok1 = vol.SampleTrilinearGrid(gc + e, f1);
      const bool ok0 = vol.SampleTrilinearGrid(gc - e, f0);
      if (ok1 && ok0) {
        grad[a] = f1 - f0;
      } else if ((ok1 || ok0) &&
                 (have_centre < 0 ? (have_centre = vol.SampleTrilinearGrid(gc, f_centre))
                                  : have_centre) > 0) {
        grad[a] = 2.0f * (ok1 ? f1 - f_centre : f_centre - f0);
      } else {
        return false;
      }
    }
    return true;
  }
  // Brick-local addressing: offset of voxel index x along each axis.
  constexpr int S = TsdfVolume::kBlockShift;
  const std::ptrdiff_t bz = TsdfVolume::kBrickVoxels;
  const std::ptrdiff_t by = bz * vol.block_dims().z(), bx = by * vol.block_dims().y();
  std::ptrdiff_t ox[4], oy[4], oz[4];
  for (int n = 0; n < 4; ++n) {
    const int x = i - 1 + n, y = j - 1 + n, z = k - 1 + n;
    ox[n] = (x >> S) * bx + (x & 7) * 64;
    oy[n] = (y >> S) * by + (y & 7) * 8;
    oz[n] = (z >> S) * bz + (z & 7);
  }
  const uint32_t* p = vol.data();
  // L[x][y][z]: voxel (i - 1 + x, j - 1 + y, k - 1 + z); only the cross is filled.
  uint32_t L[4][4][4];
  for (int x = 0; x < 4; ++x)
    for (int y = 1; y < 3; ++y)
      for (int z = 1; z < 3; ++z) L[x][y][z] = p[ox[x] + oy[y] + oz[z]];
  for (int x = 1; x < 3; ++x)
    for (int z = 1; z < 3; ++z) {
      L[x][0][z] = p[ox[x] + oy[0] + oz[z]];
      L[x][3][z] = p[ox[x] + oy[3] + oz[z]];
    }
  for (int x = 1; x < 3; ++x)
    for (int y = 1; y < 3; ++y) {
      L[x][y][0] = p[ox[x] + oy[y] + oz[0]];
      L[x][y][3] = p[ox[x] + oy[y] + oz[3]];
    }
  const float fx = gc.x() - i, fy = gc.y() - j, fz = gc.z() - k;
  // The trilinear sample of the cell whose first voxel is L[x][y][z] (SampleTrilinearGrid's
  // arithmetic); false when a corner is unobserved.
  const auto sample = [&](int x, int y, int z, float& f) {
    const uint32_t v000 = L[x][y][z], v001 = L[x][y][z + 1], v010 = L[x][y + 1][z],
                   v011 = L[x][y + 1][z + 1], v100 = L[x + 1][y][z], v101 = L[x + 1][y][z + 1],
                   v110 = L[x + 1][y + 1][z], v111 = L[x + 1][y + 1][z + 1];
    if (((v000 >> 16) == 0) | ((v001 >> 16) == 0) | ((v010 >> 16) == 0) | ((v011 >> 16) == 0) |
        ((v100 >> 16) == 0) | ((v101 >> 16) == 0) | ((v110 >> 16) == 0) | ((v111 >> 16) == 0))
      return false;
    f = TsdfVolume::TrilinearOfRaw(v000, v001, v010, v011, v100, v101, v110, v111, fx, fy, fz);
    return true;
  };
  float f_centre = 0;
  const bool have_centre = sample(1, 1, 1, f_centre);
  for (int a = 0; a < 3; ++a) {
    float f1 = 0, f0 = 0;
    const bool ok1 = sample(1 + (a == 0), 1 + (a == 1), 1 + (a == 2), f1);
    const bool ok0 = sample(1 - (a == 0), 1 - (a == 1), 1 - (a == 2), f0);
    if (ok1 && ok0) {
      grad[a] = f1 - f0;
    } else if ((ok1 || ok0) && have_centre) {
      grad[a] = 2.0f * (ok1 ? f1 - f_centre : f_centre - f0);
    } else {
      return false;
    }
  }
  return true;
}

namespace {

// Entry and exit distances of the ray o + t d through the box [lo, hi]; false when it misses.
bool IntersectBox(const Eigen::Vector3f& o, const Eigen::Vector3f& d, const Eigen::Vector3f& lo,
                  const Eigen::Vector3f& hi, float& t0, float& t1) {
  t0 = 0;
  t1 = std::numeric_limits<float>::max();
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-12f) {
      if (o[a] < lo[a] || o[a] > hi[a]) return false;
      continue;
    }
    const float inv = 1.0f / d[a];
    float ta = (lo[a] - o[a]) * inv, tb = (hi[a] - o[a]) * inv;
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  return t0 <= t1;
}

struct RayHit {
  Eigen::Vector3f point;
  Eigen::Vector3f normal;
  float t;
};

// The unit normal of the surface crossing at grid position `g` (voxel (i, j, k) spanning
// [i, i + 1)): the TSDF gradient (CrossingGradient), or as a last resort differences of the
// voxels around g's voxel. False when neither exists.
bool CrossingNormal(const TsdfVolume& vol, const Eigen::Vector3f& g, Eigen::Vector3f& normal) {
  const Eigen::Vector3f half = Eigen::Vector3f::Constant(0.5f);
  const Eigen::Vector3i& dims = vol.dims();
  Eigen::Vector3f grad;
  bool ok = CrossingGradient(vol, g - half, grad);
  if (!ok) {
    const Eigen::Vector3i v(static_cast<int>(g.x()), static_cast<int>(g.y()),
                            static_cast<int>(g.z()));
    auto observed = [&](const Eigen::Vector3i& q, float& t) {
      if ((q.array() < 0).any() || (q.array() >= dims.array()).any()) return false;
      const uint32_t w = vol.at(q.x(), q.y(), q.z());
      if (VoxelWeight(w) == 0) return false;
      t = VoxelTsdf(w);
      return true;
    };
    float t_v = 0;
    ok = observed(v, t_v);
    for (int a = 0; a < 3 && ok; ++a) {
      Eigen::Vector3i e = Eigen::Vector3i::Zero();
      e[a] = 1;
      float t1 = 0, t0 = 0;
      const bool ok1 = observed(v + e, t1), ok0 = observed(v - e, t0);
      if (ok1 && ok0) {
        grad[a] = t1 - t0;
      } else if (ok1 || ok0) {
        grad[a] = 2.0f * (ok1 ? t1 - t_v : t_v - t0);
      } else {
        ok = false;
      }
    }
    if (!ok) return false;
  }
  const float len = grad.norm();
  if (!(len > 0)) return false;
  normal = grad / len;
  return true;
}

// Marches one ray; Listing 4 without the compositing terms. The march runs in voxel units
// (s = distance / voxel size, g = grid position with voxel (i, j, k) spanning [i, i + 1)) so a
// step costs a few multiplies and one or eight loads.
bool MarchRay(const TsdfVolume& vol, const Eigen::Vector3f& o, const Eigen::Vector3f& d,
              float t_start, float t_end, float mu, float step_fraction, bool nearest_fallback,
              bool want_normal, RayHit& hit) {
  const float vs = vol.voxel_size();
  const float inv_vs = 1.0f / vs;
  const Eigen::Vector3f og = (o - vol.origin()) * inv_vs;
  const Eigen::Vector3f half = Eigen::Vector3f::Constant(0.5f);
  const Eigen::Vector3i& dims = vol.dims();
  const float mu_v = mu * inv_vs;
  const float far_step = std::max(1.0f, mu_v * step_fraction - 1.0f);
  constexpr float kBlock = static_cast<float>(TsdfVolume::kBlockSize);
  // Per axis: distance (in s) to the next block boundary is (boundary - g) * inv_d.
  Eigen::Vector3f inv_d;
  for (int a = 0; a < 3; ++a) inv_d[a] = std::abs(d[a]) > 1e-12f ? 1.0f / d[a] : 1e30f;
  float s = t_start * inv_vs;
  const float s_end = t_end * inv_vs;
  bool prev_valid = false;
  float prev_s = 0, prev_f = 0;
  while (s < s_end) {
    const Eigen::Vector3f g = og + s * d;
    const int gi = static_cast<int>(g.x()), gj = static_cast<int>(g.y()), gk = static_cast<int>(g.z());
    if (g.x() < 0 || g.y() < 0 || g.z() < 0 || gi >= dims.x() || gj >= dims.y() || gk >= dims.z())
      break;
    const int bi = gi >> TsdfVolume::kBlockShift, bj = gj >> TsdfVolume::kBlockShift,
              bk = gk >> TsdfVolume::kBlockShift;
    if (!vol.block_occupied(bi, bj, bk)) {
      // Jump to where the ray leaves this block.
      float ds = 1e30f;
      const int b[3] = {bi, bj, bk};
      for (int a = 0; a < 3; ++a) {
        const float boundary = (b[a] + (d[a] > 0 ? 1 : 0)) * kBlock;
        if (std::abs(d[a]) > 1e-12f) ds = std::min(ds, (boundary - g[a]) * inv_d[a]);
      }
      s += std::max(ds, 0.0f) + 1e-3f;
      prev_valid = false;
      continue;
    }
    // The nearest voxel (one load) decides the step far from the surface; trilinear samples
    // (eight loads) are taken only inside the truncation band.
    const uint32_t nearest = vol.at(gi, gj, gk);
    if (VoxelWeight(nearest) == 0) {
      prev_valid = false;
      s += 1.0f;
      continue;
    }
    // VoxelTsdf(nearest) >= 1, compared on the raw value (no division on the march's path).
    if (static_cast<int16_t>(nearest & 0xffffu) >= 32767 && !(prev_valid && prev_f < 1.0f)) {
      // At least mu from the surface at the voxel centre, which is within sqrt(3)/2 voxels of g.
      prev_valid = false;
      s += far_step;
      continue;
    }
    float f;
    // Next to unobserved voxels (behind a steep surface) the trilinear sample is undefined;
    // the nearest voxel's value keeps the march from losing the crossing there.
    if (!vol.SampleTrilinearGrid(g - half, f)) {
      if (!nearest_fallback) {
        prev_valid = false;
        s += 1.0f;
        continue;
      }
      f = VoxelTsdf(nearest);
    }
    if (f < 0) {
      if (!prev_valid || prev_f <= 0) return false;  // entered from behind a surface
      // Zero crossing between the two samples: linear interpolation, then one regula-falsi
      // step on a trilinear sample (the TSDF is not linear across several voxels).
      float sa = prev_s, fa = prev_f, sb = s, fb = f;
      float sc = sa + fa * (sb - sa) / (fa - fb);
      for (int it = 0; it < 1; ++it) {
        float fc;
        if (!vol.SampleTrilinearGrid(og + sc * d - half, fc)) break;
        if (fc > 0) {
          sa = sc;
          fa = fc;
        } else {
          sb = sc;
          fb = fc;
        }
        sc = sa + fa * (sb - sa) / (fa - fb);
      }
      const float tc = sc * vs;
      hit.point = o + tc * d;
      hit.t = tc;
      // Normal from the TSDF gradient at the crossing (CrossingNormal), unless the caller
      // takes the normals from the vertex map.
      if (!want_normal) {
        hit.normal.setZero();
        return true;
      }
      return CrossingNormal(vol, og + sc * d, hit.normal);
    }
    prev_valid = true;
    prev_s = s;
    prev_f = f;
    s += std::max(1.0f, f * mu_v * step_fraction);
  }
  return false;
}

// Normals of the tracking raycast from its own vertex map (as InfiniTAM's tracker):
// ComputeNormalMap's central differences where all four neighbours are hits within
// kMaxJumpVoxels of camera depth; elsewhere (image borders, depth edges, holes) the crossing's
// TSDF gradient as the march would have computed it. A hit without either loses its vertex and
// depth, as a ray whose normal fails in the march.
void VertexMapNormals(const TsdfVolume& volume, const Eigen::Vector3f& camera, ModelMaps& out) {
  constexpr float kMaxJumpVoxels = 4.0f;
  ComputeNormalMap(out.vertices, out.depth, camera, out.normals,
                   kMaxJumpVoxels * volume.voxel_size());
  const float inv_vs = 1.0f / volume.voxel_size();
  ParallelFor(0, out.depth.height(), [&](int y) {
    float* d = out.depth.row(y);
    Eigen::Vector3f* v = out.vertices.row(y);
    Eigen::Vector3f* n = out.normals.row(y);
    for (int x = 0; x < out.depth.width(); ++x) {
      if (!(d[x] > 0) || !n[x].isZero()) continue;
      // (The neighbours' normals are already made: clearing this hit changes none of them.)
      if (!CrossingNormal(volume, (v[x] - volume.origin()) * inv_vs, n[x])) {
        v[x].setZero();
        d[x] = 0.0f;
      }
    }
  });
}

}  // namespace

void Raycast(const TsdfVolume& volume, const Intrinsics& intrinsics, const Rigid3d& world_from_cam,
             float truncation_m, const RaycastOptions& options, ModelMaps& out,
             const Image<float>* start_hint) {
  intrinsics.Check();
  options.Check();
  FF_CHECK(start_hint == nullptr ||
               (start_hint->width() == intrinsics.width && start_hint->height() == intrinsics.height),
           "Raycast: start hint size does not match the intrinsics");
  const int w = intrinsics.width, h = intrinsics.height;
  out.vertices.resize(w, h);
  out.normals.resize(w, h);
  out.depth.resize(w, h);
  out.intrinsics = intrinsics;
  out.world_from_cam = world_from_cam;
  const Rigid3f wc = world_from_cam.cast<float>();
  const Eigen::Matrix3f R = wc.rotation_matrix();
  const Eigen::Vector3f o = wc.translation();
  // Trilinear needs a full voxel of margin: keep rays inside the centres' hull.
  const float vs = volume.voxel_size();
  const Eigen::Vector3f lo = volume.origin() + Eigen::Vector3f::Constant(0.5f * vs);
  const Eigen::Vector3f hi = volume.origin() + volume.extent() - Eigen::Vector3f::Constant(0.5f * vs);
  const Eigen::Vector3f r_z = R.col(2);  // camera z in world, for the depth of each hit

  // 8x8 pixel tiles: neighbouring rays walk the same bricks, so a tile's samples hit cache.
  constexpr int kTile = 8;
  const int tiles_x = (w + kTile - 1) / kTile, tiles_y = (h + kTile - 1) / kTile;
  ParallelForDynamic(0, tiles_x * tiles_y, 8, [&](int tile) {
    const int x0 = (tile % tiles_x) * kTile, y0 = (tile / tiles_x) * kTile;
    for (int y = y0; y < std::min(y0 + kTile, h); ++y) {
      for (int x = x0; x < std::min(x0 + kTile, w); ++x) {
        const Eigen::Vector3f ray_cam =
            intrinsics.unproject(static_cast<float>(x), static_cast<float>(y), 1.0f);
        const float ray_len = ray_cam.norm();
        const Eigen::Vector3f d = R * (ray_cam / ray_len);
        float t0, t1;
        RayHit hit;
        bool ok = IntersectBox(o, d, lo, hi, t0, t1);
        if (ok) {
          // near/far are depths (z); convert to distances along this ray.
          t0 = std::max(t0, options.near_m * ray_len);
          t1 = std::min(t1, options.far_m * ray_len);
          if (start_hint != nullptr) {
            const float hint = (*start_hint)(x, y);
            if (hint > 0) t0 = std::max(t0, (hint - options.hint_margin_m) * ray_len);
            if (hint < 0) ok = false;  // nothing to look for along this ray
          }
          ok = ok && t0 < t1 &&
               MarchRay(volume, o, d, t0, t1, truncation_m, options.step_fraction,
                        options.nearest_fallback, !options.vertex_normals, hit);
        }
        if (ok) {
          out.vertices(x, y) = hit.point;
          out.normals(x, y) = hit.normal;
          out.depth(x, y) = (hit.point - o).dot(r_z);
        } else {
          out.vertices(x, y).setZero();
          out.normals(x, y).setZero();
          out.depth(x, y) = 0.0f;
        }
      }
    }
  });
  if (options.vertex_normals) VertexMapNormals(volume, o, out);
}

void ComputeRaycastHint(ImageView<const float> live_depth, ImageView<const float> previous_depth,
                        Image<float>& hint) {
  FF_CHECK(live_depth.width() == previous_depth.width() &&
               live_depth.height() == previous_depth.height(),
           "ComputeRaycastHint: size mismatch");
  hint.resize(live_depth.width(), live_depth.height());
  ParallelFor(0, live_depth.height(), [&](int y) {
    const float* a = live_depth.row(y);
    const float* b = previous_depth.row(y);
    float* h = hint.row(y);
    for (int x = 0; x < live_depth.width(); ++x) {
      const float la = a[x] > 0 ? a[x] : 1e30f, lb = b[x] > 0 ? b[x] : 1e30f;
      const float m = std::min(la, lb);
      h[x] = m < 1e29f ? m : -1.0f;
    }
  });
}

void ShadePhong(const ModelMaps& maps, Image<Rgb8>& out) {
  const int w = maps.depth.width(), h = maps.depth.height();
  out.resize(w, h);
  const Eigen::Vector3f eye = maps.world_from_cam.translation().cast<float>();
  ParallelFor(0, h, [&](int y) {
    for (int x = 0; x < w; ++x) {
      if (maps.depth(x, y) <= 0) {
        out(x, y) = Rgb8{0, 0, 0};
        continue;
      }
      const Eigen::Vector3f& p = maps.vertices(x, y);
      const Eigen::Vector3f& n = maps.normals(x, y);
      const Eigen::Vector3f l = (eye - p).normalized();  // light at the camera
      const float diffuse = std::max(0.0f, n.dot(l));
      const Eigen::Vector3f hvec = l;                   // viewer == light: half vector = l
      const float specular = std::pow(std::max(0.0f, n.dot(hvec)), 32.0f);
      const float c = std::min(1.0f, 0.15f + 0.7f * diffuse + 0.25f * specular);
      const auto g = static_cast<uint8_t>(c * 255.0f + 0.5f);
      out(x, y) = Rgb8{g, g, static_cast<uint8_t>(std::min(255.0f, g * 1.05f))};
    }
  });
}

void ShadeNormals(const ModelMaps& maps, Image<Rgb8>& out) {
  const int w = maps.depth.width(), h = maps.depth.height();
  out.resize(w, h);
  ParallelFor(0, h, [&](int y) {
    for (int x = 0; x < w; ++x) {
      if (maps.depth(x, y) <= 0) {
        out(x, y) = Rgb8{0, 0, 0};
        continue;
      }
      const Eigen::Vector3f c = (maps.normals(x, y) + Eigen::Vector3f::Ones()) * 127.5f;
      out(x, y) = Rgb8{static_cast<uint8_t>(c.x()), static_cast<uint8_t>(c.y()),
                       static_cast<uint8_t>(c.z())};
    }
  });
}

}  // namespace ff::fusion
