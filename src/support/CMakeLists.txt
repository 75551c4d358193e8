# Support code shared by the programs (namespace primap::support, includes <primap_support/...>):
#  - clock.hpp: the monotonic clock and the absolute-deadline sleep;
#  - signals.hpp: the SIGINT/SIGTERM stop flag;
#  - rt_setup.hpp: real-time set-up (locked memory, prefaulted stack, SCHED_FIFO, affinity);
#  - stats.hpp: fixed-size histogram and RMS accumulator;
#  - format.hpp: the number formatter for messages;
#  - cli.hpp: command-line validators and conventions on CLI11 (libcli11-dev);
#  - spec.hpp: the one parser of two-part values, A:B and I@T;
#  - json.hpp: JSON documents on nlohmann/json (nlohmann-json3-dev).
# Not part of the installed library.
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
add_library(primap_support INTERFACE)
target_include_directories(primap_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(primap_support INTERFACE primap::primap CLI11::CLI11 nlohmann_json::nlohmann_json)
