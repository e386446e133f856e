#include "ff/io/ply.h"

#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"

namespace ff {

namespace {

enum class Type { kInt8, kUInt8, kInt16, kUInt16, kInt32, kUInt32, kFloat32, kFloat64, kInvalid };

Type ParseType(const std::string& s) {
  if (s == "char" || s == "int8") return Type::kInt8;
  if (s == "uchar" || s == "uint8") return Type::kUInt8;
  if (s == "short" || s == "int16") return Type::kInt16;
  if (s == "ushort" || s == "uint16") return Type::kUInt16;
  if (s == "int" || s == "int32") return Type::kInt32;
  if (s == "uint" || s == "uint32") return Type::kUInt32;
  if (s == "float" || s == "float32") return Type::kFloat32;
  if (s == "double" || s == "float64") return Type::kFloat64;
  return Type::kInvalid;
}

int TypeSize(Type t) {
  switch (t) {
    case Type::kInt8: case Type::kUInt8: return 1;
    case Type::kInt16: case Type::kUInt16: return 2;
    case Type::kInt32: case Type::kUInt32: case Type::kFloat32: return 4;
    case Type::kFloat64: return 8;
    default: return 0;
  }
}

struct Property {
  std::string name;
  Type type = Type::kInvalid;        // value type (list: item type)
  bool is_list = false;
  Type count_type = Type::kInvalid;  // list count type
};

struct Element {
  std::string name;
  std::size_t count = 0;
  std::vector<Property> properties;
};

// Reads values of a property from binary little-endian bytes or ASCII tokens.
class Reader {
 public:
  Reader(std::istream& in, bool binary, const std::string& path)
      : in_(in), binary_(binary), path_(path) {}

  double Read(Type t) {
    if (!binary_) return ReadAscii();
    unsigned char b[8];
    const int n = TypeSize(t);
    in_.read(reinterpret_cast<char*>(b), n);
    if (in_.gcount() != n) Fail(path_, ": truncated PLY data (file ends inside element '", element_, "')");
    // Little-endian assembly (portable; the host is little-endian in practice).
    uint64_t u = 0;
    for (int i = n - 1; i >= 0; --i) u = (u << 8) | b[i];
    switch (t) {
      case Type::kInt8: return static_cast<int8_t>(u);
      case Type::kUInt8: return static_cast<uint8_t>(u);
      case Type::kInt16: return static_cast<int16_t>(u);
      case Type::kUInt16: return static_cast<uint16_t>(u);
      case Type::kInt32: return static_cast<int32_t>(u);
      case Type::kUInt32: return static_cast<uint32_t>(u);
      case Type::kFloat32: {
        const uint32_t u32 = static_cast<uint32_t>(u);
        float f;
        std::memcpy(&f, &u32, 4);
        return f;
      }
      case Type::kFloat64: {
        double d;
        std::memcpy(&d, &u, 8);
        return d;
      }
      default: return 0;
    }
  }

  void Skip(Type t) {
    if (!binary_) {
      ReadAscii();
      return;
    }
    in_.ignore(TypeSize(t));
    if (in_.gcount() != TypeSize(t)) Fail(path_, ": truncated PLY data (file ends inside element '", element_, "')");
  }

  void SetElement(const std::string& e) { element_ = e; }

 private:
  double ReadAscii() {
    std::string tok;
    if (!(in_ >> tok)) Fail(path_, ": truncated PLY data (file ends inside element '", element_, "')");
    try {
      std::size_t used = 0;
      const double v = std::stod(tok, &used);
      if (used != tok.size()) throw std::invalid_argument(tok);
      return v;
    } catch (const std::exception&) {
      Fail(path_, ": malformed number '", tok, "' in element '", element_, "'");
    }
  }

  std::istream& in_;
  bool binary_;
  const std::string& path_;
  std::string element_;
};

}  // namespace

Mesh ReadPly(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    ReadTextFile(path);  // throws the precise reason (missing, directory, permissions)
    Fail(path, ": cannot open");
  }
  std::string line;
  if (!std::getline(in, line) || (line != "ply" && line != "ply\r")) Fail(path, ": not a PLY file (no 'ply' magic line)");

  bool binary = false, have_format = false;
  std::vector<Element> elements;
  int line_no = 1;
  while (true) {
    if (!std::getline(in, line)) Fail(path, ": malformed PLY header (no end_header)");
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string kw;
    ls >> kw;
    if (kw.empty() || kw == "comment" || kw == "obj_info") continue;
    if (kw == "end_header") break;
    if (kw == "format") {
      std::string fmt, version;
      ls >> fmt >> version;
      if (fmt == "ascii") binary = false;
      else if (fmt == "binary_little_endian") binary = true;
      else if (fmt == "binary_big_endian") Fail(path, ": binary_big_endian PLY is not supported");
      else Fail(path, ":", line_no, ": unknown PLY format '", fmt, "'");
      have_format = true;
    } else if (kw == "element") {
      Element e;
      long long count = -1;
      ls >> e.name >> count;
      if (e.name.empty() || !ls || count < 0) Fail(path, ":", line_no, ": malformed element line '", line, "'");
      e.count = static_cast<std::size_t>(count);
      elements.push_back(e);
    } else if (kw == "property") {
      if (elements.empty()) Fail(path, ":", line_no, ": property before any element");
      Property p;
      std::string t;
      ls >> t;
      if (t == "list") {
        std::string ct, it;
        ls >> ct >> it >> p.name;
        p.is_list = true;
        p.count_type = ParseType(ct);
        p.type = ParseType(it);
        if (p.count_type == Type::kInvalid || p.type == Type::kInvalid || p.name.empty())
          Fail(path, ":", line_no, ": malformed list property '", line, "'");
        if (p.count_type == Type::kFloat32 || p.count_type == Type::kFloat64)
          Fail(path, ":", line_no, ": list count must be an integer type");
      } else {
        p.type = ParseType(t);
        ls >> p.name;
        if (p.type == Type::kInvalid || p.name.empty())
          Fail(path, ":", line_no, ": malformed property '", line, "'");
      }
      elements.back().properties.push_back(p);
    } else {
      Fail(path, ":", line_no, ": unknown PLY header keyword '", kw, "'");
    }
  }
  if (!have_format) Fail(path, ": malformed PLY header (no format line)");

  Mesh mesh;
  Reader reader(in, binary, path);
  for (const Element& e : elements) {
    reader.SetElement(e.name);
    if (e.name == "vertex") {
      int ix = -1, iy = -1, iz = -1, inx = -1, iny = -1, inz = -1, ir = -1, ig = -1, ib = -1;
      for (int i = 0; i < static_cast<int>(e.properties.size()); ++i) {
        const Property& p = e.properties[static_cast<std::size_t>(i)];
        if (p.is_list) continue;
        if (p.name == "x") ix = i;
        else if (p.name == "y") iy = i;
        else if (p.name == "z") iz = i;
        else if (p.name == "nx") inx = i;
        else if (p.name == "ny") iny = i;
        else if (p.name == "nz") inz = i;
        else if (p.name == "red" || p.name == "r") ir = i;
        else if (p.name == "green" || p.name == "g") ig = i;
        else if (p.name == "blue" || p.name == "b") ib = i;
      }
      if (ix < 0 || iy < 0 || iz < 0) Fail(path, ": vertex element lacks x, y or z");
      const bool normals = inx >= 0 && iny >= 0 && inz >= 0;
      const bool colors = ir >= 0 && ig >= 0 && ib >= 0;
      if (e.count > (1u << 30)) Fail(path, ": implausible vertex count ", e.count);
      mesh.vertices.resize(e.count);
      if (normals) mesh.normals.resize(e.count);
      if (colors) mesh.colors.resize(e.count);
      std::vector<double> values(e.properties.size());
      for (std::size_t v = 0; v < e.count; ++v) {
        for (std::size_t i = 0; i < e.properties.size(); ++i) {
          const Property& p = e.properties[i];
          if (p.is_list) {
            const double n = reader.Read(p.count_type);
            for (long long k = 0; k < static_cast<long long>(n); ++k) reader.Skip(p.type);
          } else {
            values[i] = reader.Read(p.type);
          }
        }
        mesh.vertices[v] = Eigen::Vector3f(static_cast<float>(values[static_cast<std::size_t>(ix)]),
                                           static_cast<float>(values[static_cast<std::size_t>(iy)]),
                                           static_cast<float>(values[static_cast<std::size_t>(iz)]));
        if (normals)
          mesh.normals[v] = Eigen::Vector3f(static_cast<float>(values[static_cast<std::size_t>(inx)]),
                                            static_cast<float>(values[static_cast<std::size_t>(iny)]),
                                            static_cast<float>(values[static_cast<std::size_t>(inz)]));
        if (colors) {
          auto to8 = [&](int idx) {
            const double c = values[static_cast<std::size_t>(idx)];
            return static_cast<uint8_t>(c < 0 ? 0 : c > 255 ? 255 : c);
          };
          mesh.colors[v] = Rgb8{to8(ir), to8(ig), to8(ib)};
        }
      }
    } else if (e.name == "face") {
      if (e.count > (1u << 30)) Fail(path, ": implausible face count ", e.count);
      mesh.faces.reserve(e.count);
      int list_index = -1;
      for (int i = 0; i < static_cast<int>(e.properties.size()); ++i) {
        const Property& p = e.properties[static_cast<std::size_t>(i)];
        if (p.is_list && (p.name == "vertex_indices" || p.name == "vertex_index")) list_index = i;
      }
      if (list_index < 0) Fail(path, ": face element lacks a vertex_indices list");
      std::vector<int> corners;
      for (std::size_t f = 0; f < e.count; ++f) {
        for (int i = 0; i < static_cast<int>(e.properties.size()); ++i) {
          const Property& p = e.properties[static_cast<std::size_t>(i)];
          if (!p.is_list) {
            reader.Skip(p.type);
            continue;
          }
          const double n = reader.Read(p.count_type);
          if (n < 0 || n > 1e6) Fail(path, ": face ", f, " has an implausible corner count ", n);
          if (i != list_index) {
            for (long long k = 0; k < static_cast<long long>(n); ++k) reader.Skip(p.type);
            continue;
          }
          corners.resize(static_cast<std::size_t>(n));
          for (auto& c : corners) {
            const double idx = reader.Read(p.type);
            if (idx < 0 || idx >= static_cast<double>(mesh.vertices.size()))
              Fail(path, ": face ", f, " references vertex ", idx, " but there are ",
                   mesh.vertices.size(), " vertices");
            c = static_cast<int>(idx);
          }
          if (corners.size() < 3) Fail(path, ": face ", f, " has fewer than 3 corners");
          for (std::size_t k = 1; k + 1 < corners.size(); ++k)  // fan triangulation
            mesh.faces.emplace_back(corners[0], corners[k], corners[k + 1]);
        }
      }
    } else {
      for (std::size_t k = 0; k < e.count; ++k) {
        for (const Property& p : e.properties) {
          if (p.is_list) {
            const double n = reader.Read(p.count_type);
            for (long long j = 0; j < static_cast<long long>(n); ++j) reader.Skip(p.type);
          } else {
            reader.Skip(p.type);
          }
        }
      }
    }
  }
  return mesh;
}

namespace {

template <typename T>
void PutLe(std::ostream& os, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));  // host is little-endian (x86-64, ARM64)
  os.write(b, sizeof(T));
}

}  // namespace

void WritePly(const std::string& path, const Mesh& mesh, PlyFormat format) {
  const bool normals = mesh.has_normals();
  const bool colors = mesh.has_colors();
  FF_CHECK(!normals || mesh.normals.size() == mesh.vertices.size(), path, ": mesh has ",
           mesh.normals.size(), " normals for ", mesh.vertices.size(), " vertices");
  FF_CHECK(!colors || mesh.colors.size() == mesh.vertices.size(), path, ": mesh has ",
           mesh.colors.size(), " colours for ", mesh.vertices.size(), " vertices");
  for (const auto& f : mesh.faces) {
    for (int k = 0; k < 3; ++k)
      FF_CHECK(f[k] >= 0 && static_cast<std::size_t>(f[k]) < mesh.vertices.size(), path,
               ": face references vertex ", f[k], " out of ", mesh.vertices.size());
  }
  const bool binary = format == PlyFormat::kBinary;
  WriteFileAtomic(path, [&](std::ostream& os) {
    os << "ply\nformat " << (binary ? "binary_little_endian" : "ascii") << " 1.0\n"
       << "comment written by Freeform\n"
       << "element vertex " << mesh.vertices.size() << "\n"
       << "property float x\nproperty float y\nproperty float z\n";
    if (normals) os << "property float nx\nproperty float ny\nproperty float nz\n";
    if (colors) os << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    if (!mesh.faces.empty())
      os << "element face " << mesh.faces.size() << "\nproperty list uchar int vertex_indices\n";
    os << "end_header\n";
    if (binary) {
      for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
        for (int k = 0; k < 3; ++k) PutLe<float>(os, mesh.vertices[i][k]);
        if (normals)
          for (int k = 0; k < 3; ++k) PutLe<float>(os, mesh.normals[i][k]);
        if (colors) {
          PutLe<uint8_t>(os, mesh.colors[i].r);
          PutLe<uint8_t>(os, mesh.colors[i].g);
          PutLe<uint8_t>(os, mesh.colors[i].b);
        }
      }
      for (const auto& f : mesh.faces) {
        PutLe<uint8_t>(os, 3);
        for (int k = 0; k < 3; ++k) PutLe<int32_t>(os, f[k]);
      }
    } else {
      os.precision(9);  // float round trip
      for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
        const auto& v = mesh.vertices[i];
        os << v.x() << ' ' << v.y() << ' ' << v.z();
        if (normals) os << ' ' << mesh.normals[i].x() << ' ' << mesh.normals[i].y() << ' ' << mesh.normals[i].z();
        if (colors)
          os << ' ' << int{mesh.colors[i].r} << ' ' << int{mesh.colors[i].g} << ' ' << int{mesh.colors[i].b};
        os << '\n';
      }
      for (const auto& f : mesh.faces) os << "3 " << f[0] << ' ' << f[1] << ' ' << f[2] << '\n';
    }
  });
}

}  // namespace ff
