// The `freeform digits` jobs: calibrate a simulated Digits device, render a hand pose sequence
// through it and run the pipeline (`run`: per-frame poses and overlays; `eval`: errors against
// the simulator's ground truth, gesture accuracy, speed and the limit studies of thesis 7.9.2).
//
// Outputs (each written atomically):
//   run:  OUT/poses.json (simulator pose format, IK angles, forearm rotation from the IMU),
//         OUT/frames.json (per frame: IK and FK angles, 26 OpenXR joints in the wrist frame,
//         laser points, fingertips, gesture, pinch), OUT/overlays/frame_NNNNNN.png
//   eval: OUT/summary.json (keys in docs/digits.md)
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "ff/digits/calibration.h"
#include "ff/digits/pipeline.h"
#include "ff/sim/digits_sensor.h"
#include "ff/sim/hand_sequence.h"

namespace ff::digits {

/// Calibration of a simulated device: intrinsics from target views, the laser plane from the
/// same target, the design mount and laser origin, the user's bone lengths.
struct SimulatedCalibration {
  DigitsCalibration calibration;
  IntrinsicsCalibrationResult intrinsics;
  LaserPlaneCalibrationResult laser;
  double plane_normal_error_deg = 0;  // against the simulated plane
  double plane_offset_error_mm = 0;
};

struct CalibrationSessionOptions {
  int views = 12;          // target poses (>= 3)
  uint64_t seed = 99;      // noise of the calibration images
  sim::CheckerboardTarget target;
  void Check() const;
};

SimulatedCalibration CalibrateSimulatedDevice(const sim::DigitsSensorOptions& sensor, const sim::HandShape& user,
                                              const CalibrationSessionOptions& options = {});

/// The built-in evaluation sequence: the six postures of Fig. 7.13, held and blended, with
/// per-joint jitter (seeded).
sim::HandSequence BuiltinDigitsSequence(double duration_s, uint64_t seed);

struct DigitsEvalOptions {
  std::string poses_path;   // simulator pose file; empty = BuiltinDigitsSequence
  std::string out_dir;      // required
  double duration_s = 12;   // built-in sequence length, seconds (30 cycles per second)
  double rate_hz = 30;      // evaluated cycles per second of the sequence
  uint64_t seed = 1;        // sensor noise and built-in sequence
  // Several sequences (each seed as `seed` does; replaces it when not empty, no repeats): the
  // summary's figures pool all their frames, `per_seed` lists each one's; the limit studies
  // use the first.
  std::vector<uint64_t> seeds;
  bool limits = true;       // run the limit studies too
  double limit_duration_s = 4;  // built-in sequence length for each limit study, seconds
  sim::DigitsSensorOptions sensor;
  DigitsOptions pipeline;
  CalibrationSessionOptions calibration;
  void Check() const;
};

/// Runs the evaluation; writes OUT/summary.json and returns it.
nlohmann::json RunDigitsEval(const DigitsEvalOptions& options);

struct DigitsRunOptions {
  std::string input;        // a simulator pose file, or "builtin"
  std::string out_dir;      // required
  double rate_hz = 30;      // cycles per second of the sequence
  double duration_s = 6;    // for "builtin"
  int overlay_every = 5;    // overlay PNG every this many cycles (0 = none)
  uint64_t seed = 1;
  sim::DigitsSensorOptions sensor;
  DigitsOptions pipeline;
  CalibrationSessionOptions calibration;
  void Check() const;
};

/// Renders and tracks the input; writes poses.json, frames.json and overlays; returns a summary.
nlohmann::json RunDigitsRun(const DigitsRunOptions& options);

/// The overlay of one processed cycle: the LED image with seams (blue), valleys (yellow), laser
/// points (red), fingertips (green) and the posed IK skeleton (magenta).
Image<Rgb8> DrawOverlay(const DigitsPipeline& pipeline, const DigitsResult& result);

}  // namespace ff::digits
