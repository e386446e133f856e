// The Kinect noise model: sigma against the model at 1 m and 2 m, emitter shadows against the
// analytic shadow, range limits, edge fattening, determinism.
#include "ff/sim/kinect_noise.h"

#include <cmath>

#include <gtest/gtest.h>

#include "ff/core/error.h"

#include "ff/sim/scene.h"

namespace ff::sim {
namespace {

const Intrinsics kK(525, 525, 319.5, 239.5, 640, 480);

Rigid3d PlanePose(const Eigen::Vector3d& normal, const Eigen::Vector3d& point) {
  return Rigid3d(Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), normal), point);
}
// A plane at depth z facing the camera, its object x along camera x.
Rigid3d Facing(double z) {
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX())),
                 Eigen::Vector3d(0, 0, z));
}

struct Rig {
  Scene scene;
  std::unique_ptr<SceneTracer> tracer;
  DepthCamera camera{kK};
  RenderedView view;
  Image<float> noisy;
  KinectNoiseScratch scratch;
  void Build() { tracer = std::make_unique<SceneTracer>(scene); }
  void Render(const KinectNoiseOptions& o, uint64_t seed, int64_t frame = 0) {
    camera.Render(*tracer, Rigid3d(), view, false);
    ApplyKinectNoise(*tracer, camera, Rigid3d(), view, o, seed, frame, noisy, scratch);
  }
};

void ExpectSigma(double z0) {
  // A slightly tilted plane around z0: the depth offsets against the disparity grid vary
  // over the pixels, as they do on real surfaces.
  Rig rig;
  const Eigen::Vector3d n = Eigen::Vector3d(0.05, 0.08, -1).normalized();
  rig.scene.AddPlane(PlanePose(n, Eigen::Vector3d(0, 0, z0)), 40, 40, Material{}, 1);
  rig.Build();
  KinectNoiseOptions o;
  o.dropout_prob = 0;
  rig.Render(o, 3);
  double sum = 0, sum2 = 0;
  int count = 0;
  for (int y = 100; y < 380; ++y)
    for (int x = 100; x < 540; ++x) {
      const double z = rig.view.depth(x, y);
      ASSERT_GT(rig.noisy(x, y), 0.f);
      const double r = (rig.noisy(x, y) - z) / (z * z);  // sigma_z / z^2 = const
      sum += r;
      sum2 += r * r;
      ++count;
    }
  const double mean = sum / count;
  const double sigma = std::sqrt(sum2 / count - mean * mean);
  EXPECT_NEAR(sigma, o.axial_sigma_at_1m, 0.1 * o.axial_sigma_at_1m) << "at z = " << z0;
  EXPECT_LT(std::abs(mean), 0.1 * o.axial_sigma_at_1m) << "biased at z = " << z0;
}

TEST(KinectNoise, AxialSigmaMatchesTheModelAt1m) { ExpectSigma(1.0); }
TEST(KinectNoise, AxialSigmaMatchesTheModelAt2m) { ExpectSigma(2.0); }

TEST(KinectNoise, QuantisationSnapsToEighthPixelDisparity) {
  Rig rig;
  rig.scene.AddPlane(PlanePose(-Eigen::Vector3d::UnitZ(), Eigen::Vector3d(0, 0, 1.5)), 40, 40, Material{}, 1);
  rig.Build();
  KinectNoiseOptions o;
  o.axial_noise = false;
  o.dropout_prob = 0;
  rig.Render(o, 1);
  const double bf = 0.075 * 525;
  for (int x = 0; x < 640; x += 13) {
    const double d = bf / rig.noisy(x, 240);
    EXPECT_NEAR(d * 8, std::round(d * 8), 1e-3);
    EXPECT_NEAR(rig.noisy(x, 240), 1.5, 1.5 * 1.5 / bf / 8);  // within one step
  }
}

TEST(KinectNoise, EmitterShadowMatchesGeometry) {
  // A board (x in [-0.1, 0.1]) at z = 1 before a wall at z = 2; emitter at x = +7.5 cm. Wall
  // points X with the emitter-to-point line crossing the board, (0.075 + X) / 2 in
  // [-0.1, 0.1], are shadowed; the camera sees the wall outside |X| > 0.2: so X in
  // [-0.275, -0.2] is a hole and the wall right of the board is not.
  Rig rig;
  rig.scene.AddPlane(PlanePose(-Eigen::Vector3d::UnitZ(), Eigen::Vector3d(0, 0, 2)), 40, 40, Material{}, 1);
  rig.scene.AddPlane(Facing(1), 0.2, 2.0, Material{}, 2);
  rig.Build();
  KinectNoiseOptions o;
  o.axial_noise = o.quantisation = o.edge_effects = o.grazing_dropout = false;
  o.dropout_prob = 0;
  rig.Render(o, 1);
  int shadow = 0, lit = 0;
  for (int x = 0; x < 640; ++x) {
    const double X = (x - kK.cx) / kK.fx * 2.0;
    if (rig.view.object_id(x, 240) != 1) continue;
    if (X > -0.27 && X < -0.205) {
      EXPECT_EQ(rig.noisy(x, 240), 0.f) << "X = " << X;
      ++shadow;
    } else if (X < -0.28 || X > 0.205) {
      EXPECT_NEAR(rig.noisy(x, 240), 2.f, 1e-5f) << "X = " << X;
      ++lit;
    }
  }
  EXPECT_GT(shadow, 10);
  EXPECT_GT(lit, 100);
}

TEST(KinectNoise, EdgesFattenTowardTheForeground) {
  Rig rig;
  rig.scene.AddPlane(PlanePose(-Eigen::Vector3d::UnitZ(), Eigen::Vector3d(0, 0, 2)), 40, 40, Material{}, 1);
  rig.scene.AddPlane(PlanePose(-Eigen::Vector3d::UnitZ(), Eigen::Vector3d(0, 0, 1)), 0.6, 0.6, Material{}, 2);
  rig.Build();
  KinectNoiseOptions o;
  o.shadows = o.axial_noise = o.quantisation = false;
  o.dropout_prob = 0;
  rig.Render(o, 1);
  int fattened = 0, background_near_edge = 0;
  for (int y = 0; y < 480; ++y)
    for (int x = 1; x < 639; ++x) {
      if (rig.view.object_id(x, y) != 1) continue;
      const bool near_board = rig.view.object_id(x - 1, y) == 2 || rig.view.object_id(x + 1, y) == 2;
      if (!near_board) continue;
      ++background_near_edge;
      if (std::abs(rig.noisy(x, y) - 1.0) < 1e-4) ++fattened;
    }
  ASSERT_GT(background_near_edge, 100);
  const double fraction = static_cast<double>(fattened) / background_near_edge;
  EXPECT_NEAR(fraction, o.edge_fatten_prob, 0.1);
}

TEST(KinectNoise, RangeLimits) {
  for (double z : {0.3, 9.0}) {
    Rig rig;
    rig.scene.AddPlane(PlanePose(-Eigen::Vector3d::UnitZ(), Eigen::Vector3d(0, 0, z)), 100, 100, Material{}, 1);
    rig.Build();
    rig.Render(KinectNoiseOptions{}, 1);
    int valid = 0;
    for (int y = 0; y < 480; y += 4)
      for (int x = 0; x < 640; x += 4) valid += rig.noisy(x, y) > 0;
    EXPECT_EQ(valid, 0) << "z = " << z;
  }
}

TEST(KinectNoise, GrazingSurfacesDropOut) {
  // A floor seen at ever flatter angles: beyond 85 degrees everything is gone.
  Rig rig;
  rig.scene.AddPlane(PlanePose(-Eigen::Vector3d::UnitY(), Eigen::Vector3d(0, 0.3, 0)), 100, 100, Material{}, 1);
  rig.Build();
  KinectNoiseOptions o;
  rig.Render(o, 1);
  int grazing_valid = 0, steep_valid = 0, steep = 0;
  for (int y = 241; y < 480; ++y)
    for (int x = 0; x < 640; ++x) {
      if (rig.view.depth(x, y) == 0) continue;
      const Eigen::Vector3f r = rig.camera.ray(x, y).normalized();
      const double angle = std::acos(std::abs(r.y()));  // floor normal is camera -y
      if (angle > o.grazing_max_rad + 0.01) grazing_valid += rig.noisy(x, y) > 0;
      if (angle < o.grazing_start_rad - 0.01 && rig.view.depth(x, y) < 6) {
        ++steep;
        steep_valid += rig.noisy(x, y) > 0;
      }
    }
  EXPECT_EQ(grazing_valid, 0);
  ASSERT_GT(steep, 1000);
  EXPECT_GT(steep_valid, 0.95 * steep);
}

TEST(KinectNoise, SameSeedSameImageOtherSeedOtherImage) {
  Rig rig;
  rig.scene = BuiltinScene("room");
  rig.Build();
  auto render = [&](uint64_t seed) {
    rig.Render(KinectNoiseOptions{}, seed, 4);
    return Clone(rig.noisy.view());
  };
  const Image<float> a = render(7), b = render(7), c = render(8);
  int same_ab = 0, same_ac = 0, n = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    same_ab += a.data()[i] == b.data()[i];
    same_ac += a.data()[i] == c.data()[i];
    ++n;
  }
  EXPECT_EQ(same_ab, n);
  EXPECT_LT(same_ac, 0.9 * n);
}

TEST(KinectNoise, OptionsCheckRejectsNonsense) {
  KinectNoiseOptions o;
  o.min_range_m = 5;
  o.max_range_m = 1;
  EXPECT_THROW(o.Check(), Error);
  KinectNoiseOptions p;
  p.edge_fatten_prob = 0.9;
  p.flying_pixel_prob = 0.5;
  EXPECT_THROW(p.Check(), Error);
  EXPECT_NO_THROW(KinectNoiseOptions{}.Check());
}

}  // namespace
}  // namespace ff::sim
