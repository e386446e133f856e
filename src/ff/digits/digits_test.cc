#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/digits/calibration.h"
#include "ff/digits/digits_job.h"
#include "ff/digits/image_steps.h"
#include "ff/digits/kinematics.h"
#include "ff/digits/pipeline.h"
#include "ff/sim/digits_sensor.h"
#include "ff/sim/hand_sequence.h"
#include "ff/sim/raycast.h"

namespace ff::digits {
namespace {

constexpr double kDeg = M_PI / 180.0;

sim::DigitsSensorOptions NoiseFree() {
  sim::DigitsSensorOptions o;
  o.noise = false;
  o.blur = false;
  o.imu_noise_rad = 0;
  o.imu_drift_rad_per_s = 0;
  return o;
}

// The exact calibration of a simulated device (no estimation error).
DigitsCalibration ExactCalibration(const sim::DigitsSensorOptions& o) {
  DigitsCalibration c;
  c.intrinsics = o.intrinsics();
  const Eigen::Vector4d p = o.laser_plane_cam();
  c.laser_plane.normal = p.head<3>();
  c.laser_plane.d = p.w();
  c.laser_origin_cam = o.laser_origin_cam();
  c.hand_from_camera = o.hand_from_camera_straight();
  c.led_k_dn_m2 = o.led_dn * o.skin_ir_reflectance * 0.01;
  return c;
}

struct Rig {
  explicit Rig(const sim::DigitsSensorOptions& o) : scene(sim::DigitsBackgroundScene()), tracer(scene), sensor(o) {}
  const sim::DigitsFrames& Render(const sim::HandPose& p) {
    pose = p;
    pose.world_from_hand = Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY())),
                                   Eigen::Vector3d(0, 0, 0.9));
    surface = sim::BuildHandSurface(shape, sim::ForwardKinematics(shape, pose));
    tracer.SetHand(&surface);
    sensor.Render(tracer, pose.world_from_hand, 3, 0, 0.0, frames);
    return frames;
  }
  sim::Scene scene;
  sim::SceneTracer tracer;
  sim::DigitsSensor sensor;
  sim::HandShape shape;
  sim::HandPose pose;
  sim::HandSurface surface;
  sim::DigitsFrames frames;
};

TEST(DigitsSteps, SubtractAmbientSaturatesAndChecksSizes) {
  Image<uint8_t> a(4, 2, 10), l(4, 2, 5), e(4, 2, 200), lo, eo;
  l(1, 0) = 250;
  SubtractAmbient(a, l, e, lo, eo);
  EXPECT_EQ(lo(0, 0), 0);
  EXPECT_EQ(lo(1, 0), 240);
  EXPECT_EQ(eo(3, 1), 190);
  Image<uint8_t> wrong(3, 2, 0);
  EXPECT_THROW(SubtractAmbient(a, wrong, e, lo, eo), ff::Error);
}

TEST(DigitsSteps, DownsampleAverages) {
  Image<uint8_t> img(8, 4, 0);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 4; ++x) img(x, y) = 100;
  Image<float> s;
  DownsampleLed(img, 4, s);
  ASSERT_EQ(s.width(), 2);
  EXPECT_FLOAT_EQ(s(0, 0), 100.f);
  EXPECT_FLOAT_EQ(s(1, 0), 0.f);
  EXPECT_THROW(DownsampleLed(img, 3, s), ff::Error);
}

// A deterministic pseudo-random byte image (xorshift), values spread over 0 .. 255.
Image<uint8_t> NoiseImage(int w, int h, uint32_t seed) {
  Image<uint8_t> img(w, h);
  uint32_t v = seed * 2654435761u + 1;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      v ^= v << 13;
      v ^= v >> 17;
      v ^= v << 5;
      img(x, y) = static_cast<uint8_t>(v >> 24);
    }
  return img;
}

TEST(DigitsSteps, DownsampleIsTheBoxMeanForEveryFactor) {
  // Wider than one pass of the column sums (64 output columns), every factor the options allow.
  for (int factor : {1, 2, 3, 4, 5, 16}) {
    const int w = 80 * factor, h = 3 * factor;
    const Image<uint8_t> img = NoiseImage(w, h, static_cast<uint32_t>(factor));
    Image<float> s;
    DownsampleLed(img, factor, s);
    ASSERT_EQ(s.width(), 80);
    ASSERT_EQ(s.height(), 3);
    for (int y = 0; y < 3; ++y)
      for (int x = 0; x < 80; ++x) {
        int sum = 0;
        for (int dy = 0; dy < factor; ++dy)
          for (int dx = 0; dx < factor; ++dx) sum += img(x * factor + dx, y * factor + dy);
        ASSERT_EQ(s(x, y), static_cast<float>(sum) * (1.f / static_cast<float>(factor * factor)))
            << "factor " << factor << " at " << x << ", " << y;
      }
  }
  Image<float> s;
  EXPECT_THROW(DownsampleLed(NoiseImage(34, 17, 1), 17, s), ff::Error);  // factor beyond 16
}

TEST(DigitsSteps, FusedSubtractAndDownsampleEqualsTheTwoSteps) {
  for (int factor : {1, 3, 4}) {
    const int w = 72 * factor, h = 5 * factor;
    const Image<uint8_t> a = NoiseImage(w, h, 11), l = NoiseImage(w, h, 12), e = NoiseImage(w, h, 13);
    Image<uint8_t> lo, eo, lo2, eo2;
    Image<float> s, s2;
    SubtractAmbient(a, l, e, lo, eo);
    DownsampleLed(eo, factor, s);
    SubtractAmbientDownsample(a, l, e, factor, lo2, eo2, s2);
    ASSERT_EQ(s2.width(), s.width());
    ASSERT_EQ(s2.height(), s.height());
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        ASSERT_EQ(lo2(x, y), lo(x, y));
        ASSERT_EQ(eo2(x, y), eo(x, y));
        ASSERT_EQ(lo(x, y), l(x, y) > a(x, y) ? l(x, y) - a(x, y) : 0);
      }
    for (int y = 0; y < s.height(); ++y)
      for (int x = 0; x < s.width(); ++x) ASSERT_EQ(s2(x, y), s(x, y)) << "factor " << factor;
  }
  Image<uint8_t> lo, eo;
  Image<float> s;
  EXPECT_THROW(SubtractAmbientDownsample(NoiseImage(8, 4, 1), NoiseImage(8, 4, 2), NoiseImage(8, 3, 3), 4, lo, eo, s),
               ff::Error);
  EXPECT_THROW(SubtractAmbientDownsample(NoiseImage(9, 4, 1), NoiseImage(9, 4, 2), NoiseImage(9, 4, 3), 4, lo, eo, s),
               ff::Error);
}

// CarveSeams' dynamic programme written plainly (per cell, each of the three steps checked
// against the previous row's window), from the same costs: the reference for the padded form.
std::vector<float> PlainSeamDp(const std::vector<float>& cost, const std::vector<int>& center, int h, int W, int ys,
                               int dir, float bend, std::vector<int8_t>& from) {
  const int K = 2 * W + 1;
  const float inf = std::numeric_limits<float>::infinity();
  std::vector<float> acc(static_cast<std::size_t>(h) * K, inf);
  from.assign(static_cast<std::size_t>(h) * K, 0);
  for (int k = 0; k < K; ++k) acc[ys * K + k] = k == W ? 0.f : inf;
  const int y_end = dir > 0 ? h - 1 : 0;
  for (int y = ys + dir; dir > 0 ? y <= y_end : y >= y_end; y += dir) {
    const int yp = y - dir;
    for (int k = 0; k < K; ++k) {
      const int x = center[y] + k - W;
      float best = inf;
      int8_t arg = 0;
      for (int dx = -1; dx <= 1; ++dx) {
        const int kp = x + dx - (center[yp] - W);
        if (kp < 0 || kp >= K) continue;
        const float v = acc[yp * K + kp] + (dx != 0 ? bend : 0.f);
        if (v < best) {
          best = v;
          arg = static_cast<int8_t>(dx);
        }
      }
      acc[y * K + k] = best + cost[y * K + k];
      from[y * K + k] = arg;
    }
  }
  return acc;
}

TEST(DigitsSteps, SeamCarvingEqualsThePlainDynamicProgramme) {
  // Noisy images and prior lines from vertical to the steepest PredictSeams gives (2: the
  // window moves 2 columns a row) and beyond (4.5: past the padding, the plain path), no valley:
  // the seams start at the prior and must equal the plain programme's backtracked paths.
  const int w = 60, h = 40;
  for (const double slope : {0.0, 0.4, -1.0, 2.0, -2.0, 4.5}) {
    const Image<uint8_t> bytes = NoiseImage(w, h, static_cast<uint32_t>(100 + 10 * slope));
    Image<float> img(w, h);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) img(x, y) = bytes(x, y) / 16.f;
    SeamPrior prior;
    const double x0[kNumSeams] = {12, 24, 36, 48};
    for (int s = 0; s < kNumSeams; ++s) prior.line[s] = Eigen::Vector3d(x0[s], 20, slope);
    SegmentationOptions o;
    SeamScratch scratch;
    Seams seams;
    CarveSeams(img, {}, prior, o, scratch, seams);
    // The reference: the same costs (CarveSeams' scratch keeps the last seam's), plain DP.
    double mean = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 1; x < w - 1; ++x) mean += scratch.sobel(x, y);
    mean = std::max(mean / (static_cast<double>(w) * h), 1e-3);
    const float inv_mean = static_cast<float>(1.0 / mean);
    const int W = o.seam_window_px, K = 2 * W + 1;
    for (int s = 0; s < kNumSeams; ++s) {
      const int ys = 20;
      std::vector<int> center(h);
      for (int y = 0; y < h; ++y) center[y] = static_cast<int>(std::lround(x0[s] + slope * (y - ys)));
      std::vector<float> cost(static_cast<std::size_t>(h) * K);
      for (int y = 0; y < h; ++y)
        for (int k = 0; k < K; ++k) {
          const int x = center[y] + k - W;
          const float dev = static_cast<float>(k - W) / static_cast<float>(W);
          cost[y * K + k] = (x < 1 || x >= w - 1) ? 1e6f : -scratch.sobel(x, y) * inv_mean + 0.5f * dev * dev;
        }
      for (int dir : {1, -1}) {
        std::vector<int8_t> from;
        const std::vector<float> acc = PlainSeamDp(cost, center, h, W, ys, dir, o.seam_bend_cost, from);
        const int y_end = dir > 0 ? h - 1 : 0;
        int k = W;  // nothing reachable (a window steeper than one column a row): the centre
        float best = std::numeric_limits<float>::infinity();
        for (int kk = 0; kk < K; ++kk)
          if (acc[y_end * K + kk] < best) {
            best = acc[y_end * K + kk];
            k = kk;
          }
        for (int y = y_end; y != ys; y -= dir) {
          const int x = center[y] + k - W;
          // Seams after the first are pushed right of their left neighbour by half a pixel.
          const float expected = s == 0 ? static_cast<float>(x) : std::max(static_cast<float>(x), seams.at(s - 1, y) + 0.5f);
          ASSERT_EQ(seams.at(s, y), expected) << "slope " << slope << " seam " << s << " row " << y;
          k = std::clamp(x + from[y * K + k] - (center[y - dir] - W), 0, K - 1);
        }
      }
    }
  }
}

// A synthetic "hand": a palm block at the bottom with three fingers rising from it.
Image<float> SyntheticHand(int w, int h) {
  Image<float> img(w, h, 0.f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool palm = y >= h / 2 && x >= 10 && x < w - 10;
      const bool finger = y >= 8 && ((x >= 12 && x < 22) || (x >= 26 && x < 36) || (x >= 40 && x < 50));
      if (palm || finger) img(x, y) = 60.f + 20.f * std::sin(0.3f * static_cast<float>(x));
    }
  return img;
}

TEST(DigitsSteps, ValleysAreTheConcavitiesBetweenFingers) {
  const Image<float> img = SyntheticHand(60, 60);
  SegmentationOptions o;
  Image<uint8_t> mask;
  const std::vector<Valley> v = FindValleys(img, o, mask);
  ASSERT_EQ(v.size(), 2u);
  std::vector<int> xs = {v[0].point.x(), v[1].point.x()};
  std::sort(xs.begin(), xs.end());
  EXPECT_NEAR(xs[0], 23.5, 2.0);
  EXPECT_NEAR(xs[1], 37.5, 2.0);
  EXPECT_NEAR(v[0].point.y(), 30, 2);
}

TEST(DigitsSteps, SeamFollowsTheEdgeBetweenTouchingFingers) {
  // Two touching "fingers" of different brightness below a valley at (30, 10); the edge between
  // them drifts right by one pixel every 4 rows. The seam must follow it, not the prior line.
  const int w = 64, h = 48;
  Image<float> img(w, h, 0.f);
  for (int y = 10; y < h; ++y) {
    const int edge = 30 + (y - 10) / 4;
    for (int x = 10; x < 54; ++x) img(x, y) = x < edge ? 80.f : 40.f;
  }
  SeamPrior prior;
  const double prior_x[kNumSeams] = {4, 30, 56, 62};
  for (int s = 0; s < kNumSeams; ++s) prior.line[s] = Eigen::Vector3d(prior_x[s], 10, 0);
  for (int r = 0; r < kNumDigits; ++r) prior.region_digit[r] = r;
  std::vector<Valley> valleys = {{Eigen::Vector2i(30, 10), 5}};
  SegmentationOptions o;
  SeamScratch scratch;
  Seams seams;
  CarveSeams(img, valleys, prior, o, scratch, seams);
  EXPECT_TRUE(seams.from_valley[1]);
  for (int y = 12; y < h - 1; y += 5) {
    const int edge = 30 + (y - 10) / 4;
    EXPECT_NEAR(seams.at(1, y), edge - 0.5, 1.01) << "row " << y;
  }
  EXPECT_EQ(seams.Region(20, 30), 1);
  EXPECT_EQ(seams.Region(40, 30), 2);
}

TEST(DigitsSteps, LaserBlobsAreSplitAtSeamsAndTriangulated) {
  // A pinhole camera and the plane y = 0.01 (normal -y: -y + 0.01 = 0).
  const Intrinsics K(200, 200, 63.5, 47.5, 128, 96);
  Plane plane;
  plane.normal = Eigen::Vector3d(0, -1, 0);
  plane.d = 0.01;
  Image<uint8_t> laser(128, 96, 0);
  // One merged horizontal blob across the seam at x = 64 (row 60), plus noise specks.
  for (int y = 59; y <= 61; ++y)
    for (int x = 40; x < 90; ++x) laser(x, y) = 200;
  laser(5, 5) = 255;
  Seams seams;
  seams.rows = 24;
  seams.x.assign(kNumSeams * 24, 0.f);
  const float seam_x[kNumSeams] = {2.f, 15.75f, 40.f, 50.f};  // downsampled (factor 4)
  for (int s = 0; s < kNumSeams; ++s)
    for (int r = 0; r < 24; ++r) seams.x[s * 24 + r] = seam_x[s];
  SeamPrior prior;
  for (int r = 0; r < kNumDigits; ++r) prior.region_digit[r] = 4 - r;
  LaserOptions o;
  o.fan_binned = false;  // the point is the centroid's ray (the fan-binned point: next test)
  LaserScratch scratch;
  std::array<LaserPoint, kNumDigits> out;
  DetectLaserPoints(laser, seams, prior, 4, K, plane, Eigen::Vector3d::Zero(), nullptr, o, scratch, out);
  // Regions 1 (x < 64) and 2 (x >= 64) -> digits 3 and 2.
  ASSERT_TRUE(out[3].valid);
  ASSERT_TRUE(out[2].valid);
  EXPECT_FALSE(out[0].valid);
  EXPECT_NEAR(out[3].centroid_px.x(), 51.5, 0.6);
  EXPECT_NEAR(out[2].centroid_px.x(), 76.5, 0.6);
  for (int d : {2, 3}) {
    EXPECT_NEAR(out[d].point_cam.y(), 0.01, 1e-9);
    // Back-projection: the point projects onto the centroid.
    const Eigen::Vector3d& p = out[d].point_cam;
    EXPECT_NEAR(K.fx * p.x() / p.z() + K.cx, out[d].centroid_px.x(), 1e-6);
    EXPECT_NEAR(K.fy * p.y() / p.z() + K.cy, 60.0, 1e-6);
  }
  // Re-running reuses the scratch and gives the same answer.
  std::array<LaserPoint, kNumDigits> again;
  DetectLaserPoints(laser, seams, prior, 4, K, plane, Eigen::Vector3d::Zero(), nullptr, o, scratch, again);
  EXPECT_EQ(again[3].pixels, out[3].pixels);
  // The per-pixel geometry kept in the scratch follows a changed plane, intrinsics and fan
  // binning: the same as a fresh scratch.
  Plane other = plane;
  other.d = 0.015;
  Intrinsics K2 = K;
  K2.distortion.k1 = -0.1;
  for (const bool fan : {false, true})
    for (const Intrinsics& k : {K, K2}) {
      LaserOptions o2 = o;
      o2.fan_binned = fan;
      std::array<LaserPoint, kNumDigits> reused, fresh;
      LaserScratch fresh_scratch;
      DetectLaserPoints(laser, seams, prior, 4, k, other, Eigen::Vector3d::Zero(), nullptr, o2, scratch, reused);
      DetectLaserPoints(laser, seams, prior, 4, k, other, Eigen::Vector3d::Zero(), nullptr, o2, fresh_scratch, fresh);
      for (int d = 0; d < kNumDigits; ++d) {
        ASSERT_EQ(reused[d].valid, fresh[d].valid);
        EXPECT_EQ(reused[d].point_cam, fresh[d].point_cam) << "digit " << d << " fan " << fan;
      }
      if (!fan && k.distortion.k1 == 0) {
        EXPECT_NEAR(reused[3].point_cam.y(), 0.015, 1e-9);
      }
    }
}

TEST(DigitsSteps, LaserScanFindsRunsAtEveryWordOffset) {
  // The binarisation skips dark pixels 8 at a time: a run at any offset, at exactly the
  // threshold or saturated, and at the row's end, is found whole.
  const Intrinsics K(200, 200, 63.5, 47.5, 128, 96);
  Plane plane;
  plane.normal = Eigen::Vector3d(0, -1, 0);
  plane.d = 0.01;
  Seams seams;
  seams.rows = 24;
  seams.x.assign(kNumSeams * 24, -10.f);  // everything in region 4
  SeamPrior prior;
  for (int r = 0; r < kNumDigits; ++r) prior.region_digit[r] = r;
  LaserScratch scratch;
  for (const uint8_t value : {uint8_t{40}, uint8_t{255}})
    for (int x0 : {0, 1, 5, 7, 8, 9, 15, 16, 31, 32, 33, 63, 95, 96, 121, 122}) {
      Image<uint8_t> laser(128, 96, 0);
      for (int x = 0; x < 128; ++x) laser(x, 59) = 39;  // just below the threshold
      for (int x = x0; x < std::min(128, x0 + 6); ++x) laser(x, 60) = value;
      for (int threshold : {40, 200}) {
        if (value < threshold) continue;
        LaserOptions o;
        o.threshold_dn = threshold;
        std::array<LaserPoint, kNumDigits> out;
        DetectLaserPoints(laser, seams, prior, 4, K, plane, Eigen::Vector3d(0, 0.01, 0), nullptr, o, scratch, out);
        ASSERT_TRUE(out[4].valid) << "x0 " << x0 << " value " << int(value) << " threshold " << threshold;
        EXPECT_EQ(out[4].pixels, std::min(6, 128 - x0)) << "x0 " << x0 << " value " << int(value);
        EXPECT_NEAR(out[4].centroid_px.x(), 0.5 * (x0 + std::min(127, x0 + 5)), 1e-9);
      }
    }
}

TEST(DigitsSteps, FanBinnedLaserPointIsTheModelsMeasure) {
  // One line (row 60) on the plane y = 0.01, its left part much brighter than its right. The
  // fan-binned point is the model's measure (kinematics.h ModelLaserPoint: rays uniform in fan
  // angle from the apex, each hit weighted 1 / distance), independent of the pixels' brightness;
  // the centroid's ray leans toward the bright part.
  const Intrinsics K(200, 200, 63.5, 47.5, 128, 96);
  Plane plane;
  plane.normal = Eigen::Vector3d(0, -1, 0);
  plane.d = 0.01;
  const Eigen::Vector3d apex(0, 0.01, 0);  // on the plane
  Image<uint8_t> laser(128, 96, 0);
  for (int x = 20; x < 110; ++x) laser(x, 60) = x < 50 ? 250 : 60;
  Seams seams;
  seams.rows = 24;
  seams.x.assign(kNumSeams * 24, -10.f);  // everything in region 4
  SeamPrior prior;
  for (int r = 0; r < kNumDigits; ++r) prior.region_digit[r] = r;
  LaserOptions o;
  o.max_height_px = 5;
  LaserScratch scratch;
  std::array<LaserPoint, kNumDigits> binned, plain;
  DetectLaserPoints(laser, seams, prior, 4, K, plane, apex, nullptr, o, scratch, binned);
  o.fan_binned = false;
  DetectLaserPoints(laser, seams, prior, 4, K, plane, apex, nullptr, o, scratch, plain);
  ASSERT_TRUE(binned[4].valid);
  ASSERT_TRUE(plain[4].valid);
  // The model's measure of this line: z = 0.16 m (row 60), x over the pixels' footprint.
  const double z = 0.01 / ((60 - K.cy) / K.fy);
  const double x_lo = (19.5 - K.cx) / K.fx * z, x_hi = (109.5 - K.cx) / K.fx * z;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double weight = 0;
  const double phi_lo = std::atan2(x_lo, z), phi_hi = std::atan2(x_hi, z);
  for (double phi = phi_lo; phi <= phi_hi; phi += 1e-4) {
    const Eigen::Vector3d p(z * std::tan(phi), 0.01, z);
    const double t = (p - apex).norm();
    sum += p / t;
    weight += 1 / t;
  }
  const Eigen::Vector3d expected = sum / weight;
  EXPECT_LT((binned[4].point_cam - expected).norm(), 0.0005);
  EXPECT_NEAR(binned[4].point_cam.y(), 0.01, 1e-6);  // on the plane
  EXPECT_GT((plain[4].point_cam - expected).norm(), 0.003);
}

TEST(DigitsSteps, FingertipTemplateFindsASphere) {
  // LED image of a sphere (radius 8 mm at 12 cm) in front of the camera, shaded as the sensor
  // does (inverse square, Lambert, cos beam), downsampled; the detector must find its centre.
  const Intrinsics K(70, 70, 39.5, 29.5, 80, 60);  // already the downsampled grid (factor 1)
  const Eigen::Vector3d c(0.01, -0.005, 0.12);
  const double r = 0.008, k = 0.6;
  Image<float> img(80, 60, 0.f);
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 80; ++x) {
      const Eigen::Vector3d d = Eigen::Vector3d((x - K.cx) / K.fx, (y - K.cy) / K.fy, 1).normalized();
      const double b = d.dot(c), disc = b * b - c.squaredNorm() + r * r;
      if (disc < 0) continue;
      const double t = b - std::sqrt(disc);
      const Eigen::Vector3d p = t * d, n = (p - c).normalized();
      img(x, y) = static_cast<float>(k * std::max(0.0, -n.dot(d)) * d.z() / (t * t));
    }
  Image<uint8_t> mask(80, 60, 0);
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 80; ++x) mask(x, y) = img(x, y) > 5 ? 255 : 0;
  Seams seams;
  seams.rows = 60;
  seams.x.assign(kNumSeams * 60, -10.f);  // everything in region 4
  SeamPrior prior;
  for (int i = 0; i < kNumDigits; ++i) prior.region_digit[i] = i;
  FingertipOptions o;
  o.region_ends = false;  // the thesis' template search
  FingertipScratch scratch;
  std::vector<Fingertip> tips;
  DetectFingertips(img, mask, seams, prior, nullptr, 1, K, k, o, scratch, tips);
  ASSERT_EQ(tips.size(), 1u) << "one sphere, one peak";
  const double u = K.fx * c.x() / c.z() + K.cx, v = K.fy * c.y() / c.z() + K.cy;
  EXPECT_NEAR(tips[0].peak_px.x(), u, 1.0);
  EXPECT_NEAR(tips[0].peak_px.y(), v, 1.0);
  EXPECT_NEAR(tips[0].depth_m, c.z() - r, 0.01);
  EXPECT_EQ(tips[0].region_digit, 4);
}

TEST(DigitsSteps, RegionEndFollowsAFingerUpFromItsLaserLine) {
  // A bright vertical finger (columns 38-42, rows 12-59) in a dark image, its laser centroid at
  // row 40; a second blob (rows 2-8) elsewhere must not matter. The end is the finger's top edge.
  const Intrinsics K(70, 70, 39.5, 29.5, 80, 60);
  Image<float> img(80, 60, 0.f);
  Image<uint8_t> mask(80, 60, 0);
  for (int y = 12; y < 60; ++y)
    for (int x = 38; x <= 42; ++x) img(x, y) = 40.f;
  for (int y = 2; y <= 8; ++y)
    for (int x = 60; x <= 64; ++x) img(x, y) = 40.f;
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 80; ++x) mask(x, y) = img(x, y) > 5 ? 255 : 0;
  Seams seams;
  seams.rows = 60;
  seams.x.assign(kNumSeams * 60, -10.f);  // everything in region 4
  SeamPrior prior;
  for (int i = 0; i < kNumDigits; ++i) prior.region_digit[i] = i;
  std::array<LaserPoint, kNumDigits> laser;
  laser[4].valid = true;
  laser[4].centroid_px = Eigen::Vector2d(40, 40);
  FingertipOptions o;
  o.check_max_score = 100;  // a flat bar is no sphere: the check is not under test here
  FingertipScratch scratch;
  std::vector<Fingertip> tips;
  DetectFingertips(img, mask, seams, prior, &laser, 1, K, 0.6, o, scratch, tips);
  ASSERT_EQ(tips.size(), 1u);
  EXPECT_TRUE(tips[0].region_end);
  EXPECT_EQ(tips[0].region_digit, 4);
  EXPECT_NEAR(tips[0].peak_px.x(), 40.0, 0.6);
  EXPECT_NEAR(tips[0].peak_px.y(), 11.5, 0.6);  // the upper edge of row 12
  // Without the laser, the region's top row is the other blob (the seams say nothing more).
  DetectFingertips(img, mask, seams, prior, nullptr, 1, K, 0.6, o, scratch, tips);
  ASSERT_EQ(tips.size(), 1u);
  EXPECT_NEAR(tips[0].peak_px.y(), 1.5, 0.6);
}

TEST(DigitsSteps, BrightRunWidthIsTheRunThroughAColumn) {
  Image<float> img(20, 3, 0.f);
  for (int x = 4; x <= 9; ++x) img(x, 1) = 30.f;
  img(6, 1) = 12.f;  // a dim crease inside the run
  EXPECT_EQ(BrightRunWidth(img, 8, 1, 5.f, 2), 6);
  EXPECT_EQ(BrightRunWidth(img, 8, 1, 15.f, 2), 3);   // the crease ends it: columns 7-9
  EXPECT_EQ(BrightRunWidth(img, 11, 1, 5.f, 2), 6);   // nearest bright pixel within 2
  EXPECT_EQ(BrightRunWidth(img, 13, 1, 5.f, 2), 0);   // none within 2
  EXPECT_EQ(BrightRunWidth(img, 8, 5, 5.f, 2), 0);    // outside the image
}

TEST(DigitsSteps, RegionEndStopsWhereAnotherDigitCoversTheFinger) {
  // A finger (columns 38-42, rows 23-59, 40 DN) whose end is covered by a wide, brighter digit in
  // front (rows 4-22, columns 30-60, 70 DN), joined without a gap: the hand mask is one blob.
  // The walk up from the laser line stops where the finger vanishes (row 23) and reports the
  // top of the digit in front (row 4) as where its hidden end lies below.
  const Intrinsics K(70, 70, 39.5, 29.5, 80, 60);
  Image<float> img(80, 60, 0.f);
  Image<uint8_t> mask(80, 60, 0);
  for (int y = 23; y < 60; ++y)
    for (int x = 38; x <= 42; ++x) img(x, y) = 40.f;
  for (int y = 4; y <= 22; ++y)
    for (int x = 30; x <= 60; ++x) img(x, y) = 70.f;
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 80; ++x) mask(x, y) = img(x, y) > 5 ? 255 : 0;
  Seams seams;
  seams.rows = 60;
  seams.x.assign(kNumSeams * 60, -10.f);  // everything in region 4
  SeamPrior prior;
  for (int i = 0; i < kNumDigits; ++i) prior.region_digit[i] = i;
  std::array<LaserPoint, kNumDigits> laser;
  laser[4].valid = true;
  laser[4].centroid_px = Eigen::Vector2d(40, 40);
  FingertipOptions o;
  o.check_max_score = 100;
  FingertipScratch scratch;
  std::vector<Fingertip> tips;
  DetectFingertips(img, mask, seams, prior, &laser, 1, K, 0.6, o, scratch, tips);
  ASSERT_EQ(tips.size(), 1u);
  EXPECT_TRUE(tips[0].region_end);
  EXPECT_TRUE(tips[0].occluded);
  EXPECT_NEAR(tips[0].peak_px.x(), 40.0, 0.6);
  EXPECT_NEAR(tips[0].peak_px.y(), 22.5, 0.6);        // the upper edge of row 23
  EXPECT_NEAR(tips[0].hidden_top_px.y(), 3.5, 0.6);   // the top of the digit in front
  // The test off: the walk runs on over the digit in front, whose top is taken as the end.
  o.occlusion_width_ratio = 0;
  DetectFingertips(img, mask, seams, prior, &laser, 1, K, 0.6, o, scratch, tips);
  ASSERT_EQ(tips.size(), 1u);
  EXPECT_FALSE(tips[0].occluded);
  EXPECT_NEAR(tips[0].peak_px.y(), 3.5, 0.6);
  // A finger that merely widens (its own knuckle, 7 px: under 1.8 x its 5 px) is not covered.
  o.occlusion_width_ratio = 1.8;
  for (int y = 4; y <= 22; ++y)
    for (int x = 30; x <= 60; ++x) img(x, y) = mask(x, y) = 0;
  for (int y = 30; y <= 34; ++y) img(37, y) = img(43, y) = 40.f;
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 80; ++x) mask(x, y) = img(x, y) > 5 ? 255 : 0;
  DetectFingertips(img, mask, seams, prior, &laser, 1, K, 0.6, o, scratch, tips);
  ASSERT_EQ(tips.size(), 1u);
  EXPECT_FALSE(tips[0].occluded);
  EXPECT_NEAR(tips[0].peak_px.y(), 22.5, 0.6);
}

TEST(DigitsCalibrationTest, FitPlaneRecoversAPlaneAndRejectsColinearPoints) {
  std::vector<Eigen::Vector3d> pts;
  const Eigen::Vector3d n = Eigen::Vector3d(0.1, -1, 0.3).normalized();
  const Eigen::Vector3d u = n.unitOrthogonal(), v = n.cross(u);
  for (int i = 0; i < 30; ++i) pts.push_back(0.05 * n + 0.01 * (i % 5) * u + 0.013 * (i / 5) * v);
  double rms = 1;
  const Plane p = FitPlane(pts, &rms);
  EXPECT_LT(rms, 1e-9);
  EXPECT_NEAR(std::abs(p.normal.dot(n)), 1.0, 1e-9);
  EXPECT_NEAR(std::abs(p.d), 0.05, 1e-9);
  std::vector<Eigen::Vector3d> line = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(2, 0, 0)};
  EXPECT_THROW(FitPlane(line), ff::Error);
}

TEST(DigitsCalibrationTest, LaserPlaneCalibrationRecoversTheSimulatedPlane) {
  const sim::DigitsSensorOptions o;  // with sensor noise
  CalibrationSessionOptions session;
  const SimulatedCalibration cal = CalibrateSimulatedDevice(o, sim::HandShape(), session);
  EXPECT_LT(cal.intrinsics.rms_px, 0.5);
  EXPECT_NEAR(cal.calibration.intrinsics.fx, o.fx, 2.0);
  EXPECT_NEAR(cal.calibration.intrinsics.cx, o.cx, 3.0);
  EXPECT_NEAR(cal.calibration.intrinsics.distortion.k1, o.k1, 0.02);
  EXPECT_LT(cal.plane_normal_error_deg, 0.5);
  EXPECT_LT(cal.plane_offset_error_mm, 0.5);
  EXPECT_GE(cal.laser.views_used, 3);
}

TEST(DigitsCalibrationTest, LaserPlaneNeedsThreeViews) {
  const sim::DigitsSensorOptions o;
  sim::DigitsSensor sensor(o);
  sim::CheckerboardTarget target;
  const auto poses = CalibrationTargetPoses(target, 3, o.laser_origin_cam(), o.laser_center_dir_cam());
  std::vector<sim::DigitsFrames> views(2);
  for (int i = 0; i < 2; ++i) sensor.RenderTarget(target, poses[i], 1, i, views[i]);
  EXPECT_THROW(CalibrateLaserPlane(views, target, o.intrinsics()), ff::Error);
}

TEST(DigitsKinematics, ModelLaserPointMatchesTheRenderedLaser) {
  // The model's laser centroid (sphere-traced capsules) lies where the rendered laser is.
  const sim::DigitsSensorOptions o = NoiseFree();
  const DigitsCalibration cal = ExactCalibration(o);
  Rig rig(o);
  sim::HandPose pose;
  pose.angles[sim::kMiddle] = DigitAngles(sim::kMiddle, 30 * kDeg, 45 * kDeg, 0);
  rig.Render(pose);
  DigitsPipeline pipeline(cal, DigitsOptions());
  const DigitsResult& r = pipeline.Process(rig.frames);
  ASSERT_TRUE(r.laser[sim::kMiddle].valid);
  Eigen::Vector3d model;
  ASSERT_TRUE(ModelLaserPoint(cal, sim::kMiddle, pose.angles[sim::kMiddle], 0.4 * kDeg, model));
  EXPECT_LT((model - r.laser[sim::kMiddle].point_cam).norm(), 0.0025);
}

TEST(DigitsKinematics, IkReturnsTheAnglesOfModelObservations) {
  // Property: observations generated by the model at (a, b, abd) give back (a, b, abd).
  const sim::DigitsSensorOptions o = NoiseFree();
  const DigitsCalibration cal = ExactCalibration(o);
  const auto models = BuildFingerModels(cal);
  Intrinsics pinhole = cal.intrinsics;
  pinhole.distortion = Distortion();
  IkOptions ik;
  ik.lambda_coupling = 0;  // exact observations: no prior needed
  ik.lambda_curl = 0;
  for (int f = sim::kIndex; f <= sim::kPinky; ++f)
    for (const auto& ab : {std::array<double, 3>{20, 40, 3}, std::array<double, 3>{50, 30, -4},
                           std::array<double, 3>{35, 70, 0}}) {
      const double a = ab[0] * kDeg, b = ab[1] * kDeg, abd = ab[2] * kDeg;
      Eigen::Vector3f lp;
      if (!models[f].LaserAt(a, b, lp)) continue;
      const Eigen::Vector3d las = ApplyAbduction(models[f], lp.cast<double>(), abd);
      const Eigen::Vector3d tip = ApplyAbduction(models[f], models[f].TipAt(a, b).cast<double>(), abd);
      const Eigen::Vector2d px(pinhole.fx * tip.x() / tip.z() + pinhole.cx, pinhole.fy * tip.y() / tip.z() + pinhole.cy);
      // The fingertip candidates include a distractor (another digit's peak) far away.
      const std::vector<Eigen::Vector3d> tips = {Eigen::Vector3d(px.x() + 80, px.y() + 40, tip.norm()),
                                                 Eigen::Vector3d(px.x(), px.y(), tip.norm())};
      const DigitAngleEstimate e = SolveIk(models[f], pinhole, &las, tips, nullptr, ik);
      EXPECT_NEAR(e.a / kDeg, ab[0], 1.5) << sim::FingerName(f) << " " << ab[0] << "/" << ab[1];
      EXPECT_NEAR(e.b / kDeg, ab[1], 1.5) << sim::FingerName(f) << " " << ab[0] << "/" << ab[1];
      EXPECT_NEAR(e.abd / kDeg, ab[2], 1.5) << sim::FingerName(f);
    }
}

TEST(DigitsKinematics, PlanarChainMatchesTheTabulatedFingertip) {
  const DigitsCalibration cal = ExactCalibration(NoiseFree());
  const auto models = BuildFingerModels(cal);
  for (int f = sim::kIndex; f <= sim::kPinky; ++f)
    for (double a : {0.0, 30.0, 80.0})
      for (double b : {0.0, 45.0, 100.0}) {
        const Eigen::Vector3d grid = models[f].TipAt(a * kDeg, b * kDeg).cast<double>();
        const Eigen::Vector3d chain = models[f].TipAtDip(a * kDeg, b * kDeg, kDipPerPip * b * kDeg);
        EXPECT_LT((grid - chain).norm(), 0.002) << sim::FingerName(f) << " " << a << "/" << b;
      }
}

TEST(DigitsKinematics, IkFitsDipWhenTheFingertipIsSeen) {
  // Model observations of poses off the DIP coupling (the named postures' DIP ~ 0.6 PIP): the
  // laser point and the region end (top of the fingertip sphere, LED depth 20 % too far).
  const DigitsCalibration cal = ExactCalibration(NoiseFree());
  const auto models = BuildFingerModels(cal);
  Intrinsics pinhole = cal.intrinsics;
  pinhole.distortion = Distortion();
  IkOptions ik;
  ik.lambda_coupling = 0.01;
  ik.lambda_dip_prior = 0;
  ik.lambda_curl = 0.1;
  for (int f = sim::kIndex; f <= sim::kPinky; ++f)
    for (const auto& abd : {std::array<double, 3>{25, 30, 20}, std::array<double, 3>{40, 50, 30},
                            std::array<double, 3>{20, 20, 10}}) {
      const double a = abd[0] * kDeg, b = abd[1] * kDeg, dip = abd[2] * kDeg;
      Eigen::Vector3f lp;
      if (!models[f].LaserAt(a, b, lp)) continue;
      const Eigen::Vector3d las = lp.cast<double>();
      const Eigen::Vector3d tip = models[f].TipAtDip(a, b, dip);
      const Eigen::Vector2d px(pinhole.fx * tip.x() / tip.z() + pinhole.cx,
                               pinhole.fy * (tip.y() - models[f].tip_radius) / tip.z() + pinhole.cy);
      const std::vector<Eigen::Vector3d> tips = {Eigen::Vector3d(px.x(), px.y(), -1.2 * tip.norm())};
      const DigitAngleEstimate e = SolveIk(models[f], pinhole, &las, tips, nullptr, ik);
      ASSERT_TRUE(e.dip_free) << sim::FingerName(f);
      // The fit explains both observations: the fingertip's top and the laser point. (The
      // fingertip's image pins its ray, not its depth: where the finger's plane passes near the
      // camera, PIP and DIP trade along that ray and the priors choose; docs/digits.md.)
      const Eigen::Vector3d tip_e = ApplyAbduction(models[f], models[f].TipAtDip(e.a, e.b, e.dip), e.abd);
      const Eigen::Vector2d px_e(pinhole.fx * tip_e.x() / tip_e.z() + pinhole.cx,
                                 pinhole.fy * (tip_e.y() - models[f].tip_radius) / tip_e.z() + pinhole.cy);
      EXPECT_LT((px_e - px).norm(), 2.0) << sim::FingerName(f) << " " << abd[0] << "/" << abd[1];
      Eigen::Vector3f lp_e;
      ASSERT_TRUE(models[f].LaserAt(e.a, e.b, lp_e));
      EXPECT_LT((ApplyAbduction(models[f], lp_e.cast<double>(), e.abd) - las).norm(), 0.002) << sim::FingerName(f);
      EXPECT_NEAR(e.a / kDeg, abd[0], 3.0) << sim::FingerName(f) << " " << abd[0] << "/" << abd[1];
      // Off the coupling the fit beats the coupled model (DIP = 0.84 PIP) at the fingertip.
      const Eigen::Vector3d tip_c = models[f].TipAt(a, b).cast<double>();
      EXPECT_GT((tip_c - tip).norm(), 0.001);
    }
}

TEST(DigitsKinematics, SilhouetteEndIsTheFingertipOrTheKnuckle) {
  const DigitsCalibration cal = ExactCalibration(NoiseFree());
  const auto models = BuildFingerModels(cal);
  for (int f = sim::kIndex; f <= sim::kPinky; ++f) {
    const FingerModel& m = models[f];
    // Straight: the fingertip sphere. Curled (MCP 90, PIP 100): the PIP knuckle.
    const Eigen::Vector4d straight = m.EndAt(0, 0), curled = m.EndAt(90 * kDeg, 100 * kDeg);
    EXPECT_LT((straight.head<3>() - m.TipAt(0, 0).cast<double>()).norm(), 1e-4) << sim::FingerName(f);
    EXPECT_NEAR(straight.w(), m.tip_radius, 1e-6);
    EXPECT_NEAR(curled.w(), m.joint_radius[0], 1e-6) << sim::FingerName(f);
    const Eigen::Vector3d pip = m.pivot + m.len[0] * (std::cos(90 * kDeg) * m.dir0 + std::sin(90 * kDeg) * m.dir90);
    EXPECT_LT((curled.head<3>() - pip).norm(), 1e-4) << sim::FingerName(f);
    // The end's image reaches at least as high as every joint's (it is the highest).
    const Eigen::Vector4d e = m.EndAtDip(90 * kDeg, 100 * kDeg, 60 * kDeg);
    const double v_end = cal.intrinsics.fy * (e.y() - e.w()) / e.z();
    const Eigen::Vector3d tip = m.TipAtDip(90 * kDeg, 100 * kDeg, 60 * kDeg);
    EXPECT_LE(v_end, cal.intrinsics.fy * (tip.y() - m.tip_radius) / tip.z() + 1e-9);
  }
}

TEST(DigitsKinematics, IkUsesTheKnuckleEndOfACurledFinger) {
  // Model observations of curled fingers: the laser point and the region end at the top of the
  // PIP knuckle (LED depth 30 % too far). IK recovers MCP and PIP.
  const DigitsCalibration cal = ExactCalibration(NoiseFree());
  const auto models = BuildFingerModels(cal);
  Intrinsics pinhole = cal.intrinsics;
  pinhole.distortion = Distortion();
  IkOptions ik;
  ik.lambda_coupling = 0;
  ik.lambda_curl = 0;
  int checked = 0;
  for (int f = sim::kIndex; f <= sim::kPinky; ++f)
    for (const auto& ab : {std::array<double, 2>{85, 95}, std::array<double, 2>{70, 90}}) {
      const double a = ab[0] * kDeg, b = ab[1] * kDeg;
      Eigen::Vector3f lp;
      if (!models[f].LaserAt(a, b, lp)) continue;
      const Eigen::Vector4d e = models[f].EndAt(a, b);
      ASSERT_GT(std::abs(e.w() - models[f].tip_radius), 1e-5) << "curled: the end is a knuckle";
      const Eigen::Vector2d top(pinhole.fx * e.x() / e.z() + pinhole.cx,
                                pinhole.fy * (e.y() - e.w()) / e.z() + pinhole.cy);
      const std::vector<Eigen::Vector3d> tips = {Eigen::Vector3d(top.x(), top.y(), -1.3 * e.head<3>().norm())};
      const Eigen::Vector3d las = lp.cast<double>();
      const DigitAngleEstimate est = SolveIk(models[f], pinhole, &las, tips, nullptr, ik);
      // The fit explains both: its own silhouette end meets the region end, its laser point the
      // observed one (the fingertip sphere, far below the knuckle in the image, would not).
      const Eigen::Vector4d ee = models[f].EndAt(est.a, est.b);
      const Eigen::Vector3d ce = ApplyAbduction(models[f], ee.head<3>(), est.abd);
      const Eigen::Vector2d top_e(pinhole.fx * ce.x() / ce.z() + pinhole.cx,
                                  pinhole.fy * (ce.y() - ee.w()) / ce.z() + pinhole.cy);
      EXPECT_LT((top_e - top).norm(), 3.0) << sim::FingerName(f) << " " << ab[0] << "/" << ab[1];
      Eigen::Vector3f lp_e;
      ASSERT_TRUE(models[f].LaserAtDip(est.a, est.b, est.dip_free ? est.dip : kDipPerPip * est.b, lp_e));
      EXPECT_LT((ApplyAbduction(models[f], lp_e.cast<double>(), est.abd) - las).norm(), 0.002) << sim::FingerName(f);
      EXPECT_NEAR(est.a / kDeg, ab[0], 5.0) << sim::FingerName(f) << " " << ab[0] << "/" << ab[1];
      EXPECT_NEAR(est.b / kDeg, ab[1], 10.0) << sim::FingerName(f) << " " << ab[0] << "/" << ab[1];
      // A knuckle says nothing about DIP, the laser on a curled finger does (its distal part):
      // DIP is free there and returns the observation's (coupled) DIP.
      ASSERT_TRUE(est.dip_free) << sim::FingerName(f);
      EXPECT_NEAR(est.dip / kDeg, kDipPerPip * ab[1], 12.0) << sim::FingerName(f) << " " << ab[0] << "/" << ab[1];
      ++checked;
    }
  EXPECT_GT(checked, 3);
}

TEST(DigitsKinematics, IkPlacesAHiddenEndBetweenWhereItVanishesAndTheDigitInFront) {
  // The index at MCP 50 / PIP 40 (coupled DIP), its end hidden: the model's laser point and an
  // interval of 40 px around the top of its end sphere. Without the interval the laser alone is
  // met by a range of PIP (and the coupling prior pulls toward MCP / PIP = 0.54); with it, IK
  // returns the pose whose end lies in the interval's middle.
  const DigitsCalibration cal = ExactCalibration(NoiseFree());
  const auto models = BuildFingerModels(cal);
  Intrinsics pinhole = cal.intrinsics;
  pinhole.distortion = Distortion();
  const IkOptions ik;
  const FingerModel& m = models[sim::kIndex];
  const double a = 50 * kDeg, b = 40 * kDeg;
  Eigen::Vector3f lp;
  ASSERT_TRUE(m.LaserAt(a, b, lp));
  const Eigen::Vector3d las = lp.cast<double>();
  auto end_top = [&](double aa, double bb, double abd) {
    const Eigen::Vector4d e = m.EndAt(aa, bb);
    const Eigen::Vector3d c = ApplyAbduction(m, e.head<3>(), abd);
    return pinhole.fy * (c.y() - e.w()) / c.z() + pinhole.cy;
  };
  const double v = end_top(a, b, 0);
  const Eigen::Vector3d hidden(pinhole.cx, v + 20, v - 20);
  const std::vector<Eigen::Vector3d> none;
  // At the middle the interval costs nothing more than no fingertip at all; 20 px off it, more.
  EXPECT_NEAR(IkEnergy(m, pinhole, &las, none, a, b, 0, ik, -1, &hidden), IkEnergy(m, pinhole, &las, none, a, b, 0, ik),
              1e-9);
  EXPECT_GT(IkEnergy(m, pinhole, &las, none, a, 80 * kDeg, 0, ik, -1, &hidden),
            IkEnergy(m, pinhole, &las, none, a, b, 0, ik, -1, &hidden) + 1.0);
  const DigitAngleEstimate est = SolveIk(m, pinhole, &las, none, nullptr, ik, &hidden);
  EXPECT_NEAR(est.a / kDeg, 50, 5.0);
  EXPECT_NEAR(est.b / kDeg, 40, 8.0);
  EXPECT_LT(std::abs(end_top(est.a, est.b, est.abd) - v), 10.0);
  EXPECT_FALSE(est.dip_free);
}

TEST(DigitsKinematics, DipRatioTablesAreTheModelsLaserPoint) {
  // The DIP-free laser tables: at a node the model's laser centroid of that pose, between ratio
  // nodes near it, at the coupling's ratio the coupled table.
  const DigitsCalibration cal = ExactCalibration(NoiseFree());
  const FingerModelOptions mo;
  const auto models = BuildFingerModels(cal, mo);
  int checked = 0;
  for (int f = sim::kIndex; f <= sim::kPinky; ++f) {
    const FingerModel& m = models[f];
    ASSERT_EQ(m.nr, mo.dip_ratio_count);
    ASSERT_EQ(m.laser_dip.size(), static_cast<std::size_t>(m.nr) * m.na * m.nb);
    // Grid nodes near MCP 85, PIP 100.
    const double a = m.a0 + std::lround((85 * kDeg - m.a0) / m.da) * m.da;
    const double b = m.b0 + std::lround((100 * kDeg - m.b0) / m.db) * m.db;
    for (double r : {mo.dip_ratio_min, mo.dip_ratio_min + mo.dip_ratio_step, 0.6}) {
      Eigen::Vector3d truth;
      if (!ModelLaserPoint(cal, f, {a, 0, b, r * b}, mo.laser_ray_step_rad, truth)) continue;
      Eigen::Vector3f p;
      ASSERT_TRUE(m.LaserAtDip(a, b, r * b, p)) << sim::FingerName(f) << " r " << r;
      // Linear in the ratio between nodes 0.2 apart: within 2.5 mm on this curled finger (finer
      // nodes, 0.1, left the four-seed figures unchanged: docs/digits.md).
      EXPECT_LT((p.cast<double>() - truth).norm(), r == 0.6 ? 2.5e-3 : 1e-5) << sim::FingerName(f) << " r " << r;
      ++checked;
    }
    Eigen::Vector3f coupled, table;
    if (m.LaserAt(a, b, coupled)) {
      ASSERT_TRUE(m.LaserAtDip(a, b, kDipPerPip * b, table));
      EXPECT_LT((coupled - table).norm(), 1e-4) << sim::FingerName(f);
    }
  }
  EXPECT_GE(checked, 8);
}

TEST(DigitsKinematics, IkFreesDipOnACurledFinger) {
  // A curled ring finger off the DIP coupling (MCP 88, PIP 103, DIP 65; coupled DIP would be 86):
  // the model's laser point of that pose and its silhouette end (the PIP knuckle). With the
  // coupled laser model IK meets the point only at a less curled PIP; with DIP free it meets it
  // nearer the true PIP (the DIP itself is left to the priors: the curl prior pulls it low).
  const DigitsCalibration cal = ExactCalibration(NoiseFree());
  const auto models = BuildFingerModels(cal);
  Intrinsics pinhole = cal.intrinsics;
  pinhole.distortion = Distortion();
  const FingerModel& m = models[sim::kRing];
  const double a = 88 * kDeg, b = 103 * kDeg, dip = 65 * kDeg;
  Eigen::Vector3d las;
  ASSERT_TRUE(ModelLaserPoint(cal, sim::kRing, {a, 0, b, dip}, 0.4 * kDeg, las));
  const Eigen::Vector4d e = m.EndAtDip(a, b, dip);
  const std::vector<Eigen::Vector3d> tips = {Eigen::Vector3d(pinhole.fx * e.x() / e.z() + pinhole.cx,
                                                             pinhole.fy * (e.y() - e.w()) / e.z() + pinhole.cy,
                                                             -1.3 * e.head<3>().norm())};
  IkOptions ik;
  const DigitAngleEstimate est = SolveIk(m, pinhole, &las, tips, nullptr, ik);
  ASSERT_TRUE(est.dip_free);
  Eigen::Vector3f lp;
  ASSERT_TRUE(m.LaserAtDip(est.a, est.b, est.dip, lp));
  EXPECT_LT((ApplyAbduction(m, lp.cast<double>(), est.abd) - las).norm(), 0.002);
  EXPECT_NEAR(est.b / kDeg, 103, 6.0);
  EXPECT_NEAR(est.a / kDeg, 88, 9.0);
  ik.dip_free_min_pip_rad = std::numeric_limits<double>::infinity();  // the coupled laser model
  const DigitAngleEstimate coupled = SolveIk(m, pinhole, &las, tips, nullptr, ik);
  EXPECT_FALSE(coupled.dip_free);
  EXPECT_GT(std::abs(coupled.b / kDeg - 103), std::abs(est.b / kDeg - 103) + 3.0);
}

TEST(DigitsKinematics, FkReturnsTheAnglesOfNaturalFlex) {
  // FK on a noise-free render of a naturally flexing finger (MCP = 0.54 PIP, DIP = 0.84 PIP).
  const sim::DigitsSensorOptions o = NoiseFree();
  const DigitsCalibration cal = ExactCalibration(o);
  Rig rig(o);
  DigitsPipeline pipeline(cal, DigitsOptions());
  for (double pip : {25.0, 45.0, 60.0}) {
    sim::HandPose pose;
    for (int f = sim::kIndex; f <= sim::kPinky; ++f)
      pose.angles[f] = DigitAngles(f, kMcpPerPip * pip * kDeg, pip * kDeg, 0);
    rig.Render(pose);
    pipeline.Reset();
    const DigitsResult& r = pipeline.Process(rig.frames);
    for (int f = sim::kIndex; f <= sim::kPinky; ++f) {
      ASSERT_TRUE(r.laser[f].valid) << sim::FingerName(f) << " pip " << pip;
      // The fan-binned laser point is the model's own measure: FK within 2.5 deg (it needed 5
      // with the centroid's ray). IK fits DIP to the region end, and PIP trades with it along
      // the fingertip's ray (docs/digits.md): within 10 deg (the ring at PIP 60 reads 50).
      EXPECT_NEAR(r.fk_pose.angles[f][2] / kDeg, pip, 2.5) << sim::FingerName(f);
      EXPECT_NEAR(r.ik_pose.angles[f][2] / kDeg, pip, 10.0) << sim::FingerName(f);
    }
  }
}

TEST(DigitsPipelineTest, NoiseFreeRendersOfNamedPosturesAreRecovered) {
  const sim::DigitsSensorOptions o = NoiseFree();
  const DigitsCalibration cal = ExactCalibration(o);
  Rig rig(o);
  DigitsPipeline pipeline(cal, DigitsOptions());
  // Regression bounds at what the pipeline achieves today (docs/digits.md: the 5 deg
  // target is not met on the fully curled postures, where the laser saturates near the knuckle).
  double sum = 0;
  int n = 0, correct = 0;
  for (const auto& name : GestureNames()) {
    rig.Render(sim::NamedPosture(name));
    pipeline.Reset();
    const DigitsResult& r = pipeline.Process(rig.frames);
    for (int f = sim::kIndex; f <= sim::kPinky; ++f) {
      sum += std::abs(r.ik_pose.angles[f][2] - rig.pose.angles[f][2]) / kDeg;
      ++n;
    }
    correct += r.gesture == name;
  }
  EXPECT_LT(sum / n, 20.0);
  EXPECT_GE(correct, 4);
}

TEST(DigitsPipelineTest, RejectsFramesOfTheWrongSize) {
  const sim::DigitsSensorOptions o = NoiseFree();
  DigitsPipeline pipeline(ExactCalibration(o), DigitsOptions());
  sim::DigitsFrames f;
  f.ambient = f.laser = f.led = Image<uint8_t>(320, 240, 0);
  EXPECT_THROW(pipeline.Process(f), ff::Error);
}

TEST(DigitsGestures, TemplatesClassifyThemselvesAndPinchIsContinuous) {
  for (const auto& name : GestureNames()) EXPECT_EQ(ClassifyGesture(sim::NamedPosture(name)), name);
  const sim::HandShape shape;
  GestureOptions g;
  const double open = PinchAmount(sim::ForwardKinematics(shape, sim::NamedPosture("open_palm")), g);
  const double pinch = PinchAmount(sim::ForwardKinematics(shape, sim::NamedPosture("pinching")), g);
  EXPECT_LT(open, 0.2);
  EXPECT_GT(pinch, open);
}

TEST(DigitsGestures, FkTemplatesClassifyTheirOwnEstimates) {
  // The templates are the named postures through the model; their own FK estimates (the model
  // laser point of each posture) classify as that posture, and an empty frame as open_palm.
  const DigitsCalibration cal = ExactCalibration(NoiseFree());
  const auto models = BuildFingerModels(cal);
  const GestureTemplates t = BuildGestureTemplates(cal, models, FingerModelOptions());
  ASSERT_EQ(t.flexion.size(), GestureNames().size());
  for (const auto& name : GestureNames()) {
    const sim::HandPose pose = sim::NamedPosture(name);
    std::array<DigitAngleEstimate, kNumDigits> fk;
    for (int f = 0; f < kNumDigits; ++f) {
      Eigen::Vector3d p;
      const bool hit = ModelLaserPoint(cal, f, pose.angles[f], 0.4 * kDeg, p);
      fk[f] = SolveFk(models[f], hit ? &p : nullptr);
    }
    EXPECT_EQ(ClassifyGestureFromFk(fk, t), name);
  }
  EXPECT_EQ(ClassifyGestureFromFk(std::array<DigitAngleEstimate, kNumDigits>{}, t), "open_palm");
  EXPECT_THROW(ClassifyGestureFromFk(std::array<DigitAngleEstimate, kNumDigits>{}, GestureTemplates()), ff::Error);
}

TEST(DigitsGestures, TransitionsAreLabelledByTheNearerEnd) {
  // Frames on the way between two postures (exact estimates on the segment between their
  // templates, FK flexion and IK angles alike): with the previous frame's gesture the label is
  // the start up to the middle, the goal beyond, for every ordered pair. Each template alone
  // (no previous frame) is itself.
  const DigitsCalibration cal = ExactCalibration(NoiseFree());
  const auto models = BuildFingerModels(cal);
  const GestureTemplates t = BuildGestureTemplates(cal, models, FingerModelOptions());
  ASSERT_EQ(t.angles.size(), GestureNames().size());
  const std::size_t n = GestureNames().size();
  auto frame = [&](std::size_t A, std::size_t B, double s, std::array<DigitAngleEstimate, kNumDigits>& fk,
                   sim::HandPose& ik) {
    const sim::HandPose pa = sim::NamedPosture(GestureNames()[A]), pb = sim::NamedPosture(GestureNames()[B]);
    for (int f = 0; f < kNumDigits; ++f) {
      fk[f] = DigitAngleEstimate();
      fk[f].valid = true;
      const double flex = (1 - s) * t.flexion[A][f] + s * t.flexion[B][f];
      (f == sim::kThumb ? fk[f].a : fk[f].b) = flex;
      for (int k = 0; k < 4; ++k) ik.angles[f][k] = (1 - s) * pa.angles[f][k] + s * pb.angles[f][k];
    }
  };
  GestureOptions on, off;
  off.transition_aware = false;
  int wrong_without = 0;
  for (std::size_t A = 0; A < n; ++A) {
    std::array<DigitAngleEstimate, kNumDigits> fk;
    sim::HandPose ik;
    frame(A, A, 0, fk, ik);
    EXPECT_EQ(ClassifyGestureOnPath(fk, ik, t, -1, on), static_cast<int>(A)) << GestureNames()[A];
    for (std::size_t B = 0; B < n; ++B) {
      if (B == A) continue;
      int previous = static_cast<int>(A);
      for (double s : {0.1, 0.25, 0.4, 0.47, 0.53, 0.6, 0.75, 0.9, 1.0}) {
        frame(A, B, s, fk, ik);
        previous = ClassifyGestureOnPath(fk, ik, t, previous, on);
        EXPECT_EQ(previous, static_cast<int>(s < 0.5 ? A : B))
            << GestureNames()[A] << " -> " << GestureNames()[B] << " at " << s;
        wrong_without += ClassifyGestureOnPath(fk, ik, t, -1, off) != static_cast<int>(s < 0.5 ? A : B);
      }
    }
  }
  // The nearest-template rule reports a third posture on some of these paths.
  EXPECT_GT(wrong_without, 0);
  // Held still there (the previous frame's point the same, or nearer than still_motion_rad),
  // the frame is not on its way anywhere: the nearest template; moving, the path rule.
  int still_cases = 0;
  for (std::size_t A = 0; A < n; ++A)
    for (std::size_t B = 0; B < n; ++B) {
      if (B == A) continue;
      std::array<DigitAngleEstimate, kNumDigits> fk;
      sim::HandPose ik;
      frame(A, B, 0.4, fk, ik);
      GestureFeatures point, moved;
      const int path = ClassifyGestureOnPath(fk, ik, t, static_cast<int>(A), on, nullptr, &point);
      const int nearest = ClassifyGestureOnPath(fk, ik, t, -1, off);
      if (path == nearest) continue;
      ++still_cases;
      EXPECT_EQ(ClassifyGestureOnPath(fk, ik, t, static_cast<int>(A), on, &point), nearest);
      moved = point;
      moved[2] += 2 * on.still_motion_rad;  // the middle finger's FK flexion (weight 1)
      EXPECT_EQ(ClassifyGestureOnPath(fk, ik, t, static_cast<int>(A), on, &moved), path);
      GestureOptions never = on;
      never.still_motion_rad = 0;
      EXPECT_EQ(ClassifyGestureOnPath(fk, ik, t, static_cast<int>(A), never, &point), path);
    }
  EXPECT_GT(still_cases, 0);
  GestureTemplates bad = t;
  bad.angles.clear();
  std::array<DigitAngleEstimate, kNumDigits> fk{};
  EXPECT_THROW(ClassifyGestureOnPath(fk, sim::HandPose(), bad, -1, on), ff::Error);
}

TEST(DigitsEvalTest, SeveralSeedsArePooledAndListed) {
  // --seeds: each seed its own sequence and noise; the top-level figures pool all frames (the
  // frame-weighted mean of the per-seed figures), per_seed lists each run.
  DigitsEvalOptions o;
  o.out_dir = ::testing::TempDir() + "/digits_seeds_test";
  o.duration_s = 0.05;
  o.limits = false;
  o.calibration.views = 6;
  o.seeds = {4, 7};
  const nlohmann::json j = RunDigitsEval(o);
  ASSERT_TRUE(j.contains("per_seed"));
  ASSERT_EQ(j["per_seed"].size(), 2u);
  EXPECT_EQ(j["per_seed"][0]["seed"].get<int>(), 4);
  EXPECT_EQ(j["per_seed"][1]["seed"].get<int>(), 7);
  const int n0 = j["per_seed"][0]["frames"].get<int>(), n1 = j["per_seed"][1]["frames"].get<int>();
  EXPECT_EQ(j["frames"].get<int>(), n0 + n1);
  for (const char* key : {"pip_error_deg_mean", "all_flexion_error_deg_mean", "fk_pip_error_deg_mean"}) {
    const double pooled = (n0 * j["per_seed"][0][key].get<double>() + n1 * j["per_seed"][1][key].get<double>()) / (n0 + n1);
    EXPECT_NEAR(j[key].get<double>(), pooled, 1e-9) << key;
  }
  // Different seeds are different sequences.
  EXPECT_NE(j["per_seed"][0]["pip_error_deg_mean"].get<double>(), j["per_seed"][1]["pip_error_deg_mean"].get<double>());
  o.seeds = {3, 3};
  EXPECT_THROW(RunDigitsEval(o), ff::Error);
}

TEST(DigitsOptionsTest, NonsenseIsRejected) {
  DigitsOptions o;
  o.laser.threshold_dn = 0;
  EXPECT_THROW(o.Check(), ff::Error);
  o = DigitsOptions();
  o.ik.lambda_led = o.ik.lambda_las = 0;
  EXPECT_THROW(o.Check(), ff::Error);
  o = DigitsOptions();
  o.ik.end_depth_max = 0.1;  // below end_depth_min
  EXPECT_THROW(o.Check(), ff::Error);
  o = DigitsOptions();
  o.laser.max_height_thumb_px = 0;
  EXPECT_THROW(o.Check(), ff::Error);
  o = DigitsOptions();
  o.laser.fan_bin_rad = 0;
  EXPECT_THROW(o.Check(), ff::Error);
  o = DigitsOptions();
  o.fingertips.occlusion_width_ratio = 0.9;  // a run never narrower than itself: use 0 for off
  EXPECT_THROW(o.Check(), ff::Error);
  o = DigitsOptions();
  o.fingertips.occlusion_run_rel = 1.5;
  EXPECT_THROW(o.Check(), ff::Error);
  o = DigitsOptions();
  o.ik.hidden_sigma_frac = 0;
  EXPECT_THROW(o.Check(), ff::Error);
  o = DigitsOptions();
  o.gestures.ik_weight = -1;
  EXPECT_THROW(o.Check(), ff::Error);
  o = DigitsOptions();
  o.models.dip_ratio_step = 0;
  EXPECT_THROW(o.Check(), ff::Error);
  DigitsEvalOptions e;
  EXPECT_THROW(e.Check(), ff::Error);  // no --out
  e.out_dir = "/tmp/x";
  e.rate_hz = -1;
  EXPECT_THROW(e.Check(), ff::Error);
}

}  // namespace
}  // namespace ff::digits
