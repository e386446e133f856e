# Benchmarks: Google Benchmark programs (bench_*) and side-by-side baselines. Not run by ctest;
# `make bench` (scripts/bench.sh) runs them and writes figures under docs/.
if(NOT benchmark_FOUND)
  message(STATUS "Google Benchmark not found: benchmarks disabled")
  return()
endif()

# ff_add_benchmark(NAME SOURCES x.cc DEPS ff::fusion)
function(ff_add_benchmark name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} benchmark::benchmark)
  ff_set_flags(${name})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
endfunction()

file(GLOB _bench_parts ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
foreach(part ${_bench_parts})
  include(${part})
endforeach()
