// Test-only analytic scene (planes, spheres, boxes) with an exact depth renderer, so the fusion
// tests have ground truth without depending on the simulator library.
#pragma once

#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Core>

#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"

namespace ff::fusion::testing {

struct AnalyticScene {
  struct Plane { Eigen::Vector3d n; double d; };  // n . x = d, n unit
  struct Sphere { Eigen::Vector3d c; double r; };
  struct Box { Eigen::Vector3d lo, hi; };
  std::vector<Plane> planes;
  std::vector<Sphere> spheres;
  std::vector<Box> boxes;

  /// Nearest hit distance along unit ray o + t d (t > 1e-6), or +inf.
  double Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d) const {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& p : planes) {
      const double den = p.n.dot(d);
      if (std::abs(den) < 1e-12) continue;
      const double t = (p.d - p.n.dot(o)) / den;
      if (t > 1e-6 && t < best) best = t;
    }
    for (const auto& s : spheres) {
      const Eigen::Vector3d oc = o - s.c;
      const double b = oc.dot(d), c = oc.squaredNorm() - s.r * s.r;
      const double disc = b * b - c;
      if (disc < 0) continue;
      const double t = -b - std::sqrt(disc);
      if (t > 1e-6 && t < best) best = t;
    }
    for (const auto& bx : boxes) {
      double t0 = 0, t1 = std::numeric_limits<double>::infinity();
      bool miss = false;
      for (int a = 0; a < 3 && !miss; ++a) {
        if (std::abs(d[a]) < 1e-12) {
          miss = o[a] < bx.lo[a] || o[a] > bx.hi[a];
          continue;
        }
        double ta = (bx.lo[a] - o[a]) / d[a], tb = (bx.hi[a] - o[a]) / d[a];
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
        miss = t0 > t1;
      }
      if (!miss && t0 > 1e-6 && t0 < best) best = t0;
    }
    return best;
  }

  /// Exact depth (camera z) for every pixel; 0 where nothing is hit within max_depth.
  Image<float> RenderDepth(const Intrinsics& k, const Rigid3d& world_from_cam,
                           double max_depth = 10.0) const {
    Image<float> depth(k.width, k.height);
    const Eigen::Matrix3d R = world_from_cam.rotation_matrix();
    const Eigen::Vector3d o = world_from_cam.translation();
    for (int y = 0; y < k.height; ++y)
      for (int x = 0; x < k.width; ++x) {
        const Eigen::Vector3d ray((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0);
        const double len = ray.norm();
        const double t = Intersect(o, R * ray / len);
        const double z = t / len;
        depth(x, y) = (std::isfinite(t) && z < max_depth) ? static_cast<float>(z) : 0.0f;
      }
    return depth;
  }
};

/// A corner of a room with furniture: three walls and a floor plus boxes and spheres, so
/// point-to-plane ICP is constrained in all six degrees of freedom. World = the first camera's
/// frame looking +z at the corner from about 1.8 m.
inline AnalyticScene CornerRoom() {
  AnalyticScene s;
  s.planes.push_back({Eigen::Vector3d(0, 0, -1), -2.2});           // back wall z = 2.2
  s.planes.push_back({Eigen::Vector3d(1, 0, 0), -0.9});            // left wall x = -0.9
  s.planes.push_back({Eigen::Vector3d(0, -1, 0), -0.6});           // floor y = 0.6 (y down)
  s.boxes.push_back({Eigen::Vector3d(-0.5, 0.2, 1.3), Eigen::Vector3d(-0.1, 0.6, 1.7)});
  s.boxes.push_back({Eigen::Vector3d(0.25, 0.35, 1.5), Eigen::Vector3d(0.55, 0.6, 2.0)});
  s.spheres.push_back({Eigen::Vector3d(0.1, 0.05, 1.6), 0.18});
  s.spheres.push_back({Eigen::Vector3d(-0.6, -0.3, 1.9), 0.12});
  s.spheres.push_back({Eigen::Vector3d(0.45, -0.25, 2.0), 0.15});
  return s;
}

}  // namespace ff::fusion::testing
