// FrameSource: where frames come from (dataset replay, simulator, live camera), behind one
// interface, and OpenSource(uri), which picks the source from a `scheme:location` string.
//
// URIs: `tum:DIR[?k=v&...]`, `7scenes:DIR[?k=v]` (see dataset_sources.h), `sim:SCENE[?k=v&...]`,
// and, when built with libfreenect / OpenNI2, `freenect:[INDEX]` (live Kinect v1, default 0)
// and `oni:[FILE.oni]` (recording, or the first live device when empty).
// Schemes outside the sensor library (the simulator) register a factory at start-up; the
// built-in ones are always present (registered on first use, not by static initialisers).
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "ff/sensor/frame.h"

namespace ff {

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  /// Fills `frame` with the next frame; returns false at the end of the stream. Throws
  /// ff::Error when a frame cannot be read (corrupt file, wrong size).
  virtual bool Next(Frame& frame) = 0;
  /// Frames in the stream, or -1 when unknown (live cameras).
  virtual int64_t size() const = 0;
  /// Restarts from the first frame (datasets and the simulator; live sources throw).
  virtual void Rewind() = 0;
  /// Calibration of the frames this source produces.
  virtual const Calibration& calibration() const = 0;
  /// A one-line description, e.g. "tum:/data/fr1_xyz (798 depth frames)".
  virtual std::string description() const = 0;
  /// Timestamps of all frames when known up front (datasets), else empty.
  virtual std::vector<double> timestamps() const { return {}; }
};

/// A source factory receives the part of the URI after `scheme:`.
using SourceFactory = std::function<std::unique_ptr<FrameSource>(const std::string& location)>;

/// Registers (or replaces) the factory of a scheme. Thread-compatible: call at start-up.
void RegisterSourceScheme(const std::string& scheme, SourceFactory factory);

/// Schemes known now, sorted.
std::vector<std::string> SourceSchemes();

/// Opens `scheme:location`. Throws ff::Error naming the URI on an unknown scheme, a missing
/// path or malformed contents.
std::unique_ptr<FrameSource> OpenSource(const std::string& uri);

}  // namespace ff
