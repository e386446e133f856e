// TUM RGB-D benchmark sequences: list files, timestamp association, ground truth per frame.
//
// A sequence folder holds `depth.txt` (`timestamp depth/<t>.png` per line), optionally
// `rgb.txt` and `groundtruth.txt` (TUM trajectory, world_from_cam). Lines starting with '#' and
// blank lines are skipped but not required (some copies strip the official 3-line headers).
// Depth PNGs are 16-bit, value / depth_factor = metres (5000 for TUM), 0 = no measurement.
// Colour is associated to each depth frame by nearest timestamp (TUM's tools: at most 20 ms);
// ground truth is interpolated to the depth timestamp (see InterpolatePose).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "ff/core/rigid3.h"
#include "ff/io/json.h"
#include "ff/io/trajectory.h"

namespace ff {

/// One line of a TUM list file.
struct TumListEntry {
  double timestamp = 0;  // seconds
  std::string path;      // as written in the list, relative to the sequence folder
};

/// Reads a list file (`timestamp path [more...]`; extra columns ignored). Throws ff::Error
/// naming the file and line on a malformed line, and naming the file when it holds no entries.
/// Entries are returned sorted by timestamp.
std::vector<TumListEntry> ReadTumList(const std::string& path);

/// For each `from` timestamp, the index of its associated `to` timestamp, or -1. As TUM's
/// associate.py: pairs within max_diff_s are accepted greedily by increasing time difference,
/// each `to` entry used at most once (so two depth frames never share one colour image).
/// `to` sorted ascending.
std::vector<int> AssociateByTimestamp(const std::vector<double>& from,
                                      const std::vector<double>& to, double max_diff_s);

struct TumSequenceOptions {
  // Depth PNG counts per metre (TUM: 5000, i.e. 0.2 mm per count).
  double depth_factor = 5000;
  // Largest depth-to-colour timestamp difference accepted as one frame, seconds (TUM: 0.02).
  double max_association_s = 0.02;
  // Largest ground-truth sample gap bridged by interpolation, seconds (mocap runs at 100 Hz,
  // so 0.02 tolerates one dropped sample). See InterpolatePose.
  double max_gt_gap_s = 0.02;
  // Associate and load colour images (rgb.txt); off = depth only.
  bool load_color = true;

  void Check() const;
};
FF_JSON_OPTIONS(TumSequenceOptions, depth_factor, max_association_s, max_gt_gap_s, load_color)

/// A TUM sequence's index: what is where, no pixels loaded.
struct TumSequence {
  std::string dir;                     // the sequence folder
  TumSequenceOptions options;
  std::vector<TumListEntry> depth;     // depth frames, sorted by time
  std::vector<TumListEntry> rgb;       // colour list (empty when absent or load_color off)
  std::vector<int> rgb_index;          // per depth frame: index into `rgb`, or -1
  Trajectory groundtruth;              // raw groundtruth.txt (empty when absent)
  std::vector<std::optional<Rigid3d>> gt_world_from_cam;  // per depth frame

  std::string DepthPath(std::size_t i) const;  // absolute path of depth frame i
  std::string ColorPath(std::size_t i) const;  // "" when frame i has no associated colour
};

/// Indexes a sequence folder. Throws ff::Error naming the folder or file when the folder or
/// depth.txt is missing, or a list / ground-truth file is malformed.
TumSequence LoadTumSequence(const std::string& dir, const TumSequenceOptions& options = {});

}  // namespace ff
