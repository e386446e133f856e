// Wall-clock stage timing shared by the pipelines (per-stage milliseconds in their results).
#pragma once

#include <chrono>

namespace ff {

using SteadyClock = std::chrono::steady_clock;

/// Milliseconds from a to b.
inline double MillisecondsBetween(SteadyClock::time_point a, SteadyClock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

/// Milliseconds from a to now.
inline double MillisecondsSince(SteadyClock::time_point a) {
  return MillisecondsBetween(a, SteadyClock::now());
}

/// Milliseconds from t to now, and t moved to now (consecutive stages timed with one clock).
inline double MillisecondsLap(SteadyClock::time_point& t) {
  const SteadyClock::time_point now = SteadyClock::now();
  const double ms = MillisecondsBetween(t, now);
  t = now;
  return ms;
}

}  // namespace ff
