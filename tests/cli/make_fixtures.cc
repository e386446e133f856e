// Writes the bad (and a few good) inputs the CLI tests feed to `freeform`, into one scratch
// folder: corrupt / truncated / wrong-size PNGs in otherwise valid TUM folders, empty and
// malformed list files, valid and malformed trajectories. Usage: ff_cli_fixtures DIR
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>

#include "ff/core/error.h"
#include "ff/io/atomic_file.h"
#include "ff/io/png.h"
#include "ff/io/trajectory.h"

namespace {

namespace fs = std::filesystem;

// A TUM folder with `n` depth frames of size w x h (1 m everywhere) and a depth.txt.
void TumFolder(const std::string& dir, int n, int w, int h) {
  ff::EnsureDirectory(dir + "/depth");
  ff::Image<uint16_t> d(w, h, uint16_t{5000});
  std::string list = "# depth maps\n";
  for (int i = 0; i < n; ++i) {
    char name[64];
    std::snprintf(name, sizeof(name), "depth/%d.000000.png", 10 + i);
    ff::WritePng16(dir + "/" + name, d);
    list += std::to_string(10 + i) + ".000000 " + name + "\n";
  }
  ff::WriteTextFileAtomic(dir + "/depth.txt", list);
}

ff::Trajectory Circle(double t0, int n) {
  ff::Trajectory t;
  for (int i = 0; i < n; ++i) {
    const double s = i * 0.05;
    t.push_back({t0 + s, ff::Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(s, Eigen::Vector3d::UnitY())),
                                     Eigen::Vector3d(std::cos(s), 0.1 * s, std::sin(s)))});
  }
  return t;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: ff_cli_fixtures DIR\n");
    return 2;
  }
  try {
    const std::string root = argv[1];
    fs::remove_all(root);
    ff::EnsureDirectory(root);

    TumFolder(root + "/tum_ok", 3, 640, 480);

    TumFolder(root + "/tum_truncated", 2, 640, 480);
    const std::string png = root + "/tum_truncated/depth/11.000000.png";
    const std::string bytes = ff::ReadTextFile(png);
    ff::WriteTextFileAtomic(png, bytes.substr(0, bytes.size() / 3));

    TumFolder(root + "/tum_textpng", 1, 640, 480);
    ff::WriteTextFileAtomic(root + "/tum_textpng/depth/10.000000.png", "not a png at all\n");

    TumFolder(root + "/tum_wrongsize", 1, 320, 240);

    TumFolder(root + "/tum_empty", 1, 640, 480);
    ff::WriteTextFileAtomic(root + "/tum_empty/depth.txt", "");

    TumFolder(root + "/tum_malformed", 1, 640, 480);
    ff::WriteTextFileAtomic(root + "/tum_malformed/depth.txt",
                            "10.000000 depth/10.000000.png\nthis line is garbage\n");

    ff::EnsureDirectory(root + "/traj");
    ff::WriteTumTrajectory(root + "/traj/gt.txt", Circle(100.0, 200));
    ff::WriteTumTrajectory(root + "/traj/est_other_clock.txt", Circle(5000.0, 200));
    ff::WriteTextFileAtomic(root + "/traj/gt_bad.txt", "# header\n100.0 0 0 0 0 0 0 1\n100.1 0 0 zero 0 0 0 1\n");
    ff::WriteTextFileAtomic(root + "/traj/empty.txt", "");
  } catch (const ff::Error& e) {
    std::fprintf(stderr, "ff_cli_fixtures: %s\n", e.what());
    return 1;
  }
  return 0;
}
