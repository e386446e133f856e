// Hand pose sequences: keyframes interpolated to any time, the JSON pose file every system's
// evaluation reads, named postures and a seeded posture generator with smooth motion.
//
// Pose file (angles in DEGREES here, and only here; metres; wrist pose in the scene's world
// frame; see hand.h for the hand frame and angle conventions):
//   {"hand": "right", "scale": 1.0,
//    "frames": [{"t": 0.0, "wrist_position_m": [x, y, z], "wrist_rotation_wxyz": [w, x, y, z],
//                "thumb": [cmc_flex, cmc_abd, mcp_flex, ip_flex],
//                "index": [mcp_flex, mcp_abd, pip_flex, dip_flex], "middle": [...],
//                "ring": [...], "pinky": [...], "posture": "pointing"}]}
// `posture` is optional (one of NamedPostures()). Frames must be sorted by t. Keyframes are
// interpolated angle by angle linearly and the wrist rotation by slerp.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "ff/sim/hand.h"

namespace ff::sim {

struct HandKeyframe {
  double t = 0;  // seconds
  HandPose pose;
};

struct HandSequence {
  HandShape shape;
  std::vector<HandKeyframe> keyframes;  // sorted by t

  /// Pose at time t (clamped to the first / last keyframe). The posture label is the nearer
  /// keyframe's.
  HandPose PoseAt(double t) const;
  double duration() const { return keyframes.empty() ? 0 : keyframes.back().t - keyframes.front().t; }
};

/// JSON round trip. FromJson/Read throw ff::Error naming `context` (the file) and the key, for
/// missing keys, unknown keys, wrong array sizes, unknown postures and angles outside the limits.
nlohmann::json HandSequenceToJson(const HandSequence& sequence);
HandSequence HandSequenceFromJson(const nlohmann::json& j, const std::string& context);
HandSequence ReadHandSequenceJson(const std::string& path);
void WriteHandSequenceJson(const std::string& path, const HandSequence& sequence);  // atomic

/// The posture labels: open_palm, pointing, pinching, counting_two, grasp_small, grasp_large,
/// fist, open_down, open_up.
const std::vector<std::string>& NamedPostures();
/// Joint angles of a named posture (radians); throws ff::Error for an unknown name.
/// The pose keeps `world_from_hand`, except open_down / open_up: the open hand with its rotation
/// replaced so the palm faces world -z / +z with the fingers along world +y (position kept).
HandPose NamedPosture(const std::string& name, const Rigid3d& world_from_hand = Rigid3d());

struct HandGeneratorOptions {
  double duration_s = 5.0;          // length of the sequence, seconds
  double keyframe_interval_s = 1.0; // a new random target posture every this many seconds
  double hold_fraction = 0.3;       // fraction of each interval held still at the posture
  double angle_variation_rad = 8.0 * M_PI / 180.0;  // uniform +- jitter per joint, clamped
  Eigen::Vector3d workspace_min{-0.2, 0.45, 0.80};  // wrist positions drawn in this box, world m
  Eigen::Vector3d workspace_max{0.2, 0.75, 0.95};
  double max_tilt_rad = 25.0 * M_PI / 180.0;  // random wrist tilt around the base orientation
  // Base wrist orientation: world_from_hand rotation for "palm down, fingers along world +y".
  Eigen::Quaterniond base_rotation{Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY())};
  std::vector<std::string> postures;  // allowed postures; empty = all NamedPostures()
  HandShape shape;
  uint64_t seed = 1;

  void Check() const;
};

/// Keyframes at each interval (posture held, then eased to the next with smoothstep), sampled
/// densely enough (every 1/30 s) that linear interpolation between them stays smooth.
HandSequence GenerateHandSequence(const HandGeneratorOptions& options);

}  // namespace ff::sim
