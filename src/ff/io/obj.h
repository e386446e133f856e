// Wavefront OBJ mesh reading (and a minimal writer).
//
// Reads `v x y z [r g b]`, `vn`, and `f` corners written v, v/vt, v//vn or v/vt/vn with
// 1-based or negative (relative) indices; polygons are fan-triangulated. Per-corner normals are
// moved to the vertices they belong to (the last one wins), so the mesh keeps one normal per
// vertex. Other statements (vt, o, g, s, usemtl, mtllib, l, p) are ignored.
#pragma once

#include <string>

#include "ff/core/mesh.h"

namespace ff {

/// Throws ff::Error naming the file and line on malformed statements or bad indices.
Mesh ReadObj(const std::string& path);

/// Writes v (with colour when present), vn and f (v//vn when normals exist). Atomic.
void WriteObj(const std::string& path, const Mesh& mesh);

}  // namespace ff
