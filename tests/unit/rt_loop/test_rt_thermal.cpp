// Unit tests of the daemon's live thermal re-weighting (src/rt_loop/
// thermal_supervisor.hpp and rt_cycle.hpp, "Thermal re-weighting") without the daemon's threads,
// LCM or a bus: the supervisor's preparation and publication, the real-time cycle's take at a
// cycle boundary (never half a configuration: a stress test with a writer thread), the bumpless
// blend across the swap with the MDOF exact every cycle, no allocation in the cycle that swaps,
// and the interaction with locked struts.

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <thread>

#include "alloc_guard.hpp"
#include "primap/control/design.hpp"
#include "primap/model/linear_plant.hpp"
#include "rt_cycle.hpp"
#include "thermal_supervisor.hpp"

namespace {

using namespace primap;
using namespace primap::daemon;
// The cycle's headers qualify bus:: and msg:: names (no using-directives in headers); the tests
// use them unqualified.
using namespace primap::bus;
using namespace primap::msg;

constexpr std::int64_t kPeriod = 500000;  // [ns] 2 kHz
constexpr std::int64_t kMs = 1000000;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

PointingLoop design() {
  return design_pointing_loop(LinearPlantParameters{});
}

/// A scripted rig as in test_rt_cycle.cpp: a fresh PSD sample and six fresh statuses per cycle.
struct Harness {
  PointingLoop loop = design();
  PointingController controller{loop.controller, loop.g_alpha, loop.g_beta};
  LoopStats stats;
  CycleConfig cfg;
  std::unique_ptr<RtCycle> cycle;
  WeightHandover handover{PreparedWeights(controller.mapping())};
  CycleInput in;
  CycleOutput out;
  std::int64_t t = 1000 * kMs;
  std::int64_t seq = 0;

  explicit Harness(int transition_cycles = 200) {
    cfg.warmup_cycles = 0;
    cfg.max_slew_rad_per_s = 1e6;
    cfg.command_from_lcm = true;
    cfg.weight_transition_cycles = transition_cycles;
    cycle = std::make_unique<RtCycle>(cfg, controller, CommandGenerator{}, stats);
    cycle->set_weight_handover(&handover);
    in.have_lcm_command = true;
    in.lcm_command.seq = 1;
  }
  void command(double a, double b) {
    in.lcm_command.alpha_d = a;
    in.lcm_command.beta_d = b;
  }
  const CycleOutput& step(double a, double b) {
    in.wake_ns = t;
    in.deadline_ns = t - 10000;
    in.lcm_command.utime_us = t / 1000;
    in.sample.seq = ++seq;
    in.sample.utime_us = t / 1000;
    in.sample.alpha = a;
    in.sample.beta = b;
    in.sample.status = msg::psd_status::valid;
    for (auto& rx : in.status_rx_ns) rx = t - 100000;
    for (auto& q : in.status_sequence) q = static_cast<std::uint16_t>(cycle->next_sequence() - 1);
    cycle->step(in, out);
    cycle->on_write_result(0, 20000, 0);
    t += kPeriod;
    return out;
  }
};

PointingMapping::JointWeight diag(const std::array<double, 6>& w) {
  PointingMapping::JointWeight W = PointingMapping::JointWeight::Zero();
  for (int i = 0; i < 6; ++i) W(i, i) = w[static_cast<std::size_t>(i)];
  return W;
}

/// Publishes a mapping prepared for weights `w` and mask `locked` (the supervisor's work, by hand).
bool publish(WeightHandover& h, const std::array<double, 6>& w, std::uint8_t locked,
             std::uint64_t gen) {
  return h.publish_with([&](PreparedWeights& slot) noexcept {
    if (slot.mapping.lock_joints(locked) != Status::ok) return false;
    if (slot.mapping.set_weights(diag(w), PointingMapping::SecondaryWeight::Zero()) != Status::ok)
      return false;
    slot.weights = w;
    slot.locked = locked;
    slot.generation = gen;
    return true;
  });
}

// ---------------------------------------------------------------- the supervisor

TEST(ThermalSupervisor, PublishesTheLawsWeightsTimesTheBaseAndOnlyWhenTheyMoved) {
  Harness h;
  ThermalWeightLaw law;
  const std::array<double, 6> base{2, 1, 2, 1, 2, 1};  // Wb
  ThermalSupervisor sup(law, base, PointingMapping::SecondaryWeight::Zero(), h.handover);
  // Cool or unknown: nothing to publish.
  EXPECT_FALSE(sup.tick({40, 40, kNaN, 40, 40, 40}, 0, 0.1));
  EXPECT_FALSE(h.handover.has_new());
  // Strut 3 at 70 C: target 2.5, rate-limited to +0.05 per 0.1 s tick; the first step is >= 1 %.
  ASSERT_TRUE(sup.tick({40, 40, 70, 40, 40, 40}, 0, 0.1));
  ASSERT_TRUE(h.handover.has_new());
  bool seen = false;
  h.handover.take_with([&](const PreparedWeights& p) {
    seen = true;
    EXPECT_NEAR(p.weights[2], 2.0 * 1.05, 1e-12);
    EXPECT_EQ(p.weights[0], 2.0);
    EXPECT_EQ(p.weights[1], 1.0);
    EXPECT_EQ(p.generation, 1u);
    EXPECT_NEAR(p.mapping.joint_weight()(2, 2), 2.1, 1e-12);
    EXPECT_TRUE(p.mapping.major_task_exact());
  });
  EXPECT_TRUE(seen);
  // Not taken yet -> the next due publication waits (counted) instead of overwriting.
  ASSERT_TRUE(sup.tick({40, 40, 70, 40, 40, 40}, 0, 0.1));
  EXPECT_FALSE(sup.tick({40, 40, 70, 40, 40, 40}, 0, 0.1));
  EXPECT_EQ(sup.stats().not_taken_waits, 1);
  EXPECT_EQ(sup.stats().publications, 2);
  EXPECT_DOUBLE_EQ(sup.stats().temperature_peak_c[2], 70.0);
  EXPECT_TRUE(
      std::isnan(ThermalSupervisor(law, base, PointingMapping::SecondaryWeight::Zero(), h.handover)
                     .stats()
                     .temperature_peak_c[0]));
}

TEST(ThermalSupervisor, PreparesForTheLockedMaskAndRepublishesWhenItChanges) {
  Harness h;
  ThermalSupervisor sup(ThermalWeightLaw{}, {1, 1, 1, 1, 1, 1},
                        PointingMapping::SecondaryWeight::Zero(), h.handover);
  // No thermal reason, but the cycle locked strut 3: a configuration for that mask.
  ASSERT_TRUE(sup.tick({30, 30, 30, 30, 30, 30}, 0x4, 0.1));
  h.handover.take_with([&](const PreparedWeights& p) {
    EXPECT_EQ(p.locked, 0x4);
    EXPECT_EQ(p.mapping.locked_joints(), 0x4u);
  });
  EXPECT_EQ(sup.stats().mask_republications, 1);
  EXPECT_FALSE(sup.tick({30, 30, 30, 30, 30, 30}, 0x4, 0.1));  // nothing new
}

// ---------------------------------------------------------------- the real-time side

TEST(RtThermal, ASwapIsTakenAtTheCycleBoundaryAndIsBumplessWithTheMajorTaskExact) {
  constexpr int kN = 200;
  Harness h(kN);
  // Sample == command: zero error, so the compensators hold their engaged output u (the
  // measured pointing) and the strut words are G u, constant; the swap alone moves them.
  h.command(300e-6, -200e-6);
  for (int i = 0; i < 10; ++i) h.step(300e-6, -200e-6);
  ASSERT_EQ(h.out.mode, CycleMode::closed);
  const DacCommand before = h.out.frame.dac;
  const std::array<double, 6> w{1, 1, 4, 1, 1, 1};
  // The words the new gains give at once (a reference controller switched by set_weights).
  PointingMapping ref = h.controller.mapping();
  ASSERT_EQ(ref.set_weights(diag(w), PointingMapping::SecondaryWeight::Zero()), Status::ok);
  const auto u = h.controller.last().mdof_command;
  const ControlOutput::Vector6 target = ref.major_gain() * u;
  int jump = 0;
  for (int i = 0; i < 6; ++i) {
    const int c = static_cast<int>(std::nearbyint(target(i) * h.controller.counts_per_metre()));
    jump = std::max(jump, std::abs(c - before[static_cast<std::size_t>(i)]));
  }
  ASSERT_GT(jump, 50) << "the test needs a swap that would jump";
  ASSERT_TRUE(publish(h.handover, w, 0, 1));
  DacCommand prev = before;
  int max_step = 0;
  const auto Jm = h.controller.mapping().major_jacobian();
  primap_test::AllocationCounter guard;  // the swap cycle and the blend allocate nothing
  for (int k = 1; k <= kN + 5; ++k) {
    h.step(300e-6, -200e-6);
    if (k == 1) {
      EXPECT_EQ(h.cycle->counters().weight_swaps, 1);  // taken at the first cycle boundary
      EXPECT_EQ(h.cycle->weights(), w);
      EXPECT_EQ(h.out.telemetry.weight_swaps, 1);
      EXPECT_EQ(h.out.telemetry.weights[2], 4.0);
    }
    ASSERT_EQ(h.out.mode, CycleMode::closed);
    const ControlOutput& o = h.controller.last();
    // MDOF exact in every cycle of the blend (eq. 5).
    EXPECT_LT((Jm * o.strut_request - o.mdof_command).norm(), 1e-9 * o.mdof_command.norm()) << k;
    for (std::size_t i = 0; i < 6; ++i)
      max_step = std::max(max_step, std::abs(h.out.frame.dac[i] - prev[i]));
    prev = h.out.frame.dac;
  }
  EXPECT_EQ(guard.count(), 0);
  // Bumpless: each word moves by about jump / N per cycle (plus rounding), never by the jump.
  EXPECT_LE(max_step, jump / kN + 2) << "jump " << jump;
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(h.out.frame.dac[static_cast<std::size_t>(i)],
                target(i) * h.controller.counts_per_metre(), 1.0)
        << i;
  }
  EXPECT_FALSE(h.controller.weight_transition_active());
}

TEST(RtThermal, AConfigurationForOtherLockedStrutsIsRefusedAndTheSupervisorRedoesIt) {
  Harness h;
  h.command(100e-6, 0.0);
  for (int i = 0; i < 10; ++i) h.step(100e-6, 0.0);
  ThermalSupervisor sup(ThermalWeightLaw{}, {1, 1, 1, 1, 1, 1},
                        PointingMapping::SecondaryWeight::Zero(), h.handover);
  ASSERT_TRUE(sup.tick({30, 30, 75, 30, 30, 30}, 0, 0.1));  // prepared for no locked strut ...
  ASSERT_EQ(h.controller.lock_struts(0x1), Status::ok);     // ... strut 1 locked in between
  h.step(100e-6, 0.0);
  EXPECT_EQ(h.cycle->counters().weight_refusals, 1);
  EXPECT_EQ(h.cycle->counters().weight_swaps, 0);
  EXPECT_EQ(h.cycle->weights()[2], 1.0);                      // nothing changed
  ASSERT_TRUE(sup.tick({30, 30, 75, 30, 30, 30}, 0x1, 0.1));  // the supervisor sees the mask
  h.step(100e-6, 0.0);
  EXPECT_EQ(h.cycle->counters().weight_swaps, 1);
  EXPECT_EQ(h.controller.mapping().locked_joints(), 0x1u);
  EXPECT_GT(h.cycle->weights()[2], 1.0);
  EXPECT_EQ(h.out.frame.dac[0], 0);  // the locked strut stays undriven through the blend
}

// Stress: a writer thread publishes as fast as the reader takes, alternating two weightings;
// every configuration the cycle takes must be one whole publication: the controller's mapping
// (weights and gains) equals one of the two prepared ones exactly, and the weights the cycle
// reports are that publication's.
TEST(RtThermal, StressTheCycleNeverSeesHalfAConfiguration) {
  Harness h(1);  // 1-cycle transitions: after each step the new gains alone are in force
  h.command(100e-6, 50e-6);
  for (int i = 0; i < 10; ++i) h.step(100e-6, 50e-6);
  const std::array<std::array<double, 6>, 2> w{{{1, 1, 3, 1, 1, 1}, {2, 1.5, 1, 1, 3.5, 1}}};
  std::array<PointingMapping, 2> ref{h.controller.mapping(), h.controller.mapping()};
  for (int i = 0; i < 2; ++i)
    ASSERT_EQ(ref[i].set_weights(diag(w[i]), PointingMapping::SecondaryWeight::Zero()), Status::ok);
  std::atomic<bool> stop{false};
  std::atomic<std::int64_t> published{0};
  std::thread writer([&] {
    std::uint64_t gen = 0;
    while (!stop.load(std::memory_order_relaxed)) {
      const std::size_t k = static_cast<std::size_t>(gen % 2);
      if (publish(h.handover, w[k], 0, gen + 1)) {
        ++gen;
        published.store(static_cast<std::int64_t>(gen), std::memory_order_relaxed);
      } else {
        std::this_thread::yield();
      }
    }
  });
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(700);
  std::int64_t cycles = 0, mismatches = 0;
  std::int64_t last_swaps = 0;
  while (std::chrono::steady_clock::now() < until || h.cycle->counters().weight_swaps < 200) {
    h.step(100e-6, 50e-6);
    ++cycles;
    const std::int64_t swaps = h.cycle->counters().weight_swaps;
    if (swaps == last_swaps) continue;
    last_swaps = swaps;
    const std::uint64_t gen = h.cycle->counters().weight_generation;
    const std::size_t k = static_cast<std::size_t>((gen - 1) % 2);
    const PointingMapping& m = h.controller.mapping();
    const bool same = m.joint_weight() == ref[k].joint_weight() &&
                      m.major_gain() == ref[k].major_gain() &&
                      m.joint_gain() == ref[k].joint_gain() && h.cycle->weights() == w[k];
    if (!same) ++mismatches;
    if (std::chrono::steady_clock::now() > until + std::chrono::seconds(5))
      break;  // a stuck writer
  }
  stop.store(true);
  writer.join();
  EXPECT_EQ(mismatches, 0);
  EXPECT_GE(h.cycle->counters().weight_swaps, 200) << cycles << " cycles";
  EXPECT_EQ(h.cycle->counters().weight_refusals, 0);
  EXPECT_EQ(h.out.mode, CycleMode::closed);
  std::printf("stress: %lld cycles, %lld swaps, %lld publications\n",
              static_cast<long long>(cycles),
              static_cast<long long>(h.cycle->counters().weight_swaps),
              static_cast<long long>(published.load()));
}

TEST(RtThermal, WithoutAHandoverTheWeightsAreTheConfiguredOnes) {
  PointingLoop loop = design();
  ControllerParameters p = loop.controller;
  p.joint_weight = diag({2, 1, 2, 1, 2, 1});
  PointingController ctl(p, loop.g_alpha, loop.g_beta);
  LoopStats st;
  RtCycle c(CycleConfig{}, ctl, CommandGenerator{}, st);
  EXPECT_EQ(c.weights(), (std::array<double, 6>{2, 1, 2, 1, 2, 1}));
  CycleConfig bad;
  bad.weight_transition_cycles = 0;
  EXPECT_THROW(RtCycle(bad, ctl, CommandGenerator{}, st), primap::invalid_argument);
}

}  // namespace
