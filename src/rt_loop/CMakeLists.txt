# rt_loop: the real-time daemon, its bus layer (SocketCAN and the UDP fallback), and the LCM types.
# --- lcm types (lcmtypes/) ---
# --- bus and CAN protocol ---
# can_protocol.hpp (frame codec, header-only) and the bus transports (SocketCAN, loopback UDP).
add_library(primap_bus STATIC ${CMAKE_CURRENT_SOURCE_DIR}/bus.cpp)
target_include_directories(primap_bus PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(primap_bus PUBLIC cxx_std_17)
target_link_libraries(primap_bus PUBLIC primap::primap PRIVATE primap_warnings)
# --- daemon ---
