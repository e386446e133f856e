# One library per floor of the architecture (docs/architecture.md); dependencies point down.
add_subdirectory(core)
add_subdirectory(io)
add_subdirectory(sensor)
add_subdirectory(eval)
add_subdirectory(input)
add_subdirectory(sim)
add_subdirectory(fusion)
add_subdirectory(interact)
