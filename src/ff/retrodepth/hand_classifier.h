// Hand state and handedness from a 3D hand contour (thesis 3.4.1, 3.5.2): a random decision
// forest (ff::forest) over the 1-D contour features of Eq. 3.4, split by the information gain of
// Eq. 3.5, classifies every point of the contour; the leaf distributions are pooled over the
// contour and the mode is the hand state. The states are the thesis's eight: left and right
// versions of `postures` (default pointing, pinching, open hand looking down, open hand looking
// up); handedness is the side whose states carry the larger pooled probability.
//
// Training data (trained at run time with a fixed seed): the simulated hand (ff::sim hand.h) in
// the named postures with uniform joint-angle jitter, left and right, placed over the large
// widget as the evaluation places its hands (palm up for open_up, else palm down; random offset,
// yaw and height). Instead of rendering the IR stereo pair, each pose's silhouette is projected
// into one pinhole camera of the rig (one ray per pixel centre), clipped to the large sheet as
// the foreground pass clips it to the widget's hull, traced with ff::contour::TraceContours (so
// the point order is the pipeline's) and lifted to 3D with the hit depth of each boundary pixel.
// Contours are resampled to a fixed arc-length step (ff::forest::ResampleClosed) so offsets are
// scale invariant. Camera frame: x right, y down, z forward; metres.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"
#include "ff/forest/forest.h"
#include "ff/retrodepth/calibration.h"
#include "ff/retrodepth/pipeline.h"
#include "ff/sim/hand.h"
#include "ff/sim/ir_stereo.h"
#include "ff/sim/raycast.h"

namespace ff::retrodepth {

/// Where the training / evaluation hands are placed: over the large sheet, `hand_distance_m`
/// from the cameras that hang `rig_height_m` above the table.
struct HandPlacementOptions {
  double rig_height_m = 0.55;      // cameras above the table (the evaluation's rig)
  double hand_distance_m = 0.40;   // wrist distance from the cameras (thesis: 40 cm)
  double distance_jitter_m = 0.0;  // uniform +- on the distance (training uses some)
  double offset_jitter_m = 0.02;   // uniform +- wrist offset in x and y over the sheet
  double yaw_jitter_rad = 0.25;    // uniform +- rotation about the vertical
  double angle_jitter_rad = 0.1;   // uniform +- per joint angle (clamped to the limits)
  void Check() const;
};

/// Pose number `index` of posture `name` drawn with `seed`: fingers along world +y over the large
/// sheet, palm up for open_up, palm down otherwise (the wrist south of the sheet centre so the
/// silhouette stays on the sheet in both views).
sim::HandPose PlaceHandOverSheet(const std::string& name, const HandPlacementOptions& placement,
                                 uint64_t seed, int index);

/// The hand's silhouette contour in one pinhole camera (no distortion; `K` is the image) at
/// world_from_camera, one ray per pixel centre (only inside the hand's projected bounds),
/// clipped to the large sheet shrunk by `sheet_margin_m`: the largest outer contour's points
/// (sub-pixel along the scanline) lifted to 3D with the depth of the hand at each boundary
/// pixel, smoothed along the contour as the pipeline smooths its depths, camera frame.
/// `tracer` must hold `hand` (SceneTracer::SetHand). Empty when the hand is not seen.
std::vector<Eigen::Vector3f> ProjectHandContour(const sim::SceneTracer& tracer,
                                                const sim::HandSurface& hand, const Intrinsics& K,
                                                const Rigid3d& world_from_camera,
                                                double sheet_margin_m = 0.0025);

/// One labelled training / test contour.
struct HandContourExample {
  std::vector<Eigen::Vector3f> points;  // closed 3D contour, camera frame, in tracing order
  int posture = 0;                      // index into the postures
  sim::Handedness side = sim::Handedness::kRight;
};

struct HandDataOptions {
  std::vector<std::string> postures = {"pointing", "pinching", "open_down", "open_up"};
  int poses_per_state = 80;  // contours per (posture, side)
  HandPlacementOptions placement{0.55, 0.40, 0.02};
  uint64_t seed = 101;
  void Check() const;
};

/// Contours of the simulated hand for every (posture, side): `poses_per_state` poses each,
/// projected into `K` with the camera at world_from_camera (over the RetroDepth table).
std::vector<HandContourExample> GenerateHandContours(const HandDataOptions& options,
                                                     const Intrinsics& K,
                                                     const Rigid3d& world_from_camera);

struct HandClassifierOptions {
  float step_m = 0.004f;  // arc-length step of the resampled contour, m (4 mm)
  int sample_stride = 3;  // training uses every this many resampled points of a contour
  // Only hand-state labels so far (no fingertip labels): switch_depth = max_depth.
  forest::ForestOptions forest = [] {
    forest::ForestOptions f;
    f.trees = 5;                // trees
    f.max_depth = 16;           // deepest split level
    f.switch_depth = 16;        // m
    f.candidates = 120;         // (u1, u2, axis) per node
    f.thresholds = 6;           // thresholds per candidate
    f.max_offset = 60;          // +- 60 steps = 24 cm along the contour
    f.max_node_samples = 2000;  // samples scoring a node's candidates
    return f;
  }();
  void Check() const;
};

struct HandClassification {
  int state = -1;  // index into states(): 2 * posture + (side == right); -1 = no contour
  std::string posture;
  sim::Handedness side = sim::Handedness::kRight;
  double state_probability = 0;           // pooled probability of `state`
  double right_probability = 0;           // pooled probability of the right-hand states
  std::vector<float> state_distribution;  // pooled over the contour, sums to 1
  int points = 0;                         // resampled contour points that were classified
};

class HandClassifier {
 public:
  /// Trains on `examples` (postures index into `postures`). Throws ff::Error on bad options,
  /// labels or contours too short to classify.
  void Train(const std::vector<HandContourExample>& examples,
             const std::vector<std::string>& postures, const HandClassifierOptions& options);
  /// Classifies a closed 3D contour (points with NaN are skipped). A contour shorter than 8
  /// resampled points gives state -1.
  HandClassification Classify(const std::vector<Eigen::Vector3f>& contour) const;

  static int StateIndex(int posture, sim::Handedness side) {
    return 2 * posture + (side == sim::Handedness::kRight ? 1 : 0);
  }
  /// State names: "pointing_left", "pointing_right", ...
  std::vector<std::string> states() const;
  const std::vector<std::string>& postures() const { return postures_; }
  bool trained() const { return !forest_.empty(); }
  float step_m() const { return step_m_; }

  nlohmann::json ToJson() const;
  static HandClassifier FromJson(const nlohmann::json& j, const std::string& context);
  void Save(const std::string& path) const;  // atomic
  static HandClassifier Load(const std::string& path);

 private:
  forest::Forest forest_;
  std::vector<std::string> postures_;
  float step_m_ = 0.004f;
};

/// The 3D contour without NaN points, resampled every `step_m` along its arc length.
forest::Signal HandSignal(const std::vector<Eigen::Vector3f>& contour, float step_m);

/// Scoring of the hand classifier on unseen poses through the whole pipeline (3.5.2): the
/// classifier is trained on projected contours (`train`, its own seed), then hands in every
/// (posture, side) drawn with `test_seed` are rendered by the IR stereo rig over the RetroDepth
/// table, rectified, processed by RetroDepth, and the largest foreground contour is classified.
struct HandEvalOptions {
  HandDataOptions train;
  HandClassifierOptions classifier;
  int test_poses_per_state = 4;  // rendered stereo pairs per (posture, side)
  uint64_t test_seed = 202;      // differs from train.seed: unseen poses
  void Check() const;
};

struct HandEvalResult {
  std::vector<std::string> states;          // HandClassifier::states()
  std::vector<std::vector<int>> confusion;  // [true state][predicted state]
  int training_contours = 0;
  int trials = 0;                      // rendered test pairs
  int classified = 0;                  // of them, those with a hand contour to classify
  double hand_state_accuracy = 0;      // correct (posture, side) / trials
  double handedness_accuracy = 0;      // correct side / trials
  double generate_s = 0, train_s = 0;  // training data and forest, wall clock
  double classify_ms = 0;              // per contour (resampling + forest + pooling)
};

nlohmann::json ToJson(const HandEvalResult& r);

/// Trains and scores (see HandEvalOptions); `calibration` is the rig's (its rectified view is the
/// training camera), `sensor` and `pipeline` as in the depth evaluation, the rig
/// `train.placement.rig_height_m` above the table.
HandEvalResult EvaluateHandStates(const HandEvalOptions& options,
                                  const StereoCalibration& calibration,
                                  const sim::IrStereoOptions& sensor,
                                  const RetroDepthOptions& pipeline);

}  // namespace ff::retrodepth
