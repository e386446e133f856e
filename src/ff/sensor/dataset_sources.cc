#include "ff/sensor/dataset_sources.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <sstream>

#include <opencv2/imgcodecs.hpp>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"
#include "ff/io/png.h"

namespace ff {

namespace fs = std::filesystem;

namespace {

// calibration.json in a TUM folder.
struct CalibrationFile {
  double fx = 0, fy = 0, cx = 0, cy = 0;   // pixels
  int width = 640, height = 480;           // pixels
  std::vector<double> distortion = {0, 0, 0, 0, 0};  // k1 k2 p1 p2 k3 (OpenCV order)

  void Check() const {
    FF_CHECK(fx > 0 && fy > 0, "fx and fy must be positive pixels, got ", fx, ", ", fy);
    FF_CHECK(width > 0 && height > 0, "width and height must be positive, got ", width, "x", height);
    FF_CHECK(distortion.size() == 5, "distortion must hold 5 numbers (k1 k2 p1 p2 k3), got ",
             distortion.size());
  }
};
FF_JSON_OPTIONS(CalibrationFile, fx, fy, cx, cy, width, height, distortion)

Calibration Registered(const Intrinsics& k) {
  Calibration c;
  c.depth = k;
  c.color = k;
  c.color_registered_to_depth = true;
  return c;
}

Intrinsics WithDistortion(Intrinsics k, const std::vector<double>& d) {
  k.distortion.k1 = d[0];
  k.distortion.k2 = d[1];
  k.distortion.p1 = d[2];
  k.distortion.p2 = d[3];
  k.distortion.k3 = d[4];
  return k;
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

void CheckSize(const std::string& path, int w, int h, const Intrinsics& k, const char* what) {
  if (w != k.width || h != k.height)
    Fail(path, ": ", what, " image is ", w, "x", h, " but the calibration is ", k.width, "x", k.height);
}

// Resets the per-frame fields a dataset source does not fill (buffers keep their capacity).
void ClearSimOnlyFields(Frame& frame) {
  frame.ir.resize(0, 0);
  frame.imu.clear();
  frame.gt_depth.resize(0, 0);
  frame.gt_object_id.resize(0, 0);
  frame.gt_hand_part.resize(0, 0);
}

}  // namespace

Calibration TumFreiburgCalibration(int freiburg) {
  // Values from the TUM RGB-D file-format page ("calibrated" ROS parameters), 640x480.
  switch (freiburg) {
    case 1:
      return Registered(WithDistortion(Intrinsics(517.3, 516.5, 318.6, 255.3, 640, 480),
                                       {0.2624, -0.9531, -0.0054, 0.0026, 1.1633}));
    case 2:
      return Registered(WithDistortion(Intrinsics(520.9, 521.0, 325.1, 249.7, 640, 480),
                                       {0.2312, -0.7849, -0.0033, -0.0001, 0.9172}));
    case 3:  // freiburg3 images are already undistorted
      return Registered(Intrinsics(535.4, 539.2, 320.1, 247.6, 640, 480));
    default:
      Fail("TUM calibration: unknown camera freiburg", freiburg, " (expected 1, 2 or 3)");
  }
}

Calibration LoadTumCalibration(const std::string& dir) {
  std::error_code ec;
  const fs::path root(dir);
  const std::string json_path = (root / "calibration.json").string();
  if (fs::exists(json_path, ec)) {
    const CalibrationFile f = LoadOptionsJson<CalibrationFile>(json_path);
    return Registered(WithDistortion(Intrinsics(f.fx, f.fy, f.cx, f.cy, f.width, f.height), f.distortion));
  }
  const std::string txt_path = (root / "intrinsics.txt").string();
  if (fs::exists(txt_path, ec)) {
    std::istringstream in(ReadTextFile(txt_path));
    std::vector<double> v;
    std::string tok;
    while (in >> tok) {
      if (tok[0] == '#') {
        std::getline(in, tok);
        continue;
      }
      char* end = nullptr;
      const double x = std::strtod(tok.c_str(), &end);
      if (end != tok.c_str() + tok.size() || !std::isfinite(x)) Fail(txt_path, ": malformed number '", tok, "'");
      v.push_back(x);
    }
    if (v.size() != 4 && v.size() != 9) Fail(txt_path, ": expected 'fx fy cx cy [k1 k2 p1 p2 k3]', found ", v.size(), " numbers");
    if (!(v[0] > 0 && v[1] > 0)) Fail(txt_path, ": focal lengths must be positive");
    Intrinsics k(v[0], v[1], v[2], v[3], 640, 480);
    if (v.size() == 9) k = WithDistortion(k, {v[4], v[5], v[6], v[7], v[8]});
    return Registered(k);
  }
  fs::path name_path = root.lexically_normal();
  if (name_path.filename().empty()) name_path = name_path.parent_path();
  const std::string name = Lower(name_path.filename().string());
  if (name.find("freiburg2") != std::string::npos || name.find("fr2") != std::string::npos)
    return TumFreiburgCalibration(2);
  if (name.find("freiburg3") != std::string::npos || name.find("fr3") != std::string::npos)
    return TumFreiburgCalibration(3);
  return TumFreiburgCalibration(1);
}

std::pair<std::string, nlohmann::json> SplitUriQuery(const std::string& location) {
  nlohmann::json q = nlohmann::json::object();
  const std::size_t qm = location.find('?');
  if (qm == std::string::npos) return {location, q};
  std::istringstream in(location.substr(qm + 1));
  std::string item;
  while (std::getline(in, item, '&')) {
    if (item.empty()) continue;
    const std::size_t eq = item.find('=');
    if (eq == std::string::npos || eq == 0)
      Fail("'", location, "': expected key=value in the query, got '", item, "'");
    const std::string key = item.substr(0, eq), value = item.substr(eq + 1);
    if (value == "true") {
      q[key] = true;
    } else if (value == "false") {
      q[key] = false;
    } else {
      char* end = nullptr;
      const double d = std::strtod(value.c_str(), &end);
      if (!value.empty() && end == value.c_str() + value.size()) {
        if (value.find_first_of(".eE") == std::string::npos && std::abs(d) < 1e15)
          q[key] = static_cast<long long>(d);
        else
          q[key] = d;
      } else {
        q[key] = value;
      }
    }
  }
  return {location.substr(0, qm), q};
}

// --- TUM ---------------------------------------------------------------------------------------

TumSource::TumSource(const std::string& dir, const TumSequenceOptions& options)
    : sequence_(LoadTumSequence(dir, options)), calibration_(LoadTumCalibration(dir)) {}

bool TumSource::Next(Frame& frame) {
  if (next_ >= sequence_.depth.size()) return false;
  const std::size_t i = next_++;
  const std::string path = sequence_.DepthPath(i);
  ReadPng16Into(path, raw_);
  CheckSize(path, raw_.width(), raw_.height(), calibration_.depth, "depth");
  RawDepthToMetres(raw_.view(), sequence_.options.depth_factor, 0, frame.depth);
  const std::string color_path = sequence_.ColorPath(i);
  if (!color_path.empty()) {
    ReadPngRgbInto(color_path, frame.color);
    CheckSize(color_path, frame.color.width(), frame.color.height(), calibration_.color, "colour");
  } else {
    frame.color.resize(0, 0);
  }
  frame.index = static_cast<int64_t>(i);
  frame.timestamp = sequence_.depth[i].timestamp;
  frame.calibration = calibration_;
  frame.gt_world_from_cam = sequence_.gt_world_from_cam[i];
  ClearSimOnlyFields(frame);
  return true;
}

std::string TumSource::description() const {
  std::ostringstream s;
  s << "tum:" << sequence_.dir << " (" << sequence_.depth.size() << " depth frames";
  std::size_t with_rgb = 0, with_gt = 0;
  for (std::size_t i = 0; i < sequence_.depth.size(); ++i) {
    with_rgb += sequence_.rgb_index[i] >= 0;
    with_gt += sequence_.gt_world_from_cam[i].has_value();
  }
  s << ", " << with_rgb << " with colour, " << with_gt << " with ground truth)";
  return s.str();
}

std::vector<double> TumSource::timestamps() const {
  std::vector<double> t;
  t.reserve(sequence_.depth.size());
  for (const auto& e : sequence_.depth) t.push_back(e.timestamp);
  return t;
}

// --- 7-Scenes ----------------------------------------------------------------------------------

SevenScenesSource::SevenScenesSource(const std::string& dir, const SevenScenesOptions& options)
    : sequence_(LoadSevenScenesSequence(dir)), options_(options) {
  options_.Check();
  calibration_.depth = sequence_.depth_intrinsics;
  // Colour comes from a second, unregistered camera whose calibration the folder does not
  // hold; the depth intrinsics stand in, and the flag tells consumers not to pair pixels.
  calibration_.color = sequence_.depth_intrinsics;
  calibration_.color_registered_to_depth = false;
}

bool SevenScenesSource::Next(Frame& frame) {
  if (next_ >= sequence_.frame_numbers.size()) return false;
  const std::size_t i = next_++;
  const std::string path = sequence_.DepthPath(i);
  ReadPng16Into(path, raw_);
  CheckSize(path, raw_.width(), raw_.height(), calibration_.depth, "depth");
  RawDepthToMetres(raw_.view(), kSevenScenesDepthUnitsPerMetre, kSevenScenesInvalidDepth, frame.depth);
  if (options_.load_color) {
    const std::string color_path = sequence_.ColorPath(i);
    const cv::Mat bgr = cv::imread(color_path, cv::IMREAD_COLOR);
    if (bgr.empty()) Fail(color_path, ": missing or unreadable colour JPEG");
    frame.color.resize(bgr.cols, bgr.rows);
    for (int y = 0; y < bgr.rows; ++y) {
      const uint8_t* src = bgr.ptr<uint8_t>(y);
      Rgb8* dst = frame.color.row(y);
      for (int x = 0; x < bgr.cols; ++x) dst[x] = Rgb8{src[3 * x + 2], src[3 * x + 1], src[3 * x]};
    }
  } else {
    frame.color.resize(0, 0);
  }
  frame.index = static_cast<int64_t>(i);
  frame.timestamp = sequence_.Timestamp(i);
  frame.calibration = calibration_;
  std::error_code ec;
  const std::string pose_path = sequence_.PosePath(i);
  if (fs::exists(pose_path, ec))
    frame.gt_world_from_cam = ReadPoseMatrixTxt(pose_path);
  else
    frame.gt_world_from_cam.reset();
  ClearSimOnlyFields(frame);
  return true;
}

std::string SevenScenesSource::description() const {
  std::ostringstream s;
  s << "7scenes:" << sequence_.dir << " (" << sequence_.frame_numbers.size() << " depth frames)";
  return s.str();
}

std::vector<double> SevenScenesSource::timestamps() const {
  std::vector<double> t;
  t.reserve(sequence_.frame_numbers.size());
  for (std::size_t i = 0; i < sequence_.frame_numbers.size(); ++i) t.push_back(sequence_.Timestamp(i));
  return t;
}

}  // namespace ff
