# Particle physics on the fused simulated room (bench/particles_bench.cc; issue target: >= 20,000
# dynamic particles at >= 30 steps/s on 2 cores while tracking runs).
ff_add_benchmark(bench_particles SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/particles_bench.cc
                 DEPS ff::particles ff::fusion ff::sim)
