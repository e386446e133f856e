#include "ff/digits/digits_job.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <functional>
#include <iostream>
#include <limits>
#include <map>
#include <vector>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"
#include "ff/io/json.h"
#include "ff/io/png.h"
#include "ff/sim/raycast.h"

namespace ff::digits {
namespace {

// Frames of each evaluated sequence replayed for the one-core rate (as many as bench_digits).
constexpr int kReplayFrames = 60;

constexpr double kDeg = M_PI / 180.0;

// Flexion joints scored per digit: slot 0 MCP, 1 PIP (thumb IP), 2 DIP (thumb: CMC flexion,
// counted in "all flexion" only). Indices into hand.h's angle order.
constexpr int kSlotAngle[sim::kNumFingers][3] = {{2, 3, 0}, {0, 2, 3}, {0, 2, 3}, {0, 2, 3}, {0, 2, 3}};

struct ErrorAcc {
  std::array<std::array<double, 3>, sim::kNumFingers> sum{};
  int frames = 0;
  void Add(const sim::HandPose& est, const sim::HandPose& truth) {
    for (int f = 0; f < sim::kNumFingers; ++f)
      for (int s = 0; s < 3; ++s)
        sum[f][s] += std::abs(est.angles[f][kSlotAngle[f][s]] - truth.angles[f][kSlotAngle[f][s]]) / kDeg;
    ++frames;
  }
  void Merge(const ErrorAcc& o) {
    for (int f = 0; f < sim::kNumFingers; ++f)
      for (int s = 0; s < 3; ++s) sum[f][s] += o.sum[f][s];
    frames += o.frames;
  }
  double Joint(int f, int s) const { return frames ? sum[f][s] / frames : 0.0; }
  double Mean(int slot) const {  // slot 2: DIP of the four fingers only
    double m = 0;
    int n = 0;
    for (int f = slot == 2 ? 1 : 0; f < sim::kNumFingers; ++f, ++n) m += Joint(f, slot);
    return n ? m / n : 0.0;
  }
  double All() const {
    double m = 0;
    for (int f = 0; f < sim::kNumFingers; ++f)
      for (int s = 0; s < 3; ++s) m += Joint(f, s);
    return m / (3 * sim::kNumFingers);
  }
};

struct Stats {
  ErrorAcc ik, fk;
  int gestures_scored = 0, gestures_correct = 0;
  std::map<std::string, std::pair<ErrorAcc, ErrorAcc>> per_posture;
  std::map<std::string, std::pair<int, int>> posture_gestures;
  std::array<int, sim::kNumFingers> laser_found{}, tip_found{};
  int frames = 0;
  double process_s = 0;  // wall clock of each Process() right after its render (cold caches)
  // The one-core rate: frames kept from the sequence replayed through the pipeline, this
  // thread's CPU time (as bench_digits measures it).
  int replay_frames = 0;
  double replay_cpu_s = 0;
  std::array<double, sim::kNumFingers> tip_error_px_sum{};
  std::array<int, sim::kNumFingers> tip_error_n{};
  // Per-stage breakdown (each stage given exact inputs from the ground truth):
  //   laser: observed laser point vs the model's laser centroid of the true pose (calibrated
  //          geometry, the user's true bones); counts where both / only one exist;
  //   fk_exact: FK from that exact laser point; ik_exact: IK from the exact laser point and the
  //          exact fingertip (projected true fingertip centre, its true distance).
  std::array<double, sim::kNumFingers> laser_error_m_sum{};
  std::array<int, sim::kNumFingers> laser_both{}, laser_missed{}, laser_spurious{};
  ErrorAcc fk_exact, ik_exact;
  // Pools another sequence's figures into these (every sum and count added: the pooled means
  // are over all frames of both).
  void Merge(const Stats& o) {
    ik.Merge(o.ik);
    fk.Merge(o.fk);
    gestures_scored += o.gestures_scored;
    gestures_correct += o.gestures_correct;
    for (const auto& [name, acc] : o.per_posture) {
      auto& pp = per_posture[name];
      pp.first.Merge(acc.first);
      pp.second.Merge(acc.second);
    }
    for (const auto& [name, g] : o.posture_gestures) {
      auto& pg = posture_gestures[name];
      pg.first += g.first;
      pg.second += g.second;
    }
    for (int f = 0; f < sim::kNumFingers; ++f) {
      laser_found[f] += o.laser_found[f];
      tip_found[f] += o.tip_found[f];
      tip_error_px_sum[f] += o.tip_error_px_sum[f];
      tip_error_n[f] += o.tip_error_n[f];
      laser_error_m_sum[f] += o.laser_error_m_sum[f];
      laser_both[f] += o.laser_both[f];
      laser_missed[f] += o.laser_missed[f];
      laser_spurious[f] += o.laser_spurious[f];
    }
    frames += o.frames;
    process_s += o.process_s;
    replay_frames += o.replay_frames;
    replay_cpu_s += o.replay_cpu_s;
    fk_exact.Merge(o.fk_exact);
    ik_exact.Merge(o.ik_exact);
  }
};

bool IsGesture(const std::string& name) {
  const auto& g = GestureNames();
  return std::find(g.begin(), g.end(), name) != g.end();
}

void Put(nlohmann::json& j, const std::string& prefix, const ErrorAcc& e) {
  j[prefix + "pip_error_deg_mean"] = e.Mean(1);
  j[prefix + "mcp_error_deg_mean"] = e.Mean(0);
  j[prefix + "dip_error_deg_mean"] = e.Mean(2);
  j[prefix + "all_flexion_error_deg_mean"] = e.All();
}

double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// Renders `sequence` through a sensor built from `sensor_options` and runs a pipeline built from
// `calibration`. `modify` may change each ground-truth pose before rendering (limit studies).
// With `replay` > 0 the first `replay` frames are kept and, after the sequence, replayed in
// order through the same pipeline until it has used at least 0.5 s of this thread's CPU time:
// Stats::replay_* (the pipeline's rate on one core, rendering and other processes excluded).
Stats EvaluateSequence(const sim::DigitsSensorOptions& sensor_options, const DigitsCalibration& calibration,
                       const DigitsOptions& pipeline_options, const sim::HandSequence& sequence, double rate_hz,
                       uint64_t seed, const std::function<void(sim::HandPose&)>& modify,
                       const std::function<void(int, const DigitsPipeline&, const DigitsResult&, const sim::HandPose&)>&
                           per_frame = nullptr,
                       int replay = 0) {
  sim::Scene scene = sim::DigitsBackgroundScene();
  sim::SceneTracer tracer(scene);
  sim::DigitsSensor sensor(sensor_options);
  DigitsPipeline pipeline(calibration, pipeline_options);
  Stats st;
  const double t0 = sequence.keyframes.empty() ? 0 : sequence.keyframes.front().t;
  const int n = std::max(1, static_cast<int>(std::floor(sequence.duration() * rate_hz + 1e-9)) + 1);
  sim::DigitsFrames frames;
  std::vector<sim::DigitsFrames> kept;  // for the replay
  kept.reserve(static_cast<std::size_t>(std::max(0, std::min(replay, n))));
  const Rigid3d cam_from_hand_cal = calibration.hand_from_camera.inverse();
  DigitsCalibration truth_cal = calibration;  // the user's true bones (limit study: 10 % off)
  truth_cal.shape = sequence.shape;
  Intrinsics pinhole = calibration.intrinsics;
  pinhole.distortion = Distortion();
  for (int i = 0; i < n; ++i) {
    const double t = t0 + i / rate_hz;
    sim::HandPose truth = sequence.PoseAt(t);
    if (modify) modify(truth);
    const sim::HandJoints joints = sim::ForwardKinematics(sequence.shape, truth);
    const sim::HandSurface surface = sim::BuildHandSurface(sequence.shape, joints);
    // The true fingertip sphere centre of digit f in the calibrated camera frame.
    auto TrueFingertipCam = [&](int f) {
      const std::vector<int> chain = sim::FingerChain(f);
      const Eigen::Vector3d tip_h = truth.world_from_hand.inverse() * joints.position(chain.back());
      const Eigen::Vector3d prev_h = truth.world_from_hand.inverse() * joints.position(chain[chain.size() - 2]);
      const Eigen::Vector3d c_h = tip_h - (tip_h - prev_h).normalized() * sim::FingertipRadius(sequence.shape, f);
      return Eigen::Vector3d(cam_from_hand_cal * c_h);
    };
    tracer.SetHand(&surface);
    sensor.Render(tracer, truth.world_from_hand, seed, i, t - t0, frames);
    const auto start = std::chrono::steady_clock::now();
    const DigitsResult& r = pipeline.Process(frames);
    st.process_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    ++st.frames;
    if (i < replay) kept.push_back(frames);
    st.ik.Add(r.ik_pose, truth);
    st.fk.Add(r.fk_pose, truth);
    {
      std::array<DigitAngleEstimate, kNumDigits> fk_ex, ik_ex;
      for (int f = 0; f < sim::kNumFingers; ++f) {
        Eigen::Vector3d p_true;
        const bool hit = ModelLaserPoint(truth_cal, f, truth.angles[f], pipeline_options.models.laser_ray_step_rad, p_true);
        if (hit && r.laser[f].valid) {
          st.laser_error_m_sum[f] += (r.laser[f].point_cam - p_true).norm();
          ++st.laser_both[f];
        } else if (hit) {
          ++st.laser_missed[f];
        } else if (r.laser[f].valid) {
          ++st.laser_spurious[f];
        }
        const Eigen::Vector3d tip = TrueFingertipCam(f);
        std::vector<Eigen::Vector3d> tips;
        if (tip.z() > 1e-3)
          tips.emplace_back(pinhole.fx * tip.x() / tip.z() + pinhole.cx, pinhole.fy * tip.y() / tip.z() + pinhole.cy,
                            tip.norm());
        fk_ex[f] = SolveFk(pipeline.models()[f], hit ? &p_true : nullptr);
        ik_ex[f] = SolveIk(pipeline.models()[f], pinhole, hit ? &p_true : nullptr, tips, nullptr, pipeline_options.ik);
      }
      st.fk_exact.Add(PoseFromEstimates(fk_ex), truth);
      st.ik_exact.Add(PoseFromEstimates(ik_ex), truth);
    }
    for (int f = 0; f < sim::kNumFingers; ++f) {
      st.laser_found[f] += r.laser[f].valid;
      {
        // Fingertip error against the projected true fingertip sphere centre (calibrated mount).
        const Eigen::Vector3d c = TrueFingertipCam(f);
        if (c.z() > 1e-3) {
          const Intrinsics& K = calibration.intrinsics;
          const Eigen::Vector2d d = K.Distort(Eigen::Vector2d(c.x() / c.z(), c.y() / c.z()));
          const Eigen::Vector2d px(K.fx * d.x() + K.cx, K.fy * d.y() + K.cy);
          // Detected: a fingertip peak within 10 px of the true fingertip centre; a region end
          // of this digit within 10 px of the true sphere's top (the silhouette edge it marks).
          const Eigen::Vector2d top(px.x(), px.y() - K.fy * sim::FingertipRadius(sequence.shape, f) / c.z());
          double best = std::numeric_limits<double>::infinity();
          for (const Fingertip& tp : r.tips) {
            if (tp.region_end && tp.region_digit != f) continue;
            best = std::min(best, ((tp.region_end ? top : px) - tp.peak_px).norm());
          }
          if (best < 10.0) {
            ++st.tip_found[f];
            st.tip_error_px_sum[f] += best;
            ++st.tip_error_n[f];
          }
        }
      }
    }
    const std::string label = truth.posture;
    if (!label.empty()) {
      auto& pp = st.per_posture[label];
      pp.first.Add(r.ik_pose, truth);
      pp.second.Add(r.fk_pose, truth);
      if (IsGesture(label)) {
        const bool ok = r.gesture == label;
        ++st.gestures_scored;
        st.gestures_correct += ok;
        auto& g = st.posture_gestures[label];
        ++g.first;
        g.second += ok;
      }
    }
    if (per_frame) per_frame(i, pipeline, r, truth);
  }
  if (!kept.empty()) {
    const double c0 = ThreadCpuSeconds();
    do {
      for (const sim::DigitsFrames& k : kept) pipeline.Process(k);
      st.replay_frames += static_cast<int>(kept.size());
    } while (ThreadCpuSeconds() - c0 < 0.5);
    st.replay_cpu_s = ThreadCpuSeconds() - c0;
  }
  return st;
}

// Where the error comes from: each stage measured alone (see Stats).
nlohmann::json StageBreakdown(const Stats& st) {
  nlohmann::json j;
  nlohmann::json laser, tips;
  double sum = 0;
  int both = 0;
  for (int f = 0; f < sim::kNumFingers; ++f) {
    nlohmann::json l;
    l["error_mm_mean"] = st.laser_both[f] ? 1000.0 * st.laser_error_m_sum[f] / st.laser_both[f] : 0.0;
    l["frames_both"] = st.laser_both[f];
    l["frames_missed"] = st.laser_missed[f];      // the true pose meets the laser, none detected
    l["frames_spurious"] = st.laser_spurious[f];  // detected, the true pose misses the laser
    laser[sim::FingerName(f)] = l;
    sum += st.laser_error_m_sum[f];
    both += st.laser_both[f];
    nlohmann::json t;
    t["detected"] = st.frames ? static_cast<double>(st.tip_found[f]) / st.frames : 0.0;
    t["error_px_mean"] = st.tip_error_n[f] ? st.tip_error_px_sum[f] / st.tip_error_n[f] : 0.0;
    tips[sim::FingerName(f)] = t;
  }
  laser["all_error_mm_mean"] = both ? 1000.0 * sum / both : 0.0;
  j["laser_point_vs_model_of_true_pose"] = laser;
  j["fingertip_detection"] = tips;
  nlohmann::json fk, ik;
  Put(fk, "", st.fk_exact);
  Put(ik, "", st.ik_exact);
  for (int f = 0; f < sim::kNumFingers; ++f) {
    fk["pip_error_deg_per_finger"][sim::FingerName(f)] = st.fk_exact.Joint(f, 1);
    ik["pip_error_deg_per_finger"][sim::FingerName(f)] = st.ik_exact.Joint(f, 1);
    ik["dip_error_deg_per_finger"][sim::FingerName(f)] = st.ik_exact.Joint(f, 2);
  }
  j["fk_given_exact_laser_point"] = fk;
  j["ik_given_exact_laser_point_and_fingertip"] = ik;
  j["note"] =
      "each stage alone: the laser detector against the model laser centroid of the true pose; FK and IK fed "
      "exact inputs (that centroid, the projected true fingertip centre at its true distance)";
  return j;
}

nlohmann::json Brief(const Stats& st) {
  nlohmann::json j;
  Put(j, "", st.ik);
  Put(j, "fk_", st.fk);
  j["gesture_accuracy"] = st.gestures_scored ? static_cast<double>(st.gestures_correct) / st.gestures_scored : 0.0;
  j["frames"] = st.frames;
  return j;
}

nlohmann::json AnglesDeg(const sim::HandPose& p) {
  nlohmann::json j;
  for (int f = 0; f < sim::kNumFingers; ++f) {
    std::vector<double> a;
    for (int k = 0; k < 4; ++k) a.push_back(p.angles[f][k] / kDeg);
    j[sim::FingerName(f)] = a;
  }
  return j;
}

void SetPixel(Image<Rgb8>& img, int x, int y, Rgb8 c) {
  if (img.contains(x, y)) img(x, y) = c;
}

void DrawLine(Image<Rgb8>& img, Eigen::Vector2d a, Eigen::Vector2d b, Rgb8 c) {
  const int steps = static_cast<int>(std::ceil(std::max(std::abs(b.x() - a.x()), std::abs(b.y() - a.y())))) + 1;
  if (steps > 4000) return;
  for (int i = 0; i <= steps; ++i) {
    const Eigen::Vector2d p = a + (b - a) * (static_cast<double>(i) / steps);
    SetPixel(img, static_cast<int>(std::lround(p.x())), static_cast<int>(std::lround(p.y())), c);
  }
}

sim::HandSequence LoadSequence(const std::string& poses, double duration_s, uint64_t seed) {
  if (poses.empty() || poses == "builtin") return BuiltinDigitsSequence(duration_s, seed);
  sim::HandSequence seq = sim::ReadHandSequenceJson(poses);
  FF_CHECK(!seq.keyframes.empty(), "digits: pose file ", poses, " has no frames");
  return seq;
}

nlohmann::json CalibrationJson(const SimulatedCalibration& c) {
  nlohmann::json j;
  j["intrinsics_rms_px"] = c.intrinsics.rms_px;
  j["intrinsics_views"] = c.intrinsics.views_used;
  j["fx"] = c.calibration.intrinsics.fx;
  j["fy"] = c.calibration.intrinsics.fy;
  j["cx"] = c.calibration.intrinsics.cx;
  j["cy"] = c.calibration.intrinsics.cy;
  j["k1"] = c.calibration.intrinsics.distortion.k1;
  j["k2"] = c.calibration.intrinsics.distortion.k2;
  j["laser_plane_rms_mm"] = c.laser.rms_m * 1000;
  j["laser_plane_views"] = c.laser.views_used;
  j["laser_plane_normal_error_deg"] = c.plane_normal_error_deg;
  j["laser_plane_offset_error_mm"] = c.plane_offset_error_mm;
  return j;
}

}  // namespace

void CalibrationSessionOptions::Check() const {
  FF_CHECK(views >= 3, "digits calibration: need at least 3 target views, got ", views);
  target.Check();
}

void DigitsEvalOptions::Check() const {
  FF_CHECK(!out_dir.empty(), "digits eval: --out is required");
  FF_CHECK(duration_s > 0 && std::isfinite(duration_s), "digits eval: duration must be > 0 s, got ", duration_s);
  FF_CHECK(rate_hz > 0 && rate_hz <= 1000, "digits eval: rate must be in (0, 1000] Hz, got ", rate_hz);
  FF_CHECK(limit_duration_s > 0, "digits eval: limit duration must be > 0 s");
  for (std::size_t i = 0; i < seeds.size(); ++i)
    for (std::size_t k = 0; k < i; ++k)
      FF_CHECK(seeds[i] != seeds[k], "digits eval: seed ", seeds[i], " is listed twice in --seeds");
  sensor.Check();
  pipeline.Check();
  calibration.Check();
}

void DigitsRunOptions::Check() const {
  FF_CHECK(!input.empty(), "digits run: --input is required (a pose file or 'builtin')");
  FF_CHECK(!out_dir.empty(), "digits run: --out is required");
  FF_CHECK(rate_hz > 0 && rate_hz <= 1000, "digits run: rate must be in (0, 1000] Hz, got ", rate_hz);
  FF_CHECK(duration_s > 0 && std::isfinite(duration_s), "digits run: duration must be > 0 s, got ", duration_s);
  FF_CHECK(overlay_every >= 0, "digits run: overlay_every must be >= 0");
  sensor.Check();
  pipeline.Check();
  calibration.Check();
}

SimulatedCalibration CalibrateSimulatedDevice(const sim::DigitsSensorOptions& sensor_options,
                                              const sim::HandShape& user, const CalibrationSessionOptions& options) {
  options.Check();
  // Calibration happens indoors without sunlight.
  sim::DigitsSensorOptions so = sensor_options;
  so.sun_dn = 0;
  sim::DigitsSensor sensor(so);
  const std::vector<Rigid3d> poses =
      CalibrationTargetPoses(options.target, options.views, so.laser_origin_cam(), so.laser_center_dir_cam());
  std::vector<sim::DigitsFrames> views(poses.size());
  std::vector<Image<uint8_t>> led;
  for (std::size_t i = 0; i < poses.size(); ++i) {
    sensor.RenderTarget(options.target, poses[i], options.seed, static_cast<int64_t>(i), views[i]);
    led.push_back(views[i].led);
  }
  SimulatedCalibration out;
  out.intrinsics = CalibrateIntrinsics(led, options.target);
  out.laser = CalibrateLaserPlane(views, options.target, out.intrinsics.intrinsics);
  DigitsCalibration& c = out.calibration;
  c.intrinsics = out.intrinsics.intrinsics;
  c.laser_plane = out.laser.plane;
  // Orient the fitted normal like the design's for a comparable report.
  const Eigen::Vector4d truth = so.laser_plane_cam();
  if (c.laser_plane.normal.dot(truth.head<3>()) < 0) {
    c.laser_plane.normal = -c.laser_plane.normal;
    c.laser_plane.d = -c.laser_plane.d;
  }
  out.plane_normal_error_deg =
      std::acos(std::clamp(c.laser_plane.normal.dot(truth.head<3>()), -1.0, 1.0)) / kDeg;
  out.plane_offset_error_mm = std::abs(c.laser_plane.d - truth.w()) * 1000;
  // The fan apex from the mechanical design, projected onto the calibrated plane.
  const Eigen::Vector3d o = so.laser_origin_cam();
  c.laser_origin_cam = o - c.laser_plane.SignedDistance(o) * c.laser_plane.normal;
  c.hand_from_camera = so.hand_from_camera_straight();
  c.shape = user;
  // LED constant: the design's LED power (DN at 10 cm) x skin reflectance, as DN m^2.
  c.led_k_dn_m2 = so.led_dn * so.skin_ir_reflectance * 0.01;
  return out;
}

sim::HandSequence BuiltinDigitsSequence(double duration_s, uint64_t seed) {
  sim::HandGeneratorOptions g;
  g.duration_s = duration_s;
  g.keyframe_interval_s = 1.0;
  g.hold_fraction = 0.7;
  g.angle_variation_rad = 6.0 * kDeg;
  g.postures = GestureNames();
  g.seed = seed;
  return sim::GenerateHandSequence(g);
}

nlohmann::json RunDigitsEval(const DigitsEvalOptions& options) {
  options.Check();
  const std::vector<uint64_t> seeds = options.seeds.empty() ? std::vector<uint64_t>{options.seed} : options.seeds;
  // Read and check the input before anything is written.
  const sim::HandSequence seq = LoadSequence(options.poses_path, options.duration_s, seeds.front());
  const SimulatedCalibration cal = CalibrateSimulatedDevice(options.sensor, seq.shape, options.calibration);
  EnsureDirectory(options.out_dir);
  std::cerr << "digits eval: calibrated (intrinsics rms " << cal.intrinsics.rms_px << " px, laser plane "
            << cal.plane_normal_error_deg << " deg / " << cal.plane_offset_error_mm << " mm)\n";
  // Each seed draws its own built-in sequence and sensor noise (a pose file: the same poses,
  // other noise); the top-level figures pool all frames, `per_seed` has each run's own.
  Stats st;
  nlohmann::json per_seed = nlohmann::json::array();
  for (std::size_t k = 0; k < seeds.size(); ++k) {
    const sim::HandSequence s = k == 0 ? seq : LoadSequence(options.poses_path, options.duration_s, seeds[k]);
    // One user, one calibration: the calibration depends on the device and the user's bones,
    // not on the sequence (the built-in hand does not change with the seed).
    const bool same_user = s.shape.side == seq.shape.side && s.shape.scale == seq.shape.scale &&
                           s.shape.bone_lengths_m == seq.shape.bone_lengths_m;
    const SimulatedCalibration c =
        same_user ? cal : CalibrateSimulatedDevice(options.sensor, s.shape, options.calibration);
    if (seeds.size() > 1) std::cerr << "digits eval: seed " << seeds[k] << "\n";
    const Stats ss =
        EvaluateSequence(options.sensor, c.calibration, options.pipeline, s, options.rate_hz, seeds[k], nullptr,
                         nullptr, kReplayFrames);
    if (seeds.size() > 1) {
      nlohmann::json e = Brief(ss);
      e["seed"] = seeds[k];
      for (int f = 0; f < sim::kNumFingers; ++f) e["pip_error_deg_per_finger"][sim::FingerName(f)] = ss.ik.Joint(f, 1);
      for (const auto& [name, acc] : ss.per_posture) e["pip_error_deg_per_posture"][name] = acc.first.Mean(1);
      e["targets_met"] = {{"pip", ss.ik.Mean(1) <= 5.0},
                          {"all_flexion", ss.ik.All() <= 6.5},
                          {"gesture", e["gesture_accuracy"].get<double>() >= 0.97}};
      per_seed.push_back(e);
    }
    st.Merge(ss);
  }
  nlohmann::json j;
  j["poses"] = options.poses_path.empty() ? "builtin" : options.poses_path;
  j["seeds"] = seeds;
  if (seeds.size() > 1) j["per_seed"] = per_seed;
  j["frames"] = st.frames;
  Put(j, "", st.ik);
  Put(j, "fk_", st.fk);
  j["gesture_accuracy"] = st.gestures_scored ? static_cast<double>(st.gestures_correct) / st.gestures_scored : 0.0;
  j["gesture_frames_scored"] = st.gestures_scored;
  // The target's figure: one core, the pipeline alone (Stats::replay_*); the in-loop wall
  // clock (each frame right after its render, caches cold, other processes in the way) beside it.
  j["frames_per_s"] = st.replay_cpu_s > 0 ? st.replay_frames / st.replay_cpu_s : 0.0;
  j["pipeline_ms_per_frame"] = st.replay_frames ? 1000.0 * st.replay_cpu_s / st.replay_frames : 0.0;
  j["frames_per_s_in_loop"] = st.process_s > 0 ? st.frames / st.process_s : 0.0;
  nlohmann::json per_finger;
  for (int f = 0; f < sim::kNumFingers; ++f) {
    nlohmann::json pf;
    pf["pip_error_deg"] = st.ik.Joint(f, 1);
    pf["mcp_error_deg"] = st.ik.Joint(f, 0);
    pf["fk_pip_error_deg"] = st.fk.Joint(f, 1);
    pf["fk_mcp_error_deg"] = st.fk.Joint(f, 0);
    if (f == sim::kThumb) {
      pf["cmc_flex_error_deg"] = st.ik.Joint(f, 2);
      pf["fk_cmc_flex_error_deg"] = st.fk.Joint(f, 2);
    } else {
      pf["dip_error_deg"] = st.ik.Joint(f, 2);
      pf["fk_dip_error_deg"] = st.fk.Joint(f, 2);
    }
    pf["laser_detected"] = st.frames ? static_cast<double>(st.laser_found[f]) / st.frames : 0.0;
    pf["fingertip_detected"] = st.frames ? static_cast<double>(st.tip_found[f]) / st.frames : 0.0;
    pf["fingertip_error_px"] = st.tip_error_n[f] ? st.tip_error_px_sum[f] / st.tip_error_n[f] : 0.0;  // detected ones
    per_finger[sim::FingerName(f)] = pf;
  }
  j["per_finger"] = per_finger;
  j["stage_breakdown"] = StageBreakdown(st);
  nlohmann::json per_posture = nlohmann::json::object();
  for (const auto& [name, acc] : st.per_posture) {
    nlohmann::json p;
    p["frames"] = acc.first.frames;
    Put(p, "", acc.first);
    Put(p, "fk_", acc.second);
    nlohmann::json pip;
    for (int f = 0; f < sim::kNumFingers; ++f) pip[sim::FingerName(f)] = acc.first.Joint(f, 1);
    p["pip_error_deg_per_finger"] = pip;
    const auto g = st.posture_gestures.find(name);
    if (g != st.posture_gestures.end() && g->second.first > 0)
      p["gesture_accuracy"] = static_cast<double>(g->second.second) / g->second.first;
    per_posture[name] = p;
  }
  j["per_posture"] = per_posture;
  j["calibration"] = CalibrationJson(cal);
  nlohmann::json cubic;
  DigitsPipeline probe(cal.calibration, options.pipeline);
  for (int f = 0; f < sim::kNumFingers; ++f) {
    const auto& c = probe.models()[f].fk_cubic;
    cubic[sim::FingerName(f)] = {c[0], c[1], c[2], c[3]};
  }
  j["fk_cubic_pip_deg_of_laser_cm"] = cubic;
  j["targets"] = {{"pip_error_deg_mean_max", 5.0},
                  {"all_flexion_error_deg_mean_max", 6.5},
                  {"gesture_accuracy_min", 0.97},
                  {"frames_per_s_min", 1000.0}};
  j["targets_met"] = {{"pip", st.ik.Mean(1) <= 5.0},
                      {"all_flexion", st.ik.All() <= 6.5},
                      {"gesture", j["gesture_accuracy"].get<double>() >= 0.97},
                      {"frames_per_s", j["frames_per_s"].get<double>() >= 1000.0}};
  j["machine_note"] =
      "frames_per_s: Process() alone on one thread, by its CPU time, over the first frames of each sequence "
      "replayed (rendering excluded); frames_per_s_in_loop: wall clock of each frame right after its render";

  if (options.limits) {
    const sim::HandSequence lseq = BuiltinDigitsSequence(options.limit_duration_s, seeds.front() + 17);
    const SimulatedCalibration lcal = CalibrateSimulatedDevice(options.sensor, lseq.shape, options.calibration);
    nlohmann::json limits;
    auto study = [&](const std::string& name, const std::string& what, sim::DigitsSensorOptions so,
                     const DigitsCalibration& c, const sim::HandSequence& s,
                     const std::function<void(sim::HandPose&)>& modify) {
      std::cerr << "digits eval: limit study " << name << "\n";
      const Stats ls = EvaluateSequence(so, c, options.pipeline, s, options.rate_hz, seeds.front() + 5, modify);
      nlohmann::json e = Brief(ls);
      e["condition"] = what;
      limits[name] = e;
    };
    study("baseline", "the same short sequence without any change", options.sensor, lcal.calibration, lseq, nullptr);
    study("crossed_fingers", "index and middle crossed (index abduction -25 deg, middle +25 deg, both flexed 20 deg)",
          options.sensor, lcal.calibration, lseq, [](sim::HandPose& p) {
            p.angles[sim::kIndex][1] = -25 * kDeg;
            p.angles[sim::kMiddle][1] = 25 * kDeg;
            p.angles[sim::kIndex][0] = std::max(p.angles[sim::kIndex][0], 20 * kDeg);
            p.angles[sim::kMiddle][0] = std::max(p.angles[sim::kMiddle][0], 20 * kDeg);
          });
    {
      sim::DigitsSensorOptions so = options.sensor;
      so.wrist_flexion_rad = -20 * kDeg;
      study("flat_hand", "wrist extended 20 deg (hand bent back: flat / hyper-extended)", so, lcal.calibration, lseq,
            nullptr);
      so.wrist_flexion_rad = 20 * kDeg;
      study("over_arched_hand", "wrist flexed 20 deg (hand arched toward the palm)", so, lcal.calibration, lseq,
            nullptr);
    }
    {
      sim::DigitsSensorOptions so = options.sensor;
      so.camera_in_hand_m.x() += 0.005;
      study("remount_5mm", "device re-mounted 5 mm sideways without re-calibrating the mount", so, lcal.calibration,
            lseq, nullptr);
    }
    {
      sim::HandSequence s = lseq;
      for (auto& bones : s.shape.bone_lengths_m)
        for (double& b : bones) b *= 1.1;
      study("bone_lengths_10pct", "the user's bones 10 % longer than the calibrated lengths", options.sensor,
            lcal.calibration, s, nullptr);
    }
    {
      sim::DigitsSensorOptions so = options.sensor;
      so.sun_dn = 180;
      so.ambient_dn = 40;
      study("strong_ambient_ir", "direct sunlight (180 DN) and bright room IR (40 DN) on the hand", so,
            lcal.calibration, lseq, nullptr);
    }
    j["limits"] = limits;
  }
  WriteJsonFile(options.out_dir + "/summary.json", j);
  return j;
}

Image<Rgb8> DrawOverlay(const DigitsPipeline& pipeline, const DigitsResult& r) {
  const Image<uint8_t>& led = pipeline.led_image();
  Image<Rgb8> img(led.width(), led.height());
  for (int y = 0; y < led.height(); ++y)
    for (int x = 0; x < led.width(); ++x) {
      const uint8_t v = led(x, y);
      const uint8_t l = pipeline.laser_image()(x, y);
      img(x, y) = Rgb8{static_cast<uint8_t>(std::max(v, l)), v, v};
    }
  const int factor = static_cast<int>(led.width() / std::max(1, pipeline.led_small().width()));
  const Rgb8 blue{60, 120, 255}, yellow{255, 230, 0}, red{255, 40, 40}, green{40, 255, 80}, magenta{255, 0, 255};
  for (int s = 0; s < kNumSeams; ++s)
    for (int y = 0; y + 1 < r.seams.rows; ++y) {
      const Eigen::Vector2d a((r.seams.at(s, y) + 0.5) * factor - 0.5, (y + 0.5) * factor - 0.5);
      const Eigen::Vector2d b((r.seams.at(s, y + 1) + 0.5) * factor - 0.5, (y + 1.5) * factor - 0.5);
      DrawLine(img, a, b, blue);
    }
  for (const Valley& v : r.valleys) {
    const int cx = (v.point.x() * 2 + 1) * factor / 2, cy = (v.point.y() * 2 + 1) * factor / 2;
    for (int dy = -3; dy <= 3; ++dy)
      for (int dx = -3; dx <= 3; ++dx) SetPixel(img, cx + dx, cy + dy, yellow);
  }
  for (const LaserPoint& p : r.laser) {
    if (!p.valid) continue;
    const Eigen::Vector2d c = p.centroid_px;
    DrawLine(img, c + Eigen::Vector2d(-6, -6), c + Eigen::Vector2d(6, 6), red);
    DrawLine(img, c + Eigen::Vector2d(-6, 6), c + Eigen::Vector2d(6, -6), red);
  }
  for (const Fingertip& t : r.tips) {
    if (!t.valid) continue;
    for (int k = 0; k < 48; ++k) {
      const double a = 2 * M_PI * k / 48;
      SetPixel(img, static_cast<int>(std::lround(t.peak_px.x() + 8 * std::cos(a))),
               static_cast<int>(std::lround(t.peak_px.y() + 8 * std::sin(a))), green);
    }
  }
  // The posed skeleton (wrist frame) through the calibrated mount and lens.
  const DigitsCalibration& cal = pipeline.calibration();
  const Rigid3d cam_from_hand = cal.hand_from_camera.inverse();
  auto project = [&](int joint, Eigen::Vector2d& px) {
    const Eigen::Vector3d p = cam_from_hand * r.joints.position(joint);
    if (p.z() < 0.01) return false;
    const Eigen::Vector2d d = cal.intrinsics.Distort(Eigen::Vector2d(p.x() / p.z(), p.y() / p.z()));
    px = Eigen::Vector2d(cal.intrinsics.fx * d.x() + cal.intrinsics.cx, cal.intrinsics.fy * d.y() + cal.intrinsics.cy);
    return true;
  };
  for (int f = 0; f < sim::kNumFingers; ++f) {
    std::vector<int> chain = sim::FingerChain(f);
    chain.insert(chain.begin(), sim::kXrWrist);
    for (std::size_t k = 0; k + 1 < chain.size(); ++k) {
      Eigen::Vector2d a, b;
      if (project(chain[k], a) && project(chain[k + 1], b)) DrawLine(img, a, b, magenta);
    }
  }
  return img;
}

nlohmann::json RunDigitsRun(const DigitsRunOptions& options) {
  options.Check();
  // Read and check the input before anything is written.
  const sim::HandSequence seq = LoadSequence(options.input, options.duration_s, options.seed);
  const SimulatedCalibration cal = CalibrateSimulatedDevice(options.sensor, seq.shape, options.calibration);
  EnsureDirectory(options.out_dir);
  if (options.overlay_every > 0) EnsureDirectory(options.out_dir + "/overlays");
  sim::HandSequence out_seq;
  out_seq.shape = seq.shape;
  nlohmann::json frames = nlohmann::json::array();
  int overlays = 0;
  const double t0 = seq.keyframes.front().t;
  const Stats st = EvaluateSequence(
      options.sensor, cal.calibration, options.pipeline, seq, options.rate_hz, options.seed, nullptr,
      [&](int i, const DigitsPipeline& pipeline, const DigitsResult& r, const sim::HandPose& truth) {
        const double t = t0 + i / options.rate_hz;
        sim::HandPose pose = r.ik_pose;
        pose.posture = r.gesture;
        out_seq.keyframes.push_back({t, pose});
        nlohmann::json f;
        f["t"] = t;
        f["gesture"] = r.gesture;
        f["pinch"] = r.pinch;
        f["angles_deg"] = AnglesDeg(r.ik_pose);
        f["fk_angles_deg"] = AnglesDeg(r.fk_pose);
        f["truth_angles_deg"] = AnglesDeg(truth);
        f["truth_posture"] = truth.posture;
        const Eigen::Quaterniond& q = r.world_from_forearm;
        f["forearm_rotation_wxyz"] = {q.w(), q.x(), q.y(), q.z()};
        nlohmann::json joints = nlohmann::json::object();
        for (int k = 0; k < sim::kNumHandJoints; ++k) {
          const Eigen::Vector3d p = r.joints.position(k);
          joints[sim::HandJointName(k)] = {p.x(), p.y(), p.z()};
        }
        f["joints_wrist_m"] = joints;
        nlohmann::json laser = nlohmann::json::object(), tips = nlohmann::json::array();
        for (int d = 0; d < kNumDigits; ++d)
          if (r.laser[d].valid)
            laser[sim::FingerName(d)] = {r.laser[d].point_cam.x(), r.laser[d].point_cam.y(), r.laser[d].point_cam.z()};
        for (const Fingertip& tp : r.tips) tips.push_back({tp.peak_px.x(), tp.peak_px.y()});
        f["laser_points_cam_m"] = laser;
        f["fingertips_px"] = tips;
        frames.push_back(f);
        if (options.overlay_every > 0 && i % options.overlay_every == 0) {
          char name[64];
          std::snprintf(name, sizeof(name), "/overlays/frame_%06d.png", i);
          WritePngRgb(options.out_dir + name, DrawOverlay(pipeline, r).view());
          ++overlays;
        }
      });
  // The simulator pose format keeps the forearm orientation as the wrist rotation.
  for (auto& kf : out_seq.keyframes) kf.pose.world_from_hand = Rigid3d(kf.pose.world_from_hand.rotation(), Eigen::Vector3d::Zero());
  sim::WriteHandSequenceJson(options.out_dir + "/poses.json", out_seq);
  WriteJsonFile(options.out_dir + "/frames.json", nlohmann::json{{"frames", frames}});
  nlohmann::json j = Brief(st);
  j["overlays"] = overlays;
  j["calibration"] = CalibrationJson(cal);
  j["frames_per_s"] = st.process_s > 0 ? st.frames / st.process_s : 0.0;
  return j;
}

}  // namespace ff::digits
