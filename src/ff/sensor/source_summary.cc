#include "ff/sensor/source_summary.h"

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <limits>

#include "ff/core/error.h"

namespace ff {

void SourceSummaryOptions::Check() const {
  FF_CHECK(max_frames >= 0, "max_frames must be >= 0 (0 = all), got ", max_frames);
}

SourceSummary SummarizeSource(FrameSource& source, const SourceSummaryOptions& options) {
  options.Check();
  SourceSummary s;
  s.description = source.description();
  s.num_frames = source.size();
  s.calibration = source.calibration();
  const std::vector<double> stamps = source.timestamps();
  if (!stamps.empty()) {
    s.first_timestamp = stamps.front();
    s.last_timestamp = stamps.back();
    for (std::size_t i = 1; i < stamps.size(); ++i)
      s.max_frame_gap_s = std::max(s.max_frame_gap_s, stamps[i] - stamps[i - 1]);
  }
  FF_CHECK(s.num_frames >= 0 || options.max_frames > 0, s.description,
           ": a live source needs a frame limit (max_frames)");

  source.Rewind();
  Frame frame;
  double fraction_sum = 0;
  s.valid_fraction_min = 1;
  float lo = std::numeric_limits<float>::infinity(), hi = 0;
  double prev_t = 0;
  while ((options.max_frames == 0 || s.frames_decoded < options.max_frames) && source.Next(frame)) {
    if (stamps.empty()) {  // live: timestamps come with the frames
      if (s.frames_decoded == 0) s.first_timestamp = frame.timestamp;
      else s.max_frame_gap_s = std::max(s.max_frame_gap_s, frame.timestamp - prev_t);
      s.last_timestamp = prev_t = frame.timestamp;
    }
    std::size_t valid = 0;
    const float* d = frame.depth.data();
    for (std::size_t i = 0, n = frame.depth.size(); i < n; ++i) {
      const float z = d[i];
      if (z > 0) {
        ++valid;
        lo = std::min(lo, z);
        hi = std::max(hi, z);
      }
    }
    const double fraction = frame.depth.size() > 0 ? static_cast<double>(valid) / frame.depth.size() : 0.0;
    fraction_sum += fraction;
    s.valid_fraction_min = std::min(s.valid_fraction_min, fraction);
    s.frames_with_color += frame.has_color();
    s.frames_with_gt += frame.gt_world_from_cam.has_value();
    ++s.frames_decoded;
  }
  source.Rewind();
  if (s.frames_decoded > 0) {
    s.valid_fraction_mean = fraction_sum / static_cast<double>(s.frames_decoded);
  } else {
    s.valid_fraction_min = 0;
  }
  if (hi > 0) {
    s.depth_min_m = lo;
    s.depth_max_m = hi;
  }
  s.duration_s = s.last_timestamp - s.first_timestamp;
  const int64_t n = stamps.empty() ? s.frames_decoded : static_cast<int64_t>(stamps.size());
  s.mean_fps = s.duration_s > 0 && n > 1 ? static_cast<double>(n - 1) / s.duration_s : 0.0;
  return s;
}

namespace {

nlohmann::json IntrinsicsJson(const Intrinsics& k) {
  return {{"width", k.width}, {"height", k.height}, {"fx", k.fx}, {"fy", k.fy},
          {"cx", k.cx},       {"cy", k.cy},
          {"distortion", {k.distortion.k1, k.distortion.k2, k.distortion.p1, k.distortion.p2,
                          k.distortion.k3}}};
}

}  // namespace

nlohmann::json ToJson(const SourceSummary& s) {
  nlohmann::json j;
  j["source"] = s.description;
  j["depth_frames"] = s.num_frames;
  j["frames_decoded"] = s.frames_decoded;
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.6f", s.first_timestamp);
  j["first_timestamp"] = std::stod(buf);
  std::snprintf(buf, sizeof(buf), "%.6f", s.last_timestamp);
  j["last_timestamp"] = std::stod(buf);
  j["duration_s"] = std::round(s.duration_s * 1e6) / 1e6;
  j["mean_fps"] = std::round(s.mean_fps * 1e3) / 1e3;
  j["max_frame_gap_s"] = std::round(s.max_frame_gap_s * 1e6) / 1e6;
  j["depth_intrinsics"] = IntrinsicsJson(s.calibration.depth);
  j["color_registered_to_depth"] = s.calibration.color_registered_to_depth;
  j["valid_depth_fraction"] = {{"mean", std::round(s.valid_fraction_mean * 1e4) / 1e4},
                               {"min", std::round(s.valid_fraction_min * 1e4) / 1e4}};
  j["valid_depth_range_m"] = {{"min", std::round(s.depth_min_m * 1e4) / 1e4},
                              {"max", std::round(s.depth_max_m * 1e4) / 1e4}};
  j["frames_with_color"] = s.frames_with_color;
  j["frames_with_ground_truth"] = s.frames_with_gt;
  return j;
}

}  // namespace ff
