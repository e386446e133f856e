// The soft contact solver of ParticleSystem (ContactSolver::kSoft): the DEM's spring, normal
// damping and shear as soft constraints, solved implicitly at the velocity level.
//
// For a contact with normal n (towards the other particle), overlap o (2r - distance) and
// relative velocity v = v_j - v_i (per unit mass; all particles weigh the same), the explicit
// force on i is (-spring * o + damping * v_n) n + shear * v_t. Here it is taken at the end of
// the sub-step h (backward Euler, linearised in the positions): the normal impulse on i is
// -lambda n with
//   lambda = h * (spring * (o - h v_n') - damping * v_n') = h spring o - gamma v_n',
//   gamma = h (h spring + damping),  lambda >= 0  (contacts only push),
// and the shear impulse is J = h shear v_t' (while lambda > 0), where ' marks end-of-step
// velocities. The dynamic pairs are solved with Jacobi iterations and mass splitting (Tonge et
// al. 2012): a particle with c dynamic contacts (plus one for all its contacts with infinite
// masses together) is split into c parts, so a pair's effective inverse mass is w = c_i + c_j,
// which makes the iteration converge, and each pair updates its accumulated impulses
//   dlambda = (h spring o - gamma v_n - lambda) / (1 + gamma w),  lambda = max(0, lambda + dlambda)
//   dJ      = (h shear v_t - J) / (1 + h shear w)
// from the previous iterate's velocities (the same numbers on both sides of the pair, so the
// impulses are equal and opposite: momentum is conserved). The contacts with bodies of
// infinite mass (static and foreground particles, walls, sleeping particles count as static
// through a zero split) are then swept Gauss-Seidel over the particle's own velocity (w = 1):
// only it moves, so this is exact and needs no splitting; plain Jacobi there left a particle
// in a hollow of the static surface wandering at several cm/s. This is the soft-constraint form
// of Box2D / ODE (ERP = h spring / (h spring + damping), CFM = 1 / gamma per unit mass).
// The impulses are kept per list entry and warm-start the next sub-step (CarryContactState
// carries them over a rebuild), so a resting particle converges over frames and sinks
// g / spring into its contacts, as in the explicit DEM.
//
// After the iterations the positions move with the solved velocities, and one relax pass
// (Box2D's soft step) solves the contacts as hard ones without the spring (v_n >= 0, or
// >= -gap / h where they do not touch yet) for the velocities kept: an unconverged solve
// leaves overlaps, and the spring pushing them apart would otherwise become kinetic energy.
//
// A contact is active in a sub-step when the pair overlaps or would close its gap within it at
// the velocity it has before the contacts act (speculative contacts: the spring term is
// evaluated at the end of the step, so a listed neighbour is stopped before it overlaps, at
// any sub-step length). The walls are contacts with a body at rest behind each face.
//
// Limits (measured, docs/particles.md): 4 iterations per sub-step converge only while
// spring * h^2 <= ~0.7; at the explicit defaults' spring and 2 sub-steps (2.8) a heap boils.
// Jacobi carries load down a stack slowly, so a heap more than a layer or two deep keeps
// jittering above the sleep speed and sinks into its support.
#include <algorithm>
#include <atomic>
#include <cmath>

#include "ff/core/parallel.h"
#include "ff/particles/particle_system.h"

namespace ff::particles {

namespace {

// The state of one contact across the iterations, updated in place; returns the impulse on i
// (added to ax..). (vx, vy, vz) = v_j - v_i of the current iterate.
constexpr int kRelaxIterations = 1;

struct SoftParams {
  float hk, gamma, hs, inv_h;
  bool relax;  // the relax pass: no spring, the contact only stops approach (see SoftSubStep)
};

inline void SolveContact(float nx, float ny, float nz, float overlap, float rvx, float rvy, float rvz,
                         float w, const SoftParams& p, float& lam, float& jx, float& jy, float& jz,
                         float& ax, float& ay, float& az) {
  const float vn = rvx * nx + rvy * ny + rvz * nz;
  // Relax: v_n >= 0 where they overlap, v_n >= -gap / h where they do not yet (a hard contact).
  const float dl = p.relax ? (std::min(overlap, 0.0f) * p.inv_h - vn) / w
                           : (p.hk * overlap - p.gamma * vn - lam) / (1 + p.gamma * w);
  lam = std::max(0.0f, lam + dl);
  if (lam > 0) {
    const float inv = 1 / (1 + p.hs * w);
    jx += (p.hs * (rvx - vn * nx) - jx) * inv;
    jy += (p.hs * (rvy - vn * ny) - jy) * inv;
    jz += (p.hs * (rvz - vn * nz) - jz) * inv;
  } else {
    jx = jy = jz = 0;
  }
  ax += jx - lam * nx;
  ay += jy - lam * ny;
  az += jz - lam * nz;
}

// The wall contact on one axis of a particle at coordinate p with velocity v (before the
// contacts act) along it: the nearer face, the normal towards it (sign) and the overlap; active
// when the particle overlaps it or would reach it within the sub-step h (speculative, as the
// pair contacts). The wall is a body at rest, so (0 - v) . n = -sign v.
struct WallContact {
  float sign, overlap;
  bool active;
};

inline WallContact NearWall(float p, float lo, float hi, float r, float h, float v) {
  const float to_lo = p - lo, to_hi = hi - p;
  WallContact w;
  w.sign = to_lo < to_hi ? -1.0f : 1.0f;
  w.overlap = r - std::min(to_lo, to_hi);
  w.active = w.overlap - h * std::min(-w.sign * v, 0.0f) > 0;
  return w;
}

}  // namespace

void ParticleSystem::SoftSubStep(float h) {
  if (n_ == 0) return;
  BeginSubStep();
  const StepConstants kc = Constants();
  const float r = kc.r, diameter = 2 * r;
  SoftParams sp{h * options_.spring, h * (h * options_.spring + options_.damping),
                h * options_.shear, 1 / h, false};
  const Eigen::Vector3f g = kc.g, lo = kc.lo, hi = kc.hi;
  const uint32_t sleep_n = kc.sleep_n;
  const std::size_t cap = static_cast<std::size_t>(list_cap_);
  const int nfg = fg_.size();
  const uint32_t fg_base = static_cast<uint32_t>(n_), zero_slot = static_cast<uint32_t>(n_ + nfg);
  if (contacts_.size() < static_cast<std::size_t>(n_) * cap)
    contacts_.resize(static_cast<std::size_t>(n_) * cap);  // grows with the lists only

  // Iterate 0 = v + g h (v* in sv_), the foreground's velocities after the dynamic slots and a
  // zero for the static set, in both iterate buffers.
  float* SV[3] = {sv_[0].data(), sv_[1].data(), sv_[2].data()};
  float* A[3] = {iv_[0][0].data(), iv_[0][1].data(), iv_[0][2].data()};
  float* B[3] = {iv_[1][0].data(), iv_[1][1].data(), iv_[1][2].data()};
  const uint32_t* STILL = still_.data();
  ParallelFor(0, n_, [&](int i) {
    const bool awake = STILL[i] < sleep_n;
    SV[0][i] = awake ? vx_[i] + g.x() * h : 0.0f;
    SV[1][i] = awake ? vy_[i] + g.y() * h : 0.0f;
    SV[2][i] = awake ? vz_[i] + g.z() * h : 0.0f;
    for (int a = 0; a < 3; ++a) A[a][i] = B[a][i] = SV[a][i];
  });
  for (int m = 0; m < nfg; ++m) {
    A[0][fg_base + m] = B[0][fg_base + m] = fg_.vx[m];
    A[1][fg_base + m] = B[1][fg_base + m] = fg_.vy[m];
    A[2][fg_base + m] = B[2][fg_base + m] = fg_.vz[m];
    split_[fg_base + m] = 0;
  }
  for (int a = 0; a < 3; ++a) A[a][zero_slot] = B[a][zero_slot] = 0.0f;
  split_[zero_slot] = 0;

  // 1. The active contacts of every awake particle (normal and overlap are fixed for the
  // sub-step: positions move only at its end), their warm-start impulses, and the count per
  // particle for the mass splitting. Entries that are not active lose their impulses.
  const float* X = x_.data();
  const float* Y = y_.data();
  const float* Z = z_.data();
  ParallelForDynamic(0, n_, 256, [&](int i) {
    SoftContact* out = contacts_.data() + static_cast<std::size_t>(i) * cap;
    if (STILL[i] >= sleep_n) {
      num_contacts_[i] = 0;
      split_[i] = 0;  // at rest: an infinite mass for its neighbours
      return;
    }
    const float px = X[i], py = Y[i], pz = Z[i];
    const float vx = A[0][i], vy = A[1][i], vz = A[2][i];
    const uint32_t* nb = list_.data() + static_cast<std::size_t>(i) * list_stride();
    ContactState* st = state_.data() + static_cast<std::size_t>(i) * cap;
    const uint32_t nd = list_dyn_[i], ns = list_static_[i], nf = list_fg_[i];
    uint32_t m = 0;
    for (uint32_t q = 0; q < nd + ns + nf; ++q) {
      const uint32_t j = nb[q];
      float qx, qy, qz;
      uint32_t v;
      if (q < nd) {
        qx = X[j], qy = Y[j], qz = Z[j], v = j;
      } else if (q < nd + ns) {
        qx = static_.x[j], qy = static_.y[j], qz = static_.z[j], v = zero_slot;
      } else {
        qx = fg_.x[j], qy = fg_.y[j], qz = fg_.z[j], v = fg_base + j;
      }
      const float dx = qx - px, dy = qy - py, dz = qz - pz;
      const float d2 = dx * dx + dy * dy + dz * dz;
      const ContactState prior = st[q];
      st[q] = ContactState();
      if (!(d2 > 1e-16f)) continue;
      const float dist = std::sqrt(d2), inv = 1 / dist;
      const float nx = dx * inv, ny = dy * inv, nz = dz * inv;
      const float overlap = diameter - dist;
      const float vn = (A[0][v] - vx) * nx + (A[1][v] - vy) * ny + (A[2][v] - vz) * nz;
      if (overlap - h * std::min(vn, 0.0f) <= 0) continue;  // apart at the end of the step
      out[m++] = SoftContact{v, q, nx, ny, nz, overlap, prior};
    }
    // The walls: the nearer face on each axis (not in out[]: recomputed where used).
    ContactState* ws = wall_state_.data() + 3 * static_cast<std::size_t>(i);
    const float p3[3] = {px, py, pz}, v3[3] = {vx, vy, vz};
    uint32_t walls = 0;
    for (int a = 0; a < 3; ++a) {
      if (!NearWall(p3[a], lo[a], hi[a], r, h, v3[a]).active)
        ws[a] = ContactState();
      else
        ++walls;
    }
    num_contacts_[i] = m;
    // The mass splitting of the Jacobi pairs: one part per dynamic contact, one for all the
    // contacts with infinite masses together (they are swept Gauss-Seidel on the particle).
    uint32_t pairs = 0;
    while (pairs < m && out[pairs].v < fg_base) ++pairs;
    split_[i] = static_cast<float>(pairs + (pairs < m || walls > 0 ? 1 : 0));
  });

  // One pass over every awake particle: W = v* + the impulses of its contacts. With `solve`,
  // the impulses are updated first: the dynamic pairs as Jacobi from the iterate V (the same
  // numbers on both sides: equal and opposite impulses), then the contacts with bodies of
  // infinite mass (static, foreground, walls) as a Gauss-Seidel sweep over the particle's own
  // velocity (only it moves there, so no splitting is needed and nothing else reads it). Without
  // `solve`, the carried impulses are applied (the warm start).
  auto apply = [&](float* const* V, float* const* W, bool solve) {
    ParallelForDynamic(0, n_, 256, [&](int i) {
      if (STILL[i] >= sleep_n) {
        W[0][i] = W[1][i] = W[2][i] = 0.0f;
        return;
      }
      const float vx = V[0][i], vy = V[1][i], vz = V[2][i];
      const float ci = split_[i];
      SoftContact* cs = contacts_.data() + static_cast<std::size_t>(i) * cap;
      const uint32_t m = num_contacts_[i];
      // Dynamic pairs (the records start with them: list order).
      float dx = 0, dy = 0, dz = 0;
      uint32_t k = 0;
      for (; k < m && cs[k].v < fg_base; ++k) {
        SoftContact& c = cs[k];
        if (solve) {
          const uint32_t v = c.v;
          SolveContact(c.nx, c.ny, c.nz, c.overlap, V[0][v] - vx, V[1][v] - vy, V[2][v] - vz,
                       ci + split_[v], sp, c.s.lam, c.s.jx, c.s.jy, c.s.jz, dx, dy, dz);
        } else {
          dx += c.s.jx - c.s.lam * c.nx;
          dy += c.s.jy - c.s.lam * c.ny;
          dz += c.s.jz - c.s.lam * c.nz;
        }
      }
      // Infinite masses: the running velocity u = v* + dynamic impulses + these impulses.
      float ux = SV[0][i] + dx, uy = SV[1][i] + dy, uz = SV[2][i] + dz;
      const uint32_t k_fixed = k;
      for (; k < m; ++k) {
        const SoftContact& c = cs[k];
        ux += c.s.jx - c.s.lam * c.nx;
        uy += c.s.jy - c.s.lam * c.ny;
        uz += c.s.jz - c.s.lam * c.nz;
      }
      ContactState* ws = wall_state_.data() + 3 * static_cast<std::size_t>(i);
      const float p3[3] = {X[i], Y[i], Z[i]};
      float* u3[3] = {&ux, &uy, &uz};
      WallContact wall[3];
      for (int a = 0; a < 3; ++a) {
        wall[a] = NearWall(p3[a], lo[a], hi[a], r, h, SV[a][i]);
        if (!wall[a].active) continue;
        const ContactState& s = ws[a];
        ux += s.jx;
        uy += s.jy;
        uz += s.jz;
        *u3[a] -= s.lam * wall[a].sign;
      }
      if (solve) {
        // Sweep: update the contact's impulses from u (which holds their old values) and
        // replace the old values in u by the new ones.
        auto sweep = [&](float nx, float ny, float nz, float overlap, float qx, float qy, float qz,
                         ContactState& s) {
          const float ox = s.jx - s.lam * nx, oy = s.jy - s.lam * ny, oz = s.jz - s.lam * nz;
          float tx = 0, ty = 0, tz = 0;
          SolveContact(nx, ny, nz, overlap, qx - ux, qy - uy, qz - uz, 1.0f, sp, s.lam, s.jx, s.jy,
                       s.jz, tx, ty, tz);
          ux += tx - ox;
          uy += ty - oy;
          uz += tz - oz;
        };
        for (k = k_fixed; k < m; ++k) {
          SoftContact& c = cs[k];
          sweep(c.nx, c.ny, c.nz, c.overlap, V[0][c.v], V[1][c.v], V[2][c.v], c.s);
        }
        for (int a = 0; a < 3; ++a) {
          if (!wall[a].active) continue;  // as in the pre-pass
          float n3[3] = {0, 0, 0};
          n3[a] = wall[a].sign;
          sweep(n3[0], n3[1], n3[2], wall[a].overlap, 0, 0, 0, ws[a]);
        }
      }
      W[0][i] = ux;
      W[1][i] = uy;
      W[2][i] = uz;
    });
  };
  apply(A, B, false);  // B = v* + carried impulses
  std::swap(A, B);
  // 2. Jacobi iterations: read A, write B, swap.
  for (int it = 0; it < options_.iterations; ++it) {
    apply(A, B, true);
    std::swap(A, B);
  }
  // The positions move with these velocities (the springs push overlaps apart) ...
  ParallelFor(0, n_, [&](int i) {
    float vx = A[0][i], vy = A[1][i], vz = A[2][i];
    ClampSpeed(kc, vx, vy, vz);
    tx_[i] = std::clamp(X[i] + vx * h, lo.x(), hi.x());
    ty_[i] = std::clamp(Y[i] + vy * h, lo.y(), hi.y());
    tz_[i] = std::clamp(Z[i] + vz * h, lo.z(), hi.z());
  });
  // ... but the velocities kept are relaxed: one more pass with the contacts as hard
  // constraints without the spring (Box2D's soft step), so that pushing an overlap apart does
  // not turn into kinetic energy (an unconverged Jacobi solve leaves overlaps that the spring
  // would otherwise convert into jitter).
  sp.relax = true;
  for (int it = 0; it < kRelaxIterations; ++it) {
    apply(A, B, true);
    std::swap(A, B);
  }

  // 3. The result: speed clamp, positions, impulses back into the list entries, sleeping and
  // waking as in the explicit sub-step, and whether the lists are still good.
  std::atomic<bool> moved_far{false}, woke{false}, slept{false};
  ParallelForDynamic(0, n_, 256, [&](int i) {
    const uint32_t still = STILL[i];
    tstill_[i] = still;
    if (still >= sleep_n) {  // asleep: stays put with v = 0
      Raise(slept);
      return;
    }
    float nvx = A[0][i], nvy = A[1][i], nvz = A[2][i];
    const float s2 = ClampSpeed(kc, nvx, nvy, nvz);
    const float nx = tx_[i], ny = ty_[i], nz = tz_[i];
    const SoftContact* cs = contacts_.data() + static_cast<std::size_t>(i) * cap;
    ContactState* st = state_.data() + static_cast<std::size_t>(i) * cap;
    for (uint32_t q = 0, m = num_contacts_[i]; q < m; ++q) st[cs[q].q] = cs[q].s;
    const uint32_t* nb = list_.data() + static_cast<std::size_t>(i) * list_stride();
    const uint32_t next = NextStill(kc, still, s2, nb, list_dyn_[i], list_fg_[i], woke);
    if (next >= sleep_n) {
      nvx = nvy = nvz = 0.0f;
      Raise(slept);
    }
    if (next >= sleep_n)
      for (int a = 0; a < 3; ++a) wall_state_[3 * static_cast<std::size_t>(i) + a] = ContactState();
    vx_[i] = nvx;
    vy_[i] = nvy;
    vz_[i] = nvz;
    tstill_[i] = next;
    CheckMoved(kc, i, nx, ny, nz, moved_far);
    x_[i] = nx;
    y_[i] = ny;
    z_[i] = nz;
  });
  std::swap(still_, tstill_);  // (the wake test above read the sub-step's start)
  maybe_asleep_ = slept.load();
  EndSubStep(woke.load(), moved_far.load());
}

void ParticleSystem::CarryContactState() {
  const std::size_t cap = static_cast<std::size_t>(list_cap_);
  const std::size_t pcap = static_cast<std::size_t>(list_cap_prev_);
  const bool carry = have_prev_lists_;
  const bool carry_static = carry && !static_changed_;
  constexpr uint32_t kStatic = 1u << 30, kNone = UINT32_MAX;
  constexpr int kMaxTable = 1024;
  ParallelForDynamic(0, n_, 256, [&](int i) {
    const uint32_t row = row_[i];
    if (!carry || row == kNone) return;
    const uint32_t pd = list_dyn_prev_[row], ps = list_static_prev_[row];
    const uint32_t plen = pd + ps;  // the foreground's slots change every frame: not carried
    if (plen == 0 || plen > kMaxTable / 2) return;
    // The previous list's pairs by key (previous row of a dynamic neighbour, or a static slot
    // tagged kStatic) in a small open-addressing table.
    uint32_t keys[kMaxTable];
    uint16_t vals[kMaxTable];
    uint32_t size = 16;
    while (size < 2 * plen) size *= 2;
    const uint32_t mask = size - 1;
    std::fill_n(keys, size, kNone);
    const uint32_t* old = list_prev_.data() + row * (pcap + kListPad);
    const ContactState* old_state = state_prev_.data() + row * pcap;
    auto hash = [](uint32_t k) { return (k * 2654435761u) >> 7; };
    for (uint32_t q = 0; q < plen; ++q) {
      if (q >= pd && !carry_static) break;
      const ContactState& s = old_state[q];
      if (s.lam == 0 && s.jx == 0 && s.jy == 0 && s.jz == 0) continue;
      const uint32_t key = q < pd ? old[q] : old[q] | kStatic;
      uint32_t h = hash(key) & mask;
      while (keys[h] != kNone) h = (h + 1) & mask;
      keys[h] = key;
      vals[h] = static_cast<uint16_t>(q);
    }
    const uint32_t* nb = list_.data() + static_cast<std::size_t>(i) * list_stride();
    ContactState* st = state_.data() + static_cast<std::size_t>(i) * cap;
    const uint32_t nd = list_dyn_[i], ns = list_static_[i];
    for (uint32_t q = 0; q < nd + ns; ++q) {
      uint32_t key;
      if (q < nd) {
        key = row_[nb[q]];
        if (key == kNone) continue;
      } else {
        if (!carry_static) break;
        key = nb[q] | kStatic;
      }
      for (uint32_t h = hash(key) & mask; keys[h] != kNone; h = (h + 1) & mask)
        if (keys[h] == key) {
          st[q] = old_state[vals[h]];
          break;
        }
    }
  });
  // From now on the current lists are the previous ones: rows are slots.
  for (int i = 0; i < n_; ++i) row_[i] = static_cast<uint32_t>(i);
  have_prev_lists_ = true;
  static_changed_ = false;
}

}  // namespace ff::particles
