// OpenNI2 source (`oni:FILE.oni` playback, `oni:` the first live device). Compiled only when
// OpenNI2 was found at configure time (FF_HAVE_OPENNI2).
//
// Depth is read as PIXEL_FORMAT_DEPTH_1_MM and registered to colour when the device supports
// it; intrinsics come from the stream's field of view (pinhole, no distortion).
#include <OpenNI.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <memory>

#include "ff/core/error.h"
#include "ff/sensor/frame_source.h"

namespace ff {

namespace {

std::string OniError() {
  const char* e = openni::OpenNI::getExtendedError();
  return e != nullptr && e[0] != '\0' ? std::string(e) : std::string("no details");
}

class OpenNI2Source : public FrameSource {
 public:
  explicit OpenNI2Source(const std::string& location) : location_(location) {
    std::error_code ec;
    if (!location.empty() && !std::filesystem::is_regular_file(location, ec))
      Fail("oni:", location, ": no such recording file");
    if (openni::OpenNI::initialize() != openni::STATUS_OK)
      Fail("oni:", location, ": cannot initialise OpenNI2 (", OniError(), ")");
    initialized_ = true;
    const char* uri = location.empty() ? openni::ANY_DEVICE : location.c_str();
    if (device_.open(uri) != openni::STATUS_OK) {
      Close();
      if (location.empty()) Fail("oni: no OpenNI2 device found (", OniError(), ")");
      Fail("oni:", location, ": cannot open recording (", OniError(), ")");
    }
    if (depth_.create(device_, openni::SENSOR_DEPTH) != openni::STATUS_OK) {
      Close();
      Fail("oni:", location, ": device has no depth stream (", OniError(), ")");
    }
    if (!location.empty()) {
      openni::PlaybackControl* pb = device_.getPlaybackControl();
      if (pb != nullptr) {
        pb->setRepeatEnabled(false);
        pb->setSpeed(-1.0f);  // as fast as we read: frame by frame
        frames_ = pb->getNumberOfFrames(depth_);
      }
    } else {
      openni::VideoMode mode = depth_.getVideoMode();
      mode.setPixelFormat(openni::PIXEL_FORMAT_DEPTH_1_MM);
      depth_.setVideoMode(mode);  // best effort: devices that refuse keep their mode
    }
    if (device_.hasSensor(openni::SENSOR_COLOR) &&
        color_.create(device_, openni::SENSOR_COLOR) == openni::STATUS_OK) {
      has_color_ = true;
      if (device_.isImageRegistrationModeSupported(openni::IMAGE_REGISTRATION_DEPTH_TO_COLOR))
        device_.setImageRegistrationMode(openni::IMAGE_REGISTRATION_DEPTH_TO_COLOR);
    }
    if (depth_.start() != openni::STATUS_OK) {
      Close();
      Fail("oni:", location, ": cannot start the depth stream (", OniError(), ")");
    }
    if (has_color_ && color_.start() != openni::STATUS_OK) has_color_ = false;
    const openni::VideoMode m = depth_.getVideoMode();
    const int w = m.getResolutionX(), h = m.getResolutionY();
    const double fx = w / (2.0 * std::tan(depth_.getHorizontalFieldOfView() / 2.0));
    const double fy = h / (2.0 * std::tan(depth_.getVerticalFieldOfView() / 2.0));
    calibration_.depth = Intrinsics(fx, fy, (w - 1) / 2.0, (h - 1) / 2.0, w, h);
    calibration_.color = calibration_.depth;
    calibration_.color_registered_to_depth = has_color_;
  }

  ~OpenNI2Source() override { Close(); }

  bool Next(Frame& frame) override {
    if (frames_ >= 0 && count_ >= frames_) return false;
    openni::VideoStream* streams[] = {&depth_};
    int ready = -1;
    if (openni::OpenNI::waitForAnyStream(streams, 1, &ready, 5000) != openni::STATUS_OK) {
      if (frames_ >= 0) return false;  // end of the recording
      Fail("oni:", location_, ": no depth frame within 5 s (", OniError(), ")");
    }
    openni::VideoFrameRef f;
    if (depth_.readFrame(&f) != openni::STATUS_OK) Fail("oni:", location_, ": cannot read a depth frame");
    const openni::PixelFormat fmt = f.getVideoMode().getPixelFormat();
    const float scale = fmt == openni::PIXEL_FORMAT_DEPTH_100_UM ? 1e-4f : 1e-3f;
    frame.depth.resize(f.getWidth(), f.getHeight());
    for (int y = 0; y < f.getHeight(); ++y) {
      const auto* src = reinterpret_cast<const uint16_t*>(static_cast<const uint8_t*>(f.getData()) +
                                                          static_cast<std::size_t>(y) * f.getStrideInBytes());
      float* dst = frame.depth.row(y);
      for (int x = 0; x < f.getWidth(); ++x) dst[x] = static_cast<float>(src[x]) * scale;
    }
    frame.color.resize(0, 0);
    if (has_color_) {
      openni::VideoFrameRef c;
      if (color_.readFrame(&c) == openni::STATUS_OK &&
          c.getVideoMode().getPixelFormat() == openni::PIXEL_FORMAT_RGB888) {
        frame.color.resize(c.getWidth(), c.getHeight());
        for (int y = 0; y < c.getHeight(); ++y)
          std::memcpy(frame.color.row(y),
                      static_cast<const uint8_t*>(c.getData()) + static_cast<std::size_t>(y) * c.getStrideInBytes(),
                      static_cast<std::size_t>(c.getWidth()) * 3);
      }
    }
    frame.index = count_++;
    frame.timestamp = static_cast<double>(f.getTimestamp()) * 1e-6;  // microseconds
    frame.calibration = calibration_;
    frame.gt_world_from_cam.reset();
    frame.imu.clear();
    return true;
  }

  int64_t size() const override { return frames_; }
  void Rewind() override {
    openni::PlaybackControl* pb = device_.getPlaybackControl();
    if (pb == nullptr) Fail("oni:", location_, ": a live camera cannot rewind");
    pb->seek(depth_, 0);
    count_ = 0;
  }
  const Calibration& calibration() const override { return calibration_; }
  std::string description() const override {
    return location_.empty() ? std::string("oni: (live OpenNI2 device)") : "oni:" + location_ + " (recording)";
  }

 private:
  void Close() {
    if (color_.isValid()) {
      color_.stop();
      color_.destroy();
    }
    if (depth_.isValid()) {
      depth_.stop();
      depth_.destroy();
    }
    if (device_.isValid()) device_.close();
    if (initialized_) openni::OpenNI::shutdown();
    initialized_ = false;
  }

  std::string location_;
  openni::Device device_;
  openni::VideoStream depth_, color_;
  bool initialized_ = false, has_color_ = false;
  int64_t frames_ = -1, count_ = 0;
  Calibration calibration_;
};

}  // namespace

std::unique_ptr<FrameSource> OpenOpenNI2Source(const std::string& location) {
  return std::make_unique<OpenNI2Source>(location);
}

}  // namespace ff
