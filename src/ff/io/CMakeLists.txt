# ff::io: file formats (PNG depth, PLY/OBJ meshes, TUM / 7-Scenes datasets, trajectories, JSON)
# and atomic writes.
ff_add_library(io
  SOURCES atomic_file.cc json.cc obj.cc ply.cc png.cc sevenscenes.cc trajectory.cc tum.cc
  HEADERS atomic_file.h json.h obj.h ply.h png.h sevenscenes.h trajectory.h tum.h
  DEPS ff::core nlohmann_json::nlohmann_json
  PRIVATE_DEPS PNG::PNG)

ff_add_test(io_test
  SOURCES atomic_file_test.cc json_test.cc obj_test.cc ply_test.cc png_test.cc
          sevenscenes_test.cc trajectory_test.cc tum_test.cc
  DEPS ff::io)
