// Rigid3: a rigid-body transform (rotation + translation) on Eigen, named by its frames.
//
// Convention (COLMAP/Sophus): a pose is written `b_from_a` and maps points expressed in frame a
// to frame b: `x_in_b = b_from_a * x_in_a`. Compose so the frames cancel:
// `c_from_a = c_from_b * b_from_a`. Camera poses are `world_from_cam`.
//
// The Lie algebra se(3) uses the twist xi = (rho, phi) in R^6, translation part first:
//   exp(xi) = [ R = exp(phi^)   V(phi) rho ],  V = I + (1 - cos t)/t^2 phi^ + (t - sin t)/t^3 phi^2
// with t = |phi|. `Log` is its inverse for rotation angles below pi.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace ff {

template <typename Scalar>
class Rigid3 {
 public:
  using Vec3 = Eigen::Matrix<Scalar, 3, 1>;
  using Vec6 = Eigen::Matrix<Scalar, 6, 1>;
  using Mat3 = Eigen::Matrix<Scalar, 3, 3>;
  using Mat4 = Eigen::Matrix<Scalar, 4, 4>;
  using Quat = Eigen::Quaternion<Scalar>;

  /// Identity.
  Rigid3() : rotation_(Quat::Identity()), translation_(Vec3::Zero()) {}
  /// From a rotation (normalised here) and a translation.
  Rigid3(const Quat& rotation, const Vec3& translation)
      : rotation_(rotation.normalized()), translation_(translation) {}
  Rigid3(const Mat3& rotation, const Vec3& translation)
      : rotation_(Quat(rotation).normalized()), translation_(translation) {}

  static Rigid3 Identity() { return Rigid3(); }
  /// From a 4x4 homogeneous matrix; the rotation block is re-orthonormalised via quaternion.
  static Rigid3 FromMatrix(const Mat4& m) {
    return Rigid3(Mat3(m.template topLeftCorner<3, 3>()), Vec3(m.template topRightCorner<3, 1>()));
  }

  const Quat& rotation() const { return rotation_; }
  const Vec3& translation() const { return translation_; }
  Mat3 rotation_matrix() const { return rotation_.toRotationMatrix(); }
  Mat4 matrix() const {
    Mat4 m = Mat4::Identity();
    m.template topLeftCorner<3, 3>() = rotation_matrix();
    m.template topRightCorner<3, 1>() = translation_;
    return m;
  }

  Rigid3 inverse() const {
    const Quat q_inv = rotation_.conjugate();
    return Rigid3(q_inv, -(q_inv * translation_));
  }
  Rigid3 operator*(const Rigid3& other) const {
    return Rigid3(rotation_ * other.rotation_, rotation_ * other.translation_ + translation_);
  }
  Vec3 operator*(const Vec3& p) const { return rotation_ * p + translation_; }

  template <typename Other>
  Rigid3<Other> cast() const {
    return Rigid3<Other>(rotation_.template cast<Other>(), translation_.template cast<Other>());
  }

  /// exp: se(3) twist (rho, phi) -> SE(3).
  static Rigid3 Exp(const Vec6& xi) {
    const Vec3 rho = xi.template head<3>();
    const Vec3 phi = xi.template tail<3>();
    const Scalar theta2 = phi.squaredNorm();
    const Scalar theta = std::sqrt(theta2);
    const Mat3 W = Hat(phi);
    Mat3 V;
    Quat q;
    if (theta < Scalar(1e-8)) {
      V = Mat3::Identity() + Scalar(0.5) * W;
      q = Quat(Scalar(1), phi.x() / 2, phi.y() / 2, phi.z() / 2);
    } else {
      const Scalar a = (Scalar(1) - std::cos(theta)) / theta2;
      const Scalar b = (theta - std::sin(theta)) / (theta2 * theta);
      V = Mat3::Identity() + a * W + b * W * W;
      q = Quat(Eigen::AngleAxis<Scalar>(theta, phi / theta));
    }
    return Rigid3(q, V * rho);
  }

  /// log: SE(3) -> se(3) twist (rho, phi), rotation angle in [0, pi].
  Vec6 Log() const {
    Eigen::AngleAxis<Scalar> aa(rotation_);
    Scalar theta = aa.angle();
    Vec3 axis = aa.axis();
    if (theta > Scalar(M_PI)) {
      theta = Scalar(2 * M_PI) - theta;
      axis = -axis;
    }
    const Vec3 phi = axis * theta;
    const Mat3 W = Hat(phi);
    Mat3 V_inv;
    if (theta < Scalar(1e-8)) {
      V_inv = Mat3::Identity() - Scalar(0.5) * W;
    } else {
      const Scalar half = theta / 2;
      const Scalar c = (Scalar(1) - half * std::cos(half) / std::sin(half)) / (theta * theta);
      V_inv = Mat3::Identity() - Scalar(0.5) * W + c * W * W;
    }
    Vec6 xi;
    xi.template head<3>() = V_inv * translation_;
    xi.template tail<3>() = phi;
    return xi;
  }

  /// Rotation angle in radians, in [0, pi].
  Scalar angle() const {
    return Scalar(2) * std::atan2(rotation_.vec().norm(), std::abs(rotation_.w()));
  }

  /// Skew-symmetric matrix v^ with v^ x = v cross x.
  static Mat3 Hat(const Vec3& v) {
    Mat3 m;
    m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
    return m;
  }

  /// Interpolates between a (t = 0) and b (t = 1): slerp on rotation, lerp on translation.
  static Rigid3 Interpolate(const Rigid3& a, const Rigid3& b, Scalar t) {
    return Rigid3(a.rotation_.slerp(t, b.rotation_), (1 - t) * a.translation_ + t * b.translation_);
  }

 private:
  Quat rotation_;
  Vec3 translation_;
};

using Rigid3d = Rigid3<double>;
using Rigid3f = Rigid3<float>;

}  // namespace ff
