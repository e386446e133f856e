#include "ff/sim/ir_stereo.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "ff/core/error.h"
#include "ff/core/parallel.h"
#include "ff/sim/random.h"

namespace ff::sim {
namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;
using Eigen::Vector3f;

void AddQuad(Mesh& m, const Vector3f& a, const Vector3f& b, const Vector3f& c, const Vector3f& d) {
  const int i = static_cast<int>(m.vertices.size());
  m.vertices.insert(m.vertices.end(), {a, b, c, d});
  m.faces.emplace_back(i, i + 1, i + 2);
  m.faces.emplace_back(i, i + 2, i + 3);
}

Rigid3d Translate(double x, double y, double z) {
  return Rigid3d(Eigen::Quaterniond::Identity(), Vector3d(x, y, z));
}

Material Retro() {
  Material m;
  m.albedo = Eigen::Vector3f(0.8f, 0.8f, 0.8f);
  m.ir_reflectance = 0.5f;
  m.retro_reflective = true;
  return m;
}

// Separable Gaussian blur (the optics) with replicated borders, in place.
void GaussianBlur(double sigma, Image<float>& img) {
  const int r = std::max(1, static_cast<int>(std::ceil(3 * sigma)));
  std::vector<float> k(2 * r + 1);
  float sum = 0;
  for (int i = -r; i <= r; ++i)
    sum += k[i + r] = static_cast<float>(std::exp(-0.5 * i * i / (sigma * sigma)));
  for (float& v : k) v /= sum;
  const int w = img.width(), h = img.height();
  Image<float> tmp(w, h);
  ParallelFor(0, h, [&](int y) {
    const float* src = img.row(y);
    float* dst = tmp.row(y);
    for (int x = 0; x < w; ++x) {
      float acc = 0;
      for (int i = -r; i <= r; ++i) acc += k[i + r] * src[std::clamp(x + i, 0, w - 1)];
      dst[x] = acc;
    }
  });
  ParallelFor(0, h, [&](int y) {
    float* dst = img.row(y);
    for (int x = 0; x < w; ++x) dst[x] = 0;
    for (int i = -r; i <= r; ++i) {
      const float* src = tmp.row(std::clamp(y + i, 0, h - 1));
      const float kw = k[i + r];
      for (int x = 0; x < w; ++x) dst[x] += kw * src[x];
    }
  });
}

// The pad: a slab of kPadThicknessM on the table whose top is a grid that can dent.
Mesh PadMesh(double size, double thickness, double dent_depth, const Vector2d& dent_center_local,
             double dent_radius) {
  const int n = 64;
  Mesh m;
  const double h = size / 2;
  auto top = [&](double x, double y) {
    const double r2 = (Vector2d(x, y) - dent_center_local).squaredNorm();
    return thickness - dent_depth * std::exp(-r2 / (2 * dent_radius * dent_radius));
  };
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) {
      const double x = -h + size * i / n, y = -h + size * j / n;
      m.vertices.emplace_back(static_cast<float>(x), static_cast<float>(y),
                              static_cast<float>(top(x, y)));
    }
  }
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const int a = j * (n + 1) + i;
      m.faces.emplace_back(a, a + 1, a + n + 2);
      m.faces.emplace_back(a, a + n + 2, a + n + 1);
    }
  }
  // Four side walls from the top edge down to the table.
  for (int side = 0; side < 4; ++side) {
    for (int k = 0; k < n; ++k) {
      auto edge = [&](int t) -> Vector3f {
        const double s = -h + size * t / n;
        double x = 0, y = 0;
        if (side == 0) {
          x = s;
          y = -h;
        }
        if (side == 1) {
          x = h;
          y = s;
        }
        if (side == 2) {
          x = -s;
          y = h;
        }
        if (side == 3) {
          x = -h;
          y = -s;
        }
        return Vector3f(static_cast<float>(x), static_cast<float>(y),
                        static_cast<float>(top(x, y)));
      };
      const Vector3f a = edge(k), b = edge(k + 1);
      AddQuad(m, Vector3f(a.x(), a.y(), 0), Vector3f(b.x(), b.y(), 0), b, a);
    }
  }
  return m;
}

}  // namespace

void IrStereoOptions::Check() const {
  FF_CHECK(width >= 16 && height >= 16 && width <= 8192 && height <= 8192,
           "IrStereoOptions: image size ", width, "x", height, " outside 16..8192");
  FF_CHECK(std::isfinite(fx) && fx > 0, "IrStereoOptions: fx must be positive");
  FF_CHECK(std::isfinite(right_fx_scale) && right_fx_scale > 0.5 && right_fx_scale < 2,
           "IrStereoOptions: right_fx_scale must be in (0.5, 2)");
  FF_CHECK(right_principal_shift.allFinite(), "IrStereoOptions: right_principal_shift not finite");
  FF_CHECK(std::isfinite(baseline_m) && baseline_m > 0.005 && baseline_m < 1,
           "IrStereoOptions: baseline_m must be in (0.005, 1) m");
  FF_CHECK(right_rotation_rad.allFinite() && right_rotation_rad.norm() < 0.2,
           "IrStereoOptions: right_rotation_rad must be finite and below 0.2 rad");
  FF_CHECK(supersampling >= 1 && supersampling <= 8, "IrStereoOptions: supersampling in 1..8");
  FF_CHECK(edge_supersampling >= 0 && edge_supersampling <= 16,
           "IrStereoOptions: edge_supersampling in 0..16 (0 = off)");
  FF_CHECK(std::isfinite(edge_threshold) && edge_threshold >= 0,
           "IrStereoOptions: edge_threshold must be >= 0 grey levels");
  FF_CHECK(std::isfinite(retro_gain) && retro_gain >= 0,
           "IrStereoOptions: retro_gain must be >= 0");
  FF_CHECK(std::isfinite(retro_falloff) && retro_falloff >= 0,
           "IrStereoOptions: retro_falloff must be >= 0");
  FF_CHECK(std::isfinite(diffuse_gain) && diffuse_gain >= 0,
           "IrStereoOptions: diffuse_gain must be >= 0");
  FF_CHECK(skin_ir_reflectance >= 0 && skin_ir_reflectance <= 1,
           "IrStereoOptions: skin_ir_reflectance must be in [0, 1]");
  FF_CHECK(std::isfinite(ambient) && ambient >= 0, "IrStereoOptions: ambient must be >= 0");
  FF_CHECK(std::isfinite(blur_sigma_px) && blur_sigma_px >= 0 && blur_sigma_px <= 10,
           "IrStereoOptions: blur_sigma_px must be in [0, 10]");
  FF_CHECK(std::isfinite(noise_sigma) && noise_sigma >= 0 && noise_sigma <= 50,
           "IrStereoOptions: noise_sigma must be in [0, 50]");
}

IrStereoRig::IrStereoRig(const IrStereoOptions& options) : options_(options) {
  options_.Check();
  const int w = options_.width, h = options_.height;
  left_ = Intrinsics(options_.fx, options_.fx, 0.5 * w - 0.5, 0.5 * h - 0.5, w, h);
  left_.distortion = options_.distortion;
  right_ = Intrinsics(options_.fx * options_.right_fx_scale, options_.fx * options_.right_fx_scale,
                      left_.cx + options_.right_principal_shift.x(),
                      left_.cy + options_.right_principal_shift.y(), w, h);
  right_.distortion = options_.distortion;
  const double angle = options_.right_rotation_rad.norm();
  const Eigen::Quaterniond q =
      angle > 0 ? Eigen::Quaterniond(Eigen::AngleAxisd(angle, options_.right_rotation_rad / angle))
                : Eigen::Quaterniond::Identity();
  left_from_right_ = Rigid3d(q, Vector3d(options_.baseline_m, 0, 0));

  const int s = options_.supersampling;
  for (int cam = 0; cam < 2; ++cam) {
    const Intrinsics& K = cam == 0 ? left_ : right_;
    std::vector<Vector3f>& rays = rays_[cam];
    rays.resize(static_cast<size_t>(w) * s * h * s);
    ParallelFor(0, h * s, [&](int ys) {
      for (int xs = 0; xs < w * s; ++xs) {
        // Subsample centres inside pixel (x, y), whose centre is at integer coordinates.
        const double u = (xs + 0.5) / s - 0.5, v = (ys + 0.5) / s - 0.5;
        const Vector2d xy = K.Undistort(Vector2d((u - K.cx) / K.fx, (v - K.cy) / K.fy));
        rays[static_cast<size_t>(ys) * w * s + xs] =
            Vector3f(static_cast<float>(xy.x()), static_cast<float>(xy.y()), 1.f);
      }
    });
    if (options_.edge_supersampling == 0) continue;
    std::vector<Vector3f>& corners = corners_[cam];
    corners.resize(static_cast<size_t>(w + 1) * (h + 1));
    ParallelFor(0, h + 1, [&](int j) {
      for (int i = 0; i <= w; ++i) {
        const Vector2d xy = K.Undistort(Vector2d((i - 0.5 - K.cx) / K.fx, (j - 0.5 - K.cy) / K.fy));
        corners[static_cast<size_t>(j) * (w + 1) + i] =
            Vector3f(static_cast<float>(xy.x()), static_cast<float>(xy.y()), 1.f);
      }
    });
  }
  if (options_.edge_supersampling > 0) edge_pattern_ = EdgeSamplePattern(options_.edge_supersampling);
}

std::vector<Eigen::Vector2f> EdgeSamplePattern(int n) {
  FF_CHECK(n >= 1 && n <= 16, "EdgeSamplePattern: n must be in 1..16");
  // Canonical arrangement: sample (i, j) of the n x n cells sits in sub-column j of column i and
  // sub-row i of row j. Shuffling the sub-columns among the samples of each column (and the
  // sub-rows among those of each row) keeps both properties and breaks the arrangement's
  // alignment along one slanted direction.
  auto permutation = [n](uint64_t key) {
    std::vector<int> p(n);
    for (int k = 0; k < n; ++k) p[k] = k;
    for (int k = n - 1; k > 0; --k) {
      const int r = static_cast<int>(Mix(key * 977 + static_cast<uint64_t>(k)) % (k + 1));
      std::swap(p[k], p[r]);
    }
    return p;
  };
  std::vector<std::vector<int>> sub_x(n), sub_y(n);
  for (int k = 0; k < n; ++k) {
    sub_x[k] = permutation(2 * static_cast<uint64_t>(k) + 1);
    sub_y[k] = permutation(2 * static_cast<uint64_t>(k) + 2);
  }
  std::vector<Eigen::Vector2f> pattern;
  pattern.reserve(static_cast<size_t>(n) * n);
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      pattern.emplace_back(static_cast<float>((i + (sub_x[i][j] + 0.5) / n) / n),
                           static_cast<float>((j + (sub_y[j][i] + 0.5) / n) / n));
    }
  }
  return pattern;
}

void IrStereoRig::Render(const SceneTracer& tracer, const Rigid3d& world_from_left,
                         int64_t frame_index, IrStereoPair& out) const {
  RenderCamera(tracer, world_from_left, 0, frame_index, out.left);
  RenderCamera(tracer, world_from_left, 1, frame_index, out.right);
}

void IrStereoRig::RenderCamera(const SceneTracer& tracer, const Rigid3d& world_from_left,
                               int camera, int64_t frame_index, Image<uint8_t>& out) const {
  FF_CHECK(camera == 0 || camera == 1, "IrStereoRig: camera must be 0 (left) or 1 (right)");
  const int w = options_.width, h = options_.height, s = options_.supersampling;
  const Rigid3d world_from_cam = camera == 0 ? world_from_left : world_from_left * left_from_right_;
  const Eigen::Matrix3f R = world_from_cam.rotation_matrix().cast<float>();
  const Vector3f o = world_from_cam.translation().cast<float>();
  const std::vector<Vector3f>& rays = rays_[camera];
  const float retro_gain = static_cast<float>(options_.retro_gain);
  const float retro_falloff = static_cast<float>(options_.retro_falloff);
  const float diffuse_gain = static_cast<float>(options_.diffuse_gain);
  const float skin = static_cast<float>(options_.skin_ir_reflectance);
  const float inv_samples = 1.f / static_cast<float>(s * s);
  const bool adaptive = options_.edge_supersampling > 0;

  // Radiance of lane i of a traced packet (0 on a miss); `id` receives what it hit (kMiss: none).
  constexpr uint32_t kMiss = 0xFFFFFFFFu;
  auto shade = [&](const RayPacket16& packet, const HitPacket16& hits, int i, HitInfo& info,
                   uint32_t& id) {
    Vector3f normal;
    id = kMiss;
    if (!tracer.Decode(hits, i, info, normal)) return 0.f;
    id = info.object_id;
    const Vector3f d(packet.dx[i], packet.dy[i], packet.dz[i]);
    const float len = d.norm();
    const float dist = hits.t[i] * len;
    const float cos_in = std::abs(normal.dot(d)) / (len * std::max(normal.norm(), 1e-12f));
    const float inv_d2 = 1.f / std::max(dist * dist, 1e-6f);
    if (info.material && info.material->retro_reflective) {
      return retro_gain * std::pow(cos_in, retro_falloff) * inv_d2;
    }
    const float reflectance = info.material ? info.material->ir_reflectance : skin;
    return diffuse_gain * reflectance * cos_in * inv_d2;
  };
  auto set_lane = [&](RayPacket16& packet, int i, const Vector3f& ray) { packet.Set(i, o, R * ray, true); };

  // Every subsample's radiance and what it hit (kept per thread between calls: no allocation
  // per frame once the first frame has sized them).
  const int ws = w * s, hs = h * s;
  // (Named through references: inside the parallel loops a thread_local's own name would be
  // the worker thread's copy.)
  static thread_local std::vector<float> thread_sample_value;
  static thread_local std::vector<uint32_t> thread_sample_id;
  std::vector<float>& sample_value = thread_sample_value;
  std::vector<uint32_t>& sample_id = thread_sample_id;
  if (adaptive) {
    sample_value.resize(static_cast<size_t>(ws) * hs);
    sample_id.resize(static_cast<size_t>(ws) * hs);
  }

  // Radiance per pixel: the mean over its s x s subsamples.
  Image<float> radiance(w, h, 0.f);
  ParallelFor(0, h, [&](int y) {
    RayPacket16 packet;
    HitPacket16 hits;
    HitInfo info;
    float* row = radiance.row(y);
    for (int sy = 0; sy < s; ++sy) {
      const size_t row0 = static_cast<size_t>(y * s + sy) * ws;
      const Vector3f* ray_row = rays.data() + row0;
      for (int x0 = 0; x0 < ws; x0 += 16) {
        for (int i = 0; i < 16; ++i) {
          set_lane(packet, i, ray_row[std::min(x0 + i, ws - 1)]);
          packet.valid[i] = x0 + i < ws ? -1 : 0;
        }
        tracer.Intersect16(packet, hits);
        for (int i = 0; i < 16 && x0 + i < ws; ++i) {
          uint32_t id;
          const float value = shade(packet, hits, i, info, id);
          row[(x0 + i) / s] += value * inv_samples;
          if (adaptive) {
            sample_value[row0 + x0 + i] = value;
            sample_id[row0 + x0 + i] = id;
          }
        }
      }
    }
  });

  if (adaptive) {
    // Pixels at an edge: their subsamples and the adjacent ones of their neighbours (the ring
    // one subsample wide around the pixel's block) do not all agree. Those are traced again with
    // the edge pattern, its rays interpolated between the pixel's corner rays.
    const float threshold = static_cast<float>(options_.edge_threshold);
    const std::vector<Vector3f>& corners = corners_[camera];
    const float inv_fine = 1.f / static_cast<float>(edge_pattern_.size());
    ParallelFor(0, h, [&](int y) {
      RayPacket16 packet;
      HitPacket16 hits;
      HitInfo info;
      int lane_x[16];
      int lanes = 0;
      float* row = radiance.row(y);
      auto flush = [&] {
        for (int i = lanes; i < 16; ++i) packet.valid[i] = 0;
        tracer.Intersect16(packet, hits);
        for (int i = 0; i < lanes; ++i) {
          uint32_t id;
          row[lane_x[i]] += shade(packet, hits, i, info, id) * inv_fine;
        }
        lanes = 0;
      };
      const int ys0 = std::max(0, y * s - 1), ys1 = std::min(hs - 1, y * s + s);
      for (int x = 0; x < w; ++x) {
        const int xs0 = std::max(0, x * s - 1), xs1 = std::min(ws - 1, x * s + s);
        const uint32_t id0 = sample_id[static_cast<size_t>(ys0) * ws + xs0];
        float lo = std::numeric_limits<float>::infinity(), hi = -lo;
        bool edge = false;
        for (int ys = ys0; ys <= ys1 && !edge; ++ys) {
          const size_t r = static_cast<size_t>(ys) * ws;
          for (int xs = xs0; xs <= xs1; ++xs) {
            const float v = sample_value[r + xs];
            lo = std::min(lo, v);
            hi = std::max(hi, v);
            if (sample_id[r + xs] != id0) edge = true;
          }
        }
        if (!edge && hi - lo <= threshold) continue;
        row[x] = 0;
        const Vector3f& c00 = corners[static_cast<size_t>(y) * (w + 1) + x];
        const Vector3f& c10 = corners[static_cast<size_t>(y) * (w + 1) + x + 1];
        const Vector3f& c01 = corners[static_cast<size_t>(y + 1) * (w + 1) + x];
        const Vector3f& c11 = corners[static_cast<size_t>(y + 1) * (w + 1) + x + 1];
        for (const Eigen::Vector2f& p : edge_pattern_) {
          const Vector3f top = c00 + p.x() * (c10 - c00), bottom = c01 + p.x() * (c11 - c01);
          set_lane(packet, lanes, top + p.y() * (bottom - top));
          lane_x[lanes] = x;
          if (++lanes == 16) flush();
        }
      }
      if (lanes > 0) flush();
    });
  }

  if (options_.blur_sigma_px > 0) GaussianBlur(options_.blur_sigma_px, radiance);
  out.resize(w, h);
  const float ambient = static_cast<float>(options_.ambient);
  const float sigma = static_cast<float>(options_.noise_sigma);
  const uint64_t key0 = Mix(options_.seed * 0x100000001B3ull +
                            static_cast<uint64_t>(frame_index) * 2 + static_cast<uint64_t>(camera));
  ParallelFor(0, h, [&](int y) {
    const float* r = radiance.row(y);
    uint8_t* dst = out.row(y);
    for (int x = 0; x < w; ++x) {
      float v = r[x] + ambient;
      if (sigma > 0) {
        v += sigma * static_cast<float>(Gaussian(key0 ^ Mix(static_cast<uint64_t>(y) * w + x)));
      }
      dst[x] = static_cast<uint8_t>(std::clamp(v + 0.5f, 0.f, 255.f));
    }
  });
}

// ---------------------------------------------------------------------------------------------

void RetroDepthSceneOptions::Check() const {
  FF_CHECK(std::isfinite(table_height_m), "RetroDepthSceneOptions: table_height_m not finite");
  FF_CHECK(std::isfinite(pad_dent_depth_m) && pad_dent_depth_m >= 0 &&
               pad_dent_depth_m < kPadThicknessM * 0.9,
           "RetroDepthSceneOptions: pad_dent_depth_m must be in [0, ", kPadThicknessM * 0.9, ") m");
  FF_CHECK(pad_dent_center.allFinite(), "RetroDepthSceneOptions: pad_dent_center not finite");
  FF_CHECK(
      std::isfinite(pad_dent_radius_m) && pad_dent_radius_m > 0.002 && pad_dent_radius_m < 0.05,
      "RetroDepthSceneOptions: pad_dent_radius_m must be in (0.002, 0.05) m");
}

Eigen::Vector2d PadCenter() { return Vector2d(0.15, 0.0); }
Eigen::Vector2d LargeSheetCenter() { return Vector2d(-0.14, 0.0); }

Scene RetroDepthTableScene(const RetroDepthSceneOptions& options) {
  options.Check();
  const double z = options.table_height_m;
  Scene scene;
  Material table;
  table.albedo = Eigen::Vector3f(0.45f, 0.35f, 0.25f);
  table.ir_reflectance = 0.3f;
  scene.AddBox(Translate(0.0, 0.0, z - 0.02), Vector3d(1.6, 1.0, 0.04), table, kTableId, "table");
  const Material retro = Retro();
  if (options.large_sheet) {
    const Vector2d c = LargeSheetCenter();
    scene.AddBox(Translate(c.x(), c.y(), z + 0.0005),
                 Vector3d(kLargeSheetSizeX, kLargeSheetSizeY, 0.001), retro, kLargeSheetId,
                 "large_sheet");
  }
  if (options.keyboard) {
    scene.AddBox(Translate(0.24, 0.11, z + 0.005), Vector3d(0.26, 0.08, 0.01), retro, kKeyboardId,
                 "keyboard");
  }
  if (options.disc) {
    scene.AddCylinder(Translate(0.14, -0.11, z + 0.004), 0.04, 0.008, retro, kDiscId, "disc");
  }
  if (options.strip) {
    scene.AddBox(Translate(0.30, -0.07, z + 0.0005), Vector3d(0.03, 0.16, 0.001), retro, kStripId,
                 "strip");
  }
  if (options.pad) {
    const Vector2d c = PadCenter();
    const Mesh pad = PadMesh(0.08, kPadThicknessM, options.pad_dent_depth_m,
                             options.pad_dent_center - c, options.pad_dent_radius_m);
    scene.AddMesh(pad, Translate(c.x(), c.y(), z), retro, kPadId, "pad");
  }
  return scene;
}

Rigid3d RigAboveTable(double table_height_m, double height_above_table_m,
                      const Eigen::Vector2d& center_xy) {
  Eigen::Matrix3d R;
  R.col(0) = Vector3d(1, 0, 0);   // camera x = world +x (the baseline)
  R.col(1) = Vector3d(0, -1, 0);  // camera y (image down) = world -y
  R.col(2) = Vector3d(0, 0, -1);  // camera z (forward) = world down
  return Rigid3d(R, Vector3d(center_xy.x(), center_xy.y(), table_height_m + height_above_table_m));
}

int AddStylus(Scene& scene, const Eigen::Vector3d& tip, const Eigen::Vector3d& direction,
              double length_m, double radius_m) {
  FF_CHECK(tip.allFinite() && direction.allFinite() && direction.norm() > 1e-9,
           "AddStylus: tip and direction must be finite, direction non-zero");
  FF_CHECK(length_m > 0.02 && radius_m > 0 && radius_m < 0.05,
           "AddStylus: length_m must exceed 2 cm and radius_m be in (0, 5 cm)");
  // Object frame: tip at the origin, body along +z. A cone of 2 cm, then a closed cylinder.
  const int n = 32;
  const double cone = 0.02;
  Mesh m;
  m.vertices.emplace_back(0.f, 0.f, 0.f);  // 0: tip
  for (int k = 0; k < n; ++k) {            // 1..n: cone base ring; n+1..2n: top ring
    const double a = 2 * M_PI * k / n;
    m.vertices.emplace_back(static_cast<float>(radius_m * std::cos(a)),
                            static_cast<float>(radius_m * std::sin(a)), static_cast<float>(cone));
  }
  for (int k = 0; k < n; ++k) {
    const double a = 2 * M_PI * k / n;
    m.vertices.emplace_back(static_cast<float>(radius_m * std::cos(a)),
                            static_cast<float>(radius_m * std::sin(a)),
                            static_cast<float>(length_m));
  }
  m.vertices.emplace_back(0.f, 0.f, static_cast<float>(length_m));  // 2n+1: top centre
  for (int k = 0; k < n; ++k) {
    const int a = 1 + k, b = 1 + (k + 1) % n;
    m.faces.emplace_back(0, b, a);
    m.faces.emplace_back(a, b, b + n);
    m.faces.emplace_back(a, b + n, a + n);
    m.faces.emplace_back(2 * n + 1, a + n, b + n);
  }
  Material pen;
  pen.albedo = Eigen::Vector3f(0.1f, 0.1f, 0.1f);
  pen.ir_reflectance = 0.25f;
  const Eigen::Quaterniond q =
      Eigen::Quaterniond::FromTwoVectors(Vector3d::UnitZ(), direction.normalized());
  return scene.AddMesh(m, Rigid3d(q, tip), pen, kStylusId, "stylus");
}

Scene CheckerboardScene(int cols, int rows, double square_m, const Rigid3d& world_from_board) {
  FF_CHECK(cols >= 3 && rows >= 3 && cols <= 40 && rows <= 40,
           "CheckerboardScene: cols and rows must be in 3..40");
  FF_CHECK(std::isfinite(square_m) && square_m > 0.002 && square_m < 0.5,
           "CheckerboardScene: square_m must be in (2 mm, 50 cm)");
  Scene scene;
  // Retro-reflective sheet with a one-square bright margin around the pattern.
  const double x0 = -2 * square_m, y0 = -2 * square_m;
  const double sx = (cols + 2) * square_m, sy = (rows + 2) * square_m;
  Mesh sheet;
  AddQuad(sheet, Vector3f(static_cast<float>(x0), static_cast<float>(y0), 0.f),
          Vector3f(static_cast<float>(x0 + sx), static_cast<float>(y0), 0.f),
          Vector3f(static_cast<float>(x0 + sx), static_cast<float>(y0 + sy), 0.f),
          Vector3f(static_cast<float>(x0), static_cast<float>(y0 + sy), 0.f));
  scene.AddMesh(sheet, world_from_board, Retro(), kCheckerboardId, "checker_sheet");
  // Black squares printed 0.2 mm in front (toward -z), where (i + j) is odd. Square (i, j)
  // spans x in [(i - 1) s, i s], y in [(j - 1) s, j s], so inner corners sit at (i s, j s).
  Mesh black;
  const float zf = -0.0002f;
  for (int j = 0; j < rows; ++j) {
    for (int i = 0; i < cols; ++i) {
      if (((i + j) & 1) == 0) continue;
      const float xa = static_cast<float>((i - 1) * square_m),
                  xb = static_cast<float>(i * square_m);
      const float ya = static_cast<float>((j - 1) * square_m),
                  yb = static_cast<float>(j * square_m);
      AddQuad(black, Vector3f(xa, ya, zf), Vector3f(xb, ya, zf), Vector3f(xb, yb, zf),
              Vector3f(xa, yb, zf));
    }
  }
  Material ink;
  ink.albedo = Eigen::Vector3f(0.02f, 0.02f, 0.02f);
  ink.ir_reflectance = 0.02f;
  scene.AddMesh(black, world_from_board, ink, kCheckerboardId + 1, "checker_ink");
  return scene;
}

}  // namespace ff::sim
