#include "ff/sim/hand_sequence.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <set>

#include "ff/core/error.h"
#include "ff/io/json.h"

namespace ff::sim {
namespace {

using nlohmann::json;
constexpr double kDeg = M_PI / 180.0;

HandPose Lerp(const HandPose& a, const HandPose& b, double s) {
  HandPose p;
  p.world_from_hand = Rigid3d::Interpolate(a.world_from_hand, b.world_from_hand, s);
  for (int f = 0; f < kNumFingers; ++f)
    for (int k = 0; k < 4; ++k) p.angles[f][k] = (1 - s) * a.angles[f][k] + s * b.angles[f][k];
  p.posture = s < 0.5 ? a.posture : b.posture;
  return p;
}

// Degrees per posture: thumb [cmc_flex, cmc_abd, mcp, ip], fingers [mcp, abd, pip, dip].
struct PostureDeg {
  const char* name;
  double a[kNumFingers][4];
};
const PostureDeg kPostures[] = {
    {"open_palm", {{0, 10, 5, 5}, {0, 10, 0, 0}, {0, 3, 0, 0}, {0, 8, 0, 0}, {0, 15, 0, 0}}},
    {"pointing", {{40, 30, 40, 40}, {5, 0, 5, 5}, {90, 0, 100, 60}, {90, 0, 100, 60}, {90, 0, 100, 60}}},
    {"pinching", {{25, 50, 25, 20}, {45, 0, 45, 30}, {20, 0, 20, 10}, {15, 0, 15, 10}, {10, 0, 10, 10}}},
    {"counting_two", {{45, 30, 45, 45}, {0, 10, 0, 0}, {0, 8, 0, 0}, {90, 0, 100, 60}, {90, 0, 100, 60}}},
    {"grasp_small", {{20, 45, 20, 20}, {40, 0, 50, 30}, {40, 0, 50, 30}, {40, 0, 50, 30}, {40, 0, 50, 30}}},
    {"grasp_large", {{10, 60, 10, 10}, {25, 5, 30, 20}, {25, 0, 30, 20}, {25, 5, 30, 20}, {25, 8, 30, 20}}},
    {"fist", {{50, 20, 60, 50}, {90, 0, 105, 70}, {90, 0, 105, 70}, {90, 0, 105, 70}, {90, 0, 105, 70}}},
    {"open_down", {{0, 10, 5, 5}, {0, 10, 0, 0}, {0, 3, 0, 0}, {0, 8, 0, 0}, {0, 15, 0, 0}}},
    {"open_up", {{0, 10, 5, 5}, {0, 10, 0, 0}, {0, 3, 0, 0}, {0, 8, 0, 0}, {0, 15, 0, 0}}},
};

const json& Req(const json& j, const char* key, const std::string& ctx) {
  if (!j.contains(key)) Fail(ctx, ": missing key '", key, "'");
  return j.at(key);
}

double Num(const json& j, const std::string& ctx, const std::string& key) {
  if (!j.is_number()) Fail(ctx, ": key '", key, "': expected a number");
  const double v = j.get<double>();
  if (!std::isfinite(v)) Fail(ctx, ": key '", key, "': not finite");
  return v;
}

std::vector<double> Nums(const json& j, std::size_t n, const std::string& ctx, const std::string& key) {
  if (!j.is_array() || j.size() != n)
    Fail(ctx, ": key '", key, "': expected an array of ", n, " numbers");
  std::vector<double> v(n);
  for (std::size_t i = 0; i < n; ++i) v[i] = Num(j[i], ctx, key);
  return v;
}

}  // namespace

HandPose HandSequence::PoseAt(double t) const {
  FF_CHECK(!keyframes.empty(), "HandSequence: no keyframes");
  if (t <= keyframes.front().t) return keyframes.front().pose;
  if (t >= keyframes.back().t) return keyframes.back().pose;
  auto it = std::upper_bound(keyframes.begin(), keyframes.end(), t,
                             [](double v, const HandKeyframe& k) { return v < k.t; });
  const HandKeyframe& b = *it;
  const HandKeyframe& a = *(it - 1);
  return Lerp(a.pose, b.pose, (t - a.t) / std::max(b.t - a.t, 1e-12));
}

const std::vector<std::string>& NamedPostures() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const auto& p : kPostures) n.push_back(p.name);
    return n;
  }();
  return names;
}

HandPose NamedPosture(const std::string& name, const Rigid3d& world_from_hand) {
  for (const auto& p : kPostures) {
    if (name != p.name) continue;
    HandPose pose;
    pose.posture = name;
    pose.world_from_hand = world_from_hand;
    for (int f = 0; f < kNumFingers; ++f)
      for (int k = 0; k < 4; ++k) pose.angles[f][k] = p.a[f][k] * kDeg;
    if (name == "open_down") {
      pose.world_from_hand = Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY())),
                                     world_from_hand.translation());
    } else if (name == "open_up") {
      pose.world_from_hand = Rigid3d(Eigen::Quaterniond::Identity(), world_from_hand.translation());
    }
    return pose;
  }
  std::string known;
  for (const auto& n : NamedPostures()) known += (known.empty() ? "" : ", ") + n;
  Fail("unknown posture '", name, "' (known: ", known, ")");
}

json HandSequenceToJson(const HandSequence& seq) {
  json j;
  j["hand"] = seq.shape.side == Handedness::kLeft ? "left" : "right";
  j["scale"] = seq.shape.scale;
  json frames = json::array();
  for (const auto& kf : seq.keyframes) {
    json f;
    f["t"] = kf.t;
    const Eigen::Vector3d p = kf.pose.world_from_hand.translation();
    const Eigen::Quaterniond q = kf.pose.world_from_hand.rotation();
    f["wrist_position_m"] = {p.x(), p.y(), p.z()};
    f["wrist_rotation_wxyz"] = {q.w(), q.x(), q.y(), q.z()};
    for (int fi = 0; fi < kNumFingers; ++fi) {
      json a = json::array();
      for (int k = 0; k < 4; ++k) a.push_back(kf.pose.angles[fi][k] / kDeg);
      f[FingerName(fi)] = a;
    }
    if (!kf.pose.posture.empty()) f["posture"] = kf.pose.posture;
    frames.push_back(f);
  }
  j["frames"] = frames;
  return j;
}

HandSequence HandSequenceFromJson(const json& j, const std::string& context) {
  if (!j.is_object()) Fail(context, ": expected a JSON object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it.key() != "hand" && it.key() != "scale" && it.key() != "frames")
      Fail(context, ": unknown key '", it.key(), "' (expected hand, scale, frames)");
  }
  HandSequence seq;
  const json& hand = Req(j, "hand", context);
  if (!hand.is_string() || (hand != "left" && hand != "right"))
    Fail(context, ": key 'hand': expected \"left\" or \"right\"");
  seq.shape.side = hand == "left" ? Handedness::kLeft : Handedness::kRight;
  if (j.contains("scale")) seq.shape.scale = Num(j["scale"], context, "scale");
  try {
    seq.shape.Check();
  } catch (const Error& e) {
    Fail(context, ": key 'scale': ", e.what());
  }
  const json& frames = Req(j, "frames", context);
  if (!frames.is_array() || frames.empty()) Fail(context, ": key 'frames': expected a non-empty array");
  const std::set<std::string> allowed = {"t", "wrist_position_m", "wrist_rotation_wxyz", "thumb",
                                         "index", "middle", "ring", "pinky", "posture"};
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const json& f = frames[i];
    const std::string where = context + ": frames[" + std::to_string(i) + "]";
    if (!f.is_object()) Fail(where, ": expected an object");
    for (auto it = f.begin(); it != f.end(); ++it)
      if (!allowed.count(it.key())) Fail(where, ": unknown key '", it.key(), "'");
    HandKeyframe kf;
    kf.t = Num(Req(f, "t", where), where, "t");
    const auto p = Nums(Req(f, "wrist_position_m", where), 3, where, "wrist_position_m");
    const auto q = Nums(Req(f, "wrist_rotation_wxyz", where), 4, where, "wrist_rotation_wxyz");
    const Eigen::Quaterniond quat(q[0], q[1], q[2], q[3]);
    if (quat.norm() < 1e-9) Fail(where, ": key 'wrist_rotation_wxyz': zero quaternion");
    kf.pose.world_from_hand = Rigid3d(quat.normalized(), Eigen::Vector3d(p[0], p[1], p[2]));
    for (int fi = 0; fi < kNumFingers; ++fi) {
      const auto a = Nums(Req(f, FingerName(fi), where), 4, where, FingerName(fi));
      for (int k = 0; k < 4; ++k) kf.pose.angles[fi][k] = a[k] * kDeg;
    }
    if (f.contains("posture")) {
      if (!f["posture"].is_string()) Fail(where, ": key 'posture': expected a string");
      kf.pose.posture = f["posture"].get<std::string>();
      const auto& names = NamedPostures();
      if (std::find(names.begin(), names.end(), kf.pose.posture) == names.end()) {
        try {
          NamedPosture(kf.pose.posture);
        } catch (const Error& e) {
          Fail(where, ": key 'posture': ", e.what());
        }
      }
    }
    CheckJointLimits(kf.pose, where);
    if (!seq.keyframes.empty() && kf.t < seq.keyframes.back().t)
      Fail(where, ": key 't': frames must be sorted by time (", kf.t, " < ", seq.keyframes.back().t, ")");
    seq.keyframes.push_back(std::move(kf));
  }
  return seq;
}

HandSequence ReadHandSequenceJson(const std::string& path) {
  return HandSequenceFromJson(ReadJsonFile(path), path);
}

void WriteHandSequenceJson(const std::string& path, const HandSequence& sequence) {
  WriteJsonFile(path, HandSequenceToJson(sequence));
}

void HandGeneratorOptions::Check() const {
  FF_CHECK(duration_s >= 0, "HandGeneratorOptions: duration_s must be >= 0");
  FF_CHECK(keyframe_interval_s > 0, "HandGeneratorOptions: keyframe_interval_s must be > 0");
  FF_CHECK(hold_fraction >= 0 && hold_fraction < 1, "HandGeneratorOptions: hold_fraction in [0, 1)");
  FF_CHECK(angle_variation_rad >= 0, "HandGeneratorOptions: angle_variation_rad must be >= 0");
  FF_CHECK((workspace_min.array() <= workspace_max.array()).all(),
           "HandGeneratorOptions: workspace_min must be <= workspace_max");
  for (const auto& p : postures) NamedPosture(p);
  shape.Check();
}

HandSequence GenerateHandSequence(const HandGeneratorOptions& options) {
  options.Check();
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> u01(0, 1);
  const std::vector<std::string>& names = options.postures.empty() ? NamedPostures() : options.postures;
  const int n_targets = static_cast<int>(std::ceil(options.duration_s / options.keyframe_interval_s)) + 2;
  std::vector<HandPose> targets;
  for (int k = 0; k < n_targets; ++k) {
    const std::string& name = names[static_cast<std::size_t>(u01(rng) * names.size()) % names.size()];
    Eigen::Vector3d pos;
    for (int a = 0; a < 3; ++a)
      pos[a] = options.workspace_min[a] + u01(rng) * (options.workspace_max[a] - options.workspace_min[a]);
    // Random tilt about a random horizontal axis, and a random yaw, within max_tilt_rad.
    const double axis_angle = 2 * M_PI * u01(rng);
    const Eigen::Vector3d axis(std::cos(axis_angle), std::sin(axis_angle), 0);
    const Eigen::Quaterniond tilt(Eigen::AngleAxisd(options.max_tilt_rad * u01(rng), axis));
    const Eigen::Quaterniond yaw(Eigen::AngleAxisd(options.max_tilt_rad * (2 * u01(rng) - 1),
                                                   Eigen::Vector3d::UnitZ()));
    HandPose pose = NamedPosture(name, Rigid3d(options.base_rotation, pos));
    pose.world_from_hand = Rigid3d(yaw * tilt * pose.world_from_hand.rotation(), pos);
    for (int f = 0; f < kNumFingers; ++f)
      for (int a = 0; a < 4; ++a)
        pose.angles[f][a] += options.angle_variation_rad * (2 * u01(rng) - 1);
    ClampToLimits(pose);
    targets.push_back(pose);
  }
  HandSequence seq;
  seq.shape = options.shape;
  const double dt = 1.0 / 30;
  const int samples = static_cast<int>(std::floor(options.duration_s / dt + 1e-9)) + 1;
  for (int i = 0; i < samples; ++i) {
    const double t = i * dt;
    const double seg = t / options.keyframe_interval_s;
    const int k = std::min(static_cast<int>(std::floor(seg)), n_targets - 2);
    const double u = seg - k;
    double s = 0;
    if (u > options.hold_fraction) {
      const double v = std::min(1.0, (u - options.hold_fraction) / (1 - options.hold_fraction));
      s = v * v * (3 - 2 * v);  // smoothstep: zero velocity at both ends
    }
    HandPose pose = Lerp(targets[k], targets[k + 1], s);
    seq.keyframes.push_back({t, pose});
  }
  return seq;
}

}  // namespace ff::sim
