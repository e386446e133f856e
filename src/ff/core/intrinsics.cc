#include "ff/core/intrinsics.h"

#include <cmath>
#include <sstream>

#include "ff/core/error.h"
#include "ff/core/parallel.h"

namespace ff {

void Intrinsics::Check() const {
  FF_CHECK(std::isfinite(fx) && std::isfinite(fy) && fx > 0 && fy > 0,
           "intrinsics: focal lengths must be positive, got fx=", fx, " fy=", fy);
  FF_CHECK(std::isfinite(cx) && std::isfinite(cy), "intrinsics: principal point is not finite");
  FF_CHECK(width > 0 && height > 0, "intrinsics: image size must be positive, got ", width, "x",
           height);
}

Intrinsics Intrinsics::level(int n) const {
  Intrinsics out = *this;
  for (int i = 0; i < n; ++i) {
    out.fx *= 0.5;
    out.fy *= 0.5;
    out.cx = (out.cx + 0.5) * 0.5 - 0.5;
    out.cy = (out.cy + 0.5) * 0.5 - 0.5;
    out.width /= 2;
    out.height /= 2;
  }
  return out;
}

Eigen::Vector2d Intrinsics::Distort(const Eigen::Vector2d& xy) const {
  const Distortion& d = distortion;
  const double x = xy.x(), y = xy.y();
  const double r2 = x * x + y * y;
  const double radial = 1 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
  return {x * radial + 2 * d.p1 * x * y + d.p2 * (r2 + 2 * x * x),
          y * radial + d.p1 * (r2 + 2 * y * y) + 2 * d.p2 * x * y};
}

Eigen::Vector2d Intrinsics::Undistort(const Eigen::Vector2d& xy_distorted) const {
  const Distortion& d = distortion;
  Eigen::Vector2d xy = xy_distorted;
  for (int i = 0; i < 20; ++i) {
    const double x = xy.x(), y = xy.y();
    const double r2 = x * x + y * y;
    const double radial = 1 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
    const double dx = 2 * d.p1 * x * y + d.p2 * (r2 + 2 * x * x);
    const double dy = d.p1 * (r2 + 2 * y * y) + 2 * d.p2 * x * y;
    xy = {(xy_distorted.x() - dx) / radial, (xy_distorted.y() - dy) / radial};
  }
  return xy;
}

void Intrinsics::UndistortMaps(Image<float>& map_x, Image<float>& map_y) const {
  Check();
  map_x.resize(width, height);
  map_y.resize(width, height);
  ParallelFor(0, height, [&](int v) {
    for (int u = 0; u < width; ++u) {
      const Eigen::Vector2d xy((u - cx) / fx, (v - cy) / fy);
      const Eigen::Vector2d d = Distort(xy);
      map_x(u, v) = static_cast<float>(d.x() * fx + cx);
      map_y(u, v) = static_cast<float>(d.y() * fy + cy);
    }
  });
}

std::string Intrinsics::ToString() const {
  std::ostringstream s;
  s << "fx=" << fx << " fy=" << fy << " cx=" << cx << " cy=" << cy << " size=" << width << "x"
    << height;
  if (!distortion.is_zero()) {
    s << " k1=" << distortion.k1 << " k2=" << distortion.k2 << " p1=" << distortion.p1
      << " p2=" << distortion.p2 << " k3=" << distortion.k3;
  }
  return s.str();
}

}  // namespace ff
