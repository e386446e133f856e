// `retrodepth run`: the sim source on three frames writes every file, a folder of the raw pairs
// it saved gives the same contours, and bad sources fail with a message and write nothing.
#include "ff/retrodepth/run_job.h"

#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"
#include "ff/io/png.h"

namespace ff::retrodepth {
namespace {

namespace fs = std::filesystem;

std::vector<nlohmann::json> ReadLines(const std::string& path) {
  std::vector<nlohmann::json> out;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) out.push_back(nlohmann::json::parse(line));
  return out;
}

std::string Scratch(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("ff_rd_run_" + name);
  fs::remove_all(p);
  return p.string();
}

TEST(RunJob, ParsesTheSimSource) {
  SimRunSource s;
  EXPECT_FALSE(ParseSimRunSource("/some/folder", s));
  ASSERT_TRUE(ParseSimRunSource("sim:retrodepth?frames=7&seed=3&posture=pinching&stylus=0", s));
  EXPECT_EQ(s.frames, 7);
  EXPECT_EQ(s.seed, 3u);
  EXPECT_EQ(s.posture, "pinching");
  EXPECT_FALSE(s.stylus);
  EXPECT_THROW(ParseSimRunSource("sim:room", s), Error);
  EXPECT_THROW(ParseSimRunSource("sim:retrodepth?frames=0", s), Error);
  EXPECT_THROW(ParseSimRunSource("sim:retrodepth?frames=3x", s), Error);
  EXPECT_THROW(ParseSimRunSource("sim:retrodepth?posture=waving", s), Error);
  EXPECT_THROW(ParseSimRunSource("sim:retrodepth?colour=1", s), Error);
}

TEST(RunJob, ThreeSimulatedFramesWriteEveryFile) {
  RunJobOptions o;
  o.input = "sim:retrodepth?frames=3&views=12";
  o.out = Scratch("sim");
  o.overlay_every = 2;
  o.save_raw = true;
  const nlohmann::json s = RunRetroDepthJob(o);
  EXPECT_EQ(s["frames"], 3);
  EXPECT_EQ(s["overlays"], 2);
  for (const char* f : {"calibration.json", "contours.jsonl", "events.jsonl",
                        "overlays/frame_000000.png", "overlays/frame_000002.png",
                        "raw/left_000002.png", "raw/right_000002.png", "raw/calibration.json"}) {
    EXPECT_TRUE(fs::is_regular_file(o.out + "/" + f)) << f;
  }
  const std::vector<nlohmann::json> contours = ReadLines(o.out + "/contours.jsonl");
  ASSERT_EQ(contours.size(), 3u);
  ASSERT_FALSE(contours[1]["foreground"].empty()) << "the hand over the sheet";
  ASSERT_FALSE(contours[1]["widgets"].empty());
  // Points are 3D in the rectified left camera: the hand is 0.45 .. 0.56 m away.
  int with_depth = 0;
  for (const nlohmann::json& p : contours[1]["foreground"][0]["points"]) {
    if (p.is_null()) continue;
    ++with_depth;
    EXPECT_GT(p[2].get<double>(), 0.3);
    EXPECT_LT(p[2].get<double>(), 0.6);
  }
  EXPECT_GT(with_depth, 50);
  const std::vector<nlohmann::json> events = ReadLines(o.out + "/events.jsonl");
  int poses = 0, stylus = 0, hover_or_touch = 0;
  for (const nlohmann::json& e : events) {
    const std::string type = e["type"];
    poses += type == "object_pose";
    stylus += type == "stylus";
    hover_or_touch += type == "hover" || type == "touch";
  }
  EXPECT_GE(poses, 3);
  EXPECT_GE(stylus, 1);
  EXPECT_GE(hover_or_touch, 1);
  EXPECT_EQ(s["events"]["object_pose"], poses);

  // The saved raw folder as SOURCE gives the same contours.
  RunJobOptions again = o;
  again.input = o.out + "/raw";
  again.out = Scratch("folder");
  again.save_raw = false;
  const nlohmann::json s2 = RunRetroDepthJob(again);
  EXPECT_EQ(s2["frames"], 3);
  const std::vector<nlohmann::json> contours2 = ReadLines(again.out + "/contours.jsonl");
  ASSERT_EQ(contours2.size(), 3u);
  EXPECT_EQ(contours2[1]["foreground"], contours[1]["foreground"]);
}

TEST(RunJob, BadSourcesFailAndWriteNothing) {
  RunJobOptions o;
  o.out = Scratch("bad");
  o.input = Scratch("missing_folder");
  EXPECT_THROW(RunRetroDepthJob(o), Error);
  EXPECT_FALSE(fs::exists(o.out));
  // A folder without calibration.json.
  const std::string dir = Scratch("no_calibration");
  EnsureDirectory(dir);
  o.input = dir;
  try {
    RunRetroDepthJob(o);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("calibration.json"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(o.out));
  // A corrupt calibration.json.
  WriteTextFileAtomic(dir + "/calibration.json", "{ not json");
  EXPECT_THROW(RunRetroDepthJob(o), Error);
  EXPECT_FALSE(fs::exists(o.out));
  // Nonsense options.
  o.input = "sim:retrodepth?frames=2";
  o.overlay_every = -1;
  EXPECT_THROW(RunRetroDepthJob(o), Error);
  EXPECT_FALSE(fs::exists(o.out));
}

TEST(RunJob, FramesOfTheWrongSizeFailWithoutHalfWrittenLogs) {
  RunJobOptions o;
  o.input = "sim:retrodepth?frames=1&views=10&stylus=0";
  o.out = Scratch("src");
  o.save_raw = true;
  o.overlay_every = 0;
  RunRetroDepthJob(o);
  // Replace the right image with a smaller one.
  Image<uint8_t> small;
  small.resize(64, 32);
  small.fill(0);
  WritePngGray8(o.out + "/raw/right_000000.png", small);
  RunJobOptions bad;
  bad.input = o.out + "/raw";
  bad.out = Scratch("wrong_size");
  try {
    RunRetroDepthJob(bad);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("right_000000.png"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(bad.out + "/events.jsonl"));
  EXPECT_FALSE(fs::exists(bad.out + "/contours.jsonl"));
}

}  // namespace
}  // namespace ff::retrodepth
