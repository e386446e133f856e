// Surface extraction: marching cubes over the TSDF's zero level set -> triangle mesh.
//
// The case tables (256 sign patterns of a cube's corners) are generated at start-up from the
// cube's faces instead of being typed in: on each face the crossings are joined into oriented
// segments (ambiguous faces always separate the inside corners, so neighbouring cubes agree),
// the segments chain into closed loops, and each loop is fan-triangulated. The mesh is
// watertight where the volume is observed; vertices on shared edges are shared; normals come
// from the TSDF gradient and point into free space.
#pragma once

#include <array>
#include <vector>

#include "ff/core/mesh.h"
#include "ff/fusion/tsdf_volume.h"

namespace ff::fusion {

/// Triangles (as cube-edge triples, edges 0..11) for each of the 256 corner sign patterns.
/// Corner c = x + 2y + 4z; bit c of the pattern is set when corner c is inside (tsdf < 0).
struct MarchingCubesTables {
  std::array<std::vector<std::array<int, 3>>, 256> triangles;
  std::array<std::array<int, 2>, 12> edge_corners;  // the two corners of each edge
};
const MarchingCubesTables& GetMarchingCubesTables();

/// Extracts the zero crossing of every observed cube (all 8 voxels with weight >= min_weight);
/// vertex colours too when the volume fused colour.
Mesh ExtractMesh(const TsdfVolume& volume, int min_weight = 1);

}  // namespace ff::fusion
