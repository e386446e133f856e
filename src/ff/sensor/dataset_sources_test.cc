#include "ff/sensor/dataset_sources.h"

#include <algorithm>
#include <filesystem>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"
#include "ff/io/png.h"
#include "ff/io/sevenscenes.h"
#include "testing/testing.h"

namespace ff {
namespace {

namespace fs = std::filesystem;

// A two-frame TUM folder with synthetic depth (value 5000 = 1 m) and optional colour / GT.
std::string MakeTinyTum(const std::string& name, int w, int h) {
  const std::string dir = testing::ScratchDir(name);
  EnsureDirectory(dir + "/depth");
  Image<uint16_t> d(w, h, uint16_t{5000});
  d(0, 0) = 0;
  WritePng16(dir + "/depth/1.000000.png", d);
  WritePng16(dir + "/depth/1.033333.png", d);
  WriteTextFileAtomic(dir + "/depth.txt", "1.000000 depth/1.000000.png\n1.033333 depth/1.033333.png\n");
  WriteTextFileAtomic(dir + "/groundtruth.txt",
                      "# timestamp tx ty tz qx qy qz qw\n0.99 0 0 0 0 0 0 1\n1.00 1 0 0 0 0 0 1\n1.01 2 0 0 0 0 0 1\n");
  return dir;
}

TEST(TumSource, TinySequenceFramesAndBufferReuse) {
  const std::string dir = MakeTinyTum("tum_src_tiny", 640, 480);
  TumSource src(dir);
  EXPECT_EQ(src.size(), 2);
  EXPECT_EQ(src.calibration().depth.fx, 517.3);  // freiburg1 default
  Frame f;
  ASSERT_TRUE(src.Next(f));
  EXPECT_EQ(f.index, 0);
  EXPECT_DOUBLE_EQ(f.timestamp, 1.0);
  EXPECT_EQ(f.depth(0, 0), 0.0f);
  EXPECT_FLOAT_EQ(f.depth(5, 5), 1.0f);
  EXPECT_FALSE(f.has_color());
  ASSERT_TRUE(f.gt_world_from_cam.has_value());
  EXPECT_NEAR(f.gt_world_from_cam->translation().x(), 1.0, 1e-12);
  const float* buffer = f.depth.data();
  ASSERT_TRUE(src.Next(f));
  EXPECT_EQ(f.depth.data(), buffer);  // reused, no per-frame allocation
  EXPECT_FALSE(f.gt_world_from_cam.has_value());  // 23 ms past the last GT sample
  EXPECT_FALSE(src.Next(f));
  src.Rewind();
  ASSERT_TRUE(src.Next(f));
  EXPECT_EQ(f.index, 0);
}

TEST(TumSource, WrongImageSizeNamesTheFile) {
  const std::string dir = MakeTinyTum("tum_src_size", 320, 240);
  TumSource src(dir);
  Frame f;
  try {
    src.Next(f);
    FAIL();
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(dir + "/depth/1.000000.png"), std::string::npos) << m;
    EXPECT_NE(m.find("320x240"), std::string::npos) << m;
  }
}

TEST(TumSource, CalibrationOverrides) {
  const std::string dir = MakeTinyTum("tum_src_calib", 320, 240);
  WriteTextFileAtomic(dir + "/calibration.json",
                      R"({"fx": 300, "fy": 301, "cx": 160, "cy": 120, "width": 320, "height": 240})");
  TumSource src(dir);
  EXPECT_EQ(src.calibration().depth.fy, 301);
  EXPECT_TRUE(src.calibration().depth.distortion.is_zero());
  Frame f;
  EXPECT_TRUE(src.Next(f));  // now the size matches
  WriteTextFileAtomic(dir + "/calibration.json", R"({"fx": 300, "fy": 301, "cx": 160, "cy": 120, "widht": 320})");
  try {
    TumSource bad(dir);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("calibration.json: unknown key 'widht'"), std::string::npos) << e.what();
  }
  fs::remove(dir + "/calibration.json");
  WriteTextFileAtomic(dir + "/intrinsics.txt", "# fx fy cx cy\n525 525 319.5 239.5\n");
  EXPECT_EQ(LoadTumCalibration(dir).depth.fx, 525);
  EXPECT_EQ(LoadTumCalibration(dir).depth.width, 640);
  EXPECT_EQ(TumFreiburgCalibration(3).depth.fx, 535.4);
  EXPECT_THROW(TumFreiburgCalibration(4), Error);
}

TEST(TumSource, FolderNamePicksTheCamera) {
  const std::string base = testing::ScratchDir("tum_src_names");
  EnsureDirectory(base + "/rgbd_dataset_freiburg2_desk");
  EnsureDirectory(base + "/rgbd_dataset_freiburg3_office");
  EnsureDirectory(base + "/whatever");
  EXPECT_EQ(LoadTumCalibration(base + "/rgbd_dataset_freiburg2_desk/").depth.fx, 520.9);
  EXPECT_EQ(LoadTumCalibration(base + "/rgbd_dataset_freiburg3_office").depth.fx, 535.4);
  EXPECT_EQ(LoadTumCalibration(base + "/whatever").depth.fx, 517.3);
}

TEST(SplitUriQuery, ParsesValues) {
  const auto [dir, q] = SplitUriQuery("/data/x?depth_factor=1000&load_color=false&name=abc&gap=0.5");
  EXPECT_EQ(dir, "/data/x");
  EXPECT_EQ(q["depth_factor"], 1000);
  EXPECT_EQ(q["load_color"], false);
  EXPECT_EQ(q["name"], "abc");
  EXPECT_EQ(q["gap"], 0.5);
  EXPECT_THROW(SplitUriQuery("/d?novalue"), Error);
  EXPECT_TRUE(SplitUriQuery("/plain").second.empty());
}

TEST(TumSource, RealFr1Xyz) {
  FF_REQUIRE_SHARED_DATA(tum, "tum_fr1_xyz");
  TumSource src(tum);
  EXPECT_EQ(src.size(), 798);
  const std::vector<double> t = src.timestamps();
  ASSERT_EQ(t.size(), 798u);
  EXPECT_NEAR(t.back() - t.front(), 26.59, 0.01);
  const Calibration& c = src.calibration();
  EXPECT_EQ(c.depth.fx, 517.3);
  EXPECT_EQ(c.depth.cy, 255.3);
  EXPECT_EQ(c.depth.distortion.k3, 1.1633);
  Frame f;
  ASSERT_TRUE(src.Next(f));
  EXPECT_EQ(f.depth.width(), 640);
  EXPECT_EQ(f.depth.height(), 480);
  EXPECT_TRUE(f.has_color());  // the first 50 colour frames are present
  EXPECT_EQ(f.color.width(), 640);
  EXPECT_TRUE(f.gt_world_from_cam.has_value());
  // GT is available for >= 796 of the 798 frames (README).
  int with_gt = 0;
  for (const auto& g : src.sequence().gt_world_from_cam) with_gt += g.has_value();
  EXPECT_GE(with_gt, 796);
}

TEST(SevenScenesSource, RealRedKitchen) {
  FF_REQUIRE_SHARED_DATA(dir, "sevenscenes_tsdf400");
  SevenScenesSource src(dir);
  EXPECT_EQ(src.size(), 400);
  EXPECT_EQ(src.calibration().depth.fx, 585);
  EXPECT_EQ(src.calibration().depth.cx, 320);
  EXPECT_FALSE(src.calibration().color_registered_to_depth);
  Frame f;
  ASSERT_TRUE(src.Next(f));
  EXPECT_EQ(f.depth.width(), 640);
  EXPECT_DOUBLE_EQ(f.timestamp, 0.0);
  ASSERT_TRUE(f.gt_world_from_cam.has_value());
  FF_EXPECT_POSE_NEAR(ReadPoseMatrixTxt(dir + "/frame-000000.pose.txt"), *f.gt_world_from_cam, 1e-9, 1e-9);
  EXPECT_NEAR(f.gt_world_from_cam->translation().x(), -0.34045634, 1e-8);
  float lo = 1e9f, hi = 0;
  for (std::size_t i = 0; i < f.depth.size(); ++i) {
    const float z = f.depth.data()[i];
    if (z > 0) {
      lo = std::min(lo, z);
      hi = std::max(hi, z);
    }
  }
  EXPECT_GE(lo, 0.8f);   // README: valid 0.801 .. 3.602 m, 65535 treated as invalid
  EXPECT_LE(hi, 3.61f);
  EXPECT_FALSE(f.has_color());
  ASSERT_TRUE(src.Next(f));
  EXPECT_NEAR(f.timestamp, 1.0 / 30.0, 1e-12);

  SevenScenesOptions with_color;
  with_color.load_color = true;
  SevenScenesSource csrc(dir, with_color);
  ASSERT_TRUE(csrc.Next(f));
  EXPECT_EQ(f.color.width(), 640);
  EXPECT_EQ(f.color.height(), 480);
}

}  // namespace
}  // namespace ff
