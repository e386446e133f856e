// Hand state, handedness and fingertips from a 3D hand contour (thesis 3.4.1, 3.5.2): a random
// decision forest (ff::forest) over the 1-D contour features of Eq. 3.4, split by the information
// gain of Eq. 3.5, classifies every point of the contour with two labels, trained jointly: the
// hand state down to depth m = switch_depth, the fingertip label (thumb .. pinky, reject) below.
// Hand state: the leaf distributions are pooled over the contour and the mode is the state. The
// states are the thesis's eight: left and right versions of `postures` (default pointing,
// pinching, open hand looking down, open hand looking up); handedness is the side whose states
// carry the larger pooled probability. Fingertips: the per-point fingertip labels are
// mode-filtered along the contour, grouped into runs, and the point of largest curvature of a
// finger's run is that finger's tip. The open hand looking down / up (a mirror pair: a left
// hand looking up has a right hand looking down's outline) gets a second stage over 3D cues in
// a hand-aligned frame (HandFrameCues, MirrorPairResolver).
//
// Training data (trained at run time with a fixed seed): the simulated hand (ff::sim hand.h) in
// the named postures with uniform joint-angle jitter, left and right, placed over the large
// widget as the evaluation places its hands (palm up for open_up, else palm down; random offset,
// yaw and height). Instead of rendering the IR stereo pair, each pose's silhouette is projected
// into one pinhole camera of the rig (one ray per pixel centre), clipped to the large sheet as
// the foreground pass clips it to the widget's hull, traced with ff::contour::TraceContours (so
// the point order is the pipeline's) and lifted to 3D with the hit depth of each boundary pixel
// (as the pipeline gives depths: HandDataOptions::pipeline_gaps).
// Contours are resampled to a fixed arc-length step (ff::forest::ResampleClosed) so offsets are
// scale invariant. Fingertip ground truth comes from the simulated skeleton: the resampled
// contour point nearest a fingertip (if within `tip_max_distance_m`: the tip is on the
// silhouette) is that finger's silhouette tip, and the points within `tip_radius_m` of it (along
// the contour and in 3D) carry the finger's label; all others are `reject`.
// Camera frame: x right, y down, z forward; metres.
#pragma once

#include <array>
#include <limits>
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
  // The wrist this far south of the sheet centre (toward the user), m: the fingers must end
  // inside the sheet in the images (at 40 cm from the cameras the hand's image is 1.37x its
  // size at the sheet), or the hand cuts the sheet's bright region in two -- two widget hulls,
  // the hand traced in two pieces.
  double wrist_south_m = 0.095;
  void Check() const;
};

/// Pose number `index` of posture `name` drawn with `seed`: fingers along world +y over the large
/// sheet, palm up for open_up, palm down otherwise (the wrist `wrist_south_m` south of the sheet
/// centre so the fingers stay on the sheet in both views).
sim::HandPose PlaceHandOverSheet(const std::string& name, const HandPlacementOptions& placement,
                                 uint64_t seed, int index);

/// The hand's silhouette contour in one pinhole camera (no distortion; `K` is the image) at
/// world_from_camera, one ray per pixel centre (only inside the hand's projected bounds),
/// clipped to the large sheet shrunk by `sheet_margin_m`: the largest outer contour's points
/// (sub-pixel along the scanline) lifted to 3D with the depth of the hand at each boundary
/// pixel, smoothed along the contour as the pipeline smooths its depths, camera frame.
/// `tracer` must hold `hand` (SceneTracer::SetHand). Empty when the hand is not seen.
/// `pipeline_gaps`: as the pipeline gives depths, only points that cross their scanline keep
/// their hit depth and the depths are post-processed as RetroDepth's (3.3.4: rule 1 invalidates
/// where the contour runs along the scanline, the gaps are filled from the neighbours), so a
/// fingertip that points up or down the image has the filled depth the pipeline gives it.
std::vector<Eigen::Vector3f> ProjectHandContour(const sim::SceneTracer& tracer,
                                                const sim::HandSurface& hand, const Intrinsics& K,
                                                const Rigid3d& world_from_camera,
                                                double sheet_margin_m = 0.0025,
                                                bool pipeline_gaps = false);

/// Fingertip labels per contour point (Table 3.1's classes): the fingers (sim::Finger order)
/// and reject (not a fingertip).
enum FingertipLabel : int {
  kTipThumb = 0,
  kTipIndex = 1,
  kTipMiddle = 2,
  kTipRing = 3,
  kTipPinky = 4,
  kTipReject = 5,
  kNumFingertipLabels = 6,
};
const char* FingertipLabelName(int label);  // "thumb" .. "pinky", "reject"

/// Five fingertips all unknown (NaN): a contour without fingertip ground truth.
inline std::array<Eigen::Vector3f, sim::kNumFingers> UnknownFingertips() {
  std::array<Eigen::Vector3f, sim::kNumFingers> t;
  for (Eigen::Vector3f& p : t) p.setConstant(std::numeric_limits<float>::quiet_NaN());
  return t;
}

/// One labelled training / test contour.
struct HandContourExample {
  std::vector<Eigen::Vector3f> points;  // closed 3D contour, camera frame, in tracing order
  int posture = 0;                      // index into the postures
  sim::Handedness side = sim::Handedness::kRight;
  // The skeleton's fingertips (on the skin at each finger's end), camera frame, metres; NaN =
  // unknown (no fingertip labels: all points are reject).
  std::array<Eigen::Vector3f, sim::kNumFingers> fingertips = UnknownFingertips();
};

/// How the fingertip ground truth is drawn on a contour (see the top of this file).
struct FingertipLabelOptions {
  float tip_max_distance_m = 0.008f;  // a fingertip farther from the contour is hidden (curled)
  float tip_radius_m = 0.012f;        // points this close to the silhouette tip carry its label
  void Check() const;
};

/// Ground-truth fingertip label of every point of the resampled contour `signal` (step `step_m`)
/// for the skeleton's `fingertips` (same frame). A point in two fingers' windows goes to the
/// finger whose tip is nearer.
std::vector<int> LabelFingertips(const forest::Signal& signal, float step_m,
                                 const std::array<Eigen::Vector3f, sim::kNumFingers>& fingertips,
                                 const FingertipLabelOptions& options);

/// One detected fingertip.
struct Fingertip {
  int finger = 0;              // sim::Finger
  Eigen::Vector3f position_m;  // on the contour, the contour's frame
  int index = -1;              // index into the classified contour (the caller's points)
  int signal_index = -1;       // index into the resampled contour
  double probability = 0;      // mean fingertip probability of the finger over its run
};

/// Test-time fingertip localisation (3.4.1) on the resampled contour `signal`: the per-point
/// labels (`labels`, FingertipLabel; `probability[i]` the winning label's probability) are
/// filtered by a running mode over `mode_window` points (odd), consecutive points with the same
/// finger label form runs (the contour is closed), the longest run of each finger (at least
/// `min_run` points) is kept and its point of largest curvature (turning angle over
/// +- `curvature_offset` points) is the tip. `index` is left at -1 (see HandClassifier::Classify).
std::vector<Fingertip> LocateFingertips(const forest::Signal& signal,
                                        const std::vector<int>& labels,
                                        const std::vector<float>& probability, int mode_window,
                                        int min_run, int curvature_offset);
/// The same into `out` (cleared; its storage is reused).
void LocateFingertips(const forest::Signal& signal, const std::vector<int>& labels,
                      const std::vector<float>& probability, int mode_window, int min_run,
                      int curvature_offset, std::vector<Fingertip>& out);

/// 3D cues of a hand contour in a hand-aligned frame, for the open hand looking down / up: a
/// left hand looking up and a right hand looking down have the same 2D outline (mirror images
/// of the other pair), and the depth along the contour tells them apart. The frame: z' the
/// normal of the palm plane (least squares through the contour, refitted without the points
/// farther than max(4 mm, 2 x their median distance) from the first fit) toward the camera; x'
/// the points' principal axis in that plane, toward the top of the image (the user reaches in
/// from the image's bottom edge); y' = z' x x'; origin the centroid of the refit's points.
struct HandFrameCues {
  bool valid = false;
  // Skewness of the points' heights (z') over the palm plane: the parts off the plane -- the
  // thumb, which stands out toward the palm, and fingers, which curl toward it -- lie on the
  // palm's side, so the sign says which way the palm faces (> 0: toward the camera).
  double palmar_skew = 0;
  int thumb = -1;           // index of the thumb's tip: `thumb_index`, or the point farthest
                            // from the axis (|y'|): an open hand's thumb spreads farthest out
  double thumb_height = 0;  // its z', m
  double thumb_side = 0;    // its y', m (the outline's handedness)
};

/// The cues of the resampled contour `signal` (camera frame: camera at the origin, y down the
/// image). `thumb_index` is the thumb's tip on it, -1 to take the point farthest from the hand's
/// axis (what HandClassifier does: the forest's fingertip labels are conditioned on the state it
/// found, the geometry is not). Invalid for fewer than 16 points.
HandFrameCues ComputeHandFrameCues(const forest::Signal& signal, int thumb_index = -1);

/// The second stage for a mirror pair of postures (default open_down / open_up), learned in
/// HandClassifier::Train from the training contours of the pair: two decision stumps (each
/// threshold halfway between the two classes' medians) -- on
/// thumb_height (which way the palm faces: the thumb stands out toward the palm) and on
/// thumb_side (which side of the hand's axis the thumb is on, in the image) -- and the state
/// each of their four outcomes gave most often. A contour whose pooled forest distribution gives
/// the pair's four states together more mass than any other posture's two gets the stumps' state
/// instead (handedness follows from it), unless a cue lies within its margin of the threshold.
struct MirrorPairResolver {
  bool enabled = false;
  int posture_a = -1, posture_b = -1;  // indices into the postures
  double height_threshold = 0, side_threshold = 0;  // on thumb_height / thumb_side, m
  // Cues closer than this to a threshold leave the forest's decision, m.
  double height_margin_m = 0.003, side_margin_m = 0.03;
  // [2 * (thumb_height > height_threshold) + (thumb_side > side_threshold)] -> state index.
  std::array<int, 4> state{{-1, -1, -1, -1}};
  double train_accuracy = 0;                   // on the training contours of the pair
  int train_contours = 0;
  /// The state of cues `c`, -1 when not enabled or the cues are invalid.
  int Resolve(const HandFrameCues& c) const;
  nlohmann::json ToJson() const;
};

struct HandDataOptions {
  std::vector<std::string> postures = {"pointing", "pinching", "open_down", "open_up"};
  int poses_per_state = 80;  // contours per (posture, side)
  HandPlacementOptions placement{0.55, 0.40, 0.02};
  uint64_t seed = 101;
  bool pipeline_gaps = true;  // ProjectHandContour's: depths as the pipeline gives them
  void Check() const;
};

/// Contours of the simulated hand for every (posture, side): `poses_per_state` poses each,
/// projected into `K` with the camera at world_from_camera (over the RetroDepth table).
std::vector<HandContourExample> GenerateHandContours(const HandDataOptions& options,
                                                     const Intrinsics& K,
                                                     const Rigid3d& world_from_camera);

struct HandClassifierOptions {
  float step_m = 0.004f;         // arc-length step of the resampled contour, m (4 mm)
  int sample_stride = 8;         // training uses every this many resampled non-fingertip points
  int tip_stride = 1;            // ... and every this many fingertip points (they are rare)
  FingertipLabelOptions labels;  // fingertip ground truth of the training contours
  int mode_window = 3;           // running mode filter along the contour, points (odd)
  int min_run = 2;               // shortest run of a finger label that gives a tip, points
  int curvature_offset = 3;      // +- points of the turning angle (12 mm at 4 mm steps)
  // The mirror pair whose states the 3D cues decide (MirrorPairResolver); empty names (or
  // postures not trained) = no second stage.
  std::string mirror_a = "open_down", mirror_b = "open_up";
  double mirror_height_margin_m = 0.003;  // MirrorPairResolver's margins
  double mirror_side_margin_m = 0.03;
  // Hand-state labels down to depth m = switch_depth, fingertip labels below (3.4.1).
  forest::ForestOptions forest = [] {
    forest::ForestOptions f;
    f.trees = 5;                // trees
    f.max_depth = 24;           // deepest split level (fingertip labels from depth m on)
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
  bool resolved = false;  // the state comes from the mirror pair's 3D cues (MirrorPairResolver)
  HandFrameCues cues;     // computed when the pair's states carry the most pooled mass
  std::vector<float> state_distribution;  // pooled over the contour, sums to 1
  int points = 0;                         // resampled contour points that were classified
  // Per resampled point, before filtering: the most probable fingertip label and its probability.
  std::vector<int> point_labels;
  std::vector<float> point_label_probability;
  std::vector<Fingertip> fingertips;  // at most one per finger, in finger order
};

class HandClassifier {
 public:
  /// Trains on `examples` (postures index into `postures`), then the mirror pair's second stage
  /// (MirrorPairResolver) on the pair's examples when both postures are trained. Throws
  /// ff::Error on bad options, labels or contours too short to classify.
  void Train(const std::vector<HandContourExample>& examples,
             const std::vector<std::string>& postures, const HandClassifierOptions& options);
  /// Classifies a closed 3D contour (points with NaN are skipped): hand state and fingertips
  /// (their `index` refers to `contour`). A contour shorter than 8 resampled points gives
  /// state -1 and no fingertips.
  HandClassification Classify(const std::vector<Eigen::Vector3f>& contour) const;
  /// The same into `out`, reusing its storage (per frame: no allocation once the buffers have
  /// grown; the working buffers are per thread). Safe to call from several threads at once.
  void Classify(const std::vector<Eigen::Vector3f>& contour, HandClassification& out) const;

  static int StateIndex(int posture, sim::Handedness side) {
    return 2 * posture + (side == sim::Handedness::kRight ? 1 : 0);
  }
  /// State names: "pointing_left", "pointing_right", ...
  std::vector<std::string> states() const;
  const std::vector<std::string>& postures() const { return postures_; }
  bool trained() const { return !forest_.empty(); }
  float step_m() const { return step_m_; }
  const forest::Forest& forest() const { return forest_; }
  const FingertipLabelOptions& labels() const { return labels_; }
  const MirrorPairResolver& resolver() const { return resolver_; }

  nlohmann::json ToJson() const;
  static HandClassifier FromJson(const nlohmann::json& j, const std::string& context);
  void Save(const std::string& path) const;  // atomic
  static HandClassifier Load(const std::string& path);

 private:
  forest::Forest forest_;
  std::vector<std::string> postures_;
  float step_m_ = 0.004f;
  FingertipLabelOptions labels_;
  int mode_window_ = 3, min_run_ = 2, curvature_offset_ = 3;
  MirrorPairResolver resolver_;
  // The forest's part of Classify on the resampled contour `s`.
  void ClassifyForest(const std::vector<Eigen::Vector3f>& contour, const forest::Signal& s,
                      const std::vector<int>& source, HandClassification& out) const;
};

/// The 3D contour without NaN points, resampled every `step_m` along its arc length.
forest::Signal HandSignal(const std::vector<Eigen::Vector3f>& contour, float step_m);
/// The same into `out` (its storage is reused; a per-thread buffer holds the finite points);
/// `source`, when given, gets for each resampled point the index into `contour` of the finite
/// point that starts the segment it lies on.
void HandSignal(const std::vector<Eigen::Vector3f>& contour, float step_m, forest::Signal& out,
                std::vector<int>* source = nullptr);

/// A test hand: the pose (placed over the sheet), the user's hand and the true posture.
struct HandTestPose {
  sim::HandPose pose;
  sim::HandShape shape;
  int posture = 0;  // index into the classifier's postures
};

/// Test hands from a simulator pose file (sim/hand_sequence.h, `ReadHandSequenceJson`): every
/// keyframe gives its finger angles and its `posture` label (required, one of `postures`), the
/// file's `hand` the side and `scale` the size; the wrist is placed as PlaceHandOverSheet places
/// hands of that posture (palm up for open_up, else palm down; keyframe k draws its offset and
/// yaw as pose k of `seed`, no angle jitter). The file's own wrist pose is not used. Throws
/// ff::Error naming the file for a missing / corrupt file, no frames, or a missing or unknown
/// posture.
std::vector<HandTestPose> ReadHandTestPoses(const std::string& path,
                                            const std::vector<std::string>& postures,
                                            const HandPlacementOptions& placement, uint64_t seed);

/// Scoring of the hand classifier on unseen poses through the whole pipeline (3.5.2): the
/// classifier is trained on projected contours (`train`, its own seed) or loaded from
/// `forest_path`, then hands in every (posture, side) drawn with `test_seed` (or those of
/// `poses_path`) are rendered by the IR stereo rig over the RetroDepth table, rectified,
/// processed by RetroDepth, and the largest foreground contour is classified: hand state, and
/// per resampled contour point the fingertip label before filtering (Table 3.1) and the located
/// tips against the skeleton's.
struct HandEvalOptions {
  HandDataOptions train;
  HandClassifierOptions classifier;
  int test_poses_per_state = 8;  // rendered stereo pairs per (posture, side)
  uint64_t test_seed = 202;      // differs from train.seed: unseen poses
  std::string forest_path;       // a saved HandClassifier (`retrodepth train`); "" = train here
  std::string poses_path;        // a pose file (ReadHandTestPoses); "" = generated poses
  void Check() const;
};

struct HandEvalResult {
  std::vector<std::string> states;          // HandClassifier::states()
  std::vector<std::vector<int>> confusion;  // [true state][predicted state]
  int training_contours = 0;                // 0 when loaded from forest_path
  int trials = 0;                           // rendered test pairs
  int classified = 0;                       // of them, those with a hand contour to classify
  double hand_state_accuracy = 0;           // correct (posture, side) / trials
  double handedness_accuracy = 0;           // correct side / trials
  std::vector<std::vector<int>> side_confusion;  // [true side][predicted side], 0 = left
  // The forest alone (its pooled mode, before the mirror pair's second stage).
  std::vector<std::vector<int>> forest_confusion;
  double forest_state_accuracy = 0, forest_handedness_accuracy = 0;
  int resolved = 0;  // trials decided by the mirror pair's 3D cues
  nlohmann::json mirror_pair;  // the classifier's MirrorPairResolver and, per trial it looked
                               // at (or got wrong), truth / forest / final state and the cues
  double generate_s = 0, train_s = 0;       // training data and forest, wall clock
  double classify_ms = 0;                   // per contour (resampling + forest + pooling + tips)
  // Fingertips (Table 3.1): per class, contour points of that true label / of them classified
  // as it (before filtering); the confusion [true][predicted] over the 6 labels.
  std::array<int, kNumFingertipLabels> tip_points{};
  std::array<double, kNumFingertipLabels> tip_accuracy{};
  std::vector<std::vector<int>> tip_confusion;
  // Localisation: per finger visible on the contour (true tip within tip_max_distance_m) and
  // detected with its label, |detected - true fingertip|, mm.
  int tips_visible = 0, tips_detected = 0, tips_false = 0;  // false: detected, not visible
  double tip_error_mm_mean = 0, tip_error_mm_median = 0, tip_error_mm_p95 = 0;
};

nlohmann::json ToJson(const HandEvalResult& r);

/// The camera the training contours are projected into: the rectified left view of
/// `calibration` on the rig `rig_height_m` above the table, world frame.
Rigid3d HandTrainingCamera(const StereoCalibration& calibration, double rig_height_m);

/// Reads the files `options` names (forest_path, poses_path) and throws ff::Error naming the
/// file when one is missing or bad: the evaluation calls it before rendering anything.
void CheckHandEvalInputs(const HandEvalOptions& options);

/// Generates the training contours of `data` for `calibration` and trains the classifier;
/// `generate_s` / `train_s` get the wall-clock seconds when given.
HandClassifier TrainHandClassifier(const HandDataOptions& data,
                                   const HandClassifierOptions& options,
                                   const StereoCalibration& calibration, int* contours = nullptr,
                                   double* generate_s = nullptr, double* train_s = nullptr);

/// Trains (or loads, see HandEvalOptions) and scores; `calibration` is the rig's (its rectified
/// view is the training camera), `sensor` and `pipeline` as in the depth evaluation, the rig
/// `train.placement.rig_height_m` above the table.
HandEvalResult EvaluateHandStates(const HandEvalOptions& options,
                                  const StereoCalibration& calibration,
                                  const sim::IrStereoOptions& sensor,
                                  const RetroDepthOptions& pipeline);

}  // namespace ff::retrodepth
