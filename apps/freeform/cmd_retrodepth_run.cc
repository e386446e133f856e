// `freeform retrodepth run --input SOURCE --out OUT`: the RetroDepth pipeline over the simulated
// rig (`sim:retrodepth?frames=N&seed=S&posture=NAME&stylus=0|1&views=V`) or a folder of raw
// stereo pairs with calibration.json; writes contours.jsonl, events.jsonl and overlays
// (ff::retrodepth::RunRetroDepthJob).
#include <cstdio>
#include <memory>
#include <string>

#include "commands.h"
#include "ff/core/error.h"
#include "ff/retrodepth/run_job.h"

namespace ff::cli {

void AddRetroDepthRunCommand(CLI::App& group) {
  auto o = std::make_shared<retrodepth::RunJobOptions>();
  CLI::App* run = group.add_subcommand(
      "run", "Contours, touches, hovers, pressure, stylus and widget poses over a stereo stream");
  run->add_option("--input", o->input,
                  "SOURCE: sim:retrodepth[?frames=N&seed=S&posture=NAME&stylus=0|1&views=V] or a "
                  "folder with calibration.json and left_NNNNNN.png / right_NNNNNN.png")
      ->required();
  run->add_option("--out", o->out,
                  "Output folder (created): calibration.json, contours.jsonl, events.jsonl, "
                  "overlays/")
      ->required();
  run->add_option("--overlay-every", o->overlay_every, "Overlay PNG every N frames (0 = none)")
      ->capture_default_str();
  run->add_option("--max-frames", o->max_frames, "Stop after N frames (0 = all)")
      ->capture_default_str();
  run->add_flag("--save-raw", o->save_raw,
                "Also write OUT/raw/ (the raw pairs and calibration.json: a folder SOURCE)");
  run->callback([o] {
    FF_CHECK(o->overlay_every >= 0, "--overlay-every must be >= 0, got ", o->overlay_every);
    FF_CHECK(o->max_frames >= 0, "--max-frames must be >= 0, got ", o->max_frames);
    const nlohmann::json s = retrodepth::RunRetroDepthJob(*o);
    std::printf("%s\n", s.dump(2).c_str());
  });
}

}  // namespace ff::cli
