// DepthCamera: renders exact depth, normals, object ids, hand part labels and a shaded colour
// image of a SceneTracer from a camera pose.
//
// Pinhole camera with Brown-Conrady distortion (ff::Intrinsics): pixel (u, v) of the distorted
// image sees the ray through Undistort((u - cx) / fx, (v - cy) / fy); ray directions are
// precomputed once with z = 1 in the camera frame, so Embree's hit distance is the depth z
// itself (exact to float precision). Camera frame: x right, y down, z forward; depth in metres,
// 0 = nothing hit. The colour image is registered to depth: albedo times Lambert shading from
// the scene's point light plus an ambient term (no shadows).
#pragma once

#include <cstdint>

#include <Eigen/Core>

#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"
#include "ff/sim/raycast.h"

namespace ff::sim {

/// One rendered view; buffers are reused between frames.
struct RenderedView {
  Image<float> depth;                 // exact z, metres, 0 = miss
  Image<Eigen::Vector3f> normal_cam;  // unit surface normal in the camera frame, facing the camera
  Image<uint16_t> object_id;          // 0 = miss
  Image<uint8_t> hand_part;           // HandPart, 0 = not the hand
  Image<Rgb8> color;                  // empty unless rendered with color
};

class DepthCamera {
 public:
  explicit DepthCamera(const Intrinsics& intrinsics);

  const Intrinsics& intrinsics() const { return intrinsics_; }
  /// Ray direction of pixel (x, y) in the camera frame, z = 1.
  Eigen::Vector3f ray(int x, int y) const { return rays_(x, y); }

  /// Renders `tracer` (at whatever time / hand it was set to) from world_from_cam.
  void Render(const SceneTracer& tracer, const Rigid3d& world_from_cam, RenderedView& out,
              bool with_color = true) const;

 private:
  Intrinsics intrinsics_;
  Image<Eigen::Vector3f> rays_;
};

}  // namespace ff::sim
