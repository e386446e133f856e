#include "ff/sim/sim_source.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <sstream>

#include "ff/core/error.h"
#include "ff/io/trajectory.h"

namespace ff::sim {
namespace {

double ParseNumber(const std::string& key, const std::string& value) {
  char* end = nullptr;
  const double v = std::strtod(value.c_str(), &end);
  if (value.empty() || end != value.c_str() + value.size() || !std::isfinite(v))
    Fail("sim: key '", key, "': expected a number, got '", value, "'");
  return v;
}

int ParseInt(const std::string& key, const std::string& value, int lo, int hi) {
  const double v = ParseNumber(key, value);
  if (v != std::floor(v) || v < lo || v > hi)
    Fail("sim: key '", key, "': expected an integer in ", lo, "..", hi, ", got '", value, "'");
  return static_cast<int>(v);
}

}  // namespace

void SimOptions::Check() const {
  FF_CHECK(frames >= 1, "sim: frames must be >= 1 (got ", frames, ")");
  FF_CHECK(fps > 0 && fps <= 1000, "sim: fps must lie in (0, 1000] (got ", fps, ")");
  intrinsics.Check();
  noise_options.Check();
  FF_CHECK(hand == "none" || hand == "generate" || hand == "left" || hand == "right",
           "sim: key 'hand': expected none, generate, left or right (got '", hand, "')");
  FF_CHECK(hand_object_id != 0, "sim: hand_object_id must be non-zero");
}

SimOptions ParseSimUri(const std::string& location) {
  SimOptions o;
  const std::size_t qpos = location.find('?');
  o.scene = location.substr(0, qpos);
  if (o.scene.empty()) o.scene = "room";
  std::map<std::string, std::string> kv;
  if (qpos != std::string::npos) {
    std::stringstream ss(location.substr(qpos + 1));
    std::string item;
    while (std::getline(ss, item, '&')) {
      if (item.empty()) continue;
      const std::size_t eq = item.find('=');
      if (eq == std::string::npos || eq == 0) Fail("sim: malformed option '", item, "' (expected key=value)");
      const std::string key = item.substr(0, eq);
      if (kv.count(key)) Fail("sim: key '", key, "' given twice");
      kv[key] = item.substr(eq + 1);
    }
  }
  // Scene-dependent defaults: what the camera looks at and where a generated hand moves.
  const bool desk = o.scene == "desk";
  if (desk) {
    o.path_options.target = Eigen::Vector3d(0.0, 0.05, 0.78);
    o.path_options.radius_m = 0.85;
    o.path_options.height_m = 1.30;
    o.path_options.orbit_amplitude_rad = 20.0 * M_PI / 180.0;
    o.hand_generator.workspace_min = Eigen::Vector3d(-0.18, -0.12, 0.80);
    o.hand_generator.workspace_max = Eigen::Vector3d(0.18, 0.12, 0.92);
  } else if (o.scene != "room") {
    // A JSON scene: look at the middle of its bounds from a distance that frames it.
    const Scene s = LoadScene(o.scene);
    Eigen::Vector3d lo, hi;
    s.Bounds(lo, hi);
    o.path_options.target = 0.5 * (lo + hi);
    o.path_options.radius_m = std::max(1.0, 0.6 * (hi - lo).norm());
    o.path_options.height_m = o.path_options.target.z() + 0.5;
  }
  bool fx_given = false, fy_given = false, cx_given = false, cy_given = false, frames_given = false;
  int width = 640, height = 480;
  for (const auto& [key, value] : kv) {
    if (key == "frames") {
      o.frames = ParseInt(key, value, 1, 10000000);
      frames_given = true;
    } else if (key == "fps") {
      o.fps = ParseNumber(key, value);
      if (!(o.fps > 0 && o.fps <= 1000)) Fail("sim: key 'fps': expected a rate in (0, 1000], got '", value, "'");
    } else if (key == "path") {
      if (value.empty()) Fail("sim: key 'path': empty");
      o.path = value;
    } else if (key == "noise") {
      if (value != "kinect" && value != "none")
        Fail("sim: key 'noise': expected kinect or none, got '", value, "'");
      o.noise = value == "kinect";
    } else if (key == "seed") {
      const double v = ParseNumber(key, value);
      if (v < 0 || v != std::floor(v)) Fail("sim: key 'seed': expected a non-negative integer, got '", value, "'");
      o.seed = static_cast<uint64_t>(v);
    } else if (key == "width") {
      width = ParseInt(key, value, 16, 8192);
    } else if (key == "height") {
      height = ParseInt(key, value, 16, 8192);
    } else if (key == "fx" || key == "fy" || key == "cx" || key == "cy") {
      const double v = ParseNumber(key, value);
      if ((key == "fx" || key == "fy") && !(v > 0)) Fail("sim: key '", key, "': must be positive");
      if (key == "fx") { o.intrinsics.fx = v; fx_given = true; }
      if (key == "fy") { o.intrinsics.fy = v; fy_given = true; }
      if (key == "cx") { o.intrinsics.cx = v; cx_given = true; }
      if (key == "cy") { o.intrinsics.cy = v; cy_given = true; }
    } else if (key == "color") {
      if (value != "0" && value != "1") Fail("sim: key 'color': expected 0 or 1, got '", value, "'");
      o.color = value == "1";
    } else if (key == "poses") {
      if (value.empty()) Fail("sim: key 'poses': empty file name");
      o.poses = value;
    } else if (key == "hand") {
      if (value != "none" && value != "generate" && value != "left" && value != "right")
        Fail("sim: key 'hand': expected none, generate, left or right, got '", value, "'");
      o.hand = value;
    } else if (key == "radius") {
      o.path_options.radius_m = ParseNumber(key, value);
      if (!(o.path_options.radius_m > 0)) Fail("sim: key 'radius': must be positive");
    } else if (key == "height_m") {
      o.path_options.height_m = ParseNumber(key, value);
    } else {
      Fail("sim: unknown key '", key, "' (known: frames, fps, path, noise, seed, width, height, fx, "
           "fy, cx, cy, color, poses, hand, radius, height_m)");
    }
  }
  // A changed image size scales the default pinhole (same field of view).
  const double sx = width / 640.0, sy = height / 480.0;
  o.intrinsics.width = width;
  o.intrinsics.height = height;
  if (!fx_given) o.intrinsics.fx = 525.0 * sx;
  if (!fy_given) o.intrinsics.fy = 525.0 * sy;
  if (!cx_given) o.intrinsics.cx = (319.5 + 0.5) * sx - 0.5;
  if (!cy_given) o.intrinsics.cy = (239.5 + 0.5) * sy - 0.5;
  if (o.path != "orbit" && o.path != "handheld" && o.path != "static" && !frames_given) {
    o.frames = -1;  // the trajectory file decides (SimSource)
  }
  o.path_options.seed = o.seed;
  o.hand_generator.seed = o.seed;
  o.hand_generator.duration_s = (o.frames > 0 ? o.frames : 1) / o.fps;
  if (o.hand == "left") o.hand_generator.shape.side = Handedness::kLeft;
  return o;
}

SimSource::SimSource(const SimOptions& options) : options_(options) {
  scene_ = LoadScene(options_.scene);
  // Camera path: generated, or a TUM trajectory file.
  const std::string& path = options_.path;
  if (path == "orbit" || path == "handheld" || path == "static") {
    FF_CHECK(options_.frames >= 1, "sim: frames must be >= 1");
    CameraPathOptions po = options_.path_options;
    po.kind = path;
    camera_path_ = GenerateCameraPath(po, options_.frames, options_.fps);
  } else {
    if (!std::filesystem::exists(path))
      Fail("sim: key 'path': '", path, "' is neither orbit, handheld, static nor an existing TUM trajectory file");
    const Trajectory traj = ReadTumTrajectory(path);
    std::vector<CameraKeyframe> keys;
    const double t0 = traj.front().timestamp;
    for (const auto& p : traj) keys.push_back({p.timestamp - t0, p.world_from_cam});
    if (options_.frames < 1) {
      // One frame per trajectory sample, at the sequence's own rate.
      options_.frames = static_cast<int>(traj.size());
      if (traj.size() > 1) options_.fps = (traj.size() - 1) / (traj.back().timestamp - t0);
    }
    camera_path_ = CameraPath(std::move(keys));
  }
  options_.Check();
  // Hand: a pose file, or generated.
  if (options_.hand_sequence) {
    hand_ = options_.hand_sequence;
  } else if (!options_.poses.empty()) {
    hand_ = ReadHandSequenceJson(options_.poses);
  } else if (options_.hand != "none") {
    HandGeneratorOptions g = options_.hand_generator;
    g.duration_s = options_.frames / options_.fps;
    hand_ = GenerateHandSequence(g);
  }
  tracer_ = std::make_unique<SceneTracer>(scene_);
  camera_ = std::make_unique<DepthCamera>(options_.intrinsics);
  calibration_.depth = options_.intrinsics;
  calibration_.color = options_.intrinsics;
  calibration_.color_registered_to_depth = true;
}

SimSource::~SimSource() = default;

Rigid3d SimSource::world_from_cam(int64_t index) const {
  return camera_path_.Pose(timestamp(index));
}

std::vector<double> SimSource::timestamps() const {
  std::vector<double> t(options_.frames);
  for (int i = 0; i < options_.frames; ++i) t[i] = timestamp(i);
  return t;
}

std::string SimSource::description() const {
  std::ostringstream s;
  s << "sim:" << options_.scene << " (" << options_.frames << " frames, "
    << options_.intrinsics.width << "x" << options_.intrinsics.height << ", " << options_.fps
    << " Hz, path " << options_.path << ", " << (options_.noise ? "kinect noise" : "no noise")
    << ", seed " << options_.seed << (hand_ ? ", hand" : "") << ")";
  return s.str();
}

bool SimSource::Next(Frame& frame) {
  if (next_ >= options_.frames) return false;
  const int64_t i = next_++;
  const double t = timestamp(i);
  const Rigid3d world_from_cam = camera_path_.Pose(t);

  // 1. Move the scene and the hand to time t.
  tracer_->SetTime(t);
  gt_.has_hand = hand_.has_value();
  if (hand_) {
    gt_.hand_pose = hand_->PoseAt(t);
    gt_.hand_joints = ForwardKinematics(hand_->shape, gt_.hand_pose);
    const HandSurface surface = BuildHandSurface(hand_->shape, gt_.hand_joints, options_.hand_object_id);
    tracer_->SetHand(&surface);
    const auto tips = gt_.hand_joints.fingertips();
    for (int f = 0; f < kNumFingers; ++f) {
      // The tip sphere's centre lies one radius behind the tip joint along the distal bone.
      const double r = FingertipRadius(hand_->shape, f);
      const int tip = FingerChain(f).back();
      const Eigen::Vector3d centre =
          tips[f] + r * (gt_.hand_joints.world_from_joint[tip].rotation() * Eigen::Vector3d::UnitZ());
      gt_.fingertip_distance_m[f] = std::max(
          0.0, tracer_->ClosestSceneSurfacePoint(centre, &gt_.fingertip_surface_point[f]) - r);
    }
  } else {
    tracer_->SetHand(nullptr);
  }
  // 2. Render exact depth, labels, colour.
  camera_->Render(*tracer_, world_from_cam, view_, options_.color);
  // 3. The sensor model.
  if (options_.noise) {
    ApplyKinectNoise(*tracer_, *camera_, world_from_cam, view_, options_.noise_options,
                     options_.seed, i, frame.depth, noise_scratch_);
  } else {
    frame.depth = view_.depth;
  }
  frame.index = i;
  frame.timestamp = t;
  if (options_.color) frame.color = view_.color;
  else frame.color.resize(0, 0);
  frame.ir.resize(0, 0);
  frame.imu.clear();
  frame.calibration = calibration_;
  frame.gt_world_from_cam = world_from_cam;
  frame.gt_depth = view_.depth;
  frame.gt_object_id = view_.object_id;
  frame.gt_hand_part = view_.hand_part;
  return true;
}

void RegisterSimSource() {
  RegisterSourceScheme("sim", [](const std::string& location) -> std::unique_ptr<FrameSource> {
    return std::make_unique<SimSource>(ParseSimUri(location));
  });
}

}  // namespace ff::sim
