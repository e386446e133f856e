// The sim: source: defaults, URI errors, determinism, the default path's motion and structure.
#include "ff/sim/sim_source.h"

#include <cmath>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "ff/core/error.h"

#include "testing/testing.h"

namespace ff::sim {
namespace {

TEST(SimSource, RoomDefaults) {
  const SimOptions o = ParseSimUri("room");
  EXPECT_EQ(o.frames, 150);
  EXPECT_EQ(o.intrinsics.width, 640);
  EXPECT_EQ(o.intrinsics.height, 480);
  EXPECT_DOUBLE_EQ(o.intrinsics.fx, 525);
  EXPECT_DOUBLE_EQ(o.intrinsics.cx, 319.5);
  EXPECT_DOUBLE_EQ(o.fps, 30);
  EXPECT_TRUE(o.noise);
  EXPECT_EQ(o.path, "orbit");
}

TEST(SimSource, UriErrorsNameTheKey) {
  auto message = [](const std::string& uri) -> std::string {
    try {
      SimSource s(ParseSimUri(uri));
    } catch (const Error& e) {
      return e.what();
    }
    return "(no error)";
  };
  EXPECT_NE(message("room?framez=3").find("'framez'"), std::string::npos);
  EXPECT_NE(message("room?frames=abc").find("'frames'"), std::string::npos);
  EXPECT_NE(message("room?noise=loud").find("'noise'"), std::string::npos);
  EXPECT_NE(message("room?fps=-1").find("'fps'"), std::string::npos);
  EXPECT_NE(message("room?path=/no/such/file.txt").find("'path'"), std::string::npos);
  EXPECT_NE(message("kitchen").find("kitchen"), std::string::npos);
  EXPECT_NE(message("desk?poses=/no/such.json").find("/no/such.json"), std::string::npos);
}

TEST(SimSource, OpensThroughTheRegistryAndFillsGroundTruth) {
  RegisterSimSource();
  auto src = OpenSource("sim:room?frames=3&noise=none");
  ASSERT_EQ(src->size(), 3);
  Frame f;
  int n = 0;
  while (src->Next(f)) {
    ASSERT_TRUE(f.gt_world_from_cam.has_value());
    EXPECT_EQ(f.index, n);
    EXPECT_DOUBLE_EQ(f.timestamp, n / 30.0);
    EXPECT_EQ(f.depth.width(), 640);
    EXPECT_EQ(f.gt_object_id.width(), 640);
    EXPECT_TRUE(f.has_color());
    // noise=none: the depth is the exact depth.
    for (std::size_t i = 0; i < f.depth.size(); ++i) ASSERT_EQ(f.depth.data()[i], f.gt_depth.data()[i]);
    ++n;
  }
  EXPECT_EQ(n, 3);
  src->Rewind();
  EXPECT_TRUE(src->Next(f));
  EXPECT_EQ(f.index, 0);
}

TEST(SimSource, SameSeedSameFrames) {
  SimSource a(ParseSimUri("room?frames=2&path=handheld&seed=5"));
  SimSource b(ParseSimUri("room?frames=2&path=handheld&seed=5"));
  Frame fa, fb;
  while (a.Next(fa)) {
    ASSERT_TRUE(b.Next(fb));
    FF_EXPECT_POSE_NEAR(*fa.gt_world_from_cam, *fb.gt_world_from_cam, 1e-9, 1e-9);
    for (std::size_t i = 0; i < fa.depth.size(); ++i) ASSERT_EQ(fa.depth.data()[i], fb.depth.data()[i]);
  }
}

// Every frame of the default room path sees structure that pins all 6 DoF of point-to-plane
// ICP: normals spread over three directions (the smallest eigenvalue of sum n n^T is large),
// and the path moves at most 2 cm and 2 degrees per frame.
TEST(SimSource, DefaultRoomPathIsSmoothAndSeesStructure) {
  SimSource src(ParseSimUri("room?noise=none&color=0"));
  Frame f;
  Rigid3d previous;
  double max_step_mm = 0, max_step_deg = 0, min_eig = 1;
  while (src.Next(f)) {
    if (f.index > 0) {
      max_step_mm = std::max(max_step_mm, testing::TranslationErrorMm(previous, *f.gt_world_from_cam));
      max_step_deg = std::max(max_step_deg, testing::RotationErrorDeg(previous, *f.gt_world_from_cam));
    }
    previous = *f.gt_world_from_cam;
    if (f.index % 10 != 0) continue;
    // Normals from the exact depth by central differences (what ICP sees).
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    int n = 0, valid = 0;
    const Intrinsics& k = f.calibration.depth;
    for (int y = 4; y < 476; y += 4)
      for (int x = 4; x < 636; x += 4) {
        const float z = f.gt_depth(x, y), zx = f.gt_depth(x + 1, y), zy = f.gt_depth(x, y + 1);
        if (z <= 0 || zx <= 0 || zy <= 0) continue;
        ++valid;
        const Eigen::Vector3f p = k.unproject(x, y, z);
        const Eigen::Vector3f nrm =
            (k.unproject(x + 1, y, zx) - p).cross(k.unproject(x, y + 1, zy) - p).normalized();
        cov += (nrm.cast<double>() * nrm.cast<double>().transpose());
        ++n;
      }
    ASSERT_GT(valid, 0.95 * 158 * 118) << "frame " << f.index << " sees mostly nothing";
    min_eig = std::min(min_eig, Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov / n).eigenvalues()[0]);
  }
  EXPECT_LE(max_step_mm, 20.0);
  EXPECT_LE(max_step_deg, 2.0);
  EXPECT_GT(max_step_mm, 1.0);  // it does move
  EXPECT_GT(min_eig, 0.05) << "some frame sees (nearly) a single plane direction";
}

TEST(SimSource, GeneratedHandIsRenderedAndLabelled) {
  SimSource src(ParseSimUri("desk?frames=3&hand=generate&noise=none&seed=2"));
  Frame f;
  int hand_pixels = 0;
  while (src.Next(f)) {
    ASSERT_TRUE(src.ground_truth().has_hand);
    for (std::size_t i = 0; i < f.gt_hand_part.size(); ++i) {
      const bool hand = f.gt_hand_part.data()[i] != 0;
      ASSERT_EQ(hand, f.gt_object_id.data()[i] == src.options().hand_object_id);
      hand_pixels += hand;
    }
    for (int fi = 0; fi < kNumFingers; ++fi) {
      EXPECT_GE(src.ground_truth().fingertip_distance_m[fi], 0.0);
      EXPECT_LT(src.ground_truth().fingertip_distance_m[fi], 1.0);
    }
  }
  EXPECT_GT(hand_pixels, 1000);
}

}  // namespace
}  // namespace ff::sim
