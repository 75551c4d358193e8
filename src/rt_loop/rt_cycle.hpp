#pragma once
/// \file rt_cycle.hpp
/// One period of the daemon's real-time thread as a class: every decision of the cycle (stale,
/// invalid or missing sensor data, amplifier faults and silence, bus faults, engaging and
/// resuming, the controller, the limits, the telemetry record) in one `noexcept` step over plain
/// inputs and outputs, so that it is unit-tested without threads, LCM or a bus
/// (tests/unit/rt_loop/test_rt_cycle.cpp). The thread body around it is: wake, read the mailboxes,
/// step, write the frame, report the write's result, push the telemetry record
/// (rt_thread_main.cpp).
///
/// ## Modes (docs/rt-loop.md, "What the loop does each cycle")
/// - `starting`: the loop has not closed yet. Safe frames (ENABLE clear, zero current, with
///   CLEAR_FAULT to clear leftovers of an earlier run) and status polls until every amplifier
///   has reported, none reports a fault, and a valid PSD sample is fresh; then it engages.
/// - `closed`: the controller's output is written with ENABLE.
/// - `holding`: the PSD sample is stale or invalid (or all six amplifiers fell silent together),
///   while the sample the loop last ran on is at most `sensor_hold_ns` old: the recent mean of
///   the closed-loop output (exponential, kHoldMeanCycles: 10 ms) is written (ENABLE), the
///   compensators are frozen, and when data returns in time the loop continues with the states
///   it had (no transient for a sensor hiccup; a held current keeps the payload where it was).
///   The mean, not the last output: a host hiccup disturbs the cycles just before an outage,
///   and a compensator's kick in them, held for up to 50 ms, pushed the payload 2 mrad away
///   (tests/unit/rt_loop/test_rt_closed_loop.cpp); the slow spiral's output changes by a fraction
///   of a count over 10 ms.
/// - `safe`: zero-current frames (ENABLE clear). Entered on an amplifier fault, on an amplifier
///   that left a status poll unanswered for `amplifier_silence_ns` while others answered (or
///   that never reported; a poll counts from the frame that carried it reaching the bus: the
///   polls of a frame whose write failed are owed nothing), on
///   `max_write_failures` consecutive failed bus writes or bus-off, on a controller reject, and
///   when a sensor outage outlasts `sensor_hold_ns`. It carries CLEAR_FAULT when every latched
///   fault is one the daemon may clear itself (rt_policy.hpp).
/// - Out of range: a PSD sample beyond the sensor's range (an angle beyond it or a railed
///   converter; rejected by the receive thread, or by the cycle's own re-check) makes the loop safe
///   in the cycle that learns of it, without the hold: the payload is where the loop did not put
///   it, and holding the output that may have driven it there (a saturated DAC) would pin it beyond
///   the range. At zero current the flexures take it back to its rest position, inside the range,
///   and the loop engages again from there once a valid sample is fresh.
/// - Strut failure (`reconfigure_on_strut_failure`, default on): once the loop has
///   closed, an amplifier that reports a latched fault the daemon may not clear (overcurrent,
///   overtemperature, supply: rt_policy.hpp) is taken out in the cycle that sees the fault with
///   PointingController::lock_struts: its strut is commanded 0 from then on, and its faults and
///   liveness no longer count. Its emergency latched the others, so the loop is safe with
///   CLEAR_FAULT until every other amplifier has reported, fault-free, a status answering a
///   clearing frame, then engages on the remaining struts (bumpless, below). An amplifier that
///   is individually silent (its poll unanswered while others answered the same command) makes
///   the loop safe as before; once it has stayed silent for `silence_lock_ns` its strut is locked
///   the same way and the loop engages on the others (they are not faulted: no clearing). A
///   faulted amplifier's status (it takes no sequence) counts as its answer. A strut stays locked
///   until the daemon restarts; if the rest cannot point (lock_struts refuses) or the stop is a
///   hard one (operator, another controller) the loop stays safe as before. Off: any such failure
///   keeps the loop safe until the daemon restarts.
/// - Engaging (from `starting` or `safe`) is bumpless from the measured state
///   (PointingController::engage): the compensators' first output is the MDOF displacement that
///   holds the payload where the PSD sees it, and the command in force starts at the measured
///   pointing and approaches the reference at `max_slew_rad_per_s`: zero error at the
///   engagement, whatever the payload did while the loop was safe.
///
/// - Late wake-ups (catch-up): the compensators are discrete at the loop period. When this
///   thread wakes n >= 2 periods after the last closed cycle (the host held it up; the
///   amplifiers kept the last output meanwhile), the controller is first stepped for the n - 1
///   periods it missed, with the measurement and the command interpolated linearly between the
///   last cycle's and this one's, outputs discarded, at most kMaxCatchUpSteps; then as usual.
///   So the integrators integrate over the time that really passed, and the lead sees the error
///   change spread over the periods it took instead of as one step of n periods' worth.
///
/// - Timing fallback (docs/rt-loop.md, "Timing fallback"): the default design crosses over at
///   30 Hz with 44 deg of phase margin, and every sample of extra delay costs 5.4 deg. A host
///   that makes a tenth of the cycles 1-5 ms late (either process: a mean extra delay of 0.6
///   periods) takes all of it, and the loop diverges (tests/unit/rt_loop/test_rt_closed_loop.cpp
///   reproduces it). When the mean extra delay of the closed cycles exceeds `fallback_enter_delay`
///   (0.3 periods) the controller's compensators are swapped
///   (PointingController::swap_compensators, bumpless) for the fallback ones the daemon gives
///   (the low-rate design: 2.5 Hz crossover, which a 10 ms delay costs 9 deg), and back once the
///   host has been quiet for `fallback_recover_ns`. Tracking is coarser meanwhile (about 15 urad
///   RMS on the spiral instead of 5), but bounded.
///   With intermediate compensators (set_intermediate_compensators: the delay-tolerant design,
///   30 Hz with a 70 deg lead, checked at start-up with 4 samples of delay) the fallback is a
///   ladder scheduled by the measured delay: nominal -> intermediate above
///   `fallback_enter_delay`, intermediate -> low-rate only above `fallback_low_rate_enter_delay`
///   (0.6 periods); back to the nominal design from either once the mean has stayed below
///   `fallback_exit_delay` for `fallback_recover_ns` (as without the middle step), from the
///   low-rate to the intermediate one once it has stayed below `fallback_low_rate_exit_delay`
///   that long; every swap bumpless. A host whose late cycles cost a few tenths of a period (CPU
///   theft in bursts: the nominal design holds 2.5 urad there) no longer drops the loop to the 2.5
///   Hz design, whose passive tilt mode tracks with tens of urad; the low-rate design remains for a
///   host whose mean delay makes even 4 samples of margin too few.
///
/// - Thermal re-weighting (docs/rt-loop.md, "Thermal re-weighting"): with a
///   WeightHandover attached (set_weight_handover), step() first takes a configuration the
///   thermal supervisor has published, if any (a cycle boundary: before any decision of the
///   cycle), and starts PointingController::begin_weight_transition() on it over
///   `weight_transition_cycles` cycles: bumpless, the MDOF exact in every cycle. One prepared for
///   other locked struts than the controller's is refused (counted; the supervisor prepares
///   again for the new mask). The take works on the buffer's slot in place: no copy beyond the
///   controller's own, no allocation, no lock, no system call.
///
/// Real-time contract: step(), on_write_result() and every accessor are noexcept, allocation-
/// free, lock-free and do no system call; the constructor validates and may throw.

#include <array>
#include <cstdint>

#include "cycle_io.hpp"
#include "loop_stats.hpp"
#include "primap/control/command.hpp"
#include "primap/control/controller.hpp"
#include "primap_bus/can_protocol.hpp"
#include "primap_msg/messages.hpp"
#include "rules/amplifier_liveness.hpp"
#include "rules/hold_output.hpp"
#include "rules/mode_decision.hpp"
#include "rules/strut_reconfiguration.hpp"
#include "rules/telemetry.hpp"
#include "rules/timing_fallback.hpp"
#include "thermal_supervisor.hpp"

namespace primap {
namespace daemon {

/// One period of the real-time thread (file comment). step() judges the inputs, decides the mode,
/// acts on it, accounts and reports; each decision is a rule of rules/ with its own tests
/// (tests/unit/rt_loop/test_rule_*.cpp).
class RtCycle {
 public:
  /// \throws primap::invalid_argument naming the bad CycleConfig field.
  RtCycle(const CycleConfig& config, PointingController& controller,
          const CommandGenerator& generator, LoopStats& stats);

  /// Most controller steps a late cycle catches up (file comment, "Late wake-ups"): 10 ms at
  /// 2 kHz, beyond the amplifiers' 6.5 ms hold (a longer stall has tripped them).
  static constexpr std::int64_t kMaxCatchUpSteps = 20;
  /// The hold's output is the exponential mean of the closed-loop outputs with weight 1 / this
  /// (10 ms at 2 kHz; file comment, "holding"; rules/hold_output.hpp).
  static constexpr double kHoldMeanCycles = HoldOutput::kMeanCycles;

  /// Decides and computes this cycle (file comment) into `out`. noexcept, allocation-free.
  /// \return what it decided and why.
  StepOutcome step(const CycleInput& in, CycleOutput& out) noexcept;

  /// Tells the cycle how writing its frame went (`failed_frames` of the cycle's frames were
  /// refused) and how long the cycle took from wake-up to the write's end [ns].
  void on_write_result(int failed_frames, std::int64_t cycle_ns,
                       std::int64_t missed_periods) noexcept;

  /// The frame of a shutdown cycle: zero current, no status request. Counted in LoopStats.
  bus::StrutCommand shutdown_frame() noexcept;

  CycleMode mode() const noexcept { return mode_; }
  const CycleCounters& counters() const noexcept { return counters_; }
  std::int64_t cycle() const noexcept { return cycle_; }
  /// Telemetry records this cycle produced (telemetry_due), shutdown frames excluded.
  std::int64_t telemetry_records() const noexcept { return telemetry_records_; }
  std::uint16_t next_sequence() const noexcept { return seq_; }
  /// The struts taken out after their amplifier failed (bit i = strut i + 1).
  std::uint8_t locked_struts() const noexcept { return struts_.locked(); }
  const CycleConfig& config() const noexcept { return cfg_; }

  /// Attaches the thermal supervisor's hand-over (file comment, "Thermal re-weighting"); this
  /// cycle is its only reader. nullptr detaches. Call before the real-time thread starts.
  void set_weight_handover(WeightHandover* handover) noexcept { handover_ = handover; }
  /// The timing fallback's compensators (file comment, "Timing fallback"), e.g. the low-rate
  /// design for the same plant and rate; the controller's compensators at this call are the
  /// nominal ones it returns to. Configuration time (before the real-time thread starts).
  void set_fallback_compensators(const PointingCompensator& g_alpha,
                                 const PointingCompensator& g_beta) {
    fallback_.set_fallback(controller_.g_alpha(), controller_.g_beta(), g_alpha, g_beta);
  }
  /// The ladder's middle step (file comment, "Timing fallback"): compensators that keep their
  /// margins with more delay than the nominal ones (the delay-tolerant design). Optional; call
  /// after set_fallback_compensators. Configuration time.
  void set_intermediate_compensators(const PointingCompensator& g_alpha,
                                     const PointingCompensator& g_beta) {
    fallback_.set_intermediate(g_alpha, g_beta);
  }
  /// True while the fallback (low-rate) compensators are in force.
  bool in_timing_fallback() const noexcept { return fallback_.level() == 2; }
  /// True while the intermediate compensators are in force.
  bool in_timing_intermediate() const noexcept { return fallback_.level() == 1; }
  /// The exponential mean of the closed cycles' extra delay [periods] the fallback decides on.
  double mean_extra_delay() const noexcept { return fallback_.mean_extra_delay(); }
  /// The W1 diagonal in force (the newest configuration taken; the transition to it may still run).
  const std::array<double, 6>& weights() const noexcept { return counters_.weights; }

 private:
  static const CycleConfig& validated(const CycleConfig& c);
  std::int64_t account_wake(const CycleInput& in) noexcept;
  ModeInputs judge(const CycleInput& in, StepOutcome& r) noexcept;
  void report(const CycleInput& in, std::int64_t latency, const ModeDecision& d,
              const bus::StrutCommand& frame, const PointingAngles& command,
              CycleOutput& out) noexcept;
  bool take_weights() noexcept;
  bool lock_struts(const StrutFailure& failure) noexcept;
  PointingAngles command_at(std::int64_t wake_ns, const CycleInput& in) noexcept;
  PointingAngles slewed(const PointingAngles& requested, std::int64_t wake_ns) noexcept;
  bool close_loop(const CycleInput& in, std::int64_t latency, std::int64_t slew_before,
                  PointingAngles& command, bus::StrutCommand& frame, ModeDecision& d,
                  StepOutcome& r) noexcept;
  bool catch_up(std::int64_t wake_ns, const PointingAngles& measured,
                const PointingAngles& command) noexcept;
  void account_tracking(const msg::PsdSample& sample, const PointingAngles& command,
                        bool slew_limited) noexcept;
  void note(Status s) noexcept { last_status_ = static_cast<std::int32_t>(s); }

  CycleConfig cfg_;
  PointingController& controller_;
  CommandGenerator generator_;
  LoopStats& st_;
  CycleCounters counters_{};
  // The rules' state (rules/).
  AmplifierLiveness liveness_;
  StrutReconfiguration struts_;
  TimingFallback fallback_;
  HoldOutput hold_;
  CycleMode mode_ = CycleMode::starting;
  std::int64_t cycle_ = 0;
  std::int64_t telemetry_records_ = 0;
  std::uint16_t seq_ = 0;
  bool ever_closed_ = false;
  std::int64_t last_closed_ns_ = -1;  ///< [ns] wake time of the last closed cycle
  PointingAngles last_measured_{};    ///< the sample the last closed cycle stepped with [rad]
  PointingAngles last_command_{};     ///< ... and its command [rad]
  /// [ns] timestamp of the sample the last closed cycle used
  std::int64_t last_good_sample_ns_ = -1;
  std::int64_t t0_ns_ = -1;  ///< [ns] command time origin: the first closed cycle
  std::int64_t last_fresh_seq_ = -1;
  std::int64_t latency_max_ns_ = 0;
  std::int64_t cycle_max_ns_ = 0;
  std::int64_t last_cycle_ns_ = 0;
  std::int32_t last_status_ = 0;
  std::int64_t last_command_seq_ = -1;
  PointingAngles in_force_{};           ///< the slew-limited command [rad]
  std::int64_t in_force_ns_ = -1;       ///< [ns] when in_force_ was last advanced (-1: not started)
  std::int64_t seen_out_of_range_ = 0;  ///< CycleInput::receive_out_of_range at the last cycle
  WeightHandover* handover_ = nullptr;  ///< thermal re-weighting (file comment), nullptr: off
};

}  // namespace daemon
}  // namespace primap
