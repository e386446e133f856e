// The articulated hand: skeleton with per-user bone lengths, joint angles with limits, forward
// kinematics to the 26 OpenXR hand joints, and the procedural surface (round cones + spheres).
//
// Hand frame (right hand; metres): origin at the wrist joint, +y distal (from the wrist toward
// the middle finger's MCP), +z palmar (out of the palm: the side fingers curl toward), +x
// radial (toward the thumb); right-handed (x = y cross z). A left hand is the mirror image through
// the hand frame's y-z plane: the joint that a right hand has at (x, y, z) a left hand with the
// same angles has at (-x, y, z), so for a left hand +x points away from the thumb (ulnar).
// `world_from_hand` places the hand frame in the scene's world frame.
//
// Angles are radians here (degrees only in the JSON pose files, hand_sequence.h). 0 everywhere is
// the flat open hand with the fingers together along +y; positive flexion curls toward the palm
// (+z); positive MCP abduction spreads a finger away from the middle finger (the middle finger
// itself moves toward the thumb). Thumb: CMC flexion swings the thumb across the palm toward the
// little finger, CMC abduction lifts it out of the palm plane toward +z, MCP and IP flexion curl it.
//
// Joint angle order per finger (HandPose::angles[finger]):
//   thumb:              [cmc_flex, cmc_abd, mcp_flex, ip_flex]
//   index..pinky:       [mcp_flex, mcp_abd, pip_flex, dip_flex]
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "ff/core/rigid3.h"
#include "ff/sim/hand_surface.h"

namespace ff::sim {

enum Finger : int { kThumb = 0, kIndex = 1, kMiddle = 2, kRing = 3, kPinky = 4, kNumFingers = 5 };
const char* FingerName(int finger);  // "thumb", "index", "middle", "ring", "pinky"

enum class Handedness { kLeft, kRight };

/// OpenXR XrHandJointEXT order (XR_EXT_hand_tracking): 26 joints.
enum HandJoint : int {
  kXrPalm = 0, kXrWrist = 1,
  kXrThumbMetacarpal = 2, kXrThumbProximal = 3, kXrThumbDistal = 4, kXrThumbTip = 5,
  kXrIndexMetacarpal = 6, kXrIndexProximal = 7, kXrIndexIntermediate = 8, kXrIndexDistal = 9,
  kXrIndexTip = 10,
  kXrMiddleMetacarpal = 11, kXrMiddleProximal = 12, kXrMiddleIntermediate = 13,
  kXrMiddleDistal = 14, kXrMiddleTip = 15,
  kXrRingMetacarpal = 16, kXrRingProximal = 17, kXrRingIntermediate = 18, kXrRingDistal = 19,
  kXrRingTip = 20,
  kXrLittleMetacarpal = 21, kXrLittleProximal = 22, kXrLittleIntermediate = 23,
  kXrLittleDistal = 24, kXrLittleTip = 25,
  kNumHandJoints = 26,
};
const char* HandJointName(int joint);  // OpenXR names without the prefix: "palm", "index_tip"

/// The user's hand: side, global scale and bone lengths. Lengths are at scale 1, metres; the
/// skeleton uses scale * length. Fingers: [metacarpal, proximal, intermediate, distal];
/// thumb: [metacarpal, proximal, distal, unused]. The metacarpal runs from its base near the
/// wrist to the MCP joint; "distal" runs from the last joint to the fingertip (skin surface).
struct HandShape {
  Handedness side = Handedness::kRight;
  double scale = 1.0;  // global size factor (1 = an adult hand about 19 cm long)
  std::array<std::array<double, 4>, kNumFingers> bone_lengths_m = {{
      {0.046, 0.032, 0.030, 0.0},    // thumb
      {0.068, 0.040, 0.024, 0.021},  // index
      {0.066, 0.045, 0.028, 0.022},  // middle
      {0.060, 0.042, 0.027, 0.022},  // ring
      {0.056, 0.033, 0.019, 0.020},  // pinky
  }};
  // Finger radii at scale 1 (metres): proximal segment; thinner distally.
  std::array<double, kNumFingers> finger_radius_m = {0.0105, 0.0090, 0.0092, 0.0087, 0.0078};
  double palm_radius_m = 0.0125;     // metacarpal capsules that form the palm
  double forearm_length_m = 0.20;    // forearm drawn behind the wrist
  double forearm_radius_m = 0.028;

  /// Bone length after scaling, metres.
  double Bone(int finger, int bone) const { return scale * bone_lengths_m[finger][bone]; }
  /// Number of bones of a finger that the skeleton uses (thumb 3, others 4).
  static int NumBones(int finger) { return finger == kThumb ? 3 : 4; }
  void Check() const;
};

/// One hand pose: wrist pose in the world plus the 20 joint angles (radians).
struct HandPose {
  Rigid3d world_from_hand;
  std::array<std::array<double, 4>, kNumFingers> angles{};  // see the order above
  std::string posture;  // optional label (NamedPostures()), "" when none
};

/// Joint limits, radians: limits[finger][k] = {min, max} for angle k.
using JointLimits = std::array<std::array<std::array<double, 2>, 4>, kNumFingers>;
/// The limits the issue asks for (degrees): MCP flex -10..95, MCP abd -25..25, PIP 0..115,
/// DIP 0..90; thumb CMC flex -10..60, CMC abd 0..75, MCP 0..70, IP -10..90.
const JointLimits& DefaultJointLimits();
/// Name of angle k of a finger ("mcp_flex", ...).
const char* AngleName(int finger, int k);

/// Throws ff::Error naming `context` and the angle (e.g. "index[2] (pip_flex) = 130 deg
/// outside [0, 115]") when an angle is outside the limits or not finite.
void CheckJointLimits(const HandPose& pose, const std::string& context,
                      const JointLimits& limits = DefaultJointLimits());
/// Clamps every angle into the limits.
void ClampToLimits(HandPose& pose, const JointLimits& limits = DefaultJointLimits());

/// Posed skeleton: the 26 OpenXR joints in the world frame. Joint orientations follow OpenXR:
/// +y dorsal (out of the back of the hand), -z distal along the bone, x = y cross z.
struct HandJoints {
  std::array<Rigid3d, kNumHandJoints> world_from_joint;
  std::array<double, kNumHandJoints> radius_m{};  // skin radius at each joint
  Eigen::Vector3d position(int joint) const { return world_from_joint[joint].translation(); }
  /// Fingertip positions (on the skin at the end of each finger), world frame.
  std::array<Eigen::Vector3d, kNumFingers> fingertips() const;
};

/// Forward kinematics of `pose` for `shape`. Angles are used as given (clamp first if needed).
HandJoints ForwardKinematics(const HandShape& shape, const HandPose& pose);

/// The chain of joints of a finger, wrist side first: metacarpal base .. tip (5 for fingers
/// including the metacarpal base; thumb 4: metacarpal, proximal, distal, tip).
std::vector<int> FingerChain(int finger);

/// The ray-castable surface of a posed hand, labelled by HandPart.
HandSurface BuildHandSurface(const HandShape& shape, const HandJoints& joints,
                             uint16_t object_id = 1000);

/// Radius of the fingertip sphere of a finger, metres (the tip joint lies on its surface).
double FingertipRadius(const HandShape& shape, int finger);

}  // namespace ff::sim
