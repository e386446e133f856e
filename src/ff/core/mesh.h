// Mesh: an indexed triangle mesh or point cloud (no faces), the value type that PLY/OBJ I/O,
// marching cubes and the simulator's scenes exchange.
//
// Units are metres; `normals` and `colors` are either empty or one per vertex; faces index
// `vertices` counter-clockwise seen from outside (normals point outward).
#pragma once

#include <vector>

#include <Eigen/Core>

#include "ff/core/image.h"

namespace ff {

struct Mesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Eigen::Vector3f> normals;  // empty or vertices.size()
  std::vector<Rgb8> colors;              // empty or vertices.size()
  std::vector<Eigen::Vector3i> faces;    // empty for a point cloud

  bool empty() const { return vertices.empty(); }
  bool has_normals() const { return !normals.empty(); }
  bool has_colors() const { return !colors.empty(); }
  void clear() {
    vertices.clear();
    normals.clear();
    colors.clear();
    faces.clear();
  }
  /// Axis-aligned bounds; returns false for an empty mesh.
  bool Bounds(Eigen::Vector3f& min, Eigen::Vector3f& max) const {
    if (vertices.empty()) return false;
    min = max = vertices[0];
    for (const auto& v : vertices) {
      min = min.cwiseMin(v);
      max = max.cwiseMax(v);
    }
    return true;
  }
};

}  // namespace ff
