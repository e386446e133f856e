#include "ff/sim/digits_sensor.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <unordered_map>

#include "ff/core/error.h"
#include "ff/core/parallel.h"
#include "ff/sim/hand_surface.h"
#include "ff/sim/random.h"

namespace ff::sim {
namespace {

// The four LED positions around the lens (camera frame).
std::array<Eigen::Vector3f, 4> LedPositions(const DigitsSensorOptions& o) {
  const float r = static_cast<float>(o.led_ring_radius_m);
  return {Eigen::Vector3f(r, 0, 0), Eigen::Vector3f(-r, 0, 0), Eigen::Vector3f(0, r, 0),
          Eigen::Vector3f(0, -r, 0)};
}

// LED irradiance (DN for reflectance 1) at camera-frame point p with unit normal n (Lambert,
// inverse square, cos^m beam around the optical axis).
inline float LedShade(const std::array<Eigen::Vector3f, 4>& leds, const DigitsSensorOptions& o,
                      const Eigen::Vector3f& p, const Eigen::Vector3f& n) {
  float sum = 0;
  for (const auto& led : leds) {
    const Eigen::Vector3f l = led - p;
    const float d2 = l.squaredNorm();
    const float inv_d = 1.f / std::sqrt(d2);
    const float lambert = std::max(0.f, n.dot(l) * inv_d);
    const float beam = std::pow(std::max(0.f, -l.z() * inv_d), static_cast<float>(o.led_beam_exponent));
    sum += lambert * beam * (0.01f / d2);  // 0.01 m^2: 1 at 10 cm
  }
  return static_cast<float>(o.led_dn) * 0.25f * sum;
}

// Laser irradiance factor (DN for reflectance 1) before occlusion: Gaussian sheet profile,
// 1 / distance fall-off of a fan, Lambert toward the laser, zero outside the fan.
inline float LaserShade(const DigitsSensorOptions& o, const Eigen::Vector3f& origin,
                        const Eigen::Vector4f& plane, const Eigen::Vector3f& center_dir,
                        float cos_half_fan, const Eigen::Vector3f& p, const Eigen::Vector3f& n) {
  const float s = plane.head<3>().dot(p) + plane.w();
  const float sigma = static_cast<float>(o.laser_sigma_m);
  if (std::abs(s) > 4 * sigma) return 0.f;
  const Eigen::Vector3f v = p - origin;
  const float dist = v.norm();
  if (dist < 1e-4f) return 0.f;
  // Angle inside the fan: the in-plane component of v against the central ray.
  const Eigen::Vector3f in_plane = v - plane.head<3>().dot(v) * plane.head<3>();
  if (in_plane.normalized().dot(center_dir) < cos_half_fan) return 0.f;
  const float lambert = std::max(0.f, -n.dot(v) / dist);
  return static_cast<float>(o.laser_dn) * std::exp(-0.5f * s * s / (sigma * sigma)) * lambert *
         (0.1f / dist);
}

void Blur3(Image<float>& img, Image<float>& tmp) {
  const int w = img.width(), h = img.height();
  tmp.resize(w, h);
  ParallelFor(0, h, [&](int y) {
    const float* r = img.row(y);
    float* o = tmp.row(y);
    o[0] = (3 * r[0] + r[1]) * 0.25f;
    for (int x = 1; x < w - 1; ++x) o[x] = (r[x - 1] + 2 * r[x] + r[x + 1]) * 0.25f;
    o[w - 1] = (3 * r[w - 1] + r[w - 2]) * 0.25f;
  });
  ParallelFor(0, h, [&](int y) {
    const float* a = tmp.row(std::max(y - 1, 0));
    const float* b = tmp.row(y);
    const float* c = tmp.row(std::min(y + 1, h - 1));
    float* o = img.row(y);
    for (int x = 0; x < w; ++x) o[x] = (a[x] + 2 * b[x] + c[x]) * 0.25f;
  });
}

}  // namespace

Intrinsics DigitsSensorOptions::intrinsics() const {
  Intrinsics k(fx, fy, cx, cy, width, height);
  k.distortion.k1 = k1;
  k.distortion.k2 = k2;
  return k;
}

Rigid3d DigitsSensorOptions::hand_from_camera() const {
  // Wrist flexion rotates the hand about its x axis through the wrist joint, relative to the
  // forearm and the device on it: hand_from_device = Rx(-flexion) (fingers curl toward +z).
  const Rigid3d bend(Eigen::Quaterniond(Eigen::AngleAxisd(-wrist_flexion_rad, Eigen::Vector3d::UnitX())),
                     Eigen::Vector3d::Zero());
  return bend * hand_from_camera_straight();
}

Rigid3d DigitsSensorOptions::hand_from_camera_straight() const {
  // Unpitched: camera x = hand x, camera y (image down) = hand -z, camera z = hand y.
  Eigen::Matrix3d R;
  R.col(0) = Eigen::Vector3d::UnitX();
  R.col(1) = -Eigen::Vector3d::UnitZ();
  R.col(2) = Eigen::Vector3d::UnitY();
  // Pitch toward the palm: rotate about camera x so the optical axis dips toward hand -z.
  const Eigen::Matrix3d pitch = Eigen::AngleAxisd(-camera_pitch_rad, Eigen::Vector3d::UnitX()).toRotationMatrix();
  return Rigid3d(Eigen::Matrix3d(R * pitch), camera_in_hand_m);
}

Eigen::Vector3d DigitsSensorOptions::laser_origin_cam() const {
  const Rigid3d cam_from_hand = hand_from_camera_straight().inverse();
  return cam_from_hand * (camera_in_hand_m - laser_baseline_m * Eigen::Vector3d::UnitZ());
}

Eigen::Vector3d DigitsSensorOptions::laser_center_dir_cam() const {
  const Eigen::Vector3d d_hand(0, std::cos(laser_tilt_rad), -std::sin(laser_tilt_rad));
  return hand_from_camera_straight().rotation().inverse() * d_hand;
}

Eigen::Vector4d DigitsSensorOptions::laser_plane_cam() const {
  const Eigen::Vector3d x_cam = hand_from_camera_straight().rotation().inverse() * Eigen::Vector3d::UnitX();
  const Eigen::Vector3d n = x_cam.cross(laser_center_dir_cam()).normalized();
  const Eigen::Vector3d o = laser_origin_cam();
  return {n.x(), n.y(), n.z(), -n.dot(o)};
}

void DigitsSensorOptions::Check() const {
  FF_CHECK(width >= 32 && height >= 32, "digits sensor: image size ", width, "x", height,
           " too small (>= 32x32)");
  FF_CHECK(fx > 0 && fy > 0 && std::isfinite(fx) && std::isfinite(fy),
           "digits sensor: focal lengths must be > 0, got ", fx, ", ", fy);
  FF_CHECK(std::isfinite(cx) && std::isfinite(cy) && std::isfinite(k1) && std::isfinite(k2),
           "digits sensor: principal point / distortion not finite");
  FF_CHECK(frame_rate_hz > 0, "digits sensor: frame_rate_hz must be > 0, got ", frame_rate_hz);
  FF_CHECK(camera_in_hand_m.allFinite(), "digits sensor: camera_in_hand_m not finite");
  FF_CHECK(std::abs(camera_pitch_rad) < M_PI / 2, "digits sensor: camera_pitch_rad must be in (-90, 90) deg");
  FF_CHECK(laser_baseline_m > 0 && laser_baseline_m < 0.2, "digits sensor: laser_baseline_m must be in (0, 0.2) m, got ",
           laser_baseline_m);
  FF_CHECK(std::abs(wrist_flexion_rad) < M_PI / 2, "digits sensor: wrist_flexion_rad must be in (-90, 90) deg");
  FF_CHECK(std::abs(laser_tilt_rad) < M_PI / 2, "digits sensor: laser_tilt_rad must be in (-90, 90) deg");
  FF_CHECK(laser_fan_rad > 0 && laser_fan_rad < M_PI, "digits sensor: laser_fan_rad must be in (0, 180) deg");
  FF_CHECK(laser_sigma_m > 0, "digits sensor: laser_sigma_m must be > 0, got ", laser_sigma_m);
  FF_CHECK(laser_dn >= 0 && led_dn >= 0 && ambient_dn >= 0 && sun_dn >= 0,
           "digits sensor: laser_dn, led_dn, ambient_dn and sun_dn must be >= 0");
  FF_CHECK(led_ring_radius_m >= 0 && led_beam_exponent >= 0,
           "digits sensor: led_ring_radius_m and led_beam_exponent must be >= 0");
  FF_CHECK(skin_ir_reflectance >= 0 && skin_ir_reflectance <= 1,
           "digits sensor: skin_ir_reflectance must be in [0, 1], got ", skin_ir_reflectance);
  FF_CHECK(sun_direction_world.norm() > 0 && sun_direction_world.allFinite(),
           "digits sensor: sun_direction_world must be a non-zero vector");
  FF_CHECK(read_noise_dn >= 0 && shot_noise_gain >= 0 && imu_noise_rad >= 0 && imu_drift_rad_per_s >= 0,
           "digits sensor: noise levels must be >= 0");
}

void CheckerboardTarget::Check() const {
  FF_CHECK(cols >= 3 && rows >= 3, "checkerboard: needs at least 3x3 squares, got ", cols, "x", rows);
  FF_CHECK(square_m > 0, "checkerboard: square_m must be > 0, got ", square_m);
  FF_CHECK(exposure > 0, "checkerboard: exposure must be > 0, got ", exposure);
  FF_CHECK(reflectance_white > reflectance_black && reflectance_black >= 0 && reflectance_white <= 1,
           "checkerboard: need 0 <= black < white <= 1");
}

Scene DigitsBackgroundScene() {
  Scene scene;
  Material floor;
  floor.ir_reflectance = 0.3f;
  scene.AddPlane(Rigid3d(), 8.0, 8.0, floor, 1, "floor");
  return scene;
}

DigitsSensor::DigitsSensor(const DigitsSensorOptions& options)
    : options_((options.Check(), options)), intrinsics_(options.intrinsics()), camera_(intrinsics_) {}

void DigitsSensor::Render(const SceneTracer& tracer, const Rigid3d& world_from_hand, uint64_t seed,
                          int64_t frame_index, double t, DigitsFrames& out) {
  const DigitsSensorOptions& o = options_;
  const Rigid3d world_from_cam = world_from_hand * o.hand_from_camera();
  camera_.Render(tracer, world_from_cam, view_, false);

  const int w = intrinsics_.width, h = intrinsics_.height;
  ambient_f_.resize(w, h);
  laser_f_.resize(w, h);
  led_f_.resize(w, h);
  std::unordered_map<uint16_t, float> reflectance;
  for (const auto& obj : tracer.scene().objects()) reflectance[obj.id] = obj.material.ir_reflectance;
  const auto leds = LedPositions(o);
  const Eigen::Vector4f plane = o.laser_plane_cam().cast<float>();
  const Eigen::Vector3f laser_o = o.laser_origin_cam().cast<float>();
  const Eigen::Vector3f center = o.laser_center_dir_cam().cast<float>();
  const float cos_half_fan = static_cast<float>(std::cos(0.5 * o.laser_fan_rad));
  const Eigen::Matrix3f R = world_from_cam.rotation_matrix().cast<float>();
  const Eigen::Vector3f cam_o = world_from_cam.translation().cast<float>();
  const Eigen::Vector3f sun_to = (-o.sun_direction_world.normalized()).cast<float>();
  const Eigen::Vector3f laser_world = world_from_cam.cast<float>() * laser_o;
  const float skin = static_cast<float>(o.skin_ir_reflectance);

  ParallelFor(0, h, [&](int y) {
    const float* depth = view_.depth.row(y);
    const Eigen::Vector3f* normal = view_.normal_cam.row(y);
    const uint8_t* part = view_.hand_part.row(y);
    const uint16_t* id = view_.object_id.row(y);
    float* amb = ambient_f_.row(y);
    float* las = laser_f_.row(y);
    float* led = led_f_.row(y);
    RayPacket16 rays;
    int occluded[16];
    int lane_x[16];
    int lanes = 0;
    auto flush = [&] {
      if (lanes == 0) return;
      for (int i = lanes; i < 16; ++i) {  // inactive lanes still carry a well-formed ray
        rays.valid[i] = 0;
        rays.ox[i] = rays.ox[0];
        rays.oy[i] = rays.oy[0];
        rays.oz[i] = rays.oz[0];
        rays.dx[i] = rays.dx[0];
        rays.dy[i] = rays.dy[0];
        rays.dz[i] = rays.dz[0];
        rays.tnear[i] = rays.tnear[0];
        rays.tfar[i] = rays.tfar[0];
      }
      tracer.Occluded16(rays, occluded);
      for (int i = 0; i < lanes; ++i)
        if (occluded[i]) las[lane_x[i]] = 0.f;
      lanes = 0;
    };
    for (int x = 0; x < w; ++x) {
      const float z = depth[x];
      if (z <= 0) {
        amb[x] = las[x] = led[x] = 0.f;
        continue;
      }
      const Eigen::Vector3f p = camera_.ray(x, y) * z;
      const Eigen::Vector3f& n = normal[x];
      float refl = skin;
      if (part[x] == kHandNone) {
        const auto it = reflectance.find(id[x]);
        refl = it == reflectance.end() ? 0.5f : it->second;
      }
      const Eigen::Vector3f n_world = R * n;
      amb[x] = refl * static_cast<float>(o.ambient_dn + o.sun_dn * std::max(0.f, n_world.dot(sun_to)));
      led[x] = refl * LedShade(leds, o, p, n);
      const float l = LaserShade(o, laser_o, plane, center, cos_half_fan, p, n);
      las[x] = refl * l;
      if (l > 0) {
        // Occlusion toward the laser: a shadow ray from the surface to the laser origin.
        const Eigen::Vector3f pw = cam_o + R * p + 1e-4f * n_world;
        const Eigen::Vector3f dw = laser_world - pw;
        rays.Set(lanes, pw, dw, true, 1e-3f, 0.999f);
        lane_x[lanes] = x;
        if (++lanes == 16) flush();
      }
    }
    flush();
  });
  Finish(ambient_f_, laser_f_, led_f_, seed, frame_index, out);
  out.t = t;
  // IMU: the forearm's orientation (wrist bend is not modelled: forearm = hand frame), with
  // heading drift about world z growing with time and white noise per axis.
  const uint64_t key = Mix(seed ^ Mix(static_cast<uint64_t>(frame_index) + 0x5151ull));
  const Eigen::Vector3d noise(Gaussian(key, 0), Gaussian(key, 2), Gaussian(key, 4));
  const Eigen::Vector3d rv = o.imu_noise_rad * noise;
  const Eigen::Quaterniond q_noise =
      rv.norm() > 0 ? Eigen::Quaterniond(Eigen::AngleAxisd(rv.norm(), rv.normalized()))
                    : Eigen::Quaterniond::Identity();
  const Eigen::Quaterniond q_drift(Eigen::AngleAxisd(o.imu_drift_rad_per_s * t, Eigen::Vector3d::UnitZ()));
  out.imu_world_from_forearm = (q_drift * world_from_hand.rotation() * q_noise).normalized();
}

void DigitsSensor::Finish(Image<float>& ambient, Image<float>& laser, Image<float>& led,
                          uint64_t seed, int64_t frame_index, DigitsFrames& out) const {
  const DigitsSensorOptions& o = options_;
  const int w = intrinsics_.width, h = intrinsics_.height;
  // Each active frame also sees the ambient light.
  ParallelFor(0, h, [&](int y) {
    const float* a = ambient.row(y);
    float* l = laser.row(y);
    float* e = led.row(y);
    for (int x = 0; x < w; ++x) {
      l[x] += a[x];
      e[x] += a[x];
    }
  });
  Image<float> tmp;
  if (o.blur) {
    Blur3(ambient, tmp);
    Blur3(laser, tmp);
    Blur3(led, tmp);
  }
  const uint64_t frame_key = Mix(seed ^ Mix(static_cast<uint64_t>(frame_index) + 0xD161ull));
  Image<float>* src[3] = {&ambient, &laser, &led};
  Image<uint8_t>* dst[3] = {&out.ambient, &out.laser, &out.led};
  for (int k = 0; k < 3; ++k) {
    dst[k]->resize(w, h);
    ParallelFor(0, h, [&](int y) {
      const float* s = src[k]->row(y);
      uint8_t* d = dst[k]->row(y);
      for (int x = 0; x < w; ++x) {
        double v = s[x];
        if (o.noise) {
          const uint64_t key = Mix(frame_key ^ (static_cast<uint64_t>(k) << 40) ^
                                   (static_cast<uint64_t>(y) * w + x));
          const double sigma = std::sqrt(o.read_noise_dn * o.read_noise_dn + o.shot_noise_gain * std::max(v, 0.0));
          v += sigma * Gaussian(key, 0);
        }
        d[x] = static_cast<uint8_t>(std::clamp(std::lround(v), 0l, 255l));
      }
    });
  }
}

void DigitsSensor::RenderTarget(const CheckerboardTarget& target, const Rigid3d& cam_from_target,
                                uint64_t seed, int64_t frame_index, DigitsFrames& out) const {
  target.Check();
  const DigitsSensorOptions& o = options_;
  const int w = intrinsics_.width, h = intrinsics_.height;
  Image<float> ambient(w, h), laser(w, h), led(w, h);
  const Eigen::Vector3d c = cam_from_target.translation();
  const Eigen::Vector3d n = cam_from_target.rotation_matrix().col(2);
  const Rigid3d target_from_cam = cam_from_target.inverse();
  const auto leds = LedPositions(o);
  const Eigen::Vector4f plane = o.laser_plane_cam().cast<float>();
  const Eigen::Vector3f laser_o = o.laser_origin_cam().cast<float>();
  const Eigen::Vector3f center = o.laser_center_dir_cam().cast<float>();
  const float cos_half_fan = static_cast<float>(std::cos(0.5 * o.laser_fan_rad));
  const double sq = target.square_m;
  const double x_min = -2 * sq, x_max = target.cols * sq, y_min = -2 * sq, y_max = target.rows * sq;
  ParallelFor(0, h, [&](int y) {
    for (int x = 0; x < w; ++x) {
      float a = 0, l = 0, e = 0;
      for (int s = 0; s < 4; ++s) {
        const double u = x - 0.25 + 0.5 * (s & 1), v = y - 0.25 + 0.5 * (s >> 1);
        const Eigen::Vector2d xy = intrinsics_.Undistort(
            Eigen::Vector2d((u - intrinsics_.cx) / intrinsics_.fx, (v - intrinsics_.cy) / intrinsics_.fy));
        const Eigen::Vector3d ray(xy.x(), xy.y(), 1.0);
        const double denom = n.dot(ray);
        if (std::abs(denom) < 1e-9) continue;
        const double tt = n.dot(c) / denom;
        if (tt <= 0) continue;
        const Eigen::Vector3d p = tt * ray;
        const Eigen::Vector3d q = target_from_cam * p;
        if (q.x() < x_min || q.x() > x_max || q.y() < y_min || q.y() > y_max) continue;
        double refl = target.reflectance_white;
        const long i = static_cast<long>(std::floor(q.x() / sq)), j = static_cast<long>(std::floor(q.y() / sq));
        if (i >= -1 && i < target.cols - 1 && j >= -1 && j < target.rows - 1 && ((i + j) & 1) == 0)
          refl = target.reflectance_black;
        Eigen::Vector3f nf = n.cast<float>();
        if (nf.dot(p.cast<float>()) > 0) nf = -nf;
        const Eigen::Vector3f pf = p.cast<float>();
        a += static_cast<float>(refl * o.ambient_dn);
        e += static_cast<float>(refl * target.exposure) * LedShade(leds, o, pf, nf);
        // The laser line is imaged on the white margin and squares alike; calibration reads it
        // where the board is white.
        l += static_cast<float>(refl * target.exposure) * LaserShade(o, laser_o, plane, center, cos_half_fan, pf, nf);
      }
      ambient(x, y) = 0.25f * a;
      laser(x, y) = 0.25f * l;
      led(x, y) = 0.25f * e;
    }
  });
  Finish(ambient, laser, led, seed, frame_index, out);
  out.t = 0;
  out.imu_world_from_forearm = Eigen::Quaterniond::Identity();
}

}  // namespace ff::sim
