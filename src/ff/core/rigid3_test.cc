#include "ff/core/rigid3.h"

#include <random>

#include <gtest/gtest.h>

#include "testing/testing.h"

namespace ff {
namespace {

Rigid3d::Vec6 RandomTwist(std::mt19937& rng, double scale) {
  std::uniform_real_distribution<double> u(-scale, scale);
  Rigid3d::Vec6 xi;
  for (int i = 0; i < 6; ++i) xi[i] = u(rng);
  return xi;
}

TEST(Rigid3, ExpLogRoundTrip) {
  std::mt19937 rng(1);
  for (int i = 0; i < 200; ++i) {
    const Rigid3d::Vec6 xi = RandomTwist(rng, 1.0);
    EXPECT_LT((Rigid3d::Exp(xi).Log() - xi).norm(), 1e-9) << "twist " << xi.transpose();
  }
  // Tiny rotations take the series branch.
  Rigid3d::Vec6 small;
  small << 0.1, -0.2, 0.3, 1e-10, 2e-10, -1e-10;
  EXPECT_LT((Rigid3d::Exp(small).Log() - small).norm(), 1e-12);
}

TEST(Rigid3, ExpMatchesMatrixExponential) {
  // exp of a pure rotation about z by 90 deg, with translation along x: V rho by hand.
  Rigid3d::Vec6 xi;
  xi << 1, 0, 0, 0, 0, M_PI / 2;
  const Rigid3d T = Rigid3d::Exp(xi);
  // V = I + (1-cos t)/t^2 W + (t - sin t)/t^3 W^2 with W = phi^, t = pi/2:
  // W rho = (0, t, 0), W^2 rho = (-t^2, 0, 0).
  const double t = M_PI / 2;
  const Eigen::Vector3d expected(1 - (t - std::sin(t)) / t, (1 - std::cos(t)) / t, 0);
  EXPECT_LT((T.translation() - expected).norm(), 1e-12);
  EXPECT_NEAR(T.angle(), M_PI / 2, 1e-12);
}

TEST(Rigid3, ComposeInverseAndAct) {
  std::mt19937 rng(2);
  for (int i = 0; i < 50; ++i) {
    const Rigid3d a = Rigid3d::Exp(RandomTwist(rng, 2.0));
    const Rigid3d b = Rigid3d::Exp(RandomTwist(rng, 2.0));
    const Eigen::Vector3d p(0.3, -1.2, 2.5);
    EXPECT_LT(((a * b) * p - a * (b * p)).norm(), 1e-12);
    EXPECT_LT(((a * a.inverse()) * p - p).norm(), 1e-12);
    EXPECT_LT(((a.matrix() * p.homogeneous()).head<3>() - a * p).norm(), 1e-12);
    const Rigid3d c = Rigid3d::FromMatrix(a.matrix());
    FF_EXPECT_POSE_NEAR(a, c, 1e-9, 1e-9);
  }
}

TEST(Rigid3, InterpolateEndpointsAndMidpoint) {
  Rigid3d::Vec6 xi;
  xi << 0.2, 0, 0, 0, 0, 0.4;
  const Rigid3d a;
  const Rigid3d b(Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ())),
                  Eigen::Vector3d(0.2, 0, 0));
  FF_EXPECT_POSE_NEAR(a, Rigid3d::Interpolate(a, b, 0.0), 1e-9, 1e-9);
  FF_EXPECT_POSE_NEAR(b, Rigid3d::Interpolate(a, b, 1.0), 1e-9, 1e-9);
  const Rigid3d mid = Rigid3d::Interpolate(a, b, 0.5);
  EXPECT_NEAR(mid.angle(), 0.2, 1e-12);
  EXPECT_NEAR(mid.translation().x(), 0.1, 1e-12);
}

}  // namespace
}  // namespace ff
