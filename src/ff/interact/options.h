// Options of the KinectFusion interaction layer (thesis 5.2.2, 5.2.4): foreground segmentation
// from ICP outliers, the foreground volume, touch, and segmentation by moving an object.
// Units: metres, counts, pixels of the ICP base level (320x240 for a 640x480 camera) where the
// name says px. Defaults live only here.
#pragma once

#include "ff/fusion/options.h"
#include "ff/input/touch_tracker.h"

namespace ff::interact {

/// Fig. 5.14 b-d: the outlier map and its depth-aware connected components.
struct SegmentationOptions {
  int warmup_frames = 15;          // background frames fused before segmentation starts (a)
  // A measurement this far in front of the model seeds the foreground (b): well above the
  // fused model's noise (Kinect ~3 mm at 1 m) but under a finger's thickness.
  float seed_gap_m = 0.012f;
  // Seeds grow into connected pixels at least this far in front of the model (hysteresis), so
  // fingertips close to a surface stay foreground while the surface itself does not.
  float grow_gap_m = 0.008f;
  float max_depth_jump_m = 0.03f;  // neighbours closer in depth than this are connected (c)
  // Flying pixels (depths between a silhouette and what lies behind it) would join the hand to
  // the background: a candidate needs this many of its 4 neighbours within neighbour_depth_m.
  int min_consistent_neighbours = 2;
  float neighbour_depth_m = 0.015f;
  int min_component_px = 120;      // smaller patches are sensor noise (c)
  int dilate_px = 2;               // the mask given to the next frame's tracking grows by this (d)
  void Check() const;
};

/// Fig. 5.14 e: the second volume that reconstructs the foreground, with its own ICP.
struct ForegroundOptions {
  bool enabled = true;
  int resolution = 128;            // voxels per axis
  float size_m = 0.64f;            // edge of the cube (5 mm voxels): a hand and forearm
  float truncation_m = 0.015f;     // narrower band than the background: thin fingers
  // Per-voxel adaptive weight (5.2.2 "Towards modeling of dynamic scenes"): the cap on the
  // running average falls from max_weight to min_weight as the running mean of |dTSDF| (in
  // units of the truncation) rises to change_for_min_weight.
  float max_weight = 16;
  float min_weight = 1;
  float change_for_min_weight = 0.3f;
  float change_smoothing = 0.5f;   // running average factor of the rate of change
  bool track = true;               // ICP of the foreground against its own model (else: rigid
                                   // with the camera, i.e. the volume follows the mask only)
  int min_pixels = 200;            // fewer foreground pixels: no foreground this frame
  void Check() const;
};

/// Listing 5: the touch map and fingertip candidates.
struct TouchOptions {
  // Listing 5's threshold: foreground points whose height above the background surface behind
  // them (along its normal) is under this form the touch map's patches. The foreground holds no
  // point within the segmentation's grow gap (8 mm) of the surface, so a touching finger's
  // lowest foreground points sit 8-12 mm up.
  float contact_distance_m = 0.015f;
  // The gap is measured to the nearest background vertex within this many pixels (and its
  // tangent plane), not to the one on the same ray: on a curved or oblique surface the point
  // seen through a fingertip lies far from the point it touches (0 = the same ray). 4 px at
  // 320x240 is ~14 mm at 0.9 m, more than a fingertip's radius.
  int surface_search_px = 4;
  float max_tangent_offset_m = 0.005f;  // the foot point within this of the nearest vertex
  // Where the raycast gives no usable vertex (a hole behind the point, none within the search,
  // or the foot point off the nearest vertex's tangent plane: a surface seen so steeply that
  // its vertices lie far apart), measure the gap in the background volume itself: the TSDF at
  // the point over its gradient's length (the perpendicular distance to the zero crossing, also
  // for a projective TSDF seen obliquely), inside the truncation band only. Off: on the
  // built-in curved sequences it changes no detection (once their scripts kept the finger out
  // of the teapot's handle, the pixels it would measure were few), and it has not been shown
  // to keep hovering hands out.
  bool volume_distance_fallback = false;
  // The background raycast keeps surfaces next to unobserved voxels (RaycastOptions::
  // nearest_fallback): without it a teapot's side seen steeply is a hole in the background, and
  // a finger touching it cannot be found.
  bool fill_steep_background = true;
  // A patch touches when its `touch_percentile` distance is under `touch_distance_m`: a touching
  // fingertip's patch reads 6-12 mm (median 9.5 on the built-in set); a fingertip hovering
  // 10 mm or more up forms no patch at all once the points are not blended across its edge
  // (nearest_surface_halving).
  float touch_distance_m = 0.012f;
  float touch_percentile = 0.2f;
  // A touch's position is the mean foot point of its patch's pixels within this of the patch's
  // `touch_percentile` distance: the part of the finger nearest the surface (its pad). The
  // whole patch reaches up the finger's sides to `contact_distance_m` and puts the mean behind
  // the contact. Negative = the whole patch.
  float position_band_m = 0.003f;
  // Seen obliquely, a touching fingertip hides its contact: the foreground points nearest the
  // surface (above the segmentation's grow gap, about one fingertip radius up) are the
  // camera-facing half of the tip's rim, whose mean lies (2 / pi) x radius from the contact,
  // toward the camera along the surface. The position is moved back by that much (an adult
  // index fingertip: 8-10 mm radius). On the built-in set the uncorrected error was almost all
  // that offset: 4.8-6.6 mm along the view, 0.7-1.1 mm across it. 0 = no correction.
  float fingertip_radius_m = 0.009f;
  // Depth cameras put "flying pixels" between a silhouette and the surface behind it; a
  // foreground pixel enters the touch map only when at least `min_consistent_neighbours` of its
  // 4 neighbours are foreground within `neighbour_depth_m` of its depth (isolated flyers fail).
  int min_consistent_neighbours = 2;
  float neighbour_depth_m = 0.006f;
  int min_contact_px = 6;          // contact patches smaller than this are noise (a fingertip
                                   // on a surface at 0.8 m gives 6-20 px at 320x240)
  // Fingertips are the narrow ends of the foreground: the foreground within `tip_radius_m` (3D)
  // of a contact patch must cover less than `max_tip_area_m2` (projected; the last 3 cm of a
  // finger are ~16 mm x 30 mm = 5 cm^2, the rim of a palm or forearm on a surface ~14 cm^2 and
  // more) and its centroid must lie at least `min_tip_offset` x tip_radius_m from the patch
  // (a fingertip's neighbours are all on one side: ~0.5; a patch inside a larger region: ~0; a
  // finger meeting a curved surface steeply, its end seen nearly head-on: 0.15-0.3, which 0.3
  // rejected for whole contacts on the teapot).
  float tip_radius_m = 0.03f;
  float max_tip_area_m2 = 9e-4f;
  float min_tip_offset = 0.15f;
  float max_depth_jump_m = 0.02f;  // connectivity of the contact map's components
  // The live foreground points are measured on the raw depth halved to the ICP base level
  // keeping the nearest surface of each 2x2 block (samples within `halving_max_diff_m` of its
  // nearest one averaged), not on the tracking pyramid's level: that one averages samples up to
  // 9 cm apart and then bilateral-filters with a 3 cm range kernel, so at a fingertip hovering
  // 12 mm over a surface it makes points half way between both, which read 5-6 mm and pass for
  // a touch. false = the tracking level's (filtered) vertices, as before.
  bool nearest_surface_halving = true;
  float halving_max_diff_m = 0.005f;
  bool use_live_foreground = true; // contact test on the live foreground vertices (true) or on
                                   // the foreground volume's raycast (Listing 5 as printed)
  // Five frames (167 ms) before a touch goes down: the depth camera's edge effects make a
  // fingertip hovering 1-1.5 cm up form a contact patch in ~30 % of frames, rarely five running
  // (eval touch: 10.7 false touches per minute with three frames, 2.7 with five, the same
  // detections).
  input::TouchTrackerOptions tracker{0.04f, 5, 2, 0.0f};
  void Check() const;
};

/// Fig. 5.5: monitoring the model for removed objects, extracting and re-tracking them.
struct ObjectOptions {
  bool enabled = true;
  int scan_frames = 30;            // frames fused before the reference model is frozen
  float removed_gap_m = 0.03f;     // the live surface lies this far behind the model: removed
  int min_region_px = 300;         // a change smaller than this is not an object
  int persist_frames = 8;          // the change must persist this long before it counts
  int max_objects = 8;
  float track_max_residual_m = 0.01f;  // object ICP residual above this: not tracked
  void Check() const;
};

struct InteractionOptions {
  SegmentationOptions segmentation;
  ForegroundOptions foreground;
  TouchOptions touch;
  ObjectOptions objects;
  void Check() const;
};

}  // namespace ff::interact
