// DigitsSensor: the wrist-worn Digits sensor of thesis ch. 7 (section 7.3, Fig. 7.2, 7.5) in the
// simulator: an IR camera on the inner wrist looking along the palm, an IR laser line generator
// at a 3 cm baseline projecting a plane across the fingers, four diffuse IR LEDs around the lens,
// ambient IR, sensor noise and blur, the three-frame illumination cycle (all off, laser only,
// LEDs only), a forearm IMU, and a checkerboard target for calibration.
//
// Frames (metres, radians): the camera is rigid with the hand frame of hand.h (wrist origin, +y
// distal, +z palmar, +x radial for a right hand). Camera frame as everywhere: x right, y down,
// z forward. The default mount puts the camera on the palmar side of the wrist looking along +y
// with image x = hand +x and image "down" = toward the palm (hand -z), pitched toward the palm.
// The laser plane is given in the camera frame as n . p + d = 0 (|n| = 1).
//
// The images are 8-bit like the FireFly MV: the geometry is rendered once per cycle (the hand
// does not move within the 3 sub-frames at 90 Hz: 11 ms), then shaded three times. Deterministic:
// every noise draw is a hash of (seed, frame index, pixel, image).
#pragma once

#include <cstdint>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"
#include "ff/sim/depth_camera.h"
#include "ff/sim/raycast.h"
#include "ff/sim/scene.h"

namespace ff::sim {

struct DigitsSensorOptions {
  // --- Camera (FireFly MV: 640x480 at 90 Hz behind a wide lens).
  int width = 640, height = 480;          // pixels
  double fx = 280, fy = 280;              // focal lengths, pixels (about 97 x 81 deg field of view)
  double cx = 319.5, cy = 239.5;          // principal point, pixels
  double k1 = -0.06, k2 = 0.01;           // mild barrel distortion of the wide lens
  double frame_rate_hz = 90;              // raw rate; one 3-frame cycle gives 30 Hz
  // Camera centre in the hand frame, metres: on the inner (palmar) side of the wrist, above the
  // skin of the wrist so the palm and fingers are in view.
  Eigen::Vector3d camera_in_hand_m{0.0, -0.01, 0.06};
  // Optical axis tilted from hand +y toward the palm (hand -z), radians: centres the fingers.
  double camera_pitch_rad = 25.0 * M_PI / 180.0;
  // The device sits on the forearm: bending the wrist by this angle (flexion > 0 curls the hand
  // toward the palm side) turns the hand frame against the rigid camera + laser, radians. The
  // pipeline assumes 0 (thesis 7.9.2: a flat or over-arched hand is a limitation).
  double wrist_flexion_rad = 0;
  // --- Laser line generator (850 nm, 105 deg fan).
  double laser_baseline_m = 0.03;  // laser origin this far from the camera along hand -z
  // The laser plane contains hand x; its central ray points along hand +y tilted toward the palm
  // by this angle, radians (so it grazes the extended fingers near their tips and meets a
  // bending finger closer to the palm).
  double laser_tilt_rad = 7.5 * M_PI / 180.0;
  double laser_fan_rad = 105.0 * M_PI / 180.0;  // full fan angle
  double laser_sigma_m = 0.0005;   // Gaussian half-thickness (sigma) of the sheet, metres
  double laser_dn = 500;           // sheet centre on a facing reflectance-1 surface at 10 cm, DN
                                   // (falls as 1 / distance: the fan spreads in one direction)
  // --- LEDs (4 diffuse IR LEDs around the lens).
  double led_ring_radius_m = 0.006;  // LED distance from the optical axis, metres
  double led_dn = 100;               // all 4 LEDs on a facing reflectance-1 surface at 10 cm, DN
                                     // (inverse square: 400 DN at 5 cm saturates, 25 at 20 cm)
  double led_beam_exponent = 1.0;    // radiant intensity ~ cos^m of the angle off the LED axis
  // --- Surfaces.
  double skin_ir_reflectance = 0.6;  // the hand (it carries no material); others use theirs
  // --- Ambient IR (room light, sunlight) in the world frame.
  double ambient_dn = 6;            // diffuse room IR on a reflectance-1 surface, DN
  double sun_dn = 0;                // directional sunlight on a reflectance-1 surface, DN
  Eigen::Vector3d sun_direction_world{0.3, 0.2, -1.0};  // direction the sunlight travels
  // --- Sensor noise and blur.
  bool noise = true;
  double read_noise_dn = 1.5;   // Gaussian read noise, DN
  double shot_noise_gain = 0.05;  // shot noise variance per DN of signal
  bool blur = true;             // 3x3 binomial lens blur before quantisation
  // --- Forearm IMU (x-IMU: absolute orientation at 120 Hz).
  double imu_noise_rad = 0.5 * M_PI / 180.0;         // white orientation noise per axis
  double imu_drift_rad_per_s = 0.2 * M_PI / 180.0;   // heading drift (about world z)

  Intrinsics intrinsics() const;
  /// Camera pose in the hand frame (the mount, after wrist_flexion_rad).
  Rigid3d hand_from_camera() const;
  /// The same at zero wrist flexion (the frame the laser is specified in).
  Rigid3d hand_from_camera_straight() const;
  /// Laser origin in the camera frame, metres.
  Eigen::Vector3d laser_origin_cam() const;
  /// Laser plane in the camera frame: (n, d) with n . p + d = 0, |n| = 1.
  Eigen::Vector4d laser_plane_cam() const;
  /// Central laser ray direction in the camera frame (unit, inside the plane).
  Eigen::Vector3d laser_center_dir_cam() const;
  void Check() const;
};

/// One illumination cycle: the three 8-bit frames plus the IMU sample.
struct DigitsFrames {
  Image<uint8_t> ambient;  // all active illumination off
  Image<uint8_t> laser;    // laser only (+ ambient)
  Image<uint8_t> led;      // LEDs only (+ ambient)
  Eigen::Quaterniond imu_world_from_forearm = Eigen::Quaterniond::Identity();
  double t = 0;            // seconds
};

/// A planar checkerboard target: cols x rows squares of square_m, inner corners
/// (cols-1) x (rows-1), a white margin of one square around it. Target frame: origin at the
/// first inner corner, x along the columns, y along the rows, z into the board.
struct CheckerboardTarget {
  int cols = 9, rows = 7;
  double square_m = 0.01;
  double reflectance_white = 0.8, reflectance_black = 0.08;
  double exposure = 6;  // camera gain for target views (the board is farther than the hand), x
  void Check() const;
};

/// A scene for the hand: a dim floor far below (the tracer needs one object); add the hand
/// with SceneTracer::SetHand.
Scene DigitsBackgroundScene();

class DigitsSensor {
 public:
  explicit DigitsSensor(const DigitsSensorOptions& options);
  const DigitsSensorOptions& options() const { return options_; }
  const Intrinsics& intrinsics() const { return intrinsics_; }

  /// Renders one cycle of `tracer` (hand already set) with the hand at world_from_hand.
  /// `frame_index` and `seed` select the noise; `t` drives the IMU drift.
  void Render(const SceneTracer& tracer, const Rigid3d& world_from_hand, uint64_t seed,
              int64_t frame_index, double t, DigitsFrames& out);

  /// Renders the checkerboard at cam_from_target (nothing else in view): `ambient` dark, `led`
  /// the pattern lit by the LEDs, `laser` the laser line on the board (2x2 supersampled).
  void RenderTarget(const CheckerboardTarget& target, const Rigid3d& cam_from_target,
                    uint64_t seed, int64_t frame_index, DigitsFrames& out) const;

  /// The exact render of the last Render call (depth, normals, parts), for tests and overlays.
  const RenderedView& last_view() const { return view_; }

 private:
  void Finish(Image<float>& ambient, Image<float>& laser, Image<float>& led, uint64_t seed,
              int64_t frame_index, DigitsFrames& out) const;

  DigitsSensorOptions options_;
  Intrinsics intrinsics_;
  DepthCamera camera_;
  RenderedView view_;
  Image<float> ambient_f_, laser_f_, led_f_;
};

}  // namespace ff::sim
