// Live sources (libfreenect, OpenNI2) cannot be exercised without hardware or recordings; these
// tests pin down that opening one without a device or file is a clear ff::Error, not a crash.
// A separate binary: OpenNI2's drivers leak inside initialize()/shutdown() (third-party code,
// unloaded plugins), so the sanitizer build runs this one without leak detection.
#include <algorithm>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "ff/sensor/frame_source.h"

namespace ff {
namespace {

[[maybe_unused]] std::string OpenError(const std::string& uri) {
  try {
    OpenSource(uri);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(LiveSources, SchemesMatchTheBuild) {
  const std::vector<std::string> s = SourceSchemes();
  const bool has_freenect = std::find(s.begin(), s.end(), "freenect") != s.end();
  const bool has_oni = std::find(s.begin(), s.end(), "oni") != s.end();
#ifdef FF_HAVE_FREENECT
  EXPECT_TRUE(has_freenect);
#else
  EXPECT_FALSE(has_freenect);
#endif
#ifdef FF_HAVE_OPENNI2
  EXPECT_TRUE(has_oni);
#else
  EXPECT_FALSE(has_oni);
#endif
}

#ifdef FF_HAVE_FREENECT
TEST(LiveSources, FreenectWithoutDeviceIsAClearError) {
  // No Kinect is attached on test machines: opening must fail with a message, not crash.
  const std::string m = OpenError("freenect:0");
  EXPECT_NE(m.find("freenect:0"), std::string::npos) << m;
  EXPECT_NE(OpenError("freenect:abc").find("expected a device index"), std::string::npos);
}
#endif

#ifdef FF_HAVE_OPENNI2
TEST(LiveSources, OpenNI2WithoutFileOrDeviceIsAClearError) {
  EXPECT_NE(OpenError("oni:/no/such/file.oni").find("no such recording file"), std::string::npos);
  const std::string m = OpenError("oni:");
  EXPECT_NE(m.find("oni:"), std::string::npos) << m;
  EXPECT_FALSE(m.empty());
}
#endif

}  // namespace
}  // namespace ff
