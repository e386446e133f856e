#include "ff/particles/grid.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <omp.h>

#include "ff/core/error.h"

namespace ff::particles {

GridGeometry GridGeometry::Make(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, float cell_m) {
  FF_CHECK(lo.allFinite() && hi.allFinite(), "particle grid: bounds must be finite");
  FF_CHECK((hi - lo).minCoeff() > 0, "particle grid: bounds max must exceed bounds min on every axis");
  FF_CHECK(cell_m > 0 && std::isfinite(cell_m), "particle grid: cell size must be positive, got ",
           cell_m);
  GridGeometry g;
  g.lo = lo;
  g.cell_m = cell_m;
  g.inv_cell = 1.0f / cell_m;
  double cells = 1;
  for (int a = 0; a < 3; ++a) {
    const double n = std::ceil((hi[a] - lo[a]) / static_cast<double>(cell_m));
    FF_CHECK(n <= (1 << 24), "particle grid: too many cells along axis ", a);
    g.dims[a] = std::max(1, static_cast<int>(n));
    cells *= g.dims[a];
  }
  FF_CHECK(cells <= static_cast<double>(1 << 24), "particle grid: ", cells,
           " cells (bounds / particle diameter) exceed 2^24; enlarge the radius or shrink the bounds");
  return g;
}

void RadixSortPairs(uint32_t* keys, uint32_t* values, int n, int key_bits,
                    std::vector<uint32_t>& key_scratch, std::vector<uint32_t>& value_scratch) {
  if (n <= 1) return;
  constexpr int kDigitBits = 11;
  constexpr uint32_t kBuckets = 1u << kDigitBits;
  if (key_scratch.size() < static_cast<std::size_t>(n)) key_scratch.resize(n);
  if (value_scratch.size() < static_cast<std::size_t>(n)) value_scratch.resize(n);
  uint32_t* src_k = keys;
  uint32_t* src_v = values;
  uint32_t* dst_k = key_scratch.data();
  uint32_t* dst_v = value_scratch.data();
  // Large sets: each pass in parts of the input on all cores (a histogram per part, the
  // offsets of bucket b in part p after those of every earlier bucket and of bucket b in the
  // earlier parts, so the result is the serial stable sort's).
  constexpr int kMaxParts = 8;
  const int parts = n >= kParallelSortMin ? std::min(kMaxParts, omp_get_max_threads()) : 1;
  if (parts > 1) {
    uint32_t counts[kMaxParts][kBuckets];
    for (int shift = 0; shift < key_bits; shift += kDigitBits) {
#pragma omp parallel num_threads(parts)
      {
#pragma omp for schedule(static)
        for (int p = 0; p < parts; ++p) {
          uint32_t* count = counts[p];
          std::fill_n(count, kBuckets, 0u);
          const int lo = static_cast<int>(static_cast<int64_t>(n) * p / parts);
          const int hi = static_cast<int>(static_cast<int64_t>(n) * (p + 1) / parts);
          for (int i = lo; i < hi; ++i) ++count[(src_k[i] >> shift) & (kBuckets - 1)];
        }
#pragma omp single
        {
          uint32_t sum = 0;
          for (uint32_t b = 0; b < kBuckets; ++b)
            for (int p = 0; p < parts; ++p) {
              const uint32_t c = counts[p][b];
              counts[p][b] = sum;
              sum += c;
            }
        }
#pragma omp for schedule(static)
        for (int p = 0; p < parts; ++p) {
          uint32_t* count = counts[p];
          const int lo = static_cast<int>(static_cast<int64_t>(n) * p / parts);
          const int hi = static_cast<int>(static_cast<int64_t>(n) * (p + 1) / parts);
          for (int i = lo; i < hi; ++i) {
            const uint32_t slot = count[(src_k[i] >> shift) & (kBuckets - 1)]++;
            dst_k[slot] = src_k[i];
            dst_v[slot] = src_v[i];
          }
        }
      }
      std::swap(src_k, dst_k);
      std::swap(src_v, dst_v);
    }
    if (src_k != keys) {
      std::copy_n(src_k, n, keys);
      std::copy_n(src_v, n, values);
    }
    return;
  }
  uint32_t count[kBuckets];
  for (int shift = 0; shift < key_bits; shift += kDigitBits) {
    std::fill_n(count, kBuckets, 0u);
    for (int i = 0; i < n; ++i) ++count[(src_k[i] >> shift) & (kBuckets - 1)];
    uint32_t sum = 0;
    for (uint32_t b = 0; b < kBuckets; ++b) {
      const uint32_t c = count[b];
      count[b] = sum;
      sum += c;
    }
    for (int i = 0; i < n; ++i) {
      const uint32_t slot = count[(src_k[i] >> shift) & (kBuckets - 1)]++;
      dst_k[slot] = src_k[i];
      dst_v[slot] = src_v[i];
    }
    std::swap(src_k, dst_k);
    std::swap(src_v, dst_v);
  }
  if (src_k != keys) {  // an odd number of passes left the result in the scratch buffers
    std::copy_n(src_k, n, keys);
    std::copy_n(src_v, n, values);
  }
}

void CellTable::Reset(const GridGeometry& geometry) {
  geometry_ = geometry;
  const uint32_t cells = geometry.num_cells();
  key_bits_ = 1;
  while (key_bits_ < 32 && (1u << key_bits_) < cells) ++key_bits_;
  occupied_.assign(cells / 64 + 2, 0);
  rank_.assign(occupied_.size(), 0);
  starts_.assign(1, 0);
  n_ = 0;
}

void CellTable::Reserve(int n) {
  const std::size_t m = static_cast<std::size_t>(std::max(n, 0));
  keys_.reserve(m);
  starts_.reserve(m + 1);
  order_.reserve(m);
  key_scratch_.reserve(m);
  order_scratch_.reserve(m);
}

void CellTable::Build(const uint32_t* cell_ids, int n) {
  // Empty the cells the previous build filled (their ids are still in keys_; the whole bit
  // array when that is fewer writes).
  const int filled = static_cast<int>(starts_.size()) - 1;  // occupied cells of that build
  if (static_cast<std::size_t>(std::max(filled, 0)) * 8 > occupied_.size()) {
    std::fill(occupied_.begin(), occupied_.end(), uint64_t{0});
  } else {
    for (int c = 0; c < filled; ++c) occupied_[keys_[starts_[c]] >> 6] = 0;
  }
  n_ = std::max(n, 0);
  keys_.resize(n_);
  order_.resize(n_);
  std::copy_n(cell_ids, n_, keys_.data());
  std::iota(order_.begin(), order_.end(), 0u);
  RadixSortPairs(keys_.data(), order_.data(), n_, key_bits_, key_scratch_, order_scratch_);
  // The first slot of each occupied cell (written at every slot, kept where the cell starts),
  // then the cells' bits.
  starts_.resize(static_cast<std::size_t>(n_) + 1);
  const uint32_t* key = keys_.data();
  uint32_t* start = starts_.data();
  uint32_t cells = 0;
  for (int s = 0; s < n_; ++s) {
    start[cells] = static_cast<uint32_t>(s);
    cells += (s == 0) | (key[s] != key[s > 0 ? s - 1 : 0]);
  }
  for (uint32_t c = 0; c < cells; ++c) {
    const uint32_t k = key[start[c]];
    occupied_[k >> 6] |= uint64_t{1} << (k & 63);
  }
  starts_.resize(cells + 1);
  starts_[cells] = static_cast<uint32_t>(n_);
  uint32_t rank = 0;
  for (std::size_t w = 0; w < occupied_.size(); ++w) {
    rank_[w] = rank;
    rank += static_cast<uint32_t>(__builtin_popcountll(occupied_[w]));
  }
}

}  // namespace ff::particles
