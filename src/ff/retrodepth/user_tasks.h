// The user tasks of thesis 3.7 on simulated users, RetroDepth against the KinectLight baseline
// (kinectlight.h) on the same trials, both through the same fingertip code:
//
//  * 3D target acquisition (3.7.1, Fig. 3.12 right): a `cube_size_m` cube standing on the
//    table over the large sheet is split into 3 x 3 x 3 cells; a simulated user points (the
//    `pointing` posture, index finger forward and tilted down) with the index fingertip at each
//    cell centre `acquisition_trials` times. Per system: the minimum target size holding 95 % of
//    the fingertip estimates (`TargetSize95`) and the mean absolute error per axis.
//  * touch (3.7.3, Fig. 3.12 left / 3.13): `touch_cols` x `touch_rows` targets `touch_spacing_m`
//    apart on the large sheet (thesis: 12 targets 5 cm apart), `touch_trials` touches each; the
//    fingertip rests on the sheet (the simulator places the fingertip sphere in contact). The
//    estimated touch point is the fingertip moved by the system's rest contact level along the
//    normal of the plane the system itself measured (RetroDepth: its SurfaceModel of the sheet,
//    fitted to the sheet's 3D contour in frames of the empty table and updated from the border's
//    unoccluded part; KinectLight: the plane of its background) -> 95 % 3D bounds. The rest
//    contact level (how high the measured fingertip sits over the plane at contact) is
//    calibrated per system from `calibration_touches` extra touches, as a touch surface is
//    calibrated before use. Touch errors are taken in the frame of the system's own surface:
//    x, y of the fingertip projected onto that plane minus the target's, z the fingertip's
//    height over the plane minus the rest contact level (a depth offset that fingertip and
//    surface share cancels, as it does for touch detection).
//
// Simulated users: each trial draws a hand size (scale 1 +- scale_jitter), joint-angle jitter, a
// yaw about the vertical and a downward pitch of the hand, then translates the hand so that its
// silhouette tip -- the point of the fingertip sphere farthest along the finger's horizontal
// direction, which a top-down sensor sees as the tip -- lies on the target (touch: the sphere
// touches the sheet and the silhouette tip lies over the target). A touch that would push another
// part of the hand into the sheet is retried with the hand pitched 5 deg further down.
//
// Sensors: the RetroDepth rig and the Kinect hang `rig_height_m` above the table looking
// straight down over the large sheet; the Kinect sits at the rig's left camera (same viewpoint,
// the thesis's "same center of origin"), 640 x 480. Errors are in the table's frame: x along the
// table (the rig's baseline), y away from the user, z up; metres (the JSON reports cm / mm).
//
// The index fingertip of a pointing hand is, of the fingertip candidates (FingertipCandidates),
// the one farthest in the image from where the arm enters the contour (the user reaches in from
// the image's bottom edge; the arm's entry is the mean of the contour's lowest pixels).
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "ff/core/image.h"
#include "ff/retrodepth/calibration.h"
#include "ff/retrodepth/depth_eval.h"
#include "ff/retrodepth/kinectlight.h"
#include "ff/retrodepth/pipeline.h"
#include "ff/retrodepth/widgets.h"
#include "ff/sim/hand.h"
#include "ff/sim/ir_stereo.h"

namespace ff::retrodepth {

struct UserTaskOptions {
  // Cameras above the table, m: the 30 cm cube and the hands pointing into it must stay in front
  // of the large sheet in both views and beyond the Kinect's 0.4 m minimum range.
  double rig_height_m = 1.0;
  double cube_size_m = 0.30;    // edge of the input volume (thesis: 30 x 30 x 30 cm), m
  double cube_bottom_m = 0.0;   // its lowest face above the table, m
  int acquisition_trials = 3;   // pointings per cell (thesis: 3 trials)
  // false: skip the acquisition trials (for a quicker touch task; their frame indices are kept,
  // so the touch trials see the same noise draws as with them).
  bool acquisition = true;
  int touch_cols = 4;           // touch targets along x
  int touch_rows = 3;           // touch targets along y (4 x 3 = the thesis's 12 targets)
  double touch_spacing_m = 0.05;  // between targets (thesis: 5 cm), m
  int touch_trials = 5;           // touches per target (thesis: 5 trials)
  double air_pitch_deg = 20;      // hand tilted down while pointing in mid-air, deg
  double touch_pitch_deg = 40;    // steeper while touching (the fingertip is the lowest point)
  double pitch_jitter_deg = 6;    // uniform +- on the pitch, deg
  double yaw_jitter_rad = 0.25;   // uniform +- rotation about the vertical, rad
  double angle_jitter_rad = 0.08; // uniform +- per joint angle (clamped to the limits), rad
  double scale_jitter = 0.08;     // hand size 1 +- this (different users)
  double aim_sigma_m = 0.0;       // Gaussian aiming error of the user per axis (0: on target), m
  uint64_t seed = 31;
  KinectLightOptions kinect;
  FingertipOptions fingertips;
  TouchOptions touch;  // down_m counts detected touches; contact_offset_m when uncalibrated
  // Touches at random places before the touch task that calibrate each system's rest contact
  // level (the fingertip's measured height over its own plane at contact; median). 0 = use
  // touch.contact_offset_m for both.
  int calibration_touches = 6;  // (their median x, y errors give UserTaskResult's xy offsets)
  // RetroDepth's touch surface: a SurfaceModel of the large sheet fitted to `surface.fit_frames`
  // frames of the empty table (before the calibration touches, as KinectLight's background is
  // captured from 8 empty depth maps) and updated in every touch frame from the unoccluded part
  // of the sheet's border. false: a plane fitted (FitSurfacePlane) to each frame's sheet contour.
  bool surface_model = true;
  SurfaceModelOptions surface;
  int arm_band_px = 12;  // PointingFingertip: contour pixels this close to the lowest are the arm
  // The fingertip's depth from the rim of the finger's rounded end (RefineFingertip) instead of
  // the contour point's, per system: [0] RetroDepth, [1] KinectLight. Off: on the touch task it
  // spread RetroDepth's heights more (docs/retrodepth.md).
  FingertipRefineOptions refine;
  bool refine_tips[2] = {false, false};
  void Check() const;
};

/// Full width per axis of the smallest box centred on the target (errors are estimate - target)
/// that holds at least 95 % of the samples along that axis: 2 * P95(|e_axis|), nearest rank.
/// NaN per axis when `errors` is empty.
Eigen::Vector3d TargetSize95(const std::vector<Eigen::Vector3d>& errors);

/// The index fingertip of a pointing hand: of `candidates` (indices into `hand`), the one
/// farthest in the image from the mean of the contour pixels within `arm_band_px` of the
/// contour's lowest row. -1 when there is no candidate.
int PointingFingertip(const Contour3D& hand, const std::vector<int>& candidates, int arm_band_px);

/// The fingertip of the largest valid contour of `contours` with the shared fingertip code
/// (FingertipCandidates + PointingFingertip); false when none is found or its point has no depth.
/// With `refine`, the tip's 3D position is RefineFingertip's (the contour point's when the
/// refinement fails).
bool FindPointingFingertip(const std::vector<Contour3D>& contours, const FingertipOptions& options,
                           int arm_band_px, Eigen::Vector3f& tip, Eigen::Vector2f* pixel = nullptr,
                           const FingertipRefineOptions* refine = nullptr);

/// Pose of a user (`posture`, default pointing) whose index silhouette tip is at `target`
/// (world, z up); `touch`: the fingertip sphere rests on the plane z = surface_z. `key` picks the
/// random draws; `shape` receives the user's hand.
sim::HandPose PointingUserPose(const Eigen::Vector3d& target, bool touch, double surface_z,
                               const UserTaskOptions& options, uint64_t key, sim::HandShape& shape,
                               const std::string& posture = "pointing");

struct SystemTaskStats {
  int trials = 0;
  int found = 0;         // trials with a fingertip estimate
  int touch_detected = 0;  // touch task: estimates within TouchOptions::down_m of contact
  std::vector<Eigen::Vector3d> errors;  // estimate - target, table frame, m (found trials;
                                        // touch: see above)
  std::vector<int> targets;             // the target of each error (index into the task's)
  Eigen::Vector3d size95_m = Eigen::Vector3d::Constant(NAN);  // TargetSize95(errors)
  Eigen::Vector3d mean_abs_m = Eigen::Vector3d::Constant(NAN);
  Eigen::Vector3d bias_m = Eigen::Vector3d::Constant(NAN);    // mean error
};

struct UserTaskResult {
  // [0] = RetroDepth, [1] = KinectLight.
  SystemTaskStats acquisition[2], touch[2];
  std::vector<Eigen::Vector3d> acquisition_targets, touch_targets;  // world, m
  double contact_offset_m[2] = {0, 0};  // each system's calibrated rest contact level, m
  // Each system's touch offset in x, y: the median x, y error of its calibration touches, m;
  // and the touch errors with it removed (a second figure beside touch[]: a touch surface can
  // be calibrated in x, y as well; the plain Fig. 3.13 bounds are touch[]).
  Eigen::Vector2d touch_xy_offset_m[2] = {Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
  SystemTaskStats touch_xy_calibrated[2];
  // RetroDepth's sheet model at the end of the touch task (UserTaskOptions::surface_model):
  // frames in it, refits after a move, inlier fraction of the last frame, rms about the plane.
  int surface_frames = 0, surface_refits = 0;
  double surface_inliers = 0, surface_rms_m = 0;
  double seconds = 0;  // wall clock of both tasks
};

/// Runs both tasks with the rig of `sensor` (calibrated as `calibration`) and `pipeline`.
UserTaskResult RunUserTasks(const UserTaskOptions& options, const StereoCalibration& calibration,
                            const sim::IrStereoOptions& sensor, const RetroDepthOptions& pipeline);

/// `target_size_95_cm`, `touch_bounds_95_cm` and `touch_bounds_95_cm_xy_calibrated`
/// ({retrodepth, kinectlight}, each {x, y, z}),
/// `touch_bounds_ratio` (KinectLight / RetroDepth per axis and of the box volume) and
/// `user_tasks` (errors, found counts, options).
nlohmann::json ToJson(const UserTaskResult& r, const UserTaskOptions& options);

/// Scatter plots of the errors (RetroDepth black, KinectLight red, their 95 % boxes): panels
/// acquisition top view (x right, y up), touch top view, touch side view (y right, z up);
/// +-3 cm each, grid every 1 cm.
Image<Rgb8> PlotUserTasks(const UserTaskResult& r);

/// For RunRetroDepthEval: runs the tasks with the evaluation's sensor and pipeline options,
/// writes OUT/user_tasks.png and adds ToJson's keys to `summary`.
void AddUserTaskSummary(const std::string& out_dir, const StereoCalibration& calibration,
                        const DepthEvalOptions& eval, nlohmann::json& summary,
                        const UserTaskOptions& options = {});

}  // namespace ff::retrodepth
