#include "ff/sensor/frame_source.h"

#include <algorithm>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "testing/testing.h"

namespace ff {
namespace {

std::string OpenError(const std::string& uri) {
  try {
    OpenSource(uri);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(FrameSource, BuiltInSchemes) {
  const std::vector<std::string> s = SourceSchemes();
  EXPECT_NE(std::find(s.begin(), s.end(), "tum"), s.end());
  EXPECT_NE(std::find(s.begin(), s.end(), "7scenes"), s.end());
  EXPECT_TRUE(std::is_sorted(s.begin(), s.end()));
}

TEST(FrameSource, UnknownSchemeListsKnownOnes) {
  const std::string m = OpenError("kinect9:/dev/x");
  EXPECT_NE(m.find("unknown source scheme 'kinect9'"), std::string::npos) << m;
  EXPECT_NE(m.find("tum"), std::string::npos) << m;
  EXPECT_NE(m.find("7scenes"), std::string::npos) << m;
}

TEST(FrameSource, MissingSchemeSuggestsTum) {
  const std::string m = OpenError("/work/data/fr1");
  EXPECT_NE(m.find("tum:/work/data/fr1"), std::string::npos) << m;
  EXPECT_NE(OpenError("").find("tum:DIR"), std::string::npos);
}

TEST(FrameSource, MissingFolderNamesIt) {
  EXPECT_NE(OpenError("tum:/no/such/dir").find("/no/such/dir: no such directory"), std::string::npos);
  EXPECT_NE(OpenError("7scenes:/no/such/dir").find("/no/such/dir"), std::string::npos);
}

TEST(FrameSource, QueryOptionsAreChecked) {
  FF_REQUIRE_SHARED_DATA(tum, "tum_fr1_xyz");
  EXPECT_NE(OpenError("tum:" + tum + "?depth_factr=5000").find("unknown key 'depth_factr'"), std::string::npos);
  EXPECT_NE(OpenError("tum:" + tum + "?depth_factor=-5").find("depth_factor must be positive"), std::string::npos);
  auto src = OpenSource("tum:" + tum + "?load_color=false");
  Frame f;
  ASSERT_TRUE(src->Next(f));
  EXPECT_FALSE(f.has_color());
}

TEST(FrameSource, RegisteredSchemeIsUsed) {
  RegisterSourceScheme("testnull", [](const std::string& loc) -> std::unique_ptr<FrameSource> {
    Fail("testnull got '", loc, "'");
  });
  EXPECT_EQ(OpenError("testnull:abc"), "testnull got 'abc'");
  EXPECT_THROW(RegisterSourceScheme("bad scheme", nullptr), Error);
}

}  // namespace
}  // namespace ff
