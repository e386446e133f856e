// TsdfVolume: the dense truncated signed distance grid of KinectFusion (thesis 5.2.3).
//
// Voxel (i, j, k) has its centre at origin + (i + 0.5, j + 0.5, k + 0.5) * voxel_size in the
// world frame. Storage is in 8^3 bricks (2 KiB each, bricks z-fastest), and inside a brick
// z-fastest: the 8 voxels of a brick row along k are contiguous, which is one AVX2 lane set of
// the integration sweep along z (Listing 3), and a ray's neighbouring samples share a brick,
// so raycasting touches few cache lines. Each voxel packs an int16
// TSDF in [-1, 1] (scaled by 32767) and a uint16 weight into 32 bits; weight 0 = never seen.
// Sign convention: positive in front of the surface (free space), negative behind it.
//
// A coarse occupancy grid of 8^3-voxel blocks records which blocks ever held a near-surface
// voxel, so raycasts jump across empty space in block-sized steps.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "ff/core/image.h"

namespace ff::fusion {

/// Packs / unpacks one voxel (int16 tsdf scaled by kTsdfScale, uint16 weight).
constexpr float kTsdfScale = 32767.0f;
inline uint32_t PackVoxel(float tsdf, uint32_t weight) {
  const int32_t t = static_cast<int32_t>(std::nearbyint(tsdf * kTsdfScale));
  return (static_cast<uint32_t>(t) & 0xffffu) | (weight << 16);
}
inline float VoxelTsdf(uint32_t v) { return static_cast<int16_t>(v & 0xffffu) / kTsdfScale; }
inline uint32_t VoxelWeight(uint32_t v) { return v >> 16; }

class TsdfVolume {
 public:
  static constexpr int kBlockShift = 3;  // 8^3 voxels per occupancy block
  static constexpr int kBlockSize = 1 << kBlockShift;

  TsdfVolume() = default;
  /// dims: voxels per axis (each a multiple of 8, 8..1024); voxel_size_m > 0; origin_m: world
  /// position of the grid's corner (voxel (0,0,0)'s minimum corner).
  TsdfVolume(const Eigen::Vector3i& dims, float voxel_size_m, const Eigen::Vector3f& origin_m);

  /// Every voxel back to "never seen" (tsdf 1, weight 0).
  void Reset();

  const Eigen::Vector3i& dims() const { return dims_; }
  float voxel_size() const { return voxel_size_; }
  const Eigen::Vector3f& origin() const { return origin_; }
  Eigen::Vector3f extent() const { return dims_.cast<float>() * voxel_size_; }
  std::size_t num_voxels() const { return data_.size(); }
  std::size_t bytes() const {
    return (data_.size() + color_.size()) * sizeof(uint32_t) + blocks_.size();
  }

  /// Optional per-voxel colour (r, g, b, weight as 8 bits each, same indexing as the TSDF),
  /// allocated on first use; empty until EnableColor().
  void EnableColor() {
    if (color_.empty()) color_.assign(data_.size(), 0u);
  }
  bool has_color() const { return !color_.empty(); }
  uint32_t* color_data() { return color_.data(); }
  const uint32_t* color_data() const { return color_.data(); }
  /// Colour of the voxel nearest to a world point; false when none was fused there.
  bool NearestColor(const Eigen::Vector3f& p_world, Rgb8& rgb) const {
    if (color_.empty()) return false;
    const Eigen::Vector3f g = (p_world - origin_) / voxel_size_;
    const int i = static_cast<int>(g.x()), j = static_cast<int>(g.y()), k = static_cast<int>(g.z());
    if (g.minCoeff() < 0 || i >= dims_.x() || j >= dims_.y() || k >= dims_.z()) return false;
    const uint32_t c = color_[Index(i, j, k)];
    if ((c >> 24) == 0) return false;
    rgb = Rgb8{static_cast<uint8_t>(c & 0xff), static_cast<uint8_t>((c >> 8) & 0xff),
               static_cast<uint8_t>((c >> 16) & 0xff)};
    return true;
  }

  std::size_t Index(int i, int j, int k) const {
    const std::size_t brick = BlockIndex(i >> kBlockShift, j >> kBlockShift, k >> kBlockShift);
    return (brick << (3 * kBlockShift)) +
           static_cast<std::size_t>((((i & 7) << kBlockShift) | (j & 7)) << kBlockShift | (k & 7));
  }
  static constexpr int kBrickVoxels = kBlockSize * kBlockSize * kBlockSize;
  uint32_t* data() { return data_.data(); }
  const uint32_t* data() const { return data_.data(); }
  uint32_t at(int i, int j, int k) const { return data_[Index(i, j, k)]; }
  uint32_t& at(int i, int j, int k) { return data_[Index(i, j, k)]; }

  /// World position of voxel centre (i, j, k).
  Eigen::Vector3f VoxelCenter(int i, int j, int k) const {
    return origin_ + (Eigen::Vector3f(i, j, k) + Eigen::Vector3f::Constant(0.5f)) * voxel_size_;
  }

  // Occupancy blocks.
  const Eigen::Vector3i& block_dims() const { return block_dims_; }
  std::size_t BlockIndex(int bi, int bj, int bk) const {
    return (static_cast<std::size_t>(bi) * block_dims_.y() + bj) * block_dims_.z() + bk;
  }
  bool block_occupied(int bi, int bj, int bk) const { return blocks_[BlockIndex(bi, bj, bk)] != 0; }
  /// The occupancy bytes of the blocks that voxel column (i, j) passes through (index k >> 3).
  uint8_t* block_column(int i, int j) {
    return blocks_.data() + BlockIndex(i >> kBlockShift, j >> kBlockShift, 0);
  }
  std::size_t NumOccupiedBlocks() const;

  /// Trilinear TSDF at a world point. Returns false when any of the 8 voxels around it is
  /// outside the grid or unobserved (weight 0); `tsdf` is then unspecified.
  bool SampleTrilinear(const Eigen::Vector3f& p_world, float& tsdf) const {
    return SampleTrilinearGrid((p_world - origin_) / voxel_size_ - Eigen::Vector3f::Constant(0.5f),
                               tsdf);
  }
  /// The same at grid coordinates `g` with voxel centres at integers (g = (p - origin) / voxel
  /// - 0.5): the raycaster's inner loop, kept inline.
  bool SampleTrilinearGrid(const Eigen::Vector3f& g, float& tsdf) const {
    const int i = static_cast<int>(std::floor(g.x()));
    const int j = static_cast<int>(std::floor(g.y()));
    const int k = static_cast<int>(std::floor(g.z()));
    if (i < 0 || j < 0 || k < 0 || i + 1 >= dims_.x() || j + 1 >= dims_.y() || k + 1 >= dims_.z())
      return false;
    const float fx = g.x() - i, fy = g.y() - j, fz = g.z() - k;
    // Offsets to the +1 neighbour along each axis: inside the brick, or into the next brick.
    const std::ptrdiff_t bz = kBrickVoxels, by = bz * block_dims_.z(), bx = by * block_dims_.y();
    const std::ptrdiff_t dk = (k & 7) != 7 ? 1 : bz - 7;
    const std::ptrdiff_t dj = (j & 7) != 7 ? 8 : by - 7 * 8;
    const std::ptrdiff_t di = (i & 7) != 7 ? 64 : bx - 7 * 64;
    const uint32_t* p = data_.data() + Index(i, j, k);
    const uint32_t v000 = p[0], v001 = p[dk], v010 = p[dj], v011 = p[dj + dk];
    const uint32_t v100 = p[di], v101 = p[di + dk], v110 = p[di + dj], v111 = p[di + dj + dk];
    // Any unobserved corner (weight 0, the upper 16 bits) makes the sample invalid.
    if (((v000 >> 16) == 0) | ((v001 >> 16) == 0) | ((v010 >> 16) == 0) | ((v011 >> 16) == 0) |
        ((v100 >> 16) == 0) | ((v101 >> 16) == 0) | ((v110 >> 16) == 0) | ((v111 >> 16) == 0))
      return false;
    tsdf = TrilinearOfRaw(v000, v001, v010, v011, v100, v101, v110, v111, fx, fy, fz);
    return true;
  }
  /// Trilinear interpolation of eight packed voxels (corner (x, y, z) = vXYZ) at fractions
  /// (fx, fy, fz), as a TSDF value: the interpolation runs on the raw int16 values and is
  /// scaled once (one division instead of eight; equal to interpolating VoxelTsdf() values up to
  /// float rounding).
  static float TrilinearOfRaw(uint32_t v000, uint32_t v001, uint32_t v010, uint32_t v011,
                              uint32_t v100, uint32_t v101, uint32_t v110, uint32_t v111, float fx,
                              float fy, float fz) {
    const auto raw = [](uint32_t v) { return static_cast<float>(static_cast<int16_t>(v & 0xffffu)); };
    const float c00 = raw(v000) + fz * (raw(v001) - raw(v000));
    const float c01 = raw(v010) + fz * (raw(v011) - raw(v010));
    const float c10 = raw(v100) + fz * (raw(v101) - raw(v100));
    const float c11 = raw(v110) + fz * (raw(v111) - raw(v110));
    const float c0 = c00 + fy * (c01 - c00);
    const float c1 = c10 + fy * (c11 - c10);
    return (c0 + fx * (c1 - c0)) / kTsdfScale;
  }
  /// TSDF gradient (central differences of trilinear samples), world frame, not normalised.
  bool Gradient(const Eigen::Vector3f& p_world, Eigen::Vector3f& gradient) const;

 private:
  Eigen::Vector3i dims_ = Eigen::Vector3i::Zero();
  Eigen::Vector3i block_dims_ = Eigen::Vector3i::Zero();
  float voxel_size_ = 0;
  Eigen::Vector3f origin_ = Eigen::Vector3f::Zero();
  std::vector<uint32_t> data_;
  std::vector<uint32_t> color_;  // empty unless colour is fused
  std::vector<uint8_t> blocks_;
};

}  // namespace ff::fusion
