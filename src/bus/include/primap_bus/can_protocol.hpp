#pragma once
/// \file can_protocol.hpp
/// The amplifier bus protocol (umbrella): its frames, codec, parameters and DAC scaling, and bus
/// load.
///
/// A 2 kHz controller sends one command per cycle carrying the six strut DAC commands (16-bit DAC
/// per strut, paper Sec. 5; +/-32767 counts = +/-10 V, uw-fjh-model.md "Actuator, amplifier,
/// sensor"). Six amplifiers answer with status frames. The full specification, with byte tables,
/// the latch rule and the bus-load arithmetic, is docs/can-protocol.md; these headers are its
/// implementation and the document's numbering of sections is cited in them:
///   - can_frame.hpp: the raw CAN / CAN FD frame, protocol independent;
///   - can_messages.hpp: identifiers, constants and the message types (sections 2, 4);
///   - can_params.hpp: the bus's parameters and the DAC scaling (sections 3, 7);
///   - can_codec.hpp: byte packing, checksums, encoders and decoders, the classic latch
///     (section 4);
///   - can_bus_load.hpp: worst-case frame lengths and the bus load (section 7).

#include "primap_bus/can_bus_load.hpp"
#include "primap_bus/can_codec.hpp"
#include "primap_bus/can_frame.hpp"
#include "primap_bus/can_messages.hpp"
#include "primap_bus/can_params.hpp"
