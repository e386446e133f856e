// `freeform eval ...`: scoring against ground truth. `eval trajectory` computes ATE / RPE of an
// estimated TUM trajectory (ff::EvaluateTrajectory) and prints the report as JSON.
#include <iostream>

#include "commands.h"
#include "ff/core/error.h"
#include "ff/eval/trajectory_metrics.h"
#include "ff/io/json.h"
#include "ff/io/trajectory.h"

namespace ff::cli {

CLI::App* EvalGroup(CLI::App& app) {
  for (CLI::App* sub : app.get_subcommands([](CLI::App* a) { return a->get_name() == "eval"; }))
    return sub;
  CLI::App* eval = app.add_subcommand("eval", "Score results against ground truth");
  eval->require_subcommand(1);
  return eval;
}

void AddEvalCommand(CLI::App& app) {
  struct Args {
    std::string gt, est, out;
    TrajectoryEvalOptions options;
  };
  auto args = std::make_shared<Args>();
  CLI::App* cmd = EvalGroup(app)->add_subcommand(
      "trajectory", "ATE (after rigid alignment) and RPE of a TUM trajectory against ground truth");
  cmd->add_option("--gt", args->gt, "Ground-truth trajectory (TUM format)")->required();
  cmd->add_option("--est", args->est, "Estimated trajectory (TUM format)")->required();
  cmd->add_option("--max-diff", args->options.max_time_diff_s,
                  "Largest timestamp gap to ground truth, seconds")
      ->capture_default_str();
  cmd->add_option("--rpe-delta", args->options.rpe_delta_s, "RPE window, seconds")->capture_default_str();
  cmd->add_option("--out", args->out, "Also write the report to this JSON file (atomic)");
  cmd->callback([args] {
    // Nonsense values fail before any file is read, naming the flag.
    FF_CHECK(args->options.max_time_diff_s >= 0, "--max-diff must be >= 0 seconds, got ",
             args->options.max_time_diff_s);
    FF_CHECK(args->options.rpe_delta_s > 0, "--rpe-delta must be > 0 seconds, got ",
             args->options.rpe_delta_s);
    args->options.Check();
    const Trajectory gt = ReadTumTrajectory(args->gt);
    const Trajectory est = ReadTumTrajectory(args->est);
    const TrajectoryReport report = EvaluateTrajectory(est, gt, args->options);
    nlohmann::json j = ToJson(report);
    j["groundtruth"] = args->gt;
    j["estimate"] = args->est;
    if (!args->out.empty()) WriteJsonFile(args->out, j);
    std::cout << j.dump(2) << std::endl;
  });
}

}  // namespace ff::cli
