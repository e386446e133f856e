#include "ff/io/obj.h"

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"
#include "testing/testing.h"

namespace ff {
namespace {

TEST(Obj, AllCornerFormsNegativeIndicesAndPolygons) {
  const std::string dir = testing::ScratchDir("obj_read");
  WriteTextFileAtomic(dir + "/m.obj",
                      "# test\r\n"
                      "mtllib x.mtl\no thing\n"
                      "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                      "vt 0 0\nvt 1 0\nvt 1 1\n"
                      "vn 0 0 1\nvn 0 0 -1\n"
                      "f 1 2 3\n"
                      "f 1/1 3/3 4/2\n"
                      "f 1//2 2//2 3//2\n"
                      "f 1/1/1 2/2/1 3/3/1 4/1/1\n"
                      "f -4 -3 -1\n");
  const Mesh m = ReadObj(dir + "/m.obj");
  ASSERT_EQ(m.vertices.size(), 4u);
  ASSERT_EQ(m.faces.size(), 6u);  // 1 + 1 + 1 + quad as 2 + 1
  EXPECT_EQ(m.faces[0], Eigen::Vector3i(0, 1, 2));
  EXPECT_EQ(m.faces[1], Eigen::Vector3i(0, 2, 3));
  EXPECT_EQ(m.faces[3], Eigen::Vector3i(0, 1, 2));
  EXPECT_EQ(m.faces[4], Eigen::Vector3i(0, 2, 3));
  EXPECT_EQ(m.faces[5], Eigen::Vector3i(0, 1, 3));  // -4 -3 -1 of 4 vertices
  ASSERT_EQ(m.normals.size(), 4u);
  EXPECT_EQ(m.normals[3], Eigen::Vector3f(0, 0, 1));  // last corner normal wins
  EXPECT_TRUE(m.colors.empty());
}

TEST(Obj, RoundTripWithNormalsAndColors) {
  const std::string dir = testing::ScratchDir("obj_rt");
  Mesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0.5f}};
  m.normals = {{0, 0, 1}, {0, 1, 0}, {1, 0, 0}};
  m.colors = {{255, 0, 0}, {0, 128, 0}, {0, 0, 255}};
  m.faces = {{0, 1, 2}};
  WriteObj(dir + "/m.obj", m);
  const Mesh b = ReadObj(dir + "/m.obj");
  ASSERT_EQ(b.vertices.size(), 3u);
  EXPECT_EQ(b.vertices[2], m.vertices[2]);
  EXPECT_EQ(b.normals[1], m.normals[1]);
  EXPECT_EQ(b.colors[1].g, 128);
  EXPECT_EQ(b.faces[0], m.faces[0]);
}

TEST(Obj, Errors) {
  const std::string dir = testing::ScratchDir("obj_errors");
  EXPECT_THROW(ReadObj(dir + "/missing.obj"), Error);
  WriteTextFileAtomic(dir + "/range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
  try {
    ReadObj(dir + "/range.obj");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("range.obj:4"), std::string::npos) << e.what();
  }
  WriteTextFileAtomic(dir + "/badv.obj", "v 0 zero 0\n");
  EXPECT_THROW(ReadObj(dir + "/badv.obj"), Error);
  WriteTextFileAtomic(dir + "/twocorner.obj", "v 0 0 0\nv 1 0 0\nf 1 2\n");
  EXPECT_THROW(ReadObj(dir + "/twocorner.obj"), Error);
}

}  // namespace
}  // namespace ff
