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

class Forest {
 public:
  /// Trains on `samples` over `signals`. Throws ff::Error on bad options or labels.
  void Train(const std::vector<Signal>& signals, const std::vector<Sample>& samples,
             const ForestOptions& options);
  /// Adds the averaged leaf histograms for point s of X to dist_a (num_a) and dist_b (num_b).
  void Predict(const Signal& X, int s, float* dist_a, float* dist_b) const;

  int num_a() const { return num_a_; }
  int num_b() const { return num_b_; }
  const std::vector<Tree>& trees() const { return trees_; }
  bool empty() const { return trees_.empty(); }

  nlohmann::json ToJson() const;
  static Forest FromJson(const nlohmann::json& j, const std::string& context);
  void Save(const std::string& path) const;  // atomic
  static Forest Load(const std::string& path);

 private:
  std::vector<Tree> trees_;
  int num_a_ = 0, num_b_ = 0;
};

}  // namespace ff::forest
