#include "ff/sensor/frame_source.h"

#include <algorithm>
#include <map>
#include <sstream>

#include "ff/core/error.h"
#include "ff/sensor/dataset_sources.h"

namespace ff {

// Live sources, compiled when their library was found (freenect_source.cc, openni2_source.cc).
#ifdef FF_HAVE_FREENECT
std::unique_ptr<FrameSource> OpenFreenectSource(const std::string& location);
#endif
#ifdef FF_HAVE_OPENNI2
std::unique_ptr<FrameSource> OpenOpenNI2Source(const std::string& location);
#endif

namespace {

// Built-ins are registered when the registry is first used, not by static initialisers (which
// a static library's linker may drop).
std::map<std::string, SourceFactory>& Registry() {
  static std::map<std::string, SourceFactory> registry = [] {
    std::map<std::string, SourceFactory> r;
    r["tum"] = [](const std::string& location) -> std::unique_ptr<FrameSource> {
      const auto [dir, query] = SplitUriQuery(location);
      const TumSequenceOptions options = OptionsFromJson<TumSequenceOptions>(query, "tum:" + location);
      return std::make_unique<TumSource>(dir, options);
    };
    r["7scenes"] = [](const std::string& location) -> std::unique_ptr<FrameSource> {
      const auto [dir, query] = SplitUriQuery(location);
      const SevenScenesOptions options = OptionsFromJson<SevenScenesOptions>(query, "7scenes:" + location);
      return std::make_unique<SevenScenesSource>(dir, options);
    };
#ifdef FF_HAVE_FREENECT
    r["freenect"] = OpenFreenectSource;
#endif
#ifdef FF_HAVE_OPENNI2
    r["oni"] = OpenOpenNI2Source;
#endif
    return r;
  }();
  return registry;
}

std::string KnownSchemes() {
  std::ostringstream s;
  bool first = true;
  for (const std::string& k : SourceSchemes()) {
    s << (first ? "" : ", ") << k;
    first = false;
  }
  return s.str();
}

bool IsSchemeChar(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
         c == '-' || c == '+';
}

}  // namespace

void RegisterSourceScheme(const std::string& scheme, SourceFactory factory) {
  FF_CHECK(!scheme.empty() && std::all_of(scheme.begin(), scheme.end(), IsSchemeChar),
           "invalid source scheme name '", scheme, "'");
  FF_CHECK(static_cast<bool>(factory), "source scheme '", scheme, "': empty factory");
  Registry()[scheme] = std::move(factory);
}

std::vector<std::string> SourceSchemes() {
  std::vector<std::string> out;
  for (const auto& kv : Registry()) out.push_back(kv.first);
  return out;  // std::map: already sorted
}

std::unique_ptr<FrameSource> OpenSource(const std::string& uri) {
  const std::size_t colon = uri.find(':');
  const bool has_scheme = colon != std::string::npos && colon > 0 &&
                          std::all_of(uri.begin(), uri.begin() + static_cast<std::ptrdiff_t>(colon), IsSchemeChar);
  if (!has_scheme) {
    Fail("'", uri, "': not a source URI; write SCHEME:LOCATION, e.g. tum:", uri.empty() ? "DIR" : uri,
         " (known schemes: ", KnownSchemes(), ")");
  }
  const std::string scheme = uri.substr(0, colon);
  const auto it = Registry().find(scheme);
  if (it == Registry().end()) {
    Fail("'", uri, "': unknown source scheme '", scheme, "' (known schemes: ", KnownSchemes(), ")");
  }
  std::unique_ptr<FrameSource> source = it->second(uri.substr(colon + 1));
  FF_CHECK(source != nullptr, "'", uri, "': the '", scheme, "' factory returned no source");
  return source;
}

}  // namespace ff
