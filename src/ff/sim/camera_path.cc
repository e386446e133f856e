#include "ff/sim/camera_path.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "ff/core/error.h"

namespace ff::sim {

Rigid3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
               const Eigen::Vector3d& up) {
  const Eigen::Vector3d z = (target - eye).normalized();
  Eigen::Vector3d x = z.cross(up);
  FF_CHECK(x.norm() > 1e-9, "LookAt: viewing direction parallel to up");
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d R;
  R.col(0) = x;
  R.col(1) = y;
  R.col(2) = z;
  return Rigid3d(R, eye);
}

CameraPath::CameraPath(std::vector<CameraKeyframe> keyframes) : keyframes_(std::move(keyframes)) {
  std::stable_sort(keyframes_.begin(), keyframes_.end(),
                   [](const CameraKeyframe& a, const CameraKeyframe& b) { return a.t < b.t; });
}

Rigid3d CameraPath::Pose(double t) const {
  FF_CHECK(!keyframes_.empty(), "CameraPath: no keyframes");
  if (t <= keyframes_.front().t) return keyframes_.front().world_from_cam;
  if (t >= keyframes_.back().t) return keyframes_.back().world_from_cam;
  auto it = std::upper_bound(keyframes_.begin(), keyframes_.end(), t,
                             [](double v, const CameraKeyframe& k) { return v < k.t; });
  const CameraKeyframe& b = *it;
  const CameraKeyframe& a = *(it - 1);
  return Rigid3d::Interpolate(a.world_from_cam, b.world_from_cam, (t - a.t) / (b.t - a.t));
}

void CameraPathOptions::Check() const {
  FF_CHECK(kind == "orbit" || kind == "handheld" || kind == "static",
           "camera path '", kind, "' unknown (orbit, handheld, static)");
  FF_CHECK(radius_m > 0, "camera path: radius_m must be positive");
  FF_CHECK(orbit_period_s > 0, "camera path: orbit_period_s must be positive");
}

CameraPath GenerateCameraPath(const CameraPathOptions& options, int frames, double fps) {
  options.Check();
  FF_CHECK(frames >= 1 && fps > 0, "GenerateCameraPath: need frames >= 1 and fps > 0");
  // Hand-held: a sum of three sinusoids per axis with seeded phases and frequencies 0.1-0.4 Hz:
  // smooth, bounded, and never faster than 2 pi f A (about 0.3 m/s, 10 deg/s at the defaults).
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> phase(0, 2 * M_PI), freq(0.1, 0.4);
  double ph[6][3], fr[6][3];
  for (int a = 0; a < 6; ++a)
    for (int k = 0; k < 3; ++k) {
      ph[a][k] = phase(rng);
      fr[a][k] = freq(rng);
    }
  auto wander = [&](int axis, double t) {
    double s = 0;
    for (int k = 0; k < 3; ++k) s += std::sin(2 * M_PI * fr[axis][k] * t + ph[axis][k]) / 3.0;
    return s;
  };
  std::vector<CameraKeyframe> keys;
  keys.reserve(frames);
  for (int i = 0; i < frames; ++i) {
    const double t = i / fps;
    double azimuth = options.base_azimuth_rad;
    double height = options.height_m;
    if (options.kind == "orbit") {
      azimuth += options.orbit_amplitude_rad * std::sin(2 * M_PI * t / options.orbit_period_s);
      height += options.bob_m * std::sin(2 * M_PI * t / (0.7 * options.orbit_period_s));
    }
    Eigen::Vector3d eye(options.target.x() + options.radius_m * std::cos(azimuth),
                        options.target.y() + options.radius_m * std::sin(azimuth), height);
    Eigen::Vector3d target = options.target;
    Rigid3d pose;
    if (options.kind == "handheld") {
      const double a = options.handheld_translation_m;
      eye += Eigen::Vector3d(a * wander(0, t), a * wander(1, t), 0.5 * a * wander(2, t));
      pose = LookAt(eye, target);
      const double r = options.handheld_rotation_rad;
      const Eigen::Quaterniond wobble =
          Eigen::AngleAxisd(r * wander(3, t), Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(r * wander(4, t), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(r * wander(5, t), Eigen::Vector3d::UnitZ());
      pose = pose * Rigid3d(wobble, Eigen::Vector3d::Zero());
    } else {
      pose = LookAt(eye, target);
    }
    keys.push_back({t, pose});
  }
  return CameraPath(std::move(keys));
}

}  // namespace ff::sim
