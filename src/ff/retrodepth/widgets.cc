#include "ff/retrodepth/widgets.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Eigenvalues>

#include "ff/core/error.h"

namespace ff::retrodepth {

WidgetPlane FitWidgetPlane(const Contour3D& widget, int min_points) {
  WidgetPlane plane;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  int n = 0;
  for (const Eigen::Vector3f& p : widget.points) {
    if (!p.allFinite()) continue;
    sum += p.cast<double>();
    ++n;
  }
  plane.points = n;
  if (n < std::max(min_points, 3)) return plane;
  const Eigen::Vector3d c = sum / n;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3f& p : widget.points) {
    if (!p.allFinite()) continue;
    const Eigen::Vector3d d = p.cast<double>() - c;
    cov += d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Eigen::Vector3d normal = eig.eigenvectors().col(0);  // smallest eigenvalue
  if (normal.z() > 0) normal = -normal;                // toward the cameras
  plane.centroid = c.cast<float>();
  plane.normal = normal.cast<float>();
  plane.rms_m = static_cast<float>(std::sqrt(std::max(0.0, eig.eigenvalues()(0)) / n));
  plane.valid = true;
  return plane;
}

Eigen::Matrix4f WidgetPose(const Contour3D& widget, const WidgetPlane& plane) {
  Eigen::Matrix4f T = Eigen::Matrix4f::Identity();
  if (!plane.valid) return T;
  const Eigen::Vector3f z = -plane.normal;
  // Principal axis of the points projected into the plane.
  Eigen::Matrix3f cov = Eigen::Matrix3f::Zero();
  for (const Eigen::Vector3f& p : widget.points) {
    if (!p.allFinite()) continue;
    Eigen::Vector3f d = p - plane.centroid;
    d -= z * z.dot(d);
    cov += d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3f> eig(cov);
  Eigen::Vector3f x = eig.eigenvectors().col(2);
  x = (x - z * z.dot(x)).normalized();
  if (x.x() < 0) x = -x;
  const Eigen::Vector3f y = z.cross(x);
  T.block<3, 1>(0, 0) = x;
  T.block<3, 1>(0, 1) = y;
  T.block<3, 1>(0, 2) = z;
  T.block<3, 1>(0, 3) = plane.centroid;
  return T;
}

void FingertipOptions::Check() const {
  FF_CHECK(k >= 2 && k <= 200, "FingertipOptions: k must be in 2..200");
  FF_CHECK(max_angle_deg > 0 && max_angle_deg < 180, "FingertipOptions: max_angle_deg in (0, 180)");
  FF_CHECK(min_separation >= 1, "FingertipOptions: min_separation must be >= 1");
}

std::vector<int> FingertipCandidates(const Contour3D& hand, const FingertipOptions& options) {
  options.Check();
  const contour::Contour& c = hand.contour;
  const int n = c.size();
  std::vector<int> out;
  if (n < 2 * options.k + 1) return out;
  std::vector<float> angle(n, 180.f);
  const float cos_max = std::cos(options.max_angle_deg * static_cast<float>(M_PI) / 180.f);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2f p = c.pixels[i].cast<float>();
    const Eigen::Vector2f a = c.pixels[(i - options.k + n) % n].cast<float>() - p;
    const Eigen::Vector2f b = c.pixels[(i + options.k) % n].cast<float>() - p;
    const float cosang = a.dot(b) / std::max(a.norm() * b.norm(), 1e-6f);
    // Convex: the neighbours' midpoint lies on the inner side (against the outward normal).
    if (cosang >= cos_max && c.normals[i].dot(0.5f * (a + b)) < 0) {
      angle[i] = std::acos(std::clamp(cosang, -1.f, 1.f)) * 180.f / static_cast<float>(M_PI);
    }
  }
  // Sharpest first, suppressing neighbours within min_separation along the contour.
  std::vector<int> order;
  for (int i = 0; i < n; ++i) {
    if (angle[i] < options.max_angle_deg) order.push_back(i);
  }
  std::sort(order.begin(), order.end(), [&](int a, int b) { return angle[a] < angle[b]; });
  for (int i : order) {
    bool near = false;
    for (int j : out) {
      const int d = std::abs(i - j);
      near = near || std::min(d, n - d) < options.min_separation;
    }
    if (!near) out.push_back(i);
  }
  return out;
}

void FingertipRefineOptions::Check() const {
  FF_CHECK(std::isfinite(radius_m) && radius_m > 0 && radius_m < 0.05f,
           "FingertipRefineOptions: radius_m must be in (0, 0.05) m");
  FF_CHECK(max_points >= 1 && max_points <= 1000,
           "FingertipRefineOptions: max_points must be in 1..1000");
  FF_CHECK(min_points >= 1 && min_points <= 2 * max_points + 1,
           "FingertipRefineOptions: min_points must be in 1..2 * max_points + 1");
}

bool RefineFingertip(const Contour3D& hand, int tip, const FingertipRefineOptions& options,
                     Eigen::Vector3f& out) {
  options.Check();
  const int n = static_cast<int>(hand.points.size());
  if (tip < 0 || tip >= n || static_cast<int>(hand.raw_depth_m.size()) != n) return false;
  const Eigen::Vector3f p_tip = hand.points[tip];
  if (!p_tip.allFinite() || !(p_tip.z() > 0)) return false;
  // Walk both ways along the contour while the points (moved along their rays to the tip's
  // depth) stay within the radius; keep their own depths.
  float depths[2 * 1000 + 1];
  int count = 0;
  const float r2 = options.radius_m * options.radius_m;
  auto visit = [&](int i) {
    const Eigen::Vector3f& p = hand.points[i];
    if (!p.allFinite() || !(p.z() > 0)) return false;
    if ((p * (p_tip.z() / p.z()) - p_tip).squaredNorm() > r2) return false;
    const float z = hand.raw_depth_m[i];
    if (std::isfinite(z) && z > 0) depths[count++] = z;
    return true;
  };
  visit(tip);
  const int reach = std::min(options.max_points, (n - 1) / 2);
  for (int side = -1; side <= 1; side += 2) {
    for (int k = 1; k <= reach; ++k) {
      if (!visit(((tip + side * k) % n + n) % n)) break;
    }
  }
  if (count < options.min_points) return false;
  std::nth_element(depths, depths + count / 2, depths + count);
  float z = depths[count / 2];
  if (count % 2 == 0) z = 0.5f * (z + *std::max_element(depths, depths + count / 2));
  out = p_tip * (z / p_tip.z());
  return true;
}

void TouchOptions::Check() const {
  FF_CHECK(std::isfinite(contact_offset_m) && contact_offset_m >= 0 && contact_offset_m < 0.05f,
           "TouchOptions: contact_offset_m must be in [0, 0.05) m");
  FF_CHECK(std::isfinite(down_m) && std::isfinite(up_m) && down_m > 0 && down_m <= up_m &&
               up_m < hover_max_m,
           "TouchOptions: need 0 < down_m <= up_m < hover_max_m");
  FF_CHECK(hysteresis_match_m > 0, "TouchOptions: hysteresis_match_m must be > 0");
  tracker.Check();
}

TouchDetector::TouchDetector(const TouchOptions& options)
    : options_(options), tracker_(options.tracker) {
  options_.Check();
}

const std::vector<input::TouchPoint>& TouchDetector::Update(
    const std::vector<FingertipOverWidget>& tips, const std::vector<WidgetPlane>& planes,
    double timestamp, std::vector<input::TouchPoint>& hovers) {
  hovers.clear();
  std::vector<input::TouchCandidate> candidates;
  std::vector<Eigen::Vector3f> touching;
  for (const FingertipOverWidget& t : tips) {
    if (t.widget < 0 || t.widget >= static_cast<int>(planes.size()) || !planes[t.widget].valid ||
        !t.position.allFinite()) {
      continue;
    }
    const WidgetPlane& plane = planes[t.widget];
    const float height = plane.Distance(t.position) - options_.contact_offset_m;
    bool was_touching = false;
    for (const Eigen::Vector3f& p : touching_) {
      was_touching = was_touching || (p - t.position).norm() < options_.hysteresis_match_m;
    }
    const bool touch = height < options_.down_m || (was_touching && height < options_.up_m);
    const Eigen::Vector3f on_plane = t.position - plane.normal * plane.Distance(t.position);
    if (touch) {
      input::TouchCandidate c;
      c.position = on_plane;
      c.normal = plane.normal;
      c.pixel = t.pixel;
      c.height_m = std::max(0.f, height);
      c.pressure = std::max(0.f, -height);  // sink below the rest contact level, metres
      candidates.push_back(c);
      touching.push_back(t.position);
    } else if (height < options_.hover_max_m) {
      input::TouchPoint h;
      h.state = input::TouchState::kMove;
      h.timestamp = timestamp;
      h.position = on_plane;
      h.normal = plane.normal;
      h.pixel = t.pixel;
      h.height_m = height;
      hovers.push_back(h);
    }
  }
  touching_.swap(touching);
  return tracker_.Update(candidates, timestamp);
}

}  // namespace ff::retrodepth
