# ff::eval: generic metrics and reports (trajectory ATE/RPE, ...).
ff_add_library(eval
  SOURCES trajectory_metrics.cc
  HEADERS trajectory_metrics.h
  DEPS ff::core ff::io nlohmann_json::nlohmann_json)

ff_add_test(eval_test
  SOURCES trajectory_metrics_test.cc
  DEPS ff::eval)
