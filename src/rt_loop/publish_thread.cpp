/// \file publish_thread.cpp
/// The telemetry publisher (daemon_threads.hpp): drains the telemetry ring into the LCM status
/// channel (its own publish-only lcm::LCM) and the optional CSV log (telemetry_columns.hpp).
/// Every record taken is published or counted as a publish failure, and logged or counted as a
/// log write failure; the counts travel in the messages themselves. The log is line-buffered,
/// so a failing write is seen at the record it belongs to.

#include <array>
#include <chrono>
#include <cstdio>
#include <lcm/lcm-cpp.hpp>
#include <thread>

#include "daemon_threads.hpp"
#include "primap_support/clock.hpp"
#include "telemetry_columns.hpp"

namespace primap {
namespace daemon {

void publish_main(lcm::LCM* lcm, const std::string channel, Shared* sh, std::FILE* log,
                  PublisherCounts* counts, std::int64_t stall_from_ns, std::int64_t stall_to_ns) {
  set_thread_name("primap-publish");
  msg::RtTelemetry t;
  std::array<char, kTelemetryRowCapacity> row{};
  for (;;) {
    const std::int64_t now = support::monotonic_ns();
    if (stall_from_ns >= 0 && now >= stall_from_ns && now < stall_to_ns) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
      continue;
    }
    bool any = false;
    while (sh->telemetry.try_pop(t)) {
      any = true;
      ++counts->taken;
      t.publish_failures = counts->publish_failures;
      t.log_write_failures = counts->log_write_failures;
      const std::array<double, 6> temps = sh->temperatures_c();
      for (std::size_t i = 0; i < 6; ++i) t.strut_temperature_c[i] = temps[i];
      const primap_lcm::rt_status_t m = msg::to_lcm(t);
      if (lcm->publish(channel, &m) == 0) {
        ++counts->published;
      } else {
        ++counts->publish_failures;
      }
      if (log != nullptr) {
        const std::size_t n = format_telemetry_row(t, row.data(), row.size());
        if (n == 0 || std::fputs(row.data(), log) < 0 || std::ferror(log)) {
          ++counts->log_write_failures;
          std::clearerr(log);
        } else {
          ++counts->logged;
        }
      }
    }
    if (!any) {
      if (sh->stop_aux.load(std::memory_order_acquire) && sh->telemetry.empty_approx()) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }
}

}  // namespace daemon
}  // namespace primap
