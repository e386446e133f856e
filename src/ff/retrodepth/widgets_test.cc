// Widget planes and poses from 3D contours, fingertip candidates on a finger-shaped contour,
// touch / hover / pressure with hysteresis.
#include "ff/retrodepth/widgets.h"

#include <cmath>

#include <gtest/gtest.h>
#include <Eigen/LU>

#include "ff/core/error.h"

namespace ff::retrodepth {
namespace {

// A closed polygon walked pixel by pixel, with outward normals (counter-clockwise in a y-down
// image = the region on the left of the direction of travel... computed from the centroid).
Contour3D Polygon(const std::vector<Eigen::Vector2f>& corners, float step = 1.f) {
  Contour3D c;
  for (size_t k = 0; k < corners.size(); ++k) {
    const Eigen::Vector2f a = corners[k], b = corners[(k + 1) % corners.size()];
    const int n = std::max(1, static_cast<int>(std::ceil((b - a).norm() / step)));
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector2f p = a + (b - a) * (static_cast<float>(i) / n);
      c.contour.pixels.emplace_back(static_cast<int>(std::lround(p.x())),
                                    static_cast<int>(std::lround(p.y())));
      c.contour.points.push_back(p);
      c.contour.crossing.push_back(1);
    }
  }
  const int n = c.contour.size();
  Eigen::Vector2f centroid(0, 0);
  for (const auto& p : c.contour.points) centroid += p;
  centroid /= static_cast<float>(n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2f t = c.contour.points[(i + 3) % n] - c.contour.points[(i - 3 + n) % n];
    Eigen::Vector2f normal(t.y(), -t.x());
    normal.normalize();
    if (normal.dot(c.contour.points[i] - centroid) < 0) normal = -normal;
    c.contour.normals.push_back(normal);
  }
  c.contour.centroid = centroid;
  c.matched = n;
  return c;
}

TEST(Widgets, PlaneAndPoseOfATiltedRectangle) {
  Contour3D w = Polygon({{100, 100}, {300, 100}, {300, 180}, {100, 180}});
  // Lift the points onto a plane tilted 10 degrees about x, 50 cm away, with 0.3 mm noise.
  const Eigen::Vector3f n = Eigen::Vector3f(0, std::sin(0.1745f), -std::cos(0.1745f)).normalized();
  const Eigen::Vector3f p0(0.02f, 0.01f, 0.5f);
  for (int i = 0; i < w.contour.size(); ++i) {
    const Eigen::Vector2f q = w.contour.points[i];
    const float x = (q.x() - 200) * 0.001f, y = (q.y() - 140) * 0.001f;
    // Solve n . (p - p0) = 0 for z.
    Eigen::Vector3f p(p0.x() + x, p0.y() + y, 0);
    p.z() = p0.z() - (n.x() * (p.x() - p0.x()) + n.y() * (p.y() - p0.y())) / n.z();
    p.z() += 0.0003f * ((i * 7919 % 13) - 6) / 6.f;
    w.points.push_back(p);
  }
  const WidgetPlane plane = FitWidgetPlane(w);
  ASSERT_TRUE(plane.valid);
  EXPECT_GT(plane.normal.dot(n), std::cos(0.5f * static_cast<float>(M_PI) / 180));
  EXPECT_LT(plane.normal.z(), 0);
  EXPECT_NEAR(plane.Distance(p0), 0, 3e-4);
  EXPECT_NEAR(plane.Distance(p0 + 0.01f * n), 0.01f, 3e-4);
  EXPECT_LT(plane.rms_m, 4e-4);
  const Eigen::Matrix4f T = WidgetPose(w, plane);
  EXPECT_GT(std::abs(T(0, 0)), 0.99f);  // x along the long side (image x)
  const Eigen::Matrix3f R = T.block<3, 3>(0, 0);
  EXPECT_NEAR(R.determinant(), 1.f, 1e-4f);
  // Too few points: no plane.
  Contour3D few = Polygon({{0, 0}, {3, 0}, {3, 3}});
  few.points.assign(few.contour.size(), Eigen::Vector3f::Constant(std::nanf("")));
  EXPECT_FALSE(FitWidgetPlane(few).valid);
}

// A widget border on the plane z = 0.8 + 0.05 x (rectified frame, m): a rectangle of measured
// points (raw depth = depth) with 0.5 mm noise, where `hidden` of every 10 points are replaced by
// an arm 8 cm above the sheet; gap points (no raw depth) sit 2 cm off the plane.
Contour3D Border(int frame, int hidden, double shift_m = 0) {
  Contour3D c;
  for (int i = 0; i < 400; ++i) {
    const double t = i / 400.0;
    const double x = -0.2 + 0.4 * (i < 200 ? t * 2 : 2 - t * 2);
    const double y = i < 200 ? -0.15 : 0.15;
    double z = 0.8 + 0.05 * x + shift_m + 0.0005 * (((i * 7919 + frame * 104729) % 13) - 6) / 6.0;
    float raw = static_cast<float>(z);
    if (i % 10 < hidden) {  // the arm, nearer (not flat)
      z -= 0.08 + 0.03 * std::sin(0.37 * i);
      raw = static_cast<float>(z);
    }
    if (i % 50 == 7) raw = std::nanf(""), z += 0.02;               // a gap filled wrongly
    c.points.emplace_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
    c.depth_m.push_back(static_cast<float>(z));
    c.raw_depth_m.push_back(raw);
  }
  c.matched = 400;
  return c;
}

TEST(Widgets, SurfaceModelKeepsTheBorderPlaneAndRefitsWhenTheWidgetMoves) {
  const Eigen::Vector3f n = Eigen::Vector3f(0.05f, 0, -1).normalized();
  const Eigen::Vector3f on_plane(0, 0, 0.8f);
  SurfaceModelOptions o;
  o.fit_frames = 4;
  o.measured_only = true;  // the gap points (2 cm off) are left out
  SurfaceModel model(o);
  for (int f = 0; f < 3; ++f) {
    EXPECT_TRUE(model.Update(Border(f, 0)));
    EXPECT_FALSE(model.valid());
  }
  EXPECT_TRUE(model.Update(Border(3, 0)));
  ASSERT_TRUE(model.valid());
  EXPECT_GT(model.plane().normal.dot(n), std::cos(0.2f * static_cast<float>(M_PI) / 180));
  EXPECT_NEAR(model.plane().Distance(on_plane), 0, 2e-4);
  // An arm over 40 % of the border: the model keeps its plane and learns only from the rest.
  for (int f = 4; f < 10; ++f) EXPECT_TRUE(model.Update(Border(f, 4)));
  EXPECT_NEAR(model.plane().Distance(on_plane), 0, 2e-4);
  EXPECT_NEAR(model.last_inlier_fraction(), 0.6f, 0.02f);
  // An arm over 70 %: few points on the model, but no other plane holds more: not a move.
  for (int f = 10; f < 15; ++f) model.Update(Border(f, 7));
  EXPECT_LT(model.last_inlier_fraction(), 0.5f);
  EXPECT_TRUE(model.valid());
  EXPECT_NEAR(model.plane().Distance(on_plane), 0, 2e-4);
  EXPECT_EQ(model.refits(), 0);
  // The widget moves 1 cm toward the cameras: after moved_frames frames the model starts again.
  for (int f = 10; f < 10 + o.moved_frames - 1; ++f) EXPECT_FALSE(model.Update(Border(f, 0, -0.01)));
  EXPECT_TRUE(model.Update(Border(20, 0, -0.01)));
  EXPECT_EQ(model.refits(), 1);
  EXPECT_FALSE(model.valid());
  for (int f = 21; f < 24; ++f) model.Update(Border(f, 0, -0.01));
  ASSERT_TRUE(model.valid());
  EXPECT_NEAR(model.plane().Distance(on_plane), -0.01f, 2e-4);  // behind the moved sheet
  // Too few measured points: not taken; bad options are refused.
  Contour3D none = Border(0, 0);
  none.raw_depth_m.assign(none.raw_depth_m.size(), std::nanf(""));
  EXPECT_FALSE(model.Update(none));
  o.min_inliers = 1.5f;
  EXPECT_THROW(SurfaceModel bad(o), Error);
}

TEST(Widgets, FingertipAtTheTipOfAFingerShape) {
  // A palm (square) with one finger pointing up (-y): the finger tip is the sharp convex peak;
  // the palm's corners are 90 degrees and the finger's base is concave.
  Contour3D hand = Polygon({{100, 300},
                            {100, 200},
                            {140, 200},
                            {150, 100},
                            {160, 100},
                            {170, 200},
                            {200, 200},
                            {200, 300}});
  FingertipOptions o;
  const std::vector<int> tips = FingertipCandidates(hand, o);
  ASSERT_EQ(tips.size(), 1u);
  const Eigen::Vector2f tip = hand.contour.points[tips[0]];
  EXPECT_NEAR(tip.x(), 155, 8);
  EXPECT_NEAR(tip.y(), 100, 6);
  o.k = 0;
  EXPECT_THROW(FingertipCandidates(hand, o), Error);
}

TEST(Widgets, FingertipDepthFromTheRimOfTheFingersEnd) {
  // A finger pointing up the image, pitched down (its sides rise toward the camera away from the
  // tip), 1 m from the camera: the contour runs up its right side, around the round end (radius
  // 8 mm) and down its left side. The rim of the end lies at the end's centre depth z_tip; the
  // sides get 2 mm nearer per mm back. The pipeline's depths (depth_m / points) are smoothed:
  // 5 mm too near everywhere at the end; the points' own depths (raw_depth_m) are exact, with
  // gaps where the contour runs along the scanline.
  const float z_tip = 1.0f, r = 0.008f, step = 0.0015f;
  Contour3D finger;
  std::vector<Eigen::Vector2f> xy;  // metric position at the tip's depth
  for (int k = 30; k > 0; --k) xy.emplace_back(r, k * step);  // right side (y down the image)
  const int cap = 17;
  for (int k = 0; k < cap; ++k) {
    const float a = static_cast<float>(M_PI) * (k + 0.5f) / cap;  // the apex at k = 8
    xy.emplace_back(r * std::cos(a), -r * std::sin(a));
  }
  for (int k = 1; k <= 30; ++k) xy.emplace_back(-r, k * step);  // left side
  const int n = static_cast<int>(xy.size()), apex = 30 + cap / 2;
  for (int i = 0; i < n; ++i) {
    const float back = std::max(0.f, xy[i].y());                  // along the finger, m
    const float raw = z_tip - 2 * back;                           // the point's own depth
    const float smooth = raw - 0.005f;                            // the pipeline's
    const Eigen::Vector3f ray(xy[i].x() / z_tip, xy[i].y() / z_tip, 1.f);  // through the pixel
    finger.points.push_back(ray * smooth);
    finger.depth_m.push_back(smooth);
    finger.raw_depth_m.push_back(std::abs(i - apex) <= 2 ? NAN : raw);  // rule 1 at the apex
  }
  FingertipRefineOptions o;
  Eigen::Vector3f tip(0, 0, 0);
  ASSERT_TRUE(RefineFingertip(finger, apex, o, tip));
  EXPECT_NEAR(tip.z(), z_tip, 1e-4f);  // the rim's depth, not the smoothed one
  // On the same camera ray.
  EXPECT_LT((tip.normalized() - finger.points[apex].normalized()).norm(), 1e-6f);
  // The median of the rim within the radius; a larger radius takes in the rising sides.
  o.radius_m = 0.03f;
  ASSERT_TRUE(RefineFingertip(finger, apex, o, tip));
  EXPECT_LT(tip.z(), z_tip - 0.003f);
  // No own depth near the tip, a tip without a 3D point, bad indices: false, unchanged.
  o = FingertipRefineOptions{};
  Contour3D gaps = finger;
  for (int k = -10; k <= 10; ++k) gaps.raw_depth_m[apex + k] = NAN;
  Eigen::Vector3f unchanged(1, 2, 3);
  EXPECT_FALSE(RefineFingertip(gaps, apex, o, unchanged));
  gaps = finger;
  gaps.points[apex].setConstant(NAN);
  EXPECT_FALSE(RefineFingertip(gaps, apex, o, unchanged));
  EXPECT_FALSE(RefineFingertip(finger, -1, o, unchanged));
  EXPECT_FALSE(RefineFingertip(finger, n, o, unchanged));
  gaps = finger;
  gaps.raw_depth_m.clear();  // no own depths at all
  EXPECT_FALSE(RefineFingertip(gaps, apex, o, unchanged));
  EXPECT_EQ(unchanged, Eigen::Vector3f(1, 2, 3));
  o.radius_m = 0;
  EXPECT_THROW(o.Check(), Error);
}

TEST(Widgets, TouchHoverPressureWithHysteresis) {
  TouchOptions o;
  TouchDetector detector(o);
  WidgetPlane plane;
  plane.valid = true;
  plane.centroid = Eigen::Vector3f(0, 0, 0.55f);
  plane.normal = Eigen::Vector3f(0, 0, -1);
  std::vector<WidgetPlane> planes = {plane};
  std::vector<input::TouchPoint> hovers;
  auto frame = [&](float height, double t) {
    FingertipOverWidget f{Eigen::Vector3f(0.01f, 0.02f, 0.55f - o.contact_offset_m - height),
                          Eigen::Vector2f(10, 20), 0};
    return detector.Update({f}, planes, t, hovers);
  };
  auto events = frame(0.05f, 0);  // hovering 5 cm above
  EXPECT_TRUE(events.empty());
  ASSERT_EQ(hovers.size(), 1u);
  EXPECT_NEAR(hovers[0].height_m, 0.05f, 1e-5f);
  events = frame(0.003f, 1);  // below down_m: touch starts
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].state, input::TouchState::kDown);
  EXPECT_NEAR(events[0].position.z(), 0.55f, 1e-5f);
  const int id = events[0].id;
  events = frame(0.006f, 2);  // between down_m and up_m: still touching (hysteresis)
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].state, input::TouchState::kMove);
  EXPECT_EQ(events[0].id, id);
  events = frame(-0.004f, 3);  // pressing 4 mm into the pad
  ASSERT_EQ(events.size(), 1u);
  EXPECT_NEAR(events[0].pressure, 0.004f, 1e-5f);
  events = frame(0.010f, 4);  // above up_m: released
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].state, input::TouchState::kUp);
  events = frame(0.006f, 5);  // 6 mm without a touch before it: not a touch
  EXPECT_TRUE(events.empty());
  o.down_m = 0.01f;
  o.up_m = 0.005f;
  EXPECT_THROW(TouchDetector{o}, Error);
}

}  // namespace
}  // namespace ff::retrodepth
