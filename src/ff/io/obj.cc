#include "ff/io/obj.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"

namespace ff {

namespace {

// Resolves a 1-based or negative (relative to the current end) OBJ index to 0-based.
int ResolveIndex(long idx, std::size_t count, const std::string& path, int line_no,
                 const char* what) {
  long r = idx > 0 ? idx - 1 : static_cast<long>(count) + idx;
  if (idx == 0 || r < 0 || r >= static_cast<long>(count))
    Fail(path, ":", line_no, ": ", what, " index ", idx, " out of range (", count, " defined)");
  return static_cast<int>(r);
}

bool ParseLong(const std::string& s, long& out) {
  if (s.empty()) return false;
  char* end = nullptr;
  out = std::strtol(s.c_str(), &end, 10);
  return end == s.c_str() + s.size();
}

}  // namespace

Mesh ReadObj(const std::string& path) {
  const std::string text = ReadTextFile(path);
  std::istringstream in(text);
  std::vector<Eigen::Vector3f> positions, file_normals;
  std::vector<Rgb8> colors;
  bool any_color = false;
  struct Corner { int v, n; };
  std::vector<std::vector<Corner>> polygons;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string kw;
    ls >> kw;
    if (kw.empty() || kw[0] == '#') continue;
    if (kw == "v") {
      double x, y, z;
      if (!(ls >> x >> y >> z)) Fail(path, ":", line_no, ": malformed vertex '", line, "'");
      positions.emplace_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
      double r, g, b;
      Rgb8 c{};
      if (ls >> r >> g >> b) {
        auto to8 = [](double v) {
          const double s = v <= 1.0 ? v * 255.0 : v;  // 0..1 (common) or 0..255
          return static_cast<uint8_t>(std::lround(std::min(255.0, std::max(0.0, s))));
        };
        c = Rgb8{to8(r), to8(g), to8(b)};
        any_color = true;
      }
      colors.push_back(c);
    } else if (kw == "vn") {
      double x, y, z;
      if (!(ls >> x >> y >> z)) Fail(path, ":", line_no, ": malformed normal '", line, "'");
      file_normals.emplace_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
    } else if (kw == "f") {
      std::vector<Corner> poly;
      std::string tok;
      while (ls >> tok) {
        // v, v/vt, v//vn, v/vt/vn
        const std::size_t s1 = tok.find('/');
        long vi = 0, ni = 0;
        if (!ParseLong(tok.substr(0, s1), vi)) Fail(path, ":", line_no, ": malformed face corner '", tok, "'");
        Corner c{ResolveIndex(vi, positions.size(), path, line_no, "vertex"), -1};
        if (s1 != std::string::npos) {
          const std::size_t s2 = tok.find('/', s1 + 1);
          if (s2 != std::string::npos && s2 + 1 < tok.size()) {
            if (!ParseLong(tok.substr(s2 + 1), ni)) Fail(path, ":", line_no, ": malformed face corner '", tok, "'");
            c.n = ResolveIndex(ni, file_normals.size(), path, line_no, "normal");
          }
        }
        poly.push_back(c);
      }
      if (poly.size() < 3) Fail(path, ":", line_no, ": face with fewer than 3 corners");
      polygons.push_back(std::move(poly));
    }
    // vt, o, g, s, usemtl, mtllib, l, p: ignored
  }
  Mesh mesh;
  mesh.vertices = std::move(positions);
  if (any_color) mesh.colors = std::move(colors);
  bool any_normal = false;
  for (const auto& p : polygons)
    for (const auto& c : p) any_normal = any_normal || c.n >= 0;
  if (any_normal) mesh.normals.assign(mesh.vertices.size(), Eigen::Vector3f::Zero());
  for (const auto& p : polygons) {
    for (const auto& c : p)
      if (c.n >= 0) mesh.normals[static_cast<std::size_t>(c.v)] = file_normals[static_cast<std::size_t>(c.n)];
    for (std::size_t k = 1; k + 1 < p.size(); ++k) mesh.faces.emplace_back(p[0].v, p[k].v, p[k + 1].v);
  }
  return mesh;
}

void WriteObj(const std::string& path, const Mesh& mesh) {
  const bool normals = mesh.has_normals();
  const bool colors = mesh.has_colors();
  FF_CHECK(!normals || mesh.normals.size() == mesh.vertices.size(), path, ": normals/vertices mismatch");
  FF_CHECK(!colors || mesh.colors.size() == mesh.vertices.size(), path, ": colours/vertices mismatch");
  WriteFileAtomic(path, [&](std::ostream& os) {
    os << "# written by Freeform\n";
    os.precision(9);
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
      const auto& v = mesh.vertices[i];
      os << "v " << v.x() << ' ' << v.y() << ' ' << v.z();
      if (colors)
        os << ' ' << mesh.colors[i].r / 255.0 << ' ' << mesh.colors[i].g / 255.0 << ' '
           << mesh.colors[i].b / 255.0;
      os << '\n';
    }
    if (normals)
      for (const auto& n : mesh.normals) os << "vn " << n.x() << ' ' << n.y() << ' ' << n.z() << '\n';
    for (const auto& f : mesh.faces) {
      os << 'f';
      for (int k = 0; k < 3; ++k) {
        os << ' ' << f[k] + 1;
        if (normals) os << "//" << f[k] + 1;
      }
      os << '\n';
    }
  });
}

}  // namespace ff
