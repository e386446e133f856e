#include "ff/retrodepth/stylus.h"

#include <cmath>
#include <vector>

#include <Eigen/Eigenvalues>

#include "ff/core/error.h"

namespace ff::retrodepth {

void StylusOptions::Check() const {
  FF_CHECK(k >= 2 && k <= 100, "StylusOptions: k must be in 2..100");
  FF_CHECK(max_tip_angle_deg > 0 && max_tip_angle_deg < 180,
           "StylusOptions: max_tip_angle_deg in (0, 180)");
  FF_CHECK(body_points >= 4 && skip_points >= 0 && skip_points < body_points,
           "StylusOptions: need body_points >= 4 and 0 <= skip_points < body_points");
}

StylusEstimate DetectStylus(const Contour3D& s, const StylusOptions& o) {
  o.Check();
  StylusEstimate est;
  const contour::Contour& c = s.contour;
  const int n = c.size();
  if (n < 2 * std::max(o.k, o.body_points) + 1 || static_cast<int>(s.points.size()) != n)
    return est;
  // 1. The sharpest convex peak.
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2f p = c.pixels[i].cast<float>();
    const Eigen::Vector2f a = c.pixels[(i - o.k + n) % n].cast<float>() - p;
    const Eigen::Vector2f b = c.pixels[(i + o.k) % n].cast<float>() - p;
    if (c.normals[i].dot(a + b) >= 0) continue;  // concave
    const float cosang = a.dot(b) / std::max(a.norm() * b.norm(), 1e-6f);
    const float angle = std::acos(std::clamp(cosang, -1.f, 1.f)) * 180.f / static_cast<float>(M_PI);
    if (angle < est.tip_angle_deg) {
      est.tip_angle_deg = angle;
      est.tip_index = i;
    }
  }
  if (est.tip_index < 0 || est.tip_angle_deg > o.max_tip_angle_deg) return est;
  // 2. 3D line through both sides of the pen near the tip.
  std::vector<Eigen::Vector3d> pts;
  for (int side = -1; side <= 1; side += 2) {
    for (int j = o.skip_points + 1; j <= o.body_points; ++j) {
      const Eigen::Vector3f& p = s.points[((est.tip_index + side * j) % n + n) % n];
      if (p.allFinite()) pts.push_back(p.cast<double>());
    }
  }
  if (pts.size() < 8) return est;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : pts) mean += p;
  mean /= static_cast<double>(pts.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : pts) cov += (p - mean) * (p - mean).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Eigen::Vector3d dir = eig.eigenvectors().col(2);
  const Eigen::Vector3f& tip_point = s.points[est.tip_index];
  if (!tip_point.allFinite()) return est;
  // Direction from the tip toward the body (the fitted points' mean).
  if (dir.dot(mean - tip_point.cast<double>()) < 0) dir = -dir;
  // The tip on the axis: the contour's tip projected onto the fitted line.
  const Eigen::Vector3d tp = tip_point.cast<double>();
  const Eigen::Vector3d on_axis = mean + dir * dir.dot(tp - mean);
  est.tip = on_axis.cast<float>();
  est.direction = dir.normalized().cast<float>();
  est.found = true;
  return est;
}

}  // namespace ff::retrodepth
