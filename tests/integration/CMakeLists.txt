# Tests of the simulated rig and of the closed loop over the bus (issue 4 sections 4 and 7).
#  - unit:        the simulated amplifiers against docs/can-protocol.md section 5
#  - integration: daemon + primap-hexapod-sim in a private network namespace over `--bus udp:PORT`
#  - vcan:        the same closed loop over socketcan:vcan0 (natively or in the microVM)
# Added from tests/CMakeLists.txt; needs the targets of src/rt_loop (PRIMAP_BUILD_RT_LOOP).
if(NOT TARGET primap_bus OR NOT TARGET primap_hexapod_sim)
  return()
endif()

primap_add_gtest(test_sim_amplifiers SOURCES test_sim_amplifiers.cpp LABELS unit LIBS primap_bus GTest::gmock)
target_include_directories(test_sim_amplifiers PRIVATE ${PROJECT_SOURCE_DIR}/tools)
