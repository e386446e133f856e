// `freeform sim render`: renders a simulated sequence into a TUM-format folder with the extra
// ground truth (labels, exact depth, hand poses). Flags map onto `sim:` URI keys (sim_source.h).
#include <cstdio>
#include <memory>
#include <string>

#include "commands.h"
#include "ff/core/error.h"
#include "ff/sim/sequence_writer.h"
#include "ff/sim/sim_source.h"

namespace ff::cli {

void AddSimCommand(CLI::App& app) {
  struct Args {
    std::string scene = "room";
    std::string out;
    int frames = 0;
    std::string noise, path, hand, poses;
    long long seed = 1;
    sim::SequenceWriteOptions write;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sim_cmd = app.add_subcommand("sim", "Simulator: render sequences with exact ground truth");
  sim_cmd->require_subcommand(1);
  CLI::App* cmd = sim_cmd->add_subcommand("render", "Render a sim: sequence into a TUM-format folder");
  cmd->add_option("--scene", args->scene,
                  "Built-in scene (room, desk), a JSON scene file, or a full sim: URI with options")
      ->capture_default_str();
  cmd->add_option("--out", args->out, "Output folder (created)")->required();
  auto* frames = cmd->add_option("--frames", args->frames, "Number of frames (sim: default 150)");
  auto* noise = cmd->add_option("--noise", args->noise, "Depth noise model: kinect | none")
                    ->check(CLI::IsMember({"kinect", "none"}));
  auto* seed = cmd->add_option("--seed", args->seed, "Random seed (noise, hand-held path, hand)");
  auto* path = cmd->add_option("--path", args->path,
                               "Camera path: orbit | handheld | static | TUM trajectory file");
  auto* hand = cmd->add_option("--hand", args->hand, "Hand: none | generate | left | right")
                   ->check(CLI::IsMember({"none", "generate", "left", "right"}));
  auto* poses = cmd->add_option("--poses", args->poses, "Hand pose sequence JSON file");
  cmd->add_flag("!--no-labels", args->write.write_labels, "Skip labels/ and gt_depth/");
  cmd->add_flag("!--quiet", args->write.progress, "No progress on stderr");
  cmd->callback([=] {
    std::string location = args->scene;
    if (location.rfind("sim:", 0) == 0) location = location.substr(4);
    std::string query;
    auto add = [&](const std::string& key, const std::string& value) {
      query += (query.empty() && location.find('?') == std::string::npos ? "?" : "&") + key + "=" + value;
    };
    if (frames->count()) {
      FF_CHECK(args->frames >= 1, "--frames must be >= 1, got ", args->frames);
      add("frames", std::to_string(args->frames));
    }
    if (noise->count()) add("noise", args->noise);
    if (seed->count()) {
      FF_CHECK(args->seed >= 0, "--seed must be >= 0, got ", args->seed);
      add("seed", std::to_string(args->seed));
    }
    if (path->count()) add("path", args->path);
    if (hand->count()) add("hand", args->hand);
    if (poses->count()) add("poses", args->poses);
    sim::SimSource source(sim::ParseSimUri(location + query));
    if (args->write.progress) std::fprintf(stderr, "%s -> %s\n", source.description().c_str(), args->out.c_str());
    const int n = sim::WriteSimSequence(source, args->out, args->write);
    std::printf("wrote %d frames to %s\n", n, args->out.c_str());
  });
}

}  // namespace ff::cli
