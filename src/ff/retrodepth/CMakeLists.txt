# ff::retrodepth: the RetroDepth pipeline (thesis ch. 3): stereo calibration and rectification,
# the two-pass contour stereo over retro-reflective widgets, and its evaluation against the
# simulator's ground truth and OpenCV's StereoSGBM; widget planes and poses, touch / hover /
# pressure; the stylus; contour inpainting; hand state / handedness from the contour forest.
ff_add_library(retrodepth
  SOURCES calibration.cc depth_eval.cc hand_classifier.cc inpaint.cc pipeline.cc stylus.cc
          widgets.cc kinectlight.cc user_tasks.cc run_job.cc
  HEADERS calibration.h depth_eval.h hand_classifier.h inpaint.h pipeline.h stylus.h widgets.h
          kinectlight.h user_tasks.h run_job.h
  DEPS ff::core ff::io ff::contour ff::forest ff::input ff::sim nlohmann_json::nlohmann_json
  PRIVATE_DEPS opencv_calib3d opencv_imgproc)

ff_add_test(retrodepth_test
  SOURCES calibration_test.cc hand_classifier_test.cc inpaint_test.cc pipeline_test.cc
          stylus_test.cc widgets_test.cc kinectlight_test.cc user_tasks_test.cc run_job_test.cc
  DEPS ff::retrodepth)
