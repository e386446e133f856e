#include "ff/io/trajectory.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"

namespace ff {

Trajectory ReadTumTrajectory(const std::string& path) {
  Trajectory out;
  ForEachDataLine(path, [&](int line_no, const std::string& line) {
    std::istringstream ls(line);
    double v[8];
    for (double& x : v) {
      if (!(ls >> x)) Fail(path, ":", line_no, ": expected 'timestamp tx ty tz qx qy qz qw', got '", line, "'");
      if (!std::isfinite(x)) Fail(path, ":", line_no, ": non-finite number");
    }
    std::string extra;
    if (ls >> extra) Fail(path, ":", line_no, ": unexpected extra column '", extra, "'");
    const Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);  // Eigen order w, x, y, z
    if (q.norm() < 1e-6) Fail(path, ":", line_no, ": zero quaternion");
    out.push_back({v[0], Rigid3d(q, Eigen::Vector3d(v[1], v[2], v[3]))});
  });
  if (out.empty()) Fail(path, ": no poses (empty trajectory file)");
  return out;
}

void WriteTumTrajectory(const std::string& path, const Trajectory& trajectory) {
  WriteFileAtomic(path, [&](std::ostream& os) {
    os << "# timestamp tx ty tz qx qy qz qw (world_from_cam, metres), written by Freeform\n";
    char buf[256];
    for (const TimedPose& p : trajectory) {
      const auto& t = p.world_from_cam.translation();
      const auto& q = p.world_from_cam.rotation();
      std::snprintf(buf, sizeof(buf), "%.6f %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n", p.timestamp,
                    t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w());
      os << buf;
    }
  });
}

void SortByTime(Trajectory& trajectory) {
  std::stable_sort(trajectory.begin(), trajectory.end(),
                   [](const TimedPose& a, const TimedPose& b) { return a.timestamp < b.timestamp; });
}

std::optional<Rigid3d> InterpolatePose(const Trajectory& sorted, double t, double max_gap_s) {
  if (sorted.empty()) return std::nullopt;
  constexpr double kSame = 1e-6;  // 1 us: timestamps printed with 6 decimals
  const auto it = std::lower_bound(sorted.begin(), sorted.end(), t,
                                   [](const TimedPose& p, double x) { return p.timestamp < x; });
  const TimedPose* after = it != sorted.end() ? &*it : nullptr;
  const TimedPose* before = it != sorted.begin() ? &*(it - 1) : nullptr;
  if (after != nullptr && after->timestamp - t <= kSame) return after->world_from_cam;
  if (before != nullptr && t - before->timestamp <= kSame) return before->world_from_cam;
  if (before != nullptr && after != nullptr && after->timestamp - before->timestamp <= max_gap_s) {
    const double s = (t - before->timestamp) / (after->timestamp - before->timestamp);
    return Rigid3d::Interpolate(before->world_from_cam, after->world_from_cam, s);
  }
  const TimedPose* nearest = nullptr;
  double best = max_gap_s;
  if (before != nullptr && t - before->timestamp <= best) {
    nearest = before;
    best = t - before->timestamp;
  }
  if (after != nullptr && after->timestamp - t <= best) nearest = after;
  if (nearest == nullptr) return std::nullopt;
  return nearest->world_from_cam;
}

}  // namespace ff
