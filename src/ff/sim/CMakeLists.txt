# ff::sim: the simulator with exact ground truth: scenes, Embree ray casting, the Kinect-like
# depth camera, camera paths, the articulated hand, the `sim:` FrameSource and sequence writing.
ff_add_library(sim
  SOURCES camera_path.cc depth_camera.cc digits_sensor.cc hand.cc hand_sequence.cc ir_stereo.cc
          kinect_noise.cc raycast.cc scene.cc sequence_writer.cc sim_source.cc
  HEADERS camera_path.h depth_camera.h digits_sensor.h hand.h hand_sequence.h hand_surface.h ir_stereo.h kinect_noise.h
          random.h
          raycast.h scene.h sequence_writer.h sim_source.h
  DEPS ff::core ff::io ff::sensor
  PRIVATE_DEPS embree)

ff_add_test(sim_test
  SOURCES camera_path_test.cc depth_camera_test.cc hand_test.cc hand_sequence_test.cc
          kinect_noise_test.cc scene_test.cc sequence_writer_test.cc sim_source_test.cc
  DEPS ff::sim)

ff_add_test(digits_sensor_test SOURCES digits_sensor_test.cc DEPS ff::sim)

ff_add_test(ir_stereo_test SOURCES ir_stereo_test.cc DEPS ff::sim)
