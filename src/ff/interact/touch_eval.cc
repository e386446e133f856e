#include "ff/interact/touch_eval.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <set>

#include "ff/core/error.h"
#include "ff/core/timing.h"
#include "ff/eval/trajectory_metrics.h"
#include "ff/fusion/fuse_job.h"
#include "ff/interact/interaction_pipeline.h"
#include "ff/interact/overlay.h"
#include "ff/io/atomic_file.h"
#include "ff/io/json.h"
#include "ff/io/png.h"
#include "ff/particles/particle_system.h"
#include "ff/particles/static_particles.h"
#include "ff/sensor/frame_source.h"
#include "ff/sim/camera_path.h"

namespace ff::interact {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

// A surface the fingertip moves on: the desk top (plane z = z0) or a sphere.
struct Surface {
  bool sphere = false;
  double z0 = 0.75;
  Vector3d centre = Vector3d::Zero();
  double radius = 0;
  // Projects an interpolated point onto the surface; returns the normal.
  Vector3d Project(Vector3d& p) const {
    if (!sphere) {
      p.z() = z0;
      return Vector3d::UnitZ();
    }
    const Vector3d n = (p - centre).normalized();
    p = centre + radius * n;
    return n;
  }
};

struct Waypoint {
  double t;
  Vector3d point;   // on (or near) the surface
  double height_m;  // fingertip above it
  bool away = false;  // the hand is out of view
};

double Smooth(double s) { return s * s * (3 - 2 * s); }

// Samples the script at 30 Hz into hand keyframes.
sim::HandSequence Script(const std::vector<Waypoint>& w, const Surface& surface,
                         const Quaterniond& rotation) {
  sim::HandSequence seq;
  const double dt = 1.0 / 30.0;
  const Vector3d away_wrist(-1.6, 0.0, 1.6);
  for (double t = w.front().t; t <= w.back().t + 1e-9; t += dt) {
    std::size_t i = 0;
    while (i + 2 < w.size() && w[i + 1].t <= t) ++i;
    const Waypoint& a = w[i];
    const Waypoint& b = w[i + 1];
    const double s = Smooth(std::clamp((t - a.t) / (b.t - a.t), 0.0, 1.0));
    sim::HandKeyframe k;
    k.t = t;
    if (a.away && b.away) {
      k.pose = sim::NamedPosture("pointing");
      k.pose.world_from_hand = Rigid3d(rotation, away_wrist);
    } else {
      const Waypoint& on = a.away ? b : a;
      Vector3d p = a.away || b.away ? on.point : ((1 - s) * a.point + s * b.point).eval();
      const double h = a.away || b.away ? on.height_m : (1 - s) * a.height_m + s * b.height_m;
      const Vector3d n = surface.Project(p);
      k.pose = PlaceIndexFingertip(seq.shape, rotation, p, n, h);
      if (a.away || b.away) {
        // Swing in from (or out to) outside the view.
        const double f = a.away ? 1 - s : s;
        const Vector3d wrist = k.pose.world_from_hand.translation();
        k.pose.world_from_hand =
            Rigid3d(rotation, ((1 - f) * wrist + f * away_wrist).eval());
      }
    }
    k.pose.posture = "pointing";
    seq.keyframes.push_back(k);
  }
  return seq;
}

// Touch, slide, hover 1-3 cm, touch again, hover: two touch episodes, ~4 s of hovering.
std::vector<Waypoint> TouchSlideHover(const Vector3d& p0, const Vector3d& p1, const Vector3d& p2) {
  const double touch = -0.001;  // pressed 1 mm: the simulator reports contact
  return {
      {0.0, p0, 0.08, true},   {1.8, p0, 0.08, true},   {2.6, p0, 0.08},
      {3.2, p0, touch},        {3.8, p0, touch},        {5.0, p1, touch},
      {5.4, p1, touch},        {5.9, p1, 0.020},        {6.9, 0.5 * (p1 + p2), 0.012},
      {7.9, p2, 0.028},        {8.5, p2, touch},        {9.1, p2, touch},
      {9.6, p2, 0.015},        {10.6, 0.5 * (p0 + p2), 0.025}, {11.6, p0, 0.012},
      {12.2, p0, 0.09},
  };
}

sim::SimOptions BaseSim(const Vector3d& target, double azimuth, uint64_t seed) {
  sim::SimOptions o = sim::ParseSimUri("desk?path=static&noise=kinect");
  o.path_options.kind = "static";
  o.path_options.target = target;
  o.path_options.radius_m = 0.5;
  o.path_options.height_m = 1.32;
  o.path_options.base_azimuth_rad = azimuth;
  o.seed = seed;
  o.color = false;
  return o;
}

// Fingers along world +x, tilted 45 deg down, palm down.
Quaterniond PointingRotation(double yaw) {
  return Quaterniond(Eigen::AngleAxisd(yaw, Vector3d::UnitZ())) *
         Quaterniond(Eigen::AngleAxisd(45.0 * M_PI / 180.0, Vector3d::UnitY())) *
         Quaterniond(Eigen::AngleAxisd(-M_PI / 2, Vector3d::UnitZ())) *
         Quaterniond(Eigen::AngleAxisd(M_PI, Vector3d::UnitY()));
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double pos = q * (v.size() - 1);
  const std::size_t i = static_cast<std::size_t>(pos);
  const double f = pos - i;
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}

double Mean(const std::vector<double>& v) {
  if (v.empty()) return std::nan("");
  double s = 0;
  for (double x : v) s += x;
  return s / v.size();
}

nlohmann::json Num(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

void Progress(bool on, const std::string& what, int done, int total) {
  if (!on) return;
  if (done % 60 != 0 && done != total) return;
  std::fprintf(stderr, "eval touch: %s %d/%d frames\n", what.c_str(), done, total);
  std::fflush(stderr);
}

struct SequenceStats {
  int episodes = 0, detected = 0;
  std::vector<double> errors_m, latencies_frames;
  int false_downs_hover = 0, false_downs_total = 0;
  double hover_s = 0, non_touch_s = 0;
  std::vector<double> iou;
  double frames_per_s = 0;
  nlohmann::json ToJson() const {
    return {{"touch_episodes", episodes},
            {"touch_detected", detected},
            {"position_error_mm_mean", Num(1000 * Mean(errors_m))},
            {"position_error_mm_p95", Num(1000 * Percentile(errors_m, 0.95))},
            {"latency_frames_mean", Num(Mean(latencies_frames))},
            {"false_touch_downs_while_hovering", false_downs_hover},
            {"false_touch_downs_total", false_downs_total},
            {"hover_s", hover_s},
            {"foreground_iou_mean", Num(Mean(iou))},
            {"frames_per_s", frames_per_s}};
  }
};

// Foreground IoU at the ICP base level against the simulator's hand labels (pixels with a
// valid measurement).
double ForegroundIou(const InteractionPipeline& p, const Frame& frame, uint16_t hand_id) {
  const Image<uint8_t>& mask = p.foreground_mask();
  const int s = 1 << p.base_level();
  Image<uint8_t> gt(mask.width(), mask.height(), 0);
  const Image<float>& d = p.measurement().depth[p.base_level()];
  for (int y = 0; y < mask.height(); ++y)
    for (int x = 0; x < mask.width(); ++x)
      gt(x, y) = frame.gt_object_id(x * s, y * s) == hand_id && d(x, y) > 0 ? 1 : 0;
  return MaskIou(mask, gt);
}

// Why the measured pixels within 2 cm of the true contact are or are not in the touch map (a
// count per TouchPixel kind): what a missed touch lacked.
nlohmann::json TipPixelKinds(const InteractionPipeline& p, const Eigen::Vector3f& contact) {
  const TouchMap& map = p.touch_map();
  const VertexMap& live = p.measurement().vertices[p.base_level()];
  if (map.reason.width() != live.width() || map.reason.height() != live.height()) return {};
  const Rigid3f wc = p.world_from_cam().cast<float>();
  std::array<int, kNumTouchPixelKinds> n{};
  for (int y = 0; y < live.height(); ++y)
    for (int x = 0; x < live.width(); ++x) {
      if (!(live(x, y).z() > 0) || (wc * live(x, y) - contact).squaredNorm() > 4e-4f) continue;
      ++n[std::min<int>(map.reason(x, y), kNumTouchPixelKinds - 1)];
    }
  nlohmann::json j;
  for (int k = 0; k < kNumTouchPixelKinds; ++k)
    if (n[k] > 0) j[TouchPixelName(static_cast<TouchPixel>(k))] = n[k];
  return j;
}

SequenceStats RunSequence(const TouchSequence& seq, const TouchEvalOptions& options,
                          const std::string& out_dir, nlohmann::json& frames_json) {
  sim::SimSource source(seq.sim);
  InteractionPipeline pipeline(options.fusion, options.interaction);
  SequenceStats st;
  const double dt = 1.0 / source.options().fps;
  Frame frame;
  // Ground-truth touch state of the previous frame and the current episode.
  bool in_episode = false, episode_hit = false;
  int episode_start = 0, after_episode = -1;
  std::set<int> counted_false;
  Rigid3d pipeline_from_sim;
  Image<Rgb8> overlay;
  const auto t0 = std::chrono::steady_clock::now();
  int n = 0;
  const int total = static_cast<int>(source.size());
  InteractionResult r;  // reused: its vectors keep their storage
  while (source.Next(frame)) {
    pipeline.process(frame, r);
    const sim::SimGroundTruth& gt = source.ground_truth();
    ++n;
    Progress(options.progress, seq.name, n, total);
    const double d_index = gt.has_hand ? gt.fingertip_distance_m[sim::kIndex] : 1e9;
    double d_min = 1e9;
    if (gt.has_hand)
      for (int f = 0; f < sim::kNumFingers; ++f) d_min = std::min(d_min, gt.fingertip_distance_m[f]);
    const bool touching = d_index < 0.001;
    const bool hovering = d_index >= 0.01 && d_index <= 0.03 && d_min > 0.005;
    if (hovering) st.hover_s += dt;
    if (d_min > 0.005) st.non_touch_s += dt;
    // The pipeline's world is its first camera's frame; the simulator's is the scene's.
    if (n == 1) pipeline_from_sim = frame.gt_world_from_cam->inverse();
    const Eigen::Vector3f gt_point =
        (pipeline_from_sim * gt.fingertip_surface_point[sim::kIndex]).cast<float>();
    // Episodes: runs of touching frames; detected when a touch lies within 30 mm of the contact
    // during the run or up to 3 frames after it.
    if (touching && !in_episode) {
      in_episode = true;
      episode_hit = false;
      episode_start = n;
      ++st.episodes;
    }
    if (!touching && in_episode) {
      in_episode = false;
      after_episode = n + 3;
    }
    for (const input::TouchPoint& t : r.touches) {
      if (t.state == input::TouchState::kUp) continue;
      const float err = (t.position - gt_point).norm();
      if ((in_episode || n <= after_episode) && err < 0.03f) {
        if (!episode_hit) {
          episode_hit = true;
          ++st.detected;
          st.latencies_frames.push_back(n - episode_start);
          after_episode = -1;
        }
        if (touching) st.errors_m.push_back(err);
      }
      if (t.state == input::TouchState::kDown && d_min > 0.005 && !counted_false.count(t.id)) {
        counted_false.insert(t.id);
        ++st.false_downs_total;
        if (hovering) ++st.false_downs_hover;
      }
    }
    if (r.segmenting && gt.has_hand && frame.gt_object_id.width() > 0) {
      const double iou = ForegroundIou(pipeline, frame, source.options().hand_object_id);
      // Frames where the hand is in view (the simulator labels pixels of it).
      bool hand_visible = false;
      for (int y = 0; y < frame.gt_object_id.height() && !hand_visible; y += 4)
        for (int x = 0; x < frame.gt_object_id.width(); x += 4)
          if (frame.gt_object_id(x, y) == source.options().hand_object_id) {
            hand_visible = true;
            break;
          }
      if (hand_visible) st.iou.push_back(iou);
    }
    nlohmann::json fj = {{"frame", n - 1}, {"gt_index_distance_m", d_index},
                         {"foreground_px", r.foreground_pixels},
                         {"tracked", r.background.tracking.state == fusion::TrackingState::kTracked}};
    nlohmann::json tj = nlohmann::json::array();
    for (const input::TouchPoint& t : r.touches) tj.push_back(input::ToJson(t));
    fj["touches"] = tj;
    nlohmann::json cj = nlohmann::json::array();
    for (const input::TouchCandidate& c : r.candidates)
      cj.push_back({{"h_mm", 1000 * c.height_m}, {"err_mm", 1000 * (c.position - gt_point).norm()},
                    {"px", c.area_px}});
    fj["candidates"] = cj;
    const TouchDiagnostics& td = pipeline.touch_diagnostics();
    fj["patches"] = {{"patches", td.patches}, {"too_far", td.too_far},
                     {"no_component", td.no_component}, {"too_wide", td.too_wide},
                     {"centred", td.centred}};
    if (touching && r.segmenting) fj["tip_pixels"] = TipPixelKinds(pipeline, gt_point);
    if (touching) fj["gt_point_m"] = {gt_point.x(), gt_point.y(), gt_point.z()};
    frames_json.push_back(fj);
    if (options.overlay_every > 0 && (n - 1) % options.overlay_every == 0) {
      RenderInteractionOverlay(pipeline, r, overlay);
      char name[64];
      std::snprintf(name, sizeof(name), "/overlay_%05d.png", n - 1);
      WritePngRgb(out_dir + name, overlay);
    }
  }
  const double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  st.frames_per_s = n / std::max(1e-9, secs);
  return st;
}

// A moving camera orbits the desk while a randomly moving hand works over it: ATE of the plain
// pipeline and of the pipeline that masks the foreground, and the foreground IoU.
nlohmann::json TrackingStudy(const TouchEvalOptions& options, std::vector<double>& iou,
                             std::unique_ptr<InteractionPipeline>& keep,
                             Rigid3d& sim_from_pipeline) {
  sim::SimOptions so = sim::ParseSimUri("desk?path=orbit&noise=kinect&hand=generate&frames=240");
  so.color = false;
  so.seed = 7;
  double ate_without = 0, ate_with = 0;
  {
    // The same raycast as the interaction pipeline's (TSDF-gradient normals), so that the
    // segmentation is the only difference between the two runs.
    fusion::FusionOptions plain = options.fusion;
    plain.raycast.vertex_normals = false;
    sim::SimSource source(so);
    const fusion::FuseJobResult r = fusion::FuseSource(
        source, plain, 0, [&](int64_t done, int64_t total, double) {
          Progress(options.progress, "tracking study (plain)", static_cast<int>(done),
                   static_cast<int>(total));
        });
    ate_without = EvaluateTrajectory(r.trajectory, r.ground_truth).ate_rmse_m;
  }
  sim::SimSource source(so);
  keep = std::make_unique<InteractionPipeline>(options.fusion, options.interaction);
  InteractionPipeline* pipeline = keep.get();
  Trajectory est, gt;
  Frame frame;
  int n = 0, lost = 0;
  std::vector<double> local_iou;
  while (source.Next(frame)) {
    const InteractionResult r = pipeline->process(frame);
    lost += r.background.tracking.state != fusion::TrackingState::kTracked;
    est.push_back({frame.timestamp, r.background.tracking.world_from_cam});
    gt.push_back({frame.timestamp, *frame.gt_world_from_cam});
    if (n == 0) sim_from_pipeline = *frame.gt_world_from_cam;
    Progress(options.progress, "tracking study (segmented)", ++n, static_cast<int>(source.size()));
    if (!r.segmenting) continue;
    bool visible = false;
    for (int y = 0; y < frame.gt_object_id.height() && !visible; y += 4)
      for (int x = 0; x < frame.gt_object_id.width(); x += 4)
        if (frame.gt_object_id(x, y) == source.options().hand_object_id) {
          visible = true;
          break;
        }
    if (visible) local_iou.push_back(ForegroundIou(*pipeline, frame, source.options().hand_object_id));
  }
  ate_with = EvaluateTrajectory(est, gt).ate_rmse_m;
  iou.insert(iou.end(), local_iou.begin(), local_iou.end());
  return {{"sequence", source.description()},
          {"ate_without_segmentation_m", ate_without},
          {"ate_with_segmentation_m", ate_with},
          {"lost_with_segmentation", lost},
          {"foreground_iou_mean", Num(Mean(local_iou))},
          {"frames_with_hand", local_iou.size()}};
}

// Dynamic particles over the reconstructed desk, stepped on both cores.
nlohmann::json ParticleRate(const InteractionPipeline& pipeline, const Rigid3d& sim_from_pipeline,
                            int count) {
  particles::StaticParticles surface;
  particles::StaticExtractOptions so;
  const auto t0 = std::chrono::steady_clock::now();
  particles::ExtractStaticParticles(pipeline.volume(), pipeline.fusion_options().integration.truncation_m,
                                    so, surface);
  const double extract_ms = MillisecondsSince(t0);
  particles::ParticleOptions po;
  // Gravity is world -z in the simulator; the pipeline's world is its first camera's frame.
  po.gravity_mps2 = (sim_from_pipeline.inverse().rotation() * Eigen::Vector3d(0, 0, -9.81)).cast<float>();
  po.bounds_min_m = pipeline.volume().origin();
  po.bounds_max_m = pipeline.volume().origin() + pipeline.volume().extent();
  po.max_dynamic = count;
  po.max_static = static_cast<int>(surface.size()) + 1;
  particles::ParticleSystem system(po);
  system.SetStatic(surface.positions);
  // A block of particles 5-25 cm above the desk top (z = 0.75 in the scene), converted into the
  // pipeline's frame as an axis-aligned box around the rotated block's corners.
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(1e9f), hi = -lo;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d p((c & 1) ? 0.3 : -0.3, (c & 2) ? 0.25 : -0.25, (c & 4) ? 1.2 : 0.82);
    const Eigen::Vector3f q = (sim_from_pipeline.inverse() * p).cast<float>();
    lo = lo.cwiseMin(q);
    hi = hi.cwiseMax(q);
  }
  lo = lo.cwiseMax(po.bounds_min_m);
  hi = hi.cwiseMin(po.bounds_max_m);
  nlohmann::json j = {{"static_particles", surface.size()}, {"static_extract_ms", extract_ms}};
  try {
    system.Spawn(lo, hi, count);
  } catch (const Error& e) {
    j["error"] = e.what();
    return j;
  }
  for (int i = 0; i < 5; ++i) system.Step();  // warm the caches and the grid
  const int steps = 60;
  const auto t1 = std::chrono::steady_clock::now();
  for (int i = 0; i < steps; ++i) system.Step();
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  j["dynamic_particles"] = system.num_dynamic();
  j["steps_per_s"] = steps / s;
  j["substeps"] = po.substeps;
  return j;
}

}  // namespace

sim::HandPose PlaceIndexFingertip(const sim::HandShape& shape, const Quaterniond& rotation,
                                  const Vector3d& surface_point, const Vector3d& normal,
                                  double height_m) {
  sim::HandPose pose = sim::NamedPosture("pointing");
  pose.world_from_hand = Rigid3d(rotation, Vector3d::Zero());
  const sim::HandJoints j = sim::ForwardKinematics(shape, pose);
  const double r = sim::FingertipRadius(shape, sim::kIndex);
  const int tip = sim::FingerChain(sim::kIndex).back();
  const Vector3d centre =
      j.fingertips()[sim::kIndex] + r * (j.world_from_joint[tip].rotation() * Vector3d::UnitZ());
  const Vector3d want = surface_point + (r + height_m) * normal.normalized();
  pose.world_from_hand = Rigid3d(rotation, want - centre);
  return pose;
}

std::vector<TouchSequence> BuiltinTouchSequences(uint64_t seed) {
  std::vector<TouchSequence> out;
  const Quaterniond rot = PointingRotation(0.0);
  // Planar: three areas of the desk top that no object covers.
  const std::vector<std::array<Vector3d, 3>> planar = {
      {Vector3d(0.12, -0.02, 0.75), Vector3d(0.22, 0.03, 0.75), Vector3d(0.16, 0.08, 0.75)},
      {Vector3d(-0.20, -0.02, 0.75), Vector3d(-0.10, 0.04, 0.75), Vector3d(-0.16, 0.09, 0.75)},
      {Vector3d(0.25, 0.05, 0.75), Vector3d(0.15, 0.0, 0.75), Vector3d(0.20, -0.05, 0.75)},
  };
  for (std::size_t i = 0; i < planar.size(); ++i) {
    TouchSequence s;
    s.name = "plane_" + std::to_string(i + 1);
    s.surface = "plane";
    const auto& p = planar[i];
    s.sim = BaseSim((p[0] + p[1] + p[2]) / 3, -M_PI / 2 + 0.15 * (static_cast<double>(i) - 1),
                    seed + i);
    Surface surf;
    s.sim.hand_sequence = Script(TouchSlideHover(p[0], p[1], p[2]), surf, rot);
    s.sim.frames = static_cast<int>(s.sim.hand_sequence->duration() * s.sim.fps);
    out.push_back(std::move(s));
  }
  // Curved: the teapot's spherical body (centre and radius read from the scene).
  const sim::Scene desk = sim::BuiltinScene("desk");
  for (const sim::SceneObject& o : desk.objects()) {
    if (o.name != "teapot" || o.spheres.empty()) continue;
    Surface surf;
    surf.sphere = true;
    surf.centre = o.world_from_object * o.spheres[0].head<3>().cast<double>();
    surf.radius = o.spheres[0][3];
    // Points on the upper side that faces the approaching finger (from -x) and the camera (-y),
    // clear of the handle (toward -x, yawed 0.4 rad: its azimuth is about -157 deg) and of the
    // lid (3.5 cm in radius on top): an earlier curved_2 touched the lid's flat top and slid into
    // the handle, the fingertip inside it (the TouchEval test checks the scripts).
    auto on = [&](double nx, double ny, double nz) {
      return (surf.centre + surf.radius * Vector3d(nx, ny, nz).normalized()).eval();
    };
    const std::vector<std::array<Vector3d, 3>> curved = {
        {on(-0.5, -0.4, 0.75), on(-0.2, -0.5, 0.85), on(-0.6, -0.1, 0.8)},
        {on(-0.5, -0.3, 0.75), on(-0.25, -0.7, 0.65), on(-0.4, -0.55, 0.7)},
    };
    for (std::size_t i = 0; i < curved.size(); ++i) {
      TouchSequence s;
      s.name = "curved_" + std::to_string(i + 1);
      s.surface = "curved";
      s.sim = BaseSim(surf.centre, -M_PI / 2 - 0.2 + 0.3 * static_cast<double>(i), seed + 10 + i);
      const auto& p = curved[i];
      s.sim.hand_sequence = Script(TouchSlideHover(p[0], p[1], p[2]), surf, rot);
      s.sim.frames = static_cast<int>(s.sim.hand_sequence->duration() * s.sim.fps);
      out.push_back(std::move(s));
    }
  }
  return out;
}

void TouchEvalOptions::Check() const {
  FF_CHECK(!out_dir.empty(), "eval touch: --out is required");
  FF_CHECK(overlay_every >= 0, "eval touch: --overlay-every must be >= 0");
  FF_CHECK(particles >= 0, "eval touch: --particles must be >= 0");
  fusion.Check();
  interaction.Check();
}

nlohmann::json RunTouchEval(const TouchEvalOptions& options) {
  options.Check();
  std::vector<TouchSequence> sequences;
  if (options.input.empty()) {
    for (TouchSequence& s : BuiltinTouchSequences()) {
      if (options.sequences.empty() ||
          std::find(options.sequences.begin(), options.sequences.end(), s.name) !=
              options.sequences.end())
        sequences.push_back(std::move(s));
    }
    if (sequences.empty()) Fail("eval touch: no built-in sequence matches --sequence");
  } else {
    if (options.input.rfind("sim:", 0) != 0)
      Fail("eval touch: --input must be a sim: source with a hand (the evaluation needs the "
           "simulator's fingertip ground truth), got '", options.input, "'");
    TouchSequence s;
    s.name = "input";
    s.surface = "given";
    s.sim = sim::ParseSimUri(options.input.substr(4));
    if (s.sim.poses.empty() && s.sim.hand == "none")
      Fail("eval touch: ", options.input, " has no hand (add hand=generate or poses=FILE)");
    sequences.push_back(std::move(s));
  }
  EnsureDirectory(options.out_dir);
  SequenceStats all;
  nlohmann::json per_sequence = nlohmann::json::object();
  for (const TouchSequence& s : sequences) {
    const std::string dir = options.out_dir + "/" + s.name;
    EnsureDirectory(dir);
    if (s.sim.hand_sequence) sim::WriteHandSequenceJson(dir + "/hand_poses.json", *s.sim.hand_sequence);
    nlohmann::json frames = nlohmann::json::array();
    const SequenceStats st = RunSequence(s, options, dir, frames);
    WriteJsonFile(dir + "/frames.json", frames);
    nlohmann::json j = st.ToJson();
    j["surface"] = s.surface;
    per_sequence[s.name] = j;
    all.episodes += st.episodes;
    all.detected += st.detected;
    all.errors_m.insert(all.errors_m.end(), st.errors_m.begin(), st.errors_m.end());
    all.latencies_frames.insert(all.latencies_frames.end(), st.latencies_frames.begin(),
                                st.latencies_frames.end());
    all.false_downs_hover += st.false_downs_hover;
    all.false_downs_total += st.false_downs_total;
    all.hover_s += st.hover_s;
    all.non_touch_s += st.non_touch_s;
    all.iou.insert(all.iou.end(), st.iou.begin(), st.iou.end());
    all.frames_per_s += st.frames_per_s / sequences.size();
  }
  nlohmann::json summary;
  summary["sequences"] = per_sequence;
  summary["touch_episodes"] = all.episodes;
  summary["touch_detection_rate"] = all.episodes ? Num(double(all.detected) / all.episodes) : nullptr;
  summary["false_touches_per_minute"] =
      all.hover_s > 0 ? Num(all.false_downs_hover / (all.hover_s / 60)) : nullptr;
  summary["false_touches_per_minute_any_non_touch"] =
      all.non_touch_s > 0 ? Num(all.false_downs_total / (all.non_touch_s / 60)) : nullptr;
  summary["hover_s"] = all.hover_s;
  summary["position_error_mm_mean"] = Num(1000 * Mean(all.errors_m));
  summary["position_error_mm_p95"] = Num(1000 * Percentile(all.errors_m, 0.95));
  summary["button_diameter_95_mm"] = Num(2000 * Percentile(all.errors_m, 0.95));
  summary["touch_latency_frames_mean"] = Num(Mean(all.latencies_frames));
  summary["foreground_iou"] = Num(Mean(all.iou));
  summary["interaction_frames_per_s"] = all.frames_per_s;
  if (options.run_tracking_study) {
    std::vector<double> iou;
    std::unique_ptr<InteractionPipeline> pipeline;
    Rigid3d sim_from_pipeline;
    const nlohmann::json study = TrackingStudy(options, iou, pipeline, sim_from_pipeline);
    summary["tracking_study"] = study;
    summary["ate_with_segmentation_m"] = study["ate_with_segmentation_m"];
    summary["ate_without_segmentation_m"] = study["ate_without_segmentation_m"];
    all.iou.insert(all.iou.end(), iou.begin(), iou.end());
    summary["foreground_iou"] = Num(Mean(all.iou));
    if (options.particles > 0) {
      const nlohmann::json pr = ParticleRate(*pipeline, sim_from_pipeline, options.particles);
      summary["particles"] = pr;
      summary["particles_steps_per_s"] = pr.contains("steps_per_s") ? pr["steps_per_s"] : nlohmann::json();
    }
  }
  WriteJsonFile(options.out_dir + "/summary.json", summary);
  return summary;
}

}  // namespace ff::interact
