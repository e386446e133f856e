#include <arpa/inet.h>
#include <cstring>
#include <filesystem>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/input/events.h"
#include "ff/input/touch_tracker.h"
#include "ff/input/tuio.h"
#include "ff/io/atomic_file.h"
#include "testing/testing.h"

namespace ff::input {
namespace {

TouchCandidate At(float x, float y) {
  TouchCandidate c;
  c.position = Eigen::Vector3f(x, y, 0);
  c.pixel = Eigen::Vector2f(100 * x, 100 * y);
  return c;
}

TEST(TouchTracker, ConfirmsMovesAndReleasesWithStableIds) {
  TouchTrackerOptions o;
  o.frames_to_confirm = 2;
  o.frames_to_release = 2;
  TouchTracker tracker(o);
  EXPECT_TRUE(tracker.Update({At(0, 0)}, 0.0).empty());  // pending
  auto ev = tracker.Update({At(0.01f, 0)}, 0.033);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].state, TouchState::kDown);
  const int id = ev[0].id;
  ev = tracker.Update({At(0.02f, 0), At(0.5f, 0.5f)}, 0.066);  // second finger appears
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].state, TouchState::kMove);
  EXPECT_EQ(ev[0].id, id);
  EXPECT_NEAR(ev[0].position.x(), 0.02f, 1e-6f);
  ev = tracker.Update({At(0.51f, 0.5f)}, 0.1);  // first finger missing once: still alive
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].state, TouchState::kDown);
  EXPECT_NE(ev[0].id, id);
  EXPECT_EQ(tracker.active(), 2);
  ev = tracker.Update({At(0.52f, 0.5f)}, 0.133);  // missing twice: up
  ASSERT_EQ(ev.size(), 2u);
  bool saw_up = false;
  for (const auto& e : ev)
    if (e.id == id) {
      EXPECT_EQ(e.state, TouchState::kUp);
      saw_up = true;
    }
  EXPECT_TRUE(saw_up);
  EXPECT_EQ(tracker.active(), 1);
  ev = tracker.Flush(0.2);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].state, TouchState::kUp);
}

TEST(TouchTracker, OneFrameNoiseNeverBecomesATouch) {
  TouchTracker tracker;
  for (int i = 0; i < 20; ++i) {
    // A blob at a new random place every frame, farther apart than the match gate.
    const auto& ev = tracker.Update({At(0.1f * i, 0)}, i / 30.0);
    EXPECT_TRUE(ev.empty()) << "frame " << i;
  }
}

TEST(TouchTracker, ClosestPairsMatchFirst) {
  TouchTrackerOptions o;
  o.frames_to_confirm = 1;
  TouchTracker tracker(o);
  auto ev = tracker.Update({At(0, 0), At(0.03f, 0)}, 0);
  ASSERT_EQ(ev.size(), 2u);
  const int a = ev[0].position.x() < 0.015f ? ev[0].id : ev[1].id;
  ev = tracker.Update({At(0.035f, 0), At(0.005f, 0)}, 0.03);
  ASSERT_EQ(ev.size(), 2u);
  for (const auto& e : ev)
    if (e.id == a) {
      EXPECT_NEAR(e.position.x(), 0.005f, 1e-6f);
    }
}

TEST(TouchTracker, RejectsBadOptions) {
  TouchTrackerOptions o;
  o.match_distance_m = 0;
  EXPECT_THROW(TouchTracker{o}, Error);
  o = TouchTrackerOptions();
  o.smoothing = 1;
  EXPECT_THROW(TouchTracker{o}, Error);
}

// Reads an OSC int / float / string at `pos` (advancing it).
int32_t GetInt(const std::vector<uint8_t>& b, std::size_t& pos) {
  uint32_t u = 0;
  for (int i = 0; i < 4; ++i) u = (u << 8) | b.at(pos++);
  return static_cast<int32_t>(u);
}
std::string GetString(const std::vector<uint8_t>& b, std::size_t& pos) {
  std::string s;
  while (b.at(pos) != 0) s += static_cast<char>(b[pos++]);
  pos += 4 - (s.size() % 4);
  return s;
}

TEST(Tuio, BundleFollowsTheOscLayout) {
  const std::vector<TuioCursor> cursors = {{7, 0.25f, 0.75f, 0.1f, -0.2f, 0}};
  const auto b = EncodeTuio2DcurBundle("freeform", cursors, 42);
  ASSERT_EQ(b.size() % 4, 0u);
  std::size_t pos = 0;
  EXPECT_EQ(GetString(b, pos), "#bundle");
  EXPECT_EQ(GetInt(b, pos), 0);
  EXPECT_EQ(GetInt(b, pos), 1);
  std::vector<std::string> commands;
  while (pos < b.size()) {
    const int32_t size = GetInt(b, pos);
    const std::size_t end = pos + size;
    EXPECT_EQ(GetString(b, pos), "/tuio/2Dcur");
    const std::string tags = GetString(b, pos);
    const std::string command = GetString(b, pos);
    commands.push_back(command);
    if (command == "set") {
      EXPECT_EQ(tags, ",sifffff");
      EXPECT_EQ(GetInt(b, pos), 7);
      const int32_t xi = GetInt(b, pos);
      float x;
      std::memcpy(&x, &xi, 4);
      EXPECT_FLOAT_EQ(x, 0.25f);
    } else if (command == "alive") {
      EXPECT_EQ(tags, ",si");
      EXPECT_EQ(GetInt(b, pos), 7);
    } else if (command == "fseq") {
      EXPECT_EQ(GetInt(b, pos), 42);
    }
    pos = end;
  }
  EXPECT_EQ(commands, (std::vector<std::string>{"source", "alive", "set", "fseq"}));
}

TEST(Tuio, SenderDeliversToALocalListener) {
  const int s = ::socket(AF_INET, SOCK_DGRAM, 0);
  ASSERT_GE(s, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = 0;
  inet_pton(AF_INET, "127.0.0.1", &addr.sin_addr);
  ASSERT_EQ(::bind(s, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  socklen_t len = sizeof(addr);
  ASSERT_EQ(::getsockname(s, reinterpret_cast<sockaddr*>(&addr), &len), 0);
  timeval tv{2, 0};
  ::setsockopt(s, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));

  TuioOptions o;
  o.port = ntohs(addr.sin_port);
  TuioSender sender(o);
  TouchPoint p;
  p.id = 3;
  p.pixel = Eigen::Vector2f(320, 240);
  ASSERT_TRUE(sender.Send({p}, 640, 480, 0.0));
  std::vector<uint8_t> buf(4096);
  const ssize_t n = ::recv(s, buf.data(), buf.size(), 0);
  ::close(s);
  ASSERT_GT(n, 0);
  buf.resize(n);
  const std::vector<TuioCursor> expect = {{3, 0.5f, 0.5f, 0, 0, 0}};
  EXPECT_EQ(buf, EncodeTuio2DcurBundle("freeform", expect, 1));
}

TEST(Tuio, RejectsBadOptions) {
  TuioOptions o;
  o.host = "localhost:3333";
  EXPECT_THROW(TuioSender{o}, Error);
  o = TuioOptions();
  o.port = 70000;
  EXPECT_THROW(TuioSender{o}, Error);
}

TEST(EventLog, WritesJsonLinesOnlyWhenClosed) {
  const std::string dir = ff::testing::ScratchDir("event_log");
  const std::string path = dir + "/events.jsonl";
  {
    EventLog log(path);
    TouchPoint t;
    t.id = 1;
    t.position = Eigen::Vector3f(1, 2, 3);
    log.Write(t);
    SegmentationEvent s;
    s.object_id = 2;
    s.kind = "removed";
    log.Write(s);
    EXPECT_FALSE(std::filesystem::exists(path));
    log.Close();
  }
  const std::string text = ReadTextFile(path);
  const auto nl = text.find('\n');
  ASSERT_NE(nl, std::string::npos);
  const auto first = nlohmann::json::parse(text.substr(0, nl));
  EXPECT_EQ(first["type"], "touch");
  EXPECT_EQ(first["state"], "down");
  EXPECT_EQ(first["position_m"][2], 3.0);
  const auto second = nlohmann::json::parse(text.substr(nl + 1, text.find('\n', nl + 1) - nl - 1));
  EXPECT_EQ(second["type"], "segmentation");
  {
    EventLog log(dir + "/abandoned.jsonl");
    log.WriteLine({{"x", 1}});
    log.Abandon();
  }
  {
    EventLog log(dir + "/unfinished.jsonl");  // destroyed without Close(): a failed job
    log.WriteLine({{"x", 1}});
  }
  EXPECT_FALSE(std::filesystem::exists(dir + "/unfinished.jsonl"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/abandoned.jsonl"));
  int files = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir)) ++files;
  EXPECT_EQ(files, 1);
}

}  // namespace
}  // namespace ff::input
