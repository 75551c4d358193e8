#pragma once
/// \file shared_state.hpp
/// The state the daemon's threads share (docs/rt-loop.md, "Threads"): allocated once before any
/// thread starts, every member lock-free (atomics, LatestValue mailboxes, one SpscQueue). The
/// real-time thread reads its cycle's inputs from it with fill_cycle_input().

#include <array>
#include <atomic>
#include <climits>
#include <cstddef>
#include <cstdint>
#include <limits>

#include "cycle_io.hpp"
#include "primap/rt/latest_value.hpp"
#include "primap/rt/spsc_queue.hpp"
#include "primap_bus/can_protocol.hpp"
#include "primap_msg/messages.hpp"

namespace primap {
namespace daemon {

inline constexpr std::size_t kTelemetryCapacity = 8192;  // 4 s of telemetry at 2 kHz

/// A PSD sample as handed to the RT thread (the mailbox's initial value has seq = -1: none).
inline msg::PsdSample no_sample() noexcept {
  msg::PsdSample s;
  s.seq = -1;
  return s;
}

/// State shared between the threads.
struct Shared {
  static constexpr std::size_t kAmplifiers = static_cast<std::size_t>(bus::kAmplifierCount);
  rt::LatestValue<msg::PsdSample> psd{no_sample()};
  rt::LatestValue<msg::PointingCommand> command{};
  rt::SpscQueue<msg::RtTelemetry, kTelemetryCapacity> telemetry;
  std::atomic<bool> stop_rt{false};
  std::atomic<bool> stop_aux{false};
  /// The RT thread has written its last (zero-current) frame.
  std::atomic<bool> rt_done{false};
  std::atomic<long> rt_tid{0};
  /// Receive-side rejections (PSD), for the telemetry's invalid_samples field.
  std::atomic<std::int64_t> rx_psd_rejected{0};
  std::atomic<std::int64_t> rx_psd_out_of_range{0};  ///< of those, psd_beyond_range()
  /// Byte i (0..5): latched fault bits (kFaultLatchingMask) last reported by amplifier i;
  /// kHardStopBit: an emergency stop from the operator or another controller was received.
  std::atomic<std::uint64_t> amplifier_faults{0};
  /// [ns] CLOCK_MONOTONIC reception time of amplifier i's last status (-1: none yet), and the
  /// current it reported [counts] (stored before the time, so a reader that sees the time sees
  /// that status's current or a newer one).
  std::array<std::atomic<std::int64_t>, kAmplifiers> status_rx_ns{};
  std::array<std::atomic<std::int16_t>, kAmplifiers> measured_current{};
  std::array<std::atomic<std::uint16_t>, kAmplifiers> status_sequence{};
  /// The CAN controller reported bus-off (SocketCAN error frames).
  std::atomic<bool> bus_off{false};
  /// The hold sender (hold_thread.cpp): the last frame the real-time thread wrote and when.
  rt::LatestValue<bus::StrutCommand> last_frame{};
  std::atomic<std::int64_t> last_write_ns{-1};
  /// Set by the real-time thread before its shutdown frames; hold_busy is up while the hold
  /// sender is between checking hold_enabled and finishing its write.
  std::atomic<bool> hold_enabled{true};
  std::atomic<int> hold_busy{0};
  std::atomic<std::int64_t> hold_frames{0};
  /// Drop accounting (docs/rt-loop.md, "Counters"): PSD samples written into the mailbox, the
  /// receive validator's sequence gaps and resyncs, the status socket's kernel drops.
  std::atomic<std::int64_t> psd_written{0};
  std::atomic<std::int64_t> psd_sequence_gaps{0};
  std::atomic<std::int64_t> psd_resyncs{0};
  std::atomic<std::int64_t> bus_kernel_drops{0};
  /// New samples the real-time thread read, stored at its end.
  std::atomic<std::int64_t> psd_taken_final{0};
  /// Thermal status (protocol 4.6) of amplifier i, from the bus reader: winding temperature
  /// [0.01 C] (kNoTemperature: none yet) and flags. Read by the supervisor and the publisher.
  static constexpr std::int32_t kNoTemperature = INT32_MIN;
  std::array<std::atomic<std::int32_t>, kAmplifiers> winding_centi_c{};
  std::array<std::atomic<std::uint8_t>, kAmplifiers> thermal_flags{};
  /// The struts the real-time cycle has locked (RtCycle::locked_struts()), for the supervisor.
  std::atomic<std::uint8_t> locked_struts{0};

  Shared() {
    for (auto& t : winding_centi_c) t.store(kNoTemperature, std::memory_order_relaxed);
    for (auto& t : status_rx_ns) t.store(-1, std::memory_order_relaxed);
    for (auto& m : measured_current) m.store(0, std::memory_order_relaxed);
  }

  /// The six winding temperatures [C], NaN where none was reported.
  std::array<double, 6> temperatures_c() const noexcept {
    std::array<double, 6> t{};
    for (std::size_t i = 0; i < 6; ++i) {
      const std::int32_t c = winding_centi_c[i].load(std::memory_order_relaxed);
      t[i] = c == kNoTemperature ? std::numeric_limits<double>::quiet_NaN() : 0.01 * c;
    }
    return t;
  }

  /// The real-time cycle's inputs other than its clock (`wake_ns`, `deadline_ns`) and the
  /// telemetry ring's drop count (the real-time thread's own): the newest PSD sample and command
  /// (kept in `in` when the mailbox has nothing new), the receive and bus counters and the
  /// amplifiers' last statuses. `psd_taken` counts the new samples read (the mailbox's
  /// overwritten count is psd_written minus it; one may still be in flight). noexcept, no
  /// allocation, no lock.
  void fill_cycle_input(CycleInput& in, std::int64_t& psd_taken) noexcept {
    if (psd.read(in.sample)) ++psd_taken;
    in.psd_overwritten = psd_written.load(std::memory_order_acquire) - psd_taken;
    in.psd_sequence_gaps = psd_sequence_gaps.load(std::memory_order_relaxed);
    in.psd_resyncs = psd_resyncs.load(std::memory_order_relaxed);
    in.bus_kernel_drops = bus_kernel_drops.load(std::memory_order_relaxed);
    if (command.read(in.lcm_command)) in.have_lcm_command = true;
    in.amplifier_faults = amplifier_faults.load(std::memory_order_acquire);
    for (std::size_t i = 0; i < kAmplifiers; ++i) {
      in.status_rx_ns[i] = status_rx_ns[i].load(std::memory_order_acquire);
      in.measured_current[i] = measured_current[i].load(std::memory_order_relaxed);
      in.status_sequence[i] = status_sequence[i].load(std::memory_order_relaxed);
    }
    in.bus_off = bus_off.load(std::memory_order_relaxed);
    in.receive_rejects = rx_psd_rejected.load(std::memory_order_relaxed);
    in.receive_out_of_range = rx_psd_out_of_range.load(std::memory_order_relaxed);
  }
};

}  // namespace daemon
}  // namespace primap
