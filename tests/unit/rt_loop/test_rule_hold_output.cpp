// The hold's output (src/rt_loop/rules/hold_output.hpp) against the closed form of an
// exponential mean: after a step from a to b at the first output, the n-th output later has
// mean b + (a - b) (1 - 1/kMeanCycles)^n.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>

#include "rules/hold_output.hpp"

namespace {

using primap::DacCommand;
using primap::daemon::HoldOutput;

TEST(RuleHoldOutput, IsTheExponentialMeanOfTheOutputsStartedAtTheFirst) {
  HoldOutput h;
  const DacCommand a{1000, -2000, 0, 500, 32767, -32768};
  const DacCommand b{3000, 2000, -700, 500, 0, 100};
  h.track(a, true);
  EXPECT_EQ(h.dac(), a);  // started at the first output, whatever came before
  for (int n = 1; n <= 200; ++n) {
    h.track(b, false);
    const double keep = std::pow(1.0 - 1.0 / HoldOutput::kMeanCycles, n);
    for (std::size_t i = 0; i < 6; ++i) {
      const double mean = b[i] + (a[i] - b[i]) * keep;
      // Rounded to counts; the recursion and the closed form differ by round-off only.
      EXPECT_LE(std::abs(h.dac()[i] - mean), 0.5 + 1e-6) << "n " << n << " strut " << i;
    }
  }
  // A new start forgets the old mean.
  h.track(a, true);
  EXPECT_EQ(h.dac(), a);
}

TEST(RuleHoldOutput, NeverDrivesALockedStrut) {
  HoldOutput h;
  h.track(DacCommand{100, 200, 300, 400, 500, 600}, true);
  h.forget(0b000101);  // struts 1 and 3
  EXPECT_EQ(h.dac(), (DacCommand{0, 200, 0, 400, 500, 600}));
  // The mean of a locked strut restarts from 0 (the controller commands it 0 from then on).
  h.track(DacCommand{0, 200, 0, 400, 500, 600}, false);
  EXPECT_EQ(h.dac()[0], 0);
  EXPECT_EQ(h.dac()[2], 0);
}

}  // namespace
