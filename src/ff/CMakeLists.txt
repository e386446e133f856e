# One library per floor of the architecture (docs/architecture.md); dependencies point down.
foreach(module core io sensor eval sim fusion)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
