#include "ff/io/png.h"

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"
#include "testing/testing.h"

namespace ff {
namespace {

namespace fs = std::filesystem;

// Expects `f` to throw ff::Error whose message contains every needle.
template <typename F>
void ExpectErrorContaining(F&& f, const std::string& a, const std::string& b = "") {
  try {
    f();
    ADD_FAILURE() << "expected ff::Error containing '" << a << "'";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(a), std::string::npos) << m;
    EXPECT_NE(m.find(b), std::string::npos) << m;
  }
}

Image<uint16_t> Ramp16(int w, int h) {
  Image<uint16_t> img(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) img(x, y) = static_cast<uint16_t>((x * 977 + y * 31337) & 0xffff);
  img(0, 0) = 0;
  img(1, 0) = 65535;
  img(2, 0) = 0x0102;  // byte order check
  return img;
}

TEST(Png, RoundTrip16) {
  const std::string dir = testing::ScratchDir("png16");
  const Image<uint16_t> img = Ramp16(37, 23);
  WritePng16(dir + "/a.png", img);
  const Image<uint16_t> back = ReadPng16(dir + "/a.png");
  ASSERT_EQ(back.width(), 37);
  ASSERT_EQ(back.height(), 23);
  for (int y = 0; y < 23; ++y)
    for (int x = 0; x < 37; ++x) ASSERT_EQ(back(x, y), img(x, y)) << x << "," << y;
  const PngInfo info = ReadPngInfo(dir + "/a.png");
  EXPECT_EQ(info.bit_depth, 16);
  EXPECT_EQ(info.channels, 1);
}

TEST(Png, BigEndianOnDisk) {
  const std::string dir = testing::ScratchDir("png16_be");
  Image<uint16_t> img(1, 1, uint16_t{0x1234});
  WritePng16(dir + "/a.png", img);
  // Decode with the 8-bit path (16-bit reduced to 8 keeps the high byte): 0x12.
  const Image<Rgb8> rgb = ReadPngRgb(dir + "/a.png");
  EXPECT_EQ(rgb(0, 0).r, 0x12);
}

TEST(Png, ReadIntoReusesBuffer) {
  const std::string dir = testing::ScratchDir("png16_reuse");
  WritePng16(dir + "/a.png", Ramp16(16, 8));
  Image<uint16_t> buf(16, 8);
  const uint16_t* before = buf.data();
  ReadPng16Into(dir + "/a.png", buf);
  EXPECT_EQ(buf.data(), before);
  EXPECT_EQ(buf(2, 0), 0x0102);
}

TEST(Png, RoundTripRgbAndGray) {
  const std::string dir = testing::ScratchDir("png8");
  Image<Rgb8> rgb(5, 4);
  Image<uint8_t> gray(5, 4);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 5; ++x) {
      rgb(x, y) = Rgb8{static_cast<uint8_t>(x * 50), static_cast<uint8_t>(y * 60), 7};
      gray(x, y) = static_cast<uint8_t>(x + 10 * y);
    }
  WritePngRgb(dir + "/c.png", rgb);
  WritePngGray8(dir + "/g.png", gray);
  const Image<Rgb8> c = ReadPngRgb(dir + "/c.png");
  const Image<Rgb8> g = ReadPngRgb(dir + "/g.png");  // grey expanded to RGB
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 5; ++x) {
      EXPECT_EQ(c(x, y).r, rgb(x, y).r);
      EXPECT_EQ(c(x, y).g, rgb(x, y).g);
      EXPECT_EQ(c(x, y).b, rgb(x, y).b);
      EXPECT_EQ(g(x, y).r, gray(x, y));
      EXPECT_EQ(g(x, y).b, gray(x, y));
    }
  // An 8-bit file is not a 16-bit depth map.
  ExpectErrorContaining([&] { ReadPng16(dir + "/g.png"); }, dir + "/g.png", "16-bit");
}

TEST(Png, DepthMetresRoundTrip) {
  const std::string dir = testing::ScratchDir("png_depth");
  Image<float> d(4, 2, 0.0f);
  d(0, 0) = 1.0f;
  d(1, 0) = 0.5432f;
  d(2, 0) = 100.0f;  // 500000 counts: clamps to 65535
  d(3, 0) = -1.0f;   // invalid -> 0
  d(0, 1) = 0.0f;
  d(1, 1) = 2.1f;
  WriteDepthPng(dir + "/d.png", d, 5000);
  const Image<uint16_t> raw = ReadPng16(dir + "/d.png");
  EXPECT_EQ(raw(0, 0), 5000);
  EXPECT_EQ(raw(1, 0), 2716);
  EXPECT_EQ(raw(2, 0), 65535);
  EXPECT_EQ(raw(3, 0), 0);
  EXPECT_EQ(raw(1, 1), 10500);
  const Image<float> back = ReadDepthPng(dir + "/d.png", 5000);
  EXPECT_FLOAT_EQ(back(0, 0), 1.0f);
  EXPECT_NEAR(back(1, 0), 0.5432f, 1e-4);
  EXPECT_EQ(back(0, 1), 0.0f);
  // 65535 as the invalid marker (7-Scenes) becomes 0.
  const Image<float> marked = ReadDepthPng(dir + "/d.png", 5000, 65535);
  EXPECT_EQ(marked(2, 0), 0.0f);
  EXPECT_NEAR(marked(1, 1), 2.1f, 1e-6);
}

TEST(Png, Errors) {
  const std::string dir = testing::ScratchDir("png_errors");
  ExpectErrorContaining([&] { ReadPng16(dir + "/missing.png"); }, dir + "/missing.png", "no such file");

  WriteTextFileAtomic(dir + "/text.png", "this is not a png, just text\n");
  ExpectErrorContaining([&] { ReadPng16(dir + "/text.png"); }, dir + "/text.png", "not a PNG");
  WriteTextFileAtomic(dir + "/empty.png", "");
  ExpectErrorContaining([&] { ReadPngRgb(dir + "/empty.png"); }, dir + "/empty.png", "not a PNG");

  // Truncated: a valid file cut in the middle of the image data.
  WritePng16(dir + "/full.png", Ramp16(200, 100));
  const std::string bytes = ReadTextFile(dir + "/full.png");
  ASSERT_GT(bytes.size(), 200u);
  WriteTextFileAtomic(dir + "/cut.png", bytes.substr(0, bytes.size() / 2));
  ExpectErrorContaining([&] { ReadPng16(dir + "/cut.png"); }, dir + "/cut.png", "truncated");
  // Cut inside the header.
  WriteTextFileAtomic(dir + "/cut_header.png", bytes.substr(0, 20));
  ExpectErrorContaining([&] { ReadPng16(dir + "/cut_header.png"); }, dir + "/cut_header.png", "corrupt");

  // Corrupt: flip bytes in the compressed data (CRC / zlib errors).
  std::string bad = bytes;
  for (std::size_t i = 60; i < 120 && i < bad.size(); ++i) bad[i] = static_cast<char>(bad[i] ^ 0x5a);
  WriteTextFileAtomic(dir + "/bad.png", bad);
  ExpectErrorContaining([&] { ReadPng16(dir + "/bad.png"); }, dir + "/bad.png");
}

TEST(Png, FailedWriteLeavesNoFile) {
  const std::string dir = testing::ScratchDir("png_write_fail");
  EXPECT_THROW(WritePng16(dir + "/e.png", ImageView<const uint16_t>()), Error);
  EXPECT_FALSE(fs::exists(dir + "/e.png"));
  EXPECT_THROW(WritePng16(dir + "/nodir/e.png", Ramp16(2, 2)), Error);
}

TEST(Png, RealTumDepth) {
  FF_REQUIRE_SHARED_DATA(tum, "tum_fr1_xyz");
  const Image<float> d = ReadDepthPng(tum + "/depth/1305031102.160407.png", 5000);
  EXPECT_EQ(d.width(), 640);
  EXPECT_EQ(d.height(), 480);
  std::size_t valid = 0;
  float lo = 1e9f, hi = 0;
  for (std::size_t i = 0; i < d.size(); ++i) {
    if (d.data()[i] > 0) {
      ++valid;
      lo = std::min(lo, d.data()[i]);
      hi = std::max(hi, d.data()[i]);
    }
  }
  EXPECT_GT(valid, d.size() * 68 / 100);  // README: >= 68 % valid in every frame
  EXPECT_GE(lo, 0.5f);
  EXPECT_LE(hi, 7.2f);
}

}  // namespace
}  // namespace ff
