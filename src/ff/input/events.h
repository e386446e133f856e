// Input events: what every sensing pipeline (KinectFusion touch, RetroDepth, Digits) reports
// to applications, in the thesis's layer "user input models" (Fig. 1.1).
//
// Units: metres, seconds, world frame of the pipeline that produced the event (KinectFusion:
// the first camera's frame; RetroDepth: the left rectified camera). Events are plain values;
// EventLog writes them as JSON lines (one object per line with a "type" key) and TuioSender
// (tuio.h) forwards touches to multi-touch software.
#pragma once

#include <array>
#include <cstdint>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

namespace ff::input {

/// Life cycle of a tracked contact: kDown on the first frame it is confirmed, kMove while it
/// persists, kUp once on the frame it is gone.
enum class TouchState { kDown, kMove, kUp };
const char* TouchStateName(TouchState state);  // "down", "move", "up"

/// One contact of a fingertip (or any foreground point) with a surface.
struct TouchPoint {
  int id = 0;                       // stable over the contact's lifetime, never reused
  TouchState state = TouchState::kDown;
  double timestamp = 0;             // seconds (the frame's timestamp)
  Eigen::Vector3f position = Eigen::Vector3f::Zero();  // on the surface, metres, world frame
  Eigen::Vector3f normal = Eigen::Vector3f::UnitZ();   // surface normal there (unit)
  Eigen::Vector2f pixel = Eigen::Vector2f::Zero();     // image position in the sensor, pixels
  float height_m = 0;               // fingertip distance above the surface (0 = contact)
  float pressure = 0;               // sensor-specific pressure (RetroDepth: sink depth, metres)
  int area_px = 0;                  // size of the contact patch, pixels (0 = unknown)
};

/// A stylus: tip position and axis direction (tip minus grip, unit).
struct StylusPoint {
  int id = 0;
  TouchState state = TouchState::kDown;
  double timestamp = 0;
  Eigen::Vector3f tip = Eigen::Vector3f::Zero();
  Eigen::Vector3f direction = Eigen::Vector3f::UnitZ();
  bool touching = false;
};

/// One hand: side, a discrete shape label and the fingertips found (any subset of the five).
struct HandObservation {
  int id = 0;
  double timestamp = 0;
  std::string handedness;  // "left" | "right" | "" (unknown)
  std::string shape;       // classifier label ("" when not classified)
  float shape_confidence = 0;
  std::vector<std::string> fingertip_names;   // "thumb".."pinky" or "unknown"
  std::vector<Eigen::Vector3f> fingertips;    // same order as fingertip_names
};

/// A tracked rigid object (a RetroDepth widget, an object segmented by moving it).
struct ObjectPose {
  int id = 0;
  double timestamp = 0;
  std::string label;  // class or name
  Eigen::Matrix4f world_from_object = Eigen::Matrix4f::Identity();
  bool tracked = true;
  float residual_m = 0;  // mean alignment error when tracked by ICP
};

/// A change in the model: an object removed / moved and segmented, with its mesh file.
struct SegmentationEvent {
  int object_id = 0;
  double timestamp = 0;
  std::string kind;      // "removed" | "moved" | ...
  std::string mesh_file; // written mesh (relative to the output folder), "" when none
  int voxels = 0;        // changed voxels in the segment
  Eigen::Vector3f centroid = Eigen::Vector3f::Zero();
};

nlohmann::json ToJson(const TouchPoint& e);
nlohmann::json ToJson(const StylusPoint& e);
nlohmann::json ToJson(const HandObservation& e);
nlohmann::json ToJson(const ObjectPose& e);
nlohmann::json ToJson(const SegmentationEvent& e);

/// Appends events as JSON lines to `<path>`. The file is written under a temporary name and
/// renamed over `path` only by Close(); destroyed without Close() (a job that failed part way)
/// it removes the temporary, so no half-written log is ever left behind.
class EventLog {
 public:
  explicit EventLog(const std::string& path);
  ~EventLog();
  EventLog(const EventLog&) = delete;
  EventLog& operator=(const EventLog&) = delete;

  template <class Event>
  void Write(const Event& e) { WriteLine(ToJson(e)); }
  void WriteLine(const nlohmann::json& j);
  std::size_t lines() const { return lines_; }
  void Close();     // flushes and renames into place; throws ff::Error on failure
  void Abandon();   // removes the temporary (nothing appears at `path`)

 private:
  std::string path_, temp_;
  std::ofstream out_;
  std::size_t lines_ = 0;
  bool open_ = false;
};

}  // namespace ff::input
