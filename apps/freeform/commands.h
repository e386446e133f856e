// The `freeform` CLI: one subcommand per job. Each Add*Command parses its flags into an options
// struct and calls one library function; errors surface as ff::Error (exit code 2).
#pragma once

#include <CLI/CLI.hpp>

namespace ff::cli {

void AddInfoCommand(CLI::App& app);      // freeform info SOURCE            (cmd_info.cc)
void AddEvalCommand(CLI::App& app);      // freeform eval trajectory|...    (cmd_eval.cc)
void AddFuseCommand(CLI::App& app);      // freeform fuse                   (cmd_fuse.cc)
void AddSimCommand(CLI::App& app);       // freeform sim render             (cmd_sim.cc)
void AddTouchEvalCommand(CLI::App& app); // freeform eval touch             (cmd_interact.cc)
void AddDigitsCommand(CLI::App& app);    // freeform digits run|eval        (cmd_digits.cc)
void AddRetroDepthCommand(CLI::App& app);  // freeform retrodepth eval     (cmd_retrodepth.cc)
void AddRetroDepthRunCommand(CLI::App& group);  // freeform retrodepth run (cmd_retrodepth_run.cc)

/// The `eval` subcommand group (created on first call, requires one subcommand); later work
/// adds `eval touch` etc. to it. AddEvalCommand adds `eval trajectory`.   (cmd_eval.cc)
CLI::App* EvalGroup(CLI::App& app);

/// Registers the source schemes that live above ff::sensor (the simulator's `sim:`).
void RegisterAllSources();

}  // namespace ff::cli
