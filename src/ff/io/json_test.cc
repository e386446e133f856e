#include "ff/io/json.h"

#include <filesystem>

#include <gtest/gtest.h>

#include "ff/io/atomic_file.h"
#include "testing/testing.h"

namespace ff_json_test {

struct Inner {
  double radius_m = 0.5;  // test field
  int iterations = 10;    // test field
};
FF_JSON_OPTIONS(Inner, radius_m, iterations)

struct Options {
  double voxel_m = 0.01;     // test field
  int levels = 3;            // test field
  bool use_color = true;     // test field
  std::string name = "a";    // test field
  std::vector<int> iters = {10, 5, 4};  // test field
  Inner inner;               // nested options

  void Check() const {
    FF_CHECK(voxel_m > 0, "voxel_m must be positive, got ", voxel_m);
  }
};
FF_JSON_OPTIONS(Options, voxel_m, levels, use_color, name, iters, inner)

}  // namespace ff_json_test

namespace ff {
namespace {

using ff_json_test::Options;
using nlohmann::json;

std::string ErrorOf(const json& j) {
  try {
    OptionsFromJson<Options>(j, "opts.json");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(JsonOptions, DefaultsAndPartialObjects) {
  const Options o = OptionsFromJson<Options>(json::parse(R"({"levels": 5, "inner": {"iterations": 2}})"), "x");
  EXPECT_EQ(o.levels, 5);
  EXPECT_EQ(o.voxel_m, 0.01);
  EXPECT_EQ(o.inner.iterations, 2);
  EXPECT_EQ(o.inner.radius_m, 0.5);
  const Options e = OptionsFromJson<Options>(json::object(), "x");
  EXPECT_EQ(e.iters, (std::vector<int>{10, 5, 4}));
}

TEST(JsonOptions, RejectsUnknownKeys) {
  EXPECT_EQ(ErrorOf(json::parse(R"({"voxel": 0.02})")).rfind("opts.json: unknown key 'voxel'", 0), 0u)
      << ErrorOf(json::parse(R"({"voxel": 0.02})"));
  EXPECT_NE(ErrorOf(json::parse(R"({"inner": {"radius": 1}})")).find("unknown key 'inner.radius'"),
            std::string::npos);
}

TEST(JsonOptions, RejectsWrongTypesNamingTheKey) {
  EXPECT_NE(ErrorOf(json::parse(R"({"voxel_m": "big"})")).find("key 'voxel_m': expected a number"),
            std::string::npos);
  EXPECT_NE(ErrorOf(json::parse(R"({"levels": 2.5})")).find("key 'levels': expected an integer"),
            std::string::npos);
  EXPECT_NE(ErrorOf(json::parse(R"({"use_color": 1})")).find("key 'use_color'"), std::string::npos);
  EXPECT_NE(ErrorOf(json::parse(R"({"name": 3})")).find("key 'name'"), std::string::npos);
  EXPECT_NE(ErrorOf(json::parse(R"({"iters": [1, "x"]})")).find("key 'iters[1]'"), std::string::npos);
  EXPECT_NE(ErrorOf(json::parse(R"({"inner": 3})")).find("key 'inner'"), std::string::npos);
  EXPECT_NE(ErrorOf(json::parse(R"([1, 2])")).find("expected a JSON object"), std::string::npos);
  // Integral floats are fine for integers.
  EXPECT_EQ(ErrorOf(json::parse(R"({"levels": 4.0})")), "");
}

TEST(JsonOptions, RunsCheck) {
  const std::string m = ErrorOf(json::parse(R"({"voxel_m": -1})"));
  EXPECT_NE(m.find("opts.json: voxel_m must be positive"), std::string::npos) << m;
}

TEST(JsonOptions, FileRoundTrip) {
  const std::string dir = testing::ScratchDir("json_rt");
  Options o;
  o.voxel_m = 0.004;
  o.name = "kitchen";
  o.inner.iterations = 7;
  SaveOptionsJson(dir + "/o.json", o);
  const Options b = LoadOptionsJson<Options>(dir + "/o.json");
  EXPECT_EQ(b.voxel_m, 0.004);
  EXPECT_EQ(b.name, "kitchen");
  EXPECT_EQ(b.inner.iterations, 7);
  WriteTextFileAtomic(dir + "/typo.json", R"({"voxel_mm": 4})");
  try {
    LoadOptionsJson<Options>(dir + "/typo.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()).rfind(dir + "/typo.json: unknown key 'voxel_mm'", 0), 0u) << e.what();
  }
}

TEST(JsonFile, MissingAndMalformed) {
  const std::string dir = testing::ScratchDir("json_bad");
  try {
    ReadJsonFile(dir + "/missing.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("missing.json: no such file"), std::string::npos);
  }
  WriteTextFileAtomic(dir + "/bad.json", "{\"a\": 1,\n  \"b\": }\n");
  try {
    ReadJsonFile(dir + "/bad.json");
    FAIL();
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("bad.json: malformed JSON"), std::string::npos) << m;
    EXPECT_NE(m.find("line 2"), std::string::npos) << m;
  }
  WriteJsonFile(dir + "/w.json", json{{"k", 1}});
  EXPECT_EQ(ReadJsonFile(dir + "/w.json")["k"], 1);
}

}  // namespace
}  // namespace ff
