// Identities, special cases and error handling of VelocityMapping and ForceMapping.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <primap/primap.hpp>
#include <random>

#include "mapping_reference.hpp"
#include "test_util.hpp"

namespace {

using namespace primap_test;
using testing::HasSubstr;
using VM = primap::VelocityMapping<6, 2, 4>;
using FM = primap::ForceMapping<6, 2, 4>;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Mat4 = Eigen::Matrix<double, 4, 4>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Vec4 = Eigen::Matrix<double, 4, 1>;

Mat6 random_J(std::mt19937_64& rng) {
  return random_conditioned(rng, 6, 6, 0.5, 2.0);
}

// Theorem 2.4 with qd = 0 is the weighted minimum-norm solution W^-1 Jm^T (Jm W^-1 Jm^T)^-1 vmd,
// W = W1^T W1 (docs/theory.md): a closed form that uses neither null spaces nor pseudo-inverses.
// Returns the mapping's relative error against it for a random vmd.
double weighted_min_norm_error(const Mat6& J, const Mat6& W1, std::mt19937_64& rng) {
  VM vm(J, W1, Mat4::Zero());
  const Eigen::Vector2d vmd = random_vector(rng, 2);
  const Vec6 q = vm.map(vmd, Vec4::Zero(), Vec6::Zero());
  const Mat6 Winv = (W1.transpose() * W1).inverse();
  const Eigen::Matrix<double, 2, 6> Jm = J.topRows<2>();
  const Vec6 ref = Winv * Jm.transpose() * (Jm * Winv * Jm.transpose()).inverse() * vmd;
  return rel_err(q, ref);
}

TEST(VelocityMappingIdentity, Theorem24WithZeroQdIsWeightedMinimumNorm) {
  std::mt19937_64 rng(1);
  for (int i = 0; i < 200; ++i) {
    const Mat6 J = random_J(rng);
    const Mat6 W1 = random_weight(rng, 6, i % 2 == 0);
    ASSERT_LE(weighted_min_norm_error(J, W1, rng), 1e-10) << i;
  }
}

// A case solvable by hand: J = I (N = 3, M1 = 1, M2 = 2), W1 = W2 = I. Then q0 = vmd and the
// secondary joints minimise |q - qd|^2 + |q - vsd|^2, i.e. q = (qd + vsd) / 2.
TEST(VelocityMappingIdentity, IdentityJacobianByHand) {
  primap::VelocityMapping<3, 1, 2> vm(Eigen::Matrix3d::Identity(), Eigen::Matrix3d::Identity(),
                                      Eigen::Matrix2d::Identity());
  const Eigen::Vector3d q = vm.map(Eigen::Matrix<double, 1, 1>(0.7), Eigen::Vector2d(1.0, -2.0),
                                   Eigen::Vector3d(5.0, 3.0, 4.0));
  EXPECT_NEAR(q(0), 0.7, 1e-15);
  EXPECT_NEAR(q(1), 2.0, 1e-15);
  EXPECT_NEAR(q(2), 1.0, 1e-15);
  EXPECT_EQ(vm.solution_case(), primap::SolutionCase::theorem_2_3);
}

// Theorem 2.5 when M2 < N - M1: the minimiser is not unique; the mapping's q must be the one of
// least norm. Every other minimiser is q + d with d in null(Jm) ∩ null(Js): same objective,
// larger norm, and q is orthogonal to every such d.
TEST(VelocityMappingIdentity, Theorem25IsMinimumNormMinimiser) {
  std::mt19937_64 rng(2);
  using VM61 = primap::VelocityMapping<6, 2, 1>;
  for (int i = 0; i < 200; ++i) {
    const MatX J = random_conditioned(rng, 3, 6, 0.5, 2.0);
    const Eigen::Matrix<double, 1, 1> W2(1.7);
    VM61 vm(J, Mat6::Zero(), W2);
    ASSERT_EQ(vm.solution_case(), primap::SolutionCase::theorem_2_5);
    const Eigen::Vector2d vmd = random_vector(rng, 2);
    const Eigen::Matrix<double, 1, 1> vsd = random_vector(rng, 1);
    const Vec6 q = vm.map(vmd, vsd, Vec6::Zero());
    const MatX D = qr_null_space(J);  // null(Jm) ∩ null(Js): 3 directions
    ASSERT_EQ(D.cols(), 3);
    EXPECT_LE((D.transpose() * q).norm(), 1e-12 * q.norm())
        << "q not orthogonal to other minimisers";
    const VecX d = D * random_vector(rng, 3);
    const auto obj = [&](const VecX& x) {
      return (W2 * (J.bottomRows(1) * x - vsd)).squaredNorm();
    };
    EXPECT_NEAR(obj(q + d), obj(q), 1e-12);
    EXPECT_GT((q + d).norm(), q.norm());
    // And the objective is really minimal: the secondary row is met exactly here.
    EXPECT_LE(obj(q), 1e-24);
  }
}

// Scaling a weight by a constant changes the answer only where the theory says so:
// 2.4 (only W1): q invariant under W1 -> c W1; 2.5 (only W2): invariant under W2 -> c W2;
// 2.3: invariant when both scale together, but not when only one does (the trade-off moves).
TEST(VelocityMappingIdentity, WeightScaling) {
  std::mt19937_64 rng(3);
  const Mat6 J = random_J(rng);
  const Mat6 W1 = random_weight(rng, 6, false);
  const Mat4 W2 = random_weight(rng, 4, false);
  const Eigen::Vector2d vmd = random_vector(rng, 2);
  const Vec4 vsd = random_vector(rng, 4);
  const Vec6 qd = random_vector(rng, 6);
  const auto q = [&](const Mat6& a, const Mat4& b) { return VM(J, a, b).map(vmd, vsd, qd); };
  EXPECT_LE(rel_err(q(3.0 * W1, Mat4::Zero()), q(W1, Mat4::Zero())), 1e-12);
  EXPECT_LE(rel_err(q(Mat6::Zero(), 0.01 * W2), q(Mat6::Zero(), W2)), 1e-12);
  EXPECT_LE(rel_err(q(5.0 * W1, 5.0 * W2), q(W1, W2)), 1e-12);
  EXPECT_GT(rel_err(q(W1, 5.0 * W2), q(W1, W2)), 1e-3);
}

TEST(ForceMappingIdentity, WeightScaling) {
  std::mt19937_64 rng(4);
  const Mat6 J = random_J(rng);
  const Mat6 W3 = random_weight(rng, 6, false);
  const Mat4 W4 = random_weight(rng, 4, false);
  const Eigen::Vector2d fmd = random_vector(rng, 2);
  const Vec4 fsd = random_vector(rng, 4);
  const Vec6 taud = random_vector(rng, 6);
  const auto t = [&](const Mat6& a, const Mat4& b) { return FM(J, a, b).map(fmd, fsd, taud); };
  EXPECT_LE(rel_err(t(7.0 * W3, Mat4::Zero()), t(W3, Mat4::Zero())), 1e-12);
  EXPECT_LE(rel_err(t(Mat6::Zero(), 0.2 * W4), t(Mat6::Zero(), W4)), 1e-12);
  EXPECT_LE(rel_err(t(2.0 * W3, 2.0 * W4), t(W3, W4)), 1e-12);
  EXPECT_GT(rel_err(t(W3, 4.0 * W4), t(W3, W4)), 1e-3);
}

// Virtual work (eqs. 1-4): joint power equals task power, tau^T q = f^T v, whenever tau = J^T f
// and v = J q. The force mapping always returns tau = Jm^T fmd + Js^T fs (eq. 12) and the
// velocity mapping always returns q with Jm q = vmd, so for the pair
//     tau^T q = fmd^T vmd + fs^T (Js q)
// must hold for any weights and inputs. This ties the two mappings' task partitions together
// (a sign or row-order slip in either side breaks it).
TEST(MappingConsistency, VirtualWork) {
  std::mt19937_64 rng(5);
  for (int i = 0; i < 200; ++i) {
    const Mat6 J = random_J(rng);
    VM vm(J, random_weight(rng, 6, true), i % 2 ? Mat4(random_weight(rng, 4, true)) : Mat4::Zero());
    FM fm(J, random_weight(rng, 6, false),
          i % 3 ? Mat4(random_weight(rng, 4, false)) : Mat4::Zero());
    const Eigen::Vector2d vmd = random_vector(rng, 2), fmd = random_vector(rng, 2);
    const Vec4 vsd = random_vector(rng, 4), fsd = random_vector(rng, 4);
    const Vec6 qd = random_vector(rng, 6), taud = random_vector(rng, 6);
    const Vec6 q = vm.map(vmd, vsd, qd);
    const Vec6 tau = fm.map(fmd, fsd, taud);
    const Vec4 fs = fm.secondary_force(fmd, fsd, taud);
    const double joint_power = tau.dot(q);
    const double task_power = fmd.dot(vmd) + fs.dot(J.bottomRows<4>() * q);
    ASSERT_NEAR(joint_power, task_power, 1e-11 * (std::abs(joint_power) + tau.norm() * q.norm()));
  }
}

// Near-singular major task (still accepted): the constraint keeps holding to a relative
// accuracy governed by cond(Jm).
TEST(VelocityMappingIdentity, NearSingularMajorTask) {
  std::mt19937_64 rng(6);
  Mat6 J = random_J(rng);
  J.row(1) = J.row(0) + 1e-7 * J.row(1);  // cond(Jm) ~ 1e7
  VM vm(J, Mat6::Identity(), Mat4::Zero());
  EXPECT_EQ(vm.major_rank(), 2);
  const Eigen::Vector2d vmd(1e-3, -2e-3);
  const Vec6 q = vm.map(vmd, Vec4::Zero(), Vec6::Zero());
  EXPECT_LE((J.topRows<2>() * q - vmd).norm(), 1e-8 * vmd.norm());
  // W1 = I, W2 = 0, qd = 0: the minimum-norm solution Jm+ vmd. Reference by complete orthogonal
  // decomposition (error ~ eps cond(Jm)); the KKT route would square the condition number.
  const VecX ref =
      Eigen::CompleteOrthogonalDecomposition<MatX>(MatX(J.topRows<2>())).solve(VecX(vmd));
  EXPECT_LE(rel_err(q, ref), 1e-6);
}

// The paper's fallback for a singular major task: opt in, and the MDOF is tracked in the
// least-squares sense (normal equations Jm^T (Jm q - vmd) = 0), the rank is reported, and among
// those q the secondary objective is optimal (checked against a direct solve over the null space).
TEST(VelocityMappingRankPolicy, LeastSquaresFallback) {
  std::mt19937_64 rng(7);
  Mat6 J = random_J(rng);
  J.row(1) = 2.0 * J.row(0);
  primap::MappingOptions<double> opt;
  opt.rank_policy = primap::RankPolicy::least_squares;
  const Mat6 W1 = random_weight(rng, 6, true);
  VM vm(J, W1, Mat4::Zero(), opt);
  EXPECT_EQ(vm.major_rank(), 1);
  EXPECT_FALSE(vm.major_task_exact());
  const Eigen::Vector2d vmd(1.0, 0.5);  // inconsistent with row 1 = 2 row 0
  const Vec6 qd = random_vector(rng, 6);
  const Vec6 q = vm.map(vmd, Vec4::Zero(), qd);
  const Eigen::Matrix<double, 2, 6> Jm = J.topRows<2>();
  EXPECT_LE((Jm.transpose() * (Jm * q - vmd)).norm(), 1e-12);
  // Direct: all least-squares q are q_ls + Z z with Z = null(Jm) (5 columns); minimise
  // ||W1(q-qd)||.
  const Eigen::FullPivLU<MatX> lu{MatX(Jm)};
  const MatX Z = Eigen::HouseholderQR<MatX>(MatX(lu.kernel())).householderQ() *
                 MatX::Identity(6, lu.kernel().cols());
  const VecX q_ls = Eigen::CompleteOrthogonalDecomposition<MatX>(MatX(Jm)).solve(VecX(vmd));
  const VecX z =
      Eigen::CompleteOrthogonalDecomposition<MatX>(MatX(W1 * Z)).solve(VecX(W1 * (qd - q_ls)));
  EXPECT_LE(rel_err(q, q_ls + Z * z), 1e-10);
}

// General major subspace: with Sm = [I 0] the factory equals the plain constructor; with a
// rotated Sm the major coordinates Sm J q equal vmd exactly and Ss spans the complement.
TEST(VelocityMappingSubspace, GeneralMajorSubspace) {
  std::mt19937_64 rng(8);
  const Mat6 J = random_J(rng);
  const Mat6 W1 = random_weight(rng, 6, true);
  const Mat4 W2 = random_weight(rng, 4, true);
  Eigen::Matrix<double, 2, 6> Sm = Eigen::Matrix<double, 2, 6>::Zero();
  Sm(0, 0) = Sm(1, 1) = 1.0;
  const Eigen::Vector2d vmd = random_vector(rng, 2);
  const Vec4 vsd = random_vector(rng, 4);
  const Vec6 qd = random_vector(rng, 6);
  const VM plain(J, W1, W2);
  const VM sub = VM::from_major_subspace(J, Sm, W1, W2);
  EXPECT_LE(rel_err(sub.map(vmd, Vec4::Zero(), qd), plain.map(vmd, Vec4::Zero(), qd)), 1e-12);

  const Mat6 R = random_conditioned(rng, 6, 6, 1.0, 1.0);  // orthogonal
  Sm = R.topRows<2>();
  const VM rot = VM::from_major_subspace(J, Sm, W1, W2);
  const Vec6 q = rot.map(vmd, vsd, qd);
  EXPECT_LE((Sm * J * q - vmd).norm(), 1e-13);
  const Eigen::Matrix<double, 4, 6> Ss = rot.secondary_subspace();
  EXPECT_LE((Ss * Sm.transpose()).norm(), 1e-14);
  EXPECT_LE((Ss * Ss.transpose() - Mat4::Identity()).norm(), 1e-14);
  // Equivalent to the plain mapping of the rotated Jacobian [Sm; Ss] J.
  Mat6 T;
  T << Sm, Ss;
  EXPECT_LE(rel_err(q, VM(T * J, W1, W2).map(vmd, vsd, qd)), 1e-12);

  Sm(0, 0) += 0.1;
  try {
    (void)VM::from_major_subspace(J, Sm, W1, W2);
    FAIL() << "non-orthonormal Sm accepted";
  } catch (const primap::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("orthonormal rows"));
  }
}

using primap_test::message_of;

TEST(MappingErrors, VelocityConstructionMessages) {
  std::mt19937_64 rng(9);
  const Mat6 J = random_J(rng);
  const Mat6 I6 = Mat6::Identity();
  const Mat4 I4 = Mat4::Identity();
  Mat6 Jnan = J;
  Jnan(3, 2) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(message_of([&] { VM(Jnan, I6, I4); }), HasSubstr("J contains a non-finite entry"));
  Mat6 Winf = I6;
  Winf(0, 0) = std::numeric_limits<double>::infinity();
  EXPECT_THAT(message_of([&] { VM(J, Winf, I4); }), HasSubstr("W1 contains a non-finite entry"));
  Mat6 Wsing = I6;
  Wsing(5, 5) = 0.0;
  EXPECT_THAT(message_of([&] { VM(J, Wsing, I4); }),
              HasSubstr("weight W1 is singular but not zero"));
  Mat4 W2sing = I4;
  W2sing.row(1) = W2sing.row(0);
  EXPECT_THAT(message_of([&] { VM(J, I6, W2sing); }),
              HasSubstr("weight W2 is singular but not zero"));
  EXPECT_THAT(message_of([&] { VM(J, Mat6::Zero(), Mat4::Zero()); }),
              HasSubstr("W1 and W2 are both zero"));
  Mat6 Jdef = J;
  Jdef.row(1) = -3.0 * Jdef.row(0);
  const std::string m = message_of([&] { VM(Jdef, I6, I4); });
  EXPECT_THAT(m, HasSubstr("does not have full row rank: rank 1 of 2"));
  EXPECT_THAT(m, HasSubstr("smallest singular value"));
  // The exception is also a std::invalid_argument.
  EXPECT_THROW(VM(J, Mat6::Zero(), Mat4::Zero()), std::invalid_argument);
}

TEST(MappingErrors, ForceConstructionMessages) {
  std::mt19937_64 rng(10);
  const Mat6 J = random_J(rng);
  EXPECT_THAT(message_of([&] { FM(J, Mat6::Zero(), Mat4::Zero()); }),
              HasSubstr("W3 and W4 are both zero"));
  Mat4 W4 = Mat4::Identity();
  W4(2, 2) = 0;
  EXPECT_THAT(message_of([&] { FM(J, Mat6::Identity(), W4); }), HasSubstr("weight W4 is singular"));
  // Theorem 2.9 needs Js of full row rank.
  Mat6 Js_def = J;
  Js_def.row(5) = Js_def.row(4);
  EXPECT_THAT(message_of([&] { FM(Js_def, Mat6::Zero(), Mat4::Identity()); }),
              HasSubstr("Js (the last M2 rows of J) does not have full row rank (rank 3 of 4"));
  // ... which the other force cases do not need.
  EXPECT_NO_THROW(FM(Js_def, Mat6::Identity(), Mat4::Identity()));
  // A rank-deficient Jm is fine for the force problem (eq. 12 is always satisfiable).
  Mat6 Jm_def = J;
  Jm_def.row(1) = Jm_def.row(0);
  EXPECT_NO_THROW(FM(Jm_def, Mat6::Identity(), Mat4::Zero()));
}

// set_weights() reuses Jm+ and Ñm from the last J: through every case switch, with diagonal and
// dense weights, it must give exactly the gains of a mapping constructed afresh (also under the
// least-squares policy with a rank-deficient Jm, whose rank decision it keeps).
TEST(VelocityMappingIdentity, SetWeightsEqualsFreshConstruction) {
  auto rel_err = [](const auto& a, const auto& b) {
    return (a - b).norm() / std::max(b.norm(), 1e-300);
  };
  std::mt19937_64 rng(21);
  for (int trial = 0; trial < 20; ++trial) {
    Mat6 J = random_J(rng);
    primap::MappingOptions<double> opt;
    if (trial % 5 == 4) {
      J.row(1) = 2.0 * J.row(0);  // rank(Jm) = 1
      opt.rank_policy = primap::RankPolicy::least_squares;
    }
    VM vm(J, Mat6::Identity(), Mat4::Zero(), opt);
    for (int step = 0; step < 8; ++step) {
      const bool diag = step % 2 == 0;
      const int which = (trial + step) % 3;  // 0: Theorem 2.3, 1: 2.4, 2: 2.5
      const Mat6 W1 = which == 2 ? Mat6::Zero() : Mat6(random_weight(rng, 6, diag));
      const Mat4 W2 = which == 1 ? Mat4::Zero() : Mat4(random_weight(rng, 4, !diag));
      ASSERT_EQ(vm.set_weights(W1, W2), primap::Status::ok) << trial << "/" << step;
      const VM fresh(J, W1, W2, opt);
      ASSERT_EQ(vm.solution_case(), fresh.solution_case());
      ASSERT_EQ(vm.major_rank(), fresh.major_rank());
      EXPECT_LE(rel_err(vm.major_gain(), fresh.major_gain()), 1e-14) << trial << "/" << step;
      EXPECT_LE(rel_err(vm.joint_gain(), fresh.joint_gain()), 1e-14) << trial << "/" << step;
      EXPECT_LE(rel_err(vm.secondary_gain(), fresh.secondary_gain()), 1e-14)
          << trial << "/" << step;
    }
  }
}

// The gains of Theorems 2.3/2.4 come from a QR of W1 Ñm (full column rank when W1 is
// nonsingular); an ill-conditioned but accepted W1 must still agree with the closed-form
// weighted minimum-norm solution (Theorem 2.4, qd = 0), computed without any factorisation of
// W1 Ñm. cond(W1) = 1e4 (so cond(W) = 1e8): measured worst error ~1e-13.
TEST(VelocityMappingIdentity, IllConditionedWeightMatchesClosedForm) {
  std::mt19937_64 rng(22);
  double worst = 0.0;
  for (int i = 0; i < 200; ++i) {
    const Mat6 J = random_J(rng);
    Vec6 d;
    for (int k = 0; k < 6; ++k) d(k) = std::pow(10.0, -2.0 + 0.8 * k);  // 1e-2 .. 1e2
    std::shuffle(d.data(), d.data() + 6, rng);
    Mat6 W1 = d.asDiagonal();
    if (i % 2 == 1) {  // rotate it: a dense weight of the same conditioning
      const Mat6 Q = random_conditioned(rng, 6, 6, 1.0, 1.0);
      W1 = Q * W1;
    }
    worst = std::max(worst, weighted_min_norm_error(J, W1, rng));
  }
  std::printf("[ figures  ] cond(W1) = 1e4: worst relative error vs closed form %.3g\n", worst);
  EXPECT_LE(worst, 1e-9);
}

TEST(MappingErrors, SetWeightsKeepsOldConfigurationOnFailure) {
  std::mt19937_64 rng(11);
  const Mat6 J = random_J(rng);
  VM vm(J, Mat6::Identity(), Mat4::Zero());
  const auto gm = vm.major_gain();
  const auto gq = vm.joint_gain();
  Mat6 bad = Mat6::Identity();
  bad(2, 2) = std::nan("");
  EXPECT_EQ(vm.set_weights(bad, Mat4::Zero()), primap::Status::non_finite_input);
  EXPECT_EQ(vm.set_weights(Mat6::Zero(), Mat4::Zero()), primap::Status::all_weights_zero);
  bad = Mat6::Identity();
  bad(2, 2) = 0;
  EXPECT_EQ(vm.set_weights(bad, Mat4::Zero()), primap::Status::singular_weight);
  EXPECT_EQ(vm.major_gain(), gm);
  EXPECT_EQ(vm.joint_gain(), gq);
  EXPECT_EQ(vm.solution_case(), primap::SolutionCase::theorem_2_4);
  Mat6 Jdef = J;
  Jdef.row(0).setZero();
  EXPECT_EQ(vm.set_jacobian(Jdef), primap::Status::rank_deficient_major);
  EXPECT_EQ(vm.jacobian(), J);
  // A good change switches the case and the gains.
  EXPECT_EQ(vm.set_weights(Mat6::Zero(), Mat4::Identity()), primap::Status::ok);
  EXPECT_EQ(vm.solution_case(), primap::SolutionCase::theorem_2_5);

  FM fm(J, Mat6::Identity(), Mat4::Identity());
  const auto hm = fm.major_gain();
  Mat6 Js_def = J;
  Js_def.row(5) = Js_def.row(4);
  ASSERT_EQ(fm.set_jacobian(Js_def), primap::Status::ok);
  EXPECT_EQ(fm.set_weights(Mat6::Zero(), Mat4::Identity()),
            primap::Status::rank_deficient_secondary);
  EXPECT_EQ(fm.solution_case(), primap::SolutionCase::theorem_2_7);
  ASSERT_EQ(fm.set_jacobian(J), primap::Status::ok);
  EXPECT_LE((fm.major_gain() - hm).norm(), 1e-15);
}

TEST(MappingErrors, TryMapRejectsNonFiniteInputAndKeepsOutput) {
  std::mt19937_64 rng(12);
  VM vm(random_J(rng), Mat6::Identity(), Mat4::Zero());
  Vec6 out = Vec6::Constant(42.0);
  Eigen::Vector2d vmd(1.0, std::numeric_limits<double>::quiet_NaN());
  EXPECT_EQ(vm.try_map(vmd, Vec4::Zero(), Vec6::Zero(), out), primap::Status::non_finite_input);
  EXPECT_EQ(out, Vec6::Constant(42.0));
  vmd(1) = 0.5;
  EXPECT_EQ(vm.try_map(vmd, Vec4::Zero(), Vec6::Zero(), out), primap::Status::ok);
  EXPECT_EQ(out, vm.map(vmd, Vec4::Zero(), Vec6::Zero()));
  FM fm(random_J(rng), Mat6::Identity(), Mat4::Zero());
  Vec6 tau = Vec6::Constant(7.0);
  EXPECT_EQ(fm.try_map(Eigen::Vector2d::Zero(), Vec4::Constant(INFINITY), Vec6::Zero(), tau),
            primap::Status::non_finite_input);
  EXPECT_EQ(tau, Vec6::Constant(7.0));
}

}  // namespace
