// Unit tests of the daemon's real-time cycle (src/rt_loop/rt_cycle.hpp) without threads, LCM or a
// bus: every rule of the file comment's "Modes" against a scripted sequence of inputs, with a
// second, independently driven PointingController as the reference for the outputs.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "alloc_guard.hpp"
#include "primap/control/design.hpp"
#include "primap/model/linear_plant.hpp"
#include "rt_cycle.hpp"
#include "rt_policy.hpp"

namespace {

using namespace primap;
using namespace primap::daemon;
// The cycle's headers qualify bus:: and msg:: names (no using-directives in headers); the tests
// use them unqualified.
using namespace primap::bus;
using namespace primap::msg;
using primap::bus::kCommandClearFault;
using primap::bus::kCommandEnable;

constexpr std::int64_t kPeriod = 500000;  // [ns] 2 kHz
constexpr std::int64_t kMs = 1000000;

PointingLoop design() {
  return design_pointing_loop(LinearPlantParameters{});
}

/// A scripted rig: a fresh PSD sample and six fresh statuses every cycle unless told otherwise.
struct Harness {
  PointingLoop loop = design();
  PointingController controller{loop.controller, loop.g_alpha, loop.g_beta};
  LoopStats stats;
  CycleConfig cfg;
  std::unique_ptr<RtCycle> cycle;
  CycleInput in;
  CycleOutput out;
  StepOutcome outcome;          ///< what the last step returned
  std::int64_t t = 1000 * kMs;  // [ns] wake time of the next cycle
  std::int64_t seq = 0;
  std::int64_t latency_ns = 10000;  ///< [ns] how late each wake-up is

  explicit Harness(CycleConfig c = {}) : cfg(c) {
    cfg.warmup_cycles = 0;
    // No slew limit unless a test sets one: outputs compare with a reference fed the command.
    if (cfg.max_slew_rad_per_s == CycleConfig{}.max_slew_rad_per_s) cfg.max_slew_rad_per_s = 1e6;
    cfg.command_from_lcm = true;  // a constant command: the tests set it
    cycle = std::make_unique<RtCycle>(cfg, controller, CommandGenerator{}, stats);
    in.have_lcm_command = true;
    in.lcm_command.seq = 1;
  }
  void command(double a, double b) {
    in.lcm_command.alpha_d = a;
    in.lcm_command.beta_d = b;
    in.lcm_command.utime_us = t / 1000;
  }
  void fresh_sample(double a, double b) {
    in.sample.seq = ++seq;
    in.sample.utime_us = t / 1000;
    in.sample.alpha = a;
    in.sample.beta = b;
    in.sample.status = msg::psd_status::valid;
  }
  /// Every amplifier answered the last frame sent (0.4 ms after it).
  void fresh_statuses() {
    for (auto& rx : in.status_rx_ns) rx = t - 100000;
    for (auto& q : in.status_sequence) q = static_cast<std::uint16_t>(cycle->next_sequence() - 1);
  }
  /// One cycle: optionally refresh the sample and statuses first.
  const CycleOutput& step(bool sample = true, bool statuses = true, double a = 0.0,
                          double b = 0.0) {
    in.wake_ns = t;
    in.deadline_ns = t - latency_ns;
    in.lcm_command.utime_us = t / 1000;
    if (sample) fresh_sample(a, b);
    if (statuses) fresh_statuses();
    outcome = cycle->step(in, out);
    cycle->on_write_result(0, 20000, 0);
    t += kPeriod;
    return out;
  }
};

/// The hold's output from the closed-loop outputs (rt_cycle.hpp, "holding"): their exponential
/// mean with weight 1 / RtCycle::kHoldMeanCycles, started at the first, rounded.
struct HoldMean {
  std::array<double, 6> m{};
  bool started = false;
  void add(const DacCommand& d) {
    for (std::size_t i = 0; i < 6; ++i) {
      const double v = static_cast<double>(d[i]);
      m[i] = started ? m[i] + (v - m[i]) / RtCycle::kHoldMeanCycles : v;
    }
    started = true;
  }
  DacCommand value() const {
    DacCommand d{};
    for (std::size_t i = 0; i < 6; ++i) d[i] = static_cast<std::int16_t>(std::lround(m[i]));
    return d;
  }
};

bool enabled(const CycleOutput& o) {
  return (o.frame.flags & kCommandEnable) != 0;
}
bool all_zero(const CycleOutput& o) {
  for (std::int16_t d : o.frame.dac)
    if (d != 0) return false;
  return true;
}

TEST(RtCycle, StartsSafeUntilEveryAmplifierReportedThenEngagesWithoutAKick) {
  Harness h;
  h.command(0.0, 0.0);
  // No status at all: safe frames with CLEAR_FAULT (start-up leftovers) and status polls.
  for (int i = 0; i < 10; ++i) {
    const CycleOutput& o = h.step(true, false);
    EXPECT_EQ(o.mode, CycleMode::starting);
    EXPECT_FALSE(enabled(o));
    EXPECT_TRUE(all_zero(o));
    EXPECT_TRUE(o.frame.flags & kCommandClearFault);
    EXPECT_TRUE(o.reasons & cycle_reason::amplifier_silent);
    EXPECT_NE(o.frame.status_request, 0);  // 2 per cycle by default
  }
  // Five of six reported: still not driving.
  for (int i = 0; i < 5; ++i) h.in.status_rx_ns[static_cast<std::size_t>(i)] = h.t;
  EXPECT_EQ(h.step(true, false).mode, CycleMode::starting);
  // All six: engage. At rest (PSD 0, command 0) the first drive is zero: no kick.
  const CycleOutput& o = h.step();
  EXPECT_EQ(o.mode, CycleMode::closed);
  EXPECT_TRUE(enabled(o));
  for (std::int16_t d : o.frame.dac) EXPECT_LE(std::abs(d), 1);
  EXPECT_EQ(h.cycle->counters().engagements, 1);
  EXPECT_EQ(h.stats.safe_cycles, 11);
}

TEST(RtCycle, StepReturnsWhatItDecidedAndWhy) {
  Harness h;
  h.command(0.0, 0.0);
  h.step(true, false);  // nobody reported: starting, amplifiers silent
  EXPECT_EQ(h.outcome.mode, CycleMode::starting);
  EXPECT_EQ(h.outcome.previous, CycleMode::starting);
  EXPECT_EQ(h.outcome.reasons, h.out.reasons);
  EXPECT_TRUE(h.outcome.reasons & cycle_reason::amplifier_silent);
  EXPECT_EQ(h.outcome.events & step_event::engaged, 0u);
  h.step();  // everyone reported: engages
  EXPECT_EQ(h.outcome.mode, CycleMode::closed);
  EXPECT_EQ(h.outcome.previous, CycleMode::starting);
  EXPECT_EQ(h.outcome.reasons, 0u);
  EXPECT_TRUE(h.outcome.events & step_event::engaged);
  EXPECT_TRUE(h.outcome.events & step_event::telemetry);  // status_every 1
  EXPECT_EQ(h.outcome.controller_status, Status::ok);
  // The sample stops: stale after 2 ms, then held.
  for (int i = 0; i < 10 && h.outcome.mode != CycleMode::holding; ++i) h.step(false, true);
  ASSERT_EQ(h.outcome.mode, CycleMode::holding);
  EXPECT_EQ(h.outcome.reasons, cycle_reason::stale_sample);
  h.step();  // data back within the hold: resumed with the states kept
  EXPECT_EQ(h.outcome.mode, CycleMode::closed);
  EXPECT_EQ(h.outcome.previous, CycleMode::holding);
  EXPECT_TRUE(h.outcome.events & step_event::resumed);
  EXPECT_EQ(h.outcome.events & step_event::engaged, 0u);
  EXPECT_EQ(h.cycle->counters().held_resumes, 1);
  h.t += 2 * kPeriod;  // this thread wakes three periods after the last closed cycle
  h.step();
  EXPECT_TRUE(h.outcome.events & step_event::caught_up);
  EXPECT_EQ(h.cycle->counters().catch_up_cycles, 1);
  EXPECT_EQ(h.cycle->counters().catch_up_steps, 2);
}

TEST(RtCycle, EngagementStartsFromTheMeasuredPointing) {
  Harness h;
  h.command(120e-6, -80e-6);
  h.step(true, true, 100e-6, -50e-6);  // engages at once (statuses fresh)
  ASSERT_EQ(h.out.mode, CycleMode::closed);
  // First output: the MDOF displacement that holds the payload where the PSD sees it, u0 = the
  // measured angles, mapped by Gm and converted (controller.hpp "DAC conversion").
  const Eigen::Vector2d u0(100e-6, -50e-6);
  const Eigen::Matrix<double, 6, 1> dl = h.controller.mapping().major_gain() * u0;
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(h.out.frame.dac[static_cast<std::size_t>(i)],
                std::nearbyint(dl(i) * h.controller.counts_per_metre()), 1.0)
        << "strut " << i;
  }
}

TEST(RtCycle, ShortSensorOutageHoldsTheMeanOutputAndKeepsTheStates) {
  Harness h;
  h.command(50e-6, 20e-6);
  // Reference: a second controller, engaged and stepped on the same closed cycles only.
  PointingController ref(h.loop.controller, h.loop.g_alpha, h.loop.g_beta);
  h.step();
  ASSERT_EQ(h.out.mode, CycleMode::closed);
  // The first closed cycle's command in force is the measured pointing (it then moves at the
  // slew limit, unlimited here): the reference gets the same.
  ref.engage({0.0, 0.0}, h.out.command);
  ref.step({0.0, 0.0}, h.out.command);
  ASSERT_EQ(h.out.frame.dac, ref.last().dac);
  HoldMean mean;
  mean.add(ref.last().dac);
  for (int i = 0; i < 20; ++i) {
    h.step(true, true, 1e-6 * i, 0.5e-6 * i);
    ref.step({1e-6 * i, 0.5e-6 * i}, {50e-6, 20e-6});
    ASSERT_EQ(h.out.frame.dac, ref.last().dac);
    mean.add(ref.last().dac);
  }
  // 10 ms without a new sample (stale after 2 ms): the mean output held, compensators frozen.
  int held = 0;
  for (int i = 0; i < 20; ++i) {
    const CycleOutput& o = h.step(false, true);
    if (o.mode == CycleMode::holding) {
      ++held;
      EXPECT_TRUE(enabled(o));
      EXPECT_EQ(o.frame.dac, mean.value());
      EXPECT_NE(o.frame.dac, ref.last().dac);  // the mean lags the rising output
    } else {
      // The first cycles: the last sample is not stale yet and the loop runs on it.
      ASSERT_EQ(o.mode, CycleMode::closed);
      ASSERT_EQ(held, 0);
      ref.step({19e-6, 9.5e-6}, {50e-6, 20e-6});
      ASSERT_EQ(o.frame.dac, ref.last().dac);
      mean.add(ref.last().dac);
    }
  }
  EXPECT_GE(held, 15);
  // Data returns: continue with the states kept, exactly as the reference that skipped the hold.
  h.step(true, true, 20e-6, 10e-6);
  ref.step({20e-6, 10e-6}, {50e-6, 20e-6});
  EXPECT_EQ(h.out.mode, CycleMode::closed);
  EXPECT_EQ(h.out.frame.dac, ref.last().dac);
  EXPECT_EQ(h.cycle->counters().held_resumes, 1);
  EXPECT_EQ(h.cycle->counters().engagements, 1);
}

TEST(RtCycle, SensorOutageBeyondTheHoldGoesSafeAndReengagesFromTheMeasuredState) {
  CycleConfig c;
  c.sensor_hold_ns = 5 * kMs;
  Harness h(c);
  h.command(0.0, 0.0);
  h.step();
  ASSERT_EQ(h.out.mode, CycleMode::closed);
  CycleMode last = h.out.mode;
  std::int64_t safe_at = -1, last_good = h.t - kPeriod;
  for (int i = 0; i < 40 && safe_at < 0; ++i) {
    h.step(false, true);
    if (h.out.mode == CycleMode::safe) safe_at = h.t - kPeriod;
    last = h.out.mode;
  }
  ASSERT_EQ(last, CycleMode::safe);
  EXPECT_TRUE(h.out.reasons & cycle_reason::sensor_timeout);
  EXPECT_FALSE(enabled(h.out));
  EXPECT_TRUE(all_zero(h.out));
  // The hold is measured from the last sample the loop ran on.
  EXPECT_GT(safe_at - last_good, 5 * kMs);
  EXPECT_LE(safe_at - last_good, 5 * kMs + kPeriod);
  EXPECT_EQ(h.cycle->counters().sensor_timeouts, 1);
  h.step(false, true);
  EXPECT_EQ(h.out.mode, CycleMode::safe);
  h.step();
  EXPECT_EQ(h.out.mode, CycleMode::closed);
  EXPECT_EQ(h.cycle->counters().engagements, 2);
}

TEST(RtCycle, OneSilentAmplifierMakesTheLoopSafeWithinTheLimit) {
  CycleConfig c;
  c.reconfigure_on_strut_failure =
      false;     // --on-strut-failure safe (the default reconfigures: below)
  Harness h(c);  // amplifier_silence_ns 1 ms
  h.command(0.0, 0.0);
  h.step();
  ASSERT_EQ(h.out.mode, CycleMode::closed);
  const std::int64_t last_status = h.t - kPeriod - 100000;  // amplifier 3's last status
  std::int64_t safe_at = -1;
  const std::uint16_t last_seq = h.in.status_sequence[3];
  for (int i = 0; i < 20 && safe_at < 0; ++i) {
    h.fresh_statuses();
    h.in.status_rx_ns[3] = last_status;
    h.in.status_sequence[3] = last_seq;
    h.step(true, false);
    if (h.out.mode == CycleMode::safe) safe_at = h.t - kPeriod;
  }
  ASSERT_GE(safe_at, 0);
  EXPECT_TRUE(h.out.reasons & cycle_reason::amplifier_silent);
  EXPECT_FALSE(enabled(h.out));
  // Polled every 3 cycles (2 polls per cycle), silent 1 ms after an unanswered poll while the
  // other five answer: safe within 1.5 + 1 + 0.5 = 3 ms of its last status.
  EXPECT_GT(safe_at - last_status, 1 * kMs);
  EXPECT_LE(safe_at - last_status, 3 * kMs);
  EXPECT_GT(h.cycle->counters().amplifier_silent_cycles, 0);
}

TEST(RtCycle, AllAmplifiersSilentTogetherIsRiddenThroughLikeASensorOutage) {
  Harness h;
  h.command(30e-6, 0.0);
  for (int i = 0; i < 10; ++i) h.step(true, true, 1e-6 * i, 0.0);
  // 6 ms in which no status arrives (the rig side or our receive path stalled): hold, not safe.
  DacCommand held_dac{};
  int held = 0;
  for (int i = 0; i < 12; ++i) {
    h.step(false, false);
    EXPECT_NE(h.out.mode, CycleMode::safe) << i;
    if (h.out.mode == CycleMode::holding) {
      if (held == 0) held_dac = h.out.frame.dac;
      ++held;
      EXPECT_TRUE(enabled(h.out));
      EXPECT_EQ(h.out.frame.dac, held_dac);  // one hold value throughout
    }
  }
  EXPECT_GE(held, 6);
  h.step();
  EXPECT_EQ(h.out.mode, CycleMode::closed);
  EXPECT_EQ(h.cycle->counters().engagements, 1);
}

TEST(RtCycle, OwnLateWakeUpDoesNotCountAgainstTheAmplifiers) {
  Harness h;
  h.command(0.0, 0.0);
  for (int i = 0; i < 6; ++i) h.step();
  // This thread wakes 6 ms late: the amplifiers answered its last polls 0.3 ms after it sent
  // them, nobody was polled since, so every status is almost 6 ms old.
  for (auto& rx : h.in.status_rx_ns) rx = h.t - kPeriod + 300000;
  for (auto& q : h.in.status_sequence) q = static_cast<std::uint16_t>(h.cycle->next_sequence() - 1);
  h.t += 12 * kPeriod;
  h.step(true, false);
  EXPECT_EQ(h.out.mode, CycleMode::closed);
  EXPECT_FALSE(h.out.reasons & cycle_reason::amplifier_silent);
  h.step();
  EXPECT_EQ(h.out.mode, CycleMode::closed);
  EXPECT_EQ(h.cycle->counters().engagements, 1);
}

TEST(RtCycle, ALateRigAnsweringOnlyOlderFramesIsNoAmplifierFailure) {
  Harness h;
  h.command(0.0, 0.0);
  for (int i = 0; i < 6; ++i) h.step();
  // The rig side stalls: statuses keep arriving only for frames up to the current one, then
  // nothing for 4 ms; the amplifiers polled in that time all owe answers, none is singled out.
  const std::uint16_t seen = static_cast<std::uint16_t>(h.cycle->next_sequence() - 1);
  for (int i = 0; i < 8; ++i) {
    h.step(true, false);
    for (auto& q : h.in.status_sequence) q = seen;
    EXPECT_NE(h.out.mode, CycleMode::safe) << i;
  }
  h.step();
  EXPECT_EQ(h.out.mode, CycleMode::closed);
  EXPECT_EQ(h.cycle->counters().engagements, 1);
}

TEST(RtCycle, AStallsBurstOfAnswersSplitByTheCycleBoundaryIsRiddenThrough) {
  // The rig side stalls 3 ms (all silent: ride-through); then its answers come in one burst,
  // and this cycle's boundary falls inside it: five amplifiers' answers are in, amplifier 4's
  // is read one cycle later. No safe cycle, no re-engagement. The same split while the others
  // were answering all along (a dead amplifier 4) is safe at once: the 3 ms bound holds.
  for (const bool after_stall : {true, false}) {
    Harness h;
    h.command(20e-6, 0.0);
    for (int i = 0; i < 6; ++i) h.step();
    std::array<std::uint16_t, 6> seen{};
    for (std::size_t i = 0; i < 6; ++i) seen[i] = h.in.status_sequence[i];
    const std::int64_t old_rx = h.in.status_rx_ns[3];
    if (after_stall) {
      for (int i = 0; i < 6; ++i) {
        h.step(true, false);
        EXPECT_NE(h.out.mode, CycleMode::safe) << i;
      }
      ASSERT_EQ(h.out.mode, CycleMode::holding);
    } else {
      for (int i = 0; i < 6; ++i) {  // amplifier 4 stops answering, the others go on
        h.fresh_statuses();
        h.in.status_rx_ns[3] = old_rx;
        h.in.status_sequence[3] = seen[3];
        h.step(true, false);
        if (h.out.mode == CycleMode::safe) break;
      }
    }
    h.fresh_statuses();  // the burst, amplifier 4's answer still on its way
    h.in.status_rx_ns[3] = old_rx;
    h.in.status_sequence[3] = seen[3];
    h.step(true, false);
    if (after_stall) {
      EXPECT_NE(h.out.mode, CycleMode::safe);
      h.step();  // and the straggler is read
      EXPECT_EQ(h.out.mode, CycleMode::closed);
      for (int i = 0; i < 4; ++i) h.step();
      EXPECT_EQ(h.out.mode, CycleMode::closed);
      EXPECT_EQ(h.cycle->counters().engagements, 1);
      EXPECT_EQ(h.stats.safe_cycles, 0);
    } else {
      EXPECT_EQ(h.out.mode, CycleMode::safe);
      EXPECT_TRUE(h.out.reasons & cycle_reason::amplifier_silent);
    }
  }
}

TEST(RtCycle, AmplifierFaultGoesSafeAndClearsOnlySelfClearingFaults) {
  CycleConfig c;
  c.reconfigure_on_strut_failure = false;  // --on-strut-failure safe: an overcurrent holds it safe
  Harness h(c);
  h.command(0.0, 0.0);
  h.step();
  // A command timeout of amplifier 2 (what a stall of this daemon causes): safe + CLEAR_FAULT.
  h.in.amplifier_faults = std::uint64_t{primap::bus::kFaultCommandTimeout} << 16;
  h.step();
  EXPECT_EQ(h.out.mode, CycleMode::safe);
  EXPECT_TRUE(h.out.frame.flags & kCommandClearFault);
  // An overcurrent stays latched: safe without CLEAR_FAULT.
  h.in.amplifier_faults = std::uint64_t{primap::bus::kFaultOvercurrent} << 8;
  h.step();
  EXPECT_EQ(h.out.mode, CycleMode::safe);
  EXPECT_FALSE(h.out.frame.flags & kCommandClearFault);
  h.in.amplifier_faults = 0;
  h.step();
  EXPECT_EQ(h.out.mode, CycleMode::closed);
}

TEST(RtCycle, ConsecutiveWriteFailuresAndBusOffMakeTheLoopSafe) {
  Harness h;  // max_write_failures 3
  h.command(0.0, 0.0);
  h.step();
  for (int i = 0; i < 3; ++i) {
    h.in.wake_ns = h.t;
    h.in.deadline_ns = h.t;
    h.fresh_sample(0, 0);
    h.fresh_statuses();
    h.cycle->step(h.in, h.out);
    EXPECT_EQ(h.out.mode, CycleMode::closed) << i;  // the failures are counted after the write
    h.cycle->on_write_result(1, 20000, 0);
    h.t += kPeriod;
  }
  h.step();
  EXPECT_EQ(h.out.mode, CycleMode::safe);
  EXPECT_TRUE(h.out.reasons & cycle_reason::bus_fault);
  h.step();  // that write succeeded: the run of failures is over
  EXPECT_EQ(h.out.mode, CycleMode::closed);
  EXPECT_EQ(h.stats.write_errors, 3);
  h.in.bus_off = true;
  h.step();
  EXPECT_EQ(h.out.mode, CycleMode::safe);
  h.in.bus_off = false;
  h.step();
  EXPECT_EQ(h.out.mode, CycleMode::closed);
}

// ---- strut failure: lock the strut, clear the others, continue on five --------------

/// A scripted amplifier side for the strut-failure tests, after AmplifierBank
/// (src/bus/include/primap_bus/amplifier_bank.hpp) and status_main (primap_rt_loop.cpp): every
/// amplifier acts on each frame (takes its sequence) unless faulted; CLEAR_FAULT clears every
/// fault but a failed amplifier's; the polled amplifiers answer 0.1 ms after the frame unless
/// muted, and their status replaces their byte of the packed fault word; a failure sends an
/// emergency (its own byte) and latches an emergency in the others, which the daemon learns of
/// only from their next status. `emergency_after` delays the emergency frame's arrival at the
/// daemon by that many cycles (the others are faulted at once and answer polls faulted, with
/// their old sequence, in between).
struct Rig {
  std::array<std::uint8_t, 6> faults{};
  std::array<std::uint16_t, 6> seq{};
  std::uint8_t failed = 0, muted = 0;
  std::uint64_t packed = 0;
  int emergency_after = 0;
  EmergencyStop pending{};
  int pending_in = -1;
  explicit Rig(Harness& h) {
    for (auto& q : seq) q = static_cast<std::uint16_t>(h.cycle->next_sequence() - 1);
    h.fresh_statuses();
  }
  void fail(Harness& h, int i, std::uint8_t bits) {
    failed = static_cast<std::uint8_t>(failed | (1u << i));
    faults[static_cast<std::size_t>(i)] |= bits;
    EmergencyStop e;
    e.source = static_cast<EmergencySource>(static_cast<int>(EmergencySource::amplifier0) + i);
    e.reason = EmergencyReason::amplifier_fault;
    e.faults = bits;
    for (int j = 0; j < 6; ++j) {
      if (j != i) faults[static_cast<std::size_t>(j)] |= primap::bus::kFaultEmergency;
    }
    if (emergency_after > 0) {
      pending = e;
      pending_in = emergency_after;
      return;
    }
    packed = with_emergency(packed, e);
    h.in.amplifier_faults = packed;
  }
  /// The amplifiers' reaction to the frame of the cycle just stepped.
  void answer(Harness& h) {
    const StrutCommand& f = h.out.frame;
    const std::int64_t sent = h.t - kPeriod;
    for (std::size_t i = 0; i < 6; ++i) {
      const bool is_failed = ((failed >> i) & 1u) != 0;
      if ((f.flags & kCommandClearFault) != 0 && faults[i] != 0 && !is_failed) faults[i] = 0;
      if (faults[i] == 0) seq[i] = f.sequence;
      if (((f.status_request >> i) & 1u) != 0 && ((muted >> i) & 1u) == 0) {
        AmplifierStatus st;
        st.index = static_cast<std::uint8_t>(i);
        st.faults = faults[i];
        st.last_sequence = seq[i];
        packed = with_status(packed, st);
        h.in.status_rx_ns[i] = sent + 100000;
        h.in.status_sequence[i] = seq[i];
      }
    }
    if (pending_in > 0 && --pending_in == 0) packed = with_emergency(packed, pending);
    h.in.amplifier_faults = packed;
  }
};

Eigen::Matrix<double, 2, 6> jm_of(const PointingController& c) {
  return c.parameters().jacobian.topRows<2>();
}

/// The controller's last output drives no locked strut, meets Jm dl = dxm exactly and is the
/// five-strut mapping of its MDOF command.
void expect_exact_on_five(const PointingController& ctl, std::uint8_t locked, const char* where) {
  const ControlOutput& o = ctl.last();
  const Eigen::Vector2d met = jm_of(ctl) * o.strut_request;
  EXPECT_LT((met - o.mdof_command).norm(), 1e-12 * o.mdof_command.norm() + 1e-18) << where;
  PointingController ref(ctl.parameters(), ctl.g_alpha(), ctl.g_beta());
  ASSERT_EQ(ref.lock_struts(locked), Status::ok);
  const Eigen::Matrix<double, 6, 1> dl = ref.mapping().map(o.mdof_command, Eigen::Vector4d::Zero(),
                                                           Eigen::Matrix<double, 6, 1>::Zero());
  EXPECT_LT((dl - o.strut_request).norm(), 1e-15) << where;
  for (std::size_t i = 0; i < 6; ++i) {
    if (((locked >> i) & 1u) != 0) {
      EXPECT_EQ(o.strut_request(static_cast<int>(i)), 0.0) << where;
      EXPECT_EQ(o.dac[i], 0) << where;
    }
  }
}

class RtCycleStrutFault : public testing::TestWithParam<int> {};

TEST_P(RtCycleStrutFault, AFailedAmplifierIsLockedTheOthersClearedAndTheLoopGoesOnOnFiveStruts) {
  Harness h;  // reconfigure_on_strut_failure: the default
  ASSERT_TRUE(h.cfg.reconfigure_on_strut_failure);
  h.command(150e-6, -80e-6);
  for (int i = 0; i < 20 + GetParam(); ++i)
    h.step(true, true, 100e-6, -50e-6);  // (+: another poll phase)
  ASSERT_EQ(h.out.mode, CycleMode::closed);
  ASSERT_NE(h.out.frame.dac[2], 0);
  Rig rig(h);
  primap_test::AllocationCounter guard;
  // Amplifier 3: overcurrent for good. The others latch its emergency at once; the daemon gets
  // the emergency frame GetParam() cycles later and meanwhile polls faulted amplifiers.
  rig.emergency_after = GetParam();
  rig.fail(h, 2, primap::bus::kFaultOvercurrent);
  int lock_k = -1, first_enable = -1, safe_after_lock = 0;
  for (int k = 0; k < 60; ++k) {
    h.step(true, false, 100e-6, -50e-6);
    rig.answer(h);
    if (lock_k < 0 &&
        h.cycle->locked_struts() != 0) {  // the cycle that sees the failure: lock, clear the others
      lock_k = k;
      EXPECT_EQ(h.cycle->locked_struts(), 0x4);
      EXPECT_EQ(h.out.mode, CycleMode::safe);
      EXPECT_TRUE(h.out.reasons & cycle_reason::strut_reconfiguration);
    }
    if (enabled(h.out)) {
      if (lock_k < 0) continue;  // not seen yet (the emergency is on its way)
      if (first_enable < 0) first_enable = k;
      EXPECT_EQ(h.out.mode, CycleMode::closed) << k;
      EXPECT_EQ(h.out.frame.dac[2], 0) << k;
      expect_exact_on_five(h.controller, 0x4, "closed on five");
    } else {
      EXPECT_TRUE(all_zero(h.out)) << k;
      EXPECT_TRUE(h.out.frame.flags & kCommandClearFault)
          << k;  // the others' emergency is self-clearing
      if (lock_k >= 0) ++safe_after_lock;
      EXPECT_LT(first_enable, 0) << "safe again at " << k;  // once re-engaged it stays closed
    }
  }
  EXPECT_EQ(guard.count(), 0);  // the lock and the clearing allocate nothing
  // Seen from the failed amplifier's emergency or its own status (each polled every 3 cycles),
  // then closed again within a few cycles: the clearing frame, and the five statuses answering
  // it (2 polls per cycle).
  ASSERT_GE(lock_k, 0);
  EXPECT_LE(lock_k, std::max(GetParam(), 3));
  ASSERT_GT(first_enable, lock_k);
  EXPECT_LE(first_enable - lock_k, 5);
  const CycleCounters& c = h.cycle->counters();
  EXPECT_EQ(c.reconfigurations, 1);
  EXPECT_EQ(c.locked_struts, 0x4);
  EXPECT_EQ(c.reconfiguration_refusals, 0);
  EXPECT_EQ(c.reconfiguration_cycles_last, first_enable - lock_k);
  EXPECT_EQ(c.reconfiguration_clear_cycles, safe_after_lock);
  EXPECT_GE(c.reconfiguration_lock_ns_last, 0);
  EXPECT_EQ(c.engagements, 2);  // bumpless again from the measured state
  // Amplifier 3 still reports its overcurrent and takes no sequence: it no longer counts.
  EXPECT_NE(amplifier_faults(h.in.amplifier_faults, 2), 0);
  EXPECT_FALSE(h.out.reasons & cycle_reason::amplifier_silent);
  EXPECT_FALSE(h.out.flags & rt_flags::fault);
  EXPECT_EQ(h.out.telemetry.locked_struts, 0x4);
  EXPECT_EQ(h.out.telemetry.reconfigurations, 1);
  EXPECT_EQ(msg::to_lcm(h.out.telemetry).locked_struts, 0x4);
  std::printf(
      "fault on amplifier 3 (its emergency after %d cycles): locked %d cycles after the failure "
      "(lock_struts %.2f us), closed on five struts %d cycles after the lock\n",
      GetParam(), lock_k, static_cast<double>(c.reconfiguration_lock_ns_last) * 1e-3,
      first_enable - lock_k);
}

INSTANTIATE_TEST_SUITE_P(EmergencyDelays, RtCycleStrutFault, testing::Values(0, 1, 2, 3, 4, 5));

TEST(RtCycle, ASilentAmplifierMakesTheLoopSafeThenIsLockedAndTheLoopGoesOnOnFive) {
  Harness h;  // amplifier_silence_ns 1 ms, 2 polls per cycle, silence_lock_ns 10 ms
  ASSERT_EQ(h.cfg.silence_lock_ns, 10 * kMs);
  h.command(150e-6, -80e-6);
  for (int i = 0; i < 20; ++i) h.step(true, true, 100e-6, -50e-6);
  Rig rig(h);
  rig.muted = 0x4;  // amplifier 3 sends no more statuses (it may still drive: it is commanded 0)
  const std::int64_t last_status = h.in.status_rx_ns[2];
  std::int64_t safe_at = -1, locked_at = -1, closed_at = -1;
  for (int k = 0; k < 60; ++k) {
    h.step(true, false, 100e-6, -50e-6);
    rig.answer(h);
    const std::int64_t now = h.t - kPeriod;
    if (safe_at < 0 && h.out.mode == CycleMode::safe) safe_at = now;
    if (locked_at < 0 && h.cycle->locked_struts() != 0) locked_at = now;
    if (locked_at >= 0 && closed_at < 0 && enabled(h.out)) closed_at = now;
    if (closed_at >= 0) {
      EXPECT_EQ(h.out.mode, CycleMode::closed) << k;
      EXPECT_EQ(h.out.frame.dac[2], 0) << k;
      expect_exact_on_five(h.controller, 0x4, "after the lock");
      EXPECT_FALSE(h.out.reasons & cycle_reason::amplifier_silent) << k;
    } else if (safe_at >= 0) {
      EXPECT_FALSE(enabled(h.out)) << k;  // safe until the lock (as --on-strut-failure safe)
    }
  }
  ASSERT_GE(safe_at, 0);
  ASSERT_GE(locked_at, 0);
  ASSERT_GE(closed_at, 0);
  EXPECT_EQ(h.cycle->locked_struts(), 0x4);
  // Safe as the silence rule says (within 3 ms of its last status), locked once it has been
  // silent for 10 ms, closed on the other five in that same cycle (they are not faulted).
  EXPECT_LE(safe_at - last_status, 3 * kMs);
  EXPECT_GE(locked_at - safe_at, 10 * kMs);
  EXPECT_LE(locked_at - safe_at, 10 * kMs + kPeriod);
  EXPECT_EQ(closed_at, locked_at);
  const CycleCounters& c = h.cycle->counters();
  EXPECT_EQ(c.reconfigurations, 1);
  EXPECT_EQ(c.reconfiguration_cycles_last, 0);
  EXPECT_EQ(c.reconfiguration_clear_cycles, 0);
  EXPECT_EQ(c.engagements, 2);
}

TEST(RtCycle, AStatusReadLateAfterItsSiblingsLocksNothing) {
  // A host stall delays the bus reader: amplifier 2's status answering a poll arrives 3 ms late,
  // while amplifier 1's from the same poll was read in time. The silence rule goes safe for it;
  // no strut is locked, and the loop closes again on six struts.
  Harness h;
  h.command(50e-6, 0.0);
  for (int i = 0; i < 10; ++i) h.step();
  Rig rig(h);
  std::uint16_t late_seq = 0;
  int late_for = -1, safe = 0;
  for (int k = 0; k < 40; ++k) {
    const std::int64_t rx = h.in.status_rx_ns[1];
    const std::uint16_t sq = h.in.status_sequence[1];
    h.step(true, false);
    rig.answer(h);
    if (late_for < 0 && ((h.out.frame.status_request >> 1) & 1u) != 0 && k > 2) {
      late_for = 6;  // this poll's answer is read 6 cycles (3 ms) late
      late_seq = h.in.status_sequence[1];
    }
    if (late_for > 0) {  // meanwhile the daemon sees amplifier 2's previous status
      h.in.status_rx_ns[1] = rx;
      h.in.status_sequence[1] = late_for == 6 ? sq : h.in.status_sequence[1];
      if (--late_for == 0) {
        h.in.status_rx_ns[1] = h.t;
        h.in.status_sequence[1] = late_seq;
      }
    }
    safe += h.out.mode == CycleMode::safe;
  }
  EXPECT_GT(safe, 0);  // the silence rule acted (as for --on-strut-failure safe)
  EXPECT_EQ(h.cycle->locked_struts(), 0);
  EXPECT_EQ(h.cycle->counters().reconfigurations, 0);
  EXPECT_EQ(h.out.mode, CycleMode::closed);
  EXPECT_EQ(h.cycle->counters().engagements, 2);
}

TEST(RtCycle, PollsOfFramesThatNeverReachedTheBusAreOwedNothing) {
  // 50 ms of failed writes (ENOBUFS): the frames, and the status polls they carry, never reach
  // the rig. The first frame through is answered by the two amplifiers it polls; then the rig
  // side stalls for 12 ms (no answers at all) before it takes the frames that waited and answers
  // their polls in one burst. Nobody owes an answer to
  // the polls of the failed frames, so no amplifier is singled out as gone: the stall is ridden
  // through as one of the whole rig, no strut is locked, and the loop closes on six struts. (Had
  // the failed frames' polls counted, the four amplifiers not polled by the first frame through
  // would be gone behind its two answers and locked after 10 ms: seen under TSan.)
  Harness h;  // amplifier_silence_ns 1 ms, 2 polls per cycle, silence_lock_ns 10 ms
  h.command(50e-6, 0.0);
  for (int i = 0; i < 10; ++i) h.step();
  Rig rig(h);
  for (int k = 0; k < 100; ++k) {  // every write refused: the rig sees nothing
    h.in.wake_ns = h.t;
    h.in.deadline_ns = h.t - h.latency_ns;
    h.fresh_sample(0, 0);
    h.cycle->step(h.in, h.out);
    h.cycle->on_write_result(1, 20000, 0);
    h.t += kPeriod;
  }
  EXPECT_EQ(h.out.mode, CycleMode::safe);
  EXPECT_TRUE(h.out.reasons & cycle_reason::bus_fault);
  h.step(true, false);  // the first frame through, answered by the two it polls
  rig.answer(h);
  const std::uint8_t answered = h.out.frame.status_request;
  ASSERT_NE(answered, 0);
  ASSERT_NE(answered, 0x3F);
  std::vector<StrutCommand> backlog;
  for (int k = 0; k < 24; ++k) {  // the rig stalls 12 ms: the frames wait in its socket
    h.step(true, false);
    backlog.push_back(h.out.frame);
    EXPECT_FALSE(h.out.reasons & cycle_reason::strut_reconfiguration) << k;
  }
  for (const StrutCommand& f : backlog) {  // then it takes them all, in order, and answers
    h.out.frame = f;
    rig.answer(h);
  }
  for (int k = 0; k < 40; ++k) {
    h.step(true, false);
    rig.answer(h);
  }
  EXPECT_EQ(h.cycle->locked_struts(), 0);
  EXPECT_EQ(h.cycle->counters().reconfigurations, 0);
  EXPECT_EQ(h.out.mode, CycleMode::closed);
  EXPECT_EQ(h.cycle->counters().engagements, 2);  // the first, and one after the failed writes
}

TEST(RtCycle, AStrutFailureThePointingCannotSurviveOrAHardStopStaysSafe) {
  {  // Amplifiers 1, 2, 4, 5 fail together: struts 3 and 6 (an antiparallel pair) cannot point.
    Harness h;
    h.command(50e-6, 0.0);
    for (int i = 0; i < 10; ++i) h.step();
    Rig rig(h);
    for (int i : {0, 1, 3, 4}) rig.fail(h, i, primap::bus::kFaultOvertemperature);
    for (int k = 0; k < 20; ++k) {
      h.step(true, false);
      rig.answer(h);
      EXPECT_EQ(h.out.mode, CycleMode::safe) << k;
      EXPECT_FALSE(h.out.frame.flags & kCommandClearFault)
          << k;  // unclearable faults, nothing locked
    }
    EXPECT_EQ(h.cycle->counters().reconfiguration_refusals, 1);  // tried once
    EXPECT_EQ(h.cycle->counters().reconfigurations, 0);
    EXPECT_EQ(h.cycle->locked_struts(), 0);
  }
  {  // An operator's emergency stop with a fault: no reconfiguration, safe, no clearing.
    Harness h;
    h.command(50e-6, 0.0);
    for (int i = 0; i < 10; ++i) h.step();
    h.in.amplifier_faults = (std::uint64_t{primap::bus::kFaultOvercurrent} << 16) | kHardStopBit;
    for (int k = 0; k < 5; ++k) {
      h.step();
      EXPECT_EQ(h.out.mode, CycleMode::safe);
      EXPECT_FALSE(h.out.frame.flags & kCommandClearFault);
    }
    EXPECT_EQ(h.cycle->locked_struts(), 0);
  }
  {  // --on-strut-failure safe: the fault keeps the loop safe, nothing is locked.
    CycleConfig cfg;
    cfg.reconfigure_on_strut_failure = false;
    Harness h(cfg);
    h.command(50e-6, 0.0);
    for (int i = 0; i < 10; ++i) h.step();
    Rig rig(h);
    rig.fail(h, 2, primap::bus::kFaultOvercurrent);
    for (int k = 0; k < 20; ++k) {
      h.step(true, false);
      rig.answer(h);
      EXPECT_EQ(h.out.mode, CycleMode::safe) << k;
    }
    EXPECT_EQ(h.cycle->locked_struts(), 0);
    EXPECT_EQ(h.cycle->counters().reconfigurations, 0);
  }
}

TEST(RtCycle, ASecondFailureLocksASecondStrut) {
  Harness h;
  h.command(100e-6, 60e-6);
  for (int i = 0; i < 10; ++i) h.step(true, true, 80e-6, 50e-6);
  Rig rig(h);
  rig.fail(h, 2, primap::bus::kFaultOvercurrent);
  for (int k = 0; k < 20; ++k) {
    h.step(true, false, 80e-6, 50e-6);
    rig.answer(h);
  }
  ASSERT_EQ(h.out.mode, CycleMode::closed);
  rig.fail(h, 0, primap::bus::kFaultSupply);  // strut 1 as well: struts 2, 4, 5, 6 still point
  for (int k = 0; k < 20; ++k) {
    h.step(true, false, 80e-6, 50e-6);
    rig.answer(h);
  }
  EXPECT_EQ(h.out.mode, CycleMode::closed);
  EXPECT_EQ(h.cycle->locked_struts(), 0x5);
  EXPECT_EQ(h.cycle->counters().reconfigurations, 2);
  EXPECT_EQ(h.out.frame.dac[0], 0);
  EXPECT_EQ(h.out.frame.dac[2], 0);
  expect_exact_on_five(h.controller, 0x5, "on four");
}

TEST(RtCycle, InvalidSampleIsHeldAndTelemetryComesEveryNthCycle) {
  CycleConfig c;
  c.status_every = 4;
  Harness h(c);
  h.command(0.0, 0.0);
  int due = 0;
  for (int i = 0; i < 8; ++i) due += h.step().telemetry_due ? 1 : 0;
  EXPECT_EQ(due, 2);
  h.fresh_sample(0, 0);
  h.in.sample.alpha = std::nan("");  // fails the real-time re-check (non-finite)
  h.in.wake_ns = h.t;
  h.in.deadline_ns = h.t;
  h.cycle->step(h.in, h.out);
  EXPECT_EQ(h.out.mode, CycleMode::holding);
  EXPECT_TRUE(h.out.reasons & cycle_reason::invalid_sample);
  EXPECT_FALSE(h.out.reasons & cycle_reason::psd_out_of_range);
  EXPECT_EQ(h.stats.invalid_samples, 1);
}

TEST(RtCycle, APsdReadingBeyondItsRangeMakesTheLoopSafeAtOnceWithoutTheHold) {
  // Two ways to learn of it: the cycle's own re-check of the sample, and a rejection by the
  // receive thread (the sample never reaches the mailbox: the cycle sees the older sample,
  // within the hold, which alone would be ridden through with the last output).
  for (const int how : {0, 1, 2}) {
    const bool from_receive = how == 2;
    SCOPED_TRACE(how == 0   ? "real-time re-check: angle beyond the range"
                 : how == 1 ? "real-time re-check: converter railed (status saturated)"
                            : "rejected by the receive thread");
    Harness h;  // sensor_hold_ns: the default 50 ms
    h.command(100e-6, 0.0);
    for (int i = 0; i < 20; ++i) h.step(true, true, 100e-6, 0.0);
    ASSERT_EQ(h.out.mode, CycleMode::closed);
    ASSERT_TRUE(enabled(h.out));
    if (from_receive) {
      h.in.receive_out_of_range = 3;
      h.step(false, true);
    } else if (how == 0) {
      h.step(true, true, 6e-3, 0.0);  // 6 mrad: beyond the PSD's +/- 5 mrad
    } else {
      h.fresh_sample(4.9999e-3, 0.0);  // on the rail, and the converter says so
      h.in.sample.status |= msg::psd_status::saturated;
      h.in.wake_ns = h.t;
      h.in.deadline_ns = h.t - 10000;
      h.fresh_statuses();
      h.cycle->step(h.in, h.out);
      h.t += kPeriod;
    }
    EXPECT_EQ(h.out.mode, CycleMode::safe);
    EXPECT_FALSE(enabled(h.out));
    EXPECT_TRUE(all_zero(h.out));
    EXPECT_TRUE(h.out.reasons & cycle_reason::psd_out_of_range);
    EXPECT_EQ(h.cycle->counters().psd_out_of_range_cycles, 1);
    EXPECT_EQ(h.cycle->counters().held_cycles, 0);  // no ride-through
    // A fresh valid sample (the payload back inside the range): engaged again, bumpless.
    h.step(true, true, 20e-6, 0.0);
    EXPECT_EQ(h.out.mode, CycleMode::closed);
    EXPECT_EQ(h.cycle->counters().engagements, 2);
    EXPECT_NEAR(h.out.command.alpha, 20e-6, 1e-12);
    EXPECT_EQ(h.cycle->counters().psd_out_of_range_cycles, 1);  // the count did not move again
  }
}

TEST(RtCycle, TheTelemetryRecordCarriesEveryDropCounter) {
  Harness h;
  h.command(0.0, 0.0);
  h.in.psd_overwritten = 3;
  h.in.psd_sequence_gaps = 4;
  h.in.psd_resyncs = 5;
  h.in.bus_kernel_drops = 6;
  h.in.telemetry_drops = 7;
  h.in.receive_rejects = 8;
  const CycleOutput& o = h.step();
  ASSERT_TRUE(o.telemetry_due);
  EXPECT_EQ(o.telemetry.psd_overwritten, 3);
  EXPECT_EQ(o.telemetry.psd_sequence_gaps, 4);
  EXPECT_EQ(o.telemetry.psd_resyncs, 5);
  EXPECT_EQ(o.telemetry.bus_kernel_drops, 6);
  EXPECT_EQ(o.telemetry.telemetry_drops, 7);
  EXPECT_EQ(o.telemetry.invalid_samples, 8);
  EXPECT_EQ(o.telemetry.mode, static_cast<std::int32_t>(CycleMode::closed));
  EXPECT_EQ(o.telemetry.engagements, 1);
  EXPECT_EQ(h.cycle->telemetry_records(), 1);
  // ... and the LCM message carries them (messages.hpp to_lcm/from).
  const primap_lcm::rt_status_t m = msg::to_lcm(o.telemetry);
  EXPECT_EQ(m.telemetry_drops, 7);
  EXPECT_EQ(m.psd_overwritten, 3);
  EXPECT_EQ(m.bus_kernel_drops, 6);
}

TEST(RtCycle, CommandSlewAndStartFromTheMeasuredPointing) {
  CycleConfig c;
  c.max_slew_rad_per_s = 0.01;  // 10 mrad/s: 5 urad per 0.5 ms cycle
  Harness h(c);
  h.command(200e-6, 0.0);
  h.step(true, true, 50e-6, 0.0);  // engages: the command in force starts at the measured 50 urad
  EXPECT_NEAR(h.out.command.alpha, 50e-6, 1e-12);
  for (int i = 0; i < 10; ++i) h.step(true, true, 50e-6, 0.0);
  EXPECT_NEAR(h.out.command.alpha, 100e-6, 1e-12);
  EXPECT_GT(h.cycle->counters().slew_limited_cycles, 10);
  for (int i = 0; i < 40; ++i) h.step(true, true, 50e-6, 0.0);
  EXPECT_NEAR(h.out.command.alpha, 200e-6, 1e-12);  // reached, then held exactly
}

TEST(RtCycle, ReengagementAfterATripStartsFromTheMeasuredPointingNotTheReference) {
  // After a trip the payload falls back towards its rest position while the reference (here a
  // far command) stays: the new engagement takes over where the PSD sees the payload, with zero
  // error, and approaches the reference at the slew limit; the first drive is the static force
  // that holds the payload there (u0 = the measured angles through Gm), as at the first start.
  CycleConfig c;
  c.max_slew_rad_per_s = 0.01;  // 10 mrad/s: 5 urad per 0.5 ms cycle
  c.sensor_hold_ns = 2 * kMs;
  Harness h(c);
  h.command(300e-6, -200e-6);
  h.step(true, true, 300e-6, -200e-6);
  for (int i = 0; i < 5; ++i) h.step(true, true, 300e-6, -200e-6);
  ASSERT_EQ(h.out.mode, CycleMode::closed);
  ASSERT_NEAR(h.out.command.alpha, 300e-6, 1e-12);
  for (int i = 0; i < 10; ++i) h.step(false, true);  // PSD gone beyond the hold: safe
  ASSERT_EQ(h.out.mode, CycleMode::safe);
  h.step(true, true, 40e-6, 10e-6);  // back; the payload is near its rest position now
  ASSERT_EQ(h.out.mode, CycleMode::closed);
  EXPECT_EQ(h.cycle->counters().engagements, 2);
  EXPECT_NEAR(h.out.command.alpha, 40e-6, 1e-12);  // zero error at the engagement
  EXPECT_NEAR(h.out.command.beta, 10e-6, 1e-12);
  const Eigen::Vector2d u0(40e-6, 10e-6);
  const Eigen::Matrix<double, 6, 1> dl = h.controller.mapping().major_gain() * u0;
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(h.out.frame.dac[static_cast<std::size_t>(i)],
                std::nearbyint(dl(i) * h.controller.counts_per_metre()), 1.0)
        << "strut " << i;
  }
  h.step(true, true, 40e-6, 10e-6);  // then 5 urad per cycle towards the reference
  EXPECT_NEAR(h.out.command.alpha, 45e-6, 1e-12);
  EXPECT_NEAR(h.out.command.beta, 5e-6, 1e-12);
}

TEST(RtCycle, TimingFallbackTakesOverOnLateCyclesBumplesslyAndHandsBackAfterTheQuietTime) {
  Harness h;  // enter above a mean extra delay of 0.3 periods (weight 1/100), back below 0.1
  LinearPlantParameters plant;  // held for 2 s
  const PointingLoop slow = design_pointing_loop(plant, low_rate_pointing_loop_design(plant));
  h.cycle->set_fallback_compensators(slow.g_alpha, slow.g_beta);
  h.command(40e-6, -20e-6);
  for (int i = 0; i < 200; ++i) h.step(true, true, 35e-6, -18e-6);
  ASSERT_FALSE(h.cycle->in_timing_fallback());
  EXPECT_EQ(h.cycle->mean_extra_delay(), 0.0);
  // The reference: the rule's arithmetic done here. Wake-ups 1.1 ms late (2 extra periods; the
  // samples are fresh): m_n = 2 (1 - 0.99^n) passes 0.3 at n = 17.
  int want_enter = 0;
  for (double m = 0.0; m <= 0.3; ++want_enter) m += (2.0 - m) / 100.0;
  ASSERT_EQ(want_enter, 17);
  h.latency_ns = 1100000;
  int late = 0;
  DacCommand before{};
  while (!h.cycle->in_timing_fallback() && late < 100) {
    before = h.out.frame.dac;
    h.step(true, true, 35e-6, -18e-6);
    ++late;
  }
  EXPECT_EQ(late, want_enter);
  ASSERT_TRUE(h.cycle->in_timing_fallback());
  EXPECT_EQ(h.cycle->counters().timing_fallbacks, 1);
  // Bumpless: the first output on the fallback compensators is the nominal ones' last.
  for (std::size_t i = 0; i < 6; ++i) EXPECT_NEAR(h.out.frame.dac[i], before[i], 1) << i;
  EXPECT_EQ(h.controller.g_alpha().gain(), slow.g_alpha.gain());  // the fallback design runs
  // On time again: below 0.1 after k cycles (the reference again), then 2 s (4000 cycles).
  double m = h.cycle->mean_extra_delay();
  int want_quiet = 0;
  while (m >= 0.1) {
    m += (0.0 - m) / 100.0;
    ++want_quiet;
  }
  h.latency_ns = 10000;
  int quiet = 0;
  while (h.cycle->in_timing_fallback() && quiet < 6000) {
    h.step(true, true, 35e-6, -18e-6);
    ++quiet;
  }
  EXPECT_NEAR(quiet, want_quiet + 4000, 1);
  EXPECT_EQ(h.cycle->counters().timing_recoveries, 1);
  EXPECT_EQ(h.cycle->counters().timing_fallback_cycles, quiet);  // the entry cycle, not the exit
  EXPECT_EQ(h.cycle->counters().engagements, 1);                 // swaps are no engagements
  // A sensor outage (stale samples: holding, then safe) is not the loop's delay: only the
  // closed cycles that still ran on the ageing sample count (at most 2 extra periods each).
  for (int i = 0; i < 300; ++i) h.step(false, true);
  h.step(true, true, 35e-6, -18e-6);
  EXPECT_FALSE(h.cycle->in_timing_fallback());
  EXPECT_LT(h.cycle->mean_extra_delay(), 0.1);
}

TEST(RtCycle, TimingFallbackLadderStepsUpByTheMeasuredDelayAndDownOneStepAtATime) {
  // With intermediate compensators the fallback is a ladder (rt_cycle.hpp, "Timing fallback"):
  // nominal -> intermediate above fallback_enter_delay, -> low-rate above
  // fallback_low_rate_enter_delay, and down one step per quiet time. The cycle counts are the
  // rule's arithmetic done here on the documented exponential mean.
  Harness h;
  LinearPlantParameters plant;
  const PointingLoop slow = design_pointing_loop(plant, low_rate_pointing_loop_design(plant));
  const PointingLoop mid =
      design_pointing_loop(plant, delay_tolerant_pointing_loop_design(plant.loop_rate_hz));
  h.cycle->set_fallback_compensators(slow.g_alpha, slow.g_beta);
  h.cycle->set_intermediate_compensators(mid.g_alpha, mid.g_beta);
  const CycleConfig& c = h.cycle->config();
  h.command(40e-6, -20e-6);
  for (int i = 0; i < 200; ++i) h.step(true, true, 35e-6, -18e-6);
  ASSERT_FALSE(h.cycle->in_timing_intermediate());
  const auto cycles_until = [&](double m, double target, double above) {
    int n = 0;
    for (; above > 0 ? m <= target : m >= target; ++n) m += (above - m) / c.fallback_window_cycles;
    return n;
  };
  // Wake-ups 1.6 ms late: 3 extra periods per cycle (the samples are fresh).
  const int want_mid = cycles_until(0.0, c.fallback_enter_delay, 3.0);
  const int want_low = cycles_until(0.0, c.fallback_low_rate_enter_delay, 3.0);
  ASSERT_LT(want_mid, want_low);
  h.latency_ns = 1600000;
  int late = 0;
  DacCommand before{};
  while (!h.cycle->in_timing_intermediate() && late < 1000) {
    before = h.out.frame.dac;
    h.step(true, true, 35e-6, -18e-6);
    ++late;
  }
  EXPECT_EQ(late, want_mid);
  EXPECT_EQ(h.cycle->counters().timing_intermediate_entries, 1);
  EXPECT_EQ(h.controller.g_alpha().gain(), mid.g_alpha.gain());  // the intermediate design runs
  for (std::size_t i = 0; i < 6; ++i) EXPECT_NEAR(h.out.frame.dac[i], before[i], 1) << i;
  while (!h.cycle->in_timing_fallback() && late < 1000) {
    h.step(true, true, 35e-6, -18e-6);
    ++late;
  }
  EXPECT_EQ(late, want_low);
  EXPECT_EQ(h.cycle->counters().timing_fallbacks, 1);
  EXPECT_EQ(h.controller.g_alpha().gain(), slow.g_alpha.gain());
  // On time again: down to the intermediate design once the mean has stayed below the low-rate
  // exit for fallback_recover_ns, then to the nominal one once it has stayed below
  // fallback_exit_delay for as long, both counted from the same quiet stretch.
  const int recover_cycles = static_cast<int>(c.fallback_recover_ns / c.period_ns);
  const double m = h.cycle->mean_extra_delay();
  const int want_down1 = cycles_until(m, c.fallback_low_rate_exit_delay, 0.0) + recover_cycles;
  const int want_down2 = cycles_until(m, c.fallback_exit_delay, 0.0) + recover_cycles;
  ASSERT_LT(want_down1, want_down2);
  h.latency_ns = 10000;
  int quiet = 0;
  while (h.cycle->in_timing_fallback() && quiet < 20000) {
    h.step(true, true, 35e-6, -18e-6);
    ++quiet;
  }
  EXPECT_NEAR(quiet, want_down1, 1);
  ASSERT_TRUE(h.cycle->in_timing_intermediate());
  EXPECT_EQ(h.cycle->counters().timing_recoveries, 1);
  EXPECT_EQ(h.controller.g_alpha().gain(), mid.g_alpha.gain());
  while (h.cycle->in_timing_intermediate() && quiet < 20000) {
    h.step(true, true, 35e-6, -18e-6);
    ++quiet;
  }
  EXPECT_NEAR(quiet, want_down2, 1);
  EXPECT_FALSE(h.cycle->in_timing_fallback());
  EXPECT_EQ(h.cycle->counters().timing_intermediate_exits, 1);
  EXPECT_EQ(h.controller.g_alpha().gain(), h.loop.g_alpha.gain());  // the nominal design again
  EXPECT_EQ(h.cycle->counters().engagements, 1);
}

TEST(RtCycle, StepAllocatesNothing) {
  PRIMAP_SKIP_WITHOUT_ALLOC_GUARD();
  {  // the guard itself fires on a deliberate allocation
    primap_test::AllocationCounter probe;
    void* volatile p = std::malloc(16);
    std::free(p);
    ASSERT_GE(probe.count(), 1);
  }
  Harness h;
  h.command(10e-6, 10e-6);
  primap_test::AllocationCounter guard;
  for (int i = 0; i < 200; ++i) h.step(i % 7 != 0, i % 11 != 0, 1e-6, 0.0);
  for (int i = 0; i < 3; ++i) h.cycle->shutdown_frame();
  EXPECT_EQ(guard.count(), 0);
}

TEST(RtCycle, BadConfigurationIsRejectedByName) {
  PointingLoop loop = design();
  PointingController ctl(loop.controller, loop.g_alpha, loop.g_beta);
  LoopStats st;
  CycleConfig c;
  c.max_write_failures = 0;
  EXPECT_THROW(RtCycle(c, ctl, CommandGenerator{}, st), primap::invalid_argument);
  c = CycleConfig{};
  c.status_polls = 7;
  try {
    RtCycle r(c, ctl, CommandGenerator{}, st);
    ADD_FAILURE() << "no exception";
  } catch (const primap::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("status_polls"), std::string::npos) << e.what();
  }
}

}  // namespace
