#include "ff/sim/raycast.h"

#include <embree3/rtcore.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>

#include "ff/core/error.h"
#include "ff/sim/hand_surface.h"

namespace ff::sim {
namespace {

using Eigen::Vector3f;

void ErrorCallback(void*, RTCError code, const char* str) {
  std::fprintf(stderr, "embree error %d: %s\n", static_cast<int>(code), str ? str : "");
}

// Per-geometry data a point query needs (vertices in the child scene's frame).
struct GeomData {
  enum Kind { kTriangles, kSpheres, kCurves } kind = kTriangles;
  int object_index = -1;  // -1 for the hand
  const float* vertices = nullptr;  // triangles: xyz stride 3 (float) ; spheres/curves: xyzr
  const unsigned* indices = nullptr;  // triangles: 3 per face; curves: segment start
};

// Closest point on triangle abc to p (Ericson, Real-Time Collision Detection 5.1.5).
Vector3f ClosestOnTriangle(const Vector3f& p, const Vector3f& a, const Vector3f& b,
                           const Vector3f& c) {
  const Vector3f ab = b - a, ac = c - a, ap = p - a;
  const float d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Vector3f bp = p - b;
  const float d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const float vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + d1 / (d1 - d3) * ab;
  const Vector3f cp = p - c;
  const float d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const float vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + d2 / (d2 - d6) * ac;
  const float va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b);
  const float denom = 1.f / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

struct PointQueryUser {
  const std::vector<GeomData>* geoms;
  float best;
  Vector3f closest = Vector3f::Zero();  // nearest surface point found so far (instance frame)
};

bool PointQueryCallback(RTCPointQueryFunctionArguments* args) {
  auto* user = static_cast<PointQueryUser*>(args->userPtr);
  const GeomData& g = (*user->geoms)[args->geomID];
  const Vector3f p(args->query->x, args->query->y, args->query->z);
  float d = std::numeric_limits<float>::infinity();
  Vector3f q = p;
  if (g.kind == GeomData::kTriangles) {
    const unsigned* f = g.indices + 3 * args->primID;
    const Vector3f a = Eigen::Map<const Vector3f>(g.vertices + 3 * f[0]);
    const Vector3f b = Eigen::Map<const Vector3f>(g.vertices + 3 * f[1]);
    const Vector3f c = Eigen::Map<const Vector3f>(g.vertices + 3 * f[2]);
    q = ClosestOnTriangle(p, a, b, c);
    d = (q - p).norm();
  } else if (g.kind == GeomData::kSpheres) {
    const float* s = g.vertices + 4 * args->primID;
    const Vector3f centre = Eigen::Map<const Vector3f>(s);
    const float r = (p - centre).norm();
    d = std::abs(r - s[3]);
    q = r > 0 ? (centre + (p - centre) * (s[3] / r)).eval() : (centre + Vector3f(0, 0, s[3])).eval();
  } else {
    return false;
  }
  if (d < user->best) {
    user->best = d;
    user->closest = q;
    args->query->radius = d;
    return true;
  }
  return false;
}

enum class InstanceKind { kStatic, kMoving, kHand };

struct Instance {
  InstanceKind kind = InstanceKind::kStatic;
  RTCScene child = nullptr;
  RTCGeometry geometry = nullptr;  // the instance geometry in the top scene
  unsigned top_id = 0;
  int object_index = -1;  // moving objects
  std::vector<GeomData> geoms;
  Eigen::Matrix3f rotation = Eigen::Matrix3f::Identity();  // world_from_instance
  Rigid3f instance_from_world;
};

// One Embree device for the process (a device is costly to create).
// The ISA is pinned to AVX2: on this project's AMD EPYC machines Embree 3.13.5's AVX-512 packet
// kernels were seen to loop forever inside rtcOccluded16 (reproducible in kinect_noise_test);
// AVX2 does not. FF_EMBREE_CONFIG overrides the device configuration string.
RTCDevice SharedDevice() {
  static RTCDevice device = [] {
    const char* env = std::getenv("FF_EMBREE_CONFIG");
    RTCDevice d = rtcNewDevice(env ? env : "verbose=0,isa=avx2");
    FF_CHECK(d != nullptr, "SceneTracer: cannot create an Embree device (error ",
             static_cast<int>(rtcGetDeviceError(nullptr)), ")");
    rtcSetDeviceErrorFunction(d, ErrorCallback, nullptr);
    return d;
  }();
  return device;
}

}  // namespace

struct SceneTracer::Impl {
  RTCDevice device = nullptr;
  RTCScene top = nullptr;
  std::vector<Instance> instances;  // indexed by top-level geometry id
  // Hand state (instance index into `instances`, -1 until the first SetHand).
  int hand_instance = -1;
  RTCGeometry hand_curves = nullptr, hand_spheres = nullptr;
  unsigned hand_curves_id = RTC_INVALID_GEOMETRY_ID, hand_spheres_id = RTC_INVALID_GEOMETRY_ID;
  std::size_t hand_num_capsules = 0, hand_num_spheres = 0;
  float* hand_curve_vertices = nullptr;
  float* hand_sphere_vertices = nullptr;
  std::vector<uint8_t> hand_curve_parts, hand_sphere_parts;
  uint16_t hand_object_id = 0;
  bool hand_enabled = false;

  ~Impl() {
    for (auto& inst : instances) {
      if (inst.geometry) rtcReleaseGeometry(inst.geometry);
      if (inst.child) rtcReleaseScene(inst.child);
    }
    if (hand_curves) rtcReleaseGeometry(hand_curves);
    if (hand_spheres) rtcReleaseGeometry(hand_spheres);
    if (top) rtcReleaseScene(top);
  }

  // Adds the geometry of `o` (vertices mapped by child_from_object) to `child`.
  void AddObjectGeometry(RTCScene child, const SceneObject& o, int index,
                         const Rigid3f& child_from_object, Instance& inst) {
    if (!o.mesh.faces.empty()) {
      RTCGeometry g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
      auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(
          g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), o.mesh.vertices.size()));
      for (std::size_t i = 0; i < o.mesh.vertices.size(); ++i) {
        Eigen::Map<Vector3f>(v + 3 * i) = child_from_object * o.mesh.vertices[i];
      }
      auto* f = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
          g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), o.mesh.faces.size()));
      for (std::size_t i = 0; i < o.mesh.faces.size(); ++i) {
        for (int k = 0; k < 3; ++k) f[3 * i + k] = static_cast<unsigned>(o.mesh.faces[i][k]);
      }
      rtcCommitGeometry(g);
      const unsigned id = rtcAttachGeometry(child, g);
      rtcReleaseGeometry(g);  // the scene keeps it (and its buffers) alive
      if (inst.geoms.size() <= id) inst.geoms.resize(id + 1);
      inst.geoms[id] = GeomData{GeomData::kTriangles, index, v, f};
    }
    if (!o.spheres.empty()) {
      RTCGeometry g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_SPHERE_POINT);
      auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(
          g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT4, 4 * sizeof(float), o.spheres.size()));
      for (std::size_t i = 0; i < o.spheres.size(); ++i) {
        Eigen::Map<Vector3f>(v + 4 * i) = child_from_object * Vector3f(o.spheres[i].head<3>());
        v[4 * i + 3] = o.spheres[i].w();
      }
      rtcCommitGeometry(g);
      const unsigned id = rtcAttachGeometry(child, g);
      rtcReleaseGeometry(g);
      if (inst.geoms.size() <= id) inst.geoms.resize(id + 1);
      inst.geoms[id] = GeomData{GeomData::kSpheres, index, v, nullptr};
    }
  }

  void AddInstance(Instance inst) {
    inst.geometry = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_INSTANCE);
    rtcSetGeometryInstancedScene(inst.geometry, inst.child);
    SetTransform(inst, Rigid3f());
    rtcCommitGeometry(inst.geometry);
    inst.top_id = rtcAttachGeometry(top, inst.geometry);
    FF_CHECK(inst.top_id == instances.size(), "SceneTracer: unexpected instance id");
    instances.push_back(std::move(inst));
  }

  static void SetTransform(Instance& inst, const Rigid3f& world_from_instance) {
    const Eigen::Matrix4f m = world_from_instance.matrix();
    float xfm[12];
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 3; ++r) xfm[3 * c + r] = m(r, c);
    rtcSetGeometryTransform(inst.geometry, 0, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, xfm);
    inst.rotation = world_from_instance.rotation_matrix();
    inst.instance_from_world = world_from_instance.inverse();
  }
};

SceneTracer::SceneTracer(const Scene& scene) : scene_(scene), impl_(std::make_unique<Impl>()) {
  scene.Check();
  Impl& im = *impl_;
  im.device = SharedDevice();
  im.top = rtcNewScene(im.device);
  rtcSetSceneFlags(im.top, RTC_SCENE_FLAG_DYNAMIC);
  rtcSetSceneBuildQuality(im.top, RTC_BUILD_QUALITY_LOW);

  // 1. Static objects: one child BVH, vertices baked into world coordinates, built once.
  const auto& objects = scene.objects();
  {
    Instance inst;
    inst.kind = InstanceKind::kStatic;
    inst.child = rtcNewScene(im.device);
    rtcSetSceneBuildQuality(inst.child, RTC_BUILD_QUALITY_HIGH);
    bool any = false;
    for (std::size_t i = 0; i < objects.size(); ++i) {
      if (objects[i].is_moving()) continue;
      im.AddObjectGeometry(inst.child, objects[i], static_cast<int>(i),
                           objects[i].world_from_object.cast<float>(), inst);
      any = true;
    }
    rtcCommitScene(inst.child);
    if (any) im.AddInstance(std::move(inst));
    else rtcReleaseScene(inst.child);
  }
  // 2. Moving objects: a child BVH each in the object frame, placed by instance transforms.
  for (std::size_t i = 0; i < objects.size(); ++i) {
    if (!objects[i].is_moving()) continue;
    Instance inst;
    inst.kind = InstanceKind::kMoving;
    inst.object_index = static_cast<int>(i);
    inst.child = rtcNewScene(im.device);
    im.AddObjectGeometry(inst.child, objects[i], static_cast<int>(i), Rigid3f(), inst);
    rtcCommitScene(inst.child);
    im.AddInstance(std::move(inst));
  }
  SetTime(0.0);
}

SceneTracer::~SceneTracer() = default;

void SceneTracer::SetTime(double t) {
  Impl& im = *impl_;
  time_ = t;
  for (auto& inst : im.instances) {
    if (inst.kind != InstanceKind::kMoving) continue;
    Impl::SetTransform(inst, scene_.objects()[inst.object_index].PoseAt(t).cast<float>());
    rtcCommitGeometry(inst.geometry);
  }
  rtcCommitScene(im.top);
}

void SceneTracer::SetHand(const HandSurface* hand) {
  Impl& im = *impl_;
  if (hand == nullptr || (hand->capsules.empty() && hand->spheres.empty())) {
    if (im.hand_enabled) {
      rtcDisableGeometry(im.instances[im.hand_instance].geometry);
      im.hand_enabled = false;
      rtcCommitScene(im.top);
    }
    return;
  }
  const bool same_layout = im.hand_instance >= 0 && hand->capsules.size() == im.hand_num_capsules &&
                           hand->spheres.size() == im.hand_num_spheres;
  if (!same_layout) {
    // (Re)create the hand's child scene; happens once per hand layout, not per frame.
    if (im.hand_instance < 0) {
      Instance inst;
      inst.kind = InstanceKind::kHand;
      inst.child = rtcNewScene(im.device);
      rtcSetSceneFlags(inst.child, RTC_SCENE_FLAG_DYNAMIC);
      rtcSetSceneBuildQuality(inst.child, RTC_BUILD_QUALITY_LOW);
      im.AddInstance(std::move(inst));
      im.hand_instance = static_cast<int>(im.instances.size()) - 1;
    }
    Instance& inst = im.instances[im.hand_instance];
    if (im.hand_curves) {
      rtcDetachGeometry(inst.child, im.hand_curves_id);
      rtcReleaseGeometry(im.hand_curves);
      im.hand_curves = nullptr;
    }
    if (im.hand_spheres) {
      rtcDetachGeometry(inst.child, im.hand_spheres_id);
      rtcReleaseGeometry(im.hand_spheres);
      im.hand_spheres = nullptr;
    }
    inst.geoms.clear();
    im.hand_num_capsules = hand->capsules.size();
    im.hand_num_spheres = hand->spheres.size();
    if (im.hand_num_capsules > 0) {
      im.hand_curves = rtcNewGeometry(im.device, RTC_GEOMETRY_TYPE_ROUND_LINEAR_CURVE);
      im.hand_curve_vertices = static_cast<float*>(rtcSetNewGeometryBuffer(
          im.hand_curves, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT4, 4 * sizeof(float),
          2 * im.hand_num_capsules));
      auto* idx = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
          im.hand_curves, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT, sizeof(unsigned),
          im.hand_num_capsules));
      for (std::size_t i = 0; i < im.hand_num_capsules; ++i) idx[i] = static_cast<unsigned>(2 * i);
      im.hand_curves_id = rtcAttachGeometry(inst.child, im.hand_curves);
      if (inst.geoms.size() <= im.hand_curves_id) inst.geoms.resize(im.hand_curves_id + 1);
      inst.geoms[im.hand_curves_id] = GeomData{GeomData::kCurves, -1, im.hand_curve_vertices, idx};
    }
    if (im.hand_num_spheres > 0) {
      im.hand_spheres = rtcNewGeometry(im.device, RTC_GEOMETRY_TYPE_SPHERE_POINT);
      im.hand_sphere_vertices = static_cast<float*>(rtcSetNewGeometryBuffer(
          im.hand_spheres, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT4, 4 * sizeof(float),
          im.hand_num_spheres));
      im.hand_spheres_id = rtcAttachGeometry(inst.child, im.hand_spheres);
      if (inst.geoms.size() <= im.hand_spheres_id) inst.geoms.resize(im.hand_spheres_id + 1);
      inst.geoms[im.hand_spheres_id] = GeomData{GeomData::kSpheres, -1, im.hand_sphere_vertices, nullptr};
    }
    im.hand_curve_parts.resize(im.hand_num_capsules);
    im.hand_sphere_parts.resize(im.hand_num_spheres);
  }
  // Write this frame's primitives in place and refit/rebuild the small hand BVH.
  for (std::size_t i = 0; i < im.hand_num_capsules; ++i) {
    const HandCapsule& c = hand->capsules[i];
    float* v = im.hand_curve_vertices + 8 * i;
    v[0] = c.a.x(); v[1] = c.a.y(); v[2] = c.a.z(); v[3] = c.radius_a;
    v[4] = c.b.x(); v[5] = c.b.y(); v[6] = c.b.z(); v[7] = c.radius_b;
    im.hand_curve_parts[i] = c.part;
  }
  for (std::size_t i = 0; i < im.hand_num_spheres; ++i) {
    const HandSphere& s = hand->spheres[i];
    float* v = im.hand_sphere_vertices + 4 * i;
    v[0] = s.center.x(); v[1] = s.center.y(); v[2] = s.center.z(); v[3] = s.radius;
    im.hand_sphere_parts[i] = s.part;
  }
  Instance& inst = im.instances[im.hand_instance];
  if (im.hand_curves) {
    rtcUpdateGeometryBuffer(im.hand_curves, RTC_BUFFER_TYPE_VERTEX, 0);
    rtcCommitGeometry(im.hand_curves);
  }
  if (im.hand_spheres) {
    rtcUpdateGeometryBuffer(im.hand_spheres, RTC_BUFFER_TYPE_VERTEX, 0);
    rtcCommitGeometry(im.hand_spheres);
  }
  rtcCommitScene(inst.child);
  im.hand_object_id = hand->object_id;
  if (!im.hand_enabled) {
    rtcEnableGeometry(inst.geometry);
    im.hand_enabled = true;
  }
  rtcCommitGeometry(inst.geometry);
  rtcCommitScene(im.top);
}

void SceneTracer::Intersect16(const RayPacket16& rays, HitPacket16& hits) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  alignas(64) RTCRayHit16 rh;
  for (int i = 0; i < 16; ++i) {
    rh.ray.org_x[i] = rays.ox[i];
    rh.ray.org_y[i] = rays.oy[i];
    rh.ray.org_z[i] = rays.oz[i];
    rh.ray.dir_x[i] = rays.dx[i];
    rh.ray.dir_y[i] = rays.dy[i];
    rh.ray.dir_z[i] = rays.dz[i];
    rh.ray.tnear[i] = rays.tnear[i];
    rh.ray.tfar[i] = rays.tfar[i];
    rh.ray.time[i] = 0;
    rh.ray.mask[i] = 0xFFFFFFFFu;
    rh.ray.id[i] = static_cast<unsigned>(i);
    rh.ray.flags[i] = 0;
    rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
  }
  rtcIntersect16(rays.valid, impl_->top, &ctx, &rh);
  for (int i = 0; i < 16; ++i) {
    const bool hit = rays.valid[i] && rh.hit.geomID[i] != RTC_INVALID_GEOMETRY_ID;
    hits.t[i] = hit ? rh.ray.tfar[i] : std::numeric_limits<float>::infinity();
    hits.ngx[i] = rh.hit.Ng_x[i];
    hits.ngy[i] = rh.hit.Ng_y[i];
    hits.ngz[i] = rh.hit.Ng_z[i];
    hits.inst[i] = hit ? rh.hit.instID[0][i] : RTC_INVALID_GEOMETRY_ID;
    hits.geom[i] = rh.hit.geomID[i];
    hits.prim[i] = rh.hit.primID[i];
  }
}

void SceneTracer::Occluded16(const RayPacket16& rays, int occluded[16]) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  alignas(64) RTCRay16 r;
  for (int i = 0; i < 16; ++i) {
    r.org_x[i] = rays.ox[i];
    r.org_y[i] = rays.oy[i];
    r.org_z[i] = rays.oz[i];
    r.dir_x[i] = rays.dx[i];
    r.dir_y[i] = rays.dy[i];
    r.dir_z[i] = rays.dz[i];
    r.tnear[i] = rays.tnear[i];
    r.tfar[i] = rays.tfar[i];
    r.time[i] = 0;
    r.mask[i] = 0xFFFFFFFFu;
    r.id[i] = static_cast<unsigned>(i);
    r.flags[i] = 0;
  }
  rtcOccluded16(rays.valid, impl_->top, &ctx, &r);
  // Embree sets tfar = -inf on occluded lanes.
  for (int i = 0; i < 16; ++i) occluded[i] = rays.valid[i] && r.tfar[i] < 0 ? 1 : 0;
}

bool SceneTracer::Decode(const HitPacket16& hits, int lane, HitInfo& info,
                         Vector3f& normal_world) const {
  const unsigned inst_id = hits.inst[lane];
  if (inst_id == RTC_INVALID_GEOMETRY_ID) return false;
  const Impl& im = *impl_;
  const Instance& inst = im.instances[inst_id];
  const GeomData& g = inst.geoms[hits.geom[lane]];
  normal_world = inst.rotation * Vector3f(hits.ngx[lane], hits.ngy[lane], hits.ngz[lane]);
  const float n = normal_world.norm();
  if (n > 0) normal_world /= n;
  info.world_from_instance_rotation = inst.rotation;
  info.instance_from_world = inst.instance_from_world;
  if (inst.kind == InstanceKind::kHand) {
    info.object_id = im.hand_object_id;
    info.hand_part = g.kind == GeomData::kCurves ? im.hand_curve_parts[hits.prim[lane]]
                                                 : im.hand_sphere_parts[hits.prim[lane]];
    info.material = nullptr;
  } else {
    const SceneObject& o = scene_.objects()[g.object_index];
    info.object_id = o.id;
    info.hand_part = 0;
    info.material = &o.material;
  }
  return true;
}

double SceneTracer::DistanceToSceneSurface(const Eigen::Vector3d& p_in_world,
                                           double max_distance) const {
  return ClosestSceneSurfacePoint(p_in_world, nullptr, max_distance);
}

double SceneTracer::ClosestSceneSurfacePoint(const Eigen::Vector3d& p_in_world,
                                             Eigen::Vector3d* closest_in_world,
                                             double max_distance) const {
  const Impl& im = *impl_;
  float best = static_cast<float>(max_distance);
  if (closest_in_world) *closest_in_world = p_in_world;
  for (const Instance& inst : im.instances) {
    if (inst.kind == InstanceKind::kHand) continue;
    const Vector3f p = inst.instance_from_world * p_in_world.cast<float>();
    alignas(16) RTCPointQuery q;
    q.x = p.x();
    q.y = p.y();
    q.z = p.z();
    q.time = 0;
    q.radius = best;
    RTCPointQueryContext ctx;
    rtcInitPointQueryContext(&ctx);
    PointQueryUser user{&inst.geoms, best};
    rtcPointQuery(inst.child, &q, &ctx, PointQueryCallback, &user);
    if (user.best < best) {
      best = user.best;
      if (closest_in_world)
        *closest_in_world = (inst.instance_from_world.inverse() * user.closest).cast<double>();
    }
  }
  // Embree's point queries skip its built-in sphere (point) primitives, so the exact spheres
  // of the scene are measured here analytically (there are few).
  for (const SceneObject& o : scene_.objects()) {
    if (o.spheres.empty()) continue;
    const Rigid3d world_from_object = o.PoseAt(time_);
    for (const Eigen::Vector4f& sp : o.spheres) {
      const Eigen::Vector3d c = world_from_object * sp.head<3>().cast<double>();
      const Eigen::Vector3d v = p_in_world - c;
      const double r = v.norm();
      const double d = std::abs(r - sp[3]);
      if (d < best) {
        best = static_cast<float>(d);
        if (closest_in_world)
          *closest_in_world = r > 0 ? (c + v * (sp[3] / r)).eval() : (c + Eigen::Vector3d(0, 0, sp[3])).eval();
      }
    }
  }
  return best;
}

}  // namespace ff::sim
