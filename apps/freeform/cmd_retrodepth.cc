// `freeform retrodepth eval`: RetroDepth (thesis ch. 3) on simulated users: calibrates the
// simulated IR stereo rig from checkerboard views, runs the two-pass contour stereo on hands over
// the large widget, and scores the contour depth against ground truth, side by side with
// OpenCV's StereoSGBM (ff::retrodepth::RunRetroDepthEval).
#include <cstdio>
#include <memory>
#include <string>

#include "commands.h"
#include "ff/core/error.h"
#include "ff/retrodepth/depth_eval.h"

namespace ff::cli {

void AddRetroDepthCommand(CLI::App& app) {
  struct Args {
    std::string out;
    long long seed = -1;
    retrodepth::DepthEvalOptions options;
  };
  auto args = std::make_shared<Args>();
  CLI::App* group =
      app.add_subcommand("retrodepth", "RetroDepth: 3D silhouettes over retro-reflective widgets");
  group->require_subcommand(1);
  CLI::App* eval = group->add_subcommand(
      "eval", "Contour depth error against ground truth and speed, side by side with StereoSGBM");
  eval->add_option("--out", args->out,
                   "Output folder (created): summary.json, calibration.json, overlay.png")
      ->required();
  eval->add_option("--trials", args->options.trials, "Hand poses to evaluate")
      ->capture_default_str();
  eval->add_option("--hand-distance", args->options.hand_distance_m,
                   "Hand distance from the cameras, m")
      ->capture_default_str();
  eval->add_option("--speed-repeats", args->options.speed_repeats,
                   "Times each pair is processed for the speed figure")
      ->capture_default_str();
  eval->add_option("--seed", args->seed, "Random seed of the hand poses");
  eval->add_flag("!--no-sgbm", args->options.sgbm, "Skip the StereoSGBM baseline");
  eval->callback([args] {
    FF_CHECK(args->options.trials >= 1, "--trials must be >= 1, got ", args->options.trials);
    FF_CHECK(args->options.speed_repeats >= 1, "--speed-repeats must be >= 1, got ",
             args->options.speed_repeats);
    if (args->seed >= 0) args->options.seed = static_cast<uint64_t>(args->seed);
    const nlohmann::json s = retrodepth::RunRetroDepthEval(args->out, args->options);
    std::printf("%s\n", s.dump(2).c_str());
  });
}

}  // namespace ff::cli
