// Tests of ff::particles: the grid against brute force, the DEM contacts against the
// conservation laws, resting and pushing behaviour, and static extraction from a fused plane.
#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "ff/core/depth_processing.h"
#include "ff/core/error.h"
#include "ff/fusion/integrate.h"
#include "ff/fusion/test_scene.h"
#include "ff/particles/grid.h"
#include "ff/particles/particle_system.h"
#include "ff/particles/static_particles.h"

namespace ff::particles {
namespace {

using Eigen::Vector3f;

// The defaults with the given contact solver (the soft one as ParticleOptions::Soft()).
ParticleOptions Defaults(ContactSolver solver = ContactSolver::kExplicit) {
  return solver == ContactSolver::kSoft ? ParticleOptions::Soft() : ParticleOptions();
}

// Tests that hold for both solvers.
class BySolver : public ::testing::TestWithParam<ContactSolver> {
 protected:
  bool soft() const { return GetParam() == ContactSolver::kSoft; }
};
INSTANTIATE_TEST_SUITE_P(Solvers, BySolver,
                         ::testing::Values(ContactSolver::kExplicit, ContactSolver::kSoft),
                         [](const ::testing::TestParamInfo<ContactSolver>& p) {
                           return p.param == ContactSolver::kSoft ? "Soft" : "Explicit";
                         });

// No gravity, the bounds far away: a space where only the particles act.
ParticleOptions FreeSpace(ContactSolver solver = ContactSolver::kExplicit) {
  ParticleOptions o = Defaults(solver);
  o.gravity_mps2 = Vector3f::Zero();
  o.bounds_min_m = Vector3f(-0.5f, -0.5f, -0.5f);
  o.bounds_max_m = Vector3f(0.5f, 0.5f, 0.5f);
  o.max_dynamic = 4096;
  return o;
}

// A 20 x 20 x 50 cm box (floor at z = 0) for heaps dropped from 10 cm up (DropHeap).
ParticleOptions InBox(ParticleOptions o) {
  o.bounds_min_m = Vector3f(-0.1f, -0.1f, 0.0f);
  o.bounds_max_m = Vector3f(0.1f, 0.1f, 0.5f);
  return o;
}
void DropHeap(ParticleSystem& sys, int count) {
  sys.Spawn(Vector3f(-0.1f, -0.1f, 0.1f), Vector3f(0.1f, 0.1f, 0.5f), count, 7);
}

// A square of static particles in the plane z = z0, spacing `spacing`, half-width `half`.
std::vector<Vector3f> StaticPlane(float z0, float spacing, float half) {
  std::vector<Vector3f> p;
  for (float x = -half; x <= half; x += spacing)
    for (float y = -half; y <= half; y += spacing) p.emplace_back(x, y, z0);
  return p;
}

TEST(Grid, RadixSortMatchesStableSort) {
  std::mt19937 rng(3);
  std::uniform_int_distribution<uint32_t> key(0, (1u << 22) - 1);
  for (int n : {0, 1, 7, 1000, 50000}) {
    std::vector<uint32_t> keys(n), values(n);
    for (int i = 0; i < n; ++i) {
      keys[i] = key(rng) % 5000;  // many duplicates: stability matters
      values[i] = static_cast<uint32_t>(i);
    }
    std::vector<std::pair<uint32_t, uint32_t>> expected(n);
    for (int i = 0; i < n; ++i) expected[i] = {keys[i], values[i]};
    std::stable_sort(expected.begin(), expected.end(),
                     [](const auto& a, const auto& b) { return a.first < b.first; });
    std::vector<uint32_t> ks, vs;
    RadixSortPairs(keys.data(), values.data(), n, 13, ks, vs);
    for (int i = 0; i < n; ++i) {
      ASSERT_EQ(keys[i], expected[i].first) << i;
      ASSERT_EQ(values[i], expected[i].second) << i;
    }
  }
}

// The runs around random points hold exactly the brute-force neighbours within one cell, over
// builds of different sizes on one table (each must clear what the previous one filled).
void CheckNeighbourRuns(float cell) {
  const GridGeometry g =
      GridGeometry::Make(Vector3f(-0.3f, -0.2f, -0.1f), Vector3f(0.3f, 0.2f, 0.4f), cell);
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> ux(-0.3f, 0.3f), uy(-0.2f, 0.2f), uz(-0.1f, 0.4f);
  CellTable table;
  table.Reset(g);
  // Each build must clear the previous one's cells (and occupancy bits); the sparse ones leave
  // most runs meeting empty cells.
  const int sizes[] = {6000, 2500, 60, 60, 300};
  for (int round = 0; round < 5; ++round) {
    const int n = sizes[round];
    std::vector<Vector3f> p(n);
    std::vector<uint32_t> cells(n);
    for (int i = 0; i < n; ++i) {
      p[i] = Vector3f(ux(rng), uy(rng), uz(rng));
      cells[i] = g.CellOf(p[i].x(), p[i].y(), p[i].z());
    }
    table.Build(cells.data(), n);
    ASSERT_EQ(table.size(), n);
    for (int s = 1; s < n; ++s) ASSERT_LE(table.sorted_cells()[s - 1], table.sorted_cells()[s]);
    for (int q = 0; q < 400; ++q) {
      const Vector3f c(ux(rng), uy(rng), uz(rng));
      std::vector<uint32_t> found;
      std::vector<std::pair<uint32_t, uint32_t>> runs;
      ForEachNeighbourRun(table, c.x(), c.y(), c.z(), [&](uint32_t b, uint32_t e) {
        runs.emplace_back(b, e);
        for (uint32_t s = b; s < e; ++s) {
          const uint32_t i = table.order()[s];
          if ((p[i] - c).norm() < cell) found.push_back(i);
        }
      });
      // The kept form (NeighbourRuns, looked up once per cell) holds the same runs.
      int ci, cj, ck;
      g.CellCoords(c.x(), c.y(), c.z(), ci, cj, ck);
      NeighbourRuns kept;
      kept.Gather(table, ci, cj, ck);
      ASSERT_EQ(kept.count, static_cast<int>(runs.size()));
      for (int r = 0; r < kept.count; ++r) {
        EXPECT_EQ(kept.begin[r], runs[r].first);
        EXPECT_EQ(kept.end[r], runs[r].second);
      }
      std::vector<uint32_t> expected;
      for (int i = 0; i < n; ++i)
        if ((p[i] - c).norm() < cell) expected.push_back(static_cast<uint32_t>(i));
      std::sort(found.begin(), found.end());
      // No misses, no repeats.
      EXPECT_EQ(found, expected) << "cell " << cell << " round " << round << " query " << q;
    }
  }
}

TEST(Grid, NeighbourRunsFindExactlyTheBruteForceNeighbours) {
  // Coarse cells (960: the occupancy bits are cleared whole) and fine ones (120,000: after a
  // sparse build only the cells it filled are cleared).
  CheckNeighbourRuns(0.05f);
  CheckNeighbourRuns(0.01f);
}

TEST_P(BySolver, DroppedParticleComesToRestOneDiameterAboveStaticPlane) {
  ParticleOptions o = Defaults(GetParam());
  o.bounds_min_m = Vector3f(-0.3f, -0.3f, -0.2f);
  o.bounds_max_m = Vector3f(0.3f, 0.3f, 0.6f);
  const float r = o.radius_m;
  ParticleSystem sys(o);
  // Static particles spaced like 7.8 mm voxels under 1 cm spheres.
  EXPECT_GT(sys.SetStatic(StaticPlane(0.0f, 0.78f * r, 0.15f)), 1000);
  // One dropped from 0.3 m, one thrown down at the speed limit.
  sys.AddDynamic({Vector3f(0.0123f, -0.031f, 0.3f), Vector3f(-0.05f, 0.05f, 0.1f)},
                 {Vector3f::Zero(), Vector3f(0, 0, -o.max_speed_mps)});
  float lowest = 1;
  for (int s = 0; s < 90; ++s) {  // 3 s
    sys.Step();
    for (int n = 0; n < sys.num_dynamic(); ++n) lowest = std::min(lowest, sys.position(n).z());
  }
  EXPECT_GT(lowest, 1.0f * r) << "a particle sank into the plane";
  // It sinks about g / spring into its contacts (1 mm for the explicit defaults, 4 mm for the
  // soft solver's softer spring).
  const float sink = std::abs(o.gravity_mps2.z()) / o.spring;
  for (int n = 0; n < sys.num_dynamic(); ++n) {
    EXPECT_GT(sys.position(n).z(), std::min(1.8f * r, 2 * r - sink)) << "particle " << sys.ids()[n];
    EXPECT_LT(sys.position(n).z(), 2.02f * r) << "particle " << sys.ids()[n];
    EXPECT_LT(sys.velocity(n).norm(), 0.01f) << "particle " << sys.ids()[n];
  }
}

TEST_P(BySolver, HeadOnCollisionConservesMomentum) {
  ParticleSystem sys(FreeSpace(GetParam()));
  const Vector3f v0(0.6f, 0.02f, 0.0f), v1(-0.3f, 0.0f, 0.01f);
  sys.AddDynamic({Vector3f(-0.1f, 0.0f, 0.0f), Vector3f(0.1f, 0.004f, 0.0f)}, {v0, v1});
  const Eigen::Vector3d p0 = (v0 + v1).cast<double>();
  for (int s = 0; s < 30; ++s) {
    sys.Step();
    EXPECT_LT((sys.Stats().momentum - p0).norm(), 1e-5) << "step " << s;
  }
  // They met (the contact lasts less than a step) and bounced: the left one (id 0) is still on
  // the left, not through the other, and they now fly apart.
  Vector3f left_p, right_p, left_v, right_v;
  for (int n = 0; n < 2; ++n) {
    (sys.ids()[n] == 0 ? left_p : right_p) = sys.position(n);
    (sys.ids()[n] == 0 ? left_v : right_v) = sys.velocity(n);
  }
  EXPECT_LT(left_p.x(), right_p.x());
  if (soft()) {
    // The soft solver's contacts are inelastic (its relax pass keeps no velocity from the
    // spring pushing the overlap apart): they end moving together, not apart, and no faster
    // than they came.
    const Vector3f n = (right_p - left_p).normalized();
    EXPECT_GE((right_v - left_v).dot(n), -1e-4f);
    EXPECT_LE(sys.Stats().kinetic_energy, 0.5 * (v0.squaredNorm() + v1.squaredNorm()));
  } else {
    EXPECT_LT(left_v.x(), right_v.x());
    EXPECT_LT(left_v.x(), 0.0f);  // it came in at +0.6 m/s
  }
}

double CollisionEnergyRatio(float damping, float shear) {
  ParticleOptions o = FreeSpace();
  o.damping = damping;
  o.shear = shear;
  ParticleSystem sys(o);
  sys.AddDynamic({Vector3f(-0.05f, 0, 0), Vector3f(0.05f, 0.005f, 0)},
                 {Vector3f(0.5f, 0, 0), Vector3f(-0.5f, 0, 0)});
  const double e0 = sys.Stats().kinetic_energy;
  for (int s = 0; s < 20; ++s) sys.Step();
  return sys.Stats().kinetic_energy / e0;
}

TEST(Particles, DampingDissipatesEnergy) {
  const double elastic = CollisionEnergyRatio(0, 0);
  const double damped = CollisionEnergyRatio(25, 4);
  // Springs alone give the energy back (up to the integrator's error at contact onset).
  EXPECT_NEAR(elastic, 1.0, 0.15);
  EXPECT_LT(damped, 0.8 * elastic);
  EXPECT_GT(damped, 0.0);
  // A heap dropped into the box: total energy (kinetic + potential) only goes down.
  const ParticleOptions o = InBox(ParticleOptions());
  ParticleSystem sys(o);
  DropHeap(sys, 300);
  auto total = [&] {
    const ParticleStats st = sys.Stats();
    return st.kinetic_energy + st.potential_energy;
  };
  // Kinetic + potential energy leaves out what the contact springs hold while the heap is
  // compressed, so it may rise briefly on a rebound; over the fall it must drop, and at rest it
  // must stay put (no energy creeping in from the integrator).
  const double start = total();
  for (int s = 0; s < 60; ++s) sys.Step();
  const double settled = total();
  EXPECT_LT(settled, start - 0.05 * 9.81 * 300);  // the heap fell at least 5 cm on average
  for (int s = 0; s < 30; ++s) {
    sys.Step();
    EXPECT_NEAR(total(), settled, 0.002 * std::abs(settled)) << "step " << s;
  }
  EXPECT_LT(sys.Stats().max_speed_mps, 0.05);  // at rest after 3 s
}

TEST_P(BySolver, StayInsideTheBounds) {
  ParticleOptions o = Defaults(GetParam());
  o.bounds_min_m = Vector3f(-0.1f, -0.08f, 0.0f);
  o.bounds_max_m = Vector3f(0.1f, 0.08f, 0.2f);
  ParticleSystem sys(o);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1, 1);
  std::vector<Vector3f> p, v;
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 6; ++j)
      for (int k = 0; k < 2; ++k) {  // two layers: the heap's weight does not squash the floor contacts
        p.emplace_back(-0.08f + i * 0.022f, -0.06f + j * 0.022f, 0.02f + k * 0.1f);
        v.push_back(Vector3f(u(rng), u(rng), u(rng)).normalized() * 0.85f);
      }
  sys.AddDynamic(p, v);
  const float r = o.radius_m;
  for (int s = 0; s < 90; ++s) {
    sys.Step();
    for (int n = 0; n < sys.num_dynamic(); ++n) {
      const Vector3f q = sys.position(n);
      ASSERT_TRUE(q.allFinite() && (q.array() >= o.bounds_min_m.array()).all() &&
                  (q.array() <= o.bounds_max_m.array()).all())
          << "step " << s << " particle " << sys.ids()[n] << " at " << q.transpose();
    }
  }
  // After 3 s the heap rests against the walls: no centre closer to a wall than 0.8 radius, or
  // twice the sink g / spring less than a radius for a softer spring (the wall springs hold
  // them; the hard clamp at the bounds only catches violent impacts).
  const float margin = std::min(0.8f * r, r - 2 * o.gravity_mps2.norm() / o.spring);
  for (int n = 0; n < sys.num_dynamic(); ++n) {
    const Vector3f q = sys.position(n);
    EXPECT_TRUE((q.array() > o.bounds_min_m.array() + margin).all() &&
                (q.array() < o.bounds_max_m.array() - margin).all())
        << "particle " << sys.ids()[n] << " at " << q.transpose();
    EXPECT_LT(sys.velocity(n).norm(), 0.05f);
  }
}

TEST_P(BySolver, MovingForegroundPushesRestingParticles) {
  ParticleOptions o = Defaults(GetParam());
  o.bounds_min_m = Vector3f(-0.3f, -0.2f, 0.0f);
  o.bounds_max_m = Vector3f(0.5f, 0.2f, 0.3f);
  const float r = o.radius_m;
  ParticleSystem sys(o);
  // A row of five particles resting on the floor wall along x.
  std::vector<Vector3f> row;
  for (int i = 0; i < 5; ++i) row.emplace_back(0.05f + i * 0.025f, 0.0f, r);
  sys.AddDynamic(row, std::vector<Vector3f>(row.size(), Vector3f::Zero()));
  for (int s = 0; s < 30; ++s) sys.Step();
  double mean_x0 = 0;
  for (int n = 0; n < 5; ++n) mean_x0 += sys.position(n).x() / 5;
  // A kinematic "hand": a 1 cm-spaced patch in the y-z plane sweeping +x at 0.3 m/s, updated
  // every frame with velocities estimated from the previous frame's points.
  const float speed = 0.3f, dt = o.dt_s;
  auto patch = [&](float x) {
    std::vector<Vector3f> p;
    for (int j = -4; j <= 4; ++j)
      for (int k = 0; k <= 6; ++k) p.emplace_back(x, j * 0.01f, 0.002f + k * 0.01f);
    return p;
  };
  float hand_x = -0.1f;
  for (int s = 0; s < 30; ++s) {  // 1 s: the hand ends at x = 0.2
    hand_x += speed * dt;
    sys.SetForeground(patch(hand_x), dt);
    if (s > 0) {
      ASSERT_GT(sys.num_foreground(), 0);
      for (int n = 0; n < sys.num_foreground(); ++n)
        ASSERT_NEAR((sys.foreground_velocity(n) - Vector3f(speed, 0, 0)).norm(), 0.0, 1e-3);
    }
    sys.Step();
  }
  double mean_x1 = 0;
  for (int n = 0; n < 5; ++n) {
    mean_x1 += sys.position(n).x() / 5;
    EXPECT_GT(sys.position(n).x(), hand_x + r) << "particle " << sys.ids()[n] << " is behind the hand";
  }
  EXPECT_GT(mean_x1 - mean_x0, 0.05) << "the particles were not pushed";
  // Without the hand nothing moves them.
  sys.ClearForeground();
  EXPECT_EQ(sys.num_foreground(), 0);
}

// A resting lattice on the floor and a few particles thrown into it: the thrown ones are fast
// (no lists), the lattice uses lists.
void LatticeAndProjectiles(ParticleSystem& sys) {
  std::vector<Vector3f> p, v;
  for (int i = 0; i < 20; ++i)
    for (int j = 0; j < 20; ++j) {
      p.emplace_back(-0.2f + i * 0.021f, -0.2f + j * 0.021f, 0.0101f);
      v.push_back(Vector3f::Zero());
    }
  for (int k = 0; k < 8; ++k) {
    p.emplace_back(-0.3f, -0.18f + k * 0.045f, 0.012f);
    v.emplace_back(0.6f, 0.05f * (k % 3), 0.0f);
  }
  sys.AddDynamic(p, v);
}

// Steps both systems `steps` times; returns the most particles b had on the fast path.
int StepBoth(ParticleSystem& a, ParticleSystem& b, int steps) {
  int fast_seen = 0;
  for (int s = 0; s < steps; ++s) {
    a.Step();
    b.Step();
    fast_seen = std::max(fast_seen, b.num_fast());
  }
  return fast_seen;
}

TEST(Particles, NeighbourListsAndFastParticlesMatchFreshGridQueries) {
  ParticleOptions fresh;
  fresh.bounds_min_m = Vector3f(-0.35f, -0.3f, 0.0f);
  fresh.bounds_max_m = Vector3f(0.35f, 0.3f, 0.3f);
  fresh.sleep_speed_mps = 0;
  ParticleOptions listed = fresh;
  fresh.neighbour_skin_m = 0;  // lists rebuilt from the grid every sub-step, nobody fast
  ParticleSystem a(fresh), b(listed);
  LatticeAndProjectiles(a);
  LatticeAndProjectiles(b);
  const int fast_seen = StepBoth(a, b, 15);  // 0.5 s: the projectiles plough into the lattice
  EXPECT_EQ(a.num_fast(), 0);
  EXPECT_GT(fast_seen, 0) << "the fast path was not exercised";
  EXPECT_LT(b.neighbour_rebuilds(), a.neighbour_rebuilds() / 2);
  // Same contacts, summed in another order: the same motion up to rounding.
  std::vector<Vector3f> pa(a.num_dynamic()), pb(b.num_dynamic());
  for (int n = 0; n < a.num_dynamic(); ++n) pa[a.ids()[n]] = a.position(n);
  for (int n = 0; n < b.num_dynamic(); ++n) pb[b.ids()[n]] = b.position(n);
  float worst = 0, moved = 0;
  for (std::size_t i = 0; i < pa.size(); ++i) {
    worst = std::max(worst, (pa[i] - pb[i]).norm());
    if (i < 400) moved = std::max(moved, std::abs(pa[i].x() - (-0.2f + (i / 20) * 0.021f)));
  }
  EXPECT_GT(moved, 0.01f) << "the projectiles did not reach the lattice";
  EXPECT_LT(worst, 1e-4f);
}

// Particles too slow for the fast path at a rebuild that then move half the skin go on it
// (MoveFarToFastPath) instead of forcing a rebuild of every list, although the resting
// lattice's lists still hold them (those entries are masked): four sliders at 0.1 m/s, listed
// by the lattice's edge at the first build, run into it. The motion is the same as with a
// fresh grid query every sub-step, with a handful of rebuilds instead of one per sub-step.
TEST(Particles, ParticlesThatMoveHalfTheSkinGoOnTheFastPath) {
  ParticleOptions fresh;
  fresh.bounds_min_m = Vector3f(-0.35f, -0.3f, 0.0f);
  fresh.bounds_max_m = Vector3f(0.35f, 0.3f, 0.3f);
  fresh.sleep_speed_mps = 0;
  ParticleOptions listed = fresh;
  fresh.neighbour_skin_m = 0;
  std::vector<Vector3f> p, v;
  for (int i = 0; i < 20; ++i)
    for (int j = 0; j < 20; ++j) {
      p.emplace_back(-0.2f + i * 0.021f, -0.2f + j * 0.021f, 0.0101f);
      v.push_back(Vector3f::Zero());
    }
  const float edge = -0.2f + 19 * 0.021f;
  for (int k = 0; k < 4; ++k) {  // 23 mm from an edge particle: within the cut-off, not touching
    p.emplace_back(edge + 0.023f, -0.2f + (4 * k + 2) * 0.021f, 0.0101f);
    v.emplace_back(-0.1f, 0.0f, 0.0f);  // under the 0.15 m/s that makes a particle fast
  }
  ParticleSystem a(fresh), b(listed);
  a.AddDynamic(p, v);
  b.AddDynamic(p, v);
  const int64_t built = b.neighbour_rebuilds();
  const int fast_seen = StepBoth(a, b, 15);
  EXPECT_GE(fast_seen, 4) << "the sliders did not go on the fast path";
  EXPECT_LT(b.neighbour_rebuilds() - built, 15) << "rebuilds instead of the fast path";
  std::vector<Vector3f> pa(a.num_dynamic()), pb(b.num_dynamic());
  for (int n = 0; n < a.num_dynamic(); ++n) pa[a.ids()[n]] = a.position(n);
  for (int n = 0; n < b.num_dynamic(); ++n) pb[b.ids()[n]] = b.position(n);
  float worst = 0, pushed = 0;
  for (std::size_t i = 0; i < pa.size(); ++i) {
    worst = std::max(worst, (pa[i] - pb[i]).norm());
    if (i < 400) pushed = std::max(pushed, std::abs(pa[i].x() - (-0.2f + (i / 20) * 0.021f)));
  }
  EXPECT_GT(pushed, 0.001f) << "the sliders did not reach the lattice";
  EXPECT_LT(worst, 1e-4f);
}

// Particles sliding over a static plane: their static neighbours are cached between rebuilds
// (re-queried only once a particle has moved half the skin from where they were cached), and
// the motion is the same as with a fresh grid query every sub-step.
TEST(Particles, CachedStaticNeighboursMatchFreshGridQueries) {
  ParticleOptions fresh;
  fresh.bounds_min_m = Vector3f(-0.3f, -0.3f, -0.1f);
  fresh.bounds_max_m = Vector3f(0.3f, 0.3f, 0.3f);
  fresh.sleep_speed_mps = 0;
  ParticleOptions listed = fresh;
  fresh.neighbour_skin_m = 0;
  const float r = fresh.radius_m;
  std::vector<Vector3f> p, v;
  for (int i = 0; i < 10; ++i)
    for (int j = 0; j < 10; ++j) {
      p.emplace_back(-0.12f + i * 0.025f, -0.12f + j * 0.025f, 2.05f * r);
      v.emplace_back(0.12f * (i % 3) - 0.12f, 0.1f * (j % 2), 0.0f);  // sliding, a few mm per step
    }
  ParticleSystem a(fresh), b(listed);
  for (ParticleSystem* sys : {&a, &b}) {
    sys->SetStatic(StaticPlane(0.0f, 0.78f * r, 0.25f));
    sys->AddDynamic(p, v);
  }
  for (int s = 0; s < 15; ++s) {
    a.Step();
    b.Step();
  }
  EXPECT_LT(b.neighbour_rebuilds(), a.neighbour_rebuilds() / 2);
  std::vector<Vector3f> pa(p.size()), pb(p.size());
  for (int n = 0; n < a.num_dynamic(); ++n) pa[a.ids()[n]] = a.position(n);
  for (int n = 0; n < b.num_dynamic(); ++n) pb[b.ids()[n]] = b.position(n);
  float worst = 0, moved = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    worst = std::max(worst, (pa[i] - pb[i]).norm());
    moved = std::max(moved, (pa[i] - p[i]).head<2>().norm());
  }
  EXPECT_GT(moved, listed.neighbour_skin_m) << "nothing moved far enough to refresh its static neighbours";
  EXPECT_LT(worst, 1e-4f);
  for (std::size_t i = 0; i < p.size(); ++i) EXPECT_GT(pb[i].z(), 1.5f * r) << i;  // on the plane
}

// A particle inside two dense spherical shells of resting foreground points (radii 2r + 1 mm
// and 2r + 3.5 mm, about 3 mm apart: some 1,400 within the list cut-off, far beyond the initial
// list capacity) moves towards +x at 5 cm/s. The lists grow to hold them all, and the list
// built at the start (no rebuild before the particle has moved half the skin) holds the
// points it runs into: it bounces back within a couple of millimetres. A list that lost the
// shells' +x side (the last entries in cell order) would let it run on past them.
TEST(Particles, DenseForegroundListsGrowAndStayComplete) {
  ParticleOptions o = FreeSpace();
  o.sleep_speed_mps = 0;
  const float r = o.radius_m;
  std::vector<Vector3f> shells;
  for (const float radius : {2 * r + 0.001f, 2 * r + 0.0035f}) {
    const int n = static_cast<int>(4 * 3.14159f * radius * radius / (0.003f * 0.003f));
    for (int k = 0; k < n; ++k) {  // a Fibonacci sphere: evenly spread points
      const float z = 1 - (2 * k + 1.0f) / n, rho = std::sqrt(1 - z * z);
      const float phi = 2.39996323f * k;
      shells.push_back(radius * Vector3f(rho * std::cos(phi), rho * std::sin(phi), z));
    }
  }
  ASSERT_GT(shells.size(), 1000u);
  ParticleSystem sys(o);
  sys.SetForeground(shells, std::vector<Vector3f>(shells.size(), Vector3f::Zero()));
  sys.AddDynamic({Vector3f::Zero()}, {Vector3f(0.05f, 0, 0)});
  float most_x = 0, least_vx = 1;
  for (int s = 0; s < 6; ++s) {  // 0.2 s: 1 cm at 5 cm/s without the shells
    sys.Step();
    most_x = std::max(most_x, sys.position(0).x());
    least_vx = std::min(least_vx, sys.velocity(0).x());
  }
  EXPECT_LT(most_x, 0.002f) << "it ran through the shells";
  EXPECT_LT(least_vx, 0.0f) << "it never bounced back";
  EXPECT_LT(std::abs(sys.position(0).y()) + std::abs(sys.position(0).z()), 5e-4f);
}

TEST(Particles, FastParticlesConserveMomentum) {
  ParticleOptions o = FreeSpace();
  o.sleep_speed_mps = 0;
  o.bounds_min_m = Vector3f(-0.35f, -0.3f, -0.1f);
  o.bounds_max_m = Vector3f(0.35f, 0.3f, 0.1f);
  ParticleSystem sys(o);
  LatticeAndProjectiles(sys);  // no gravity: the lattice floats, the walls are not touched
  Eigen::Vector3d p0 = sys.Stats().momentum;
  int fast_seen = 0;
  for (int s = 0; s < 20; ++s) {
    sys.Step();
    fast_seen = std::max(fast_seen, sys.num_fast());
    ASSERT_LT((sys.Stats().momentum - p0).norm(), 1e-4) << "step " << s;
  }
  EXPECT_GT(fast_seen, 0);
  EXPECT_GT(sys.Stats().kinetic_energy, 0.0);
}

// The fast path runs in parts on all threads, each part putting its reactions into its own
// row: two runs of the same impact are bit-identical whatever the scheduling.
TEST(Particles, FastPathRunsAreDeterministic) {
  ParticleOptions o;
  o.bounds_min_m = Vector3f(-0.35f, -0.3f, 0.0f);
  o.bounds_max_m = Vector3f(0.35f, 0.3f, 0.3f);
  ParticleSystem a(o), b(o);
  LatticeAndProjectiles(a);
  LatticeAndProjectiles(b);
  const int fast_seen = StepBoth(a, b, 15);
  EXPECT_GT(fast_seen, 0) << "the fast path was not exercised";
  ASSERT_EQ(a.num_dynamic(), b.num_dynamic());
  for (int n = 0; n < a.num_dynamic(); ++n) {
    ASSERT_EQ(a.ids()[n], b.ids()[n]);
    ASSERT_EQ(a.position(n), b.position(n)) << "slot " << n;
  }
}

TEST_P(BySolver, SleepingParticlesWakeWhenPushed) {
  ParticleOptions o = Defaults(GetParam());
  o.bounds_min_m = Vector3f(-0.3f, -0.2f, 0.0f);
  o.bounds_max_m = Vector3f(0.5f, 0.2f, 0.3f);
  const float r = o.radius_m;
  ParticleSystem sys(o);
  std::vector<Vector3f> row;
  for (int i = 0; i < 5; ++i) row.emplace_back(0.05f + i * 0.025f, 0.0f, r);
  sys.AddDynamic(row, std::vector<Vector3f>(row.size(), Vector3f::Zero()));
  for (int s = 0; s < 30; ++s) sys.Step();
  EXPECT_EQ(sys.Stats().num_asleep, 5) << "resting particles should sleep after 1 s";
  for (int n = 0; n < 5; ++n) EXPECT_EQ(sys.velocity(n), Vector3f::Zero());
  double mean_x0 = 0;
  for (int n = 0; n < 5; ++n) mean_x0 += sys.position(n).x() / 5;
  // Asleep, nothing changes them.
  const int64_t rebuilds = sys.neighbour_rebuilds();
  for (int s = 0; s < 10; ++s) sys.Step();
  EXPECT_EQ(sys.neighbour_rebuilds(), rebuilds);
  double mean_x_still = 0;
  for (int n = 0; n < 5; ++n) mean_x_still += sys.position(n).x() / 5;
  EXPECT_EQ(mean_x_still, mean_x0);
  // The hand of MovingForegroundPushesRestingParticles: the first particle it reaches wakes,
  // pushes the next, which wakes, and so on.
  const float speed = 0.3f, dt = o.dt_s;
  float hand_x = -0.1f;
  int fewest_asleep = 5;
  for (int s = 0; s < 30; ++s) {
    hand_x += speed * dt;
    std::vector<Vector3f> p;
    for (int j = -4; j <= 4; ++j)
      for (int k = 0; k <= 6; ++k) p.emplace_back(hand_x, j * 0.01f, 0.002f + k * 0.01f);
    sys.SetForeground(p, dt);
    sys.Step();
    fewest_asleep = std::min(fewest_asleep, sys.Stats().num_asleep);
  }
  EXPECT_EQ(fewest_asleep, 0);
  double mean_x1 = 0;
  for (int n = 0; n < 5; ++n) {
    mean_x1 += sys.position(n).x() / 5;
    EXPECT_GT(sys.position(n).x(), hand_x + r) << "particle " << sys.ids()[n] << " is behind the hand";
  }
  EXPECT_GT(mean_x1 - mean_x0, 0.05) << "the particles were not pushed";
  // And a sleeping heap wakes when a particle is dropped on it.
  sys.ClearForeground();
  for (int s = 0; s < 60; ++s) sys.Step();
  ASSERT_EQ(sys.Stats().num_asleep, 5);
  const Vector3f top = sys.position(2) + Vector3f(0.003f, 0, 0.1f);
  sys.AddDynamic({top}, {Vector3f::Zero()});
  int most_awake = 0;
  for (int s = 0; s < 15; ++s) {
    sys.Step();
    most_awake = std::max(most_awake, sys.num_dynamic() - sys.Stats().num_asleep);
  }
  EXPECT_GE(most_awake, 2) << "the particle it hit did not wake";
}

TEST(Particles, SleepingHeapSettlesAndHoldsItsEnergy) {
  const ParticleOptions o = InBox(ParticleOptions());
  ParticleSystem sys(o);
  DropHeap(sys, 300);
  auto total = [&] {
    const ParticleStats st = sys.Stats();
    return st.kinetic_energy + st.potential_energy;
  };
  const double start = total();
  double highest = start;
  for (int s = 0; s < 150; ++s) {  // 5 s
    sys.Step();
    highest = std::max(highest, total());
  }
  // Sleeping only removes energy (it zeroes slow velocities): never more than at the start.
  EXPECT_LE(highest, start + 1e-3 * std::abs(start));
  EXPECT_LT(total(), start - 0.05 * 9.81 * 300);
  const ParticleStats st = sys.Stats();
  EXPECT_GT(st.num_asleep, 270) << "the heap did not go to sleep";
  EXPECT_LT(st.max_speed_mps, 0.05);
  // The bottom layer carries the heap (about 1 mm of spring per layer above it) but none has
  // been pushed through the floor.
  float lowest = 1;
  for (int n = 0; n < sys.num_dynamic(); ++n) lowest = std::min(lowest, sys.position(n).z());
  EXPECT_GT(lowest, 0.5f * o.radius_m);
  // Asleep, it stays exactly where it is.
  const double settled = total();
  for (int s = 0; s < 30; ++s) sys.Step();
  EXPECT_NEAR(total(), settled, 1e-3 * std::abs(settled));
}

// The soft solver's collisions: no energy from nowhere without damping, and damping takes a
// good part of it.
double SoftCollisionEnergyRatio(float damping, float shear) {
  ParticleOptions o = FreeSpace(ContactSolver::kSoft);
  o.damping = damping;
  o.shear = shear;
  ParticleSystem sys(o);
  sys.AddDynamic({Vector3f(-0.05f, 0, 0), Vector3f(0.05f, 0.005f, 0)},
                 {Vector3f(0.5f, 0, 0), Vector3f(-0.5f, 0, 0)});
  const double e0 = sys.Stats().kinetic_energy;
  for (int s = 0; s < 20; ++s) sys.Step();
  return sys.Stats().kinetic_energy / e0;
}

TEST(SoftSolver, CollisionsNeverGainEnergyAndDampingDissipates) {
  const double undamped = SoftCollisionEnergyRatio(0, 0);
  const double damped = SoftCollisionEnergyRatio(25, 4);
  EXPECT_LE(undamped, 1.0);
  EXPECT_GT(undamped, 0.0);  // they bounced (some of the energy comes back)
  EXPECT_LT(damped, 0.8);
}

// The soft solver's heap: 100 particles dropped into a 20 x 20 cm box (one layer once landed:
// its 4 Jacobi iterations per sub-step do not carry deep stacks, see docs/particles.md) fall,
// never gain energy, rest by the contacts alone with sleeping off and fall asleep with it on.
TEST(SoftSolver, DroppedLayerFallsRestsAndSleeps) {
  for (const bool sleeping : {false, true}) {
    ParticleOptions o = InBox(ParticleOptions::Soft());
    if (!sleeping) o.sleep_speed_mps = 0;
    // The explicit solver would need four times the sub-steps for this spring.
    ParticleOptions explicit_o = o;
    explicit_o.solver = ContactSolver::kExplicit;
    EXPECT_THROW(explicit_o.Check(), Error);
    ParticleSystem sys(o);
    DropHeap(sys, 100);
    auto total = [&] {
      const ParticleStats st = sys.Stats();
      return st.kinetic_energy + st.potential_energy;
    };
    const double start = total();
    double highest = start;
    for (int s = 0; s < 90; ++s) {
      sys.Step();
      highest = std::max(highest, total());
    }
    EXPECT_LE(highest, start + 1e-3 * std::abs(start));
    const double settled = total();
    EXPECT_LT(settled, start - 0.1 * 9.81 * 100);  // they fell at least 10 cm on average
    float lowest = 1;
    for (int n = 0; n < sys.num_dynamic(); ++n) lowest = std::min(lowest, sys.position(n).z());
    EXPECT_GT(lowest, o.radius_m - 1.5f * 9.81f / o.spring);
    for (int s = 0; s < 30; ++s) {
      sys.Step();
      EXPECT_NEAR(total(), settled, 0.002 * std::abs(settled)) << "step " << s;
    }
    EXPECT_LT(sys.Stats().max_speed_mps, 0.01);
    if (sleeping) {
      EXPECT_EQ(sys.Stats().num_asleep, 100);
    }
  }
}

// The impulses a contact has built up survive a rebuild of the lists (they are carried by
// particle): a resting stack whose lists are rebuilt every frame stays where it is. Without
// the carry-over every rebuild starts the contacts from zero and the stack sags.
TEST(SoftSolver, CarriedImpulsesHoldAStackThroughRebuilds) {
  ParticleOptions o = ParticleOptions::Soft();
  o.sleep_speed_mps = 0;
  o.bounds_min_m = Vector3f(-0.1f, -0.1f, 0.0f);
  o.bounds_max_m = Vector3f(0.1f, 0.1f, 0.3f);
  const float r = o.radius_m;
  ParticleSystem sys(o);
  std::vector<Vector3f> p;
  for (int k = 0; k < 4; ++k) p.emplace_back(0.0f, 0.0f, r + k * 2.0f * r);  // a column of four
  sys.AddDynamic(p, std::vector<Vector3f>(p.size(), Vector3f::Zero()));
  for (int s = 0; s < 60; ++s) sys.Step();  // 2 s to settle
  const std::vector<Vector3f> before = sys.Positions();
  const std::vector<uint32_t> ids_before(sys.ids().begin(), sys.ids().begin() + sys.num_dynamic());
  const int64_t rebuilds = sys.neighbour_rebuilds();
  for (int s = 0; s < 30; ++s) {
    sys.ClearForeground();  // forces a rebuild
    sys.Step();
  }
  EXPECT_GE(sys.neighbour_rebuilds() - rebuilds, 30);
  std::vector<Vector3f> by_id_before(p.size()), by_id_after(p.size());
  for (std::size_t n = 0; n < p.size(); ++n) by_id_before[ids_before[n]] = before[n];
  for (int n = 0; n < sys.num_dynamic(); ++n) by_id_after[sys.ids()[n]] = sys.position(n);
  float worst = 0;
  for (std::size_t i = 0; i < p.size(); ++i) worst = std::max(worst, (by_id_after[i] - by_id_before[i]).norm());
  EXPECT_LT(worst, 2e-4f) << "the stack moved through the rebuilds";
}

// Two 4x4x4 clusters (lattice spacing `spacing` radii) thrown at each other in free space: ids
// 0-63 at +0.5 m/s in x, ids 64-127 at -0.3 m/s and slightly offset in y. Steps 20 times,
// checking after each step that the momentum is what it was, and that the lists were rebuilt
// as the clusters passed through each other; returns the two clusters' mean x velocities.
std::pair<double, double> CollideClusters(ParticleSystem& sys, float spacing) {
  std::vector<Vector3f> p, v;
  const float r = sys.options().radius_m;
  for (int side = 0; side < 2; ++side)
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j)
        for (int k = 0; k < 4; ++k) {
          p.emplace_back((side ? 0.03f : -0.12f) + i * spacing * r,
                         j * spacing * r + side * 0.007f, k * spacing * r);
          v.emplace_back(side ? -0.3f : 0.5f, side ? 0.02f : 0.0f, 0.0f);
        }
  sys.AddDynamic(p, v);
  const Eigen::Vector3d p0 = sys.Stats().momentum;
  const int64_t rebuilds = sys.neighbour_rebuilds();
  for (int s = 0; s < 20; ++s) {
    sys.Step();
    EXPECT_LT((sys.Stats().momentum - p0).norm(), 1e-4) << "step " << s;
  }
  EXPECT_GT(sys.neighbour_rebuilds() - rebuilds, 10);
  double mean0 = 0, mean1 = 0;
  for (int n = 0; n < sys.num_dynamic(); ++n)
    (sys.ids()[n] < 64 ? mean0 : mean1) += sys.velocity(n).x() / 64;
  return {mean0, mean1};
}

// Two clusters colliding in free space with the lists rebuilt as they move (impulses carried
// over each rebuild): momentum stays what it was.
TEST(SoftSolver, ClusterCollisionConservesMomentum) {
  ParticleOptions o = FreeSpace(ContactSolver::kSoft);
  o.sleep_speed_mps = 0;
  ParticleSystem sys(o);
  // They met: the first cluster no longer moves as it came in.
  EXPECT_LT(CollideClusters(sys, 2.05f).first, 0.3);
}

// The explicit sub-step evaluates each dynamic pair once (by the lower slot, which hands the
// reaction to the other, summed per part of the particles): two 64-particle clusters colliding
// in free space keep their momentum through the rebuilds, and the pairs act on both sides.
TEST(Particles, ClusterCollisionConservesMomentumWithHalfLists) {
  ParticleOptions o = FreeSpace();
  o.sleep_speed_mps = 0;
  ParticleSystem sys(o);
  const auto [mean0, mean1] = CollideClusters(sys, 2.02f);
  EXPECT_LT(mean0, 0.3);   // the first cluster was slowed ...
  EXPECT_GT(mean1, -0.2);  // ... and the second one pushed back by the same pairs
}

// A crowd moving fast gets lists without a skin, which hold of the neighbours in lower slots
// only the sleeping ones: a layer falling onto a sleeping layer (each particle straight above
// one of it, so in a higher slot of the same cell column) lands on it and wakes it.
TEST(Particles, CrowdFallingOntoASleepingLayerLandsOnIt) {
  ParticleOptions o;
  o.bounds_min_m = Vector3f(-0.15f, -0.15f, 0.0f);
  o.bounds_max_m = Vector3f(0.15f, 0.15f, 0.2f);
  const float r = o.radius_m;
  ParticleSystem sys(o);
  std::vector<Vector3f> layer, crowd;
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) {
      layer.emplace_back(-0.1f + 0.025f * i, -0.1f + 0.025f * j, r);
      crowd.emplace_back(layer.back() + Vector3f(0, 0, 2 * r + 0.03f));  // 3 cm above it
    }
  sys.AddDynamic(layer, std::vector<Vector3f>(layer.size(), Vector3f::Zero()));
  for (int s = 0; s < 30; ++s) sys.Step();
  ASSERT_EQ(sys.Stats().num_asleep, 64);
  sys.AddDynamic(crowd, std::vector<Vector3f>(crowd.size(), Vector3f::Zero()));
  int64_t most_rebuilds = 0;
  int most_awake = 0;
  float closest = 1;
  for (int s = 0; s < 20; ++s) {
    const int64_t before = sys.neighbour_rebuilds();
    sys.Step();
    most_rebuilds = std::max(most_rebuilds, sys.neighbour_rebuilds() - before);
    most_awake = std::max(most_awake, sys.num_dynamic() - sys.Stats().num_asleep);
    for (int a = 0; a < sys.num_dynamic(); ++a)
      for (int b = a + 1; b < sys.num_dynamic(); ++b)
        closest = std::min(closest, (sys.position(a) - sys.position(b)).norm());
  }
  EXPECT_EQ(most_rebuilds, o.substeps) << "the crowd never got lists without a skin";
  EXPECT_GT(closest, r) << "a falling particle went into a sleeping one";
  EXPECT_GT(most_awake, 64) << "the sleeping layer never woke";
}

// step_times() accounts for every sub-step and splits it into its parts (the rebuilds of a
// falling heap, the passes); ResetStepTimes() starts the sums again.
TEST(Particles, StepTimesAccountForEverySubStep) {
  const ParticleOptions o = InBox(ParticleOptions());
  ParticleSystem sys(o);
  DropHeap(sys, 300);
  for (int s = 0; s < 5; ++s) sys.Step();
  const StepTimes& t = sys.step_times();
  EXPECT_EQ(t.substeps, 5 * o.substeps);
  EXPECT_GT(sys.neighbour_rebuilds(), 0);
  EXPECT_GT(t.rebin_ms, 0.0);
  EXPECT_GT(t.lists_ms, 0.0);
  EXPECT_GT(t.contact_ms, 0.0);
  EXPECT_GT(t.integrate_ms, 0.0);
  EXPECT_GE(t.fast_ms, 0.0);
  EXPECT_GE(t.other_ms, 0.0);
  sys.ResetStepTimes();
  EXPECT_EQ(sys.step_times().substeps, 0);
  EXPECT_EQ(sys.step_times().contact_ms, 0.0);
  sys.Step();
  EXPECT_EQ(sys.step_times().substeps, o.substeps);
}

TEST(Particles, SpawnFillsABoxAndRejectsTooMany) {
  ParticleOptions o;
  o.bounds_min_m = Vector3f(-0.2f, -0.2f, 0.0f);
  o.bounds_max_m = Vector3f(0.2f, 0.2f, 0.4f);
  ParticleSystem sys(o);
  sys.Spawn(Vector3f(-0.1f, -0.1f, 0.1f), Vector3f(0.1f, 0.1f, 0.3f), 500, 3);
  EXPECT_EQ(sys.num_dynamic(), 500);
  const std::vector<Vector3f> p = sys.Positions();
  float closest = 1;
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j) closest = std::min(closest, (p[i] - p[j]).norm());
  EXPECT_GT(closest, 2 * o.radius_m);  // no overlaps at spawn
  std::set<uint32_t> ids(sys.ids().begin(), sys.ids().begin() + sys.num_dynamic());
  EXPECT_EQ(ids.size(), 500u);
  EXPECT_THROW(sys.Spawn(Vector3f(-0.1f, -0.1f, 0.1f), Vector3f(-0.05f, -0.05f, 0.15f), 100), Error);
}

TEST(Particles, BadOptionsAndInputsThrow) {
  auto bad = [](auto change) {
    ParticleOptions o;
    change(o);
    EXPECT_THROW(o.Check(), Error);
    EXPECT_THROW(ParticleSystem{o}, Error);
  };
  bad([](ParticleOptions& o) { o.radius_m = 0; });
  bad([](ParticleOptions& o) { o.radius_m = NAN; });
  bad([](ParticleOptions& o) { o.spring = -1; });
  bad([](ParticleOptions& o) { o.damping = -1; });
  bad([](ParticleOptions& o) { o.substeps = 0; });
  bad([](ParticleOptions& o) { o.substeps = 1; });  // h too long for the spring
  bad([](ParticleOptions& o) { o.gravity_mps2.y() = INFINITY; });
  bad([](ParticleOptions& o) { o.bounds_max_m.x() = o.bounds_min_m.x(); });
  bad([](ParticleOptions& o) { o.max_speed_mps = 1.0f; });  // pushes through a contact
  bad([](ParticleOptions& o) { o.damping = 100; });         // too stiff damping for h
  bad([](ParticleOptions& o) { o.max_dynamic = 0; });
  bad([](ParticleOptions& o) { o.neighbour_skin_m = -0.001f; });
  bad([](ParticleOptions& o) { o.neighbour_skin_m = 0.03f; });  // more than a diameter
  bad([](ParticleOptions& o) { o.sleep_speed_mps = NAN; });
  bad([](ParticleOptions& o) { o.sleep_time_s = -1; });
  bad([](ParticleOptions& o) { o.sleep_time_s = 100; });
  bad([](ParticleOptions& o) {
    o.radius_m = 0.0005f;  // 2000^3 cells over the default bounds
    o.max_speed_mps = 0.04f;
  });
  bad([](ParticleOptions& o) {
    o = ParticleOptions::Soft();
    o.iterations = 0;
  });
  bad([](ParticleOptions& o) {
    o = ParticleOptions::Soft();
    o.substeps = 1;  // 0.9 m/s * 33 ms = 3 cm per sub-step: more than a diameter
  });
  bad([](ParticleOptions& o) {
    o = ParticleOptions::Soft();
    o.solver = static_cast<ContactSolver>(7);
  });
  EXPECT_NO_THROW(ParticleOptions().Check());
  EXPECT_NO_THROW(ParticleOptions::Soft().Check());

  ParticleOptions o = FreeSpace();
  o.max_dynamic = 2;
  o.max_foreground = 1;
  ParticleSystem sys(o);
  EXPECT_THROW(sys.AddDynamic({Vector3f(0, 0, 2)}, {Vector3f::Zero()}), Error);  // outside
  EXPECT_THROW(sys.AddDynamic({Vector3f(0, NAN, 0)}, {Vector3f::Zero()}), Error);
  EXPECT_THROW(sys.AddDynamic({Vector3f::Zero()}, {}), Error);
  EXPECT_THROW(sys.AddDynamic({Vector3f::Zero(), Vector3f(0.1f, 0, 0), Vector3f(0.2f, 0, 0)},
                              std::vector<Vector3f>(3, Vector3f::Zero())),
               Error);  // more than max_dynamic
  EXPECT_EQ(sys.num_dynamic(), 0);
  EXPECT_THROW(sys.SetStatic({Vector3f(0, 0, INFINITY)}), Error);
  EXPECT_THROW(sys.SetForeground({Vector3f::Zero(), Vector3f::Zero()}, 0.03f), Error);
  EXPECT_THROW(sys.SetForeground({Vector3f::Zero()}, 0.0f), Error);
  EXPECT_THROW(sys.SetForeground({Vector3f::Zero()}, {Vector3f(NAN, 0, 0)}), Error);
  // Static points outside the bounds are dropped, not an error.
  EXPECT_EQ(sys.SetStatic({Vector3f(0, 0, 0), Vector3f(3, 0, 0)}), 1);
  std::vector<Vector3f> out;
  VertexMap vm(4, 4);
  vm.fill(Vector3f::Zero());
  vm(1, 2) = Vector3f(0.1f, 0.2f, 0.3f);
  vm(2, 2) = Vector3f(NAN, 0, 1);
  SampleVertexMap(vm, 1, out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0], Vector3f(0.1f, 0.2f, 0.3f));
  EXPECT_THROW(SampleVertexMap(vm, 0, out), Error);
}

// A plane z = plane_z fused from one view (as fusion_test does). By default 2 cm voxels with the
// plane exactly midway between two layers of voxel centres (the tie case of the shell test).
struct PlaneVolume {
  float truncation = 0.06f;
  float plane_z = 1.2f;
  fusion::TsdfVolume volume;
  explicit PlaneVolume(int dims = 64, float voxel = 0.02f, float z = 1.2f)
      : truncation(3 * voxel),
        plane_z(z),
        volume(Eigen::Vector3i::Constant(dims), voxel, Vector3f(-0.64f, -0.64f, 0.5f)) {
    const Intrinsics k(262.5, 262.5, 159.5, 119.5, 320, 240);
    fusion::testing::AnalyticScene scene;
    scene.planes.push_back({Eigen::Vector3d(0, 0, -1), -static_cast<double>(z)});
    fusion::IntegrationOptions opt;
    opt.truncation_m = truncation;
    fusion::IntegrateDepth(scene.RenderDepth(k, Rigid3d()), k, Rigid3d(), z, opt, volume);
  }
};

TEST(StaticParticles, PlaneVoxelsWithinHalfAVoxelOfThePlane) {
  PlaneVolume pv;
  const float voxel = pv.volume.voxel_size();
  StaticExtractOptions opt;
  opt.normals = true;
  StaticParticles sp;
  ExtractStaticParticles(pv.volume, pv.truncation, opt, sp);
  ASSERT_EQ(sp.normals.size(), sp.size());
  ASSERT_EQ(sp.blocks.size(), sp.size());
  // The plane is seen over about 40 x 30 voxel columns (x, y in +-0.37 m / +-0.27 m at 1.2 m).
  EXPECT_GT(sp.size(), 30u * 24u);
  EXPECT_LT(sp.size(), 64u * 64u);  // one shell voxel per column, not a thick slab
  int interior = 0;
  for (std::size_t n = 0; n < sp.size(); ++n) {
    EXPECT_LE(std::abs(sp.positions[n].z() - 1.2f), 0.5f * voxel + 1e-4f) << n;
    if (std::abs(sp.positions[n].x()) < 0.2f && std::abs(sp.positions[n].y()) < 0.15f) {
      ++interior;
      EXPECT_LT(sp.normals[n].z(), -0.95f) << n;  // towards the camera (free space)
    }
  }
  EXPECT_GT(interior, 300);
}

TEST(StaticParticles, IncrementalUpdateMatchesFullExtraction) {
  PlaneVolume pv;
  const StaticExtractOptions opt;
  StaticParticles full;
  ExtractStaticParticles(pv.volume, pv.truncation, opt, full);
  ASSERT_GT(full.size(), 0u);
  // Forget one brick that holds surface points (weight 0 = unobserved) ...
  const uint32_t brick = full.blocks[full.size() / 2];
  const std::size_t in_brick = std::count(full.blocks.begin(), full.blocks.end(), brick);
  uint32_t* v = pv.volume.data() + static_cast<std::size_t>(brick) * fusion::TsdfVolume::kBrickVoxels;
  std::fill_n(v, fusion::TsdfVolume::kBrickVoxels, fusion::PackVoxel(1.0f, 0));
  // ... and update just that brick plus one unchanged brick.
  StaticParticles inc = full;
  const uint32_t other = full.blocks[0];
  UpdateStaticParticles(pv.volume, pv.truncation, opt, {brick, other}, inc);
  StaticParticles again;
  ExtractStaticParticles(pv.volume, pv.truncation, opt, again);
  EXPECT_EQ(inc.size(), full.size() - in_brick);
  auto as_set = [](const StaticParticles& s) {
    std::set<std::tuple<float, float, float>> out;
    for (const Vector3f& p : s.positions) out.insert({p.x(), p.y(), p.z()});
    return out;
  };
  EXPECT_EQ(as_set(inc), as_set(again));
  EXPECT_THROW(UpdateStaticParticles(pv.volume, pv.truncation, opt, {1u << 30}, inc), Error);
}

TEST(StaticParticles, BadInputsThrow) {
  PlaneVolume pv;
  StaticParticles sp;
  StaticExtractOptions opt;
  EXPECT_THROW(ExtractStaticParticles(pv.volume, 0.0f, opt, sp), Error);
  EXPECT_THROW(ExtractStaticParticles(pv.volume, NAN, opt, sp), Error);
  opt.max_distance_voxels = 3.5f;  // 7 cm, beyond the 6 cm truncation
  EXPECT_THROW(ExtractStaticParticles(pv.volume, pv.truncation, opt, sp), Error);
  opt.max_distance_voxels = 0.2f;
  EXPECT_THROW(ExtractStaticParticles(pv.volume, pv.truncation, opt, sp), Error);
  EXPECT_THROW(ExtractStaticParticles(fusion::TsdfVolume(), 0.025f, StaticExtractOptions(), sp), Error);
}

TEST_P(BySolver, ParticleRestsOnAFusedSurface) {
  // End to end: the static particles of a fused plane (1 cm voxels, as fine as the 1 cm spheres
  // need) hold a dynamic particle dropped towards them (gravity +z here: the plane faces the
  // camera at the origin).
  PlaneVolume pv(128, 0.01f, 1.203f);
  StaticParticles sp;
  ExtractStaticParticles(pv.volume, pv.truncation, StaticExtractOptions(), sp);
  ParticleOptions o = Defaults(GetParam());
  o.gravity_mps2 = Vector3f(0, 0, 9.81f);
  o.bounds_min_m = pv.volume.origin();
  o.bounds_max_m = pv.volume.origin() + pv.volume.extent();
  ParticleSystem sys(o);
  EXPECT_EQ(sys.SetStatic(sp.positions), static_cast<int>(sp.size()));
  sys.AddDynamic({Vector3f(0.05f, 0.03f, 0.9f)}, {Vector3f::Zero()});
  for (int s = 0; s < 90; ++s) sys.Step();
  // The shell voxels nearest the plane are at z = 1.205: the particle rests on them, about a
  // diameter before them (less where it sits in a hollow between four), and does not pass.
  const float r = o.radius_m;
  const float sink = o.gravity_mps2.norm() / o.spring;  // 4 mm for the soft solver's spring
  EXPECT_LT(sys.position(0).z(), 1.205f - std::min(1.8f * r, 2 * r - sink));
  EXPECT_GT(sys.position(0).z(), 1.205f - 2.05f * r);
  EXPECT_LT(sys.velocity(0).norm(), 0.01f);
}

}  // namespace
}  // namespace ff::particles
