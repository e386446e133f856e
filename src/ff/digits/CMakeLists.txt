# ff::digits: wrist-worn hand tracking from an IR camera, a laser line and LEDs (thesis ch. 7):
# calibration, finger separation, laser and fingertip sensing, FK / IK models, gestures, the
# pipeline and the `freeform digits` jobs. The sensor itself lives in ff::sim (digits_sensor.h).
ff_add_library(digits
  SOURCES calibration.cc digits_job.cc image_steps.cc kinematics.cc pipeline.cc
  HEADERS calibration.h digits_job.h image_steps.h kinematics.h pipeline.h
  DEPS ff::core ff::io ff::sim opencv_core opencv_imgproc opencv_calib3d)

ff_add_test(digits_test SOURCES digits_test.cc DEPS ff::digits)
