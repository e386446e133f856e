// Widgets and what touches them (thesis 3.2.5, 3.5): a plane per widget fitted to its 3D
// contour, the widget's 6-DoF pose, fingertip candidates on foreground contours (points of high
// curvature, the heuristic of 3.4 that the contour forest complements), and touch / hover /
// pressure from the fingertip's distance to the widget plane with hysteresis.
//
// All points are in the rectified left camera frame (x right, y down, z forward), metres.
// A fingertip's silhouette tip lies about one fingertip radius above the surface it touches, so
// heights are measured from `contact_offset_m` above the plane; pressure is how far the
// fingertip sinks below that rest contact level (the malleable pad dents, 3.2.5).
#pragma once

#include <vector>

#include <Eigen/Core>

#include "ff/input/events.h"
#include "ff/input/touch_tracker.h"
#include "ff/retrodepth/pipeline.h"

namespace ff::retrodepth {

struct WidgetPlane {
  Eigen::Vector3f centroid = Eigen::Vector3f::Zero();
  Eigen::Vector3f normal = -Eigen::Vector3f::UnitZ();  // unit, toward the cameras (z < 0)
  float rms_m = 0;  // rms distance of the contour points from the plane
  int points = 0;   // points used
  bool valid = false;
  /// Signed distance of p from the plane, positive on the cameras' side.
  float Distance(const Eigen::Vector3f& p) const { return normal.dot(p - centroid); }
};

/// Least-squares plane through the widget contour's valid 3D points (needs min_points).
WidgetPlane FitWidgetPlane(const Contour3D& widget, int min_points = 20);

/// Plane through the finite `points`, robust to outliers (a widget's outer contour also runs along
/// the silhouette of an arm that crosses its border): RANSAC over point triples with a 3 mm band,
/// then least squares over the largest consensus set. Invalid when fewer than 20 points.
WidgetPlane FitSurfacePlane(const std::vector<Eigen::Vector3f>& points);

/// The 3D points of `widget` whose depth the stereo measured (Contour3D::raw_depth_m finite: the
/// matched scanline crossings that survived the outlier rules), at that depth: the gaps that
/// post-processing filled by interpolation along the contour, and the smoothing, left out.
/// Appends to `out`.
void MeasuredPoints(const Contour3D& widget, std::vector<Eigen::Vector3f>& out);

struct SurfaceModelOptions {
  int fit_frames = 8;       // frames of the widget accumulated before the model is used
  float band_m = 0.003f;    // a measured border point this close to the model is unoccluded
  // The widget has moved when fewer than this fraction of a frame's points lie on the model and
  // fewer than this fraction of the number on the frame's own RANSAC plane (an arm hiding the
  // border lowers the first, not the second).
  float min_inliers = 0.5f;
  int moved_frames = 3;      // frames in a row below min_inliers before the model is refitted
  int min_points = 40;       // points a frame needs to count
  // Only the points whose depth the stereo measured (MeasuredPoints) instead of all of the
  // contour's lifted points. Off: on the touch task the border's filled gaps (top and bottom
  // edges, straight lines between measured corners) constrain the plane too (docs/retrodepth.md).
  bool measured_only = false;
  void Check() const;
};

/// A widget's surface kept over frames (the touch surface), instead of a plane per frame fitted
/// to whatever part of the border the hand leaves visible: the least-squares plane of the
/// border points (finite contour points, or MeasuredPoints) of `fit_frames` frames, then updated from each frame's
/// unoccluded points only (those within `band_m` of the model; an arm crossing the border lies
/// above it), a running mean over the last ~fit_frames frames. When the frame's points agree
/// with another plane instead (see min_inliers) for `moved_frames` frames in a row, the widget
/// has moved: the model starts again from that frame (a RANSAC plane, FitSurfacePlane), and is
/// valid again after `fit_frames` frames.
class SurfaceModel {
 public:
  explicit SurfaceModel(const SurfaceModelOptions& options = {});
  /// Feeds one frame's contour of the widget (rectified left camera frame). Returns true when
  /// the frame's points were taken into the model.
  bool Update(const Contour3D& widget);
  void Reset();
  /// The model's plane; valid once `fit_frames` frames went into it.
  const WidgetPlane& plane() const { return plane_; }
  bool valid() const { return plane_.valid && frames_ >= options_.fit_frames; }
  int frames() const { return frames_; }   // frames in the model since the last (re)fit
  int refits() const { return refits_; }   // times the model started again after a move
  float last_inlier_fraction() const { return last_inliers_; }

 private:
  void Refit();
  SurfaceModelOptions options_;
  std::vector<Eigen::Vector3f> points_;  // this frame's measured points (buffer)
  double weight_ = 0;
  Eigen::Vector3d sum_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d sum_sq_ = Eigen::Matrix3d::Zero();
  WidgetPlane plane_;
  int frames_ = 0, refits_ = 0, outlier_frames_ = 0;
  float last_inliers_ = 0;
};

/// rect_from_widget: origin at the contour centroid, z = -normal (into the table), x along the
/// contour's principal axis in the plane (sign: toward +x of the image), y = z cross x.
Eigen::Matrix4f WidgetPose(const Contour3D& widget, const WidgetPlane& plane);

struct FingertipOptions {
  int k = 18;                // k-curvature: neighbours k points before and after
  float max_angle_deg = 65;  // the angle at a tip between the two neighbours, at most
  int min_separation = 30;   // between two tips along the contour, points
  void Check() const;
};

/// Indices of fingertip candidates on a foreground contour: local minima of the k-curvature
/// angle below max_angle_deg where the contour is convex (the neighbours' midpoint lies inside).
std::vector<int> FingertipCandidates(const Contour3D& hand, const FingertipOptions& options);

/// Where the fingertip's 3D position comes from (RefineFingertip).
struct FingertipRefineOptions {
  // Contour points within this distance of the tip (across the view, at the tip's depth) lie on
  // the rim of the finger's rounded end, m.
  float radius_m = 0.006f;
  int max_points = 60;  // searched on each side of the tip along the contour, at most
  int min_points = 2;   // of them with their own depth (raw_depth_m), at least
  void Check() const;
};

/// The 3D position of the fingertip at contour index `tip` from the depths of the finger's
/// rounded end. Seen from above, a finger's end is (nearly) a sphere whose silhouette rim lies at
/// the height of its centre: the contour points within `radius_m` of the tip all lie at that
/// depth. The pipeline's depth at the tip itself is filled in (where the contour runs along the
/// scanline, 3.3.4 rule 1 invalidates it) and its sliding mean along the contour mixes in the
/// finger's sides further back, which rise with the finger's pitch; the tip takes instead the
/// median of the rim points' own depths (Contour3D::raw_depth_m, before smoothing) and keeps its
/// 2D position (it moves along its camera ray). Returns false (out unchanged) when the tip has no
/// 3D point or fewer than min_points rim points have their own depth.
bool RefineFingertip(const Contour3D& hand, int tip, const FingertipRefineOptions& options,
                     Eigen::Vector3f& out);

struct TouchOptions {
  float contact_offset_m =
      0.009f;                 // silhouette tip above the surface at contact (a fingertip radius)
  float down_m = 0.004f;      // height below which a touch starts
  float up_m = 0.008f;        // height above which it ends (hysteresis)
  float hover_max_m = 0.15f;  // fingertips up to this height hover
  float hysteresis_match_m = 0.03f;  // a candidate continues a touch within this distance
  input::TouchTrackerOptions tracker{0.04f, 1, 1, 0.0f};
  void Check() const;
};

/// A fingertip over a widget.
struct FingertipOverWidget {
  Eigen::Vector3f position;  // fingertip (silhouette tip), rectified left camera frame
  Eigen::Vector2f pixel;
  int widget = -1;  // index into the frame's widgets
};

class TouchDetector {
 public:
  explicit TouchDetector(const TouchOptions& options = {});
  /// One frame: fingertips with the widget each lies over, and the widget planes. Returns the
  /// touch events (ids from input::TouchTracker); `hovers` receives the hovering fingertips
  /// (height_m set, state kMove, id 0).
  const std::vector<input::TouchPoint>& Update(const std::vector<FingertipOverWidget>& tips,
                                               const std::vector<WidgetPlane>& planes,
                                               double timestamp,
                                               std::vector<input::TouchPoint>& hovers);

 private:
  TouchOptions options_;
  input::TouchTracker tracker_;
  std::vector<Eigen::Vector3f> touching_;  // positions touching in the previous frame
};

}  // namespace ff::retrodepth
