# Shared test main and helpers (data-folder lookup, pose matchers) for every *_test.cc.
add_library(ff_test_main STATIC testing/testing.cc)
target_include_directories(ff_test_main PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(ff_test_main PUBLIC GTest::gtest GTest::gtest_main ff::core)
target_compile_definitions(ff_test_main PRIVATE FF_DEFAULT_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data")
ff_set_flags(ff_test_main)

# The exported package works for an outside project: install into a scratch prefix, then
# configure and build tests/consumer against it with find_package(Freeform).
add_test(NAME consumer_find_package
  COMMAND ${CMAKE_COMMAND}
    -DFF_BINARY_DIR=${CMAKE_BINARY_DIR}
    -DFF_CONSUMER_SOURCE=${CMAKE_CURRENT_SOURCE_DIR}/consumer
    -DFF_SCRATCH=${CMAKE_BINARY_DIR}/consumer_test
    -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumer_test.cmake)
set_tests_properties(consumer_find_package PROPERTIES TIMEOUT 600 LABELS "install")

# CLI tests (bad input -> exit code 2, one clear line, no partial files), once the CLI exists.
if(TARGET freeform)
  include(${CMAKE_CURRENT_SOURCE_DIR}/cli/cli_tests.cmake)
endif()
