// Contour-based stereo (thesis 3.3.1-3.3.3): on rectified images, the scanline crossings of the
// left contours are matched to those of the right contours on the same scanline by a minimum-
// cost path through the cost matrix C of Eq. 3.1 (diagonal = match, horizontal / vertical =
// point occluded in one view), found by dynamic programming and backtracking.
//
//   C(i, j) = min{ C(i-1, j-1) + C_match(i, j) + C_smooth(i, j),
//                  C(i-1, j) + lambda_occlusion,  C(i, j-1) + lambda_occlusion }      (3.1)
//   C_match(i, j) = w_n |n(i) - n(j)| + w_c |distC(P(i)) - distC(Q(j))|                (3.2)
//   C_smooth(i, j) = min(w_s |(P(i) - P(phi(i))) - (Q(j) - Q(phi(j)))|, smooth_cap)     (3.3)
//
// with distC the horizontal distance to the contour's centroid and phi the previous match on
// the path. A match is allowed only when the two contours' bounding-box heights differ by at
// most max_bbox_height_diff_px (3.3.1), both are of the same kind (outer / hole), and the
// disparity P(i) - Q(j) lies in [min_disparity_px, max_disparity_px]. The cost matrix here has
// one extra row and column (index 0 = before the first point) so that the path runs from the
// empty prefix to the full lists and every point is either matched or occluded.
//
// Crossings whose normal is at >= max_normal_angle_deg to the scanline (the contour runs almost
// along it; 3.3.4, "invalidation of horizontal lines") are left out before matching: their
// matches would be invalidated anyway.
#pragma once

#include <cmath>
#include <vector>

#include "ff/contour/contour.h"

namespace ff::contour {

struct ContourStereoOptions {
  float lambda_occlusion = 1.0f;     // cost of leaving a point unmatched (Eq. 3.1)
  float normal_weight = 1.0f;        // w_n: weight of the normal difference (Eq. 3.2), per unit
  float centroid_weight = 0.02f;     // w_c: per pixel of centroid-distance difference (Eq. 3.2)
  float smooth_weight = 0.01f;       // w_s: per pixel of disparity change (Eq. 3.3)
  float smooth_cap = 0.5f;           // Eq. 3.3 capped so object boundaries stay cheap
  int max_bbox_height_diff_px = 50;  // bounding-box height constraint (3.3.1: 50 px)
  float min_disparity_px = 1.0f;     // disparity search range, pixels
  float max_disparity_px = 400.0f;
  float max_normal_angle_deg = 85.0f;  // crossings at >= this angle to the scanline are skipped
  void Check() const;
};

/// Per left contour, per point: disparity in pixels (left x - right x), NaN when unmatched.
struct ContourDisparities {
  std::vector<std::vector<float>> disparity;
  int matched = 0;  // number of matched points
};

/// Reused buffers (no allocation per frame once they have grown).
struct ContourStereoScratch {
  struct Entry {
    float x, nx, ny, dist_c;
    int contour, point, bbox_height;
    bool hole;
  };
  std::vector<int> row_start_l, row_start_r;
  std::vector<Entry> entries_l, entries_r;
  std::vector<int> fill_l, fill_r;  // bucketing cursors per row
  std::vector<float> cost, last_disparity;
  std::vector<unsigned char> move;
  std::vector<int> match;
};

/// Matches `left` to `right` contours (both traced on rectified images of `height` rows).
void MatchContours(const std::vector<Contour>& left, const std::vector<Contour>& right, int height,
                   const ContourStereoOptions& options, ContourStereoScratch& scratch,
                   ContourDisparities& out);

/// MatchContours in steps, for callers that spread one pair over threads:
///   BucketCrossings(left, 0, ...), BucketCrossings(right, 1, ...), ResetDisparities(left, out)
///   (any order, any threads), then MatchRows over row ranges that cover [0, height) once, each
///   with its own `dp` scratch (ranges on different threads write different points of `out`).
/// MatchContours is these steps on one thread.
///
/// Buckets the usable crossings of one view's contours (`view` 0: left, 1: right) by scanline,
/// sorted by x, into `buckets`.
void BucketCrossings(const std::vector<Contour>& contours, int view, int height,
                     const ContourStereoOptions& options, ContourStereoScratch& buckets);
/// Sizes `out` for `left` with every disparity NaN and `matched` 0.
void ResetDisparities(const std::vector<Contour>& left, ContourDisparities& out);
/// Matches scanlines [y0, y1) with the crossings in `buckets` (both views bucketed, same height)
/// and the DP buffers of `dp`; writes the matched left points' disparities into `out` and
/// returns how many it matched (the caller adds them to out.matched).
int MatchRows(const ContourStereoScratch& buckets, int y0, int y1,
              const ContourStereoOptions& options, ContourStereoScratch& dp,
              ContourDisparities& out);
/// The row that splits [0, height) of the bucketed pair into two ranges of about equal DP work
/// (the sum of |P| |Q| over the rows).
int BalancedRowSplit(const ContourStereoScratch& buckets);

/// The DP of Eq. 3.1 on one scanline, for tests and callers with their own lists: P and Q are
/// the sorted entries of the left and right scanline; `match[i]` receives the index into Q
/// matched to P(i), or -1. Returns the cost of the best path C(|P|, |Q|).
float MatchScanline(const ContourStereoScratch::Entry* P, int np,
                    const ContourStereoScratch::Entry* Q, int nq,
                    const ContourStereoOptions& options, ContourStereoScratch& scratch, int* match);

}  // namespace ff::contour
