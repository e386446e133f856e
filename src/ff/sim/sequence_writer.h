// Writes a simulated sequence as a TUM RGB-D folder that the `tum:` source replays exactly,
// plus the simulator's extra ground truth.
//
// Layout of DIR:
//   depth/<t>.png, depth.txt      16-bit depth, value / 5000 = metres (the sensor model's output)
//   rgb/<t>.png, rgb.txt          colour (when rendered)
//   groundtruth.txt               TUM trajectory (world_from_cam) at every frame's timestamp
//   calibration.json              depth intrinsics (the tum: source reads it)
//   gt_depth/<t>.png              exact depth, x5000
//   labels/object_<t>.png         16-bit object ids; labels/hand_<t>.png 8-bit HandPart
//   hands.json                    (with a hand) the hand pose at every frame time, in the
//                                 pose-file format (hand_sequence.h)
//   hand_joints.json              (with a hand) per frame the 26 OpenXR joints (position,
//                                 rotation, radius) and each fingertip's distance to the scene
//   sim.json                      what rendered it: URI description, frames, seed
// <t> is the timestamp with 6 decimals, as in the list files. All writes are atomic.
#pragma once

#include <functional>
#include <string>

#include "ff/sim/sim_source.h"

namespace ff::sim {

struct SequenceWriteOptions {
  double depth_factor = 5000;  // PNG counts per metre (TUM: 5000)
  bool write_labels = true;    // labels/ and gt_depth/
  bool progress = true;        // a progress line on stderr
  int max_frames = -1;         // stop after this many frames (-1 = the whole source)
  void Check() const;
};

/// Renders every frame of `source` (from its start) into `dir`; returns the frames written.
int WriteSimSequence(SimSource& source, const std::string& dir,
                     const SequenceWriteOptions& options = {});

}  // namespace ff::sim
