#include "ff/io/png.h"

#include <png.h>

#include <cerrno>
#include <cmath>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <vector>

#include "ff/io/atomic_file.h"

namespace ff {

namespace {

// libpng reports errors by longjmp. Jumping over C++ objects with destructors is undefined, so
// every function that calls setjmp below holds only trivially destructible locals; the C++
// side (allocation, exceptions) happens outside them, based on their bool result.

struct PngErrorSink {
  char message[256] = {};
};

extern "C" void FfPngError(png_structp png, png_const_charp msg) {
  auto* sink = static_cast<PngErrorSink*>(png_get_error_ptr(png));
  if (sink != nullptr) std::snprintf(sink->message, sizeof(sink->message), "%s", msg);
  png_longjmp(png, 1);
}

extern "C" void FfPngWarning(png_structp, png_const_charp) {}  // warnings are not errors

// Owns the libpng read state and the FILE*.
struct PngReadState {
  PngErrorSink sink;
  std::FILE* fp = nullptr;
  png_structp png = nullptr;
  png_infop info = nullptr;
  ~PngReadState() {
    if (png != nullptr) png_destroy_read_struct(&png, info != nullptr ? &info : nullptr, nullptr);
    if (fp != nullptr) std::fclose(fp);
  }
};

enum class Want { kInfo, kGray16, kRgb8 };

struct Header {
  png_uint_32 width = 0, height = 0;
  int bit_depth = 0, color_type = 0, channels = 0;
};

bool ReadHeaderUnsafe(PngReadState& s, Header& h) {
  if (setjmp(png_jmpbuf(s.png))) return false;
  png_init_io(s.png, s.fp);
  png_set_sig_bytes(s.png, 8);
  png_read_info(s.png, s.info);
  h.width = png_get_image_width(s.png, s.info);
  h.height = png_get_image_height(s.png, s.info);
  h.bit_depth = png_get_bit_depth(s.png, s.info);
  h.color_type = png_get_color_type(s.png, s.info);
  h.channels = png_get_channels(s.png, s.info);
  return true;
}

bool SetTransformsUnsafe(PngReadState& s, const Header& h, Want want) {
  if (setjmp(png_jmpbuf(s.png))) return false;
  if (want == Want::kGray16) {
    if (h.bit_depth == 16) png_set_swap(s.png);  // file is big-endian
  } else if (want == Want::kRgb8) {
    if (h.color_type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(s.png);
    if (h.color_type == PNG_COLOR_TYPE_GRAY && h.bit_depth < 8) png_set_expand_gray_1_2_4_to_8(s.png);
    if (h.bit_depth == 16) png_set_strip_16(s.png);
    png_set_strip_alpha(s.png);  // no-op without alpha
    if (h.color_type == PNG_COLOR_TYPE_GRAY || h.color_type == PNG_COLOR_TYPE_GRAY_ALPHA)
      png_set_gray_to_rgb(s.png);
  }
  png_set_interlace_handling(s.png);
  png_read_update_info(s.png, s.info);
  return true;
}

bool ReadRowsUnsafe(PngReadState& s, png_bytepp rows) {
  if (setjmp(png_jmpbuf(s.png))) return false;
  png_read_image(s.png, rows);
  png_read_end(s.png, nullptr);
  return true;
}

[[noreturn]] void FailPng(const std::string& path, const PngErrorSink& sink, const char* what) {
  const char* detail = sink.message[0] != '\0' ? sink.message : "unknown libpng error";
  Fail(path, ": ", what, " (", detail, ")");
}

void OpenPng(PngReadState& s, const std::string& path, Header& h) {
  s.fp = std::fopen(path.c_str(), "rb");
  if (s.fp == nullptr) {
    if (errno == ENOENT) Fail(path, ": no such file");
    Fail(path, ": cannot open (", std::strerror(errno), ")");
  }
  png_byte sig[8] = {};
  const std::size_t n = std::fread(sig, 1, 8, s.fp);
  if (n != 8 || png_sig_cmp(sig, 0, 8) != 0) {
    Fail(path, ": not a PNG file", n == 0 ? " (empty)" : "");
  }
  s.png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &s.sink, FfPngError, FfPngWarning);
  FF_CHECK(s.png != nullptr, path, ": libpng initialisation failed");
  s.info = png_create_info_struct(s.png);
  FF_CHECK(s.info != nullptr, path, ": libpng initialisation failed");
  if (!ReadHeaderUnsafe(s, h)) FailPng(path, s.sink, "corrupt PNG header");
}

const char* ColorTypeName(int color_type) {
  switch (color_type) {
    case PNG_COLOR_TYPE_GRAY: return "grey";
    case PNG_COLOR_TYPE_GRAY_ALPHA: return "grey+alpha";
    case PNG_COLOR_TYPE_PALETTE: return "palette";
    case PNG_COLOR_TYPE_RGB: return "RGB";
    case PNG_COLOR_TYPE_RGB_ALPHA: return "RGBA";
    default: return "unknown";
  }
}

// Decodes a PNG into `out` (resized; its buffer reused when large enough).
template <typename T>
void DecodeInto(const std::string& path, Want want, Image<T>& out) {
  PngReadState s;
  Header h;
  OpenPng(s, path, h);
  if (want == Want::kGray16) {
    if (h.bit_depth != 16 || h.color_type != PNG_COLOR_TYPE_GRAY) {
      Fail(path, ": expected a 16-bit single-channel PNG, got ", h.bit_depth, "-bit ",
           ColorTypeName(h.color_type));
    }
  }
  FF_CHECK(h.width > 0 && h.height > 0 && h.width < (1u << 20) && h.height < (1u << 20), path,
           ": implausible PNG size ", h.width, "x", h.height);
  if (!SetTransformsUnsafe(s, h, want)) FailPng(path, s.sink, "corrupt PNG");
  const std::size_t rowbytes = png_get_rowbytes(s.png, s.info);
  FF_CHECK(rowbytes == h.width * sizeof(T), path, ": unexpected PNG row size ", rowbytes);
  out.resize(static_cast<int>(h.width), static_cast<int>(h.height));
  std::vector<png_bytep> rows(h.height);
  for (png_uint_32 y = 0; y < h.height; ++y) rows[y] = reinterpret_cast<png_bytep>(out.row(static_cast<int>(y)));
  if (!ReadRowsUnsafe(s, rows.data())) FailPng(path, s.sink, "truncated or corrupt PNG data");
}

// --- writing ---------------------------------------------------------------------------------

struct PngWriteState {
  PngErrorSink sink;
  std::FILE* fp = nullptr;
  png_structp png = nullptr;
  png_infop info = nullptr;
  ~PngWriteState() {
    if (png != nullptr) png_destroy_write_struct(&png, info != nullptr ? &info : nullptr);
    if (fp != nullptr) std::fclose(fp);
  }
};

bool WriteUnsafe(PngWriteState& s, png_uint_32 w, png_uint_32 h, int bit_depth, int color_type,
                 png_bytepp rows) {
  if (setjmp(png_jmpbuf(s.png))) return false;
  png_init_io(s.png, s.fp);
  png_set_IHDR(s.png, s.info, w, h, bit_depth, color_type, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(s.png, 3);  // depth maps: fast, still ~2x smaller than raw
  png_write_info(s.png, s.info);
  if (bit_depth == 16) png_set_swap(s.png);  // host little-endian -> file big-endian
  png_write_image(s.png, rows);
  png_write_end(s.png, nullptr);
  return true;
}

template <typename T>
void WritePngImpl(const std::string& path, ImageView<const T> image, int bit_depth, int color_type) {
  FF_CHECK(!image.empty(), path, ": cannot write an empty image");
  AtomicOutputPath out(path);
  {
    PngWriteState s;
    s.fp = std::fopen(out.temp_path().c_str(), "wb");
    if (s.fp == nullptr) Fail(path, ": cannot create file (", std::strerror(errno), ")");
    s.png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &s.sink, FfPngError, FfPngWarning);
    FF_CHECK(s.png != nullptr, path, ": libpng initialisation failed");
    s.info = png_create_info_struct(s.png);
    FF_CHECK(s.info != nullptr, path, ": libpng initialisation failed");
    std::vector<png_bytep> rows(static_cast<std::size_t>(image.height()));
    for (int y = 0; y < image.height(); ++y)
      rows[static_cast<std::size_t>(y)] = reinterpret_cast<png_bytep>(const_cast<T*>(image.row(y)));
    if (!WriteUnsafe(s, static_cast<png_uint_32>(image.width()),
                     static_cast<png_uint_32>(image.height()), bit_depth, color_type, rows.data())) {
      FailPng(path, s.sink, "PNG write failed");
    }
    const int rc = std::fclose(s.fp);
    s.fp = nullptr;
    if (rc != 0) Fail(path, ": write failed (", std::strerror(errno), ")");
  }
  out.Commit();
}

}  // namespace

PngInfo ReadPngInfo(const std::string& path) {
  PngReadState s;
  Header h;
  OpenPng(s, path, h);
  PngInfo info;
  info.width = static_cast<int>(h.width);
  info.height = static_cast<int>(h.height);
  info.bit_depth = h.bit_depth;
  info.channels = h.color_type == PNG_COLOR_TYPE_PALETTE ? 3 : h.channels;
  return info;
}

void ReadPng16Into(const std::string& path, Image<uint16_t>& out) {
  DecodeInto(path, Want::kGray16, out);
}

Image<uint16_t> ReadPng16(const std::string& path) {
  Image<uint16_t> out;
  ReadPng16Into(path, out);
  return out;
}

void ReadPngRgbInto(const std::string& path, Image<Rgb8>& out) {
  static_assert(sizeof(Rgb8) == 3, "Rgb8 must be packed r, g, b");
  DecodeInto(path, Want::kRgb8, out);
}

Image<Rgb8> ReadPngRgb(const std::string& path) {
  Image<Rgb8> out;
  ReadPngRgbInto(path, out);
  return out;
}

void WritePng16(const std::string& path, ImageView<const uint16_t> image) {
  WritePngImpl(path, image, 16, PNG_COLOR_TYPE_GRAY);
}

void WritePngRgb(const std::string& path, ImageView<const Rgb8> image) {
  WritePngImpl(path, image, 8, PNG_COLOR_TYPE_RGB);
}

void WritePngGray8(const std::string& path, ImageView<const uint8_t> image) {
  WritePngImpl(path, image, 8, PNG_COLOR_TYPE_GRAY);
}

void RawDepthToMetres(ImageView<const uint16_t> raw, double units_per_metre,
                      uint16_t invalid_value, Image<float>& depth_m) {
  FF_CHECK(units_per_metre > 0 && std::isfinite(units_per_metre),
           "depth units per metre must be positive, got ", units_per_metre);
  depth_m.resize(raw.width(), raw.height());
  const float scale = static_cast<float>(1.0 / units_per_metre);
  for (int y = 0; y < raw.height(); ++y) {
    const uint16_t* src = raw.row(y);
    float* dst = depth_m.row(y);
    for (int x = 0; x < raw.width(); ++x) {
      const uint16_t v = src[x];
      dst[x] = (v == 0 || v == invalid_value) ? 0.0f : static_cast<float>(v) * scale;
    }
  }
}

void ReadDepthPngInto(const std::string& path, double units_per_metre, uint16_t invalid_value,
                      Image<uint16_t>& scratch, Image<float>& depth_m) {
  ReadPng16Into(path, scratch);
  RawDepthToMetres(scratch.view(), units_per_metre, invalid_value, depth_m);
}

Image<float> ReadDepthPng(const std::string& path, double units_per_metre, uint16_t invalid_value) {
  FF_CHECK(units_per_metre > 0 && std::isfinite(units_per_metre), path,
           ": depth units per metre must be positive, got ", units_per_metre);
  Image<uint16_t> raw;
  Image<float> depth;
  ReadDepthPngInto(path, units_per_metre, invalid_value, raw, depth);
  return depth;
}

void WriteDepthPng(const std::string& path, ImageView<const float> depth_m, double units_per_metre) {
  FF_CHECK(units_per_metre > 0 && std::isfinite(units_per_metre), path,
           ": depth units per metre must be positive, got ", units_per_metre);
  Image<uint16_t> raw(depth_m.width(), depth_m.height());
  for (int y = 0; y < depth_m.height(); ++y) {
    const float* src = depth_m.row(y);
    uint16_t* dst = raw.row(y);
    for (int x = 0; x < depth_m.width(); ++x) {
      const double v = static_cast<double>(src[x]) * units_per_metre;
      if (!(v > 0) || !std::isfinite(v)) {
        dst[x] = 0;
      } else {
        const double r = std::round(v);
        dst[x] = r >= 65535.0 ? uint16_t{65535} : static_cast<uint16_t>(r);
      }
    }
  }
  WritePng16(path, raw.view());
}

}  // namespace ff
