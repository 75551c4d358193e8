// Randomized comparison of VelocityMapping / ForceMapping against independent direct solves
// (tests/support/mapping_reference.hpp) over many sizes and every weight case.
// Built twice: PRIMAP_TEST_SCALAR=double (tight tolerances) and =float.
// Seed and count: --seed=S --count=C (or PRIMAP_TEST_SEED / PRIMAP_TEST_COUNT).

#include <gtest/gtest.h>

#include <primap/primap.hpp>
#include <tuple>
#include <type_traits>

#include "mapping_reference.hpp"

#ifndef PRIMAP_TEST_SCALAR
#define PRIMAP_TEST_SCALAR double
#endif

namespace {

using Scalar = PRIMAP_TEST_SCALAR;
using namespace primap_test;
constexpr bool kDouble = std::is_same_v<Scalar, double>;
// Agreement with the reference, relative: 1e-9 in double (the bound); float carries
// ~1e-7 round-off amplified by the conditioning of the random instances (kept <= ~40).
constexpr double kTol = kDouble ? 1e-9 : 2e-3;
// Jm q = vmd, relative to ||Jm|| ||q|| + ||vmd||.
constexpr double kConstraintTol = kDouble ? 1e-12 : 1e-5;

enum class WeightCase { both, first_only, second_only };

template <int N, int M1, int M2>
struct Size {
  static constexpr int n = N, m1 = M1, m2 = M2;
};
// N from 3 to 8, M1 from 1 to N-1, M2 from 1 to N-M1: the corners (smallest N, M1 = N-1,
// M2 < N-M1 so Theorem 2.5's minimiser is not unique, M2 = N-M1) and the paper's 6/2/4. The
// kernels behind every size are the same (detail/dense.hpp, one instantiation per scalar), so a
// few sizes exercise them; float runs two of them.
using Sizes = std::conditional_t<kDouble,
                                 std::tuple<Size<3, 1, 1>, Size<3, 2, 1>, Size<4, 1, 3>,
                                            Size<6, 2, 4>, Size<7, 3, 2>, Size<8, 7, 1>>,
                                 std::tuple<Size<6, 2, 4>, Size<8, 5, 3>>>;
constexpr int kNumSizes = std::tuple_size_v<Sizes>;

struct Tally {
  int instances = 0;
  double worst_err = 0, worst_constraint = 0;
};

template <class Sz>
void run_velocity(std::mt19937_64& rng, WeightCase wc, int count, Tally& t) {
  constexpr int N = Sz::n, M1 = Sz::m1, M2 = Sz::m2, M = M1 + M2;
  using VM = primap::VelocityMapping<N, M1, M2, Scalar>;
  for (int i = 0; i < count; ++i) {
    const MatX J = random_conditioned(rng, M, N, 0.5, 2.0);
    MatX W1 = random_weight(rng, N, i % 2 == 0), W2 = random_weight(rng, M2, i % 3 == 0);
    if (wc == WeightCase::first_only) W2.setZero();
    if (wc == WeightCase::second_only) W1.setZero();
    const VecX vmd = random_vector(rng, M1), vsd = random_vector(rng, M2),
               qd = random_vector(rng, N);
    const MatX Jm = J.topRows(M1), Js = J.bottomRows(M2);

    VM vm(J.cast<Scalar>(), W1.cast<Scalar>(), W2.cast<Scalar>());
    const primap::SolutionCase expected = wc == WeightCase::both ? primap::SolutionCase::theorem_2_3
                                          : wc == WeightCase::first_only
                                              ? primap::SolutionCase::theorem_2_4
                                              : primap::SolutionCase::theorem_2_5;
    ASSERT_EQ(vm.solution_case(), expected);
    const VecX q =
        vm.map(vmd.cast<Scalar>(), vsd.cast<Scalar>(), qd.cast<Scalar>()).template cast<double>();
    const VecX ref = wc == WeightCase::second_only
                         ? reference_velocity_min_norm(Jm, Js, W1, W2, vmd, vsd, qd)
                         : reference_velocity_kkt(Jm, Js, W1, W2, vmd, vsd, qd);
    const double err = rel_err(q, ref);
    const double cons = (Jm * q - vmd).norm() / (Jm.norm() * q.norm() + vmd.norm());
    t.worst_err = std::max(t.worst_err, err);
    t.worst_constraint = std::max(t.worst_constraint, cons);
    ++t.instances;
    ASSERT_LE(err, kTol) << "N=" << N << " M1=" << M1 << " M2=" << M2 << " instance " << i
                         << "\nq   = " << q.transpose() << "\nref = " << ref.transpose();
    ASSERT_LE(cons, kConstraintTol) << "Jm q != vmd for N=" << N << " M1=" << M1 << " M2=" << M2;
  }
}

template <class Sz>
void run_force(std::mt19937_64& rng, WeightCase wc, int count, Tally& t) {
  constexpr int N = Sz::n, M1 = Sz::m1, M2 = Sz::m2, M = M1 + M2;
  using FM = primap::ForceMapping<N, M1, M2, Scalar>;
  for (int i = 0; i < count; ++i) {
    const MatX J = random_conditioned(rng, M, N, 0.5, 2.0);
    MatX W3 = random_weight(rng, N, i % 2 == 0), W4 = random_weight(rng, M2, i % 3 == 0);
    if (wc == WeightCase::first_only) W4.setZero();
    if (wc == WeightCase::second_only) W3.setZero();
    const VecX fmd = random_vector(rng, M1), fsd = random_vector(rng, M2),
               taud = random_vector(rng, N);
    const MatX Jm = J.topRows(M1), Js = J.bottomRows(M2);
    FM fm(J.cast<Scalar>(), W3.cast<Scalar>(), W4.cast<Scalar>());
    const VecX tau =
        fm.map(fmd.cast<Scalar>(), fsd.cast<Scalar>(), taud.cast<Scalar>()).template cast<double>();
    // For Theorem 2.9 (W3 = 0) the objective is ||W4 (fs - fsd)||^2 alone: fs = fsd.
    const VecX ref = wc == WeightCase::second_only
                         ? VecX(Jm.transpose() * fmd + Js.transpose() * fsd)
                         : reference_force(Jm, Js, W3, W4, fmd, fsd, taud);
    const double err = rel_err(tau, ref);
    // tau - Jm^T fmd must lie in range(Js^T): eq. (12) holds for the fs the mapping reports.
    const VecX fs = fm.secondary_force(fmd.cast<Scalar>(), fsd.cast<Scalar>(), taud.cast<Scalar>())
                        .template cast<double>();
    const double cons = (tau - Jm.transpose() * fmd - Js.transpose() * fs).norm() /
                        (J.norm() * (fmd.norm() + fs.norm()) + tau.norm());
    t.worst_err = std::max(t.worst_err, err);
    t.worst_constraint = std::max(t.worst_constraint, cons);
    ++t.instances;
    ASSERT_LE(err, kTol) << "N=" << N << " M1=" << M1 << " M2=" << M2 << " instance " << i;
    ASSERT_LE(cons, kConstraintTol);
  }
}

template <bool Force>
void sweep(WeightCase wc, const char* label) {
  std::mt19937_64 rng(sweep_config().seed + static_cast<std::uint64_t>(wc) * 1000 +
                      (Force ? 7 : 0));
  const int per_size = (sweep_config().count + kNumSizes - 1) / kNumSizes;
  Tally t;
  std::apply(
      [&](auto... sz) {
        (([&] {
           if constexpr (Force)
             run_force<decltype(sz)>(rng, wc, per_size, t);
           else
             run_velocity<decltype(sz)>(rng, wc, per_size, t);
         }()),
         ...);
      },
      Sizes{});
  std::printf(
      "[%s %s] %d instances (seed %llu): worst relative error %.3g, worst constraint residual "
      "%.3g\n",
      kDouble ? "double" : "float", label, t.instances,
      static_cast<unsigned long long>(sweep_config().seed), t.worst_err, t.worst_constraint);
  ::testing::Test::RecordProperty("worst_relative_error", std::to_string(t.worst_err));
  EXPECT_GE(t.instances, sweep_config().count);
}

TEST(VelocityMappingRandom, Theorem23BothWeights) {
  sweep<false>(WeightCase::both, "Theorem 2.3");
}
TEST(VelocityMappingRandom, Theorem24JointWeightOnly) {
  sweep<false>(WeightCase::first_only, "Theorem 2.4");
}
TEST(VelocityMappingRandom, Theorem25SecondaryWeightOnly) {
  sweep<false>(WeightCase::second_only, "Theorem 2.5");
}
TEST(ForceMappingRandom, Theorem27BothWeights) {
  sweep<true>(WeightCase::both, "Theorem 2.7");
}
TEST(ForceMappingRandom, Theorem28TorqueWeightOnly) {
  sweep<true>(WeightCase::first_only, "Theorem 2.8");
}
TEST(ForceMappingRandom, Theorem29ForceWeightOnly) {
  sweep<true>(WeightCase::second_only, "Theorem 2.9");
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  primap_test::parse_sweep_args(argc, argv);
  return RUN_ALL_TESTS();
}
