ff_add_library(core
  SOURCES depth_processing.cc intrinsics.cc rigid3.cc
  HEADERS depth_processing.h error.h image.h image_cv.h intrinsics.h mesh.h parallel.h rigid3.h timing.h
  DEPS Eigen3::Eigen OpenMP::OpenMP_CXX opencv_core)

ff_add_test(core_test
  SOURCES depth_processing_test.cc image_test.cc intrinsics_test.cc rigid3_test.cc
  DEPS ff::core)
