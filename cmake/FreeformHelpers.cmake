# Helpers that declare every Freeform library, test and benchmark the same way (COLMAP style):
# one target per module, its link dependencies written down, an ff:: alias, installed + exported.

# Flags every Freeform target compiles with.
function(ff_set_flags target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow=local
                         -Wno-missing-field-initializers)
  if(FF_WARNINGS_AS_ERRORS)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  if(FF_NATIVE)
    # AVX-512 stays off: GCC 12's avx512fintrin.h trips -Wmaybe-uninitialized inside Eigen
    # (GCC bug 105593), and AVX2 already gives the 8-wide float loops the kernels are written for.
    target_compile_options(${target} PRIVATE -march=native -mno-avx512f)
  endif()
  if(FF_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer
                           -fno-sanitize-recover=undefined)
    target_link_options(${target} PRIVATE -fsanitize=address,undefined)
  endif()
endfunction()

# ff_add_library(NAME SOURCES a.cc b.cc HEADERS a.h DEPS ff::core Eigen3::Eigen PRIVATE_DEPS x)
# Creates ff_NAME (alias ff::NAME), headers installed under include/ff/NAME.
function(ff_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;HEADERS;DEPS;PRIVATE_DEPS" ${ARGN})
  set(target ff_${name})
  add_library(${target} STATIC ${ARG_SOURCES} ${ARG_HEADERS})
  add_library(ff::${name} ALIAS ${target})
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${name} POSITION_INDEPENDENT_CODE ON)
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(${target} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  ff_set_flags(${target})
  install(TARGETS ${target} EXPORT FreeformTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
          LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(FILES ${ARG_HEADERS} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/ff/${name})
  set_property(GLOBAL APPEND PROPERTY FF_LIBRARIES ${target})
endfunction()

# ff_add_test(NAME SOURCES x_test.cc DEPS ff::core [LABELS l] [TIMEOUT s])
function(ff_add_test name)
  if(NOT FF_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "" "TIMEOUT" "SOURCES;DEPS;LABELS" ${ARGN})
  set(target ${name})
  add_executable(${target} ${ARG_SOURCES})
  target_link_libraries(${target} PRIVATE ${ARG_DEPS} ff_test_main)
  ff_set_flags(${target})
  set_target_properties(${target} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 600)
  endif()
  add_test(NAME ${name} COMMAND ${target})
  set_tests_properties(${name} PROPERTIES TIMEOUT ${ARG_TIMEOUT}
    ENVIRONMENT "FF_SHARED_DATA=${PROJECT_SOURCE_DIR}/../shared/data;FF_SOURCE_DIR=${PROJECT_SOURCE_DIR};FF_BINARY_DIR=${CMAKE_BINARY_DIR}")
  if(ARG_LABELS)
    set_tests_properties(${name} PROPERTIES LABELS "${ARG_LABELS}")
  endif()
endfunction()

# Installs headers/targets and writes FreeformConfig.cmake so `find_package(Freeform)` works.
function(ff_install_package)
  include(CMakePackageConfigHelpers)
  install(EXPORT FreeformTargets NAMESPACE ff:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/Freeform)
  configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/FreeformConfig.cmake.in
    ${CMAKE_BINARY_DIR}/FreeformConfig.cmake
    INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/Freeform)
  write_basic_package_version_file(${CMAKE_BINARY_DIR}/FreeformConfigVersion.cmake
    VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
  install(FILES ${CMAKE_BINARY_DIR}/FreeformConfig.cmake ${CMAKE_BINARY_DIR}/FreeformConfigVersion.cmake
          DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/Freeform)
endfunction()
