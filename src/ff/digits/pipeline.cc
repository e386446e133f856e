#include "ff/digits/pipeline.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>

#include "ff/core/error.h"
#include "ff/sim/hand_sequence.h"

namespace ff::digits {

const std::vector<std::string>& GestureNames() {
  static const std::vector<std::string> names = {"open_palm",   "counting_two", "pointing",
                                                 "grasp_small", "grasp_large",  "pinching"};
  return names;
}

void GestureOptions::Check() const {
  FF_CHECK(std::isfinite(ik_weight) && ik_weight >= 0, "gestures: ik_weight must be >= 0, got ", ik_weight);
  FF_CHECK(std::isfinite(still_motion_rad) && still_motion_rad >= 0, "gestures: still_motion_rad must be >= 0, got ",
           still_motion_rad);
  FF_CHECK(pinch_closed_m >= 0 && pinch_open_m > pinch_closed_m,
           "gestures: need 0 <= pinch_closed_m < pinch_open_m");
}

void DigitsOptions::Check() const {
  segmentation.Check();
  laser.Check();
  fingertips.Check();
  ik.Check();
  gestures.Check();
  models.Check();
}

std::string ClassifyGesture(const sim::HandPose& pose) {
  static const std::vector<sim::HandPose> templates = [] {
    std::vector<sim::HandPose> t;
    for (const auto& n : GestureNames()) t.push_back(sim::NamedPosture(n));
    return t;
  }();
  double best = std::numeric_limits<double>::infinity();
  std::size_t arg = 0;
  for (std::size_t k = 0; k < templates.size(); ++k) {
    double d = 0;
    for (int f = 0; f < sim::kNumFingers; ++f)
      for (int a = 0; a < 4; ++a) {
        if (f != sim::kThumb && a == 1) continue;  // abduction carries no gesture here
        const double diff = pose.angles[f][a] - templates[k].angles[f][a];
        // PIP is what the laser measures best; DIP follows it; the thumb is the least certain.
        const double wgt = f == sim::kThumb ? 0.3 : (a == 2 ? 1.0 : (a == 0 ? 0.5 : 0.25));
        d += wgt * diff * diff;
      }
    if (d < best) {
      best = d;
      arg = k;
    }
  }
  return GestureNames()[arg];
}

namespace {
double FkFlexion(const DigitAngleEstimate& e, int digit) {
  if (!e.valid) return 0.0;  // no laser: FK reads it as extended
  return digit == sim::kThumb ? e.a : e.b;
}

// The IK pose's flexion angles in GestureFeatures' order (finger abduction carries no gesture)
// and ClassifyGesture's weights for them.
std::array<double, 16> FlexionAngles(const sim::HandPose& pose) {
  std::array<double, 16> v{};
  int i = 0;
  for (int f = 0; f < sim::kNumFingers; ++f)
    for (int a = 0; a < 4; ++a)
      if (f == sim::kThumb || a != 1) v[i++] = pose.angles[f][a];
  return v;
}
double AngleWeight(int i) {
  if (i < 4) return 0.3;                 // thumb
  const int a = (i - 4) % 3;             // fingers: MCP, PIP, DIP
  return a == 1 ? 1.0 : (a == 0 ? 0.5 : 0.25);
}
}  // namespace

GestureTemplates BuildGestureTemplates(const DigitsCalibration& calibration,
                                       const std::array<FingerModel, sim::kNumFingers>& models,
                                       const FingerModelOptions& options) {
  GestureTemplates t;
  for (const auto& name : GestureNames()) {
    const sim::HandPose pose = sim::NamedPosture(name);
    std::array<double, sim::kNumFingers> flex{};
    for (int f = 0; f < sim::kNumFingers; ++f) {
      Eigen::Vector3d p;
      const bool hit = ModelLaserPoint(calibration, f, pose.angles[f], options.laser_ray_step_rad, p);
      flex[f] = FkFlexion(SolveFk(models[f], hit ? &p : nullptr), f);
    }
    t.flexion.push_back(flex);
    t.angles.push_back(FlexionAngles(pose));
  }
  return t;
}

int ClassifyGestureOnPath(const std::array<DigitAngleEstimate, sim::kNumFingers>& fk, const sim::HandPose& ik_pose,
                          const GestureTemplates& templates, int previous, const GestureOptions& o,
                          const GestureFeatures* previous_point, GestureFeatures* point) {
  const std::size_t n = GestureNames().size();
  FF_CHECK(templates.flexion.size() == n && templates.angles.size() == n,
           "gestures: templates do not match GestureNames()");
  constexpr int kDims = std::tuple_size<GestureFeatures>::value;
  GestureFeatures x{}, w{};
  const std::array<double, 16> ik = FlexionAngles(ik_pose);
  for (int f = 0; f < sim::kNumFingers; ++f) {
    x[f] = FkFlexion(fk[f], f);
    w[f] = f == sim::kThumb ? 0.1 : 1.0;
  }
  for (int i = 0; i < 16; ++i) {
    x[5 + i] = ik[i];
    w[5 + i] = o.ik_weight * AngleWeight(i);
  }
  if (point != nullptr) *point = x;
  auto tmpl = [&](std::size_t k, int i) { return i < 5 ? templates.flexion[k][i] : templates.angles[k][i - 5]; };
  double best = std::numeric_limits<double>::infinity();
  int arg = 0;
  for (std::size_t k = 0; k < n; ++k) {
    double d = 0;
    for (int i = 0; i < kDims; ++i) d += w[i] * (x[i] - tmpl(k, i)) * (x[i] - tmpl(k, i));
    if (d < best) {
      best = d;
      arg = static_cast<int>(k);
    }
  }
  if (!o.transition_aware || previous < 0 || previous >= static_cast<int>(n)) return arg;
  if (previous_point != nullptr && o.still_motion_rad > 0) {
    double m2 = 0;
    for (int i = 0; i < kDims; ++i) m2 += w[i] * (x[i] - (*previous_point)[i]) * (x[i] - (*previous_point)[i]);
    if (m2 < o.still_motion_rad * o.still_motion_rad) return arg;  // held still: no transition
  }
  // On the way from the previous gesture A to B: the nearest point of the segment A-B.
  const std::size_t A = static_cast<std::size_t>(previous);
  best = 0;
  for (int i = 0; i < kDims; ++i) best += w[i] * (x[i] - tmpl(A, i)) * (x[i] - tmpl(A, i));
  arg = previous;
  for (std::size_t B = 0; B < n; ++B) {
    if (B == A) continue;
    double num = 0, den = 0;
    for (int i = 0; i < kDims; ++i) {
      const double ab = tmpl(B, i) - tmpl(A, i);
      num += w[i] * (x[i] - tmpl(A, i)) * ab;
      den += w[i] * ab * ab;
    }
    const double s = den > 0 ? std::clamp(num / den, 0.0, 1.0) : 0.0;
    double d = 0;
    for (int i = 0; i < kDims; ++i) {
      const double p = tmpl(A, i) + s * (tmpl(B, i) - tmpl(A, i));
      d += w[i] * (x[i] - p) * (x[i] - p);
    }
    if (d < best) {
      best = d;
      arg = s < 0.5 ? previous : static_cast<int>(B);
    }
  }
  return arg;
}

std::string ClassifyGestureFromFk(const std::array<DigitAngleEstimate, sim::kNumFingers>& fk,
                                  const GestureTemplates& templates) {
  FF_CHECK(templates.flexion.size() == GestureNames().size(), "gestures: templates do not match GestureNames()");
  double best = std::numeric_limits<double>::infinity();
  std::size_t arg = 0;
  for (std::size_t k = 0; k < templates.flexion.size(); ++k) {
    double d = 0;
    for (int f = 0; f < sim::kNumFingers; ++f) {
      const double diff = FkFlexion(fk[f], f) - templates.flexion[k][f];
      d += (f == sim::kThumb ? 0.1 : 1.0) * diff * diff;
    }
    if (d < best) {
      best = d;
      arg = k;
    }
  }
  return GestureNames()[arg];
}

double PinchAmount(const sim::HandJoints& joints, const GestureOptions& o) {
  const auto tips = joints.fingertips();
  const double d = (tips[sim::kThumb] - tips[sim::kIndex]).norm();
  return std::clamp((o.pinch_open_m - d) / (o.pinch_open_m - o.pinch_closed_m), 0.0, 1.0);
}

sim::HandPose PoseFromEstimates(const std::array<DigitAngleEstimate, kNumDigits>& e) {
  sim::HandPose pose;
  for (int f = 0; f < kNumDigits; ++f) {
    pose.angles[f] = DigitAngles(f, e[f].a, e[f].b, e[f].abd);
    if (e[f].dip_free && f != sim::kThumb) pose.angles[f][3] = e[f].dip;
  }
  sim::ClampToLimits(pose);
  return pose;
}

DigitsPipeline::DigitsPipeline(const DigitsCalibration& calibration, const DigitsOptions& options)
    : calibration_(calibration), options_(options) {
  options_.Check();
  calibration_.Check();
  pinhole_ = calibration_.intrinsics;
  pinhole_.distortion = Distortion();
  models_ = BuildFingerModels(calibration_, options_.models);
  const int f = options_.segmentation.factor;
  FF_CHECK(calibration_.intrinsics.width % f == 0 && calibration_.intrinsics.height % f == 0,
           "digits: image size ", calibration_.intrinsics.width, "x", calibration_.intrinsics.height,
           " not divisible by the segmentation factor ", f);
  prior_ = PredictSeams(models_, calibration_.intrinsics, f);
  gestures_ = BuildGestureTemplates(calibration_, models_, options_.models);
}

const DigitsResult& DigitsPipeline::Process(const sim::DigitsFrames& frames) {
  const Intrinsics& K = calibration_.intrinsics;
  FF_CHECK(frames.led.width() == K.width && frames.led.height() == K.height, "digits: frame size ",
           frames.led.width(), "x", frames.led.height(), " differs from the calibrated ", K.width, "x", K.height);
  DigitsResult& r = result_;
  // 1. Ambient subtraction, and the downsampled LED image for step 3 in the same pass.
  const int factor = options_.segmentation.factor;
  SubtractAmbientDownsample(frames.ambient, frames.laser, frames.led, factor, laser_, led_, led_small_);
  // 3. Finger separation on the downsampled LED image.
  r.valleys = FindValleys(led_small_, options_.segmentation, mask_);
  CarveSeams(led_small_, r.valleys, prior_, options_.segmentation, seam_scratch_, r.seams);
  // 4. Laser line sensing.
  DetectLaserPoints(laser_, r.seams, prior_, factor, K, calibration_.laser_plane, calibration_.laser_origin_cam,
                    &models_, options_.laser, laser_scratch_, r.laser);
  // 6. Fingertips from the LED image.
  DetectFingertips(led_small_, mask_, r.seams, prior_, &r.laser, factor, K, calibration_.led_k_dn_m2, options_.fingertips,
                   tip_scratch_, r.tips);
  r.tips_undistorted.clear();
  for (auto& c : digit_tips_) c.clear();
  std::array<bool, kNumDigits> has_bound{};
  std::array<Eigen::Vector3d, kNumDigits> bound;
  for (const Fingertip& t : r.tips) {
    const Eigen::Vector2d u = UndistortPixel(K, t.peak_px);
    r.tips_undistorted.emplace_back(u.x(), u.y(), t.depth_m);
    if (t.occluded) {
      // The finger vanishes behind another digit there: its end is hidden above (IK's
      // hidden_end), this is not its end.
      if (t.region_digit >= 0 && t.region_digit < kNumDigits) {
        has_bound[t.region_digit] = true;
        bound[t.region_digit] = Eigen::Vector3d(u.x(), u.y(), UndistortPixel(K, t.hidden_top_px).y());
      }
      continue;
    }
    // A region end is its region's digit's fingertip (marked by a negative LED depth: it is
    // checked one-sidedly, the silhouette is seen at grazing angles); a template peak may be
    // anyone's.
    for (int d = 0; d < kNumDigits; ++d)
      if (!t.region_end || t.region_digit == d)
        digit_tips_[d].emplace_back(u.x(), u.y(), t.region_end ? -t.depth_m : t.depth_m);
  }
  // 5 + 7. FK and IK per digit.
  for (int d = 0; d < kNumDigits; ++d) {
    const Eigen::Vector3d* las = r.laser[d].valid ? &r.laser[d].point_cam : nullptr;
    r.fk[d] = SolveFk(models_[d], las);
    const bool warm = options_.warm_start && have_previous_;
    const DigitAngleEstimate prev = r.ik[d];
    r.ik[d] = SolveIk(models_[d], pinhole_, las, digit_tips_[d], warm ? &prev : nullptr, options_.ik,
                      has_bound[d] ? &bound[d] : nullptr);
  }
  have_previous_ = true;
  // 8. Pose, skeleton, gestures.
  r.world_from_forearm = frames.imu_world_from_forearm;
  r.ik_pose = PoseFromEstimates(r.ik);
  r.fk_pose = PoseFromEstimates(r.fk);
  const Rigid3d world_from_hand(frames.imu_world_from_forearm, Eigen::Vector3d::Zero());
  r.joints = sim::ForwardKinematics(calibration_.shape, r.ik_pose);  // wrist frame
  r.ik_pose.world_from_hand = world_from_hand;
  r.fk_pose.world_from_hand = world_from_hand;
  GestureFeatures point;
  previous_gesture_ = ClassifyGestureOnPath(r.fk, r.ik_pose, gestures_, previous_gesture_, options_.gestures,
                                            have_gesture_point_ ? &gesture_point_ : nullptr, &point);
  gesture_point_ = point;
  have_gesture_point_ = true;
  r.gesture = GestureNames()[static_cast<std::size_t>(previous_gesture_)];
  r.ik_pose.posture = r.gesture;
  r.pinch = PinchAmount(r.joints, options_.gestures);
  return r;
}

}  // namespace ff::digits
