/// \file rt_thread_main.cpp
/// The real-time thread (daemon_threads.hpp): one periodic loop (periodic_loop.hpp) whose step
/// is the pointing cycle (RtCycle) or, with `--calibrate`, the calibration sequencer; then the
/// same shutdown. Steady-state system calls: clock_nanosleep, the (vDSO) clock read and the bus
/// write (sendto / send). No LCM, no allocation, no lock.

#include <atomic>
#include <cstddef>
#include <cstdint>

#include "alloc_probe.hpp"
#include "calibration.hpp"
#include "config.hpp"
#include "daemon_threads.hpp"
#include "loop_stats.hpp"
#include "periodic_loop.hpp"
#include "rt_cycle.hpp"
#include "rt_policy.hpp"
#include "rt_thread.hpp"
#include "write_command.hpp"

namespace primap {
namespace daemon {
namespace {

constexpr std::size_t kRtStackPrefault = 256 * 1024;

/// The pointing cycle as the loop's step.
class PointingStep {
 public:
  explicit PointingStep(RtContext& c) noexcept
      : cfg_(*c.cfg),
        sh_(*c.shared),
        st_(*c.stats),
        cycle_(*c.cycle),
        bus_(*c.bus),
        warmup_(c.cfg->warmup_cycles()) {
    in_.sample = no_sample();
  }
  bool running() const noexcept { return !sh_.stop_rt.load(std::memory_order_relaxed); }
  void on_wake(std::int64_t wake_ns, std::int64_t deadline_ns) noexcept {
    in_.wake_ns = wake_ns;
    in_.deadline_ns = deadline_ns;
    if (cycle_.cycle() == warmup_) {
      // Steady state from here: the name change is the marker the timing test looks for in
      // the thread's strace (the last system call that is not sleep, clock or bus write).
      set_thread_name("primap-rt");
      alloc_probe::arm_this_thread();
      st_.alloc_probe_armed = true;
      if (cfg_.selftest_rt_alloc) alloc_probe::allocate_once_for_selftest();
    }
    // --- read, step, write ---
    sh_.fill_cycle_input(in_, psd_taken_);
    in_.telemetry_drops = st_.telemetry_drops;
    cycle_.step(in_, out_);
    if (cycle_.locked_struts() != sh_.locked_struts.load(std::memory_order_relaxed)) {
      sh_.locked_struts.store(cycle_.locked_struts(),
                              std::memory_order_release);  // for the thermal supervisor
    }
    failed_ = write_command(bus_, cfg_.bus_format, out_.frame);
  }
  void on_cycle_end(std::int64_t wake_ns, std::int64_t end_ns, std::int64_t missed) noexcept {
    cycle_.on_write_result(failed_, end_ns - wake_ns, missed);
    sh_.last_frame.write(out_.frame);
    sh_.last_write_ns.store(end_ns, std::memory_order_release);
    // --- push ---
    if (out_.telemetry_due) {
      if (missed > 0) out_.telemetry.flags |= msg::rt_flags::overrun;
      if (!sh_.telemetry.try_push(out_.telemetry)) ++st_.telemetry_drops;
    }
  }
  std::int64_t psd_taken() const noexcept { return psd_taken_; }

 private:
  const DaemonConfig& cfg_;
  Shared& sh_;
  LoopStats& st_;
  RtCycle& cycle_;
  bus::Bus& bus_;
  const std::int64_t warmup_;
  CycleInput in_;
  CycleOutput out_;
  std::int64_t psd_taken_ = 0;
  int failed_ = 0;
};

/// The calibration sequence as the loop's step (calibration.hpp): the same wake/read/write/hold
/// rules, until the sequencer is done or aborted (any fault, or stop_rt from a signal).
class CalibrationStep {
 public:
  explicit CalibrationStep(RtContext& c) noexcept
      : cfg_(*c.cfg), sh_(*c.shared), seq_(*c.calibration), bus_(*c.bus) {
    in_.sample = no_sample();
  }
  bool running() const noexcept { return !seq_.finished(); }
  void on_wake(std::int64_t wake_ns, std::int64_t /*deadline_ns*/) noexcept {
    in_.wake_ns = wake_ns;
    sh_.psd.read(in_.sample);
    in_.amplifier_faults = sh_.amplifier_faults.load(std::memory_order_acquire);
    for (std::size_t i = 0; i < Shared::kAmplifiers; ++i)
      in_.status_rx_ns[i] = sh_.status_rx_ns[i].load(std::memory_order_acquire);
    in_.stop_requested = sh_.stop_rt.load(std::memory_order_relaxed);
    frame_ = seq_.step(in_);
    seq_.on_write_result(write_command(bus_, cfg_.bus_format, frame_));
  }
  void on_cycle_end(std::int64_t /*wake_ns*/, std::int64_t end_ns,
                    std::int64_t /*missed*/) noexcept {
    sh_.last_frame.write(frame_);
    sh_.last_write_ns.store(end_ns, std::memory_order_release);
  }

 private:
  const DaemonConfig& cfg_;
  Shared& sh_;
  CalibrationSequencer& seq_;
  bus::Bus& bus_;
  CalibrationInput in_;
  bus::StrutCommand frame_{};
};

/// The last frames on the bus are zero-current commands, one per period from `deadline`
/// (`frame()` gives each). First the hold sender is switched off and any write of its still in
/// flight waits out (bounded: one frame write), so nothing it sends can follow them.
/// \return the failed frame writes.
template <class SafeFrame>
std::int64_t send_shutdown_frames(const RtContext& c, std::int64_t deadline,
                                  SafeFrame&& frame) noexcept {
  Shared& sh = *c.shared;
  sh.hold_enabled.store(false, std::memory_order_seq_cst);
  while (sh.hold_busy.load(std::memory_order_seq_cst) != 0) {
    support::sleep_until(support::monotonic_ns() +
                         20000);  // let a lower-priority hold sender on this CPU finish
  }
  const std::int64_t period = c.cfg->period_ns();
  std::int64_t failed = 0;
  for (int i = 0; i < c.cfg->safe_frames; ++i) {
    support::sleep_until(deadline);
    failed += write_command(*c.shutdown_bus, c.cfg->bus_format, frame());
    deadline += period;
  }
  return failed;
}

}  // namespace

void* rt_main(void* arg) {
  RtContext& c = *static_cast<RtContext*>(arg);
  Shared& sh = *c.shared;
  LoopStats& st = *c.stats;
  set_thread_name("primap-rt-init");
  sh.rt_tid.store(this_tid(), std::memory_order_release);
  support::prefault_stack(kRtStackPrefault);

  PointingStep step(c);
  const std::int64_t deadline = run_periodic_loop(c.cfg->period_ns(), step);
  st.write_errors +=
      send_shutdown_frames(c, deadline, [&c]() noexcept { return c.cycle->shutdown_frame(); });
  st.cycles = c.cycle->cycle();
  sh.psd_taken_final.store(step.psd_taken(), std::memory_order_release);
  st.rt_allocations = alloc_probe::this_thread_count();
  alloc_probe::disarm_this_thread();
  set_thread_name("primap-rt-done");
  sh.rt_done.store(true, std::memory_order_release);
  return nullptr;
}

void* calibration_main(void* arg) {
  RtContext& c = *static_cast<RtContext*>(arg);
  Shared& sh = *c.shared;
  set_thread_name("primap-calib");
  sh.rt_tid.store(this_tid(), std::memory_order_release);
  support::prefault_stack(kRtStackPrefault);
  alloc_probe::arm_this_thread();

  CalibrationStep step(c);
  const std::int64_t deadline = run_periodic_loop(c.cfg->period_ns(), step);
  c.stats->write_errors +=
      send_shutdown_frames(c, deadline, [&c]() noexcept { return c.calibration->safe_frame(); });
  c.stats->rt_allocations = alloc_probe::this_thread_count();
  alloc_probe::disarm_this_thread();
  sh.rt_done.store(true, std::memory_order_release);
  return nullptr;
}

}  // namespace daemon
}  // namespace primap
