#include "ff/particles/particle_system.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff::particles {

void ParticleOptions::Check() const {
  auto positive = [](float v) { return v > 0 && std::isfinite(v); };
  auto non_negative = [](float v) { return v >= 0 && std::isfinite(v); };
  FF_CHECK(positive(radius_m), "ParticleOptions.radius_m must be positive, got ", radius_m);
  FF_CHECK(positive(spring), "ParticleOptions.spring must be positive, got ", spring);
  FF_CHECK(non_negative(damping), "ParticleOptions.damping must be >= 0, got ", damping);
  FF_CHECK(non_negative(shear), "ParticleOptions.shear must be >= 0, got ", shear);
  FF_CHECK(gravity_mps2.allFinite(), "ParticleOptions.gravity_mps2 must be finite");
  FF_CHECK(positive(dt_s), "ParticleOptions.dt_s must be positive, got ", dt_s);
  FF_CHECK(substeps >= 1 && substeps <= 1000, "ParticleOptions.substeps must be in [1, 1000], got ",
           substeps);
  FF_CHECK(positive(max_speed_mps), "ParticleOptions.max_speed_mps must be positive, got ",
           max_speed_mps);
  const float h = dt_s / substeps;
  FF_CHECK(std::sqrt(spring) * h <= 0.5f, "ParticleOptions: sub-step ", h,
           " s is too long for spring ", spring, " (sqrt(spring) * dt / substeps = ",
           std::sqrt(spring) * h, " must be <= 0.5 for stable piles): raise substeps or lower spring");
  FF_CHECK((damping + shear) * h <= 0.15f, "ParticleOptions: (damping + shear) * dt / substeps = ",
           (damping + shear) * h, " must be <= 0.15 for stable piles: raise substeps");
  FF_CHECK(max_speed_mps * h <= radius_m, "ParticleOptions: max_speed_mps * dt / substeps (",
           max_speed_mps * h, " m) exceeds the radius (", radius_m,
           " m): particles could tunnel; lower the speed or raise substeps");
  FF_CHECK(max_speed_mps < std::sqrt(spring) * radius_m, "ParticleOptions: max_speed_mps (",
           max_speed_mps, ") must stay below sqrt(spring) * radius_m (", std::sqrt(spring) * radius_m,
           "): a faster particle pushes through a contact");
  FF_CHECK(bounds_min_m.allFinite() && bounds_max_m.allFinite(),
           "ParticleOptions.bounds_min_m / bounds_max_m must be finite");
  FF_CHECK((bounds_max_m - bounds_min_m).minCoeff() >= 4 * radius_m,
           "ParticleOptions: bounds must be at least two diameters wide on every axis");
  FF_CHECK(max_dynamic >= 1 && max_dynamic <= (1 << 24),
           "ParticleOptions.max_dynamic must be in [1, 2^24], got ", max_dynamic);
  FF_CHECK(max_static >= 0 && max_static <= (1 << 26),
           "ParticleOptions.max_static must be in [0, 2^26], got ", max_static);
  FF_CHECK(max_foreground >= 0 && max_foreground <= (1 << 24),
           "ParticleOptions.max_foreground must be in [0, 2^24], got ", max_foreground);
  // The grid: one diameter per cell over the bounds (throws when it would be too large).
  GridGeometry::Make(bounds_min_m, bounds_max_m, 2 * radius_m);
}

namespace {

struct ContactParams {
  float diameter, diameter2, spring, damping, shear;
};

// Candidate neighbours gathered per particle before the vectorised contact pass.
constexpr int kCandidates = 256;

// Sums the contact accelerations on particle i (position p, velocity v) from the n candidates
// (X, Y, Z, velocities VX..). The particle itself, if among them, sits at distance 0 and is
// skipped by the d2 > 0 test.
inline void Accumulate(const float* X, const float* Y, const float* Z, const float* VX,
                       const float* VY, const float* VZ, int n, float px, float py, float pz,
                       float vx, float vy, float vz, const ContactParams& c, float& ax, float& ay,
                       float& az) {
  float sx = 0, sy = 0, sz = 0;
#pragma omp simd reduction(+ : sx, sy, sz) aligned(X, Y, Z, VX, VY, VZ : 32)
  for (int j = 0; j < n; ++j) {
    const float dx = X[j] - px, dy = Y[j] - py, dz = Z[j] - pz;
    const float d2 = dx * dx + dy * dy + dz * dz;
    const bool touch = d2 < c.diameter2 && d2 > 1e-16f;
    const float inv = touch ? 1.0f / std::sqrt(d2) : 0.0f;
    const float nx = dx * inv, ny = dy * inv, nz = dz * inv;
    const float overlap = touch ? c.diameter - d2 * inv : 0.0f;
    const float rvx = VX[j] - vx, rvy = VY[j] - vy, rvz = VZ[j] - vz;  // v_j - v_i
    const float vn = rvx * nx + rvy * ny + rvz * nz;
    // spring + normal damping along n; shear on the tangential part (v - vn n).
    const float fn = -c.spring * overlap + (c.damping - c.shear) * vn;
    const float shear = touch ? c.shear : 0.0f;
    sx += fn * nx + shear * rvx;
    sy += fn * ny + shear * rvy;
    sz += fn * nz + shear * rvz;
  }
  ax += sx;
  ay += sy;
  az += sz;
}

// A wall on one axis: penetration pen > 0 (radius minus distance to the wall), `a` the axis
// velocity component, (t1, t2) the tangential components. Equivalent to a pair contact with a
// body at rest on the other side of the wall.
inline void Wall(float pen, float sign, float va, float vt1, float vt2, const ContactParams& c,
                 float& aa, float& at1, float& at2) {
  if (pen <= 0) return;
  aa += sign * c.spring * pen - c.damping * va;
  at1 -= c.shear * vt1;
  at2 -= c.shear * vt2;
}

void CheckFinite(const std::vector<Eigen::Vector3f>& p, const char* what) {
  for (std::size_t i = 0; i < p.size(); ++i)
    FF_CHECK(p[i].allFinite(), what, ": point ", i, " is not finite");
}

}  // namespace

void ParticleSystem::FixedSet::Build(const GridGeometry& g, const Eigen::Vector3f& lo,
                                     const Eigen::Vector3f& hi,
                                     const std::vector<Eigen::Vector3f>& p,
                                     const std::vector<Eigen::Vector3f>* v) {
  kept.clear();
  for (std::size_t i = 0; i < p.size(); ++i)
    if ((p[i].array() >= lo.array()).all() && (p[i].array() <= hi.array()).all())
      kept.push_back(static_cast<uint32_t>(i));
  const int m = static_cast<int>(kept.size());
  cells.resize(m);
  ParallelFor(0, m, [&](int s) {
    const Eigen::Vector3f& q = p[kept[s]];
    cells[s] = g.CellOf(q.x(), q.y(), q.z());
  });
  table.Build(cells.data(), m);
  x.resize(m);
  y.resize(m);
  z.resize(m);
  if (v) {
    vx.resize(m);
    vy.resize(m);
    vz.resize(m);
  }
  const uint32_t* order = table.order();
  ParallelFor(0, m, [&](int s) {
    const uint32_t i = kept[order[s]];
    x[s] = p[i].x();
    y[s] = p[i].y();
    z[s] = p[i].z();
    if (v) {
      vx[s] = (*v)[i].x();
      vy[s] = (*v)[i].y();
      vz[s] = (*v)[i].z();
    }
  });
}

ParticleSystem::ParticleSystem(const ParticleOptions& options) : options_(options) {
  options_.Check();
  grid_ = GridGeometry::Make(options_.bounds_min_m, options_.bounds_max_m, 2 * options_.radius_m);
  const std::size_t n = static_cast<std::size_t>(options_.max_dynamic);
  for (auto* a : {&x_, &y_, &z_, &vx_, &vy_, &vz_, &tx_, &ty_, &tz_, &tvx_, &tvy_, &tvz_})
    a->resize(n);
  id_.resize(n);
  tid_.resize(n);
  cells_.resize(n);
  table_.Reset(grid_);
  table_.Reserve(options_.max_dynamic);
  static_.table.Reset(grid_);
  fg_.table.Reset(grid_);
  fg_prev_.table.Reset(grid_);
  for (FixedSet* f : {&fg_, &fg_prev_}) {
    f->table.Reserve(options_.max_foreground);
    for (auto* a : {&f->x, &f->y, &f->z, &f->vx, &f->vy, &f->vz}) a->reserve(options_.max_foreground);
    f->cells.reserve(options_.max_foreground);
    f->kept.reserve(options_.max_foreground);
  }
}

int ParticleSystem::SetStatic(const std::vector<Eigen::Vector3f>& positions) {
  CheckFinite(positions, "ParticleSystem::SetStatic");
  FF_CHECK(positions.size() <= static_cast<std::size_t>(options_.max_static),
           "ParticleSystem::SetStatic: ", positions.size(), " points exceed max_static (",
           options_.max_static, ")");
  static_.Build(grid_, options_.bounds_min_m, options_.bounds_max_m, positions, nullptr);
  return static_.size();
}

void ParticleSystem::SetForeground(const std::vector<Eigen::Vector3f>& positions,
                                   const std::vector<Eigen::Vector3f>& velocities) {
  CheckFinite(positions, "ParticleSystem::SetForeground");
  CheckFinite(velocities, "ParticleSystem::SetForeground (velocities)");
  FF_CHECK(positions.size() == velocities.size(), "ParticleSystem::SetForeground: ",
           positions.size(), " positions but ", velocities.size(), " velocities");
  FF_CHECK(positions.size() <= static_cast<std::size_t>(options_.max_foreground),
           "ParticleSystem::SetForeground: ", positions.size(), " points exceed max_foreground (",
           options_.max_foreground, ")");
  std::swap(fg_, fg_prev_);
  fg_.Build(grid_, options_.bounds_min_m, options_.bounds_max_m, positions, &velocities);
}

void ParticleSystem::SetForeground(const std::vector<Eigen::Vector3f>& positions, float frame_dt_s) {
  FF_CHECK(frame_dt_s > 0 && std::isfinite(frame_dt_s),
           "ParticleSystem::SetForeground: frame_dt_s must be positive, got ", frame_dt_s);
  CheckFinite(positions, "ParticleSystem::SetForeground");
  FF_CHECK(positions.size() <= static_cast<std::size_t>(options_.max_foreground),
           "ParticleSystem::SetForeground: ", positions.size(), " points exceed max_foreground (",
           options_.max_foreground, ")");
  std::swap(fg_, fg_prev_);
  fg_.Build(grid_, options_.bounds_min_m, options_.bounds_max_m, positions, nullptr);
  const int m = fg_.size();
  fg_.vx.resize(m);
  fg_.vy.resize(m);
  fg_.vz.resize(m);
  const FixedSet& prev = fg_prev_;
  const float d2max = 4 * options_.radius_m * options_.radius_m;
  const float inv_dt = 1.0f / frame_dt_s;
  ParallelFor(0, m, [&](int s) {
    const float px = fg_.x[s], py = fg_.y[s], pz = fg_.z[s];
    float best = d2max;
    float bx = px, by = py, bz = pz;  // no match: zero velocity
    if (prev.size() > 0)
      ForEachNeighbourRun(prev.table, px, py, pz, [&](uint32_t b, uint32_t e) {
        for (uint32_t j = b; j < e; ++j) {
          const float dx = prev.x[j] - px, dy = prev.y[j] - py, dz = prev.z[j] - pz;
          const float d2 = dx * dx + dy * dy + dz * dz;
          if (d2 < best) {
            best = d2;
            bx = prev.x[j];
            by = prev.y[j];
            bz = prev.z[j];
          }
        }
      });
    fg_.vx[s] = (px - bx) * inv_dt;
    fg_.vy[s] = (py - by) * inv_dt;
    fg_.vz[s] = (pz - bz) * inv_dt;
  });
}

void ParticleSystem::ClearForeground() {
  const std::vector<Eigen::Vector3f> none;
  fg_.Build(grid_, options_.bounds_min_m, options_.bounds_max_m, none, &none);
  fg_prev_.Build(grid_, options_.bounds_min_m, options_.bounds_max_m, none, &none);
}

void ParticleSystem::AddDynamic(const std::vector<Eigen::Vector3f>& positions,
                                const std::vector<Eigen::Vector3f>& velocities) {
  CheckFinite(positions, "ParticleSystem::AddDynamic");
  CheckFinite(velocities, "ParticleSystem::AddDynamic (velocities)");
  FF_CHECK(positions.size() == velocities.size(), "ParticleSystem::AddDynamic: ", positions.size(),
           " positions but ", velocities.size(), " velocities");
  FF_CHECK(static_cast<std::size_t>(n_) + positions.size() <=
               static_cast<std::size_t>(options_.max_dynamic),
           "ParticleSystem::AddDynamic: ", n_ + positions.size(), " particles exceed max_dynamic (",
           options_.max_dynamic, ")");
  const Eigen::Vector3f& lo = options_.bounds_min_m;
  const Eigen::Vector3f& hi = options_.bounds_max_m;
  for (std::size_t i = 0; i < positions.size(); ++i)
    FF_CHECK((positions[i].array() >= lo.array()).all() && (positions[i].array() <= hi.array()).all(),
             "ParticleSystem::AddDynamic: point ", i, " (", positions[i].transpose(),
             ") is outside the bounds");
  for (std::size_t i = 0; i < positions.size(); ++i, ++n_) {
    x_[n_] = positions[i].x();
    y_[n_] = positions[i].y();
    z_[n_] = positions[i].z();
    vx_[n_] = velocities[i].x();
    vy_[n_] = velocities[i].y();
    vz_[n_] = velocities[i].z();
    id_[n_] = next_id_++;
  }
  // Re-bin from the current arrays: copy them to the staging side first.
  std::copy_n(x_.begin(), n_, tx_.begin());
  std::copy_n(y_.begin(), n_, ty_.begin());
  std::copy_n(z_.begin(), n_, tz_.begin());
  std::copy_n(vx_.begin(), n_, tvx_.begin());
  std::copy_n(vy_.begin(), n_, tvy_.begin());
  std::copy_n(vz_.begin(), n_, tvz_.begin());
  std::copy_n(id_.begin(), n_, tid_.begin());
  Rebin();
}

void ParticleSystem::Spawn(const Eigen::Vector3f& lo_in, const Eigen::Vector3f& hi_in, int count,
                           uint32_t seed) {
  FF_CHECK(count >= 0, "ParticleSystem::Spawn: count must be >= 0, got ", count);
  FF_CHECK(lo_in.allFinite() && hi_in.allFinite(), "ParticleSystem::Spawn: box must be finite");
  const float r = options_.radius_m, spacing = 2.1f * r;
  const Eigen::Vector3f lo = lo_in.cwiseMax(options_.bounds_min_m) + Eigen::Vector3f::Constant(r);
  const Eigen::Vector3f hi = hi_in.cwiseMin(options_.bounds_max_m) - Eigen::Vector3f::Constant(r);
  Eigen::Vector3i per_axis;
  for (int a = 0; a < 3; ++a)
    per_axis[a] = hi[a] >= lo[a] ? static_cast<int>(std::floor((hi[a] - lo[a]) / spacing)) + 1 : 0;
  const double capacity = static_cast<double>(per_axis.x()) * per_axis.y() * per_axis.z();
  FF_CHECK(capacity >= count, "ParticleSystem::Spawn: the box (clipped to the bounds) holds ",
           capacity, " particles at 1.05 diameters spacing, ", count, " were asked for");
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> jitter(-0.02f * r, 0.02f * r);
  std::vector<Eigen::Vector3f> p(count), v(count, Eigen::Vector3f::Zero());
  for (int n = 0; n < count; ++n) {
    const int ix = n % per_axis.x(), iy = (n / per_axis.x()) % per_axis.y();
    const int iz = n / (per_axis.x() * per_axis.y());
    p[n] = lo + spacing * Eigen::Vector3f(ix, iy, iz) +
           Eigen::Vector3f(jitter(rng), jitter(rng), jitter(rng));
    p[n] = p[n].cwiseMax(options_.bounds_min_m).cwiseMin(options_.bounds_max_m);
  }
  AddDynamic(p, v);
}

void ParticleSystem::ClearDynamic() {
  n_ = 0;
  table_.Build(cells_.data(), 0);
}

void ParticleSystem::Rebin() {
  ParallelFor(0, n_, [&](int i) { cells_[i] = grid_.CellOf(tx_[i], ty_[i], tz_[i]); });
  table_.Build(cells_.data(), n_);
  const uint32_t* order = table_.order();
  ParallelFor(0, n_, [&](int s) {
    const uint32_t i = order[s];
    x_[s] = tx_[i];
    y_[s] = ty_[i];
    z_[s] = tz_[i];
    vx_[s] = tvx_[i];
    vy_[s] = tvy_[i];
    vz_[s] = tvz_[i];
    id_[s] = tid_[i];
  });
}

void ParticleSystem::Step() {
  const float h = options_.dt_s / options_.substeps;
  for (int s = 0; s < options_.substeps; ++s) SubStep(h);
  time_s_ += options_.dt_s;
}

void ParticleSystem::SubStep(float h) {
  if (n_ == 0) return;
  const float r = options_.radius_m;
  const ContactParams c{2 * r, 4 * r * r, options_.spring, options_.damping, options_.shear};
  const Eigen::Vector3f g = options_.gravity_mps2;
  const Eigen::Vector3f lo = options_.bounds_min_m, hi = options_.bounds_max_m;
  const float vmax2 = options_.max_speed_mps * options_.max_speed_mps;
  const bool has_static = static_.size() > 0, has_fg = fg_.size() > 0;
  const float* X = x_.data();
  const float* Y = y_.data();
  const float* Z = z_.data();
  const float* VX = vx_.data();
  const float* VY = vy_.data();
  const float* VZ = vz_.data();
  ParallelForDynamic(0, n_, 256, [&](int i) {
    const float px = X[i], py = Y[i], pz = Z[i], vx = VX[i], vy = VY[i], vz = VZ[i];
    float ax = 0, ay = 0, az = 0;
    // 1. Contacts. The neighbour runs are short (a few particles per cell), too short for SIMD
    // on their own: copy them into one candidate list (contiguous copies) and evaluate it in
    // one vectorised pass. Static candidates get zero velocity.
    alignas(32) float cx[kCandidates], cy[kCandidates], cz[kCandidates];
    alignas(32) float cvx[kCandidates], cvy[kCandidates], cvz[kCandidates];
    int count = 0;
    auto flush = [&] {
      // Pad to whole 8-lane vectors with far-away dummies (no contact), so no scalar
      // remainder loop runs.
      for (; count % 8 != 0; ++count) {
        cx[count] = cy[count] = cz[count] = 1e18f;
        cvx[count] = cvy[count] = cvz[count] = 0.0f;
      }
      Accumulate(cx, cy, cz, cvx, cvy, cvz, count, px, py, pz, vx, vy, vz, c, ax, ay, az);
      count = 0;
    };
    auto gather = [&](const float* SX, const float* SY, const float* SZ, const float* SVX,
                      const float* SVY, const float* SVZ, uint32_t b, uint32_t e) {
      while (b < e) {
        if (count == kCandidates) flush();
        const int m = std::min<int>(static_cast<int>(e - b), kCandidates - count);
        // Plain loops: runs are a few elements, too short for a memmove call to pay off.
        for (int q = 0; q < m; ++q) {
          cx[count + q] = SX[b + q];
          cy[count + q] = SY[b + q];
          cz[count + q] = SZ[b + q];
        }
        for (int q = 0; q < m; ++q) {
          cvx[count + q] = SVX ? SVX[b + q] : 0.0f;
          cvy[count + q] = SVX ? SVY[b + q] : 0.0f;
          cvz[count + q] = SVX ? SVZ[b + q] : 0.0f;
        }
        count += m;
        b += static_cast<uint32_t>(m);
      }
    };
    ForEachNeighbourRun(table_, px, py, pz, [&](uint32_t b, uint32_t e) {
      gather(X, Y, Z, VX, VY, VZ, b, e);
    });
    if (has_static)
      ForEachNeighbourRun(static_.table, px, py, pz, [&](uint32_t b, uint32_t e) {
        gather(static_.x.data(), static_.y.data(), static_.z.data(), nullptr, nullptr, nullptr, b, e);
      });
    if (has_fg)
      ForEachNeighbourRun(fg_.table, px, py, pz, [&](uint32_t b, uint32_t e) {
        gather(fg_.x.data(), fg_.y.data(), fg_.z.data(), fg_.vx.data(), fg_.vy.data(),
               fg_.vz.data(), b, e);
      });
    flush();
    // The bounds as walls.
    Wall(r - (px - lo.x()), 1, vx, vy, vz, c, ax, ay, az);
    Wall(r - (hi.x() - px), -1, vx, vy, vz, c, ax, ay, az);
    Wall(r - (py - lo.y()), 1, vy, vx, vz, c, ay, ax, az);
    Wall(r - (hi.y() - py), -1, vy, vx, vz, c, ay, ax, az);
    Wall(r - (pz - lo.z()), 1, vz, vx, vy, c, az, ax, ay);
    Wall(r - (hi.z() - pz), -1, vz, vx, vy, c, az, ax, ay);
    // 2. Symplectic Euler with the speed clamp.
    float nvx = vx + (g.x() + ax) * h, nvy = vy + (g.y() + ay) * h, nvz = vz + (g.z() + az) * h;
    const float s2 = nvx * nvx + nvy * nvy + nvz * nvz;
    if (s2 > vmax2) {
      const float k = options_.max_speed_mps / std::sqrt(s2);
      nvx *= k;
      nvy *= k;
      nvz *= k;
    }
    tvx_[i] = nvx;
    tvy_[i] = nvy;
    tvz_[i] = nvz;
    tx_[i] = std::clamp(px + nvx * h, lo.x(), hi.x());
    ty_[i] = std::clamp(py + nvy * h, lo.y(), hi.y());
    tz_[i] = std::clamp(pz + nvz * h, lo.z(), hi.z());
    tid_[i] = id_[i];
  });
  // 3. Back into cell order.
  Rebin();
}

std::vector<Eigen::Vector3f> ParticleSystem::Positions() const {
  std::vector<Eigen::Vector3f> p(n_);
  for (int i = 0; i < n_; ++i) p[i] = position(i);
  return p;
}

std::vector<Eigen::Vector3f> ParticleSystem::Velocities() const {
  std::vector<Eigen::Vector3f> v(n_);
  for (int i = 0; i < n_; ++i) v[i] = velocity(i);
  return v;
}

ParticleStats ParticleSystem::Stats() const {
  ParticleStats s;
  s.num_dynamic = n_;
  s.num_static = static_.size();
  s.num_foreground = fg_.size();
  const Eigen::Vector3d g = options_.gravity_mps2.cast<double>();
  double max2 = 0;
  for (int i = 0; i < n_; ++i) {
    const Eigen::Vector3d v = velocity(i).cast<double>();
    s.kinetic_energy += 0.5 * v.squaredNorm();
    s.potential_energy -= g.dot(position(i).cast<double>());
    s.momentum += v;
    max2 = std::max(max2, v.squaredNorm());
  }
  s.max_speed_mps = std::sqrt(max2);
  return s;
}

void SampleVertexMap(ImageView<const Eigen::Vector3f> vertices_world, int stride,
                     std::vector<Eigen::Vector3f>& out) {
  FF_CHECK(stride >= 1, "SampleVertexMap: stride must be >= 1, got ", stride);
  out.clear();
  for (int y = 0; y < vertices_world.height(); y += stride) {
    const Eigen::Vector3f* row = vertices_world.row(y);
    for (int x = 0; x < vertices_world.width(); x += stride) {
      const Eigen::Vector3f& v = row[x];
      if (v.allFinite() && !v.isZero(0)) out.push_back(v);
    }
  }
}

}  // namespace ff::particles
