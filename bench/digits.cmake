# Digits pipeline frames/s on one core (bench/digits_bench.cc): the whole Process() and its steps.
ff_add_benchmark(bench_digits SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/digits_bench.cc DEPS ff::digits)
