// `freeform eval touch`: the interaction layer's evaluation on simulated sequences
// (ff::interact::RunTouchEval). `freeform fuse --interact` lives in cmd_fuse.cc.
#include <cstdio>
#include <memory>

#include "commands.h"
#include "ff/fusion/options_json.h"
#include "ff/interact/touch_eval.h"

namespace ff::cli {

void AddTouchEvalCommand(CLI::App& app) {
  auto opt = std::make_shared<interact::TouchEvalOptions>();
  auto quiet = std::make_shared<bool>(false);
  auto no_tracking = std::make_shared<bool>(false);
  CLI::App* cmd = EvalGroup(app)->add_subcommand(
      "touch", "Touch detection, hover false touches, position error, foreground IoU and ATE with "
               "/ without segmentation on simulated sequences");
  cmd->add_option("--input,-i", opt->input,
                  "a sim: source with a hand (default: the built-in planar + curved set)");
  cmd->add_option("--out,-o", opt->out_dir, "output folder (created): summary.json, per sequence")
      ->required();
  cmd->add_option("--overlay-every", opt->overlay_every, "overlay PNG every N frames (0 = none)")
      ->capture_default_str();
  cmd->add_option("--particles", opt->particles, "dynamic particles for the physics rate (0 = skip)")
      ->capture_default_str();
  cmd->add_option("--sequence", opt->sequences,
                  "built-in sequences to run, comma-separated (plane_1..3, curved_1..2; default: all)")
      ->delimiter(',');
  cmd->add_flag("--no-tracking-study", *no_tracking, "skip the ATE with / without segmentation run");
  cmd->add_flag("--quiet,-q", *quiet, "no progress lines");
  cmd->callback([opt, quiet, no_tracking] {
    opt->progress = !*quiet;
    opt->run_tracking_study = !*no_tracking;
    const nlohmann::json s = interact::RunTouchEval(*opt);
    std::printf("%s\n", s.dump(2).c_str());
  });
}

}  // namespace ff::cli
