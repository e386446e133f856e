#include "ff/retrodepth/run_job.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <memory>
#include <sstream>
#include <vector>

#include "ff/core/error.h"
#include "ff/input/events.h"
#include "ff/io/atomic_file.h"
#include "ff/io/json.h"
#include "ff/io/png.h"
#include "ff/retrodepth/user_tasks.h"
#include "ff/sim/hand.h"
#include "ff/sim/hand_sequence.h"
#include "ff/sim/raycast.h"

namespace ff::retrodepth {
namespace {

constexpr double kFrameRateHz = 60;

std::string FrameName(const std::string& dir, const char* prefix, int i) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%s_%06d.png", prefix, i);
  return dir + "/" + buf;
}

bool IsFile(const std::string& path) {
  std::error_code ec;
  return std::filesystem::is_regular_file(path, ec);
}

// Grey 8-bit image from a PNG (grey files are read through the RGB reader: channel 0).
void ReadGrey(const std::string& path, Image<uint8_t>& out) {
  const Image<Rgb8> rgb = ReadPngRgb(path);
  out.resize(rgb.width(), rgb.height());
  for (int y = 0; y < rgb.height(); ++y) {
    for (int x = 0; x < rgb.width(); ++x) out(x, y) = rgb(x, y).r;
  }
}

nlohmann::json PointsJson(const Contour3D& c) {
  nlohmann::json pts = nlohmann::json::array();
  for (const Eigen::Vector3f& p : c.points) {
    if (p.allFinite()) {
      pts.push_back({p.x(), p.y(), p.z()});
    } else {
      pts.push_back(nullptr);
    }
  }
  return {{"points", pts}, {"matched", c.matched}, {"hole", c.contour.hole}};
}

// A real tip (fingertip, pen) has the bright widget just outside it; a corner where the
// foreground pass clipped a contour to a widget's hull has the dark object continuing there.
bool BordersWidget(const Image<uint8_t>& rectified, const contour::Contour& c, int i,
                   int threshold) {
  const Eigen::Vector2f q = c.pixels[i].cast<float>() + 3.f * c.normals[i];
  const int x = static_cast<int>(std::lround(q.x())), y = static_cast<int>(std::lround(q.y()));
  return x >= 0 && y >= 0 && x < rectified.width() && y < rectified.height() &&
         rectified(x, y) >= threshold;
}

// The widget whose bounding box holds `pixel` (the smallest when several do), -1 when none.
int WidgetUnder(const std::vector<Contour3D>& widgets, const std::vector<WidgetPlane>& planes,
                const Eigen::Vector2f& pixel) {
  int best = -1;
  long best_area = 0;
  for (int w = 0; w < static_cast<int>(widgets.size()); ++w) {
    const contour::Contour& c = widgets[w].contour;
    if (!planes[w].valid || pixel.x() < c.min_x || pixel.x() > c.max_x || pixel.y() < c.min_y ||
        pixel.y() > c.max_y) {
      continue;
    }
    const long area = static_cast<long>(c.max_x - c.min_x + 1) * (c.max_y - c.min_y + 1);
    if (best < 0 || area < best_area) best = w, best_area = area;
  }
  return best;
}

void Mark(Image<Rgb8>& img, const Eigen::Vector2f& p, int r, Rgb8 colour) {
  const int cx = static_cast<int>(std::lround(p.x())), cy = static_cast<int>(std::lround(p.y()));
  for (int y = cy - r; y <= cy + r; ++y) {
    for (int x = cx - r; x <= cx + r; ++x) {
      if (x >= 0 && y >= 0 && x < img.width() && y < img.height()) img(x, y) = colour;
    }
  }
}

void DrawFrame(const Image<uint8_t>& grey, const RetroDepthFrame& frame, Image<Rgb8>& out) {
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
  for (const Contour3D& c : frame.foreground) {
    for (int i = 0; i < c.contour.size(); ++i) {
      const Eigen::Vector2i& p = c.contour.pixels[i];
      // Depth from 0.3 m (red) to 0.6 m (blue); white = no depth.
      const float z = c.depth_m[i];
      if (std::isnan(z)) {
        out(p.x(), p.y()) = Rgb8{255, 255, 255};
        continue;
      }
      const float t = std::clamp((z - 0.3f) / 0.3f, 0.f, 1.f);
      out(p.x(), p.y()) =
          Rgb8{static_cast<uint8_t>(255 * (1 - t)), 64, static_cast<uint8_t>(255 * t)};
    }
  }
}

// Where the frames come from: the simulated rig or a folder of raw pairs.
struct PairSource {
  StereoCalibration calibration;
  int frames = 0;
  std::function<void(int, Image<uint8_t>&, Image<uint8_t>&)> read;  // raw (distorted) pair
  std::string description;
};

struct SimWorld {
  sim::Scene scene;
  std::unique_ptr<sim::SceneTracer> tracer;
  std::unique_ptr<sim::IrStereoRig> rig;
  Rigid3d world_from_left;
  sim::HandSurface surface;
  SimRunSource source;
};

}  // namespace

bool ParseSimRunSource(const std::string& uri, SimRunSource& out) {
  if (uri.rfind("sim:", 0) != 0) return false;
  const std::string rest = uri.substr(4);
  const size_t q = rest.find('?');
  const std::string name = rest.substr(0, q);
  FF_CHECK(name == "retrodepth", uri, ": the RetroDepth run knows the sim source 'retrodepth', got '",
           name, "'");
  SimRunSource s;
  if (q != std::string::npos) {
    std::stringstream ss(rest.substr(q + 1));
    std::string kv;
    while (std::getline(ss, kv, '&')) {
      const size_t eq = kv.find('=');
      FF_CHECK(eq != std::string::npos && eq > 0, uri, ": expected key=value, got '", kv, "'");
      const std::string k = kv.substr(0, eq), v = kv.substr(eq + 1);
      auto to_int = [&](long lo, long hi) {
        size_t used = 0;
        long x = 0;
        try {
          x = std::stol(v, &used);
        } catch (const std::exception&) {
          used = 0;
        }
        FF_CHECK(used == v.size() && !v.empty() && x >= lo && x <= hi, uri, ": ", k,
                 " must be an integer in ", lo, "..", hi, ", got '", v, "'");
        return x;
      };
      if (k == "frames") {
        s.frames = static_cast<int>(to_int(1, 100000));
      } else if (k == "seed") {
        s.seed = static_cast<uint64_t>(to_int(0, 1L << 40));
      } else if (k == "posture") {
        try {
          sim::NamedPosture(v);
        } catch (const Error& e) {
          Fail(uri, ": posture: ", e.what());
        }
        s.posture = v;
      } else if (k == "stylus") {
        s.stylus = to_int(0, 1) != 0;
      } else if (k == "views") {
        s.views = static_cast<int>(to_int(10, 60));
      } else {
        Fail(uri, ": unknown key '", k, "' (frames, seed, posture, stylus, views)");
      }
    }
  }
  out = s;
  return true;
}

void RunJobOptions::Check() const {
  FF_CHECK(!input.empty(), "retrodepth run: no --input SOURCE");
  FF_CHECK(!out.empty(), "retrodepth run: no --out folder");
  FF_CHECK(overlay_every >= 0, "retrodepth run: overlay_every must be >= 0");
  FF_CHECK(max_frames >= 0, "retrodepth run: max_frames must be >= 0");
  FF_CHECK(std::isfinite(stylus_touch_m) && stylus_touch_m >= 0 && stylus_touch_m < 0.05f,
           "retrodepth run: stylus_touch_m must be in [0, 0.05) m");
  pipeline.Check();
  fingertips.Check();
  touch.Check();
  stylus.Check();
  sensor.Check();
}

nlohmann::json RunRetroDepthJob(const RunJobOptions& options) {
  options.Check();
  // 1. The source, checked before anything is written.
  PairSource source;
  std::shared_ptr<SimWorld> world;
  SimRunSource sim_source;
  if (ParseSimRunSource(options.input, sim_source)) {
    world = std::make_shared<SimWorld>();
    world->source = sim_source;
    const sim::RetroDepthSceneOptions scene_options;
    world->scene = sim::RetroDepthTableScene(scene_options);
    const Eigen::Vector2d c = sim::LargeSheetCenter();
    const double sheet_top = scene_options.table_height_m + 0.001;
    if (sim_source.stylus) {
      sim::AddStylus(world->scene, Eigen::Vector3d(c.x() + 0.10, c.y() + 0.06, sheet_top),
                     Eigen::Vector3d(0.3, -0.5, 0.8).normalized());
    }
    world->tracer = std::make_unique<sim::SceneTracer>(world->scene);
    world->rig = std::make_unique<sim::IrStereoRig>(options.sensor);
    world->world_from_left = sim::RigAboveTable(scene_options.table_height_m, 0.55, c);
    CheckerboardOptions board;
    board.views = sim_source.views;
    board.seed = sim_source.seed + 3;
    source.calibration = CalibrateSimulatedRig(*world->rig, board);
    source.frames = sim_source.frames;
    source.description = options.input;
    source.read = [world, sheet_top, c](int f, Image<uint8_t>& left, Image<uint8_t>& right) {
      // The fingertip sweeps along x over the sheet; it rests on the sheet for the middle third
      // of the frames and is lifted up to 4 cm before and after.
      const int n = world->source.frames;
      const double phase = n > 1 ? static_cast<double>(f) / (n - 1) : 0.5;
      const double lift = 0.04 * std::clamp((std::abs(phase - 0.5) - 1.0 / 6) * 3, 0.0, 1.0);
      const Eigen::Vector3d target(c.x() - 0.06 + 0.12 * phase, c.y() + 0.05, sheet_top + lift);
      UserTaskOptions user;
      user.seed = world->source.seed;
      sim::HandShape shape;
      const sim::HandPose pose = PointingUserPose(target, true, sheet_top + lift, user, 0, shape,
                                                  world->source.posture);
      world->surface = sim::BuildHandSurface(shape, sim::ForwardKinematics(shape, pose));
      world->tracer->SetHand(&world->surface);
      sim::IrStereoPair pair;
      world->rig->Render(*world->tracer, world->world_from_left, f, pair);
      left = std::move(pair.left);
      right = std::move(pair.right);
    };
  } else {
    const std::string dir = options.input;
    std::error_code ec;
    FF_CHECK(std::filesystem::is_directory(dir, ec), dir,
             ": not a folder of stereo pairs nor a sim:retrodepth source");
    const std::string calib_path = dir + "/calibration.json";
    FF_CHECK(IsFile(calib_path), calib_path, ": missing (the folder needs the rig's calibration)");
    source.calibration = CalibrationFromJson(ReadJsonFile(calib_path), calib_path);
    source.calibration.Check();
    while (IsFile(FrameName(dir, "left", source.frames))) ++source.frames;
    FF_CHECK(source.frames > 0, dir, ": no left_000000.png");
    for (int f = 0; f < source.frames; ++f) {
      FF_CHECK(IsFile(FrameName(dir, "right", f)), FrameName(dir, "right", f), ": missing");
    }
    const int w = source.calibration.left.width, h = source.calibration.left.height;
    source.description = dir;
    source.read = [dir, w, h](int f, Image<uint8_t>& left, Image<uint8_t>& right) {
      ReadGrey(FrameName(dir, "left", f), left);
      ReadGrey(FrameName(dir, "right", f), right);
      FF_CHECK(left.width() == w && left.height() == h, FrameName(dir, "left", f), ": ",
               left.width(), "x", left.height(), ", the calibration's camera is ", w, "x", h);
      FF_CHECK(right.width() == w && right.height() == h, FrameName(dir, "right", f), ": ",
               right.width(), "x", right.height(), ", the calibration's camera is ", w, "x", h);
    };
  }
  const int frames =
      options.max_frames > 0 ? std::min(options.max_frames, source.frames) : source.frames;

  // 2. Outputs.
  EnsureDirectory(options.out);
  if (options.overlay_every > 0) EnsureDirectory(options.out + "/overlays");
  if (options.save_raw) EnsureDirectory(options.out + "/raw");
  input::EventLog contours_log(options.out + "/contours.jsonl");
  input::EventLog events(options.out + "/events.jsonl");

  // 3. The pipeline per frame.
  const StereoCalibration& calib = source.calibration;
  const StereoRectifier rectifier(calib);
  RetroDepth retro(calib.rectified, calib.baseline_m, options.pipeline);
  TouchDetector touch(options.touch);
  Image<uint8_t> raw_left, raw_right, rl, rr;
  Image<Rgb8> overlay;
  RetroDepthFrame frame;
  std::vector<WidgetPlane> planes;
  std::vector<FingertipOverWidget> tips;
  std::vector<input::TouchPoint> hovers;
  int n_touch = 0, n_hover = 0, n_stylus = 0, n_widget = 0, n_overlays = 0, n_pressed = 0;
  bool stylus_seen = false;
  const int bright = options.pipeline.background.threshold;
  input::StylusPoint last_stylus;
  for (int f = 0; f < frames; ++f) {
    const double t = f / kFrameRateHz;
    source.read(f, raw_left, raw_right);
    if (options.save_raw) {
      WritePngGray8(FrameName(options.out + "/raw", "left", f), raw_left);
      WritePngGray8(FrameName(options.out + "/raw", "right", f), raw_right);
    }
    rectifier.Rectify(0, raw_left, rl);
    rectifier.Rectify(1, raw_right, rr);
    retro.Process(rl, rr, frame);

    // Widgets: planes and poses.
    planes.assign(frame.widgets.size(), WidgetPlane{});
    nlohmann::json widget_lines = nlohmann::json::array();
    for (size_t w = 0; w < frame.widgets.size(); ++w) {
      const Contour3D& c = frame.widgets[w];
      widget_lines.push_back(PointsJson(c));
      if (!c.valid()) continue;
      planes[w] = FitSurfacePlane(c.points);
      if (!planes[w].valid) continue;
      input::ObjectPose pose;
      pose.id = static_cast<int>(w);
      pose.timestamp = t;
      pose.label = "widget";
      pose.world_from_object = WidgetPose(c, planes[w]);
      pose.residual_m = planes[w].rms_m;
      events.Write(pose);
      ++n_widget;
    }
    // Stylus (sharpest peak of a foreground contour) and fingertips on the other contours.
    tips.clear();
    nlohmann::json fg_lines = nlohmann::json::array();
    input::StylusPoint stylus_point;
    std::vector<Eigen::Vector2f> tip_pixels, stylus_pixels;
    // The stylus: the sharpest pen tip over all foreground contours (3.5.1).
    int stylus_contour = -1;
    StylusEstimate pen;
    for (int k = 0; k < static_cast<int>(frame.foreground.size()); ++k) {
      const Contour3D& c = frame.foreground[k];
      fg_lines.push_back(PointsJson(c));
      if (!c.valid() || c.contour.hole) continue;
      const StylusEstimate s = DetectStylus(c, options.stylus);
      if (s.found && s.tip.allFinite() && BordersWidget(rl, c.contour, s.tip_index, bright) &&
          (stylus_contour < 0 || s.tip_angle_deg < pen.tip_angle_deg)) {
        stylus_contour = k;
        pen = s;
      }
    }
    const bool stylus_now = stylus_contour >= 0;
    if (stylus_now) {
      stylus_point.tip = pen.tip;
      stylus_point.direction = pen.direction;
      const Eigen::Vector2f px = frame.foreground[stylus_contour].contour.points[pen.tip_index];
      stylus_pixels.push_back(px);
      const int w = WidgetUnder(frame.widgets, planes, px);
      stylus_point.touching = w >= 0 && std::abs(planes[w].Distance(pen.tip)) < options.stylus_touch_m;
    }
    // Fingertips on the other contours.
    for (int k = 0; k < static_cast<int>(frame.foreground.size()); ++k) {
      const Contour3D& c = frame.foreground[k];
      if (k == stylus_contour || !c.valid() || c.contour.hole) continue;
      for (int i : FingertipCandidates(c, options.fingertips)) {
        if (!c.points[i].allFinite() || !BordersWidget(rl, c.contour, i, bright)) continue;
        FingertipOverWidget tip;
        tip.position = c.points[i];
        tip.pixel = c.contour.points[i];
        tip.widget = WidgetUnder(frame.widgets, planes, tip.pixel);
        tips.push_back(tip);
      }
    }
    contours_log.WriteLine(
        {{"frame", f}, {"t", t}, {"widgets", widget_lines}, {"foreground", fg_lines}});
    const std::vector<input::TouchPoint>& touches = touch.Update(tips, planes, t, hovers);
    for (const input::TouchPoint& p : touches) {
      events.Write(p);
      ++n_touch;
      n_pressed += p.pressure > 0;
      tip_pixels.push_back(p.pixel);
    }
    for (const input::TouchPoint& h : hovers) {
      nlohmann::json j = input::ToJson(h);
      j["type"] = "hover";
      events.WriteLine(j);
      ++n_hover;
    }
    if (stylus_now) {
      stylus_point.id = 1;
      stylus_point.timestamp = t;
      stylus_point.state = stylus_seen ? input::TouchState::kMove : input::TouchState::kDown;
      events.Write(stylus_point);
      ++n_stylus;
      last_stylus = stylus_point;
    } else if (stylus_seen) {
      last_stylus.state = input::TouchState::kUp;
      last_stylus.timestamp = t;
      events.Write(last_stylus);
      ++n_stylus;
    }
    stylus_seen = stylus_now;

    if (options.overlay_every > 0 && f % options.overlay_every == 0) {
      DrawFrame(rl, frame, overlay);
      for (const input::TouchPoint& h : hovers) Mark(overlay, h.pixel, 2, Rgb8{255, 220, 0});
      for (const Eigen::Vector2f& p : tip_pixels) Mark(overlay, p, 3, Rgb8{255, 0, 0});
      for (const Eigen::Vector2f& p : stylus_pixels) Mark(overlay, p, 3, Rgb8{0, 160, 255});
      char name[40];
      std::snprintf(name, sizeof(name), "/overlays/frame_%06d.png", f);
      WritePngRgb(options.out + name, overlay);
      ++n_overlays;
    }
  }
  if (world) world->tracer->SetHand(nullptr);
  WriteJsonFile(options.out + "/calibration.json", CalibrationToJson(calib));
  if (options.save_raw) WriteJsonFile(options.out + "/raw/calibration.json", CalibrationToJson(calib));
  contours_log.Close();
  events.Close();
  return {{"source", source.description},
          {"frames", frames},
          {"events", {{"touch", n_touch},
                      {"touch_with_pressure", n_pressed},
                      {"hover", n_hover},
                      {"stylus", n_stylus},
                      {"object_pose", n_widget}}},
          {"overlays", n_overlays},
          {"files", {"calibration.json", "contours.jsonl", "events.jsonl"}},
          {"image_size", {calib.rectified.width, calib.rectified.height}}};
}

}  // namespace ff::retrodepth
