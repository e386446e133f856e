#include "ff/io/tum.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"

namespace ff {

namespace fs = std::filesystem;

void TumSequenceOptions::Check() const {
  FF_CHECK(std::isfinite(depth_factor) && depth_factor > 0,
           "depth_factor must be positive (counts per metre), got ", depth_factor);
  FF_CHECK(std::isfinite(max_association_s) && max_association_s >= 0,
           "max_association_s must be >= 0 seconds, got ", max_association_s);
  FF_CHECK(std::isfinite(max_gt_gap_s) && max_gt_gap_s >= 0,
           "max_gt_gap_s must be >= 0 seconds, got ", max_gt_gap_s);
}

std::vector<TumListEntry> ReadTumList(const std::string& path) {
  std::vector<TumListEntry> out;
  ForEachDataLine(path, [&](int line_no, const std::string& line) {
    std::istringstream ls(line);
    TumListEntry e;
    if (!(ls >> e.timestamp >> e.path) || !std::isfinite(e.timestamp))
      Fail(path, ":", line_no, ": expected 'timestamp path', got '", line, "'");
    if (!e.path.empty() && e.path.back() == '\r') e.path.pop_back();
    out.push_back(std::move(e));
  });
  if (out.empty()) Fail(path, ": empty list file (no 'timestamp path' lines)");
  std::stable_sort(out.begin(), out.end(),
                   [](const TumListEntry& a, const TumListEntry& b) { return a.timestamp < b.timestamp; });
  return out;
}

std::vector<int> AssociateByTimestamp(const std::vector<double>& from, const std::vector<double>& to,
                                      double max_diff_s) {
  // TUM's associate.py: all pairs within max_diff_s, accepted greedily from the smallest time
  // difference, each timestamp used at most once.
  struct Candidate {
    double diff;
    int i, j;
  };
  std::vector<Candidate> candidates;
  for (std::size_t i = 0; i < from.size(); ++i) {
    auto it = std::lower_bound(to.begin(), to.end(), from[i] - max_diff_s);
    for (; it != to.end() && *it <= from[i] + max_diff_s; ++it)
      candidates.push_back({std::abs(*it - from[i]), static_cast<int>(i), static_cast<int>(it - to.begin())});
  }
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const Candidate& a, const Candidate& b) { return a.diff < b.diff; });
  std::vector<int> out(from.size(), -1);
  std::vector<char> used(to.size(), 0);
  for (const Candidate& c : candidates) {
    if (out[static_cast<std::size_t>(c.i)] >= 0 || used[static_cast<std::size_t>(c.j)]) continue;
    out[static_cast<std::size_t>(c.i)] = c.j;
    used[static_cast<std::size_t>(c.j)] = 1;
  }
  return out;
}

std::string TumSequence::DepthPath(std::size_t i) const {
  return (fs::path(dir) / depth.at(i).path).string();
}

std::string TumSequence::ColorPath(std::size_t i) const {
  const int k = rgb_index.empty() ? -1 : rgb_index.at(i);
  return k < 0 ? std::string() : (fs::path(dir) / rgb[static_cast<std::size_t>(k)].path).string();
}

TumSequence LoadTumSequence(const std::string& dir, const TumSequenceOptions& options) {
  options.Check();
  std::error_code ec;
  if (!fs::exists(dir, ec)) Fail(dir, ": no such directory");
  if (!fs::is_directory(dir, ec)) Fail(dir, ": not a directory (expected a TUM sequence folder)");
  TumSequence seq;
  seq.dir = dir;
  seq.options = options;
  const fs::path root(dir);
  const std::string depth_list = (root / "depth.txt").string();
  if (!fs::exists(depth_list, ec))
    Fail(dir, ": not a TUM sequence folder (no depth.txt)");
  seq.depth = ReadTumList(depth_list);

  std::vector<double> depth_t(seq.depth.size());
  for (std::size_t i = 0; i < seq.depth.size(); ++i) depth_t[i] = seq.depth[i].timestamp;

  const std::string rgb_list = (root / "rgb.txt").string();
  if (options.load_color && fs::exists(rgb_list, ec)) {
    seq.rgb = ReadTumList(rgb_list);
    std::vector<double> rgb_t(seq.rgb.size());
    for (std::size_t i = 0; i < seq.rgb.size(); ++i) rgb_t[i] = seq.rgb[i].timestamp;
    seq.rgb_index = AssociateByTimestamp(depth_t, rgb_t, options.max_association_s);
  } else {
    seq.rgb_index.assign(seq.depth.size(), -1);
  }

  seq.gt_world_from_cam.assign(seq.depth.size(), std::nullopt);
  const std::string gt = (root / "groundtruth.txt").string();
  if (fs::exists(gt, ec)) {
    seq.groundtruth = ReadTumTrajectory(gt);
    Trajectory sorted = seq.groundtruth;
    SortByTime(sorted);
    for (std::size_t i = 0; i < depth_t.size(); ++i)
      seq.gt_world_from_cam[i] = InterpolatePose(sorted, depth_t[i], options.max_gt_gap_s);
  }
  return seq;
}

}  // namespace ff
