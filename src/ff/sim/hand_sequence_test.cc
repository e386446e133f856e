// Pose files (round trip and errors), interpolation, named postures, the generator.
#include "ff/sim/hand_sequence.h"

#include <cmath>
#include <fstream>
#include <set>

#include <gtest/gtest.h>

#include "ff/core/error.h"

#include "testing/testing.h"

namespace ff::sim {
namespace {

constexpr double kDeg = M_PI / 180;

std::string ErrorOf(const std::string& path) {
  try {
    ReadHandSequenceJson(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

std::string Frame0(const std::string& extra_or_replacement) {
  return R"({"hand": "right", "scale": 1.0, "frames": [{"t": 0.0, "wrist_position_m": [0, 0, 1],
    "wrist_rotation_wxyz": [1, 0, 0, 0], "thumb": [0, 10, 0, 0], )" + extra_or_replacement + "}]}";
}

TEST(HandSequence, JsonRoundTrip) {
  const std::string dir = testing::ScratchDir("hand_seq_rt");
  HandGeneratorOptions g;
  g.duration_s = 1.0;
  g.seed = 11;
  const HandSequence a = GenerateHandSequence(g);
  WriteHandSequenceJson(dir + "/p.json", a);
  const HandSequence b = ReadHandSequenceJson(dir + "/p.json");
  ASSERT_EQ(a.keyframes.size(), b.keyframes.size());
  for (std::size_t i = 0; i < a.keyframes.size(); ++i) {
    EXPECT_NEAR(a.keyframes[i].t, b.keyframes[i].t, 1e-12);
    FF_EXPECT_POSE_NEAR(a.keyframes[i].pose.world_from_hand, b.keyframes[i].pose.world_from_hand, 1e-9, 1e-9);
    for (int f = 0; f < kNumFingers; ++f)
      for (int k = 0; k < 4; ++k) EXPECT_NEAR(a.keyframes[i].pose.angles[f][k], b.keyframes[i].pose.angles[f][k], 1e-12);
    EXPECT_EQ(a.keyframes[i].pose.posture, b.keyframes[i].pose.posture);
  }
}

TEST(HandSequence, BadPoseFilesNameTheFileAndKey) {
  const std::string dir = testing::ScratchDir("hand_seq_bad");
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir + "/" + name) << text;
    return dir + "/" + name;
  };
  const std::string fingers = R"("index": [0, 0, 0, 0], "middle": [0, 0, 0, 0], "ring": [0, 0, 0, 0])";
  const std::string ok = write("ok.json", Frame0(fingers + R"(, "pinky": [0, 0, 0, 0], "posture": "open_palm")"));
  EXPECT_NO_THROW(ReadHandSequenceJson(ok));
  const std::string missing = write("missing.json", Frame0(fingers));
  EXPECT_NE(ErrorOf(missing).find("missing.json"), std::string::npos);
  EXPECT_NE(ErrorOf(missing).find("'pinky'"), std::string::npos);
  const std::string limits = write("limits.json", Frame0(R"("index": [0, 0, 130, 0], "middle": [0, 0, 0, 0], "ring": [0, 0, 0, 0], "pinky": [0, 0, 0, 0])"));
  EXPECT_NE(ErrorOf(limits).find("limits.json"), std::string::npos);
  EXPECT_NE(ErrorOf(limits).find("index[2]"), std::string::npos);
  const std::string unknown = write("unknown.json", Frame0(fingers + R"(, "pinky": [0, 0, 0, 0], "elbow": 3)"));
  EXPECT_NE(ErrorOf(unknown).find("'elbow'"), std::string::npos);
  const std::string posture = write("posture.json", Frame0(fingers + R"(, "pinky": [0, 0, 0, 0], "posture": "waving")"));
  EXPECT_NE(ErrorOf(posture).find("waving"), std::string::npos);
  const std::string size = write("size.json", Frame0(fingers + R"(, "pinky": [0, 0, 0])"));
  EXPECT_NE(ErrorOf(size).find("'pinky'"), std::string::npos);
  const std::string side = write("side.json", R"({"hand": "middle", "frames": []})");
  EXPECT_NE(ErrorOf(side).find("'hand'"), std::string::npos);
}

TEST(HandSequence, InterpolatesAnglesLinearlyAndRotationBySlerp) {
  HandSequence s;
  HandPose a, b;
  b.angles[kIndex][0] = 80 * kDeg;
  b.world_from_hand = Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitZ())),
                              Eigen::Vector3d(0.2, 0, 0));
  s.keyframes = {{0.0, a}, {2.0, b}};
  const HandPose m = s.PoseAt(0.5);
  EXPECT_NEAR(m.angles[kIndex][0], 20 * kDeg, 1e-12);
  EXPECT_NEAR(m.world_from_hand.angle(), 0.25, 1e-9);
  EXPECT_NEAR(m.world_from_hand.translation().x(), 0.05, 1e-12);
}

TEST(HandSequence, NamedPosturesAreWithinLimits) {
  for (const auto& name : NamedPostures()) {
    const HandPose p = NamedPosture(name);
    EXPECT_NO_THROW(CheckJointLimits(p, name));
    EXPECT_EQ(p.posture, name);
  }
  EXPECT_THROW(NamedPosture("waving"), Error);
  EXPECT_LT((NamedPosture("open_down").world_from_hand.rotation() * Eigen::Vector3d::UnitZ()).z(), -0.99);
  EXPECT_GT((NamedPosture("open_up").world_from_hand.rotation() * Eigen::Vector3d::UnitZ()).z(), 0.99);
}

TEST(HandSequence, GeneratorIsSeededSmoothAndWithinLimits) {
  HandGeneratorOptions g;
  g.duration_s = 6;
  g.seed = 3;
  const HandSequence a = GenerateHandSequence(g), b = GenerateHandSequence(g);
  g.seed = 4;
  const HandSequence c = GenerateHandSequence(g);
  ASSERT_EQ(a.keyframes.size(), b.keyframes.size());
  double max_angle_step = 0, max_pos_step = 0, diff_c = 0;
  std::set<std::string> postures;
  for (std::size_t i = 0; i < a.keyframes.size(); ++i) {
    const HandPose& p = a.keyframes[i].pose;
    EXPECT_NO_THROW(CheckJointLimits(p, "generated"));
    postures.insert(p.posture);
    for (int f = 0; f < kNumFingers; ++f)
      for (int k = 0; k < 4; ++k) {
        EXPECT_EQ(p.angles[f][k], b.keyframes[i].pose.angles[f][k]);
        diff_c += std::abs(p.angles[f][k] - c.keyframes[i].pose.angles[f][k]);
        if (i > 0) max_angle_step = std::max(max_angle_step, std::abs(p.angles[f][k] - a.keyframes[i - 1].pose.angles[f][k]));
      }
    const Eigen::Vector3d x = p.world_from_hand.translation();
    EXPECT_TRUE((x.array() >= g.workspace_min.array() - 1e-9).all() && (x.array() <= g.workspace_max.array() + 1e-9).all());
    if (i > 0) max_pos_step = std::max(max_pos_step, (x - a.keyframes[i - 1].pose.world_from_hand.translation()).norm());
  }
  EXPECT_LT(max_angle_step, 12 * kDeg);  // per 1/30 s
  EXPECT_LT(max_pos_step, 0.04);
  EXPECT_GT(diff_c, 1.0);
  EXPECT_GE(postures.size(), 3u);
}

}  // namespace
}  // namespace ff::sim
