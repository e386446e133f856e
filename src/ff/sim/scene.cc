#include "ff/sim/scene.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>

#include <nlohmann/json.hpp>

#include "ff/core/error.h"
#include "ff/io/json.h"
#include "ff/io/obj.h"
#include "ff/io/ply.h"

namespace ff::sim {
namespace {

using Eigen::Vector3d;
using Eigen::Vector3f;

void AddQuad(Mesh& m, const Vector3f& a, const Vector3f& b, const Vector3f& c,
             const Vector3f& d) {
  const int i = static_cast<int>(m.vertices.size());
  m.vertices.insert(m.vertices.end(), {a, b, c, d});
  m.faces.emplace_back(i, i + 1, i + 2);
  m.faces.emplace_back(i, i + 2, i + 3);
}

Rigid3d Translation(double x, double y, double z) {
  return Rigid3d(Eigen::Quaterniond::Identity(), Vector3d(x, y, z));
}
Rigid3d YawAt(double yaw, double x, double y, double z) {
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Vector3d::UnitZ())), Vector3d(x, y, z));
}

Material Mat(float r, float g, float b, float checker = 0) {
  Material m;
  m.albedo = Vector3f(r, g, b);
  m.checker_m = checker;
  return m;
}

}  // namespace

void Material::Check() const {
  FF_CHECK((albedo.array() >= 0).all() && (albedo.array() <= 1).all(),
           "material albedo must lie in [0, 1]");
  FF_CHECK(ir_reflectance >= 0 && ir_reflectance <= 1, "material ir_reflectance must lie in [0, 1]");
  FF_CHECK(checker_m >= 0 && std::isfinite(checker_m), "material checker_m must be >= 0");
}

Rigid3d SceneObject::PoseAt(double t) const {
  if (trajectory.empty()) return world_from_object;
  if (t <= trajectory.front().t) return trajectory.front().world_from_object;
  if (t >= trajectory.back().t) return trajectory.back().world_from_object;
  auto it = std::upper_bound(trajectory.begin(), trajectory.end(), t,
                             [](double v, const ObjectKeyframe& k) { return v < k.t; });
  const ObjectKeyframe& b = *it;
  const ObjectKeyframe& a = *(it - 1);
  const double s = (t - a.t) / std::max(b.t - a.t, 1e-12);
  return Rigid3d::Interpolate(a.world_from_object, b.world_from_object, s);
}

Mesh BoxMesh(const Vector3d& extents) {
  const Vector3f h = (0.5 * extents).cast<float>();
  Mesh m;
  auto P = [&](float sx, float sy, float sz) { return Vector3f(sx * h.x(), sy * h.y(), sz * h.z()); };
  AddQuad(m, P(-1, -1, 1), P(1, -1, 1), P(1, 1, 1), P(-1, 1, 1));      // +z
  AddQuad(m, P(-1, -1, -1), P(-1, 1, -1), P(1, 1, -1), P(1, -1, -1));  // -z
  AddQuad(m, P(1, -1, -1), P(1, 1, -1), P(1, 1, 1), P(1, -1, 1));      // +x
  AddQuad(m, P(-1, -1, -1), P(-1, -1, 1), P(-1, 1, 1), P(-1, 1, -1));  // -x
  AddQuad(m, P(-1, 1, -1), P(-1, 1, 1), P(1, 1, 1), P(1, 1, -1));      // +y
  AddQuad(m, P(-1, -1, -1), P(1, -1, -1), P(1, -1, 1), P(-1, -1, 1));  // -y
  return m;
}

Mesh CylinderMesh(double radius, double height, int segments) {
  Mesh m;
  const float r = static_cast<float>(radius), h = static_cast<float>(height / 2);
  const int top_c = 0, bottom_c = 1;
  m.vertices.emplace_back(0, 0, h);
  m.vertices.emplace_back(0, 0, -h);
  for (int i = 0; i < segments; ++i) {
    const double a = 2 * M_PI * i / segments;
    const float c = r * static_cast<float>(std::cos(a)), s = r * static_cast<float>(std::sin(a));
    m.vertices.emplace_back(c, s, h);
    m.vertices.emplace_back(c, s, -h);
  }
  for (int i = 0; i < segments; ++i) {
    const int j = (i + 1) % segments;
    const int t0 = 2 + 2 * i, b0 = t0 + 1, t1 = 2 + 2 * j, b1 = t1 + 1;
    m.faces.emplace_back(top_c, t0, t1);
    m.faces.emplace_back(bottom_c, b1, b0);
    m.faces.emplace_back(b0, b1, t1);
    m.faces.emplace_back(b0, t1, t0);
  }
  return m;
}

Mesh BowlMesh(double radius, double thickness, int segments) {
  // Rings of latitude from the rim (polar angle 90 deg) to the bottom pole, outer then inner.
  Mesh m;
  const int rings = segments / 4;
  auto shell = [&](double r, bool outward) {
    const int base = static_cast<int>(m.vertices.size());
    for (int k = 0; k <= rings; ++k) {
      const double polar = M_PI / 2 * (1.0 - static_cast<double>(k) / rings);  // 90..0 deg
      for (int i = 0; i < segments; ++i) {
        const double a = 2 * M_PI * i / segments;
        m.vertices.emplace_back(static_cast<float>(r * std::sin(polar) * std::cos(a)),
                                static_cast<float>(r * std::sin(polar) * std::sin(a)),
                                static_cast<float>(radius - r * std::cos(polar)));
      }
    }
    for (int k = 0; k < rings; ++k) {
      for (int i = 0; i < segments; ++i) {
        const int j = (i + 1) % segments;
        const int a0 = base + k * segments + i, a1 = base + k * segments + j;
        const int b0 = a0 + segments, b1 = a1 + segments;
        if (outward) {
          m.faces.emplace_back(a0, b0, b1);
          m.faces.emplace_back(a0, b1, a1);
        } else {
          m.faces.emplace_back(a0, b1, b0);
          m.faces.emplace_back(a0, a1, b1);
        }
      }
    }
    return base;
  };
  const int outer = shell(radius, true);
  const int inner = shell(radius - thickness, false);
  for (int i = 0; i < segments; ++i) {  // rim joins the two shells' first rings
    const int j = (i + 1) % segments;
    m.faces.emplace_back(outer + i, inner + j, inner + i);
    m.faces.emplace_back(outer + i, outer + j, inner + j);
  }
  return m;
}

void AppendMesh(Mesh& dst, const Mesh& src, const Rigid3d& dst_from_src) {
  const int base = static_cast<int>(dst.vertices.size());
  const Rigid3f t = dst_from_src.cast<float>();
  for (const auto& v : src.vertices) dst.vertices.push_back(t * v);
  for (const auto& f : src.faces) dst.faces.push_back(f + Eigen::Vector3i::Constant(base));
}

int Scene::AddObject(SceneObject object) {
  objects_.push_back(std::move(object));
  return static_cast<int>(objects_.size()) - 1;
}

int Scene::AddPlane(const Rigid3d& world_from_object, double size_x, double size_y,
                    const Material& material, uint16_t id, const std::string& name) {
  FF_CHECK(size_x > 0 && size_y > 0, "plane '", name, "': size must be positive");
  SceneObject o;
  o.name = name;
  o.id = id;
  o.material = material;
  o.world_from_object = world_from_object;
  const float hx = static_cast<float>(size_x / 2), hy = static_cast<float>(size_y / 2);
  AddQuad(o.mesh, Vector3f(-hx, -hy, 0), Vector3f(hx, -hy, 0), Vector3f(hx, hy, 0),
          Vector3f(-hx, hy, 0));
  return AddObject(std::move(o));
}

int Scene::AddBox(const Rigid3d& world_from_object, const Vector3d& extents,
                  const Material& material, uint16_t id, const std::string& name) {
  FF_CHECK((extents.array() > 0).all(), "box '", name, "': extents must be positive");
  SceneObject o;
  o.name = name;
  o.id = id;
  o.material = material;
  o.world_from_object = world_from_object;
  o.mesh = BoxMesh(extents);
  return AddObject(std::move(o));
}

int Scene::AddSphere(const Vector3d& center, double radius, const Material& material,
                     uint16_t id, const std::string& name) {
  FF_CHECK(radius > 0, "sphere '", name, "': radius must be positive");
  SceneObject o;
  o.name = name;
  o.id = id;
  o.material = material;
  o.world_from_object = Translation(center.x(), center.y(), center.z());
  o.spheres.emplace_back(0.f, 0.f, 0.f, static_cast<float>(radius));
  return AddObject(std::move(o));
}

int Scene::AddCylinder(const Rigid3d& world_from_object, double radius, double height,
                       const Material& material, uint16_t id, const std::string& name) {
  FF_CHECK(radius > 0 && height > 0, "cylinder '", name, "': radius and height must be positive");
  SceneObject o;
  o.name = name;
  o.id = id;
  o.material = material;
  o.world_from_object = world_from_object;
  o.mesh = CylinderMesh(radius, height);
  return AddObject(std::move(o));
}

int Scene::AddCapsule(const Vector3d& a, const Vector3d& b, double radius,
                      const Material& material, uint16_t id, const std::string& name) {
  const double len = (b - a).norm();
  FF_CHECK(radius > 0 && len > 0, "capsule '", name, "': radius and length must be positive");
  SceneObject o;
  o.name = name;
  o.id = id;
  o.material = material;
  const Eigen::Quaterniond q = Eigen::Quaterniond::FromTwoVectors(Vector3d::UnitZ(), b - a);
  o.world_from_object = Rigid3d(q, 0.5 * (a + b));
  Mesh side = CylinderMesh(radius, len);
  // Keep the tube only (the caps are inside the end spheres anyway, but would cut them).
  o.mesh = side;
  o.spheres.emplace_back(0.f, 0.f, static_cast<float>(len / 2), static_cast<float>(radius));
  o.spheres.emplace_back(0.f, 0.f, static_cast<float>(-len / 2), static_cast<float>(radius));
  return AddObject(std::move(o));
}

int Scene::AddMesh(const Mesh& mesh, const Rigid3d& world_from_object, const Material& material,
                   uint16_t id, const std::string& name) {
  FF_CHECK(!mesh.faces.empty(), "mesh '", name, "' has no faces");
  SceneObject o;
  o.name = name;
  o.id = id;
  o.material = material;
  o.world_from_object = world_from_object;
  o.mesh.vertices = mesh.vertices;
  o.mesh.faces = mesh.faces;
  return AddObject(std::move(o));
}

void Scene::SetTrajectory(int index, std::vector<ObjectKeyframe> keyframes) {
  FF_CHECK(index >= 0 && index < static_cast<int>(objects_.size()), "SetTrajectory: no object ",
           index);
  FF_CHECK(!keyframes.empty(), "SetTrajectory: object '", objects_[index].name,
           "' needs at least one keyframe");
  std::stable_sort(keyframes.begin(), keyframes.end(),
                   [](const ObjectKeyframe& a, const ObjectKeyframe& b) { return a.t < b.t; });
  objects_[index].trajectory = std::move(keyframes);
}

void Scene::Bounds(Vector3d& min, Vector3d& max) const {
  min = Vector3d::Constant(1e30);
  max = Vector3d::Constant(-1e30);
  for (const auto& o : objects_) {
    const Rigid3d pose = o.PoseAt(o.is_moving() ? o.trajectory.front().t : 0.0);
    for (const auto& v : o.mesh.vertices) {
      const Vector3d p = pose * v.cast<double>();
      min = min.cwiseMin(p);
      max = max.cwiseMax(p);
    }
    for (const auto& s : o.spheres) {
      const Vector3d c = pose * s.head<3>().cast<double>();
      min = min.cwiseMin(c - Vector3d::Constant(s.w()));
      max = max.cwiseMax(c + Vector3d::Constant(s.w()));
    }
  }
}

void Scene::Check() const {
  FF_CHECK(!objects_.empty(), "scene has no objects");
  for (const auto& o : objects_) {
    FF_CHECK(o.id != 0, "scene object '", o.name, "': id 0 is reserved for 'nothing'");
    FF_CHECK(!o.mesh.faces.empty() || !o.spheres.empty(), "scene object '", o.name,
             "' has no geometry");
    for (const auto& f : o.mesh.faces) {
      FF_CHECK((f.array() >= 0).all() && (f.array() < static_cast<int>(o.mesh.vertices.size())).all(),
               "scene object '", o.name, "': face index out of range");
    }
    try {
      o.material.Check();
    } catch (const Error& e) {
      Fail("scene object '", o.name, "': ", e.what());
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Built-in scenes.

namespace {

// Desk furniture shared by `room` and `desk`: a table top (top surface at z = 0.75) centred at
// (cx, cy), and what stands on it. Object ids start at `id`.
uint16_t AddDeskAndObjects(Scene& s, double cx, double cy, uint16_t id, bool legs) {
  const double top = 0.75;
  s.AddBox(Translation(cx, cy, top - 0.02), Vector3d(1.4, 0.8, 0.04), Mat(0.55f, 0.38f, 0.22f, 0.1f),
           id++, "desk_top");
  if (legs) {
    SceneObject l;
    l.name = "desk_legs";
    l.id = id++;
    l.material = Mat(0.25f, 0.25f, 0.27f);
    for (int sx : {-1, 1})
      for (int sy : {-1, 1})
        AppendMesh(l.mesh, BoxMesh(Vector3d(0.05, 0.05, top - 0.04)),
                   Translation(cx + sx * 0.64, cy + sy * 0.34, (top - 0.04) / 2));
    // A modesty panel at the back between the rear legs.
    AppendMesh(l.mesh, BoxMesh(Vector3d(1.2, 0.02, 0.4)), Translation(cx, cy + 0.34, top - 0.25));
    s.AddObject(std::move(l));
  }
  // Keyboard: a flat box with a raised key block.
  {
    SceneObject k;
    k.name = "keyboard";
    k.id = id++;
    k.material = Mat(0.15f, 0.15f, 0.17f);
    AppendMesh(k.mesh, BoxMesh(Vector3d(0.45, 0.15, 0.02)), Translation(0, 0, 0.01));
    AppendMesh(k.mesh, BoxMesh(Vector3d(0.40, 0.11, 0.012)), Translation(0, 0.005, 0.026));
    k.world_from_object = YawAt(0.05, cx - 0.05, cy - 0.18, top);
    s.AddObject(std::move(k));
  }
  // Monitor: stand, neck, slanted screen.
  {
    SceneObject mo;
    mo.name = "monitor";
    mo.id = id++;
    mo.material = Mat(0.1f, 0.1f, 0.12f);
    AppendMesh(mo.mesh, BoxMesh(Vector3d(0.22, 0.16, 0.015)), Translation(0, 0, 0.0075));
    AppendMesh(mo.mesh, BoxMesh(Vector3d(0.05, 0.03, 0.25)), Translation(0, 0.02, 0.13));
    AppendMesh(mo.mesh, BoxMesh(Vector3d(0.60, 0.04, 0.36)),
               Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(-0.12, Vector3d::UnitX())),
                       Vector3d(0, 0, 0.38)));
    mo.world_from_object = YawAt(-0.1, cx + 0.05, cy + 0.22, top);
    s.AddObject(std::move(mo));
  }
  // Teapot-like shape: squashed body (exact sphere + a base cylinder), lid knob, spout, handle.
  {
    SceneObject t;
    t.name = "teapot";
    t.id = id++;
    t.material = Mat(0.85f, 0.82f, 0.75f);
    t.spheres.emplace_back(0.f, 0.f, 0.075f, 0.075f);
    t.spheres.emplace_back(0.f, 0.f, 0.16f, 0.015f);  // knob
    AppendMesh(t.mesh, CylinderMesh(0.06, 0.02, 32), Translation(0, 0, 0.01));
    AppendMesh(t.mesh, CylinderMesh(0.035, 0.02, 32), Translation(0, 0, 0.145));  // lid
    // Spout: a slanted thin cylinder leaving the body toward +x.
    AppendMesh(t.mesh, CylinderMesh(0.012, 0.11, 16),
               Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.9, Vector3d::UnitY())),
                       Vector3d(0.10, 0, 0.09)));
    // Handle: a ring of short cylinders on the -x side, in the x-z plane.
    for (int i = 0; i < 8; ++i) {
      const double a = M_PI / 2 + M_PI * (i + 0.5) / 8;
      const Vector3d c(-0.075 + 0.045 * std::cos(a), 0, 0.085 + 0.045 * std::sin(a));
      AppendMesh(t.mesh, CylinderMesh(0.008, 0.022, 12),
                 Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(-a, Vector3d::UnitY())), c));
    }
    t.world_from_object = YawAt(0.4, cx + 0.45, cy - 0.05, top);
    s.AddObject(std::move(t));
  }
  // Books: a stack of three and one leaning.
  {
    SceneObject b;
    b.name = "books";
    b.id = id++;
    b.material = Mat(0.6f, 0.15f, 0.12f, 0.05f);
    AppendMesh(b.mesh, BoxMesh(Vector3d(0.24, 0.17, 0.035)), Translation(0, 0, 0.0175));
    AppendMesh(b.mesh, BoxMesh(Vector3d(0.22, 0.16, 0.03)), YawAt(0.2, 0.01, 0, 0.05));
    AppendMesh(b.mesh, BoxMesh(Vector3d(0.20, 0.14, 0.04)), YawAt(-0.15, -0.01, 0.01, 0.085));
    AppendMesh(b.mesh, BoxMesh(Vector3d(0.03, 0.16, 0.23)),
               Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.35, Vector3d::UnitY())),
                       Vector3d(0.19, 0, 0.11)));
    b.world_from_object = YawAt(-0.3, cx - 0.5, cy + 0.1, top);
    s.AddObject(std::move(b));
  }
  // Bowl.
  {
    SceneObject bo;
    bo.name = "bowl";
    bo.id = id++;
    bo.material = Mat(0.3f, 0.5f, 0.75f);
    bo.mesh = BowlMesh(0.08, 0.006);
    bo.world_from_object = Translation(cx + 0.25, cy - 0.25, top);
    s.AddObject(std::move(bo));
  }
  // A mug: cylinder + ball, small.
  s.AddCylinder(Translation(cx - 0.35, cy - 0.22, top + 0.05), 0.04, 0.1, Mat(0.9f, 0.9f, 0.3f), id++,
                "mug");
  return id;
}

Scene RoomScene() {
  Scene s;
  uint16_t id = 1;
  // Room 4 m (x) by 5 m (y) by 2.6 m (z), floor at z = 0.
  const double hx = 2.0, hy = 2.5, hz = 2.6;
  auto Q = [](double angle, const Vector3d& axis) {
    return Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis));
  };
  s.AddPlane(Rigid3d(Eigen::Quaterniond::Identity(), Vector3d(0, 0, 0)), 2 * hx, 2 * hy,
             Mat(0.5f, 0.45f, 0.4f, 0.25f), id++, "floor");
  s.AddPlane(Rigid3d(Q(M_PI, Vector3d::UnitX()), Vector3d(0, 0, hz)), 2 * hx, 2 * hy,
             Mat(0.9f, 0.9f, 0.9f), id++, "ceiling");
  s.AddPlane(Rigid3d(Q(M_PI / 2, Vector3d::UnitX()), Vector3d(0, hy, hz / 2)), 2 * hx, hz,
             Mat(0.8f, 0.78f, 0.7f), id++, "wall_back");
  s.AddPlane(Rigid3d(Q(-M_PI / 2, Vector3d::UnitX()), Vector3d(0, -hy, hz / 2)), 2 * hx, hz,
             Mat(0.8f, 0.78f, 0.7f), id++, "wall_front");
  s.AddPlane(Rigid3d(Q(-M_PI / 2, Vector3d::UnitY()), Vector3d(hx, 0, hz / 2)), hz, 2 * hy,
             Mat(0.75f, 0.8f, 0.78f), id++, "wall_right");
  s.AddPlane(Rigid3d(Q(M_PI / 2, Vector3d::UnitY()), Vector3d(-hx, 0, hz / 2)), hz, 2 * hy,
             Mat(0.75f, 0.8f, 0.78f), id++, "wall_left");
  id = AddDeskAndObjects(s, 0.0, 0.6, id, /*legs=*/true);
  // Furniture along the walls: a cabinet, a shelf with boxes, a box on the floor, a chair.
  s.AddBox(YawAt(0, -1.55, 1.7, 0.6), Vector3d(0.8, 0.45, 1.2), Mat(0.45f, 0.3f, 0.2f), id++,
           "cabinet");
  s.AddBox(YawAt(0.3, 1.3, 1.2, 0.2), Vector3d(0.5, 0.4, 0.4), Mat(0.7f, 0.55f, 0.3f, 0.08f), id++,
           "floor_box");
  s.AddBox(YawAt(-0.2, 1.35, 1.25, 0.55), Vector3d(0.3, 0.25, 0.3), Mat(0.3f, 0.6f, 0.35f), id++,
           "small_box");
  {
    SceneObject c;
    c.name = "chair";
    c.id = id++;
    c.material = Mat(0.2f, 0.3f, 0.55f);
    AppendMesh(c.mesh, BoxMesh(Vector3d(0.45, 0.45, 0.06)), Translation(0, 0, 0.45));
    AppendMesh(c.mesh, BoxMesh(Vector3d(0.45, 0.05, 0.45)), Translation(0, -0.2, 0.72));
    for (int sx : {-1, 1})
      for (int sy : {-1, 1})
        AppendMesh(c.mesh, BoxMesh(Vector3d(0.04, 0.04, 0.42)), Translation(sx * 0.2, sy * 0.2, 0.21));
    c.world_from_object = YawAt(0.25, 0.45, -0.05, 0);
    s.AddObject(std::move(c));
  }
  s.AddSphere(Vector3d(-1.2, 0.3, 0.25), 0.25, Mat(0.8f, 0.3f, 0.3f), id++, "ball");
  s.AddCylinder(Translation(1.5, -0.6, 0.5), 0.15, 1.0, Mat(0.4f, 0.4f, 0.45f), id++, "bin");
  s.light_position = Vector3d(0.5, -0.8, 2.4);
  return s;
}

Scene DeskScene() {
  Scene s;
  uint16_t id = 1;
  // A floor far below so every ray that misses the table still measures something.
  s.AddPlane(Rigid3d(), 4.0, 4.0, Mat(0.5f, 0.45f, 0.4f, 0.25f), id++, "floor");
  id = AddDeskAndObjects(s, 0.0, 0.0, id, /*legs=*/true);
  s.light_position = Vector3d(0.3, -0.6, 2.0);
  return s;
}

// --- JSON scene files ---

using nlohmann::json;

[[noreturn]] void JsonFail(const std::string& file, const std::string& key, const std::string& msg) {
  Fail(file, ": key '", key, "': ", msg);
}

const json& Require(const json& j, const std::string& key, const std::string& file,
                    const std::string& where) {
  if (!j.contains(key)) Fail(file, ": ", where, ": missing key '", key, "'");
  return j.at(key);
}

double Number(const json& j, const std::string& file, const std::string& key) {
  if (!j.is_number()) JsonFail(file, key, "expected a number");
  const double v = j.get<double>();
  if (!std::isfinite(v)) JsonFail(file, key, "not finite");
  return v;
}

Eigen::VectorXd Vec(const json& j, int n, const std::string& file, const std::string& key) {
  if (!j.is_array() || static_cast<int>(j.size()) != n)
    JsonFail(file, key, "expected an array of " + std::to_string(n) + " numbers");
  Eigen::VectorXd v(n);
  for (int i = 0; i < n; ++i) v[i] = Number(j[i], file, key);
  return v;
}

Rigid3d PoseFromJson(const json& j, const std::string& file, const std::string& where) {
  Vector3d p = Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  if (j.contains("position")) p = Vec(j["position"], 3, file, where + ".position");
  if (j.contains("rotation_wxyz")) {
    const Eigen::VectorXd r = Vec(j["rotation_wxyz"], 4, file, where + ".rotation_wxyz");
    if (r.norm() < 1e-9) JsonFail(file, where + ".rotation_wxyz", "zero quaternion");
    q = Eigen::Quaterniond(r[0], r[1], r[2], r[3]).normalized();
  }
  return Rigid3d(q, p);
}

void CheckKeys(const json& j, const std::set<std::string>& allowed, const std::string& file,
               const std::string& where) {
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (!allowed.count(it.key())) Fail(file, ": ", where, ": unknown key '", it.key(), "'");
  }
}

}  // namespace

std::vector<std::string> BuiltinSceneNames() { return {"desk", "room"}; }

Scene BuiltinScene(const std::string& name) {
  if (name == "room") return RoomScene();
  if (name == "desk") return DeskScene();
  Fail("unknown built-in scene '", name, "' (known: desk, room; or give a .json scene file)");
}

Scene LoadSceneJson(const std::string& path) {
  const json root = ReadJsonFile(path);
  if (!root.is_object()) Fail(path, ": expected a JSON object at the top level");
  CheckKeys(root, {"objects", "light_position", "base", "ambient"}, path, "scene");
  Scene scene;
  if (root.contains("base")) {
    if (!root["base"].is_string()) JsonFail(path, "base", "expected a string");
    try {
      scene = BuiltinScene(root["base"].get<std::string>());
    } catch (const Error& e) {
      JsonFail(path, "base", e.what());
    }
  }
  if (root.contains("light_position"))
    scene.light_position = Vec(root["light_position"], 3, path, "light_position");
  if (root.contains("ambient")) scene.ambient = static_cast<float>(Number(root["ambient"], path, "ambient"));
  const json& objects = Require(root, "objects", path, "scene");
  if (!objects.is_array()) JsonFail(path, "objects", "expected an array");
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const json& o = objects[i];
    const std::string where = "objects[" + std::to_string(i) + "]";
    if (!o.is_object()) Fail(path, ": ", where, ": expected an object");
    const json& type_j = Require(o, "type", path, where);
    if (!type_j.is_string()) JsonFail(path, where + ".type", "expected a string");
    const std::string type = type_j.get<std::string>();
    std::set<std::string> keys = {"type", "id", "name", "material", "trajectory", "position",
                                  "rotation_wxyz"};
    const std::string name = o.contains("name") && o["name"].is_string()
                                 ? o["name"].get<std::string>()
                                 : type + std::to_string(i);
    const double id_d = Number(Require(o, "id", path, where), path, where + ".id");
    if (id_d < 1 || id_d > 65535 || id_d != std::floor(id_d))
      JsonFail(path, where + ".id", "expected an integer in 1..65535");
    const uint16_t id = static_cast<uint16_t>(id_d);
    Material mat;
    if (o.contains("material")) {
      const json& m = o["material"];
      const std::string mw = where + ".material";
      if (!m.is_object()) JsonFail(path, mw, "expected an object");
      CheckKeys(m, {"albedo", "ir_reflectance", "retro_reflective", "checker_m"}, path, mw);
      if (m.contains("albedo")) mat.albedo = Vec(m["albedo"], 3, path, mw + ".albedo").cast<float>();
      if (m.contains("ir_reflectance"))
        mat.ir_reflectance = static_cast<float>(Number(m["ir_reflectance"], path, mw + ".ir_reflectance"));
      if (m.contains("checker_m"))
        mat.checker_m = static_cast<float>(Number(m["checker_m"], path, mw + ".checker_m"));
      if (m.contains("retro_reflective")) {
        if (!m["retro_reflective"].is_boolean()) JsonFail(path, mw + ".retro_reflective", "expected true or false");
        mat.retro_reflective = m["retro_reflective"].get<bool>();
      }
      try {
        mat.Check();
      } catch (const Error& e) {
        JsonFail(path, mw, e.what());
      }
    }
    const Rigid3d pose = PoseFromJson(o, path, where);
    auto positive = [&](const std::string& key) {
      const double v = Number(Require(o, key, path, where), path, where + "." + key);
      if (!(v > 0)) JsonFail(path, where + "." + key, "must be positive");
      return v;
    };
    int index = -1;
    if (type == "plane") {
      keys.insert("size");
      const Eigen::VectorXd sz = Vec(Require(o, "size", path, where), 2, path, where + ".size");
      if (!(sz.array() > 0).all()) JsonFail(path, where + ".size", "must be positive");
      index = scene.AddPlane(pose, sz[0], sz[1], mat, id, name);
    } else if (type == "box") {
      keys.insert("extents");
      const Vector3d e = Vec(Require(o, "extents", path, where), 3, path, where + ".extents");
      if (!(e.array() > 0).all()) JsonFail(path, where + ".extents", "must be positive");
      index = scene.AddBox(pose, e, mat, id, name);
    } else if (type == "sphere") {
      keys.insert("radius");
      index = scene.AddSphere(pose.translation(), positive("radius"), mat, id, name);
    } else if (type == "cylinder") {
      keys.insert({"radius", "height"});
      const double r = positive("radius");
      index = scene.AddCylinder(pose, r, positive("height"), mat, id, name);
    } else if (type == "capsule") {
      keys.insert({"a", "b", "radius"});
      const Vector3d a = Vec(Require(o, "a", path, where), 3, path, where + ".a");
      const Vector3d b = Vec(Require(o, "b", path, where), 3, path, where + ".b");
      if ((a - b).norm() <= 0) JsonFail(path, where + ".b", "must differ from a");
      index = scene.AddCapsule(a, b, positive("radius"), mat, id, name);
    } else if (type == "mesh") {
      keys.insert({"file", "scale"});
      const json& f = Require(o, "file", path, where);
      if (!f.is_string()) JsonFail(path, where + ".file", "expected a string");
      std::filesystem::path mp = f.get<std::string>();
      if (mp.is_relative()) mp = dir / mp;
      const std::string ext = mp.extension().string();
      Mesh mesh;
      if (ext == ".ply" || ext == ".PLY") {
        mesh = ReadPly(mp.string());
      } else if (ext == ".obj" || ext == ".OBJ") {
        mesh = ReadObj(mp.string());
      } else {
        JsonFail(path, where + ".file", "expected a .ply or .obj file, got '" + mp.string() + "'");
      }
      if (o.contains("scale")) {
        const double sc = Number(o["scale"], path, where + ".scale");
        if (!(sc > 0)) JsonFail(path, where + ".scale", "must be positive");
        for (auto& v : mesh.vertices) v *= static_cast<float>(sc);
      }
      if (mesh.faces.empty()) JsonFail(path, where + ".file", "mesh '" + mp.string() + "' has no faces");
      index = scene.AddMesh(mesh, pose, mat, id, name);
    } else {
      JsonFail(path, where + ".type",
               "unknown primitive '" + type + "' (known: plane, box, sphere, cylinder, capsule, mesh)");
    }
    CheckKeys(o, keys, path, where);
    if (o.contains("trajectory")) {
      const json& tr = o["trajectory"];
      const std::string tw = where + ".trajectory";
      if (!tr.is_array() || tr.empty()) JsonFail(path, tw, "expected a non-empty array of keyframes");
      std::vector<ObjectKeyframe> keyframes;
      for (std::size_t k = 0; k < tr.size(); ++k) {
        const std::string kw = tw + "[" + std::to_string(k) + "]";
        if (!tr[k].is_object()) JsonFail(path, kw, "expected an object");
        CheckKeys(tr[k], {"t", "position", "rotation_wxyz"}, path, kw);
        ObjectKeyframe kf;
        kf.t = Number(Require(tr[k], "t", path, kw), path, kw + ".t");
        // Keyframe poses replace the object's pose; a capsule's endpoints stay in its frame.
        const Rigid3d kp = PoseFromJson(tr[k], path, kw);
        kf.world_from_object =
            type == "capsule" ? kp * scene.objects()[index].world_from_object : kp;
        keyframes.push_back(kf);
      }
      scene.SetTrajectory(index, std::move(keyframes));
    }
  }
  try {
    scene.Check();
  } catch (const Error& e) {
    Fail(path, ": ", e.what());
  }
  return scene;
}

Scene LoadScene(const std::string& name_or_path) {
  for (const auto& n : BuiltinSceneNames())
    if (n == name_or_path) return BuiltinScene(n);
  if (std::filesystem::path(name_or_path).extension() == ".json") return LoadSceneJson(name_or_path);
  Fail("unknown scene '", name_or_path, "' (built-in: desk, room; or a .json scene file)");
}

}  // namespace ff::sim
