#include "ff/digits/kinematics.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Dense>

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff::digits {
namespace {

constexpr double kDeg = M_PI / 180.0;
const float kNaN = std::numeric_limits<float>::quiet_NaN();

// A digit's body as tapered capsules (segment a-b, radius ra-rb), camera frame.
struct Segment {
  Eigen::Vector3d a, b;
  double ra = 0, rb = 0;
};

struct DigitGeometry {
  std::vector<Segment> segments;
  Eigen::Vector3d pivot, tip_center;
  std::vector<Eigen::Vector3d> joints;  // the chain's joint centres (camera frame) and radii
  std::vector<double> radii;
};

// Of the spheres (centre, radius), the one whose image reaches highest (smallest v of its top
// edge, pinhole fx, fy, cy): the end of the digit's silhouette seen from the wrist.
template <typename It>
Eigen::Vector4d HighestSphere(It begin, It end, double fy, double cy) {
  Eigen::Vector4d best(0, 0, 0, 0);
  double best_v = std::numeric_limits<double>::infinity();
  for (It it = begin; it != end; ++it) {
    const Eigen::Vector4d& s = *it;
    if (s.z() <= 1e-3) continue;
    const double v = fy * (s.y() - s.w()) / s.z() + cy;
    if (v < best_v) {
      best_v = v;
      best = s;
    }
  }
  return best;
}

DigitGeometry Geometry(const DigitsCalibration& cal, int finger, const std::array<double, 4>& angles) {
  sim::HandPose pose;
  pose.angles[finger] = angles;
  const sim::HandJoints joints = sim::ForwardKinematics(cal.shape, pose);
  const Rigid3d cam_from_hand = cal.hand_from_camera.inverse();
  const std::vector<int> chain = sim::FingerChain(finger);
  const int n = static_cast<int>(chain.size());
  std::vector<Eigen::Vector3d> p(n);
  std::vector<double> r(n);
  for (int i = 0; i < n; ++i) {
    p[i] = cam_from_hand * joints.position(chain[i]);
    r[i] = joints.radius_m[chain[i]];
  }
  DigitGeometry g;
  g.joints = p;
  g.radii = r;
  g.pivot = finger == sim::kThumb ? p[0] : p[1];
  g.tip_center = p[n - 1] - (p[n - 1] - p[n - 2]).normalized() * r[n - 1];
  for (int i = 0; i + 1 < n; ++i) {
    Segment s{p[i], p[i + 1], r[i], r[i + 1]};
    if (i == 0 && finger != sim::kThumb) s.rb = 0.9 * r[0];  // the palm's metacarpal capsule
    if (i + 2 == n) s.b = g.tip_center;
    g.segments.push_back(s);
  }
  return g;
}

// Distance from q to the digit's surface (approximate SDF of the tapered capsules).
double SurfaceDistance(const DigitGeometry& g, const Eigen::Vector3d& q) {
  double best = std::numeric_limits<double>::infinity();
  for (const Segment& s : g.segments) {
    const Eigen::Vector3d ab = s.b - s.a;
    const double t = std::clamp((q - s.a).dot(ab) / std::max(ab.squaredNorm(), 1e-12), 0.0, 1.0);
    const double d = (q - (s.a + t * ab)).norm() - ((1 - t) * s.ra + t * s.rb);
    best = std::min(best, d);
  }
  return best;
}

// First hit of the ray o + t dir (unit) with the digit, by sphere tracing; false on a miss.
bool TraceRay(const DigitGeometry& g, const Eigen::Vector3d& o, const Eigen::Vector3d& dir, double t_max,
              double& t_hit) {
  double t = 0;
  for (int it = 0; it < 200 && t < t_max; ++it) {
    const double d = SurfaceDistance(g, o + t * dir);
    if (d < 5e-5) {
      t_hit = t;
      return true;
    }
    t += std::max(d, 2e-5);
  }
  return false;
}

template <typename V>
V Lerp(const V& a, const V& b, double t) {
  return a + (b - a) * static_cast<float>(t);
}

}  // namespace

void DigitsCalibration::Check() const {
  intrinsics.Check();
  FF_CHECK(std::abs(laser_plane.normal.norm() - 1) < 1e-6 && std::isfinite(laser_plane.d),
           "digits calibration: the laser plane normal must be a unit vector");
  FF_CHECK(laser_origin_cam.allFinite(), "digits calibration: laser origin not finite");
  FF_CHECK(std::abs(laser_plane.SignedDistance(laser_origin_cam)) < 0.01,
           "digits calibration: the laser origin lies ",
           laser_plane.SignedDistance(laser_origin_cam) * 1000, " mm off the calibrated laser plane");
  FF_CHECK(led_k_dn_m2 > 0, "digits calibration: led_k_dn_m2 must be > 0");
  shape.Check();
}

void FingerModelOptions::Check() const {
  FF_CHECK(grid_step_rad > 0 && grid_step_rad <= 10 * kDeg, "finger model: grid_step_rad must be in (0, 10] deg");
  FF_CHECK(fk_step_rad > 0 && fk_step_rad <= 5 * kDeg, "finger model: fk_step_rad must be in (0, 5] deg");
  FF_CHECK(laser_ray_step_rad > 0 && laser_ray_step_rad <= 2 * kDeg,
           "finger model: laser_ray_step_rad must be in (0, 2] deg");
  FF_CHECK(dip_ratio_count >= 0 && dip_ratio_count <= 16, "finger model: dip_ratio_count must be in [0, 16]");
  FF_CHECK(dip_ratio_count < 2 || (dip_ratio_step > 0 && std::isfinite(dip_ratio_step)),
           "finger model: dip_ratio_step must be > 0");
  FF_CHECK(std::isfinite(dip_ratio_min) && dip_ratio_min >= 0, "finger model: dip_ratio_min must be >= 0");
}

void IkOptions::Check() const {
  FF_CHECK(lambda_led >= 0 && lambda_las >= 0 && lambda_led + lambda_las > 0,
           "ik: lambda_led and lambda_las must be >= 0 and not both 0");
  FF_CHECK(sigma_led_px > 0 && sigma_las_m > 0, "ik: sigma_led_px and sigma_las_m must be > 0");
  FF_CHECK(led_depth_tolerance > 0, "ik: led_depth_tolerance must be > 0");
  FF_CHECK(led_outlier_px > 0 && las_outlier_m > 0 && miss_penalty >= 0 && lambda_coupling >= 0, "ik: bad robust-cost settings");
  FF_CHECK(coarse_step_rad > 0 && refine_min_step_rad > 0 && refine_min_step_rad < coarse_step_rad,
           "ik: need 0 < refine_min_step_rad < coarse_step_rad");
  FF_CHECK(max_abd_rad >= 0 && max_abd_rad < M_PI / 2, "ik: max_abd_rad must be in [0, 90) deg");
  FF_CHECK(lambda_dip_prior >= 0 && std::isfinite(lambda_dip_prior), "ik: lambda_dip_prior must be >= 0");
  FF_CHECK(end_depth_min > 0 && end_depth_max > end_depth_min, "ik: need 0 < end_depth_min < end_depth_max");
  FF_CHECK(lambda_curl >= 0 && std::isfinite(lambda_curl), "ik: lambda_curl must be >= 0");
  FF_CHECK(hidden_sigma_frac > 0 && std::isfinite(hidden_sigma_frac), "ik: hidden_sigma_frac must be > 0");
  FF_CHECK(dip_free_min_pip_rad >= 0, "ik: dip_free_min_pip_rad must be >= 0");
}

std::array<double, 4> DigitAngles(int finger, double a, double b, double abd) {
  if (finger == sim::kThumb) return {a, b, a, a};
  return {a, abd, b, kDipPerPip * b};
}

bool ModelLaserPoint(const DigitsCalibration& cal, int finger, const std::array<double, 4>& angles,
                     double ray_step_rad, Eigen::Vector3d& centroid) {
  const DigitGeometry g = Geometry(cal, finger, angles);
  const Eigen::Vector3d o = cal.laser_origin_cam;
  const Eigen::Vector3d n = cal.laser_plane.normal;
  // In-plane basis: u toward the digit's pivot, v across.
  Eigen::Vector3d to_pivot = g.pivot - o;
  to_pivot -= n.dot(to_pivot) * n;
  if (to_pivot.norm() < 1e-6) return false;
  const Eigen::Vector3d u = to_pivot.normalized(), v = n.cross(u);
  // Fan angles spanned by the digit's joints (plus its radius).
  double phi_min = std::numeric_limits<double>::infinity(), phi_max = -phi_min;
  for (const Segment& s : g.segments) {
    for (const Eigen::Vector3d& q : {s.a, s.b}) {
      const Eigen::Vector3d w = q - o;
      const double phi = std::atan2(w.dot(v), w.dot(u));
      const double dist = std::max(std::hypot(w.dot(u), w.dot(v)), 1e-3);
      const double half = std::atan(0.012 / dist);
      phi_min = std::min(phi_min, phi - half);
      phi_max = std::max(phi_max, phi + half);
    }
  }
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double weight = 0;
  for (double phi = phi_min; phi <= phi_max; phi += ray_step_rad) {
    const Eigen::Vector3d dir = std::cos(phi) * u + std::sin(phi) * v;
    double t = 0;
    if (!TraceRay(g, o, dir, 0.35, t)) continue;
    // Irradiance ~ 1 / distance (a fan); the image centroid weighs pixels alike otherwise.
    const double wgt = 1.0 / std::max(t, 1e-3);
    sum += wgt * (o + t * dir);
    weight += wgt;
  }
  if (weight <= 0) return false;
  centroid = sum / weight;
  return true;
}

bool FingerModel::LaserAt(double a, double b, Eigen::Vector3f& p) const {
  const double fa = std::clamp((a - a0) / da, 0.0, na - 1.0), fb = std::clamp((b - b0) / db, 0.0, nb - 1.0);
  const int ia = std::min(static_cast<int>(fa), na - 2), ib = std::min(static_cast<int>(fb), nb - 2);
  const double ta = fa - ia, tb = fb - ib;
  const Eigen::Vector3f& p00 = laser[ia * nb + ib];
  const Eigen::Vector3f& p01 = laser[ia * nb + ib + 1];
  const Eigen::Vector3f& p10 = laser[(ia + 1) * nb + ib];
  const Eigen::Vector3f& p11 = laser[(ia + 1) * nb + ib + 1];
  if (p00.allFinite() && p01.allFinite() && p10.allFinite() && p11.allFinite()) {
    p = Lerp(Lerp(p00, p01, tb), Lerp(p10, p11, tb), ta);
    return true;
  }
  // At a hit / miss boundary: the nearest node decides.
  const Eigen::Vector3f& q = laser[(ia + (ta > 0.5)) * nb + ib + (tb > 0.5)];
  if (!q.allFinite()) return false;
  p = q;
  return true;
}

bool FingerModel::LaserAtDip(double a, double b, double dip, Eigen::Vector3f& p) const {
  if (laser_dip.empty() || b < 1e-3) return LaserAt(a, b, p);
  const double fr = nr < 2 ? 0.0 : std::clamp((dip / b - r0) / dr, 0.0, nr - 1.0);
  const int ir = std::min(static_cast<int>(fr), std::max(nr - 2, 0));
  const double tr = fr - ir;
  const double fa = std::clamp((a - a0) / da, 0.0, na - 1.0), fb = std::clamp((b - b0) / db, 0.0, nb - 1.0);
  const int ia = std::min(static_cast<int>(fa), na - 2), ib = std::min(static_cast<int>(fb), nb - 2);
  const double ta = fa - ia, tb = fb - ib;
  // Bilinear in (a, b) on table ir (and ir + 1), linear in r; at a hit / miss boundary the nearest node.
  auto at = [&](int r, Eigen::Vector3f& q) {
    const Eigen::Vector3f* t = laser_dip.data() + static_cast<std::size_t>(r) * na * nb;
    const Eigen::Vector3f &p00 = t[ia * nb + ib], &p01 = t[ia * nb + ib + 1];
    const Eigen::Vector3f &p10 = t[(ia + 1) * nb + ib], &p11 = t[(ia + 1) * nb + ib + 1];
    if (p00.allFinite() && p01.allFinite() && p10.allFinite() && p11.allFinite()) {
      q = Lerp(Lerp(p00, p01, tb), Lerp(p10, p11, tb), ta);
      return true;
    }
    q = t[(ia + (ta > 0.5)) * nb + ib + (tb > 0.5)];
    return q.allFinite();
  };
  if (nr < 2 || tr == 0) return at(ir, p);
  Eigen::Vector3f q0, q1;
  const bool h0 = at(ir, q0), h1 = at(ir + 1, q1);
  if (h0 && h1) {
    p = Lerp(q0, q1, tr);
    return true;
  }
  if (!(tr > 0.5 ? h1 : h0)) return false;
  p = tr > 0.5 ? q1 : q0;
  return true;
}

Eigen::Vector3f FingerModel::TipAt(double a, double b) const {
  const double fa = std::clamp((a - a0) / da, 0.0, na - 1.0), fb = std::clamp((b - b0) / db, 0.0, nb - 1.0);
  const int ia = std::min(static_cast<int>(fa), na - 2), ib = std::min(static_cast<int>(fb), nb - 2);
  const double ta = fa - ia, tb = fb - ib;
  return Lerp(Lerp(tip[ia * nb + ib], tip[ia * nb + ib + 1], tb),
              Lerp(tip[(ia + 1) * nb + ib], tip[(ia + 1) * nb + ib + 1], tb), ta);
}

Eigen::Vector3d FingerModel::TipAtDip(double a, double b, double dip) const {
  const double t[3] = {a, a + b, a + b + dip};
  Eigen::Vector3d p = pivot;
  for (int k = 0; k < 3; ++k) p += len[k] * (std::cos(t[k]) * dir0 + std::sin(t[k]) * dir90);
  return p;
}

Eigen::Vector4d FingerModel::EndAt(double a, double b) const {
  const double fa = std::clamp((a - a0) / da, 0.0, na - 1.0), fb = std::clamp((b - b0) / db, 0.0, nb - 1.0);
  const int ia = std::min(static_cast<int>(fa), na - 2), ib = std::min(static_cast<int>(fb), nb - 2);
  const double ta = fa - ia, tb = fb - ib;
  return Lerp(Lerp(end[ia * nb + ib], end[ia * nb + ib + 1], tb),
              Lerp(end[(ia + 1) * nb + ib], end[(ia + 1) * nb + ib + 1], tb), ta)
      .cast<double>();
}

Eigen::Vector4d FingerModel::EndAtDip(double a, double b, double dip) const {
  const double t[3] = {a, a + b, a + b + dip};
  const double r[3] = {joint_radius[0], joint_radius[1], tip_radius};
  std::array<Eigen::Vector4d, 3> spheres;
  Eigen::Vector3d p = pivot;
  for (int k = 0; k < 3; ++k) {
    p += len[k] * (std::cos(t[k]) * dir0 + std::sin(t[k]) * dir90);
    spheres[k] = Eigen::Vector4d(p.x(), p.y(), p.z(), r[k]);
  }
  return HighestSphere(spheres.begin(), spheres.end(), end_fy, end_cy);
}

Eigen::Vector3d ApplyAbduction(const FingerModel& model, const Eigen::Vector3d& p, double abd) {
  if (abd == 0) return p;
  return model.pivot + Eigen::AngleAxisd(abd, model.abd_axis) * (p - model.pivot);
}

std::array<FingerModel, sim::kNumFingers> BuildFingerModels(const DigitsCalibration& cal,
                                                            const FingerModelOptions& options) {
  cal.Check();
  options.Check();
  const sim::JointLimits& limits = sim::DefaultJointLimits();
  std::array<FingerModel, sim::kNumFingers> models;
  for (int f = 0; f < sim::kNumFingers; ++f) {
    FingerModel& m = models[f];
    m.finger = f;
    const bool thumb = f == sim::kThumb;
    // a: MCP flexion (thumb: shared flexion within the CMC flexion range); b: PIP (thumb: CMC abd).
    m.a_min = thumb ? std::max(limits[f][0][0], limits[f][2][0]) : limits[f][0][0];
    m.a_max = thumb ? std::min(limits[f][0][1], limits[f][2][1]) : limits[f][0][1];
    m.b_min = thumb ? limits[f][1][0] : limits[f][2][0];
    m.b_max = thumb ? limits[f][1][1] : limits[f][2][1];
    m.a0 = m.a_min;
    m.b0 = m.b_min;
    m.da = m.db = options.grid_step_rad;
    m.na = static_cast<int>(std::ceil((m.a_max - m.a_min) / m.da - 1e-9)) + 1;
    m.nb = static_cast<int>(std::ceil((m.b_max - m.b_min) / m.db - 1e-9)) + 1;
    m.laser.assign(static_cast<std::size_t>(m.na) * m.nb, Eigen::Vector3f::Constant(kNaN));
    m.tip.assign(m.laser.size(), Eigen::Vector3f::Zero());
    m.end.assign(m.laser.size(), Eigen::Vector4f::Zero());
    m.end_fy = cal.intrinsics.fy;
    m.end_cy = cal.intrinsics.cy;
    m.tip_radius = sim::FingertipRadius(cal.shape, f);
    ParallelForDynamic(0, m.na * m.nb, 16, [&](int k) {
      const double a = m.a0 + (k / m.nb) * m.da, b = m.b0 + (k % m.nb) * m.db;
      const std::array<double, 4> angles = DigitAngles(f, a, b, 0);
      Eigen::Vector3d c;
      if (ModelLaserPoint(cal, f, angles, options.laser_ray_step_rad, c)) m.laser[k] = c.cast<float>();
      const DigitGeometry g = Geometry(cal, f, angles);
      m.tip[k] = g.tip_center.cast<float>();
      if (!thumb && g.joints.size() >= 5) {
        const std::size_t n = g.joints.size();
        const std::array<Eigen::Vector4d, 3> spheres = {
            Eigen::Vector4d(g.joints[n - 3].x(), g.joints[n - 3].y(), g.joints[n - 3].z(), g.radii[n - 3]),
            Eigen::Vector4d(g.joints[n - 2].x(), g.joints[n - 2].y(), g.joints[n - 2].z(), g.radii[n - 2]),
            Eigen::Vector4d(g.tip_center.x(), g.tip_center.y(), g.tip_center.z(), m.tip_radius)};
        m.end[k] = HighestSphere(spheres.begin(), spheres.end(), m.end_fy, m.end_cy).cast<float>();
      }
    });
    if (!thumb && options.dip_ratio_count > 0) {
      m.nr = options.dip_ratio_count;
      m.r0 = options.dip_ratio_min;
      m.dr = options.dip_ratio_step;
      const int nab = m.na * m.nb;
      m.laser_dip.assign(static_cast<std::size_t>(m.nr) * nab, Eigen::Vector3f::Constant(kNaN));
      const double dip_min = limits[f][3][0], dip_max = limits[f][3][1];
      ParallelForDynamic(0, m.nr * nab, 16, [&](int k) {
        const int ir = k / nab, iab = k % nab;
        const double a = m.a0 + (iab / m.nb) * m.da, b = m.b0 + (iab % m.nb) * m.db;
        std::array<double, 4> angles = DigitAngles(f, a, b, 0);
        angles[3] = std::clamp((m.r0 + ir * m.dr) * b, dip_min, dip_max);
        Eigen::Vector3d c;
        if (ModelLaserPoint(cal, f, angles, options.laser_ray_step_rad, c)) m.laser_dip[k] = c.cast<float>();
      });
    }
    const DigitGeometry rest = Geometry(cal, f, DigitAngles(f, 0, thumb ? kThumbFkAbductionRad : 0, 0));
    m.pivot = rest.pivot;
    // Abduction axis: hand z (palmar) rotated into the camera frame, signed so that +abd moves
    // the tip the way hand.h's FK does (found numerically: robust to hand.h's sign table).
    const Eigen::Vector3d z_cam = cal.hand_from_camera.rotation().inverse() * Eigen::Vector3d::UnitZ();
    if (!thumb) {
      const Eigen::Vector3d tip_abd = Geometry(cal, f, DigitAngles(f, 0, 0, 0.1)).tip_center;
      const Eigen::Vector3d rotated = m.pivot + Eigen::AngleAxisd(0.1, z_cam) * (rest.tip_center - m.pivot);
      m.abd_axis = (rotated - tip_abd).norm() < 1e-4 ? z_cam : Eigen::Vector3d(-z_cam);
    } else {
      m.abd_axis = z_cam;
    }
    m.lateral_normal = m.abd_axis.cross(rest.tip_center - m.pivot).normalized();
    if (!thumb) {
      // The planar chain (TipAtDip): bone directions at 0 and 90 deg of flexion, segment lengths.
      const DigitGeometry bent = Geometry(cal, f, DigitAngles(f, M_PI / 2, 0, 0));
      const std::size_t ns = rest.segments.size();
      FF_CHECK(ns >= 3, "digits model: finger ", f, " has ", ns, " segments, expected >= 3");
      const double total = (rest.tip_center - m.pivot).norm();
      m.dir0 = (rest.tip_center - m.pivot) / total;
      m.dir90 = (bent.tip_center - m.pivot).normalized();
      for (int k = 0; k < 3; ++k) m.len[k] = (rest.segments[ns - 3 + k].b - rest.segments[ns - 3 + k].a).norm();
      const std::size_t nj = rest.joints.size();
      FF_CHECK(nj >= 5, "digits model: finger ", f, " has ", nj, " joints, expected >= 5");
      m.joint_radius = {rest.radii[nj - 3], rest.radii[nj - 2]};
      // The chain must reproduce the sphere-traced geometry (a wrong hand.h convention would not).
      const std::array<double, 4> test = {0.5, 0, 0.7, 0.3};
      const double err = (m.TipAtDip(0.5, 0.7, 0.3) - Geometry(cal, f, test).tip_center).norm();
      FF_CHECK(err < 1e-6, "digits model: finger ", f, " planar chain off by ", err * 1000, " mm");
    }
    // FK curve (natural flex) and the cubic of Eq. 7.1.
    const double s_max = thumb ? m.a_max : m.b_max;
    std::vector<double> ds, pips;
    for (double s = 0; s <= s_max + 1e-9; s += options.fk_step_rad) {
      const double a = thumb ? s : kMcpPerPip * s, b = thumb ? kThumbFkAbductionRad : s;
      Eigen::Vector3d c;
      const bool hit = ModelLaserPoint(cal, f, DigitAngles(f, a, b, 0), options.laser_ray_step_rad, c);
      m.fk_s.push_back(s);
      m.fk_laser.push_back(hit ? c : Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
      if (hit) {
        ds.push_back((c - cal.laser_origin_cam).norm() * 100);
        pips.push_back(s / kDeg);
      }
    }
    if (ds.size() >= 4) {
      Eigen::MatrixXd A(ds.size(), 4);
      Eigen::VectorXd y(ds.size());
      for (std::size_t i = 0; i < ds.size(); ++i) {
        A(i, 0) = 1;
        A(i, 1) = ds[i];
        A(i, 2) = ds[i] * ds[i];
        A(i, 3) = ds[i] * ds[i] * ds[i];
        y(i) = pips[i];
      }
      const Eigen::Vector4d c = A.colPivHouseholderQr().solve(y);
      m.fk_cubic = {c(0), c(1), c(2), c(3)};
    }
  }
  return models;
}

DigitAngleEstimate SolveFk(const FingerModel& m, const Eigen::Vector3d* laser_obs) {
  DigitAngleEstimate e;
  const bool thumb = m.finger == sim::kThumb;
  if (thumb) e.b = kThumbFkAbductionRad;
  if (laser_obs == nullptr || !laser_obs->allFinite()) return e;  // no laser hit: extended digit
  // 1) along the curve by distance from the apex direction-free: nearest 3D sample; 2) the
  // lateral deviation from the digit's principal plane gives the abduction; 3) again with the
  // observation rotated back into the principal plane.
  double abd = 0;
  for (int pass = 0; pass < 2; ++pass) {
    const Eigen::Vector3d obs = ApplyAbduction(m, *laser_obs, -abd);
    double best = std::numeric_limits<double>::infinity();
    int best_i = -1;
    for (std::size_t i = 0; i < m.fk_s.size(); ++i) {
      if (!m.fk_laser[i].allFinite()) continue;
      const double d = (m.fk_laser[i] - obs).squaredNorm();
      if (d < best) {
        best = d;
        best_i = static_cast<int>(i);
      }
    }
    if (best_i < 0) return e;
    // Sub-sample: parabola through the neighbours' residuals.
    double s = m.fk_s[best_i];
    if (best_i > 0 && best_i + 1 < static_cast<int>(m.fk_s.size()) && m.fk_laser[best_i - 1].allFinite() &&
        m.fk_laser[best_i + 1].allFinite()) {
      const double r0 = (m.fk_laser[best_i - 1] - obs).squaredNorm(), r2 = (m.fk_laser[best_i + 1] - obs).squaredNorm();
      const double den = r0 - 2 * best + r2;
      if (den > 0) s += 0.5 * (r0 - r2) / den * (m.fk_s[best_i + 1] - m.fk_s[best_i]);
    }
    e.a = thumb ? s : kMcpPerPip * s;
    e.b = thumb ? kThumbFkAbductionRad : s;
    e.valid = true;
    if (thumb) break;
    // Abduction: angle about the axis between the model point and the observation.
    const Eigen::Vector3d model_p = m.fk_laser[best_i] - m.pivot, obs_p = *laser_obs - m.pivot;
    const Eigen::Vector3d ax = m.abd_axis;
    const Eigen::Vector3d mp = model_p - ax.dot(model_p) * ax, op = obs_p - ax.dot(obs_p) * ax;
    if (mp.norm() < 1e-4 || op.norm() < 1e-4) break;
    abd = std::atan2(ax.dot(mp.cross(op)), mp.dot(op));
    abd = std::clamp(abd, -25 * kDeg, 25 * kDeg);
  }
  e.abd = abd;
  return e;
}

double DigitDistance(const FingerModel& m, const Eigen::Vector3d& p) {
  if (m.finger != sim::kThumb) return std::abs(m.lateral_normal.dot(p - m.pivot));
  double best = std::numeric_limits<double>::infinity();
  const Eigen::Vector3f q = p.cast<float>();
  for (const Eigen::Vector3f& l : m.laser)
    if (l.allFinite()) best = std::min(best, static_cast<double>((l - q).squaredNorm()));
  return std::sqrt(best);
}

double DigitFitCost(const FingerModel& m, const Eigen::Vector3d& p) {
  if (m.finger == sim::kThumb) return DigitDistance(m, p);
  const Eigen::Vector3d n = m.lateral_normal;
  const double lateral = std::abs(n.dot(p - m.pivot));
  double best = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3f& l : m.laser) {
    if (!l.allFinite()) continue;
    Eigen::Vector3d d = p - l.cast<double>();
    d -= n.dot(d) * n;
    best = std::min(best, d.squaredNorm());
  }
  return lateral + std::sqrt(best);
}

namespace {

// The abduction rotation about the model's axis.
Eigen::Matrix3d AbductionRotation(const FingerModel& m, double abd) {
  return abd == 0 ? Eigen::Matrix3d::Identity() : Eigen::AngleAxisd(abd, m.abd_axis).toRotationMatrix();
}

// AbductionRotation of the last abduction asked for (the searches change one coordinate at a
// time, the coarse grid none: most evaluations reuse it).
class AbductionCache {
 public:
  explicit AbductionCache(const FingerModel& m) : m_(m) {}
  const Eigen::Matrix3d& operator()(double abd) {
    if (!(abd == abd_)) {
      abd_ = abd;
      R_ = AbductionRotation(m_, abd);
    }
    return R_;
  }

 private:
  const FingerModel& m_;
  double abd_ = std::numeric_limits<double>::quiet_NaN();
  Eigen::Matrix3d R_ = Eigen::Matrix3d::Identity();
};

// IkEnergy with the abduction rotation R = AbductionRotation(m, abd) given.
double IkEnergyRotated(const FingerModel& m, const Intrinsics& K, const Eigen::Vector3d* laser_obs,
                       const std::vector<Eigen::Vector3d>& tips, double a, double b, double abd,
                       const Eigen::Matrix3d& R, const IkOptions& o, double dip, const Eigen::Vector3d* hidden_end) {
  double e = 0;
  const bool free_dip = dip >= 0 && m.finger != sim::kThumb;
  // The abduction rotation applies to the fingertip, the end sphere and the laser point.
  auto rotate = [&](const Eigen::Vector3d& p) -> Eigen::Vector3d {
    return abd == 0 ? p : Eigen::Vector3d(m.pivot + R * (p - m.pivot));
  };
  {
    // Eq. 7.2: reprojection of the fingertip onto the nearest fingertip peak, truncated (the
    // peak may be another digit's, or this digit's tip may be hidden).
    const Eigen::Vector3d tip = rotate(free_dip ? m.TipAtDip(a, b, dip) : m.TipAt(a, b).cast<double>());
    double r2 = o.led_outlier_px * o.led_outlier_px;
    // Region ends are compared with the top of the silhouette's end sphere in the image (the
    // fingertip, or the PIP knuckle of a curled finger; thumb: its fingertip).
    Eigen::Vector2d top = Eigen::Vector2d::Zero();
    double end_dist = 0;  // 0: no region end among the candidates (or behind the camera)
    const bool any_end =
        hidden_end != nullptr || std::any_of(tips.begin(), tips.end(), [](const Eigen::Vector3d& t) { return t.z() < 0; });
    if (any_end) {
      Eigen::Vector4d sphere;
      if (o.end_at_knuckle && m.finger != sim::kThumb && !m.end.empty()) {
        sphere = free_dip ? m.EndAtDip(a, b, dip) : m.EndAt(a, b);
      } else {
        const Eigen::Vector3d c = free_dip ? m.TipAtDip(a, b, dip) : m.TipAt(a, b).cast<double>();
        sphere = Eigen::Vector4d(c.x(), c.y(), c.z(), m.tip_radius);
      }
      const Eigen::Vector3d c = rotate(sphere.head<3>());
      if (c.z() > 1e-3) {
        top = Eigen::Vector2d(K.fx * c.x() / c.z() + K.cx, K.fy * (c.y() - sphere.w()) / c.z() + K.cy);
        end_dist = c.norm();
      }
    }
    if (hidden_end != nullptr) {
      // The end hidden behind another digit, somewhere between where the digit vanishes and
      // the top of the one in front.
      const double mid = 0.5 * (hidden_end->y() + hidden_end->z());
      const double sigma = std::max(o.sigma_led_px, o.hidden_sigma_frac * std::abs(hidden_end->y() - hidden_end->z()));
      const double cap = (o.led_outlier_px * o.led_outlier_px) / (o.sigma_led_px * o.sigma_led_px);
      const double d = end_dist > 0 ? (top.y() - mid) / sigma : std::numeric_limits<double>::infinity();
      e += o.lambda_led * std::min(d * d, cap);
    }
    if (tip.z() > 1e-3) {
      const Eigen::Vector2d px(K.fx * tip.x() / tip.z() + K.cx, K.fy * tip.y() / tip.z() + K.cy);
      const double dist = tip.norm();
      for (const Eigen::Vector3d& t : tips) {
        if (t.z() < 0) {
          // LED depth at a silhouette reads too far (grazing skin is dark): a one-sided band.
          const double led = -t.z();
          if (end_dist > 0 && end_dist >= o.end_depth_min * led && end_dist <= o.end_depth_max * led)
            r2 = std::min(r2, (top - t.head<2>()).squaredNorm());
        }
        else if (std::abs(t.z() - dist) <= o.led_depth_tolerance * dist)
          r2 = std::min(r2, (px - t.head<2>()).squaredNorm());
      }
    }
    e += o.lambda_led * r2 / (o.sigma_led_px * o.sigma_led_px);
  }
  // Eq. 7.3-7.4: the model's laser intersection against the observed one.
  Eigen::Vector3f model_p;
  const bool model_hit = free_dip ? m.LaserAtDip(a, b, dip, model_p) : m.LaserAt(a, b, model_p);
  const bool obs_hit = laser_obs != nullptr && laser_obs->allFinite();
  // An observed laser point is never explained by a pose that misses the laser (that costs more
  // than the worst fit); a pose that meets the laser where none was seen costs miss_penalty.
  const double cap = (o.las_outlier_m * o.las_outlier_m) / (o.sigma_las_m * o.sigma_las_m);
  if (obs_hit) {
    if (model_hit) {
      const Eigen::Vector3d p = rotate(model_p.cast<double>());
      e += o.lambda_las * std::min((p - *laser_obs).squaredNorm() / (o.sigma_las_m * o.sigma_las_m), cap);
    } else {
      e += o.lambda_las * (cap + o.miss_penalty);
    }
  } else if (model_hit) {
    e += o.lambda_las * o.miss_penalty;
  }
  // Weak prior toward natural flex (the thesis' FK coupling), per degree^2.
  if (m.finger != sim::kThumb) {
    const double dev = (a - kMcpPerPip * b) / kDeg;
    e += o.lambda_coupling * dev * dev / 100.0;
  }
  if (free_dip) {
    const double dev = (dip - kDipPerPip * b) / kDeg;
    e += o.lambda_dip_prior * dev * dev / 100.0;
    // The fingertip image point is met twice (a mildly flexed finger, or one curled back
    // nearer the camera); the prior prefers the less curled one.
    const double curl = (b + dip) / (100.0 * kDeg);
    e += o.lambda_curl * curl * curl;
  }
  return e;
}

}  // namespace

double IkEnergy(const FingerModel& m, const Intrinsics& K, const Eigen::Vector3d* laser_obs,
                const std::vector<Eigen::Vector3d>& tips, double a, double b, double abd, const IkOptions& o,
                double dip, const Eigen::Vector3d* hidden_end) {
  return IkEnergyRotated(m, K, laser_obs, tips, a, b, abd, AbductionRotation(m, abd), o, dip, hidden_end);
}

DigitAngleEstimate SolveIk(const FingerModel& m, const Intrinsics& K, const Eigen::Vector3d* laser_obs,
                           const std::vector<Eigen::Vector3d>& tips, const DigitAngleEstimate* previous,
                           const IkOptions& o, const Eigen::Vector3d* hidden_end) {
  const bool thumb = m.finger == sim::kThumb;
  DigitAngleEstimate fk = SolveFk(m, laser_obs);
  if (tips.empty() && hidden_end == nullptr && !fk.valid) {
    fk.energy = 0;
    return fk;  // nothing observed
  }
  const double abd0 = thumb ? 0.0 : fk.abd;
  AbductionCache rotation(m);
  auto energy = [&](double a, double b, double abd) {
    return IkEnergyRotated(m, K, laser_obs, tips, a, b, abd, rotation(abd), o, -1, hidden_end);
  };
  // Coarse grid (the thesis' brute force, at a coarser step) at the FK abduction.
  double best_a = 0, best_b = thumb ? kThumbFkAbductionRad : 0, best_abd = abd0;
  double best = std::numeric_limits<double>::infinity();
  for (double a = m.a_min; a <= m.a_max + 1e-9; a += o.coarse_step_rad)
    for (double b = m.b_min; b <= m.b_max + 1e-9; b += o.coarse_step_rad) {
      const double e = energy(a, b, abd0);
      if (e < best) {
        best = e;
        best_a = a;
        best_b = b;
      }
    }
  // Refinement by pattern search from the grid optimum, the FK solution and the previous frame.
  struct Start {
    double a, b, abd;
  };
  std::array<Start, 3> starts;
  int n_starts = 0;
  starts[n_starts++] = {best_a, best_b, best_abd};
  if (fk.valid) starts[n_starts++] = {fk.a, fk.b, abd0};
  if (previous != nullptr && previous->valid) starts[n_starts++] = {previous->a, previous->b, previous->abd};
  DigitAngleEstimate out;
  out.energy = std::numeric_limits<double>::infinity();
  for (int si = 0; si < n_starts; ++si) {
    const Start& s0 = starts[si];
    double a = s0.a, b = s0.b, abd = s0.abd;
    double e = energy(a, b, abd);
    double step = 0.5 * o.coarse_step_rad;
    while (step >= o.refine_min_step_rad) {
      bool moved = false;
      const double cand[6][3] = {{step, 0, 0}, {-step, 0, 0}, {0, step, 0},
                                 {0, -step, 0}, {0, 0, step}, {0, 0, -step}};
      for (int k = 0; k < (thumb ? 4 : 6); ++k) {
        const double na = std::clamp(a + cand[k][0], m.a_min, m.a_max);
        const double nb = std::clamp(b + cand[k][1], m.b_min, m.b_max);
        const double nabd = std::clamp(abd + cand[k][2], -o.max_abd_rad, o.max_abd_rad);
        const double ne = energy(na, nb, nabd);
        if (ne < e) {
          a = na;
          b = nb;
          abd = nabd;
          e = ne;
          moved = true;
        }
      }
      if (!moved) step *= 0.5;
    }
    if (e < out.energy) {
      out.a = a;
      out.b = b;
      out.abd = abd;
      out.energy = e;
    }
  }
  out.valid = true;
  // DIP free when the optimum explains a fingertip (its E_led is below the truncation).
  bool tip_matched = false;
  if (o.fit_dip && !thumb && !tips.empty()) {
    const double e_led_cap = o.lambda_led * (o.led_outlier_px * o.led_outlier_px) / (o.sigma_led_px * o.sigma_led_px);
    IkOptions no_led = o;
    no_led.lambda_led = 0;
    const double e_rest = IkEnergy(m, K, laser_obs, tips, out.a, out.b, out.abd, no_led, -1, hidden_end);
    // ... and only when that fingertip is the silhouette's end (a curled finger's end is its PIP
    // knuckle, which says nothing about DIP).
    const bool end_is_tip = m.end.empty() || !o.end_at_knuckle ||
                            (m.EndAt(out.a, out.b).head<3>() - m.TipAt(out.a, out.b).cast<double>()).norm() < 1e-3;
    const bool has_peak = std::any_of(tips.begin(), tips.end(), [](const Eigen::Vector3d& t) { return t.z() >= 0; });
    tip_matched = out.energy - e_rest < 0.999 * e_led_cap && (end_is_tip || has_peak);
  }
  // ... or when the laser meets a curled finger (its distal part: the laser model needs the DIP).
  const bool curled = o.fit_dip && !thumb && laser_obs != nullptr && laser_obs->allFinite() &&
                      out.b >= o.dip_free_min_pip_rad;
  {
    if (tip_matched || curled) {
      const sim::JointLimits& limits = sim::DefaultJointLimits();
      const double dip_min = limits[m.finger][3][0], dip_max = limits[m.finger][3][1];
      double a = out.a, b = out.b, abd = out.abd, dip = std::clamp(kDipPerPip * out.b, dip_min, dip_max);
      double e = IkEnergyRotated(m, K, laser_obs, tips, a, b, abd, rotation(abd), o, dip, hidden_end);
      double step = 0.5 * o.coarse_step_rad;
      // Pattern search over (a, b, abd, dip), with the diagonals of the valleys the fingertip
      // and the laser leave: b against dip (the tip's image point) and a against b.
      static constexpr double kDirs[12][4] = {{1, 0, 0, 0},  {-1, 0, 0, 0}, {0, 1, 0, 0},  {0, -1, 0, 0},
                                              {0, 0, 1, 0},  {0, 0, -1, 0}, {0, 0, 0, 1},  {0, 0, 0, -1},
                                              {0, 1, 0, -1}, {0, -1, 0, 1}, {1, -1, 0, 0}, {-1, 1, 0, 0}};
      while (step >= o.refine_min_step_rad) {
        bool moved = false;
        for (const auto& d : kDirs) {
          const double na = std::clamp(a + d[0] * step, m.a_min, m.a_max);
          const double nb = std::clamp(b + d[1] * step, m.b_min, m.b_max);
          const double nabd = std::clamp(abd + d[2] * step, -o.max_abd_rad, o.max_abd_rad);
          const double ndip = std::clamp(dip + d[3] * step, dip_min, dip_max);
          const double ne = IkEnergyRotated(m, K, laser_obs, tips, na, nb, nabd, rotation(nabd), o, ndip, hidden_end);
          if (ne < e) {
            a = na;
            b = nb;
            abd = nabd;
            dip = ndip;
            e = ne;
            moved = true;
          }
        }
        if (!moved) step *= 0.5;
      }
      out.a = a;
      out.b = b;
      out.abd = abd;
      out.dip = dip;
      out.dip_free = true;
      out.energy = e;
    }
  }
  return out;
}

}  // namespace ff::digits
