// Microsoft 7-Scenes sequences (`frame-NNNNNN.{depth.png,pose.txt,color.jpg}`).
//
// Depth PNGs are 16-bit millimetres with 0 and 65535 invalid; poses are 4x4 row-major
// world_from_cam matrices in metres; `camera-intrinsics.txt` holds the 3x3 K of the depth
// camera. Colour JPEGs come from a separate camera and are NOT registered to depth. There are
// no timestamps: frame n is at n / 30 s.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"

namespace ff {

inline constexpr double kSevenScenesFps = 30.0;           // frames per second
inline constexpr double kSevenScenesDepthUnitsPerMetre = 1000.0;  // millimetres
inline constexpr uint16_t kSevenScenesInvalidDepth = 65535;

/// Reads a whitespace-separated 4x4 row-major homogeneous matrix (world_from_cam). Throws
/// ff::Error naming the file when it does not hold 16 finite numbers, the last row is not
/// (0 0 0 1) or the rotation is far from orthonormal.
Rigid3d ReadPoseMatrixTxt(const std::string& path);

/// Reads a 3x3 K (fx 0 cx / 0 fy cy / 0 0 1) into intrinsics of the given image size.
Intrinsics ReadIntrinsicsMatrixTxt(const std::string& path, int width, int height);

/// A 7-Scenes sequence's index.
struct SevenScenesSequence {
  std::string dir;
  std::vector<int> frame_numbers;  // NNNNNN of every frame-NNNNNN.depth.png, ascending
  Intrinsics depth_intrinsics;     // from camera-intrinsics.txt, 640x480

  std::string DepthPath(std::size_t i) const;
  std::string PosePath(std::size_t i) const;
  std::string ColorPath(std::size_t i) const;
  double Timestamp(std::size_t i) const { return frame_numbers[i] / kSevenScenesFps; }
};

/// Indexes a folder. Throws ff::Error naming the folder when it is missing, holds no frames or
/// lacks camera-intrinsics.txt.
SevenScenesSequence LoadSevenScenesSequence(const std::string& dir);

}  // namespace ff
