#pragma once
/// \file loop_stats.hpp
/// What the real-time thread measures: LoopStats (histograms and counters) and CycleCounters
/// (the cycle's own counters, rt_cycle.hpp). Fixed-size, filled without allocation, read after
/// the thread is joined (summary.hpp formats them). Apart from the summary so that the
/// real-time cycle's translation units include no JSON
/// (tests/unit/rt_loop/test_rt_cycle_includes.cpp).

#include <array>
#include <cstdint>

#include "primap_support/stats.hpp"

namespace primap {
namespace daemon {

/// Wake-up latency histogram: 1 us bins [ns units] up to 1000 us (cyclictest -h), then 80
/// logarithmic bins, 8 per octave, up to 1.024 s: on a starved host (wake-ups several ms late)
/// the percentiles stay defined, to 9 % (stats.hpp).
using WakeLatencyHistogram = support::Histogram<1000, 80>;
inline constexpr std::int64_t kWakeLatencyBinNs = 1000;
/// Controller compute time histogram: 0.1 us bins [ns units] up to 200 us, then overflow.
using ComputeTimeHistogram = support::Histogram<2000>;
inline constexpr std::int64_t kComputeTimeBinNs = 100;

/// Counters and distributions accumulated by the real-time thread.
struct LoopStats {
  WakeLatencyHistogram wake_latency_ns{
      kWakeLatencyBinNs};  ///< [ns] wake-up minus deadline, after warm-up
  ComputeTimeHistogram compute_ns{
      kComputeTimeBinNs};  ///< [ns] PointingController::step, closed-loop cycles after warm-up
  ComputeTimeHistogram cycle_ns{
      kComputeTimeBinNs};            ///< [ns] wake-up to bus write done, every cycle after warm-up
  std::int64_t cycles = 0;           ///< loop iterations (including warm-up and shutdown frames)
  std::int64_t warmup_cycles = 0;    ///< of which warm-up
  std::int64_t overruns = 0;         ///< deadlines missed and skipped (cyclictest semantics)
  std::int64_t stale_samples = 0;    ///< cycles without a PSD sample younger than --stale-after-us
  std::int64_t invalid_samples = 0;  ///< cycles whose PSD sample failed the real-time re-check
  std::int64_t amplifier_fault_cycles =
      0;                                ///< cycles held safe because an amplifier reported a fault
  std::int64_t controller_rejects = 0;  ///< cycles the controller rejected (non-finite / overflow)
  std::int64_t safe_cycles = 0;         ///< cycles that sent the zero-current command
  std::int64_t closed_loop_cycles = 0;  ///< cycles that sent controller output
  std::int64_t resumes = 0;             ///< transitions safe -> closed loop (restarts + kept)
  std::int64_t restarts = 0;            ///< ... of them with fresh compensator states (reset())
  std::int64_t kept_state_resumes = 0;  ///< ... of them after a short sensor outage, states kept
  std::int64_t saturated_cycles = 0;    ///< closed-loop cycles with a limited output
  std::int64_t write_errors = 0;     ///< bus writes refused (EAGAIN/ENOBUFS or other), not retried
  std::int64_t telemetry_drops = 0;  ///< telemetry records lost on a full SPSC ring
  std::int64_t fresh_samples = 0;    ///< new PSD samples used in closed loop (tracking statistics)
  std::int64_t shutdown_frames = 0;  ///< zero-current frames written at shutdown
  std::uint16_t last_sequence = 0;   ///< sequence of the last command frame
  support::RmsAccumulator
      alpha_error_rad;                     ///< [rad] alpha_d - alpha over fresh closed-loop samples
  support::RmsAccumulator beta_error_rad;  ///< [rad] beta_d - beta
  std::array<support::RmsAccumulator, 6>
      strut_input_pct;               ///< [percent] 100 x DAC / 32767, closed-loop cycles
  bool alloc_probe_armed = false;    ///< the allocation probe was armed after warm-up
  std::uint64_t rt_allocations = 0;  ///< allocations by the RT thread after warm-up
};

/// Counters of the cycle beyond LoopStats (rt_cycle.hpp; docs/rt-loop.md, "The summary").
struct CycleCounters {
  std::int64_t held_cycles = 0;  ///< cycles that held the last output (sensor outage)
  std::int64_t amplifier_silent_cycles =
      0;                              ///< cycles with an amplifier's status too old (or none)
  std::int64_t bus_fault_cycles = 0;  ///< cycles safe because of failed writes or bus-off
  std::int64_t sensor_timeouts = 0;   ///< sensor outages that outlasted the hold (-> safe)
  /// Cycles made safe at once because the PSD read the payload beyond its range (no hold).
  std::int64_t psd_out_of_range_cycles = 0;
  std::int64_t engagements = 0;   ///< engagements from the measured state (start + after safe)
  std::int64_t held_resumes = 0;  ///< holds that ended with fresh data (states kept)
  std::int64_t consecutive_write_failures = 0;  ///< current run of failed writes
  std::int64_t max_consecutive_write_failures = 0;
  std::int64_t first_closed_cycle = -1;     ///< cycle number of the first closed cycle
  std::int64_t slew_limited_cycles = 0;     ///< cycles whose command in force was slew-limited
  std::int64_t catch_up_cycles = 0;         ///< closed cycles that woke >= 2 periods after the last
  std::int64_t catch_up_steps = 0;          ///< controller steps they caught up (RtCycle::catch_up)
  std::int64_t timing_fallbacks = 0;        ///< swaps to the fallback compensators
  std::int64_t timing_recoveries = 0;       ///< swaps back to the nominal ones
  std::int64_t timing_fallback_cycles = 0;  ///< closed cycles run on the fallback compensators
  std::int64_t timing_swap_refusals = 0;    ///< swaps swap_compensators refused (kept as it was)
  std::int64_t timing_intermediate_entries = 0;  ///< swaps nominal -> intermediate compensators
  std::int64_t timing_intermediate_exits = 0;    ///< swaps intermediate -> nominal
  std::int64_t timing_intermediate_cycles = 0;   ///< closed cycles run on the intermediate ones
  // Strut failure (rt_cycle.hpp, "Strut failure"; docs/rt-loop.md, "Strut failure").
  std::int64_t reconfigurations = 0;  ///< lock_struts calls that took failed struts out
  std::int64_t reconfiguration_refusals =
      0;                           ///< failures lock_struts refused (the rest cannot point): safe
  std::uint8_t locked_struts = 0;  ///< bit i: strut i + 1 locked
  std::int64_t reconfiguration_lock_ns_last = -1;  ///< [ns] the last lock_struts call (-1: none)
  std::int64_t reconfiguration_lock_ns_max = -1;   ///< [ns] the longest one
  /// Cycles from the lock to the first closed cycle on the remaining struts (0: the same cycle;
  /// -1: none yet), of the last reconfiguration and the longest.
  std::int64_t reconfiguration_cycles_last = -1;
  std::int64_t reconfiguration_cycles_max = -1;
  std::int64_t reconfiguration_clear_cycles = 0;  ///< safe cycles clearing the others after a lock
  // Thermal re-weighting (rt_cycle.hpp, "Thermal re-weighting"; docs/rt-loop.md).
  std::int64_t weight_swaps =
      0;  ///< prepared configurations taken and begun (begin_weight_transition ok)
  std::int64_t weight_refusals = 0;  ///< ... taken but refused (prepared for other locked struts)
  std::uint64_t weight_generation =
      0;  ///< generation of the configuration in force (0: the start-up one)
  std::array<double, 6> weights{1, 1, 1, 1, 1, 1};  ///< W1 diagonal in force, struts 1..6
  std::int64_t weight_take_ns_max = 0;  ///< [ns] longest take + begin_weight_transition in a cycle
};

}  // namespace daemon
}  // namespace primap
