#include "ff/fusion/icp.h"

#include <cmath>
#include <algorithm>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff::fusion {

std::string ToString(TrackingState state) {
  return state == TrackingState::kTracked ? "tracked" : "lost";
}

namespace {

constexpr int kAccSize = 21 + 6 + 1 + 2;  // upper JtJ, Jtr, r^2, inliers, valid

}  // namespace

IcpSystem BuildIcpSystem(ImageView<const Eigen::Vector3f> vertices,
                         ImageView<const Eigen::Vector3f> normals, const Rigid3d& world_from_cam,
                         const ModelMaps& model, float max_distance_m, float min_normal_cos) {
  const Rigid3f T = world_from_cam.cast<float>();
  const Eigen::Matrix3f R = T.rotation_matrix();
  const Eigen::Vector3f t = T.translation();
  // Composite transform from the live camera into the model camera, for the projection.
  const Rigid3f model_from_cam = (model.world_from_cam.inverse() * world_from_cam).cast<float>();
  const Eigen::Matrix3f Rm = model_from_cam.rotation_matrix();
  const Eigen::Vector3f tm = model_from_cam.translation();
  const Intrinsics& K = model.intrinsics;
  const float fx = static_cast<float>(K.fx), fy = static_cast<float>(K.fy);
  const float cx = static_cast<float>(K.cx), cy = static_cast<float>(K.cy);
  const int mw = K.width, mh = K.height;
  const float max_d2 = max_distance_m * max_distance_m;
  const int h = vertices.height(), w = vertices.width();

  // Per-thread partial sums on the stack (this runs every ICP iteration: no allocation).
  constexpr int kMaxThreads = 64;
  const int threads = std::min(NumThreads(), kMaxThreads);
  double partial[kMaxThreads * kAccSize];
  std::fill_n(partial, threads * kAccSize, 0.0);
#pragma omp parallel num_threads(threads)
  {
    double* acc = partial + static_cast<std::size_t>(ThreadIndex()) * kAccSize;
#pragma omp for schedule(static)
    for (int y = 0; y < h; ++y) {
      // Row sums in float (at most a few hundred terms), folded into double per row.
      float a[kAccSize] = {};
      const Eigen::Vector3f* vr = vertices.row(y);
      const Eigen::Vector3f* nr = normals.row(y);
      for (int x = 0; x < w; ++x) {
        const Eigen::Vector3f& v = vr[x];
        const Eigen::Vector3f& nc = nr[x];
        if (v.z() <= 0 || nc.isZero()) continue;
        const Eigen::Vector3f pm = Rm * v + tm;  // in the model camera
        if (pm.z() <= 0) continue;
        const int u = static_cast<int>(fx * pm.x() / pm.z() + cx + 0.5f);
        const int vv = static_cast<int>(fy * pm.y() / pm.z() + cy + 0.5f);
        if (u < 0 || vv < 0 || u >= mw || vv >= mh) continue;
        const float md = model.depth(u, vv);
        if (md <= 0) continue;
        // A measurement with a model point behind its pixel: the candidates the inlier ratio
        // counts (parts of the view outside the volume have no model and do not count).
        a[29] += 1;
        const Eigen::Vector3f& q = model.vertices(u, vv);
        const Eigen::Vector3f& n = model.normals(u, vv);
        const Eigen::Vector3f p = R * v + t;
        const Eigen::Vector3f diff = p - q;
        if (diff.squaredNorm() > max_d2) continue;
        if ((R * nc).dot(n) < min_normal_cos) continue;
        const float r = n.dot(diff);
        const Eigen::Vector3f c = p.cross(n);
        const float J[6] = {n.x(), n.y(), n.z(), c.x(), c.y(), c.z()};
        int idx = 0;
        for (int i = 0; i < 6; ++i)
          for (int j = i; j < 6; ++j) a[idx++] += J[i] * J[j];
        for (int i = 0; i < 6; ++i) a[21 + i] += J[i] * r;
        a[27] += r * r;
        a[28] += 1;
      }
      for (int i = 0; i < kAccSize; ++i) acc[i] += a[i];
    }
  }
  IcpSystem sys;
  double total[kAccSize] = {};
  for (int th = 0; th < threads; ++th)
    for (int i = 0; i < kAccSize; ++i) total[i] += partial[static_cast<std::size_t>(th) * kAccSize + i];
  int idx = 0;
  for (int i = 0; i < 6; ++i)
    for (int j = i; j < 6; ++j) {
      sys.JtJ(i, j) = total[idx];
      sys.JtJ(j, i) = total[idx];
      ++idx;
    }
  for (int i = 0; i < 6; ++i) sys.Jtr[i] = total[21 + i];
  sys.residual_sq_sum = total[27];
  sys.inliers = static_cast<int>(total[28]);
  sys.valid = static_cast<int>(total[29]);
  return sys;
}

TrackingResult TrackCamera(const DepthPyramid& frame, const ModelMaps& model,
                           const Rigid3d& initial_world_from_cam,
                           const Rigid3d& previous_world_from_cam, const TrackingOptions& options) {
  TrackingResult result;
  result.world_from_cam = previous_world_from_cam;
  Rigid3d T = initial_world_from_cam;
  const float min_cos = std::cos(options.max_normal_angle_deg * static_cast<float>(M_PI) / 180.0f);
  const int levels = static_cast<int>(options.iterations.size());
  IcpSystem last;
  bool solved_any = false;
  bool ran_finest = false;  // `last` was built at the finest level
  for (int li = levels - 1; li >= 0; --li) {
    const int level = options.base_level + li;
    if (level >= frame.num_levels || frame.vertices[level].empty()) continue;
    for (int it = 0; it < options.iterations[li]; ++it) {
      last = BuildIcpSystem(frame.vertices[level], frame.normals[level], T, model,
                            options.max_distance_m, min_cos);
      ++result.iterations;
      ran_finest = li == 0;
      if (last.inliers < 6) break;
      const Vector6d xi = last.JtJ.ldlt().solve(-last.Jtr);
      if (!xi.allFinite()) break;
      solved_any = true;
      T = Rigid3d::Exp(xi) * T;
      if (xi.head<3>().norm() < options.convergence_translation_m &&
          xi.tail<3>().norm() * 180.0 / M_PI < options.convergence_rotation_deg)
        break;
    }
  }
  // Judge the result by the finest level's last system (built at the pose before its final,
  // converged update); when the finest level ran no iteration, build it at the final pose.
  if (!ran_finest) {
    last = BuildIcpSystem(frame.vertices[options.base_level], frame.normals[options.base_level],
                          T, model, options.max_distance_m, min_cos);
  }
  result.icp_world_from_cam = T;
  result.inlier_ratio = last.valid > 0 ? static_cast<double>(last.inliers) / last.valid : 0.0;
  result.residual_rms_m = last.inliers > 0 ? std::sqrt(last.residual_sq_sum / last.inliers) : 0.0;
  Eigen::SelfAdjointEigenSolver<Matrix6d> eig(last.JtJ, Eigen::EigenvaluesOnly);
  const double lmin = eig.eigenvalues()[0], lmax = eig.eigenvalues()[5];
  result.condition = lmin > 0 ? lmax / lmin : std::numeric_limits<double>::infinity();

  const Rigid3d delta = previous_world_from_cam.inverse() * T;
  const double jump_t = delta.translation().norm();
  const double jump_r = delta.angle() * 180.0 / M_PI;
  if (!solved_any || last.inliers < 6) {
    result.reason = "too few correspondences";
  } else if (result.inlier_ratio < options.min_inlier_ratio) {
    result.reason = "inlier ratio " + std::to_string(result.inlier_ratio) + " below " +
                    std::to_string(options.min_inlier_ratio);
  } else if (!(result.condition <= options.max_condition)) {
    result.reason = "ill-conditioned (condition " + std::to_string(result.condition) + ")";
  } else if (jump_t > options.max_translation_m || jump_r > options.max_rotation_deg) {
    result.reason = "implausible jump (" + std::to_string(jump_t) + " m, " +
                    std::to_string(jump_r) + " deg)";
  } else if (!T.translation().allFinite()) {
    result.reason = "non-finite pose";
  }
  if (result.reason.empty()) {
    result.state = TrackingState::kTracked;
    result.world_from_cam = T;
  }
  return result;
}

}  // namespace ff::fusion
