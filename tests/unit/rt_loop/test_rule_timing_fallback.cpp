// The timing fallback (src/rt_loop/rules/timing_fallback.hpp): the extra delay against its
// definition by brute force, and the ladder's switching cycles against the closed form of the
// exponential mean (rt_cycle.hpp, "Timing fallback").

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>

#include "primap/control/design.hpp"
#include "primap/model/linear_plant.hpp"
#include "rules/timing_fallback.hpp"

namespace {

using namespace primap;
using namespace primap::daemon;

constexpr std::int64_t kT = 500000;  // [ns] 2 kHz

TEST(RuleTimingFallback, ExtraDelayIsTheLargerOfLatencyAndSampleAgeInWholePeriods) {
  for (std::int64_t latency = -kT; latency <= 30 * kT; latency += kT / 4) {
    for (std::int64_t age = -kT; age <= 30 * kT; age += kT / 3) {
      const std::int64_t wake = 1000000000;
      const std::int64_t utime_us = (wake - age) / 1000;
      const std::int64_t real_age = wake - utime_us * 1000;
      // Definition: whole periods late; whole periods the sample is older than one period.
      std::int64_t want = 0;
      for (std::int64_t k = 1; k <= 40; ++k) {
        if (latency >= k * kT) want = std::max(want, k);
        if (real_age >= (k + 1) * kT) want = std::max(want, k);
      }
      want = std::min<std::int64_t>(want, 20);
      EXPECT_EQ(extra_delay_periods(latency, wake, utime_us, kT, 20), want)
          << latency << " " << age;
    }
  }
}

struct Rig {
  PointingLoop loop = design_pointing_loop(LinearPlantParameters{});
  PointingController controller{loop.controller, loop.g_alpha, loop.g_beta};
  CycleCounters counters;
  CycleConfig cfg;
  TimingFallback fb{cfg};
  std::int64_t t = 0;
  explicit Rig(bool intermediate) {
    fb.set_fallback(loop.g_alpha, loop.g_beta, loop.g_alpha, loop.g_beta);
    if (intermediate) fb.set_intermediate(loop.g_alpha, loop.g_beta);
  }
  Status cycle(std::int64_t extra, PointingAngles measured = {}) {
    t += kT;
    return fb.on_closed_cycle(extra, t, measured, PointingAngles{}, controller, counters);
  }
};

/// Cycles of constant extra delay d until the mean (from m0, weight 1/w) exceeds `level`.
int cycles_above(double m0, double d, int w, double level) {
  double m = m0;
  for (int n = 1; n < 100000; ++n) {
    m += (d - m) / w;
    if (m > level) return n;
  }
  return -1;
}

TEST(RuleTimingFallback, ClimbsWhenTheMeanExceedsTheEntryAndComesBackAfterTheQuietTime) {
  Rig rig(false);
  const int w = rig.cfg.fallback_window_cycles;
  // Closed form: 1 - (1 - 1/w)^n > enter.
  const int n_up = static_cast<int>(
      std::ceil(std::log(1.0 - rig.cfg.fallback_enter_delay) / std::log(1.0 - 1.0 / w)));
  ASSERT_EQ(n_up, cycles_above(0.0, 1.0, w, rig.cfg.fallback_enter_delay));
  for (int n = 1; n < n_up; ++n) ASSERT_EQ(rig.cycle(1), Status::ok);
  EXPECT_EQ(rig.fb.level(), 0);
  rig.cycle(1);
  EXPECT_EQ(rig.fb.level(), 2);  // no intermediate design: straight to the low rate
  EXPECT_EQ(rig.counters.timing_fallbacks, 1);
  EXPECT_EQ(rig.counters.timing_fallback_cycles, 1);
  // Quiet: the mean falls below the exit, then must stay there for fallback_recover_ns.
  int below_at = -1;
  const std::int64_t recover_cycles = rig.cfg.fallback_recover_ns / kT;
  for (int n = 1; n < 200000 && rig.fb.level() == 2; ++n) {
    rig.cycle(0);
    if (below_at < 0 && rig.fb.mean_extra_delay() < rig.cfg.fallback_exit_delay) below_at = n;
  }
  ASSERT_GT(below_at, 0);
  EXPECT_EQ(rig.fb.level(), 0);
  EXPECT_EQ(rig.counters.timing_recoveries, 1);
  // Down on the cycle recover_ns after the first quiet one: recover_cycles + 1 cycles of
  // fallback from it, plus the ones before it.
  EXPECT_EQ(rig.counters.timing_fallback_cycles, 1 + (below_at - 1) + recover_cycles);
}

TEST(RuleTimingFallback, TheLadderStopsAtTheIntermediateDesignUnlessTheDelayGrowsFurther) {
  Rig rig(true);
  const int w = rig.cfg.fallback_window_cycles;
  const int n1 = cycles_above(0.0, 0.5, w, rig.cfg.fallback_enter_delay);
  for (int n = 0; n < n1; ++n) rig.cycle(n % 2);  // mean -> 0.5: between the two entries
  // With alternating 0/1 the mean oscillates about the constant-0.5 one; step until it is up.
  for (int n = 0; n < 10 && rig.fb.level() == 0; ++n) rig.cycle(n % 2);
  EXPECT_EQ(rig.fb.level(), 1);
  EXPECT_EQ(rig.counters.timing_intermediate_entries, 1);
  for (int n = 0; n < 5000; ++n) rig.cycle(n % 2);
  EXPECT_EQ(rig.fb.level(), 1);  // a mean of 0.5 stays below the low-rate entry (0.6)
  for (int n = 0; n < 5000 && rig.fb.level() == 1; ++n) rig.cycle(1);
  EXPECT_EQ(rig.fb.level(), 2);
  EXPECT_GT(rig.fb.mean_extra_delay(), rig.cfg.fallback_low_rate_enter_delay);
  // Mean 0.2: below the low-rate exit (0.3) but above the nominal exit (0.1): back one step.
  for (int n = 0; n < 20000 && rig.fb.level() == 2; ++n) rig.cycle(n % 5 == 0 ? 1 : 0);
  EXPECT_EQ(rig.fb.level(), 1);
  EXPECT_EQ(rig.counters.timing_recoveries, 1);
}

TEST(RuleTimingFallback, ARefusedSwapKeepsTheLevelAndIsCounted) {
  Rig rig(false);
  for (int n = 0; n < 200 && rig.fb.level() == 0; ++n) {
    const Status s = rig.cycle(1, PointingAngles{std::nan(""), 0.0});
    if (rig.counters.timing_swap_refusals > 0) {
      EXPECT_EQ(s, Status::non_finite_input);
      break;
    }
  }
  EXPECT_EQ(rig.fb.level(), 0);
  EXPECT_GE(rig.counters.timing_swap_refusals, 1);
  EXPECT_EQ(rig.counters.timing_fallbacks, 0);
}

}  // namespace
