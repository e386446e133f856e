// AR compositing on the reconstruction (thesis 5.2.1, Figs. 5.6 and 5.12).
//
// Virtual meshes are rendered with the tracked camera pose into off-screen vertex / normal /
// colour maps (a z-buffered rasteriser); per pixel, whichever of the real model's raycast and
// the virtual maps is nearer wins, so real geometry occludes virtual objects and vice versa.
// Lighting: Lambert from a point light plus ambient; a secondary ray from each shaded point
// toward the light is tested against both worlds (the real TSDF by sphere tracing, the virtual
// triangles exactly), so virtual objects cast shadows on the real scene and real geometry on
// virtual objects. Optional one-bounce reflection on virtual surfaces picks up the real scene,
// including parts the camera does not see. Units: metres, world frame of the fusion volume.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "ff/core/image.h"
#include "ff/core/intrinsics.h"
#include "ff/core/mesh.h"
#include "ff/core/rigid3.h"
#include "ff/fusion/raycast.h"
#include "ff/fusion/tsdf_volume.h"

namespace ff::interact {

struct VirtualObject {
  Mesh mesh;                       // triangles in the object frame
  Rigid3d world_from_object;
  Rgb8 color{90, 160, 230};
  float reflectivity = 0;          // 0..1: share of the one-bounce reflection in the colour
};

/// Rendered virtual layer: world-frame points and normals, colour, camera depth (0 = none) and
/// which object each pixel shows (-1 = none).
struct VirtualMaps {
  VertexMap vertices;
  NormalMap normals;
  Image<float> depth;
  Image<int32_t> object;
};

struct ArOptions {
  Eigen::Vector3f light_position = Eigen::Vector3f(0.5f, -1.0f, 0.0f);  // world frame, metres
  float ambient = 0.3f;            // shading of surfaces facing away or in shadow
  bool shadows = true;
  bool reflections = true;
  float shadow_bias_m = 0.01f;     // secondary rays start this far off the surface (no acne)
  float max_ray_m = 4.0f;          // secondary rays give up here
  Rgb8 real_albedo{200, 200, 200}; // grey of the real model where there is no colour image
  void Check() const;
};

/// Z-buffered rasterisation of `objects` from world_from_cam (pinhole `intrinsics`).
void RenderVirtual(const std::vector<VirtualObject>& objects, const Intrinsics& intrinsics,
                   const Rigid3d& world_from_cam, VirtualMaps& out);

/// Distance along the unit ray o + t d to the first triangle of `objects`, or +inf.
float IntersectVirtual(const std::vector<VirtualObject>& objects, const Eigen::Vector3f& o,
                       const Eigen::Vector3f& d, float max_t);
/// Distance along the unit ray to the first zero crossing of the real TSDF (sphere tracing of
/// trilinear samples), or +inf.
float IntersectReal(const fusion::TsdfVolume& volume, float truncation_m, const Eigen::Vector3f& o,
                    const Eigen::Vector3f& d, float max_t);

/// The composite: nearer of `real` (the model raycast from the same pose and intrinsics) and
/// `virt`, shaded with shadows (and reflections). `color` (optional, same size, registered)
/// replaces the real model's grey albedo. Out: 8-bit RGB of the maps' size.
void Composite(const fusion::TsdfVolume& volume, float truncation_m, const fusion::ModelMaps& real,
               const VirtualMaps& virt, const std::vector<VirtualObject>& objects,
               const ArOptions& options, const Image<Rgb8>* color, Image<Rgb8>& out);

/// A UV sphere (radius, segments) and an axis-aligned box (full extents), centred at the origin.
Mesh SphereMesh(float radius, int segments = 32);
Mesh CuboidMesh(const Eigen::Vector3f& extents);

}  // namespace ff::interact
