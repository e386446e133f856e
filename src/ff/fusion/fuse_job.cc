#include "ff/fusion/fuse_job.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <unistd.h>

#include "ff/core/error.h"
#include "ff/core/parallel.h"
#include "ff/fusion/options_json.h"
#include "ff/fusion/pipeline.h"
#include "ff/io/atomic_file.h"
#include "ff/io/json.h"
#include "ff/io/ply.h"
#include "ff/io/png.h"

namespace ff::fusion {

void FuseJobOptions::Check() const {
  FF_CHECK(!input.empty(), "fuse: --input is required");
  FF_CHECK(max_frames >= 0, "fuse: --max-frames must be >= 0, got ", max_frames);
  fusion.Check();
}

namespace {

struct StageSamples {
  std::vector<double> preprocess, track, integrate, raycast, total;
  void Add(const StageTimes& t) {
    preprocess.push_back(t.preprocess_ms);
    track.push_back(t.track_ms);
    integrate.push_back(t.integrate_ms);
    raycast.push_back(t.raycast_ms);
    total.push_back(t.total_ms);
  }
};

nlohmann::json Summary(std::vector<double> v) {
  nlohmann::json j;
  if (v.empty()) return {{"mean_ms", 0}, {"p95_ms", 0}};
  double sum = 0;
  for (double x : v) sum += x;
  std::sort(v.begin(), v.end());
  j["mean_ms"] = sum / v.size();
  j["p95_ms"] = v[std::min(v.size() - 1, static_cast<std::size_t>(0.95 * v.size()))];
  return j;
}

std::string Res(const Intrinsics& k) {
  return std::to_string(k.width) + "x" + std::to_string(k.height);
}

// Runs `pipeline` over `source`, collecting the trajectory and per-stage timings.
nlohmann::json RunOnSource(FrameSource& source, Pipeline& pipeline, int64_t max_frames,
                           const std::function<void(int64_t, int64_t, double)>& on_frame,
                           Trajectory& trajectory, Trajectory& ground_truth) {
  const int64_t size = source.size();
  const int64_t total = max_frames > 0 && (size < 0 || max_frames < size) ? max_frames : size;
  Frame frame;
  StageSamples samples;
  int64_t tracked = 0, lost = 0, processed = 0;
  nlohmann::json lost_frames = nlohmann::json::array();
  const auto start = std::chrono::steady_clock::now();
  double busy_ms = 0;
  trajectory.clear();
  ground_truth.clear();
  while ((max_frames == 0 || processed < max_frames) && source.Next(frame)) {
    const FrameResult r = pipeline.process(frame);
    ++processed;
    busy_ms += r.times.total_ms;
    samples.Add(r.times);
    if (r.tracking.state == TrackingState::kTracked) {
      ++tracked;
    } else {
      ++lost;
      if (lost_frames.size() < 100)
        lost_frames.push_back({{"frame", r.frame_index}, {"reason", r.tracking.reason}});
    }
    trajectory.push_back({frame.timestamp, r.tracking.world_from_cam});
    if (frame.gt_world_from_cam) ground_truth.push_back({frame.timestamp, *frame.gt_world_from_cam});
    if (on_frame) on_frame(processed, total, processed * 1000.0 / busy_ms);
  }
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  FF_CHECK(processed > 0, "fuse: the source ", source.description(), " produced no frames");

  const FusionOptions& o = pipeline.options();
  const DepthPyramid& m = pipeline.measurement();
  nlohmann::json stats;
  stats["source"] = source.description();
  stats["frames"] = processed;
  stats["tracked"] = tracked;
  stats["lost"] = lost;
  stats["lost_frames"] = lost_frames;
  // Pipeline throughput: frames per second of process() time (excludes reading the source).
  stats["fps"] = processed * 1000.0 / busy_ms;
  stats["wall_fps_including_io"] = processed / wall_s;
  stats["threads"] = NumThreads();
  stats["stages"] = {{"preprocess", Summary(samples.preprocess)},
                     {"track", Summary(samples.track)},
                     {"integrate", Summary(samples.integrate)},
                     {"raycast", Summary(samples.raycast)},
                     {"total", Summary(samples.total)}};
  const int base = o.tracking.base_level;
  nlohmann::json icp_res = nlohmann::json::array();
  for (int l = base; l < m.num_levels; ++l) icp_res.push_back(Res(m.intrinsics[l]));
  stats["resolution"] = {{"input", Res(m.intrinsics[0])},
                         {"bilateral", Res(m.intrinsics[0])},
                         {"integrate_depth", Res(m.intrinsics[0])},
                         {"icp_levels", icp_res},
                         {"icp_iterations", o.tracking.iterations},
                         {"raycast", Res(m.intrinsics[base])},
                         {"volume", std::to_string(o.volume.resolution) + "^3"},
                         {"voxel_m", o.volume.size_m / o.volume.resolution}};
  return stats;
}

}  // namespace

FuseJobResult FuseSource(FrameSource& source, const FusionOptions& options, int64_t max_frames,
                         const std::function<void(int64_t, int64_t, double)>& on_frame) {
  Pipeline pipeline(options);
  FuseJobResult result;
  result.stats =
      RunOnSource(source, pipeline, max_frames, on_frame, result.trajectory, result.ground_truth);
  return result;
}

FuseJobResult RunFuseJob(const FuseJobOptions& options) {
  options.Check();
  std::unique_ptr<FrameSource> source = OpenSource(options.input);
  EnsureDirectory(options.out_dir);
  namespace fs = std::filesystem;
  const fs::path out(options.out_dir);

  Pipeline pipeline(options.fusion);
  const bool tty = isatty(fileno(stderr)) != 0;
  auto progress = [&](int64_t done, int64_t total, double fps) {
    if (!options.progress) return;
    const bool last = total > 0 && done == total;
    if (!tty && done % 50 != 0 && !last) return;  // logs: a line every 50 frames
    if (total > 0) {
      const int width = 30;
      const int fill = static_cast<int>(width * done / total);
      std::fprintf(stderr, "%sfuse [%s%s] %lld/%lld frames  %.1f fps%s", tty ? "\r" : "",
                   std::string(fill, '#').c_str(), std::string(width - fill, ' ').c_str(),
                   static_cast<long long>(done), static_cast<long long>(total), fps,
                   tty && !last ? "" : "\n");
    } else {
      std::fprintf(stderr, "%sfuse %lld frames  %.1f fps%s", tty ? "\r" : "",
                   static_cast<long long>(done), fps, tty ? "" : "\n");
    }
    std::fflush(stderr);
  };
  FuseJobResult result;
  result.stats = RunOnSource(*source, pipeline, options.max_frames, progress, result.trajectory,
                             result.ground_truth);
  if (options.progress && tty) std::fprintf(stderr, "\n");

  WriteTumTrajectory((out / "trajectory.tum").string(), result.trajectory);
  if (!result.ground_truth.empty())
    WriteTumTrajectory((out / "groundtruth.tum").string(), result.ground_truth);
  // Final render: the model from the last pose at the input's full resolution.
  ModelMaps maps;
  pipeline.RaycastModel(pipeline.world_from_cam(), pipeline.measurement().intrinsics[0], maps);
  Image<Rgb8> render;
  ShadePhong(maps, render);
  WritePngRgb((out / "render.png").string(), render);
  if (options.write_mesh) {
    const auto t0 = std::chrono::steady_clock::now();
    const Mesh mesh = pipeline.ExtractMesh();
    WritePly((out / "mesh.ply").string(), mesh);
    result.stats["mesh"] = {
        {"vertices", mesh.vertices.size()},
        {"faces", mesh.faces.size()},
        {"extract_and_write_s",
         std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()}};
  }
  WriteJsonFile((out / "options.json").string(), ToJson(options.fusion));
  WriteJsonFile((out / "stats.json").string(), result.stats);
  return result;
}

}  // namespace ff::fusion
