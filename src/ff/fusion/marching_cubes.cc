#include "ff/fusion/marching_cubes.h"

#include <unordered_map>

#include <Eigen/Geometry>

#include "ff/core/error.h"

namespace ff::fusion {

namespace {

// Faces as corner cycles, counter-clockwise seen from outside the cube.
constexpr int kFaces[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4},
                              {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};

MarchingCubesTables BuildTables() {
  MarchingCubesTables t;
  // Edges: pairs of corners differing in one coordinate bit.
  int edge_of[8][8];
  int e = 0;
  for (int a = 0; a < 8; ++a)
    for (int bit = 1; bit < 8; bit <<= 1) {
      const int b = a | bit;
      if (b == a) continue;
      t.edge_corners[e] = {a, b};
      edge_of[a][b] = edge_of[b][a] = e;
      ++e;
    }
  for (int mask = 0; mask < 256; ++mask) {
    const auto inside = [mask](int c) { return (mask >> c) & 1; };
    // next[edge] = the edge the oriented segment starting at `edge` goes to (-1 = none).
    int next[12];
    for (int& n : next) n = -1;
    for (const auto& face : kFaces) {
      // Crossings in cyclic order with their kind (exit: inside -> outside).
      int crossing_edge[4], n = 0;
      bool is_exit[4];
      for (int s = 0; s < 4; ++s) {
        const int a = face[s], b = face[(s + 1) % 4];
        if (inside(a) != inside(b)) {
          crossing_edge[n] = edge_of[a][b];
          is_exit[n] = inside(a) != 0;
          ++n;
        }
      }
      // Each exit joins the crossing before it (an entry): the segment encloses one inside
      // run of corners, which separates the inside corners on ambiguous faces.
      for (int c = 0; c < n; ++c) {
        if (!is_exit[c]) continue;
        const int prev = (c + n - 1) % n;
        next[crossing_edge[c]] = crossing_edge[prev];
      }
    }
    bool used[12] = {};
    for (int start = 0; start < 12; ++start) {
      if (next[start] < 0 || used[start]) continue;
      std::vector<int> loop;
      for (int cur = start; !used[cur]; cur = next[cur]) {
        used[cur] = true;
        loop.push_back(cur);
      }
      for (std::size_t k = 1; k + 1 < loop.size(); ++k)
        t.triangles[mask].push_back({loop[0], loop[k + 1], loop[k]});  // outward winding
    }
  }
  return t;
}

}  // namespace

const MarchingCubesTables& GetMarchingCubesTables() {
  static const MarchingCubesTables tables = BuildTables();
  return tables;
}

Mesh ExtractMesh(const TsdfVolume& volume, int min_weight) {
  FF_CHECK(min_weight >= 1, "ExtractMesh: min_weight must be >= 1");
  const MarchingCubesTables& tables = GetMarchingCubesTables();
  const Eigen::Vector3i d = volume.dims();
  const uint32_t mw = static_cast<uint32_t>(min_weight);
  Mesh mesh;
  std::unordered_map<uint64_t, int> vertex_of_edge;
  vertex_of_edge.reserve(1 << 16);
  const int corner_offset[8][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0},
                                   {0, 0, 1}, {1, 0, 1}, {0, 1, 1}, {1, 1, 1}};
  float val[8];
  for (int i = 0; i + 1 < d.x(); ++i) {
    for (int j = 0; j + 1 < d.y(); ++j) {
      for (int k = 0; k + 1 < d.z(); ++k) {
        int mask = 0;
        bool observed = true;
        for (int c = 0; c < 8; ++c) {
          const uint32_t v = volume.at(i + corner_offset[c][0], j + corner_offset[c][1],
                                       k + corner_offset[c][2]);
          if (VoxelWeight(v) < mw) {
            observed = false;
            break;
          }
          val[c] = VoxelTsdf(v);
          if (val[c] < 0) mask |= 1 << c;
        }
        if (!observed || mask == 0 || mask == 255) continue;
        int tri_vertex[12];
        for (int& x : tri_vertex) x = -1;
        for (const auto& tri : tables.triangles[mask]) {
          int idx[3];
          for (int s = 0; s < 3; ++s) {
            const int edge = tri[s];
            if (tri_vertex[edge] < 0) {
              const int a = tables.edge_corners[edge][0], b = tables.edge_corners[edge][1];
              const int ai = i + corner_offset[a][0], aj = j + corner_offset[a][1],
                        ak = k + corner_offset[a][2];
              int axis = 0;
              while (corner_offset[a][axis] == corner_offset[b][axis]) ++axis;
              const uint64_t key = (static_cast<uint64_t>(volume.Index(ai, aj, ak)) << 2) | axis;
              auto it = vertex_of_edge.find(key);
              if (it == vertex_of_edge.end()) {
                const float fa = val[a], fb = val[b];
                const float s_interp = fa / (fa - fb);
                const Eigen::Vector3f pa = volume.VoxelCenter(ai, aj, ak);
                Eigen::Vector3f p = pa;
                p[axis] += s_interp * volume.voxel_size();
                const int id = static_cast<int>(mesh.vertices.size());
                mesh.vertices.push_back(p);
                it = vertex_of_edge.emplace(key, id).first;
              }
              tri_vertex[edge] = it->second;
            }
            idx[s] = tri_vertex[edge];
          }
          mesh.faces.emplace_back(idx[0], idx[1], idx[2]);
        }
      }
    }
  }
  // Normals from the TSDF gradient (into free space); fall back to face normals at the rim.
  mesh.normals.assign(mesh.vertices.size(), Eigen::Vector3f::Zero());
  std::vector<char> has_gradient(mesh.vertices.size(), 0);
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    Eigen::Vector3f g;
    if (volume.Gradient(mesh.vertices[v], g) && g.norm() > 0) {
      mesh.normals[v] = g.normalized();
      has_gradient[v] = 1;
    }
  }
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3f n =
        (mesh.vertices[f[1]] - mesh.vertices[f[0]]).cross(mesh.vertices[f[2]] - mesh.vertices[f[0]]);
    for (int s = 0; s < 3; ++s)
      if (!has_gradient[f[s]]) mesh.normals[f[s]] += n;
  }
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v)
    if (!has_gradient[v] && mesh.normals[v].norm() > 0) mesh.normals[v].normalize();
  if (volume.has_color()) {
    // Vertex colours from the nearest voxel; grey where no colour was fused.
    mesh.colors.assign(mesh.vertices.size(), Rgb8{128, 128, 128});
    for (std::size_t v = 0; v < mesh.vertices.size(); ++v)
      volume.NearestColor(mesh.vertices[v], mesh.colors[v]);
  }
  return mesh;
}

}  // namespace ff::fusion
