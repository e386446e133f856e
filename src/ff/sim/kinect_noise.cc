#include "ff/sim/kinect_noise.h"

#include <algorithm>
#include <cmath>

#include "ff/core/error.h"
#include "ff/core/parallel.h"
#include "ff/sim/random.h"

namespace ff::sim {
namespace {

enum Draw : uint64_t { kDrawGrazing = 0, kDrawEdge = 1, kDrawFlying = 2, kDrawNoise = 3,
                       kDrawDropout = 5 };

}  // namespace

void KinectNoiseOptions::Check() const {
  FF_CHECK(emitter_offset_m.norm() > 0, "KinectNoiseOptions: emitter_offset_m must be non-zero");
  FF_CHECK(axial_sigma_at_1m >= 0, "KinectNoiseOptions: axial_sigma_at_1m must be >= 0");
  FF_CHECK(subpixel_steps >= 1, "KinectNoiseOptions: subpixel_steps must be >= 1");
  FF_CHECK(grazing_start_rad >= 0 && grazing_start_rad < grazing_max_rad && grazing_max_rad <= M_PI / 2,
           "KinectNoiseOptions: need 0 <= grazing_start_rad < grazing_max_rad <= pi/2");
  FF_CHECK(edge_radius_px >= 0 && edge_radius_px <= 8, "KinectNoiseOptions: edge_radius_px in 0..8");
  FF_CHECK(edge_jump_rel > 0, "KinectNoiseOptions: edge_jump_rel must be > 0");
  for (double p : {edge_fatten_prob, flying_pixel_prob, edge_dropout_prob, dropout_prob})
    FF_CHECK(p >= 0 && p <= 1, "KinectNoiseOptions: probabilities must lie in [0, 1]");
  FF_CHECK(edge_fatten_prob + flying_pixel_prob + edge_dropout_prob <= 1,
           "KinectNoiseOptions: edge probabilities must sum to at most 1");
  FF_CHECK(min_range_m >= 0 && min_range_m < max_range_m,
           "KinectNoiseOptions: need 0 <= min_range_m < max_range_m");
}

void ApplyKinectNoise(const SceneTracer& tracer, const DepthCamera& camera,
                      const Rigid3d& world_from_cam, const RenderedView& exact,
                      const KinectNoiseOptions& options, uint64_t seed, int64_t frame_index,
                      Image<float>& noisy, KinectNoiseScratch& scratch) {
  const int w = exact.depth.width(), h = exact.depth.height();
  FF_CHECK(w == camera.intrinsics().width && h == camera.intrinsics().height,
           "ApplyKinectNoise: view size ", w, "x", h, " does not match the camera");
  noisy.resize(w, h);
  scratch.shadowed.resize(w, h);

  // Step 1: emitter shadows (a segment from the emitter to each surface point).
  const Eigen::Matrix3f R = world_from_cam.rotation_matrix().cast<float>();
  const Eigen::Vector3f o = world_from_cam.translation().cast<float>();
  const Eigen::Vector3f emitter = (world_from_cam * options.emitter_offset_m).cast<float>();
  ParallelFor(0, h, [&](int y) {
    uint8_t* sh = scratch.shadowed.row(y);
    const float* z_row = exact.depth.row(y);
    if (!options.shadows) {
      std::fill(sh, sh + w, uint8_t{0});
      return;
    }
    RayPacket16 rays;
    int occluded[16];
    for (int x0 = 0; x0 < w; x0 += 16) {
      for (int i = 0; i < 16; ++i) {
        const int x = x0 + i;
        const float z = x < w ? z_row[x] : 0.f;
        const Eigen::Vector3f p = o + R * (camera.ray(std::min(x, w - 1), y) * z);
        const Eigen::Vector3f d = p - emitter;
        // Stop short of the surface itself (relative 1e-3, at least 1 mm of the segment).
        const float len = d.norm();
        rays.Set(i, emitter, d, z > 0, 0.f, len > 0 ? std::max(0.f, 1.f - std::max(1e-3f, 0.001f / len)) : 0.f);
      }
      tracer.Occluded16(rays, occluded);
      for (int i = 0; i < 16 && x0 + i < w; ++i) sh[x0 + i] = static_cast<uint8_t>(occluded[i]);
    }
  });

  const double baseline_fx = options.emitter_offset_m.norm() * camera.intrinsics().fx;  // px * m
  const double q = 1.0 / options.subpixel_steps;
  const double sigma_total_px = options.axial_sigma_at_1m * baseline_fx;  // sigma_z = z^2 s / (b f)
  const double quant_var = options.quantisation ? q * q / 12.0 : 0.0;
  const double sigma_gauss_px =
      std::sqrt(std::max(0.0, sigma_total_px * sigma_total_px - quant_var));
  const double cos_start = std::cos(options.grazing_start_rad);
  const double cos_max = std::cos(options.grazing_max_rad);
  const int r = options.edge_radius_px;
  const uint64_t frame_key = Mix(seed ^ Mix(static_cast<uint64_t>(frame_index) + 0x1234567ull));

  ParallelFor(0, h, [&](int y) {
    float* out = noisy.row(y);
    const float* z_row = exact.depth.row(y);
    const uint8_t* sh = scratch.shadowed.row(y);
    const Eigen::Vector3f* n_row = exact.normal_cam.row(y);
    for (int x = 0; x < w; ++x) {
      double z = z_row[x];
      out[x] = 0.f;
      if (!(z > 0) || sh[x]) continue;
      const uint64_t key = Mix(frame_key ^ (static_cast<uint64_t>(y) * w + x));
      // Step 2: grazing angles.
      if (options.grazing_dropout) {
        const Eigen::Vector3f ray = camera.ray(x, y).normalized();
        const double c = std::abs(n_row[x].dot(ray));
        if (c < cos_start) {
          const double p_drop = std::min(1.0, (cos_start - c) / (cos_start - cos_max));
          if (Uniform(key, kDrawGrazing) < p_drop) continue;
        }
      }
      // Step 3: discontinuities: the nearest surface in the window.
      if (options.edge_effects && r > 0) {
        double z_near = z;
        for (int yy = std::max(0, y - r); yy <= std::min(h - 1, y + r); ++yy) {
          const float* zr = exact.depth.row(yy);
          for (int xx = std::max(0, x - r); xx <= std::min(w - 1, x + r); ++xx) {
            if (zr[xx] > 0 && zr[xx] < z_near) z_near = zr[xx];
          }
        }
        if (z_near < z * (1.0 - options.edge_jump_rel)) {
          const double u = Uniform(key, kDrawEdge);
          if (u < options.edge_fatten_prob) {
            z = z_near;
          } else if (u < options.edge_fatten_prob + options.flying_pixel_prob) {
            const double s = Uniform(key, kDrawFlying);
            z = z_near + s * (z - z_near);
          } else if (u < options.edge_fatten_prob + options.flying_pixel_prob +
                             options.edge_dropout_prob) {
            continue;
          }
        }
      }
      // Step 4: disparity noise and quantisation.
      double disparity = baseline_fx / z;
      if (options.axial_noise) disparity += sigma_gauss_px * Gaussian(key, kDrawNoise);
      if (options.quantisation) disparity = std::round(disparity / q) * q;
      if (!(disparity > 0)) continue;
      z = baseline_fx / disparity;
      // Step 5: dropouts and range limits.
      if (options.dropout_prob > 0 && Uniform(key, kDrawDropout) < options.dropout_prob) continue;
      if (z < options.min_range_m || z > options.max_range_m) continue;
      out[x] = static_cast<float>(z);
    }
  });
}

}  // namespace ff::sim
