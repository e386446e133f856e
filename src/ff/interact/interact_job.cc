#include "ff/interact/interact_job.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <sstream>
#include <unistd.h>

#include "ff/core/error.h"
#include "ff/fusion/marching_cubes.h"
#include "ff/fusion/options_json.h"
#include "ff/input/events.h"
#include "ff/interact/interaction_pipeline.h"
#include "ff/interact/overlay.h"
#include "ff/io/atomic_file.h"
#include "ff/io/json.h"
#include "ff/io/ply.h"
#include "ff/io/png.h"
#include "ff/io/trajectory.h"
#include "ff/sensor/frame_source.h"

namespace ff::interact {
namespace {

struct Mean {
  double sum = 0;
  int n = 0;
  void Add(double v) {
    sum += v;
    ++n;
  }
  double get() const { return n ? sum / n : 0; }
};

std::vector<double> Numbers(const std::string& text, const std::string& spec) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const double x = std::strtod(item.c_str(), &end);
    if (item.empty() || end != item.c_str() + item.size() || !std::isfinite(x))
      Fail("--ar '", spec, "': '", item, "' is not a number");
    v.push_back(x);
  }
  return v;
}

}  // namespace

VirtualObject ParseVirtualObject(const std::string& spec) {
  const std::size_t colon = spec.find(':'), at = spec.find('@');
  if (colon == std::string::npos || at == std::string::npos || at < colon)
    Fail("--ar '", spec, "': expected sphere:R@X,Y,Z, box:SX,SY,SZ@X,Y,Z or mesh:FILE@X,Y,Z");
  const std::string kind = spec.substr(0, colon), arg = spec.substr(colon + 1, at - colon - 1);
  std::string where = spec.substr(at + 1);
  VirtualObject o;
  const std::size_t refl = where.find(",reflect=");
  if (refl != std::string::npos) {
    const std::vector<double> k = Numbers(where.substr(refl + 9), spec);
    if (k.size() != 1 || k[0] < 0 || k[0] > 1) Fail("--ar '", spec, "': reflect must lie in [0, 1]");
    o.reflectivity = static_cast<float>(k[0]);
    where = where.substr(0, refl);
  }
  const std::vector<double> p = Numbers(where, spec);
  if (p.size() != 3) Fail("--ar '", spec, "': the position needs 3 numbers");
  o.world_from_object = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(p[0], p[1], p[2]));
  if (kind == "sphere") {
    const std::vector<double> r = Numbers(arg, spec);
    if (r.size() != 1 || !(r[0] > 0)) Fail("--ar '", spec, "': sphere needs one positive radius");
    o.mesh = SphereMesh(static_cast<float>(r[0]));
  } else if (kind == "box") {
    const std::vector<double> e = Numbers(arg, spec);
    if (e.size() != 3 || !(e[0] > 0 && e[1] > 0 && e[2] > 0))
      Fail("--ar '", spec, "': box needs three positive extents");
    o.mesh = CuboidMesh(Eigen::Vector3f(e[0], e[1], e[2]));
    o.color = Rgb8{230, 160, 60};
  } else if (kind == "mesh") {
    o.mesh = ReadPly(arg);
    if (o.mesh.faces.empty()) Fail("--ar '", spec, "': ", arg, " has no faces");
  } else {
    Fail("--ar '", spec, "': unknown kind '", kind, "' (sphere, box, mesh)");
  }
  return o;
}

void InteractJobOptions::Check() const {
  fuse.Check();
  FF_CHECK(!fuse.out_dir.empty(), "fuse: --out is required");
  FF_CHECK(overlay_every >= 0, "fuse: --overlay-every must be >= 0, got ", overlay_every);
  interaction.Check();
  if (tuio) tuio_options.Check();
  ar.Check();
}

nlohmann::json RunInteractJob(const InteractJobOptions& options) {
  options.Check();
  std::unique_ptr<FrameSource> source = OpenSource(options.fuse.input);
  EnsureDirectory(options.fuse.out_dir);
  namespace fs = std::filesystem;
  const fs::path out(options.fuse.out_dir);
  if (options.overlay_every > 0) EnsureDirectory((out / "overlays").string());
  const bool ar = !options.ar_objects.empty() && options.overlay_every > 0;
  if (ar) EnsureDirectory((out / "ar").string());
  VirtualMaps virt;
  Image<Rgb8> composite, small_color;

  InteractionPipeline pipeline(options.fuse.fusion, options.interaction);
  std::unique_ptr<input::TuioSender> tuio;
  if (options.tuio) tuio = std::make_unique<input::TuioSender>(options.tuio_options);
  input::EventLog events((out / "events.jsonl").string());
  input::EventLog object_poses((out / "object_poses.jsonl").string());

  const int64_t size = source->size();
  const int64_t max = options.fuse.max_frames;
  const int64_t total = max > 0 && (size < 0 || max < size) ? max : size;
  const bool tty = isatty(fileno(stderr)) != 0;
  Trajectory trajectory, ground_truth;
  Frame frame;
  Image<Rgb8> overlay;
  int64_t processed = 0, tracked = 0, touch_downs = 0, segmenting_frames = 0;
  Mean fg_px, ms_total, ms_seg, ms_fg, ms_touch, ms_objects, ms_core;
  nlohmann::json segmented = nlohmann::json::array();
  InteractionResult r;  // reused: its vectors keep their storage
  while ((max == 0 || processed < max) && source->Next(frame)) {
    pipeline.process(frame, r);
    ++processed;
    const bool ok = r.background.tracking.state == fusion::TrackingState::kTracked;
    tracked += ok;
    trajectory.push_back({frame.timestamp, r.background.tracking.world_from_cam});
    if (frame.gt_world_from_cam) ground_truth.push_back({frame.timestamp, *frame.gt_world_from_cam});
    if (r.segmenting) {
      ++segmenting_frames;
      fg_px.Add(r.foreground_pixels);
    }
    const auto& t = r.background.times;
    ms_total.Add(t.total_ms);
    ms_core.Add(t.preprocess_ms + t.track_ms + t.integrate_ms + t.raycast_ms);
    ms_seg.Add(r.times.segmentation_ms);
    ms_fg.Add(r.times.foreground_ms);
    ms_touch.Add(r.times.touch_ms);
    ms_objects.Add(r.times.objects_ms);
    for (const input::TouchPoint& p : r.touches) {
      events.Write(p);
      touch_downs += p.state == input::TouchState::kDown;
    }
    if (tuio && !r.touches.empty())
      tuio->Send(r.touches, frame.depth.width(), frame.depth.height(), frame.timestamp);
    for (const ObjectMonitor::Event& e : r.segmented) {
      // The object's mesh, from the volume cut out of the reference model.
      const TrackedObject& o = pipeline.objects().objects()[e.object_id - 1];
      const std::string name = "object_" + std::to_string(e.object_id) + ".ply";
      WritePly((out / name).string(), o.mesh);
      input::SegmentationEvent s;
      s.object_id = e.object_id;
      s.timestamp = frame.timestamp;
      s.kind = "removed";
      s.mesh_file = name;
      s.voxels = e.voxels;
      s.centroid = e.centroid;
      events.Write(s);
      segmented.push_back(input::ToJson(s));
    }
    for (const TrackedObject& o : pipeline.objects().objects()) {
      input::ObjectPose p;
      p.id = o.id;
      p.timestamp = frame.timestamp;
      p.label = "object_" + std::to_string(o.id);
      p.world_from_object = o.world_from_object.matrix().cast<float>();
      p.tracked = o.tracked;
      p.residual_m = static_cast<float>(o.residual_m);
      object_poses.Write(p);
    }
    if (options.overlay_every > 0 && (processed - 1) % options.overlay_every == 0) {
      RenderInteractionOverlay(pipeline, r, overlay);
      char name[48];
      std::snprintf(name, sizeof(name), "overlay_%05lld.png", static_cast<long long>(processed - 1));
      WritePngRgb((out / "overlays" / name).string(), overlay);
      if (ar) {
        // At the raycast's (ICP base) resolution, over the colour image when there is one.
        const fusion::ModelMaps& real = pipeline.model();
        RenderVirtual(options.ar_objects, real.intrinsics, real.world_from_cam, virt);
        const Image<Rgb8>* color = nullptr;
        const int s = 1 << pipeline.base_level();
        if (frame.has_color() && frame.calibration.color_registered_to_depth &&
            frame.color.width() == real.depth.width() * s) {
          small_color.resize(real.depth.width(), real.depth.height());
          for (int y = 0; y < small_color.height(); ++y)
            for (int x = 0; x < small_color.width(); ++x) small_color(x, y) = frame.color(x * s, y * s);
          color = &small_color;
        }
        Composite(pipeline.volume(), options.fuse.fusion.integration.truncation_m, real, virt,
                  options.ar_objects, options.ar, color, composite);
        std::snprintf(name, sizeof(name), "ar_%05lld.png", static_cast<long long>(processed - 1));
        WritePngRgb((out / "ar" / name).string(), composite);
      }
    }
    if (options.fuse.progress && (tty || processed % 50 == 0 || processed == total)) {
      std::fprintf(stderr, "%sfuse --interact %lld/%lld frames  %.1f fps  touches %lld%s",
                   tty ? "\r" : "", static_cast<long long>(processed),
                   static_cast<long long>(total), 1000.0 / std::max(1e-9, ms_total.get()),
                   static_cast<long long>(touch_downs), tty ? "" : "\n");
      std::fflush(stderr);
    }
  }
  if (options.fuse.progress && tty) std::fprintf(stderr, "\n");
  FF_CHECK(processed > 0, "fuse: the source ", source->description(), " produced no frames");
  events.Close();
  object_poses.Close();

  WriteTumTrajectory((out / "trajectory.tum").string(), trajectory);
  if (!ground_truth.empty()) WriteTumTrajectory((out / "groundtruth.tum").string(), ground_truth);
  fusion::ModelMaps maps;
  fusion::RaycastOptions render_options = options.fuse.fusion.raycast;
  render_options.vertex_normals = false;
  fusion::Raycast(pipeline.volume(), pipeline.measurement().intrinsics[0], pipeline.world_from_cam(),
                  options.fuse.fusion.integration.truncation_m, render_options, maps);
  Image<Rgb8> render;
  fusion::ShadePhong(maps, render);
  WritePngRgb((out / "render.png").string(), render);
  nlohmann::json stats;
  stats["source"] = source->description();
  stats["frames"] = processed;
  stats["tracked"] = tracked;
  stats["lost"] = processed - tracked;
  stats["fps"] = 1000.0 / std::max(1e-9, ms_total.get());
  stats["segmenting_frames"] = segmenting_frames;
  stats["foreground_px_mean"] = fg_px.get();
  stats["touch_downs"] = touch_downs;
  stats["segmented_objects"] = segmented;
  stats["stages_mean_ms"] = {{"core", ms_core.get()},         {"segmentation", ms_seg.get()},
                             {"foreground", ms_fg.get()},     {"touch", ms_touch.get()},
                             {"objects", ms_objects.get()},   {"total", ms_total.get()}};
  if (options.fuse.write_mesh) {
    const Mesh mesh = fusion::ExtractMesh(pipeline.volume());
    WritePly((out / "mesh.ply").string(), mesh);
    stats["mesh"] = {{"vertices", mesh.vertices.size()}, {"faces", mesh.faces.size()}};
  }
  WriteJsonFile((out / "options.json").string(), fusion::ToJson(options.fuse.fusion));
  WriteJsonFile((out / "stats.json").string(), stats);
  return stats;
}

}  // namespace ff::interact
