#include "ff/io/tum.h"

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"
#include "testing/testing.h"

namespace ff {
namespace {

TEST(TumList, WithAndWithoutHeaders) {
  const std::string dir = testing::ScratchDir("tum_list");
  WriteTextFileAtomic(dir + "/with.txt",
                      "# depth maps\n# file: 'x.bag'\n# timestamp filename\n"
                      "1305031102.194330 depth/1305031102.194330.png\n"
                      "1305031102.160407 depth/1305031102.160407.png\n");
  WriteTextFileAtomic(dir + "/without.txt",
                      "1305031102.160407 depth/1305031102.160407.png\r\n\n"
                      "1305031102.194330 depth/1305031102.194330.png\r\n");
  for (const char* name : {"/with.txt", "/without.txt"}) {
    const auto l = ReadTumList(dir + name);
    ASSERT_EQ(l.size(), 2u) << name;
    EXPECT_DOUBLE_EQ(l[0].timestamp, 1305031102.160407);  // sorted
    EXPECT_EQ(l[0].path, "depth/1305031102.160407.png");
    EXPECT_EQ(l[1].path, "depth/1305031102.194330.png");
  }
}

TEST(TumList, EmptyAndMalformed) {
  const std::string dir = testing::ScratchDir("tum_list_bad");
  WriteTextFileAtomic(dir + "/empty.txt", "");
  WriteTextFileAtomic(dir + "/comments.txt", "# only\n# headers\n");
  WriteTextFileAtomic(dir + "/bad.txt", "1.0 a.png\nnot-a-number b.png\n");
  WriteTextFileAtomic(dir + "/short.txt", "1.0\n");
  for (const char* name : {"/empty.txt", "/comments.txt"}) {
    try {
      ReadTumList(dir + name);
      FAIL() << name;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(dir + name + ": empty list file"), std::string::npos) << e.what();
    }
  }
  try {
    ReadTumList(dir + "/bad.txt");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(dir + "/bad.txt:2:"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadTumList(dir + "/short.txt"), Error);
  EXPECT_THROW(ReadTumList(dir + "/missing.txt"), Error);
}

TEST(TumAssociate, NearestWithin20ms) {
  const std::vector<double> depth = {1.000, 1.033, 1.066, 1.100, 2.000};
  const std::vector<double> rgb = {0.985, 1.040, 1.0455, 1.090, 1.1201};
  const std::vector<int> a = AssociateByTimestamp(depth, rgb, 0.02);
  ASSERT_EQ(a.size(), 5u);
  EXPECT_EQ(a[0], 0);   // 15 ms
  EXPECT_EQ(a[1], 1);   // 7 ms beats 12.5 ms
  EXPECT_EQ(a[2], -1);  // 20.5 ms and 24 ms: both beyond 20 ms
  EXPECT_EQ(a[3], 3);   // 10 ms beats 20.1 ms
  EXPECT_EQ(a[4], -1);
  // With 25 ms, 1.0455 (20.5 ms) is the nearest colour frame for 1.066.
  EXPECT_EQ(AssociateByTimestamp(depth, rgb, 0.025)[2], 2);
  // One-to-one: two queries competing for one target, the closer one wins.
  const std::vector<int> b = AssociateByTimestamp({1.000, 1.010}, {1.008}, 0.02);
  EXPECT_EQ(b[0], -1);
  EXPECT_EQ(b[1], 0);
  EXPECT_EQ(AssociateByTimestamp(depth, {}, 0.02)[0], -1);
}

TEST(TumSequence, MissingFolderAndList) {
  const std::string dir = testing::ScratchDir("tum_seq_missing");
  EXPECT_THROW(LoadTumSequence(dir + "/nope"), Error);
  try {
    LoadTumSequence(dir);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("depth.txt"), std::string::npos) << e.what();
  }
  TumSequenceOptions bad;
  bad.depth_factor = -1;
  EXPECT_THROW(LoadTumSequence(dir, bad), Error);
}

TEST(TumSequence, RealFr1Xyz) {
  FF_REQUIRE_SHARED_DATA(tum, "tum_fr1_xyz");
  const TumSequence seq = LoadTumSequence(tum);
  ASSERT_EQ(seq.depth.size(), 798u);
  EXPECT_NEAR(seq.depth.back().timestamp - seq.depth.front().timestamp, 26.59, 0.01);
  EXPECT_EQ(seq.rgb.size(), 50u);
  int with_rgb = 0, with_gt = 0;
  for (std::size_t i = 0; i < seq.depth.size(); ++i) {
    with_rgb += seq.rgb_index[i] >= 0;
    with_gt += seq.gt_world_from_cam[i].has_value();
    if (seq.rgb_index[i] >= 0) {
      EXPECT_LE(std::abs(seq.rgb[static_cast<std::size_t>(seq.rgb_index[i])].timestamp -
                         seq.depth[i].timestamp), 0.02);
    }
  }
  EXPECT_GE(with_rgb, 45);
  EXPECT_LE(with_rgb, 50);
  EXPECT_GE(with_gt, 796);
  EXPECT_EQ(seq.groundtruth.size(), 3000u);
  EXPECT_EQ(seq.DepthPath(0), tum + "/depth/1305031102.160407.png");
  EXPECT_FALSE(seq.ColorPath(0).empty());

  TumSequenceOptions no_color;
  no_color.load_color = false;
  const TumSequence d = LoadTumSequence(tum, no_color);
  EXPECT_TRUE(d.rgb.empty());
  EXPECT_TRUE(d.ColorPath(0).empty());
}

}  // namespace
}  // namespace ff
