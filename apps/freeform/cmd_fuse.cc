// freeform fuse: KinectFusion over any source (thesis 5.2.3).
#include <cstdio>
#include <memory>

#include "commands.h"
#include "ff/fusion/fuse_job.h"
#include "ff/fusion/options_json.h"
#include "ff/interact/interact_job.h"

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
  // The interaction layer (thesis 5.2.2): segmentation, touch, objects; see interact_job.h.
  auto interact = std::make_shared<interact::InteractJobOptions>();
  auto interact_on = std::make_shared<bool>(false);
  CLI::Option* on = cmd->add_flag("--interact", *interact_on,
                                  "also segment the moving foreground, detect touches and removed "
                                  "objects (events.jsonl, overlays/, object_N.ply)");
  cmd->add_option("--overlay-every", interact->overlay_every,
                  "with --interact: overlay PNG every N frames (0 = none)")
      ->capture_default_str()
      ->needs(on);
  CLI::Option* tuio =
      cmd->add_flag("--tuio", interact->tuio, "with --interact: send touches as TUIO 1.1 over UDP")
          ->needs(on);
  cmd->add_option("--tuio-port", interact->tuio_options.port, "TUIO UDP port on 127.0.0.1")
      ->capture_default_str()
      ->needs(tuio);
  auto ar_specs = std::make_shared<std::vector<std::string>>();
  cmd->add_option("--ar", *ar_specs,
                  "with --interact: virtual object to composite (repeatable): sphere:R@X,Y,Z, "
                  "box:SX,SY,SZ@X,Y,Z or mesh:FILE.ply@X,Y,Z [,reflect=K]; world = first camera "
                  "frame (x right, y down, z forward), metres")
      ->needs(on);
  cmd->callback([opt, options_file, no_mesh, quiet, color, interact, interact_on, ar_specs] {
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
    if (*interact_on) {
      interact->fuse = *opt;
      for (const std::string& spec : *ar_specs)
        interact->ar_objects.push_back(interact::ParseVirtualObject(spec));
      const nlohmann::json s = interact::RunInteractJob(*interact);
      std::printf("fuse --interact: %lld frames (%lld tracked) at %.1f fps, %lld touch downs, "
                  "%zu objects segmented; outputs in %s\n",
                  static_cast<long long>(s["frames"].get<int64_t>()),
                  static_cast<long long>(s["tracked"].get<int64_t>()), s["fps"].get<double>(),
                  static_cast<long long>(s["touch_downs"].get<int64_t>()),
                  s["segmented_objects"].size(), opt->out_dir.c_str());
      return;
    }
    const fusion::FuseJobResult r = fusion::RunFuseJob(*opt);
    std::printf("fuse: %lld frames (%lld tracked, %lld lost) at %.1f fps; outputs in %s\n",
                static_cast<long long>(r.stats["frames"].get<int64_t>()),
                static_cast<long long>(r.stats["tracked"].get<int64_t>()),
                static_cast<long long>(r.stats["lost"].get<int64_t>()),
                r.stats["fps"].get<double>(), opt->out_dir.c_str());
  });
}

}  // namespace ff::cli
