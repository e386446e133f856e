// Calibration from simulated checkerboard views recovers the rig, and rectification puts
// corresponding points on the same scanline.
#include "ff/retrodepth/calibration.h"

#include <cmath>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/sim/ir_stereo.h"

namespace ff::retrodepth {
namespace {

// A point seen by a true camera (its raw, distorted pixel) mapped through the estimated
// calibration into the rectified view: undistort with the estimated intrinsics, rotate by the
// rectification, project with the rectified intrinsics.
Eigen::Vector2d RawPixel(const Intrinsics& K, const Eigen::Vector3d& p) {
  const Eigen::Vector2d xy = K.Distort(Eigen::Vector2d(p.x() / p.z(), p.y() / p.z()));
  return {K.fx * xy.x() + K.cx, K.fy * xy.y() + K.cy};
}
Eigen::Vector2d Rectified(const StereoCalibration& c, int cam, const Eigen::Vector2d& raw) {
  const Intrinsics& K = cam == 0 ? c.left : c.right;
  const Eigen::Vector2d xy =
      K.Undistort(Eigen::Vector2d((raw.x() - K.cx) / K.fx, (raw.y() - K.cy) / K.fy));
  const Eigen::Vector3d r =
      (cam == 0 ? c.rect_from_left : c.rect_from_right) * Eigen::Vector3d(xy.x(), xy.y(), 1);
  return {c.rectified.fx * r.x() / r.z() + c.rectified.cx,
          c.rectified.fy * r.y() / r.z() + c.rectified.cy};
}

TEST(Calibration, RecoversTheSimulatedRigAndRectifiesScanlines) {
  sim::IrStereoOptions o;
  const sim::IrStereoRig rig(o);
  CheckerboardOptions board;
  const StereoCalibration c = CalibrateSimulatedRig(rig, board);
  EXPECT_GE(c.views, 16);
  // Refined corners (cornerSubPix after the sector-based detector): ~0.08 px here, 0.34 px
  // with the detector's corners alone.
  EXPECT_LT(c.rms_stereo_px, 0.15);
  EXPECT_NEAR(c.left.fx, rig.left_intrinsics().fx, 0.01 * rig.left_intrinsics().fx);
  EXPECT_NEAR(c.right.fx, rig.right_intrinsics().fx, 0.01 * rig.right_intrinsics().fx);
  EXPECT_NEAR(c.left.cx, rig.left_intrinsics().cx, 4);
  EXPECT_NEAR(c.baseline_m, o.baseline_m, 0.001);
  // right_from_left's translation is -baseline along x.
  EXPECT_NEAR(c.right_from_left.translation().x(), -o.baseline_m, 0.001);
  for (const Eigen::Vector3d& p :
       {Eigen::Vector3d(0.0, 0.0, 0.5), Eigen::Vector3d(0.15, -0.08, 0.45),
        Eigen::Vector3d(-0.2, 0.1, 0.6)}) {
    const Eigen::Vector3d p_right = rig.left_from_right().inverse() * p;
    const Eigen::Vector2d l = Rectified(c, 0, RawPixel(rig.left_intrinsics(), p));
    const Eigen::Vector2d r = Rectified(c, 1, RawPixel(rig.right_intrinsics(), p_right));
    EXPECT_NEAR(l.y(), r.y(), 0.3) << p.transpose();  // same scanline
    // Disparity gives the depth in the rectified frame: z = f B / d.
    const double z_rect = (c.rect_from_left * p).z();
    EXPECT_NEAR(c.DepthFromDisparity(l.x() - r.x()), z_rect, 0.004 * z_rect) << p.transpose();
  }
  // JSON round trip.
  const StereoCalibration back = CalibrationFromJson(CalibrationToJson(c), "test");
  EXPECT_DOUBLE_EQ(back.rectified.fx, c.rectified.fx);
  EXPECT_DOUBLE_EQ(back.baseline_m, c.baseline_m);
  EXPECT_TRUE(back.rect_from_right.isApprox(c.rect_from_right));
  // Rectified images have the rectified size; wrong input sizes are refused.
  const StereoRectifier rect(c);
  Image<uint8_t> raw(o.width, o.height, 100), out;
  rect.Rectify(0, raw, out);
  EXPECT_EQ(out.width(), c.rectified.width);
  Image<uint8_t> small(10, 10, 0);
  EXPECT_THROW(rect.Rectify(1, small, out), Error);
}

TEST(Calibration, RectifyStereoOfTheTrueRigIsExact) {
  sim::IrStereoOptions o;
  const sim::IrStereoRig rig(o);
  const StereoCalibration c =
      RectifyStereo(rig.left_intrinsics(), rig.right_intrinsics(), rig.left_from_right().inverse());
  EXPECT_NEAR(c.baseline_m, o.baseline_m, 1e-9);
  for (const Eigen::Vector3d& p :
       {Eigen::Vector3d(0.0, 0.0, 1.0), Eigen::Vector3d(0.25, -0.12, 0.95),
        Eigen::Vector3d(-0.3, 0.15, 0.6)}) {
    const Eigen::Vector3d p_right = rig.left_from_right().inverse() * p;
    const Eigen::Vector2d l = Rectified(c, 0, RawPixel(rig.left_intrinsics(), p));
    const Eigen::Vector2d r = Rectified(c, 1, RawPixel(rig.right_intrinsics(), p_right));
    EXPECT_NEAR(l.y(), r.y(), 0.01) << p.transpose();
    const double z_rect = (c.rect_from_left * p).z();
    EXPECT_NEAR(c.DepthFromDisparity(l.x() - r.x()), z_rect, 1e-4 * z_rect) << p.transpose();
  }
  Intrinsics small = rig.right_intrinsics();
  small.width /= 2;
  EXPECT_THROW(RectifyStereo(rig.left_intrinsics(), small, rig.left_from_right().inverse()), Error);
  EXPECT_THROW(RectifyStereo(rig.left_intrinsics(), rig.right_intrinsics(), Rigid3d()), Error);
}

TEST(Calibration, RejectsBadInput) {
  CheckerboardOptions board;
  std::vector<Image<uint8_t>> l(4, Image<uint8_t>(64, 64, 0)), r(3, Image<uint8_t>(64, 64, 0));
  EXPECT_THROW(CalibrateStereo(l, r, board), Error);
  r.resize(4, Image<uint8_t>(64, 64, 0));
  EXPECT_THROW(CalibrateStereo(l, r, board), Error);  // no board in any view
  board.square_m = -1;
  EXPECT_THROW(board.Check(), Error);
  EXPECT_THROW(CalibrationFromJson(nlohmann::json::object(), "calib.json"), Error);
}

}  // namespace
}  // namespace ff::retrodepth
