// The two-pass pipeline on a rig without distortion (the raw images are already rectified):
// the sheet's contour lies at its depth, a ball over it gives a dark silhouette whose rim
// depth is recovered; the contour depth evaluation with the rig's exact calibration.
#include "ff/retrodepth/pipeline.h"

#include <omp.h>

#include <cmath>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/retrodepth/depth_eval.h"
#include "ff/sim/ir_stereo.h"
#include "ff/sim/raycast.h"

namespace ff::retrodepth {
namespace {

TEST(RetroDepth, SheetAndBallDepths) {
  sim::IrStereoOptions o;
  o.distortion = Distortion{};
  o.right_rotation_rad.setZero();
  o.right_principal_shift.setZero();
  o.right_fx_scale = 1;
  const sim::IrStereoRig rig(o);
  // Camera looks along +z; a 30 x 20 cm retro sheet at 0.55 m, a 3 cm ball at 0.40 m.
  sim::Scene scene;
  Eigen::Matrix3d sheet_rot = Eigen::Matrix3d::Identity();
  sim::Material retro;
  retro.retro_reflective = true;
  scene.AddPlane(Rigid3d(sheet_rot, Eigen::Vector3d(0.03, 0, 0.55)), 0.3, 0.2, retro, 10);
  const double D = 0.40, r = 0.03;
  sim::Material skin;
  skin.ir_reflectance = 0.6f;
  scene.AddSphere(Eigen::Vector3d(0.03, 0, D), r, skin, 20);
  sim::SceneTracer tracer(scene);
  sim::IrStereoPair pair;
  rig.Render(tracer, Rigid3d(), 0, pair);
  RetroDepth retro_depth(rig.left_intrinsics(), o.baseline_m);
  RetroDepthFrame frame;
  retro_depth.Process(pair.left, pair.right, frame);
  ASSERT_EQ(frame.widgets.size(), 1u);
  ASSERT_EQ(frame.foreground.size(), 1u);
  const Contour3D& sheet = frame.widgets[0];
  EXPECT_GT(sheet.matched, 100);
  for (size_t i = 0; i < sheet.depth_m.size(); ++i) {
    ASSERT_FALSE(std::isnan(sheet.depth_m[i]));
    EXPECT_NEAR(sheet.depth_m[i], 0.55, 0.004) << i;
  }
  // The sphere's silhouette rim (centre on the camera's view line) lies at depth D - r^2 / D,
  // up to its small offset from the optical axis.
  const Contour3D& ball = frame.foreground[0];
  EXPECT_GT(ball.matched, 40);
  const double rim = D - r * r / D;
  double sum = 0;
  for (size_t i = 0; i < ball.depth_m.size(); ++i) {
    ASSERT_FALSE(std::isnan(ball.depth_m[i]));
    EXPECT_NEAR(ball.depth_m[i], rim, 0.003) << i;
    sum += ball.depth_m[i];
  }
  EXPECT_NEAR(sum / ball.depth_m.size(), rim, 0.001);
  // 3D points lie on the rim circle (radius r sqrt(1 - r^2 / D^2) around the view line).
  const Eigen::Vector3f p = ball.points[0];
  EXPECT_NEAR(std::hypot(p.x() - 0.03 * p.z() / D, p.y()), r * std::sqrt(1 - r * r / (D * D)),
              0.002);
  Image<uint8_t> wrong(10, 10, 0);
  EXPECT_THROW(retro_depth.Process(wrong, pair.right, frame), Error);
}

// Equal element by element, NaN equal to NaN.
bool SameFloats(const std::vector<float>& a, const std::vector<float>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!(a[i] == b[i] || (std::isnan(a[i]) && std::isnan(b[i])))) return false;
  }
  return true;
}

TEST(RetroDepth, OneThreadAndTwoGiveTheSameFrame) {
  // Process splits the pair over a team of two threads; with one (e.g. called inside another
  // parallel region) the same steps run in turn and must give the same contours and depths.
  sim::IrStereoOptions o;
  o.distortion = Distortion{};
  o.right_rotation_rad.setZero();
  o.right_principal_shift.setZero();
  o.right_fx_scale = 1;
  const sim::IrStereoRig rig(o);
  sim::Scene scene;
  sim::Material retro;
  retro.retro_reflective = true;
  scene.AddPlane(Rigid3d(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.03, 0, 0.55)), 0.3, 0.2,
                 retro, 10);
  scene.AddPlane(Rigid3d(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-0.2, 0.1, 0.6)), 0.06,
                 0.05, retro, 11);
  sim::Material skin;
  skin.ir_reflectance = 0.6f;
  scene.AddSphere(Eigen::Vector3d(0.03, 0, 0.40), 0.03, skin, 20);
  scene.AddSphere(Eigen::Vector3d(0.1, -0.05, 0.45), 0.015, skin, 21);
  sim::SceneTracer tracer(scene);
  sim::IrStereoPair pair;
  rig.Render(tracer, Rigid3d(), 0, pair);
  RetroDepth retro_depth(rig.left_intrinsics(), o.baseline_m);
  RetroDepthFrame two, one;
  retro_depth.Process(pair.left, pair.right, two);
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  retro_depth.Process(pair.left, pair.right, one);
  omp_set_num_threads(threads);
  ASSERT_EQ(two.widgets.size(), 2u);
  ASSERT_EQ(two.foreground.size(), 2u);
  for (int pass = 0; pass < 2; ++pass) {
    const std::vector<Contour3D>& a = pass == 0 ? two.widgets : two.foreground;
    const std::vector<Contour3D>& b = pass == 0 ? one.widgets : one.foreground;
    ASSERT_EQ(a.size(), b.size());
    for (size_t c = 0; c < a.size(); ++c) {
      EXPECT_GT(a[c].matched, 20);
      EXPECT_EQ(a[c].matched, b[c].matched);
      EXPECT_EQ(a[c].contour.pixels, b[c].contour.pixels);
      EXPECT_TRUE(SameFloats(a[c].depth_m, b[c].depth_m)) << pass << " " << c;
      EXPECT_TRUE(SameFloats(a[c].raw_depth_m, b[c].raw_depth_m)) << pass << " " << c;
    }
  }
  // Processing again into the same frame (buffers reused) gives the same result.
  retro_depth.Process(pair.left, pair.right, one);
  for (size_t c = 0; c < two.foreground.size(); ++c) {
    EXPECT_EQ(one.foreground[c].contour.points, two.foreground[c].contour.points);
    EXPECT_TRUE(SameFloats(one.foreground[c].depth_m, two.foreground[c].depth_m)) << c;
  }
}

// DepthEvalOptions::exact_calibration: the simulator's true rig rectified (no board views), and
// the hand's contour depths within the millimetre of the rim (one trial).
TEST(RetroDepth, ContourDepthEvalWithTheExactCalibration) {
  DepthEvalOptions o;
  o.trials = 1;
  o.speed_repeats = 1;
  o.sgbm = false;
  o.hand_states = false;
  o.user_tasks = false;
  o.exact_calibration = true;
  const DepthEvalResult r = EvaluateContourDepth(o);
  EXPECT_EQ(r.calibration.views, 0);
  EXPECT_NEAR(r.calibration.baseline_m, o.sensor.baseline_m, 1e-9);
  EXPECT_GT(r.points, 100);
  EXPECT_GT(r.contour_coverage, 0.95);
  EXPECT_LT(r.contour_depth_error_mm_median, 1.5);
}

TEST(RetroDepth, RejectsBadOptions) {
  RetroDepthOptions o;
  o.background.invert = true;
  EXPECT_THROW(o.Check(), Error);
  o = RetroDepthOptions{};
  EXPECT_THROW(RetroDepth(Intrinsics(500, 500, 10, 10, 20, 20), 0.0, o), Error);
}

}  // namespace
}  // namespace ff::retrodepth
