# Example and experiment programs (their sources in programs/; the scripts and the microVM
# beside them in tools/). The binaries stay in this directory of the build tree.
# --- examples ---
add_executable(primap-map-spiral programs/primap_map_spiral.cpp)
target_link_libraries(primap-map-spiral PRIVATE primap::primap primap_support primap_warnings)
install(TARGETS primap-map-spiral)
# --- experiment ---
add_executable(primap-experiment programs/primap_experiment.cpp)
target_link_libraries(primap-experiment PRIVATE primap::primap primap_support primap_warnings)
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
# `cmake --build BUILD --target limits`: the saturation and strut-failure scenarios,
# then docs/limits.png (docs/experiment.md, "Limits").
add_custom_target(limits
  COMMAND primap-experiment --scenario saturation --csv ${CMAKE_CURRENT_BINARY_DIR}/limits
  COMMAND primap-experiment --scenario strut-failure --csv ${CMAKE_CURRENT_BINARY_DIR}/limits
  COMMAND ${PRIMAP_PLOT_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/plot_limits.py --failure 3@8
          ${CMAKE_CURRENT_BINARY_DIR}/limits ${PROJECT_SOURCE_DIR}/docs/limits.png
  USES_TERMINAL VERBATIM)
# `cmake --build BUILD --target thermal`: the thermal scenario, then docs/thermal.png
# (docs/experiment.md, "Thermal").
add_custom_target(thermal
  COMMAND primap-experiment --scenario thermal --csv ${CMAKE_CURRENT_BINARY_DIR}/thermal
  COMMAND ${PRIMAP_PLOT_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/plot_thermal.py
          ${CMAKE_CURRENT_BINARY_DIR}/thermal ${PROJECT_SOURCE_DIR}/docs/thermal.png
  USES_TERMINAL VERBATIM)
# `cmake --build BUILD --target model_error_figure`: the model-error scenario (20 rigs per level),
# then docs/model-error.png (docs/model-error.md).
add_custom_target(model_error_figure
  COMMAND sh -c "'$<TARGET_FILE:primap-experiment>' --scenario model-error --json > '${CMAKE_CURRENT_BINARY_DIR}/model_error.json'"
  COMMAND ${PRIMAP_PLOT_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/plot_model_error.py
          ${CMAKE_CURRENT_BINARY_DIR}/model_error.json ${PROJECT_SOURCE_DIR}/docs/model-error.png
  DEPENDS primap-experiment
  USES_TERMINAL VERBATIM)
# --- primap-bus-dump: a listening node on the amplifier bus, like candump ---
if(TARGET primap_bus)
  add_executable(primap_bus_dump programs/primap_bus_dump.cpp)
  set_target_properties(primap_bus_dump PROPERTIES OUTPUT_NAME primap-bus-dump)
  target_link_libraries(primap_bus_dump PRIVATE primap::primap primap_bus primap_support primap_warnings)
  install(TARGETS primap_bus_dump)
endif()
# --- primap-lcm-publish: spiral commands for `--command lcm`, known messages for the reader test ---
if(TARGET primap_lcmtypes)
  add_executable(primap_lcm_publish programs/primap_lcm_publish.cpp)
  set_target_properties(primap_lcm_publish PROPERTIES OUTPUT_NAME primap-lcm-publish)
  target_link_libraries(primap_lcm_publish PRIVATE primap::primap primap_lcmtypes primap_support primap_warnings)
  install(TARGETS primap_lcm_publish)
endif()
# --- arm example (docs/arm-example.md): primap::TaskStack on a Franka Panda; KDL optional ---
add_executable(primap-arm-example programs/primap_arm_example.cpp)
target_include_directories(primap-arm-example PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/programs)
target_link_libraries(primap-arm-example PRIVATE primap::primap primap_support primap_warnings)
find_package(orocos_kdl QUIET)
if(orocos_kdl_FOUND)
  target_compile_definitions(primap-arm-example PRIVATE PRIMAP_HAVE_KDL)
  target_include_directories(primap-arm-example SYSTEM PRIVATE ${orocos_kdl_INCLUDE_DIRS})
  target_link_libraries(primap-arm-example PRIVATE ${orocos_kdl_LIBRARIES})
else()
  message(STATUS "primap-arm-example: orocos_kdl not found, the KDL columns are skipped")
endif()
install(TARGETS primap-arm-example)
# `cmake --build BUILD --target arm_figure`: runs the example and draws docs/arm-example.png.
add_custom_target(arm_figure
  COMMAND primap-arm-example --csv ${CMAKE_CURRENT_BINARY_DIR}/arm_example.csv
  COMMAND ${PRIMAP_PLOT_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/plot_arm.py
          ${CMAKE_CURRENT_BINARY_DIR}/arm_example.csv ${PROJECT_SOURCE_DIR}/docs/arm-example.png
  USES_TERMINAL VERBATIM)
