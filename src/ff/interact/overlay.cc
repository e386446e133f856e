#include "ff/interact/overlay.h"

#include <algorithm>
#include <cmath>

#include "ff/fusion/raycast.h"

namespace ff::interact {

void DrawDisc(Image<Rgb8>& image, float cx, float cy, float radius, Rgb8 color) {
  const int x0 = std::max(0, static_cast<int>(std::floor(cx - radius)));
  const int x1 = std::min(image.width() - 1, static_cast<int>(std::ceil(cx + radius)));
  const int y0 = std::max(0, static_cast<int>(std::floor(cy - radius)));
  const int y1 = std::min(image.height() - 1, static_cast<int>(std::ceil(cy + radius)));
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x)
      if ((x - cx) * (x - cx) + (y - cy) * (y - cy) <= radius * radius) image(x, y) = color;
}

void RenderInteractionOverlay(const InteractionPipeline& pipeline, const InteractionResult& result,
                              Image<Rgb8>& out) {
  fusion::ShadePhong(pipeline.model(), out);
  const Image<uint8_t>& mask = pipeline.foreground_mask();
  const VertexMap& fg = pipeline.foreground_vertices();
  const fusion::ModelMaps& fgm = pipeline.foreground().model_world();
  const Eigen::Vector3f eye = pipeline.world_from_cam().translation().cast<float>();
  const int w = std::min(out.width(), mask.width()), h = std::min(out.height(), mask.height());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!mask(x, y)) continue;
      // Shade the foreground in orange: Lambert from the camera using the volume's normal when
      // it has one here, else a flat tint of the live point.
      float shade = 0.8f;
      if (pipeline.foreground().active() && fgm.depth.width() == w && fgm.depth(x, y) > 0) {
        const Eigen::Vector3f l = (eye - fgm.vertices(x, y)).normalized();
        shade = 0.25f + 0.75f * std::max(0.f, fgm.normals(x, y).dot(l));
      } else if (fg(x, y).isZero()) {
        continue;
      }
      out(x, y) = Rgb8{static_cast<uint8_t>(255 * shade), static_cast<uint8_t>(150 * shade),
                       static_cast<uint8_t>(60 * shade)};
    }
  const float scale = 1.0f / (1 << pipeline.base_level());
  for (const input::TouchPoint& t : result.touches) {
    if (t.state == input::TouchState::kUp) continue;
    DrawDisc(out, (t.pixel.x() + 0.5f) * scale - 0.5f, (t.pixel.y() + 0.5f) * scale - 0.5f, 4,
             Rgb8{230, 30, 40});
  }
}

}  // namespace ff::interact
