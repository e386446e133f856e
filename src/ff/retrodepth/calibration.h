// Offline calibration of the RetroDepth stereo rig and the online rectification (thesis 3.3):
// 1) intrinsic calibration of each IR camera (focal length, principal point, radial and
// tangential distortion), 2) stereo calibration (rotation and translation between the cameras),
// 3) stereo rectification, so that corresponding points lie on the same scanline. All three run
// through OpenCV (calib3d) on checkerboard views; `CalibrateSimulatedRig` renders those views
// with the simulator. At run time `StereoRectifier` undistorts, rectifies and crops (the
// rectified image keeps only pixels both cameras see: OpenCV's alpha = 0).
//
// Frames: rect = the rectified left camera (x along the baseline, y down, z forward); the
// rectified right camera is rect translated by +baseline_m along x. Metres, pixels.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"

namespace ff::sim {
class IrStereoRig;
}

namespace ff::retrodepth {

struct StereoCalibration {
  Intrinsics left, right;   // estimated intrinsics with distortion
  Rigid3d right_from_left;  // estimated extrinsics (x_in_right = right_from_left * x_in_left)
  Eigen::Matrix3d rect_from_left = Eigen::Matrix3d::Identity();   // R1 of cv::stereoRectify
  Eigen::Matrix3d rect_from_right = Eigen::Matrix3d::Identity();  // R2
  Intrinsics rectified;   // pinhole (no distortion) of both rectified views
  double baseline_m = 0;  // |translation|
  double rms_left_px = 0, rms_right_px = 0, rms_stereo_px = 0;  // reprojection errors
  int views = 0;                                                // checkerboard views used

  /// Depth (m) of a disparity (px): z = f B / d.
  double DepthFromDisparity(double d) const { return rectified.fx * baseline_m / d; }
  void Check() const;
};

nlohmann::json CalibrationToJson(const StereoCalibration& c);
StereoCalibration CalibrationFromJson(const nlohmann::json& j, const std::string& context);

struct CheckerboardOptions {
  int cols = 9;             // squares along x (inner corners cols - 1)
  int rows = 6;             // squares along y
  double square_m = 0.025;  // square size, metres (small, so poses can cover the image)
  int views = 20;           // poses of the board to render
  double min_distance_m = 0.40, max_distance_m = 0.65;  // board distance from the left camera
  double max_tilt_rad = 0.35;                           // board tilt range (+-), radians
  uint64_t seed = 3;
  void Check() const;
};

/// Calibrates from pairs of checkerboard images (same count, same size, 8-bit). Views where
/// either camera misses the board are skipped; throws ff::Error naming the reason when fewer
/// than 4 remain or an image is empty / of another size.
StereoCalibration CalibrateStereo(const std::vector<Image<uint8_t>>& left,
                                  const std::vector<Image<uint8_t>>& right,
                                  const CheckerboardOptions& board);

/// Rectification (cv::stereoRectify, alpha 0, zero disparity at infinity) of a rig with known
/// intrinsics and extrinsics: the rest of a StereoCalibration (rms and views stay 0). With the
/// simulator's true rig this is the exact calibration (a reference for diagnostics and tests).
/// Throws ff::Error for different image sizes or coincident cameras.
StereoCalibration RectifyStereo(const Intrinsics& left, const Intrinsics& right,
                                const Rigid3d& right_from_left);

/// Renders `board.views` checkerboard poses with the rig and calibrates from them.
StereoCalibration CalibrateSimulatedRig(const sim::IrStereoRig& rig,
                                        const CheckerboardOptions& board);

/// Undistort + rectify + crop through precomputed fixed-point maps (cv::remap, bilinear).
class StereoRectifier {
 public:
  StereoRectifier() = default;
  explicit StereoRectifier(const StereoCalibration& calibration);
  /// Rectifies one camera's raw image (0 = left, 1 = right) into `out` (resized).
  void Rectify(int camera, ImageView<const uint8_t> raw, Image<uint8_t>& out) const;
  const StereoCalibration& calibration() const { return calibration_; }

 private:
  StereoCalibration calibration_;
  struct Maps;
  std::shared_ptr<const Maps> maps_[2];
};

}  // namespace ff::retrodepth
