// Uses ff::core from an installed Freeform: a pose round trip and a projection.
#include <cmath>
#include <cstdio>

#include "ff/core/intrinsics.h"
#include "ff/core/rigid3.h"

int main() {
  const ff::Intrinsics k(500, 500, 320, 240, 640, 480);
  const Eigen::Vector3f p(0.1f, -0.2f, 2.0f);
  const Eigen::Vector2f uv = k.project(p);
  const Eigen::Vector3f q = k.unproject(uv.x(), uv.y(), 2.0f);
  ff::Rigid3d::Vec6 xi;
  xi << 0.1, 0.2, 0.3, 0.01, -0.02, 0.03;
  const double err = (ff::Rigid3d::Exp(xi).Log() - xi).norm();
  if ((p - q).norm() > 1e-5f || err > 1e-9) {
    std::printf("consumer: FAILED\n");
    return 1;
  }
  std::printf("consumer: ok\n");
  return 0;
}
