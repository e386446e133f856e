#include "ff/sim/sequence_writer.h"

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <sstream>

#include <nlohmann/json.hpp>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"
#include "ff/io/json.h"
#include "ff/io/png.h"
#include "ff/io/trajectory.h"

namespace ff::sim {
namespace {

std::string Stamp(double t) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.6f", t);
  return buf;
}

}  // namespace

void SequenceWriteOptions::Check() const {
  FF_CHECK(depth_factor > 0, "sequence writer: depth_factor must be positive");
}

int WriteSimSequence(SimSource& source, const std::string& dir, const SequenceWriteOptions& options) {
  options.Check();
  namespace fs = std::filesystem;
  const fs::path root(dir);
  EnsureDirectory(dir);
  EnsureDirectory((root / "depth").string());
  if (source.options().color) EnsureDirectory((root / "rgb").string());
  if (options.write_labels) {
    EnsureDirectory((root / "gt_depth").string());
    EnsureDirectory((root / "labels").string());
  }
  source.Rewind();
  std::ostringstream depth_txt, rgb_txt;
  depth_txt << "# depth maps\n# file: 'sim'\n# timestamp filename\n";
  rgb_txt << "# color images\n# file: 'sim'\n# timestamp filename\n";
  Trajectory gt;
  nlohmann::json hand_frames = nlohmann::json::array();
  HandSequence hands;
  Frame frame;
  int n = 0;
  const bool tty = isatty(fileno(stderr)) != 0;
  const int64_t total = options.max_frames >= 0 ? std::min<int64_t>(options.max_frames, source.size())
                                                : source.size();
  while (n < total && source.Next(frame)) {
    // The file name and list entry use the same 6-decimal text, so the reader parses the very
    // timestamp that groundtruth.txt holds.
    const std::string stamp = Stamp(frame.timestamp);
    const double t = std::stod(stamp);
    WriteDepthPng((root / "depth" / (stamp + ".png")).string(), frame.depth, options.depth_factor);
    depth_txt << stamp << " depth/" << stamp << ".png\n";
    if (frame.has_color()) {
      WritePngRgb((root / "rgb" / (stamp + ".png")).string(), frame.color);
      rgb_txt << stamp << " rgb/" << stamp << ".png\n";
    }
    if (options.write_labels) {
      WriteDepthPng((root / "gt_depth" / (stamp + ".png")).string(), frame.gt_depth,
                    options.depth_factor);
      WritePng16((root / "labels" / ("object_" + stamp + ".png")).string(), frame.gt_object_id);
      WritePngGray8((root / "labels" / ("hand_" + stamp + ".png")).string(), frame.gt_hand_part);
    }
    gt.push_back({t, *frame.gt_world_from_cam});
    const SimGroundTruth& g = source.ground_truth();
    if (g.has_hand) {
      hands.shape = source.hand_sequence()->shape;
      hands.keyframes.push_back({t, g.hand_pose});
      nlohmann::json jf;
      jf["t"] = t;
      nlohmann::json joints = nlohmann::json::array();
      for (int j = 0; j < kNumHandJoints; ++j) {
        const Rigid3d& p = g.hand_joints.world_from_joint[j];
        const Eigen::Quaterniond q = p.rotation();
        joints.push_back({{"name", HandJointName(j)},
                          {"position_m", {p.translation().x(), p.translation().y(), p.translation().z()}},
                          {"rotation_wxyz", {q.w(), q.x(), q.y(), q.z()}},
                          {"radius_m", g.hand_joints.radius_m[j]}});
      }
      jf["joints"] = joints;
      nlohmann::json dist;
      for (int f = 0; f < kNumFingers; ++f) dist[FingerName(f)] = g.fingertip_distance_m[f];
      jf["fingertip_distance_m"] = dist;
      hand_frames.push_back(jf);
    }
    ++n;
    // A live counter on a terminal; in logs a line every 50 frames and at the end.
    if (options.progress && (tty || n % 50 == 0 || n == total)) {
      std::fprintf(stderr, tty ? "\rsim render: frame %d/%lld" : "sim render: frame %d/%lld\n", n,
                   static_cast<long long>(total));
      std::fflush(stderr);
    }
  }
  if (options.progress && tty) std::fprintf(stderr, "\n");
  WriteTextFileAtomic((root / "depth.txt").string(), depth_txt.str());
  if (source.options().color) WriteTextFileAtomic((root / "rgb.txt").string(), rgb_txt.str());
  WriteTumTrajectory((root / "groundtruth.txt").string(), gt);
  const Intrinsics& k = source.calibration().depth;
  nlohmann::json calib = {{"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx}, {"cy", k.cy},
                          {"width", k.width}, {"height", k.height},
                          {"distortion", {k.distortion.k1, k.distortion.k2, k.distortion.p1,
                                          k.distortion.p2, k.distortion.k3}}};
  WriteJsonFile((root / "calibration.json").string(), calib);
  if (!hands.keyframes.empty()) {
    nlohmann::json hj = HandSequenceToJson(hands);
    // The pose-file part stays readable by ReadHandSequenceJson; the per-frame joints sit in a
    // parallel array so the strict pose reader is not confused by them.
    WriteJsonFile((root / "hands.json").string(), hj);
    WriteJsonFile((root / "hand_joints.json").string(), nlohmann::json{{"frames", hand_frames}});
  }
  WriteJsonFile((root / "sim.json").string(),
                {{"source", source.description()}, {"frames", n}, {"seed", source.options().seed},
                 {"depth_factor", options.depth_factor}});
  return n;
}

}  // namespace ff::sim
