// Error type and argument checks used at Freeform's public boundaries.
//
// Library code throws ff::Error with a message that names the offending file or option; the CLI
// catches it, prints one line on stderr and exits with code 2. Inner loops never check.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace ff {

/// The one exception type of the library. `what()` is a single human-readable line.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

namespace detail {
template <typename... Args>
std::string Concat(Args&&... args) {
  std::ostringstream s;
  (s << ... << args);
  return s.str();
}
}  // namespace detail

/// Throws ff::Error built from the streamed arguments.
template <typename... Args>
[[noreturn]] void Fail(Args&&... args) {
  throw Error(detail::Concat(std::forward<Args>(args)...));
}

}  // namespace ff

/// FF_CHECK(cond, "message ", value, ...) throws ff::Error when cond is false.
#define FF_CHECK(cond, ...)            \
  do {                                 \
    if (!(cond)) ::ff::Fail(__VA_ARGS__); \
  } while (0)
