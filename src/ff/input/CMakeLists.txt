# ff::input: the events every sensing pipeline reports (touches, stylus, hands, object poses,
# segmentations), the touch tracker (stable ids, down/move/up), JSON-lines logs and TUIO output.
ff_add_library(input
  SOURCES events.cc touch_tracker.cc tuio.cc
  HEADERS events.h touch_tracker.h tuio.h
  DEPS ff::core nlohmann_json::nlohmann_json)

ff_add_test(input_test SOURCES input_test.cc DEPS ff::input ff::io)
