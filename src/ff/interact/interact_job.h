// `freeform fuse --interact`: KinectFusion with the interaction layer over any source.
//
// Writes what `freeform fuse` writes (trajectory.tum, mesh.ply of the background, stats.json,
// render.png, options.json, groundtruth.tum) plus
//   OUT/events.jsonl         touch events (down / move / up) and segmentation events, one JSON
//                            object per line (ff/input/events.h)
//   OUT/overlays/*.png       every Nth frame: background shaded, foreground in orange, touches
//   OUT/object_N.ply         each object segmented by moving it (Fig. 5.5), world frame
//   OUT/object_poses.jsonl   per frame, the pose of every segmented object being tracked
//   OUT/ar/*.png             with virtual objects: the AR composite every Nth frame (occlusion
//                            both ways, shadows both ways, reflections)
// Touches can also go out as TUIO 1.1 over UDP. Every file is written atomically.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "ff/fusion/fuse_job.h"
#include "ff/input/tuio.h"
#include "ff/interact/ar.h"
#include "ff/interact/options.h"

namespace ff::interact {

struct InteractJobOptions {
  fusion::FuseJobOptions fuse;     // input, out_dir, max_frames, mesh, progress, fusion options
  InteractionOptions interaction;
  int overlay_every = 10;          // overlay PNG every N frames (0 = none)
  bool tuio = false;               // also send touches as TUIO /tuio/2Dcur
  input::TuioOptions tuio_options;
  std::vector<VirtualObject> ar_objects;  // composited into OUT/ar every overlay_every frames
  ArOptions ar;
  void Check() const;
};

/// A virtual object from a command-line spec, world frame of the fusion (the first camera's:
/// x right, y down, z forward), metres:
///   sphere:R@X,Y,Z    box:SX,SY,SZ@X,Y,Z    mesh:FILE.ply@X,Y,Z   (optional ",reflect=K" suffix
/// after the position, K in [0, 1]). Throws ff::Error naming the spec when it is malformed.
VirtualObject ParseVirtualObject(const std::string& spec);

/// Runs the job; returns stats.json's content. Throws ff::Error on bad input.
nlohmann::json RunInteractJob(const InteractJobOptions& options);

}  // namespace ff::interact
