#pragma once
/// \file periodic_loop.hpp
/// The one skeleton of the daemon's real-time loops (docs/rt-loop.md, "Threads"): absolute
/// CLOCK_MONOTONIC wake-ups every period (clock_nanosleep TIMER_ABSTIME), missed periods counted
/// and skipped as cyclictest does (rt_thread.hpp next_deadline). What a cycle does is the step's:
/// the pointing loop's (RtCycle, rt_thread_main.cpp) or the calibration sequencer's.
///
/// A Step provides, all noexcept and allocation-free:
///   bool running();                                  // false ends the loop (checked per cycle)
///   void on_wake(std::int64_t wake_ns, std::int64_t deadline_ns);   // read, step, write
///   void on_cycle_end(std::int64_t wake_ns, std::int64_t end_ns, std::int64_t missed);
/// on_cycle_end sees the clock after the cycle's writes and the periods it overran (0: none).

#include <cstdint>

#include "rt_thread.hpp"

namespace primap {
namespace daemon {

/// Runs `step` every `period_ns` (> 0) from one period after now until step.running() is false.
/// \return the next deadline [ns] (the shutdown frames keep the cadence from there).
template <class Step>
std::int64_t run_periodic_loop(std::int64_t period_ns, Step& step) noexcept {
  std::int64_t deadline = support::monotonic_ns() + period_ns;
  while (step.running()) {
    support::sleep_until(deadline);
    const std::int64_t wake = support::monotonic_ns();
    step.on_wake(wake, deadline);
    const std::int64_t end = support::monotonic_ns();
    std::int64_t missed = 0;
    deadline = next_deadline(deadline, period_ns, end, missed);
    step.on_cycle_end(wake, end, missed);
  }
  return deadline;
}

}  // namespace daemon
}  // namespace primap
