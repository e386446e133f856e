// Contours of bright (or dark) regions of an IR image, the input of RetroDepth's contour
// stereo (thesis 3.3): threshold, trace the boundary of every connected component, and give each
// boundary pixel a unit outward normal, a sub-pixel position where it crosses its scanline, and
// its contour's centroid and bounding box (for Eq. 3.2 and the bounding-box height constraint).
//
// A contour is a closed chain of boundary pixels of the region (8-connected, traced by OpenCV's
// Suzuki-Abe border following), in order along the boundary. A point is a scanline *crossing*
// when its horizontal neighbour on the outward side (sign of the normal's x) lies outside the
// region: only crossings are matched by the stereo, and their x is refined to where the grey
// level crosses the threshold between the two pixels (linear interpolation; the optics' blur
// makes this sub-pixel). Pixels: (0, 0) is the centre of the top-left pixel; y is the scanline.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "ff/core/image.h"

namespace ff::contour {

struct Contour {
  std::vector<Eigen::Vector2i> pixels;   // traced boundary pixels (inside the region), in order
  std::vector<Eigen::Vector2f> points;   // sub-pixel positions: x refined at crossings, y = row
  std::vector<Eigen::Vector2f> normals;  // unit outward normals in the image plane
  std::vector<uint8_t> crossing;         // 1 where the point crosses its scanline (see above)
  Eigen::Vector2f centroid{0, 0};        // mean of the points, pixels
  int min_x = 0, min_y = 0, max_x = 0, max_y = 0;  // bounding box, pixels (inclusive)
  bool hole = false;                               // boundary of a hole inside a region

  int size() const { return static_cast<int>(pixels.size()); }
  int bbox_height() const { return max_y - min_y + 1; }
};

struct TraceOptions {
  int threshold = 100;         // grey level: region = value >= threshold (or < when invert)
  bool invert = false;         // trace dark regions (hands, pens in front of a widget)
  int min_points = 24;         // drop contours shorter than this (noise specks), points
  int normal_half_window = 3;  // tangent from the points this many steps before and after
  bool subpixel = true;        // refine crossings to the threshold crossing of the grey level
  void Check() const;
};

/// Traces the contours of the region of `image` (>= threshold, or < threshold when inverted),
/// restricted to `mask` != 0 when `mask` is not empty (same size as `image`). Throws ff::Error
/// on an empty image or a mask of another size.
void TraceContours(ImageView<const uint8_t> image, ImageView<const uint8_t> mask,
                   const TraceOptions& options, std::vector<Contour>& out);

/// Fills `mask` (resized to width x height) with 255 inside the convex hull of `contour`'s
/// pixels, shrunk by `erode_px` (so the blurred rim of the widget stays outside), 0 elsewhere.
/// With `accumulate` the hull is added to what `mask` already holds.
void ConvexHullMask(const Contour& contour, int width, int height, int erode_px,
                    Image<uint8_t>& mask, bool accumulate = false);

/// Convex hull of the contour's sub-pixel points, in order (counter-clockwise in the image).
std::vector<Eigen::Vector2f> ConvexHull(const Contour& contour);

}  // namespace ff::contour
