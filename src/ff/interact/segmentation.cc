#include "ff/interact/segmentation.h"

#include <algorithm>
#include <cmath>

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff::interact {

void ComputeModelGap(ImageView<const Eigen::Vector3f> vertices_cam, const Rigid3d& world_from_cam,
                     const fusion::ModelMaps& model, Image<float>& gap) {
  const int w = vertices_cam.width(), h = vertices_cam.height();
  gap.resize(w, h);
  const Intrinsics& K = model.intrinsics;
  const bool have_model = !model.depth.empty();
  // model_cam_from_cam: measured vertex -> the model camera's frame.
  const Rigid3f model_from_cam =
      (model.world_from_cam.inverse() * world_from_cam).cast<float>();
  const Eigen::Matrix3f R = model_from_cam.rotation_matrix();
  const Eigen::Vector3f t = model_from_cam.translation();
  const float fx = K.fx, fy = K.fy, cx = K.cx, cy = K.cy;
  ParallelFor(0, h, [&](int y) {
    const Eigen::Vector3f* v = vertices_cam.row(y);
    float* g = gap.row(y);
    for (int x = 0; x < w; ++x) {
      if (!(v[x].z() > 0)) {
        g[x] = kGapNoMeasurement;
        continue;
      }
      g[x] = kGapNoModel;
      if (!have_model) continue;
      const Eigen::Vector3f p = R * v[x] + t;
      if (!(p.z() > 0)) continue;
      const int u = static_cast<int>(std::lround(fx * p.x() / p.z() + cx));
      const int vv = static_cast<int>(std::lround(fy * p.y() / p.z() + cy));
      if (u < 0 || vv < 0 || u >= model.depth.width() || vv >= model.depth.height()) continue;
      const float dm = model.depth(u, vv);
      if (dm > 0) g[x] = dm - p.z();
    }
  });
}

void LabelComponents(ImageView<const uint8_t> in_set, ImageView<const float> depth,
                     float max_jump_m, Image<int32_t>& labels, std::vector<int>& sizes,
                     ComponentScratch& scratch) {
  const int w = in_set.width(), h = in_set.height();
  FF_CHECK(depth.width() == w && depth.height() == h, "LabelComponents: size mismatch");
  labels.resize(w, h);
  labels.fill(-1);
  sizes.clear();
  auto& stack = scratch.stack;
  for (int y0 = 0; y0 < h; ++y0) {
    for (int x0 = 0; x0 < w; ++x0) {
      if (!in_set(x0, y0) || labels(x0, y0) >= 0) continue;
      const int32_t c = static_cast<int32_t>(sizes.size());
      int size = 0;
      stack.clear();
      stack.push_back(y0 * w + x0);
      labels(x0, y0) = c;
      while (!stack.empty()) {
        const int32_t i = stack.back();
        stack.pop_back();
        ++size;
        const int x = i % w, y = i / w;
        const float z = depth(x, y);
        const int nx[4] = {x - 1, x + 1, x, x};
        const int ny[4] = {y, y, y - 1, y + 1};
        for (int k = 0; k < 4; ++k) {
          if (nx[k] < 0 || ny[k] < 0 || nx[k] >= w || ny[k] >= h) continue;
          if (!in_set(nx[k], ny[k]) || labels(nx[k], ny[k]) >= 0) continue;
          if (!(std::abs(depth(nx[k], ny[k]) - z) < max_jump_m)) continue;
          labels(nx[k], ny[k]) = c;
          stack.push_back(ny[k] * w + nx[k]);
        }
      }
      sizes.push_back(size);
    }
  }
}

void SegmentForeground(ImageView<const float> gap, ImageView<const float> depth,
                       const SegmentationOptions& options, ForegroundMask& out,
                       ComponentScratch& scratch) {
  const int w = gap.width(), h = gap.height();
  out.mask.resize(w, h);
  // Candidates: every pixel in front of the model by more than the growth gap (including
  // measurements where the model has nothing, which may join but not seed a component).
  const float nd = options.neighbour_depth_m;
  for (int y = 0; y < h; ++y) {
    const float* g = gap.row(y);
    uint8_t* m = out.mask.row(y);
    for (int x = 0; x < w; ++x) {
      m[x] = 0;
      if (!(g[x] > options.grow_gap_m)) continue;
      const float z = depth(x, y);
      const int consistent = (x > 0 && std::abs(depth(x - 1, y) - z) < nd) +
                             (x + 1 < w && std::abs(depth(x + 1, y) - z) < nd) +
                             (y > 0 && std::abs(depth(x, y - 1) - z) < nd) +
                             (y + 1 < h && std::abs(depth(x, y + 1) - z) < nd);
      m[x] = consistent >= options.min_consistent_neighbours ? 1 : 0;
    }
  }
  std::vector<int> sizes;
  LabelComponents(out.mask, depth, options.max_depth_jump_m, out.labels, sizes, scratch);
  // Seeds per component.
  std::vector<int> seeds(sizes.size(), 0);
  for (int y = 0; y < h; ++y) {
    const float* g = gap.row(y);
    const int32_t* l = out.labels.row(y);
    for (int x = 0; x < w; ++x)
      if (l[x] >= 0 && g[x] > options.seed_gap_m && g[x] < kGapNoModel) ++seeds[l[x]];
  }
  // Keep components with enough seeds and pixels; renumber them.
  std::vector<int32_t> remap(sizes.size(), -1);
  out.sizes.clear();
  const int min_seeds = std::max(1, options.min_component_px / 4);
  for (std::size_t c = 0; c < sizes.size(); ++c) {
    if (sizes[c] >= options.min_component_px && seeds[c] >= min_seeds) {
      remap[c] = static_cast<int32_t>(out.sizes.size());
      out.sizes.push_back(sizes[c]);
    }
  }
  out.pixels = 0;
  for (int y = 0; y < h; ++y) {
    int32_t* l = out.labels.row(y);
    uint8_t* m = out.mask.row(y);
    for (int x = 0; x < w; ++x) {
      const int32_t r = l[x] >= 0 ? remap[l[x]] : -1;
      l[x] = r;
      m[x] = r >= 0 ? 1 : 0;
      out.pixels += m[x];
    }
  }
}

void DilateMask(ImageView<const uint8_t> in, int r, Image<uint8_t>& out, Image<uint8_t>& scratch) {
  const int w = in.width(), h = in.height();
  out.resize(w, h);
  scratch.resize(w, h);
  // Separable max filter: rows into scratch, then columns into out.
  for (int y = 0; y < h; ++y) {
    const uint8_t* s = in.row(y);
    uint8_t* d = scratch.row(y);
    for (int x = 0; x < w; ++x) {
      uint8_t m = 0;
      for (int k = std::max(0, x - r); k <= std::min(w - 1, x + r) && !m; ++k) m = s[k];
      d[x] = m;
    }
  }
  for (int y = 0; y < h; ++y) {
    uint8_t* d = out.row(y);
    for (int x = 0; x < w; ++x) {
      uint8_t m = 0;
      for (int k = std::max(0, y - r); k <= std::min(h - 1, y + r) && !m; ++k) m = scratch(x, k);
      d[x] = m;
    }
  }
}

void ApplyMask(ImageView<const uint8_t> mask, int level, bool keep_masked, ImageView<float> depth) {
  FF_CHECK((mask.width() << level) == depth.width() && (mask.height() << level) == depth.height(),
           "ApplyMask: mask ", mask.width(), "x", mask.height(), " at level ", level,
           " does not match depth ", depth.width(), "x", depth.height());
  ParallelFor(0, depth.height(), [&](int y) {
    const uint8_t* m = mask.row(y >> level);
    float* d = depth.row(y);
    for (int x = 0; x < depth.width(); ++x) {
      const bool masked = m[x >> level] != 0;
      if (masked != keep_masked) d[x] = 0;
    }
  });
}

double MaskIou(ImageView<const uint8_t> a, ImageView<const uint8_t> b) {
  FF_CHECK(a.width() == b.width() && a.height() == b.height(), "MaskIou: size mismatch");
  long inter = 0, uni = 0;
  for (int y = 0; y < a.height(); ++y)
    for (int x = 0; x < a.width(); ++x) {
      const bool p = a(x, y) != 0, q = b(x, y) != 0;
      inter += p && q;
      uni += p || q;
    }
  return uni == 0 ? 1.0 : static_cast<double>(inter) / uni;
}

}  // namespace ff::interact
