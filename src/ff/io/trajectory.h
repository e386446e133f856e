// Timed camera trajectories in the TUM RGB-D format, and pose interpolation.
//
// File format: one pose per line, `timestamp tx ty tz qx qy qz qw` (seconds, metres, Hamilton
// quaternion with w last), pose = world_from_cam. Lines starting with '#' and blank lines are
// ignored.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "ff/core/rigid3.h"

namespace ff {

struct TimedPose {
  double timestamp = 0;  // seconds
  Rigid3d world_from_cam;
};
using Trajectory = std::vector<TimedPose>;

/// Reads a TUM trajectory. Throws ff::Error naming the file and line on malformed lines,
/// non-finite numbers or a zero quaternion; an empty trajectory is an error too.
Trajectory ReadTumTrajectory(const std::string& path);

/// Writes a TUM trajectory (timestamps with 6 decimals, positions and quaternions with 9
/// significant digits after the point). Atomic.
void WriteTumTrajectory(const std::string& path, const Trajectory& trajectory);

/// Sorts by timestamp (stable).
void SortByTime(Trajectory& trajectory);

/// The pose at time t from a trajectory sorted by time:
///  * a sample exactly at t (within 1 us) -> that pose;
///  * samples a <= t <= b bracket t and b.t - a.t <= max_gap_s -> slerp/lerp between them;
///  * otherwise the nearest sample when |t_nearest - t| <= max_gap_s (ends of the trajectory,
///    or t just next to a hole in the data);
///  * otherwise nullopt.
std::optional<Rigid3d> InterpolatePose(const Trajectory& sorted, double t, double max_gap_s);

}  // namespace ff
