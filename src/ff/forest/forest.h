// Random decision forests on 1-D contour features (thesis 3.4.1, 3.5).
//
// A signal is a closed contour as a sequence of 3D points X(s) (metres), resampled so that a unit
// step in s is a fixed step of arc length: the offsets below are then scale invariant. A split
// node tests  f(s, u1, u2, p) = [X(s + u1) - X(s + u2)]_p < T   (Eq. 3.4), p one of x, y, z
// (indices wrap around the closed contour). Training samples candidate (u1, u2, p, T) uniformly
// per node and keeps the one with the largest information gain
//   G = H(C) - sum_{s in {L, R}} |C_s| / |C| H(C_s)   (Eq. 3.5, Shannon entropy of the labels).
// Each sample carries two labels: `a` (e.g. the hand shape) and `b` (e.g. the fingertip); nodes
// above depth `switch_depth` (m) choose their split on label a, deeper ones on label b, so each
// subtree from depth m is conditioned on the shape distribution at its root (3.4.1). Leaves keep
// both histograms; prediction averages them over the trees.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

namespace ff::forest {

using Signal = std::vector<Eigen::Vector3f>;

/// [X(s + u1) - X(s + u2)]_axis on a closed signal (Eq. 3.4).
inline float ContourFeature(const Signal& X, int s, int u1, int u2, int axis) {
  const int n = static_cast<int>(X.size());
  const int i = ((s + u1) % n + n) % n, j = ((s + u2) % n + n) % n;
  return X[i][axis] - X[j][axis];
}

/// Resamples a closed polyline to points `step_m` apart along its arc length.
Signal ResampleClosed(const std::vector<Eigen::Vector3f>& points, float step_m);
/// The same into `out` (its storage is reused); `segment`, when given, gets for each output
/// point the index of the input point that starts the segment it lies on.
void ResampleClosed(const std::vector<Eigen::Vector3f>& points, float step_m, Signal& out,
                    std::vector<int>* segment = nullptr);

struct Sample {
  int signal = 0;  // index into the signals
  int s = 0;       // position on it
  int a = 0;       // label a in [0, num_a)
  int b = 0;       // label b in [0, num_b)
};

struct ForestOptions {
  int trees = 3;                // trees in the forest
  int max_depth = 14;           // deepest split level
  int switch_depth = 7;         // m: depth from which splits are chosen on label b (3.4.1)
  int candidates = 300;         // (u1, u2, axis) candidates per node
  int thresholds = 8;           // thresholds tried per candidate
  int max_offset = 64;          // |u1|, |u2| <= max_offset, in samples
  int min_samples = 10;         // a node with fewer samples becomes a leaf
  int max_node_samples = 4000;  // samples used to score a node's candidates (subsampled)
  float bagging = 0.7f;         // fraction of the samples each tree sees
  int num_a = 2, num_b = 2;     // label counts
  uint64_t seed = 1;
  void Check() const;
};

struct Node {
  int u1 = 0, u2 = 0, axis = 0;
  float threshold = 0;
  int left = -1, right = -1;          // children; -1 = leaf
  std::vector<float> hist_a, hist_b;  // leaves: normalised label histograms
  bool leaf() const { return left < 0; }
};

struct Tree {
  std::vector<Node> nodes;  // nodes[0] is the root
};

/// A signal laid out for Forest::Predict's fast path (PadSignal): x, y, z of each point
/// interleaved, with `pad` points wrapped around the closed contour before the first and after
/// the last one, so a feature is one subtraction without index wrapping.
struct PaddedSignal {
  std::vector<float> xyz;  // 3 * (n + 2 * pad) floats
  int n = 0, pad = 0;
  const float* point(int s) const { return xyz.data() + 3 * (s + pad); }
};

class Forest {
 public:
  /// Trains on `samples` over `signals`. Throws ff::Error on bad options or labels.
  void Train(const std::vector<Signal>& signals, const std::vector<Sample>& samples,
             const ForestOptions& options);
  /// Adds the averaged leaf histograms for point s of X to dist_a (num_a) and dist_b (num_b).
  void Predict(const Signal& X, int s, float* dist_a, float* dist_b) const;
  /// The same on a signal laid out by PadSignal (the classification's hot loop): the trees are
  /// walked in a flat copy (16-byte split records in one array, leaf histograms already
  /// averaged in another), the features read from the padded signal.
  void Predict(const PaddedSignal& X, int s, float* dist_a, float* dist_b) const;
  /// Points s .. s + count - 1 at once (several traversals interleaved; the same sums as
  /// Predict on each point in turn): dist_a (num_a) pools the label-a histograms over all the
  /// points, dist_b (count x num_b, or null) gets each point's label-b histogram.
  void PredictRange(const PaddedSignal& X, int s, int count, float* dist_a, float* dist_b) const;
  /// Lays X out for the fast Predict, padded by the largest offset of any split (reuses `out`'s
  /// storage: no allocation once it has grown to the signal's size).
  void PadSignal(const Signal& X, PaddedSignal& out) const;
  int max_offset() const { return max_offset_; }  // largest |u1|, |u2| of any split

  int num_a() const { return num_a_; }
  int num_b() const { return num_b_; }
  const std::vector<Tree>& trees() const { return trees_; }
  bool empty() const { return trees_.empty(); }

  nlohmann::json ToJson() const;
  static Forest FromJson(const nlohmann::json& j, const std::string& context);
  void Save(const std::string& path) const;  // atomic
  static Forest Load(const std::string& path);

 private:
  // The flat copy of trees_ for the fast Predict (Flatten, after Train and FromJson): per tree
  // its nodes in depth-first order, so a split's left child is the next record.
  // A leaf is a record that leads to itself (o1 = o2 = 0, threshold 0: the test fails, `right`
  // is the record), so traversals can step in lockstep for a tree's depth without branches.
  struct FlatNode {
    int32_t o1 = 0, o2 = 0;  // 3 * u + axis: offsets into the padded signal from point s
    float threshold = 0;     // left (the next record) when X[o1] - X[o2] < threshold
    int32_t right = 0;       // the right child's record (a leaf: itself)
  };
  void Flatten();

  std::vector<Tree> trees_;
  int num_a_ = 0, num_b_ = 0;
  std::vector<FlatNode> flat_;
  std::vector<int32_t> roots_;         // each tree's first record in flat_
  std::vector<int32_t> depth_;         // each tree's depth (splits on its longest path)
  std::vector<int32_t> leaf_of_;       // per record: its leaf's index (-1: a split)
  std::vector<float> leaf_a_, leaf_b_; // per leaf num_a / num_b values, times 1 / trees
  int max_offset_ = 0;
};

}  // namespace ff::forest
