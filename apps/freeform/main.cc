// freeform: command-line front end of the Freeform toolkit.
#include <cstdio>
#include <exception>

#include <CLI/CLI.hpp>

#include "commands.h"
#include "ff/core/error.h"

int main(int argc, char** argv) {
  CLI::App app{"Freeform: freeform 3D interactions from depth and IR cameras", "freeform"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "freeform 0.1.0");
  ff::cli::RegisterAllSources();
  ff::cli::AddInfoCommand(app);
  ff::cli::AddEvalCommand(app);
  ff::cli::AddFuseCommand(app);
  ff::cli::AddSimCommand(app);
  ff::cli::AddTouchEvalCommand(app);
  ff::cli::AddDigitsCommand(app);
  ff::cli::AddRetroDepthCommand(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    // One line, like every other error (CLI11's own exit() adds a second "Run with --help").
    std::fprintf(stderr, "freeform: error: %s (see --help)\n", e.what());
    return 2;
  } catch (const ff::Error& e) {
    std::fprintf(stderr, "freeform: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "freeform: error: %s\n", e.what());
    return 2;
  }
  return 0;
}
