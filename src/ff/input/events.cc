#include "ff/input/events.h"

#include <cstdio>
#include <unistd.h>

#include "ff/core/error.h"

namespace ff::input {
namespace {

nlohmann::json Vec(const Eigen::Vector3f& v) { return {v.x(), v.y(), v.z()}; }

}  // namespace

const char* TouchStateName(TouchState state) {
  switch (state) {
    case TouchState::kDown: return "down";
    case TouchState::kMove: return "move";
    case TouchState::kUp: return "up";
  }
  return "?";
}

nlohmann::json ToJson(const TouchPoint& e) {
  return {{"type", "touch"}, {"id", e.id}, {"state", TouchStateName(e.state)}, {"t", e.timestamp},
          {"position_m", Vec(e.position)}, {"normal", Vec(e.normal)},
          {"pixel", {e.pixel.x(), e.pixel.y()}}, {"height_m", e.height_m},
          {"pressure", e.pressure}, {"area_px", e.area_px}};
}

nlohmann::json ToJson(const StylusPoint& e) {
  return {{"type", "stylus"}, {"id", e.id}, {"state", TouchStateName(e.state)}, {"t", e.timestamp},
          {"tip_m", Vec(e.tip)}, {"direction", Vec(e.direction)}, {"touching", e.touching}};
}

nlohmann::json ToJson(const HandObservation& e) {
  nlohmann::json tips = nlohmann::json::array();
  for (std::size_t i = 0; i < e.fingertips.size(); ++i)
    tips.push_back({{"name", i < e.fingertip_names.size() ? e.fingertip_names[i] : "unknown"},
                    {"position_m", Vec(e.fingertips[i])}});
  return {{"type", "hand"}, {"id", e.id}, {"t", e.timestamp}, {"handedness", e.handedness},
          {"shape", e.shape}, {"shape_confidence", e.shape_confidence}, {"fingertips", tips}};
}

nlohmann::json ToJson(const ObjectPose& e) {
  nlohmann::json m = nlohmann::json::array();
  for (int r = 0; r < 4; ++r)
    m.push_back({e.world_from_object(r, 0), e.world_from_object(r, 1), e.world_from_object(r, 2),
                 e.world_from_object(r, 3)});
  return {{"type", "object_pose"}, {"id", e.id}, {"t", e.timestamp}, {"label", e.label},
          {"world_from_object", m}, {"tracked", e.tracked}, {"residual_m", e.residual_m}};
}

nlohmann::json ToJson(const SegmentationEvent& e) {
  return {{"type", "segmentation"}, {"object_id", e.object_id}, {"t", e.timestamp},
          {"kind", e.kind}, {"mesh_file", e.mesh_file}, {"voxels", e.voxels},
          {"centroid_m", Vec(e.centroid)}};
}

EventLog::EventLog(const std::string& path)
    : path_(path), temp_(path + ".tmp." + std::to_string(::getpid())) {
  out_.open(temp_, std::ios::binary | std::ios::trunc);
  if (!out_) Fail(path_, ": cannot create the event log");
  open_ = true;
}

EventLog::~EventLog() { Abandon(); }

void EventLog::WriteLine(const nlohmann::json& j) {
  FF_CHECK(open_, path_, ": event log already closed");
  out_ << j.dump() << '\n';
  ++lines_;
}

void EventLog::Close() {
  if (!open_) return;
  out_.flush();
  const bool ok = static_cast<bool>(out_);
  out_.close();
  open_ = false;
  if (!ok || std::rename(temp_.c_str(), path_.c_str()) != 0) {
    std::remove(temp_.c_str());
    Fail(path_, ": cannot write the event log");
  }
}

void EventLog::Abandon() {
  if (!open_) return;
  out_.close();
  open_ = false;
  std::remove(temp_.c_str());
}

}  // namespace ff::input
