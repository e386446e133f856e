// The `freeform fuse` job: runs the KinectFusion pipeline over a source and writes its outputs.
//
// OUT/trajectory.tum  one line per processed depth frame: timestamp, world_from_cam (TUM format)
// OUT/mesh.ply        marching-cubes mesh of the final model (binary PLY, with normals)
// OUT/stats.json      frames, tracked, lost, fps, mean / p95 ms per stage, stage resolutions
// OUT/render.png      Phong-shaded raycast of the final model from the last pose (full size)
// OUT/options.json    the options the run used
// OUT/groundtruth.tum the source's ground-truth poses at the processed frames (when known)
// Every file is written atomically (temporary name, then rename).
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include <nlohmann/json.hpp>

#include "ff/fusion/options.h"
#include "ff/io/trajectory.h"
#include "ff/sensor/frame_source.h"

namespace ff::fusion {

struct FuseJobOptions {
  std::string input;           // source URI, e.g. tum:DIR, sim:room
  std::string out_dir;         // created when missing
  int64_t max_frames = 0;      // 0 = all frames of the source
  bool write_mesh = true;      // marching cubes + PLY (takes a second at 256^3)
  bool progress = true;        // progress bar on stderr
  FusionOptions fusion;
  void Check() const;
};

struct FuseJobResult {
  nlohmann::json stats;        // what stats.json holds
  Trajectory trajectory;       // estimated world_from_cam per processed frame
  Trajectory ground_truth;     // the source's ground truth at those frames, when it has one
};

/// Runs the job; throws ff::Error on bad input (the message names the file or option).
FuseJobResult RunFuseJob(const FuseJobOptions& options);

/// Runs the pipeline over `source` without writing anything (benchmarks, evaluations).
/// `on_frame(index, total)` is called after each frame when set.
FuseJobResult FuseSource(FrameSource& source, const FusionOptions& options, int64_t max_frames,
                         const std::function<void(int64_t, int64_t, double)>& on_frame = {});

}  // namespace ff::fusion
