// Counter-based random numbers for the simulated sensors: every draw is a hash (splitmix64) of
// a key built from (seed, frame, pixel, ...) and a draw index, so images are deterministic per
// seed and independent of thread scheduling.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace ff::sim {

/// splitmix64 finaliser.
inline uint64_t Mix(uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
/// Uniform in [0, 1) for draw `draw` of `key`.
inline double Uniform(uint64_t key, uint64_t draw) {
  return (Mix(key ^ Mix(draw)) >> 11) * (1.0 / 9007199254740992.0);
}
/// Standard normal (Box-Muller) from draws `draw` and `draw + 1` of `key`.
inline double Gaussian(uint64_t key, uint64_t draw = 0) {
  const double u1 = std::max(Uniform(key, draw), 1e-300), u2 = Uniform(key, draw + 1);
  return std::sqrt(-2 * std::log(u1)) * std::cos(2 * M_PI * u2);
}

}  // namespace ff::sim
