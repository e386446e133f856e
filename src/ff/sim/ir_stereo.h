// IrStereoRig: the RetroDepth sensor (thesis 3.2, Fig. 3.2-3.4): two monochrome IR cameras
// side by side (global shutter, lens distortion), each with a ring of IR LEDs around its lens,
// looking at retro-reflective widgets. Also the scenes the sensor looks at: the RetroDepth table
// with its widgets (flat sheets, a keyboard sheet, a disc, a strip, a malleable pad that dents
// under a pressing fingertip), a stylus, and a checkerboard for calibration.
//
// Shading per camera (its own LED ring sits at the lens, so each camera sees its own light):
//   retro-reflective  I = retro_gain * cos(entrance)^retro_falloff / d^2 (light returns to its
//                     source; the sheet loses brightness at grazing entrance angles)
//   diffuse (skin,    I = diffuse_gain * ir_reflectance * cos(incidence) / d^2
//   pens, table)
// with d the distance in metres. The image is rendered with supersampling x supersampling rays
// per pixel (so silhouette edges carry sub-pixel information); where a pixel's rays, or the
// nearest rays of its neighbours, hit different objects or differ in radiance, the pixel is
// traced again with a finer pattern (adaptive supersampling: a real sensor integrates its
// pixel's whole area, and the 2 x 2 rays alone put an edge's coverage on quarter steps), then
// blurred by a Gaussian (optics), given Gaussian read noise (a hash of seed, frame and pixel:
// deterministic), and quantised to 8 bits with saturation.
//
// Frames: the left camera is the rig frame; the right camera sits at +baseline_m along the
// left camera's x axis (plus a small, known mounting rotation that calibration must find).
// Camera frame: x right, y down, z forward. Metres, radians.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"
#include "ff/sim/hand.h"
#include "ff/sim/raycast.h"
#include "ff/sim/scene.h"

namespace ff::sim {

struct IrStereoOptions {
  int width = 1024;  // pixels (thesis: 1024 x 512 at 60 Hz)
  int height = 512;  // pixels
  double fx = 700;   // left focal length, pixels (about 72 deg horizontal field of view)
  // Lens distortion of both cameras (Brown-Conrady): visible barrel distortion, so that
  // undistortion is needed before scanlines line up.
  Distortion distortion{-0.06, 0.02, 0.0005, -0.0003, 0.0};
  double right_fx_scale = 1.004;  // right camera's focal length relative to the left
  Eigen::Vector2d right_principal_shift{3.0, -2.0};  // right camera's cx, cy offset, pixels
  double baseline_m = 0.06;                          // distance between the lenses (thesis: 6 cm)
  // Mounting error of the right camera (rotation vector, radians): a few tenths of a degree,
  // so rectification has to correct it.
  Eigen::Vector3d right_rotation_rad{0.003, -0.004, 0.002};
  int supersampling = 2;             // rays per pixel along each axis (2 = 4 rays per pixel)
  // Adaptive supersampling at edges: a pixel whose supersampling^2 rays, or the adjacent rays of
  // its 8 neighbours, hit different objects (or nothing), or differ in radiance by more than
  // edge_threshold grey levels, takes the mean of edge_supersampling^2 rays in a multi-jittered
  // pattern instead (EdgeSamplePattern: every ray in its own one of edge_supersampling^2
  // columns and rows, so an axis-parallel edge's covered area is exact to 1 / (2 n^2)).
  // 0 = off (every pixel the mean of its supersampling^2 rays).
  int edge_supersampling = 6;
  double edge_threshold = 4;  // grey levels (before blur and noise)
  double retro_gain = 150;           // retro-reflective brightness at 1 m, head-on (grey levels)
  double retro_falloff = 2.0;        // exponent of cos(entrance angle) for retro sheeting
  double diffuse_gain = 14;          // diffuse brightness at 1 m for reflectance 1 (grey levels)
  double skin_ir_reflectance = 0.6;  // the hand's IR reflectance (the hand has no Material)
  double ambient = 2;                // ambient IR everywhere, grey levels
  double blur_sigma_px = 0.7;        // Gaussian blur of the optics, pixels (0 = none)
  double noise_sigma = 1.5;          // Gaussian read noise, grey levels (0 = none)
  uint64_t seed = 7;                 // noise seed

  void Check() const;
};

/// One rendered stereo pair: 8-bit IR images of the left and right camera (distorted, as the
/// cameras deliver them).
struct IrStereoPair {
  Image<uint8_t> left, right;
};

class IrStereoRig {
 public:
  explicit IrStereoRig(const IrStereoOptions& options = {});

  const IrStereoOptions& options() const { return options_; }
  /// True intrinsics (with distortion) of each camera.
  const Intrinsics& left_intrinsics() const { return left_; }
  const Intrinsics& right_intrinsics() const { return right_; }
  /// Pose of the right camera in the left camera frame (x_in_left = left_from_right * x_in_right).
  const Rigid3d& left_from_right() const { return left_from_right_; }

  /// Renders both cameras for `tracer` (in whatever state it was set to) with the left camera at
  /// world_from_left. `frame_index` selects the noise draws.
  void Render(const SceneTracer& tracer, const Rigid3d& world_from_left, int64_t frame_index,
              IrStereoPair& out) const;
  /// Renders one camera (0 = left, 1 = right) into `out` (resized).
  void RenderCamera(const SceneTracer& tracer, const Rigid3d& world_from_left, int camera,
                    int64_t frame_index, Image<uint8_t>& out) const;

 private:
  IrStereoOptions options_;
  Intrinsics left_, right_;
  Rigid3d left_from_right_;
  // Ray directions (camera frame, z = 1) of every subsample, per camera, row-major over the
  // supersampled grid.
  std::vector<Eigen::Vector3f> rays_[2];
  // Ray directions at the pixel corners ((width + 1) x (height + 1), corner (i, j) at pixel
  // coordinates (i - 0.5, j - 0.5)), per camera: the edge pattern's rays are interpolated
  // bilinearly between them (the distortion is smooth: by its second derivative at most
  // ~1e-4 px off at this rig's image corners; an estimate, not measured).
  std::vector<Eigen::Vector3f> corners_[2];
  // EdgeSamplePattern(edge_supersampling).
  std::vector<Eigen::Vector2f> edge_pattern_;
};

/// The multi-jittered pattern of n x n sample positions in the unit pixel square [0, 1)^2 that
/// adaptive supersampling traces at edges (Chiu, Shirley and Wang 1994, without jitter): one
/// sample per cell of the n x n grid and, at the same time, one per column and one per row of
/// the n^2 x n^2 grid, the sub-strata shuffled by a fixed hash (deterministic). n in 1..16.
std::vector<Eigen::Vector2f> EdgeSamplePattern(int n);

// ---------------------------------------------------------------------------------------------
// Scenes.

/// Object ids of the RetroDepth table scene.
enum RetroDepthIds : uint16_t {
  kTableId = 1,
  kLargeSheetId = 10,  // 40 x 30 cm flat sheet (the large widget the evaluation uses)
  kKeyboardId = 11,    // keyboard sheet: a 26 x 8 cm block, 1 cm high
  kDiscId = 12,        // 8 cm disc (a "mouse")
  kStripId = 13,       // 16 x 3 cm strip (a slider)
  kPadId = 14,         // malleable pad (dents under a pressing fingertip)
  kStylusId = 20,
  kCheckerboardId = 30,
};

struct RetroDepthSceneOptions {
  double table_height_m = 0.75;  // table top, world z (z up)
  bool large_sheet = true;       // which widgets to place
  bool keyboard = true;
  bool disc = true;
  bool strip = true;
  bool pad = true;
  // Pad dent: a pressing fingertip pushes the pad's top down by `pad_dent_depth_m` around
  // `pad_dent_center` (world x, y) with a Gaussian profile of `pad_dent_radius_m`.
  double pad_dent_depth_m = 0;  // 0 = pad at rest
  Eigen::Vector2d pad_dent_center{0.0, 0.0};
  double pad_dent_radius_m = 0.012;
  void Check() const;
};

/// The pad's rest top height above the table (metres) and its footprint centre (world x, y).
constexpr double kPadThicknessM = 0.012;
Eigen::Vector2d PadCenter();
/// Centre (world x, y) of the large sheet; its top lies 1 mm above the table.
Eigen::Vector2d LargeSheetCenter();
constexpr double kLargeSheetSizeX = 0.40, kLargeSheetSizeY = 0.30;

/// The RetroDepth table: a diffuse table top with the chosen widgets, all retro-reflective.
Scene RetroDepthTableScene(const RetroDepthSceneOptions& options = {});

/// Pose of the rig's left camera looking straight down at the table from `height_above_table_m`,
/// its x axis along world +x (so the baseline runs along world x), image up = world +y.
Rigid3d RigAboveTable(double table_height_m, double height_above_table_m,
                      const Eigen::Vector2d& center_xy = Eigen::Vector2d(0.06, 0.0));

/// Adds a stylus (a dark diffuse pen: a cylinder with a conical tip) to `scene` with its tip at
/// `tip` and its body along `direction` (away from the tip), world frame. Returns its index.
int AddStylus(Scene& scene, const Eigen::Vector3d& tip, const Eigen::Vector3d& direction,
              double length_m = 0.14, double radius_m = 0.0045);

/// A checkerboard of `cols` x `rows` squares of `square_m`: retro-reflective squares on a black
/// backing (inner corners (cols - 1) x (rows - 1)), lying in the board frame's x-y plane with its
/// first inner corner at the origin, +x along columns, +y along rows, facing -z (toward a camera
/// looking along +z). Returns the scene with the board at world_from_board.
Scene CheckerboardScene(int cols, int rows, double square_m, const Rigid3d& world_from_board);

}  // namespace ff::sim
