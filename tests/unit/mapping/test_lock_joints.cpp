// VelocityMapping::lock_joints (a failed or braked actuator held at zero): after lock_joints(mask)
// map() must solve Problem 2.1 over the remaining joints, with q_i = 0 exactly for every locked i,
// for every solution case; errors must change nothing; the lock must survive set_weights and
// set_jacobian; mask 0 must restore the unlocked mapping; and the call must not allocate.
//
// The reference solves the reduced problem (the free columns of J only) directly, with nothing
// but Eigen/Core and FullPivLU (cheap to compile): the KKT system for W1 nonsingular (Theorems
// 2.3, 2.4) and, for W1 = 0 (Theorem 2.5), the minimum-norm minimiser from an orthonormal
// null-space basis of Jm (Gram-Schmidt on FullPivLU's kernel).

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <primap/hexapod.hpp>
#include <primap/primap.hpp>
#include <random>
#include <vector>

#include "alloc_guard.hpp"

namespace {

using MatX = Eigen::MatrixXd;
using VecX = Eigen::VectorXd;
using primap::JointMask;
using primap::Status;

VecX random_vector(std::mt19937_64& rng, int n) {
  std::normal_distribution<double> g(0.0, 1.0);
  VecX v(n);
  for (int i = 0; i < n; ++i) v(i) = g(rng);
  return v;
}

/// Orthonormal basis of the span of the columns of a (modified Gram-Schmidt, twice).
MatX orthonormalize(const MatX& a) {
  MatX q(a.rows(), 0);
  for (int j = 0; j < a.cols(); ++j) {
    VecX v = a.col(j);
    for (int pass = 0; pass < 2; ++pass)
      for (int k = 0; k < q.cols(); ++k) v -= q.col(k).dot(v) * q.col(k);
    if (v.norm() < 1e-10) continue;
    q.conservativeResize(Eigen::NoChange, q.cols() + 1);
    q.col(q.cols() - 1) = v / v.norm();
  }
  return q;
}

MatX random_matrix(std::mt19937_64& rng, int rows, int cols) {
  MatX m(rows, cols);
  for (int j = 0; j < cols; ++j) m.col(j) = random_vector(rng, rows);
  return m;
}

MatX random_weight(std::mt19937_64& rng, int n) {
  std::uniform_real_distribution<double> u(0.3, 3.0);
  MatX w = MatX::Zero(n, n);
  for (int i = 0; i < n; ++i) w(i, i) = u(rng);
  if (rng() % 2 == 0) w += 0.2 * random_matrix(rng, n, n);  // a full, still nonsingular weight
  return w;
}

/// Problem 2.1 over the free joints of `mask`, scattered back with zeros.
VecX reference_locked(const MatX& J, int m1, const MatX& W1, const MatX& W2, JointMask mask,
                      const VecX& vmd, const VecX& vsd, const VecX& qd) {
  const int n = static_cast<int>(J.cols());
  std::vector<int> fr;
  for (int i = 0; i < n; ++i)
    if (((mask >> i) & 1u) == 0) fr.push_back(i);
  const int nf = static_cast<int>(fr.size());
  MatX Jm(m1, nf), Js(J.rows() - m1, nf), W1f(n, nf);
  for (int k = 0; k < nf; ++k) {
    Jm.col(k) = J.topRows(m1).col(fr[k]);
    Js.col(k) = J.bottomRows(J.rows() - m1).col(fr[k]);
    W1f.col(k) = W1.col(fr[k]);
  }
  VecX qf;
  if (W1.isZero(0)) {  // Theorem 2.5: minimum-norm minimiser of ||W2 (Js q - vsd)||
    const VecX qp = Jm.transpose() * Eigen::FullPivLU<MatX>(Jm * Jm.transpose()).solve(vmd);
    const MatX Z = orthonormalize(Eigen::FullPivLU<MatX>(Jm).kernel());
    const MatX A = W2 * Js * Z;
    const VecX b = W2 * (vsd - Js * qp);
    VecX z;
    if (A.rows() <= A.cols())
      z = A.transpose() * Eigen::FullPivLU<MatX>(A * A.transpose()).solve(b);
    else
      z = Eigen::FullPivLU<MatX>(A.transpose() * A).solve(A.transpose() * b);
    qf = qp + Z * z;
  } else {  // KKT of the equality-constrained least squares problem
    const MatX H = W1f.transpose() * W1f + Js.transpose() * W2.transpose() * W2 * Js;
    const VecX g = W1f.transpose() * W1 * qd + Js.transpose() * W2.transpose() * W2 * vsd;
    MatX K = MatX::Zero(nf + m1, nf + m1);
    K.topLeftCorner(nf, nf) = H;
    K.topRightCorner(nf, m1) = Jm.transpose();
    K.bottomLeftCorner(m1, nf) = Jm;
    VecX rhs(nf + m1);
    rhs << g, vmd;
    qf = Eigen::FullPivLU<MatX>(K).solve(rhs).head(nf);
  }
  VecX q = VecX::Zero(n);
  for (int k = 0; k < nf; ++k) q(fr[k]) = qf(k);
  return q;
}

/// A random mask of `count` joints with Jm over the rest well conditioned.
JointMask random_mask(std::mt19937_64& rng, const MatX& Jm, int count) {
  const int n = static_cast<int>(Jm.cols());
  for (;;) {
    JointMask mask = 0;
    while (__builtin_popcount(mask) < count) mask |= JointMask{1} << (rng() % n);
    MatX Jf(Jm.rows(), 0);
    for (int j = 0; j < n; ++j)
      if (((mask >> j) & 1u) == 0) {
        Jf.conservativeResize(Eigen::NoChange, Jf.cols() + 1);
        Jf.col(Jf.cols() - 1) = Jm.col(j);
      }
    if (Eigen::FullPivLU<MatX>(Jf * Jf.transpose()).rcond() > 0.02) return mask;
  }
}

template <int N, int M1, int M2>
void sweep(std::uint64_t seed, int count) {
  using VM = primap::VelocityMapping<N, M1, M2>;
  std::mt19937_64 rng(seed);
  double worst = 0;
  for (int i = 0; i < count; ++i) {
    const MatX J = random_matrix(rng, M1 + M2, N);
    const int kind = i % 3;  // 0: Theorem 2.3, 1: 2.4, 2: 2.5
    const MatX W1 = kind == 2 ? MatX::Zero(N, N) : random_weight(rng, N);
    const MatX W2 = kind == 1 ? MatX::Zero(M2, M2) : random_weight(rng, M2);
    VM vm(J, W1, W2);
    const int locked_count = 1 + static_cast<int>(rng() % std::min(3, N - M1));
    const JointMask mask = random_mask(rng, J.topRows(M1), locked_count);
    ASSERT_EQ(vm.lock_joints(mask), Status::ok);
    EXPECT_EQ(vm.locked_joints(), mask);
    EXPECT_EQ(vm.null_space_dim(), N - M1 - locked_count);
    EXPECT_EQ(vm.major_rank(), M1);
    // The null-space basis is orthonormal and vanishes on the locked joints.
    const MatX Nm = vm.major_null_space();
    EXPECT_LE((Nm.transpose() * Nm - MatX::Identity(Nm.cols(), Nm.cols())).cwiseAbs().maxCoeff(),
              1e-12);
    for (int j = 0; j < N; ++j)
      if (((mask >> j) & 1u) != 0) {
        EXPECT_EQ(Nm.row(j).cwiseAbs().maxCoeff(), 0.0);
      }
    for (int r = 0; r < 3; ++r) {
      const VecX vmd = random_vector(rng, M1), vsd = random_vector(rng, M2),
                 qd = random_vector(rng, N);
      const VecX q = vm.map(vmd, vsd, qd);
      const VecX ref = reference_locked(J, M1, W1, W2, mask, vmd, vsd, qd);
      for (int j = 0; j < N; ++j)
        if (((mask >> j) & 1u) != 0) {
          EXPECT_EQ(q(j), 0.0) << "locked joint " << j;
        }
      const double err = (q - ref).norm() / std::max(ref.norm(), 1e-300);
      worst = std::max(worst, err);
      EXPECT_LE(err, 1e-9) << "case " << i << " kind " << kind << " mask " << mask;
      EXPECT_LE((J.topRows(M1) * q - vmd).norm(), 1e-10 * (1 + vmd.norm())) << "major task not met";
    }
  }
  std::printf("[ lock_joints %d/%d/%d ] %d cases x 3 inputs, worst relative error %.2e\n", N, M1,
              M2, count, worst);
}

TEST(LockJoints, RandomAgainstReducedProblem624) {
  sweep<6, 2, 4>(1, 300);
}
TEST(LockJoints, RandomAgainstReducedProblem826) {
  sweep<8, 2, 6>(2, 150);
}

TEST(LockJoints, UnlockRestoresTheUnlockedMappingExactly) {
  using VM = primap::VelocityMapping<6, 2, 4>;
  std::mt19937_64 rng(3);
  const MatX J = random_matrix(rng, 6, 6);
  VM vm(J, random_weight(rng, 6), random_weight(rng, 4));
  const VM fresh = vm;
  ASSERT_EQ(vm.lock_joints(0x5), Status::ok);
  ASSERT_EQ(vm.lock_joints(0), Status::ok);
  EXPECT_TRUE((vm.major_gain().array() == fresh.major_gain().array()).all());
  EXPECT_TRUE((vm.joint_gain().array() == fresh.joint_gain().array()).all());
  EXPECT_TRUE((vm.secondary_gain().array() == fresh.secondary_gain().array()).all());
  EXPECT_EQ(vm.locked_joints(), 0u);
}

TEST(LockJoints, ErrorsChangeNothing) {
  using VM = primap::VelocityMapping<6, 2, 4>;
  std::mt19937_64 rng(4);
  VM vm(random_matrix(rng, 6, 6), random_weight(rng, 6), MatX::Zero(4, 4));
  ASSERT_EQ(vm.lock_joints(0x2), Status::ok);
  const VM before = vm;
  auto unchanged = [&] {
    return vm.locked_joints() == before.locked_joints() &&
           (vm.major_gain().array() == before.major_gain().array()).all() &&
           (vm.joint_gain().array() == before.joint_gain().array()).all();
  };
  EXPECT_EQ(vm.lock_joints(1u << 6), Status::out_of_range);  // no joint 6
  EXPECT_TRUE(unchanged());
  EXPECT_EQ(vm.lock_joints(0x80000000u), Status::out_of_range);
  EXPECT_TRUE(unchanged());
  EXPECT_EQ(vm.lock_joints(0x3F), Status::rank_deficient_major);  // nothing left
  EXPECT_TRUE(unchanged());
  EXPECT_EQ(vm.lock_joints(0x1F), Status::rank_deficient_major);  // one joint left for two rows
  EXPECT_TRUE(unchanged());
}

TEST(LockJoints, LeastSquaresPolicyAcceptsRankLoss) {
  using VM = primap::VelocityMapping<6, 2, 4>;
  std::mt19937_64 rng(5);
  primap::MappingOptions<double> o;
  o.rank_policy = primap::RankPolicy::least_squares;
  const MatX J = random_matrix(rng, 6, 6);
  VM vm(J, MatX::Identity(6, 6), MatX::Zero(4, 4), o);
  ASSERT_EQ(vm.lock_joints(0x1F), Status::ok);  // only joint 5 free
  EXPECT_EQ(vm.major_rank(), 1);
  EXPECT_FALSE(vm.major_task_exact());
  const Eigen::Vector2d vmd(0.3, -0.2);
  const VM::JointVector q = vm.map(vmd, Eigen::Vector4d::Zero(), VM::JointVector::Zero());
  for (int j = 0; j < 5; ++j) EXPECT_EQ(q(j), 0.0);
  // The least-squares value of joint 5 alone: a^T vmd / |a|^2 with a = Jm's column 5.
  const Eigen::Vector2d a = J.topRows(2).col(5);
  EXPECT_NEAR(q(5), a.dot(vmd) / a.squaredNorm(), 1e-12);
}

TEST(LockJoints, SurvivesSetWeightsAndSetJacobian) {
  using VM = primap::VelocityMapping<6, 2, 4>;
  std::mt19937_64 rng(6);
  const MatX J1 = random_matrix(rng, 6, 6), J2 = random_matrix(rng, 6, 6);
  const MatX W1 = random_weight(rng, 6), W2 = random_weight(rng, 4);
  VM vm(J1, MatX::Identity(6, 6), MatX::Zero(4, 4));
  ASSERT_EQ(vm.lock_joints(0x9), Status::ok);
  ASSERT_EQ(vm.set_weights(W1, W2), Status::ok);
  ASSERT_EQ(vm.set_jacobian(J2), Status::ok);
  EXPECT_EQ(vm.locked_joints(), 0x9u);
  const VecX vmd = random_vector(rng, 2), vsd = random_vector(rng, 4), qd = random_vector(rng, 6);
  const VecX q = vm.map(vmd, vsd, qd);
  EXPECT_EQ(q(0), 0.0);
  EXPECT_EQ(q(3), 0.0);
  EXPECT_LE((q - reference_locked(J2, 2, W1, W2, 0x9, vmd, vsd, qd)).norm(), 1e-10 * q.norm());
}

// The paper's hexapod: the 2 x 6 pointing Jacobian has its columns in three parallel pairs
// (struts i and i + 3), so pointing survives any single strut and any pair, but not the loss of
// two full pairs (docs/theory.md: rank 2 without column i).
TEST(LockJoints, HexapodPointingSurvivesStrutsWhileJmKeepsRankTwo) {
  using VM = primap::VelocityMapping<6, 2, 4>;
  const primap::CubicHexapod hex;
  const VM::JointWeight wb = Eigen::Matrix<double, 6, 1>(2, 1, 2, 1, 2, 1).asDiagonal();
  VM vm(hex.jacobian(), wb, VM::SecondaryWeight::Zero());
  const Eigen::Vector2d vmd(1e-4, -5e-5);
  for (JointMask mask = 1; mask < 64; ++mask) {
    MatX Jf(2, 0);
    for (int j = 0; j < 6; ++j)
      if (((mask >> j) & 1u) == 0) {
        Jf.conservativeResize(Eigen::NoChange, Jf.cols() + 1);
        Jf.col(Jf.cols() - 1) = hex.jacobian().topRows<2>().col(j);
      }
    bool rank2 = false;
    if (Jf.cols() >= 2) {
      Eigen::FullPivLU<MatX> lu(Jf);
      lu.setThreshold(1e-10);  // parallel struts give exactly parallel columns up to round-off
      rank2 = lu.rank() == 2;
    }
    const Status st = vm.lock_joints(mask);
    if (!rank2) {
      EXPECT_EQ(st, Status::rank_deficient_major) << "mask " << mask;
      continue;
    }
    ASSERT_EQ(st, Status::ok) << "mask " << mask;
    const VM::JointVector q = vm.map(vmd, Eigen::Vector4d::Zero(), VM::JointVector::Zero());
    EXPECT_LE((hex.jacobian().topRows<2>() * q - vmd).norm(), 1e-12 * vmd.norm())
        << "mask " << mask;
    for (int j = 0; j < 6; ++j)
      if (((mask >> j) & 1u) != 0) {
        EXPECT_EQ(q(j), 0.0);
      }
  }
  EXPECT_EQ(vm.lock_joints(0x1B),
            Status::rank_deficient_major);  // struts 1, 2, 4, 5: one pair left
}

TEST(LockJoints, NoAllocation) {
  PRIMAP_SKIP_WITHOUT_ALLOC_GUARD();
  long deliberate = 0;
  {
    primap_test::AllocationCounter c;
    void* p = std::malloc(32);
    deliberate = c.count();
    std::free(p);
  }
  ASSERT_GE(deliberate, 1) << "the allocation counter does not fire";
  using VM = primap::VelocityMapping<6, 2, 4>;
  const primap::CubicHexapod hex;
  VM vm(hex.jacobian(), VM::JointWeight::Identity(), VM::SecondaryWeight::Identity());
  long count = 0;
  {
    primap_test::AllocationCounter c;
    for (JointMask mask : {0x1u, 0x2u, 0x9u, 0x3Fu, 0x40u, 0x0u}) (void)vm.lock_joints(mask);
    count = c.count();
  }
  EXPECT_EQ(count, 0);
}

TEST(LockJoints, FloatSmoke) {
  using VMf = primap::VelocityMapping<6, 2, 4, float>;
  std::mt19937_64 rng(7);
  const MatX J = random_matrix(rng, 6, 6), W1 = random_weight(rng, 6), W2 = random_weight(rng, 4);
  VMf vm(J.cast<float>(), W1.cast<float>(), W2.cast<float>());
  ASSERT_EQ(vm.lock_joints(0x4), Status::ok);
  const VecX vmd = random_vector(rng, 2), vsd = random_vector(rng, 4), qd = random_vector(rng, 6);
  const Eigen::Matrix<float, 6, 1> q =
      vm.map(vmd.cast<float>(), vsd.cast<float>(), qd.cast<float>());
  EXPECT_EQ(q(2), 0.0f);
  const VecX ref = reference_locked(J, 2, W1, W2, 0x4, vmd, vsd, qd);
  EXPECT_LE((q.cast<double>() - ref).norm(), 1e-4 * ref.norm());
}

}  // namespace
