// Per-stage profile of the KinectFusion pipeline on real frames (TUM fr1/xyz), with the
// machine's memory bandwidth measured in the same run as the reference for the GB/s figures.
//
//   build/bench/bench_fusion [--benchmark_format=json]
//
// The model is built from the first 60 frames; each stage then runs on frame 60. Counters:
// pixels/s, voxels/s, and bytes/s (integration reads and writes 4 bytes per visited voxel).
#include <cstdlib>
#include <cstring>
#include <memory>
#include <vector>

#include <benchmark/benchmark.h>

#include "ff/core/error.h"
#include "ff/fusion/pipeline.h"
#include "ff/sensor/frame_source.h"

namespace {

using namespace ff;
using namespace ff::fusion;

struct Fixture {
  std::unique_ptr<Pipeline> pipeline;
  std::vector<Frame> frames;
  Frame probe;
  std::string error;
};

Fixture& Get() {
  static Fixture f = [] {
    Fixture fx;
    const char* env = std::getenv("FF_SHARED_DATA");
    const std::string dir = std::string(env ? env : FF_DEFAULT_SHARED_DATA) + "/tum_fr1_xyz";
    try {
      auto source = OpenSource("tum:" + dir);
      fx.pipeline = std::make_unique<Pipeline>(FusionOptions());
      Frame frame;
      for (int i = 0; i < 120 && source->Next(frame); ++i) {
        if (i <= 60) fx.pipeline->process(frame);
        if (i == 60) fx.probe = frame;
        if (i >= 60) fx.frames.push_back(frame);
      }
    } catch (const Error& e) {
      fx.error = e.what();
    }
    return fx;
  }();
  return f;
}

#define FF_NEED_DATA(state)                          \
  Fixture& fx = Get();                               \
  if (!fx.error.empty()) {                           \
    state.SkipWithError(fx.error.c_str());           \
    return;                                          \
  }

// The probe frame's measurement pyramid, as the pipeline's step 1 makes it.
DepthPyramid ConvertProbe(const Fixture& fx) {
  const FusionOptions& o = fx.pipeline->options();
  DepthConverter converter;
  DepthPyramid pyramid;
  converter.Convert(fx.probe.depth, fx.probe.calibration.depth, o.depth, o.tracking.base_level,
                    static_cast<int>(o.tracking.iterations.size()), pyramid);
  return pyramid;
}

void BM_MemoryBandwidthCopy(benchmark::State& state) {
  // Reference: a 256 MiB memcpy, counted as read + write bytes.
  const std::size_t n = 256u << 20;
  std::vector<char> a(n, 1), b(n, 0);
  for (auto _ : state) {
    std::memcpy(b.data(), a.data(), n);
    benchmark::DoNotOptimize(b.data());
    benchmark::ClobberMemory();
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) * 2 * n);
}
BENCHMARK(BM_MemoryBandwidthCopy)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_DepthConversion(benchmark::State& state) {
  FF_NEED_DATA(state);
  DepthConverter converter;
  DepthPyramid pyramid;
  const FusionOptions o;
  for (auto _ : state)
    converter.Convert(fx.probe.depth, fx.probe.calibration.depth, o.depth, o.tracking.base_level,
                      3, pyramid);
  state.counters["pixels/s"] = benchmark::Counter(
      static_cast<double>(fx.probe.depth.size()) * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_DepthConversion)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_IcpIteration(benchmark::State& state) {
  FF_NEED_DATA(state);
  const FusionOptions& o = fx.pipeline->options();
  const DepthPyramid pyramid = ConvertProbe(fx);
  const int l = o.tracking.base_level;
  for (auto _ : state) {
    IcpSystem sys = BuildIcpSystem(pyramid.vertices[l], pyramid.normals[l],
                                   fx.pipeline->world_from_cam(), fx.pipeline->model(),
                                   o.tracking.max_distance_m, 0.94f);
    benchmark::DoNotOptimize(sys);
  }
  state.counters["pixels/s"] = benchmark::Counter(
      static_cast<double>(pyramid.vertices[l].size()) * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_IcpIteration)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_TrackCamera(benchmark::State& state) {
  FF_NEED_DATA(state);
  const FusionOptions& o = fx.pipeline->options();
  const DepthPyramid pyramid = ConvertProbe(fx);
  for (auto _ : state) {
    TrackingResult r = TrackCamera(pyramid, fx.pipeline->model(), fx.pipeline->world_from_cam(),
                                   fx.pipeline->world_from_cam(), o.tracking);
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_TrackCamera)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Integrate(benchmark::State& state) {
  FF_NEED_DATA(state);
  const FusionOptions& o = fx.pipeline->options();
  const DepthPyramid& m = fx.pipeline->measurement();
  TsdfVolume volume = fx.pipeline->volume();  // a copy: the benchmark keeps fusing into it
  std::size_t visited = 0;
  IntegrationStats s;
  for (auto _ : state) {
    s = IntegrateDepth(m.raw, m.intrinsics[0], fx.pipeline->world_from_cam(), m.max_depth_m,
                       o.integration, volume);
    visited = s.voxels_visited;
  }
  state.counters["voxels_visited"] = static_cast<double>(visited);
  state.counters["bricks_untouched"] = static_cast<double>(s.bricks_untouched);
  state.counters["bricks_free"] = static_cast<double>(s.bricks_free);
  state.counters["bricks_swept"] = static_cast<double>(s.bricks_swept);
  state.counters["voxels/s"] = benchmark::Counter(static_cast<double>(visited) * state.iterations(),
                                                  benchmark::Counter::kIsRate);
  state.SetBytesProcessed(static_cast<int64_t>(visited) * 8 * state.iterations());
}
BENCHMARK(BM_Integrate)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Raycast(benchmark::State& state) {
  FF_NEED_DATA(state);
  const FusionOptions& o = fx.pipeline->options();
  const Intrinsics k = fx.pipeline->measurement().intrinsics[o.tracking.base_level];
  ModelMaps maps;
  for (auto _ : state) fx.pipeline->RaycastModel(fx.pipeline->world_from_cam(), k, maps);
  state.counters["rays/s"] = benchmark::Counter(static_cast<double>(k.width) * k.height * state.iterations(),
                                                benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Raycast)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_RaycastTracking(benchmark::State& state) {
  FF_NEED_DATA(state);
  // The per-frame raycast as the pipeline runs it: rays start 15 cm before the nearer of the
  // live depth and the previous raycast.
  const FusionOptions& o = fx.pipeline->options();
  const int l = o.tracking.base_level;
  const Intrinsics k = fx.pipeline->measurement().intrinsics[l];
  Image<float> hint;
  ComputeRaycastHint(fx.pipeline->measurement().depth[l], fx.pipeline->model().depth, hint);
  ModelMaps maps;
  for (auto _ : state)
    Raycast(fx.pipeline->volume(), k, fx.pipeline->world_from_cam(), o.integration.truncation_m,
            o.raycast, maps, &hint);
  state.counters["rays/s"] = benchmark::Counter(static_cast<double>(k.width) * k.height * state.iterations(),
                                                benchmark::Counter::kIsRate);
}
BENCHMARK(BM_RaycastTracking)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_PipelineFrame(benchmark::State& state) {
  FF_NEED_DATA(state);
  // Whole frames, continuing the sequence from frame 61 (the pipeline keeps its state).
  std::size_t i = 1;
  for (auto _ : state) {
    FrameResult r = fx.pipeline->process(fx.frames[i]);
    benchmark::DoNotOptimize(r);
    i = i + 1 < fx.frames.size() ? i + 1 : 1;
  }
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(state.iterations()),
                                                  benchmark::Counter::kIsRate);
}
BENCHMARK(BM_PipelineFrame)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(59);

}  // namespace

BENCHMARK_MAIN();
