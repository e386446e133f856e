// `freeform info SOURCE`: what a frame source holds (frames, time span, rate, intrinsics,
// depth validity), as JSON on stdout.
#include <iostream>
#include <memory>

#include "commands.h"
#include "ff/core/error.h"
#include "ff/sensor/frame_source.h"
#include "ff/sensor/source_summary.h"

namespace ff::cli {

void AddInfoCommand(CLI::App& app) {
  struct Args {
    std::string uri;
    SourceSummaryOptions summary;
  };
  auto args = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand("info", "Summarise a frame source (tum:DIR, 7scenes:DIR, ...)");
  cmd->add_option("source", args->uri, "Source URI, e.g. tum:/data/rgbd_dataset_freiburg1_xyz")->required();
  cmd->add_option("--max-frames", args->summary.max_frames,
                  "Decode at most N frames for the depth statistics (0 = all)")
      ->capture_default_str();
  cmd->callback([args] {
    FF_CHECK(args->summary.max_frames >= 0, "--max-frames must be >= 0 (0 = all), got ",
             args->summary.max_frames);
    args->summary.Check();
    std::unique_ptr<FrameSource> source = OpenSource(args->uri);
    const SourceSummary summary = SummarizeSource(*source, args->summary);
    std::cout << ToJson(summary).dump(2) << std::endl;
  });
}

}  // namespace ff::cli
