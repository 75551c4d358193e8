// Google Benchmark: one cycle of primap-arm-example (docs/arm-example.md) on the Panda, at a
// configuration of its path where joint 7 sits on its upper limit (the box is active, the
// TaskStack's active-set pass runs): the Jacobian (tools/programs/arm/panda_kinematics.hpp),
// set_jacobian and the boxed TaskStack<7, 3, 3> map; beside it the unbounded map, and, when built
// with KDL (PRIMAP_HAVE_KDL), KDL's ChainIkSolverVel_pinv_nso and ChainIkSolverVel_wdls on the same
// state (their CartToJnt computes its own Jacobian). A cost comparison: KDL solves a different
// (unbounded) problem.
//
// Run:  build/release/benchmarks/bench_arm_example [--benchmark_repetitions=5]

#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <algorithm>
#include <primap/mapping/task_stack.hpp>

#include "arm/panda_kinematics.hpp"

#ifdef PRIMAP_HAVE_KDL
#include <kdl/chainiksolvervel_pinv_nso.hpp>
#include <kdl/chainiksolvervel_wdls.hpp>
#include <kdl/jntarray.hpp>

#include "arm/panda_kdl.hpp"
#endif

namespace {

using primap::arm::Jacobian6x7;
using primap::arm::PandaKinematics;
using primap::arm::PandaParameters;
using primap::arm::Vector7;
using Vector6 = Eigen::Matrix<double, 6, 1>;
using Stack = primap::TaskStack<7, 3, 3>;

/// A state of the example's path with joint 7 on its upper limit and the task asking it to go
/// further (the tool still turning that way): q from the ready pose with q7 at the limit, the
/// task velocity a flange translation plus a turn about the tool axis.
struct State {
  Vector7 q = (Vector7() << 0.3, -0.9, -0.2, -2.4, 0.2, 1.5, 2.8973).finished();
  Vector7 q_rest = (Vector7() << 0.0, -0.78539816339744831, 0.0, -2.3561944901923448, 0.0,
                    1.5707963267948966, 0.78539816339744831)
                       .finished();
  Vector6 v = (Vector6() << 0.0, 0.08, 0.0, 0.0, 0.0, -2.0).finished();  // tool z points down
  double dt = 1e-3;
};

void box(const State& s, Vector7& lo, Vector7& hi) {
  const PandaParameters P;
  for (int j = 0; j < 7; ++j) {
    const auto jj = static_cast<std::size_t>(j);
    lo(j) = std::max(-P.qdot_max[jj], (P.q_min[jj] - s.q(j)) / s.dt);
    hi(j) = std::min(P.qdot_max[jj], (P.q_max[jj] - s.q(j)) / s.dt);
  }
}

void BM_TaskStackBoxedCycle(benchmark::State& st) {
  const State s;
  const PandaKinematics kin;
  Stack ts(kin.jacobian(s.q), Eigen::Matrix<double, 7, 7>::Identity());
  Vector7 lo, hi, qdot;
  box(s, lo, hi);
  Stack::Report rep;
  const Vector7 qd = s.q_rest - s.q;
  for (auto _ : st) {
    const Jacobian6x7 J = kin.jacobian(s.q);
    ts.set_jacobian(J);
    const primap::Status r = ts.map(s.v, qd, lo, hi, qdot, rep);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(qdot.data());
  }
  st.counters["iterations"] = rep.iterations;
  st.counters["q7_upper_active"] = (rep.at_upper >> 6) & 1u;
}
BENCHMARK(BM_TaskStackBoxedCycle);

void BM_TaskStackUnboundedCycle(benchmark::State& st) {
  const State s;
  const PandaKinematics kin;
  Stack ts(kin.jacobian(s.q), Eigen::Matrix<double, 7, 7>::Identity());
  Vector7 qdot;
  Stack::Report rep;
  const Vector7 qd = s.q_rest - s.q;
  for (auto _ : st) {
    const Jacobian6x7 J = kin.jacobian(s.q);
    ts.set_jacobian(J);
    const primap::Status r = ts.map(s.v, qd, qdot, rep);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(qdot.data());
  }
}
BENCHMARK(BM_TaskStackUnboundedCycle);

void BM_PandaJacobian(benchmark::State& st) {
  const State s;
  const PandaKinematics kin;
  for (auto _ : st) {
    Jacobian6x7 J = kin.jacobian(s.q);
    benchmark::DoNotOptimize(J.data());
  }
}
BENCHMARK(BM_PandaJacobian);

#ifdef PRIMAP_HAVE_KDL
KDL::Twist twist(const Vector6& v) {
  return KDL::Twist(KDL::Vector(v(0), v(1), v(2)), KDL::Vector(v(3), v(4), v(5)));
}

void BM_KdlPinvNso(benchmark::State& st) {
  const State s;
  const KDL::Chain chain = primap::arm::kdl_panda();
  KDL::JntArray opt(7), w(7), q(7), qdot(7);
  for (int j = 0; j < 7; ++j) {
    opt(j) = s.q_rest(j);
    w(j) = 1.0;
    q(j) = s.q(j);
  }
  KDL::ChainIkSolverVel_pinv_nso solver(chain, opt, w, 1e-5, 150, 1.0);
  const KDL::Twist v = twist(s.v);
  for (auto _ : st) {
    const int r = solver.CartToJnt(q, v, qdot);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(qdot.data.data());
  }
}
BENCHMARK(BM_KdlPinvNso);

void BM_KdlWdls(benchmark::State& st) {
  const State s;
  const KDL::Chain chain = primap::arm::kdl_panda();
  KDL::JntArray q(7), qdot(7);
  for (int j = 0; j < 7; ++j) q(j) = s.q(j);
  KDL::ChainIkSolverVel_wdls solver(chain, 1e-5, 150);
  solver.setLambda(0.01);
  const KDL::Twist v = twist(s.v);
  for (auto _ : st) {
    const int r = solver.CartToJnt(q, v, qdot);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(qdot.data.data());
  }
}
BENCHMARK(BM_KdlWdls);
#endif

}  // namespace

BENCHMARK_MAIN();
