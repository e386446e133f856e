#include "ff/io/sevenscenes.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"

namespace ff {

namespace fs = std::filesystem;

namespace {

std::vector<double> ReadNumbers(const std::string& path, std::size_t expected) {
  std::istringstream in(ReadTextFile(path));
  std::vector<double> v;
  std::string tok;
  while (in >> tok) {
    char* end = nullptr;
    const double x = std::strtod(tok.c_str(), &end);
    if (end != tok.c_str() + tok.size() || !std::isfinite(x))
      Fail(path, ": malformed number '", tok, "'");
    v.push_back(x);
  }
  if (v.size() != expected) Fail(path, ": expected ", expected, " numbers, found ", v.size());
  return v;
}

std::string FramePath(const std::string& dir, int number, const char* suffix) {
  char name[64];
  std::snprintf(name, sizeof(name), "frame-%06d.%s", number, suffix);
  return (fs::path(dir) / name).string();
}

}  // namespace

Rigid3d ReadPoseMatrixTxt(const std::string& path) {
  const std::vector<double> v = ReadNumbers(path, 16);
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = v[static_cast<std::size_t>(4 * r + c)];
  if ((m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-6)
    Fail(path, ": last row of the pose matrix is not 0 0 0 1");
  const Eigen::Matrix3d rot = m.topLeftCorner<3, 3>();
  const double ortho = (rot * rot.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (ortho > 1e-2 || rot.determinant() < 0)
    Fail(path, ": rotation block is not a rotation (|R R^T - I| = ", ortho, ")");
  return Rigid3d::FromMatrix(m);
}

Intrinsics ReadIntrinsicsMatrixTxt(const std::string& path, int width, int height) {
  const std::vector<double> v = ReadNumbers(path, 9);
  Intrinsics k(v[0], v[4], v[2], v[5], width, height);
  if (!(k.fx > 0 && k.fy > 0) || v[1] != 0 || v[3] != 0 || v[6] != 0 || v[7] != 0 || v[8] != 1)
    Fail(path, ": expected a 3x3 camera matrix 'fx 0 cx / 0 fy cy / 0 0 1'");
  return k;
}

std::string SevenScenesSequence::DepthPath(std::size_t i) const {
  return FramePath(dir, frame_numbers.at(i), "depth.png");
}
std::string SevenScenesSequence::PosePath(std::size_t i) const {
  return FramePath(dir, frame_numbers.at(i), "pose.txt");
}
std::string SevenScenesSequence::ColorPath(std::size_t i) const {
  return FramePath(dir, frame_numbers.at(i), "color.jpg");
}

SevenScenesSequence LoadSevenScenesSequence(const std::string& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) Fail(dir, ": no such directory");
  if (!fs::is_directory(dir, ec)) Fail(dir, ": not a directory (expected a 7-Scenes sequence folder)");
  SevenScenesSequence seq;
  seq.dir = dir;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    int number = -1;
    char tail[32] = {};
    // frame-NNNNNN.depth.png
    if (name.size() == 22 && std::sscanf(name.c_str(), "frame-%6d.%31s", &number, tail) == 2 &&
        std::string(tail) == "depth.png" && number >= 0) {
      seq.frame_numbers.push_back(number);
    }
  }
  if (seq.frame_numbers.empty())
    Fail(dir, ": not a 7-Scenes sequence folder (no frame-NNNNNN.depth.png files)");
  std::sort(seq.frame_numbers.begin(), seq.frame_numbers.end());
  const std::string k_path = (fs::path(dir) / "camera-intrinsics.txt").string();
  if (!fs::exists(k_path, ec)) Fail(dir, ": no camera-intrinsics.txt");
  seq.depth_intrinsics = ReadIntrinsicsMatrixTxt(k_path, 640, 480);
  return seq;
}

}  // namespace ff
