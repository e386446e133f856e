// SceneTracer: the Embree 3 ray caster behind every simulated sensor.
//
// Geometry is split so that a frame only rebuilds what moved: one child BVH holds every static
// object and is committed once; each moving object has its own child BVH, placed by an instance
// transform per frame (no rebuild); the articulated hand (round cones + exact spheres) is the
// only geometry re-committed per frame. A top-level BVH over these few instances is re-committed
// after SetTime / SetHand (microseconds).
//
// Rays are cast in packets of 16 (rtcIntersect16 / rtcOccluded16); each hit is decoded into the
// object id, hand part, material and a world-frame normal. Units: metres.
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "ff/core/rigid3.h"
#include "ff/sim/scene.h"

namespace ff::sim {

struct HandSurface;  // hand.h

/// What a ray hit, decoded.
struct HitInfo {
  uint16_t object_id = 0;           // scene object id (hand: HandSurface::object_id)
  uint8_t hand_part = 0;            // HandPart label, 0 when not the hand
  const Material* material = nullptr;
  Eigen::Matrix3f world_from_instance_rotation;  // rotates Embree's object-space Ng to world
  Rigid3f instance_from_world;      // for solid textures in object coordinates
};

/// A 16-wide ray packet in world coordinates. Invalid lanes have valid[i] = 0.
struct RayPacket16 {
  alignas(64) int valid[16];
  alignas(64) float ox[16], oy[16], oz[16];
  alignas(64) float dx[16], dy[16], dz[16];
  alignas(64) float tnear[16], tfar[16];

  /// Lane i: the ray o + t d for t in [t_near, t_far], valid or not.
  void Set(int i, const Eigen::Vector3f& o, const Eigen::Vector3f& d, bool lane_valid, float t_near = 0.f,
           float t_far = std::numeric_limits<float>::infinity()) {
    valid[i] = lane_valid ? -1 : 0;
    ox[i] = o.x();
    oy[i] = o.y();
    oz[i] = o.z();
    dx[i] = d.x();
    dy[i] = d.y();
    dz[i] = d.z();
    tnear[i] = t_near;
    tfar[i] = t_far;
  }
};

/// Results of Intersect16: t (infinity on a miss) and the raw ids/normal to decode.
struct HitPacket16 {
  alignas(64) float t[16];
  alignas(64) float ngx[16], ngy[16], ngz[16];  // object-space geometric normal (unnormalised)
  alignas(64) unsigned inst[16], geom[16], prim[16];
};

class SceneTracer {
 public:
  /// Builds the BVHs of `scene` (kept by reference: the scene must outlive the tracer).
  explicit SceneTracer(const Scene& scene);
  ~SceneTracer();
  SceneTracer(const SceneTracer&) = delete;
  SceneTracer& operator=(const SceneTracer&) = delete;

  /// Moves the moving objects to their poses at time t (seconds) and re-commits the top level.
  void SetTime(double t);
  /// Replaces the hand geometry (world frame); nullptr removes the hand. Re-commits.
  void SetHand(const HandSurface* hand);

  /// Closest hits for a packet. Thread-safe between Set* calls.
  void Intersect16(const RayPacket16& rays, HitPacket16& hits) const;
  /// occluded[i] = 1 when something lies on lane i's segment [tnear, tfar].
  void Occluded16(const RayPacket16& rays, int occluded[16]) const;
  /// Decodes one lane of a hit packet; returns false on a miss.
  bool Decode(const HitPacket16& hits, int lane, HitInfo& info, Eigen::Vector3f& normal_world) const;

  /// Distance from p (world) to the nearest non-hand surface, metres (capped at max_distance).
  double DistanceToSceneSurface(const Eigen::Vector3d& p_in_world, double max_distance = 10.0) const;
  /// The same, also returning the nearest non-hand surface point (world) when `closest` is set
  /// (left at p when nothing lies within max_distance).
  double ClosestSceneSurfacePoint(const Eigen::Vector3d& p_in_world, Eigen::Vector3d* closest,
                                  double max_distance = 10.0) const;

  const Scene& scene() const { return scene_; }
  double time() const { return time_; }

 private:
  struct Impl;
  const Scene& scene_;
  std::unique_ptr<Impl> impl_;
  double time_ = 0;
};

}  // namespace ff::sim
