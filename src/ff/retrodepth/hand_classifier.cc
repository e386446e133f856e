#include "ff/retrodepth/hand_classifier.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>

#include <Eigen/Eigenvalues>

#include "ff/contour/contour.h"
#include "ff/contour/postprocess.h"
#include "ff/core/error.h"
#include "ff/core/image.h"
#include "ff/io/json.h"
#include "ff/sim/hand_sequence.h"
#include "ff/sim/ir_stereo.h"

namespace ff::retrodepth {

void HandPlacementOptions::Check() const {
  FF_CHECK(rig_height_m > 0.2 && rig_height_m < 2,
           "HandPlacementOptions: rig_height_m must be in (0.2, 2) m");
  FF_CHECK(hand_distance_m > 0.15 && hand_distance_m + distance_jitter_m < rig_height_m - 0.05,
           "HandPlacementOptions: hand_distance_m (+ distance_jitter_m) must be in (0.15, "
           "rig_height_m - 0.05) m");
  FF_CHECK(distance_jitter_m >= 0 && distance_jitter_m < 0.1,
           "HandPlacementOptions: distance_jitter_m must be in [0, 0.1) m");
  FF_CHECK(offset_jitter_m >= 0 && offset_jitter_m < 0.05,
           "HandPlacementOptions: offset_jitter_m must be in [0, 0.05) m");
  FF_CHECK(yaw_jitter_rad >= 0 && yaw_jitter_rad < 0.8,
           "HandPlacementOptions: yaw_jitter_rad must be in [0, 0.8) rad");
  FF_CHECK(angle_jitter_rad >= 0 && angle_jitter_rad < 0.5,
           "HandPlacementOptions: angle_jitter_rad must be in [0, 0.5) rad");
  FF_CHECK(std::isfinite(wrist_south_m) && wrist_south_m >= 0 && wrist_south_m <= 0.15,
           "HandPlacementOptions: wrist_south_m must be in [0, 0.15] m");
}

sim::HandPose PlaceHandOverSheet(const std::string& name, const HandPlacementOptions& placement,
                                 uint64_t seed, int index) {
  placement.Check();
  std::mt19937_64 rng(seed * 1000003ull + static_cast<uint64_t>(index));
  std::uniform_real_distribution<double> u(-1, 1);
  const sim::RetroDepthSceneOptions scene;
  const Eigen::Vector2d c = sim::LargeSheetCenter();
  const double distance = placement.hand_distance_m + placement.distance_jitter_m * u(rng);
  const Eigen::Vector3d wrist(c.x() + placement.offset_jitter_m * u(rng),
                              c.y() - placement.wrist_south_m + placement.offset_jitter_m * u(rng),
                              scene.table_height_m + placement.rig_height_m - distance);
  const Eigen::Quaterniond yaw(
      Eigen::AngleAxisd(placement.yaw_jitter_rad * u(rng), Eigen::Vector3d::UnitZ()));
  const Eigen::Quaterniond palm_down(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()));
  // NamedPosture gives open_up its palm-up rotation and open_down its palm-down one.
  sim::HandPose pose = sim::NamedPosture(name, Rigid3d(palm_down, wrist));
  pose.world_from_hand = Rigid3d(yaw * pose.world_from_hand.rotation(), wrist);
  for (auto& finger : pose.angles) {
    for (double& a : finger) a += placement.angle_jitter_rad * u(rng);
  }
  sim::ClampToLimits(pose);
  pose.posture = name;
  return pose;
}

std::vector<Eigen::Vector3f> ProjectHandContour(const sim::SceneTracer& tracer,
                                                const sim::HandSurface& hand, const Intrinsics& K,
                                                const Rigid3d& world_from_camera,
                                                double sheet_margin_m, bool pipeline_gaps) {
  const uint16_t hand_id = hand.object_id;
  K.Check();
  FF_CHECK(sheet_margin_m >= 0 && sheet_margin_m < 0.1,
           "ProjectHandContour: sheet_margin_m must be in [0, 0.1) m");
  const int W = K.width, H = K.height;
  // The large sheet's top (a rectangle in the plane z = table + 1 mm), shrunk by the margin.
  const sim::RetroDepthSceneOptions scene;
  const Eigen::Vector2d c = sim::LargeSheetCenter();
  const double sheet_z = scene.table_height_m + 0.001;
  const double hx = 0.5 * sim::kLargeSheetSizeX - sheet_margin_m;
  const double hy = 0.5 * sim::kLargeSheetSizeY - sheet_margin_m;
  const Rigid3d camera_from_world = world_from_camera.inverse();
  int x0 = W, x1 = -1, y0 = H, y1 = -1;
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d corner(c.x() + (k & 1 ? hx : -hx), c.y() + (k & 2 ? hy : -hy), sheet_z);
    const Eigen::Vector3d p = camera_from_world * corner;
    if (p.z() <= 0) continue;
    const Eigen::Vector2f q = K.project(p.cast<float>());
    x0 = std::min(x0, static_cast<int>(std::floor(q.x())) - 1);
    x1 = std::max(x1, static_cast<int>(std::ceil(q.x())) + 1);
    y0 = std::min(y0, static_cast<int>(std::floor(q.y())) - 1);
    y1 = std::max(y1, static_cast<int>(std::ceil(q.y())) + 1);
  }
  // Only the hand's projected bounds (capsule ends and spheres, padded by their radii) need rays.
  int hx0 = W, hx1 = -1, hy0 = H, hy1 = -1;
  auto grow = [&](const Eigen::Vector3f& p_world, float radius) {
    const Eigen::Vector3f p = (camera_from_world * p_world.cast<double>()).cast<float>();
    if (p.z() <= 0.01f) {  // behind the camera: no useful bound
      hx0 = hy0 = 0, hx1 = W - 1, hy1 = H - 1;
      return;
    }
    const Eigen::Vector2f q = K.project(p);
    const float r = radius * static_cast<float>(std::max(K.fx, K.fy)) / p.z() + 3.f;
    hx0 = std::min(hx0, static_cast<int>(std::floor(q.x() - r)));
    hx1 = std::max(hx1, static_cast<int>(std::ceil(q.x() + r)));
    hy0 = std::min(hy0, static_cast<int>(std::floor(q.y() - r)));
    hy1 = std::max(hy1, static_cast<int>(std::ceil(q.y() + r)));
  };
  for (const sim::HandCapsule& cap : hand.capsules) {
    grow(cap.a, cap.radius_a);
    grow(cap.b, cap.radius_b);
  }
  for (const sim::HandSphere& sph : hand.spheres) grow(sph.center, sph.radius);
  x0 = std::max({x0, hx0, 0}), y0 = std::max({y0, hy0, 0});
  x1 = std::min({x1, hx1, W - 1}), y1 = std::min({y1, hy1, H - 1});
  if (x1 < x0 || y1 < y0) return {};
  Image<uint8_t> region(W, H, 0);
  Image<float> depth(W, H, 0.f);
  const Eigen::Matrix3f R = world_from_camera.rotation_matrix().cast<float>();
  const Eigen::Vector3f o = world_from_camera.translation().cast<float>();
  sim::RayPacket16 rays;
  sim::HitPacket16 hits;
  sim::HitInfo info;
  Eigen::Vector3f normal;
  for (int y = y0; y <= y1; ++y) {
    for (int xs = x0; xs <= x1; xs += 16) {
      const int n = std::min(16, x1 - xs + 1);
      for (int i = 0; i < 16; ++i) {
        const int x = xs + std::min(i, n - 1);
        const Eigen::Vector3f d = R * Eigen::Vector3f(static_cast<float>((x - K.cx) / K.fx),
                                                      static_cast<float>((y - K.cy) / K.fy), 1.f);
        rays.Set(i, o, d, i < n);
      }
      tracer.Intersect16(rays, hits);
      for (int i = 0; i < n; ++i) {
        if (!tracer.Decode(hits, i, info, normal) || info.object_id != hand_id) continue;
        // Keep the hand only where it lies in front of the sheet (the widget's hull clips it).
        const float t_sheet = (static_cast<float>(sheet_z) - o.z()) / rays.dz[i];
        if (!(t_sheet > 0)) continue;
        const float wx = o.x() + t_sheet * rays.dx[i], wy = o.y() + t_sheet * rays.dy[i];
        if (std::abs(wx - c.x()) > hx || std::abs(wy - c.y()) > hy) continue;
        region(xs + i, y) = 255;
        depth(xs + i, y) = hits.t[i];  // the ray has z = 1 in the camera frame
      }
    }
  }
  std::vector<contour::Contour> contours;
  contour::TraceOptions trace;
  trace.threshold = 128;
  trace.subpixel = true;  // crossings halfway to the outside pixel, as the blurred edge gives
  contour::TraceContours(region, ImageView<const uint8_t>(), trace, contours);
  const contour::Contour* best = nullptr;
  for (const contour::Contour& ct : contours) {
    if (!ct.hole && (best == nullptr || ct.size() > best->size())) best = &ct;
  }
  std::vector<Eigen::Vector3f> out;
  if (best == nullptr) return out;
  std::vector<float> z(best->size());
  if (pipeline_gaps) {
    // As the pipeline: only points that cross their scanline get a depth (the contour stereo
    // matches crossings), then the post-processing of 3.3.4 (rule 1 invalidates where the contour
    // runs along the scanline, e.g. across a fingertip pointing up or down the image; the
    // gaps are filled from the neighbours).
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (int i = 0; i < best->size(); ++i) {
      z[i] = best->crossing[i] ? depth(best->pixels[i].x(), best->pixels[i].y()) : nan;
    }
    contour::PostProcessContourDepth(*best, contour::PostProcessOptions{}, z);
  } else {
    // The pipeline smooths its contour depths along the contour (3.3.4 rule 3); so do we.
    for (int i = 0; i < best->size(); ++i) z[i] = depth(best->pixels[i].x(), best->pixels[i].y());
    contour::SmoothAlongContour(contour::PostProcessOptions{}.smooth_window, z);
  }
  out.reserve(best->size());
  for (int i = 0; i < best->size(); ++i) {
    out.push_back(K.unproject(best->points[i].x(), best->points[i].y(), z[i]));
  }
  return out;
}

void HandDataOptions::Check() const {
  FF_CHECK(!postures.empty() && postures.size() <= 100,
           "HandDataOptions: postures must hold 1..100 names");
  for (const std::string& p : postures) sim::NamedPosture(p);  // throws on an unknown name
  FF_CHECK(poses_per_state >= 1 && poses_per_state <= 100000,
           "HandDataOptions: poses_per_state must be in 1..100000");
  placement.Check();
}

std::vector<HandContourExample> GenerateHandContours(const HandDataOptions& options,
                                                     const Intrinsics& K,
                                                     const Rigid3d& world_from_camera) {
  options.Check();
  // The hand lies in front of every widget, so the table with the large sheet alone gives the
  // same silhouette (the sheet clipping is analytic, in ProjectHandContour).
  sim::RetroDepthSceneOptions table;
  table.keyboard = table.disc = table.strip = table.pad = false;
  const sim::Scene scene = sim::RetroDepthTableScene(table);
  sim::SceneTracer tracer(scene);
  const Rigid3d camera_from_world = world_from_camera.inverse();
  std::vector<HandContourExample> out;
  const int P = static_cast<int>(options.postures.size());
  for (int side = 0; side < 2; ++side) {
    sim::HandShape shape;
    shape.side = side == 0 ? sim::Handedness::kLeft : sim::Handedness::kRight;
    for (int p = 0; p < P; ++p) {
      for (int k = 0; k < options.poses_per_state; ++k) {
        const int index = (side * P + p) * options.poses_per_state + k;
        const sim::HandPose pose =
            PlaceHandOverSheet(options.postures[p], options.placement, options.seed, index);
        const sim::HandJoints joints = sim::ForwardKinematics(shape, pose);
        const sim::HandSurface surface = sim::BuildHandSurface(shape, joints);
        tracer.SetHand(&surface);
        HandContourExample ex;
        ex.points = ProjectHandContour(tracer, surface, K, world_from_camera, 0.0025,
                                       options.pipeline_gaps);
        ex.posture = p;
        ex.side = shape.side;
        const auto tips = joints.fingertips();
        for (int f = 0; f < sim::kNumFingers; ++f) {
          ex.fingertips[f] = (camera_from_world * tips[f]).cast<float>();
        }
        if (ex.points.size() >= 24) out.push_back(std::move(ex));
      }
    }
  }
  tracer.SetHand(nullptr);
  return out;
}

void HandClassifierOptions::Check() const {
  FF_CHECK(step_m > 0.0005f && step_m < 0.05f && std::isfinite(step_m),
           "HandClassifierOptions: step_m must be in (0.0005, 0.05) m");
  FF_CHECK(sample_stride >= 1 && sample_stride <= 100,
           "HandClassifierOptions: sample_stride must be in 1..100");
  FF_CHECK(tip_stride >= 1 && tip_stride <= 100,
           "HandClassifierOptions: tip_stride must be in 1..100");
  labels.Check();
  FF_CHECK(mirror_height_margin_m >= 0 && mirror_height_margin_m < 0.05 &&
               mirror_side_margin_m >= 0 && mirror_side_margin_m < 0.2,
           "HandClassifierOptions: mirror_height_margin_m must be in [0, 0.05) m and "
           "mirror_side_margin_m in [0, 0.2) m");
  FF_CHECK(mode_window >= 1 && mode_window <= 31 && mode_window % 2 == 1,
           "HandClassifierOptions: mode_window must be odd, 1..31");
  FF_CHECK(min_run >= 1 && min_run <= 100, "HandClassifierOptions: min_run must be in 1..100");
  FF_CHECK(curvature_offset >= 1 && curvature_offset <= 50,
           "HandClassifierOptions: curvature_offset must be in 1..50");
  forest::ForestOptions f = forest;
  f.num_a = 2;  // set from the postures by Train
  f.num_b = kNumFingertipLabels;
  f.Check();
}

const char* FingertipLabelName(int label) {
  static const char* const kNames[kNumFingertipLabels] = {"thumb", "index", "middle",
                                                          "ring",  "pinky", "reject"};
  FF_CHECK(label >= 0 && label < kNumFingertipLabels, "FingertipLabelName: label ", label,
           " outside [0, ", static_cast<int>(kNumFingertipLabels), ")");
  return kNames[label];
}

void FingertipLabelOptions::Check() const {
  FF_CHECK(tip_max_distance_m > 0 && tip_max_distance_m < 0.05f,
           "FingertipLabelOptions: tip_max_distance_m must be in (0, 0.05) m");
  FF_CHECK(tip_radius_m > 0 && tip_radius_m < 0.05f,
           "FingertipLabelOptions: tip_radius_m must be in (0, 0.05) m");
}

std::vector<int> LabelFingertips(const forest::Signal& signal, float step_m,
                                 const std::array<Eigen::Vector3f, sim::kNumFingers>& fingertips,
                                 const FingertipLabelOptions& options) {
  options.Check();
  FF_CHECK(step_m > 0 && std::isfinite(step_m), "LabelFingertips: step_m must be > 0");
  const int n = static_cast<int>(signal.size());
  std::vector<int> labels(n, kTipReject);
  std::vector<float> best(n, std::numeric_limits<float>::infinity());
  // Half-width of the window along the contour, points (the arc length bounds the 3D distance).
  const int half = static_cast<int>(std::ceil(options.tip_radius_m / step_m));
  for (int f = 0; f < sim::kNumFingers; ++f) {
    const Eigen::Vector3f& tip = fingertips[f];
    if (!tip.allFinite()) continue;
    int nearest = -1;
    float d_nearest = std::numeric_limits<float>::infinity();
    for (int i = 0; i < n; ++i) {
      const float d = (signal[i] - tip).norm();
      if (d < d_nearest) d_nearest = d, nearest = i;
    }
    if (nearest < 0 || d_nearest > options.tip_max_distance_m) continue;  // hidden fingertip
    const Eigen::Vector3f& silhouette_tip = signal[nearest];
    for (int k = -std::min(half, n / 2); k <= std::min(half, (n - 1) / 2); ++k) {
      const int i = ((nearest + k) % n + n) % n;
      if ((signal[i] - silhouette_tip).norm() > options.tip_radius_m) continue;
      const float d = (signal[i] - tip).norm();
      if (d < best[i]) best[i] = d, labels[i] = f;
    }
  }
  return labels;
}

std::vector<Fingertip> LocateFingertips(const forest::Signal& signal,
                                        const std::vector<int>& labels,
                                        const std::vector<float>& probability, int mode_window,
                                        int min_run, int curvature_offset) {
  std::vector<Fingertip> out;
  LocateFingertips(signal, labels, probability, mode_window, min_run, curvature_offset, out);
  return out;
}

void LocateFingertips(const forest::Signal& signal, const std::vector<int>& labels,
                      const std::vector<float>& probability, int mode_window, int min_run,
                      int curvature_offset, std::vector<Fingertip>& out) {
  out.clear();
  const int n = static_cast<int>(signal.size());
  FF_CHECK(static_cast<int>(labels.size()) == n && static_cast<int>(probability.size()) == n,
           "LocateFingertips: ", labels.size(), " labels and ", probability.size(),
           " probabilities for ", n, " points");
  FF_CHECK(mode_window >= 1 && mode_window % 2 == 1, "LocateFingertips: mode_window must be odd");
  FF_CHECK(min_run >= 1 && curvature_offset >= 1,
           "LocateFingertips: min_run and curvature_offset must be >= 1");
  for (int l : labels) {
    FF_CHECK(l >= 0 && l < kNumFingertipLabels, "LocateFingertips: label ", l, " outside [0, ",
             static_cast<int>(kNumFingertipLabels), ")");
  }
  if (n < 3) return;
  // 1. Running mode along the closed contour (ties keep the point's own label, else the
  //    smaller label).
  const int h = std::min(mode_window / 2, (n - 1) / 2);
  thread_local std::vector<int> filtered;
  filtered.resize(n);
  for (int i = 0; i < n; ++i) {
    std::array<int, kNumFingertipLabels> count{};
    for (int k = -h; k <= h; ++k) ++count[labels[((i + k) % n + n) % n]];
    int mode = labels[i];
    for (int l = 0; l < kNumFingertipLabels; ++l) {
      if (count[l] > count[mode]) mode = l;
    }
    filtered[i] = mode;
  }
  // 2. Runs of one label (connected components on the closed contour); the longest run of each
  //    finger (ties: the larger mean probability).
  int start = 0;
  while (start < n && filtered[start] == filtered[(start + n - 1) % n]) ++start;
  if (start == n) start = 0;  // one label all round: one run
  struct Run {
    int first = 0, length = 0;
    double probability = 0;
  };
  std::array<Run, sim::kNumFingers> best{};
  for (int k = 0; k < n;) {
    const int first = (start + k) % n, label = filtered[first];
    int length = 0;
    double p = 0;
    while (k < n && filtered[(start + k) % n] == label) {
      p += probability[(start + k) % n];
      ++length, ++k;
    }
    if (label == kTipReject || length < min_run) continue;
    p /= length;
    Run& b = best[label];
    if (length > b.length || (length == b.length && p > b.probability)) b = Run{first, length, p};
  }
  // 3. The point of largest curvature of each run: the turning angle between the chords to
  //    +- curvature_offset points, in the image plane (x, y), where the silhouette is sharpest.
  const int c = std::min(curvature_offset, (n - 1) / 2);
  for (int f = 0; f < sim::kNumFingers; ++f) {
    const Run& r = best[f];
    if (r.length == 0) continue;
    int tip = r.first;
    double best_angle = -1;
    for (int k = 0; k < r.length; ++k) {
      const int i = (r.first + k) % n;
      const Eigen::Vector2f a = signal[i].head<2>() - signal[((i - c) % n + n) % n].head<2>();
      const Eigen::Vector2f b = signal[(i + c) % n].head<2>() - signal[i].head<2>();
      const float na = a.norm(), nb = b.norm();
      if (!(na > 0 && nb > 0)) continue;
      const double angle = std::acos(std::clamp(a.dot(b) / (na * nb), -1.f, 1.f));
      if (angle > best_angle) best_angle = angle, tip = i;
    }
    Fingertip t;
    t.finger = f;
    t.position_m = signal[tip];
    t.signal_index = tip;
    t.probability = r.probability;
    out.push_back(t);
  }
}

HandFrameCues ComputeHandFrameCues(const forest::Signal& signal, int thumb_index) {
  HandFrameCues cues;
  const int n = static_cast<int>(signal.size());
  if (n < 16 || thumb_index >= n) return cues;
  // Palm plane: least squares, then again without the points far from the first fit.
  thread_local std::vector<uint8_t> use;
  thread_local std::vector<double> dist, sorted;
  use.assign(n, 1);
  dist.resize(n);
  Eigen::Vector3d c = Eigen::Vector3d::Zero(), normal = Eigen::Vector3d::UnitZ();
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();
  for (int pass = 0; pass < 2; ++pass) {
    c.setZero();
    int m = 0;
    for (int i = 0; i < n; ++i) {
      if (use[i]) c += signal[i].cast<double>(), ++m;
    }
    if (m < 8) return cues;
    c /= m;
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (int i = 0; i < n; ++i) {
      if (!use[i]) continue;
      const Eigen::Vector3d d = signal[i].cast<double>() - c;
      cov += d * d.transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    axes = eig.eigenvectors();
    normal = axes.col(0);
    if (normal.dot(c) > 0) normal = -normal;  // toward the camera at the origin
    for (int i = 0; i < n; ++i) dist[i] = std::abs(normal.dot(signal[i].cast<double>() - c));
    if (pass == 0) {
      sorted.assign(dist.begin(), dist.end());
      std::nth_element(sorted.begin(), sorted.begin() + n / 2, sorted.end());
      const double band = std::max(0.004, 2 * sorted[n / 2]);
      for (int i = 0; i < n; ++i) use[i] = dist[i] <= band;
    }
  }
  // x' along the principal in-plane axis, toward the image's top (camera -y); y' = z' x x'.
  Eigen::Vector3d x = axes.col(2) - normal * normal.dot(axes.col(2));
  if (!(x.norm() > 1e-9)) return cues;
  x.normalize();
  if (x.y() > 0) x = -x;
  const Eigen::Vector3d y = normal.cross(x);
  double m2 = 0, m3 = 0, far = -1;
  int thumb = thumb_index;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d d = signal[i].cast<double>() - c;
    const double h = normal.dot(d);
    m2 += h * h, m3 += h * h * h;
    // The open hand's thumb spreads farthest from its axis (50 deg out; the little finger 11).
    const double lateral = std::abs(y.dot(d));
    if (thumb_index < 0 && lateral > far) far = lateral, thumb = i;
  }
  m2 /= n, m3 /= n;
  if (!(m2 > 0) || thumb < 0) return cues;
  cues.palmar_skew = m3 / std::pow(m2, 1.5);
  cues.thumb = thumb;
  const Eigen::Vector3d t = signal[thumb].cast<double>() - c;
  cues.thumb_height = normal.dot(t);
  cues.thumb_side = y.dot(t);
  cues.valid = std::isfinite(cues.palmar_skew) && std::isfinite(cues.thumb_side);
  return cues;
}

int MirrorPairResolver::Resolve(const HandFrameCues& c) const {
  if (!enabled || !c.valid) return -1;
  // Undecided when the thumb is too close to either threshold (e.g. a finger taken for it).
  if (std::abs(c.thumb_height - height_threshold) < height_margin_m ||
      std::abs(c.thumb_side - side_threshold) < side_margin_m) {
    return -1;
  }
  return state[2 * (c.thumb_height > height_threshold) + (c.thumb_side > side_threshold)];
}

nlohmann::json MirrorPairResolver::ToJson() const {
  return {{"enabled", enabled},
          {"posture_a", posture_a},
          {"posture_b", posture_b},
          {"height_threshold", height_threshold},
          {"height_margin_m", height_margin_m},
          {"side_margin_m", side_margin_m},
          {"side_threshold", side_threshold},
          {"state", state},
          {"train_accuracy", train_accuracy},
          {"train_contours", train_contours}};
}

namespace {

// The threshold on `v` between the binary classes `y`: halfway between the two classes'
// medians (robust to the few contours whose cue went wrong; a threshold that merely maximised
// the training accuracy would sit at the edge of one class).
double StumpThreshold(const std::vector<double>& v, const std::vector<int>& y) {
  std::vector<double> cls[2];
  for (size_t i = 0; i < v.size(); ++i) cls[y[i] != 0].push_back(v[i]);
  double median[2] = {0, 0};
  for (int c = 0; c < 2; ++c) {
    if (cls[c].empty()) return 0;
    std::nth_element(cls[c].begin(), cls[c].begin() + cls[c].size() / 2, cls[c].end());
    median[c] = cls[c][cls[c].size() / 2];
  }
  return 0.5 * (median[0] + median[1]);
}

}  // namespace

forest::Signal HandSignal(const std::vector<Eigen::Vector3f>& contour, float step_m) {
  forest::Signal out;
  HandSignal(contour, step_m, out);
  return out;
}

void HandSignal(const std::vector<Eigen::Vector3f>& contour, float step_m, forest::Signal& out,
                std::vector<int>* source) {
  thread_local std::vector<Eigen::Vector3f> valid;
  thread_local std::vector<int> index;  // of each finite point in `contour`
  valid.clear();
  index.clear();
  for (int i = 0; i < static_cast<int>(contour.size()); ++i) {
    if (!contour[i].allFinite()) continue;
    valid.push_back(contour[i]);
    index.push_back(i);
  }
  // Fewer than 2 points: copied as they are.
  forest::ResampleClosed(valid, step_m, out, source);
  if (source) {
    for (int& k : *source) k = index[k];
  }
}

void HandClassifier::Train(const std::vector<HandContourExample>& examples,
                           const std::vector<std::string>& postures,
                           const HandClassifierOptions& options) {
  options.Check();
  FF_CHECK(!postures.empty() && postures.size() <= 100,
           "HandClassifier::Train: postures must hold 1..100 names");
  FF_CHECK(!examples.empty(), "HandClassifier::Train: no training contours");
  const int P = static_cast<int>(postures.size());
  std::vector<forest::Signal> signals;
  std::vector<forest::Sample> samples;
  for (size_t e = 0; e < examples.size(); ++e) {
    const HandContourExample& ex = examples[e];
    FF_CHECK(ex.posture >= 0 && ex.posture < P, "HandClassifier::Train: contour ", e,
             " has posture ", ex.posture, " outside [0, ", P, ")");
    forest::Signal s = HandSignal(ex.points, options.step_m);
    FF_CHECK(s.size() >= 8, "HandClassifier::Train: contour ", e, " is too short (", s.size(),
             " points after resampling)");
    const int sig = static_cast<int>(signals.size());
    const int label = StateIndex(ex.posture, ex.side);
    const std::vector<int> tips = LabelFingertips(s, options.step_m, ex.fingertips, options.labels);
    // Every sample_stride-th point, plus every tip_stride-th fingertip point (counted per run).
    int tip_count = 0;
    for (int i = 0; i < static_cast<int>(s.size()); ++i) {
      const bool take = tips[i] == kTipReject ? i % options.sample_stride == 0
                                              : tip_count++ % options.tip_stride == 0;
      if (take) samples.push_back(forest::Sample{sig, i, label, tips[i]});
    }
    signals.push_back(std::move(s));
  }
  forest::ForestOptions fo = options.forest;
  fo.num_a = 2 * P;
  fo.num_b = kNumFingertipLabels;
  forest::Forest f;
  f.Train(signals, samples, fo);
  forest_ = std::move(f);
  postures_ = postures;
  step_m_ = options.step_m;
  labels_ = options.labels;
  mode_window_ = options.mode_window;
  min_run_ = options.min_run;
  curvature_offset_ = options.curvature_offset;
  // The mirror pair's second stage: cues of the pair's training contours -> stumps -> the state
  // of each outcome.
  resolver_ = MirrorPairResolver{};
  const auto a = std::find(postures.begin(), postures.end(), options.mirror_a);
  const auto b = std::find(postures.begin(), postures.end(), options.mirror_b);
  if (a == postures.end() || b == postures.end() || a == b) return;
  MirrorPairResolver r;
  r.posture_a = static_cast<int>(a - postures.begin());
  r.posture_b = static_cast<int>(b - postures.begin());
  r.height_margin_m = options.mirror_height_margin_m;
  r.side_margin_m = options.mirror_side_margin_m;
  std::vector<HandFrameCues> cues;
  std::vector<int> truth;
  for (const HandContourExample& ex : examples) {
    if (ex.posture != r.posture_a && ex.posture != r.posture_b) continue;
    const HandFrameCues c = ComputeHandFrameCues(HandSignal(ex.points, step_m_));
    if (!c.valid) continue;
    cues.push_back(c);
    truth.push_back(StateIndex(ex.posture, ex.side));
  }
  if (cues.size() < 8) return;
  const int m = static_cast<int>(cues.size());
  std::vector<double> height(m), side(m);
  std::vector<int> facing(m), chirality(m);
  for (int i = 0; i < m; ++i) {
    height[i] = cues[i].thumb_height;
    side[i] = cues[i].thumb_side;
    const bool is_b = truth[i] / 2 == r.posture_b, right = truth[i] % 2 == 1;
    facing[i] = is_b;
    chirality[i] = is_b != right;  // the outline: mirrored by either the side or the facing
  }
  r.height_threshold = StumpThreshold(height, facing);
  r.side_threshold = StumpThreshold(side, chirality);
  std::array<std::array<int, 4>, 4> count{};  // [outcome][which of the pair's four states]
  const int states[4] = {2 * r.posture_a, 2 * r.posture_a + 1, 2 * r.posture_b,
                         2 * r.posture_b + 1};
  auto slot = [&](int state) {
    return static_cast<int>(std::find(states, states + 4, state) - states);
  };
  auto outcome = [&](const HandFrameCues& c) {
    return 2 * (c.thumb_height > r.height_threshold) + (c.thumb_side > r.side_threshold);
  };
  for (int i = 0; i < m; ++i) ++count[outcome(cues[i])][slot(truth[i])];
  for (int o = 0; o < 4; ++o) {
    const int k = static_cast<int>(std::max_element(count[o].begin(), count[o].end()) -
                                   count[o].begin());
    r.state[o] = count[o][k] > 0 ? states[k] : -1;
  }
  int ok = 0;
  for (int i = 0; i < m; ++i) ok += r.state[outcome(cues[i])] == truth[i];
  r.train_contours = m;
  r.train_accuracy = static_cast<double>(ok) / m;
  // Four distinct states, one per outcome, or the cues do not decide the pair.
  std::array<int, 4> sorted = r.state;
  std::sort(sorted.begin(), sorted.end());
  r.enabled = sorted[0] >= 0 && std::adjacent_find(sorted.begin(), sorted.end()) == sorted.end();
  resolver_ = r;
}

HandClassification HandClassifier::Classify(const std::vector<Eigen::Vector3f>& contour) const {
  HandClassification out;
  Classify(contour, out);
  return out;
}

namespace {

// Empties `out` to "no contour" keeping the storage of its vectors.
void ResetClassification(HandClassification& out) {
  out.state = -1;
  out.posture.clear();
  out.side = sim::Handedness::kRight;
  out.state_probability = out.right_probability = 0;
  out.resolved = false;
  out.cues = HandFrameCues{};
  out.state_distribution.clear();
  out.points = 0;
  out.point_labels.clear();
  out.point_label_probability.clear();
  out.fingertips.clear();
}

}  // namespace

void HandClassifier::Classify(const std::vector<Eigen::Vector3f>& contour,
                              HandClassification& out) const {
  FF_CHECK(trained(), "HandClassifier::Classify: the classifier is not trained");
  thread_local forest::Signal signal;
  thread_local std::vector<int> source;
  HandSignal(contour, step_m_, signal, &source);
  ClassifyForest(contour, signal, source, out);
  if (out.state < 0 || !resolver_.enabled) return;
  // The pair's four states together against each other posture's two.
  const std::vector<float>& d = out.state_distribution;
  const int a = resolver_.posture_a, b = resolver_.posture_b;
  const float pair = d[2 * a] + d[2 * a + 1] + d[2 * b] + d[2 * b + 1];
  for (int p = 0; p < static_cast<int>(postures_.size()); ++p) {
    if (p != a && p != b && d[2 * p] + d[2 * p + 1] >= pair) return;
  }
  out.cues = ComputeHandFrameCues(signal);
  const int state = resolver_.Resolve(out.cues);
  if (state < 0) return;
  out.resolved = true;
  out.state = state;
  out.posture = postures_[state / 2];
  out.side = state % 2 == 1 ? sim::Handedness::kRight : sim::Handedness::kLeft;
  out.state_probability = out.state_distribution[state];
}

void HandClassifier::ClassifyForest(const std::vector<Eigen::Vector3f>& contour,
                                    const forest::Signal& s, const std::vector<int>& source,
                                    HandClassification& out) const {
  ResetClassification(out);
  if (s.size() < 8) return;
  const int S = forest_.num_a();
  const int n = static_cast<int>(s.size());
  thread_local forest::PaddedSignal padded;
  forest_.PadSignal(s, padded);
  std::vector<float>& dist = out.state_distribution;
  dist.assign(S, 0.f);
  out.point_labels.resize(n);
  out.point_label_probability.resize(n);
  thread_local std::vector<float> tips;  // n x fingertip labels
  tips.assign(static_cast<size_t>(n) * kNumFingertipLabels, 0.f);
  forest_.PredictRange(padded, 0, n, dist.data(), tips.data());
  for (int i = 0; i < n; ++i) {
    const float* tip = tips.data() + static_cast<size_t>(i) * kNumFingertipLabels;
    const int l = static_cast<int>(std::max_element(tip, tip + kNumFingertipLabels) - tip);
    out.point_labels[i] = l;
    out.point_label_probability[i] = tip[l];
  }
  LocateFingertips(s, out.point_labels, out.point_label_probability, mode_window_, min_run_,
                   curvature_offset_, out.fingertips);
  // The caller's point nearest the resampled tip: the nearer end of the contour segment the tip
  // lies on (its start, or the next finite point around the contour).
  const int m = static_cast<int>(contour.size());
  for (Fingertip& t : out.fingertips) {
    const int a = source[t.signal_index];
    int b = (a + 1) % m;
    while (b != a && !contour[b].allFinite()) b = (b + 1) % m;
    t.index = (contour[b] - t.position_m).squaredNorm() < (contour[a] - t.position_m).squaredNorm()
                  ? b
                  : a;
  }
  double sum = 0, right = 0;
  for (int k = 0; k < S; ++k) {
    sum += dist[k];
    if (k % 2 == 1) right += dist[k];
  }
  if (!(sum > 0)) {
    ResetClassification(out);
    return;
  }
  for (float& v : dist) v = static_cast<float>(v / sum);
  out.state = static_cast<int>(std::max_element(dist.begin(), dist.end()) - dist.begin());
  out.posture = postures_[out.state / 2];
  out.side = out.state % 2 == 1 ? sim::Handedness::kRight : sim::Handedness::kLeft;
  out.state_probability = dist[out.state];
  out.right_probability = right / sum;
  out.points = n;
}

std::vector<std::string> HandClassifier::states() const {
  std::vector<std::string> out;
  for (const std::string& p : postures_) {
    out.push_back(p + "_left");
    out.push_back(p + "_right");
  }
  return out;
}

nlohmann::json HandClassifier::ToJson() const {
  return {{"format", "ff_hand_classifier_v3"},
          {"postures", postures_},
          {"mirror_pair", resolver_.ToJson()},
          {"step_m", step_m_},
          {"fingertips",
           {{"tip_max_distance_m", labels_.tip_max_distance_m},
            {"tip_radius_m", labels_.tip_radius_m},
            {"mode_window", mode_window_},
            {"min_run", min_run_},
            {"curvature_offset", curvature_offset_}}},
          {"forest", forest_.ToJson()}};
}

HandClassifier HandClassifier::FromJson(const nlohmann::json& j, const std::string& context) {
  HandClassifier c;
  try {
    const std::string format = j.is_object() ? j.value("format", "") : "";
    FF_CHECK(format == "ff_hand_classifier_v3" || format == "ff_hand_classifier_v2", context,
             ": not a hand classifier file (format ff_hand_classifier_v3 or _v2)");
    if (format == "ff_hand_classifier_v3") {  // v2 files have no mirror-pair stage
      const nlohmann::json& m = j.at("mirror_pair");
      MirrorPairResolver& r = c.resolver_;
      r.enabled = m.at("enabled").get<bool>();
      r.posture_a = m.at("posture_a").get<int>();
      r.posture_b = m.at("posture_b").get<int>();
      r.height_threshold = m.at("height_threshold").get<double>();
      r.height_margin_m = m.at("height_margin_m").get<double>();
      r.side_margin_m = m.at("side_margin_m").get<double>();
      r.side_threshold = m.at("side_threshold").get<double>();
      r.state = m.at("state").get<std::array<int, 4>>();
      r.train_accuracy = m.at("train_accuracy").get<double>();
      r.train_contours = m.at("train_contours").get<int>();
    }
    c.postures_ = j.at("postures").get<std::vector<std::string>>();
    c.step_m_ = j.at("step_m").get<float>();
    const nlohmann::json& t = j.at("fingertips");
    c.labels_.tip_max_distance_m = t.at("tip_max_distance_m").get<float>();
    c.labels_.tip_radius_m = t.at("tip_radius_m").get<float>();
    c.mode_window_ = t.at("mode_window").get<int>();
    c.min_run_ = t.at("min_run").get<int>();
    c.curvature_offset_ = t.at("curvature_offset").get<int>();
    c.forest_ = forest::Forest::FromJson(j.at("forest"), context);
  } catch (const nlohmann::json::exception& e) {
    Fail(context, ": bad hand classifier: ", e.what());
  }
  FF_CHECK(!c.postures_.empty(), context, ": no postures");
  for (const std::string& p : c.postures_) {
    FF_CHECK(std::count(c.postures_.begin(), c.postures_.end(), p) == 1, context, ": posture '", p,
             "' listed twice");
  }
  FF_CHECK(c.step_m_ > 0.0005f && c.step_m_ < 0.05f, context, ": step_m outside (0.0005, 0.05)");
  try {
    c.labels_.Check();
  } catch (const Error& e) {
    Fail(context, ": ", e.what());
  }
  FF_CHECK(c.mode_window_ >= 1 && c.mode_window_ <= 31 && c.mode_window_ % 2 == 1 &&
               c.min_run_ >= 1 && c.min_run_ <= 100 && c.curvature_offset_ >= 1 &&
               c.curvature_offset_ <= 50,
           context, ": fingertip mode_window / min_run / curvature_offset out of range");
  FF_CHECK(c.forest_.num_a() == 2 * static_cast<int>(c.postures_.size()), context,
           ": the forest has ", c.forest_.num_a(), " states, expected 2 x ", c.postures_.size(),
           " postures");
  FF_CHECK(c.forest_.num_b() == kNumFingertipLabels, context, ": the forest has ",
           c.forest_.num_b(), " fingertip labels, expected ",
           static_cast<int>(kNumFingertipLabels));
  if (c.resolver_.enabled) {
    const MirrorPairResolver& r = c.resolver_;
    const int P = static_cast<int>(c.postures_.size());
    FF_CHECK(r.posture_a >= 0 && r.posture_a < P && r.posture_b >= 0 && r.posture_b < P &&
                 r.posture_a != r.posture_b && std::isfinite(r.height_threshold) &&
                 r.height_margin_m >= 0 && r.side_margin_m >= 0 &&
                 std::isfinite(r.side_threshold),
             context, ": bad mirror_pair postures or thresholds");
    for (int st : r.state) {
      FF_CHECK(st / 2 == r.posture_a || st / 2 == r.posture_b, context,
               ": mirror_pair state ", st, " is not one of the pair's");
    }
  }
  return c;
}

void HandClassifier::Save(const std::string& path) const { WriteJsonFile(path, ToJson()); }

HandClassifier HandClassifier::Load(const std::string& path) {
  return FromJson(ReadJsonFile(path), path);
}

void HandEvalOptions::Check() const {
  train.Check();
  classifier.Check();
  FF_CHECK(test_poses_per_state >= 1 && test_poses_per_state <= 10000,
           "HandEvalOptions: test_poses_per_state must be in 1..10000");
  FF_CHECK(test_seed != train.seed, "HandEvalOptions: test_seed must differ from train.seed");
}

std::vector<HandTestPose> ReadHandTestPoses(const std::string& path,
                                            const std::vector<std::string>& postures,
                                            const HandPlacementOptions& placement, uint64_t seed) {
  const sim::HandSequence seq = sim::ReadHandSequenceJson(path);  // names the file on error
  FF_CHECK(!seq.keyframes.empty(), path, ": the pose file has no frames");
  std::string known;
  for (const std::string& p : postures) known += (known.empty() ? "" : ", ") + p;
  std::vector<HandTestPose> out;
  for (size_t k = 0; k < seq.keyframes.size(); ++k) {
    const sim::HandPose& given = seq.keyframes[k].pose;
    FF_CHECK(!given.posture.empty(), path, ": frame ", k,
             " has no \"posture\" label (the hand state to score)");
    const auto it = std::find(postures.begin(), postures.end(), given.posture);
    FF_CHECK(it != postures.end(), path, ": frame ", k, ": posture '", given.posture,
             "' is not a state of the classifier (", known, ")");
    HandTestPose t;
    t.shape = seq.shape;
    t.posture = static_cast<int>(it - postures.begin());
    t.pose = PlaceHandOverSheet(given.posture, placement, seed, static_cast<int>(k));
    t.pose.angles = given.angles;  // the file's fingers; the wrist placed over the sheet
    t.pose.posture = given.posture;
    out.push_back(std::move(t));
  }
  return out;
}

namespace {
double QuantileOf(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}
}  // namespace

nlohmann::json ToJson(const HandEvalResult& r) {
  nlohmann::json acc = nlohmann::json::object(), points = nlohmann::json::object();
  for (int l = 0; l < kNumFingertipLabels; ++l) {
    acc[FingertipLabelName(l)] = r.tip_accuracy[l];
    points[FingertipLabelName(l)] = r.tip_points[l];
  }
  return {{"states", r.states},
          {"confusion", r.confusion},
          {"training_contours", r.training_contours},
          {"trials", r.trials},
          {"classified", r.classified},
          {"hand_state_accuracy", r.hand_state_accuracy},
          {"handedness_accuracy", r.handedness_accuracy},
          {"handedness_confusion", r.side_confusion},
          {"forest_only",
           {{"hand_state_accuracy", r.forest_state_accuracy},
            {"handedness_accuracy", r.forest_handedness_accuracy},
            {"confusion", r.forest_confusion}}},
          {"resolved_by_3d_cues", r.resolved},
          {"mirror_pair", r.mirror_pair},
          {"generate_s", r.generate_s},
          {"train_s", r.train_s},
          {"classify_ms", r.classify_ms},
          {"fingertip_accuracy", acc},
          {"fingertip_points", points},
          {"fingertip_confusion", r.tip_confusion},
          {"fingertips_visible", r.tips_visible},
          {"fingertips_detected", r.tips_detected},
          {"fingertips_false", r.tips_false},
          {"fingertip_error_mm",
           {{"mean", r.tip_error_mm_mean},
            {"median", r.tip_error_mm_median},
            {"p95", r.tip_error_mm_p95}}}};
}

void CheckHandEvalInputs(const HandEvalOptions& options) {
  options.Check();
  std::vector<std::string> postures = options.train.postures;
  if (!options.forest_path.empty()) postures = HandClassifier::Load(options.forest_path).postures();
  if (!options.poses_path.empty()) {
    ReadHandTestPoses(options.poses_path, postures, options.train.placement, options.test_seed);
  }
}

Rigid3d HandTrainingCamera(const StereoCalibration& calibration, double rig_height_m) {
  const Rigid3d world_from_left = sim::RigAboveTable(sim::RetroDepthSceneOptions{}.table_height_m,
                                                     rig_height_m, sim::LargeSheetCenter());
  return world_from_left *
         Rigid3d(Eigen::Matrix3d(calibration.rect_from_left.transpose()), Eigen::Vector3d::Zero());
}

HandClassifier TrainHandClassifier(const HandDataOptions& data,
                                   const HandClassifierOptions& options,
                                   const StereoCalibration& calibration, int* contours,
                                   double* generate_s, double* train_s) {
  using Clock = std::chrono::steady_clock;
  data.Check();
  options.Check();
  calibration.Check();
  auto t0 = Clock::now();
  const std::vector<HandContourExample> train = GenerateHandContours(
      data, calibration.rectified, HandTrainingCamera(calibration, data.placement.rig_height_m));
  if (generate_s) *generate_s = std::chrono::duration<double>(Clock::now() - t0).count();
  if (contours) *contours = static_cast<int>(train.size());
  t0 = Clock::now();
  HandClassifier classifier;
  classifier.Train(train, data.postures, options);
  if (train_s) *train_s = std::chrono::duration<double>(Clock::now() - t0).count();
  return classifier;
}

HandEvalResult EvaluateHandStates(const HandEvalOptions& options,
                                  const StereoCalibration& calibration,
                                  const sim::IrStereoOptions& sensor,
                                  const RetroDepthOptions& pipeline) {
  using Clock = std::chrono::steady_clock;
  auto seconds = [](Clock::time_point t0) {
    return std::chrono::duration<double>(Clock::now() - t0).count();
  };
  options.Check();
  calibration.Check();
  const HandPlacementOptions& placement = options.train.placement;
  const sim::RetroDepthSceneOptions scene_options;
  const Rigid3d world_from_left = sim::RigAboveTable(
      scene_options.table_height_m, placement.rig_height_m, sim::LargeSheetCenter());
  const Rigid3d rect_from_world = HandTrainingCamera(calibration, placement.rig_height_m).inverse();

  HandEvalResult result;
  HandClassifier classifier;
  if (!options.forest_path.empty()) {
    classifier = HandClassifier::Load(options.forest_path);
  } else {
    classifier =
        TrainHandClassifier(options.train, options.classifier, calibration,
                            &result.training_contours, &result.generate_s, &result.train_s);
  }
  result.states = classifier.states();
  const int S = static_cast<int>(result.states.size());
  result.confusion.assign(S, std::vector<int>(S, 0));
  result.forest_confusion.assign(S, std::vector<int>(S, 0));
  result.side_confusion.assign(2, std::vector<int>(2, 0));
  nlohmann::json pair_trials = nlohmann::json::array();
  int forest_state_ok = 0, forest_side_ok = 0;
  result.tip_confusion.assign(kNumFingertipLabels, std::vector<int>(kNumFingertipLabels, 0));

  // Test hands: unseen poses (another seed) or the pose file's.
  HandPlacementOptions test_placement = placement;
  test_placement.distance_jitter_m = 0;  // the evaluation's distance
  std::vector<HandTestPose> tests;
  if (!options.poses_path.empty()) {
    tests = ReadHandTestPoses(options.poses_path, classifier.postures(), test_placement,
                              options.test_seed);
  } else {
    const int P = static_cast<int>(classifier.postures().size());
    for (int side = 0; side < 2; ++side) {
      for (int p = 0; p < P; ++p) {
        for (int k = 0; k < options.test_poses_per_state; ++k) {
          const int index = (side * P + p) * options.test_poses_per_state + k;
          HandTestPose t;
          t.shape.side = side == 0 ? sim::Handedness::kLeft : sim::Handedness::kRight;
          t.posture = p;
          t.pose = PlaceHandOverSheet(classifier.postures()[p], test_placement, options.test_seed,
                                      index);
          tests.push_back(std::move(t));
        }
      }
    }
  }

  // Rendered and processed by the whole pipeline.
  const sim::IrStereoRig rig(sensor);
  const StereoRectifier rectifier(calibration);
  RetroDepth retro(calibration.rectified, calibration.baseline_m, pipeline);
  const sim::Scene scene = sim::RetroDepthTableScene(scene_options);
  sim::SceneTracer tracer(scene);
  sim::IrStereoPair raw;
  Image<uint8_t> rl, rr;
  RetroDepthFrame frame;
  int state_ok = 0, side_ok = 0;
  double classify_s = 0;
  std::array<int, kNumFingertipLabels> tip_ok{};
  std::vector<double> tip_errors;
  for (size_t index = 0; index < tests.size(); ++index) {
    const HandTestPose& test = tests[index];
    const sim::HandJoints joints = sim::ForwardKinematics(test.shape, test.pose);
    const sim::HandSurface surface = sim::BuildHandSurface(test.shape, joints);
    tracer.SetHand(&surface);
    rig.Render(tracer, world_from_left, 100000 + static_cast<int64_t>(index), raw);
    rectifier.Rectify(0, raw.left, rl);
    rectifier.Rectify(1, raw.right, rr);
    retro.Process(rl, rr, frame);
    ++result.trials;
    const Contour3D* hand = nullptr;
    for (const Contour3D& c : frame.foreground) {
      if (c.valid() && (hand == nullptr || c.contour.size() > hand->contour.size())) hand = &c;
    }
    if (hand == nullptr) continue;
    auto t0 = Clock::now();
    const HandClassification h = classifier.Classify(hand->points);
    classify_s += seconds(t0);
    if (h.state < 0) continue;
    ++result.classified;
    const int truth = HandClassifier::StateIndex(test.posture, test.shape.side);
    ++result.confusion[truth][h.state];
    state_ok += h.state == truth;
    side_ok += h.side == test.shape.side;
    ++result.side_confusion[truth % 2][h.state % 2];
    const int forest_state = static_cast<int>(
        std::max_element(h.state_distribution.begin(), h.state_distribution.end()) -
        h.state_distribution.begin());
    ++result.forest_confusion[truth][forest_state];
    forest_state_ok += forest_state == truth;
    double right = 0;
    for (int k = 1; k < S; k += 2) right += h.state_distribution[k];
    forest_side_ok += (right > 0.5) == (truth % 2 == 1);
    result.resolved += h.resolved;
    if (h.cues.valid || forest_state != truth || h.state != truth) {
      nlohmann::json t = {{"trial", index}, {"truth", truth}, {"forest", forest_state},
                          {"state", h.state}, {"resolved", h.resolved}};
      if (h.cues.valid) {
        t["palmar_skew"] = h.cues.palmar_skew;
        t["thumb_side_mm"] = 1000 * h.cues.thumb_side;
        t["thumb_height_mm"] = 1000 * h.cues.thumb_height;
      }
      if (forest_state != truth || h.state != truth) t["distribution"] = h.state_distribution;
      pair_trials.push_back(t);
    }
    // Fingertips: the same resampled contour as Classify's, labelled from the skeleton.
    std::array<Eigen::Vector3f, sim::kNumFingers> tips;
    const auto tips_world = joints.fingertips();
    for (int f = 0; f < sim::kNumFingers; ++f) {
      tips[f] = (rect_from_world * tips_world[f]).cast<float>();
    }
    const forest::Signal signal = HandSignal(hand->points, classifier.step_m());
    const std::vector<int> labels =
        LabelFingertips(signal, classifier.step_m(), tips, classifier.labels());
    FF_CHECK(labels.size() == h.point_labels.size(),
             "EvaluateHandStates: resampled contours differ");
    std::array<bool, sim::kNumFingers> visible{};
    for (size_t i = 0; i < labels.size(); ++i) {
      ++result.tip_points[labels[i]];
      ++result.tip_confusion[labels[i]][h.point_labels[i]];
      tip_ok[labels[i]] += labels[i] == h.point_labels[i];
      if (labels[i] != kTipReject) visible[labels[i]] = true;
    }
    for (int f = 0; f < sim::kNumFingers; ++f) result.tips_visible += visible[f];
    for (const Fingertip& t : h.fingertips) {
      if (!visible[t.finger]) {
        ++result.tips_false;
        continue;
      }
      ++result.tips_detected;
      tip_errors.push_back(1000.0 * (t.position_m - tips[t.finger]).norm());
    }
  }
  tracer.SetHand(nullptr);
  result.forest_state_accuracy = static_cast<double>(forest_state_ok) / result.trials;
  result.forest_handedness_accuracy = static_cast<double>(forest_side_ok) / result.trials;
  result.mirror_pair = {{"resolver", classifier.resolver().ToJson()}, {"trials", pair_trials}};
  result.hand_state_accuracy = static_cast<double>(state_ok) / result.trials;
  result.handedness_accuracy = static_cast<double>(side_ok) / result.trials;
  result.classify_ms = result.classified ? 1000.0 * classify_s / result.classified : 0;
  for (int l = 0; l < kNumFingertipLabels; ++l) {
    result.tip_accuracy[l] =
        result.tip_points[l] ? static_cast<double>(tip_ok[l]) / result.tip_points[l] : 0;
  }
  if (!tip_errors.empty()) {
    double sum = 0;
    for (double e : tip_errors) sum += e;
    result.tip_error_mm_mean = sum / tip_errors.size();
    result.tip_error_mm_median = QuantileOf(tip_errors, 0.5);
    result.tip_error_mm_p95 = QuantileOf(tip_errors, 0.95);
  }
  return result;
}

}  // namespace ff::retrodepth
