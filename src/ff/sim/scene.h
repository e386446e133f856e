// Scene: what the simulator renders. Rigid objects made of triangle meshes and exact spheres,
// each with a material and an object id; an object is static or moves along a keyframed
// trajectory. Built-in scenes (`room`, `desk`) need no data folder; JSON scene files give the rest.
//
// Units: metres, radians, seconds. World frame of the built-in scenes: z up, floor at z = 0.
// Poses are named by their frames: `world_from_object * x_in_object = x_in_world`.
//
// Primitives (all in the object's frame before `world_from_object`):
//   plane     a finite rectangle in the object's x-y plane, centred at the origin, normal +z
//   box       axis-aligned box centred at the origin with full extents (sx, sy, sz)
//   sphere    exact sphere (ray-cast analytically by Embree, not tessellated)
//   cylinder  axis along object z, centred at the origin, closed with caps (tessellated)
//   capsule   a tessellated cylinder between two points plus two exact end spheres
//   mesh      any triangle mesh (PLY / OBJ)
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "ff/core/mesh.h"
#include "ff/core/rigid3.h"

namespace ff::sim {

/// Surface properties. `albedo` feeds the colour image; the IR fields serve later sensors
/// (IR stereo, retro-reflective markers) and are carried unchanged today.
struct Material {
  Eigen::Vector3f albedo{0.7f, 0.7f, 0.7f};  // linear RGB reflectance in [0, 1]
  float ir_reflectance = 0.8f;               // diffuse IR reflectance in [0, 1]
  bool retro_reflective = false;             // retro-reflective tape / markers (ch. 3)
  float checker_m = 0;                       // > 0: solid checker texture of this cell size, m
                                             // (gives optical flow something to track)
  void Check() const;
};

/// A pose of a moving object at a time.
struct ObjectKeyframe {
  double t = 0;               // seconds
  Rigid3d world_from_object;  // pose at t
};

/// One rigid object: its geometry in the object frame, where it is, what it is made of.
struct SceneObject {
  std::string name;
  uint16_t id = 0;  // object id written to gt_object_id (0 = none, so use >= 1)
  Material material;
  Mesh mesh;                               // triangles in the object frame (may be empty)
  std::vector<Eigen::Vector4f> spheres;    // exact spheres (x, y, z, radius), object frame
  Rigid3d world_from_object;               // pose of a static object
  std::vector<ObjectKeyframe> trajectory;  // empty = static; else keyframes sorted by t

  bool is_moving() const { return !trajectory.empty(); }
  /// Pose at time t: `world_from_object` when static, else slerp/lerp between keyframes
  /// (clamped to the first/last keyframe outside their time span).
  Rigid3d PoseAt(double t) const;
};

/// A set of rigid objects plus a light for the colour image.
class Scene {
 public:
  /// Each Add* creates one object and returns its index in objects().
  int AddPlane(const Rigid3d& world_from_object, double size_x, double size_y,
               const Material& material, uint16_t id, const std::string& name = "plane");
  int AddBox(const Rigid3d& world_from_object, const Eigen::Vector3d& extents,
             const Material& material, uint16_t id, const std::string& name = "box");
  int AddSphere(const Eigen::Vector3d& center, double radius, const Material& material,
                uint16_t id, const std::string& name = "sphere");
  int AddCylinder(const Rigid3d& world_from_object, double radius, double height,
                  const Material& material, uint16_t id, const std::string& name = "cylinder");
  int AddCapsule(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double radius,
                 const Material& material, uint16_t id, const std::string& name = "capsule");
  int AddMesh(const Mesh& mesh, const Rigid3d& world_from_object, const Material& material,
              uint16_t id, const std::string& name = "mesh");
  /// Adds an object built by hand (e.g. several primitives merged into one id).
  int AddObject(SceneObject object);

  /// Makes object `index` move along `keyframes` (at least one, sorted by t here).
  void SetTrajectory(int index, std::vector<ObjectKeyframe> keyframes);

  const std::vector<SceneObject>& objects() const { return objects_; }
  std::vector<SceneObject>& mutable_objects() { return objects_; }

  /// Point light for Lambert shading of the colour image, world frame.
  Eigen::Vector3d light_position{0.5, -0.5, 2.4};
  float ambient = 0.25f;  // ambient fraction added to the Lambert term

  /// Axis-aligned bounds of all geometry at its static / first-keyframe pose.
  void Bounds(Eigen::Vector3d& min, Eigen::Vector3d& max) const;

  /// Throws ff::Error when an object is empty, has id 0, or a material is out of range.
  void Check() const;

 private:
  std::vector<SceneObject> objects_;
};

// Tessellated primitives in their own frame (also used to merge several into one object).
Mesh BoxMesh(const Eigen::Vector3d& extents);
Mesh CylinderMesh(double radius, double height, int segments = 48);
/// A bowl: an open hemispherical shell (outer radius, wall thickness) opening toward +z,
/// with a rim, bottom at z = 0.
Mesh BowlMesh(double radius, double thickness, int segments = 48);
/// Appends `src` transformed by `dst_from_src` to `dst`.
void AppendMesh(Mesh& dst, const Mesh& src, const Rigid3d& dst_from_src);

/// The built-in scenes: "room" (walls, floor, ceiling, a desk with a keyboard, a monitor, a
/// teapot-like shape, books and a bowl, boxes and a cabinet: 3-D structure in every direction
/// for ICP) and "desk" (a table top with a few objects for hand interaction, the table top at
/// z = 0.75 m). Throws ff::Error naming the scene and the known ones otherwise.
Scene BuiltinScene(const std::string& name);
std::vector<std::string> BuiltinSceneNames();

/// Loads a JSON scene:
///   {"objects": [{"type": "box", "id": 3, "name": "crate", "extents": [sx, sy, sz],
///                 "position": [x, y, z], "rotation_wxyz": [w, x, y, z],
///                 "material": {"albedo": [r, g, b], "ir_reflectance": 0.8,
///                              "retro_reflective": false, "checker_m": 0},
///                 "trajectory": [{"t": 0, "position": [...], "rotation_wxyz": [...]}]}, ...],
///    "light_position": [x, y, z], "base": "room"}
/// Types and their keys: plane (size [sx, sy]), box (extents), sphere (radius), cylinder
/// (radius, height), capsule (a, b, radius: endpoints instead of position), mesh (file, PLY or
/// OBJ, relative to the scene file; optional scale). `base` starts from a built-in scene.
/// Unknown types or keys, missing keys, and bad values throw ff::Error naming the file and key.
Scene LoadSceneJson(const std::string& path);

/// `name` when it is a built-in scene, else a JSON scene file path.
Scene LoadScene(const std::string& name_or_path);

}  // namespace ff::sim
