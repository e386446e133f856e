// `freeform retrodepth eval`: RetroDepth (thesis ch. 3) on simulated users: calibrates the
// simulated IR stereo rig from checkerboard views, runs the two-pass contour stereo on hands over
// the large widget, and scores the contour depth against ground truth, side by side with
// OpenCV's StereoSGBM, and the hand states and fingertips (ff::retrodepth::RunRetroDepthEval).
// `freeform retrodepth train`: trains the hand classifier and writes it
// (ff::retrodepth::RunRetroDepthTrain).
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
  AddRetroDepthRunCommand(*group);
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
  eval->add_flag("!--no-tasks", args->options.user_tasks,
                 "Skip the Fig. 3.12 / 3.13 user tasks (target acquisition, touch bounds)");
  eval->add_flag("!--no-hands", args->options.hand_states,
                 "Skip the hand state / handedness / fingertip scoring");
  eval->add_option("--forest", args->options.hands.forest_path,
                   "Hand classifier from `retrodepth train` (default: train at eval time)");
  eval->add_option("--poses", args->options.hands.poses_path,
                   "Score the hand states on this simulator pose file (frames with a `posture`) "
                   "instead of generated poses");
  eval->add_option("--hand-trials", args->options.hands.test_poses_per_state,
                   "Rendered hand-state test poses per (posture, side)")
      ->capture_default_str();
  eval->callback([args] {
    FF_CHECK(args->options.trials >= 1, "--trials must be >= 1, got ", args->options.trials);
    FF_CHECK(args->options.speed_repeats >= 1, "--speed-repeats must be >= 1, got ",
             args->options.speed_repeats);
    if (args->seed >= 0) args->options.seed = static_cast<uint64_t>(args->seed);
    const nlohmann::json s = retrodepth::RunRetroDepthEval(args->out, args->options);
    std::printf("%s\n", s.dump(2).c_str());
  });

  struct TrainArgs {
    std::string out;
    long long seed = -1;
    retrodepth::DepthEvalOptions options;
  };
  auto targs = std::make_shared<TrainArgs>();
  CLI::App* train = group->add_subcommand(
      "train", "Train the hand classifier (hand states + fingertips) and write it as JSON");
  train->add_option("--out", targs->out, "Output file (written atomically): FOREST.json")
      ->required();
  train
      ->add_option("--poses-per-state", targs->options.hands.train.poses_per_state,
                   "Training contours per (posture, side)")
      ->capture_default_str();
  train->add_option("--seed", targs->seed, "Random seed of the training poses (default 101)");
  train->callback([targs] {
    FF_CHECK(targs->options.hands.train.poses_per_state >= 1,
             "--poses-per-state must be >= 1, got ", targs->options.hands.train.poses_per_state);
    if (targs->seed >= 0) targs->options.hands.train.seed = static_cast<uint64_t>(targs->seed);
    const nlohmann::json s = retrodepth::RunRetroDepthTrain(targs->out, targs->options);
    std::printf("%s\n", s.dump(2).c_str());
  });
}

}  // namespace ff::cli
