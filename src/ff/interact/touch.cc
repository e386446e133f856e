#include "ff/interact/touch.h"

#include <algorithm>
#include <limits>

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff::interact {

namespace {
constexpr float kTwoOverPi = 0.63661977f;  // mean of cos over a half circle
}  // namespace

const char* TouchPixelName(TouchPixel kind) {
  switch (kind) {
    case TouchPixel::kTouch: return "touch";
    case TouchPixel::kNoForeground: return "no_foreground";
    case TouchPixel::kNoBackground: return "no_background";
    case TouchPixel::kFlyer: return "flyer";
    case TouchPixel::kNoSurface: return "no_surface";
    case TouchPixel::kOffTangent: return "off_tangent";
    case TouchPixel::kTooFar: return "too_far";
  }
  return "unknown";
}

namespace {

// The TSDF's value and gradient at p (both in units of the truncation distance, per metre for
// the gradient). Differences one voxel either side; a side whose sample is clamped (beyond the
// truncation band, which is narrower across a surface seen obliquely) or unobserved gives way to
// the one-sided difference of the other.
bool TsdfAndGradient(const fusion::TsdfVolume& volume, const Eigen::Vector3f& p, float& f,
                     Eigen::Vector3f& g) {
  if (!volume.SampleTrilinear(p, f) || !(std::abs(f) < 0.95f)) return false;
  const float h = volume.voxel_size();
  for (int a = 0; a < 3; ++a) {
    Eigen::Vector3f e = Eigen::Vector3f::Zero();
    e[a] = h;
    float f1 = 0, f0 = 0;
    const bool ok1 = volume.SampleTrilinear(p + e, f1) && std::abs(f1) < 0.99f;
    const bool ok0 = volume.SampleTrilinear(p - e, f0) && std::abs(f0) < 0.99f;
    if (ok1 && ok0) {
      g[a] = (f1 - f0) / (2 * h);
    } else if (ok1 || ok0) {
      g[a] = ok1 ? (f1 - f) / h : (f - f0) / h;
    } else {
      return false;
    }
  }
  return g.norm() > 1e-6f;
}

}  // namespace

bool VolumeSurfaceDistance(const fusion::TsdfVolume& volume, const Eigen::Vector3f& p,
                           float& signed_distance_m, Eigen::Vector3f& normal) {
  // Newton steps to the zero crossing along the gradient: far from the surface the band's
  // clamping flattens and bends the gradient and the first step falls short or overshoots; the
  // next ones, nearer the crossing, correct it, and the crossing's own normal gives the gap.
  float f = 0;
  Eigen::Vector3f g;
  if (!TsdfAndGradient(volume, p, f, g)) return false;
  const float sign = f >= 0 ? 1.0f : -1.0f;
  Eigen::Vector3f q = p;
  normal = g.normalized();
  for (int it = 0; it < 4 && std::abs(f) >= 1e-3f; ++it) {
    // A step that lands outside the band or next to unobserved voxels (an overshoot behind a
    // steep surface) is halved until it does not.
    Eigen::Vector3f step = (f / g.squaredNorm()) * g;
    bool moved = false;
    for (int halving = 0; halving < 4 && !moved; ++halving, step *= 0.5f) {
      float f_next = 0;
      Eigen::Vector3f g_next;
      if (TsdfAndGradient(volume, q - step, f_next, g_next)) {
        q -= step;
        f = f_next;
        g = g_next;
        moved = true;
      }
    }
    if (!moved) break;
    normal = g.normalized();
  }
  if (!(std::abs(f) < 0.05f)) return false;  // no crossing reached
  // The gap to the tangent plane at the crossing: the path there need not be perpendicular.
  signed_distance_m = sign * std::abs(normal.dot(p - q));
  return true;
}

void ComputeTouchMap(ImageView<const Eigen::Vector3f> foreground_world,
                     ImageView<const float> foreground_depth, const fusion::ModelMaps& background,
                     const TouchOptions& options, TouchMap& map, const fusion::TsdfVolume* volume) {
  const int w = foreground_world.width(), h = foreground_world.height();
  FF_CHECK(background.depth.width() == w && background.depth.height() == h &&
               foreground_depth.width() == w && foreground_depth.height() == h,
           "ComputeTouchMap: foreground ", w, "x", h, " and background ",
           background.depth.width(), "x", background.depth.height(), " differ in size");
  map.touch.resize(w, h);
  map.reason.resize(w, h);
  map.distance.resize(w, h);
  map.surface_point.resize(w, h);
  map.surface_normal.resize(w, h);
  const int r = options.surface_search_px;
  const bool use_volume = volume != nullptr && options.volume_distance_fallback;
  ParallelFor(0, h, [&](int y) {
    for (int x = 0; x < w; ++x) {
      map.touch(x, y) = 0;
      map.distance(x, y) = std::numeric_limits<float>::max();
      uint8_t& why = map.reason(x, y);
      const float z = foreground_depth(x, y);
      why = static_cast<uint8_t>(TouchPixel::kNoForeground);
      if (!(z > 0)) continue;
      // The surface must be in the model behind the point too: where the background has a
      // hole (never seen, or only behind the user) the point is often a flying pixel beside a
      // silhouette of the scene, near a surface it does not touch.
      // Flying-pixel test: enough foreground neighbours at a consistent depth.
      int consistent = 0;
      const int nx[4] = {x - 1, x + 1, x, x}, ny[4] = {y, y, y - 1, y + 1};
      for (int k = 0; k < 4; ++k)
        if (nx[k] >= 0 && ny[k] >= 0 && nx[k] < w && ny[k] < h &&
            std::abs(foreground_depth(nx[k], ny[k]) - z) < options.neighbour_depth_m)
          ++consistent;
      const bool have_background = background.depth(x, y) > 0;
      if (!have_background && !use_volume) {
        why = static_cast<uint8_t>(TouchPixel::kNoBackground);
        continue;
      }
      why = static_cast<uint8_t>(TouchPixel::kFlyer);
      if (consistent < options.min_consistent_neighbours) continue;
      // The background vertex nearest to the foreground point (the background raycast sees
      // through the user, so the surface under a fingertip is there even where the finger
      // hides it from the camera).
      const Eigen::Vector3f p = foreground_world(x, y);
      float best = std::numeric_limits<float>::max();
      int bx = -1, by = -1;
      for (int v = std::max(0, y - r); v <= std::min(h - 1, y + r) && have_background; ++v)
        for (int u = std::max(0, x - r); u <= std::min(w - 1, x + r); ++u) {
          if (!(background.depth(u, v) > 0)) continue;
          const float d2 = (background.vertices(u, v) - p).squaredNorm();
          if (d2 < best) {
            best = d2;
            bx = u;
            by = v;
          }
        }
      // Distance to the tangent plane there (the vertex grid is a few mm coarse). The foot point
      // must lie near the vertex, else the plane is extrapolated too far. (Measuring such points
      // to the vertex itself instead found the last missed curved contact but let hovering
      // hands through: foreground points near steep surfaces are mostly not fingertips; see
      // docs/interaction.md.)
      float signed_gap = 0;
      Eigen::Vector3f n = Eigen::Vector3f::Zero();
      TouchPixel vertex_failure = !have_background ? TouchPixel::kNoBackground
                                  : bx < 0         ? TouchPixel::kNoSurface
                                                   : TouchPixel::kTouch;
      if (bx >= 0) {
        const Eigen::Vector3f& vertex = background.vertices(bx, by);
        n = background.normals(bx, by);
        signed_gap = n.dot(p - vertex);
        if ((p - signed_gap * n - vertex).norm() > options.max_tangent_offset_m)
          vertex_failure = TouchPixel::kOffTangent;
      }
      why = static_cast<uint8_t>(vertex_failure);
      if (vertex_failure != TouchPixel::kTouch &&
          !(use_volume && VolumeSurfaceDistance(*volume, p, signed_gap, n)))
        continue;
      const Eigen::Vector3f foot = p - signed_gap * n;
      const float gap = std::abs(signed_gap);
      map.surface_point(x, y) = foot;
      map.distance(x, y) = gap;
      map.surface_normal(x, y) = n;
      map.touch(x, y) = gap < options.contact_distance_m ? 1 : 0;
      why = static_cast<uint8_t>(map.touch(x, y) ? TouchPixel::kTouch : TouchPixel::kTooFar);
    }
  });
}

void ExtractTouchCandidates(const TouchMap& map, ImageView<const float> depth,
                            const ForegroundMask& foreground,
                            ImageView<const Eigen::Vector3f> foreground_world,
                            const Intrinsics& intrinsics, const TouchOptions& options,
                            float pixel_scale, std::vector<input::TouchCandidate>& candidates,
                            TouchScratch& s, const Eigen::Vector3f* camera_world) {
  Image<int32_t>& labels = s.labels;
  LabelComponents(map.touch, depth, options.max_depth_jump_m, labels, s.sizes, s.components);
  const int w = labels.width(), h = labels.height();
  const bool have_fg = foreground.labels.width() == w && foreground.labels.height() == h;
  s.patches.assign(s.sizes.size(), TouchScratch::Patch());
  int total = 0;
  for (std::size_t c = 0; c < s.sizes.size(); ++c) {
    s.patches[c].offset = total;
    if (s.sizes[c] >= options.min_contact_px) total += s.sizes[c];
  }
  s.distances.resize(total);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int32_t c = labels(x, y);
      if (c < 0 || s.sizes[c] < options.min_contact_px) continue;
      TouchScratch::Patch& a = s.patches[c];
      a.p += map.surface_point(x, y).cast<double>();
      a.n += map.surface_normal(x, y).cast<double>();
      a.q += foreground_world(x, y).cast<double>();
      a.px += Eigen::Vector2d(x, y);
      s.distances[a.offset + a.filled++] = map.distance(x, y);
      if (have_fg && foreground.labels(x, y) >= 0) a.component = foreground.labels(x, y);
    }
  candidates.clear();
  TouchDiagnostics& diag = s.diagnostics;
  diag = TouchDiagnostics();
  const float r2 = options.tip_radius_m * options.tip_radius_m;
  const float inv_fxfy = static_cast<float>(1.0 / (intrinsics.fx * intrinsics.fy));
  for (std::size_t c = 0; c < s.sizes.size(); ++c) {
    if (s.sizes[c] < options.min_contact_px) continue;
    ++diag.patches;
    const TouchScratch::Patch& a = s.patches[c];
    // The patch's low-percentile distance decides contact (see TouchOptions).
    float* d = s.distances.data() + a.offset;
    const std::size_t qi = static_cast<std::size_t>(options.touch_percentile * (a.filled - 1));
    std::nth_element(d, d + qi, d + a.filled);
    const float low = d[qi];
    if (!(low < options.touch_distance_m)) {
      ++diag.too_far;
      continue;
    }
    // The fingertip test: the foreground around the patch is narrow and to one side of it.
    if (have_fg && a.component < 0) {
      ++diag.no_component;
      continue;
    }
    const Eigen::Vector3f q = (a.q / s.sizes[c]).cast<float>();
    double area = 0;
    Eigen::Vector3d around = Eigen::Vector3d::Zero();
    int n_around = 0;
    const bool banded = options.position_band_m >= 0;
    const float band = low + options.position_band_m;
    Eigen::Vector3d pad = Eigen::Vector3d::Zero();
    int n_pad = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        if (banded && labels(x, y) == static_cast<int32_t>(c) && map.distance(x, y) <= band) {
          pad += map.surface_point(x, y).cast<double>();
          ++n_pad;
        }
        if (have_fg ? foreground.labels(x, y) != a.component : foreground_world(x, y).isZero())
          continue;
        const Eigen::Vector3f& f = foreground_world(x, y);
        if (f.isZero() || (f - q).squaredNorm() >= r2) continue;
        const float z = depth(x, y);
        area += z * z * inv_fxfy;
        around += f.cast<double>();
        ++n_around;
      }
    if (n_around == 0 || area > options.max_tip_area_m2) {
      ++diag.too_wide;
      continue;
    }
    const float offset = static_cast<float>((around / n_around - q.cast<double>()).norm());
    if (offset < options.min_tip_offset * options.tip_radius_m) {
      ++diag.centred;
      continue;
    }
    input::TouchCandidate t;
    // n_pad >= 1: the patch's pixel at its percentile distance is in the band.
    t.position = (banded && n_pad > 0 ? pad / n_pad : a.p / s.sizes[c]).cast<float>();
    t.normal = a.n.norm() > 0 ? Eigen::Vector3f(a.n.normalized().cast<float>())
                              : Eigen::Vector3f::UnitZ();
    if (camera_world != nullptr && options.fingertip_radius_m > 0) {
      // The seen points nearest the surface are the camera-facing half of the fingertip's rim;
      // the contact lies under the tip, behind them along the surface (see TouchOptions).
      const Eigen::Vector3f ray = t.position - *camera_world;
      const Eigen::Vector3f along = ray - ray.dot(t.normal) * t.normal;
      const float len = along.norm();
      if (len > 1e-6f * ray.norm())
        t.position += (kTwoOverPi * options.fingertip_radius_m / len) * along;
    }
    t.height_m = low;
    // Pixel centres map to full resolution as (x + 0.5) * scale - 0.5.
    t.pixel = (((a.px / s.sizes[c]).array() + 0.5).cast<float>() * pixel_scale - 0.5f).matrix();
    t.area_px = s.sizes[c];
    candidates.push_back(t);
    ++diag.candidates;
  }
}

}  // namespace ff::interact
