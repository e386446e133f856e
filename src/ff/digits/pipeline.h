// DigitsPipeline: one illumination cycle of the wrist-worn sensor -> hand pose (thesis 7.4-7.7).
//
// Process(frames) runs the numbered steps of section 7.4, each a free function of
// image_steps.h / kinematics.h:
//   1. ambient subtraction (three-frame cycle); rectification is applied to the features
//   2. (calibration is done once, before: calibration.h, BuildFingerModels)
//   3. finger separation: valleys of the hand contour, seams by dynamic programming
//   4. laser line sensing: one 3D point per digit
//   5. forward kinematics from the laser points (7.5)
//   6. fingertips from the LED image (7.6)
//   7. inverse kinematics E = lambda_led E_led + lambda_las E_las, warm-started (7.7)
//   8. the HandPose (26 OpenXR joints in the wrist frame, forearm orientation from the IMU),
//      the discrete gesture and the continuous pinch.
// Single-threaded on purpose: the thesis' budget is one core of a wearable. Buffers live in the
// pipeline and are reused: after the first frame Process does not allocate (except OpenCV's
// contour tracing).
#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "ff/digits/image_steps.h"
#include "ff/digits/kinematics.h"
#include "ff/sim/digits_sensor.h"
#include "ff/sim/hand.h"

namespace ff::digits {

/// The gestures of Fig. 7.13 (and Fig. 7.3C) recognised from joint angles.
const std::vector<std::string>& GestureNames();  // open_palm, counting_two, pointing,
                                                 // grasp_small, grasp_large, pinching

struct GestureOptions {
  // The gesture is classified in a joint space: the per-digit FK flexion (weights of
  // ClassifyGestureFromFk) and, times ik_weight, the IK pose's flexion angles (weights of
  // ClassifyGesture); 0 = FK only.
  double ik_weight = 1.0;
  // Transition-aware: a frame is either at a template or on its way from the previous frame's
  // gesture A to another template B (the nearest point of the segment A-B in that space; the
  // label is A up to its middle, B beyond). A hand moving between two postures passes near a
  // third one (open_palm -> pointing passes grasp_large), which a nearest-template rule reports.
  bool transition_aware = true;
  // ... but not while the hand is still: a frame whose point moved less than this since the
  // previous frame's (the weighted distance of ClassifyGestureOnPath's space, radians) is held at
  // a posture, not on its way between two, and takes the nearest template. A biased estimate of
  // a held posture (a re-mounted device, crossed fingers) lies off every template and path, and
  // the path from the previous gesture would keep the previous label for as long as it is held.
  // 0 = the path rule in every frame.
  double still_motion_rad = 5.0 * M_PI / 180.0;
  // Pinch: 1 when the thumb and index tips touch, 0 beyond this gap, metres.
  double pinch_open_m = 0.06;
  double pinch_closed_m = 0.015;
  void Check() const;
};

/// Nearest gesture template (the named postures' joint angles) in flexion-angle space.
std::string ClassifyGesture(const sim::HandPose& pose);
/// Gesture templates in the estimator's own space: each named posture's model laser point per
/// digit (the calibrated geometry) passed through FK, kept as the FK flexion parameter (fingers:
/// PIP, thumb: shared flexion; a miss reads as extended, as it does for an observation). The
/// named postures do not follow FK's natural-flex coupling (MCP / PIP 0.8-1.0, DIP / PIP 0.6-0.7
/// against 0.54 / 0.84), so their angles and the estimated angles differ systematically; in this
/// space the bias cancels.
struct GestureTemplates {
  std::vector<std::array<double, sim::kNumFingers>> flexion;  // per GestureNames() entry, radians
  // The named postures' flexion angles in GestureFeatures' order (IK space), radians.
  std::vector<std::array<double, 16>> angles;
};
/// A frame's point in the classification space of ClassifyGestureOnPath: 5 FK flexions, then
/// the IK pose's 16 flexion angles (thumb CMC flexion, CMC abduction, MCP, IP; fingers MCP, PIP, DIP).
using GestureFeatures = std::array<double, 21>;
GestureTemplates BuildGestureTemplates(const DigitsCalibration& calibration,
                                       const std::array<FingerModel, sim::kNumFingers>& models,
                                       const FingerModelOptions& options);
/// Nearest template (weighted squared flexion differences; the thumb, whose line is often out of
/// sight, weighs little) to the per-digit FK estimates of one frame.
std::string ClassifyGestureFromFk(const std::array<DigitAngleEstimate, sim::kNumFingers>& fk,
                                  const GestureTemplates& templates);
/// The gesture of one frame from its FK estimates and IK pose (GestureOptions: the joint space and
/// the transition-aware rule). `previous` is the previous frame's result (an index into
/// GestureNames(); < 0: none, then the nearest template). `previous_point` (may be null) is the
/// previous frame's point (GestureOptions::still_motion_rad); `point` (may be null) receives
/// this frame's. Returns an index into GestureNames().
int ClassifyGestureOnPath(const std::array<DigitAngleEstimate, sim::kNumFingers>& fk, const sim::HandPose& ik_pose,
                          const GestureTemplates& templates, int previous, const GestureOptions& options,
                          const GestureFeatures* previous_point = nullptr, GestureFeatures* point = nullptr);
/// Continuous pinch in [0, 1] from the thumb / index fingertip distance of the posed skeleton.
double PinchAmount(const sim::HandJoints& joints, const GestureOptions& options);

struct DigitsOptions {
  SegmentationOptions segmentation;
  LaserOptions laser;
  FingertipOptions fingertips;
  IkOptions ik;
  GestureOptions gestures;
  FingerModelOptions models;
  bool warm_start = true;  // IK refines from the previous frame too
  void Check() const;
};

/// Everything one cycle produced.
struct DigitsResult {
  sim::HandPose ik_pose;   // angles from IK; world_from_hand = IMU forearm orientation
  sim::HandPose fk_pose;   // angles from FK (laser only)
  sim::HandJoints joints;  // the 26 OpenXR joints of ik_pose in the wrist (hand) frame
  std::array<LaserPoint, kNumDigits> laser;
  std::vector<Fingertip> tips;         // fingertip peaks, best first
  std::vector<Eigen::Vector3d> tips_undistorted;  // the same, rectified, + LED distance (IK's E_led)
  std::array<DigitAngleEstimate, kNumDigits> ik, fk;
  std::vector<Valley> valleys;
  Seams seams;
  std::string gesture;  // ClassifyGestureOnPath (FK estimates + IK pose, the previous frame's gesture)
  double pinch = 0;
  Eigen::Quaterniond world_from_forearm = Eigen::Quaterniond::Identity();
};

class DigitsPipeline {
 public:
  /// Builds the per-digit models from the calibration (tens of milliseconds).
  DigitsPipeline(const DigitsCalibration& calibration, const DigitsOptions& options);

  /// Runs one cycle. Throws ff::Error when the frames do not match the calibrated size.
  const DigitsResult& Process(const sim::DigitsFrames& frames);
  /// Forgets the previous frame (no warm start for the next one).
  void Reset() {
    have_previous_ = false;
    previous_gesture_ = -1;
    have_gesture_point_ = false;
  }

  const DigitsCalibration& calibration() const { return calibration_; }
  const std::array<FingerModel, kNumDigits>& models() const { return models_; }
  const SeamPrior& seam_prior() const { return prior_; }
  const Image<uint8_t>& laser_image() const { return laser_; }  // ambient-free, last frame
  const Image<uint8_t>& led_image() const { return led_; }
  const Image<float>& led_small() const { return led_small_; }

 private:
  DigitsCalibration calibration_;
  DigitsOptions options_;
  Intrinsics pinhole_;  // calibrated intrinsics without distortion (features are rectified)
  std::array<FingerModel, kNumDigits> models_;
  SeamPrior prior_;
  GestureTemplates gestures_;
  // Reused buffers.
  Image<uint8_t> laser_, led_, mask_;
  Image<float> led_small_;
  SeamScratch seam_scratch_;
  LaserScratch laser_scratch_;
  FingertipScratch tip_scratch_;
  std::array<std::vector<Eigen::Vector3d>, kNumDigits> digit_tips_;  // IK's candidates per digit
  DigitsResult result_;
  bool have_previous_ = false;
  int previous_gesture_ = -1;
  GestureFeatures gesture_point_{};  // the previous frame's point in the gesture space
  bool have_gesture_point_ = false;
};

/// The hand pose of per-digit estimates (angles clamped to the joint limits).
sim::HandPose PoseFromEstimates(const std::array<DigitAngleEstimate, kNumDigits>& estimates);

}  // namespace ff::digits
