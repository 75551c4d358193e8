/// \file thermal_thread.cpp
/// The thermal supervisor thread ("primap-thermal", normal scheduling, at most 10 Hz;
/// daemon_threads.hpp): every 1 / --thermal-rate seconds, the reported temperatures and the
/// locked mask into ThermalSupervisor::tick(), which prepares a second PointingMapping and
/// publishes it through a DoubleBuffer (thermal_supervisor.hpp); the real-time thread takes it
/// at a cycle boundary (rt_cycle.hpp, "Thermal re-weighting").

#include <algorithm>
#include <cmath>

#include "daemon_threads.hpp"
#include "primap_support/clock.hpp"
#include "thermal_supervisor.hpp"

namespace primap {
namespace daemon {

void thermal_main(Shared* sh, ThermalSupervisor* sup, double rate_hz) {
  set_thread_name("primap-thermal");
  const std::int64_t period = static_cast<std::int64_t>(std::llround(1e9 / rate_hz));
  std::int64_t next = support::monotonic_ns() + period;
  std::int64_t last = -1;
  while (!sh->stop_aux.load(std::memory_order_relaxed) &&
         !sh->rt_done.load(std::memory_order_acquire)) {
    // Short sleeps, so that the end of the run is not delayed by a whole supervisor period.
    const std::int64_t now = support::monotonic_ns();
    if (now < next) {
      support::sleep_until(std::min(next, now + 20000000));
      continue;
    }
    next += period;
    if (next < now) next = now + period;
    const double dt = last < 0 ? 1.0 / rate_hz : static_cast<double>(now - last) * 1e-9;
    last = now;
    sup->tick(sh->temperatures_c(), sh->locked_struts.load(std::memory_order_acquire), dt);
  }
}

}  // namespace daemon
}  // namespace primap
