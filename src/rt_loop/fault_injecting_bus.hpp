#pragma once
/// \file fault_injecting_bus.hpp
/// A test hook on the amplifier bus (`--inject-write-errors AT_S:FOR_MS`; docs/rt-loop.md,
/// "Bus faults"): a bus::Bus decorator that, within a CLOCK_MONOTONIC window, refuses every
/// write as a full transmit queue (ENOBUFS) would, without reaching the wrapped bus. Outside the
/// window it forwards every call. The daemon's real-time loop writes through it; its shutdown
/// frames and the other nodes (status reader, hold sender) use the wrapped or their own buses.
///
/// Invariants: a refused write returns BusResult::would_block and counts in injected(); the
/// wrapped bus's counters (stats(), mirrored here after every forwarded call) never see it. The
/// wrapped bus must outlive the decorator and keeps its descriptor.

#include <cstdint>

#include "primap_bus/transport.hpp"
#include "primap_support/clock.hpp"

namespace primap {
namespace daemon {

/// The window of refused writes [from_ns, to_ns) (from_ns < 0: never).
struct WriteFaultWindow {
  std::int64_t from_ns = -1;  ///< [ns] CLOCK_MONOTONIC start (-1: off)
  std::int64_t to_ns = -1;    ///< [ns] its end
  constexpr bool active(std::int64_t now_ns) const noexcept {
    return from_ns >= 0 && now_ns >= from_ns && now_ns < to_ns;
  }
};

class FaultInjectingBus final : public bus::Bus {
 public:
  /// The clock the window is judged against (support::monotonic_ns; a test passes its own).
  using Clock = std::int64_t (*)() noexcept;

  FaultInjectingBus(bus::Bus& inner, WriteFaultWindow window,
                    Clock clock = &support::monotonic_ns) noexcept
      : bus::Bus(bus::BusSpec{inner.kind(), {}, 0, inner.spec()}, inner.fd(), inner.supports_fd()),
        inner_(inner),
        window_(window),
        clock_(clock) {
    options_ = inner.options();
    mirror();
  }
  /// The wrapped bus owns the descriptor: the base class must not close it.
  ~FaultInjectingBus() override { fd_ = -1; }

  bus::BusResult write(const bus::CanFrame& frame) noexcept override {
    if (window_.active(clock_())) {
      ++injected_;
      return bus::BusResult::would_block;
    }
    const bus::BusResult r = inner_.write(frame);
    mirror();
    return r;
  }
  bus::BusResult read(bus::CanFrame& frame) noexcept override {
    const bus::BusResult r = inner_.read(frame);
    mirror();
    return r;
  }
  bool wait_readable(int timeout_ms) noexcept override {
    const bool r = inner_.wait_readable(timeout_ms);
    mirror();
    return r;
  }

  /// Frames refused so far.
  std::int64_t injected() const noexcept { return injected_; }
  const WriteFaultWindow& window() const noexcept { return window_; }

 private:
  void mirror() noexcept {
    stats_ = inner_.stats();
    last_errno_ = inner_.last_errno();
    bus_off_ = inner_.bus_off();
  }

  bus::Bus& inner_;
  WriteFaultWindow window_;
  Clock clock_;
  std::int64_t injected_ = 0;
};

}  // namespace daemon
}  // namespace primap
