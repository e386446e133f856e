#include "ff/sim/hand.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "ff/core/error.h"

namespace ff::sim {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;

constexpr double kDeg = M_PI / 180.0;

Matrix3d Rx(double a) { return Eigen::AngleAxisd(a, Vector3d::UnitX()).toRotationMatrix(); }
Matrix3d Rz(double a) { return Eigen::AngleAxisd(a, Vector3d::UnitZ()).toRotationMatrix(); }

// Rest skeleton of a right hand at scale 1 (hand frame, metres).
// Metacarpal bases (the OpenXR *_metacarpal joints) and splay angles (toward +x).
const Vector3d kMetacarpalBase[kNumFingers] = {
    {0.020, 0.016, 0.010},   // thumb CMC (radial, slightly palmar)
    {0.020, 0.010, 0.0},     // index
    {0.004, 0.012, 0.0},     // middle
    {-0.011, 0.010, 0.0},    // ring
    {-0.024, 0.006, 0.0},    // pinky
};
const double kSplay[kNumFingers] = {50 * kDeg, 5 * kDeg, 0.0, -5 * kDeg, -11 * kDeg};
// Abduction sign: + spreads away from the middle finger (index/middle toward +x).
const double kAbdSign[kNumFingers] = {0, -1, -1, 1, 1};
// Skin radius along a finger, relative to its proximal radius: MCP, PIP, DIP, tip.
const double kTaper[4] = {1.0, 0.93, 0.85, 0.78};

const HandPart kDistalPart[kNumFingers] = {kThumbDistal, kIndexDistal, kMiddleDistal, kRingDistal,
                                           kPinkyDistal};
const HandPart kOtherPart[kNumFingers] = {kThumbOther, kIndexOther, kMiddleOther, kRingOther,
                                          kPinkyOther};

// First OpenXR joint of each finger (its metacarpal joint).
int FirstJoint(int finger) { return finger == kThumb ? kXrThumbMetacarpal : 6 + 5 * (finger - 1); }

}  // namespace

const char* FingerName(int finger) {
  static const char* names[] = {"thumb", "index", "middle", "ring", "pinky"};
  return finger >= 0 && finger < kNumFingers ? names[finger] : "?";
}

const char* HandJointName(int joint) {
  static const char* names[kNumHandJoints] = {
      "palm", "wrist", "thumb_metacarpal", "thumb_proximal", "thumb_distal", "thumb_tip",
      "index_metacarpal", "index_proximal", "index_intermediate", "index_distal", "index_tip",
      "middle_metacarpal", "middle_proximal", "middle_intermediate", "middle_distal", "middle_tip",
      "ring_metacarpal", "ring_proximal", "ring_intermediate", "ring_distal", "ring_tip",
      "little_metacarpal", "little_proximal", "little_intermediate", "little_distal", "little_tip"};
  return joint >= 0 && joint < kNumHandJoints ? names[joint] : "?";
}

std::string HandPartName(uint8_t part) {
  static const char* names[kNumHandParts] = {
      "none", "palm", "forearm", "thumb_distal", "thumb_other", "index_distal", "index_other",
      "middle_distal", "middle_other", "ring_distal", "ring_other", "pinky_distal", "pinky_other"};
  return part < kNumHandParts ? names[part] : "unknown";
}

const char* AngleName(int finger, int k) {
  static const char* thumb[] = {"cmc_flex", "cmc_abd", "mcp_flex", "ip_flex"};
  static const char* other[] = {"mcp_flex", "mcp_abd", "pip_flex", "dip_flex"};
  if (k < 0 || k > 3) return "?";
  return finger == kThumb ? thumb[k] : other[k];
}

void HandShape::Check() const {
  FF_CHECK(std::isfinite(scale) && scale > 0.2 && scale < 5, "hand scale ", scale,
           " outside (0.2, 5)");
  for (int f = 0; f < kNumFingers; ++f) {
    for (int b = 0; b < NumBones(f); ++b) {
      FF_CHECK(bone_lengths_m[f][b] > 0.001 && bone_lengths_m[f][b] < 0.2, "hand ", FingerName(f),
               " bone ", b, " length ", bone_lengths_m[f][b], " m outside (0.001, 0.2)");
    }
    FF_CHECK(finger_radius_m[f] > 0.001 && finger_radius_m[f] < 0.05, "hand ", FingerName(f),
             " radius outside (0.001, 0.05) m");
    // The fingertip sphere must fit inside the distal bone.
    FF_CHECK(kTaper[3] * finger_radius_m[f] < bone_lengths_m[f][NumBones(f) - 1], "hand ",
             FingerName(f), ": distal bone shorter than its fingertip radius");
  }
  FF_CHECK(palm_radius_m > 0 && forearm_length_m >= 0 && forearm_radius_m > 0,
           "hand palm/forearm sizes must be positive");
}

const JointLimits& DefaultJointLimits() {
  static const JointLimits limits = [] {
    JointLimits l{};
    l[kThumb] = {{{-10 * kDeg, 60 * kDeg}, {0, 75 * kDeg}, {0, 70 * kDeg}, {-10 * kDeg, 90 * kDeg}}};
    for (int f = kIndex; f <= kPinky; ++f)
      l[f] = {{{-10 * kDeg, 95 * kDeg}, {-25 * kDeg, 25 * kDeg}, {0, 115 * kDeg}, {0, 90 * kDeg}}};
    return l;
  }();
  return limits;
}

void CheckJointLimits(const HandPose& pose, const std::string& context, const JointLimits& limits) {
  for (int f = 0; f < kNumFingers; ++f) {
    for (int k = 0; k < 4; ++k) {
      const double a = pose.angles[f][k];
      const double lo = limits[f][k][0], hi = limits[f][k][1];
      // A tolerance of 1e-9 rad keeps degree round trips of limit values legal.
      if (!std::isfinite(a) || a < lo - 1e-9 || a > hi + 1e-9) {
        Fail(context, ": ", FingerName(f), "[", k, "] (", AngleName(f, k), ") = ", a / kDeg,
             " deg outside [", lo / kDeg, ", ", hi / kDeg, "]");
      }
    }
  }
}

void ClampToLimits(HandPose& pose, const JointLimits& limits) {
  for (int f = 0; f < kNumFingers; ++f)
    for (int k = 0; k < 4; ++k) {
      double& a = pose.angles[f][k];
      if (!std::isfinite(a)) a = 0;
      a = std::clamp(a, limits[f][k][0], limits[f][k][1]);
    }
}

std::vector<int> FingerChain(int finger) {
  const int first = FirstJoint(finger);
  const int n = finger == kThumb ? 4 : 5;
  std::vector<int> chain(n);
  for (int i = 0; i < n; ++i) chain[i] = first + i;
  return chain;
}

std::array<Eigen::Vector3d, kNumFingers> HandJoints::fingertips() const {
  std::array<Eigen::Vector3d, kNumFingers> tips;
  for (int f = 0; f < kNumFingers; ++f) tips[f] = position(FingerChain(f).back());
  return tips;
}

double FingertipRadius(const HandShape& shape, int finger) {
  return shape.scale * shape.finger_radius_m[finger] * kTaper[3];
}

HandJoints ForwardKinematics(const HandShape& shape, const HandPose& pose) {
  // Joint positions and bone frames (columns: x, y = distal, z = palmar) in the right hand's
  // frame, then mirrored for a left hand and placed by world_from_hand.
  std::array<Vector3d, kNumHandJoints> p;
  std::array<Matrix3d, kNumHandJoints> frame;
  std::array<double, kNumHandJoints> radius{};
  const double s = shape.scale;
  p[kXrWrist] = Vector3d::Zero();
  frame[kXrWrist] = Matrix3d::Identity();
  radius[kXrWrist] = s * 0.022;
  for (int f = 0; f < kNumFingers; ++f) {
    const std::vector<int> chain = FingerChain(f);
    const auto& a = pose.angles[f];
    Matrix3d R = Rz(-kSplay[f]);  // metacarpal frame: y along the bone
    if (f == kThumb) R = R * Rz(a[0]) * Rx(a[1]);  // CMC flexion, then abduction
    p[chain[0]] = s * kMetacarpalBase[f];
    frame[chain[0]] = R;
    radius[chain[0]] = f == kThumb ? s * 0.016 : s * shape.palm_radius_m;
    Vector3d x = p[chain[0]];
    for (int b = 0; b < shape.NumBones(f); ++b) {
      // Rotation at the joint that starts bone b+1 (applied after walking bone b).
      x += shape.Bone(f, b) * R.col(1);
      const int j = chain[b + 1];
      p[j] = x;
      radius[j] = s * shape.finger_radius_m[f] * kTaper[std::min(b, 3)];
      if (b + 1 < shape.NumBones(f)) {
        if (f == kThumb) {
          R = R * Rz(a[b + 2]);  // thumb MCP (b = 0), IP (b = 1) curl about the thumb's z
        } else if (b == 0) {
          R = R * Rz(kAbdSign[f] * a[1]) * Rx(a[0]);  // MCP: abduction then flexion
        } else {
          R = R * Rx(a[b + 1]);  // PIP (b = 1), DIP (b = 2)
        }
      }
      frame[j] = R;
    }
    radius[chain.back()] = FingertipRadius(shape, f);
  }
  // Palm joint: the middle of the middle metacarpal.
  p[kXrPalm] = 0.5 * (p[kXrMiddleMetacarpal] + p[kXrMiddleProximal]);
  frame[kXrPalm] = Matrix3d::Identity();
  radius[kXrPalm] = s * shape.palm_radius_m;

  const bool left = shape.side == Handedness::kLeft;
  const Vector3d mirror(left ? -1.0 : 1.0, 1.0, 1.0);
  HandJoints out;
  for (int j = 0; j < kNumHandJoints; ++j) {
    const Vector3d pos = p[j].cwiseProduct(mirror);
    const Vector3d distal = frame[j].col(1).cwiseProduct(mirror);
    const Vector3d palmar = frame[j].col(2).cwiseProduct(mirror);
    // OpenXR: +y dorsal, +z proximal (i.e. -z along the bone toward the tip), x = y cross z.
    Matrix3d xr;
    xr.col(1) = -palmar;
    xr.col(2) = -distal;
    xr.col(0) = xr.col(1).cross(xr.col(2));
    out.world_from_joint[j] = pose.world_from_hand * Rigid3d(xr, pos);
    out.radius_m[j] = radius[j];
  }
  return out;
}

HandSurface BuildHandSurface(const HandShape& shape, const HandJoints& joints, uint16_t object_id) {
  HandSurface surf;
  surf.object_id = object_id;
  surf.capsules.reserve(32);
  surf.spheres.reserve(32);
  auto P = [&](int j) { return Eigen::Vector3f(joints.position(j).cast<float>()); };
  auto R = [&](int j) { return static_cast<float>(joints.radius_m[j]); };
  auto cone = [&](const Eigen::Vector3f& a, float ra, const Eigen::Vector3f& b, float rb,
                  uint8_t part) { surf.capsules.push_back({a, b, ra, rb, part}); };
  auto ball = [&](const Eigen::Vector3f& c, float r, uint8_t part) {
    surf.spheres.push_back({c, r, part});
  };
  // Forearm behind the wrist (along -y of the hand frame, i.e. +z of the wrist joint frame).
  const Eigen::Vector3f wrist = P(kXrWrist);
  const Eigen::Vector3f proximal_dir =
      joints.world_from_joint[kXrWrist].rotation().cast<float>() * Eigen::Vector3f::UnitZ();
  cone(wrist + proximal_dir * static_cast<float>(shape.scale * shape.forearm_length_m),
       static_cast<float>(shape.scale * shape.forearm_radius_m), wrist, R(kXrWrist), kHandForearm);
  ball(wrist, R(kXrWrist), kHandForearm);
  // Palm: the four metacarpals, a band across the knuckles and one across the wrist.
  for (int f = kIndex; f <= kPinky; ++f) {
    const std::vector<int> c = FingerChain(f);
    cone(P(c[0]), R(c[0]), P(c[1]), 0.9f * R(c[0]), kHandPalm);
    ball(P(c[0]), R(c[0]), kHandPalm);
  }
  cone(P(kXrIndexProximal), 0.9f * R(kXrIndexMetacarpal), P(kXrLittleProximal),
       0.9f * R(kXrLittleMetacarpal), kHandPalm);
  cone(P(kXrIndexMetacarpal), R(kXrIndexMetacarpal), P(kXrLittleMetacarpal),
       R(kXrLittleMetacarpal), kHandPalm);
  // Fingers: segments as round cones, joints as spheres, the last segment (and the sphere at
  // its base joint) labelled distal. The distal cone ends at the fingertip sphere's centre so
  // the skin reaches exactly the tip joint.
  for (int f = 0; f < kNumFingers; ++f) {
    const std::vector<int> c = FingerChain(f);
    const int n = static_cast<int>(c.size());  // joints; bones = n - 1
    // Finger metacarpals (b = 0) belong to the palm above; the thumb's is its own segment.
    for (int b = f == kThumb ? 0 : 1; b + 1 < n; ++b) {
      const bool distal = b + 2 == n;
      const uint8_t part = distal ? kDistalPart[f] : kOtherPart[f];
      const Eigen::Vector3f a = P(c[b]);
      Eigen::Vector3f e = P(c[b + 1]);
      const float ra = R(c[b]), re = R(c[b + 1]);
      if (distal) e -= (e - a).normalized() * re;  // tip sphere centre
      cone(a, ra, e, re, part);
      ball(a, ra, part);
      if (distal) ball(e, re, part);
    }
  }
  return surf;
}

}  // namespace ff::sim
