#include "ff/interact/touch.h"

#include <algorithm>
#include <limits>

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff::interact {

void ComputeTouchMap(ImageView<const Eigen::Vector3f> foreground_world,
                     ImageView<const float> foreground_depth, const fusion::ModelMaps& background,
                     const TouchOptions& options, Image<uint8_t>& touch, Image<float>& distance) {
  const int w = foreground_world.width(), h = foreground_world.height();
  FF_CHECK(background.depth.width() == w && background.depth.height() == h &&
               foreground_depth.width() == w && foreground_depth.height() == h,
           "ComputeTouchMap: foreground ", w, "x", h, " and background ",
           background.depth.width(), "x", background.depth.height(), " differ in size");
  touch.resize(w, h);
  distance.resize(w, h);
  ParallelFor(0, h, [&](int y) {
    for (int x = 0; x < w; ++x) {
      touch(x, y) = 0;
      distance(x, y) = std::numeric_limits<float>::max();
      const float z = foreground_depth(x, y);
      if (!(z > 0) || !(background.depth(x, y) > 0)) continue;
      // Flying-pixel test: enough foreground neighbours at a consistent depth.
      int consistent = 0;
      const int nx[4] = {x - 1, x + 1, x, x}, ny[4] = {y, y, y - 1, y + 1};
      for (int k = 0; k < 4; ++k)
        if (nx[k] >= 0 && ny[k] >= 0 && nx[k] < w && ny[k] < h &&
            std::abs(foreground_depth(nx[k], ny[k]) - z) < options.neighbour_depth_m)
          ++consistent;
      if (consistent < options.min_consistent_neighbours) continue;
      // Height of the foreground point above the background surface behind it (along the
      // surface normal, so an oblique view does not inflate it).
      const Eigen::Vector3f d = foreground_world(x, y) - background.vertices(x, y);
      const float height = std::abs(background.normals(x, y).dot(d));
      distance(x, y) = height;
      touch(x, y) = height < options.contact_distance_m ? 1 : 0;
    }
  });
}

void ExtractTouchCandidates(ImageView<const uint8_t> touch, ImageView<const float> distance,
                            ImageView<const float> depth, const fusion::ModelMaps& background,
                            const ForegroundMask& foreground,
                            ImageView<const Eigen::Vector3f> foreground_world,
                            const TouchOptions& options, float pixel_scale,
                            std::vector<input::TouchCandidate>& candidates,
                            Image<int32_t>& labels, ComponentScratch& scratch) {
  std::vector<int> sizes;
  LabelComponents(touch, depth, options.max_depth_jump_m, labels, sizes, scratch);
  // Foreground components: centroid and reach (largest distance of a point from it).
  const std::size_t nc = foreground.sizes.size();
  std::vector<Eigen::Vector3d> centroid(nc, Eigen::Vector3d::Zero());
  std::vector<int> count(nc, 0);
  std::vector<float> reach(nc, 0.f);
  const bool have_fg = foreground.labels.width() == labels.width() &&
                       foreground.labels.height() == labels.height();
  if (have_fg) {
    for (int y = 0; y < labels.height(); ++y)
      for (int x = 0; x < labels.width(); ++x) {
        const int32_t c = foreground.labels(x, y);
        if (c < 0 || foreground_world(x, y).isZero()) continue;
        centroid[c] += foreground_world(x, y).cast<double>();
        ++count[c];
      }
    for (std::size_t c = 0; c < nc; ++c)
      if (count[c]) centroid[c] /= count[c];
    for (int y = 0; y < labels.height(); ++y)
      for (int x = 0; x < labels.width(); ++x) {
        const int32_t c = foreground.labels(x, y);
        if (c < 0 || foreground_world(x, y).isZero()) continue;
        reach[c] = std::max(reach[c], static_cast<float>(
                                          (foreground_world(x, y).cast<double>() - centroid[c]).norm()));
      }
  }
  struct Acc {
    Eigen::Vector3d p = Eigen::Vector3d::Zero(), n = Eigen::Vector3d::Zero();
    Eigen::Vector2d px = Eigen::Vector2d::Zero();
    std::vector<float> distances;
    int component = -1;
    float extent = 0;  // the patch's largest distance from its component's centroid
  };
  std::vector<Acc> acc(sizes.size());
  for (int y = 0; y < labels.height(); ++y)
    for (int x = 0; x < labels.width(); ++x) {
      const int32_t c = labels(x, y);
      if (c < 0 || sizes[c] < options.min_contact_px) continue;
      Acc& a = acc[c];
      a.p += background.vertices(x, y).cast<double>();
      a.n += background.normals(x, y).cast<double>();
      a.px += Eigen::Vector2d(x, y);
      a.distances.push_back(distance(x, y));
      if (have_fg) {
        const int32_t fc = foreground.labels(x, y);
        if (fc >= 0 && count[fc] > 0) {
          a.component = fc;
          a.extent = std::max(a.extent, static_cast<float>(
              (foreground_world(x, y).cast<double>() - centroid[fc]).norm()));
        }
      }
    }
  candidates.clear();
  for (std::size_t c = 0; c < sizes.size(); ++c) {
    if (sizes[c] < options.min_contact_px) continue;
    Acc& a = acc[c];
    // Only extremities of a foreground component are fingertips.
    if (have_fg && (a.component < 0 || a.extent < options.extremity_ratio * reach[a.component]))
      continue;
    // The top of the finger around the patch decides contact (see TouchOptions).
    // The patch's low-percentile height decides contact.
    std::vector<float>& h = a.distances;
    const std::size_t q = static_cast<std::size_t>(options.touch_percentile * (h.size() - 1));
    std::nth_element(h.begin(), h.begin() + q, h.end());
    const float low = h[q];
    if (!(low < options.touch_distance_m)) continue;
    input::TouchCandidate t;
    t.position = (a.p / sizes[c]).cast<float>();
    t.normal = a.n.norm() > 0 ? Eigen::Vector3f(a.n.normalized().cast<float>()) : Eigen::Vector3f::UnitZ();
    // Pixel centres map to full resolution as (x + 0.5) * scale - 0.5.
    t.pixel = (((a.px / sizes[c]).array() + 0.5).cast<float>() * pixel_scale - 0.5f).matrix();
    t.height_m = low;
    t.area_px = sizes[c];
    candidates.push_back(t);
  }
}

}  // namespace ff::interact
