// SourceSummary: what a frame source holds (frame count, time span, rate, calibration, depth
// validity), for `freeform info` and for sanity checks before a long run.
#pragma once

#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "ff/sensor/frame_source.h"

namespace ff {

struct SourceSummaryOptions {
  // Decode at most this many frames for the depth statistics (0 = all). Frame count and time
  // span come from the index and always cover the whole source.
  int64_t max_frames = 0;

  void Check() const;
};

struct SourceSummary {
  std::string description;
  int64_t num_frames = 0;          // frames in the source (-1 unknown: live)
  int64_t frames_decoded = 0;      // frames the depth statistics cover
  double first_timestamp = 0, last_timestamp = 0;  // seconds
  double duration_s = 0;           // last - first
  double mean_fps = 0;             // (n - 1) / duration
  double max_frame_gap_s = 0;      // largest step between consecutive timestamps
  Calibration calibration;
  double valid_fraction_mean = 0;  // fraction of pixels with depth > 0, mean over frames
  double valid_fraction_min = 0;   // ... and the lowest frame
  double depth_min_m = 0, depth_max_m = 0;  // range of valid depth over decoded frames
  int64_t frames_with_color = 0;
  int64_t frames_with_gt = 0;
};

/// Reads the source from its start (Rewind first) and summarises it. Throws ff::Error on a
/// frame that cannot be read (the source's message names the file).
SourceSummary SummarizeSource(FrameSource& source, const SourceSummaryOptions& options = {});

nlohmann::json ToJson(const SourceSummary& summary);

}  // namespace ff
