// Stylus (thesis 3.5.1): the pen's tip is the sharpest convex peak of a foreground contour
// (k-curvature: the angle at a point between the points k steps before and after it); the
// contour points along both sides of the pen near the tip give, by a 3D line fit, the pen's
// axis; the tip is the peak point moved onto that axis. Points in the rectified left camera
// frame, metres. (Removing the pen from a hand contour that holds it is not done here: the pen
// is detected on its own contour.)
#pragma once

#include <Eigen/Core>

#include "ff/retrodepth/pipeline.h"

namespace ff::retrodepth {

struct StylusOptions {
  int k = 10;                    // k-curvature step, contour points
  // A pen tip is sharper than this (fingertips are rounder). In `retrodepth run`'s simulated
  // frames the pen's tip measures 46 deg (42 with the renderer's 2 x 2 rays alone, before its
  // adaptive supersampling at edges) and the hands' sharpest peaks 79-84 deg: 60 sits between.
  float max_tip_angle_deg = 60;
  int body_points = 50;          // contour points on each side of the tip used for the line fit
  int skip_points = 4;           // points next to the tip left out of the fit (the cone's apex)
  void Check() const;
};

struct StylusEstimate {
  bool found = false;
  int tip_index = -1;         // contour point of the tip
  float tip_angle_deg = 180;  // its k-curvature angle
  Eigen::Vector3f tip = Eigen::Vector3f::Zero();
  Eigen::Vector3f direction = Eigen::Vector3f::UnitZ();  // unit, from the tip toward the grip
};

StylusEstimate DetectStylus(const Contour3D& contour, const StylusOptions& options);

}  // namespace ff::retrodepth
