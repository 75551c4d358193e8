find_package(GTest REQUIRED)
include(GoogleTest)

# Sanitizer builds (presets asan, tsan; docs/verification.md): the script tests see
# PRIMAP_SANITIZER=asan|tsan (tests/integration/lib.sh then skips only the timing/RMS-performance
# assertions and fails on any sanitizer report; rt_timing skips). The GoogleTest executables need
# no variable: the allocation-counter tests detect the sanitizer at compile time (sanitizer.hpp).
set(PRIMAP_TEST_ENVIRONMENT)
if(PRIMAP_SANITIZER)
  set(PRIMAP_TEST_ENVIRONMENT "PRIMAP_SANITIZER=${PRIMAP_SANITIZER}")
endif()
# Left out of sanitizer builds to keep the asan stage within CI's budget (docs/verification.md;
# the stage's build is CPU-bound, 930 CPU-s on 2 cores, and these are its heaviest pure-library
# test programs, 195 CPU-s together):
# - test_no_malloc: its subject, the allocation counter, cannot run under ASan (the Eigen-guard
#   half runs in the release build);
# - test_mapping_random_float: repeats the double instantiation's tests (which run) in float;
# - test_mapping_properties, test_lock_joints: the same mapping kernels (detail/dense.hpp, one
#   instantiation per scalar) run sanitized in test_mapping_random_double, test_bounded_mapping
#   (lock_joints included), test_paper_example and the controller tests;
# - test_plant: the plant runs sanitized in test_rt_closed_loop, test_experiment and the
#   simulator of every integration test;
# - test_loop_design: the designs and the loop analysis run sanitized in test_controller_setup
#   and in every daemon's start-up check.
# - test_arm_example: runs primap-arm-example (TaskStack on a Panda, 16 000 cycles); TaskStack
#   itself runs sanitized in test_task_stack and test_controller.
# All of them run in the release build. Set to "" to build and run everything sanitized.
set(PRIMAP_SANITIZER_SKIP_TESTS
  "test_no_malloc;test_mapping_random_float;test_mapping_properties;test_lock_joints;test_plant;test_loop_design;test_arm_example"
  CACHE STRING "Test executables not built when PRIMAP_SANITIZER is set")

# --- build time of the test programs (docs/verification.md, "Build time") ---
# Every test program goes through primap_test_program() (primap_add_gtest calls it), so a program
# added later gets the same two things:
#  - the shared precompiled header of primap_test_pch (REUSE_FROM): Eigen/Dense, GoogleTest,
#    GoogleMock and the standard headers the tests use, parsed once per build tree instead of once
#    per test TU. A PCH is valid only for TUs whose compiler state matches the one it was built in
#    (GCC checks every macro the headers looked at, e.g. NDEBUG and __OPTIMIZE__, and else parses
#    the headers instead, with a -Winvalid-pch warning; clang refuses mismatched language options):
#    the donor therefore carries exactly the test programs' flags (warnings, PRIMAP_TEST_OPTIMIZE,
#    and the tree's global flags, sanitizers included). A TU that must configure Eigen before its
#    first include (EIGEN_RUNTIME_NO_MALLOC, its own eigen_assert, #undef NDEBUG) opts out: NO_PCH.
#  - PRIMAP_TEST_OPTIMIZE in optimised trees (Release, RelWithDebInfo): the unit tests time
#    nothing, and -O1 compiles them much faster at a small cost in run time. The programs the
#    integration and timing tests judge (the daemon, the simulator, primap-experiment) and the
#    libraries are not test programs and keep the tree's flags. A test whose run time grows too
#    much at -O1 opts out: OPTIMIZED.
option(PRIMAP_TEST_PCH "Precompile Eigen, GoogleTest and the standard headers for the test programs" ON)
set(PRIMAP_TEST_OPTIMIZE "-O1" CACHE STRING
  "Optimisation of the unit-test programs in Release/RelWithDebInfo trees ('' keeps the tree's)")
separate_arguments(primap_test_optimize UNIX_COMMAND "${PRIMAP_TEST_OPTIMIZE}")
set(primap_test_optimize "$<$<CONFIG:Release,RelWithDebInfo>:${primap_test_optimize}>")
if(PRIMAP_TEST_PCH)
  add_library(primap_test_pch STATIC support/test_pch.cpp)
  target_link_libraries(primap_test_pch PRIVATE primap::primap primap_warnings GTest::gtest GTest::gmock)
  target_compile_options(primap_test_pch PRIVATE ${primap_test_optimize}
    $<$<CXX_COMPILER_ID:GNU>:-Winvalid-pch>)
  target_include_directories(primap_test_pch PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
  target_precompile_headers(primap_test_pch PRIVATE
    <Eigen/Dense> <gtest/gtest.h> <gmock/gmock.h>
    <algorithm> <array> <atomic> <chrono> <cmath> <cstdint> <cstdio> <cstdlib> <cstring> <functional>
    <limits> <memory> <random> <string> <thread> <tuple> <type_traits> <utility> <vector>)
endif()

# primap_test_program(NAME [NO_PCH] [OPTIMIZED]): the build settings above, for test executable NAME.
function(primap_test_program name)
  cmake_parse_arguments(ARG "NO_PCH;OPTIMIZED" "" "" ${ARGN})
  set_property(GLOBAL APPEND PROPERTY PRIMAP_TEST_PROGRAMS ${name})
  # the helpers (alloc_guard.hpp, mapping_reference.hpp, sanitizer.hpp, test_util.hpp)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
  if(NOT ARG_OPTIMIZED)
    target_compile_options(${name} PRIVATE ${primap_test_optimize})
  endif()
  if(PRIMAP_TEST_PCH AND NOT ARG_NO_PCH)
    # An OPTIMIZED program uses the PCH built at PRIMAP_TEST_OPTIMIZE: GCC and clang accept it at
    # any of -O1..-O3 (the macros it saw, __OPTIMIZE__ included, are the same), not at -O0.
    target_precompile_headers(${name} REUSE_FROM primap_test_pch)
    target_compile_options(${name} PRIVATE $<$<CXX_COMPILER_ID:GNU>:-Winvalid-pch>)
  endif()
endfunction()

# primap_add_gtest(NAME SOURCES... [LABELS l1 l2] [LIBS ...] [NO_PCH] [OPTIMIZED])
# One executable per test file; each GoogleTest case becomes its own ctest test.
function(primap_add_gtest name)
  cmake_parse_arguments(ARG "NO_PCH;OPTIMIZED" "" "SOURCES;LABELS;LIBS" ${ARGN})
  if(PRIMAP_SANITIZER AND name IN_LIST PRIMAP_SANITIZER_SKIP_TESTS)
    return()  # see PRIMAP_SANITIZER_SKIP_TESTS
  endif()
  add_executable(${name} ${ARG_SOURCES})
  set(opts)
  if(ARG_NO_PCH)
    list(APPEND opts NO_PCH)
  endif()
  if(ARG_OPTIMIZED)
    list(APPEND opts OPTIMIZED)
  endif()
  primap_test_program(${name} ${opts})
  target_link_libraries(${name} PRIVATE primap::primap primap_warnings GTest::gtest GTest::gtest_main ${ARG_LIBS})
  if(NOT ARG_LABELS)
    set(ARG_LABELS unit)
  endif()
  gtest_discover_tests(${name} PROPERTIES LABELS "${ARG_LABELS}" DISCOVERY_TIMEOUT 60)
endfunction()

# --- core: mappings ---
foreach(scalar double float)
  if(PRIMAP_SANITIZER AND test_mapping_random_${scalar} IN_LIST PRIMAP_SANITIZER_SKIP_TESTS)
    continue()
  endif()
  add_executable(test_mapping_random_${scalar} unit/mapping/test_mapping_random.cpp)
  primap_test_program(test_mapping_random_${scalar})
  target_compile_definitions(test_mapping_random_${scalar} PRIVATE PRIMAP_TEST_SCALAR=${scalar})
  target_link_libraries(test_mapping_random_${scalar} PRIVATE primap::primap primap_warnings GTest::gtest)
  gtest_discover_tests(test_mapping_random_${scalar} TEST_PREFIX "${scalar}." PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)
endforeach()
primap_add_gtest(test_mapping_properties SOURCES unit/mapping/test_mapping_properties.cpp LIBS GTest::gmock)
primap_add_gtest(test_no_malloc SOURCES unit/mapping/test_no_malloc.cpp NO_PCH)  # #undef NDEBUG, EIGEN_RUNTIME_NO_MALLOC first
primap_add_gtest(test_paper_example SOURCES unit/mapping/test_paper_example.cpp)
primap_add_gtest(test_lock_joints SOURCES unit/mapping/test_lock_joints.cpp)
# --- bounded mapping: the major DOFs exact under joint limits (docs/bounded-mapping.md) ---
primap_add_gtest(test_bounded_mapping SOURCES unit/mapping/test_bounded_mapping.cpp)
# TaskStack vs a brute-force lexicographic reference; NO_PCH: EIGEN_RUNTIME_NO_MALLOC before Eigen;
# OPTIMIZED: its long-double 3^N enumeration is the run time.
primap_add_gtest(test_task_stack SOURCES unit/mapping/test_task_stack.cpp NO_PCH OPTIMIZED)
# --- core: hexapod kinematics ---
primap_add_gtest(test_hexapod SOURCES unit/hexapod/test_hexapod.cpp LABELS unit LIBS GTest::gmock NO_PCH)  # its own eigen_assert first
# --- control building blocks and plant simulator ---
primap_add_gtest(test_compensator SOURCES unit/control/test_compensator.cpp LABELS unit LIBS GTest::gmock)
primap_add_gtest(test_command SOURCES unit/control/test_command.cpp LABELS unit LIBS GTest::gmock)
primap_add_gtest(test_plant SOURCES unit/sim/test_plant.cpp LABELS unit LIBS GTest::gmock)
primap_add_gtest(test_model_error SOURCES unit/sim/test_model_error.cpp LABELS unit LIBS GTest::gmock)
primap_add_gtest(test_controller SOURCES unit/control/test_controller.cpp LABELS unit LIBS GTest::gmock)
primap_add_gtest(test_loop_design SOURCES unit/control/test_loop_design.cpp LABELS unit LIBS GTest::gmock)
primap_add_gtest(test_experiment SOURCES unit/sim/test_experiment.cpp LABELS unit LIBS GTest::gmock)
primap_add_gtest(test_jacobian_calibration SOURCES unit/model/test_jacobian_calibration.cpp LABELS unit)
# --- thermal protection by re-weighting ---
primap_add_gtest(test_thermal SOURCES unit/model/test_thermal.cpp LABELS unit)
primap_add_gtest(test_thermal_weights SOURCES unit/control/test_thermal_weights.cpp LABELS unit)
find_package(Threads REQUIRED)
primap_add_gtest(test_weight_transition SOURCES unit/control/test_weight_transition.cpp LABELS unit LIBS Threads::Threads)
if(TARGET primap-experiment)  # tools/ is added before tests/: also test the program itself
  target_compile_definitions(test_experiment PRIVATE PRIMAP_EXPERIMENT_EXE="$<TARGET_FILE:primap-experiment>")
  target_link_libraries(test_experiment PRIVATE primap_support)  # nlohmann/json to read its --json
  add_dependencies(test_experiment primap-experiment)
  # test_model_error runs --scenario model-error with few seeds (docs/model-error.md)
  target_compile_definitions(test_model_error PRIVATE PRIMAP_EXPERIMENT_EXE="$<TARGET_FILE:primap-experiment>")
  target_link_libraries(test_model_error PRIVATE primap_support)
  add_dependencies(test_model_error primap-experiment)
endif()
# --- arm example (docs/arm-example.md): the kinematics, and the program when it is built ---
primap_add_gtest(test_arm_example SOURCES unit/arm/test_arm_example.cpp LABELS unit)
if(TARGET test_arm_example)  # not in the sanitized trees (PRIMAP_SANITIZER_SKIP_TESTS)
  target_include_directories(test_arm_example PRIVATE ${PROJECT_SOURCE_DIR}/tools/programs)
endif()
find_package(orocos_kdl QUIET)
if(orocos_kdl_FOUND AND TARGET test_arm_example)
  target_compile_definitions(test_arm_example PRIVATE PRIMAP_HAVE_KDL)
  target_include_directories(test_arm_example SYSTEM PRIVATE ${orocos_kdl_INCLUDE_DIRS})
  target_link_libraries(test_arm_example PRIVATE ${orocos_kdl_LIBRARIES})
endif()
if(TARGET primap-arm-example AND TARGET test_arm_example)
  target_compile_definitions(test_arm_example PRIVATE PRIMAP_ARM_EXAMPLE_EXE="$<TARGET_FILE:primap-arm-example>")
  target_link_libraries(test_arm_example PRIVATE primap_support)  # nlohmann/json to read its --json
  add_dependencies(test_arm_example primap-arm-example)
endif()
# --- the programs' support code (src/support) ---
if(TARGET primap_support)  # the one parser of A:B and I@T values (primap_support/spec.hpp)
  primap_add_gtest(test_spec SOURCES unit/support/test_spec.cpp LABELS unit LIBS primap_support)
endif()
# --- rt_loop infrastructure and daemon ---
add_subdirectory(integration)  # simulated rig, closed loop over udp and vcan (labels integration, vcan)
add_subdirectory(vcan)  # real vcan bus in a qemu microVM (tools/microvm), ctest label vcan
add_subdirectory(lcm)  # recordings, replay, lcm-spy, MCAP (docs/recordings.md), ctest label lcm
if(TARGET primap_bus)  # CAN protocol codec and bus transports (src/bus)
  primap_add_gtest(test_can_protocol SOURCES unit/bus/test_can_protocol.cpp LABELS unit LIBS primap_bus)
  # the simulated amplifiers (primap_bus/amplifier_bank.hpp) against docs/can-protocol.md section 5
  primap_add_gtest(test_sim_amplifiers SOURCES unit/bus/test_sim_amplifiers.cpp LABELS unit LIBS primap_bus GTest::gmock)
  # Network tests run through run_in_netns.sh (a fresh network namespace when available): the
  # target's CROSSCOMPILING_EMULATOR, initialized from this variable, wraps both test discovery
  # and every test command.
  set(primap_saved_emulator "${CMAKE_CROSSCOMPILING_EMULATOR}")
  set(CMAKE_CROSSCOMPILING_EMULATOR ${CMAKE_CURRENT_SOURCE_DIR}/run_in_netns.sh)
  primap_add_gtest(test_bus SOURCES unit/bus/test_bus.cpp LABELS unit LIBS primap_bus)
  set(CMAKE_CROSSCOMPILING_EMULATOR "${primap_saved_emulator}")
endif()
find_package(Threads REQUIRED)
primap_add_gtest(test_rt_buffers SOURCES unit/rt/test_rt_buffers.cpp LABELS unit LIBS Threads::Threads)
if(TARGET primap_messages)  # defined in src/messages (PRIMAP_BUILD_RT_LOOP)
  primap_add_gtest(test_messages SOURCES unit/messages/test_messages.cpp LABELS unit LIBS primap_messages)
endif()
if(TARGET primap_rt_daemon)  # primap-rt-loop's configuration and statistics (src/rt_loop)
  primap_add_gtest(test_rt_config SOURCES unit/rt_loop/test_rt_config.cpp LABELS unit LIBS primap_rt_daemon GTest::gmock)
  primap_add_gtest(test_rt_stats SOURCES unit/rt_loop/test_rt_stats.cpp LABELS unit LIBS primap_rt_daemon GTest::gmock)
  primap_add_gtest(test_controller_setup SOURCES unit/rt_loop/test_controller_setup.cpp LABELS unit LIBS primap_rt_daemon GTest::gmock)
  primap_add_gtest(test_rt_cycle SOURCES unit/rt_loop/test_rt_cycle.cpp LABELS unit LIBS primap_rt_daemon)
  primap_add_gtest(test_calibration_sequencer SOURCES unit/rt_loop/test_calibration_sequencer.cpp LABELS unit LIBS primap_rt_daemon)
  # OPTIMIZED: minutes of virtual-time closed loops are its run time.
  primap_add_gtest(test_rt_closed_loop SOURCES unit/rt_loop/test_rt_closed_loop.cpp LABELS unit LIBS primap_rt_daemon primap_bus OPTIMIZED)
  # the thermal supervisor and the real-time cycle's weight hand-over.
  primap_add_gtest(test_rt_thermal SOURCES unit/rt_loop/test_rt_thermal.cpp LABELS unit LIBS primap_rt_daemon)
  # The rules RtCycle::step delegates to (src/rt_loop/rules/), one source each, and the check that
  # the real-time cycle's headers include no JSON (its detector in a TU of its own).
  primap_add_gtest(test_rt_rules SOURCES
    unit/rt_loop/test_rule_amplifier_liveness.cpp unit/rt_loop/test_rule_mode_decision.cpp
    unit/rt_loop/test_rule_timing_fallback.cpp unit/rt_loop/test_rule_hold_output.cpp
    unit/rt_loop/test_rule_strut_reconfiguration.cpp unit/rt_loop/test_rule_telemetry.cpp
    unit/rt_loop/test_rt_cycle_includes.cpp unit/rt_loop/test_rt_cycle_includes_json.cpp
    LABELS unit LIBS primap_rt_daemon)
  # The daemon's lifecycle pieces: the --inject-write-errors bus decorator, the CSV column table.
  primap_add_gtest(test_rt_lifecycle SOURCES unit/rt_loop/test_fault_injecting_bus.cpp
    unit/rt_loop/test_telemetry_columns.cpp LABELS unit LIBS primap_rt_daemon)
endif()
if(TARGET primap-rt-loop)  # timing: no allocation and only sleep/clock/bus-write syscalls in the RT thread
  set(primap_rt_timing_sim)
  if(TARGET primap_hexapod_sim)  # closed loop, so the controller path is what gets traced
    set(primap_rt_timing_sim --sim $<TARGET_FILE:primap_hexapod_sim>)
  endif()
  add_test(NAME rt_timing
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_in_netns.sh ${CMAKE_CURRENT_SOURCE_DIR}/rt_timing/rt_timing_test.sh
                   --daemon $<TARGET_FILE:primap-rt-loop> ${primap_rt_timing_sim}
                   --out ${CMAKE_CURRENT_BINARY_DIR}/rt_timing)
  set_tests_properties(rt_timing PROPERTIES LABELS timing TIMEOUT 120 RUN_SERIAL TRUE
                       SKIP_RETURN_CODE 77 ENVIRONMENT "${PRIMAP_TEST_ENVIRONMENT}")
endif()
if(TARGET primap-experiment)  # the Figure 4 plot script on the experiment's CSVs
  add_test(NAME plot_figure4
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/plot_figure4_test.sh --experiment $<TARGET_FILE:primap-experiment>
                   --script ${PROJECT_SOURCE_DIR}/tools/plot_figure4.py --out ${CMAKE_CURRENT_BINARY_DIR}/plot_figure4)
  set_tests_properties(plot_figure4 PROPERTIES LABELS unit TIMEOUT 120)
  add_test(NAME plot_limits  # tools/plot_limits.py on the saturation and strut-failure CSVs
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/plot_limits_test.sh --experiment $<TARGET_FILE:primap-experiment>
                   --script ${PROJECT_SOURCE_DIR}/tools/plot_limits.py --out ${CMAKE_CURRENT_BINARY_DIR}/plot_limits)
  set_tests_properties(plot_limits PROPERTIES LABELS unit TIMEOUT 120)
  add_test(NAME plot_thermal  # tools/plot_thermal.py on the thermal scenario's CSVs
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/plot_thermal_test.sh --experiment $<TARGET_FILE:primap-experiment>
                   --script ${PROJECT_SOURCE_DIR}/tools/plot_thermal.py --out ${CMAKE_CURRENT_BINARY_DIR}/plot_thermal)
  set_tests_properties(plot_thermal PROPERTIES LABELS unit TIMEOUT 120)
endif()
# --- packaging ---
# The Python package (docs/python.md): `pip install .` into a venv in the build tree, then its
# pytest suite (python/run_pytest.sh). Needs the package registry for scikit-build-core and
# nanobind (pip's isolated build environment); about 2-3 min, most of it the extension's build.
# Not in sanitizer builds: pip builds the extension with its own (release) flags.
if(NOT PRIMAP_SANITIZER)
  add_test(NAME python_package
    COMMAND ${PROJECT_SOURCE_DIR}/python/run_pytest.sh ${CMAKE_CURRENT_BINARY_DIR}/python)
  set_tests_properties(python_package PROPERTIES LABELS python TIMEOUT 900)
  if(TARGET primap-experiment)
    set_property(TEST python_package APPEND PROPERTY
      ENVIRONMENT "PRIMAP_EXPERIMENT=$<TARGET_FILE:primap-experiment>")
  endif()
endif()
add_test(NAME package_find_package
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/package_test.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR} ${CMAKE_GENERATOR})
set_tests_properties(package_find_package PROPERTIES LABELS unit)

# `cmake --build BUILD --target test_programs`: every executable the unit and integration tests
# run, and nothing else (no benchmarks, examples or vcan helpers); the asan stage of
# tools/run-checks.sh builds just this.
get_property(primap_test_programs GLOBAL PROPERTY PRIMAP_TEST_PROGRAMS)
foreach(t primap-rt-loop primap_hexapod_sim primap_bus_dump primap-experiment
    primap_lcm_publish primap_lcmtypes_python primap_lcmtypes_jar primap_spy_probe_jar)  # tests/lcm
  if(TARGET ${t})
    list(APPEND primap_test_programs ${t})
  endif()
endforeach()
add_custom_target(test_programs DEPENDS ${primap_test_programs})
