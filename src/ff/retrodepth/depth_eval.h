// Evaluation of RetroDepth's contour depth against the simulator's ground truth, side by side
// with OpenCV's StereoSGBM on the same rectified pairs (thesis 3.3.5 / 3.7: precision at the
// silhouettes and speed).
//
// Per trial: the RetroDepth table with a hand in a named posture (palm down, random offset and
// yaw, joint jitter) over the large sheet at `hand_distance_m` from the cameras; the rig renders
// the pair, the calibration rectifies it, the pipeline gives the 3D hand contour. Ground truth
// of a contour point is the depth of the hand's silhouette rim on that scanline in the rectified
// left view: rays bisect, along the scanline, between the traced boundary pixel and its outside
// neighbour until the hit object changes (1/65536 px), and the last hit on the hand gives the
// rim depth. StereoSGBM's depth at the same boundary pixel is compared with the depth of the
// ray through that pixel's centre. Speeds are wall-clock pairs per second on the rectified pair
// (the machine's other load counts).
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "ff/retrodepth/calibration.h"
#include "ff/retrodepth/hand_classifier.h"
#include "ff/retrodepth/pipeline.h"
#include "ff/sim/ir_stereo.h"

namespace ff::retrodepth {

struct DepthEvalOptions {
  int trials = 12;                // hand poses
  double hand_distance_m = 0.40;  // hand (palm) distance from the cameras (thesis: 40 cm)
  double rig_height_m = 0.55;     // cameras above the table
  std::vector<std::string> postures = {"open_down", "pointing", "pinching", "counting_two", "fist"};
  double angle_jitter_rad = 0.1;  // uniform +- per joint (clamped to the limits)
  int speed_repeats = 20;         // each rectified pair is processed this many times for speed
  bool sgbm = true;               // run the StereoSGBM baseline
  uint64_t seed = 11;
  sim::IrStereoOptions sensor;
  CheckerboardOptions board;
  // Diagnostics: EvaluateContourDepth with the rig's exact calibration (RectifyStereo of the
  // simulator's true intrinsics and extrinsics) instead of the checkerboard estimate.
  bool exact_calibration = false;
  RetroDepthOptions pipeline;
  // Hand state / handedness (hand_classifier.h), scored by RunRetroDepthEval; its placement's
  // rig_height_m and hand_distance_m are taken from the fields above.
  bool hand_states = true;
  bool user_tasks = true;  // the Fig. 3.12 / 3.13 tasks for RetroDepth and KinectLight
  HandEvalOptions hands;
  void Check() const;
};

struct DepthEvalResult {
  StereoCalibration calibration;
  int trials = 0;
  int points = 0;                            // hand contour points with ground truth
  double contour_depth_error_mm_median = 0;  // |estimated - true rim depth|
  double contour_depth_error_mm_p90 = 0;
  double contour_depth_error_mm_mean = 0;
  double contour_coverage = 0;  // fraction of ground-truth points with a depth
  int sgbm_points = 0;          // of the same points, those SGBM gave a disparity
  double sgbm_depth_error_mm_median = 0;
  double sgbm_depth_error_mm_p90 = 0;
  double sgbm_coverage = 0;
  double pairs_per_s = 0;          // RetroDepth (both passes) on the rectified pair
  double rectify_pairs_per_s = 0;  // undistort + rectify of both raw images
  double sgbm_pairs_per_s = 0;
  Image<Rgb8> overlay;  // trial 0: the rectified left image with widget contours (green) and
                        // the hand contour coloured by depth (red near .. blue far)
};

nlohmann::json ToJson(const DepthEvalResult& r);

/// Runs the evaluation (renders, calibrates, processes); throws ff::Error on bad options.
DepthEvalResult EvaluateContourDepth(const DepthEvalOptions& options);

/// `freeform retrodepth eval`: runs EvaluateContourDepth and writes OUT/summary.json,
/// OUT/calibration.json and OUT/overlay.png (each atomically; OUT is created). Returns the
/// summary. With `hand_states` it also trains the hand classifier and scores it
/// (EvaluateHandStates; `hand_state_accuracy`, `handedness_accuracy`, `fingertip_accuracy`,
/// `fingertip_error_mm`, `hand_states`); `hands.forest_path` / `hands.poses_path` are read before
/// anything is rendered. The summary
/// lists under `not_implemented` the metrics this build lacks.
nlohmann::json RunRetroDepthEval(const std::string& out_dir, const DepthEvalOptions& options);

/// `freeform retrodepth train`: calibrates the simulated rig as the evaluation does, trains the
/// hand classifier (hand states + fingertips) on `options.hands.train` and writes it to
/// `out_path` atomically (HandClassifier::Save; `retrodepth eval --forest` reads it). Returns a
/// short summary (states, contours, nodes, timings).
nlohmann::json RunRetroDepthTrain(const std::string& out_path, const DepthEvalOptions& options);

/// Builds trial `index` of `options`: the hand pose (palm down over the large sheet).
sim::HandPose DepthEvalHandPose(const DepthEvalOptions& options, int index);

}  // namespace ff::retrodepth
