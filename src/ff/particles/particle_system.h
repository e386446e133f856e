// ParticleSystem: the particle physics of KinectFusion (thesis 5.2.4, Figures 5.7, 5.9, 5.13),
// a discrete-element method on the CPU after Harada (GPU Gems 3, ch. 29) and Grand (2007).
//
// Three sets of equal spheres (radius `radius_m`):
//   static      the reconstructed surface, one per surface voxel (static_particles.h); never move
//   foreground  kinematic: set each frame from points of the moving foreground (the user's hand)
//               with their velocities; they push dynamic particles but are not pushed back
//   dynamic     simulated: gravity, contacts with all three sets, the bounds as walls
// Each Step() advances `dt_s` in `substeps` equal sub-steps. A sub-step:
//   1. for every awake dynamic particle (in parallel), sum the pair accelerations of every
//      overlapping neighbour j in its neighbour list (a dynamic pair once: by the lower
//      slot, which hands the reaction to the other, or by the higher when the lower one is
//      asleep; d = p_j - p_i, n = d / |d|,
//      overlap = 2r - |d|, v = v_j - v_i):
//        spring  -spring * overlap * n          (pushes apart)
//        damping  damping * (v . n) n           (removes approach speed: inelastic)
//        shear    shear * (v - (v . n) n)       (tangential drag: friction-like)
//      and the same with each wall of the bounds as the other body;
//   2. symplectic Euler: v += (gravity + a) h, |v| clamped to max_speed_mps, p += v h;
//   3. when more particles have moved half the skin since the lists were built than the fast
//      path takes (below), or a set changed: re-bin the dynamic set (cell ids, radix sort,
//      reorder its arrays into cell order) and rebuild the lists from the 27 grid cells
//      around each particle. Lists that lasted a single sub-step (everyone moving) are
//      followed, for the rest of that Step(), by lists without a skin (only the pairs in
//      contact at the sub-step's start: all its forces use), rebuilt every sub-step; those
//      hold of the dynamic pairs only j > i (the half the sub-step evaluates for both sides)
//      and the sleeping j < i, so their build scans about half the dynamic candidates.
// Neighbour lists (Verlet lists): every neighbour within 2r + neighbour_skin_m of a dynamic
// particle, in all three sets, so the lists stay complete until some particle has moved half
// the skin; at rest they are reused for many frames and the grid is not touched.
// Fast particles: at a rebuild, the few particles (at most 1/32 of them) fast enough to cross
// half the skin within 4 sub-steps get no list; each sub-step they query the grid themselves
// (serially) and hand the reactions to the slow particles they touch, so a handful of
// particles falling off an edge does not force a rebuild every sub-step. Particles that move
// half the skin between rebuilds join them (while the fast ones stay at most 1/16 of all)
// instead of forcing a rebuild; the other lists' entries of them are masked.
// Sleeping (as in Bullet / PhysX): a particle slower than sleep_speed_mps for sleep_time_s
// stops (v = 0) and is skipped; it still acts as a neighbour at rest. It wakes when an awake
// particle that has it in its list (or a fast one touching it) moves faster than
// sleep_speed_mps, or when the foreground comes within the list cut-off; a particle with a
// foreground neighbour never sleeps, and SetStatic wakes everything. A sleeping particle has
// no list; a woken one gets the list it would have got at the last rebuild (from the build
// positions), so waking costs no rebuild.
// Two contact solvers (ParticleOptions::solver):
//   kExplicit  the DEM above: forces from the overlaps, symplectic Euler; stable only while
//              sqrt(spring) * h <= 0.5 (8 sub-steps per 1/30 s frame at the default spring)
//   kSoft      the same spring / damping / shear as soft constraints solved implicitly at the
//              velocity level (as Box2D / ODE soft contacts; soft_contacts.cc): per sub-step,
//              Jacobi iterations with mass splitting over the dynamic pairs and a Gauss-Seidel
//              sweep over each particle's contacts with static / foreground particles and
//              walls; a contact's normal impulse is lambda = h (spring * overlap_end - damping
//              * v_n,end) >= 0 with overlap_end = overlap - h v_n,end (speculative: a listed
//              neighbour is stopped before it overlaps), its shear impulse h * shear * v_t,end;
//              then one relax pass (no spring) gives the velocities kept. Impulses are kept per
//              list entry and warm-start the next sub-step (carried over rebuilds by particle).
//              No stability limit on the sub-step, but 4 iterations converge only while
//              spring * h^2 <= ~0.7 (Soft(): 2 sub-steps, spring 2500) and do not carry stacks
//              deeper than a layer or two (docs/particles.md): an option, not the default.
// All particles have the same mass, so forces are written per unit mass (accelerations), and
// pair accelerations are equal and opposite: momentum is conserved by dynamic-dynamic contacts.
// Buffers are sized by the max_* options at construction; Step() allocates only when the
// neighbour lists grow to a denser neighbourhood than any seen before.
// Units: metres, seconds; world frame = whatever frame the caller's points are in (the fusion
// volume's frame, where "down" is rarely -z: give `gravity_mps2` in that frame).
#pragma once

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "ff/core/image.h"
#include "ff/particles/grid.h"

namespace ff::particles {

enum class ContactSolver {
  kExplicit,  // DEM forces, symplectic Euler (needs short sub-steps: see substeps)
  kSoft,      // implicit soft contacts, Jacobi iterations (1-2 sub-steps per frame)
};

struct ParticleOptions {
  float radius_m = 0.01f;     // every sphere; the grid cell is one diameter (2 cm: a marble)
  // Contact stiffness per unit mass, 1/s^2 (= spring / mass): a particle resting on one contact
  // sinks g / spring = 1 mm, and one arriving at max_speed_mps stops within
  // max_speed / sqrt(spring) = 9 mm, less than a radius (it cannot pass through).
  float spring = 10000.0f;
  float damping = 25.0f;      // normal damping per unit mass, 1/s (1/8 of critical for one
                              // contact: bounces die out within a few contacts)
  float shear = 4.0f;         // tangential damping per unit mass, 1/s (sliding/rolling drag)
  // Gravity in the world frame, m/s^2. The built-in sim scenes are z-up; in the fusion frame
  // (first camera, y down) rotate it by that camera's orientation.
  Eigen::Vector3f gravity_mps2 = Eigen::Vector3f(0, 0, -9.81f);
  float dt_s = 1.0f / 30;     // simulated time per Step(): one sensor frame
  // Sub-steps per Step(). Explicit integration is stable while the stiffest mode of a pile
  // is resolved: a particle in a dense heap has up to ~12 contacts, so Check() asks for
  // sqrt(spring) * h <= 0.5 and (damping + shear) * h <= 0.15 with h = dt / substeps
  // (defaults: 0.42 and 0.12). 7 sub-steps pass too (0.48 and 0.14) and cost 7 % less over
  // the room's 10 s drop, but leave twice as many particles jittering awake at its end.
  int substeps = 8;
  // Speed clamp (a terminal velocity). max_speed * h <= radius: no particle skips past a
  // sphere within a sub-step; max_speed < sqrt(spring) * radius: none pushes through a contact.
  float max_speed_mps = 0.9f;
  // Neighbour-list skin, metres: lists hold every neighbour within 2r + skin and are rebuilt
  // when more particles have moved skin / 2 than the fast path takes (1/16 of all). Larger: fewer rebuilds while particles move, but
  // longer lists to scan every sub-step. 0 rebuilds every sub-step. At most 2r (the grid cell
  // is 2r + skin).
  float neighbour_skin_m = 0.005f;
  // Sleeping: a particle slower than sleep_speed_mps (m/s) for sleep_time_s (s) is put to
  // sleep (v = 0, skipped) until a neighbour moves faster than sleep_speed_mps. The contacts
  // have no static friction, so a heap never stops creeping (10 s after a drop most of the
  // room's heap still creeps at 5-20 mm/s); freezing what creeps slower than 2 cm/s (a
  // diameter per second) for 0.3 s stands in for that friction. 0.3 s is long enough that no
  // particle in flight (its speed changes by g * 0.3 s = 2.9 m/s) or bouncing qualifies.
  // sleep_speed_mps = 0 turns sleeping off.
  float sleep_speed_mps = 0.02f;
  float sleep_time_s = 0.3f;
  // The simulation box (walls), world frame, metres: e.g. the fusion volume's extent.
  Eigen::Vector3f bounds_min_m = Eigen::Vector3f(-1, -1, -1);
  Eigen::Vector3f bounds_max_m = Eigen::Vector3f(1, 1, 1);
  ContactSolver solver = ContactSolver::kExplicit;
  // Jacobi iterations per sub-step of the soft solver (each a pass over the active contacts;
  // warm starting carries the impulses from sub-step to sub-step). Unused by kExplicit.
  int iterations = 4;
  int max_dynamic = 1 << 16;      // buffer sizes, allocated once
  int max_static = 1 << 22;
  int max_foreground = 1 << 16;
  void Check() const;
  /// The soft solver at 2 sub-steps per frame (h = 16.7 ms), 4 iterations, spring 2500
  /// (spring * h^2 = 0.7; a resting particle sinks 4 mm per contact), skin 6 mm, everything
  /// else as the defaults (max_speed_mps * h = 15 mm <= 2 r: nothing passes a sphere centre
  /// in a sub-step).
  static ParticleOptions Soft();
};

/// Totals over the dynamic particles. Energies are per kilogram of particle mass (all
/// particles weigh the same): kinetic = sum v^2 / 2, potential = sum -gravity . p.
struct ParticleStats {
  int num_dynamic = 0;
  int num_static = 0;
  int num_foreground = 0;
  double kinetic_energy = 0;   // J/kg
  double potential_energy = 0; // J/kg, relative to the world origin
  Eigen::Vector3d momentum = Eigen::Vector3d::Zero();  // sum v, (kg m/s)/kg
  double max_speed_mps = 0;
  int num_asleep = 0;          // dynamic particles asleep (skipped by Step)
};

/// Wall time of the parts of the sub-steps, summed since construction or ResetStepTimes(): what
/// a profile of Step() would show, without a profiler. Re-binning and list building are the
/// rebuilds' (both solvers); the fast path, contact and integration passes and the rest (the
/// movers' scan, the lists of woken particles, the swaps) are the explicit sub-step's.
struct StepTimes {
  double rebin_ms = 0;      // cell ids, radix sort, reordering the dynamic arrays
  double lists_ms = 0;      // neighbour lists of every particle
  double fast_ms = 0;       // FastPass
  double contact_ms = 0;    // ContactPass (packing, split into parts, the sums)
  double integrate_ms = 0;  // IntegratePass
  double other_ms = 0;
  int64_t substeps = 0;     // sub-steps run (both solvers)
};

class ParticleSystem {
 public:
  /// Checks the options and allocates every buffer. Throws ff::Error on bad options.
  explicit ParticleSystem(const ParticleOptions& options = ParticleOptions());

  /// Replaces the static set (points outside the bounds are dropped; they cannot be touched
  /// except through the walls). Throws on a non-finite point or more than max_static points.
  /// Returns how many were kept.
  int SetStatic(const std::vector<Eigen::Vector3f>& positions);

  /// Replaces the foreground set with kinematic points and their velocities (m/s).
  void SetForeground(const std::vector<Eigen::Vector3f>& positions,
                     const std::vector<Eigen::Vector3f>& velocities);
  /// The same, velocities estimated from the previous foreground set: each point moves from
  /// the nearest previous point within one diameter over `frame_dt_s`; 0 where there is none
  /// (first frame, or a point that appeared).
  void SetForeground(const std::vector<Eigen::Vector3f>& positions, float frame_dt_s);
  void ClearForeground();

  /// Adds dynamic particles. Throws when a point is non-finite or outside the bounds, or when
  /// max_dynamic would be exceeded.
  void AddDynamic(const std::vector<Eigen::Vector3f>& positions,
                  const std::vector<Eigen::Vector3f>& velocities);
  /// Adds `count` dynamic particles at rest on a lattice (spacing 1.05 diameters, seeded jitter
  /// of +-1 % of a diameter) filling the box [lo, hi] from lo: x fastest, then y, then z. Throws
  /// when the box, clipped to the bounds, does not hold `count`.
  void Spawn(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, int count, uint32_t seed = 1);
  void ClearDynamic();

  /// Advances options().dt_s (options().substeps sub-steps).
  void Step();

  int num_dynamic() const { return n_; }
  int num_static() const { return static_.size(); }
  int num_foreground() const { return fg_.size(); }
  /// Dynamic particles in the current (cell-sorted) order; ids()[n] says which particle slot n
  /// holds (0, 1, ... in order of addition).
  Eigen::Vector3f position(int n) const { return {x_[n], y_[n], z_[n]}; }
  Eigen::Vector3f velocity(int n) const { return {vx_[n], vy_[n], vz_[n]}; }
  const std::vector<uint32_t>& ids() const { return id_; }
  /// Whether dynamic particle n (current order) is asleep.
  bool asleep(int n) const { return still_[n] >= sleep_substeps_; }
  /// Neighbour-list rebuilds (re-binning the dynamic set) since construction.
  int64_t neighbour_rebuilds() const { return rebuilds_; }
  /// Where the sub-steps' time went (see StepTimes).
  const StepTimes& step_times() const { return times_; }
  void ResetStepTimes() { times_ = StepTimes(); }
  /// Particles handled without a list now: fast at the last rebuild (and few: see BuildLists),
  /// or moved half the skin since (MoveFarToFastPath).
  int num_fast() const { return static_cast<int>(fast_list_.size()); }
  std::vector<Eigen::Vector3f> Positions() const;
  std::vector<Eigen::Vector3f> Velocities() const;
  /// Static / foreground particle positions in their sorted order.
  Eigen::Vector3f static_position(int n) const { return static_.position(n); }
  Eigen::Vector3f foreground_position(int n) const { return fg_.position(n); }
  Eigen::Vector3f foreground_velocity(int n) const { return {fg_.vx[n], fg_.vy[n], fg_.vz[n]}; }

  ParticleStats Stats() const;
  const ParticleOptions& options() const { return options_; }
  double simulated_time_s() const { return time_s_; }

 private:
  // One particle's position or velocity interleaved (x, y, z, w), 16-byte aligned: the
  // explicit sub-step loads a neighbour with one aligned load. w: 1 for a dynamic particle
  // asleep at the start of the sub-step (positions), else 0.
  struct alignas(16) Float4 {
    float x = 0, y = 0, z = 0, w = 0;
  };
  // A cell-sorted set of particles that do not move during a sub-step (static, foreground).
  // Velocities only for the foreground (vx.. stay empty for the static set). p4 / v4: the same
  // interleaved (Pack), for the explicit sub-step.
  struct FixedSet {
    std::vector<float> x, y, z, vx, vy, vz;
    std::vector<Float4> p4, v4;
    std::vector<uint32_t> cells, kept;
    CellTable table;
    Eigen::Vector3f box_lo, box_hi;  // bounding box of the points (empty: lo > hi)
    int size() const { return table.size(); }
    Eigen::Vector3f position(int n) const { return {x[n], y[n], z[n]}; }
    // Whether (px, py, pz) is within `d` of the bounding box (no point farther is within d).
    bool Near(float px, float py, float pz, float d) const {
      return px >= box_lo.x() - d && px <= box_hi.x() + d && py >= box_lo.y() - d &&
             py <= box_hi.y() + d && pz >= box_lo.z() - d && pz <= box_hi.z() + d;
    }
    // Keeps the points inside [lo, hi] and sorts them by cell into x.. (and vx.. when v).
    void Build(const GridGeometry& g, const Eigen::Vector3f& lo, const Eigen::Vector3f& hi,
               const std::vector<Eigen::Vector3f>& p, const std::vector<Eigen::Vector3f>* v);
    // Fills p4 (and v4 when the set has velocities) from x.. (vx..).
    void Pack();
  };

  // What every sub-step pass of both solvers reads, from the options and the sub-step h.
  struct StepConstants {
    float r, max_speed, max_speed2, sleep_speed2, half_skin2;
    bool sleep_on;
    bool any_asleep;  // some particle may be asleep (so a moving one may have one to wake)
    uint32_t sleep_n;  // sleep_substeps_
    Eigen::Vector3f g, lo, hi;
  };
  StepConstants Constants() const;
  // Raises a flag shared by the threads of a pass (load first: most calls find it set).
  static void Raise(std::atomic<bool>& flag) {
    if (!flag.load(std::memory_order_relaxed)) flag.store(true, std::memory_order_relaxed);
  }
  // Clamps (vx, vy, vz) to max_speed_mps; returns the squared speed before the clamp.
  static float ClampSpeed(const StepConstants& k, float& vx, float& vy, float& vz) {
    const float s2 = vx * vx + vy * vy + vz * vz;
    if (s2 > k.max_speed2) {
      const float f = k.max_speed / std::sqrt(s2);
      vx *= f;
      vy *= f;
      vz *= f;
    }
    return s2;
  }
  // Sleep bookkeeping at the end of an awake particle's sub-step (squared speed s2, sleep
  // counter `still`, list nb with nd dynamic and nf foreground entries): a slow sub-step away
  // from the foreground counts towards sleep (at sleep_n in a row it stops: the caller zeroes
  // its velocity); a fast one (counter 0) flags the sleeping neighbours in its list for waking
  // (atomic stores: several threads may flag the same one). Returns the new counter.
  uint32_t NextStill(const StepConstants& k, uint32_t still, float s2, const uint32_t* nb,
                     uint32_t nd, uint32_t nf, std::atomic<bool>& woke) {
    const bool slow = k.sleep_on && s2 < k.sleep_speed2;
    const uint32_t next = !slow ? 0u : nf > 0 ? 1u : std::min(still + 1, k.sleep_n);
    if (next == 0 && k.any_asleep)
      for (uint32_t q = 0; q < nd; ++q)
        if (still_[nb[q]] >= k.sleep_n) {
          __atomic_store_n(&wake_[nb[q]], uint8_t{1}, __ATOMIC_RELAXED);
          Raise(woke);
        }
    return next;
  }
  // Flags a rebuild when particle i, now at (x, y, z), has moved half the skin since the build.
  bool CheckMoved(const StepConstants& k, int i, float x, float y, float z,
                  std::atomic<bool>& moved_far) const {
    const float dx = x - x0_[i], dy = y - y0_[i], dz = z - z0_[i];
    const bool moved = dx * dx + dy * dy + dz * dz >= k.half_skin2;
    if (moved) Raise(moved_far);
    return moved;
  }
  void SubStep(float h);
  void SoftSubStep(float h);  // soft_contacts.cc
  // After BuildLists with the soft solver: each new list entry takes the impulses the same
  // pair had in the previous lists (by particle: row_ maps slots to previous list rows).
  void CarryContactState();
  void Rebin();       // cell ids of x_.., radix sort, reorder every dynamic array into cell order
  void BuildLists();  // neighbour lists of every dynamic particle from the three cell tables
  // The neighbour runs of the last cell a list was built in (per set), reused by the next
  // particle of the same cell (the dynamic set is cell-sorted: a cell's particles are
  // consecutive). One per thread and batch of particles.
  struct ListScratch {
    uint32_t dyn_cell = UINT32_MAX, static_cell = UINT32_MAX, fg_cell = UINT32_MAX;
    NeighbourRuns dyn, fixed, fg;
    uint32_t* lower = nullptr;  // the dynamic slots j < i while the row is built (stride entries)
  };
  // Particle i's list from the build positions x0_..; returns its length (it was written only
  // when that is at most list_cap_). `upper_only`: of the dynamic neighbours j < i only the
  // sleeping ones (see upper_lists_).
  uint32_t ListOf(int i, ListScratch& scratch, bool upper_only = false);
  // The explicit sub-step's two passes: contact sums (own_, react_) over the parts, then the
  // integration of every particle.
  void ContactPass(const StepConstants& k);
  void IntegratePass(const StepConstants& k, float h, std::atomic<bool>& moved_far,
                     std::atomic<bool>& woke, std::atomic<bool>& slept);
  // The sub-step's opening and closing shared by both solvers: re-bin and rebuild when asked;
  // give the woken particles their lists and ask for a rebuild when one does not fit or some
  // particle has moved half the skin.
  void BeginSubStep();
  void EndSubStep(bool woke, bool moved_far);
  // The fast particles' sub-step: their contacts from the grid (in parts, in parallel), their
  // reactions on slow particles into the parts' rows of react_.
  void FastPass(float h, bool& woke);
  // After an explicit sub-step in which some particle moved half the skin from its build
  // position: puts every such particle on the fast path (no list: FastPass queries the grid
  // for it; the other lists' entries of it are masked) while the fast particles stay at most
  // 1/16 of all, and says whether it did (otherwise the lists are rebuilt).
  bool MoveFarToFastPath();

  ParticleOptions options_;
  GridGeometry grid_;
  FixedSet static_;
  FixedSet fg_, fg_prev_;
  // Dynamic set, structure of arrays in cell order (as of the last re-bin), and the next
  // state / reorder staging (swapped with the current one after each sub-step).
  int n_ = 0;
  std::vector<float> x_, y_, z_, vx_, vy_, vz_;
  std::vector<float> tx_, ty_, tz_, tvx_, tvy_, tvz_;
  // Sub-steps in a row each particle has been slower than sleep_speed_mps; asleep at
  // sleep_substeps_ (0: it moved faster in the last sub-step, which wakes its neighbours).
  std::vector<uint32_t> still_, tstill_;
  uint32_t sleep_substeps_ = UINT32_MAX;
  // Set (atomically) during a sub-step for a sleeping particle that a moving one wakes.
  std::vector<uint8_t> wake_;
  std::vector<uint8_t> moved_;  // per slot: moved half the skin in this sub-step (IntegratePass)
  // Fast particles (no lists; see BuildLists): flags per slot, their slots and their grid at
  // the current positions (their reactions on slow particles go into react_).
  std::vector<uint8_t> fast_;
  std::vector<uint32_t> fast_list_, fast_cells_, movers_;
  CellTable fast_table_;
  std::vector<uint32_t> id_, tid_, cells_;
  uint32_t next_id_ = 0;
  CellTable table_;
  // Neighbour lists: particle i's neighbours at list_[i * list_stride() ...]: list_dyn_[i]
  // dynamic slots, then list_static_[i] static slots, then list_fg_[i] foreground slots, at
  // most list_cap_ in all; a row has kListPad more entries, which the vectorised build
  // overwrites (it stores 8 slots at a time). Positions at the last build (x0_..) measure how
  // far particles have moved since.
  static constexpr int kListPad = 8;
  std::size_t list_stride() const { return static_cast<std::size_t>(list_cap_ + kListPad); }
  // The dynamic part of a row is split: first the list_up_[i] slots j > i (the pairs particle
  // i evaluates for both sides in the explicit sub-step), then the slots j < i.
  std::vector<uint32_t> list_, list_dyn_, list_static_, list_fg_, list_up_;
  int list_cap_ = 48;
  std::vector<float> x0_, y0_, z0_;
  // Explicit sub-step (half lists): p4_ / v4_ the dynamic state interleaved (packed at the
  // start of each sub-step); own_[i] particle i's summed contact accelerations (w: 1 when its
  // list holds a sleeping dynamic neighbour, which it may have to wake); react_ the
  // reactions of the pairs each part of the particles evaluated for the other side (one row of
  // max_dynamic per part; FastPass's part p writes the fast particles' reactions into row p
  // too), summed into the particle's acceleration and cleared by the integration; part_ the
  // parts' [begin, end) slots, balanced by list lengths (parts, not threads: the sums do not
  // depend on the scheduling), work_ each particle's share of that balance.
  std::vector<Float4> p4_, v4_, own_, react_;
  std::vector<uint32_t> work_;
  std::vector<uint32_t> lower_;  // per thread: ListScratch::lower
  std::vector<int> part_;
  int parts_ = 1;
  // Soft solver. Per list entry: accumulated normal impulse and shear impulse (per unit mass,
  // m/s), the previous lists' copies (for the carry-over at a rebuild) and per particle the
  // three walls' impulses. row_[slot]: the particle's row in the previous lists (UINT32_MAX:
  // none), permuted with the other arrays by Rebin.
  struct ContactState {
    float lam = 0, jx = 0, jy = 0, jz = 0;
  };
  // An active contact of one sub-step: where the other particle's velocity is in the iterate
  // arrays, its list entry, the normal (towards it), the overlap and the impulses.
  struct SoftContact {
    uint32_t v, q;
    float nx, ny, nz, overlap;
    ContactState s;
  };
  std::vector<ContactState> state_, state_prev_, wall_state_, twall_state_;  // walls: 3 per slot
  std::vector<uint32_t> list_prev_, list_dyn_prev_, list_static_prev_, list_fg_prev_;
  int list_cap_prev_ = 0;
  bool have_prev_lists_ = false, static_changed_ = false;
  std::vector<uint32_t> row_, trow_;
  std::vector<SoftContact> contacts_;  // n * list_cap_ slab
  std::vector<uint32_t> num_contacts_;
  // Jacobi iterates (dynamic slots, then the foreground's velocities, then one zero for the
  // static set), v + g h, and the active contacts per slot (0 past the dynamic ones: infinite
  // mass) as a float for the mass splitting.
  std::vector<float> iv_[2][3], sv_[3], split_;
  // Static neighbours cached per particle (rows of list_cap_ slots in order of addition;
  // srow_[slot] is the row, permuted by Rebin): the slots of the static set within 2r + skin
  // of where the row was built (its head), valid while the head's gen == static_gen_
  // (SetStatic and list growth bump it). Static particles never move, so a rebuild keeps
  // them instead of querying the static grid while the particle is within half the skin of
  // that position. The explicit sub-step reads a particle's static neighbours from its row
  // (list_static_[slot] of them; the list leaves their room unwritten), the soft solver from
  // the list (a rebuild copies them there). The heads (where the row was built, how many
  // slots, generation: one 32-byte line) are per slot, permuted by Rebin with the particles.
  struct alignas(32) StaticCacheHead {
    float x = 0, y = 0, z = 0;
    uint32_t n = 0, gen = 0;
  };
  std::vector<uint32_t> scache_, srow_, tsrow_;
  std::vector<StaticCacheHead> scache_head_, tscache_head_;  // per slot (permuted by Rebin)
  uint32_t static_gen_ = 1;
  int scache_cap_ = 0;
  bool rebuild_ = true;  // a set changed: re-bin and rebuild before the next sub-step
  // The skin of the present lists: the options' one, or 0 for the rest of a Step() (explicit
  // solver) once lists with it lasted a single sub-step; list_age_ counts the sub-steps since
  // the last build.
  float skin_ = 0;
  int list_age_ = 0;
  // Whether a particle may be asleep: set when one ended the last sub-step asleep (the
  // sub-steps then look for sleeping neighbours to wake; while none sleeps, they skip that).
  bool maybe_asleep_ = true;
  // The present lists hold, of the dynamic pairs, all j > i (the half the explicit sub-step
  // evaluates for both sides) and of j < i only the sleeping ones (the rest of that half the
  // sub-step never reads: an awake j evaluates the pair itself). Built so while the lists have
  // no skin (they last one sub-step, so a particle that falls asleep is in the next ones).
  // sleep_prefix_[s] counts the sleeping slots below s at that build, so
  // a run below i without one is not scanned, and awake_skip_ drops the awake ones (both
  // filled only while something may sleep).
  bool upper_lists_ = false;
  bool lower_sleepers_ = false;  // upper_lists_ and something may sleep
  std::vector<uint32_t> sleep_prefix_;
  std::vector<uint8_t> awake_skip_;
  int64_t rebuilds_ = 0;
  StepTimes times_;
  double time_s_ = 0;
};

/// Foreground points from a world-frame vertex map (e.g. the foreground's raycast): every
/// `stride`-th pixel along x and y whose vertex is valid (finite and not all zero: the raycast
/// writes zero where a ray missed). Reuses `out`.
void SampleVertexMap(ImageView<const Eigen::Vector3f> vertices_world, int stride,
                     std::vector<Eigen::Vector3f>& out);

}  // namespace ff::particles
