#include "ff/forest/forest.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "ff/core/error.h"
#include "ff/io/json.h"

namespace ff::forest {
namespace {

double Entropy(const std::vector<double>& h, double n) {
  if (n <= 0) return 0;
  double e = 0;
  for (double c : h) {
    if (c > 0) e -= (c / n) * std::log2(c / n);
  }
  return e;
}

struct Trainer {
  const std::vector<Signal>& signals;
  const std::vector<Sample>& samples;
  const ForestOptions& o;
  std::mt19937_64 rng;
  Tree tree;

  float Feature(int sample, int u1, int u2, int axis) const {
    const Sample& s = samples[sample];
    return ContourFeature(signals[s.signal], s.s, u1, u2, axis);
  }

  void MakeLeaf(int node, const std::vector<int>& idx) {
    Node& n = tree.nodes[node];
    n.left = n.right = -1;
    n.hist_a.assign(o.num_a, 0.f);
    n.hist_b.assign(o.num_b, 0.f);
    for (int i : idx) {
      n.hist_a[samples[i].a] += 1;
      n.hist_b[samples[i].b] += 1;
    }
    const float inv = idx.empty() ? 0.f : 1.f / static_cast<float>(idx.size());
    for (float& v : n.hist_a) v *= inv;
    for (float& v : n.hist_b) v *= inv;
  }

  int Build(std::vector<int>& idx, int depth) {
    const int node = static_cast<int>(tree.nodes.size());
    tree.nodes.emplace_back();
    // Above depth m splits are chosen on label a; once label a is pure (or from depth m on),
    // on label b.
    bool use_b = depth >= o.switch_depth;
    if (!use_b) {
      const int first = samples[idx[0]].a;
      use_b = std::all_of(idx.begin(), idx.end(), [&](int i) { return samples[i].a == first; });
    }
    const int num = use_b ? o.num_b : o.num_a;
    auto label = [&](int i) { return use_b ? samples[i].b : samples[i].a; };
    std::vector<double> parent(num, 0.0);
    for (int i : idx) parent[label(i)] += 1;
    const bool pure =
        std::count_if(parent.begin(), parent.end(), [](double c) { return c > 0; }) <= 1;
    if (depth >= o.max_depth || static_cast<int>(idx.size()) < o.min_samples || pure) {
      MakeLeaf(node, idx);
      return node;
    }
    // Candidate splits scored on a subset.
    std::vector<int> subset = idx;
    if (static_cast<int>(subset.size()) > o.max_node_samples) {
      std::shuffle(subset.begin(), subset.end(), rng);
      subset.resize(o.max_node_samples);
    }
    std::uniform_int_distribution<int> offset(-o.max_offset, o.max_offset), axis_dist(0, 2);
    std::vector<float> f(subset.size());
    std::vector<double> left(num), right(num);
    double best_gain = 1e-9;
    int bu1 = 0, bu2 = 0, baxis = 0;
    float bthr = 0;
    const double h_parent = Entropy(parent, static_cast<double>(idx.size()));
    for (int c = 0; c < o.candidates; ++c) {
      const int u1 = offset(rng), u2 = offset(rng), axis = axis_dist(rng);
      if (u1 == u2) continue;
      float lo = 1e30f, hi = -1e30f;
      for (size_t k = 0; k < subset.size(); ++k) {
        f[k] = Feature(subset[k], u1, u2, axis);
        lo = std::min(lo, f[k]);
        hi = std::max(hi, f[k]);
      }
      if (!(hi > lo)) continue;
      std::uniform_real_distribution<float> thr_dist(lo, hi);
      for (int t = 0; t < o.thresholds; ++t) {
        const float thr = thr_dist(rng);
        std::fill(left.begin(), left.end(), 0.0);
        std::fill(right.begin(), right.end(), 0.0);
        double nl = 0, nr = 0;
        for (size_t k = 0; k < subset.size(); ++k) {
          if (f[k] < thr) {
            left[label(subset[k])] += 1;
            nl += 1;
          } else {
            right[label(subset[k])] += 1;
            nr += 1;
          }
        }
        const double n = nl + nr;
        const double gain =
            h_parent - (nl / n) * Entropy(left, nl) - (nr / n) * Entropy(right, nr);  // Eq. 3.5
        if (gain > best_gain) {
          best_gain = gain;
          bu1 = u1;
          bu2 = u2;
          baxis = axis;
          bthr = thr;
        }
      }
    }
    std::vector<int> l, r;
    if (best_gain > 1e-9) {
      for (int i : idx) (Feature(i, bu1, bu2, baxis) < bthr ? l : r).push_back(i);
    }
    if (l.empty() || r.empty()) {
      MakeLeaf(node, idx);
      return node;
    }
    idx.clear();
    idx.shrink_to_fit();
    const int li = Build(l, depth + 1);
    const int ri = Build(r, depth + 1);
    Node& n = tree.nodes[node];
    n.u1 = bu1;
    n.u2 = bu2;
    n.axis = baxis;
    n.threshold = bthr;
    n.left = li;
    n.right = ri;
    return node;
  }
};

}  // namespace

Signal ResampleClosed(const std::vector<Eigen::Vector3f>& points, float step_m) {
  Signal out;
  ResampleClosed(points, step_m, out);
  return out;
}

void ResampleClosed(const std::vector<Eigen::Vector3f>& points, float step_m, Signal& out,
                    std::vector<int>* segment) {
  FF_CHECK(step_m > 0 && std::isfinite(step_m), "ResampleClosed: step_m must be > 0");
  FF_CHECK(&points != &out, "ResampleClosed: the output must not be the input");
  out.clear();
  if (segment) segment->clear();
  const int n = static_cast<int>(points.size());
  if (n < 2) {
    out.assign(points.begin(), points.end());
    if (segment) segment->assign(n, 0);
    return;
  }
  double carry = 0;  // arc length since the last output point
  out.push_back(points[0]);
  if (segment) segment->push_back(0);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3f a = points[i], b = points[(i + 1) % n];
    const double len = (b - a).norm();
    double t = step_m - carry;
    while (t <= len) {
      out.push_back(a + (b - a) * static_cast<float>(t / len));
      if (segment) segment->push_back(i);
      t += step_m;
    }
    carry = len - (t - step_m);
  }
  if (out.size() > 1 && (out.back() - out.front()).norm() < 0.5f * step_m) {
    out.pop_back();
    if (segment) segment->pop_back();
  }
}

void ForestOptions::Check() const {
  FF_CHECK(trees >= 1 && trees <= 64, "ForestOptions: trees must be in 1..64");
  FF_CHECK(max_depth >= 1 && max_depth <= 30, "ForestOptions: max_depth must be in 1..30");
  FF_CHECK(switch_depth >= 0 && switch_depth <= max_depth,
           "ForestOptions: switch_depth in 0..max_depth");
  FF_CHECK(candidates >= 1 && thresholds >= 1,
           "ForestOptions: candidates and thresholds must be >= 1");
  FF_CHECK(max_offset >= 1, "ForestOptions: max_offset must be >= 1");
  FF_CHECK(min_samples >= 2, "ForestOptions: min_samples must be >= 2");
  FF_CHECK(max_node_samples >= 10, "ForestOptions: max_node_samples must be >= 10");
  FF_CHECK(bagging > 0 && bagging <= 1, "ForestOptions: bagging must be in (0, 1]");
  FF_CHECK(num_a >= 1 && num_b >= 1 && num_a <= 1000 && num_b <= 1000,
           "ForestOptions: num_a and num_b must be in 1..1000");
}

void Forest::Train(const std::vector<Signal>& signals, const std::vector<Sample>& samples,
                   const ForestOptions& options) {
  options.Check();
  FF_CHECK(!samples.empty(), "Forest::Train: no samples");
  for (const Sample& s : samples) {
    FF_CHECK(s.signal >= 0 && s.signal < static_cast<int>(signals.size()) &&
                 !signals[s.signal].empty() && s.s >= 0 &&
                 s.s < static_cast<int>(signals[s.signal].size()),
             "Forest::Train: sample refers to signal ", s.signal, " point ", s.s,
             " outside the data");
    FF_CHECK(s.a >= 0 && s.a < options.num_a && s.b >= 0 && s.b < options.num_b,
             "Forest::Train: label (", s.a, ", ", s.b, ") outside [0, ", options.num_a, ") x [0, ",
             options.num_b, ")");
  }
  trees_.clear();
  num_a_ = options.num_a;
  num_b_ = options.num_b;
  for (int t = 0; t < options.trees; ++t) {
    Trainer trainer{signals, samples, options, std::mt19937_64(options.seed * 7919 + t), {}};
    std::vector<int> idx;
    std::bernoulli_distribution keep(options.bagging);
    for (int i = 0; i < static_cast<int>(samples.size()); ++i) {
      if (options.bagging >= 1 || keep(trainer.rng)) idx.push_back(i);
    }
    if (idx.empty()) idx.push_back(0);
    trainer.Build(idx, 0);
    trees_.push_back(std::move(trainer.tree));
  }
  Flatten();
}

void Forest::Flatten() {
  flat_.clear();
  roots_.clear();
  depth_.clear();
  leaf_of_.clear();
  leaf_a_.clear();
  leaf_b_.clear();
  max_offset_ = 0;
  const float w = trees_.empty() ? 0.f : 1.f / static_cast<float>(trees_.size());
  struct Item {
    int node, parent, depth;  // node of the tree, the record whose `right` it fills (or -1)
  };
  std::vector<Item> stack;
  for (const Tree& tree : trees_) {
    roots_.push_back(static_cast<int32_t>(flat_.size()));
    int32_t depth = 0;
    stack.assign(1, Item{0, -1, 0});
    while (!stack.empty()) {  // depth first, left subtree first: left child = next record
      const Item it = stack.back();
      stack.pop_back();
      const int32_t record = static_cast<int32_t>(flat_.size());
      if (it.parent >= 0) flat_[it.parent].right = record;
      const Node& n = tree.nodes[it.node];
      FlatNode f;
      if (n.leaf()) {
        f.right = record;  // stays here
        leaf_of_.push_back(static_cast<int32_t>(leaf_a_.size() / std::max(num_a_, 1)));
        for (float v : n.hist_a) leaf_a_.push_back(w * v);
        for (float v : n.hist_b) leaf_b_.push_back(w * v);
        flat_.push_back(f);
        continue;
      }
      depth = std::max(depth, it.depth + 1);
      f.o1 = 3 * n.u1 + n.axis;
      f.o2 = 3 * n.u2 + n.axis;
      f.threshold = n.threshold;
      max_offset_ = std::max({max_offset_, std::abs(n.u1), std::abs(n.u2)});
      flat_.push_back(f);
      leaf_of_.push_back(-1);
      stack.push_back(Item{n.right, record, it.depth + 1});  // after the whole left subtree
      stack.push_back(Item{n.left, -1, it.depth + 1});
    }
    depth_.push_back(depth);
  }
}

void Forest::PadSignal(const Signal& X, PaddedSignal& out) const {
  const int n = static_cast<int>(X.size());
  FF_CHECK(n >= 1, "Forest::PadSignal: empty signal");
  out.n = n;
  out.pad = max_offset_;
  out.xyz.resize(3 * static_cast<size_t>(n + 2 * max_offset_));
  float* p = out.xyz.data();
  for (int i = -max_offset_; i < n + max_offset_; ++i, p += 3) {
    const Eigen::Vector3f& x = X[((i % n) + n) % n];  // ContourFeature's wrap
    p[0] = x.x();
    p[1] = x.y();
    p[2] = x.z();
  }
}

void Forest::Predict(const Signal& X, int s, float* dist_a, float* dist_b) const {
  const float w = trees_.empty() ? 0.f : 1.f / static_cast<float>(trees_.size());
  for (const Tree& tree : trees_) {
    int k = 0;
    while (!tree.nodes[k].leaf()) {
      const Node& n = tree.nodes[k];
      k = ContourFeature(X, s, n.u1, n.u2, n.axis) < n.threshold ? n.left : n.right;
    }
    const Node& leaf = tree.nodes[k];
    if (dist_a) {
      for (int i = 0; i < num_a_; ++i) dist_a[i] += w * leaf.hist_a[i];
    }
    if (dist_b) {
      for (int i = 0; i < num_b_; ++i) dist_b[i] += w * leaf.hist_b[i];
    }
  }
}

void Forest::Predict(const PaddedSignal& X, int s, float* dist_a, float* dist_b) const {
  PredictRange(X, s, 1, dist_a, dist_b);
}

void Forest::PredictRange(const PaddedSignal& X, int s, int count, float* dist_a,
                          float* dist_b) const {
  FF_CHECK(X.pad >= max_offset_ && s >= 0 && count >= 0 && s + count <= X.n,
           "Forest::PredictRange: points ", s, " + ", count, " of a signal of ", X.n,
           " points padded by ", X.pad, " (the forest needs ", max_offset_, ")");
  // kLanes points walk a tree together, one level per step (a leaf steps onto itself): their
  // chains of dependent loads overlap instead of waiting for each other.
  constexpr int kLanes = 8;
  const int T = static_cast<int>(roots_.size());
  const FlatNode* nodes = flat_.data();
  int32_t leaf[kLanes * 64];  // [lane][tree]; trees <= 64 (ForestOptions::Check)
  for (int s0 = s; s0 < s + count; s0 += kLanes) {
    const int m = std::min(kLanes, s + count - s0);
    const float* p[kLanes];
    for (int l = 0; l < kLanes; ++l) p[l] = X.point(s0 + std::min(l, m - 1));
    for (int t = 0; t < T; ++t) {
      int32_t k[kLanes];
      for (int l = 0; l < kLanes; ++l) k[l] = roots_[t];
      for (int d = 0; d < depth_[t]; ++d) {
        for (int l = 0; l < kLanes; ++l) {
          const FlatNode& n = nodes[k[l]];
          k[l] = p[l][n.o1] - p[l][n.o2] < n.threshold ? k[l] + 1 : n.right;  // Eq. 3.4
        }
      }
      for (int l = 0; l < m; ++l) leaf[l * 64 + t] = leaf_of_[k[l]];
    }
    // Sums point by point, tree by tree: the order of Predict on each point in turn.
    for (int l = 0; l < m; ++l) {
      for (int t = 0; t < T; ++t) {
        const size_t id = static_cast<size_t>(leaf[l * 64 + t]);
        if (dist_a) {
          const float* h = leaf_a_.data() + id * num_a_;
          for (int i = 0; i < num_a_; ++i) dist_a[i] += h[i];
        }
        if (dist_b) {
          const float* h = leaf_b_.data() + id * num_b_;
          float* b = dist_b + static_cast<size_t>(s0 - s + l) * num_b_;
          for (int i = 0; i < num_b_; ++i) b[i] += h[i];
        }
      }
    }
  }
}

nlohmann::json Forest::ToJson() const {
  nlohmann::json trees = nlohmann::json::array();
  for (const Tree& t : trees_) {
    nlohmann::json nodes = nlohmann::json::array();
    for (const Node& n : t.nodes) {
      if (n.leaf()) {
        nodes.push_back({{"a", n.hist_a}, {"b", n.hist_b}});
      } else {
        nodes.push_back({{"u1", n.u1},
                         {"u2", n.u2},
                         {"axis", n.axis},
                         {"t", n.threshold},
                         {"l", n.left},
                         {"r", n.right}});
      }
    }
    trees.push_back(nodes);
  }
  return {{"format", "ff_forest_v1"}, {"num_a", num_a_}, {"num_b", num_b_}, {"trees", trees}};
}

Forest Forest::FromJson(const nlohmann::json& j, const std::string& context) {
  Forest f;
  try {
    FF_CHECK(j.value("format", "") == "ff_forest_v1", context,
             ": not a forest file (format ff_forest_v1)");
    f.num_a_ = j.at("num_a").get<int>();
    f.num_b_ = j.at("num_b").get<int>();
    FF_CHECK(f.num_a_ >= 1 && f.num_b_ >= 1, context, ": label counts must be >= 1");
    for (const auto& jt : j.at("trees")) {
      Tree t;
      const int n = static_cast<int>(jt.size());
      FF_CHECK(n >= 1, context, ": empty tree");
      for (const auto& jn : jt) {
        Node node;
        if (jn.contains("a")) {
          node.hist_a = jn.at("a").get<std::vector<float>>();
          node.hist_b = jn.at("b").get<std::vector<float>>();
          FF_CHECK(static_cast<int>(node.hist_a.size()) == f.num_a_ &&
                       static_cast<int>(node.hist_b.size()) == f.num_b_,
                   context, ": leaf histogram of the wrong size");
        } else {
          node.u1 = jn.at("u1").get<int>();
          node.u2 = jn.at("u2").get<int>();
          node.axis = jn.at("axis").get<int>();
          node.threshold = jn.at("t").get<float>();
          node.left = jn.at("l").get<int>();
          node.right = jn.at("r").get<int>();
          FF_CHECK(node.axis >= 0 && node.axis <= 2 && std::isfinite(node.threshold), context,
                   ": bad split node");
          const int self = static_cast<int>(t.nodes.size());
          FF_CHECK(node.left > self && node.left < n && node.right > self && node.right < n,
                   context, ": child index out of range");
        }
        t.nodes.push_back(std::move(node));
      }
      f.trees_.push_back(std::move(t));
    }
  } catch (const nlohmann::json::exception& e) {
    Fail(context, ": bad forest: ", e.what());
  }
  FF_CHECK(!f.trees_.empty(), context, ": no trees");
  f.Flatten();
  return f;
}

void Forest::Save(const std::string& path) const { WriteJsonFile(path, ToJson()); }

Forest Forest::Load(const std::string& path) { return FromJson(ReadJsonFile(path), path); }

}  // namespace ff::forest
