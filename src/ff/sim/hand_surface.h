// HandSurface: the ray-castable body of the simulated hand (round cones and exact spheres in
// the world frame, each with a part label), and the HandPart labels written to gt_hand_part.
//
// Built per frame from a posed skeleton (hand.h); SceneTracer re-commits only this geometry.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace ff::sim {

/// Per-pixel hand part labels (gt_hand_part). 0 = not the hand. "Distal" is each finger's
/// last segment with its fingertip; "other" its proximal (and intermediate) segments.
enum HandPart : uint8_t {
  kHandNone = 0,
  kHandPalm = 1,
  kHandForearm = 2,
  kThumbDistal = 3,
  kThumbOther = 4,
  kIndexDistal = 5,
  kIndexOther = 6,
  kMiddleDistal = 7,
  kMiddleOther = 8,
  kRingDistal = 9,
  kRingOther = 10,
  kPinkyDistal = 11,
  kPinkyOther = 12,
  kNumHandParts = 13,
};

/// Name of a part label ("palm", "index_distal", ...).
std::string HandPartName(uint8_t part);

/// A round cone from a (radius_a) to b (radius_b), world frame, metres.
struct HandCapsule {
  Eigen::Vector3f a, b;
  float radius_a = 0, radius_b = 0;
  uint8_t part = kHandNone;
};

/// An exact sphere, world frame, metres.
struct HandSphere {
  Eigen::Vector3f center;
  float radius = 0;
  uint8_t part = kHandNone;
};

struct HandSurface {
  std::vector<HandCapsule> capsules;
  std::vector<HandSphere> spheres;
  uint16_t object_id = 1000;  // the hand's id in gt_object_id
};

}  // namespace ff::sim
