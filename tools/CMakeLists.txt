# Example and experiment programs.
# --- examples (issue 2) ---
add_executable(primap-map-spiral primap_map_spiral.cpp)
target_link_libraries(primap-map-spiral PRIVATE primap::primap primap_warnings)
install(TARGETS primap-map-spiral)
# --- experiment (issue 3) ---
add_executable(primap-experiment primap_experiment.cpp)
target_link_libraries(primap-experiment PRIVATE primap::primap primap_warnings)
install(TARGETS primap-experiment)
# `cmake --build BUILD --target figure4`: runs the experiment and regenerates docs/figure4.png.
# Debian's /usr/bin/python3 first: it has python3-matplotlib (a pyenv python3 on PATH may not).
find_program(PRIMAP_PLOT_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT PRIMAP_PLOT_PYTHON)
  find_program(PRIMAP_PLOT_PYTHON NAMES python3)
endif()
add_custom_target(figure4
  COMMAND primap-experiment --csv ${CMAKE_CURRENT_BINARY_DIR}/figure4
  COMMAND ${PRIMAP_PLOT_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/plot_figure4.py
          ${CMAKE_CURRENT_BINARY_DIR}/figure4 ${PROJECT_SOURCE_DIR}/docs/figure4.png
  USES_TERMINAL VERBATIM)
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
