# A tiny outside project: proves `find_package(Freeform)` + `ff::core` work after install.
cmake_minimum_required(VERSION 3.20)
project(FreeformConsumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(Freeform REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE ff::core)
