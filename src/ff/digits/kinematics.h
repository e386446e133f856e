// Digits kinematic models (thesis 7.5 and 7.7): per-finger model tables built from the user's
// calibrated hand (bone lengths, device mount, laser plane), the forward-kinematics model that
// maps one laser point per finger to joint angles (Kamper et al. coupling MCP = 0.54 PIP,
// DIP = 0.84 PIP; Eq. 7.1's laser-distance -> PIP curve derived by simulating the finger), and the
// inverse-kinematics model minimising E = lambda_led E_led + lambda_las E_las (Eq. 7.2-7.5).
//
// Frames: everything here is in the calibrated camera frame (x right, y down, z forward, metres)
// unless named otherwise; the hand frame is hand.h's. Angles are radians.
//
// Parametrisation per digit (2 flexion parameters a, b plus MCP abduction):
//   index..pinky: a = MCP flexion, b = PIP flexion, DIP = 0.84 b (Eq. 7.1's coupling of DIP;
//                 IK frees it where a fingertip is matched or the finger is curled);
//   thumb:        a = flexion shared by CMC flexion, MCP and IP (they move together in the named
//                 postures), b = CMC abduction.
// The FK model follows the natural-flex curve: fingers (a, b) = (0.54 s, s), thumb (s, 35 deg).
#pragma once

#include <array>
#include <vector>

#include <Eigen/Core>

#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"
#include "ff/sim/hand.h"

namespace ff::digits {

/// A plane n . p + d = 0 (|n| = 1), camera frame.
struct Plane {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  double d = 0;
  double SignedDistance(const Eigen::Vector3d& p) const { return normal.dot(p) + d; }
};

/// What the per-user calibration knows (section 7.4 "calibration", 7.8 procedure).
struct DigitsCalibration {
  Intrinsics intrinsics;              // from checkerboard views (calibration.h)
  Plane laser_plane;                  // from >= 3 target intersections (calibration.h)
  Eigen::Vector3d laser_origin_cam{0, 0.03, 0};  // fan apex: the mechanical design's baseline
  Rigid3d hand_from_camera;           // the device mount on the wrist (design value)
  sim::HandShape shape;               // the user's measured bone lengths and side
  // LED model constant k of D = sqrt(k / I): LED power x skin reflectance, DN m^2 (7.6).
  double led_k_dn_m2 = 0.6;
  void Check() const;
};

/// Natural-flex couplings (Kamper et al. 2002, thesis 7.5).
constexpr double kMcpPerPip = 0.54;
constexpr double kDipPerPip = 0.84;
constexpr double kThumbFkAbductionRad = 35.0 * M_PI / 180.0;

/// The four hand.h angles of digit `finger` for parameters (a, b) and abduction.
std::array<double, 4> DigitAngles(int finger, double a, double b, double abd);

/// One digit's model, tabulated over a grid of (a, b) at zero abduction.
struct FingerModel {
  int finger = 0;
  double a0 = 0, da = 0, b0 = 0, db = 0;  // grid origin and step, radians
  int na = 0, nb = 0;
  // Per node (index ia * nb + ib): the model's laser centroid (NaN when the laser misses the
  // digit) and the fingertip sphere centre, camera frame.
  std::vector<Eigen::Vector3f> laser;
  std::vector<Eigen::Vector3f> tip;
  // Fingers: the laser centroid with DIP free, tabulated over (DIP / PIP ratio r, a, b) at
  // zero abduction, r = r0 + ir dr (ir < nr), node (ir * na + ia) * nb + ib; empty for the thumb.
  // The named postures' curled fingers have DIP / PIP 0.6, not 0.84: on a curled finger the laser
  // meets the distal part, and the coupled table puts the point mm off (docs/digits.md).
  std::vector<Eigen::Vector3f> laser_dip;
  double r0 = 0, dr = 0;
  int nr = 0;
  // Fingers: the end of the digit's silhouette seen from the wrist camera, the joint sphere
  // (PIP, DIP or fingertip: centre xyz, radius w) whose image reaches highest. A straight
  // finger ends at its fingertip, a curled one at a knuckle (PIP; DIP when half curled): what the region end of
  // DetectFingertips finds (the walk up the hand mask ends there).
  std::vector<Eigen::Vector4f> end;
  Eigen::Vector3d pivot = Eigen::Vector3d::Zero();     // MCP joint (abduction pivot)
  Eigen::Vector3d abd_axis = Eigen::Vector3d::UnitY(); // +abduction rotates about this axis
  // FK curve samples: parameter s and the laser centroid along the natural-flex curve.
  std::vector<double> fk_s;
  std::vector<Eigen::Vector3d> fk_laser;  // NaN when missed
  // Eq. 7.1: PIP (deg) as a cubic in the laser distance from the fan apex (cm), fitted to the
  // simulated curve where the laser meets the digit; coefficients c0 + c1 d + c2 d^2 + c3 d^3.
  std::array<double, 4> fk_cubic{};
  double a_min = 0, a_max = 0, b_min = 0, b_max = 0;  // joint limits of a and b
  // The digit's principal plane at zero abduction (fingers): unit normal across the finger
  // (through `pivot`); a laser point's distance to it is its lateral deviation (7.5).
  Eigen::Vector3d lateral_normal = Eigen::Vector3d::UnitX();

  // The finger as a planar chain at zero abduction (index..pinky; unused for the thumb): the
  // fingertip sphere centre is pivot + sum_k len[k] (cos t_k dir0 + sin t_k dir90) with
  // t = a, a + b, a + b + dip (hand.h: MCP, PIP and DIP flex about one axis).
  Eigen::Vector3d dir0 = Eigen::Vector3d::Zero(), dir90 = Eigen::Vector3d::Zero();  // unit, camera frame
  std::array<double, 3> len{};  // proximal, middle, distal (to the fingertip sphere centre), metres
  double tip_radius = 0;        // fingertip sphere radius, metres
  std::array<double, 2> joint_radius{};  // PIP and DIP joint sphere radii, metres
  double end_fy = 0, end_cy = 0;  // the pinhole `end` was chosen with (calibrated fy, cy)

  /// Bilinear lookups at (a, b) (clamped to the grid). Laser returns false on a miss.
  bool LaserAt(double a, double b, Eigen::Vector3f& p) const;
  /// The laser centroid with DIP free (fingers; linear in DIP / PIP between the tables, clamped to
  /// their range; the coupled table where laser_dip is empty or b is near 0).
  bool LaserAtDip(double a, double b, double dip, Eigen::Vector3f& p) const;
  Eigen::Vector3f TipAt(double a, double b) const;
  /// The fingertip centre with DIP free (fingers), zero abduction, camera frame.
  Eigen::Vector3d TipAtDip(double a, double b, double dip) const;
  /// The silhouette's end sphere (see `end`): bilinear in the table (DIP = 0.84 b), or from the
  /// planar chain with DIP free. Zero abduction, camera frame; w = radius.
  Eigen::Vector4d EndAt(double a, double b) const;
  Eigen::Vector4d EndAtDip(double a, double b, double dip) const;
};

/// Options for building the models.
struct FingerModelOptions {
  double grid_step_rad = 2.5 * M_PI / 180.0;  // table resolution (bilinear in between)
  double fk_step_rad = 0.5 * M_PI / 180.0;    // FK curve sampling along s
  double laser_ray_step_rad = 0.4 * M_PI / 180.0;  // fan rays across a digit, radians apart
  // DIP / PIP ratios of the DIP-free laser tables (FingerModel::laser_dip): dip_ratio_count nodes
  // from dip_ratio_min, dip_ratio_step apart (0: no such tables, the coupled table serves).
  double dip_ratio_min = 0.44, dip_ratio_step = 0.2;
  int dip_ratio_count = 4;
  void Check() const;
};

/// Builds the five digit models from the calibration (per-user step of 7.4). Throws ff::Error
/// on a calibration that makes no sense (laser plane behind the camera, ...).
std::array<FingerModel, sim::kNumFingers> BuildFingerModels(const DigitsCalibration& calibration,
                                                            const FingerModelOptions& options = {});

/// Model laser centroid of one digit with the given four angles (hand.h order), camera frame;
/// false when the laser misses it. Exposed for tests and the table builder.
bool ModelLaserPoint(const DigitsCalibration& calibration, int finger, const std::array<double, 4>& angles,
                     double ray_step_rad, Eigen::Vector3d& centroid);

/// Result for one digit.
struct DigitAngleEstimate {
  double a = 0, b = 0, abd = 0;  // parameters (see above)
  bool dip_free = false;         // true: DIP was fitted (fingertip matched, or curled), else 0.84 b
  double dip = 0;                // the fitted DIP (when dip_free), radians
  bool valid = false;            // false: nothing observed, angles are the extended default
  double energy = 0;             // IK energy at the optimum (0 for FK)
};

/// Forward kinematics (7.5): from the laser point alone (nullptr or NaN = no hit: extended).
DigitAngleEstimate SolveFk(const FingerModel& model, const Eigen::Vector3d* laser_obs);

struct IkOptions {
  double lambda_led = 1.0;          // weight of E_led (Eq. 7.5)
  double lambda_las = 1.0;          // weight of E_las (Eq. 7.5)
  double sigma_led_px = 6.0;        // fingertip localisation noise, pixels (normalises E_led)
  double sigma_las_m = 0.002;       // laser centroid noise, metres (normalises E_las)
  double led_outlier_px = 15.0;     // E_led is truncated beyond this (no / another fingertip)
  double led_depth_tolerance = 0.35;  // a peak serves a model fingertip only if their distances
                                      // agree within this fraction (LED depth is coarse)
  double las_outlier_m = 0.01;      // E_las is truncated beyond this (a wrongly assigned blob)
  double miss_penalty = 9.0;        // energy when the model meets the laser but none was seen
  double lambda_coupling = 0.25;    // prior toward the natural-flex coupling (the FK model),
                                    // per (10 deg)^2 of MCP - 0.54 PIP: resolves the MCP / PIP
                                    // trade-off the laser leaves open when no fingertip is seen
  double coarse_step_rad = 7.5 * M_PI / 180.0;  // coarse grid (the thesis' brute force, coarser)
  double refine_min_step_rad = 0.1 * M_PI / 180.0;  // pattern search stops below this step
  double max_abd_rad = 25.0 * M_PI / 180.0;
  // DIP as a third unknown when the optimum matches a fingertip (E_led not truncated): the
  // fingertip pins the distal phalanx that the laser alone cannot see. A weak prior toward the
  // coupling, per (10 deg)^2 of DIP - 0.84 PIP, keeps it defined where the fit is flat.
  // A region end serves a model fingertip whose distance is within [min, max] x its LED depth
  // (rejects the curled-back solution that meets the same image point much nearer).
  double end_depth_min = 0.5, end_depth_max = 1.15;
  bool fit_dip = true;
  double lambda_dip_prior = 0.05;
  // With DIP free, the fingertip image point is met by two poses (mildly flexed, or curled back
  // nearer the camera); a prior per (100 deg)^2 of PIP + DIP prefers the less curled one.
  double lambda_curl = 1.5;
  // Region ends are matched with the model's silhouette end (FingerModel::end: the PIP knuckle
  // of a curled finger); false: always with its fingertip sphere (the knuckle end of a curled
  // finger then reads as a far less curled finger, or goes unexplained).
  bool end_at_knuckle = true;
  // An end hidden behind another digit (SolveIk's hidden_end): E_led's sigma there is this
  // fraction of the interval it lies in (at least sigma_led_px).
  double hidden_sigma_frac = 0.25;
  // DIP is also a free unknown (laser model over DIP / PIP: FingerModel::laser_dip) when the laser
  // is seen and the coupled optimum's PIP is at least this (a curled finger, whose distal part the
  // laser meets); the DIP prior (lambda_dip_prior) keeps it near the coupling where the data do
  // not say. Infinity: only when a fingertip is matched (above).
  double dip_free_min_pip_rad = 45.0 * M_PI / 180.0;
  void Check() const;
};

/// Inverse kinematics (7.7) for one digit: laser point (may be null), fingertip in undistorted
/// pixels (may be null), warm start from the previous frame (may be null).
/// `tips` are fingertip candidates (u, v in undistorted pixels, coarse LED distance in metres;
/// any digit): E_led uses the one nearest to the model's fingertip among those whose LED
/// distance agrees with the model's (the LED image does not say whose fingertip a peak is);
/// a distance < 0 marks a region end at LED distance -z: the upper edge of the finger's
/// silhouette, compared with the top of the model's end sphere in the image (FingerModel::end:
/// the fingertip of a straight finger, the PIP knuckle of a curled one); the LED depth
/// at a grazing silhouette reads 10-60 % too far, so its check is a one-sided band
/// (IkOptions::end_depth_min .. end_depth_max).
/// `hidden_end` (may be null; undistorted pixels, (u, v_vanish, v_top)): the digit's silhouette
/// ends behind another digit (Fingertip::occluded): it vanishes at row v_vanish and the digit in
/// front reaches up to v_top, so its end lies between. E_led then compares the top of the
/// model's end sphere with the middle of that interval, sigma IkOptions::hidden_sigma_frac of its
/// length (at least sigma_led_px; truncated like E_led): uniform over the interval, to second order.
DigitAngleEstimate SolveIk(const FingerModel& model, const Intrinsics& pinhole, const Eigen::Vector3d* laser_obs,
                           const std::vector<Eigen::Vector3d>& tips, const DigitAngleEstimate* previous,
                           const IkOptions& options, const Eigen::Vector3d* hidden_end = nullptr);

/// Energy of Eq. 7.5 at (a, b, abd) with DIP = 0.84 b, or (dip >= 0, fingers) with that DIP (the
/// fingertip from the planar chain, the laser point from FingerModel::LaserAtDip); exposed for tests.
double IkEnergy(const FingerModel& model, const Intrinsics& pinhole, const Eigen::Vector3d* laser_obs,
                const std::vector<Eigen::Vector3d>& tips, double a, double b, double abd, const IkOptions& options,
                double dip = -1, const Eigen::Vector3d* hidden_end = nullptr);

/// How far a 3D point (camera frame) lies from what the digit can reach with the laser: for
/// fingers the distance to the principal plane, for the thumb to the nearest tabulated laser
/// point. Used to tell which digit a laser pixel belongs to.
double DigitDistance(const FingerModel& model, const Eigen::Vector3d& p);
/// How well a laser point fits a digit: for fingers the distance to the principal plane plus
/// the in-plane distance to the tabulated laser locus; for the thumb DigitDistance.
double DigitFitCost(const FingerModel& model, const Eigen::Vector3d& p);

/// Rotates p about the model's abduction axis through its pivot by abd.
Eigen::Vector3d ApplyAbduction(const FingerModel& model, const Eigen::Vector3d& p, double abd);

}  // namespace ff::digits
