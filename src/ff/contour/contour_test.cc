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

// A test image: bright widgets (a tilted rectangle, a disc, a thin strip) with dark blobs on
// them, one of them a hole reaching the rectangle's border.
Image<uint8_t> Widgets() {
  Image<uint8_t> img(200, 150, 12);
  const Image<uint8_t> disc = Disc(200, 150, 150, 100, 30, 230, 12);
  for (int y = 0; y < 150; ++y) {
    for (int x = 0; x < 200; ++x) {
      const float u = 0.96f * (x - 60) + 0.28f * (y - 60), v = -0.28f * (x - 60) + 0.96f * (y - 60);
      if (std::abs(u) < 45 && std::abs(v) < 30) img(x, y) = 220;
      img(x, y) = std::max(img(x, y), disc(x, y));
      if (y >= 135 && y < 141 && x >= 20 && x < 190) img(x, y) = 200;  // the strip
      const float d1 = std::hypot(x - 55.f, y - 62.f), d2 = std::hypot(x - 150.f, y - 100.f);
      if (d1 < 12 || (x > 70 && x < 110 && y > 75 && y < 82) || d2 < 8) img(x, y) = 40;
    }
  }
  return img;
}

TEST(Contour, SpanMaskIsTheConvexHullMask) {
  const Image<uint8_t> img = Widgets();
  TraceOptions o;
  o.outer_only = true;
  std::vector<Contour> bright;
  TraceContours(img, ImageView<const uint8_t>(), o, bright);
  ASSERT_EQ(bright.size(), 3u);
  for (const Contour& c : bright) EXPECT_FALSE(c.hole);
  SpanMask spans;
  for (int erode : {0, 1, 3, 6}) {
    Image<uint8_t> expected(img.width(), img.height(), 0), got;
    spans.Reset(img.width(), img.height());
    for (const Contour& c : bright) {
      ConvexHullMask(c, img.width(), img.height(), erode, expected, true);
      spans.AddConvexHull(c, erode);
    }
    spans.Finish();
    ASSERT_TRUE(spans.finished());
    spans.Render(got);
    int inside = 0, differ = 0;
    for (int y = 0; y < img.height(); ++y) {
      for (int x = 0; x < img.width(); ++x) {
        inside += expected(x, y) != 0;
        differ += expected(x, y) != got(x, y);
      }
    }
    EXPECT_GT(inside, 5000) << erode;
    EXPECT_EQ(differ, 0) << erode;
    // Spans are sorted, disjoint and not touching within a row.
    for (size_t i = 1; i < spans.spans().size(); ++i) {
      const SpanMask::Span &a = spans.spans()[i - 1], &b = spans.spans()[i];
      EXPECT_TRUE(a.y < b.y || (a.y == b.y && a.x1 + 1 < b.x0)) << i;
    }
  }
  // The strip (6 rows) eroded by 3 px on each side is empty.
  spans.Reset(img.width(), img.height());
  for (const Contour& c : bright) {
    if (c.bbox_height() < 10) spans.AddConvexHull(c, 3);
  }
  spans.Finish();
  EXPECT_TRUE(spans.empty());
}

TEST(Contour, TracerWithSpansEqualsTraceWithMaskImage) {
  const Image<uint8_t> img = Widgets();
  TraceOptions bright_options;
  std::vector<Contour> all, bright;
  TraceContours(img, ImageView<const uint8_t>(), bright_options, all);
  bright_options.outer_only = true;
  ContourTracer tracer;
  tracer.Trace(img, ImageView<const uint8_t>(), bright_options, bright);
  int holes = 0;
  for (const Contour& c : all) holes += c.hole;
  EXPECT_GE(holes, 2);
  EXPECT_EQ(bright.size() + holes, all.size());
  SpanMask spans;
  spans.Reset(img.width(), img.height());
  for (const Contour& c : bright) spans.AddConvexHull(c, 3);
  spans.Finish();
  Image<uint8_t> mask;
  spans.Render(mask);
  TraceOptions dark_options;
  dark_options.invert = true;
  dark_options.min_points = 12;
  std::vector<Contour> expected, got;
  TraceContours(img, mask, dark_options, expected);
  ASSERT_GE(expected.size(), 3u);
  // Twice with the same tracer and output (the second reuses the buffers), and after tracing
  // something else into them.
  for (int round = 0; round < 3; ++round) {
    if (round == 2) tracer.Trace(img, ImageView<const uint8_t>(), bright_options, got);
    tracer.Trace(img, spans, dark_options, got);
    ASSERT_EQ(got.size(), expected.size()) << round;
    for (size_t c = 0; c < got.size(); ++c) {
      EXPECT_EQ(got[c].pixels, expected[c].pixels) << c;
      EXPECT_EQ(got[c].points, expected[c].points) << c;
      EXPECT_EQ(got[c].normals, expected[c].normals) << c;
      EXPECT_EQ(got[c].crossing, expected[c].crossing) << c;
      EXPECT_EQ(got[c].centroid, expected[c].centroid) << c;
      EXPECT_EQ(got[c].hole, expected[c].hole) << c;
      EXPECT_EQ(got[c].bbox_height(), expected[c].bbox_height()) << c;
    }
  }
  // An empty span mask traces nothing; an unfinished one or one of another size is refused.
  spans.Reset(img.width(), img.height());
  spans.Finish();
  tracer.Trace(img, spans, dark_options, got);
  EXPECT_TRUE(got.empty());
  spans.AddConvexHull(bright[0], 3);  // not finished again
  EXPECT_FALSE(spans.finished());
  EXPECT_THROW(tracer.Trace(img, spans, dark_options, got), Error);
  spans.Reset(10, 10);
  spans.Finish();
  EXPECT_THROW(tracer.Trace(img, spans, dark_options, got), Error);
  EXPECT_THROW(spans.AddConvexHull(bright[0], 65), Error);
}

// One row of a blurred step edge at `edge` (x < edge: `region`, beyond: `outside`), each pixel
// the mean of 16 samples of a Gaussian-blurred (sigma 0.7 px) step, rounded to grey levels.
Image<uint8_t> BlurredStepRow(int w, double edge, int region, int outside) {
  Image<uint8_t> img(w, 1);
  for (int x = 0; x < w; ++x) {
    double v = 0;
    for (int s = 0; s < 16; ++s) {
      const double u = x - 0.5 + (s + 0.5) / 16.0;
      v += 0.5 * std::erfc((u - edge) / (0.7 * std::sqrt(2.0)));  // 1 inside, 0 outside
    }
    img(x, 0) = static_cast<uint8_t>(std::lround(outside + (region - outside) * v / 16.0));
  }
  return img;
}

TEST(Contour, EdgeByAreaDoesNotDependOnTheBrightness) {
  // The same edge at 10.3 px seen at two brightnesses (two cameras seeing a retro-reflective
  // sheet at different entrance angles): the threshold crossing moves, the area edge does not.
  for (const double edge : {10.3, 10.75}) {
    float area[2], thresholded[2];
    const int bright[2] = {142, 200};
    for (int k = 0; k < 2; ++k) {
      const Image<uint8_t> img = BlurredStepRow(24, edge, bright[k], 6);
      int x = 0;  // the last region pixel (>= 100)
      while (x + 1 < 24 && img(x + 1, 0) >= 100) ++x;
      area[k] = EdgeByArea(img, x, 0, +1, false);
      const float g0 = img(x, 0), g1 = img(x + 1, 0);
      thresholded[k] = x + (g0 - 99.5f) / (g0 - g1);
      EXPECT_NEAR(area[k], edge, 0.03) << bright[k];
    }
    EXPECT_LT(std::abs(area[0] - area[1]), 0.03f);
    EXPECT_GT(std::abs(thresholded[0] - thresholded[1]), 0.1f);  // what the threshold does
    // The dark side as the region (a finger over the sheet), its outside neighbour at -x.
    const Image<uint8_t> img = BlurredStepRow(24, edge, 180, 8);
    int x = 0;  // the first dark pixel (< 100)
    while (x < 23 && img(x, 0) >= 100) ++x;
    EXPECT_NEAR(EdgeByArea(img, x, 0, -1, true), edge, 0.03);
  }
  // No contrast, or the neighbour outside the image: NaN (the caller keeps its crossing).
  const Image<uint8_t> flat(8, 1, 120);
  EXPECT_TRUE(std::isnan(EdgeByArea(flat, 3, 0, +1, false)));
  EXPECT_TRUE(std::isnan(EdgeByArea(flat, 7, 0, +1, false)));
  // Traced with area_subpixel, a sharp disc's crossings lie on its circle as before.
  const float cx = 60.3f, cy = 50.7f, r = 30.2f;
  TraceOptions o;
  o.threshold = 125;
  o.area_subpixel = true;
  std::vector<Contour> contours;
  TraceContours(Disc(128, 100, cx, cy, r, 240, 10), ImageView<const uint8_t>(), o, contours);
  ASSERT_EQ(contours.size(), 1u);
  int checked = 0;
  for (int i = 0; i < contours[0].size(); ++i) {
    const Eigen::Vector2f p = contours[0].points[i];
    if (!contours[0].crossing[i] || std::abs(p.y() - cy) > 0.7f * r) continue;
    const float dx = std::sqrt(r * r - (p.y() - cy) * (p.y() - cy));
    EXPECT_NEAR(std::abs(p.x() - cx), dx, 0.1f) << p.transpose();
    ++checked;
  }
  EXPECT_GT(checked, 40);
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
