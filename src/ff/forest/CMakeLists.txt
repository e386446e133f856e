# ff::forest: random decision forests over 1-D contour features (thesis 3.4.1, Eq. 3.4 / 3.5),
# trained jointly for two label sets (shape above depth m, parts below), with JSON files.
ff_add_library(forest
  SOURCES forest.cc
  HEADERS forest.h
  DEPS ff::core ff::io nlohmann_json::nlohmann_json)

ff_add_test(forest_test SOURCES forest_test.cc DEPS ff::forest)
