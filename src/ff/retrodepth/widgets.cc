#include "ff/retrodepth/widgets.h"

#include <algorithm>
#include <cmath>
#include <random>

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

WidgetPlane FitSurfacePlane(const std::vector<Eigen::Vector3f>& points) {
  // RANSAC over point triples (fixed seed: deterministic), 3 mm inlier band, then the least-squares
  // plane of the best consensus set.
  std::vector<Eigen::Vector3f> finite;
  for (const Eigen::Vector3f& p : points) {
    if (p.allFinite()) finite.push_back(p);
  }
  if (finite.size() < 20) return WidgetPlane{};
  std::mt19937 rng(12345);
  std::uniform_int_distribution<size_t> pick(0, finite.size() - 1);
  const float band = 0.003f;
  Eigen::Vector3f best_n = Eigen::Vector3f::Zero(), best_p = Eigen::Vector3f::Zero();
  int best_count = -1;
  for (int it = 0; it < 300; ++it) {
    const Eigen::Vector3f a = finite[pick(rng)], b = finite[pick(rng)], c = finite[pick(rng)];
    Eigen::Vector3f n = (b - a).cross(c - a);
    if (n.norm() < 1e-9f) continue;
    n.normalize();
    int count = 0;
    for (const Eigen::Vector3f& p : finite) count += std::abs(n.dot(p - a)) < band;
    if (count > best_count) best_count = count, best_n = n, best_p = a;
  }
  Contour3D inliers;
  for (const Eigen::Vector3f& p : finite) {
    if (std::abs(best_n.dot(p - best_p)) < band) inliers.points.push_back(p);
  }
  return FitWidgetPlane(inliers);
}

void MeasuredPoints(const Contour3D& widget, std::vector<Eigen::Vector3f>& out) {
  const size_t n = std::min(widget.points.size(), widget.raw_depth_m.size());
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3f& p = widget.points[i];
    const float raw = widget.raw_depth_m[i];
    // The point lies on its pixel's ray at its (smoothed) depth p.z(): move it along the ray.
    if (!std::isfinite(raw) || !p.allFinite() || !(p.z() > 0)) continue;
    out.push_back(p * (raw / p.z()));
  }
}

void SurfaceModelOptions::Check() const {
  FF_CHECK(fit_frames >= 1 && fit_frames <= 1000, "SurfaceModelOptions: fit_frames in 1..1000");
  FF_CHECK(std::isfinite(band_m) && band_m > 0 && band_m < 0.05f,
           "SurfaceModelOptions: band_m in (0, 5 cm)");
  FF_CHECK(std::isfinite(min_inliers) && min_inliers > 0 && min_inliers < 1,
           "SurfaceModelOptions: min_inliers in (0, 1)");
  FF_CHECK(moved_frames >= 1, "SurfaceModelOptions: moved_frames must be >= 1");
  FF_CHECK(min_points >= 20, "SurfaceModelOptions: min_points must be >= 20");
}

SurfaceModel::SurfaceModel(const SurfaceModelOptions& options) : options_(options) {
  options_.Check();
}

void SurfaceModel::Reset() {
  weight_ = 0;
  sum_.setZero();
  sum_sq_.setZero();
  plane_ = WidgetPlane{};
  frames_ = 0;
  outlier_frames_ = 0;
  last_inliers_ = 0;
}

void SurfaceModel::Refit() {
  const Eigen::Vector3d c = sum_ / weight_;
  const Eigen::Matrix3d cov = sum_sq_ / weight_ - c * c.transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Eigen::Vector3d normal = eig.eigenvectors().col(0);  // smallest eigenvalue
  if (normal.z() > 0) normal = -normal;                // toward the cameras
  plane_.centroid = c.cast<float>();
  plane_.normal = normal.cast<float>();
  plane_.rms_m = static_cast<float>(std::sqrt(std::max(0.0, eig.eigenvalues()(0))));
  plane_.valid = true;
}

bool SurfaceModel::Update(const Contour3D& widget) {
  points_.clear();
  if (options_.measured_only) {
    MeasuredPoints(widget, points_);
  } else {
    for (const Eigen::Vector3f& p : widget.points) {
      if (p.allFinite()) points_.push_back(p);
    }
  }
  if (static_cast<int>(points_.size()) < options_.min_points) return false;
  WidgetPlane reference = plane_;
  if (!plane_.valid) {
    reference = FitSurfacePlane(points_);  // the first frame: robust to an arm over the border
    if (!reference.valid) return false;
  }
  int inliers = 0;
  for (const Eigen::Vector3f& p : points_) inliers += std::abs(reference.Distance(p)) < options_.band_m;
  last_inliers_ = static_cast<float>(inliers) / static_cast<float>(points_.size());
  if (plane_.valid && last_inliers_ < options_.min_inliers) {
    // Few points on the model: an arm hides much of the border (the rest still lies on the
    // model, and no other plane holds many more points), or the widget moved (the frame's own
    // plane holds the points the model lost). Refit once a move persists.
    const WidgetPlane own = FitSurfacePlane(points_);
    int own_inliers = 0;
    for (const Eigen::Vector3f& p : points_) own_inliers += std::abs(own.Distance(p)) < options_.band_m;
    if (own.valid && inliers < options_.min_inliers * own_inliers) {
      if (++outlier_frames_ < options_.moved_frames) return false;
      ++refits_;
      Reset();
      return Update(widget);
    }
  }
  outlier_frames_ = 0;
  if (inliers < options_.min_points) return false;
  // A running mean over about the last fit_frames frames (each frame weighs alike).
  if (frames_ >= options_.fit_frames) {
    const double keep = 1.0 - 1.0 / options_.fit_frames;
    weight_ *= keep;
    sum_ *= keep;
    sum_sq_ *= keep;
  }
  const double w = 1.0 / inliers;
  for (const Eigen::Vector3f& p : points_) {
    if (!(std::abs(reference.Distance(p)) < options_.band_m)) continue;
    const Eigen::Vector3d q = p.cast<double>();
    sum_ += w * q;
    sum_sq_ += w * q * q.transpose();
  }
  weight_ += 1.0;
  ++frames_;
  Refit();
  plane_.points = inliers;
  return true;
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
