# Simulator benchmarks: render speed of the built-in room (issue 4 target: >= 60 frames/s of
# 640x480 exact depth on 2 cores).
ff_add_benchmark(bench_sim SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/sim_bench.cc DEPS ff::sim)
