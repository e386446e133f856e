// Intrinsics: pinhole camera with Brown-Conrady distortion (OpenCV's k1, k2, p1, p2, k3).
//
// Pixel coordinates: (0, 0) is the centre of the top-left pixel. `project` maps a point in the
// camera frame (x right, y down, z forward, metres) to pixels; `unproject` maps a pixel and a
// depth z to a 3D point. Both ignore distortion (they act on undistorted, rectified images);
// `Distort` / `Undistort` / `UndistortMaps` handle the lens model.
#pragma once

#include <string>

#include <Eigen/Core>

#include "ff/core/image.h"

namespace ff {

/// Brown-Conrady coefficients as OpenCV orders them. All zero = no distortion.
struct Distortion {
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;
  bool is_zero() const { return k1 == 0 && k2 == 0 && p1 == 0 && p2 == 0 && k3 == 0; }
};

struct Intrinsics {
  double fx = 0, fy = 0;  // focal lengths, pixels
  double cx = 0, cy = 0;  // principal point, pixels
  int width = 0, height = 0;
  Distortion distortion;

  Intrinsics() = default;
  Intrinsics(double fx_, double fy_, double cx_, double cy_, int w, int h)
      : fx(fx_), fy(fy_), cx(cx_), cy(cy_), width(w), height(h) {}

  /// Throws ff::Error unless focal lengths are positive and the size is non-empty.
  void Check() const;

  Eigen::Vector2f project(const Eigen::Vector3f& p_in_cam) const {
    return {static_cast<float>(fx) * p_in_cam.x() / p_in_cam.z() + static_cast<float>(cx),
            static_cast<float>(fy) * p_in_cam.y() / p_in_cam.z() + static_cast<float>(cy)};
  }
  Eigen::Vector3f unproject(float u, float v, float z) const {
    return {(u - static_cast<float>(cx)) * z / static_cast<float>(fx),
            (v - static_cast<float>(cy)) * z / static_cast<float>(fy), z};
  }

  /// Intrinsics of pyramid level n (each level halves the image; pixel centres are kept
  /// consistent: c' = (c + 0.5) / 2 - 0.5).
  Intrinsics level(int n) const;

  /// Applies the lens model to normalised coordinates (x/z, y/z).
  Eigen::Vector2d Distort(const Eigen::Vector2d& xy) const;
  /// Inverts `Distort` by fixed-point iteration (OpenCV's method), normalised coordinates.
  Eigen::Vector2d Undistort(const Eigen::Vector2d& xy_distorted) const;

  /// Maps for cv::remap: map_x(u, v), map_y(u, v) give the distorted source pixel of
  /// undistorted pixel (u, v) in an image with the same pinhole parameters.
  void UndistortMaps(Image<float>& map_x, Image<float>& map_y) const;

  std::string ToString() const;
};

}  // namespace ff
