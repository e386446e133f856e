# The freeform CLI (build/bin/freeform). Thin: each cmd_*.cc parses flags and calls the library.
add_executable(freeform main.cc sources.cc cmd_info.cc cmd_eval.cc cmd_fuse.cc cmd_sim.cc
               cmd_interact.cc cmd_digits.cc cmd_retrodepth.cc cmd_retrodepth_run.cc)
target_link_libraries(freeform PRIVATE CLI11::CLI11 ff::io ff::sensor ff::eval ff::sim ff::fusion
                      ff::interact ff::interact_eval ff::digits ff::retrodepth)
ff_set_flags(freeform)
install(TARGETS freeform RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
