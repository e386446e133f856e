// Hand FK and surface: bone lengths for any pose, mirroring, limits, conventions, labels.
#include "ff/sim/hand.h"

#include <cmath>
#include <array>
#include <random>

#include <gtest/gtest.h>

#include "ff/core/error.h"

#include "ff/sim/depth_camera.h"
#include "ff/sim/raycast.h"
#include "ff/sim/scene.h"

namespace ff::sim {
namespace {

constexpr double kDeg = M_PI / 180;

HandPose RandomPose(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  HandPose p;
  const auto& lim = DefaultJointLimits();
  for (int f = 0; f < kNumFingers; ++f)
    for (int k = 0; k < 4; ++k) p.angles[f][k] = lim[f][k][0] + u(rng) * (lim[f][k][1] - lim[f][k][0]);
  p.world_from_hand = Rigid3d(Eigen::Quaterniond::UnitRandom(), Eigen::Vector3d(u(rng), u(rng), u(rng)));
  return p;
}

TEST(Hand, SegmentLengthsEqualBoneLengthsForAnyPose) {
  std::mt19937 rng(4);
  for (int trial = 0; trial < 200; ++trial) {
    HandShape shape;
    shape.scale = 0.8 + 0.4 * (trial % 5) / 4.0;
    shape.side = trial % 2 ? Handedness::kLeft : Handedness::kRight;
    shape.bone_lengths_m[kIndex][2] = 0.02 + 0.001 * (trial % 7);  // a per-bone override
    const HandPose pose = RandomPose(rng);
    const HandJoints j = ForwardKinematics(shape, pose);
    for (int f = 0; f < kNumFingers; ++f) {
      const auto chain = FingerChain(f);
      for (std::size_t b = 0; b + 1 < chain.size(); ++b) {
        EXPECT_NEAR((j.position(chain[b + 1]) - j.position(chain[b])).norm(), shape.Bone(f, b), 1e-12)
            << FingerName(f) << " bone " << b;
      }
    }
    for (int k = 0; k < kNumHandJoints; ++k)
      EXPECT_NEAR(j.world_from_joint[k].rotation_matrix().determinant(), 1.0, 1e-9);
  }
}

TEST(Hand, LeftHandMirrorsTheRightHand) {
  std::mt19937 rng(5);
  for (int trial = 0; trial < 20; ++trial) {
    HandPose pose = RandomPose(rng);
    pose.world_from_hand = Rigid3d();
    HandShape right, left;
    left.side = Handedness::kLeft;
    const HandJoints r = ForwardKinematics(right, pose), l = ForwardKinematics(left, pose);
    for (int k = 0; k < kNumHandJoints; ++k) {
      const Eigen::Vector3d pr = r.position(k), pl = l.position(k);
      EXPECT_NEAR(pl.x(), -pr.x(), 1e-12);
      EXPECT_NEAR(pl.y(), pr.y(), 1e-12);
      EXPECT_NEAR(pl.z(), pr.z(), 1e-12);
    }
  }
  // The right thumb is on +x, the left thumb on -x.
  const HandPose flat;
  EXPECT_GT(ForwardKinematics(HandShape{}, flat).position(kXrThumbTip).x(), 0.03);
  HandShape left;
  left.side = Handedness::kLeft;
  EXPECT_LT(ForwardKinematics(left, flat).position(kXrThumbTip).x(), -0.03);
}

TEST(Hand, ConventionsFlatHandAndFlexionTowardThePalm) {
  HandPose flat;
  const HandJoints j = ForwardKinematics(HandShape{}, flat);
  // Flat hand: fingertips along +y in the palm plane.
  EXPECT_GT(j.position(kXrMiddleTip).y(), 0.15);
  EXPECT_NEAR(j.position(kXrMiddleTip).z(), 0, 1e-12);
  // OpenXR orientation: -z of a finger joint points to the tip, +y dorsal (-z of the hand).
  const Eigen::Matrix3d R = j.world_from_joint[kXrMiddleIntermediate].rotation_matrix();
  EXPECT_NEAR(R.col(2).dot(Eigen::Vector3d(0, -1, 0)), 1, 1e-9);
  EXPECT_NEAR(R.col(1).dot(Eigen::Vector3d(0, 0, -1)), 1, 1e-9);
  HandPose curl;
  curl.angles[kIndex][0] = 45 * kDeg;
  curl.angles[kIndex][2] = 45 * kDeg;
  EXPECT_GT(ForwardKinematics(HandShape{}, curl).position(kXrIndexTip).z(), 0.03);
  // Abduction spreads the index toward the thumb (+x) and the pinky away from it.
  HandPose spread;
  spread.angles[kIndex][1] = 20 * kDeg;
  spread.angles[kPinky][1] = 20 * kDeg;
  const HandJoints s = ForwardKinematics(HandShape{}, spread);
  EXPECT_GT(s.position(kXrIndexTip).x(), j.position(kXrIndexTip).x() + 0.01);
  EXPECT_LT(s.position(kXrLittleTip).x(), j.position(kXrLittleTip).x() - 0.01);
}

TEST(Hand, JointLimitsAreEnforced) {
  HandPose p;
  EXPECT_NO_THROW(CheckJointLimits(p, "pose"));
  p.angles[kIndex][2] = 130 * kDeg;  // PIP beyond 115
  try {
    CheckJointLimits(p, "file.json: frames[0]");
    FAIL() << "no error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("file.json"), std::string::npos) << m;
    EXPECT_NE(m.find("index[2]"), std::string::npos) << m;
    EXPECT_NE(m.find("pip_flex"), std::string::npos) << m;
  }
  p.angles[kThumb][1] = -5 * kDeg;  // CMC abduction below 0
  ClampToLimits(p);
  EXPECT_NO_THROW(CheckJointLimits(p, "pose"));
  EXPECT_DOUBLE_EQ(p.angles[kIndex][2], 115 * kDeg);
  EXPECT_DOUBLE_EQ(p.angles[kThumb][1], 0.0);
  // The limits accept at least the ranges.
  const auto& l = DefaultJointLimits();
  EXPECT_LE(l[kMiddle][0][0], -10 * kDeg + 1e-12);
  EXPECT_GE(l[kMiddle][0][1], 95 * kDeg - 1e-12);
  EXPECT_GE(l[kThumb][1][1], 75 * kDeg - 1e-12);
  EXPECT_LE(l[kThumb][3][0], -10 * kDeg + 1e-12);
}

// Distance from p to the surface of the union of primitives carrying `part`.
double DistanceToPart(const HandSurface& s, uint8_t part, const Eigen::Vector3f& p) {
  double best = 1e9;
  for (const auto& c : s.capsules) {
    if (c.part != part) continue;
    for (int i = 0; i <= 2000; ++i) {  // the swept sphere, sampled densely
      const float t = i / 2000.f;
      const Eigen::Vector3f q = c.a + t * (c.b - c.a);
      best = std::min(best, std::abs(static_cast<double>((p - q).norm() - (c.radius_a + t * (c.radius_b - c.radius_a)))));
    }
  }
  for (const auto& b : s.spheres)
    if (b.part == part) best = std::min(best, std::abs(static_cast<double>((p - b.center).norm() - b.radius)));
  return best;
}

TEST(Hand, LabelsAgreeWithTheSurfaceEachRayHit) {
  // A half-curled hand 40 cm in front of the camera, palm toward it.
  HandPose pose;
  pose.angles[kIndex] = {30 * kDeg, 10 * kDeg, 40 * kDeg, 20 * kDeg};
  pose.angles[kRing] = {60 * kDeg, 0, 70 * kDeg, 30 * kDeg};
  pose.angles[kThumb] = {20 * kDeg, 30 * kDeg, 20 * kDeg, 10 * kDeg};
  // Hand +z (palmar) toward the camera (-z), fingers up (camera -y).
  Eigen::Matrix3d R;
  R.col(0) = Eigen::Vector3d(1, 0, 0);  // = y cross z
  R.col(1) = Eigen::Vector3d(0, -1, 0);
  R.col(2) = Eigen::Vector3d(0, 0, -1);
  pose.world_from_hand = Rigid3d(R, Eigen::Vector3d(0, 0.08, 0.4));
  const HandShape shape;
  const HandJoints joints = ForwardKinematics(shape, pose);
  const HandSurface surface = BuildHandSurface(shape, joints, 77);
  // A wall behind so the scene is not empty.
  Scene scene;
  scene.AddPlane(Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX())),
                         Eigen::Vector3d(0, 0, 1.0)), 5, 5, Material{}, 1);
  SceneTracer tracer(scene);
  tracer.SetHand(&surface);
  const Intrinsics k(525, 525, 319.5, 239.5, 640, 480);
  DepthCamera camera(k);
  RenderedView view;
  camera.Render(tracer, Rigid3d(), view, false);
  std::array<int, kNumHandParts> counts{};
  int checked = 0;
  for (int y = 0; y < 480; y += 3)
    for (int x = 0; x < 640; x += 3) {
      const uint8_t part = view.hand_part(x, y);
      ASSERT_EQ(part != 0, view.object_id(x, y) == 77);
      if (part == 0) continue;
      ++counts[part];
      const Eigen::Vector3f p = camera.ray(x, y) * view.depth(x, y);
      ASSERT_LT(DistanceToPart(surface, part, p), 2e-4)
          << "pixel " << x << "," << y << " labelled " << HandPartName(part);
      ++checked;
    }
  EXPECT_GT(checked, 500);
  for (uint8_t part : {kHandPalm, kIndexDistal, kIndexOther, kMiddleDistal, kThumbDistal})
    EXPECT_GT(counts[part], 5) << HandPartName(part);
  // Removing the hand removes its pixels.
  tracer.SetHand(nullptr);
  camera.Render(tracer, Rigid3d(), view, false);
  for (std::size_t i = 0; i < view.hand_part.size(); ++i) ASSERT_EQ(view.hand_part.data()[i], 0);
}

TEST(Hand, FingertipJointLiesOnTheSkin) {
  HandPose pose;
  pose.angles[kMiddle] = {20 * kDeg, 0, 30 * kDeg, 20 * kDeg};
  const HandShape shape;
  const HandJoints j = ForwardKinematics(shape, pose);
  const HandSurface s = BuildHandSurface(shape, j);
  for (int f = 0; f < kNumFingers; ++f) {
    const Eigen::Vector3f tip = j.position(FingerChain(f).back()).cast<float>();
    double best = 1e9;
    for (const auto& b : s.spheres) best = std::min(best, static_cast<double>((tip - b.center).norm() - b.radius));
    EXPECT_NEAR(best, 0.0, 1e-6) << FingerName(f);
  }
}

}  // namespace
}  // namespace ff::sim
