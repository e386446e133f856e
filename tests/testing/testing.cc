#include "testing/testing.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>

namespace ff::testing {

namespace fs = std::filesystem;

std::string SharedDataPath(const std::string& sub) {
  const char* env = std::getenv("FF_SHARED_DATA");
  fs::path root = env != nullptr ? fs::path(env) : fs::path(FF_DEFAULT_SHARED_DATA);
  const fs::path p = root / sub;
  std::error_code ec;
  if (!fs::is_directory(p, ec)) return "";
  return fs::absolute(p).lexically_normal().string();
}

std::string ScratchDir(const std::string& name) {
  const char* env = std::getenv("FF_BINARY_DIR");
  fs::path root = env != nullptr ? fs::path(env) / "test_scratch" : fs::temp_directory_path() / "ff_test";
  const fs::path p = root / name;
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

double RotationErrorDeg(const Rigid3d& a, const Rigid3d& b) {
  return (a.inverse() * b).angle() * 180.0 / M_PI;
}

double TranslationErrorMm(const Rigid3d& a, const Rigid3d& b) {
  return (a.translation() - b.translation()).norm() * 1000.0;
}

::testing::AssertionResult PoseNear(const Rigid3d& expected, const Rigid3d& actual, double deg,
                                    double mm) {
  const double r = RotationErrorDeg(expected, actual);
  const double t = TranslationErrorMm(expected, actual);
  if (r <= deg && t <= mm) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "pose differs by " << r << " deg (tol " << deg << ") and "
                                       << t << " mm (tol " << mm << ")";
}

}  // namespace ff::testing
