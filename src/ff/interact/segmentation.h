// Moving-foreground segmentation from ICP outliers (thesis 5.2.2, Fig. 5.14 b-d).
//
// Once a background model exists, a measured point that lies well in front of the model where
// it projects fails projective data association: it belongs to something that moved (a user's
// hand). The gap map holds, per pixel of the ICP base level, how far in front of the model the
// measurement is; seeds (gap above seed_gap_m) grow into depth-connected pixels with a smaller
// gap (hysteresis), and depth-aware connected components drop patches too small to be more than
// noise. The mask removes the foreground from tracking (next frame, dilated) and from background
// integration (this frame).
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "ff/core/image.h"
#include "ff/core/rigid3.h"
#include "ff/fusion/raycast.h"
#include "ff/interact/options.h"

namespace ff::interact {

/// Gap values that are not distances.
constexpr float kGapNoMeasurement = -1e9f;  // no valid measurement at the pixel
constexpr float kGapNoModel = 1e9f;         // a measurement where the model has nothing

/// gap(u) = model depth - measured depth along the model camera's ray through the projection of
/// the measured vertex (metres; positive: the measurement is in front of the model).
/// `vertices_cam`: measured vertices (camera frame, z = 0 invalid) at the model's resolution.
void ComputeModelGap(ImageView<const Eigen::Vector3f> vertices_cam, const Rigid3d& world_from_cam,
                     const fusion::ModelMaps& model, Image<float>& gap);

/// Depth-aware connected components (4-neighbourhood) of the pixels where `in_set` != 0;
/// neighbours join when their depths differ by less than max_jump_m. labels: -1 outside the
/// set, else the component index; sizes[c] = pixels of component c. Buffers are reused.
struct ComponentScratch {
  std::vector<int32_t> stack;
};
void LabelComponents(ImageView<const uint8_t> in_set, ImageView<const float> depth,
                     float max_jump_m, Image<int32_t>& labels, std::vector<int>& sizes,
                     ComponentScratch& scratch);

/// The foreground of one frame.
struct ForegroundMask {
  Image<uint8_t> mask;      // 1 = foreground, at the gap map's resolution
  Image<int32_t> labels;    // component of each foreground pixel, -1 elsewhere
  std::vector<int> sizes;   // pixels per kept component
  int pixels = 0;           // foreground pixels in total
};

/// Seeds + hysteresis growth + size filter (see the header comment). `depth` is the measured
/// depth at the gap map's resolution (0 = invalid).
void SegmentForeground(ImageView<const float> gap, ImageView<const float> depth,
                       const SegmentationOptions& options, ForegroundMask& out,
                       ComponentScratch& scratch);

/// Square dilation by r pixels (r = 0 copies).
void DilateMask(ImageView<const uint8_t> in, int r, Image<uint8_t>& out, Image<uint8_t>& scratch);

/// Zeroes `depth` (full resolution) where the mask (at 1/2^level of its size) is set
/// (keep_masked = false), or everywhere else (keep_masked = true).
void ApplyMask(ImageView<const uint8_t> mask, int level, bool keep_masked, ImageView<float> depth);

/// Intersection over union of two masks of one size (pixels where either is set count); 1 when
/// both are empty.
double MaskIou(ImageView<const uint8_t> a, ImageView<const uint8_t> b);

}  // namespace ff::interact
