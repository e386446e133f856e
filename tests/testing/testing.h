// Test helpers: where the shared real data lives, and geometric matchers with separate
// rotation (degrees) and translation (millimetres) tolerances.
#pragma once

#include <string>

#include <gtest/gtest.h>

#include "ff/core/rigid3.h"

namespace ff::testing {

/// Absolute path of ../shared/data/<sub> when that folder exists, else "".
std::string SharedDataPath(const std::string& sub);

/// A fresh, empty scratch directory for one test (under the build tree).
std::string ScratchDir(const std::string& name);

/// Rotation angle between two poses, degrees; translation distance, millimetres.
double RotationErrorDeg(const Rigid3d& a, const Rigid3d& b);
double TranslationErrorMm(const Rigid3d& a, const Rigid3d& b);

::testing::AssertionResult PoseNear(const Rigid3d& expected, const Rigid3d& actual, double deg,
                                    double mm);

}  // namespace ff::testing

/// Skips the current test with a visible reason when ../shared/data/<sub> is absent.
#define FF_REQUIRE_SHARED_DATA(var, sub)                                         \
  const std::string var = ::ff::testing::SharedDataPath(sub);                    \
  if (var.empty()) GTEST_SKIP() << "shared data folder '" << (sub)               \
                                << "' not found (set FF_SHARED_DATA); skipping"

#define FF_EXPECT_POSE_NEAR(expected, actual, deg, mm) \
  EXPECT_TRUE(::ff::testing::PoseNear((expected), (actual), (deg), (mm)))
