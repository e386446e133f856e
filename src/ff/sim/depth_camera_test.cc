// Noise-free depth against analytic answers: planes and spheres, ids, normals, moving objects.
#include "ff/sim/depth_camera.h"

#include <cmath>

#include <gtest/gtest.h>

#include "ff/core/error.h"

#include "ff/sim/raycast.h"
#include "ff/sim/scene.h"

namespace ff::sim {
namespace {

const Intrinsics kK(525, 525, 319.5, 239.5, 640, 480);

Rigid3d PlanePose(const Eigen::Vector3d& normal, const Eigen::Vector3d& point) {
  return Rigid3d(Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), normal), point);
}

TEST(DepthCamera, TiltedPlaneEqualsAnalyticDepth) {
  const Eigen::Vector3d n = Eigen::Vector3d(0.2, -0.3, -1.0).normalized();
  const Eigen::Vector3d p0(0.1, 0.05, 2.0);
  Scene scene;
  scene.AddPlane(PlanePose(n, p0), 40, 40, Material{}, 5);
  SceneTracer tracer(scene);
  DepthCamera camera(kK);
  RenderedView view;
  camera.Render(tracer, Rigid3d(), view);
  double max_rel = 0;
  for (int y = 0; y < kK.height; ++y) {
    for (int x = 0; x < kK.width; ++x) {
      const Eigen::Vector3d d((x - kK.cx) / kK.fx, (y - kK.cy) / kK.fy, 1.0);
      const double z = n.dot(p0) / n.dot(d);
      ASSERT_GT(view.depth(x, y), 0.f) << x << "," << y;
      max_rel = std::max(max_rel, std::abs(view.depth(x, y) - z) / z);
      ASSERT_EQ(view.object_id(x, y), 5);
      ASSERT_EQ(view.hand_part(x, y), 0);
    }
  }
  EXPECT_LT(max_rel, 2e-6);  // float precision
  // Normals in the camera frame face the camera: n here (its z is negative).
  const Eigen::Vector3f nc = view.normal_cam(320, 240);
  EXPECT_NEAR(nc.dot(n.cast<float>()), 1.f, 1e-5f);
}

TEST(DepthCamera, SphereEqualsAnalyticDepthFromAPose) {
  // A camera somewhere in the world looking at a sphere; compare in the camera frame.
  const Eigen::Vector3d c_world(0.3, 1.2, 0.9);
  const double r = 0.25;
  Scene scene;
  scene.AddSphere(c_world, r, Material{}, 7);
  SceneTracer tracer(scene);
  DepthCamera camera(kK);
  RenderedView view;
  const Rigid3d world_from_cam(
      Eigen::Quaterniond(Eigen::AngleAxisd(-1.2, Eigen::Vector3d(1, 0.2, 0).normalized())),
      Eigen::Vector3d(0.2, -0.1, 1.1));
  // Aim the camera so the sphere is in view: re-centre the pose on it.
  const Eigen::Vector3d c_cam0 = world_from_cam.inverse() * c_world;
  const Rigid3d aim(Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), c_cam0.normalized()),
                    Eigen::Vector3d::Zero());
  const Rigid3d pose = world_from_cam * aim;
  camera.Render(tracer, pose, view);
  const Eigen::Vector3d c = pose.inverse() * c_world;
  int hits = 0;
  double max_abs = 0;
  for (int y = 0; y < kK.height; ++y) {
    for (int x = 0; x < kK.width; ++x) {
      const Eigen::Vector3d d((x - kK.cx) / kK.fx, (y - kK.cy) / kK.fy, 1.0);
      // |t d - c|^2 = r^2
      const double a = d.squaredNorm(), b = -2 * d.dot(c), cc = c.squaredNorm() - r * r;
      const double disc = b * b - 4 * a * cc;
      if (disc > 0.02 * b * b) {  // clearly inside the silhouette
        const double z = (-b - std::sqrt(disc)) / (2 * a);
        ASSERT_GT(view.depth(x, y), 0.f);
        max_abs = std::max(max_abs, std::abs(view.depth(x, y) - z));
        ASSERT_EQ(view.object_id(x, y), 7);
        ++hits;
      } else if (disc < -0.02 * b * b) {  // clearly outside
        ASSERT_EQ(view.depth(x, y), 0.f);
        ASSERT_EQ(view.object_id(x, y), 0);
      }
    }
  }
  EXPECT_GT(hits, 1000);
  EXPECT_LT(max_abs, 1e-5);  // float precision at ~1.2 m
}

TEST(DepthCamera, MovingObjectFollowsItsTrajectory) {
  Scene scene;
  scene.AddPlane(PlanePose(-Eigen::Vector3d::UnitZ(), Eigen::Vector3d(0, 0, 3)), 20, 20, Material{}, 1);
  const int box = scene.AddBox(Rigid3d(), Eigen::Vector3d(0.2, 0.2, 0.2), Material{}, 2);
  scene.SetTrajectory(box, {{0.0, Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-0.5, 0, 1.5))},
                            {1.0, Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.5, 0, 1.5))}});
  SceneTracer tracer(scene);
  DepthCamera camera(kK);
  RenderedView view;
  auto pixel_of = [&](double x) { return static_cast<int>(std::lround(kK.fx * x / 1.4 + kK.cx)); };
  for (double t : {0.0, 0.5, 1.0}) {
    tracer.SetTime(t);
    camera.Render(tracer, Rigid3d(), view);
    const double bx = -0.5 + t;  // box centre x; its front face is at z = 1.4
    EXPECT_EQ(view.object_id(pixel_of(bx), 240), 2) << "t=" << t;
    EXPECT_NEAR(view.depth(pixel_of(bx), 240), 1.4, 1e-5) << "t=" << t;
    EXPECT_EQ(view.object_id(pixel_of(bx + 0.3), 240), 1) << "t=" << t;
    // The normal of the rotated-in-time instance is still the box face's.
    EXPECT_NEAR(view.normal_cam(pixel_of(bx), 240).z(), -1.f, 1e-5f);
  }
}

TEST(DepthCamera, DistortedCameraSeesThroughUndistortedRays) {
  Intrinsics k = kK;
  k.distortion.k1 = -0.2;
  k.distortion.k2 = 0.05;
  Scene scene;
  scene.AddPlane(PlanePose(-Eigen::Vector3d::UnitZ(), Eigen::Vector3d(0, 0, 2)), 40, 40, Material{}, 1);
  SceneTracer tracer(scene);
  DepthCamera camera(k);
  RenderedView view;
  camera.Render(tracer, Rigid3d(), view);
  // Fronto-parallel plane: z is 2 at every pixel whatever the lens does.
  for (int y = 0; y < k.height; y += 37)
    for (int x = 0; x < k.width; x += 41) EXPECT_NEAR(view.depth(x, y), 2.0, 1e-5);
  // And the ray of a corner pixel re-distorts to that pixel.
  const Eigen::Vector3f r = camera.ray(10, 10);
  const Eigen::Vector2d back = k.Distort(Eigen::Vector2d(r.x(), r.y()));
  EXPECT_NEAR(back.x() * k.fx + k.cx, 10.0, 1e-3);
  EXPECT_NEAR(back.y() * k.fy + k.cy, 10.0, 1e-3);
}

}  // namespace
}  // namespace ff::sim
