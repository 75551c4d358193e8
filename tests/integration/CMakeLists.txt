# Tests of the simulated rig and of the closed loop over the bus.
#  - integration: daemon + primap-hexapod-sim in a private network namespace over `--bus udp:PORT`
#  - vcan:        the same closed loop over socketcan:vcan0 (natively or in the microVM)
# Added from tests/CMakeLists.txt; needs the targets of src/rt_loop (PRIMAP_BUILD_RT_LOOP).
if(NOT TARGET primap_bus OR NOT TARGET primap_hexapod_sim)
  return()
endif()

# Closed-loop tests: shell scripts (tests/integration/lib.sh) driving the installed-name binaries.
# Each runs inside tests/run_in_netns.sh (a fresh network namespace with lo and the LCM multicast
# route, else the host loopback with per-run ports). RESOURCE_LOCK primap_rt: two real-time loop
# pairs at 2 kHz would share the 2-core host and measure each other's latency instead of the loop.
# A missing program (e.g. primap-experiment not built) is passed as "" and the test fails naming it.
set(primap_it_wrap ${PROJECT_SOURCE_DIR}/tests/run_in_netns.sh)
set(primap_it_daemon "$<$<TARGET_EXISTS:primap-rt-loop>:$<TARGET_FILE:primap-rt-loop>>")
set(primap_it_experiment "$<$<TARGET_EXISTS:primap-experiment>:$<TARGET_FILE:primap-experiment>>")
set(primap_it_sim $<TARGET_FILE:primap_hexapod_sim>)
set(primap_it_dump $<TARGET_FILE:primap_bus_dump>)

add_test(NAME integration_closed_loop_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/closed_loop_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --experiment "${primap_it_experiment}"
    --out ${CMAKE_CURRENT_BINARY_DIR}/closed_loop_udp)
add_test(NAME integration_stale_psd_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/stale_psd_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --out ${CMAKE_CURRENT_BINARY_DIR}/stale_psd_udp)
add_test(NAME integration_short_outage_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/short_outage_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --out ${CMAKE_CURRENT_BINARY_DIR}/short_outage_udp)
add_test(NAME integration_drop_accounting_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/drop_accounting_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --out ${CMAKE_CURRENT_BINARY_DIR}/drop_accounting_udp)
add_test(NAME integration_security_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/security_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --out ${CMAKE_CURRENT_BINARY_DIR}/security_udp)
add_test(NAME integration_sigterm_zero_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/sigterm_zero_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --dump ${primap_it_dump}
    --out ${CMAKE_CURRENT_BINARY_DIR}/sigterm_zero_udp)
# ride-through, liveness and shutdown behaviour (each script's header says what it asserts).
add_test(NAME integration_stall_recovery_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/stall_recovery_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --experiment "${primap_it_experiment}"
    --out ${CMAKE_CURRENT_BINARY_DIR}/stall_recovery_udp)
add_test(NAME integration_startup_liveness_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/startup_liveness_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --dump ${primap_it_dump}
    --experiment "${primap_it_experiment}" --out ${CMAKE_CURRENT_BINARY_DIR}/startup_liveness_udp)
add_test(NAME integration_amplifier_silence_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/amplifier_silence_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --dump ${primap_it_dump}
    --out ${CMAKE_CURRENT_BINARY_DIR}/amplifier_silence_udp)
add_test(NAME integration_sigkill_watchdog_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/sigkill_watchdog_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --out ${CMAKE_CURRENT_BINARY_DIR}/sigkill_watchdog_udp)
add_test(NAME integration_signals_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/signals_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --dump ${primap_it_dump}
    --out ${CMAKE_CURRENT_BINARY_DIR}/signals_udp)
add_test(NAME integration_write_failures_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/write_failures_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --dump ${primap_it_dump}
    --experiment "${primap_it_experiment}" --out ${CMAKE_CURRENT_BINARY_DIR}/write_failures_udp)
# an amplifier fails for good; the loop goes on with five struts.
add_test(NAME integration_strut_failure_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/strut_failure_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --out ${CMAKE_CURRENT_BINARY_DIR}/strut_failure_udp)
# a hot strut's amplifier; the daemon re-weights W1 online, the pointing unchanged.
add_test(NAME integration_thermal_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/thermal_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --out ${CMAKE_CURRENT_BINARY_DIR}/thermal_udp)
# the worst host CI met, emulated (CPU theft, 38 ms daemon and 84 ms simulator stops): no divergence.
add_test(NAME integration_hostile_host_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/hostile_host_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --experiment "${primap_it_experiment}"
    --out ${CMAKE_CURRENT_BINARY_DIR}/hostile_host_udp)
# CPU theft in periodic bursts (docs/rt-loop.md, "Regimes"); --burst-ms/--period-ms/--cpus by hand.
add_test(NAME integration_cpu_theft_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/cpu_theft_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --out ${CMAKE_CURRENT_BINARY_DIR}/cpu_theft_udp)
add_test(NAME integration_calibration_udp
  COMMAND ${primap_it_wrap} ${CMAKE_CURRENT_SOURCE_DIR}/calibration_udp.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --out ${CMAKE_CURRENT_BINARY_DIR}/calibration_udp)
set_tests_properties(integration_closed_loop_udp integration_stale_psd_udp integration_short_outage_udp
  integration_calibration_udp integration_sigterm_zero_udp integration_drop_accounting_udp integration_security_udp
  integration_stall_recovery_udp integration_startup_liveness_udp integration_amplifier_silence_udp
  integration_sigkill_watchdog_udp integration_signals_udp integration_write_failures_udp integration_strut_failure_udp
  integration_thermal_udp integration_hostile_host_udp integration_cpu_theft_udp PROPERTIES LABELS integration TIMEOUT 180 RESOURCE_LOCK primap_rt
  ENVIRONMENT "${PRIMAP_TEST_ENVIRONMENT}")  # PRIMAP_SANITIZER in the asan/tsan builds (lib.sh)
# Exit 77: the simulated rig itself stalled for more than 5 % of its ticks and a check did not
# hold (lib.sh judge_host(invalid_above=...); docs/verification.md, "Starved host").
set_tests_properties(integration_hostile_host_udp integration_cpu_theft_udp PROPERTIES SKIP_RETURN_CODE 77)
if(PRIMAP_SANITIZER)
  # The sanitized stages (tools/run-checks.sh) assert no timing, and their integration tests,
  # serialised by the lock, are the stage's longest chain (~150 s, mostly waiting on their 2 kHz
  # loops): a fresh tree (no cost history) starts them first, beside the unit tests, instead of
  # after them. The release tests keep declaration order: their timing checks run after the
  # CPU-heavy unit tests, not beside them.
  set_tests_properties(integration_closed_loop_udp integration_stale_psd_udp integration_short_outage_udp
    integration_sigterm_zero_udp integration_drop_accounting_udp integration_security_udp
    integration_stall_recovery_udp integration_startup_liveness_udp integration_amplifier_silence_udp
    integration_sigkill_watchdog_udp integration_signals_udp integration_write_failures_udp
    integration_strut_failure_udp integration_thermal_udp integration_hostile_host_udp
    integration_calibration_udp PROPERTIES COST 1000)
endif()

# The same closed loop over socketcan:vcan0 (tests/vcan/closed_loop.sh): natively where
# tools/microvm/have-native-vcan.sh succeeds, else in the qemu microVM. Runs in .ci/run.
add_test(NAME vcan_closed_loop
  COMMAND ${PROJECT_SOURCE_DIR}/tests/vcan/closed_loop.sh
    --daemon "${primap_it_daemon}" --sim ${primap_it_sim} --dump ${primap_it_dump}
    --out ${CMAKE_CURRENT_BINARY_DIR}/vcan_closed_loop)
# Exit 77: the host starved the guest past the script's --timeout (see closed_loop.sh).
set_tests_properties(vcan_closed_loop PROPERTIES LABELS vcan TIMEOUT 300 RESOURCE_LOCK "primap_vm;primap_rt"
  SKIP_RETURN_CODE 77)
