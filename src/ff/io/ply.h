// PLY mesh / point cloud reading and writing (Stanford polygon format).
//
// Reads binary little-endian and ASCII files: vertex x y z (float or double), optional
// nx ny nz, optional red green blue (uchar; alpha and other properties skipped), faces as
// `vertex_indices` (or `vertex_index`) lists with uchar/ushort/int/uint counts and int/uint
// indices; polygons with more than three corners are triangulated as fans. Other elements and
// properties are skipped by size. Errors (missing file, malformed header, truncation, index out
// of range) throw ff::Error naming the file. Units are whatever the file holds (Freeform: metres).
#pragma once

#include <string>

#include "ff/core/mesh.h"

namespace ff {

Mesh ReadPly(const std::string& path);

enum class PlyFormat { kBinary, kAscii };

/// Writes vertices (float), normals and colours when present, and faces (uchar count, int
/// indices). Atomic. Throws ff::Error when normals/colours do not match the vertex count.
void WritePly(const std::string& path, const Mesh& mesh, PlyFormat format = PlyFormat::kBinary);

}  // namespace ff
