// Digits calibration (thesis 7.4, Fig. 7.6): camera intrinsics from checkerboard views
// (Zhang 2000 through OpenCV), then the laser plane from the laser line seen on the same target
// held at several poses: each view's target pose (solvePnP) turns the line's pixels into 3D points
// on the target plane, and one plane is fitted to the points of at least three non-coplanar
// intersections. Units: metres, pixels; planes in the camera frame.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/digits/kinematics.h"
#include "ff/sim/digits_sensor.h"

namespace ff::digits {

struct IntrinsicsCalibrationResult {
  Intrinsics intrinsics;
  double rms_px = 0;  // reprojection RMS of the corners
  int views_used = 0;
};

/// Intrinsics (fx, fy, cx, cy, k1, k2; p1 = p2 = k3 = 0) from LED-lit views of `target`.
/// Views where the board is not found are skipped; throws ff::Error with fewer than 3 usable.
IntrinsicsCalibrationResult CalibrateIntrinsics(const std::vector<Image<uint8_t>>& views,
                                                const sim::CheckerboardTarget& target);

struct LaserPlaneCalibrationOptions {
  int threshold_dn = 30;       // laser pixels: ambient-free brightness at least this, DN
  int min_points_per_view = 20;  // a view contributes only with this many line samples
  double min_spread_m = 0.01;  // non-coplanar check: the second principal spread of the points
  void Check() const;
};

struct LaserPlaneCalibrationResult {
  Plane plane;
  double rms_m = 0;  // residual of the points to the fitted plane
  int views_used = 0;
  int points = 0;
};

/// Laser plane from cycles of the target (LED frame: the board, laser frame: the line).
LaserPlaneCalibrationResult CalibrateLaserPlane(const std::vector<sim::DigitsFrames>& views,
                                                const sim::CheckerboardTarget& target, const Intrinsics& intrinsics,
                                                const LaserPlaneCalibrationOptions& options = {});

/// Least-squares plane through points (>= 3, not colinear); throws ff::Error otherwise.
Plane FitPlane(const std::vector<Eigen::Vector3d>& points, double* rms_m = nullptr);

/// Target poses (cam_from_target) for a calibration session: the board tilted around a working
/// distance in front of the camera (deterministic, `count` >= 3).
std::vector<Rigid3d> CalibrationTargetPoses(const sim::CheckerboardTarget& target, int count,
                                            const Eigen::Vector3d& laser_origin_cam,
                                            const Eigen::Vector3d& laser_center_dir_cam);

}  // namespace ff::digits
