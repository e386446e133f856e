// Post-processing of the depth along each contour (thesis 3.3.4), in the thesis's order:
//  1. invalidation of horizontal lines: points whose normal is at >= max_normal_angle_deg
//     to the scanline (the contour runs almost along it, so Eq. 3.2 is ambiguous there);
//  2. outlier invalidation: points whose depth differs by more than max_outlier_m from the
//     median of their closest valid neighbours along the contour (scanlines are matched
//     independently, so neighbours across scanlines can disagree);
//  3. contour smoothing: a sliding mean of smooth_window points along the (closed) contour,
//     two operations per point with a running sum over the valid depths;
//  4. filling: occluded and invalidated points get the linear interpolation, along the
//     contour, of the nearest valid points before and after them.
// Depths are metres along the contour, NaN = none; contours are closed (indices wrap).
#pragma once

#include <vector>

#include "ff/contour/contour.h"

namespace ff::contour {

struct PostProcessOptions {
  float max_normal_angle_deg = 85.0f;  // rule 1 (3.3.4: 85 deg)
  float max_outlier_m = 0.003f;        // rule 2 (3.3.4: 3 mm)
  int outlier_neighbours = 3;          // rule 2: valid neighbours taken on each side
  int smooth_window = 25;              // rule 3 (3.3.4: 25 pixels), odd, points
  bool fill = true;                    // rule 4
  void Check() const;
};

/// Rule 1: NaN where the normal is at >= max_angle_deg to the scanline (|n.x| <= cos(angle)).
void InvalidateAlongScanline(const Contour& contour, float max_angle_deg,
                             std::vector<float>& depth);
/// Rule 2.
void InvalidateOutliers(float max_diff_m, int neighbours, std::vector<float>& depth);
/// Rule 3: mean over the valid depths within window / 2 points on each side (closed contour);
/// invalid points stay invalid.
void SmoothAlongContour(int window, std::vector<float>& depth);
/// Rule 4: fills NaNs by linear interpolation between the nearest valid points along the
/// closed contour. Returns false (depth unchanged) when no point is valid.
bool FillGaps(std::vector<float>& depth);

/// All four rules in order. `before_smoothing`, if given, receives the depths after the two
/// invalidation rules and before the smoothing (each point's own depth, NaN = none).
void PostProcessContourDepth(const Contour& contour, const PostProcessOptions& options,
                             std::vector<float>& depth,
                             std::vector<float>* before_smoothing = nullptr);

}  // namespace ff::contour
