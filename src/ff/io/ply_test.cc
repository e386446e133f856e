#include "ff/io/ply.h"

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"
#include "testing/testing.h"

namespace ff {
namespace {

Mesh Tetra(bool normals, bool colors) {
  Mesh m;
  m.vertices = {{0, 0, 0}, {1.25f, 0, 0}, {0, 1, 0}, {0, 0, -0.333333f}};
  if (normals) m.normals = {{0, 0, 1}, {1, 0, 0}, {0, 1, 0}, {0.6f, 0.8f, 0}};
  if (colors) m.colors = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255}, {12, 34, 56}};
  m.faces = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  return m;
}

void ExpectSameMesh(const Mesh& a, const Mesh& b) {
  ASSERT_EQ(a.vertices.size(), b.vertices.size());
  ASSERT_EQ(a.normals.size(), b.normals.size());
  ASSERT_EQ(a.colors.size(), b.colors.size());
  ASSERT_EQ(a.faces.size(), b.faces.size());
  for (std::size_t i = 0; i < a.vertices.size(); ++i) {
    EXPECT_EQ(a.vertices[i], b.vertices[i]) << i;
    if (!a.normals.empty()) {
      EXPECT_EQ(a.normals[i], b.normals[i]) << i;
    }
    if (!a.colors.empty()) {
      EXPECT_EQ(a.colors[i].r, b.colors[i].r);
      EXPECT_EQ(a.colors[i].g, b.colors[i].g);
      EXPECT_EQ(a.colors[i].b, b.colors[i].b);
    }
  }
  for (std::size_t i = 0; i < a.faces.size(); ++i) EXPECT_EQ(a.faces[i], b.faces[i]) << i;
}

TEST(Ply, BinaryAndAsciiRoundTrip) {
  const std::string dir = testing::ScratchDir("ply_rt");
  for (bool normals : {false, true})
    for (bool colors : {false, true})
      for (PlyFormat f : {PlyFormat::kBinary, PlyFormat::kAscii}) {
        const Mesh m = Tetra(normals, colors);
        const std::string path = dir + "/m.ply";
        WritePly(path, m, f);
        SCOPED_TRACE(::testing::Message() << "normals " << normals << " colors " << colors
                                          << " ascii " << (f == PlyFormat::kAscii));
        ExpectSameMesh(m, ReadPly(path));
      }
}

TEST(Ply, PointCloudHasNoFaces) {
  const std::string dir = testing::ScratchDir("ply_points");
  Mesh m = Tetra(false, true);
  m.faces.clear();
  WritePly(dir + "/p.ply", m);
  const Mesh back = ReadPly(dir + "/p.ply");
  EXPECT_EQ(back.vertices.size(), 4u);
  EXPECT_TRUE(back.faces.empty());
}

TEST(Ply, HandWrittenQuadsDoublesAndExtraProperties) {
  const std::string dir = testing::ScratchDir("ply_quad");
  WriteTextFileAtomic(dir + "/q.ply",
                      "ply\r\n"
                      "format ascii 1.0\n"
                      "comment a unit square as one quad, plus a triangle\n"
                      "element vertex 5\n"
                      "property double x\nproperty double y\nproperty double z\n"
                      "property float confidence\n"
                      "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n"
                      "element face 2\n"
                      "property list uchar uint vertex_indices\n"
                      "property int flags\n"
                      "element edge 1\nproperty int vertex1\nproperty int vertex2\n"
                      "end_header\n"
                      "0 0 0 0.5 10 20 30 255\n1 0 0 0.5 0 0 0 255\n1 1 0 1 0 0 0 255\n"
                      "0 1 0 1 0 0 0 255\n2 2 2 1 0 0 0 255\n"
                      "4 0 1 2 3 7\n3 1 4 2 0\n"
                      "0 1\n");
  const Mesh m = ReadPly(dir + "/q.ply");
  ASSERT_EQ(m.vertices.size(), 5u);
  EXPECT_EQ(m.vertices[2], Eigen::Vector3f(1, 1, 0));
  ASSERT_EQ(m.colors.size(), 5u);
  EXPECT_EQ(m.colors[0].g, 20);
  EXPECT_TRUE(m.normals.empty());
  ASSERT_EQ(m.faces.size(), 3u);  // quad -> 2 triangles (fan), + 1
  EXPECT_EQ(m.faces[0], Eigen::Vector3i(0, 1, 2));
  EXPECT_EQ(m.faces[1], Eigen::Vector3i(0, 2, 3));
  EXPECT_EQ(m.faces[2], Eigen::Vector3i(1, 4, 2));
}

TEST(Ply, Errors) {
  const std::string dir = testing::ScratchDir("ply_errors");
  EXPECT_THROW(ReadPly(dir + "/missing.ply"), Error);
  WriteTextFileAtomic(dir + "/notply.ply", "hello\n");
  EXPECT_THROW(ReadPly(dir + "/notply.ply"), Error);
  WriteTextFileAtomic(dir + "/noend.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n");
  EXPECT_THROW(ReadPly(dir + "/noend.ply"), Error);
  WriteTextFileAtomic(dir + "/badprop.ply",
                      "ply\nformat ascii 1.0\nelement vertex 1\nproperty quux x\nend_header\n1\n");
  EXPECT_THROW(ReadPly(dir + "/badprop.ply"), Error);
  WriteTextFileAtomic(dir + "/badindex.ply",
                      "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                      "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                      "end_header\n0 0 0\n3 0 0 5\n");
  EXPECT_THROW(ReadPly(dir + "/badindex.ply"), Error);

  // Truncated binary: cut the written file short; the message names file and element.
  WritePly(dir + "/full.ply", Tetra(true, true));
  const std::string bytes = ReadTextFile(dir + "/full.ply");
  WriteTextFileAtomic(dir + "/cut.ply", bytes.substr(0, bytes.size() - 10));
  try {
    ReadPly(dir + "/cut.ply");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(dir + "/cut.ply"), std::string::npos) << m;
    EXPECT_NE(m.find("truncated"), std::string::npos) << m;
    EXPECT_NE(m.find("face"), std::string::npos) << m;
  }
}

TEST(Ply, WriteRejectsMismatchedAttributes) {
  const std::string dir = testing::ScratchDir("ply_mismatch");
  Mesh m = Tetra(true, false);
  m.normals.pop_back();
  EXPECT_THROW(WritePly(dir + "/m.ply", m), Error);
}

}  // namespace
}  // namespace ff
