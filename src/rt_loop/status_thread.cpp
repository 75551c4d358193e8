/// \file status_thread.cpp
/// The bus status reader (daemon_threads.hpp): a second node on the amplifier bus (so the
/// real-time thread never reads) that decodes amplifier status, thermal status and emergency
/// frames and publishes the amplifiers' latched fault bits to the real-time thread through one
/// atomic word, their statuses' times, currents and sequences, and the winding temperatures.

#include "daemon_threads.hpp"
#include "primap_bus/can_protocol.hpp"
#include "primap_support/clock.hpp"
#include "rt_policy.hpp"
#include "summary.hpp"

namespace primap {
namespace daemon {

void status_main(bus::Bus* bus, Shared* sh, AmplifierStats* st) {
  set_thread_name("primap-bus-rx");
  std::uint64_t packed = 0;
  // Until the daemon's last frame: what the amplifiers report after it (their watchdog firing
  // once commands stop, by design) is not part of this run.
  while (!sh->stop_aux.load(std::memory_order_relaxed) &&
         !sh->rt_done.load(std::memory_order_acquire)) {
    const bool readable = bus->wait_readable(20);
    sh->bus_off.store(bus->bus_off(), std::memory_order_relaxed);
    sh->bus_kernel_drops.store(static_cast<std::int64_t>(bus->stats().rx_kernel_drops),
                               std::memory_order_relaxed);
    if (!readable) continue;
    bus::CanFrame f;
    while (bus->read(f) == bus::BusResult::ok) {
      switch (bus::message_kind(f)) {
        case bus::MessageKind::status: {
          bus::AmplifierStatus s;
          if (bus::decode_status(f, s) != bus::DecodeStatus::ok) {
            ++st->rejected_frames;
            break;
          }
          ++st->status_frames;
          ++st->status_per_amplifier[s.index];
          st->faults_seen[s.index] = static_cast<std::uint8_t>(st->faults_seen[s.index] | s.faults);
          st->last[s.index] = s;
          st->have_status[s.index] = true;
          packed = with_status(packed, s);
          sh->amplifier_faults.store(packed, std::memory_order_release);
          sh->measured_current[s.index].store(s.measured_current, std::memory_order_relaxed);
          sh->status_sequence[s.index].store(s.last_sequence, std::memory_order_relaxed);
          sh->status_rx_ns[s.index].store(support::monotonic_ns(), std::memory_order_release);
          break;
        }
        case bus::MessageKind::thermal: {  // protocol 4.6: for the supervisor and the telemetry
          bus::ThermalStatus t;
          if (bus::decode_thermal(f, t) != bus::DecodeStatus::ok) {
            ++st->rejected_frames;
            break;
          }
          ++st->thermal_frames;
          st->thermal_flags_seen[t.index] =
              static_cast<std::uint8_t>(st->thermal_flags_seen[t.index] | t.flags);
          const double w = bus::celsius_from_centi(t.winding_centi_c);
          if (!st->have_thermal[t.index] || w > st->winding_peak_c[t.index])
            st->winding_peak_c[t.index] = w;
          st->have_thermal[t.index] = true;
          st->last_thermal[t.index] = t;
          sh->thermal_flags[t.index].store(t.flags, std::memory_order_relaxed);
          sh->winding_centi_c[t.index].store(t.winding_centi_c, std::memory_order_relaxed);
          break;
        }
        case bus::MessageKind::emergency: {
          bus::EmergencyStop e;
          if (bus::decode_emergency(f, e) != bus::DecodeStatus::ok) {
            ++st->rejected_frames;
            break;
          }
          ++st->emergency_frames;
          packed = with_emergency(packed, e);
          sh->amplifier_faults.store(packed, std::memory_order_release);
          break;
        }
        default:
          ++st->other_frames;
          break;
      }
    }
  }
}

}  // namespace daemon
}  // namespace primap
