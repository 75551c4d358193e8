# libFuzzer targets, one per decoder that takes bytes from outside the process
# (docs/verification.md). Configure with the fuzz preset: clang-14, every object instrumented by
# the preset's CMAKE_CXX_FLAGS (-fsanitize=fuzzer-no-link,address,undefined), and the targets
# linked with PRIMAP_FUZZ_LINK_FLAGS (-fsanitize=fuzzer: libFuzzer's main).
#
#   fuzz_can_command     decode_command, ClassicCommandLatch, message_kind (can_protocol.hpp 4.1, 4.2)
#   fuzz_can_status      decode_status (4.3)
#   fuzz_can_emergency   decode_emergency (4.4)
#   fuzz_udp_datagram    detail::udp_decode / udp_encode of the UDP fallback bus (8.2)
#   fuzz_lcm_messages    lcm-gen decode of psd_sample_t, pointing_command_t, rt_status_t, the
#                        primap::msg conversions and validators (messages.hpp)
#   fuzz_daemon_config   parse_daemon_config with a config file and arguments (config.hpp)
#
# `cmake --build BUILD --target fuzzers` builds them all; ctest label `fuzz` runs each for
# PRIMAP_FUZZ_SECONDS from its committed seed corpus fuzz/corpus/<name>/ (fuzz/run_fuzzer.sh).
if(NOT TARGET primap_bus OR NOT TARGET primap_messages OR NOT TARGET primap_rt_config)
  message(FATAL_ERROR "PRIMAP_BUILD_FUZZERS needs the bus, message and daemon libraries: configure with "
    "-DPRIMAP_BUILD_RT_LOOP=ON (the fuzz preset does)")
endif()
set(PRIMAP_FUZZ_LINK_FLAGS "-fsanitize=fuzzer" CACHE STRING
  "Link options of the fuzz targets (libFuzzer's main); the compile flags come from CMAKE_CXX_FLAGS")
set(PRIMAP_FUZZ_SECONDS 20 CACHE STRING "Seconds each fuzz target runs in ctest (label fuzz)")
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "PRIMAP_BUILD_FUZZERS needs clang (libFuzzer), not ${CMAKE_CXX_COMPILER_ID}: "
    "cmake --preset fuzz (clang++-14; Debian packages clang-14 libclang-rt-14-dev)")
endif()
separate_arguments(primap_fuzz_link_options UNIX_COMMAND "${PRIMAP_FUZZ_LINK_FLAGS}")

# name -> libraries; each has fuzz/<name>.cpp and fuzz/corpus/<name without fuzz_>/
set(primap_fuzz_libs_fuzz_can_command primap_bus)
set(primap_fuzz_libs_fuzz_can_status primap_bus)
set(primap_fuzz_libs_fuzz_can_emergency primap_bus)
set(primap_fuzz_libs_fuzz_udp_datagram primap_bus)
set(primap_fuzz_libs_fuzz_lcm_messages primap_messages primap_bus)
set(primap_fuzz_libs_fuzz_daemon_config primap_rt_config)  # config.cpp only
# libFuzzer -max_len per target [bytes]: a few frames / datagrams / messages, a config file.
set(primap_fuzz_maxlen_fuzz_can_command 512)
set(primap_fuzz_maxlen_fuzz_can_status 256)
set(primap_fuzz_maxlen_fuzz_can_emergency 256)
set(primap_fuzz_maxlen_fuzz_udp_datagram 128)
set(primap_fuzz_maxlen_fuzz_lcm_messages 1024)
set(primap_fuzz_maxlen_fuzz_daemon_config 2048)

set(primap_fuzzers fuzz_can_command fuzz_can_status fuzz_can_emergency fuzz_udp_datagram fuzz_lcm_messages
    fuzz_daemon_config)
foreach(t IN LISTS primap_fuzzers)
  string(REPLACE "fuzz_" "" short ${t})
  add_executable(${t} ${t}.cpp)
  target_include_directories(${t} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${t} PRIVATE primap::primap primap_warnings ${primap_fuzz_libs_${t}})
  target_link_options(${t} PRIVATE ${primap_fuzz_link_options})
  set(dict)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${short}.dict)
    set(dict --dict ${CMAKE_CURRENT_SOURCE_DIR}/${short}.dict)
  endif()
  add_test(NAME fuzz_${short}
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzzer.sh --fuzzer $<TARGET_FILE:${t}>
      --corpus ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${short} --seconds ${PRIMAP_FUZZ_SECONDS}
      --max-len ${primap_fuzz_maxlen_${t}} ${dict} --out ${CMAKE_CURRENT_BINARY_DIR}/runs/${short})
  math(EXPR timeout "${PRIMAP_FUZZ_SECONDS} + 120")
  set_tests_properties(fuzz_${short} PROPERTIES LABELS fuzz TIMEOUT ${timeout})
endforeach()
add_custom_target(fuzzers DEPENDS ${primap_fuzzers})

# fuzz/make_seeds.cpp regenerates the committed seed corpus from the protocol's example frames and
# message encodings (`cmake --build BUILD --target primap_fuzz_seeds` then run it with fuzz/corpus).
add_executable(primap_fuzz_seeds EXCLUDE_FROM_ALL make_seeds.cpp)
target_link_libraries(primap_fuzz_seeds PRIVATE primap::primap primap_bus primap_messages)
