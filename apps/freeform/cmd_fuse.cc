// freeform fuse: KinectFusion over any source (thesis 5.2.3).
#include <cstdio>
#include <memory>

#include "commands.h"
#include "ff/fusion/fuse_job.h"
#include "ff/fusion/options_json.h"

namespace ff::cli {

void AddFuseCommand(CLI::App& app) {
  auto opt = std::make_shared<fusion::FuseJobOptions>();
  auto options_file = std::make_shared<std::string>();
  auto no_mesh = std::make_shared<bool>(false);
  auto quiet = std::make_shared<bool>(false);
  CLI::App* cmd = app.add_subcommand(
      "fuse", "KinectFusion: track the camera, fuse a TSDF volume, write trajectory, mesh, stats");
  cmd->add_option("--input,-i", opt->input, "source: tum:DIR, 7scenes:DIR, sim:room[?k=v], ...")
      ->required();
  cmd->add_option("--out,-o", opt->out_dir, "output folder (created)")->required();
  cmd->add_option("--max-frames", opt->max_frames, "process at most N frames (0 = all)");
  cmd->add_option("--options", *options_file,
                  "JSON file with fusion options (keys of ff/fusion/options.h)");
  cmd->add_option("--resolution", opt->fusion.volume.resolution, "voxels per axis")
      ->capture_default_str();
  cmd->add_option("--volume-size", opt->fusion.volume.size_m, "volume edge, metres")
      ->capture_default_str();
  cmd->add_flag("--no-mesh", *no_mesh, "skip marching cubes and mesh.ply");
  auto color = std::make_shared<bool>(false);
  cmd->add_flag("--color", *color, "fuse registered colour too (vertex colours in mesh.ply)");
  cmd->add_flag("--quiet,-q", *quiet, "no progress bar");
  cmd->callback([opt, options_file, no_mesh, quiet, color] {
    if (!options_file->empty()) {
      const int res = opt->fusion.volume.resolution;
      const float size = opt->fusion.volume.size_m;
      opt->fusion = fusion::LoadFusionOptions(*options_file);
      // Explicit flags win over the file only when they differ from the defaults.
      if (res != fusion::VolumeOptions{}.resolution) opt->fusion.volume.resolution = res;
      if (size != fusion::VolumeOptions{}.size_m) opt->fusion.volume.size_m = size;
    }
    if (*color) opt->fusion.integration.integrate_color = true;
    opt->write_mesh = !*no_mesh;
    opt->progress = !*quiet;
    const fusion::FuseJobResult r = fusion::RunFuseJob(*opt);
    std::printf("fuse: %lld frames (%lld tracked, %lld lost) at %.1f fps; outputs in %s\n",
                static_cast<long long>(r.stats["frames"].get<int64_t>()),
                static_cast<long long>(r.stats["tracked"].get<int64_t>()),
                static_cast<long long>(r.stats["lost"].get<int64_t>()),
                r.stats["fps"].get<double>(), opt->out_dir.c_str());
  });
}

}  // namespace ff::cli
