// Google Benchmark: per-cycle cost of the mappings (map) and of a reconfiguration (set_weights),
// for the paper's 6/2/4 hexapod case in double and float, plus an 8-joint case.
// Run: build/release/benchmarks/bench_mapping [--benchmark_repetitions=5]

#include <benchmark/benchmark.h>

#include <primap/experiment_weights.hpp>
#include <primap/hexapod.hpp>
#include <primap/primap.hpp>

namespace {

template <typename Scalar>
void BM_VelocityMap624(benchmark::State& state) {
  const primap::CubicHexapod hex;
  using VM = primap::VelocityMapping<6, 2, 4, Scalar>;
  const VM vm(hex.jacobian().cast<Scalar>(), primap::experiment_weight(primap::ExperimentWeighting::Wb).cast<Scalar>(),
              VM::SecondaryWeight::Zero());
  typename VM::MajorVector vmd(Scalar(1e-4), Scalar(-2e-4));
  const typename VM::SecondaryVector vsd = VM::SecondaryVector::Zero();
  const typename VM::JointVector qd = VM::JointVector::Zero();
  for (auto _ : state) {
    benchmark::DoNotOptimize(vmd);
    auto q = vm.map(vmd, vsd, qd);
    benchmark::DoNotOptimize(q);
  }
}
BENCHMARK(BM_VelocityMap624<double>);
BENCHMARK(BM_VelocityMap624<float>);

template <typename Scalar>
void BM_VelocitySetWeights624(benchmark::State& state) {
  const primap::CubicHexapod hex;
  using VM = primap::VelocityMapping<6, 2, 4, Scalar>;
  const auto W2 = VM::SecondaryWeight::Zero().eval();
  VM vm(hex.jacobian().cast<Scalar>(), VM::JointWeight::Identity(), W2);
  const typename VM::JointWeight wb = primap::experiment_weight(primap::ExperimentWeighting::Wb).cast<Scalar>();
  const typename VM::JointWeight wc = primap::experiment_weight(primap::ExperimentWeighting::Wc).cast<Scalar>();
  bool flip = false;
  for (auto _ : state) {
    benchmark::DoNotOptimize(vm.set_weights(flip ? wb : wc, W2));
    flip = !flip;
  }
}
BENCHMARK(BM_VelocitySetWeights624<double>);
BENCHMARK(BM_VelocitySetWeights624<float>);

void BM_ForceMap624(benchmark::State& state) {
  const primap::CubicHexapod hex;
  using FM = primap::ForceMapping<6, 2, 4>;
  const FM fm(hex.jacobian(), FM::JointWeight::Identity(), FM::SecondaryWeight::Identity());
  Eigen::Vector2d fmd(1.0, 2.0);
  for (auto _ : state) {
    benchmark::DoNotOptimize(fmd);
    auto tau = fm.map(fmd, Eigen::Vector4d::Zero(), FM::JointVector::Zero());
    benchmark::DoNotOptimize(tau);
  }
}
BENCHMARK(BM_ForceMap624);

void BM_VelocityMap826(benchmark::State& state) {
  using VM = primap::VelocityMapping<8, 2, 6>;
  Eigen::Matrix<double, 8, 8> J = Eigen::Matrix<double, 8, 8>::Identity();
  J(0, 3) = 0.5;
  J(1, 7) = -0.25;
  const VM vm(J, VM::JointWeight::Identity(), VM::SecondaryWeight::Identity());
  Eigen::Vector2d vmd(1.0, 2.0);
  for (auto _ : state) {
    benchmark::DoNotOptimize(vmd);
    auto q = vm.map(vmd, VM::SecondaryVector::Zero(), VM::JointVector::Zero());
    benchmark::DoNotOptimize(q);
  }
}
BENCHMARK(BM_VelocityMap826);

}  // namespace

BENCHMARK_MAIN();
