# The amplifier bus component (namespace primap::bus, includes <primap_bus/...>), used by the
# daemon, the simulator and primap-bus-dump (docs/can-protocol.md):
#  - can_protocol.hpp: the protocol (header-only), an umbrella of can_frame.hpp (the raw frame),
#    can_messages.hpp (identifiers, message types), can_params.hpp (parameters, DAC scaling),
#    can_codec.hpp (CRCs, the command/status/thermal/emergency codec) and can_bus_load.hpp;
#  - transport.hpp/.cpp: the bus transports, SocketCAN and the loopback-UDP fallback;
#  - amplifier_bank.hpp: the simulated strut amplifiers (protocol section 5).
add_library(primap_bus STATIC ${CMAKE_CURRENT_SOURCE_DIR}/transport.cpp)
target_include_directories(primap_bus PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(primap_bus PUBLIC cxx_std_17)
target_link_libraries(primap_bus PUBLIC primap::primap PRIVATE primap_support primap_warnings)
