// PNG reading and writing through libpng: 16-bit depth maps, 8-bit grey and RGB images.
//
// Depth convention: the library holds depth as float metres with 0 = invalid; files hold
// integers with `units_per_metre` counts per metre (TUM: 5000, 7-Scenes / Kinect mm: 1000).
// Errors (missing file, not a PNG, truncated or corrupt data, wrong bit depth or channels) throw
// ff::Error whose message starts with the file name. Writes are atomic (see atomic_file.h).
//
// The *Into variants reuse the destination's buffer (no allocation when the size is unchanged),
// for sources that read one file per frame.
#pragma once

#include <cstdint>
#include <string>

#include "ff/core/image.h"

namespace ff {

/// Header facts of a PNG file, without decoding pixels.
struct PngInfo {
  int width = 0;
  int height = 0;
  int bit_depth = 0;  // bits per channel: 1, 2, 4, 8 or 16
  int channels = 0;   // 1 grey, 2 grey+alpha, 3 RGB, 4 RGBA (palette counts as 3)
};
PngInfo ReadPngInfo(const std::string& path);

/// 16-bit single-channel PNG (big-endian in the file, host order in memory).
Image<uint16_t> ReadPng16(const std::string& path);
void ReadPng16Into(const std::string& path, Image<uint16_t>& out);
void WritePng16(const std::string& path, ImageView<const uint16_t> image);

/// 8-bit colour PNG; grey, grey+alpha, palette, RGB and RGBA are accepted (alpha dropped,
/// grey replicated, 16-bit reduced to 8).
Image<Rgb8> ReadPngRgb(const std::string& path);
void ReadPngRgbInto(const std::string& path, Image<Rgb8>& out);
void WritePngRgb(const std::string& path, ImageView<const Rgb8> image);

/// 8-bit single-channel PNG.
void WritePngGray8(const std::string& path, ImageView<const uint8_t> image);

/// Depth in metres from a 16-bit PNG: value / units_per_metre; 0 and `invalid_value` become 0.
Image<float> ReadDepthPng(const std::string& path, double units_per_metre,
                          uint16_t invalid_value = 0);
/// As ReadDepthPng, decoding through `scratch` and writing into `depth_m` (both reused).
void ReadDepthPngInto(const std::string& path, double units_per_metre, uint16_t invalid_value,
                      Image<uint16_t>& scratch, Image<float>& depth_m);

/// Converts 16-bit raw depth to metres (0 and `invalid_value` -> 0) into `depth_m` (resized).
void RawDepthToMetres(ImageView<const uint16_t> raw, double units_per_metre,
                      uint16_t invalid_value, Image<float>& depth_m);

/// Writes depth metres as round(d * units_per_metre), clamped to 65535; 0, negative and
/// non-finite depths are written as 0.
void WriteDepthPng(const std::string& path, ImageView<const float> depth_m,
                   double units_per_metre);

}  // namespace ff
