#include "ff/sim/digits_sensor.h"

#include <cmath>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/sim/hand.h"
#include "ff/sim/hand_sequence.h"

namespace ff::sim {
namespace {

// Renders `pose` (hand frame = world frame shifted up) through a noise-free sensor.
struct Rig {
  explicit Rig(DigitsSensorOptions o) : scene(DigitsBackgroundScene()), tracer(scene), sensor(o) {}
  void Render(const HandPose& pose_in, uint64_t seed = 1) {
    pose = pose_in;
    pose.world_from_hand = Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY())),
                                   Eigen::Vector3d(0, 0, 0.9));
    joints = ForwardKinematics(shape, pose);
    surface = BuildHandSurface(shape, joints);
    tracer.SetHand(&surface);
    sensor.Render(tracer, pose.world_from_hand, seed, 0, 0.0, frames);
  }
  Scene scene;
  SceneTracer tracer;
  DigitsSensor sensor;
  HandShape shape;
  HandPose pose;
  HandJoints joints;
  HandSurface surface;
  DigitsFrames frames;
};

DigitsSensorOptions NoiseFree() {
  DigitsSensorOptions o;
  o.noise = false;
  o.blur = false;
  return o;
}

TEST(DigitsSensor, LaserPixelsLieOnTheLaserPlane) {
  Rig rig(NoiseFree());
  rig.Render(NamedPosture("grasp_small"));
  const Eigen::Vector4d plane = rig.sensor.options().laser_plane_cam();
  const auto& view = rig.sensor.last_view();
  const DepthCamera camera(rig.sensor.intrinsics());
  int lit = 0;
  for (int y = 0; y < view.depth.height(); ++y)
    for (int x = 0; x < view.depth.width(); ++x) {
      const int signal = rig.frames.laser(x, y) - rig.frames.ambient(x, y);
      if (signal < 40) continue;
      ++lit;
      const Eigen::Vector3d p = (camera.ray(x, y) * view.depth(x, y)).cast<double>();
      EXPECT_LT(std::abs(plane.head<3>().dot(p) + plane.w()), 4 * rig.sensor.options().laser_sigma_m);
      EXPECT_NE(view.hand_part(x, y), kHandNone);
    }
  EXPECT_GT(lit, 50) << "the laser should cross the bent fingers";
}

TEST(DigitsSensor, ThreeFrameCycleAndAmbient) {
  DigitsSensorOptions o = NoiseFree();
  o.ambient_dn = 20;
  Rig rig(o);
  rig.Render(NamedPosture("open_palm"));
  // Ambient is in every frame; the LED frame is brighter than ambient wherever the hand is.
  int hand = 0, brighter = 0;
  for (int y = 0; y < o.height; ++y)
    for (int x = 0; x < o.width; ++x) {
      EXPECT_GE(rig.frames.led(x, y) + 1, rig.frames.ambient(x, y));
      EXPECT_GE(rig.frames.laser(x, y) + 1, rig.frames.ambient(x, y));
      if (rig.sensor.last_view().hand_part(x, y) != kHandNone) {
        ++hand;
        brighter += rig.frames.led(x, y) > rig.frames.ambient(x, y) + 5;
      }
    }
  EXPECT_GT(hand, 20000);
  EXPECT_GT(brighter, hand * 9 / 10);
}

TEST(DigitsSensor, LedFallsOffWithInverseSquare) {
  // A facing target at two distances: the white margin's LED brightness scales as 1 / d^2.
  DigitsSensorOptions o = NoiseFree();
  o.ambient_dn = 0;
  o.led_beam_exponent = 0;
  o.led_ring_radius_m = 0;
  DigitsSensor sensor(o);
  CheckerboardTarget board;
  board.exposure = 1;
  DigitsFrames near_f, far_f;
  // The centre pixel looks at the target frame point (-1.5 squares) = white margin.
  const Eigen::Vector3d shift(0.015, 0.015, 0);
  sensor.RenderTarget(board, Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 0.1) + shift), 1, 0, near_f);
  sensor.RenderTarget(board, Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 0.2) + shift), 1, 0, far_f);
  const double ratio = static_cast<double>(near_f.led(320, 240)) / far_f.led(320, 240);
  EXPECT_NEAR(ratio, 4.0, 0.25);
  EXPECT_GT(near_f.led(320, 240), 50);
}

TEST(DigitsSensor, NoiseIsSeededAndImuDrifts) {
  DigitsSensorOptions o;
  o.imu_noise_rad = 0;
  Rig a(o), b(o);
  a.Render(NamedPosture("pointing"), 7);
  b.Render(NamedPosture("pointing"), 7);
  int diff = 0;
  for (int y = 0; y < o.height; ++y)
    for (int x = 0; x < o.width; ++x) diff += a.frames.led(x, y) != b.frames.led(x, y);
  EXPECT_EQ(diff, 0);
  DigitsFrames f;
  a.sensor.Render(a.tracer, a.pose.world_from_hand, 7, 0, 10.0, f);
  const double angle = f.imu_world_from_forearm.angularDistance(a.pose.world_from_hand.rotation());
  EXPECT_NEAR(angle, 10.0 * o.imu_drift_rad_per_s, 1e-6);
}

TEST(DigitsSensor, RejectsNonsenseOptions) {
  DigitsSensorOptions o;
  o.fx = -1;
  EXPECT_THROW(o.Check(), ff::Error);
  o = DigitsSensorOptions();
  o.laser_sigma_m = 0;
  EXPECT_THROW(DigitsSensor{o}, ff::Error);
  CheckerboardTarget t;
  t.cols = 2;
  EXPECT_THROW(t.Check(), ff::Error);
}

}  // namespace
}  // namespace ff::sim
