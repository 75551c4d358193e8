/// \file hold_thread.cpp
/// The hold sender ("primap-hold", SCHED_FIFO one below the real-time thread, its own bus node;
/// daemon_threads.hpp). A host that stops the real-time thread's CPU for a few ms must not look
/// like a dead controller to the amplifiers: when the real-time thread's last write is more
/// than 3 periods old but at most --keep-state-within-ms, this thread (woken every period,
/// normally on the other CPU) repeats that frame, the same hold of the last output the cycle
/// itself applies to sensor outages (docs/rt-loop.md, "Ride-through"). Beyond the hold, or when
/// the whole process stops (SIGSTOP, SIGKILL, a crash), nothing is sent and the amplifiers'
/// watchdog acts.

#include <cmath>

#include "config.hpp"
#include "daemon_threads.hpp"
#include "primap_support/clock.hpp"
#include "write_command.hpp"

namespace primap {
namespace daemon {

void hold_main(bus::Bus* bus, Shared* sh, const DaemonConfig* cfg) {
  set_thread_name("primap-hold");
  const std::int64_t period = cfg->period_ns();
  const std::int64_t after = 3 * period;
  const std::int64_t hold =
      static_cast<std::int64_t>(std::llround(cfg->keep_state_within_ms * 1e6));
  bus::StrutCommand frame{};
  std::int64_t next = support::monotonic_ns() + period;
  while (!sh->stop_aux.load(std::memory_order_relaxed) &&
         sh->hold_enabled.load(std::memory_order_relaxed)) {
    support::sleep_until(next);
    next += period;
    const std::int64_t now = support::monotonic_ns();
    if (next < now) next = now + period;
    const std::int64_t last = sh->last_write_ns.load(std::memory_order_acquire);
    if (last < 0 || now - last <= after || now - last > hold) continue;
    sh->hold_busy.store(1, std::memory_order_seq_cst);
    if (sh->hold_enabled.load(std::memory_order_seq_cst)) {
      sh->last_frame.read(frame);
      if (write_command(*bus, cfg->bus_format, frame) == 0)
        sh->hold_frames.fetch_add(1, std::memory_order_relaxed);
    }
    sh->hold_busy.store(0, std::memory_order_seq_cst);
  }
}

}  // namespace daemon
}  // namespace primap
