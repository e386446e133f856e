# ff::interact: the KinectFusion interaction layer (thesis 5.2.2, 5.2.4): moving-foreground
# segmentation, the foreground volume, touch on any surface, segmentation by moving an object,
# AR compositing.
ff_add_library(interact
  SOURCES ar.cc foreground_volume.cc interact_job.cc interaction_pipeline.cc objects.cc overlay.cc
          segmentation.cc touch.cc
  HEADERS ar.h foreground_volume.h interact_job.h interaction_pipeline.h objects.h options.h overlay.h
          segmentation.h touch.h
  DEPS ff::core ff::io ff::sensor ff::fusion ff::input)

# The evaluations on simulated ground truth (`freeform eval touch`) need the simulator.
ff_add_library(interact_eval
  SOURCES touch_eval.cc
  HEADERS touch_eval.h
  DEPS ff::interact ff::particles ff::sim ff::eval ff::io)

ff_add_test(interact_test SOURCES interact_test.cc DEPS ff::interact_eval)
