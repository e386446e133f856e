#include "ff/digits/calibration.h"

#include <cmath>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "ff/core/error.h"
#include "ff/core/image_cv.h"
#include "ff/digits/image_steps.h"

namespace ff::digits {
namespace {

std::vector<cv::Point3f> BoardPoints(const sim::CheckerboardTarget& t) {
  std::vector<cv::Point3f> pts;
  for (int j = 0; j < t.rows - 1; ++j)
    for (int i = 0; i < t.cols - 1; ++i)
      pts.emplace_back(static_cast<float>(i * t.square_m), static_cast<float>(j * t.square_m), 0.f);
  return pts;
}

bool FindCorners(const Image<uint8_t>& img, const sim::CheckerboardTarget& t, std::vector<cv::Point2f>& corners) {
  const cv::Mat m = ToMat(img);
  const cv::Size size(t.cols - 1, t.rows - 1);
  if (!cv::findChessboardCorners(m, size, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE))
    return false;
  cv::cornerSubPix(m, corners, cv::Size(5, 5), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 40, 0.001));
  return true;
}

cv::Mat CameraMatrix(const Intrinsics& k) {
  return (cv::Mat_<double>(3, 3) << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
}

cv::Mat DistCoeffs(const Intrinsics& k) {
  return (cv::Mat_<double>(1, 5) << k.distortion.k1, k.distortion.k2, k.distortion.p1, k.distortion.p2,
          k.distortion.k3);
}

}  // namespace

void LaserPlaneCalibrationOptions::Check() const {
  FF_CHECK(threshold_dn >= 1 && threshold_dn <= 255, "laser calibration: threshold_dn must be in [1, 255]");
  FF_CHECK(min_points_per_view >= 3, "laser calibration: min_points_per_view must be >= 3");
  FF_CHECK(min_spread_m > 0, "laser calibration: min_spread_m must be > 0");
}

IntrinsicsCalibrationResult CalibrateIntrinsics(const std::vector<Image<uint8_t>>& views,
                                                const sim::CheckerboardTarget& target) {
  target.Check();
  FF_CHECK(!views.empty(), "intrinsics calibration: no views");
  const int w = views.front().width(), h = views.front().height();
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image;
  for (const auto& v : views) {
    FF_CHECK(v.width() == w && v.height() == h, "intrinsics calibration: views differ in size");
    std::vector<cv::Point2f> corners;
    if (!FindCorners(v, target, corners)) continue;
    image.push_back(corners);
    object.push_back(BoardPoints(target));
  }
  FF_CHECK(image.size() >= 3, "intrinsics calibration: the checkerboard was found in only ", image.size(), " of ",
           views.size(), " views (need 3)");
  cv::Mat K = (cv::Mat_<double>(3, 3) << 0.5 * w, 0, 0.5 * w - 0.5, 0, 0.5 * w, 0.5 * h - 0.5, 0, 0, 1);
  cv::Mat dist = cv::Mat::zeros(1, 5, CV_64F);
  std::vector<cv::Mat> rvecs, tvecs;
  const double rms = cv::calibrateCamera(object, image, cv::Size(w, h), K, dist, rvecs, tvecs,
                                         cv::CALIB_ZERO_TANGENT_DIST | cv::CALIB_FIX_K3);
  IntrinsicsCalibrationResult r;
  r.intrinsics = Intrinsics(K.at<double>(0, 0), K.at<double>(1, 1), K.at<double>(0, 2), K.at<double>(1, 2), w, h);
  r.intrinsics.distortion.k1 = dist.at<double>(0);
  r.intrinsics.distortion.k2 = dist.at<double>(1);
  r.rms_px = rms;
  r.views_used = static_cast<int>(image.size());
  return r;
}

Plane FitPlane(const std::vector<Eigen::Vector3d>& points, double* rms_m) {
  FF_CHECK(points.size() >= 3, "plane fit: need at least 3 points, got ", points.size());
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (const auto& p : points) C += (p - mean) * (p - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  FF_CHECK(es.eigenvalues()(1) > 1e-12 * std::max(1.0, es.eigenvalues()(2)), "plane fit: the points are colinear");
  Plane plane;
  plane.normal = es.eigenvectors().col(0).normalized();
  plane.d = -plane.normal.dot(mean);
  if (rms_m != nullptr) *rms_m = std::sqrt(std::max(0.0, es.eigenvalues()(0)) / static_cast<double>(points.size()));
  return plane;
}

LaserPlaneCalibrationResult CalibrateLaserPlane(const std::vector<sim::DigitsFrames>& views,
                                                const sim::CheckerboardTarget& target, const Intrinsics& K,
                                                const LaserPlaneCalibrationOptions& options) {
  target.Check();
  options.Check();
  K.Check();
  const cv::Mat cam = CameraMatrix(K), dist = DistCoeffs(K);
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector3d> view_normals;
  int used = 0;
  Image<uint8_t> laser, led;
  for (const auto& v : views) {
    SubtractAmbient(v.ambient, v.laser, v.led, laser, led);
    FF_CHECK(laser.width() == K.width && laser.height() == K.height, "laser calibration: view size ", laser.width(),
             "x", laser.height(), " differs from the intrinsics ", K.width, "x", K.height);
    std::vector<cv::Point2f> corners;
    if (!FindCorners(v.led, target, corners)) continue;
    cv::Mat rvec, tvec;
    if (!cv::solvePnP(BoardPoints(target), corners, cam, dist, rvec, tvec)) continue;
    cv::Mat Rm;
    cv::Rodrigues(rvec, Rm);
    Eigen::Matrix3d R;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) R(i, j) = Rm.at<double>(i, j);
    const Eigen::Vector3d t(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
    const Eigen::Vector3d n = R.col(2);
    // The line: per column, the brightness-weighted centroid row of the laser pixels.
    std::vector<Eigen::Vector3d> view_points;
    for (int x = 0; x < laser.width(); ++x) {
      double sw = 0, sy = 0;
      for (int y = 0; y < laser.height(); ++y) {
        const int vv = laser(x, y);
        if (vv < options.threshold_dn) continue;
        sw += vv;
        sy += static_cast<double>(vv) * y;
      }
      if (sw <= 0) continue;
      const Eigen::Vector2d u = UndistortPixel(K, Eigen::Vector2d(x, sy / sw));
      const Eigen::Vector3d ray((u.x() - K.cx) / K.fx, (u.y() - K.cy) / K.fy, 1.0);
      const double den = n.dot(ray);
      if (std::abs(den) < 1e-9) continue;
      const double s = n.dot(t) / den;
      if (s <= 0) continue;
      view_points.push_back(s * ray);
    }
    if (static_cast<int>(view_points.size()) < options.min_points_per_view) continue;
    points.insert(points.end(), view_points.begin(), view_points.end());
    view_normals.push_back(n);
    ++used;
  }
  FF_CHECK(used >= 3, "laser calibration: the laser line was found on the target in only ", used, " of ",
           views.size(), " views (need 3 non-coplanar intersections)");
  // Non-coplanar intersections: the lines must not all be parallel / colinear, i.e. the points
  // spread in two directions.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (const auto& p : points) C += (p - mean) * (p - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C / static_cast<double>(points.size()));
  FF_CHECK(std::sqrt(std::max(0.0, es.eigenvalues()(1))) >= options.min_spread_m,
           "laser calibration: the target intersections are (nearly) colinear; tilt the target between views");
  LaserPlaneCalibrationResult r;
  r.plane = FitPlane(points, &r.rms_m);
  r.views_used = used;
  r.points = static_cast<int>(points.size());
  return r;
}

std::vector<Rigid3d> CalibrationTargetPoses(const sim::CheckerboardTarget& target, int count,
                                            const Eigen::Vector3d& laser_origin, const Eigen::Vector3d& laser_dir) {
  target.Check();
  FF_CHECK(count >= 3, "calibration: need at least 3 target poses, got ", count);
  const Eigen::Vector3d board_center((target.cols - 2) * 0.5 * target.square_m,
                                     (target.rows - 2) * 0.5 * target.square_m, 0);
  std::vector<Rigid3d> poses;
  for (int i = 0; i < count; ++i) {
    const double frac = count > 1 ? static_cast<double>(i) / (count - 1) : 0.0;
    const double z = 0.13 + 0.07 * frac;
    const double rx = 25.0 * M_PI / 180.0 * std::sin(1.7 * i + 0.3);
    const double ry = 25.0 * M_PI / 180.0 * std::cos(2.3 * i);
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(rx, Eigen::Vector3d::UnitX()) *
                               Eigen::AngleAxisd(ry, Eigen::Vector3d::UnitY())).toRotationMatrix();
    // Centre the board where the laser crosses the optical axis' depth z, shifted sideways.
    const Eigen::Vector3d on_laser = laser_origin + laser_dir * ((z - laser_origin.z()) / std::max(laser_dir.z(), 0.2));
    const Eigen::Vector3d center(0.035 * std::sin(0.9 * i), on_laser.y() + 0.01 * std::cos(1.3 * i), z);
    poses.emplace_back(R, center - R * board_center);
  }
  return poses;
}

}  // namespace ff::digits
