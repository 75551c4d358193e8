#pragma once
/// \file write_command.hpp
/// One strut command onto the amplifier bus: a CAN FD frame or the classic pair
/// (docs/can-protocol.md 4.1, 4.2). Shared by the real-time thread, its calibration step and
/// the hold sender.

#include "primap/status.hpp"
#include "primap_bus/can_protocol.hpp"
#include "primap_bus/transport.hpp"

namespace primap {
namespace daemon {

/// Writes `c` in format `fmt` without blocking. \return the number of frames not written (an
/// encode failure counts every frame of the format). noexcept, allocation-free.
inline int write_command(bus::Bus& b, bus::FrameFormat fmt, const bus::StrutCommand& c) noexcept {
  int failed = 0;
  if (fmt == bus::FrameFormat::fd) {
    bus::CanFrame f;
    if (bus::encode_command(c, f) != Status::ok) return 1;
    if (b.write(f) != bus::BusResult::ok) ++failed;
  } else {
    bus::CanFrame first;
    bus::CanFrame second;
    if (bus::encode_command_classic(c, first, second) != Status::ok) return 2;
    if (b.write(first) != bus::BusResult::ok) ++failed;
    if (b.write(second) != bus::BusResult::ok) ++failed;
  }
  return failed;
}

}  // namespace daemon
}  // namespace primap
