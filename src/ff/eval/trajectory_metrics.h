// Trajectory accuracy: absolute trajectory error (ATE) and relative pose error (RPE), as in the
// TUM RGB-D benchmark (Sturm et al., IROS 2012), used to score KinectFusion tracking (ch. 2).
//
// Estimated poses are matched to ground truth by timestamp (GT interpolated, InterpolatePose
// with gap max_time_diff_s). ATE: the estimate is rigidly aligned to GT (Horn / Umeyama without
// scale, SVD with reflection guard) and the translational residuals |p_gt - T p_est| are
// reported in metres. RPE over a window delta: for each matched pose i the pose j with t_j
// closest to t_i + delta (skipped when t_j - t_i is more than 15 % off delta);
// E = (gt_i^-1 gt_j)^-1 (est_i^-1 est_j); |trans(E)| / (t_j - t_i) in m/s and
// angle(E) / (t_j - t_i) in deg/s. RPE needs no alignment.
#pragma once

#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "ff/core/rigid3.h"
#include "ff/io/json.h"
#include "ff/io/trajectory.h"

namespace ff {

struct TrajectoryEvalOptions {
  // Largest gap between an estimated timestamp and the GT samples used for it, seconds
  // (TUM's tools: 0.02).
  double max_time_diff_s = 0.02;
  // RPE window, seconds (TUM: 1 s, "drift per second").
  double rpe_delta_s = 1.0;
  // Fewest matched poses for a meaningful alignment (3 non-collinear points fix a rigid motion).
  int min_matches = 3;

  void Check() const;
};
FF_JSON_OPTIONS(TrajectoryEvalOptions, max_time_diff_s, rpe_delta_s, min_matches)

/// Estimated and GT poses at the same timestamps.
struct MatchedPoses {
  std::vector<double> timestamps;
  std::vector<Rigid3d> est_world_from_cam;
  std::vector<Rigid3d> gt_world_from_cam;
};

/// Each estimated pose with the GT interpolated at its timestamp; estimates without GT within
/// max_time_diff_s are dropped. `gt` need not be sorted.
MatchedPoses AssociatePoses(const Trajectory& est, const Trajectory& gt, double max_time_diff_s);

/// The rigid transform T minimising sum |dst_i - T src_i|^2 (Umeyama 1991 without scale).
/// Throws ff::Error for fewer than 3 points or mismatched sizes.
Rigid3d AlignRigid(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst);

struct TrajectoryReport {
  int num_estimated = 0;
  int num_groundtruth = 0;
  int num_matched = 0;
  Rigid3d gtworld_from_estworld;  // the ATE alignment
  // ATE after alignment, metres.
  double ate_rmse_m = 0, ate_mean_m = 0, ate_median_m = 0, ate_max_m = 0;
  // RPE over rpe_delta_s; pairs = 0 when the trajectory is shorter than the window (then the
  // values are NaN and serialise as null).
  double rpe_delta_s = 0;
  int rpe_pairs = 0;
  double rpe_trans_rmse_mps = 0, rpe_trans_mean_mps = 0;
  double rpe_rot_rmse_degps = 0, rpe_rot_mean_degps = 0;
};

/// Scores `est` against `gt`. Throws ff::Error when fewer than options.min_matches poses match.
TrajectoryReport EvaluateTrajectory(const Trajectory& est, const Trajectory& gt,
                                    const TrajectoryEvalOptions& options = {});

/// The report as JSON (metres, m/s, deg/s; values rounded to 1e-12, NaN as null).
nlohmann::json ToJson(const TrajectoryReport& report);

}  // namespace ff
