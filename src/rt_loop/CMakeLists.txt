# primap-rt-loop, the real-time pointing daemon (docs/rt-loop.md).
# --- daemon ---
# primap-rt-loop (docs/rt-loop.md): configuration, controller set-up, summary and RT-environment code in a static
# library the unit tests link too; the executable adds main and the allocation probe (which
# replaces malloc, so it belongs to the executable only).
find_package(Threads REQUIRED)
# The configuration parser alone (config.hpp: parse_daemon_config), so that fuzz_daemon_config
# links it without compiling the controller design and calibration code it never calls (the fuzz
# tree's heaviest TUs, docs/verification.md "Build time"). primap_rt_daemon carries it.
add_library(primap_rt_config STATIC ${CMAKE_CURRENT_SOURCE_DIR}/config.cpp)
target_include_directories(primap_rt_config PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(primap_rt_config PUBLIC primap::primap primap_bus primap_support PRIVATE primap_warnings)
add_library(primap_rt_daemon STATIC
  ${CMAKE_CURRENT_SOURCE_DIR}/calibration.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/rt_cycle.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/summary.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/telemetry_columns.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/controller_setup.cpp)
target_include_directories(primap_rt_daemon PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(primap_rt_daemon PUBLIC primap_rt_config primap::primap primap_bus primap_messages primap_support
  Threads::Threads PRIVATE primap_warnings)
add_executable(primap-rt-loop
  ${CMAKE_CURRENT_SOURCE_DIR}/primap_rt_loop.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/daemon_lifecycle.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/daemon_report.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/rt_thread_main.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/receive_thread.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/publish_thread.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/status_thread.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/hold_thread.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/thermal_thread.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/alloc_probe.cpp)
target_link_libraries(primap-rt-loop PRIVATE primap_rt_daemon primap_warnings)
install(TARGETS primap-rt-loop)
