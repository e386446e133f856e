#include "ff/input/tuio.h"

#include <algorithm>
#include <arpa/inet.h>
#include <cerrno>
#include <cstring>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include "ff/core/error.h"

namespace ff::input {
namespace {

// OSC 1.0 primitives.
void PutInt(std::vector<uint8_t>& b, int32_t v) {
  const uint32_t u = static_cast<uint32_t>(v);
  for (int s = 24; s >= 0; s -= 8) b.push_back(static_cast<uint8_t>(u >> s));
}
void PutFloat(std::vector<uint8_t>& b, float f) {
  int32_t v;
  std::memcpy(&v, &f, 4);
  PutInt(b, v);
}
void PutString(std::vector<uint8_t>& b, const std::string& s) {
  b.insert(b.end(), s.begin(), s.end());
  b.push_back(0);
  while (b.size() % 4) b.push_back(0);
}

// One OSC message: address "/tuio/2Dcur", type tags, arguments appended by `args`.
struct Message {
  std::string tags = ",";
  std::vector<uint8_t> args;
  void S(const std::string& s) { tags += 's'; PutString(args, s); }
  void I(int32_t v) { tags += 'i'; PutInt(args, v); }
  void F(float v) { tags += 'f'; PutFloat(args, v); }
  void AppendTo(std::vector<uint8_t>& bundle) const {
    std::vector<uint8_t> m;
    PutString(m, "/tuio/2Dcur");
    PutString(m, tags);
    m.insert(m.end(), args.begin(), args.end());
    PutInt(bundle, static_cast<int32_t>(m.size()));
    bundle.insert(bundle.end(), m.begin(), m.end());
  }
};

}  // namespace

std::vector<uint8_t> EncodeTuio2DcurBundle(const std::string& source,
                                          const std::vector<TuioCursor>& cursors,
                                          int32_t frame_sequence) {
  std::vector<uint8_t> b;
  PutString(b, "#bundle");
  PutInt(b, 0);  // time tag 1 = "immediately" (64-bit: 0x00000000 00000001)
  PutInt(b, 1);
  Message src;
  src.S("source");
  src.S(source);
  src.AppendTo(b);
  Message alive;
  alive.S("alive");
  for (const TuioCursor& c : cursors) alive.I(c.session_id);
  alive.AppendTo(b);
  for (const TuioCursor& c : cursors) {
    Message set;
    set.S("set");
    set.I(c.session_id);
    set.F(c.x);
    set.F(c.y);
    set.F(c.vx);
    set.F(c.vy);
    set.F(c.accel);
    set.AppendTo(b);
  }
  Message fseq;
  fseq.S("fseq");
  fseq.I(frame_sequence);
  fseq.AppendTo(b);
  return b;
}

void TuioOptions::Check() const {
  in_addr a{};
  FF_CHECK(inet_pton(AF_INET, host.c_str(), &a) == 1, "tuio: host must be an IPv4 address (got '",
           host, "')");
  FF_CHECK(port > 0 && port < 65536, "tuio: port must lie in 1..65535 (got ", port, ")");
  FF_CHECK(!source.empty(), "tuio: empty source name");
}

TuioSender::TuioSender(const TuioOptions& options) : options_(options) {
  options_.Check();
  socket_ = ::socket(AF_INET, SOCK_DGRAM, 0);
  if (socket_ < 0) Fail("tuio: cannot open a UDP socket: ", std::strerror(errno));
}

TuioSender::~TuioSender() {
  if (socket_ >= 0) ::close(socket_);
}

bool TuioSender::Send(const std::vector<TouchPoint>& events, int image_width, int image_height,
                      double timestamp) {
  FF_CHECK(image_width > 0 && image_height > 0, "tuio: image size must be positive");
  cursors_.clear();
  for (const TouchPoint& e : events) {
    if (e.state == TouchState::kUp) {
      last_.erase(e.id);
      continue;
    }
    TuioCursor c;
    c.session_id = e.id;
    c.x = std::clamp(e.pixel.x() / image_width, 0.0f, 1.0f);
    c.y = std::clamp(e.pixel.y() / image_height, 0.0f, 1.0f);
    const auto it = last_.find(e.id);
    if (it != last_.end() && timestamp > it->second.t) {
      const float dt = static_cast<float>(timestamp - it->second.t);
      c.vx = (c.x - it->second.x) / dt;
      c.vy = (c.y - it->second.y) / dt;
    }
    last_[e.id] = {c.x, c.y, timestamp};
    cursors_.push_back(c);
  }
  const std::vector<uint8_t> bytes = EncodeTuio2DcurBundle(options_.source, cursors_, ++fseq_);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<uint16_t>(options_.port));
  inet_pton(AF_INET, options_.host.c_str(), &to.sin_addr);
  const ssize_t n = ::sendto(socket_, bytes.data(), bytes.size(), 0,
                             reinterpret_cast<const sockaddr*>(&to), sizeof(to));
  return n == static_cast<ssize_t>(bytes.size());
}

}  // namespace ff::input
