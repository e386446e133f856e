// Particle physics on the KinectFusion reconstruction of the simulated room (thesis 5.2.4):
//
//   build/bench/bench_particles [--benchmark_out=docs/bench/particles.json --benchmark_out_format=json]
//
// The room (`sim:room`, exact depth) is fused from its first 30 frames; its surface voxels
// become the static particles and 20,000 dynamic particles are dropped over the desk and the
// floor around it. Measured (S: sub-steps per Step(), 8 = ParticleOptions defaults, 7 = the same
// contacts with longer sub-steps, 4 = softer and cheaper; M: 0 = neighbour lists rebuilt every
// sub-step and no sleeping (the plain DEM), 1 = lists with the default skin, 2 = lists and
// sleeping (the defaults), 3 = the soft contact solver (ParticleOptions::Soft(): implicit soft
// contacts, 4 Jacobi iterations and a relax pass per sub-step, lists and sleeping) at S = 2
// sub-steps, spring 2500 (S = 4: spring 10000)):
//   BM_StaticExtraction       surface voxels of the fused volume -> static particles
//   BM_SetStatic              binning them into the physics grid (sort)
//   BM_PhysicsStep/S/M        one Step() (1/30 s of simulation) from 1.5 s after the drop, when
//                             the heap has landed but still moves (the busiest state)
//   BM_Drop/S/M               the first 10 s after the drop (300 Step()s: falling, landing,
//                             settling) as one run; counters split it into 0-2 s and 5-10 s
//   BM_HandSweep/S/M          2 s of a kinematic "hand" (a 60 x 10 cm patch of foreground
//                             points) sweeping through the settled heap on the desk at 0.4 m/s
//   BM_TrackingOnly           one sim frame through fusion::Pipeline (the reference)
//   BM_TrackingPlusPhysics/M/C  one frame through the Pipeline and one Step() (the default 8
//                             sub-steps; 2 for M = 3) per iteration over the 10 s drop window;
//                             C = 1 runs the Step() on a second thread while the Pipeline runs
//                             (both use both cores)
//   BM_TrackingPlusHand/M/C   the same over the hand sweep
// The physics benchmarks also report the wall milliseconds per Step() in each part of the
// sub-steps (step_rebin_ms, step_lists_ms, step_fast_ms, step_contact_ms, step_integrate_ms,
// step_other_ms: ParticleSystem::step_times()).
// Frames 30..89 are rendered once up front and replayed back and forth (30..89..30), so the
// camera moves continuously and rendering is not timed. Gravity is the scene's -z rotated
// into the fusion frame (the first camera's).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <benchmark/benchmark.h>

#include "ff/core/error.h"
#include "ff/io/png.h"
#include "ff/fusion/pipeline.h"
#include "ff/particles/particle_system.h"
#include "ff/particles/static_particles.h"
#include "ff/sim/sim_source.h"

namespace {

using namespace ff;
using Eigen::Vector3f;

constexpr int kFusedFrames = 30;
constexpr int kReplayFrames = 60;
constexpr int kDynamic = 20000;
const int kDefaultSubsteps = particles::ParticleOptions().substeps;
constexpr int kLandingSteps = 45;  // 1.5 s: the heap has landed and spread

struct Room {
  std::unique_ptr<fusion::Pipeline> pipeline;
  std::vector<Frame> replay;  // frames kFusedFrames.. (depth + calibration only)
  particles::ParticleOptions options;
  particles::StaticParticles statics;
  std::vector<Vector3f> spawn;  // dynamic particles, fusion frame
  Eigen::Matrix3f world_from_cam0 = Eigen::Matrix3f::Identity();  // scene (z-up) from fusion frame
  Vector3f cam0_origin_in_world = Vector3f::Zero();
  std::string error;
};

Room& GetRoom() {
  static Room room = [] {
    Room r;
    try {
      sim::SimSource source(sim::ParseSimUri("room?frames=90&noise=none&color=0"));
      r.pipeline = std::make_unique<fusion::Pipeline>(fusion::FusionOptions());
      Frame frame;
      for (int i = 0; source.Next(frame); ++i) {
        if (i < kFusedFrames) {
          r.pipeline->process(frame);
        } else {
          Frame f;
          f.index = frame.index;
          f.timestamp = frame.timestamp;
          f.depth = frame.depth;
          f.calibration = frame.calibration;
          r.replay.push_back(std::move(f));
        }
      }
      const fusion::TsdfVolume& volume = r.pipeline->volume();
      // The fusion frame is the first camera's: rotate the scene's gravity (z-up) into it.
      const Eigen::Matrix3f world_from_cam0 =
          source.world_from_cam(0).rotation_matrix().cast<float>();
      const Eigen::Vector3f cam0_origin_in_world = source.world_from_cam(0).translation().cast<float>();
      r.world_from_cam0 = world_from_cam0;
      r.cam0_origin_in_world = cam0_origin_in_world;
      r.options.gravity_mps2 = world_from_cam0.transpose() * Vector3f(0, 0, -9.81f);
      r.options.bounds_min_m = volume.origin();
      r.options.bounds_max_m = volume.origin() + volume.extent();
      r.options.max_dynamic = kDynamic;
      particles::ExtractStaticParticles(volume, r.pipeline->options().integration.truncation_m,
                                        particles::StaticExtractOptions(), r.statics);
      // A lattice of layers over the desk (top at z = 0.75, centred at (0, 0.6)) and the floor
      // around it, from 0.9 m up, kept where it lies inside the volume.
      const float spacing = 2.1f * r.options.radius_m;
      const Vector3f margin = Vector3f::Constant(2 * r.options.radius_m);
      for (int layer = 0; static_cast<int>(r.spawn.size()) < kDynamic && layer < 200; ++layer)
        for (float y = 0.1f; y <= 1.1f && static_cast<int>(r.spawn.size()) < kDynamic; y += spacing)
          for (float x = -0.8f; x <= 0.8f && static_cast<int>(r.spawn.size()) < kDynamic; x += spacing) {
            const Vector3f p_world(x + 0.1f * spacing * (layer % 2), y, 0.9f + layer * spacing);
            const Vector3f p = world_from_cam0.transpose() * (p_world - cam0_origin_in_world);
            if ((p.array() > r.options.bounds_min_m.array() + margin.array()).all() &&
                (p.array() < r.options.bounds_max_m.array() - margin.array()).all())
              r.spawn.push_back(p);
          }
      FF_CHECK(static_cast<int>(r.spawn.size()) == kDynamic, "only ", r.spawn.size(),
               " spawn points fit in the volume");
    } catch (const Error& e) {
      r.error = e.what();
    }
    return r;
  }();
  return room;
}

#define FF_NEED_ROOM(state)                \
  Room& room = GetRoom();                  \
  if (!room.error.empty()) {               \
    state.SkipWithError(room.error.c_str()); \
    return;                                \
  }

// Sub-steps per Step(): 8 = the ParticleOptions defaults, 7 = the same contacts with h = 4.8
// instead of 4.2 ms (still within Check()'s bounds); 4 = a softer, cheaper setting that keeps
// Check()'s stability bounds (spring 2500 1/s^2: a resting particle sinks 4 mm; terminal speed
// 0.45 m/s). Mode: 0 = plain DEM (lists rebuilt every sub-step, no sleeping), 1 = lists
// with the default skin, no sleeping, 2 = the defaults (lists and sleeping).
particles::ParticleOptions Configure(particles::ParticleOptions o, int substeps, int mode) {
  if (mode == 3) {
    const particles::ParticleOptions soft = particles::ParticleOptions::Soft();
    o.solver = soft.solver;
    o.iterations = soft.iterations;
    o.neighbour_skin_m = soft.neighbour_skin_m;
    o.substeps = substeps;
    // The same spring * h^2 (0.7) as Soft() at 2 sub-steps: 4 sub-steps take the explicit
    // defaults' spring (a resting particle sinks 1 mm instead of 4 mm).
    o.spring = soft.spring * static_cast<float>(substeps * substeps) / 4;
    return o;
  }
  o.substeps = substeps;  // 8 (the defaults) and 7: the defaults' contacts
  if (substeps == 4) {
    o.spring = 2500;
    o.damping = 12;
    o.shear = 2;
    o.max_speed_mps = 0.45f;
  }
  if (mode == 0) o.neighbour_skin_m = 0;
  if (mode <= 1) o.sleep_speed_mps = 0;
  return o;
}

// A system with the room's static particles and the heap, just dropped.
std::unique_ptr<particles::ParticleSystem> DroppedSystem(const Room& room, int substeps, int mode) {
  auto sys = std::make_unique<particles::ParticleSystem>(Configure(room.options, substeps, mode));
  sys->SetStatic(room.statics.positions);
  sys->AddDynamic(room.spawn, std::vector<Vector3f>(room.spawn.size(), Vector3f::Zero()));
  return sys;
}

// The same after it has landed.
std::unique_ptr<particles::ParticleSystem> LandedSystem(const Room& room, int substeps, int mode) {
  auto sys = DroppedSystem(room, substeps, mode);
  for (int s = 0; s < kLandingSteps; ++s) sys->Step();
  return sys;
}

// The "hand": a vertical 60 x 10 cm patch of points 1 cm apart across the desk (world y 0.3 to
// 0.9, z 0.76 to 0.86, just above the desk top at 0.75), at world x = x_world, in the fusion
// frame.
std::vector<Vector3f> HandPatch(const Room& room, float x_world) {
  std::vector<Vector3f> p;
  for (int j = 0; j <= 60; ++j)
    for (int k = 0; k <= 10; ++k)
      p.push_back(room.world_from_cam0.transpose() *
                  (Vector3f(x_world, 0.3f + 0.01f * j, 0.76f + 0.01f * k) - room.cam0_origin_in_world));
  return p;
}
constexpr int kSettleSteps = 300;   // 10 s after the drop: the heap has settled (and slept)
constexpr int kSweepSteps = 60;     // 2 s of hand sweep
constexpr float kSweepStart = -0.45f, kSweepSpeed = 0.4f;  // world x, m; m/s

// The heap 10 s after the drop, built once per configuration (copied per benchmark).
const particles::ParticleSystem& SettledSystem(const Room& room, int substeps, int mode) {
  static std::map<std::pair<int, int>, std::unique_ptr<particles::ParticleSystem>> cache;
  auto& sys = cache[{substeps, mode}];
  if (!sys) {
    sys = DroppedSystem(room, substeps, mode);
    for (int s = 0; s < kSettleSteps; ++s) sys->Step();
  }
  return *sys;
}

// Moves the hand to sweep step `s` (velocities from its previous position).
void MoveHand(const Room& room, int s, particles::ParticleSystem& sys) {
  sys.SetForeground(HandPatch(room, kSweepStart + kSweepSpeed * room.options.dt_s * s), room.options.dt_s);
}

double Ms(std::chrono::steady_clock::duration d) {
  return std::chrono::duration<double, std::milli>(d).count();
}

// CPU time of the whole process (all threads), ms: the work done, much less sensitive than
// wall time to other jobs on a shared machine.
double ProcessCpuMs() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) * 1e3 + static_cast<double>(t.tv_nsec) * 1e-6;
}

// With FF_PARTICLES_PNG=FILE set, BM_PhysicsStep/8/2 writes the final particle state seen from
// the tracked camera: the Phong-shaded model (raycast) with the dynamic particles drawn as
// shaded discs, occluded by the model where it is nearer (Figure 5.7 / 5.13 right).
void RenderParticles(const Room& room, const particles::ParticleSystem& sys, const std::string& path) {
  const Intrinsics& k = room.replay.front().calibration.depth;
  const Rigid3d& world_from_cam = room.pipeline->world_from_cam();
  fusion::ModelMaps maps;
  room.pipeline->RaycastModel(world_from_cam, k, maps);
  Image<Rgb8> image;
  fusion::ShadePhong(maps, image);
  Image<float> zbuf(k.width, k.height);
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) zbuf(x, y) = maps.depth(x, y) > 0 ? maps.depth(x, y) : 1e9f;
  const Rigid3d cam_from_world = world_from_cam.inverse();
  const float r = sys.options().radius_m;
  for (int n = 0; n < sys.num_dynamic(); ++n) {
    const Vector3f p = (cam_from_world * sys.position(n).cast<double>()).cast<float>();
    if (p.z() < 0.1f) continue;
    const Eigen::Vector2f c = k.project(p);
    const float rp = static_cast<float>(k.fx) * r / p.z();
    const int x0 = std::max(0, static_cast<int>(c.x() - rp)), x1 = std::min(k.width - 1, static_cast<int>(c.x() + rp));
    const int y0 = std::max(0, static_cast<int>(c.y() - rp)), y1 = std::min(k.height - 1, static_cast<int>(c.y() + rp));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const float dx = (x - c.x()) / rp, dy = (y - c.y()) / rp, d2 = dx * dx + dy * dy;
        if (d2 > 1) continue;
        const float nz = std::sqrt(1 - d2);  // sphere normal towards the camera
        const float z = p.z() - r * nz;
        if (z >= zbuf(x, y)) continue;
        zbuf(x, y) = z;
        const float shade = 0.25f + 0.75f * nz;
        image(x, y) = Rgb8{static_cast<uint8_t>(255 * shade), static_cast<uint8_t>(120 * shade),
                           static_cast<uint8_t>(30 * shade)};
      }
  }
  WritePngRgb(path, image);
}

void BM_StaticExtraction(benchmark::State& state) {
  FF_NEED_ROOM(state);
  const fusion::TsdfVolume& volume = room.pipeline->volume();
  particles::StaticParticles out;
  for (auto _ : state)
    particles::ExtractStaticParticles(volume, room.pipeline->options().integration.truncation_m,
                                      particles::StaticExtractOptions(), out);
  state.counters["static_particles"] = static_cast<double>(out.size());
  state.counters["occupied_bricks"] = static_cast<double>(volume.NumOccupiedBlocks());
}
BENCHMARK(BM_StaticExtraction)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_SetStatic(benchmark::State& state) {
  FF_NEED_ROOM(state);
  particles::ParticleSystem sys(room.options);
  int kept = 0;
  for (auto _ : state) kept = sys.SetStatic(room.statics.positions);
  state.counters["static_particles"] = kept;
}
BENCHMARK(BM_SetStatic)->Unit(benchmark::kMillisecond)->UseRealTime();

// Wall milliseconds per Step() in each part of the sub-steps (ParticleSystem::step_times(),
// summed since the system was made or its times were reset).
void StepTimeCounters(benchmark::State& state, const particles::ParticleSystem& sys) {
  const particles::StepTimes& t = sys.step_times();
  if (t.substeps == 0) return;
  const double steps = static_cast<double>(t.substeps) / sys.options().substeps;
  state.counters["step_rebin_ms"] = t.rebin_ms / steps;
  state.counters["step_lists_ms"] = t.lists_ms / steps;
  state.counters["step_fast_ms"] = t.fast_ms / steps;
  state.counters["step_contact_ms"] = t.contact_ms / steps;
  state.counters["step_integrate_ms"] = t.integrate_ms / steps;
  state.counters["step_other_ms"] = t.other_ms / steps;
}

void PhysicsCounters(benchmark::State& state, const particles::ParticleSystem& sys, int64_t steps,
                     int64_t rebuilds) {
  state.counters["steps/s"] = benchmark::Counter(static_cast<double>(steps), benchmark::Counter::kIsRate);
  const particles::ParticleStats st = sys.Stats();
  state.counters["dynamic"] = st.num_dynamic;
  state.counters["static"] = st.num_static;
  state.counters["substeps"] = sys.options().substeps;
  state.counters["asleep_at_end"] = st.num_asleep;
  state.counters["max_speed_mps"] = st.max_speed_mps;
  state.counters["rebuilds_per_step"] = static_cast<double>(rebuilds) / static_cast<double>(steps);
  StepTimeCounters(state, sys);
}

void BM_PhysicsStep(benchmark::State& state) {
  FF_NEED_ROOM(state);
  auto sys = LandedSystem(room, static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  sys->ResetStepTimes();
  const int64_t rebuilds0 = sys->neighbour_rebuilds();
  for (auto _ : state) sys->Step();
  const char* png = std::getenv("FF_PARTICLES_PNG");
  if (png && state.range(0) == kDefaultSubsteps && state.range(1) == 2)
    RenderParticles(room, *sys, png);
  PhysicsCounters(state, *sys, state.iterations(), sys->neighbour_rebuilds() - rebuilds0);
}
BENCHMARK(BM_PhysicsStep)->Args({8, 0})->Args({8, 1})->Args({8, 2})->Args({4, 2})->Args({2, 3})
    ->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->MinTime(3.0);

// One iteration = the 10 s after a drop (300 Step()s); per-phase milliseconds per step.
void BM_Drop(benchmark::State& state) {
  FF_NEED_ROOM(state);
  double early_ms = 0, late_ms = 0, early_cpu = 0, late_cpu = 0;
  int64_t steps = 0, rebuilds = 0;
  std::unique_ptr<particles::ParticleSystem> sys;
  for (auto _ : state) {
    state.PauseTiming();
    sys = DroppedSystem(room, static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    state.ResumeTiming();
    for (int s = 0; s < kSettleSteps; ++s) {
      const auto t0 = std::chrono::steady_clock::now();
      const double c0 = ProcessCpuMs();
      sys->Step();
      const double ms = Ms(std::chrono::steady_clock::now() - t0), cpu = ProcessCpuMs() - c0;
      if (s < 60) early_ms += ms, early_cpu += cpu;
      if (s >= 150) late_ms += ms, late_cpu += cpu;
    }
    steps += kSettleSteps;
    rebuilds += sys->neighbour_rebuilds();
  }
  const double runs = static_cast<double>(state.iterations());
  PhysicsCounters(state, *sys, steps, rebuilds);
  state.counters["ms_per_step_0_2s"] = early_ms / (60 * runs);
  state.counters["ms_per_step_5_10s"] = late_ms / (150 * runs);
  state.counters["cpu_ms_per_step_0_2s"] = early_cpu / (60 * runs);
  state.counters["cpu_ms_per_step_5_10s"] = late_cpu / (150 * runs);
}
BENCHMARK(BM_Drop)->Args({8, 0})->Args({8, 1})->Args({8, 2})->Args({7, 2})->Args({4, 2})
    ->Args({2, 3})->Args({4, 3})
    ->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->Iterations(1);

// One iteration = the 2 s hand sweep through the settled heap.
void BM_HandSweep(benchmark::State& state) {
  FF_NEED_ROOM(state);
  const particles::ParticleSystem& settled =
      SettledSystem(room, static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  int64_t steps = 0, rebuilds = 0;
  int most_awake = 0, asleep_before = settled.Stats().num_asleep;
  std::unique_ptr<particles::ParticleSystem> sys;
  for (auto _ : state) {
    state.PauseTiming();
    sys = std::make_unique<particles::ParticleSystem>(settled);
    sys->ResetStepTimes();
    const int64_t rebuilds0 = sys->neighbour_rebuilds();
    state.ResumeTiming();
    for (int s = 0; s < kSweepSteps; ++s) {
      MoveHand(room, s, *sys);
      sys->Step();
      state.PauseTiming();
      most_awake = std::max(most_awake, sys->num_dynamic() - sys->Stats().num_asleep);
      state.ResumeTiming();
    }
    steps += kSweepSteps;
    rebuilds += sys->neighbour_rebuilds() - rebuilds0;
  }
  PhysicsCounters(state, *sys, steps, rebuilds);
  state.counters["asleep_before"] = asleep_before;
  state.counters["most_awake"] = most_awake;
  state.counters["foreground"] = sys->num_foreground();
}
BENCHMARK(BM_HandSweep)->Args({8, 2})->Args({2, 3})
    ->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->Iterations(1);

// Frames kFusedFrames.. played forward then backward, so the camera path stays continuous.
const Frame& ReplayFrame(const Room& room, int64_t i) {
  const int n = static_cast<int>(room.replay.size());
  const int period = 2 * (n - 1);
  const int k = static_cast<int>(i % period);
  return room.replay[k < n ? k : period - k];
}

void BM_TrackingOnly(benchmark::State& state) {
  FF_NEED_ROOM(state);
  fusion::Pipeline pipeline = *room.pipeline;  // a copy: each benchmark starts from the fused model
  int64_t i = 0, lost = 0;
  fusion::StageTimes sum;
  double bricks_free = 0, bricks_swept = 0, quads_swept = 0;
  for (auto _ : state) {
    const fusion::FrameResult r = pipeline.process(ReplayFrame(room, i++));
    lost += r.tracking.state != fusion::TrackingState::kTracked;
    sum.preprocess_ms += r.times.preprocess_ms;
    sum.track_ms += r.times.track_ms;
    sum.integrate_ms += r.times.integrate_ms;
    sum.raycast_ms += r.times.raycast_ms;
    bricks_free += r.integration.bricks_free;
    bricks_swept += r.integration.bricks_swept;
    quads_swept += r.integration.quads_swept;
  }
  // Per frame: wall ms of the pipeline's stages, and how the integration treated the bricks.
  const double n = static_cast<double>(std::max<int64_t>(1, state.iterations()));
  state.counters["bricks_free"] = bricks_free / n;
  state.counters["bricks_swept"] = bricks_swept / n;
  state.counters["quads_swept"] = quads_swept / n;
  state.counters["preprocess_ms"] = sum.preprocess_ms / n;
  state.counters["track_ms"] = sum.track_ms / n;
  state.counters["integrate_ms"] = sum.integrate_ms / n;
  state.counters["raycast_ms"] = sum.raycast_ms / n;
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(state.iterations()),
                                                  benchmark::Counter::kIsRate);
  state.counters["lost_frames"] = static_cast<double>(lost);
}
BENCHMARK(BM_TrackingOnly)->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->Iterations(118);

// Tracking and physics per iteration: sequentially, or (concurrent) the Step() on a second
// thread while the Pipeline processes the frame. `before(i)` runs first (the hand's update).
template <typename Before>
void TrackAndStep(benchmark::State& state, fusion::Pipeline& pipeline, particles::ParticleSystem& sys,
                  bool concurrent, Before&& before) {
  const Room& room = GetRoom();
  int64_t i = 0, lost = 0;
  double pipeline_ms = 0, physics_ms = 0;
  const int64_t rebuilds0 = sys.neighbour_rebuilds();
  sys.ResetStepTimes();
  for (auto _ : state) {
    before(i);
    const Frame& frame = ReplayFrame(room, i++);
    fusion::FrameResult r;
    if (concurrent) {
      double step_ms = 0;
      std::thread physics([&] {
        const auto t0 = std::chrono::steady_clock::now();
        sys.Step();
        step_ms = Ms(std::chrono::steady_clock::now() - t0);
      });
      const auto t0 = std::chrono::steady_clock::now();
      r = pipeline.process(frame);
      pipeline_ms += Ms(std::chrono::steady_clock::now() - t0);
      physics.join();
      physics_ms += step_ms;
    } else {
      const auto t0 = std::chrono::steady_clock::now();
      r = pipeline.process(frame);
      const auto t1 = std::chrono::steady_clock::now();
      sys.Step();
      const auto t2 = std::chrono::steady_clock::now();
      pipeline_ms += Ms(t1 - t0);
      physics_ms += Ms(t2 - t1);
    }
    lost += r.tracking.state != fusion::TrackingState::kTracked;
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["iterations/s"] = benchmark::Counter(n, benchmark::Counter::kIsRate);
  state.counters["pipeline_ms"] = pipeline_ms / n;
  state.counters["physics_ms"] = physics_ms / n;
  state.counters["lost_frames"] = static_cast<double>(lost);
  state.counters["dynamic"] = sys.num_dynamic();
  state.counters["asleep_at_end"] = sys.Stats().num_asleep;
  state.counters["rebuilds_per_step"] = static_cast<double>(sys.neighbour_rebuilds() - rebuilds0) / n;
  StepTimeCounters(state, sys);
}

// The 10 s drop window with tracking (one iteration per frame: 300 iterations).
void BM_TrackingPlusPhysics(benchmark::State& state) {
  FF_NEED_ROOM(state);
  fusion::Pipeline pipeline = *room.pipeline;  // a copy: each benchmark starts from the fused model
  const int mode = static_cast<int>(state.range(0));
  auto sys = DroppedSystem(room, mode == 3 ? 2 : kDefaultSubsteps, mode);
  TrackAndStep(state, pipeline, *sys, state.range(1) != 0, [](int64_t) {});
}
BENCHMARK(BM_TrackingPlusPhysics)->Args({2, 0})->Args({2, 1})->Args({3, 0})->Args({3, 1})
    ->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->Iterations(kSettleSteps);

// The hand sweep with tracking (60 iterations).
void BM_TrackingPlusHand(benchmark::State& state) {
  FF_NEED_ROOM(state);
  fusion::Pipeline pipeline = *room.pipeline;
  const int mode = static_cast<int>(state.range(0));
  particles::ParticleSystem sys = SettledSystem(room, mode == 3 ? 2 : kDefaultSubsteps, mode);
  TrackAndStep(state, pipeline, sys, state.range(1) != 0,
               [&](int64_t i) { MoveHand(room, static_cast<int>(i), sys); });
}
BENCHMARK(BM_TrackingPlusHand)->Args({2, 0})->Args({2, 1})->Args({3, 0})->Args({3, 1})
    ->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->Iterations(kSweepSteps);

}  // namespace

BENCHMARK_MAIN();
