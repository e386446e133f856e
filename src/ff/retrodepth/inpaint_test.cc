// Contour inpainting: a plane's boundary depths give the plane inside (exactly, to the solver
// tolerance); pull-push alone is already close; bad input is refused.
#include "ff/retrodepth/inpaint.h"

#include <cmath>

#include <gtest/gtest.h>

#include "ff/contour/contour.h"
#include "ff/core/error.h"

namespace ff::retrodepth {
namespace {

Contour3D DiscSilhouette(float cx, float cy, float r) {
  Image<uint8_t> img(200, 160, 200);
  for (int y = 0; y < img.height(); ++y) {
    for (int x = 0; x < img.width(); ++x) {
      const float dx = x - cx, dy = (y - cy) * 1.4f;  // an ellipse
      if (dx * dx + dy * dy <= r * r) img(x, y) = 20;
    }
  }
  contour::TraceOptions o;
  o.invert = true;
  std::vector<contour::Contour> cs;
  contour::TraceContours(img, ImageView<const uint8_t>(), o, cs);
  EXPECT_EQ(cs.size(), 1u);
  Contour3D s;
  s.contour = cs.at(0);
  return s;
}

float Plane(int x, int y) { return 0.4f + 0.0005f * x - 0.0003f * y; }

TEST(Inpaint, PlaneIsReproducedExactly) {
  Contour3D s = DiscSilhouette(90, 80, 60);
  for (const Eigen::Vector2i& p : s.contour.pixels) s.depth_m.push_back(Plane(p.x(), p.y()));
  Image<float> depth;
  InpaintOptions o;
  o.tolerance_m = 1e-9f;
  const int sweeps = InpaintSilhouette(s, 200, 160, o, depth);
  EXPECT_LT(sweeps, o.max_iterations);
  int inside = 0;
  double max_err = 0;
  for (int y = 0; y < 160; ++y) {
    for (int x = 0; x < 200; ++x) {
      if (depth(x, y) == 0) continue;
      ++inside;
      max_err = std::max(max_err, static_cast<double>(std::abs(depth(x, y) - Plane(x, y))));
    }
  }
  EXPECT_GT(inside, 7000);
  EXPECT_LT(max_err, 1e-6);     // the output is float
  EXPECT_EQ(depth(5, 5), 0.f);  // outside stays 0
}

TEST(Inpaint, PullPushStartsCloseAndSorConverges) {
  Contour3D s = DiscSilhouette(100, 70, 50);
  for (const Eigen::Vector2i& p : s.contour.pixels) s.depth_m.push_back(Plane(p.x(), p.y()));
  Image<float> a, b;
  InpaintOptions o;
  o.max_iterations = 0;  // pull-push only
  InpaintSilhouette(s, 200, 160, o, a);
  EXPECT_NEAR(a(100, 70), Plane(100, 70), 0.01);
  InpaintOptions slow;
  slow.pull_push = false;
  slow.sor = 1.0f;
  InpaintOptions fast;
  EXPECT_LT(InpaintSilhouette(s, 200, 160, fast, b), InpaintSilhouette(s, 200, 160, slow, a));
  EXPECT_NEAR(a(100, 70), b(100, 70), 1e-4);
}

TEST(Inpaint, RejectsBadInput) {
  Contour3D s = DiscSilhouette(90, 80, 30);
  s.depth_m.assign(s.contour.size(), std::nanf(""));
  Image<float> depth;
  EXPECT_THROW(InpaintSilhouette(s, 200, 160, InpaintOptions{}, depth), Error);
  s.depth_m.resize(3);
  EXPECT_THROW(InpaintSilhouette(s, 200, 160, InpaintOptions{}, depth), Error);
  InpaintOptions o;
  o.sor = 2.5f;
  EXPECT_THROW(o.Check(), Error);
}

}  // namespace
}  // namespace ff::retrodepth
