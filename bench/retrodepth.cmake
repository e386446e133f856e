# RetroDepth: contour stereo (both passes) vs OpenCV's StereoSGBM on the same rectified
# 1024 x 512 IR pair (issue 7 target: >= 500 pairs/s of stereo + classification).
ff_add_benchmark(bench_retrodepth SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/retrodepth_bench.cc
                 DEPS ff::retrodepth opencv_calib3d)
