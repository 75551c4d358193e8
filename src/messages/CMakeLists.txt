# The LCM messages of the daemon and the simulator (lcmtypes/) and their plain mirrors.
# --- lcm types (lcmtypes/) ---
# C++ for the LCM messages is generated at build time into the build tree (never committed).
# LCM is located directly: Debian's lcm.pc pulls in glib's development headers.
find_program(PRIMAP_LCM_GEN lcm-gen)
find_library(PRIMAP_LCM_LIBRARY lcm)
find_path(PRIMAP_LCM_INCLUDE_DIR lcm/lcm-cpp.hpp)
if(NOT PRIMAP_LCM_GEN)
  message(FATAL_ERROR "lcm-gen not found: install the Debian package liblcm-bin "
    "(tools/install-deps.sh) or set PRIMAP_LCM_GEN, or configure with -DPRIMAP_BUILD_RT_LOOP=OFF")
endif()
if(NOT PRIMAP_LCM_LIBRARY OR NOT PRIMAP_LCM_INCLUDE_DIR)
  message(FATAL_ERROR "liblcm not found (library: '${PRIMAP_LCM_LIBRARY}', header lcm/lcm-cpp.hpp: "
    "'${PRIMAP_LCM_INCLUDE_DIR}'): install liblcm-dev (tools/install-deps.sh) or set "
    "PRIMAP_LCM_LIBRARY and PRIMAP_LCM_INCLUDE_DIR, or configure with -DPRIMAP_BUILD_RT_LOOP=OFF")
endif()
set(primap_lcm_type_names psd_sample_t pointing_command_t rt_status_t)
set(primap_lcm_gen_dir ${CMAKE_CURRENT_BINARY_DIR}/lcmtypes)
set(primap_lcm_sources)
set(primap_lcm_headers)
foreach(t IN LISTS primap_lcm_type_names)
  list(APPEND primap_lcm_sources ${PROJECT_SOURCE_DIR}/lcmtypes/${t}.lcm)
  list(APPEND primap_lcm_headers ${primap_lcm_gen_dir}/primap_lcm/${t}.hpp)
endforeach()
add_custom_command(
  OUTPUT ${primap_lcm_headers}
  COMMAND ${PRIMAP_LCM_GEN} --cpp --cpp-hpath ${primap_lcm_gen_dir} ${primap_lcm_sources}
  DEPENDS ${primap_lcm_sources}
  COMMENT "lcm-gen: C++ for primap_lcm message types"
  VERBATIM)
add_custom_target(primap_lcmtypes_generate DEPENDS ${primap_lcm_headers})
# Consumers: #include <primap_lcm/psd_sample_t.hpp>; SYSTEM keeps our warning flags off
# generated code.
add_library(primap_lcmtypes INTERFACE)
add_dependencies(primap_lcmtypes primap_lcmtypes_generate)
target_include_directories(primap_lcmtypes SYSTEM INTERFACE
  ${primap_lcm_gen_dir} ${PRIMAP_LCM_INCLUDE_DIR})
target_link_libraries(primap_lcmtypes INTERFACE ${PRIMAP_LCM_LIBRARY})
# LCM 1.3.1's lcm_coretypes.h encodes/decodes double through an (int64_t*) cast: with strict
# aliasing GCC -O2 drops those stores and decoded doubles read back as whatever was there
# before (tests/unit/messages/test_messages.cpp catches it). Every consumer of the generated code needs this.
target_compile_options(primap_lcmtypes INTERFACE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-fno-strict-aliasing>)
# primap_msg/messages.hpp: the plain structs the real-time thread sees, their conversion to and
# from the LCM types, and their validation (namespace primap::msg). Used by the daemon and the
# simulator.
add_library(primap_messages INTERFACE)
target_include_directories(primap_messages INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(primap_messages INTERFACE primap::primap primap_support primap_lcmtypes)
# --- the same types for the LCM ecosystem's tools (docs/recordings.md) ---
# Python (lcm-gen --python; pure Python, needs no lcm module): the log reader
# python/primap/lcmlog.py imports package primap_lcm from here. Always generated.
set(primap_lcm_python_dir ${CMAKE_CURRENT_BINARY_DIR}/python)
set(primap_lcm_python_files ${primap_lcm_python_dir}/primap_lcm/__init__.py)
foreach(t IN LISTS primap_lcm_type_names)
  list(APPEND primap_lcm_python_files ${primap_lcm_python_dir}/primap_lcm/${t}.py)
endforeach()
add_custom_command(
  OUTPUT ${primap_lcm_python_files}
  COMMAND ${CMAKE_COMMAND} -E rm -rf ${primap_lcm_python_dir}/primap_lcm
  COMMAND ${PRIMAP_LCM_GEN} --python --ppath ${primap_lcm_python_dir} ${primap_lcm_sources}
  DEPENDS ${primap_lcm_sources}
  COMMENT "lcm-gen: Python for primap_lcm message types"
  VERBATIM)
add_custom_target(primap_lcmtypes_python ALL DEPENDS ${primap_lcm_python_files})
set(PRIMAP_LCM_PYTHON_DIR ${primap_lcm_python_dir} CACHE INTERNAL "lcm-gen'd Python types")
# Java (lcm-gen --java): primap_lcmtypes.jar, the types lcm-spy decodes the channels with
# (tools/lcm-spy.sh), and primap_spy_probe.jar (tools/lcm_spy_probe/: lcm-spy with a dump of its
# channel table, for tests/lcm/spy_screenshot.sh). Only where a JDK and Debian's lcm.jar
# (liblcm-java) are present; otherwise said once here and the spy test skips.
find_package(Java 1.8 COMPONENTS Development QUIET)
find_file(PRIMAP_LCM_JAR lcm.jar PATHS /usr/share/java /usr/local/share/java)
set(PRIMAP_LCM_JAVA_DIR "" CACHE INTERNAL "directory of primap_lcmtypes.jar ('' if not built)")
if(Java_FOUND AND PRIMAP_LCM_JAR)
  include(UseJava)
  set(primap_lcm_java_dir ${CMAKE_CURRENT_BINARY_DIR}/java)
  set(primap_lcm_java_files)
  foreach(t IN LISTS primap_lcm_type_names)
    list(APPEND primap_lcm_java_files ${primap_lcm_java_dir}/primap_lcm/${t}.java)
  endforeach()
  add_custom_command(
    OUTPUT ${primap_lcm_java_files}
    COMMAND ${PRIMAP_LCM_GEN} --java --jpath ${primap_lcm_java_dir} ${primap_lcm_sources}
    DEPENDS ${primap_lcm_sources}
    COMMENT "lcm-gen: Java for primap_lcm message types"
    VERBATIM)
  add_jar(primap_lcmtypes_jar SOURCES ${primap_lcm_java_files} INCLUDE_JARS ${PRIMAP_LCM_JAR}
    OUTPUT_NAME primap_lcmtypes OUTPUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
  add_jar(primap_spy_probe_jar SOURCES ${PROJECT_SOURCE_DIR}/tools/lcm_spy_probe/lcm/spy/PrimapSpyProbe.java
    INCLUDE_JARS ${PRIMAP_LCM_JAR} OUTPUT_NAME primap_spy_probe OUTPUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
  set(PRIMAP_LCM_JAVA_DIR ${CMAKE_CURRENT_BINARY_DIR} CACHE INTERNAL
    "directory of primap_lcmtypes.jar ('' if not built)")
else()
  message(STATUS "primap: no JDK (javac) or no lcm.jar (Debian liblcm-java): the Java types for "
    "lcm-spy are not built (tools/install-deps.sh installs both)")
endif()
