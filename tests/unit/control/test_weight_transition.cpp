// Tests of PointingController::begin_weight_transition (control/controller.hpp, "Bumpless weight
// transitions") and of the hand-over the daemon builds on it (rt/double_buffer.hpp): the MDOF
// stay exact in every cycle of a blend, the strut commands move by a bounded step per cycle
// (against the jump of set_weights), a transition interrupted by the next one stays bumpless,
// rejected configurations change nothing, and neither the transition nor a PointingMapping
// handed over through a DoubleBuffer by a second thread allocates.

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <thread>

#include "alloc_guard.hpp"  // exactly one TU of this executable
#include "primap/control/controller.hpp"
#include "primap/control/experiment_weights.hpp"
#include "primap/control/thermal_weights.hpp"
#include "primap/rt/double_buffer.hpp"

namespace {

using primap::ControllerParameters;
using primap::ControlOutput;
using primap::PointingAngles;
using primap::PointingCompensator;
using primap::PointingController;
using primap::PointingMapping;
using primap::Status;
using Vector2 = Eigen::Vector2d;
using Vector6 = Eigen::Matrix<double, 6, 1>;
using Matrix6 = Eigen::Matrix<double, 6, 6>;
using Matrix4 = Eigen::Matrix<double, 4, 4>;

PointingCompensator dynamic() {
  primap::ContinuousDesign d;
  d.sections = {primap::integrator_with_zero_section(5.0), primap::lead_lag_section(30.0, 40.0)};
  d.gain = 3.0;
  return PointingCompensator::from_continuous(d, primap::Discretization{2000.0, 30.0});
}

Matrix6 diag6(double a, double b, double c, double d, double e, double f) {
  Vector6 v;
  v << a, b, c, d, e, f;
  return v.asDiagonal();
}

PointingMapping mapping_with(const ControllerParameters& p, const Matrix6& W1) {
  return PointingMapping(p.jacobian, W1, p.secondary_weight);
}

double mdof_error(const ControllerParameters& p, const ControlOutput& o) {
  return (p.jacobian.topRows<2>() * o.strut_request - o.mdof_command).cwiseAbs().maxCoeff();
}

// A controller engaged at a fixed pointing with zero error: its compensator outputs stay at the
// measured angles, so the mapping's input u is constant and every change of the strut commands
// comes from the gains.
struct HeldPointing {
  ControllerParameters p;
  PointingController c;
  PointingAngles at{400e-6, -250e-6};
  explicit HeldPointing(const ControllerParameters& params = ControllerParameters{})
      : p(params), c(params, dynamic(), dynamic()) {
    EXPECT_EQ(c.engage(at, at), Status::ok);
  }
  const ControlOutput& step() { return c.step(at, at); }
};

TEST(WeightTransition, MdofExactEveryCycleAndTheStepIsBounded) {
  HeldPointing h;
  Vector6 dld;
  dld << 3e-6, -2e-6, 1e-6, 0.0, 4e-6, -1e-6;  // the joint target enters through Gq
  ASSERT_EQ(h.c.set_joint_target(dld), Status::ok);
  const Vector6 before = h.step().strut_request;
  const PointingMapping wb =
      mapping_with(h.p, primap::experiment_weight(primap::ExperimentWeighting::Wb));
  const Vector2 u = h.c.last().mdof_command;
  const Vector6 target = wb.map(u, Eigen::Vector4d::Zero(), dld);
  const int n = 200;
  ASSERT_EQ(h.c.begin_weight_transition(wb, n), Status::ok);
  EXPECT_TRUE(h.c.weight_transition_active());
  EXPECT_EQ(h.c.weight_transition_remaining(), n);
  const double per_cycle = (target - before).cwiseAbs().maxCoeff() / n;
  ASSERT_GT(per_cycle, 1e-8);  // Wa -> Wb moves the struts by micrometres
  Vector6 prev = before;
  for (int k = 1; k <= n + 10; ++k) {
    const ControlOutput& o = h.step();
    ASSERT_EQ(o.status, Status::ok);
    EXPECT_LT(mdof_error(h.p, o), 1e-17) << "cycle " << k;  // Jm dl = dxm (rad, ~1e-4)
    EXPECT_LE((o.strut_request - prev).cwiseAbs().maxCoeff(), per_cycle * (1 + 1e-9) + 1e-18)
        << "cycle " << k;
    EXPECT_DOUBLE_EQ(o.weight_blend, k <= n ? static_cast<double>(k) / n : 1.0);
    prev = o.strut_request;
  }
  EXPECT_FALSE(h.c.weight_transition_active());
  EXPECT_LT((prev - target).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_TRUE(h.c.mapping().joint_weight().isApprox(
      primap::experiment_weight(primap::ExperimentWeighting::Wb)));
  EXPECT_EQ(h.c.weight_transitions(), 1u);
}

TEST(WeightTransition, SetWeightsJumpsWhereTheTransitionGlides) {
  HeldPointing a, b;
  const Vector6 before = a.step().strut_request;
  b.step();
  const Matrix6 wc = primap::experiment_weight(primap::ExperimentWeighting::Wc);
  ASSERT_EQ(a.c.set_weights(wc, Matrix4::Zero()), Status::ok);
  const double jump = (a.step().strut_request - before).cwiseAbs().maxCoeff();
  ASSERT_EQ(b.c.begin_weight_transition(mapping_with(b.p, wc), 100), Status::ok);
  const double glide = (b.step().strut_request - before).cwiseAbs().maxCoeff();
  EXPECT_GT(jump, 1e-6);  // micrometres in one cycle
  EXPECT_NEAR(glide, jump / 100, 1e-3 * jump / 100);
  for (int k = 0; k < 99; ++k) b.step();
  EXPECT_LT((a.step().strut_request - b.step().strut_request).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(WeightTransition, ANewConfigurationMidwayContinuesFromTheBlend) {
  HeldPointing h;
  Vector6 prev = h.step().strut_request;
  const Matrix6 w[3] = {diag6(1, 4, 1, 1, 1, 1), diag6(1, 1, 1, 1, 4, 1),
                        diag6(2.5, 1, 1, 3, 1, 1)};
  double max_step = 0.0;
  double bound = 0.0;
  for (int t = 0; t < 3; ++t) {
    const PointingMapping m = mapping_with(h.p, w[t]);
    // Bound for this leg: from wherever we are to the new target in 50 cycles.
    const Vector6 target = m.map(h.c.last().mdof_command, Eigen::Vector4d::Zero(), Vector6::Zero());
    bound = std::max(bound, (target - prev).cwiseAbs().maxCoeff() / 50);
    ASSERT_EQ(h.c.begin_weight_transition(m, 50), Status::ok);
    for (int k = 0; k < (t < 2 ? 20 : 60); ++k) {  // the first two are interrupted after 20 cycles
      const ControlOutput& o = h.step();
      EXPECT_LT(mdof_error(h.p, o), 1e-17);
      max_step = std::max(max_step, (o.strut_request - prev).cwiseAbs().maxCoeff());
      prev = o.strut_request;
    }
  }
  EXPECT_LE(max_step, bound * (1 + 1e-9));
  EXPECT_FALSE(h.c.weight_transition_active());
  EXPECT_EQ(h.c.weight_transitions(), 3u);
  const Vector6 final_target = mapping_with(h.p, w[2]).map(
      h.c.last().mdof_command, Eigen::Vector4d::Zero(), Vector6::Zero());
  EXPECT_LT((prev - final_target).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(WeightTransition, RejectedConfigurationsChangeNothing) {
  HeldPointing h;
  h.step();
  const Eigen::Matrix<double, 6, 2> g0 = h.c.mapping().major_gain();
  const PointingMapping wb =
      mapping_with(h.p, primap::experiment_weight(primap::ExperimentWeighting::Wb));
  EXPECT_EQ(h.c.begin_weight_transition(wb, 0), Status::out_of_range);
  EXPECT_EQ(h.c.begin_weight_transition(wb, PointingController::kMaxTransitionCycles + 1),
            Status::out_of_range);
  // Another Jacobian (another pose).
  ControllerParameters other = h.p;
  other.jacobian(0, 0) *= 1.01;
  EXPECT_EQ(h.c.begin_weight_transition(mapping_with(other, Matrix6::Identity()), 10),
            Status::out_of_range);
  // Other locked struts than the controller's: prepared before a lock_struts().
  PointingMapping locked = wb;
  ASSERT_EQ(locked.lock_joints(0b000100), Status::ok);
  EXPECT_EQ(h.c.begin_weight_transition(locked, 10), Status::out_of_range);
  EXPECT_FALSE(h.c.weight_transition_active());
  EXPECT_EQ(h.c.weight_transitions(), 0u);
  EXPECT_EQ(h.c.mapping().major_gain(), g0);
  // After the lock the controller accepts the locked configuration.
  ASSERT_EQ(h.c.lock_struts(0b000100), Status::ok);
  EXPECT_EQ(h.c.begin_weight_transition(locked, 10), Status::ok);
  for (int k = 0; k < 10; ++k) {
    const ControlOutput& o = h.step();
    EXPECT_EQ(o.strut_request(2), 0.0);
    EXPECT_LT(mdof_error(h.p, o), 1e-17);
  }
  // The bounded mapping solves its problem every cycle: no transition.
  ControllerParameters bp;
  bp.bounded_mapping = true;
  PointingController bounded(bp, dynamic(), dynamic());
  EXPECT_EQ(bounded.begin_weight_transition(wb, 10), Status::out_of_range);
}

TEST(WeightTransition, SetWeightsAndLockStrutsEndARunningTransition) {
  HeldPointing h;
  h.step();
  const PointingMapping wb =
      mapping_with(h.p, primap::experiment_weight(primap::ExperimentWeighting::Wb));
  ASSERT_EQ(h.c.begin_weight_transition(wb, 100), Status::ok);
  h.step();
  ASSERT_EQ(h.c.set_weights(Matrix6::Identity(), Matrix4::Zero()), Status::ok);
  EXPECT_FALSE(h.c.weight_transition_active());
  EXPECT_DOUBLE_EQ(h.step().weight_blend, 1.0);
  ASSERT_EQ(h.c.begin_weight_transition(wb, 100), Status::ok);
  h.step();
  ASSERT_EQ(h.c.lock_struts(0b100000), Status::ok);
  EXPECT_FALSE(h.c.weight_transition_active());
  const ControlOutput& o = h.step();
  EXPECT_EQ(o.strut_request(5), 0.0);
  EXPECT_LT(mdof_error(h.p, o), 1e-17);
}

TEST(WeightTransition, TransitionAndHandOverDoNotAllocate) {
  PRIMAP_SKIP_WITHOUT_ALLOC_GUARD();
  HeldPointing h;
  h.step();
  const PointingMapping wb =
      mapping_with(h.p, primap::experiment_weight(primap::ExperimentWeighting::Wb));
  PointingMapping spare = mapping_with(h.p, Matrix6::Identity());
  auto buffer = std::make_unique<primap::rt::DoubleBuffer<PointingMapping>>(spare);
  primap::ThermalWeightScheduler law;
  primap_test::AllocationCounter count;
  for (int round = 0; round < 20; ++round) {
    // Writer side: weights from temperatures, gains by set_weights on the slot, published.
    law.update({25.0 + 3.0 * round, 25, 25, 25, 25, 25}, 0.5);
    ASSERT_TRUE(buffer->publish_with([&](PointingMapping& m) noexcept {
      return m.set_weights(law.joint_weight(), Matrix4::Zero()) == Status::ok;
    }));
    // Reader side: taken in place, the controller copies it and blends.
    ASSERT_TRUE(buffer->take_with([&](const PointingMapping& m) noexcept {
      EXPECT_EQ(h.c.begin_weight_transition(m, 20), Status::ok);
    }));
    for (int k = 0; k < 25; ++k) h.step();
    spare = wb;  // a plain copy of a mapping
  }
  EXPECT_EQ(count.count(), 0);
  EXPECT_EQ(h.c.weight_transitions(), 20u);
}

// The daemon's arrangement in miniature: a supervisor thread prepares configurations (W1 from
// changing temperatures, set_weights in the buffer's free slot) and publishes them; the control
// thread steps the controller and, at a cycle boundary, takes whatever is waiting and starts the
// transition. Every cycle keeps the MDOF exact, every configuration taken is one the supervisor
// made whole (its gains match its weights), and nothing allocates on either side.
TEST(WeightTransition, ConfigurationsFromAnotherThreadSwapBumplesslyWithoutAllocation) {
  HeldPointing h;
  h.step();
  auto buffer = std::make_unique<primap::rt::DoubleBuffer<PointingMapping>>(h.c.mapping());
  std::atomic<bool> armed{false};
  std::atomic<bool> stop{false};
  std::atomic<int> published{0};
  std::thread supervisor([&] {
    primap::ThermalWeightScheduler law;
    while (!armed.load(std::memory_order_acquire)) std::this_thread::yield();
    for (int k = 0; !stop.load(std::memory_order_relaxed) && k < 400; ++k) {
      // Strut 1 heats and cools in a triangle, 25 C .. 95 C.
      const double phase = (k % 100) / 50.0;
      const double t1 = 25.0 + 70.0 * (phase < 1.0 ? phase : 2.0 - phase);
      law.update({t1, 30, 30, 30, 62, 30}, 0.5);
      while (!stop.load(std::memory_order_relaxed) &&
             !buffer->publish_with([&](PointingMapping& m) noexcept {
               return m.set_weights(law.joint_weight(), Matrix4::Zero()) == Status::ok;
             })) {
        std::this_thread::yield();
      }
      published.fetch_add(1, std::memory_order_relaxed);
    }
  });
  primap_test::AllocationCounter count;  // counts both threads from here on
  armed.store(true, std::memory_order_release);
  int taken = 0;
  int bad_mdof = 0;
  int inconsistent = 0;
  Vector6 prev = h.c.last().strut_request;
  double max_step = 0.0;
  for (long cycle = 0; cycle < 4000000 && taken < 400; ++cycle) {
    if (buffer->take_with([&](const PointingMapping& m) noexcept {
          // The configuration is whole: its gains are those of its weights.
          PointingMapping check = h.c.mapping();
          if (check.set_weights(m.joint_weight(), m.secondary_weight()) != Status::ok ||
              !check.major_gain().isApprox(m.major_gain(), 1e-12)) {
            ++inconsistent;
          }
          if (h.c.begin_weight_transition(m, 40) != Status::ok) ++inconsistent;
        })) {
      ++taken;
    }
    const ControlOutput& o = h.step();
    if (mdof_error(h.p, o) > 1e-17) ++bad_mdof;
    max_step = std::max(max_step, (o.strut_request - prev).cwiseAbs().maxCoeff());
    prev = o.strut_request;
    if ((cycle & 0xFF) == 0) std::this_thread::yield();
  }
  stop.store(true);
  supervisor.join();
  const long allocations = count.count();
  EXPECT_EQ(allocations, 0);
  EXPECT_GE(taken, 100);
  EXPECT_EQ(inconsistent, 0);
  EXPECT_EQ(bad_mdof, 0);
  // Weights within [1, 4] move a strut by at most ~100 um at this pointing; 40-cycle blends
  // (interrupted or not) keep each cycle's move to a few micrometres.
  EXPECT_LT(max_step, 5e-6);
  std::printf(
      "[ figures  ] %d configurations taken of %d published, largest strut step %.3g um/cycle\n",
      taken, published.load(), max_step * 1e6);
}

}  // namespace
