# ff::sensor: Frame, the FrameSource registry (`scheme:location`), dataset replay sources and,
# when found at configure time, live Kinect v1 (libfreenect) and OpenNI2 sources.
set(_sensor_sources dataset_sources.cc frame_source.cc source_summary.cc)
set(_sensor_private opencv_imgcodecs)
set(_sensor_defs)
# Imported pkg-config targets are not exported: link them in the build tree and name the
# resolved libraries for installed consumers of the static library.
if(FREENECT_FOUND)
  list(APPEND _sensor_sources freenect_source.cc)
  list(APPEND _sensor_private $<BUILD_INTERFACE:PkgConfig::FREENECT>)
  foreach(_lib IN LISTS FREENECT_LINK_LIBRARIES)
    list(APPEND _sensor_private $<INSTALL_INTERFACE:${_lib}>)
  endforeach()
  list(APPEND _sensor_defs FF_HAVE_FREENECT=1)
endif()
if(OPENNI2_FOUND)
  list(APPEND _sensor_sources openni2_source.cc)
  list(APPEND _sensor_private $<BUILD_INTERFACE:PkgConfig::OPENNI2>)
  foreach(_lib IN LISTS OPENNI2_LINK_LIBRARIES)
    list(APPEND _sensor_private $<INSTALL_INTERFACE:${_lib}>)
  endforeach()
  list(APPEND _sensor_defs FF_HAVE_OPENNI2=1)
endif()

ff_add_library(sensor
  SOURCES ${_sensor_sources}
  HEADERS dataset_sources.h frame.h frame_source.h source_summary.h
  DEPS ff::core ff::io
  PRIVATE_DEPS ${_sensor_private})
target_compile_definitions(ff_sensor PRIVATE ${_sensor_defs})

ff_add_test(sensor_test
  SOURCES dataset_sources_test.cc frame_source_test.cc source_summary_test.cc
  DEPS ff::sensor)

# Opening live sources without hardware: a clear error, not a crash. OpenNI2's drivers leak
# inside initialize()/shutdown() (third-party, unloaded plugins), so no leak check here.
ff_add_test(sensor_live_test
  SOURCES live_sources_test.cc
  DEPS ff::sensor)
if(TARGET sensor_live_test)  # FF_BUILD_TESTS=OFF creates no test targets
  target_compile_definitions(sensor_live_test PRIVATE ${_sensor_defs})
  set_property(TEST sensor_live_test APPEND PROPERTY ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0")
endif()
