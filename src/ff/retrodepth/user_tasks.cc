#include "ff/retrodepth/user_tasks.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

#include <Eigen/Geometry>

#include "ff/core/error.h"
#include "ff/io/png.h"
#include "ff/sim/hand_sequence.h"
#include "ff/sim/raycast.h"

namespace ff::retrodepth {
namespace {

constexpr double kDeg = M_PI / 180.0;

// Top of the large sheet, world z.
double SheetTop() { return sim::RetroDepthSceneOptions{}.table_height_m + 0.001; }

SystemTaskStats Summarise(SystemTaskStats s) {
  s.size95_m = TargetSize95(s.errors);
  if (s.errors.empty()) return s;
  Eigen::Vector3d abs_sum = Eigen::Vector3d::Zero(), sum = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& e : s.errors) {
    abs_sum += e.cwiseAbs();
    sum += e;
  }
  s.mean_abs_m = abs_sum / static_cast<double>(s.errors.size());
  s.bias_m = sum / static_cast<double>(s.errors.size());
  return s;
}

nlohmann::json Xyz(const Eigen::Vector3d& v, double scale) {
  return {{"x", v.x() * scale}, {"y", v.y() * scale}, {"z", v.z() * scale}};
}

// Per target: the mean error (the part of the spread that depends on where the target is) and
// the root mean square of the errors about it (the trial-to-trial part), mm.
nlohmann::json PerTargetJson(const SystemTaskStats& s) {
  std::vector<Eigen::Vector3d> sum, sq;
  std::vector<int> count;
  for (size_t k = 0; k < s.errors.size() && k < s.targets.size(); ++k) {
    const size_t t = static_cast<size_t>(s.targets[k]);
    if (t >= sum.size()) {
      sum.resize(t + 1, Eigen::Vector3d::Zero());
      sq.resize(t + 1, Eigen::Vector3d::Zero());
      count.resize(t + 1, 0);
    }
    sum[t] += s.errors[k];
    sq[t] += s.errors[k].cwiseAbs2();
    ++count[t];
  }
  nlohmann::json means = nlohmann::json::array();
  Eigen::Vector3d m_sum = Eigen::Vector3d::Zero(), m_sq = Eigen::Vector3d::Zero(),
                  within = Eigen::Vector3d::Zero();
  int targets = 0, n = 0;
  for (size_t t = 0; t < count.size(); ++t) {
    if (count[t] == 0) {
      means.push_back(nullptr);
      continue;
    }
    const Eigen::Vector3d m = sum[t] / count[t];
    means.push_back(Xyz(m, 1000));
    m_sum += m;
    m_sq += m.cwiseAbs2();
    within += sq[t] - count[t] * m.cwiseAbs2();
    ++targets;
    n += count[t];
  }
  if (targets == 0) return nullptr;
  const Eigen::Vector3d mean = m_sum / targets;
  const Eigen::Vector3d between = (m_sq / targets - mean.cwiseAbs2()).cwiseMax(0).cwiseSqrt();
  return {{"mean_error_mm", means},
          {"between_targets_sd_mm", Xyz(between, 1000)},
          {"within_target_sd_mm", Xyz((within / n).cwiseMax(0).cwiseSqrt(), 1000)}};
}

nlohmann::json StatsJson(const SystemTaskStats& s, bool touch) {
  int far = 0;
  for (const Eigen::Vector3d& e : s.errors) far += e.norm() > 0.03;
  nlohmann::json j = {{"trials", s.trials},
                      {"found", s.found},
                      {"errors_over_3cm", far},
                      {"size95_cm", Xyz(s.size95_m, 100)},
                      {"mean_abs_error_mm", Xyz(s.mean_abs_m, 1000)},
                      {"bias_mm", Xyz(s.bias_m, 1000)}};
  if (touch) {
    j["touch_detected"] = s.touch_detected;
    // Every trial's error (found trials, in order) with its target, and the split of the
    // spread into a per-target part and a trial-to-trial part.
    nlohmann::json trials = nlohmann::json::array();
    for (size_t k = 0; k < s.errors.size(); ++k) {
      const Eigen::Vector3d e = 1000 * s.errors[k];
      trials.push_back({k < s.targets.size() ? s.targets[k] : -1, e.x(), e.y(), e.z()});
    }
    j["errors_mm"] = trials;
    j["errors_mm_columns"] = {"target", "x", "y", "z"};
    j["per_target"] = PerTargetJson(s);
  }
  return j;
}

// One panel of the plot: errors (a, b) components, +-3 cm.
void Panel(const UserTaskResult& r, bool touch, int a, int b, int x0, Image<Rgb8>& img) {
  const int size = 360;
  const double px_per_m = size / 0.06;
  const int c = size / 2;
  for (int k = -3; k <= 3; ++k) {
    const int g = c + static_cast<int>(k * 0.01 * px_per_m);
    const Rgb8 col = k == 0 ? Rgb8{150, 150, 150} : Rgb8{220, 220, 220};
    for (int t = 0; t < size; ++t) {
      if (g >= 0 && g < size) {
        img(x0 + g, t) = col;
        img(x0 + t, g) = col;
      }
    }
  }
  const Rgb8 colours[2] = {Rgb8{0, 0, 0}, Rgb8{220, 0, 0}};
  for (int s = 0; s < 2; ++s) {
    const SystemTaskStats& st = touch ? r.touch[s] : r.acquisition[s];
    auto to_px = [&](double u, double v, int& x, int& y) {
      x = c + static_cast<int>(std::lround(u * px_per_m));
      y = c - static_cast<int>(std::lround(v * px_per_m));
    };
    if (std::isfinite(st.size95_m[a]) && std::isfinite(st.size95_m[b])) {
      int xa, ya, xb, yb;
      to_px(-0.5 * st.size95_m[a], 0.5 * st.size95_m[b], xa, ya);
      to_px(0.5 * st.size95_m[a], -0.5 * st.size95_m[b], xb, yb);
      for (int x = std::max(0, xa); x <= std::min(size - 1, xb); ++x) {
        if (ya >= 0 && ya < size) img(x0 + x, ya) = colours[s];
        if (yb >= 0 && yb < size) img(x0 + x, yb) = colours[s];
      }
      for (int y = std::max(0, ya); y <= std::min(size - 1, yb); ++y) {
        if (xa >= 0 && xa < size) img(x0 + xa, y) = colours[s];
        if (xb >= 0 && xb < size) img(x0 + xb, y) = colours[s];
      }
    }
    for (const Eigen::Vector3d& e : st.errors) {
      int x, y;
      to_px(e[a], e[b], x, y);
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          if (x + dx >= 0 && x + dx < size && y + dy >= 0 && y + dy < size) {
            img(x0 + x + dx, y + dy) = colours[s];
          }
        }
      }
    }
  }
}

}  // namespace

void UserTaskOptions::Check() const {
  refine.Check();
  surface.Check();
  FF_CHECK(std::isfinite(rig_height_m) && rig_height_m >= 0.6 && rig_height_m <= 2.0,
           "UserTaskOptions: rig_height_m must be in [0.6, 2] m");
  FF_CHECK(std::isfinite(cube_size_m) && cube_size_m >= 0.03 && cube_size_m <= 0.4,
           "UserTaskOptions: cube_size_m must be in [0.03, 0.4] m");
  FF_CHECK(std::isfinite(cube_bottom_m) && cube_bottom_m >= 0 &&
               rig_height_m - cube_bottom_m - cube_size_m >= 0.45,
           "UserTaskOptions: cube_bottom_m must be >= 0 and the cube's top at least 0.45 m "
           "below the cameras (the Kinect's minimum range plus the hand)");
  FF_CHECK(acquisition_trials >= 1 && acquisition_trials <= 100,
           "UserTaskOptions: acquisition_trials in 1..100");
  FF_CHECK(touch_cols >= 1 && touch_rows >= 1 && touch_cols * touch_rows <= 100,
           "UserTaskOptions: touch_cols, touch_rows >= 1, at most 100 targets");
  FF_CHECK(std::isfinite(touch_spacing_m) && touch_spacing_m >= 0 &&
               (touch_cols - 1) * touch_spacing_m <= 0.25 &&
               (touch_rows - 1) * touch_spacing_m <= 0.15,
           "UserTaskOptions: touch targets must fit a 25 x 15 cm area of the large sheet");
  FF_CHECK(touch_trials >= 1 && touch_trials <= 100, "UserTaskOptions: touch_trials in 1..100");
  FF_CHECK(std::isfinite(air_pitch_deg) && air_pitch_deg >= 0 && air_pitch_deg <= 60,
           "UserTaskOptions: air_pitch_deg in [0, 60]");
  FF_CHECK(std::isfinite(touch_pitch_deg) && touch_pitch_deg >= 10 && touch_pitch_deg <= 70,
           "UserTaskOptions: touch_pitch_deg in [10, 70]");
  FF_CHECK(std::isfinite(pitch_jitter_deg) && pitch_jitter_deg >= 0 && pitch_jitter_deg <= 15,
           "UserTaskOptions: pitch_jitter_deg in [0, 15]");
  FF_CHECK(std::isfinite(yaw_jitter_rad) && yaw_jitter_rad >= 0 && yaw_jitter_rad <= 0.6,
           "UserTaskOptions: yaw_jitter_rad in [0, 0.6]");
  FF_CHECK(std::isfinite(angle_jitter_rad) && angle_jitter_rad >= 0 && angle_jitter_rad < 0.3,
           "UserTaskOptions: angle_jitter_rad in [0, 0.3)");
  FF_CHECK(std::isfinite(scale_jitter) && scale_jitter >= 0 && scale_jitter <= 0.25,
           "UserTaskOptions: scale_jitter in [0, 0.25]");
  FF_CHECK(std::isfinite(aim_sigma_m) && aim_sigma_m >= 0 && aim_sigma_m <= 0.02,
           "UserTaskOptions: aim_sigma_m in [0, 0.02] m");
  FF_CHECK(arm_band_px >= 1 && arm_band_px <= 200, "UserTaskOptions: arm_band_px in 1..200");
  FF_CHECK(calibration_touches >= 0 && calibration_touches <= 100,
           "UserTaskOptions: calibration_touches in 0..100");
  kinect.Check();
  fingertips.Check();
  touch.Check();
}

Eigen::Vector3d TargetSize95(const std::vector<Eigen::Vector3d>& errors) {
  Eigen::Vector3d size = Eigen::Vector3d::Constant(NAN);
  if (errors.empty()) return size;
  const size_t n = errors.size();
  // Nearest rank: the smallest value with at least 95 % of the samples at or below it.
  const size_t rank = static_cast<size_t>(std::ceil(0.95 * static_cast<double>(n))) - 1;
  std::vector<double> v(n);
  for (int a = 0; a < 3; ++a) {
    for (size_t i = 0; i < n; ++i) v[i] = std::abs(errors[i][a]);
    std::nth_element(v.begin(), v.begin() + rank, v.end());
    size[a] = 2 * v[rank];
  }
  return size;
}

int PointingFingertip(const Contour3D& hand, const std::vector<int>& candidates, int arm_band_px) {
  if (candidates.empty()) return -1;
  const contour::Contour& c = hand.contour;
  Eigen::Vector2f arm(0, 0);
  int n = 0;
  for (const Eigen::Vector2i& p : c.pixels) {
    if (p.y() >= c.max_y - arm_band_px) {
      arm += p.cast<float>();
      ++n;
    }
  }
  if (n > 0) arm /= static_cast<float>(n);
  int best = -1;
  float best_d = -1;
  for (int i : candidates) {
    const float d = (c.pixels[i].cast<float>() - arm).squaredNorm();
    if (d > best_d) best_d = d, best = i;
  }
  return best;
}

bool FindPointingFingertip(const std::vector<Contour3D>& contours, const FingertipOptions& options,
                           int arm_band_px, Eigen::Vector3f& tip, Eigen::Vector2f* pixel,
                           const FingertipRefineOptions* refine) {
  const Contour3D* hand = nullptr;
  for (const Contour3D& c : contours) {
    if (c.valid() && !c.contour.hole && (!hand || c.contour.size() > hand->contour.size())) {
      hand = &c;
    }
  }
  if (!hand) return false;
  const int i = PointingFingertip(*hand, FingertipCandidates(*hand, options), arm_band_px);
  if (i < 0 || !hand->points[i].allFinite()) return false;
  tip = hand->points[i];
  if (refine) RefineFingertip(*hand, i, *refine, tip);
  if (pixel) *pixel = hand->contour.points[i];
  return true;
}

sim::HandPose PointingUserPose(const Eigen::Vector3d& target, bool touch, double surface_z,
                               const UserTaskOptions& options, uint64_t key,
                               sim::HandShape& shape, const std::string& posture) {
  std::mt19937_64 rng(options.seed * 1000003ull + key);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> g(0, 1);
  shape = sim::HandShape{};
  shape.scale = 1 + options.scale_jitter * u(rng);
  sim::HandPose pose = sim::NamedPosture(posture, Rigid3d());
  for (auto& finger : pose.angles) {
    for (double& a : finger) a += options.angle_jitter_rad * u(rng);
  }
  sim::ClampToLimits(pose);
  pose.posture = posture;
  const double yaw = options.yaw_jitter_rad * u(rng);
  double pitch = ((touch ? options.touch_pitch_deg : options.air_pitch_deg) +
                  options.pitch_jitter_deg * u(rng)) *
                 kDeg;
  Eigen::Vector3d aim(g(rng), g(rng), g(rng));
  aim *= options.aim_sigma_m;
  if (touch) aim.z() = 0;
  const Eigen::Quaterniond palm_down(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()));
  Eigen::Quaterniond R;
  Eigen::Vector3d t;
  for (int attempt = 0; attempt < 8; ++attempt) {
    // Fingers along world +y, tilted down by `pitch` (rotation about world x), then the yaw.
    R = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
        Eigen::AngleAxisd(-pitch, Eigen::Vector3d::UnitX()) * palm_down;
    pose.world_from_hand = Rigid3d(R, Eigen::Vector3d::Zero());
    const sim::HandJoints joints = sim::ForwardKinematics(shape, pose);
    const Eigen::Vector3d tip = joints.position(sim::kXrIndexTip);
    const Eigen::Vector3d d = (tip - joints.position(sim::kXrIndexDistal)).normalized();
    const double r = joints.radius_m[sim::kXrIndexTip];
    const Eigen::Vector3d centre = tip - r * d;
    Eigen::Vector3d h(d.x(), d.y(), 0);
    h = h.norm() > 1e-6 ? h.normalized() : Eigen::Vector3d::UnitY();
    const Eigen::Vector3d silhouette_tip = centre + r * h;
    t = target + aim - silhouette_tip;
    if (!touch) break;
    t.z() = surface_z + r - centre.z();
    // Nothing but the fingertip's own segment may reach the sheet.
    double lowest = 1e9;
    for (int j = 0; j < sim::kNumHandJoints; ++j) {
      if (j == sim::kXrIndexTip || j == sim::kXrIndexDistal) continue;
      lowest = std::min(lowest, joints.position(j).z() + t.z() - joints.radius_m[j]);
    }
    if (lowest >= surface_z + 0.002) break;
    pitch += 5 * kDeg;
  }
  pose.world_from_hand = Rigid3d(R, t);
  return pose;
}

UserTaskResult RunUserTasks(const UserTaskOptions& options, const StereoCalibration& calibration,
                            const sim::IrStereoOptions& sensor, const RetroDepthOptions& pipeline) {
  options.Check();
  calibration.Check();
  sensor.Check();
  const auto t_start = std::chrono::steady_clock::now();
  UserTaskResult result;
  const sim::IrStereoRig rig(sensor);
  const StereoRectifier rectifier(calibration);
  RetroDepth retro(calibration.rectified, calibration.baseline_m, pipeline);

  const sim::RetroDepthSceneOptions scene_options;
  const sim::Scene scene = sim::RetroDepthTableScene(scene_options);
  sim::SceneTracer tracer(scene);
  const Eigen::Vector2d sheet = sim::LargeSheetCenter();
  const Rigid3d world_from_left =
      sim::RigAboveTable(scene_options.table_height_m, options.rig_height_m, sheet);
  const Rigid3d world_from_rect =
      world_from_left *
      Rigid3d(Eigen::Matrix3d(calibration.rect_from_left.transpose()), Eigen::Vector3d::Zero());

  // KinectLight at the left camera's viewpoint; its background is the empty table.
  SimKinect kinect(options.kinect);
  tracer.SetHand(nullptr);
  KinectLight kinect_light(options.kinect, kinect.CaptureBackground(tracer, world_from_left));
  const WidgetPlane& kinect_plane = kinect_light.background().plane;

  // Targets: cell centres of the cube over the sheet; touch targets on the sheet.
  const double table = scene_options.table_height_m;
  for (int k = 0; k < 3; ++k) {
    for (int j = 0; j < 3; ++j) {
      for (int i = 0; i < 3; ++i) {
        const double cell = options.cube_size_m / 3;
        result.acquisition_targets.emplace_back(sheet.x() + (i - 1) * cell,
                                                sheet.y() + (j - 1) * cell,
                                                table + options.cube_bottom_m + (k + 0.5) * cell);
      }
    }
  }
  const double surface_z = SheetTop();
  for (int j = 0; j < options.touch_rows; ++j) {
    for (int i = 0; i < options.touch_cols; ++i) {
      result.touch_targets.emplace_back(
          sheet.x() + (i - 0.5 * (options.touch_cols - 1)) * options.touch_spacing_m,
          sheet.y() + (j - 0.5 * (options.touch_rows - 1)) * options.touch_spacing_m, surface_z);
    }
  }

  sim::IrStereoPair raw;
  Image<uint8_t> rl, rr;
  RetroDepthFrame frame;
  Image<float> depth;
  std::vector<Contour3D> kinect_contours;
  const Eigen::Matrix3d world_R_rect = world_from_rect.rotation_matrix();
  const Eigen::Matrix3d world_R_kinect = world_from_left.rotation_matrix();
  // One trial seen by both systems: the fingertip (world), and for touches the fingertip's height
  // over the surface plane the system measured and that plane's normal (world).
  struct Seen {
    bool found = false;
    Eigen::Vector3d tip = Eigen::Vector3d::Zero(), normal = Eigen::Vector3d::UnitZ();
    double height = 0;
  };
  int64_t frame_index = 0;
  // RetroDepth's model of the sheet's surface, from frames of the empty table (their own noise
  // draws: the trials' frame indices stay as they were).
  SurfaceModel sheet_model(options.surface);
  auto sheet_of = [](const RetroDepthFrame& f) {
    // The widget the hand is over: the largest widget contour (the large sheet).
    const Contour3D* sheet_contour = nullptr;
    for (const Contour3D& w : f.widgets) {
      if (w.valid() && (!sheet_contour || w.contour.size() > sheet_contour->contour.size())) {
        sheet_contour = &w;
      }
    }
    return sheet_contour;
  };
  if (options.surface_model) {
    tracer.SetHand(nullptr);
    for (int k = 0; k < 4 * options.surface.fit_frames && !sheet_model.valid(); ++k) {
      rig.Render(tracer, world_from_left, 5000000 + k, raw);
      rectifier.Rectify(0, raw.left, rl);
      rectifier.Rectify(1, raw.right, rr);
      retro.Process(rl, rr, frame);
      if (const Contour3D* c = sheet_of(frame)) sheet_model.Update(*c);
    }
  }
  auto observe = [&](const Eigen::Vector3d& target, bool touch, uint64_t key, Seen seen[2]) {
    sim::HandShape shape;
    const sim::HandPose pose = PointingUserPose(target, touch, surface_z, options, key, shape);
    const sim::HandSurface surface = sim::BuildHandSurface(shape, sim::ForwardKinematics(shape, pose));
    tracer.SetHand(&surface);
    // RetroDepth.
    seen[0] = seen[1] = Seen{};
    rig.Render(tracer, world_from_left, frame_index, raw);
    rectifier.Rectify(0, raw.left, rl);
    rectifier.Rectify(1, raw.right, rr);
    retro.Process(rl, rr, frame);
    Eigen::Vector3f tip;
    if (FindPointingFingertip(frame.foreground, options.fingertips, options.arm_band_px, tip,
                              nullptr, options.refine_tips[0] ? &options.refine : nullptr)) {
      seen[0].found = true;
      seen[0].tip = world_from_rect * tip.cast<double>();
      if (touch) {
        const Contour3D* sheet_contour = sheet_of(frame);
        WidgetPlane plane;
        if (options.surface_model) {
          if (sheet_contour) sheet_model.Update(*sheet_contour);
          if (sheet_model.valid()) plane = sheet_model.plane();
        } else if (sheet_contour) {
          plane = FitSurfacePlane(sheet_contour->points);
        }
        seen[0].found = plane.valid;
        seen[0].height = plane.Distance(tip);
        seen[0].normal = world_R_rect * plane.normal.cast<double>();
      }
    }
    // KinectLight.
    kinect.Render(tracer, world_from_left, frame_index, depth);
    kinect_light.Process(depth, kinect_contours);
    if (FindPointingFingertip(kinect_contours, options.fingertips, options.arm_band_px, tip,
                              nullptr, options.refine_tips[1] ? &options.refine : nullptr) &&
        (!touch || kinect_plane.valid)) {
      seen[1].found = true;
      seen[1].tip = world_from_left * tip.cast<double>();
      seen[1].height = kinect_plane.Distance(tip);
      seen[1].normal = world_R_kinect * kinect_plane.normal.cast<double>();
    }
    ++frame_index;
  };

  // Each system's rest contact level: the median fingertip height over its own surface plane in
  // `calibration_touches` touches at random places of the target area (own seeds), as a user
  // would calibrate a touch surface before the task.
  Seen seen[2];
  std::vector<double> rest[2], rest_x[2], rest_y[2];
  // The touch point in the frame of the surface the system measured: x, y where the fingertip
  // projects onto that plane (minus the target's), z its height over it.
  auto touch_error = [&](const Seen& v, const Eigen::Vector3d& target) {
    const Eigen::Vector3d on_plane = v.tip - v.normal * v.height;
    return Eigen::Vector3d(on_plane.x() - target.x(), on_plane.y() - target.y(), v.height);
  };
  std::mt19937_64 rng(options.seed * 7919 + 17);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (int k = 0; k < options.calibration_touches; ++k) {
    const Eigen::Vector3d where(
        sheet.x() + u(rng) * (options.touch_cols - 1) * options.touch_spacing_m,
        sheet.y() + u(rng) * (options.touch_rows - 1) * options.touch_spacing_m, surface_z);
    observe(where, true, 2000000ull + k, seen);
    for (int s = 0; s < 2; ++s) {
      if (!seen[s].found) continue;
      const Eigen::Vector3d e = touch_error(seen[s], where);
      rest[s].push_back(e.z());
      rest_x[s].push_back(e.x());
      rest_y[s].push_back(e.y());
    }
  }
  auto median = [](std::vector<double>& v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  for (int s = 0; s < 2; ++s) {
    result.contact_offset_m[s] = options.touch.contact_offset_m;
    result.touch_xy_offset_m[s].setZero();
    if (!rest[s].empty()) {
      result.contact_offset_m[s] = median(rest[s]);
      result.touch_xy_offset_m[s] = Eigen::Vector2d(median(rest_x[s]), median(rest_y[s]));
    }
  }

  for (int task = 0; task < 2; ++task) {
    const bool touch = task == 1;
    const std::vector<Eigen::Vector3d>& targets =
        touch ? result.touch_targets : result.acquisition_targets;
    const int trials = touch ? options.touch_trials : options.acquisition_trials;
    SystemTaskStats* stats = touch ? result.touch : result.acquisition;
    if (!touch && !options.acquisition) {
      frame_index += static_cast<int64_t>(targets.size()) * trials;
      continue;
    }
    for (size_t target = 0; target < targets.size(); ++target) {
      for (int trial = 0; trial < trials; ++trial) {
        const uint64_t key = (touch ? 1000000ull : 0ull) + target * 1000ull + trial;
        observe(targets[target], touch, key, seen);
        for (int s = 0; s < 2; ++s) {
          ++stats[s].trials;
          if (!seen[s].found) continue;
          ++stats[s].found;
          Eigen::Vector3d error = seen[s].tip - targets[target];
          if (touch) {
            // In the frame of the surface the system measured (touch_error), the height over the
            // rest contact level (the target lies on the surface): a depth offset common to
            // fingertip and surface (the calibration's depth scale) thus cancels, as it does for
            // touch detection. Also with the x, y offset of the calibration touches removed.
            error = touch_error(seen[s], targets[target]);
            error.z() -= result.contact_offset_m[s];
            stats[s].touch_detected += error.z() < options.touch.down_m;
            Eigen::Vector3d calibrated = error;
            calibrated.head<2>() -= result.touch_xy_offset_m[s];
            result.touch_xy_calibrated[s].errors.push_back(calibrated);
            result.touch_xy_calibrated[s].targets.push_back(static_cast<int>(target));
            ++result.touch_xy_calibrated[s].found;
          }
          stats[s].errors.push_back(error);
          stats[s].targets.push_back(static_cast<int>(target));
        }
      }
    }
    for (int s = 0; s < 2; ++s) stats[s] = Summarise(stats[s]);
  }
  for (int s = 0; s < 2; ++s) {
    result.touch_xy_calibrated[s].trials = result.touch[s].trials;
    result.touch_xy_calibrated[s] = Summarise(result.touch_xy_calibrated[s]);
  }
  result.surface_frames = sheet_model.frames();
  result.surface_refits = sheet_model.refits();
  result.surface_inliers = sheet_model.last_inlier_fraction();
  result.surface_rms_m = sheet_model.plane().rms_m;
  tracer.SetHand(nullptr);
  result.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return result;
}

nlohmann::json ToJson(const UserTaskResult& r, const UserTaskOptions& options) {
  nlohmann::json j;
  j["target_size_95_cm"] = {{"retrodepth", Xyz(r.acquisition[0].size95_m, 100)},
                            {"kinectlight", Xyz(r.acquisition[1].size95_m, 100)}};
  j["touch_bounds_95_cm"] = {{"retrodepth", Xyz(r.touch[0].size95_m, 100)},
                             {"kinectlight", Xyz(r.touch[1].size95_m, 100)}};
  j["touch_bounds_95_cm_xy_calibrated"] = {
      {"retrodepth", Xyz(r.touch_xy_calibrated[0].size95_m, 100)},
      {"kinectlight", Xyz(r.touch_xy_calibrated[1].size95_m, 100)},
      {"note", "each system's median x, y error of the calibration touches removed"}};
  const Eigen::Vector3d a = r.touch[0].size95_m, b = r.touch[1].size95_m;
  const Eigen::Vector3d ratio = b.cwiseQuotient(a);
  j["touch_bounds_ratio"] = {{"x", ratio.x()},
                             {"y", ratio.y()},
                             {"z", ratio.z()},
                             {"volume", b.prod() / a.prod()},
                             {"note", "KinectLight / RetroDepth 95 % touch bounds"}};
  nlohmann::json tasks;
  tasks["acquisition"] = {{"retrodepth", StatsJson(r.acquisition[0], false)},
                          {"kinectlight", StatsJson(r.acquisition[1], false)},
                          {"targets", static_cast<int>(r.acquisition_targets.size())},
                          {"trials_per_target", options.acquisition_trials}};
  tasks["touch"] = {{"retrodepth", StatsJson(r.touch[0], true)},
                    {"kinectlight", StatsJson(r.touch[1], true)},
                    {"targets", static_cast<int>(r.touch_targets.size())},
                    {"contact_offset_mm",
                     {{"retrodepth", 1000 * r.contact_offset_m[0]},
                      {"kinectlight", 1000 * r.contact_offset_m[1]}}},
                    {"xy_offset_mm",
                     {{"retrodepth",
                       {{"x", 1000 * r.touch_xy_offset_m[0].x()},
                        {"y", 1000 * r.touch_xy_offset_m[0].y()}}},
                      {"kinectlight",
                       {{"x", 1000 * r.touch_xy_offset_m[1].x()},
                        {"y", 1000 * r.touch_xy_offset_m[1].y()}}}}},
                    {"xy_calibrated",
                     {{"retrodepth", StatsJson(r.touch_xy_calibrated[0], false)},
                      {"kinectlight", StatsJson(r.touch_xy_calibrated[1], false)}}},
                    {"refined_tips",
                     {{"retrodepth", options.refine_tips[0]},
                      {"kinectlight", options.refine_tips[1]}}},
                    {"calibration_touches", options.calibration_touches},
                    {"retrodepth_surface",
                     options.surface_model
                         ? nlohmann::json{{"model", "SurfaceModel (empty-table frames, updated "
                                                    "from the unoccluded border)"},
                                          {"fit_frames", options.surface.fit_frames},
                                          {"frames", r.surface_frames},
                                          {"refits", r.surface_refits},
                                          {"last_inlier_fraction", r.surface_inliers},
                                          {"rms_mm", 1000 * r.surface_rms_m}}
                         : nlohmann::json{{"model", "FitSurfacePlane per frame"}}},
                    {"trials_per_target", options.touch_trials}};
  tasks["rig_height_m"] = options.rig_height_m;
  tasks["cube_size_m"] = options.cube_size_m;
  tasks["seconds"] = r.seconds;
  tasks["note"] =
      "errors are estimate - target in the table frame (x along the table, y away from the "
      "user, z up; touch: x, y of the fingertip projected on the system's own surface plane, "
      "z its height over the calibrated rest contact level); size95 = 2 * P95(|error|) per "
      "axis (a box centred on the target); the Kinect sits at the rig's left camera, 640x480";
  j["user_tasks"] = tasks;
  return j;
}

Image<Rgb8> PlotUserTasks(const UserTaskResult& r) {
  const int size = 360, gap = 10;
  Image<Rgb8> img;
  img.resize(3 * size + 2 * gap, size);
  img.fill(Rgb8{255, 255, 255});
  Panel(r, false, 0, 1, 0, img);
  Panel(r, true, 0, 1, size + gap, img);
  Panel(r, true, 1, 2, 2 * (size + gap), img);
  for (int g = 0; g < 2; ++g) {
    for (int y = 0; y < size; ++y) {
      for (int x = 0; x < gap; ++x) img(size + x + g * (size + gap), y) = Rgb8{90, 90, 90};
    }
  }
  return img;
}

void AddUserTaskSummary(const std::string& out_dir, const StereoCalibration& calibration,
                        const DepthEvalOptions& eval, nlohmann::json& summary,
                        const UserTaskOptions& options) {
  const UserTaskResult r = RunUserTasks(options, calibration, eval.sensor, eval.pipeline);
  WritePngRgb(out_dir + "/user_tasks.png", PlotUserTasks(r));
  const nlohmann::json tasks = ToJson(r, options);
  for (auto it = tasks.begin(); it != tasks.end(); ++it) summary[it.key()] = it.value();
}

}  // namespace ff::retrodepth
