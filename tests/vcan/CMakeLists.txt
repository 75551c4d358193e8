# Tests against a real SocketCAN vcan bus (ctest label `vcan`). They run in the qemu microVM of
# tools/microvm/run-in-vm.sh, or natively where tools/microvm/have-native-vcan.sh succeeds
# (PRIMAP_VCAN_MODE=vm|native|auto overrides). Every test that boots a VM takes the RESOURCE_LOCK
# primap_vm, so `ctest -j` never runs two emulated machines at once on a small host, and
# primap_rt, the lock of the 2 kHz closed-loop tests: a booting VM once stalled the daemon's
# SCHED_FIFO thread for 15.9 ms beside integration_closed_loop_udp (tripping the 5 ms watchdog).

# Runs inside the guest (not registered with ctest on its own: without SocketCAN it must fail).
add_executable(canfd_roundtrip canfd_roundtrip.cpp)
target_link_libraries(canfd_roundtrip PRIVATE primap_warnings GTest::gtest GTest::gtest_main)

add_test(NAME vcan_smoke
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/smoke.sh
    --roundtrip $<TARGET_FILE:canfd_roundtrip> --out ${CMAKE_CURRENT_BINARY_DIR}/vcan_smoke)
set_tests_properties(vcan_smoke PROPERTIES LABELS vcan TIMEOUT 300 RESOURCE_LOCK "primap_vm;primap_rt")

# LCM over udpm in the guest (the later daemon tests need it). Without liblcm the harness test
# is still registered and fails, naming the missing package.
find_library(PRIMAP_LCM_LIBRARY lcm)
find_path(PRIMAP_LCM_INCLUDE_DIR lcm/lcm.h)
set(primap_vcan_lcm_probe "")
if(PRIMAP_LCM_LIBRARY AND PRIMAP_LCM_INCLUDE_DIR)
  add_executable(lcm_loopback lcm_loopback.cpp)
  target_include_directories(lcm_loopback PRIVATE ${PRIMAP_LCM_INCLUDE_DIR})
  target_link_libraries(lcm_loopback PRIVATE primap_warnings GTest::gtest GTest::gtest_main
    ${PRIMAP_LCM_LIBRARY})
  set(primap_vcan_lcm_probe $<TARGET_FILE:lcm_loopback>)
endif()

add_test(NAME vcan_harness
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/harness.sh
    --roundtrip $<TARGET_FILE:canfd_roundtrip> --lcm "${primap_vcan_lcm_probe}"
    --out ${CMAKE_CURRENT_BINARY_DIR}/vcan_harness)
set_tests_properties(vcan_harness PROPERTIES LABELS vcan TIMEOUT 300 RESOURCE_LOCK "primap_vm;primap_rt")
