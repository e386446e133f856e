#include "ff/eval/trajectory_metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include <Eigen/SVD>

#include "ff/core/error.h"

namespace ff {

namespace {
constexpr double kRpeWindowTolerance = 0.15;  // fraction of rpe_delta_s a pair may be off
}  // namespace

void TrajectoryEvalOptions::Check() const {
  FF_CHECK(std::isfinite(max_time_diff_s) && max_time_diff_s >= 0,
           "max_time_diff_s must be >= 0 seconds, got ", max_time_diff_s);
  FF_CHECK(std::isfinite(rpe_delta_s) && rpe_delta_s > 0,
           "rpe_delta_s must be > 0 seconds, got ", rpe_delta_s);
  FF_CHECK(min_matches >= 3, "min_matches must be >= 3, got ", min_matches);
}

MatchedPoses AssociatePoses(const Trajectory& est, const Trajectory& gt, double max_time_diff_s) {
  Trajectory gt_sorted = gt;
  SortByTime(gt_sorted);
  Trajectory est_sorted = est;
  SortByTime(est_sorted);
  MatchedPoses m;
  for (const TimedPose& e : est_sorted) {
    const std::optional<Rigid3d> g = InterpolatePose(gt_sorted, e.timestamp, max_time_diff_s);
    if (!g) continue;
    m.timestamps.push_back(e.timestamp);
    m.est_world_from_cam.push_back(e.world_from_cam);
    m.gt_world_from_cam.push_back(*g);
  }
  return m;
}

Rigid3d AlignRigid(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst) {
  FF_CHECK(src.size() == dst.size(), "AlignRigid: ", src.size(), " source vs ", dst.size(), " target points");
  FF_CHECK(src.size() >= 3, "AlignRigid: need at least 3 points, got ", src.size());
  const double n = static_cast<double>(src.size());
  Eigen::Vector3d mu_s = Eigen::Vector3d::Zero(), mu_d = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < src.size(); ++i) {
    mu_s += src[i];
    mu_d += dst[i];
  }
  mu_s /= n;
  mu_d /= n;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();  // sum (d - mu_d)(s - mu_s)^T
  for (std::size_t i = 0; i < src.size(); ++i) cov += (dst[i] - mu_d) * (src[i] - mu_s).transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d s = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) s(2, 2) = -1;  // no reflection
  const Eigen::Matrix3d r = svd.matrixU() * s * svd.matrixV().transpose();
  return Rigid3d(r, mu_d - r * mu_s);
}

TrajectoryReport EvaluateTrajectory(const Trajectory& est, const Trajectory& gt,
                                    const TrajectoryEvalOptions& options) {
  options.Check();
  TrajectoryReport r;
  r.num_estimated = static_cast<int>(est.size());
  r.num_groundtruth = static_cast<int>(gt.size());
  r.rpe_delta_s = options.rpe_delta_s;
  const MatchedPoses m = AssociatePoses(est, gt, options.max_time_diff_s);
  r.num_matched = static_cast<int>(m.timestamps.size());
  if (r.num_matched < options.min_matches) {
    Fail("only ", r.num_matched, " of ", est.size(), " estimated poses have ground truth within ",
         options.max_time_diff_s, " s (need ", options.min_matches,
         "); do the trajectories share a clock?");
  }

  // ATE (Sturm et al. 2012, Eq. 1-2): align positions, then residual norms.
  std::vector<Eigen::Vector3d> p_est, p_gt;
  for (int i = 0; i < r.num_matched; ++i) {
    p_est.push_back(m.est_world_from_cam[static_cast<std::size_t>(i)].translation());
    p_gt.push_back(m.gt_world_from_cam[static_cast<std::size_t>(i)].translation());
  }
  r.gtworld_from_estworld = AlignRigid(p_est, p_gt);
  std::vector<double> err(p_est.size());
  double sq = 0;
  for (std::size_t i = 0; i < p_est.size(); ++i) {
    err[i] = (p_gt[i] - r.gtworld_from_estworld * p_est[i]).norm();
    sq += err[i] * err[i];
  }
  r.ate_rmse_m = std::sqrt(sq / err.size());
  r.ate_mean_m = std::accumulate(err.begin(), err.end(), 0.0) / err.size();
  r.ate_max_m = *std::max_element(err.begin(), err.end());
  std::vector<double> sorted = err;
  std::sort(sorted.begin(), sorted.end());
  const std::size_t h = sorted.size() / 2;
  r.ate_median_m = sorted.size() % 2 == 1 ? sorted[h] : 0.5 * (sorted[h - 1] + sorted[h]);

  // RPE (Eq. 3-4) over a time window: pairs (i, j) with t_j closest to t_i + delta, kept when
  // t_j - t_i is within 15 % of delta (so a trajectory shorter than the window, or a pose whose
  // partner would fall into a gap or past the end, yields no pair).
  const double delta = options.rpe_delta_s;
  double sq_t = 0, sum_t = 0, sq_r = 0, sum_r = 0;
  int pairs = 0;
  for (std::size_t i = 0; i < m.timestamps.size(); ++i) {
    const double target = m.timestamps[i] + delta;
    auto it = std::lower_bound(m.timestamps.begin(), m.timestamps.end(), target);
    std::size_t j = static_cast<std::size_t>(it - m.timestamps.begin());
    if (j == m.timestamps.size() || (j > 0 && target - m.timestamps[j - 1] < m.timestamps[j] - target)) --j;
    const double dt = m.timestamps[j] - m.timestamps[i];
    if (j <= i || dt <= 0 || std::abs(dt - delta) > kRpeWindowTolerance * delta) continue;
    const Rigid3d gt_rel = m.gt_world_from_cam[i].inverse() * m.gt_world_from_cam[j];
    const Rigid3d est_rel = m.est_world_from_cam[i].inverse() * m.est_world_from_cam[j];
    const Rigid3d e = gt_rel.inverse() * est_rel;
    const double et = e.translation().norm() / dt;
    const double er = e.angle() * 180.0 / M_PI / dt;
    sq_t += et * et;
    sum_t += et;
    sq_r += er * er;
    sum_r += er;
    ++pairs;
  }
  r.rpe_pairs = pairs;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  r.rpe_trans_rmse_mps = pairs > 0 ? std::sqrt(sq_t / pairs) : nan;
  r.rpe_trans_mean_mps = pairs > 0 ? sum_t / pairs : nan;
  r.rpe_rot_rmse_degps = pairs > 0 ? std::sqrt(sq_r / pairs) : nan;
  r.rpe_rot_mean_degps = pairs > 0 ? sum_r / pairs : nan;
  return r;
}

namespace {

// Report values rounded to 1e-12 (picometres, pico-degrees): far below any sensor's precision,
// and an exact trajectory reports 0 instead of 3e-16. NaN (no RPE pairs) becomes null.
nlohmann::json Num(double v) {
  return std::isfinite(v) ? nlohmann::json(std::round(v * 1e12) / 1e12) : nlohmann::json(nullptr);
}

}  // namespace

nlohmann::json ToJson(const TrajectoryReport& r) {
  nlohmann::json j;
  j["poses_estimated"] = r.num_estimated;
  j["poses_groundtruth"] = r.num_groundtruth;
  j["poses_matched"] = r.num_matched;
  j["ate_m"] = {{"rmse", Num(r.ate_rmse_m)},
                {"mean", Num(r.ate_mean_m)},
                {"median", Num(r.ate_median_m)},
                {"max", Num(r.ate_max_m)}};
  j["rpe"] = {{"delta_s", r.rpe_delta_s},
              {"pairs", r.rpe_pairs},
              {"trans_rmse_mps", Num(r.rpe_trans_rmse_mps)},
              {"trans_mean_mps", Num(r.rpe_trans_mean_mps)},
              {"rot_rmse_degps", Num(r.rpe_rot_rmse_degps)},
              {"rot_mean_degps", Num(r.rpe_rot_mean_degps)}};
  const auto& t = r.gtworld_from_estworld.translation();
  const auto& q = r.gtworld_from_estworld.rotation();
  j["alignment_gtworld_from_estworld"] = {{"t", {Num(t.x()), Num(t.y()), Num(t.z())}},
                                          {"q_xyzw", {Num(q.x()), Num(q.y()), Num(q.z()), Num(q.w())}}};
  return j;
}

}  // namespace ff
