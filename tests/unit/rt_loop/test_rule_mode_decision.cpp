// The mode decision (src/rt_loop/rules/mode_decision.hpp) against the rules of rt_cycle.hpp's
// "Modes" written out case by case (docs/rt-loop.md, "What the loop does each cycle"), over
// every combination of its inputs; the sample verdict and the reason counters.

#include <gtest/gtest.h>

#include <cstdint>
#include <limits>

#include "rules/mode_decision.hpp"

namespace {

using namespace primap::daemon;

/// The documented rules, as a reader of rt_cycle.hpp would apply them, in another order:
/// first whether the loop may close at all, then whether a hold is allowed.
CycleMode expected_mode(const ModeInputs& in) {
  const CycleMode down = in.ever_closed ? CycleMode::safe : CycleMode::starting;
  if (in.faults || in.bus_fault || in.awaiting_clear || in.sample.out_of_range) return down;
  // A silent amplifier is hard, unless all of them are silent together after the loop closed.
  const bool ride_through_silence = in.all_silent && in.ever_closed;
  if (in.silent && !ride_through_silence) return down;
  const bool sensor_ok = !in.sample.stale && !in.sample.invalid && !in.silent;
  if (sensor_ok) return CycleMode::closed;
  const bool running = in.previous == CycleMode::closed || in.previous == CycleMode::holding;
  if (running && in.outage_ns <= in.sensor_hold_ns) return CycleMode::holding;
  return down;
}

TEST(RuleModeDecision, MatchesTheDocumentedRulesOverEveryCombination) {
  const CycleMode modes[] = {CycleMode::starting, CycleMode::closed, CycleMode::holding,
                             CycleMode::safe};
  int cases = 0;
  for (unsigned bits = 0; bits < (1u << 9); ++bits) {
    for (CycleMode previous : modes) {
      for (std::int64_t outage : {std::int64_t{5}, std::int64_t{20}, std::int64_t{21}}) {
        ModeInputs in;
        in.sample.stale = (bits & 1u) != 0;
        in.sample.invalid = (bits & 2u) != 0 && !in.sample.stale;  // a stale sample is not checked
        in.sample.out_of_range = (bits & 4u) != 0;
        in.faults = (bits & 8u) != 0;
        in.silent = (bits & 16u) != 0;
        in.all_silent = in.silent && (bits & 32u) != 0;
        in.bus_fault = (bits & 64u) != 0;
        in.awaiting_clear = (bits & 128u) != 0;
        in.ever_closed = (bits & 256u) != 0;
        in.previous = previous;
        in.outage_ns = outage;
        in.sensor_hold_ns = 20;
        const ModeDecision d = decide_mode(in);
        ASSERT_EQ(d.mode, expected_mode(in))
            << "bits " << bits << " previous " << to_string(previous) << " outage " << outage;
        // Reasons: 0 exactly when closed; each present condition named.
        EXPECT_EQ(d.reasons == 0, d.mode == CycleMode::closed) << bits;
        EXPECT_EQ((d.reasons & cycle_reason::stale_sample) != 0, in.sample.stale);
        EXPECT_EQ((d.reasons & cycle_reason::invalid_sample) != 0, in.sample.invalid);
        EXPECT_EQ((d.reasons & cycle_reason::amplifier_fault) != 0, in.faults);
        EXPECT_EQ((d.reasons & cycle_reason::amplifier_silent) != 0, in.silent);
        EXPECT_EQ((d.reasons & cycle_reason::bus_fault) != 0, in.bus_fault);
        EXPECT_EQ((d.reasons & cycle_reason::strut_reconfiguration) != 0, in.awaiting_clear);
        EXPECT_EQ((d.reasons & cycle_reason::psd_out_of_range) != 0, in.sample.out_of_range);
        // A sensor timeout: an outage that ended a running loop other than by a hard reason.
        const bool running = previous == CycleMode::closed || previous == CycleMode::holding;
        const bool timeout = (d.reasons & cycle_reason::sensor_timeout) != 0;
        if (timeout) {
          EXPECT_TRUE(running);
          EXPECT_NE(d.mode, CycleMode::closed);
          EXPECT_NE(d.mode, CycleMode::holding);
        }
        // Flags: stale, and fault for an amplifier or bus fault.
        EXPECT_EQ((d.flags & primap::msg::rt_flags::stale) != 0, in.sample.stale);
        EXPECT_EQ((d.flags & primap::msg::rt_flags::fault) != 0, in.faults || in.bus_fault);
        ++cases;
      }
    }
  }
  EXPECT_EQ(cases, 512 * 4 * 3);
}

TEST(RuleModeDecision, AStaleSampleHoldsARunningLoopForTheHoldTimeThenTimesOut) {
  ModeInputs in;
  in.sample.stale = true;
  in.ever_closed = true;
  in.previous = CycleMode::closed;
  in.sensor_hold_ns = 20000000;
  in.outage_ns = 20000000;  // the limit itself still holds
  EXPECT_EQ(decide_mode(in).mode, CycleMode::holding);
  in.previous = CycleMode::holding;
  in.outage_ns = 20000001;
  const ModeDecision d = decide_mode(in);
  EXPECT_EQ(d.mode, CycleMode::safe);
  EXPECT_EQ(d.reasons, cycle_reason::stale_sample | cycle_reason::sensor_timeout);
  // Never ran: starting, and no timeout (there was no outage of a running loop).
  in.ever_closed = false;
  in.previous = CycleMode::starting;
  EXPECT_EQ(decide_mode(in).mode, CycleMode::starting);
  EXPECT_EQ(decide_mode(in).reasons, cycle_reason::stale_sample);
}

TEST(RuleModeDecision, JudgesTheSampleByAgeRangeAndReceiver) {
  CycleConfig cfg;  // stale after 2 ms
  primap::msg::PsdSample s;
  s.seq = -1;  // the mailbox's "none yet"
  const std::int64_t now_us = 1000000;
  EXPECT_FALSE(judge_sample(s, now_us, cfg, false).have);  // seq < 0: none yet
  EXPECT_TRUE(judge_sample(s, now_us, cfg, false).stale);
  s.seq = 7;
  s.utime_us = now_us - 1000;
  s.status = primap::msg::psd_status::valid;
  SampleVerdict v = judge_sample(s, now_us, cfg, false);
  EXPECT_TRUE(v.have);
  EXPECT_FALSE(v.stale);
  EXPECT_FALSE(v.invalid);
  EXPECT_FALSE(v.out_of_range);
  EXPECT_TRUE(judge_sample(s, now_us, cfg, true).out_of_range);  // the receiver saw one
  s.utime_us = now_us - 2001;                                    // older than stale_after_ns = 2 ms
  EXPECT_TRUE(judge_sample(s, now_us, cfg, false).stale);
  s.utime_us = now_us - 1000;
  s.alpha = 2.0 * cfg.limits.psd_max_abs_angle;  // beyond the sensor's range
  v = judge_sample(s, now_us, cfg, false);
  EXPECT_TRUE(v.invalid);
  EXPECT_TRUE(v.out_of_range);
  s.alpha = std::numeric_limits<double>::quiet_NaN();  // invalid, but not a range question
  v = judge_sample(s, now_us, cfg, false);
  EXPECT_TRUE(v.invalid);
  EXPECT_FALSE(v.out_of_range);
}

TEST(RuleModeDecision, CountsEachReasonInItsOwnCounter) {
  const std::uint32_t all[] = {cycle_reason::stale_sample,    cycle_reason::invalid_sample,
                               cycle_reason::amplifier_fault, cycle_reason::amplifier_silent,
                               cycle_reason::bus_fault,       cycle_reason::controller_reject,
                               cycle_reason::sensor_timeout,  cycle_reason::strut_reconfiguration,
                               cycle_reason::psd_out_of_range};
  for (std::uint32_t r : all) {
    LoopStats st;
    CycleCounters c;
    count_reasons(r, st, c);
    count_reasons(r, st, c);
    const std::int64_t counted[] = {st.stale_samples,          st.invalid_samples,
                                    st.amplifier_fault_cycles, c.amplifier_silent_cycles,
                                    c.bus_fault_cycles,        st.controller_rejects,
                                    c.sensor_timeouts,         c.reconfiguration_clear_cycles,
                                    c.psd_out_of_range_cycles};
    for (std::size_t k = 0; k < 9; ++k) EXPECT_EQ(counted[k], all[k] == r ? 2 : 0) << r << " " << k;
  }
}

}  // namespace
