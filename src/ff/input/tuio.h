// TUIO 1.1 output: touches as /tuio/2Dcur cursor messages over OSC / UDP, so existing
// multi-touch software (TUIO clients, reacTIVision listeners) can consume Freeform touches.
//
// One bundle per frame (TUIO 1.1 spec): "source", "alive" with the session ids of every touch
// still down, one "set" per touch (s, x, y, X, Y, m: position normalised to [0, 1] in the
// sensor image, velocity in normalised units per second, acceleration), then "fseq". OSC 1.0
// encoding is done here (big-endian int32 / float32, 4-byte padded strings), no library needed.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "ff/input/events.h"

namespace ff::input {

/// One cursor of a /tuio/2Dcur "set" message.
struct TuioCursor {
  int32_t session_id = 0;
  float x = 0, y = 0;    // normalised [0, 1]
  float vx = 0, vy = 0;  // normalised units per second
  float accel = 0;
};

/// The OSC bundle of one TUIO frame (bytes ready for a UDP datagram).
std::vector<uint8_t> EncodeTuio2DcurBundle(const std::string& source,
                                          const std::vector<TuioCursor>& cursors,
                                          int32_t frame_sequence);

struct TuioOptions {
  std::string host = "127.0.0.1";  // IPv4 address (TUIO listens on localhost by convention)
  int port = 3333;                 // the TUIO default port
  std::string source = "freeform"; // TUIO 1.1 source name
  void Check() const;
};

/// Sends one bundle per frame to host:port over UDP.
class TuioSender {
 public:
  explicit TuioSender(const TuioOptions& options = TuioOptions());
  ~TuioSender();
  TuioSender(const TuioSender&) = delete;
  TuioSender& operator=(const TuioSender&) = delete;

  /// Sends this frame's touch events; pixels are normalised by the image size. kUp touches are
  /// dropped from the alive list. Returns false when the datagram could not be sent (nobody
  /// needs to listen for UDP to succeed, so false means a local socket error).
  bool Send(const std::vector<TouchPoint>& events, int image_width, int image_height,
            double timestamp);
  int32_t frames_sent() const { return fseq_; }

 private:
  TuioOptions options_;
  int socket_ = -1;
  int32_t fseq_ = 0;
  struct Last { float x, y; double t; };
  std::map<int, Last> last_;
  std::vector<TuioCursor> cursors_;
};

}  // namespace ff::input
