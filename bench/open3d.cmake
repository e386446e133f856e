# Open3D 0.16 CPU baseline (legacy RGB-D odometry + ScalableTSDFVolume) for scripts/bench_fusion.sh.
# Deliberately outside ff_set_flags: no -march=native and no Freeform library, because Eigen
# objects crossing into Debian's generic-x86-64 libOpen3D must have the alignment it was built with.
find_package(Open3D QUIET)
if(Open3D_FOUND)
  add_executable(open3d_baseline ${CMAKE_CURRENT_SOURCE_DIR}/open3d_baseline.cc)
  target_link_libraries(open3d_baseline PRIVATE Open3D::Open3D)
  target_compile_features(open3d_baseline PRIVATE cxx_std_17)
  # Last on the command line, so it overrides the build type's -O3.
  target_compile_options(open3d_baseline PRIVATE -O2)
  set_target_properties(open3d_baseline PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
else()
  message(STATUS "Open3D not found: open3d_baseline (scripts/bench_fusion.sh) disabled")
endif()
