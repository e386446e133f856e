// `freeform digits run|eval`: the wrist-worn Digits tracker (thesis ch. 7) on the simulated
// sensor. `run` tracks a pose sequence and writes poses + overlays; `eval` scores the pipeline
// against ground truth (ff::digits::RunDigitsRun / RunDigitsEval).
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "commands.h"
#include "ff/core/error.h"
#include "ff/digits/digits_job.h"

namespace ff::cli {
namespace {

// Flags shared by both subcommands; defaults come from the options structs.
template <typename Options>
void AddCommonFlags(CLI::App* cmd, Options& o, long long& seed) {
  cmd->add_option("--out", o.out_dir, "Output folder (created)")->required();
  cmd->add_option("--rate", o.rate_hz, "Tracked cycles per second of the sequence (the sensor gives 30)")
      ->capture_default_str();
  cmd->add_option("--seed", seed, "Seed of the sensor noise and the built-in sequence")->capture_default_str();
  cmd->add_option("--ambient", o.sensor.ambient_dn, "Room IR on the hand, DN")->capture_default_str();
  cmd->add_option("--sun", o.sensor.sun_dn, "Direct sunlight IR on the hand, DN")->capture_default_str();
  cmd->add_option("--lambda-led", o.pipeline.ik.lambda_led, "IK weight of the fingertip term (Eq. 7.5)")
      ->capture_default_str();
  cmd->add_option("--lambda-las", o.pipeline.ik.lambda_las, "IK weight of the laser term (Eq. 7.5)")
      ->capture_default_str();
  cmd->add_option("--calibration-views", o.calibration.views, "Checkerboard views for the calibration")
      ->capture_default_str();
}

}  // namespace

void AddDigitsCommand(CLI::App& app) {
  CLI::App* group = app.add_subcommand("digits", "Digits: wrist-worn hand tracking (IR camera, laser line, LEDs)");
  group->require_subcommand(1);

  struct RunArgs {
    digits::DigitsRunOptions options;
    long long seed = 1;
    bool no_noise = false;
  };
  auto run = std::make_shared<RunArgs>();
  CLI::App* run_cmd = group->add_subcommand("run", "Track a pose sequence rendered through the simulated sensor");
  run_cmd->add_option("--input", run->options.input, "Simulator pose file (JSON) or 'builtin'")->required();
  AddCommonFlags(run_cmd, run->options, run->seed);
  run_cmd->add_option("--duration", run->options.duration_s, "Length of the builtin sequence, seconds")
      ->capture_default_str();
  run_cmd->add_option("--overlay-every", run->options.overlay_every, "Overlay PNG every N cycles (0 = none)")
      ->capture_default_str();
  run_cmd->add_flag("--no-noise", run->no_noise, "Render without sensor noise and blur");
  run_cmd->callback([run] {
    FF_CHECK(run->seed >= 0, "--seed must be >= 0, got ", run->seed);
    run->options.seed = static_cast<uint64_t>(run->seed);
    if (run->no_noise) run->options.sensor.noise = run->options.sensor.blur = false;
    const nlohmann::json j = digits::RunDigitsRun(run->options);
    std::cout << j.dump(2) << std::endl;
  });

  struct EvalArgs {
    digits::DigitsEvalOptions options;
    long long seed = 1;
    std::vector<long long> seeds;
    bool no_limits = false, no_noise = false;
  };
  auto eval = std::make_shared<EvalArgs>();
  CLI::App* eval_cmd = group->add_subcommand(
      "eval", "Render a pose sequence through the sensor, track it and score it against ground truth");
  eval_cmd->add_option("--poses", eval->options.poses_path,
                       "Simulator pose file (JSON); default: built-in sequence over the six postures of Fig. 7.13");
  AddCommonFlags(eval_cmd, eval->options, eval->seed);
  eval_cmd->add_option("--duration", eval->options.duration_s, "Length of the built-in sequence, seconds")
      ->capture_default_str();
  eval_cmd->add_option("--limit-duration", eval->options.limit_duration_s,
                       "Length of each limit study's sequence, seconds")
      ->capture_default_str();
  eval_cmd->add_option("--seeds", eval->seeds,
                       "Several sequences, e.g. 1,2,3 (instead of --seed): summary.json pools their frames and "
                       "lists each under per_seed")
      ->delimiter(',')
      ->excludes("--seed");
  eval_cmd->add_flag("--no-limits", eval->no_limits, "Skip the limit studies");
  eval_cmd->add_flag("--no-noise", eval->no_noise, "Render without sensor noise and blur");
  eval_cmd->callback([eval] {
    FF_CHECK(eval->seed >= 0, "--seed must be >= 0, got ", eval->seed);
    eval->options.seed = static_cast<uint64_t>(eval->seed);
    eval->options.seeds.clear();
    for (long long s : eval->seeds) {
      FF_CHECK(s >= 0, "--seeds must be >= 0, got ", s);
      eval->options.seeds.push_back(static_cast<uint64_t>(s));
    }
    eval->options.limits = !eval->no_limits;
    if (eval->no_noise) eval->options.sensor.noise = eval->options.sensor.blur = false;
    const nlohmann::json j = digits::RunDigitsEval(eval->options);
    std::cout << j.dump(2) << std::endl;
  });
}

}  // namespace ff::cli
