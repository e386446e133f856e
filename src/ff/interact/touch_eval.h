// `freeform eval touch`: touch on planar and curved surfaces, foreground segmentation and
// background tracking with a user in front, measured on simulated sequences with exact ground
// truth (the simulator knows each fingertip's distance to the nearest surface).
//
// Built-in set: a static Kinect-like camera 0.75-0.85 m from a desk; a right hand in the
// pointing posture whose index fingertip is placed by forward kinematics to touch, slide over,
// and hover 1-3 cm above the desk top (planar) and the teapot's body (curved). Plus one moving-
// camera sequence with a randomly moving hand for ATE with / without segmentation and the
// foreground IoU against the simulator's hand labels.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "ff/fusion/options.h"
#include "ff/interact/options.h"
#include "ff/sim/hand_sequence.h"
#include "ff/sim/sim_source.h"

namespace ff::interact {

/// One simulated touch sequence.
struct TouchSequence {
  std::string name;
  std::string surface;           // "plane" | "curved"
  sim::SimOptions sim;           // scene, camera, noise, the hand sequence
};

/// The built-in set (planar and curved, touch / slide / hover) with Kinect noise.
std::vector<TouchSequence> BuiltinTouchSequences(uint64_t seed = 1);

/// A pointing right hand whose index fingertip sphere sits `height_m` above `surface_point`
/// along `normal` (negative: pressed in), the hand rotated by `world_from_hand_rotation`.
sim::HandPose PlaceIndexFingertip(const sim::HandShape& shape,
                                  const Eigen::Quaterniond& world_from_hand_rotation,
                                  const Eigen::Vector3d& surface_point,
                                  const Eigen::Vector3d& normal, double height_m);

struct TouchEvalOptions {
  std::string input;             // a sim: URI with a hand, or "" for the built-in set
  std::string out_dir;
  std::vector<std::string> sequences;  // built-in sequences to run (names); empty = all
  int overlay_every = 0;         // write an overlay PNG every N frames (0 = none)
  bool progress = true;
  bool run_tracking_study = true;  // ATE with / without segmentation + IoU sequence
  int particles = 20000;         // dynamic particles for the physics rate (0 = skip)
  fusion::FusionOptions fusion;
  InteractionOptions interaction;
  void Check() const;
};

/// Runs the evaluation and writes OUT/summary.json (+ per-sequence JSON, overlays). Returns the
/// summary.
nlohmann::json RunTouchEval(const TouchEvalOptions& options);

}  // namespace ff::interact
