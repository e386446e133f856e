#include "ff/retrodepth/hand_classifier.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>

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
                              c.y() - 0.075 + placement.offset_jitter_m * u(rng),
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
                                                double sheet_margin_m) {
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
        rays.valid[i] = i < n ? -1 : 0;
        rays.ox[i] = o.x();
        rays.oy[i] = o.y();
        rays.oz[i] = o.z();
        rays.dx[i] = d.x();
        rays.dy[i] = d.y();
        rays.dz[i] = d.z();
        rays.tnear[i] = 0;
        rays.tfar[i] = std::numeric_limits<float>::infinity();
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
  // The pipeline smooths its contour depths along the contour (3.3.4 rule 3); so do we.
  std::vector<float> z(best->size());
  for (int i = 0; i < best->size(); ++i) z[i] = depth(best->pixels[i].x(), best->pixels[i].y());
  contour::SmoothAlongContour(contour::PostProcessOptions{}.smooth_window, z);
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
        ex.points = ProjectHandContour(tracer, surface, K, world_from_camera);
        ex.posture = p;
        ex.side = shape.side;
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
  forest::ForestOptions f = forest;
  f.num_a = 2;  // set from the postures by Train
  f.Check();
}

forest::Signal HandSignal(const std::vector<Eigen::Vector3f>& contour, float step_m) {
  std::vector<Eigen::Vector3f> valid;
  valid.reserve(contour.size());
  for (const Eigen::Vector3f& p : contour) {
    if (p.allFinite()) valid.push_back(p);
  }
  if (valid.size() < 2) return valid;
  return forest::ResampleClosed(valid, step_m);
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
    for (int i = 0; i < static_cast<int>(s.size()); i += options.sample_stride) {
      samples.push_back(forest::Sample{sig, i, label, 0});
    }
    signals.push_back(std::move(s));
  }
  forest::ForestOptions fo = options.forest;
  fo.num_a = 2 * P;
  fo.num_b = 1;
  forest::Forest f;
  f.Train(signals, samples, fo);
  forest_ = std::move(f);
  postures_ = postures;
  step_m_ = options.step_m;
}

HandClassification HandClassifier::Classify(const std::vector<Eigen::Vector3f>& contour) const {
  FF_CHECK(trained(), "HandClassifier::Classify: the classifier is not trained");
  HandClassification out;
  const forest::Signal s = HandSignal(contour, step_m_);
  if (s.size() < 8) return out;
  const int S = forest_.num_a();
  std::vector<float> dist(S, 0.f);
  for (int i = 0; i < static_cast<int>(s.size()); ++i) forest_.Predict(s, i, dist.data(), nullptr);
  double sum = 0, right = 0;
  for (int k = 0; k < S; ++k) {
    sum += dist[k];
    if (k % 2 == 1) right += dist[k];
  }
  if (!(sum > 0)) return out;
  for (float& v : dist) v = static_cast<float>(v / sum);
  out.state = static_cast<int>(std::max_element(dist.begin(), dist.end()) - dist.begin());
  out.posture = postures_[out.state / 2];
  out.side = out.state % 2 == 1 ? sim::Handedness::kRight : sim::Handedness::kLeft;
  out.state_probability = dist[out.state];
  out.right_probability = right / sum;
  out.state_distribution = std::move(dist);
  out.points = static_cast<int>(s.size());
  return out;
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
  return {{"format", "ff_hand_classifier_v1"},
          {"postures", postures_},
          {"step_m", step_m_},
          {"forest", forest_.ToJson()}};
}

HandClassifier HandClassifier::FromJson(const nlohmann::json& j, const std::string& context) {
  HandClassifier c;
  try {
    FF_CHECK(j.is_object() && j.value("format", "") == "ff_hand_classifier_v1", context,
             ": not a hand classifier file (format ff_hand_classifier_v1)");
    c.postures_ = j.at("postures").get<std::vector<std::string>>();
    c.step_m_ = j.at("step_m").get<float>();
    c.forest_ = forest::Forest::FromJson(j.at("forest"), context);
  } catch (const nlohmann::json::exception& e) {
    Fail(context, ": bad hand classifier: ", e.what());
  }
  FF_CHECK(!c.postures_.empty(), context, ": no postures");
  FF_CHECK(c.step_m_ > 0.0005f && c.step_m_ < 0.05f, context, ": step_m outside (0.0005, 0.05)");
  FF_CHECK(c.forest_.num_a() == 2 * static_cast<int>(c.postures_.size()), context,
           ": the forest has ", c.forest_.num_a(), " states, expected 2 x ", c.postures_.size(),
           " postures");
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

nlohmann::json ToJson(const HandEvalResult& r) {
  return {{"states", r.states},
          {"confusion", r.confusion},
          {"training_contours", r.training_contours},
          {"trials", r.trials},
          {"classified", r.classified},
          {"hand_state_accuracy", r.hand_state_accuracy},
          {"handedness_accuracy", r.handedness_accuracy},
          {"generate_s", r.generate_s},
          {"train_s", r.train_s},
          {"classify_ms", r.classify_ms}};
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
  const Rigid3d world_from_rect =
      world_from_left *
      Rigid3d(Eigen::Matrix3d(calibration.rect_from_left.transpose()), Eigen::Vector3d::Zero());

  HandEvalResult result;
  auto t0 = Clock::now();
  const std::vector<HandContourExample> train =
      GenerateHandContours(options.train, calibration.rectified, world_from_rect);
  result.generate_s = seconds(t0);
  result.training_contours = static_cast<int>(train.size());
  t0 = Clock::now();
  HandClassifier classifier;
  classifier.Train(train, options.train.postures, options.classifier);
  result.train_s = seconds(t0);
  result.states = classifier.states();
  const int S = static_cast<int>(result.states.size());
  result.confusion.assign(S, std::vector<int>(S, 0));

  // Test: unseen poses (another seed), rendered and processed by the whole pipeline.
  const sim::IrStereoRig rig(sensor);
  const StereoRectifier rectifier(calibration);
  RetroDepth retro(calibration.rectified, calibration.baseline_m, pipeline);
  const sim::Scene scene = sim::RetroDepthTableScene(scene_options);
  sim::SceneTracer tracer(scene);
  HandPlacementOptions test_placement = placement;
  test_placement.distance_jitter_m = 0;  // the evaluation's distance
  sim::IrStereoPair raw;
  Image<uint8_t> rl, rr;
  RetroDepthFrame frame;
  int state_ok = 0, side_ok = 0;
  double classify_s = 0;
  const int P = static_cast<int>(options.train.postures.size());
  for (int side = 0; side < 2; ++side) {
    sim::HandShape shape;
    shape.side = side == 0 ? sim::Handedness::kLeft : sim::Handedness::kRight;
    for (int p = 0; p < P; ++p) {
      for (int k = 0; k < options.test_poses_per_state; ++k) {
        const int index = (side * P + p) * options.test_poses_per_state + k;
        const sim::HandPose pose =
            PlaceHandOverSheet(options.train.postures[p], test_placement, options.test_seed, index);
        const sim::HandJoints joints = sim::ForwardKinematics(shape, pose);
        const sim::HandSurface surface = sim::BuildHandSurface(shape, joints);
        tracer.SetHand(&surface);
        rig.Render(tracer, world_from_left, 100000 + index, raw);
        rectifier.Rectify(0, raw.left, rl);
        rectifier.Rectify(1, raw.right, rr);
        retro.Process(rl, rr, frame);
        ++result.trials;
        const Contour3D* hand = nullptr;
        for (const Contour3D& c : frame.foreground) {
          if (c.valid() && (hand == nullptr || c.contour.size() > hand->contour.size())) {
            hand = &c;
          }
        }
        if (hand == nullptr) continue;
        t0 = Clock::now();
        const HandClassification h = classifier.Classify(hand->points);
        classify_s += seconds(t0);
        if (h.state < 0) continue;
        ++result.classified;
        const int truth = HandClassifier::StateIndex(p, shape.side);
        ++result.confusion[truth][h.state];
        state_ok += h.state == truth;
        side_ok += h.side == shape.side;
      }
    }
  }
  tracer.SetHand(nullptr);
  result.hand_state_accuracy = static_cast<double>(state_ok) / result.trials;
  result.handedness_accuracy = static_cast<double>(side_ok) / result.trials;
  result.classify_ms = result.classified ? 1000.0 * classify_s / result.classified : 0;
  return result;
}

}  // namespace ff::retrodepth
