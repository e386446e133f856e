// Render speed of the simulator on the built-in room, 640x480, along the default orbit:
// exact depth only, depth + labels + colour, the Kinect noise model, and a full SimSource frame
// (with a hand). Items per second = frames per second.
#include <benchmark/benchmark.h>

#include "ff/sim/camera_path.h"
#include "ff/sim/depth_camera.h"
#include "ff/sim/kinect_noise.h"
#include "ff/sim/raycast.h"
#include "ff/sim/scene.h"
#include "ff/sim/sim_source.h"

namespace {

using namespace ff;
using namespace ff::sim;

struct RoomRig {
  Scene scene = BuiltinScene("room");
  SceneTracer tracer{scene};
  DepthCamera camera{Intrinsics(525, 525, 319.5, 239.5, 640, 480)};
  CameraPath path = GenerateCameraPath(CameraPathOptions{}, 300, 30);
  RenderedView view;
};

void BM_RoomDepth(benchmark::State& state) {
  RoomRig rig;
  int i = 0;
  for (auto _ : state) {
    rig.camera.Render(rig.tracer, rig.path.keyframes()[i++ % 300].world_from_cam, rig.view, false);
    benchmark::DoNotOptimize(rig.view.depth.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_RoomDepth)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_RoomDepthColor(benchmark::State& state) {
  RoomRig rig;
  int i = 0;
  for (auto _ : state) {
    rig.camera.Render(rig.tracer, rig.path.keyframes()[i++ % 300].world_from_cam, rig.view, true);
    benchmark::DoNotOptimize(rig.view.color.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_RoomDepthColor)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_RoomDepthKinectNoise(benchmark::State& state) {
  RoomRig rig;
  Image<float> noisy;
  KinectNoiseScratch scratch;
  const KinectNoiseOptions options;
  int i = 0;
  for (auto _ : state) {
    const Rigid3d pose = rig.path.keyframes()[i % 300].world_from_cam;
    rig.camera.Render(rig.tracer, pose, rig.view, false);
    ApplyKinectNoise(rig.tracer, rig.camera, pose, rig.view, options, 1, i, noisy, scratch);
    ++i;
    benchmark::DoNotOptimize(noisy.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_RoomDepthKinectNoise)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_SimSourceDeskWithHand(benchmark::State& state) {
  SimSource source(ParseSimUri("desk?frames=100000&hand=generate"));
  Frame frame;
  for (auto _ : state) {
    source.Next(frame);
    benchmark::DoNotOptimize(frame.depth.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_SimSourceDeskWithHand)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
