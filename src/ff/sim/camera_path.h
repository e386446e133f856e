// CameraPath: where the simulated camera is at each time: keyframes interpolated (slerp +
// lerp), or generated paths around a target (orbit, hand-held random walk, static).
//
// Poses are world_from_cam (camera x right, y down, z forward); times in seconds; world z up.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "ff/core/rigid3.h"

namespace ff::sim {

/// Pose of a camera at `eye` looking at `target` with world `up` (x right, y down, z forward).
Rigid3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
               const Eigen::Vector3d& up = Eigen::Vector3d::UnitZ());

struct CameraKeyframe {
  double t = 0;  // seconds
  Rigid3d world_from_cam;
};

/// A path through keyframes; Pose(t) clamps outside the keyframes' time span.
class CameraPath {
 public:
  CameraPath() = default;
  explicit CameraPath(std::vector<CameraKeyframe> keyframes);
  Rigid3d Pose(double t) const;
  const std::vector<CameraKeyframe>& keyframes() const { return keyframes_; }
  bool empty() const { return keyframes_.empty(); }

 private:
  std::vector<CameraKeyframe> keyframes_;
};

/// Generated paths. All look at `target`.
struct CameraPathOptions {
  // "orbit": a slow arc swinging around the target; "handheld": a smooth random walk with small
  // rotations around a base pose; "static": the base pose.
  std::string kind = "orbit";
  Eigen::Vector3d target{0.0, 0.6, 0.8};    // looked-at point, world, metres (the room's desk)
  double radius_m = 1.5;                     // horizontal distance eye-to-target
  double height_m = 1.45;                    // eye height above the floor, metres
  double base_azimuth_rad = -M_PI / 2;       // eye direction from target (-pi/2: from -y)
  double orbit_amplitude_rad = 35.0 * M_PI / 180.0;  // orbit swings +-amplitude
  double orbit_period_s = 12.0;              // one full swing back and forth, seconds
  double bob_m = 0.05;                       // vertical bob amplitude, metres
  double handheld_translation_m = 0.12;      // random-walk position amplitude, metres
  double handheld_rotation_rad = 4.0 * M_PI / 180.0;  // random-walk rotation amplitude
  uint64_t seed = 1;                         // handheld random phases

  void Check() const;
};

/// Samples a generated path at `frames` times i / fps into keyframes.
CameraPath GenerateCameraPath(const CameraPathOptions& options, int frames, double fps);

}  // namespace ff::sim
