# ff::particles: DEM particle physics on the KinectFusion reconstruction (thesis 5.2.4): static
# particles from the TSDF surface, kinematic foreground particles, dynamic particles.
ff_add_library(particles
  SOURCES grid.cc particle_system.cc soft_contacts.cc static_particles.cc
  HEADERS grid.h particle_system.h static_particles.h
  DEPS ff::core ff::fusion)
# Squared distances are never negative, so sqrt needs no errno: lets the contact loops vectorise.
target_compile_options(ff_particles PRIVATE -fno-math-errno)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # The candidate gathers copy runs of a few floats: keep them inline loops, not memmove calls.
  target_compile_options(ff_particles PRIVATE -fno-tree-loop-distribute-patterns)
endif()

ff_add_test(particles_test SOURCES particles_test.cc DEPS ff::particles)
