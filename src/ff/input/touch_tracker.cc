#include "ff/input/touch_tracker.h"

#include <algorithm>
#include <tuple>

#include "ff/core/error.h"

namespace ff::input {

void TouchTrackerOptions::Check() const {
  FF_CHECK(match_distance_m > 0, "touch tracker: match_distance_m must be positive (got ",
           match_distance_m, ")");
  FF_CHECK(frames_to_confirm >= 1, "touch tracker: frames_to_confirm must be >= 1");
  FF_CHECK(frames_to_release >= 1, "touch tracker: frames_to_release must be >= 1");
  FF_CHECK(smoothing >= 0 && smoothing < 1, "touch tracker: smoothing must lie in [0, 1)");
}

TouchTracker::TouchTracker(const TouchTrackerOptions& options) : options_(options) {
  options_.Check();
}

void TouchTracker::Reset() {
  tracks_.clear();
  events_.clear();
}

int TouchTracker::active() const {
  return static_cast<int>(std::count_if(tracks_.begin(), tracks_.end(),
                                        [](const Track& t) { return t.confirmed; }));
}

const std::vector<TouchPoint>& TouchTracker::Update(const std::vector<TouchCandidate>& candidates,
                                                    double timestamp) {
  events_.clear();
  // 1. Greedy association, closest pairs first.
  std::vector<std::tuple<float, int, int>>& pairs = pairs_;  // members: no allocation per frame
  pairs.clear();
  const float gate2 = options_.match_distance_m * options_.match_distance_m;
  for (int t = 0; t < static_cast<int>(tracks_.size()); ++t)
    for (int c = 0; c < static_cast<int>(candidates.size()); ++c) {
      const float d2 = (tracks_[t].last.position - candidates[c].position).squaredNorm();
      if (d2 <= gate2) pairs.emplace_back(d2, t, c);
    }
  std::sort(pairs.begin(), pairs.end());
  match_.assign(tracks_.size(), -1);
  used_.assign(candidates.size(), 0);
  for (const auto& [d2, t, c] : pairs) {
    if (match_[t] >= 0 || used_[c]) continue;
    match_[t] = c;
    used_[c] = 1;
  }
  // 2. Update matched tracks, age unmatched ones.
  const float a = options_.smoothing;
  std::vector<Track>& kept = kept_;
  kept.clear();
  kept.reserve(tracks_.size() + candidates.size());
  for (std::size_t t = 0; t < tracks_.size(); ++t) {
    Track& tr = tracks_[t];
    if (match_[t] >= 0) {
      const TouchCandidate& c = candidates[match_[t]];
      TouchPoint& p = tr.last;
      p.position = tr.seen > 0 ? (a * p.position + (1 - a) * c.position).eval() : c.position;
      p.normal = c.normal;
      p.pixel = c.pixel;
      p.height_m = c.height_m;
      p.pressure = c.pressure;
      p.area_px = c.area_px;
      p.timestamp = timestamp;
      ++tr.seen;
      tr.missing = 0;
      if (!tr.confirmed && tr.seen >= options_.frames_to_confirm) {
        tr.confirmed = true;
        p.id = next_id_++;
        p.state = TouchState::kDown;
        events_.push_back(p);
      } else if (tr.confirmed) {
        p.state = TouchState::kMove;
        events_.push_back(p);
      }
      kept.push_back(tr);
    } else {
      ++tr.missing;
      tr.seen = 0;
      if (!tr.confirmed) continue;  // a pending track that broke off: noise, forget it
      if (tr.missing >= options_.frames_to_release) {
        tr.last.state = TouchState::kUp;
        tr.last.timestamp = timestamp;
        events_.push_back(tr.last);
        continue;
      }
      tr.seen = 1;  // keep confirmed touches alive through a dropped frame
      kept.push_back(tr);
    }
  }
  // 3. New pending tracks from unmatched candidates.
  for (std::size_t c = 0; c < candidates.size(); ++c) {
    if (used_[c]) continue;
    Track tr;
    tr.last.position = candidates[c].position;
    tr.last.normal = candidates[c].normal;
    tr.last.pixel = candidates[c].pixel;
    tr.last.height_m = candidates[c].height_m;
    tr.last.pressure = candidates[c].pressure;
    tr.last.area_px = candidates[c].area_px;
    tr.last.timestamp = timestamp;
    tr.seen = 1;
    if (options_.frames_to_confirm <= 1) {
      tr.confirmed = true;
      tr.last.id = next_id_++;
      tr.last.state = TouchState::kDown;
      events_.push_back(tr.last);
    }
    kept.push_back(tr);
  }
  tracks_.swap(kept);
  return events_;
}

const std::vector<TouchPoint>& TouchTracker::Flush(double timestamp) {
  events_.clear();
  for (Track& tr : tracks_) {
    if (!tr.confirmed) continue;
    tr.last.state = TouchState::kUp;
    tr.last.timestamp = timestamp;
    events_.push_back(tr.last);
  }
  tracks_.clear();
  return events_;
}

}  // namespace ff::input
