// Open3D 0.16 CPU baseline for the KinectFusion speed/accuracy benchmark (scripts/bench_fusion.sh).
//
// For each depth frame of a TUM RGB-D folder: frame-to-frame RGB-D odometry with the legacy
// open3d::pipelines::odometry::ComputeRGBDOdometry, then integration into a legacy
// ScalableTSDFVolume. Writes the trajectory (TUM format, world_from_cam, world = first camera)
// and a JSON with the timings.
//
// Standalone on purpose: it links only Open3D::Open3D and no Freeform library, and is built
// without -march=native. Debian's libOpen3D is built for generic x86-64, and Eigen types whose
// alignment differs between the two builds come back as garbage when passed across the boundary.
//
// Colour: the TUM copy we ship has colour for only the first 50 frames, and the legacy odometry
// has no depth-only mode (Color and Hybrid jacobians both need an intensity image). We give it a
// flat intensity image (every pixel 0.5) with RGBDOdometryJacobianFromHybridTerm: the photometric
// residual and its Jacobian (Sobel of a constant image) are then exactly zero, so the estimate is
// driven by the hybrid term's depth residual alone, i.e. depth-only projective ICP on the depth
// pyramid. (0.5 rather than 0 because Open3D normalises intensity by its mean.) A depth-derived
// grey image was rejected: it would only count the depth residual twice with a different weight.
//
// Conventions: ComputeRGBDOdometry(source, target) returns T with x_in_target = T * x_in_source.
// With source = current frame k and target = previous frame k-1 that is prev_cam_from_cur_cam, so
// world_from_cam_k = world_from_cam_{k-1} * T. ScalableTSDFVolume::Integrate takes the extrinsic
// cam_from_world = world_from_cam^-1.
#include <Eigen/Geometry>
#include <open3d/Open3D.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

namespace o3d = open3d;
using Clock = std::chrono::steady_clock;

// Everything the baseline is configured with; defaults follow our KinectFusion benchmark settings.
struct BaselineOptions {
  std::string tum_dir;
  std::string out_tum;
  std::string out_json;  // empty: no JSON
  int max_frames = 0;    // 0 = all frames

  // TUM fr1 (Kinect) calibrated intrinsics, pixels; depth PNG value / 5000 = metres.
  int width = 640, height = 480;
  double fx = 517.3, fy = 516.5, cx = 318.6, cy = 255.3;
  double depth_scale = 5000.0;

  // Depth beyond this is dropped for both odometry and integration, metres (Open3D's default
  // odometry depth_max).
  double depth_max_m = 4.0;
  // Odometry: Open3D defaults (iterations coarse -> fine, correspondence depth gap in metres).
  std::vector<int> iterations_per_level = {20, 10, 5};
  double depth_diff_max_m = 0.03;

  // TSDF: the same voxels and truncation as Freeform's defaults (a 2 m cube at 256^3 gives
  // 2/256 m voxels; truncation 2.5 cm).
  double voxel_length_m = 2.0 / 256.0;
  double sdf_trunc_m = 0.025;
  int volume_unit_resolution = 16;  // Open3D default (voxels per hashed block edge)
  int depth_sampling_stride = 4;    // Open3D default (pixels used to allocate blocks)
};

[[noreturn]] void Fail(const std::string& msg) {
  std::cerr << "open3d_baseline: " << msg << "\n";
  std::exit(2);
}

void PrintUsage() {
  std::cerr << "usage: open3d_baseline --tum DIR --out FILE.tum [--max-frames N] [--json FILE.json]\n"
            << "       open3d_baseline --read-ply FILE.ply\n"
               "  DIR holds depth.txt ('timestamp depth/<ts>.png' per line, '#' lines skipped)\n";
}

BaselineOptions ParseArgs(int argc, char** argv) {
  BaselineOptions o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) Fail("missing value after " + a);
      return argv[++i];
    };
    if (a == "--tum") {
      o.tum_dir = value();
    } else if (a == "--out") {
      o.out_tum = value();
    } else if (a == "--json") {
      o.out_json = value();
    } else if (a == "--max-frames") {
      const std::string v = value();
      char* end = nullptr;
      const long n = std::strtol(v.c_str(), &end, 10);
      if (end == v.c_str() || *end != '\0' || n < 0) Fail("--max-frames must be an integer >= 0, got '" + v + "'");
      o.max_frames = static_cast<int>(n);
    } else if (a == "--help" || a == "-h") {
      PrintUsage();
      std::exit(0);
    } else {
      PrintUsage();
      Fail("unknown argument '" + a + "'");
    }
  }
  if (o.tum_dir.empty() || o.out_tum.empty()) {
    PrintUsage();
    Fail("--tum and --out are required");
  }
  return o;
}

struct DepthEntry {
  std::string timestamp;  // kept as text so the output matches the input digits exactly
  std::string path;       // absolute or relative to the working directory
};

std::vector<DepthEntry> ReadDepthList(const std::string& dir, int max_frames) {
  const std::string list = dir + "/depth.txt";
  std::ifstream in(list);
  if (!in) Fail("cannot open " + list + " (is --tum a TUM RGB-D folder?)");
  std::vector<DepthEntry> entries;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream ss(line);
    DepthEntry e;
    std::string rel;
    if (!(ss >> e.timestamp >> rel)) Fail(list + ":" + std::to_string(line_no) + ": expected 'timestamp path'");
    char* end = nullptr;
    std::strtod(e.timestamp.c_str(), &end);
    if (end == e.timestamp.c_str() || *end != '\0')
      Fail(list + ":" + std::to_string(line_no) + ": bad timestamp '" + e.timestamp + "'");
    e.path = dir + "/" + rel;
    entries.push_back(e);
    if (max_frames > 0 && static_cast<int>(entries.size()) >= max_frames) break;
  }
  if (entries.empty()) Fail(list + " lists no depth frames");
  return entries;
}

// 16-bit depth PNG -> float metres (0 = invalid, beyond depth_max_m dropped).
std::shared_ptr<o3d::geometry::Image> LoadDepth(const DepthEntry& e, const BaselineOptions& o) {
  o3d::geometry::Image raw;
  if (!o3d::io::ReadImage(e.path, raw)) Fail("cannot read depth image " + e.path);
  if (raw.width_ != o.width || raw.height_ != o.height || raw.num_of_channels_ != 1 || raw.bytes_per_channel_ != 2) {
    std::ostringstream msg;
    msg << e.path << ": expected a " << o.width << "x" << o.height << " 16-bit single-channel PNG, got " << raw.width_
        << "x" << raw.height_ << " with " << raw.num_of_channels_ << " channel(s) of " << raw.bytes_per_channel_
        << " byte(s)";
    Fail(msg.str());
  }
  return raw.ConvertDepthToFloatImage(o.depth_scale, o.depth_max_m);
}

void WriteTumTrajectory(const std::string& path, const std::vector<std::string>& stamps,
                        const std::vector<Eigen::Matrix4d>& world_from_cam) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    if (!out) Fail("cannot write " + tmp);
    out << "# Open3D 0.16 legacy RGB-D odometry baseline: timestamp tx ty tz qx qy qz qw (world_from_cam)\n";
    out << std::fixed;
    for (size_t i = 0; i < stamps.size(); ++i) {
      const Eigen::Matrix4d& T = world_from_cam[i];
      Eigen::Quaterniond q(Eigen::Matrix3d(T.block<3, 3>(0, 0)));
      q.normalize();
      out << stamps[i] << std::setprecision(6) << " " << T(0, 3) << " " << T(1, 3) << " " << T(2, 3) << " "
          << std::setprecision(8) << q.x() << " " << q.y() << " " << q.z() << " " << q.w() << "\n";
    }
    if (!out) Fail("error writing " + tmp);
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) Fail("cannot rename " + tmp + " to " + path);
}

struct StageTimes {
  double decode_s = 0, odometry_s = 0, integration_s = 0;
};

void WriteJson(const std::string& path, const BaselineOptions& o, int frames, int odometry_failures,
               const StageTimes& t) {
  const double total_s = t.odometry_s + t.integration_s;
  const double fps = total_s > 0 ? frames / total_s : 0.0;
  const int odo_calls = frames > 1 ? frames - 1 : 0;
  std::ostringstream j;
  j << std::setprecision(10);
  j << "{\n"
    << "  \"method\": \"open3d-0.16 legacy ComputeRGBDOdometry (Hybrid jacobian, flat intensity) + "
       "ScalableTSDFVolume\",\n"
    << "  \"frames\": " << frames << ",\n"
    << "  \"odometry_failures\": " << odometry_failures << ",\n"
    << "  \"total_seconds\": " << total_s << ",\n"
    << "  \"fps\": " << fps << ",\n"
    << "  \"timed_stages\": [\"odometry\", \"integration\"],\n"
    << "  \"stage_mean_ms\": {\n"
    << "    \"odometry\": " << (odo_calls ? 1e3 * t.odometry_s / odo_calls : 0.0) << ",\n"
    << "    \"integration\": " << 1e3 * t.integration_s / frames << ",\n"
    << "    \"decode_untimed\": " << 1e3 * t.decode_s / frames << "\n"
    << "  },\n"
    << "  \"config\": {\n"
    << "    \"voxel_length_m\": " << o.voxel_length_m << ",\n"
    << "    \"sdf_trunc_m\": " << o.sdf_trunc_m << ",\n"
    << "    \"volume_unit_resolution\": " << o.volume_unit_resolution << ",\n"
    << "    \"depth_sampling_stride\": " << o.depth_sampling_stride << ",\n"
    << "    \"color_type\": \"NoColor\",\n"
    << "    \"depth_max_m\": " << o.depth_max_m << ",\n"
    << "    \"depth_diff_max_m\": " << o.depth_diff_max_m << ",\n"
    << "    \"iterations_per_level\": [";
  for (size_t i = 0; i < o.iterations_per_level.size(); ++i) j << (i ? ", " : "") << o.iterations_per_level[i];
  j << "],\n"
    << "    \"intrinsics\": {\"width\": " << o.width << ", \"height\": " << o.height << ", \"fx\": " << o.fx
    << ", \"fy\": " << o.fy << ", \"cx\": " << o.cx << ", \"cy\": " << o.cy << "}\n"
    << "  }\n"
    << "}\n";
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    if (!out) Fail("cannot write " + tmp);
    out << j.str();
    if (!out) Fail("error writing " + tmp);
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) Fail("cannot rename " + tmp + " to " + path);
}

double Seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

}  // namespace

// `open3d_baseline --read-ply FILE`: reads a mesh with Open3D's own PLY reader and prints its
// vertex and triangle counts as JSON (checks that Freeform's mesh.ply is readable elsewhere).
int ReadPlyWithOpen3D(const std::string& path) {
  o3d::geometry::TriangleMesh mesh;
  if (!o3d::io::ReadTriangleMesh(path, mesh) || mesh.vertices_.empty()) {
    std::cerr << "open3d_baseline: Open3D could not read a mesh from " << path << "\n";
    return 2;
  }
  std::cout << "{\"file\": \"" << path << "\", \"vertices\": " << mesh.vertices_.size()
            << ", \"triangles\": " << mesh.triangles_.size()
            << ", \"has_vertex_normals\": " << (mesh.HasVertexNormals() ? "true" : "false") << "}\n";
  return 0;
}

int main(int argc, char** argv) {
  if (argc == 3 && std::string(argv[1]) == "--read-ply") return ReadPlyWithOpen3D(argv[2]);
  const BaselineOptions o = ParseArgs(argc, argv);
  o3d::utility::SetVerbosityLevel(o3d::utility::VerbosityLevel::Error);
  const std::vector<DepthEntry> entries = ReadDepthList(o.tum_dir, o.max_frames);
  // Fail before minutes of work, not after, when an output cannot be written.
  for (const std::string& path : {o.out_tum, o.out_json}) {
    if (path.empty()) continue;
    const std::string tmp = path + ".tmp";
    if (!std::ofstream(tmp)) Fail("cannot write " + tmp);
    std::remove(tmp.c_str());
  }

  const o3d::camera::PinholeCameraIntrinsic intrinsic(o.width, o.height, o.fx, o.fy, o.cx, o.cy);
  const o3d::pipelines::odometry::RGBDOdometryJacobianFromHybridTerm jacobian;
  const o3d::pipelines::odometry::OdometryOption odo_option(o.iterations_per_level, o.depth_diff_max_m, 0.0,
                                                            o.depth_max_m);
  o3d::pipelines::integration::ScalableTSDFVolume volume(o.voxel_length_m, o.sdf_trunc_m,
                                                         o3d::pipelines::integration::TSDFVolumeColorType::NoColor,
                                                         o.volume_unit_resolution, o.depth_sampling_stride);

  // Flat intensity image shared by every frame (see the header comment).
  o3d::geometry::Image flat;
  flat.Prepare(o.width, o.height, 1, 4);
  for (int v = 0; v < o.height; ++v)
    for (int u = 0; u < o.width; ++u) *flat.PointerAt<float>(u, v) = 0.5f;

  std::vector<std::string> stamps;
  std::vector<Eigen::Matrix4d> world_from_cam;
  stamps.reserve(entries.size());
  world_from_cam.reserve(entries.size());
  StageTimes times;
  int failures = 0;
  std::unique_ptr<o3d::geometry::RGBDImage> prev;

  for (size_t k = 0; k < entries.size(); ++k) {
    const auto t0 = Clock::now();
    auto cur = std::make_unique<o3d::geometry::RGBDImage>(flat, *LoadDepth(entries[k], o));
    const auto t1 = Clock::now();
    times.decode_s += Seconds(t0, t1);

    Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();  // world = first camera
    if (prev) {
      bool ok = false;
      Eigen::Matrix4d prev_from_cur;
      Eigen::Matrix6d info;
      std::tie(ok, prev_from_cur, info) = o3d::pipelines::odometry::ComputeRGBDOdometry(
          *cur, *prev, intrinsic, Eigen::Matrix4d::Identity(), jacobian, odo_option);
      if (!ok || !prev_from_cur.allFinite()) {
        // Keep the previous pose (zero motion), as a tracker that lost the frame would.
        ++failures;
        prev_from_cur.setIdentity();
      }
      pose = world_from_cam.back() * prev_from_cur;
    }
    const auto t2 = Clock::now();
    volume.Integrate(*cur, intrinsic, pose.inverse());  // extrinsic = cam_from_world
    const auto t3 = Clock::now();
    if (prev) times.odometry_s += Seconds(t1, t2);
    times.integration_s += Seconds(t2, t3);

    stamps.push_back(entries[k].timestamp);
    world_from_cam.push_back(pose);
    prev = std::move(cur);

    const int done = static_cast<int>(k + 1);
    if (done % 50 == 0 || done == static_cast<int>(entries.size())) {
      const double busy = times.odometry_s + times.integration_s;
      std::fprintf(stderr, "open3d_baseline: %d/%zu frames, %.2f fps, t = [%.3f %.3f %.3f] m, %d odometry failures\n",
                   done, entries.size(), busy > 0 ? done / busy : 0.0, pose(0, 3), pose(1, 3), pose(2, 3),
                   failures);
    }
  }

  WriteTumTrajectory(o.out_tum, stamps, world_from_cam);
  const int frames = static_cast<int>(entries.size());
  if (!o.out_json.empty()) WriteJson(o.out_json, o, frames, failures, times);
  const double busy = times.odometry_s + times.integration_s;
  std::printf("open3d_baseline: %d frames, %.2f fps (odometry %.1f ms, integration %.1f ms per frame), %d "
              "odometry failures; trajectory in %s\n",
              frames, busy > 0 ? frames / busy : 0.0, frames > 1 ? 1e3 * times.odometry_s / (frames - 1) : 0.0,
              1e3 * times.integration_s / frames, failures, o.out_tum.c_str());
  return 0;
}
