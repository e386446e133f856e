// `freeform retrodepth run`: the RetroDepth pipeline (thesis 3.3-3.5) over a stream of stereo
// pairs, writing what applications receive.
//
// SOURCE is one of
//  * `sim:retrodepth[?frames=N&seed=S&posture=NAME&stylus=0|1&views=V]`: the simulated rig over
//    the RetroDepth table (rig 55 cm above it, as the evaluation); a hand in `posture` (default
//    pointing) sweeps across the large sheet, lowering its fingertip onto the sheet for the
//    middle third of the frames (touch) and hovering before and after; with stylus=1 (default) a
//    pen rests tip-down on the sheet. The rig is calibrated from V (default 16, at least 10) rendered
//    checkerboard views. Frames at 60 Hz.
//  * a folder with `calibration.json` (CalibrationToJson) and raw (distorted) 8-bit pairs
//    `left_000000.png`, `right_000000.png`, ... numbered from 0 without gaps (what
//    `save_raw` writes).
// Per frame: rectify, both contour passes, widget planes and poses, fingertip candidates over
// the widgets -> TouchDetector (touch / hover / pressure), the stylus on every foreground contour.
// OUT receives (each file atomically): calibration.json, contours.jsonl (one line per frame: the
// widget and foreground 3D contours, rectified left camera frame, metres, null where a point has
// no depth), events.jsonl (input::EventLog: `touch` with pressure, `hover`, `stylus`,
// `object_pose` per widget), overlays/frame_NNNNNN.png every `overlay_every` frames, and with
// `save_raw` raw/ (a folder SOURCE for a later run).
#pragma once

#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "ff/retrodepth/calibration.h"
#include "ff/retrodepth/pipeline.h"
#include "ff/retrodepth/stylus.h"
#include "ff/retrodepth/widgets.h"
#include "ff/sim/ir_stereo.h"

namespace ff::retrodepth {

/// The parameters of a `sim:retrodepth` SOURCE.
struct SimRunSource {
  int frames = 30;
  uint64_t seed = 1;
  std::string posture = "pointing";
  bool stylus = true;
  int views = 16;  // checkerboard views for calibration (fewer than 10 can fail)
};

/// Parses `sim:retrodepth[?k=v&...]`; throws ff::Error naming the key on an unknown key or a bad
/// value. Returns false (and leaves `out`) when `uri` does not start with "sim:".
bool ParseSimRunSource(const std::string& uri, SimRunSource& out);

struct RunJobOptions {
  std::string input;      // SOURCE (see above)
  std::string out;        // output folder (created)
  int overlay_every = 10; // an overlay PNG every this many frames, 0 = none
  int max_frames = 0;     // stop after this many frames, 0 = all
  bool save_raw = false;  // also write OUT/raw/ (raw pairs + calibration.json)
  RetroDepthOptions pipeline;
  // k-curvature over a longer arc than the default: at 50 cm a finger is ~20 px wide, and the
  // k points on both sides of a tip must reach past its rounded end.
  FingertipOptions fingertips{40, 65, 40};
  TouchOptions touch;
  StylusOptions stylus;
  float stylus_touch_m = 0.004f;  // a stylus tip this close to its widget's plane touches, m
  sim::IrStereoOptions sensor;    // simulated rig (sim: sources)
  void Check() const;
};

/// Runs the job; returns the summary it prints (frames, events by type, files). Throws ff::Error
/// on a bad SOURCE (missing folder / calibration / frame, wrong image sizes) before OUT holds any
/// file of this run; on a failure part way no half-written file is left behind.
nlohmann::json RunRetroDepthJob(const RunJobOptions& options);

}  // namespace ff::retrodepth
