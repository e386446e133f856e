// Write a simulated sequence, replay it through the tum: source: identical frames and poses.
#include "ff/sim/sequence_writer.h"

#include <cmath>
#include <filesystem>

#include <gtest/gtest.h>

#include "ff/core/error.h"

#include "ff/io/png.h"
#include "ff/sensor/dataset_sources.h"
#include "testing/testing.h"

namespace ff::sim {
namespace {

TEST(SequenceWriter, TumRoundTripReplaysFramesAndPoses) {
  const std::string dir = testing::ScratchDir("sim_roundtrip");
  SimSource sim(ParseSimUri("desk?frames=4&hand=generate&seed=3"));
  SequenceWriteOptions wo;
  wo.progress = false;
  ASSERT_EQ(WriteSimSequence(sim, dir, wo), 4);
  EXPECT_TRUE(std::filesystem::exists(dir + "/hands.json"));
  const HandSequence hands = ReadHandSequenceJson(dir + "/hands.json");
  EXPECT_EQ(hands.keyframes.size(), 4u);

  auto replay = OpenSource("tum:" + dir);
  ASSERT_EQ(replay->size(), 4);
  EXPECT_DOUBLE_EQ(replay->calibration().depth.fx, sim.calibration().depth.fx);
  EXPECT_DOUBLE_EQ(replay->calibration().depth.cy, sim.calibration().depth.cy);
  sim.Rewind();
  Frame a, b;
  int n = 0;
  while (sim.Next(a)) {
    ASSERT_TRUE(replay->Next(b));
    EXPECT_NEAR(a.timestamp, b.timestamp, 1e-6);
    ASSERT_TRUE(b.gt_world_from_cam.has_value());
    FF_EXPECT_POSE_NEAR(*a.gt_world_from_cam, *b.gt_world_from_cam, 1e-6 * 180 / M_PI, 1e-3);
    double max_err = 0;
    for (std::size_t i = 0; i < a.depth.size(); ++i) {
      const float da = a.depth.data()[i], db = b.depth.data()[i];
      ASSERT_EQ(da > 0, db > 0) << "pixel " << i;
      max_err = std::max(max_err, static_cast<double>(std::abs(da - db)));
    }
    EXPECT_LE(max_err, 0.5 / 5000 + 1e-6);  // TUM's quantisation
    ASSERT_TRUE(b.has_color());
    for (std::size_t i = 0; i < a.color.size(); ++i) {
      ASSERT_EQ(a.color.data()[i].r, b.color.data()[i].r);
      ASSERT_EQ(a.color.data()[i].b, b.color.data()[i].b);
    }
    char stamp[32];
    std::snprintf(stamp, sizeof(stamp), "%.6f", a.timestamp);
    const Image<uint16_t> ids = ReadPng16(dir + "/labels/object_" + stamp + ".png");
    for (std::size_t i = 0; i < ids.size(); ++i) ASSERT_EQ(ids.data()[i], a.gt_object_id.data()[i]);
    ++n;
  }
  EXPECT_EQ(n, 4);
  EXPECT_FALSE(replay->Next(b));
}

}  // namespace
}  // namespace ff::sim
