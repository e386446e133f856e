#include "ff/interact/ar.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff::interact {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// Moller-Trumbore; returns t or +inf.
float RayTriangle(const Eigen::Vector3f& o, const Eigen::Vector3f& d, const Eigen::Vector3f& a,
                  const Eigen::Vector3f& b, const Eigen::Vector3f& c) {
  const Eigen::Vector3f e1 = b - a, e2 = c - a;
  const Eigen::Vector3f p = d.cross(e2);
  const float det = e1.dot(p);
  if (std::abs(det) < 1e-12f) return kInf;
  const float inv = 1.0f / det;
  const Eigen::Vector3f s = o - a;
  const float u = s.dot(p) * inv;
  if (u < 0 || u > 1) return kInf;
  const Eigen::Vector3f q = s.cross(e1);
  const float v = d.dot(q) * inv;
  if (v < 0 || u + v > 1) return kInf;
  const float t = e2.dot(q) * inv;
  return t > 0 ? t : kInf;
}

Eigen::Vector3f Rgb(const Rgb8& c) { return Eigen::Vector3f(c.r, c.g, c.b) / 255.0f; }

}  // namespace

void ArOptions::Check() const {
  FF_CHECK(light_position.allFinite(), "ar: light_position must be finite");
  FF_CHECK(ambient >= 0 && ambient <= 1, "ar: ambient must lie in [0, 1]");
  FF_CHECK(shadow_bias_m >= 0 && max_ray_m > 0, "ar: shadow_bias_m >= 0 and max_ray_m > 0");
}

void RenderVirtual(const std::vector<VirtualObject>& objects, const Intrinsics& K,
                   const Rigid3d& world_from_cam, VirtualMaps& out) {
  const int w = K.width, h = K.height;
  out.vertices.resize(w, h);
  out.normals.resize(w, h);
  out.depth.resize(w, h);
  out.object.resize(w, h);
  out.depth.fill(0.f);
  out.object.fill(-1);
  const Rigid3f cam_from_world = world_from_cam.inverse().cast<float>();
  for (std::size_t oi = 0; oi < objects.size(); ++oi) {
    const VirtualObject& obj = objects[oi];
    const Rigid3f cam_from_obj = cam_from_world * obj.world_from_object.cast<float>();
    const Rigid3f world_from_obj = obj.world_from_object.cast<float>();
    for (const Eigen::Vector3i& f : obj.mesh.faces) {
      Eigen::Vector3f pc[3], pw[3];
      float px[3], py[3];
      bool behind = false;
      for (int k = 0; k < 3; ++k) {
        pc[k] = cam_from_obj * obj.mesh.vertices[f[k]];
        pw[k] = world_from_obj * obj.mesh.vertices[f[k]];
        if (pc[k].z() < 0.05f) behind = true;
        px[k] = K.fx * pc[k].x() / pc[k].z() + K.cx;
        py[k] = K.fy * pc[k].y() / pc[k].z() + K.cy;
      }
      if (behind) continue;
      Eigen::Vector3f n = (pw[1] - pw[0]).cross(pw[2] - pw[0]);
      if (n.norm() < 1e-12f) continue;
      n.normalize();
      const float area = (px[1] - px[0]) * (py[2] - py[0]) - (px[2] - px[0]) * (py[1] - py[0]);
      if (std::abs(area) < 1e-9f) continue;
      const int x0 = std::max(0, static_cast<int>(std::floor(std::min({px[0], px[1], px[2]}))));
      const int x1 = std::min(w - 1, static_cast<int>(std::ceil(std::max({px[0], px[1], px[2]}))));
      const int y0 = std::max(0, static_cast<int>(std::floor(std::min({py[0], py[1], py[2]}))));
      const int y1 = std::min(h - 1, static_cast<int>(std::ceil(std::max({py[0], py[1], py[2]}))));
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) {
          // Barycentric weights of the pixel centre (screen space), then perspective-correct.
          const float w0 = ((px[1] - x) * (py[2] - y) - (px[2] - x) * (py[1] - y)) / area;
          const float w1 = ((px[2] - x) * (py[0] - y) - (px[0] - x) * (py[2] - y)) / area;
          const float w2 = 1 - w0 - w1;
          if (w0 < 0 || w1 < 0 || w2 < 0) continue;
          const float iz = w0 / pc[0].z() + w1 / pc[1].z() + w2 / pc[2].z();
          const float z = 1.0f / iz;
          float& zb = out.depth(x, y);
          if (zb > 0 && zb <= z) continue;
          zb = z;
          const float a = w0 / pc[0].z() * z, b = w1 / pc[1].z() * z, c = w2 / pc[2].z() * z;
          out.vertices(x, y) = a * pw[0] + b * pw[1] + c * pw[2];
          // Face the camera.
          const Eigen::Vector3f eye = world_from_cam.translation().cast<float>();
          out.normals(x, y) = n.dot(eye - out.vertices(x, y)) >= 0 ? n : (-n).eval();
          out.object(x, y) = static_cast<int32_t>(oi);
        }
    }
  }
}

float IntersectVirtual(const std::vector<VirtualObject>& objects, const Eigen::Vector3f& o,
                       const Eigen::Vector3f& d, float max_t) {
  float best = kInf;
  for (const VirtualObject& obj : objects) {
    const Rigid3f wf = obj.world_from_object.cast<float>();
    // Bounding sphere first.
    Eigen::Vector3f lo, hi;
    if (!obj.mesh.Bounds(lo, hi)) continue;
    const Eigen::Vector3f c = wf * (0.5f * (lo + hi));
    const float r = 0.5f * (hi - lo).norm();
    const Eigen::Vector3f oc = o - c;
    const float b = oc.dot(d), disc = b * b - (oc.squaredNorm() - r * r);
    if (disc < 0 || -b + std::sqrt(disc) < 0) continue;
    for (const Eigen::Vector3i& f : obj.mesh.faces) {
      const float t = RayTriangle(o, d, wf * obj.mesh.vertices[f[0]], wf * obj.mesh.vertices[f[1]],
                                  wf * obj.mesh.vertices[f[2]]);
      if (t < best) best = t;
    }
  }
  return best <= max_t ? best : kInf;
}

float IntersectReal(const fusion::TsdfVolume& volume, float truncation_m, const Eigen::Vector3f& o,
                    const Eigen::Vector3f& d, float max_t) {
  const float voxel = volume.voxel_size();
  float t = 0, prev = 1;
  bool have_prev = false;
  while (t < max_t) {
    const Eigen::Vector3f p = o + t * d;
    float tsdf;
    if (!volume.SampleTrilinear(p, tsdf)) {
      // Outside the volume or unobserved: step a voxel and keep going.
      have_prev = false;
      t += voxel;
      continue;
    }
    if (tsdf < 0) {
      if (!have_prev) return t;
      // Linear refinement between the last positive and this negative sample.
      const float step = std::max(voxel, prev * truncation_m * 0.8f);
      return t - step * tsdf / (tsdf - prev);
    }
    prev = tsdf;
    have_prev = true;
    t += std::max(voxel, tsdf * truncation_m * 0.8f);
  }
  return kInf;
}

void Composite(const fusion::TsdfVolume& volume, float truncation_m, const fusion::ModelMaps& real,
               const VirtualMaps& virt, const std::vector<VirtualObject>& objects,
               const ArOptions& options, const Image<Rgb8>* color, Image<Rgb8>& out) {
  options.Check();
  const int w = real.depth.width(), h = real.depth.height();
  FF_CHECK(virt.depth.width() == w && virt.depth.height() == h,
           "ar: virtual maps ", virt.depth.width(), "x", virt.depth.height(),
           " differ from the real raycast ", w, "x", h);
  FF_CHECK(!color || (color->width() == w && color->height() == h),
           "ar: the colour image does not match the raycast size");
  out.resize(w, h);
  const Eigen::Vector3f L = options.light_position;
  const Eigen::Vector3f eye = real.world_from_cam.translation().cast<float>();
  ParallelForDynamic(0, h, 4, [&](int y) {
    for (int x = 0; x < w; ++x) {
      const float zr = real.depth(x, y), zv = virt.depth(x, y);
      const bool has_real = zr > 0, has_virt = zv > 0;
      if (!has_real && !has_virt) {
        out(x, y) = Rgb8{0, 0, 0};
        continue;
      }
      const bool virtual_wins = has_virt && (!has_real || zv < zr);
      const Eigen::Vector3f p = virtual_wins ? virt.vertices(x, y) : real.vertices(x, y);
      const Eigen::Vector3f n = virtual_wins ? virt.normals(x, y) : real.normals(x, y);
      Eigen::Vector3f albedo =
          virtual_wins ? Rgb(objects[virt.object(x, y)].color)
                       : (color ? Rgb((*color)(x, y)) : Rgb(options.real_albedo));
      Eigen::Vector3f to_light = L - p;
      const float dist = to_light.norm();
      to_light /= dist;
      float lambert = std::max(0.0f, n.dot(to_light));
      if (options.shadows && lambert > 0) {
        const Eigen::Vector3f o = p + options.shadow_bias_m * n;
        const float max_t = std::min(dist, options.max_ray_m);
        const bool blocked = IntersectVirtual(objects, o, to_light, max_t) < kInf ||
                             IntersectReal(volume, truncation_m, o, to_light, max_t) < kInf;
        if (blocked) lambert = 0;
      }
      // With a colour image the real scene already carries its lighting: darken it in shadow
      // only; the grey model and virtual objects get the full Lambert term.
      float shade = options.ambient + (1 - options.ambient) * lambert;
      if (!virtual_wins && color) shade = lambert > 0 || n.dot(to_light) <= 0 ? 1.0f : options.ambient + 0.3f;
      Eigen::Vector3f rgb = shade * albedo;
      if (virtual_wins && options.reflections) {
        const float k = objects[virt.object(x, y)].reflectivity;
        if (k > 0) {
          const Eigen::Vector3f v = (p - eye).normalized();
          const Eigen::Vector3f r = v - 2 * v.dot(n) * n;
          const Eigen::Vector3f o = p + options.shadow_bias_m * n;
          const float t = IntersectReal(volume, truncation_m, o, r, options.max_ray_m);
          Eigen::Vector3f refl = Eigen::Vector3f::Zero();
          if (t < kInf) {
            const Eigen::Vector3f q = o + t * r;
            Eigen::Vector3f g;
            float lq = 0.5f;
            if (volume.Gradient(q, g) && g.norm() > 0)
              lq = std::max(0.0f, g.normalized().dot((L - q).normalized()));
            refl = (options.ambient + (1 - options.ambient) * lq) * Rgb(options.real_albedo);
          }
          rgb = (1 - k) * rgb + k * refl;
        }
      }
      rgb = (255.0f * rgb).cwiseMax(0.0f).cwiseMin(255.0f);
      out(x, y) = Rgb8{static_cast<uint8_t>(rgb.x()), static_cast<uint8_t>(rgb.y()),
                       static_cast<uint8_t>(rgb.z())};
    }
  });
}

Mesh SphereMesh(float radius, int segments) {
  Mesh m;
  const int rings = std::max(4, segments / 2), sectors = std::max(8, segments);
  for (int i = 0; i <= rings; ++i) {
    const float th = static_cast<float>(M_PI) * i / rings;
    for (int j = 0; j < sectors; ++j) {
      const float ph = 2 * static_cast<float>(M_PI) * j / sectors;
      const Eigen::Vector3f n(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th));
      m.vertices.push_back(radius * n);
      m.normals.push_back(n);
    }
  }
  for (int i = 0; i < rings; ++i)
    for (int j = 0; j < sectors; ++j) {
      const int a = i * sectors + j, b = i * sectors + (j + 1) % sectors;
      const int c = a + sectors, d = b + sectors;
      if (i > 0) m.faces.emplace_back(a, c, b);
      if (i + 1 < rings) m.faces.emplace_back(b, c, d);
    }
  return m;
}

Mesh CuboidMesh(const Eigen::Vector3f& e) {
  Mesh m;
  const Eigen::Vector3f h = 0.5f * e;
  for (int c = 0; c < 8; ++c)
    m.vertices.emplace_back((c & 1) ? h.x() : -h.x(), (c & 2) ? h.y() : -h.y(), (c & 4) ? h.z() : -h.z());
  const int f[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                        {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  for (const auto& t : f) m.faces.emplace_back(t[0], t[1], t[2]);
  return m;
}

}  // namespace ff::interact
