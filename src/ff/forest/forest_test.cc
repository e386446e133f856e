// The contour forest on toy problems with known splits: the root finds the offsets, axis and
// threshold that define the labels; joint training learns label a above depth m and label b
// below; JSON round trip; resampling; bad input.
#include "ff/forest/forest.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "testing/testing.h"

namespace ff::forest {
namespace {

// Random signals; label a = [X(s + 3) - X(s)]_z > 0.5, label b = [X(s - 5) - X(s + 2)]_x > 0.
struct Toy {
  std::vector<Signal> signals;
  std::vector<Sample> train, test;
};
Toy MakeToy(uint64_t seed) {
  Toy toy;
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g(0, 1);
  for (int k = 0; k < 40; ++k) {
    Signal s(200);
    for (auto& p : s) p = Eigen::Vector3f(g(rng), g(rng), g(rng));
    toy.signals.push_back(s);
  }
  for (int k = 0; k < 40; ++k) {
    for (int i = 0; i < 200; ++i) {
      const Signal& X = toy.signals[k];
      Sample smp{k, i, ContourFeature(X, i, 3, 0, 2) > 0.5f ? 1 : 0,
                 ContourFeature(X, i, -5, 2, 0) > 0 ? 1 : 0};
      (k < 30 ? toy.train : toy.test).push_back(smp);
    }
  }
  return toy;
}

TEST(Forest, RootFindsTheKnownSplit) {
  const Toy toy = MakeToy(1);
  ForestOptions o;
  o.trees = 1;
  o.max_depth = 4;
  o.switch_depth = 4;
  o.max_offset = 8;
  o.candidates = 400;
  o.thresholds = 30;
  o.bagging = 1;
  Forest f;
  f.Train(toy.signals, toy.train, o);
  const Node& root = f.trees()[0].nodes[0];
  ASSERT_FALSE(root.leaf());
  EXPECT_EQ(root.axis, 2);
  // The split is X(s+3) - X(s) < 0.5, or the same test mirrored: X(s) - X(s+3) < -0.5.
  const bool forward = root.u1 == 3 && root.u2 == 0, mirrored = root.u1 == 0 && root.u2 == 3;
  EXPECT_TRUE(forward || mirrored) << root.u1 << " " << root.u2;
  EXPECT_NEAR(root.threshold, forward ? 0.5f : -0.5f, 0.15f);
  int correct = 0;
  for (const Sample& s : toy.test) {
    float a[2] = {0, 0};
    f.Predict(toy.signals[s.signal], s.s, a, nullptr);
    correct += (a[1] > a[0] ? 1 : 0) == s.a;
  }
  EXPECT_GT(correct, 0.97 * toy.test.size());
}

TEST(Forest, JointTrainingLearnsBothLabelsAndRoundTrips) {
  const Toy toy = MakeToy(2);
  ForestOptions o;
  o.trees = 3;
  o.max_depth = 10;
  o.switch_depth = 3;
  o.max_offset = 8;
  o.candidates = 200;
  o.thresholds = 10;
  Forest f;
  f.Train(toy.signals, toy.train, o);
  int ca = 0, cb = 0;
  for (const Sample& s : toy.test) {
    float a[2] = {0, 0}, b[2] = {0, 0};
    f.Predict(toy.signals[s.signal], s.s, a, b);
    ca += (a[1] > a[0] ? 1 : 0) == s.a;
    cb += (b[1] > b[0] ? 1 : 0) == s.b;
  }
  EXPECT_GT(ca, 0.9 * toy.test.size());
  EXPECT_GT(cb, 0.85 * toy.test.size());
  // Above depth m the splits use label a: the root tests the label-a feature.
  EXPECT_EQ(f.trees()[0].nodes[0].axis, 2);
  // JSON round trip gives the same predictions; the file round trip too.
  const Forest g = Forest::FromJson(f.ToJson(), "test");
  const std::string path = ff::testing::ScratchDir("forest") + "/forest.json";
  f.Save(path);
  const Forest h = Forest::Load(path);
  for (int k = 0; k < 50; ++k) {
    const Sample& s = toy.test[k * 7];
    float a1[2] = {0, 0}, a2[2] = {0, 0}, a3[2] = {0, 0};
    f.Predict(toy.signals[s.signal], s.s, a1, nullptr);
    g.Predict(toy.signals[s.signal], s.s, a2, nullptr);
    h.Predict(toy.signals[s.signal], s.s, a3, nullptr);
    EXPECT_FLOAT_EQ(a1[1], a2[1]);
    EXPECT_FLOAT_EQ(a1[1], a3[1]);
  }
}

TEST(Forest, FlatPredictionMatchesTheTrees) {
  // The fast path (padded signal, flat records, several points in lockstep) against the
  // reference walk of the trees, on training and JSON-loaded forests, for signals shorter than
  // the largest offset too (the padding wraps several times around).
  const Toy toy = MakeToy(4);
  ForestOptions o;
  o.trees = 4;
  o.max_depth = 12;
  o.switch_depth = 4;
  o.max_offset = 30;
  o.num_a = o.num_b = 2;
  Forest trained;
  trained.Train(toy.signals, toy.train, o);
  ASSERT_GT(trained.max_offset(), 5);
  ASSERT_LE(trained.max_offset(), 30);
  const Forest loaded = Forest::FromJson(trained.ToJson(), "test");
  EXPECT_EQ(loaded.max_offset(), trained.max_offset());
  std::mt19937_64 rng(9);
  std::normal_distribution<float> g(0, 1);
  for (const int n : {200, 37, 7, 1}) {
    Signal X(n);
    for (auto& p : X) p = Eigen::Vector3f(g(rng), g(rng), g(rng));
    for (const Forest* f : {static_cast<const Forest*>(&trained), &loaded}) {
      PaddedSignal padded;
      f->PadSignal(X, padded);
      ASSERT_EQ(padded.n, n);
      EXPECT_EQ(padded.point(0)[0], X[0].x());
      EXPECT_EQ(padded.point(-1)[2], X[n - 1].z());  // wrapped
      float pooled_ref[2] = {0, 0};
      std::vector<float> per_point(2 * n, 0.f);
      for (int s = 0; s < n; ++s) {
        float a_ref[2] = {0, 0}, b_ref[2] = {0, 0}, a[2] = {0, 0}, b[2] = {0, 0};
        f->Predict(X, s, a_ref, b_ref);
        f->Predict(padded, s, a, b);
        for (int i = 0; i < 2; ++i) {
          EXPECT_FLOAT_EQ(a[i], a_ref[i]) << n << " " << s;
          EXPECT_FLOAT_EQ(b[i], b_ref[i]) << n << " " << s;
          pooled_ref[i] += a_ref[i];
        }
      }
      float pooled[2] = {0, 0};
      f->PredictRange(padded, 0, n, pooled, per_point.data());
      for (int s = 0; s < n; ++s) {
        float b_ref[2] = {0, 0};
        f->Predict(X, s, nullptr, b_ref);
        EXPECT_FLOAT_EQ(per_point[2 * s], b_ref[0]);
        EXPECT_FLOAT_EQ(per_point[2 * s + 1], b_ref[1]);
      }
      EXPECT_NEAR(pooled[0], pooled_ref[0], 1e-4f * n);
      EXPECT_NEAR(pooled[1], pooled_ref[1], 1e-4f * n);
    }
  }
  // A signal padded for another (smaller) forest is refused.
  PaddedSignal thin;
  thin.xyz.assign(3 * 10, 0.f);
  thin.n = 10;
  thin.pad = 0;
  float a[2] = {0, 0};
  EXPECT_THROW(trained.Predict(thin, 0, a, nullptr), Error);
  EXPECT_THROW(trained.PredictRange(thin, 5, 6, a, nullptr), Error);
}

TEST(Forest, ResampleClosedGivesEvenSteps) {
  // A 10 x 10 cm square walked by its 4 corners, resampled every 1 cm: 40 points 1 cm apart.
  const std::vector<Eigen::Vector3f> square = {
      {0, 0, 0}, {0.1f, 0, 0}, {0.1f, 0.1f, 0}, {0, 0.1f, 0}};
  const Signal s = ResampleClosed(square, 0.01f);
  ASSERT_EQ(s.size(), 40u);
  for (size_t i = 0; i < s.size(); ++i) {
    const float d = (s[(i + 1) % s.size()] - s[i]).norm();
    EXPECT_NEAR(d, 0.01f, 1e-5f) << i;
  }
  // Into a reused output, with the segment each point lies on (a corner ends one side and
  // starts the next: either).
  Signal again(3, Eigen::Vector3f::Ones());
  std::vector<int> segment;
  ResampleClosed(square, 0.01f, again, &segment);
  ASSERT_EQ(again.size(), s.size());
  ASSERT_EQ(segment.size(), s.size());
  for (size_t i = 0; i < s.size(); ++i) {
    EXPECT_EQ(again[i], s[i]);
    const int side = static_cast<int>(i / 10);
    EXPECT_TRUE(segment[i] == side || (i % 10 == 0 && segment[i] == (side + 3) % 4))
        << i << " on " << segment[i];
    const Eigen::Vector3f a = square[segment[i]], b = square[(segment[i] + 1) % 4];
    const float t = (s[i] - a).dot(b - a) / (b - a).squaredNorm();
    EXPECT_GE(t, -1e-5f);
    EXPECT_LE(t, 1 + 1e-5f);
    EXPECT_LT((a + t * (b - a) - s[i]).norm(), 1e-6f);
  }
}

TEST(Forest, RejectsBadInput) {
  const Toy toy = MakeToy(3);
  ForestOptions o;
  Forest f;
  std::vector<Sample> bad = {Sample{0, 0, 5, 0}};
  EXPECT_THROW(f.Train(toy.signals, bad, o), Error);
  bad = {Sample{99, 0, 0, 0}};
  EXPECT_THROW(f.Train(toy.signals, bad, o), Error);
  o.switch_depth = 40;
  EXPECT_THROW(o.Check(), Error);
  EXPECT_THROW(Forest::FromJson(nlohmann::json::object(), "f.json"), Error);
  nlohmann::json j = {
      {"format", "ff_forest_v1"},
      {"num_a", 2},
      {"num_b", 2},
      {"trees", {{{{"u1", 1}, {"u2", 0}, {"axis", 0}, {"t", 0.0}, {"l", 5}, {"r", 6}}}}}};
  EXPECT_THROW(Forest::FromJson(j, "f.json"), Error);  // children out of range
  EXPECT_THROW(Forest::Load("/nonexistent/forest.json"), Error);
}

}  // namespace
}  // namespace ff::forest
