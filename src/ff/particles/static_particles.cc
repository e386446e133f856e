#include "ff/particles/static_particles.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff::particles {

using fusion::TsdfVolume;

void StaticExtractOptions::Check() const {
  FF_CHECK(max_distance_voxels >= 0.5f && std::isfinite(max_distance_voxels),
           "StaticExtractOptions.max_distance_voxels must be >= 0.5, got ", max_distance_voxels);
  FF_CHECK(min_weight >= 1 && min_weight <= 65535,
           "StaticExtractOptions.min_weight must be in [1, 65535], got ", min_weight);
}

namespace {

// Which of a brick's 512 voxels are surface voxels, one bit each (bit l = local index l).
struct BrickMask {
  std::array<uint64_t, 8> bits{};
  uint32_t count = 0;
};

void CheckInputs(const TsdfVolume& volume, float truncation_m, const StaticExtractOptions& options) {
  options.Check();
  FF_CHECK(volume.num_voxels() > 0, "ExtractStaticParticles: the volume is empty (not allocated)");
  FF_CHECK(truncation_m > 0 && std::isfinite(truncation_m),
           "ExtractStaticParticles: truncation must be positive, got ", truncation_m);
  FF_CHECK(options.max_distance_voxels * volume.voxel_size() < truncation_m,
           "StaticExtractOptions.max_distance_voxels (", options.max_distance_voxels, " voxels = ",
           options.max_distance_voxels * volume.voxel_size(), " m) must be below the truncation (",
           truncation_m, " m): the TSDF is clamped beyond it");
}

// Surface voxels of brick (bi, bj, bk): observed (weight >= min_weight), |int16 tsdf| within
// max_abs, and next to a zero crossing along some axis while being the nearer of the pair to
// the surface (|t| <= |t_neighbour|, so a plane midway between two centres keeps both). The
// crossing test, not the band alone, picks the one-voxel shell: the projective TSDF
// overestimates the distance to oblique surfaces, so a pure |tsdf| band would be patchy.
BrickMask MaskBrick(const TsdfVolume& volume, int bi, int bj, int bk, int32_t max_abs,
                    uint32_t min_weight) {
  BrickMask m;
  const uint32_t* p = volume.data() + volume.BlockIndex(bi, bj, bk) * TsdfVolume::kBrickVoxels;
  const Eigen::Vector3i& dims = volume.dims();
  for (int l = 0; l < TsdfVolume::kBrickVoxels; ++l) {
    const uint32_t v = p[l];
    const int32_t t = static_cast<int16_t>(v & 0xffffu);
    if ((v >> 16) < min_weight || std::abs(t) > max_abs) continue;
    const int li = l >> 6, lj = (l >> 3) & 7, lk = l & 7;
    const int i = bi * 8 + li, j = bj * 8 + lj, k = bk * 8 + lk;
    const int local[3] = {li, lj, lk};
    const int global[3] = {i, j, k};
    const int offset[3] = {64, 8, 1};
    bool keep = false;
    for (int a = 0; a < 3 && !keep; ++a)
      for (int s = -1; s <= 1 && !keep; s += 2) {
        const int g = global[a] + s;
        if (g < 0 || g >= dims[a]) continue;
        uint32_t nv;
        if (local[a] + s >= 0 && local[a] + s < 8) {
          nv = p[l + s * offset[a]];
        } else {
          int c[3] = {i, j, k};
          c[a] = g;
          nv = volume.at(c[0], c[1], c[2]);
        }
        const int32_t tn = static_cast<int16_t>(nv & 0xffffu);
        keep = (nv >> 16) >= min_weight && ((t > 0) != (tn > 0)) && std::abs(t) <= std::abs(tn);
      }
    if (keep) {
      m.bits[l >> 6] |= uint64_t{1} << (l & 63);
      ++m.count;
    }
  }
  return m;
}

// Appends the surface voxels of `bricks` to `out` (two parallel passes: mask and count per
// brick, then write at the prefix-summed offsets; deterministic order).
void AppendBricks(const TsdfVolume& volume, float truncation_m, const StaticExtractOptions& options,
                  const std::vector<uint32_t>& bricks, StaticParticles& out) {
  const int n = static_cast<int>(bricks.size());
  std::vector<BrickMask> masks(n);
  const float band_tsdf = options.max_distance_voxels * volume.voxel_size() / truncation_m;
  const int32_t max_abs = static_cast<int32_t>(std::ceil(band_tsdf * fusion::kTsdfScale));
  const uint32_t min_weight = static_cast<uint32_t>(options.min_weight);
  const Eigen::Vector3i& bd = volume.block_dims();
  ParallelForDynamic(0, n, 16, [&](int b) {
    const uint32_t brick = bricks[b];
    masks[b] = MaskBrick(volume, static_cast<int>(brick / (static_cast<uint32_t>(bd.z()) * bd.y())),
                         static_cast<int>((brick / bd.z()) % bd.y()), static_cast<int>(brick % bd.z()),
                         max_abs, min_weight);
  });
  std::vector<std::size_t> offset(n + 1);
  offset[0] = out.positions.size();
  for (int b = 0; b < n; ++b) offset[b + 1] = offset[b] + masks[b].count;
  const std::size_t total = offset[n];
  out.positions.resize(total);
  out.blocks.resize(total);
  if (options.normals) out.normals.resize(total);
  ParallelForDynamic(0, n, 16, [&](int b) {
    const uint32_t brick = bricks[b];
    const int bk = static_cast<int>(brick % bd.z());
    const int bj = static_cast<int>((brick / bd.z()) % bd.y());
    const int bi = static_cast<int>(brick / (static_cast<uint32_t>(bd.z()) * bd.y()));
    std::size_t o = offset[b];
    for (int w = 0; w < 8; ++w) {
      uint64_t word = masks[b].bits[w];
      while (word) {
        const int l = 64 * w + __builtin_ctzll(word);
        word &= word - 1;
        const int i = bi * 8 + (l >> 6), j = bj * 8 + ((l >> 3) & 7), k = bk * 8 + (l & 7);
        const Eigen::Vector3f p = volume.VoxelCenter(i, j, k);
        out.positions[o] = p;
        out.blocks[o] = brick;
        if (options.normals) {
          Eigen::Vector3f g;
          const bool ok = volume.Gradient(p, g) && g.squaredNorm() > 1e-20f;
          out.normals[o] = ok ? Eigen::Vector3f(g.normalized()) : Eigen::Vector3f::Zero();
        }
        ++o;
      }
    }
  });
}

}  // namespace

void ExtractStaticParticles(const TsdfVolume& volume, float truncation_m,
                            const StaticExtractOptions& options, StaticParticles& out) {
  CheckInputs(volume, truncation_m, options);
  const Eigen::Vector3i& bd = volume.block_dims();
  std::vector<uint32_t> bricks;
  for (int bi = 0; bi < bd.x(); ++bi)
    for (int bj = 0; bj < bd.y(); ++bj)
      for (int bk = 0; bk < bd.z(); ++bk)
        if (volume.block_occupied(bi, bj, bk))
          bricks.push_back(static_cast<uint32_t>(volume.BlockIndex(bi, bj, bk)));
  out.positions.clear();
  out.normals.clear();
  out.blocks.clear();
  AppendBricks(volume, truncation_m, options, bricks, out);
}

void UpdateStaticParticles(const TsdfVolume& volume, float truncation_m,
                           const StaticExtractOptions& options,
                           const std::vector<uint32_t>& block_indices, StaticParticles& particles) {
  CheckInputs(volume, truncation_m, options);
  const Eigen::Vector3i& bd = volume.block_dims();
  const std::size_t num_blocks = static_cast<std::size_t>(bd.x()) * bd.y() * bd.z();
  const std::size_t n = particles.positions.size();
  FF_CHECK(particles.blocks.size() == n,
           "UpdateStaticParticles: particles.blocks must hold one brick per position");
  FF_CHECK(particles.normals.empty() == !options.normals || n == 0,
           "UpdateStaticParticles: particles were extracted ",
           particles.normals.empty() ? "without" : "with", " normals, options say otherwise");
  std::vector<uint8_t> listed(num_blocks, 0);
  std::vector<uint32_t> redo;
  for (uint32_t b : block_indices) {
    FF_CHECK(b < num_blocks, "UpdateStaticParticles: brick index ", b, " out of range (",
             num_blocks, " bricks)");
    if (!listed[b]) {
      listed[b] = 1;
      const int bk = static_cast<int>(b % bd.z());
      const int bj = static_cast<int>((b / bd.z()) % bd.y());
      const int bi = static_cast<int>(b / (static_cast<uint32_t>(bd.z()) * bd.y()));
      if (volume.block_occupied(bi, bj, bk)) redo.push_back(b);
    }
  }
  // Compact away the listed bricks' points, keeping the others' order.
  std::size_t w = 0;
  for (std::size_t r = 0; r < n; ++r) {
    if (listed[particles.blocks[r]]) continue;
    particles.positions[w] = particles.positions[r];
    particles.blocks[w] = particles.blocks[r];
    if (options.normals) particles.normals[w] = particles.normals[r];
    ++w;
  }
  particles.positions.resize(w);
  particles.blocks.resize(w);
  if (options.normals) particles.normals.resize(w);
  AppendBricks(volume, truncation_m, options, redo, particles);
}

}  // namespace ff::particles
