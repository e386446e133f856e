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
#include <memory>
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
  // Refine crossings to the edge's area position instead (EdgeByArea): independent of the
  // brightness on either side, so a fixed threshold does not shift the edge differently in two
  // views that see a widget at different brightness (a depth bias at 1 m: 0.1 px ~ 2.4 mm).
  bool area_subpixel = false;
  bool outer_only = false;     // leave out the borders of holes (only the regions' outer borders)
  void Check() const;
};

/// Sub-pixel x of the edge between region pixel (x, y) and its outside neighbour (x + step, y),
/// step = +-1, by area: from the pixel the profile walks into the region and out of it while the
/// grey level keeps rising toward the region's side / falling toward the outside (at most
/// `max_walk` pixels each way: the plateaus A and B), and the edge lies where a step from A to B
/// would hold the same area: x_in + step * (sum of (v - B) / (A - B) - 0.5) over the walked pixels,
/// x_in the innermost. For a blurred step whose blur is symmetric this is the step's position
/// whatever A, B and the threshold. `invert`: the region is the dark side. Returns NaN when the
/// contrast |A - B| is below `min_contrast` (the caller keeps its threshold crossing).
float EdgeByArea(ImageView<const uint8_t> image, int x, int y, int step, bool invert,
                 int max_walk = 4, float min_contrast = 24);

/// Traces the contours of the region of `image` (>= threshold, or < threshold when inverted),
/// restricted to `mask` != 0 when `mask` is not empty (same size as `image`). Throws ff::Error
/// on an empty image or a mask of another size. (A ContourTracer keeps its buffers between
/// calls; this function makes a new one each time.)
void TraceContours(ImageView<const uint8_t> image, ImageView<const uint8_t> mask,
                   const TraceOptions& options, std::vector<Contour>& out);

/// A mask given per image row as disjoint spans of pixels [x0, x1] (inclusive), sorted by row and
/// then x: the foreground pass's region (the widgets' shrunk convex hulls) without a full-size
/// mask image to clear, fill, erode and AND.
class SpanMask {
 public:
  struct Span {
    int y, x0, x1;
  };

  /// Empties the mask of an image of width x height.
  void Reset(int width, int height);
  /// Adds the convex hull of `contour`'s pixels shrunk by `erode_px`: the same pixels as
  /// ConvexHullMask (cv::fillConvexPoly, then erosion by a (2 erode_px + 1) square with the
  /// outside of the hull's bounding box as background), computed per row (each row of a convex
  /// hull is one interval, so the erosion is a min / max of the interval ends over the rows).
  void AddConvexHull(const Contour& contour, int erode_px);
  /// Sorts and merges the spans added since Reset (overlapping or touching spans of a row become
  /// one). Call it after the last AddConvexHull, before tracing; adding more needs another.
  void Finish();

  int width() const { return width_; }
  int height() const { return height_; }
  bool finished() const { return finished_; }
  const std::vector<Span>& spans() const { return spans_; }
  /// Bounding box of the spans (inclusive); empty() when there are none.
  bool empty() const { return spans_.empty(); }
  int min_x() const { return min_x_; }
  int max_x() const { return max_x_; }
  /// The mask as an image (255 inside, 0 outside), for tests and drawing.
  void Render(Image<uint8_t>& mask) const;

 private:
  int width_ = 0, height_ = 0;
  int min_x_ = 0, max_x_ = -1;
  bool finished_ = true;
  std::vector<Span> spans_;
  std::vector<uint8_t> fill_;  // one hull's filled bounding box (scratch)
  std::vector<int> first_, last_;
  std::vector<int> points_, hull_;  // scratch: hull candidates, the hull (x, y pairs)
};

/// TraceContours with buffers kept between calls (no allocation per frame once they have grown;
/// the output's contours are reused too). One tracer per thread.
class ContourTracer {
 public:
  ContourTracer();
  ~ContourTracer();
  ContourTracer(ContourTracer&&) noexcept;
  ContourTracer& operator=(ContourTracer&&) noexcept;

  /// As TraceContours.
  void Trace(ImageView<const uint8_t> image, ImageView<const uint8_t> mask,
             const TraceOptions& options, std::vector<Contour>& out);
  /// Restricted to the spans of `mask` (of the image's size; finished: see SpanMask::Finish):
  /// the threshold is computed only inside them, in one pass, and only their bounding box is
  /// traced. The same contours as TraceContours with mask.Render() as the mask.
  void Trace(ImageView<const uint8_t> image, const SpanMask& mask, const TraceOptions& options,
             std::vector<Contour>& out);

 private:
  struct Scratch;
  std::unique_ptr<Scratch> scratch_;
};

/// Fills `mask` (resized to width x height) with 255 inside the convex hull of `contour`'s
/// pixels, shrunk by `erode_px` (so the blurred rim of the widget stays outside), 0 elsewhere.
/// With `accumulate` the hull is added to what `mask` already holds.
void ConvexHullMask(const Contour& contour, int width, int height, int erode_px,
                    Image<uint8_t>& mask, bool accumulate = false);

/// Convex hull of the contour's sub-pixel points, in order (counter-clockwise in the image).
std::vector<Eigen::Vector2f> ConvexHull(const Contour& contour);

}  // namespace ff::contour
