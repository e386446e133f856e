// Digits image processing steps (thesis 7.4 and 7.6), each a free function on small, reused
// buffers so each can be tested alone on synthetic images:
//   1. SubtractAmbient: the three-frame cycle (off, laser, LEDs) -> ambient-free laser and LED.
//   2. DownsampleLed: the LED image at 1/`factor` resolution (finger separation and fingertips
//      work there; the laser keeps full resolution for sub-pixel centroids).
//   3. FindValleys: concavities of the traced hand contour (cv::findContours +
//      cv::convexityDefects) that open toward the fingertips (image up).
//   4. CarveSeams: per gap between two digits, a vertical seam by dynamic programming along a
//      1-D Sobel response (seam carving, Avidan and Shamir 2007) through the matched valley or,
//      where no valley was found, through the gap the calibration predicts.
//   5. DetectLaserPoints: binarise, connected components over row runs, components split at
//      the seams, filtered by size and shape, the pixels' rays intersected with the laser plane
//      and averaged per fan angle (the model's measure; LaserOptions::fan_binned).
//   6. DetectFingertips: one candidate per finger, its end (followed up the hand mask from its
//      laser line, else its seam region's top), checked by the thesis' template: depth from
//      inverse-square fall-off with the radial correction D = sqrt(k / I) / cos(atan(r / f)),
//      normals from that depth map, matched (squared distance) against a synthetic fingertip,
//      the normals the same steps give for a Lambertian sphere of the apparent fingertip size.
//      The thesis' whole-image template search remains as an option.
// Rectification (7.4) is done on the features: the laser centroids and fingertip peaks are
// undistorted with the calibrated intrinsics (identical to rectifying the image for point
// features, and 1000x cheaper than remapping two full frames).
//
// Image coordinates: pixel (0, 0) is the centre of the top-left pixel; digits are indexed in
// hand.h order (thumb .. pinky); "regions" are the columns between seams, left to right.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/digits/kinematics.h"
#include "ff/sim/hand.h"

namespace ff::digits {

constexpr int kNumDigits = sim::kNumFingers;
constexpr int kNumSeams = kNumDigits - 1;

/// 1. laser_out = max(laser - ambient, 0), led_out = max(led - ambient, 0). Sizes must match.
void SubtractAmbient(const Image<uint8_t>& ambient, const Image<uint8_t>& laser, const Image<uint8_t>& led,
                     Image<uint8_t>& laser_out, Image<uint8_t>& led_out);

/// 2. Box-average by `factor` (1 .. 16) in x and y (width and height divisible by factor).
void DownsampleLed(const Image<uint8_t>& led, int factor, Image<float>& out);

/// 1 + 2 in one pass over each block of `factor` rows (the pipeline's form: the LED rows are
/// summed while still in cache). Identical to SubtractAmbient, then DownsampleLed of led_out.
void SubtractAmbientDownsample(const Image<uint8_t>& ambient, const Image<uint8_t>& laser, const Image<uint8_t>& led,
                               int factor, Image<uint8_t>& laser_out, Image<uint8_t>& led_out,
                               Image<float>& led_small);

struct SegmentationOptions {
  int factor = 4;                    // LED image downsampling for separation and fingertips
  float hand_threshold_dn = 5.0f;    // LED brightness above ambient that counts as hand, DN
  double min_valley_depth_px = 2.0;  // concavity depth of a valley, downsampled pixels
  double valley_match_px = 14.0;     // a valley serves a predicted gap within this, downsampled px
  int seam_window_px = 12;           // seams stay within this of their start column, downsampled px
  float seam_bend_cost = 0.6f;       // DP cost of a diagonal step (relative to the mean edge)
  void Check() const;
};

/// A valley: the deepest point of a contour concavity, downsampled pixels.
struct Valley {
  Eigen::Vector2i point;
  double depth_px = 0;
};

/// 3. The hand mask (led_small > threshold) and its valleys.
std::vector<Valley> FindValleys(const Image<float>& led_small, const SegmentationOptions& options,
                                Image<uint8_t>& mask);

/// The gaps between adjacent digit regions the calibration predicts for an open hand: per gap,
/// a line x = x0 + slope * (y - y0) in downsampled pixels, left to right, and the digit of each
/// region (left to right).
struct SeamPrior {
  std::array<Eigen::Vector3d, kNumSeams> line;  // (x0, y0, slope)
  std::array<int, kNumDigits> region_digit{};   // region index -> digit (hand.h order)
};
SeamPrior PredictSeams(const std::array<FingerModel, kNumDigits>& models, const Intrinsics& intrinsics,
                       int factor);

/// Seams: x (downsampled, fractional) of each of the 4 seams at each downsampled row.
struct Seams {
  int rows = 0;
  std::vector<float> x;  // [seam * rows + row]
  std::array<bool, kNumSeams> from_valley{};
  float at(int seam, int row) const { return x[static_cast<std::size_t>(seam) * rows + row]; }
  /// Region (0 .. 4, left to right) of a downsampled column x at row.
  int Region(float x_small, int row) const {
    int r = 0;
    for (int s = 0; s < kNumSeams; ++s) r += x_small > at(s, row);
    return r;
  }
};

/// Scratch buffers for CarveSeams (reused per frame: no allocation after the first).
struct SeamScratch {
  Image<float> sobel;            // |horizontal Sobel| of the downsampled LED image
  std::vector<float> cost, acc;  // per row and window column; acc padded by inf on both sides
  std::vector<int8_t> from;      // the DP's step per row and window column
  std::vector<int> center;       // window centre column per row
  struct Pair {
    double dist;
    int seam, valley;
  };
  std::vector<Pair> pairs;  // valley / predicted gap candidates
  std::vector<char> used;
};

/// 4. Seam carving through each gap (see the header comment).
void CarveSeams(const Image<float>& led_small, const std::vector<Valley>& valleys, const SeamPrior& prior,
                const SegmentationOptions& options, SeamScratch& scratch, Seams& seams);

struct LaserOptions {
  int threshold_dn = 40;        // binarisation of the ambient-free laser image, DN
  int min_pixels = 6;           // smallest laser blob on a digit
  int max_pixels = 4000;        // larger blobs are not a laser line on a finger
  int max_height_px = 60;       // a blob on a finger is an elongated ellipse, not tall
  int max_height_thumb_px = 160;  // the thumb's line runs diagonally down the image: taller
  double max_range_m = 0.30;    // triangulated points farther than this are rejected
  // A laser pixel belongs to the digit whose principal plane (or, thumb, laser locus) is nearest
  // to its 3D point on the laser plane, if within this, metres.
  double max_digit_distance_m = 0.012;
  // The 3D point of a digit's line: the mean of its pixels' 3D points binned by fan angle (bins
  // of fan_bin_rad, each bin's points brightness-weighted, the bins weighted 1 / distance as the
  // fan's irradiance), the same measure as the model's laser centroid (kinematics.h
  // ModelLaserPoint samples the fan uniformly in angle). false: the ray through the pixels'
  // brightness-weighted image centroid (pixels crowd where the line is far or oblique, so that
  // point is biased toward them: 1-2 mm on the thumb, up to 3 mm on a curled finger).
  bool fan_binned = true;
  double fan_bin_rad = 0.4 * M_PI / 180.0;
  void Check() const;
};

/// A triangulated laser point of one digit.
struct LaserPoint {
  bool valid = false;
  Eigen::Vector2d centroid_px = Eigen::Vector2d::Zero();  // distorted image, full resolution
  Eigen::Vector3d point_cam = Eigen::Vector3d::Zero();    // on the laser plane, camera frame
  int pixels = 0;
};

/// Scratch buffers for DetectLaserPoints (reused per frame: no allocation after the first).
struct LaserScratch {
  struct Run {
    int y, x0, x1, label;
  };
  std::vector<Run> runs;
  std::vector<int> parent;
  struct Blob {
    double sw = 0, sx = 0, sy = 0;
    int count = 0, y_min = 0, y_max = 0, x_min = 0, x_max = 0;
    int digit = -1;  // the digit this (component, region) part was given, -1: none
  };
  std::vector<Blob> blobs;  // [label * kNumDigits + region or digit]
  std::vector<int> touched;  // blobs in use this frame
  struct Pixel {
    int key;            // its blob
    float w;            // brightness weight
    int fan_bin;        // PixelGeometry::fan_bin
    Eigen::Vector3f p;  // on the laser plane
  };
  std::vector<Pixel> pixels;              // this frame's laser pixels (fan_binned)
  std::vector<Eigen::Vector4d> fan_bins;  // [digit * bins + bin]: sum of w p, sum of w
  std::vector<double> fan_bin_width;      // angular width per bin, radians
  double fan_bin_ds = 0;
  std::vector<int> touched_bins;
  // Per pixel, what depends only on the calibration (built on the first frame and whenever the
  // intrinsics, laser plane, fan apex, models or options change; `geometry_key` holds them).
  struct PixelGeometry {
    Eigen::Vector3f p = Eigen::Vector3f::Zero();  // its ray met with the laser plane
    int fan_bin = -1;     // fan-angle bin of p (fan_binned; -1: none, behind the apex)
    int8_t digit = 0;     // with models: the digit of p (nearest principal plane, else thumb)
    bool on_plane = false;  // the ray meets the plane (p valid)
  };
  Image<PixelGeometry> geometry;
  std::array<double, 52> geometry_key{};
  Image<Eigen::Vector2f> rays;  // undistorted normalised coordinates per pixel (built once)
  std::array<double, 11> rays_key{};  // size, intrinsics, distortion
};

/// 5. One laser point per digit (hand.h order). With `models`, merged components are split
/// where their pixels' 3D points change digit (the calibrated principal planes); without, at
/// the seams (regions mapped to digits by `prior`). The parts of one component given the same
/// digit are merged again (the thumb's long line crosses the index's and middle's planes).
void DetectLaserPoints(const Image<uint8_t>& laser, const Seams& seams, const SeamPrior& prior, int factor,
                       const Intrinsics& intrinsics, const Plane& laser_plane, const Eigen::Vector3d& laser_origin,
                       const std::array<FingerModel, kNumDigits>* models, const LaserOptions& options,
                       LaserScratch& scratch, std::array<LaserPoint, kNumDigits>& out);

struct FingertipOptions {
  double fingertip_radius_m = 0.0075;  // fingertip size of the template (scaled by depth)
  int min_radius_px = 2, max_radius_px = 7;  // template radius range, downsampled pixels
  double min_facing = 0.3;           // candidate centres roughly face the camera (n . -ray; the
                                     // LED-depth normals of a fingertip tilt steeply)
  double max_score = 0.35;           // mean squared normal difference accepted as a fingertip
  int max_candidates = 10;           // peaks kept (non-maximum suppressed), best first
  int suppression_px = 3;            // peaks closer than this (downsampled px) suppress each other
  // Region ends (default): one candidate per finger region (between the seams), the end of the
  // hand region farthest along the finger (image up: the fingers point away from the wrist), the
  // template score there as the check. false: the thesis' template search over the whole hand
  // (slower; on these renders it finds true fingertips in 1-6 % of frames, docs/digits.md).
  bool region_ends = true;
  int min_end_width_px = 2;          // a region's end row needs this many hand pixels (noise)
  int follow_half_width_px = 4;      // following a finger up: hand pixels within this of its
                                     // last row's centre continue it, downsampled px
  double check_max_score = 2.5;      // region end rejected when its template score is above this
                                     // (loose: on these renders true ends score 0.25-1.6, the
                                     // thumb crossing a region's top 1.5-1.9)
  // Following a finger up stops where the run of bright pixels through it widens abruptly:
  // another digit joins it there (the thumb in front of a pinching index's tip). The run counts
  // the pixels of the row, contiguous with the followed centre, brighter than occlusion_run_rel x
  // the mean brightness at the centres followed so far (the hand mask alone joins the two across
  // the dim crease between them well below the hidden end). A row whose run is wider than
  // occlusion_width_ratio x the mean run of the rows followed so far, and at least
  // occlusion_min_extra_px wider, ends the finger; its end is then hidden above that row
  // (Fingertip::occluded: IK takes it as a bound, not as the end). 0 = never.
  double occlusion_width_ratio = 1.8;
  int occlusion_min_extra_px = 4;
  double occlusion_run_rel = 0.5;
  void Check() const;
};

/// A detected fingertip peak. Region ends belong to their region's digit; template peaks to
/// none (IK decides: kinematics.h SolveIk).
struct Fingertip {
  bool valid = false;
  int region_digit = -1;  // the digit of the seam region it lies in
  bool region_end = false;  // found as a region end (tied to region_digit)
  // A region end where the finger disappears behind another digit (the walk up the mask ran
  // into it, FingertipOptions::occlusion_width_ratio): the finger's true end lies higher in the
  // image, hidden; peak_px is the last row of the finger alone (its lowest possible end) and
  // hidden_top_px the top of the digit in front (followed on up the hand mask): the end lies in
  // between.
  bool occluded = false;
  Eigen::Vector2d hidden_top_px = Eigen::Vector2d::Zero();
  // Distorted image, full resolution: the template peak, or for a region end the upper edge of
  // the fingertip's silhouette (the end point, not the centre).
  Eigen::Vector2d peak_px = Eigen::Vector2d::Zero();
  double depth_m = 0;                                 // coarse LED depth at the peak
  double score = 0;
};

/// Scratch for DetectFingertips.
struct FingertipScratch {
  Image<float> depth;               // D(u), metres (0 outside the hand)
  Image<Eigen::Vector3f> normal;    // camera frame, facing the camera
  Image<Eigen::Vector3f> rays;      // unit rays of the downsampled pinhole grid
  int rays_for_width = 0;
  Image<float> score;               // template score per pixel (inf: not a candidate)
  // Fingertip templates per apparent radius (0.25 px buckets): the normals the detector itself
  // computes for a sphere (LED depth of a Lambertian sphere, then normals), zero = undefined.
  std::vector<std::vector<Eigen::Vector3f>> templates;
  double templates_f = 0;
};

/// The run of pixels brighter than `threshold` in row y through column x (or, when x is not,
/// through the nearest such pixel within `half_width`): its width in pixels, 0 when none.
int BrightRunWidth(const Image<float>& image, int x, int y, float threshold, int half_width);

/// 6. Fingertips from the downsampled LED image: region ends (one per finger region whose end
/// passes the template check), or with options.region_ends = false template peaks (best first,
/// at most options.max_candidates).
/// With `laser` (may be null), a finger whose laser line was found is followed from its laser
/// centroid up the hand mask to its end (robust where the seams drift above the fingertips);
/// the others use their seam region's top.
void DetectFingertips(const Image<float>& led_small, const Image<uint8_t>& mask, const Seams& seams,
                      const SeamPrior& prior, const std::array<LaserPoint, kNumDigits>* laser, int factor, const Intrinsics& intrinsics, double led_k_dn_m2,
                      const FingertipOptions& options, FingertipScratch& scratch, std::vector<Fingertip>& out);

/// Undistorts a full-resolution distorted pixel into the pinhole image of the same intrinsics.
Eigen::Vector2d UndistortPixel(const Intrinsics& intrinsics, const Eigen::Vector2d& px);

}  // namespace ff::digits
