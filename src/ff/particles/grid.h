// Uniform grid neighbour search of the particle simulation (thesis 5.2.4, after Grand 2007 and
// Harada 2007): space is cut into cubic cells one particle diameter wide, so every particle
// that can touch a given one lies in the 3^3 cells around its own. A particle set is binned by
// sorting it on cell id (LSD radix sort, no allocation once sized); occupancy bits with a
// rank per 64-bit word and the first slot of each occupied cell then answer "who is in this
// cell" in O(1).
//
// Cell ids run z-fastest, so the three cells (i, j, k-1..k+1) are consecutive ids and their
// particles one contiguous run of the sorted order: a 27-cell query is at most 9 runs, each a
// loop over contiguous structure-of-arrays floats that the compiler vectorises.
// Units: metres.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace ff::particles {

/// The cells: an axis-aligned box [lo, lo + dims * cell_m) cut into dims cubes of cell_m.
struct GridGeometry {
  Eigen::Vector3f lo = Eigen::Vector3f::Zero();  // world corner of cell (0, 0, 0)
  float cell_m = 0;                              // cell edge
  float inv_cell = 0;                            // 1 / cell_m
  Eigen::Vector3i dims = Eigen::Vector3i::Zero();

  /// Cells covering [lo, hi] with edge cell_m. Throws ff::Error on an empty box, a
  /// non-positive cell or more than 2^24 cells.
  static GridGeometry Make(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, float cell_m);

  uint32_t num_cells() const {
    return static_cast<uint32_t>(dims.x()) * static_cast<uint32_t>(dims.y()) *
           static_cast<uint32_t>(dims.z());
  }
  /// Cell coordinates of a point, clamped into the grid (points outside land in border cells).
  void CellCoords(float x, float y, float z, int& i, int& j, int& k) const {
    i = std::clamp(static_cast<int>((x - lo.x()) * inv_cell), 0, dims.x() - 1);
    j = std::clamp(static_cast<int>((y - lo.y()) * inv_cell), 0, dims.y() - 1);
    k = std::clamp(static_cast<int>((z - lo.z()) * inv_cell), 0, dims.z() - 1);
  }
  uint32_t CellId(int i, int j, int k) const {
    return (static_cast<uint32_t>(i) * dims.y() + static_cast<uint32_t>(j)) * dims.z() +
           static_cast<uint32_t>(k);
  }
  uint32_t CellOf(float x, float y, float z) const {
    int i, j, k;
    CellCoords(x, y, z, i, j, k);
    return CellId(i, j, k);
  }
};

/// Stable LSD radix sort of n (key, value) pairs by key, 11-bit digits; only the low
/// `key_bits` bits are looked at. The scratch vectors grow to n once and are then reused.
/// From kParallelSortMin pairs on, each pass runs in parts on all cores (the same result).
constexpr int kParallelSortMin = 16384;
void RadixSortPairs(uint32_t* keys, uint32_t* values, int n, int key_bits,
                    std::vector<uint32_t>& key_scratch, std::vector<uint32_t>& value_scratch);

/// One particle set binned into the grid: sorted order plus the occupied cells and their slots.
class CellTable {
 public:
  /// Sizes the per-cell table for `geometry` (all cells empty). Allocates; call once.
  void Reset(const GridGeometry& geometry);
  /// Makes room for n particles so that Build(…, n) does not allocate.
  void Reserve(int n);

  /// Bins n particles with the given cell ids (each < num_cells): afterwards order()[s] is the
  /// input index of sorted slot s, and the cells list their slots. Only the cells the previous
  /// build used are cleared, so a build costs O(n), not O(cells).
  void Build(const uint32_t* cell_ids, int n);

  int size() const { return n_; }
  const uint32_t* order() const { return order_.data(); }
  const uint32_t* sorted_cells() const { return keys_.data(); }
  const GridGeometry& geometry() const { return geometry_; }

  /// Sorted slots [b, e) of the particles in the `count` (1 to 3) consecutive cells from
  /// `first`; b >= e when they are all empty. The occupancy bits (one per cell) say which
  /// cells hold particles; a cell's first slot is found by its rank among the occupied cells
  /// (a popcount prefix per 64-bit word) in a compact array of the occupied cells' first slots,
  /// and consecutive cells hold consecutive slots, so the next occupied cell's first slot ends
  /// the run. Bits, ranks and first slots are small enough to stay in cache (for the room's
  /// 512,000 cells: 64 KB + 32 KB + 4 bytes per occupied cell, where a [begin, end) per cell
  /// took 4 MB).
  void Range(uint32_t first, int count, uint32_t& b, uint32_t& e) const {
    const uint32_t word = first >> 6, bit = first & 63;
    uint64_t bits = occupied_[word] >> bit;
    if (bit > 61) bits |= occupied_[word + 1] << (64 - bit);  // the cells straddle two words
    bits &= (uint64_t{1} << count) - 1;
    if (bits == 0) {
      b = UINT32_MAX;
      e = 0;
      return;
    }
    b = starts_[Rank(first + static_cast<uint32_t>(__builtin_ctzll(bits)))];
    e = starts_[Rank(first + 63 - static_cast<uint32_t>(__builtin_clzll(bits))) + 1];
  }

 private:
  // How many occupied cells precede cell c.
  uint32_t Rank(uint32_t c) const {
    const uint32_t word = c >> 6, bit = c & 63;
    return rank_[word] +
           static_cast<uint32_t>(__builtin_popcountll(occupied_[word] & ((uint64_t{1} << bit) - 1)));
  }
  GridGeometry geometry_;
  int key_bits_ = 1;
  int n_ = 0;
  std::vector<uint64_t> occupied_;  // one bit per cell (and a spare word): the cell holds particles
  std::vector<uint32_t> rank_;      // per word of occupied_: occupied cells in the words before
  std::vector<uint32_t> starts_;    // first slot of each occupied cell in cell order, then n
  std::vector<uint32_t> keys_, order_, key_scratch_, order_scratch_;
};

/// Calls run(b, e) for every non-empty run of sorted slots of `table` in the 27 cells around
/// the cell of (x, y, z): at most 9 runs, each covering up to 3 cells along z.
template <typename Run>
inline void ForEachNeighbourRun(const CellTable& table, float x, float y, float z, Run&& run) {
  const GridGeometry& g = table.geometry();
  int i, j, k;
  g.CellCoords(x, y, z, i, j, k);
  const int k0 = std::max(k - 1, 0), k1 = std::min(k + 1, g.dims.z() - 1);
  const int i0 = std::max(i - 1, 0), i1 = std::min(i + 1, g.dims.x() - 1);
  const int j0 = std::max(j - 1, 0), j1 = std::min(j + 1, g.dims.y() - 1);
  for (int ii = i0; ii <= i1; ++ii)
    for (int jj = j0; jj <= j1; ++jj) {
      uint32_t b, e;
      table.Range(g.CellId(ii, jj, k0), k1 - k0 + 1, b, e);
      if (b < e) run(b, e);
    }
}

/// The non-empty runs of ForEachNeighbourRun around cell (i, j, k), in the same order, kept so
/// that particles sharing a cell (consecutive in a cell-sorted set) look the table up once.
struct NeighbourRuns {
  int count = 0;
  uint32_t begin[9], end[9];
  void Gather(const CellTable& table, int i, int j, int k) {
    const GridGeometry& g = table.geometry();
    const int k0 = std::max(k - 1, 0), k1 = std::min(k + 1, g.dims.z() - 1);
    const int i0 = std::max(i - 1, 0), i1 = std::min(i + 1, g.dims.x() - 1);
    const int j0 = std::max(j - 1, 0), j1 = std::min(j + 1, g.dims.y() - 1);
    count = 0;
    for (int ii = i0; ii <= i1; ++ii)
      for (int jj = j0; jj <= j1; ++jj) {
        uint32_t b, e;
        table.Range(g.CellId(ii, jj, k0), k1 - k0 + 1, b, e);
        begin[count] = b;
        end[count] = e;
        count += b < e;
      }
  }
};

}  // namespace ff::particles
