#include "ff/sim/depth_camera.h"

#include <algorithm>
#include <cmath>

#include "ff/core/parallel.h"

namespace ff::sim {
namespace {

// Colour of the hand (skin) in the colour image.
const Eigen::Vector3f kSkinAlbedo(0.85f, 0.65f, 0.52f);

uint8_t ToByte(float v) {
  return static_cast<uint8_t>(std::clamp(v * 255.f + 0.5f, 0.f, 255.f));
}

}  // namespace

DepthCamera::DepthCamera(const Intrinsics& intrinsics) : intrinsics_(intrinsics) {
  intrinsics_.Check();
  rays_.resize(intrinsics_.width, intrinsics_.height);
  const bool distorted = !intrinsics_.distortion.is_zero();
  for (int y = 0; y < intrinsics_.height; ++y) {
    for (int x = 0; x < intrinsics_.width; ++x) {
      Eigen::Vector2d xy((x - intrinsics_.cx) / intrinsics_.fx, (y - intrinsics_.cy) / intrinsics_.fy);
      if (distorted) xy = intrinsics_.Undistort(xy);
      rays_(x, y) = Eigen::Vector3f(static_cast<float>(xy.x()), static_cast<float>(xy.y()), 1.f);
    }
  }
}

void DepthCamera::Render(const SceneTracer& tracer, const Rigid3d& world_from_cam,
                         RenderedView& out, bool with_color) const {
  const int w = intrinsics_.width, h = intrinsics_.height;
  out.depth.resize(w, h);
  out.normal_cam.resize(w, h);
  out.object_id.resize(w, h);
  out.hand_part.resize(w, h);
  if (with_color) out.color.resize(w, h);
  else out.color.resize(0, 0);

  const Eigen::Matrix3f R = world_from_cam.rotation_matrix().cast<float>();
  const Eigen::Matrix3f R_cam_from_world = R.transpose();
  const Eigen::Vector3f o = world_from_cam.translation().cast<float>();
  const Eigen::Vector3f light = tracer.scene().light_position.cast<float>();
  const float ambient = tracer.scene().ambient;

  ParallelFor(0, h, [&](int y) {
    RayPacket16 rays;
    HitPacket16 hits;
    HitInfo info;
    const Eigen::Vector3f* ray_row = rays_.row(y);
    float* depth_row = out.depth.row(y);
    Eigen::Vector3f* normal_row = out.normal_cam.row(y);
    uint16_t* id_row = out.object_id.row(y);
    uint8_t* part_row = out.hand_part.row(y);
    Rgb8* color_row = with_color ? out.color.row(y) : nullptr;
    for (int x0 = 0; x0 < w; x0 += 16) {
      for (int i = 0; i < 16; ++i) {
        const int x = x0 + i;
        rays.Set(i, o, R * ray_row[std::min(x, w - 1)], x < w);
      }
      tracer.Intersect16(rays, hits);
      for (int i = 0; i < 16 && x0 + i < w; ++i) {
        const int x = x0 + i;
        Eigen::Vector3f n_world;
        if (!tracer.Decode(hits, i, info, n_world)) {
          depth_row[x] = 0.f;
          normal_row[x].setZero();
          id_row[x] = 0;
          part_row[x] = 0;
          if (color_row) color_row[x] = Rgb8{0, 0, 0};
          continue;
        }
        const Eigen::Vector3f d(rays.dx[i], rays.dy[i], rays.dz[i]);
        if (n_world.dot(d) > 0) n_world = -n_world;  // face the camera
        depth_row[x] = hits.t[i];  // the ray has z = 1 in the camera frame: t is depth
        normal_row[x] = R_cam_from_world * n_world;
        id_row[x] = info.object_id;
        part_row[x] = info.hand_part;
        if (color_row) {
          const Eigen::Vector3f p = o + hits.t[i] * d;
          Eigen::Vector3f albedo = info.material ? info.material->albedo : kSkinAlbedo;
          if (info.material && info.material->checker_m > 0) {
            const Eigen::Vector3f q = info.instance_from_world * p;
            const float c = info.material->checker_m;
            const long parity = static_cast<long>(std::floor(q.x() / c + 1e-3f)) +
                                static_cast<long>(std::floor(q.y() / c + 1e-3f)) +
                                static_cast<long>(std::floor(q.z() / c + 1e-3f));
            if (parity & 1) albedo *= 0.6f;
          }
          const Eigen::Vector3f l = (light - p).normalized();
          const float shade = ambient + (1.f - ambient) * std::max(0.f, n_world.dot(l));
          const Eigen::Vector3f rgb = albedo * shade;
          color_row[x] = Rgb8{ToByte(rgb.x()), ToByte(rgb.y()), ToByte(rgb.z())};
        }
      }
    }
  });
}

}  // namespace ff::sim
