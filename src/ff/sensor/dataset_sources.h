// Dataset replay sources: TUM RGB-D (`tum:DIR`) and Microsoft 7-Scenes (`7scenes:DIR`).
//
// Frames carry depth in float metres (0 = invalid), colour when the dataset has it, and
// `gt_world_from_cam` from the dataset's ground truth (TUM: interpolated to the depth timestamp).
// Next() reuses the caller's Frame buffers, so a loop over one Frame allocates nothing per frame.
//
// TUM calibration, in order of precedence:
//   1. `calibration.json` in the folder: {"fx","fy","cx","cy","width","height",
//      "distortion": [k1, k2, p1, p2, k3]} (distortion optional);
//   2. `intrinsics.txt` in the folder: one line `fx fy cx cy [k1 k2 p1 p2 k3]`, 640x480;
//   3. the TUM calibration of the camera named in the folder name (`freiburg2`/`fr2`,
//      `freiburg3`/`fr3`), else freiburg1 (fx 517.3 fy 516.5 cx 318.6 cy 255.3, distortion
//      0.2624 -0.9531 -0.0054 0.0026 1.1633). TUM depth is registered to colour: one camera.
// A depth or colour image whose size differs from the calibration is an ff::Error naming it.
//
// URI options: `tum:DIR?depth_factor=5000&max_association_s=0.02&load_color=false` (keys of
// TumSequenceOptions) and `7scenes:DIR?load_color=true`; unknown keys are errors.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "ff/io/json.h"
#include "ff/io/sevenscenes.h"
#include "ff/io/tum.h"
#include "ff/sensor/frame_source.h"

namespace ff {

/// TUM camera calibrations (https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats).
Calibration TumFreiburgCalibration(int freiburg);  // 1, 2 or 3
/// The calibration a TUM folder's frames use (see the precedence above).
Calibration LoadTumCalibration(const std::string& dir);

class TumSource : public FrameSource {
 public:
  explicit TumSource(const std::string& dir, const TumSequenceOptions& options = {});
  bool Next(Frame& frame) override;
  int64_t size() const override { return static_cast<int64_t>(sequence_.depth.size()); }
  void Rewind() override { next_ = 0; }
  const Calibration& calibration() const override { return calibration_; }
  std::string description() const override;
  std::vector<double> timestamps() const override;

  const TumSequence& sequence() const { return sequence_; }

 private:
  TumSequence sequence_;
  Calibration calibration_;
  std::size_t next_ = 0;
  Image<uint16_t> raw_;  // decode buffer, reused
};

struct SevenScenesOptions {
  // Load frame-NNNNNN.color.jpg into Frame::color (not registered to depth; the calibration
  // says so). Off by default: depth-only pipelines skip the JPEG decode.
  bool load_color = false;

  void Check() const {}
};
FF_JSON_OPTIONS(SevenScenesOptions, load_color)

class SevenScenesSource : public FrameSource {
 public:
  explicit SevenScenesSource(const std::string& dir, const SevenScenesOptions& options = {});
  bool Next(Frame& frame) override;
  int64_t size() const override { return static_cast<int64_t>(sequence_.frame_numbers.size()); }
  void Rewind() override { next_ = 0; }
  const Calibration& calibration() const override { return calibration_; }
  std::string description() const override;
  std::vector<double> timestamps() const override;

  const SevenScenesSequence& sequence() const { return sequence_; }

 private:
  SevenScenesSequence sequence_;
  SevenScenesOptions options_;
  Calibration calibration_;
  std::size_t next_ = 0;
  Image<uint16_t> raw_;
};

/// Splits `location?k=v&k2=v2` into the location and a JSON object of the values (numbers and
/// true/false parsed, other text kept as strings), for OptionsFromJson.
std::pair<std::string, nlohmann::json> SplitUriQuery(const std::string& location);

}  // namespace ff
