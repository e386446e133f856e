// SimSource: the simulator as a FrameSource (`sim:SCENE[?k=v&...]`), so every pipeline runs on
// rendered frames with exact ground truth exactly as it runs on a dataset.
//
// URI keys (all optional; unknown keys or bad values throw ff::Error naming the key):
//   frames=N        number of frames (default 150; with path=FILE: the trajectory's length)
//   fps=F           frame rate, Hz (30); frame i has timestamp i / fps
//   path=P          orbit | handheld | static | FILE (a TUM trajectory, world_from_cam)
//   noise=M         kinect | none (kinect: KinectNoiseOptions defaults; none: exact depth)
//   seed=S          random seed of noise, hand-held path and hand generator (1)
//   width=W height=H fx= fy= cx= cy=   depth camera (640x480, 525, 525, 319.5, 239.5;
//                   a changed width/height scales the default focal length and centre)
//   color=0|1       render the registered colour image (1)
//   poses=FILE      hand pose sequence JSON (hand_sequence.h) rendered into the scene
//   hand=none|generate|left|right   generate: a seeded random posture sequence (right hand);
//                   left/right: generate with that side
//   radius=R height_m=Z  orbit/handheld distance from the target and eye height, metres
// SCENE is a built-in scene (room, desk) or a JSON scene file. Defaults per scene: the camera
// orbits the desk (room: 1.5 m away, eye at 1.45 m; desk: 0.85 m away, eye at 1.3 m).
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "ff/core/intrinsics.h"
#include "ff/sensor/frame_source.h"
#include "ff/sim/camera_path.h"
#include "ff/sim/depth_camera.h"
#include "ff/sim/hand.h"
#include "ff/sim/hand_sequence.h"
#include "ff/sim/kinect_noise.h"
#include "ff/sim/raycast.h"
#include "ff/sim/scene.h"

namespace ff::sim {

struct SimOptions {
  std::string scene = "room";        // built-in name or JSON scene file
  int frames = 150;                  // frames in the stream
  double fps = 30;                   // Hz
  Intrinsics intrinsics{525, 525, 319.5, 239.5, 640, 480};  // depth camera (colour registered)
  std::string path = "orbit";        // orbit | handheld | static | TUM trajectory file
  CameraPathOptions path_options;    // generated path parameters (kind taken from `path`)
  bool noise = true;                 // Kinect-like noise on `depth` (gt_depth stays exact)
  KinectNoiseOptions noise_options;
  uint64_t seed = 1;                 // noise / path / generator seed
  bool color = true;                 // render the colour image
  std::string poses;                 // hand pose JSON file ("" = none)
  std::optional<HandSequence> hand_sequence;  // an in-memory sequence (wins over `poses`)
  std::string hand = "none";         // none | generate | left | right
  HandGeneratorOptions hand_generator;  // used when hand != none and poses is empty
  uint16_t hand_object_id = 1000;    // gt_object_id of the hand

  void Check() const;
};

/// Parses the part of a `sim:` URI after the scheme. Scene-dependent defaults (camera target,
/// generator workspace) are filled in here.
SimOptions ParseSimUri(const std::string& location);

/// Ground truth beyond what Frame carries, for the frame last returned by Next().
struct SimGroundTruth {
  bool has_hand = false;
  HandPose hand_pose;
  HandJoints hand_joints;
  // Per finger: distance from the fingertip sphere to the nearest non-hand surface, metres
  // (0 = touching; the sphere's centre-to-surface distance minus its radius, clamped at 0).
  std::array<double, kNumFingers> fingertip_distance_m{};
  // Per finger: the nearest non-hand surface point to the fingertip sphere (world frame): where
  // a touch lands.
  std::array<Eigen::Vector3d, kNumFingers> fingertip_surface_point{};
};

class SimSource : public FrameSource {
 public:
  explicit SimSource(const SimOptions& options);
  ~SimSource() override;

  bool Next(Frame& frame) override;
  int64_t size() const override { return options_.frames; }
  void Rewind() override { next_ = 0; }
  const Calibration& calibration() const override { return calibration_; }
  std::string description() const override;
  std::vector<double> timestamps() const override;

  const SimOptions& options() const { return options_; }
  const SimGroundTruth& ground_truth() const { return gt_; }
  const std::optional<HandSequence>& hand_sequence() const { return hand_; }
  const Scene& scene() const { return scene_; }
  Rigid3d world_from_cam(int64_t index) const;
  double timestamp(int64_t index) const { return index / options_.fps; }

 private:
  SimOptions options_;
  Scene scene_;
  std::unique_ptr<SceneTracer> tracer_;
  std::unique_ptr<DepthCamera> camera_;
  CameraPath camera_path_;
  std::optional<HandSequence> hand_;
  Calibration calibration_;
  RenderedView view_;
  KinectNoiseScratch noise_scratch_;
  SimGroundTruth gt_;
  int64_t next_ = 0;
};

/// Registers the `sim` scheme with ff::OpenSource.
void RegisterSimSource();

}  // namespace ff::sim
