# Per-stage benchmark of the KinectFusion pipeline (bench/fusion_bench.cc).
ff_add_benchmark(bench_fusion SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/fusion_bench.cc DEPS ff::fusion)
target_compile_definitions(bench_fusion PRIVATE
  FF_DEFAULT_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data")
