// Strut reconfiguration (src/rt_loop/rules/strut_reconfiguration.hpp) against a real
// PointingController: which failures lock, what a refused lock leaves, and when the clearing of
// the others ends (rt_cycle.hpp, "Strut failure"; docs/can-protocol.md 5.7).

#include <gtest/gtest.h>

#include <cstdint>

#include "primap/control/design.hpp"
#include "primap/model/linear_plant.hpp"
#include "rules/strut_reconfiguration.hpp"

namespace {

using namespace primap;
using namespace primap::daemon;

std::uint64_t fault_of(int amplifier, std::uint8_t bits) {
  return std::uint64_t{bits} << (8 * amplifier);
}

struct Rig {
  PointingLoop loop = design_pointing_loop(LinearPlantParameters{});
  PointingController controller{loop.controller, loop.g_alpha, loop.g_beta};
  CycleCounters counters;
};

TEST(RuleStrutReconfiguration, OnlyUnclearableFaultsAndConfirmedSilenceFailAfterTheLoopClosed) {
  const StrutReconfiguration r(true, false);
  const std::uint64_t overcurrent = fault_of(2, bus::kFaultOvercurrent);
  EXPECT_EQ(r.failures(overcurrent, 0, false).failed, 0);  // never closed: stay safe
  StrutFailure f = r.failures(overcurrent, 0, true);
  EXPECT_EQ(f.failed, 0b000100);
  EXPECT_TRUE(f.faulted);
  // Self-clearing faults (a command timeout, the emergency another amplifier caused) never fail.
  EXPECT_EQ(
      r.failures(fault_of(1, bus::kFaultCommandTimeout | bus::kFaultEmergency), 0, true).failed, 0);
  // Confirmed silence fails, without a fault.
  f = r.failures(0, 0b100000, true);
  EXPECT_EQ(f.failed, 0b100000);
  EXPECT_FALSE(f.faulted);
  // A hard stop (operator, another controller): no reconfiguration.
  EXPECT_EQ(r.failures(overcurrent | kHardStopBit, 0b100000, true).failed, 0);
  // Off (--on-strut-failure safe): never.
  EXPECT_EQ(StrutReconfiguration(false, false).failures(overcurrent, 0b1, true).failed, 0);
}

TEST(RuleStrutReconfiguration, LocksInTheControllerAndClearsTheOthersAfterAFault) {
  Rig rig;
  StrutReconfiguration r(true, false);
  const std::uint64_t faults = fault_of(2, bus::kFaultOvertemperature) |
                               fault_of(0, bus::kFaultEmergency) |
                               fault_of(4, bus::kFaultEmergency);
  const StrutFailure f = r.failures(faults, 0, true);
  ASSERT_EQ(r.lock(f, rig.controller, rig.counters, 77), Status::ok);
  EXPECT_EQ(rig.controller.locked_struts(), 0b000100);
  EXPECT_EQ(r.locked(), 0b000100);
  EXPECT_EQ(r.live(), 0b111011);
  EXPECT_EQ(rig.counters.reconfigurations, 1);
  EXPECT_EQ(rig.counters.locked_struts, 0b000100);
  EXPECT_GE(rig.counters.reconfiguration_lock_ns_last, 0);
  // The locked strut's fault no longer counts; the others' emergencies do.
  EXPECT_EQ(r.live_faults(faults),
            fault_of(0, bus::kFaultEmergency) | fault_of(4, bus::kFaultEmergency));
  // Its emergency latched the others: clearing until each live one answered a clearing frame.
  EXPECT_TRUE(r.awaiting_clear());
  EXPECT_TRUE(r.safe_frame_clears(faults, true));
  EXPECT_FALSE(r.safe_frame_clears(faults | kHardStopBit, true));
  CycleInput in;
  for (auto& rx : in.status_rx_ns) rx = 1;
  for (auto& q : in.status_sequence) q = 40;
  r.update_clearing(in, false);
  EXPECT_TRUE(r.awaiting_clear());  // no clearing frame sent yet
  r.on_safe_frame(true, 41);        // the clearing frame, sequence 41
  r.on_safe_frame(true, 42);        // later ones do not move the mark
  r.update_clearing(in, false);
  EXPECT_TRUE(r.awaiting_clear());  // nobody answered 41 yet
  for (auto& q : in.status_sequence) q = 41;
  in.status_sequence[2] = 0;  // the locked strut's amplifier is not asked
  r.update_clearing(in, true);
  EXPECT_TRUE(r.awaiting_clear());  // answered, but a live fault is still reported
  r.update_clearing(in, false);
  EXPECT_FALSE(r.awaiting_clear());
  // The first closed cycle after the lock gives the reconfiguration time, once.
  r.on_closed(80, rig.counters);
  r.on_closed(81, rig.counters);
  EXPECT_EQ(rig.counters.reconfiguration_cycles_last, 3);
  EXPECT_EQ(rig.counters.reconfiguration_cycles_max, 3);
}

TEST(RuleStrutReconfiguration, ARefusedLockChangesNothingAndIsNotTriedAgain) {
  Rig rig;
  StrutReconfiguration r(true, false);
  // Five struts out: the one left cannot point two MDOF (rank_deficient_major).
  const StrutFailure f = r.failures(0, 0b111110, true);
  const Status s = r.lock(f, rig.controller, rig.counters, 5);
  EXPECT_NE(s, Status::ok);
  EXPECT_EQ(rig.controller.locked_struts(), 0);
  EXPECT_EQ(r.locked(), 0);
  EXPECT_EQ(rig.counters.reconfiguration_refusals, 1);
  EXPECT_EQ(rig.counters.reconfigurations, 0);
  EXPECT_EQ(r.failures(0, 0b111110, true).failed, 0);  // refused: not again
  EXPECT_EQ(r.failures(0, 0b000001, false).failed, 0);
  // No clearing for silence: nothing was faulted.
  EXPECT_FALSE(r.awaiting_clear());
  EXPECT_FALSE(r.safe_frame_clears(0, true));
}

}  // namespace
