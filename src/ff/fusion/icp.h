// Step 2 of KinectFusion (thesis 5.2.3, Listing 2): camera tracking by frame-to-model
// point-to-plane ICP with projective data association, coarse to fine.
//
// For each measured vertex v (camera frame) and the current estimate T = world_from_cam, the
// point p = T v is projected into the model maps raycast from the previous pose; the model
// vertex q and normal n found there form a correspondence when |p - q| and the angle between the
// normals are under thresholds. The residual r = n . (p - q) is linearised for the left update
// T <- exp(xi) T with xi = (rho, phi): dr/dxi = [n^T, (p x n)^T]. The 6x6 normal equations are
// reduced in parallel and solved by Cholesky (LDLT).
#pragma once

#include <string>

#include <Eigen/Core>

#include "ff/core/rigid3.h"
#include "ff/fusion/depth_map.h"
#include "ff/fusion/options.h"
#include "ff/fusion/raycast.h"

namespace ff::fusion {

using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Vector6d = Eigen::Matrix<double, 6, 1>;

/// Normal equations of one ICP iteration.
struct IcpSystem {
  Matrix6d JtJ = Matrix6d::Zero();
  Vector6d Jtr = Vector6d::Zero();
  double residual_sq_sum = 0;  // sum of r^2 over inliers, m^2
  int inliers = 0;             // correspondences that passed both tests
  int valid = 0;               // measured vertices with a normal that project onto the model
};

/// Builds J^T J and J^T r over every pixel of (vertices, normals) (camera frame) for the pose
/// estimate `world_from_cam` against `model` (world frame, with its own intrinsics and pose).
IcpSystem BuildIcpSystem(ImageView<const Eigen::Vector3f> vertices,
                         ImageView<const Eigen::Vector3f> normals, const Rigid3d& world_from_cam,
                         const ModelMaps& model, float max_distance_m, float min_normal_cos);

/// Point-to-plane residual and its Jacobian for one correspondence (exposed for the Jacobian
/// test): r = n . (exp(xi) p - q) at xi = 0.
inline double PointToPlaneResidual(const Eigen::Vector3d& p, const Eigen::Vector3d& q,
                                   const Eigen::Vector3d& n) {
  return n.dot(p - q);
}
inline Vector6d PointToPlaneJacobian(const Eigen::Vector3d& p, const Eigen::Vector3d& n) {
  Vector6d J;
  J.head<3>() = n;
  J.tail<3>() = p.cross(n);
  return J;
}

enum class TrackingState { kTracked, kLost };
std::string ToString(TrackingState state);

struct TrackingResult {
  TrackingState state = TrackingState::kLost;
  Rigid3d world_from_cam;       // the accepted pose (the last good one when lost)
  Rigid3d icp_world_from_cam;   // what ICP converged to, accepted or not
  double residual_rms_m = 0;    // point-to-plane RMS over inliers at the finest level
  double inlier_ratio = 0;      // inliers / measured vertices with a model point, finest level
  double condition = 0;         // largest / smallest eigenvalue of J^T J
  int iterations = 0;           // ICP iterations run, all levels
  std::string reason;           // why the frame was declared lost ("" when tracked)
};

/// Runs ICP coarse to fine from `initial_world_from_cam` and judges the result against
/// `options` (inliers, conditioning, plausible motion relative to `previous_world_from_cam`).
TrackingResult TrackCamera(const DepthPyramid& frame, const ModelMaps& model,
                           const Rigid3d& initial_world_from_cam,
                           const Rigid3d& previous_world_from_cam, const TrackingOptions& options);

}  // namespace ff::fusion
