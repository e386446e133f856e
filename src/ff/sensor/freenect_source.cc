// Live Kinect v1 source through libfreenect's asynchronous API (`freenect:INDEX`). Compiled
// only when libfreenect was found at configure time (FF_HAVE_FREENECT).
//
// Depth is requested in FREENECT_DEPTH_REGISTERED mode: millimetres, already registered to the
// colour camera, so one set of intrinsics applies (the Kinect v1 factory defaults below; a
// per-device calibration can replace them later).
#include <libfreenect.h>

#include <chrono>
#include <cstring>
#include <memory>
#include <sys/time.h>
#include <vector>

#include "ff/core/error.h"
#include "ff/sensor/frame_source.h"

namespace ff {

namespace {

constexpr int kWidth = 640, kHeight = 480;

class FreenectSource : public FrameSource {
 public:
  explicit FreenectSource(int index) : index_(index) {
    if (freenect_init(&ctx_, nullptr) < 0) {
      ctx_ = nullptr;
      Fail("freenect:", index, ": cannot initialise libfreenect (libusb unavailable?)");
    }
    freenect_set_log_level(ctx_, FREENECT_LOG_FATAL);
    freenect_select_subdevices(ctx_, static_cast<freenect_device_flags>(FREENECT_DEVICE_CAMERA));
    const int n = freenect_num_devices(ctx_);
    if (n <= index) {
      Shutdown();
      Fail("freenect:", index, ": no Kinect v1 found (", n < 0 ? 0 : n, " connected)");
    }
    if (freenect_open_device(ctx_, &dev_, index) < 0) {
      dev_ = nullptr;
      Shutdown();
      Fail("freenect:", index, ": cannot open the Kinect (in use, or no USB permission?)");
    }
    freenect_set_user(dev_, this);
    freenect_set_depth_callback(dev_, &FreenectSource::OnDepth);
    freenect_set_video_callback(dev_, &FreenectSource::OnVideo);
    const freenect_frame_mode dmode =
        freenect_find_depth_mode(FREENECT_RESOLUTION_MEDIUM, FREENECT_DEPTH_REGISTERED);
    const freenect_frame_mode vmode =
        freenect_find_video_mode(FREENECT_RESOLUTION_MEDIUM, FREENECT_VIDEO_RGB);
    if (freenect_set_depth_mode(dev_, dmode) < 0 || freenect_set_video_mode(dev_, vmode) < 0 ||
        freenect_start_depth(dev_) < 0 || freenect_start_video(dev_) < 0) {
      Shutdown();
      Fail("freenect:", index, ": cannot start the depth and video streams");
    }
    depth_mm_.assign(static_cast<std::size_t>(kWidth) * kHeight, 0);
    rgb_.assign(static_cast<std::size_t>(kWidth) * kHeight * 3, 0);
    // Kinect v1 colour camera, typical factory values (ROS defaults).
    Intrinsics k(525.0, 525.0, 319.5, 239.5, kWidth, kHeight);
    calibration_.depth = k;
    calibration_.color = k;
    calibration_.color_registered_to_depth = true;
    start_ = std::chrono::steady_clock::now();
  }

  ~FreenectSource() override { Shutdown(); }

  bool Next(Frame& frame) override {
    have_depth_ = false;
    for (int tries = 0; !have_depth_; ++tries) {
      if (tries >= 50) Fail("freenect:", index_, ": no depth frame within 5 s");
      timeval tv{0, 100000};
      if (freenect_process_events_timeout(ctx_, &tv) < 0)
        Fail("freenect:", index_, ": USB error while streaming");
    }
    frame.depth.resize(kWidth, kHeight);
    for (std::size_t i = 0; i < depth_mm_.size(); ++i)
      frame.depth.data()[i] = depth_mm_[i] == 0 ? 0.0f : static_cast<float>(depth_mm_[i]) * 0.001f;
    if (have_rgb_) {
      frame.color.resize(kWidth, kHeight);
      std::memcpy(frame.color.data(), rgb_.data(), rgb_.size());
    } else {
      frame.color.resize(0, 0);
    }
    frame.index = count_++;
    frame.timestamp = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    frame.calibration = calibration_;
    frame.gt_world_from_cam.reset();
    frame.imu.clear();
    return true;
  }

  int64_t size() const override { return -1; }
  void Rewind() override { Fail("freenect:", index_, ": a live camera cannot rewind"); }
  const Calibration& calibration() const override { return calibration_; }
  std::string description() const override {
    return "freenect:" + std::to_string(index_) + " (live Kinect v1)";
  }

 private:
  static void OnDepth(freenect_device* dev, void* depth, uint32_t) {
    auto* self = static_cast<FreenectSource*>(freenect_get_user(dev));
    std::memcpy(self->depth_mm_.data(), depth, self->depth_mm_.size() * sizeof(uint16_t));
    self->have_depth_ = true;
  }
  static void OnVideo(freenect_device* dev, void* rgb, uint32_t) {
    auto* self = static_cast<FreenectSource*>(freenect_get_user(dev));
    std::memcpy(self->rgb_.data(), rgb, self->rgb_.size());
    self->have_rgb_ = true;
  }
  void Shutdown() {
    if (dev_ != nullptr) {
      freenect_stop_depth(dev_);
      freenect_stop_video(dev_);
      freenect_close_device(dev_);
      dev_ = nullptr;
    }
    if (ctx_ != nullptr) {
      freenect_shutdown(ctx_);
      ctx_ = nullptr;
    }
  }

  int index_;
  freenect_context* ctx_ = nullptr;
  freenect_device* dev_ = nullptr;
  std::vector<uint16_t> depth_mm_;
  std::vector<uint8_t> rgb_;
  bool have_depth_ = false, have_rgb_ = false;
  int64_t count_ = 0;
  Calibration calibration_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace

std::unique_ptr<FrameSource> OpenFreenectSource(const std::string& location) {
  int index = 0;
  if (!location.empty()) {
    char* end = nullptr;
    const long v = std::strtol(location.c_str(), &end, 10);
    if (end != location.c_str() + location.size() || v < 0 || v > 64)
      Fail("freenect:", location, ": expected a device index (freenect:0)");
    index = static_cast<int>(v);
  }
  return std::make_unique<FreenectSource>(index);
}

}  // namespace ff
