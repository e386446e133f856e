// TouchTracker: turns per-frame touch candidates into touches with stable ids and
// down / move / up states (thesis Listing 5, last step: "track fingertip candidates over time").
//
// Each frame's candidates are matched to the live tracks greedily by 3-D distance (closest pairs
// first, within `match_distance_m`). A new candidate opens a pending track that becomes a touch
// (kDown) once it has been seen `frames_to_confirm` frames in a row, which rejects one-frame
// noise blobs; a touch that finds no candidate for `frames_to_release` frames ends with kUp at
// its last position. Ids count up from 1 and are never reused.
#pragma once

#include <tuple>
#include <vector>

#include <Eigen/Core>

#include "ff/input/events.h"

namespace ff::input {

/// One contact found in one frame (before tracking).
struct TouchCandidate {
  Eigen::Vector3f position = Eigen::Vector3f::Zero();  // metres, world frame
  Eigen::Vector3f normal = Eigen::Vector3f::UnitZ();
  Eigen::Vector2f pixel = Eigen::Vector2f::Zero();
  float height_m = 0;
  float pressure = 0;
  int area_px = 0;
};

struct TouchTrackerOptions {
  float match_distance_m = 0.04f;  // max motion of a contact between frames (1.2 m/s at 30 Hz)
  int frames_to_confirm = 2;       // consecutive frames before kDown (rejects one-frame noise)
  int frames_to_release = 2;       // missing frames before kUp (bridges one dropped frame)
  float smoothing = 0.0f;          // exponential smoothing of positions in [0, 1): 0 = raw
  void Check() const;
};

class TouchTracker {
 public:
  explicit TouchTracker(const TouchTrackerOptions& options = TouchTrackerOptions());

  /// Feeds one frame's candidates; returns the events of this frame (kDown / kMove for every
  /// active touch, kUp for the ones that ended). The returned vector is reused between calls.
  const std::vector<TouchPoint>& Update(const std::vector<TouchCandidate>& candidates,
                                        double timestamp);
  /// Ends every touch (kUp events returned) and forgets pending tracks.
  const std::vector<TouchPoint>& Flush(double timestamp);
  /// Touches currently down.
  int active() const;
  void Reset();

 private:
  struct Track {
    TouchPoint last;   // last state reported / candidate seen
    int seen = 0;      // consecutive frames with a candidate
    int missing = 0;   // consecutive frames without
    bool confirmed = false;
  };
  TouchTrackerOptions options_;
  std::vector<Track> tracks_;
  std::vector<TouchPoint> events_;
  std::vector<int> match_;  // per track: candidate index or -1
  std::vector<char> used_;
  std::vector<std::tuple<float, int, int>> pairs_;  // Update()'s scratch
  std::vector<Track> kept_;
  int next_id_ = 1;
};

}  // namespace ff::input
