ff_add_library(fusion
  SOURCES depth_map.cc fuse_job.cc icp.cc integrate.cc marching_cubes.cc options.cc
          options_json.cc pipeline.cc raycast.cc tsdf_volume.cc
  HEADERS depth_map.h fuse_job.h icp.h integrate.h marching_cubes.h options.h options_json.h
          pipeline.h raycast.h tsdf_volume.h
  DEPS ff::core ff::io ff::sensor)

ff_add_test(fusion_test SOURCES fusion_test.cc DEPS ff::fusion)
