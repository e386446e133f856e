// Frame: one time step from any depth sensor, with its calibration attached.
//
// Units at this boundary are the library's: depth float metres with 0 = invalid, timestamps in
// seconds, poses world_from_cam. Sources convert raw sensor units (mm, x5000, disparity) when
// they fill a Frame. Buffers are owned; a source may reuse a Frame's buffers between calls.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"

namespace ff {

/// One inertial sample. Fields that a sensor does not measure are flagged off.
struct ImuSample {
  double timestamp = 0;                                     // seconds
  Eigen::Vector3d accel_mps2 = Eigen::Vector3d::Zero();     // specific force, sensor frame
  Eigen::Vector3d gyro_radps = Eigen::Vector3d::Zero();     // angular rate, sensor frame
  Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();  // world_from_imu
  bool has_accel = false, has_gyro = false, has_orientation = false;
};

/// Calibration of the sensors in a Frame.
struct Calibration {
  Intrinsics depth;                 // depth camera; depth pixels are in this camera
  Intrinsics color;                 // colour camera (== depth when registered)
  Rigid3d depth_from_color;         // identity when registered
  bool color_registered_to_depth = true;  // colour pixel (u, v) sees depth pixel (u, v)
};

struct Frame {
  int64_t index = 0;        // 0-based position in the source
  double timestamp = 0;     // seconds (dataset clock)
  Image<float> depth;       // metres, 0 = invalid
  Image<Rgb8> color;        // empty when the source has none
  Image<uint16_t> ir;       // empty when the source has none
  std::vector<ImuSample> imu;  // samples since the previous frame
  Calibration calibration;

  // Ground truth, where the source knows it (datasets with mocap, the simulator).
  std::optional<Rigid3d> gt_world_from_cam;
  Image<float> gt_depth;           // exact depth (simulator only), metres
  Image<uint16_t> gt_object_id;    // per-pixel object id (simulator only), 0 = none
  Image<uint8_t> gt_hand_part;     // per-pixel hand part label (simulator only), 0 = not hand

  bool has_color() const { return !color.empty(); }
};

}  // namespace ff
