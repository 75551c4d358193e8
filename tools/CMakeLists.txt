# Example and experiment programs.
# --- examples (issue 2) ---
# --- experiment (issue 3) ---
# --- hexapod bus simulator (issue 4) ---
# primap-hexapod-sim (the rig on the amplifier bus) and primap-bus-dump (a listening node, like
# candump). They link primap_bus and primap_rt_messages from src/rt_loop, which the top level adds
# after tools/: CMake resolves target names at generate time, so the order does not matter, but
# the targets must exist, hence the same condition as the top level's add_subdirectory.
if(PRIMAP_BUILD_RT_LOOP AND EXISTS ${PROJECT_SOURCE_DIR}/src/rt_loop/CMakeLists.txt)
  add_executable(primap_hexapod_sim primap_hexapod_sim.cpp)
  set_target_properties(primap_hexapod_sim PROPERTIES OUTPUT_NAME primap-hexapod-sim)
  target_link_libraries(primap_hexapod_sim PRIVATE primap::primap primap_bus primap_rt_messages primap_warnings)
  add_executable(primap_bus_dump primap_bus_dump.cpp)
  set_target_properties(primap_bus_dump PROPERTIES OUTPUT_NAME primap-bus-dump)
  target_link_libraries(primap_bus_dump PRIVATE primap::primap primap_bus primap_warnings)
  install(TARGETS primap_hexapod_sim primap_bus_dump)
endif()
