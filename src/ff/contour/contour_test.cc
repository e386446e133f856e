// Contour tracing: one closed contour per region, outward normals, sub-pixel scanline crossings
// of an anti-aliased disc, dark regions inside a mask, convex hull masks.
#include "ff/contour/contour.h"

#include <cmath>

#include <gtest/gtest.h>

#include "ff/core/error.h"

namespace ff::contour {
namespace {

// An anti-aliased disc (8 x 8 samples per pixel) of value `fg` on `bg`.
Image<uint8_t> Disc(int w, int h, float cx, float cy, float r, int fg, int bg) {
  Image<uint8_t> img(w, h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      int in = 0;
      for (int sy = 0; sy < 8; ++sy) {
        for (int sx = 0; sx < 8; ++sx) {
          const float u = x - 0.4375f + 0.125f * sx - cx, v = y - 0.4375f + 0.125f * sy - cy;
          in += u * u + v * v <= r * r;
        }
      }
      img(x, y) = static_cast<uint8_t>(std::lround(bg + (fg - bg) * in / 64.0));
    }
  }
  return img;
}

TEST(Contour, DiscGivesOneContourWithOutwardNormalsAndSubpixelCrossings) {
  const float cx = 60.3f, cy = 50.7f, r = 30.2f;
  const Image<uint8_t> img = Disc(128, 100, cx, cy, r, 240, 10);
  TraceOptions o;
  o.threshold = 125;
  std::vector<Contour> contours;
  TraceContours(img, ImageView<const uint8_t>(), o, contours);
  ASSERT_EQ(contours.size(), 1u);
  const Contour& c = contours[0];
  EXPECT_FALSE(c.hole);
  EXPECT_NEAR(c.centroid.x(), cx, 0.5);
  EXPECT_NEAR(c.centroid.y(), cy, 0.5);
  EXPECT_NEAR(c.bbox_height(), 2 * r, 2);
  int crossings = 0;
  double max_err = 0;
  for (int i = 0; i < c.size(); ++i) {
    const Eigen::Vector2f radial =
        (c.pixels[i].cast<float>() - Eigen::Vector2f(cx, cy)).normalized();
    EXPECT_GT(c.normals[i].dot(radial), 0.9f) << i;
    if (!c.crossing[i] || std::abs(c.normals[i].x()) < 0.5f) continue;
    ++crossings;
    const float dy = c.points[i].y() - cy;
    const float edge = cx + (c.points[i].x() > cx ? 1 : -1) * std::sqrt(r * r - dy * dy);
    max_err = std::max(max_err, static_cast<double>(std::abs(c.points[i].x() - edge)));
  }
  EXPECT_GT(crossings, 60);
  EXPECT_LT(max_err, 0.12);  // the threshold crossing of the anti-aliased edge
}

TEST(Contour, DarkRegionInsideMaskAndHoles) {
  // A bright square with a dark disc inside: traced inverted inside the square's hull mask the
  // disc is the only region; traced bright, the disc is a hole of the square.
  Image<uint8_t> img(120, 100, 10);
  for (int y = 10; y < 90; ++y) {
    for (int x = 10; x < 110; ++x) img(x, y) = 230;
  }
  const Image<uint8_t> disc = Disc(120, 100, 60, 50, 15, 1, 0);
  for (int y = 0; y < 100; ++y) {
    for (int x = 0; x < 120; ++x) {
      if (disc(x, y)) img(x, y) = 30;
    }
  }
  TraceOptions o;
  std::vector<Contour> bright;
  TraceContours(img, ImageView<const uint8_t>(), o, bright);
  ASSERT_EQ(bright.size(), 2u);
  EXPECT_NE(bright[0].hole, bright[1].hole);
  const Contour& outer = bright[0].hole ? bright[1] : bright[0];
  const Contour& hole = bright[0].hole ? bright[0] : bright[1];
  // The hole's outward normals (out of the bright region) point toward the disc centre.
  for (int i = 0; i < hole.size(); ++i) {
    EXPECT_LT(hole.normals[i].dot(hole.pixels[i].cast<float>() - Eigen::Vector2f(60, 50)), 0) << i;
  }
  Image<uint8_t> mask;
  ConvexHullMask(outer, img.width(), img.height(), 3, mask);
  EXPECT_EQ(mask(12, 50), 0);  // eroded rim
  EXPECT_EQ(mask(20, 50), 255);
  EXPECT_EQ(mask(5, 50), 0);
  o.invert = true;
  std::vector<Contour> dark;
  TraceContours(img, mask, o, dark);
  ASSERT_EQ(dark.size(), 1u);
  EXPECT_FALSE(dark[0].hole);
  EXPECT_NEAR(dark[0].centroid.x(), 60, 0.5);
  EXPECT_NEAR(dark[0].bbox_height(), 30, 2);
  for (int i = 0; i < dark[0].size(); ++i) {
    EXPECT_GT(dark[0].normals[i].dot(dark[0].pixels[i].cast<float>() - Eigen::Vector2f(60, 50)), 0);
  }
  const std::vector<Eigen::Vector2f> hull = ConvexHull(outer);
  EXPECT_GE(hull.size(), 4u);
}

TEST(Contour, RejectsBadInput) {
  std::vector<Contour> out;
  TraceOptions o;
  EXPECT_THROW(TraceContours(ImageView<const uint8_t>(), ImageView<const uint8_t>(), o, out),
               Error);
  Image<uint8_t> img(10, 10, 0), mask(5, 5, 0);
  EXPECT_THROW(TraceContours(img, mask, o, out), Error);
  o.threshold = 0;
  EXPECT_THROW(TraceContours(img, ImageView<const uint8_t>(), o, out), Error);
}

}  // namespace
}  // namespace ff::contour
