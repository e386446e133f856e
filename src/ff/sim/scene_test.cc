// Scenes: built-ins, JSON scene files and their errors.
#include "ff/sim/scene.h"

#include <fstream>
#include <set>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/sim/raycast.h"

#include "testing/testing.h"

namespace ff::sim {
namespace {

std::string WriteFile(const std::string& dir, const std::string& name, const std::string& text) {
  const std::string path = dir + "/" + name;
  std::ofstream(path) << text;
  return path;
}

std::string ErrorOf(const std::string& path) {
  try {
    LoadSceneJson(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(Scene, BuiltinsAreValidAndDistinct) {
  for (const auto& name : BuiltinSceneNames()) {
    const Scene s = BuiltinScene(name);
    EXPECT_NO_THROW(s.Check()) << name;
    EXPECT_GE(s.objects().size(), 5u) << name;
  }
  EXPECT_THROW(BuiltinScene("kitchen"), Error);
  // Object ids in the room are unique.
  const Scene room = BuiltinScene("room");
  std::set<int> ids;
  for (const auto& o : room.objects()) EXPECT_TRUE(ids.insert(o.id).second) << o.name;
}

TEST(Scene, JsonSceneLoadsPrimitivesAndTrajectories) {
  const std::string dir = testing::ScratchDir("sim_scene_json");
  const std::string path = WriteFile(dir, "s.json", R"({
    "objects": [
      {"type": "plane", "id": 1, "size": [4, 4]},
      {"type": "box", "id": 2, "extents": [0.2, 0.3, 0.4], "position": [0, 0, 1],
       "material": {"albedo": [0.1, 0.2, 0.3], "retro_reflective": true}},
      {"type": "sphere", "id": 3, "radius": 0.1, "position": [1, 0, 1],
       "trajectory": [{"t": 0, "position": [1, 0, 1]}, {"t": 2, "position": [2, 0, 1]}]},
      {"type": "cylinder", "id": 4, "radius": 0.1, "height": 0.5},
      {"type": "capsule", "id": 5, "a": [0, 0, 0], "b": [0, 0, 1], "radius": 0.05}
    ]})");
  const Scene s = LoadSceneJson(path);
  ASSERT_EQ(s.objects().size(), 5u);
  EXPECT_TRUE(s.objects()[1].material.retro_reflective);
  EXPECT_FLOAT_EQ(s.objects()[1].material.albedo.y(), 0.2f);
  EXPECT_TRUE(s.objects()[2].is_moving());
  EXPECT_NEAR(s.objects()[2].PoseAt(1.0).translation().x(), 1.5, 1e-12);
  EXPECT_NEAR(s.objects()[2].PoseAt(5.0).translation().x(), 2.0, 1e-12);
}

TEST(Scene, BadJsonScenesNameTheFileAndKey) {
  const std::string dir = testing::ScratchDir("sim_scene_bad");
  const std::string unknown = WriteFile(dir, "unknown.json",
                                        R"({"objects": [{"type": "torus", "id": 1}]})");
  EXPECT_NE(ErrorOf(unknown).find("unknown.json"), std::string::npos);
  EXPECT_NE(ErrorOf(unknown).find("objects[0].type"), std::string::npos);
  EXPECT_NE(ErrorOf(unknown).find("torus"), std::string::npos);
  const std::string missing = WriteFile(dir, "missing.json",
                                        R"({"objects": [{"type": "sphere", "id": 1}]})");
  EXPECT_NE(ErrorOf(missing).find("missing.json"), std::string::npos);
  EXPECT_NE(ErrorOf(missing).find("'radius'"), std::string::npos);
  const std::string extra = WriteFile(dir, "extra.json",
      R"({"objects": [{"type": "sphere", "id": 1, "radius": 1, "colour": [1, 0, 0]}]})");
  EXPECT_NE(ErrorOf(extra).find("'colour'"), std::string::npos);
  const std::string bad_id = WriteFile(dir, "bad_id.json",
                                       R"({"objects": [{"type": "sphere", "id": 0, "radius": 1}]})");
  EXPECT_NE(ErrorOf(bad_id).find("objects[0].id"), std::string::npos);
  const std::string bad_albedo = WriteFile(dir, "bad_albedo.json",
      R"({"objects": [{"type": "sphere", "id": 1, "radius": 1, "material": {"albedo": [2, 0, 0]}}]})");
  EXPECT_NE(ErrorOf(bad_albedo).find("objects[0].material"), std::string::npos);
  EXPECT_NE(ErrorOf(dir + "/absent.json").find("absent.json"), std::string::npos);
}

TEST(SceneTracer, ClosestSurfacePointSeesMeshesAndExactSpheres) {
  Scene s;
  Material m;
  s.AddPlane(Rigid3d(), 2.0, 2.0, m, 1, "floor");                 // z = 0
  s.AddSphere(Eigen::Vector3d(0.5, 0, 0.5), 0.1, m, 2, "ball");  // exact sphere
  SceneTracer t(s);
  Eigen::Vector3d q;
  // Above the floor, far from the ball: the floor point straight below.
  EXPECT_NEAR(t.ClosestSceneSurfacePoint(Eigen::Vector3d(-0.5, 0.2, 0.3), &q), 0.3, 1e-5);
  EXPECT_NEAR((q - Eigen::Vector3d(-0.5, 0.2, 0)).norm(), 0, 1e-5);
  // Near the ball: its surface along the radius.
  EXPECT_NEAR(t.ClosestSceneSurfacePoint(Eigen::Vector3d(0.5, 0, 0.65), &q), 0.05, 1e-5);
  EXPECT_NEAR((q - Eigen::Vector3d(0.5, 0, 0.6)).norm(), 0, 1e-5);
  EXPECT_NEAR(t.DistanceToSceneSurface(Eigen::Vector3d(0.5, 0.1, 0.5)), 0.0, 1e-5);
}

}  // namespace
}  // namespace ff::sim
