#include "ff/retrodepth/calibration.h"

#include <cmath>
#include <random>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "ff/core/error.h"
#include "ff/core/image_cv.h"
#include "ff/sim/ir_stereo.h"
#include "ff/sim/raycast.h"

namespace ff::retrodepth {
namespace {

cv::Mat CameraMatrix(const Intrinsics& K) {
  return (cv::Mat_<double>(3, 3) << K.fx, 0, K.cx, 0, K.fy, K.cy, 0, 0, 1);
}
cv::Mat DistCoeffs(const Intrinsics& K) {
  const Distortion& d = K.distortion;
  return (cv::Mat_<double>(1, 5) << d.k1, d.k2, d.p1, d.p2, d.k3);
}
Intrinsics FromCv(const cv::Mat& M, const cv::Mat& D, int w, int h) {
  Intrinsics K(M.at<double>(0, 0), M.at<double>(1, 1), M.at<double>(0, 2), M.at<double>(1, 2), w,
               h);
  K.distortion = Distortion{D.at<double>(0), D.at<double>(1), D.at<double>(2), D.at<double>(3),
                            D.total() > 4 ? D.at<double>(4) : 0.0};
  return K;
}
Eigen::Matrix3d ToEigen3(const cv::Mat& m) {
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r(i, j) = m.at<double>(i, j);
  }
  return r;
}

nlohmann::json IntrinsicsJson(const Intrinsics& K) {
  return {{"fx", K.fx},
          {"fy", K.fy},
          {"cx", K.cx},
          {"cy", K.cy},
          {"width", K.width},
          {"height", K.height},
          {"distortion",
           {K.distortion.k1, K.distortion.k2, K.distortion.p1, K.distortion.p2, K.distortion.k3}}};
}
Intrinsics IntrinsicsFrom(const nlohmann::json& j, const std::string& context) {
  try {
    Intrinsics K(j.at("fx").get<double>(), j.at("fy").get<double>(), j.at("cx").get<double>(),
                 j.at("cy").get<double>(), j.at("width").get<int>(), j.at("height").get<int>());
    const auto& d = j.at("distortion");
    FF_CHECK(d.is_array() && d.size() == 5, context, ": distortion must have 5 coefficients");
    K.distortion = Distortion{d[0].get<double>(), d[1].get<double>(), d[2].get<double>(),
                              d[3].get<double>(), d[4].get<double>()};
    K.Check();
    return K;
  } catch (const nlohmann::json::exception& e) {
    Fail(context, ": bad intrinsics: ", e.what());
  }
}

}  // namespace

void StereoCalibration::Check() const {
  left.Check();
  right.Check();
  rectified.Check();
  FF_CHECK(std::isfinite(baseline_m) && baseline_m > 0, "StereoCalibration: baseline must be > 0");
  FF_CHECK(rect_from_left.allFinite() && rect_from_right.allFinite(),
           "StereoCalibration: rectification rotations not finite");
}

nlohmann::json CalibrationToJson(const StereoCalibration& c) {
  auto mat = [](const Eigen::Matrix3d& m) {
    return std::vector<double>{m(0, 0), m(0, 1), m(0, 2), m(1, 0), m(1, 1),
                               m(1, 2), m(2, 0), m(2, 1), m(2, 2)};
  };
  const Eigen::Quaterniond q = c.right_from_left.rotation();
  const Eigen::Vector3d t = c.right_from_left.translation();
  return {{"left", IntrinsicsJson(c.left)},
          {"right", IntrinsicsJson(c.right)},
          {"rectified", IntrinsicsJson(c.rectified)},
          {"right_from_left_rotation_wxyz", {q.w(), q.x(), q.y(), q.z()}},
          {"right_from_left_translation_m", {t.x(), t.y(), t.z()}},
          {"rect_from_left", mat(c.rect_from_left)},
          {"rect_from_right", mat(c.rect_from_right)},
          {"baseline_m", c.baseline_m},
          {"rms_left_px", c.rms_left_px},
          {"rms_right_px", c.rms_right_px},
          {"rms_stereo_px", c.rms_stereo_px},
          {"views", c.views}};
}

StereoCalibration CalibrationFromJson(const nlohmann::json& j, const std::string& context) {
  StereoCalibration c;
  try {
    c.left = IntrinsicsFrom(j.at("left"), context + " left");
    c.right = IntrinsicsFrom(j.at("right"), context + " right");
    c.rectified = IntrinsicsFrom(j.at("rectified"), context + " rectified");
    const auto q = j.at("right_from_left_rotation_wxyz").get<std::vector<double>>();
    const auto t = j.at("right_from_left_translation_m").get<std::vector<double>>();
    FF_CHECK(q.size() == 4 && t.size() == 3, context, ": bad right_from_left");
    c.right_from_left = Rigid3d(Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized(),
                                Eigen::Vector3d(t[0], t[1], t[2]));
    for (const char* key : {"rect_from_left", "rect_from_right"}) {
      const auto m = j.at(key).get<std::vector<double>>();
      FF_CHECK(m.size() == 9, context, ": ", key, " must have 9 values");
      Eigen::Matrix3d& r =
          std::string(key) == "rect_from_left" ? c.rect_from_left : c.rect_from_right;
      for (int k = 0; k < 9; ++k) r(k / 3, k % 3) = m[k];
    }
    c.baseline_m = j.at("baseline_m").get<double>();
    c.rms_left_px = j.value("rms_left_px", 0.0);
    c.rms_right_px = j.value("rms_right_px", 0.0);
    c.rms_stereo_px = j.value("rms_stereo_px", 0.0);
    c.views = j.value("views", 0);
  } catch (const nlohmann::json::exception& e) {
    Fail(context, ": bad calibration: ", e.what());
  }
  c.Check();
  return c;
}

void CheckerboardOptions::Check() const {
  FF_CHECK(cols >= 4 && rows >= 4 && cols <= 30 && rows <= 30,
           "CheckerboardOptions: cols, rows in 4..30");
  FF_CHECK(std::isfinite(square_m) && square_m > 0.005 && square_m < 0.2,
           "CheckerboardOptions: square_m must be in (5 mm, 20 cm)");
  FF_CHECK(views >= 4 && views <= 100, "CheckerboardOptions: views must be in 4..100");
  FF_CHECK(min_distance_m > 0.05 && min_distance_m < max_distance_m && max_distance_m < 5,
           "CheckerboardOptions: need 0.05 < min_distance_m < max_distance_m < 5");
  FF_CHECK(max_tilt_rad >= 0 && max_tilt_rad < 1.2,
           "CheckerboardOptions: max_tilt_rad in [0, 1.2)");
}

StereoCalibration CalibrateStereo(const std::vector<Image<uint8_t>>& left,
                                  const std::vector<Image<uint8_t>>& right,
                                  const CheckerboardOptions& board) {
  board.Check();
  FF_CHECK(left.size() == right.size(), "CalibrateStereo: ", left.size(), " left and ",
           right.size(), " right views");
  FF_CHECK(!left.empty() && !left[0].empty(), "CalibrateStereo: no views");
  const int w = left[0].width(), h = left[0].height();
  const cv::Size pattern(board.cols - 1, board.rows - 1);
  std::vector<cv::Point3f> object;
  for (int j = 0; j < pattern.height; ++j) {
    for (int i = 0; i < pattern.width; ++i) {
      object.emplace_back(static_cast<float>(i * board.square_m),
                          static_cast<float>(j * board.square_m), 0.f);
    }
  }
  std::vector<std::vector<cv::Point3f>> objects;
  std::vector<std::vector<cv::Point2f>> corners_l, corners_r;
  for (size_t v = 0; v < left.size(); ++v) {
    FF_CHECK(left[v].width() == w && left[v].height() == h && right[v].width() == w &&
                 right[v].height() == h,
             "CalibrateStereo: view ", v, " has another image size");
    std::vector<cv::Point2f> cl, cr;
    const cv::Mat ml = ToMat(left[v]), mr = ToMat(right[v]);
    // The sector-based detector finds the board robustly, but its corners scatter by ~0.35 px
    // (measured on the simulator's boards); cornerSubPix's gradient fit over an 11 x 11 window
    // (inside the smallest square the poses give) brings that to ~0.08 px.
    const int flags = cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_ACCURACY;
    if (!cv::findChessboardCornersSB(ml, pattern, cl, flags)) continue;
    if (!cv::findChessboardCornersSB(mr, pattern, cr, flags)) continue;
    const cv::TermCriteria refine(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 100, 1e-4);
    cv::cornerSubPix(ml, cl, cv::Size(5, 5), cv::Size(-1, -1), refine);
    cv::cornerSubPix(mr, cr, cv::Size(5, 5), cv::Size(-1, -1), refine);
    // Both detections must list the corners in the same order (the board is nearly the same
    // in both views): flip the right list when its first corner matches the left's last.
    const float d_first =
        std::abs(cl.front().y - cr.front().y) + std::abs(cl.front().x - cr.front().x);
    const float d_last =
        std::abs(cl.front().y - cr.back().y) + std::abs(cl.front().x - cr.back().x);
    if (d_last < d_first) std::reverse(cr.begin(), cr.end());
    objects.push_back(object);
    corners_l.push_back(cl);
    corners_r.push_back(cr);
  }
  FF_CHECK(objects.size() >= 4, "CalibrateStereo: the checkerboard was found in only ",
           objects.size(), " of ", left.size(), " views (need 4)");
  cv::Mat Ml, Dl, Mr, Dr;
  std::vector<cv::Mat> rv, tv;
  StereoCalibration c;
  c.views = static_cast<int>(objects.size());
  // k3 stays 0: with a few views of a small board it only absorbs noise.
  const int intrinsic_flags = cv::CALIB_FIX_K3;
  c.rms_left_px =
      cv::calibrateCamera(objects, corners_l, cv::Size(w, h), Ml, Dl, rv, tv, intrinsic_flags);
  c.rms_right_px =
      cv::calibrateCamera(objects, corners_r, cv::Size(w, h), Mr, Dr, rv, tv, intrinsic_flags);
  cv::Mat R, T, E, F;
  const double rms_stereo = cv::stereoCalibrate(objects, corners_l, corners_r, Ml, Dl, Mr, Dr,
                                                cv::Size(w, h), R, T, E, F,
                                                cv::CALIB_FIX_INTRINSIC);
  StereoCalibration rectified = RectifyStereo(
      FromCv(Ml, Dl, w, h), FromCv(Mr, Dr, w, h),
      Rigid3d(ToEigen3(R), Eigen::Vector3d(T.at<double>(0), T.at<double>(1), T.at<double>(2))));
  rectified.views = c.views;
  rectified.rms_left_px = c.rms_left_px;
  rectified.rms_right_px = c.rms_right_px;
  rectified.rms_stereo_px = rms_stereo;
  return rectified;
}

StereoCalibration RectifyStereo(const Intrinsics& left, const Intrinsics& right,
                                const Rigid3d& right_from_left) {
  left.Check();
  right.Check();
  FF_CHECK(left.width == right.width && left.height == right.height,
           "RectifyStereo: the cameras have different image sizes");
  const Eigen::Vector3d t = right_from_left.translation();
  FF_CHECK(t.allFinite() && t.norm() > 1e-6, "RectifyStereo: the cameras must be apart");
  const int w = left.width, h = left.height;
  const Eigen::Matrix3d r = right_from_left.rotation_matrix();
  cv::Mat R(3, 3, CV_64F), T(3, 1, CV_64F);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) R.at<double>(i, j) = r(i, j);
    T.at<double>(i) = t(i);
  }
  cv::Mat R1, R2, P1, P2, Q;
  cv::stereoRectify(CameraMatrix(left), DistCoeffs(left), CameraMatrix(right), DistCoeffs(right),
                    cv::Size(w, h), R, T, R1, R2, P1, P2, Q, cv::CALIB_ZERO_DISPARITY, 0.0,
                    cv::Size(w, h));
  StereoCalibration c;
  c.left = left;
  c.right = right;
  c.right_from_left = right_from_left;
  c.rect_from_left = ToEigen3(R1);
  c.rect_from_right = ToEigen3(R2);
  c.rectified = Intrinsics(P1.at<double>(0, 0), P1.at<double>(1, 1), P1.at<double>(0, 2),
                           P1.at<double>(1, 2), w, h);
  c.baseline_m = std::abs(P2.at<double>(0, 3) / P2.at<double>(0, 0));
  c.Check();
  return c;
}

StereoCalibration CalibrateSimulatedRig(const sim::IrStereoRig& rig,
                                        const CheckerboardOptions& board) {
  board.Check();
  std::mt19937_64 rng(board.seed);
  std::uniform_real_distribution<double> u01(0, 1);
  std::vector<Image<uint8_t>> left(board.views), right(board.views);
  const double bw = (board.cols - 2) * board.square_m, bh = (board.rows - 2) * board.square_m;
  const Intrinsics& K = rig.left_intrinsics();
  for (int v = 0; v < board.views; ++v) {
    // A pose in front of the left camera: distance, tilt, and an offset that keeps the board
    // (with its margin) inside both views.
    const double z =
        board.min_distance_m + (board.max_distance_m - board.min_distance_m) * u01(rng);
    const double ax = (2 * u01(rng) - 1) * board.max_tilt_rad,
                 ay = (2 * u01(rng) - 1) * board.max_tilt_rad;
    const double az = (2 * u01(rng) - 1) * 0.3;
    const Eigen::Quaterniond q = Eigen::AngleAxisd(ax, Eigen::Vector3d::UnitX()) *
                                 Eigen::AngleAxisd(ay, Eigen::Vector3d::UnitY()) *
                                 Eigen::AngleAxisd(az, Eigen::Vector3d::UnitZ());
    const double half_w = 0.5 * K.width / K.fx * z, half_h = 0.5 * K.height / K.fy * z;
    const double span_x = std::max(0.0, half_w - 0.5 * bw - 2.5 * board.square_m - 0.04);
    const double span_y = std::max(0.0, half_h - 0.5 * bh - 2.5 * board.square_m);
    const Eigen::Vector3d center(0.03 + (2 * u01(rng) - 1) * span_x, (2 * u01(rng) - 1) * span_y,
                                 z);
    // Board frame origin = first inner corner; its centre sits at (bw / 2, bh / 2).
    const Eigen::Vector3d origin = center - q * Eigen::Vector3d(0.5 * bw, 0.5 * bh, 0);
    const sim::Scene scene =
        sim::CheckerboardScene(board.cols, board.rows, board.square_m, Rigid3d(q, origin));
    sim::SceneTracer tracer(scene);
    rig.RenderCamera(tracer, Rigid3d(), 0, 1000 + v, left[v]);
    rig.RenderCamera(tracer, Rigid3d(), 1, 1000 + v, right[v]);
  }
  return CalibrateStereo(left, right, board);
}

struct StereoRectifier::Maps {
  cv::Mat map1, map2;  // CV_16SC2 + CV_16UC1 fixed-point maps
};

StereoRectifier::StereoRectifier(const StereoCalibration& calibration) : calibration_(calibration) {
  calibration_.Check();
  const Intrinsics& P = calibration_.rectified;
  const cv::Mat Pm = (cv::Mat_<double>(3, 3) << P.fx, 0, P.cx, 0, P.fy, P.cy, 0, 0, 1);
  for (int cam = 0; cam < 2; ++cam) {
    const Intrinsics& K = cam == 0 ? calibration_.left : calibration_.right;
    const Eigen::Matrix3d& R =
        cam == 0 ? calibration_.rect_from_left : calibration_.rect_from_right;
    cv::Mat Rm(3, 3, CV_64F);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) Rm.at<double>(i, j) = R(i, j);
    }
    auto maps = std::make_shared<Maps>();
    cv::initUndistortRectifyMap(CameraMatrix(K), DistCoeffs(K), Rm, Pm, cv::Size(P.width, P.height),
                                CV_16SC2, maps->map1, maps->map2);
    maps_[cam] = maps;
  }
}

void StereoRectifier::Rectify(int camera, ImageView<const uint8_t> raw, Image<uint8_t>& out) const {
  FF_CHECK(camera == 0 || camera == 1, "StereoRectifier: camera must be 0 or 1");
  FF_CHECK(maps_[camera] != nullptr, "StereoRectifier: not initialised from a calibration");
  const Intrinsics& K = camera == 0 ? calibration_.left : calibration_.right;
  FF_CHECK(raw.width() == K.width && raw.height() == K.height, "StereoRectifier: image is ",
           raw.width(), "x", raw.height(), ", calibration ", K.width, "x", K.height);
  out.resize(calibration_.rectified.width, calibration_.rectified.height);
  cv::Mat dst = ToMat(out);
  cv::remap(ToMat(raw), dst, maps_[camera]->map1, maps_[camera]->map2, cv::INTER_LINEAR,
            cv::BORDER_CONSTANT, cv::Scalar(0));
}

}  // namespace ff::retrodepth
