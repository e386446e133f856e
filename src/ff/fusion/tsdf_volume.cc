#include "ff/fusion/tsdf_volume.h"

#include <algorithm>
#include <cmath>

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff::fusion {

TsdfVolume::TsdfVolume(const Eigen::Vector3i& dims, float voxel_size_m,
                       const Eigen::Vector3f& origin_m)
    : dims_(dims), voxel_size_(voxel_size_m), origin_(origin_m) {
  for (int a = 0; a < 3; ++a)
    FF_CHECK(dims[a] >= kBlockSize && dims[a] <= 1024 && dims[a] % kBlockSize == 0,
             "TsdfVolume: each dimension must be a multiple of 8 in [8, 1024], got ", dims[a]);
  FF_CHECK(voxel_size_m > 0 && std::isfinite(voxel_size_m),
           "TsdfVolume: voxel size must be positive, got ", voxel_size_m);
  FF_CHECK(origin_m.allFinite(), "TsdfVolume: origin must be finite");
  block_dims_ = dims / kBlockSize;
  data_.resize(static_cast<std::size_t>(dims.x()) * dims.y() * dims.z());
  blocks_.resize(static_cast<std::size_t>(block_dims_.x()) * block_dims_.y() * block_dims_.z());
  Reset();
}

void TsdfVolume::Reset() {
  const uint32_t empty = PackVoxel(1.0f, 0);
  // Bricks are stored brick-row by brick-row along x: fill one x-row of bricks per task.
  const int rows = block_dims_.x();
  const std::size_t per_row = data_.size() / rows;
  ParallelFor(0, rows, [&](int bi) { std::fill_n(data_.data() + bi * per_row, per_row, empty); });
  std::fill(color_.begin(), color_.end(), 0u);
  std::fill(blocks_.begin(), blocks_.end(), uint8_t{0});
}

std::size_t TsdfVolume::NumOccupiedBlocks() const {
  return static_cast<std::size_t>(std::count(blocks_.begin(), blocks_.end(), uint8_t{1}));
}

bool TsdfVolume::Gradient(const Eigen::Vector3f& p_world, Eigen::Vector3f& gradient) const {
  const float h = voxel_size_;
  for (int a = 0; a < 3; ++a) {
    Eigen::Vector3f d = Eigen::Vector3f::Zero();
    d[a] = h;
    float f1, f0;
    if (!SampleTrilinear(p_world + d, f1) || !SampleTrilinear(p_world - d, f0)) return false;
    gradient[a] = f1 - f0;
  }
  return true;
}

}  // namespace ff::fusion
