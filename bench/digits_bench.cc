// Digits pipeline speed on one core (thesis 7.4-7.7): 60 cycles of the built-in posture sequence
// are rendered once through the noisy simulated sensor; each benchmark then loops over them.
//
//   OMP_NUM_THREADS=1 OMP_WAIT_POLICY=passive build/bench/bench_digits [--benchmark_format=json]
//
// Counters: frames/s (one frame = one 3-image illumination cycle, i.e. 30 Hz of the camera).
#include <algorithm>
#include <array>
#include <chrono>
#include <memory>
#include <vector>

#include <benchmark/benchmark.h>
#include <omp.h>

#include "ff/digits/digits_job.h"
#include "ff/sim/raycast.h"

namespace {

using namespace ff;
using namespace ff::digits;

struct Fixture {
  SimulatedCalibration calibration;
  std::vector<sim::DigitsFrames> frames;
  std::unique_ptr<DigitsPipeline> pipeline;
};

Fixture& Get() {
  static Fixture f = [] {
    Fixture fx;
    const sim::DigitsSensorOptions sensor_options;
    const sim::HandSequence seq = BuiltinDigitsSequence(2.0, 1);
    fx.calibration = CalibrateSimulatedDevice(sensor_options, seq.shape);
    sim::Scene scene = sim::DigitsBackgroundScene();
    sim::SceneTracer tracer(scene);
    sim::DigitsSensor sensor(sensor_options);
    for (std::size_t i = 0; i < seq.keyframes.size(); ++i) {
      const sim::HandPose& pose = seq.keyframes[i].pose;
      const sim::HandSurface surface = sim::BuildHandSurface(seq.shape, sim::ForwardKinematics(seq.shape, pose));
      tracer.SetHand(&surface);
      fx.frames.emplace_back();
      sensor.Render(tracer, pose.world_from_hand, 1, static_cast<int64_t>(i), seq.keyframes[i].t, fx.frames.back());
    }
    fx.pipeline = std::make_unique<DigitsPipeline>(fx.calibration.calibration, DigitsOptions());
    return fx;
  }();
  return f;
}

void BM_DigitsPipeline(benchmark::State& state) {
  omp_set_num_threads(1);
  Fixture& fx = Get();
  std::size_t i = 0;
  for (auto _ : state) {
    const DigitsResult& r = fx.pipeline->Process(fx.frames[i++ % fx.frames.size()]);
    benchmark::DoNotOptimize(r.pinch);
  }
  state.counters["frames_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_DigitsPipeline)->Unit(benchmark::kMicrosecond);

// Steps 1-6 (images to features) without the kinematics.
void BM_DigitsImageSteps(benchmark::State& state) {
  Fixture& fx = Get();
  const DigitsCalibration& cal = fx.calibration.calibration;
  const DigitsOptions o;
  const SeamPrior& prior = fx.pipeline->seam_prior();
  Image<uint8_t> laser, led, mask;
  Image<float> small;
  SeamScratch ss;
  Seams seams;
  LaserScratch ls;
  FingertipScratch ts;
  std::array<LaserPoint, kNumDigits> points;
  std::vector<Fingertip> tips;
  // Per-step timers (wall time, microseconds per frame): the profile of steps 1-6.
  using Clock = std::chrono::steady_clock;
  std::array<double, 6> step_s{};
  auto lap = [](Clock::time_point& t) {
    const Clock::time_point now = Clock::now();
    const double s = std::chrono::duration<double>(now - t).count();
    t = now;
    return s;
  };
  std::size_t i = 0;
  for (auto _ : state) {
    const sim::DigitsFrames& f = fx.frames[i++ % fx.frames.size()];
    Clock::time_point t = Clock::now();
    SubtractAmbient(f.ambient, f.laser, f.led, laser, led);
    step_s[0] += lap(t);
    DownsampleLed(led, o.segmentation.factor, small);
    step_s[1] += lap(t);
    const std::vector<Valley> valleys = FindValleys(small, o.segmentation, mask);
    step_s[2] += lap(t);
    CarveSeams(small, valleys, prior, o.segmentation, ss, seams);
    step_s[3] += lap(t);
    DetectLaserPoints(laser, seams, prior, o.segmentation.factor, cal.intrinsics, cal.laser_plane,
                      cal.laser_origin_cam, &fx.pipeline->models(), o.laser, ls, points);
    step_s[4] += lap(t);
    DetectFingertips(small, mask, seams, prior, &points, o.segmentation.factor, cal.intrinsics, cal.led_k_dn_m2,
                     o.fingertips, ts, tips);
    step_s[5] += lap(t);
    benchmark::DoNotOptimize(tips.data());
  }
  state.counters["frames_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  const char* names[6] = {"us_ambient", "us_downsample", "us_valleys", "us_seams", "us_laser", "us_fingertips"};
  const double n = std::max<double>(1.0, static_cast<double>(state.iterations()));
  for (int k = 0; k < 6; ++k) state.counters[names[k]] = 1e6 * step_s[k] / n;
}
BENCHMARK(BM_DigitsImageSteps)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
