#include "ff/retrodepth/depth_eval.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <random>

#include <opencv2/calib3d.hpp>

#include "ff/core/error.h"
#include "ff/core/image_cv.h"
#include "ff/io/atomic_file.h"
#include "ff/io/json.h"
#include "ff/io/png.h"
#include "ff/retrodepth/user_tasks.h"
#include "ff/sim/hand.h"
#include "ff/sim/hand_sequence.h"
#include "ff/sim/raycast.h"

namespace ff::retrodepth {
namespace {

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

// One point whose rim depth is wanted: the boundary pixel and the side its outside lies on.
struct Probe {
  int contour, index;
  int x, y, sx;
  float gt_center_z = 0;  // depth of the ray through the boundary pixel's centre
  float gt_rim_z = 0;     // depth of the rim on this scanline
  bool ok = false;
};

// Casts rays through rectified pixels (u[i], v[i]) (i < n) and reports object id and depth.
void CastRect(const sim::SceneTracer& tracer, const Rigid3d& world_from_rect, const Intrinsics& K,
              const float* u, const float* v, int n, uint16_t* id, float* z) {
  sim::RayPacket16 rays;
  sim::HitPacket16 hits;
  const Eigen::Matrix3f R = world_from_rect.rotation_matrix().cast<float>();
  const Eigen::Vector3f o = world_from_rect.translation().cast<float>();
  for (int i = 0; i < 16; ++i) {
    const int k = std::min(i, n - 1);
    const Eigen::Vector3f d = R * Eigen::Vector3f(static_cast<float>((u[k] - K.cx) / K.fx),
                                                  static_cast<float>((v[k] - K.cy) / K.fy), 1.f);
    rays.Set(i, o, d, i < n);
  }
  tracer.Intersect16(rays, hits);
  sim::HitInfo info;
  for (int i = 0; i < n; ++i) {
    Eigen::Vector3f normal;
    if (tracer.Decode(hits, i, info, normal)) {
      id[i] = info.object_id;
      z[i] = hits.t[i];  // the ray has z = 1 in the rectified frame
    } else {
      id[i] = 0;
      z[i] = 0;
    }
  }
}

// Ground truth for `probes` (the hand has object id `hand_id`): bisection along the scanline.
void RimDepths(const sim::SceneTracer& tracer, const Rigid3d& world_from_rect, const Intrinsics& K,
               uint16_t hand_id, std::vector<Probe>& probes) {
  for (size_t p0 = 0; p0 < probes.size(); p0 += 16) {
    const int n = static_cast<int>(std::min<size_t>(16, probes.size() - p0));
    float u[16], v[16], z[16], lo[16], hi[16], zlo[16];
    uint16_t id[16];
    bool ok[16];
    for (int i = 0; i < n; ++i) {
      const Probe& p = probes[p0 + i];
      u[i] = static_cast<float>(p.x);
      v[i] = static_cast<float>(p.y);
    }
    CastRect(tracer, world_from_rect, K, u, v, n, id, z);
    for (int i = 0; i < n; ++i) {
      ok[i] = id[i] == hand_id;
      lo[i] = u[i];
      zlo[i] = z[i];
      probes[p0 + i].gt_center_z = z[i];
      u[i] = static_cast<float>(probes[p0 + i].x + probes[p0 + i].sx);
      hi[i] = u[i];
    }
    CastRect(tracer, world_from_rect, K, u, v, n, id, z);
    for (int i = 0; i < n; ++i) ok[i] = ok[i] && id[i] != hand_id;
    for (int step = 0; step < 16; ++step) {
      for (int i = 0; i < n; ++i) u[i] = 0.5f * (lo[i] + hi[i]);
      CastRect(tracer, world_from_rect, K, u, v, n, id, z);
      for (int i = 0; i < n; ++i) {
        if (id[i] == hand_id) {
          lo[i] = u[i];
          zlo[i] = z[i];
        } else {
          hi[i] = u[i];
        }
      }
    }
    for (int i = 0; i < n; ++i) {
      probes[p0 + i].ok = ok[i];
      probes[p0 + i].gt_rim_z = zlo[i];
    }
  }
}

void DrawOverlay(const Image<uint8_t>& grey, const RetroDepthFrame& frame, Image<Rgb8>& out) {
  out.resize(grey.width(), grey.height());
  for (int y = 0; y < grey.height(); ++y) {
    for (int x = 0; x < grey.width(); ++x) {
      const uint8_t g = static_cast<uint8_t>(grey(x, y) / 2);
      out(x, y) = Rgb8{g, g, g};
    }
  }
  for (const Contour3D& c : frame.widgets) {
    for (const Eigen::Vector2i& p : c.contour.pixels) out(p.x(), p.y()) = Rgb8{0, 255, 0};
  }
  float zmin = 1e9f, zmax = -1e9f;
  for (const Contour3D& c : frame.foreground) {
    for (float z : c.depth_m) {
      if (!std::isnan(z)) zmin = std::min(zmin, z), zmax = std::max(zmax, z);
    }
  }
  for (const Contour3D& c : frame.foreground) {
    for (int i = 0; i < c.contour.size(); ++i) {
      const Eigen::Vector2i& p = c.contour.pixels[i];
      const float z = c.depth_m[i];
      if (std::isnan(z)) {
        out(p.x(), p.y()) = Rgb8{255, 255, 255};
        continue;
      }
      const float t = zmax > zmin ? (z - zmin) / (zmax - zmin) : 0.f;
      out(p.x(), p.y()) =
          Rgb8{static_cast<uint8_t>(255 * (1 - t)), 64, static_cast<uint8_t>(255 * t)};
    }
  }
}

}  // namespace

namespace {
// The hand-state evaluation's options with the depth evaluation's rig height and hand distance.
HandEvalOptions HandsOf(const DepthEvalOptions& options) {
  HandEvalOptions hands = options.hands;
  hands.train.placement.rig_height_m = options.rig_height_m;
  hands.train.placement.hand_distance_m = options.hand_distance_m;
  return hands;
}

// A file about to be written: not a folder, in a folder that exists.
void CheckOutputFile(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  FF_CHECK(!fs::is_directory(path, ec), path, ": is a directory");
  const fs::path parent = fs::path(path).parent_path();
  FF_CHECK(parent.empty() || fs::is_directory(parent, ec), path, ": folder ", parent.string(),
           " does not exist");
}
}  // namespace

nlohmann::json RunRetroDepthTrain(const std::string& out_path, const DepthEvalOptions& options) {
  options.Check();
  FF_CHECK(!out_path.empty(), "retrodepth train: no output path");
  const HandEvalOptions hands = HandsOf(options);
  hands.Check();
  CheckOutputFile(out_path);  // before the minute of training
  const sim::IrStereoRig rig(options.sensor);
  const StereoCalibration calibration = CalibrateSimulatedRig(rig, options.board);
  int contours = 0;
  double generate_s = 0, train_s = 0;
  const HandClassifier classifier = TrainHandClassifier(hands.train, hands.classifier, calibration,
                                                        &contours, &generate_s, &train_s);
  classifier.Save(out_path);
  int nodes = 0;
  for (const forest::Tree& t : classifier.forest().trees()) {
    nodes += static_cast<int>(t.nodes.size());
  }
  return {{"forest", out_path},
          {"states", classifier.states()},
          {"training_contours", contours},
          {"poses_per_state", hands.train.poses_per_state},
          {"seed", hands.train.seed},
          {"trees", classifier.forest().trees().size()},
          {"nodes", nodes},
          {"generate_s", generate_s},
          {"train_s", train_s}};
}

void DepthEvalOptions::Check() const {
  FF_CHECK(trials >= 1 && trials <= 10000, "DepthEvalOptions: trials must be in 1..10000");
  FF_CHECK(hand_distance_m > 0.15 && hand_distance_m < rig_height_m - 0.05,
           "DepthEvalOptions: hand_distance_m must be in (0.15, rig_height_m - 0.05) m");
  FF_CHECK(rig_height_m > 0.2 && rig_height_m < 2,
           "DepthEvalOptions: rig_height_m must be in (0.2, 2) m");
  FF_CHECK(!postures.empty(), "DepthEvalOptions: postures must not be empty");
  for (const std::string& p : postures) sim::NamedPosture(p);  // throws on an unknown name
  FF_CHECK(angle_jitter_rad >= 0 && angle_jitter_rad < 0.5,
           "DepthEvalOptions: angle_jitter_rad in [0, 0.5)");
  FF_CHECK(speed_repeats >= 1 && speed_repeats <= 10000,
           "DepthEvalOptions: speed_repeats in 1..10000");
  sensor.Check();
  board.Check();
  pipeline.Check();
  if (hand_states) HandsOf(*this).Check();
}

sim::HandPose DepthEvalHandPose(const DepthEvalOptions& options, int index) {
  std::mt19937_64 rng(options.seed * 1000003ull + static_cast<uint64_t>(index));
  std::uniform_real_distribution<double> u(-1, 1);
  const std::string& name = options.postures[index % options.postures.size()];
  const sim::RetroDepthSceneOptions scene;
  const Eigen::Vector2d c = sim::LargeSheetCenter();
  // Palm down, fingers along world +y, wrist south of the sheet centre so the hand's silhouette
  // stays inside the sheet in both views.
  const Eigen::Vector3d wrist(
      c.x() + 0.03 * u(rng), c.y() - 0.075 + 0.015 * u(rng),
      scene.table_height_m + options.rig_height_m - options.hand_distance_m);
  const Eigen::Quaterniond yaw(Eigen::AngleAxisd(0.25 * u(rng), Eigen::Vector3d::UnitZ()));
  const Eigen::Quaterniond palm_down(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()));
  sim::HandPose pose = sim::NamedPosture(name, Rigid3d(palm_down, wrist));
  pose.world_from_hand = Rigid3d(yaw * pose.world_from_hand.rotation(), wrist);
  for (auto& finger : pose.angles) {
    for (double& a : finger) a += options.angle_jitter_rad * u(rng);
  }
  sim::ClampToLimits(pose);
  pose.posture = name;
  return pose;
}

DepthEvalResult EvaluateContourDepth(const DepthEvalOptions& options) {
  options.Check();
  DepthEvalResult result;
  const sim::IrStereoRig rig(options.sensor);
  result.calibration = options.exact_calibration
                           ? RectifyStereo(rig.left_intrinsics(), rig.right_intrinsics(),
                                           rig.left_from_right().inverse())
                           : CalibrateSimulatedRig(rig, options.board);
  const StereoCalibration& calib = result.calibration;
  const StereoRectifier rectifier(calib);
  RetroDepth retro(calib.rectified, calib.baseline_m, options.pipeline);

  const sim::RetroDepthSceneOptions scene_options;
  const sim::Scene scene = sim::RetroDepthTableScene(scene_options);
  sim::SceneTracer tracer(scene);
  const Rigid3d world_from_left = sim::RigAboveTable(scene_options.table_height_m,
                                                     options.rig_height_m, sim::LargeSheetCenter());
  // The rectified left camera: rect_from_left rotates left-camera coordinates into it.
  const Rigid3d world_from_rect =
      world_from_left *
      Rigid3d(Eigen::Matrix3d(calib.rect_from_left.transpose()), Eigen::Vector3d::Zero());
  const Intrinsics& K = calib.rectified;
  const double fb = K.fx * calib.baseline_m;

  // SGBM over the disparity range of the workspace (down to 25 cm), as OpenCV suggests.
  const int num_disp = static_cast<int>(std::ceil(fb / 0.25 / 16.0)) * 16;
  const int block = 5;
  cv::Ptr<cv::StereoSGBM> sgbm =
      cv::StereoSGBM::create(0, num_disp, block, 8 * block * block, 32 * block * block, 1, 63, 10,
                             100, 2, cv::StereoSGBM::MODE_SGBM);
  sim::IrStereoPair raw;
  Image<uint8_t> rl, rr;
  RetroDepthFrame frame;
  cv::Mat disparity;
  std::vector<double> errors, sgbm_errors;
  int probes_total = 0, with_depth = 0;
  double t_retro = 0, t_rect = 0, t_sgbm = 0;
  int n_retro = 0, n_rect = 0, n_sgbm = 0;
  const float min_abs_nx =
      static_cast<float>(std::cos(options.pipeline.post.max_normal_angle_deg * M_PI / 180.0));
  const sim::HandShape shape;
  for (int trial = 0; trial < options.trials; ++trial) {
    const sim::HandPose pose = DepthEvalHandPose(options, trial);
    const sim::HandJoints joints = sim::ForwardKinematics(shape, pose);
    const sim::HandSurface surface = sim::BuildHandSurface(shape, joints);
    tracer.SetHand(&surface);
    rig.Render(tracer, world_from_left, trial, raw);
    auto t0 = Clock::now();
    rectifier.Rectify(0, raw.left, rl);
    rectifier.Rectify(1, raw.right, rr);
    t_rect += Seconds(t0);
    ++n_rect;
    t0 = Clock::now();
    for (int r = 0; r < options.speed_repeats; ++r) retro.Process(rl, rr, frame);
    t_retro += Seconds(t0);
    n_retro += options.speed_repeats;
    if (options.sgbm) {
      t0 = Clock::now();
      sgbm->compute(ToMat(rl), ToMat(rr), disparity);
      t_sgbm += Seconds(t0);
      ++n_sgbm;
    }
    if (trial == 0) DrawOverlay(rl, frame, result.overlay);
    // Ground truth at the hand's scanline crossings.
    std::vector<Probe> probes;
    for (int c = 0; c < static_cast<int>(frame.foreground.size()); ++c) {
      const contour::Contour& ct = frame.foreground[c].contour;
      for (int i = 0; i < ct.size(); ++i) {
        if (!ct.crossing[i] || std::abs(ct.normals[i].x()) <= min_abs_nx) continue;
        probes.push_back(
            Probe{c, i, ct.pixels[i].x(), ct.pixels[i].y(), ct.normals[i].x() >= 0 ? 1 : -1});
      }
    }
    RimDepths(tracer, world_from_rect, K, surface.object_id, probes);
    for (const Probe& p : probes) {
      if (!p.ok) continue;
      ++probes_total;
      const float z = frame.foreground[p.contour].depth_m[p.index];
      if (!std::isnan(z)) {
        ++with_depth;
        errors.push_back(1000.0 * std::abs(z - p.gt_rim_z));
      }
      if (options.sgbm) {
        const int16_t d16 = disparity.at<int16_t>(p.y, p.x);
        if (d16 > 0) sgbm_errors.push_back(1000.0 * std::abs(fb / (d16 / 16.0) - p.gt_center_z));
      }
    }
  }
  tracer.SetHand(nullptr);
  result.trials = options.trials;
  result.points = probes_total;
  FF_CHECK(!errors.empty(), "EvaluateContourDepth: no hand contour point got a depth in ",
           options.trials, " trials");
  result.contour_depth_error_mm_median = Quantile(errors, 0.5);
  result.contour_depth_error_mm_p90 = Quantile(errors, 0.9);
  double sum = 0;
  for (double e : errors) sum += e;
  result.contour_depth_error_mm_mean = sum / errors.size();
  result.contour_coverage = probes_total ? static_cast<double>(with_depth) / probes_total : 0;
  result.sgbm_points = static_cast<int>(sgbm_errors.size());
  if (!sgbm_errors.empty()) {
    result.sgbm_depth_error_mm_median = Quantile(sgbm_errors, 0.5);
    result.sgbm_depth_error_mm_p90 = Quantile(sgbm_errors, 0.9);
  }
  result.sgbm_coverage = probes_total ? static_cast<double>(sgbm_errors.size()) / probes_total : 0;
  result.pairs_per_s = n_retro / std::max(t_retro, 1e-9);
  result.rectify_pairs_per_s = n_rect / std::max(t_rect, 1e-9);
  result.sgbm_pairs_per_s = n_sgbm ? n_sgbm / std::max(t_sgbm, 1e-9) : 0;
  return result;
}

nlohmann::json ToJson(const DepthEvalResult& r) {
  return {{"trials", r.trials},
          {"points", r.points},
          {"contour_depth_error_mm_median", r.contour_depth_error_mm_median},
          {"contour_depth_error_mm_p90", r.contour_depth_error_mm_p90},
          {"contour_depth_error_mm_mean", r.contour_depth_error_mm_mean},
          {"contour_coverage", r.contour_coverage},
          {"sgbm_points", r.sgbm_points},
          {"sgbm_depth_error_mm_median", r.sgbm_depth_error_mm_median},
          {"sgbm_depth_error_mm_p90", r.sgbm_depth_error_mm_p90},
          {"sgbm_coverage", r.sgbm_coverage},
          {"pairs_per_s", r.pairs_per_s},
          {"rectify_pairs_per_s", r.rectify_pairs_per_s},
          {"sgbm_pairs_per_s", r.sgbm_pairs_per_s},
          {"calibration", CalibrationToJson(r.calibration)}};
}

}  // namespace ff::retrodepth

namespace ff::retrodepth {

nlohmann::json RunRetroDepthEval(const std::string& out_dir, const DepthEvalOptions& options) {
  options.Check();
  if (options.hand_states) CheckHandEvalInputs(HandsOf(options));  // bad files fail first
  EnsureDirectory(out_dir);
  const DepthEvalResult r = EvaluateContourDepth(options);
  nlohmann::json summary = ToJson(r);
  summary.erase("calibration");
  summary["hand_distance_m"] = options.hand_distance_m;
  summary["image_size"] = {r.calibration.rectified.width, r.calibration.rectified.height};
  summary["note"] =
      "pairs_per_s and sgbm_pairs_per_s are wall-clock on the rectified pair of this "
      "machine; pairs_per_s covers both contour passes (stereo + post-processing), "
      "without classification";
  nlohmann::json missing = nlohmann::json::array();
  if (!options.hand_states) {
    missing = {"hand_state_accuracy", "handedness_accuracy", "fingertip_accuracy"};
  }
  if (options.user_tasks) {
    AddUserTaskSummary(out_dir, r.calibration, options, summary);  // Fig. 3.12 / 3.13, user_tasks.h
  } else {
    missing.push_back("touch_bounds_95_cm");
    missing.push_back("target_size_95_cm");
  }
  if (options.hand_states) {
    const HandEvalResult h =
        EvaluateHandStates(HandsOf(options), r.calibration, options.sensor, options.pipeline);
    summary["hand_state_accuracy"] = h.hand_state_accuracy;
    summary["handedness_accuracy"] = h.handedness_accuracy;
    summary["hand_states"] = ToJson(h);
    summary["fingertip_accuracy"] = summary["hand_states"]["fingertip_accuracy"];
    summary["fingertip_error_mm"] = {{"mean", h.tip_error_mm_mean}, {"p95", h.tip_error_mm_p95}};
  }
  summary["not_implemented"] = missing;
  WriteJsonFile(out_dir + "/calibration.json", CalibrationToJson(r.calibration));
  WritePngRgb(out_dir + "/overlay.png", r.overlay);
  WriteJsonFile(out_dir + "/summary.json", summary);
  return summary;
}

}  // namespace ff::retrodepth
