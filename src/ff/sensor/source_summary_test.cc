#include "ff/sensor/source_summary.h"

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/sensor/dataset_sources.h"
#include "testing/testing.h"

namespace ff {
namespace {

// A synthetic source: n frames at 10 Hz, frame k has k+1 valid pixels of depth k+1 metres.
class FakeSource : public FrameSource {
 public:
  explicit FakeSource(int n) : n_(n) { calib_.depth = Intrinsics(100, 100, 1.5, 1.5, 4, 4); }
  bool Next(Frame& f) override {
    if (i_ >= n_) return false;
    f.depth.resize(4, 4);
    f.depth.fill(0.0f);
    for (int k = 0; k <= i_; ++k) f.depth.data()[k] = static_cast<float>(i_ + 1);
    f.timestamp = 5.0 + 0.1 * i_;
    f.index = i_++;
    return true;
  }
  int64_t size() const override { return n_; }
  void Rewind() override { i_ = 0; }
  const Calibration& calibration() const override { return calib_; }
  std::string description() const override { return "fake"; }
  std::vector<double> timestamps() const override {
    std::vector<double> t;
    for (int k = 0; k < n_; ++k) t.push_back(5.0 + 0.1 * k);
    return t;
  }

 private:
  int n_, i_ = 0;
  Calibration calib_;
};

TEST(SourceSummary, SyntheticStatistics) {
  FakeSource src(4);
  const SourceSummary s = SummarizeSource(src);
  EXPECT_EQ(s.num_frames, 4);
  EXPECT_EQ(s.frames_decoded, 4);
  EXPECT_NEAR(s.duration_s, 0.3, 1e-12);
  EXPECT_NEAR(s.mean_fps, 10.0, 1e-9);
  EXPECT_NEAR(s.valid_fraction_min, 1.0 / 16, 1e-12);
  EXPECT_NEAR(s.valid_fraction_mean, (1 + 2 + 3 + 4) / 4.0 / 16, 1e-12);
  EXPECT_FLOAT_EQ(s.depth_min_m, 1.0f);
  EXPECT_FLOAT_EQ(s.depth_max_m, 4.0f);
  SourceSummaryOptions o;
  o.max_frames = 2;
  const SourceSummary p = SummarizeSource(src, o);
  EXPECT_EQ(p.frames_decoded, 2);
  EXPECT_EQ(p.num_frames, 4);  // index still covers the whole source
  EXPECT_FLOAT_EQ(p.depth_max_m, 2.0f);
  o.max_frames = -1;
  EXPECT_THROW(SummarizeSource(src, o), Error);
  EXPECT_EQ(ToJson(s)["depth_frames"], 4);
}

TEST(SourceSummary, RealFr1Xyz) {
  FF_REQUIRE_SHARED_DATA(tum, "tum_fr1_xyz");
  TumSource src(tum);
  SourceSummaryOptions o;
  o.max_frames = 30;
  const SourceSummary s = SummarizeSource(src, o);
  EXPECT_EQ(s.num_frames, 798);
  EXPECT_NEAR(s.duration_s, 26.594, 0.001);
  EXPECT_NEAR(s.mean_fps, 797 / 26.594, 0.01);
  EXPECT_LE(s.max_frame_gap_s, 0.042);
  EXPECT_GE(s.valid_fraction_min, 0.68);
  EXPECT_GE(s.depth_min_m, 0.5);
  EXPECT_LE(s.depth_max_m, 7.2);
}

}  // namespace
}  // namespace ff
