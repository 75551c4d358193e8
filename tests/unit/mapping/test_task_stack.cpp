// TaskStack (include/primap/mapping/task_stack.hpp, docs/task-stack.md) against an independent
// reference: the lexicographic problem solved level by level by brute force over active sets.
//
// Reference, level L (the K task levels, then the weight level ||W q - W qd||^2): every
// assignment of each joint to {free, at lo, at hi} (3^N, one assignment without a box); on the
// affine set {fixed joints at their bounds, J_i q = t_i for the levels i above}, the minimum-norm
// minimiser of the level's objective (dynamic-size JacobiSVD with a threshold); keep the feasible
// ones, keep the smallest objective. Its value t_L = J_L q is unique (the remark of the header's
// file comment), so the next level fixes it. The weight level is strictly convex: its minimiser
// is the unique reference q. Nothing of TaskStack's method (null-space recursion, active sets,
// multipliers) is used.

#undef NDEBUG  // eigen_assert must be live for EIGEN_RUNTIME_NO_MALLOC to fire
#define EIGEN_RUNTIME_NO_MALLOC
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <primap/primap.hpp>
#include <random>
#include <vector>

#include "alloc_guard.hpp"
#include "test_util.hpp"

namespace {

using MatX = Eigen::MatrixXd;
using VecX = Eigen::VectorXd;

using MatL = Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic>;
using VecL = Eigen::Matrix<long double, Eigen::Dynamic, 1>;

struct Reference {
  VecX q;
  std::vector<double> residual;
  bool ok = false;
};

/// Minimum-norm least-squares solution of A x = b with singular values below 1e-10 `level`
/// dropped (`level`: the norm of the whole level A comes from, the rank rule's scale), and an
/// orthonormal null-space basis (same threshold). Long double: the reference is then several
/// digits more accurate than the double solver it checks.
void min_norm(const MatL& a, const VecL& b, long double level, VecL& x, MatL* null_basis) {
  const int n = static_cast<int>(a.cols());
  if (a.rows() == 0 || n == 0) {
    x = VecL::Zero(n);
    if (null_basis) *null_basis = MatL::Identity(n, n);
    return;
  }
  // Rows at the threshold are zero (they repeat the levels above; see the rank rule).
  const long double tol = 1e-10L * level;
  MatL am = a;
  for (int i = 0; i < am.rows(); ++i)
    if (am.row(i).norm() <= tol) am.row(i).setZero();
  Eigen::JacobiSVD<MatL> svd(am, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const VecL& s = svd.singularValues();
  int r = 0;
  while (r < s.size() && s[r] > tol) ++r;
  x = VecL::Zero(n);
  for (int k = 0; k < r; ++k) x += svd.matrixV().col(k) * (svd.matrixU().col(k).dot(b) / s[k]);
  if (null_basis) *null_basis = svd.matrixV().rightCols(n - r);
}

/// The lexicographic solution by brute force (file comment).
Reference reference(const MatX& Jd, const std::vector<int>& rows, const MatX& Wd, const VecX& vd,
                    const VecX& qdd, const VecX* lod, const VecX* hid) {
  const MatL J = Jd.cast<long double>(), W = Wd.cast<long double>();
  const VecL v = vd.cast<long double>(), qd = qdd.cast<long double>();
  VecL lo_, hi_;
  if (lod) {
    lo_ = lod->cast<long double>();
    hi_ = hid->cast<long double>();
  }
  const VecL* lo = lod ? &lo_ : nullptr;
  const VecL* hi = hid ? &hi_ : nullptr;
  const int n = static_cast<int>(J.cols());
  const int levels = static_cast<int>(rows.size());
  long double scale = 1.0L + qd.cwiseAbs().maxCoeff();
  if (lo) scale = std::max({scale, lo->cwiseAbs().maxCoeff(), hi->cwiseAbs().maxCoeff()});
  const long double feas_tol = 1e-12L * scale;
  long assignments = 1;
  if (lo)
    for (int i = 0; i < n; ++i) assignments *= 3;
  MatL E(0, n);
  VecL t(0);
  Reference ref;
  int off = 0;
  for (int L = 0; L <= levels; ++L) {
    const bool task = L < levels;
    const MatL A = task ? MatL(J.middleRows(off, rows[L])) : W;
    const VecL b = task ? VecL(v.segment(off, rows[L])) : VecL(W * qd);
    long double best = std::numeric_limits<long double>::infinity();
    VecL best_q;
    for (long code = 0; code < assignments; ++code) {
      std::vector<int> fixed_idx, free_idx;
      VecL c(n);
      long cc = code;
      bool skip = false;
      for (int i = 0; i < n; ++i) {
        const int s = static_cast<int>(cc % 3);
        cc /= 3;
        if (s == 0) {
          free_idx.push_back(i);
        } else {
          if (s == 2 && (*lo)[i] == (*hi)[i]) skip = true;  // the same point as s == 1
          fixed_idx.push_back(i);
          c[i] = s == 1 ? (*lo)[i] : (*hi)[i];
        }
      }
      if (skip) continue;
      const int nf = static_cast<int>(free_idx.size());
      auto cols = [&](const MatL& m, const std::vector<int>& idx) {
        MatL out(m.rows(), idx.size());
        for (size_t j = 0; j < idx.size(); ++j) out.col(j) = m.col(idx[j]);
        return out;
      };
      VecL qfix = VecL::Zero(n);
      for (int i : fixed_idx) qfix[i] = c[i];
      // Affine set of the free joints: E_F qF = t - E qfix.
      const MatL EF = cols(E, free_idx);
      const VecL rhs = t - E * qfix;
      VecL qp;
      MatL nb;
      min_norm(EF, rhs, E.norm(), qp, &nb);
      if (E.rows() > 0 && (EF * qp - rhs).norm() > 1e-11L * scale * std::max(1.0L, E.norm()))
        continue;
      const MatL AF = cols(A, free_idx);
      VecL y;
      min_norm(AF * nb, b - A * qfix - AF * qp, A.norm(), y, nullptr);
      VecL q = qfix;
      const VecL qF = qp + nb * y;
      for (int j = 0; j < nf; ++j) q[free_idx[j]] = qF[j];
      if (lo) {
        bool feasible = true;
        for (int i = 0; i < n; ++i)
          feasible = feasible && q[i] >= (*lo)[i] - feas_tol && q[i] <= (*hi)[i] + feas_tol;
        if (!feasible) continue;
      }
      const long double obj = (A * q - b).squaredNorm();
      if (obj < best) {
        best = obj;
        best_q = q;
      }
    }
    if (!std::isfinite(static_cast<double>(best))) {
      ADD_FAILURE() << "reference: level " << L + 1 << " has no feasible candidate";
      return ref;
    }
    if (task) {
      E.conservativeResize(E.rows() + A.rows(), n);
      E.bottomRows(A.rows()) = A;
      t.conservativeResize(t.size() + A.rows());
      t.tail(A.rows()) = A * best_q;
      ref.residual.push_back(static_cast<double>(std::sqrt(best)));
      off += rows[L];
    } else {
      ref.q = best_q.cast<double>();
    }
  }
  ref.ok = true;
  return ref;
}

MatX random_matrix(std::mt19937_64& rng, int r, int c) {
  std::normal_distribution<double> g(0.0, 1.0);
  MatX m(r, c);
  for (int i = 0; i < r; ++i)
    for (int j = 0; j < c; ++j) m(i, j) = g(rng);
  return m;
}

/// A random instance: J (optionally a level repeating rows of the one above, in other units), a
/// nonsingular non-diagonal W, v large enough that the box matters, an off-centre box with
/// some held joints.
struct Instance {
  MatX J, W;
  VecX v, qd, lo, hi;
};

Instance random_instance(std::mt19937_64& rng, int n, const std::vector<int>& rows, bool dependent,
                         bool held) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int m = 0;
  for (int r : rows) m += r;
  Instance in;
  in.J = random_matrix(rng, m, n);
  if (dependent && rows.size() >= 2) {
    // First row of level 2 = a combination of level 1's rows, scaled to other units.
    const double units = u(rng) < 0.5 ? 1e4 : 1e-4;
    in.J.row(rows[0]) = units * (random_matrix(rng, 1, rows[0]) * in.J.topRows(rows[0]));
  }
  in.W = MatX::Identity(n, n) + 0.3 * random_matrix(rng, n, n);
  in.W.diagonal() += VecX::Constant(n, 1.0);
  in.v = 2.0 * random_matrix(rng, m, 1);
  in.qd = 0.5 * random_matrix(rng, n, 1);
  in.lo.resize(n);
  in.hi.resize(n);
  for (int i = 0; i < n; ++i) {
    const double centre = 0.6 * (u(rng) - 0.5);
    const double half = 0.1 + 0.6 * u(rng);
    in.lo[i] = centre - half;
    in.hi[i] = centre + half;
    if (held && u(rng) < 0.2) in.hi[i] = in.lo[i];
  }
  return in;
}

double scale_of(const Instance& in) {
  return 1.0 + std::max({in.lo.cwiseAbs().maxCoeff(), in.hi.cwiseAbs().maxCoeff(),
                         in.qd.cwiseAbs().maxCoeff(), in.v.cwiseAbs().maxCoeff()});
}

template <int N, int... Ms>
struct Sweep {
  using TS = primap::TaskStack<N, Ms...>;
  static std::vector<int> rows() { return {Ms...}; }

  /// Bounded and unbounded maps against the reference on `count` random instances.
  static void run(std::uint64_t seed, int count, bool dependent, bool held) {
    std::mt19937_64 rng(seed);
    int boxed = 0, max_iter = 0;
    for (int c = 0; c < count; ++c) {
      const Instance in = random_instance(rng, N, rows(), dependent, held);
      const typename TS::TaskJacobian J = in.J;
      const typename TS::JointWeight W = in.W;
      TS ts(J, W);
      const typename TS::TaskVector v = in.v;
      const typename TS::JointVector qd = in.qd, lo = in.lo, hi = in.hi;
      const double sc = scale_of(in);
      SCOPED_TRACE(::testing::Message() << "N=" << N << " case " << c << " seed " << seed);

      // Unbounded.
      typename TS::JointVector q;
      typename TS::Report rep;
      ASSERT_EQ(ts.map(v, qd, q, rep), primap::Status::ok);
      const Reference ru = reference(in.J, rows(), in.W, in.v, in.qd, nullptr, nullptr);
      ASSERT_TRUE(ru.ok);
      for (int k = 0; k < TS::K; ++k)
        EXPECT_NEAR(rep.residual[k], ru.residual[k], 1e-8 * sc) << "unbounded level " << k + 1;
      // The last criterion: TaskStack's ||W (q - qd)|| no larger than the reference's (to
      // round-off), and q itself close (the final set's conditioning limits this).
      const double wobj = (in.W * (VecX(q) - in.qd)).norm(), wref = (in.W * (ru.q - in.qd)).norm();
      EXPECT_LE(wobj, wref + 1e-9 * sc)
          << "residual gaps " << rep.residual[0] - ru.residual[0] << " "
          << rep.residual[TS::K - 1] - ru.residual[TS::K - 1] << " wgap " << wobj - wref
          << " ranks " << rep.rank.transpose();
      EXPECT_LE((q - ru.q).norm(), 1e-7 * sc) << "unbounded q " << q.transpose() << " ref "
                                              << ru.q.transpose() << " wobj " << wobj - wref;
      if (dependent && TS::K >= 2) {
        EXPECT_LT(rep.rank[1], level_rows_1()) << "dependent row seen";
      }

      // Bounded.
      ASSERT_EQ(ts.map(v, qd, lo, hi, q, rep), primap::Status::ok);
      const Reference rb = reference(in.J, rows(), in.W, in.v, in.qd, &in.lo, &in.hi);
      ASSERT_TRUE(rb.ok);
      EXPECT_FALSE(rep.step_cap_hit);
      EXPECT_TRUE(rep.optimal);
      boxed += rep.box_active ? 1 : 0;
      max_iter = std::max(max_iter, rep.iterations);
      EXPECT_LT(rep.iterations, ts.max_steps());
      for (int i = 0; i < N; ++i) {
        EXPECT_GE(q[i], lo[i]) << "joint " << i;
        EXPECT_LE(q[i], hi[i]) << "joint " << i;
        if (lo[i] == hi[i]) {
          EXPECT_EQ(q[i], lo[i]) << "held joint " << i;
        }
      }
      for (int k = 0; k < TS::K; ++k)
        EXPECT_NEAR(rep.residual[k], rb.residual[k], 1e-7 * sc) << "bounded level " << k + 1;
      EXPECT_LE((q - rb.q).norm(), 1e-6 * sc)
          << "bounded q " << q.transpose() << "\nref       " << rb.q.transpose();
    }
    // The sweep must exercise the box (else the bounded half proved nothing).
    EXPECT_GE(boxed, count / 2) << "too few cases with the box active";
    ::testing::Test::RecordProperty("max_iterations", max_iter);
  }
  static int level_rows_1() {
    const std::vector<int> r = rows();
    return r.size() >= 2 ? r[1] : 0;
  }
};

TEST(TaskStackReference, OneLevel) {
  Sweep<4, 2>::run(1, 40, false, true);
  Sweep<5, 1>::run(2, 40, false, false);
}
TEST(TaskStackReference, TwoLevels) {
  Sweep<5, 2, 2>::run(3, 40, false, true);
  Sweep<7, 3, 3>::run(4, 12, false, true);
}
TEST(TaskStackReference, ConflictingLevelsMoreRowsThanJoints) {
  Sweep<4, 3, 3>::run(5, 40, false, true);
  Sweep<3, 2, 2, 2>::run(6, 40, false, true);
}
TEST(TaskStackReference, DependentLevelsInOtherUnits) {
  Sweep<5, 2, 2>::run(7, 40, true, false);
  Sweep<6, 2, 2, 1>::run(8, 20, true, true);
}
TEST(TaskStackReference, ThreeLevels) {
  Sweep<6, 2, 2, 1>::run(9, 20, false, true);
  Sweep<4, 1, 1, 1>::run(10, 40, false, true);
}

// K = 1 without a box is Theorem 2.4: VelocityMapping with W2 = 0.
TEST(TaskStackIdentity, OneLevelUnboundedIsTheorem24) {
  std::mt19937_64 rng(11);
  for (int c = 0; c < 50; ++c) {
    const Eigen::Matrix<double, 6, 6> J = random_matrix(rng, 6, 6);
    Eigen::Matrix<double, 6, 6> W = Eigen::Matrix<double, 6, 6>::Identity() +
                                    0.3 * Eigen::Matrix<double, 6, 6>(random_matrix(rng, 6, 6));
    const Eigen::Matrix<double, 2, 1> vm = random_matrix(rng, 2, 1);
    const Eigen::Matrix<double, 6, 1> qd = random_matrix(rng, 6, 1);
    primap::VelocityMapping<6, 2, 4> ref(J, W, Eigen::Matrix4d::Zero());
    ASSERT_EQ(ref.solution_case(), primap::SolutionCase::theorem_2_4);
    primap::TaskStack<6, 2> ts(J.topRows<2>(), W);
    Eigen::Matrix<double, 6, 1> q;
    primap::TaskStack<6, 2>::Report rep;
    ASSERT_EQ(ts.map(vm, qd, q, rep), primap::Status::ok);
    const Eigen::Matrix<double, 6, 1> qr = ref.map(vm, Eigen::Vector4d::Zero(), qd);
    EXPECT_LE((q - qr).norm(), 1e-12 * (1 + qr.norm()));
    EXPECT_EQ(rep.rank[0], 2);
    EXPECT_LE(rep.residual[0], 1e-13 * (1 + vm.norm()));
  }
}

// K = 1 with a box that admits the task is BoundedVelocityMapping with W2 = 0 at scale 1.
TEST(TaskStackIdentity, OneLevelBoundedIsBoundedMappingAtScaleOne) {
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int active = 0;
  for (int c = 0; c < 100; ++c) {
    const Eigen::Matrix<double, 6, 6> J = random_matrix(rng, 6, 6);
    const Eigen::Matrix<double, 6, 6> W =
        Eigen::Vector<double, 6>(random_matrix(rng, 6, 1).cwiseAbs().array() + 0.5).asDiagonal();
    const Eigen::Matrix<double, 2, 1> vm = 0.5 * random_matrix(rng, 2, 1);
    const Eigen::Matrix<double, 6, 1> qd = random_matrix(rng, 6, 1);
    Eigen::Matrix<double, 6, 1> lo, hi;
    for (int i = 0; i < 6; ++i) {
      lo[i] = -0.2 - u(rng) + 0.3 * (u(rng) - 0.5);
      hi[i] = lo[i] + 0.3 + u(rng);
    }
    primap::BoundedVelocityMapping<6, 2, 4> bm(J, W, Eigen::Matrix4d::Zero());
    primap::BoundedReport<double> brep;
    Eigen::Matrix<double, 6, 1> qb, q;
    if (bm.map(vm, Eigen::Vector4d::Zero(), qd, lo, hi, qb, brep) != primap::Status::ok) continue;
    if (brep.scale != 1.0) continue;  // the identity holds where the box admits the task
    primap::TaskStack<6, 2> ts(J.topRows<2>(), W);
    primap::TaskStack<6, 2>::Report rep;
    ASSERT_EQ(ts.map(vm, qd, lo, hi, q, rep), primap::Status::ok);
    active += rep.box_active ? 1 : 0;
    EXPECT_LE((q - qb).norm(), 1e-9 * (1 + qb.norm())) << "case " << c;
    EXPECT_EQ(rep.at_lower, brep.at_lower);
    EXPECT_EQ(rep.at_upper, brep.at_upper);
  }
  EXPECT_GE(active, 20) << "too few cases with active bounds";
}

// The per-cycle path: set_jacobian then map equals a freshly constructed stack bit for bit
// (with the warm start off: a fresh stack starts cold, and the warm start changes the path and
// so the round-off; WarmStartEqualsColdStartOnSequences compares the two), and the reference.
TEST(TaskStack, SetJacobianPerCycle) {
  std::mt19937_64 rng(13);
  using TS = primap::TaskStack<6, 2, 3>;
  Instance first = random_instance(rng, 6, {2, 3}, false, false);
  primap::TaskStackOptions<double> cold;
  cold.warm_start = false;
  TS ts(TS::TaskJacobian(first.J), TS::JointWeight(first.W), cold);
  for (int c = 0; c < 30; ++c) {
    Instance in = random_instance(rng, 6, {2, 3}, c % 3 == 0, true);
    in.W = first.W;
    const TS::TaskJacobian J = in.J;
    ASSERT_EQ(ts.set_jacobian(J), primap::Status::ok);
    TS fresh(J, TS::JointWeight(in.W));
    TS::JointVector q, qf;
    TS::Report rep, repf;
    const TS::TaskVector v = in.v;
    const TS::JointVector qd = in.qd, lo = in.lo, hi = in.hi;
    ASSERT_EQ(ts.map(v, qd, lo, hi, q, rep), primap::Status::ok);
    ASSERT_EQ(fresh.map(v, qd, lo, hi, qf, repf), primap::Status::ok);
    EXPECT_EQ(q, qf);
    const Reference r = reference(in.J, {2, 3}, in.W, in.v, in.qd, &in.lo, &in.hi);
    ASSERT_TRUE(r.ok);
    EXPECT_LE((q - r.q).norm(), 1e-6 * scale_of(in));
  }
}

// A level parallel to a higher one, in any units, has rank 0 and leaves q as without it.
TEST(TaskStack, ParallelLevelDetectedWhateverTheUnits) {
  std::mt19937_64 rng(14);
  for (double units : {1e-8, 1e-3, 1.0, 1e3, 1e8}) {
    const Eigen::Matrix<double, 2, 5> J1 = random_matrix(rng, 2, 5);
    const Eigen::Matrix<double, 5, 5> W =
        Eigen::Matrix<double, 5, 5>::Identity() +
        0.2 * Eigen::Matrix<double, 5, 5>(random_matrix(rng, 5, 5));
    Eigen::Matrix<double, 3, 5> J;
    J.topRows<2>() = J1;
    J.row(2) = units * (0.7 * J1.row(0) - 1.3 * J1.row(1));
    primap::TaskStack<5, 2, 1> ts(J, W);
    primap::TaskStack<5, 2> ts1(J1, W);
    const Eigen::Matrix<double, 3, 1> v(0.3, -0.2, units * 5.0);  // conflicting value
    const Eigen::Matrix<double, 5, 1> qd = random_matrix(rng, 5, 1);
    Eigen::Matrix<double, 5, 1> q, q1, lo = Eigen::Matrix<double, 5, 1>::Constant(-0.25),
                                       hi = Eigen::Matrix<double, 5, 1>::Constant(0.3);
    primap::TaskStack<5, 2, 1>::Report rep;
    primap::TaskStack<5, 2>::Report rep1;
    ASSERT_EQ(ts.map(v, qd, q, rep), primap::Status::ok);
    ASSERT_EQ(ts1.map(v.head<2>(), qd, q1, rep1), primap::Status::ok);
    EXPECT_EQ(rep.rank[1], 0) << "units " << units;
    EXPECT_LE((q - q1).norm(), 1e-12 * (1 + q1.norm())) << "units " << units;
    ASSERT_EQ(ts.map(v, qd, lo, hi, q, rep), primap::Status::ok);
    ASSERT_EQ(ts1.map(v.head<2>(), qd, lo, hi, q1, rep1), primap::Status::ok);
    EXPECT_TRUE(rep.box_active);
    EXPECT_EQ(rep.rank[1], 0) << "units " << units;
    EXPECT_LE((q - q1).norm(), 1e-10 * (1 + q1.norm())) << "units " << units;
  }
}

// Near-dependent levels: level 2's rows are combinations of level 1's plus a perturbation of
// relative size delta. delta = 1e-4 is far above the rank threshold (rank 3, taken by the QR fast
// paths: the certified QR of append_rows and the QR of E_F in build_z); delta = 1e-18 is far
// below it (rank 0, the truncating SVD path); with one row repeated exactly, one at 1e-18 and one
// new (rank 1), the zeroed rows send append_rows to the SVD. Each against the long-double
// reference, with and without the box, in units from 1e-4 to 1e4.
TEST(TaskStack, NearDependentLevelsFastAndSvdPathsAgainstReference) {
  using TS = primap::TaskStack<7, 3, 3>;
  std::mt19937_64 rng(31);
  int cases = 0, boxed = 0;
  for (double units : {1e-4, 1.0, 1e4})
    for (int kind = 0; kind < 3; ++kind)
      for (int c = 0; c < 6; ++c) {
        Instance in = random_instance(rng, 7, {3, 3}, false, c % 2 == 1);
        const MatX J1 = in.J.topRows(3);
        const double delta = kind == 0 ? 1e-4 : 1e-18;
        MatX J2 =
            units * (random_matrix(rng, 3, 3) * J1 + delta * J1.norm() * random_matrix(rng, 3, 7));
        if (kind == 2) J2.row(0) = units * (random_matrix(rng, 1, 3) * J1);  // exact repeat
        if (kind == 2) J2.row(2) = units * random_matrix(rng, 1, 7);         // new direction
        in.J.bottomRows(3) = J2;
        // Compatible values (v = J q0): the weak direction of delta = 1e-4 then needs no large
        // motion, so q stays at the scale of the box.
        in.v = in.J * (2.0 * random_matrix(rng, 7, 1));
        const TS::TaskJacobian J = in.J;
        TS ts(J, TS::JointWeight(in.W));
        const TS::TaskVector v = in.v;
        const TS::JointVector qd = in.qd, lo = in.lo, hi = in.hi;
        const double sc = scale_of(in);
        SCOPED_TRACE(::testing::Message()
                     << "units " << units << " kind " << kind << " case " << c);
        const int expected_rank = kind == 0 ? 3 : (kind == 1 ? 0 : 1);
        TS::JointVector q;
        TS::Report rep;
        ASSERT_EQ(ts.map(v, qd, q, rep), primap::Status::ok);
        EXPECT_EQ(rep.rank[1], expected_rank);
        const Reference ru = reference(in.J, {3, 3}, in.W, in.v, in.qd, nullptr, nullptr);
        ASSERT_TRUE(ru.ok);
        for (int k = 0; k < 2; ++k) EXPECT_NEAR(rep.residual[k], ru.residual[k], 1e-7 * sc);
        ASSERT_EQ(ts.map(v, qd, lo, hi, q, rep), primap::Status::ok);
        const Reference rb = reference(in.J, {3, 3}, in.W, in.v, in.qd, &in.lo, &in.hi);
        ASSERT_TRUE(rb.ok);
        EXPECT_TRUE(rep.optimal);
        if (rep.box_active) EXPECT_EQ(rep.rank[1], expected_rank);
        boxed += rep.box_active ? 1 : 0;
        ++cases;
        for (int i = 0; i < 7; ++i) {
          EXPECT_GE(q[i], lo[i]);
          EXPECT_LE(q[i], hi[i]);
        }
        for (int k = 0; k < 2; ++k) EXPECT_NEAR(rep.residual[k], rb.residual[k], 1e-7 * sc);
        EXPECT_LE((q - rb.q).norm(), 1e-6 * sc);
      }
  EXPECT_GE(boxed, cases / 2) << "too few cases with the box active";
}

// The step cap: a q inside the box that meets the finished levels, flagged in the report; the
// default cap is never reached on the sweeps above (they assert iterations < max_steps()).
TEST(TaskStack, StepCapReturnsABoxPointAndSaysSo) {
  std::mt19937_64 rng(15);
  using TS = primap::TaskStack<6, 2, 2>;
  int capped = 0;
  for (int c = 0; c < 40; ++c) {
    const Instance in = random_instance(rng, 6, {2, 2}, false, true);
    primap::TaskStackOptions<double> opt;
    TS full(TS::TaskJacobian(in.J), TS::JointWeight(in.W));
    TS::JointVector q;
    TS::Report rep;
    ASSERT_EQ(full.map(TS::TaskVector(in.v), TS::JointVector(in.qd), TS::JointVector(in.lo),
                       TS::JointVector(in.hi), q, rep),
              primap::Status::ok);
    if (rep.iterations < 3) continue;
    const TS::Report rep_full = rep;
    opt.max_steps = rep.iterations - 1;
    TS ts(TS::TaskJacobian(in.J), TS::JointWeight(in.W), opt);
    EXPECT_EQ(ts.max_steps(), rep_full.iterations - 1);
    ASSERT_EQ(ts.map(TS::TaskVector(in.v), TS::JointVector(in.qd), TS::JointVector(in.lo),
                     TS::JointVector(in.hi), q, rep),
              primap::Status::ok);
    ++capped;
    EXPECT_TRUE(rep.step_cap_hit);
    EXPECT_FALSE(rep.optimal);
    EXPECT_EQ(rep.iterations, opt.max_steps);
    EXPECT_GE(rep.capped_level, 1);
    for (int i = 0; i < 6; ++i) {
      EXPECT_GE(q[i], in.lo[i]);
      EXPECT_LE(q[i], in.hi[i]);
    }
    // Levels finished before the cap hold their optimal values.
    for (int k = 0; k + 1 < rep.capped_level && k < TS::K; ++k)
      EXPECT_NEAR(rep.residual[k], rep_full.residual[k], 1e-9 * scale_of(in));
  }
  EXPECT_GE(capped, 10);
  EXPECT_GT(TS::exact_step_bound(), 0);
}

// A 7-joint arm (Franka-Panda-like modified DH, geometric Jacobian: position, then orientation)
// at configuration k of the joint path of benchmarks/bench_task_stack.cpp (the same construction).
using ArmStack = primap::TaskStack<7, 3, 3>;

ArmStack::TaskJacobian arm_jacobian(const Eigen::Matrix<double, 7, 1>& q) {
  const double a[7] = {0, 0, 0, 0.0825, -0.0825, 0, 0.088};
  const double dd[7] = {0.333, 0, 0.316, 0, 0.384, 0, 0};
  const double al[7] = {0, -M_PI / 2, M_PI / 2, M_PI / 2, -M_PI / 2, M_PI / 2, M_PI / 2};
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  Eigen::Vector3d z[7], p[7];
  for (int i = 0; i < 7; ++i) {
    const double ca = std::cos(al[i]), sa = std::sin(al[i]), ct = std::cos(q[i]),
                 st = std::sin(q[i]);
    Eigen::Matrix4d A;
    A << ct, -st, 0, a[i], st * ca, ct * ca, -sa, -sa * dd[i], st * sa, ct * sa, ca, ca * dd[i], 0,
        0, 0, 1;
    T = T * A;
    z[i] = T.block<3, 1>(0, 2);
    p[i] = T.block<3, 1>(0, 3);
  }
  const Eigen::Vector3d pe = p[6] + z[6] * 0.107;
  ArmStack::TaskJacobian J;
  for (int i = 0; i < 7; ++i) {
    J.block<3, 1>(0, i) = z[i].cross(pe - p[i]);
    J.block<3, 1>(3, i) = z[i];
  }
  return J;
}

ArmStack::TaskJacobian arm_path_jacobian(int k) {
  Eigen::Matrix<double, 7, 1> q;
  for (int i = 0; i < 7; ++i) q[i] = 0.3 + 0.4 * std::sin(0.1 * k + i);
  q[3] = -1.5 + 0.2 * std::sin(0.1 * k);
  return arm_jacobian(q);
}

ArmStack::JointWeight arm_weight() {
  return Eigen::Matrix<double, 7, 1>(1, 1, 1, 1, 2, 2, 2).asDiagonal();
}

ArmStack::TaskVector arm_task() {
  ArmStack::TaskVector v;
  v << 0.10, -0.05, 0.08, 0.3, -0.2, 0.1;
  return v;
}

/// The benchmark's box: `frac` of each joint's unbounded speed magnitude x0, off-centre by 10 %.
void arm_box(const ArmStack::JointVector& x0, double frac, ArmStack::JointVector& lo,
             ArmStack::JointVector& hi) {
  for (int i = 0; i < 7; ++i) {
    const double m = std::abs(x0[i]) * frac + 1e-3;
    lo[i] = -0.9 * m;
    hi[i] = 1.1 * m;
  }
}

/// One bounded arm cycle against the reference: residuals within 1e-8, q within 1e-7, in the box.
void expect_arm_cycle_optimal(ArmStack& ts, const ArmStack::TaskJacobian& J,
                              const ArmStack::JointVector& qd, const ArmStack::JointVector& lo,
                              const ArmStack::JointVector& hi) {
  const ArmStack::TaskVector v = arm_task();
  ASSERT_EQ(ts.set_jacobian(J), primap::Status::ok);
  ArmStack::JointVector qb;
  ArmStack::Report rep;
  ASSERT_EQ(ts.map(v, qd, lo, hi, qb, rep), primap::Status::ok);
  EXPECT_FALSE(rep.step_cap_hit);
  EXPECT_TRUE(rep.optimal);
  for (int i = 0; i < 7; ++i) {
    EXPECT_GE(qb[i], lo[i]) << "joint " << i;
    EXPECT_LE(qb[i], hi[i]) << "joint " << i;
  }
  const VecX lov = lo, hiv = hi;
  const Reference r = reference(J, {3, 3}, arm_weight(), v, qd, &lov, &hiv);
  ASSERT_TRUE(r.ok);
  for (int l = 0; l < 2; ++l)
    EXPECT_NEAR(rep.residual[l], r.residual[l], 1e-8) << "level " << l + 1;
  EXPECT_LE((qb - r.q).norm(), 1e-7) << "\n" << qb.transpose() << "\n" << r.q.transpose();
}

// The arm along the path, with boxes that make 3 to 6 bounds active (from each configuration's
// own unbounded solution), where round-off once made a dropped bound block at once and the step
// cap was reached. Against the reference, never capped.
TEST(TaskStack, ArmPathAgainstReference) {
  const ArmStack::JointVector qd = ArmStack::JointVector::Zero();
  ArmStack ts(ArmStack::TaskJacobian::Zero(), arm_weight());
  int checked = 0;
  for (int k = 0; k < 64; k += 3) {
    const ArmStack::TaskJacobian J = arm_path_jacobian(k);
    ASSERT_EQ(ts.set_jacobian(J), primap::Status::ok);
    ArmStack::JointVector x0;
    ArmStack::Report rep;
    ASSERT_EQ(ts.map(arm_task(), qd, x0, rep), primap::Status::ok);
    for (double frac : {0.9, 0.6, 0.3}) {
      SCOPED_TRACE(::testing::Message() << "k " << k << " frac " << frac);
      ArmStack::JointVector lo, hi;
      arm_box(x0, frac, lo, hi);
      expect_arm_cycle_optimal(ts, J, qd, lo, hi);
      ++checked;
    }
  }
  EXPECT_EQ(checked, 66);
}

// Regression (docs/task-stack.md, "Dependent blockers"): the benchmark's box is set once from
// configuration 0's unbounded solution; at configuration 30 with the box at 60 % and at 30 %, a
// bound dependent on [E; I_W] blocked with alpha = 0 right after a drop at level 2, and the old
// guard ended the level there: level-2 residual 0.286339 (optimum 0.285585) and 0.340324
// (optimum 0.340024).
TEST(TaskStack, ArmDependentBlockerAfterDrop) {
  const ArmStack::JointVector qd = ArmStack::JointVector::Zero();
  ArmStack ts(arm_path_jacobian(0), arm_weight());
  ArmStack::JointVector x0;
  ArmStack::Report rep;
  ASSERT_EQ(ts.map(arm_task(), qd, x0, rep), primap::Status::ok);
  for (double frac : {0.6, 0.3}) {
    SCOPED_TRACE(::testing::Message() << "frac " << frac);
    ArmStack::JointVector lo, hi;
    arm_box(x0, frac, lo, hi);
    expect_arm_cycle_optimal(ts, arm_path_jacobian(30), qd, lo, hi);
  }
}

// All 192 bounded cycles of the benchmark (64 configurations, the box of configuration 0 at 90,
// 60 and 30 %), then 32 random configurations with random off-centre boxes (20 % to 90 %):
// against the reference.
TEST(TaskStack, ArmBenchmarkCyclesAndRandomConfigurations) {
  // Every cycle and 32 random configurations here; under a sanitizer (memory safety of the same
  // code paths, the reference enumeration ~25x slower) every 8th cycle and 8 configurations. The
  // release build runs the whole set.
  const int cycle_stride = primap_test::kHeapSanitizer ? 8 : 1;
  const int configurations = primap_test::kHeapSanitizer ? 8 : 32;
  const ArmStack::JointVector qd = ArmStack::JointVector::Zero();
  ArmStack ts(arm_path_jacobian(0), arm_weight());
  ArmStack::JointVector x0;
  ArmStack::Report rep;
  ASSERT_EQ(ts.map(arm_task(), qd, x0, rep), primap::Status::ok);
  for (double frac : {0.9, 0.6, 0.3}) {
    ArmStack::JointVector lo, hi;
    arm_box(x0, frac, lo, hi);
    for (int k = 0; k < 64; k += cycle_stride) {
      SCOPED_TRACE(::testing::Message() << "bench cycle k " << k << " frac " << frac);
      expect_arm_cycle_optimal(ts, arm_path_jacobian(k), qd, lo, hi);
    }
  }
  std::mt19937_64 rng(20261221);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int c = 0; c < configurations; ++c) {
    Eigen::Matrix<double, 7, 1> q;
    for (int i = 0; i < 7; ++i) q[i] = 2.4 * (u(rng) - 0.5);
    q[3] = -1.5 + 0.6 * (u(rng) - 0.5);
    const ArmStack::TaskJacobian J = arm_jacobian(q);
    ASSERT_EQ(ts.set_jacobian(J), primap::Status::ok);
    ASSERT_EQ(ts.map(arm_task(), qd, x0, rep), primap::Status::ok);
    ArmStack::JointVector lo, hi;
    arm_box(x0, 0.2 + 0.7 * u(rng), lo, hi);
    SCOPED_TRACE(::testing::Message() << "random configuration " << c);
    expect_arm_cycle_optimal(ts, J, qd, lo, hi);
  }
}

/// Warm start (docs/task-stack.md, "Warm start") against cold start and the reference on a
/// sequence of cycles: J, v and the box drift smoothly from a random instance (the per-cycle
/// use), with a jump to an unrelated instance every `jump` cycles (the previous working sets
/// then say nothing about the next). One warm and one cold stack see the same inputs; every
/// cycle their q agree to round-off, every `every`-th cycle both match the reference.
template <int N, int... Ms>
void warm_cold_sequence(std::uint64_t seed, int cycles, int jump, int every, bool dependent,
                        bool held) {
  using TS = primap::TaskStack<N, Ms...>;
  const std::vector<int> rows = {Ms...};
  SCOPED_TRACE(::testing::Message() << "sequence N=" << N << " seed " << seed);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  // random_instance's box, narrowed to 40 % about its centre, so that bounds other than the
  // held joints are active in most cycles (the warm path needs them).
  const auto narrow = [](Instance& x) {
    for (int i = 0; i < N; ++i) {
      if (x.lo[i] == x.hi[i]) continue;  // held
      const double c = 0.5 * (x.lo[i] + x.hi[i]), h = 0.5 * (x.hi[i] - x.lo[i]);
      x.lo[i] = c - 0.4 * h;
      x.hi[i] = c + 0.4 * h;
    }
  };
  Instance in = random_instance(rng, N, rows, dependent, held);
  narrow(in);
  primap::TaskStackOptions<double> cold_opt;
  cold_opt.warm_start = false;
  TS warm(typename TS::TaskJacobian(in.J), typename TS::JointWeight(in.W));
  TS cold(typename TS::TaskJacobian(in.J), typename TS::JointWeight(in.W), cold_opt);
  int warm_started = 0, boxed = 0, checked = 0;
  for (int c = 0; c < cycles; ++c) {
    if (c > 0 && c % jump == 0) {
      const MatX W = in.W;
      in = random_instance(rng, N, rows, dependent, held);
      narrow(in);
      in.W = W;
    } else if (c > 0) {
      // A smooth step: J, v and the bounds move by about 2 % (held joints stay held, lo <= hi).
      in.J += 0.02 * random_matrix(rng, static_cast<int>(in.J.rows()), N);
      in.v += 0.02 * random_matrix(rng, static_cast<int>(in.v.size()), 1);
      for (int i = 0; i < N; ++i) {
        const bool h = in.lo[i] == in.hi[i];
        in.lo[i] += 0.01 * g(rng);
        in.hi[i] = h ? in.lo[i] : std::max(in.lo[i], in.hi[i] + 0.01 * g(rng));
      }
    }
    SCOPED_TRACE(::testing::Message() << "N=" << N << " seed " << seed << " cycle " << c);
    const typename TS::TaskJacobian J = in.J;
    const typename TS::TaskVector v = in.v;
    const typename TS::JointVector qd = in.qd, lo = in.lo, hi = in.hi;
    ASSERT_EQ(warm.set_jacobian(J), primap::Status::ok);
    ASSERT_EQ(cold.set_jacobian(J), primap::Status::ok);
    typename TS::JointVector qw, qc;
    typename TS::Report rw, rc;
    ASSERT_EQ(warm.map(v, qd, lo, hi, qw, rw), primap::Status::ok);
    ASSERT_EQ(cold.map(v, qd, lo, hi, qc, rc), primap::Status::ok);
    EXPECT_FALSE(rc.warm_started);
    EXPECT_FALSE(rw.step_cap_hit);
    EXPECT_TRUE(rw.optimal);
    warm_started += rw.warm_started ? 1 : 0;
    boxed += rw.box_active ? 1 : 0;
    const double sc = scale_of(in);
    for (int i = 0; i < N; ++i) {
      EXPECT_GE(qw[i], lo[i]) << "joint " << i;
      EXPECT_LE(qw[i], hi[i]) << "joint " << i;
      if (lo[i] == hi[i]) {
        EXPECT_EQ(qw[i], lo[i]) << "held joint " << i;
      }
    }
    for (int k = 0; k < TS::K; ++k)
      EXPECT_NEAR(rw.residual[k], rc.residual[k], 1e-8 * sc) << "level " << k + 1;
    EXPECT_LE((qw - qc).norm(), 1e-7 * sc)
        << "\nwarm " << qw.transpose() << "\ncold " << qc.transpose();
    if (c % every == 0) {
      const Reference r = reference(in.J, rows, in.W, in.v, in.qd, &in.lo, &in.hi);
      ASSERT_TRUE(r.ok);
      EXPECT_LE((qw - r.q).norm(), 1e-6 * sc) << "warm against the reference";
      ++checked;
    }
  }
  // The sequence must exercise the warm path with the box active.
  EXPECT_GE(warm_started, cycles / 2) << "boxed " << boxed;
  EXPECT_GE(boxed, cycles / 2);
  EXPECT_GE(checked, 1);
}

TEST(TaskStack, WarmStartEqualsColdStartOnSequences) {
  warm_cold_sequence<7, 3, 3>(31, 120, 40, 6, false, false);
  warm_cold_sequence<7, 3, 3>(32, 120, 17, 6, false, true);
  warm_cold_sequence<6, 2, 2, 1>(33, 120, 25, 6, true, true);
  warm_cold_sequence<5, 3, 3>(34, 120, 30, 6, false, true);  // conflicting: 6 rows, 5 joints
  warm_cold_sequence<4, 2, 1>(35, 120, 9, 4, true, true);
}

// The warm start's state: a call inside the box, a capped call and reset_warm_start() each make
// the next bounded call start cold, and a cold start of a used stack is the path of a fresh
// stack bit for bit. On the arm, the benchmark's cycles.
TEST(TaskStack, WarmStartStateAndReset) {
  const ArmStack::JointVector qd = ArmStack::JointVector::Zero();
  ArmStack ts(arm_path_jacobian(0), arm_weight());
  ArmStack::JointVector x0, lo, hi, q, qf;
  ArmStack::Report rep, repf;
  ASSERT_EQ(ts.map(arm_task(), qd, x0, rep), primap::Status::ok);
  arm_box(x0, 0.6, lo, hi);
  ASSERT_EQ(ts.map(arm_task(), qd, lo, hi, q, rep), primap::Status::ok);
  EXPECT_TRUE(rep.box_active);
  EXPECT_FALSE(rep.warm_started);  // the first bounded call has nothing to start from
  for (int k = 1; k < 8; ++k) {
    ASSERT_EQ(ts.set_jacobian(arm_path_jacobian(k)), primap::Status::ok);
    ASSERT_EQ(ts.map(arm_task(), qd, lo, hi, q, rep), primap::Status::ok);
    EXPECT_TRUE(rep.warm_started) << "cycle " << k;
  }
  ts.reset_warm_start();
  ASSERT_EQ(ts.map(arm_task(), qd, lo, hi, q, rep), primap::Status::ok);
  EXPECT_FALSE(rep.warm_started);
  ArmStack fresh(arm_path_jacobian(7), arm_weight());
  ASSERT_EQ(fresh.map(arm_task(), qd, lo, hi, qf, repf), primap::Status::ok);
  EXPECT_EQ(q, qf);
  EXPECT_EQ(rep.iterations, repf.iterations);
  // A box that now holds the unbounded solution: the warm pass (which skips the unbounded
  // solve) still ends at it, with no bound left, so the next call is cold and takes the
  // inside-the-box fast path; a call inside the box leaves nothing to start from either.
  ArmStack::JointVector wide_lo = ArmStack::JointVector::Constant(-10.0), wide_hi = -wide_lo, qu;
  ASSERT_EQ(ts.map(arm_task(), qd, lo, hi, q, rep), primap::Status::ok);  // warm again
  ASSERT_EQ(ts.map(arm_task(), qd, qu, rep), primap::Status::ok);
  ASSERT_EQ(ts.map(arm_task(), qd, wide_lo, wide_hi, q, rep), primap::Status::ok);
  EXPECT_TRUE(rep.warm_started);
  EXPECT_TRUE(rep.box_active);
  EXPECT_EQ(rep.at_lower | rep.at_upper, 0u);
  EXPECT_LE((q - qu).norm(), 1e-12) << q.transpose() << "\n" << qu.transpose();
  ASSERT_EQ(ts.map(arm_task(), qd, wide_lo, wide_hi, q, rep), primap::Status::ok);
  EXPECT_FALSE(rep.warm_started);
  EXPECT_FALSE(rep.box_active);
  EXPECT_EQ(q, qu);
  ASSERT_EQ(ts.map(arm_task(), qd, lo, hi, q, rep), primap::Status::ok);
  EXPECT_FALSE(rep.warm_started);
  // Inputs so large that the pass overflows (a warm call has no unbounded solve to catch it
  // first): ok with a finite q in the box, or non_finite_input with q and rep untouched.
  for (double big : {1e150, 1e300}) {
    ASSERT_EQ(ts.map(arm_task(), qd, lo, hi, q, rep), primap::Status::ok);
    ASSERT_EQ(ts.map(arm_task(), qd, lo, hi, q, rep), primap::Status::ok);
    EXPECT_TRUE(rep.warm_started);
    const ArmStack::TaskVector vb = big * arm_task();
    ArmStack::JointVector qb = ArmStack::JointVector::Constant(7.0);
    ArmStack::Report rb;
    rb.iterations = -1;
    const primap::Status st = ts.map(vb, qd, lo, hi, qb, rb);
    SCOPED_TRACE(::testing::Message() << "v scaled by " << big);
    if (st == primap::Status::ok) {
      EXPECT_TRUE(qb.allFinite()) << qb.transpose();
      for (int i = 0; i < 7; ++i) {
        EXPECT_GE(qb[i], lo[i]);
        EXPECT_LE(qb[i], hi[i]);
      }
    } else {
      EXPECT_EQ(st, primap::Status::non_finite_input);
      EXPECT_EQ(qb, ArmStack::JointVector::Constant(7.0));
      EXPECT_EQ(rb.iterations, -1);
    }
  }
  // A capped call leaves no finished working sets.
  primap::TaskStackOptions<double> capped;
  capped.max_steps = 1;
  ArmStack tc(arm_path_jacobian(7), arm_weight(), capped);
  ASSERT_EQ(tc.map(arm_task(), qd, lo, hi, q, rep), primap::Status::ok);
  ASSERT_TRUE(rep.step_cap_hit);
  ASSERT_EQ(tc.map(arm_task(), qd, lo, hi, q, rep), primap::Status::ok);
  EXPECT_FALSE(rep.warm_started);
}

TEST(TaskStack, BadInputLeavesOutputsUntouched) {
  using TS = primap::TaskStack<4, 2, 1>;
  std::mt19937_64 rng(16);
  const TS::TaskJacobian J = random_matrix(rng, 3, 4);
  TS ts(J, TS::JointWeight::Identity());
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const TS::TaskVector v = TS::TaskVector::Ones();
  const TS::JointVector qd = TS::JointVector::Zero(), lo = TS::JointVector::Constant(-1),
                        hi = TS::JointVector::Constant(1);
  const TS::JointVector sentinel = TS::JointVector::Constant(42);
  TS::Report rep;
  rep.iterations = 77;
  TS::JointVector q = sentinel;
  for (double bad : {nan, inf}) {
    TS::TaskVector vb = v;
    vb[1] = bad;
    TS::JointVector qb = qd, lb = lo, hb = hi;
    qb[2] = bad;
    lb[0] = bad;
    hb[3] = bad;
    EXPECT_EQ(ts.map(vb, qd, q, rep), primap::Status::non_finite_input);
    EXPECT_EQ(ts.map(v, qb, q, rep), primap::Status::non_finite_input);
    EXPECT_EQ(ts.map(vb, qd, lo, hi, q, rep), primap::Status::non_finite_input);
    EXPECT_EQ(ts.map(v, qb, lo, hi, q, rep), primap::Status::non_finite_input);
    EXPECT_EQ(ts.map(v, qd, lb, hi, q, rep), primap::Status::non_finite_input);
    EXPECT_EQ(ts.map(v, qd, lo, hb, q, rep), primap::Status::non_finite_input);
    TS::TaskJacobian Jb = J;
    Jb(2, 1) = bad;
    EXPECT_EQ(ts.set_jacobian(Jb), primap::Status::non_finite_input);
  }
  TS::JointVector lx = lo;
  lx[1] = 2.0;  // lo > hi
  EXPECT_EQ(ts.map(v, qd, lx, hi, q, rep), primap::Status::out_of_range);
  EXPECT_EQ(q, sentinel);
  EXPECT_EQ(rep.iterations, 77);
  // The failed set_jacobian kept J: the result equals a fresh stack's.
  TS fresh(J, TS::JointWeight::Identity());
  TS::JointVector q1, q2;
  ASSERT_EQ(ts.map(v, qd, lo, hi, q1), primap::Status::ok);
  ASSERT_EQ(fresh.map(v, qd, lo, hi, q2), primap::Status::ok);
  EXPECT_EQ(q1, q2);
  EXPECT_EQ(ts.jacobian(), J);
  // Held joint: lo == hi.
  TS::JointVector lh = lo, hh = hi;
  lh[2] = hh[2] = 0.125;
  ASSERT_EQ(ts.map(v, qd, lh, hh, q1, rep), primap::Status::ok);
  EXPECT_EQ(q1[2], 0.125);
  EXPECT_TRUE((rep.at_lower >> 2) & 1u);
  EXPECT_TRUE((rep.at_upper >> 2) & 1u);
}

TEST(TaskStack, ConstructorRejectsBadConfiguration) {
  using TS = primap::TaskStack<3, 1, 1>;
  TS::TaskJacobian J = TS::TaskJacobian::Ones();
  TS::JointWeight W = TS::JointWeight::Identity();
  TS::TaskJacobian Jn = J;
  Jn(1, 2) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(primap_test::message_of([&] { TS t(Jn, W); }).find("J contains a non-finite"),
            std::string::npos);
  TS::JointWeight Ws = W;
  Ws(2, 2) = 0;
  EXPECT_NE(primap_test::message_of([&] { TS t(J, Ws); }).find("W must be nonsingular"),
            std::string::npos);
  TS::JointWeight Wn = W;
  Wn(0, 1) = std::numeric_limits<double>::infinity();
  EXPECT_NE(primap_test::message_of([&] { TS t(J, Wn); }).find("W contains a non-finite"),
            std::string::npos);
  primap::TaskStackOptions<double> bad;
  bad.max_steps = -1;
  EXPECT_NE(primap_test::message_of([&] { TS t(J, W, bad); }).find("max_steps"), std::string::npos);
}

// float instantiates and agrees with double to float accuracy.
TEST(TaskStack, FloatAgreesWithDouble) {
  std::mt19937_64 rng(17);
  const Instance in = random_instance(rng, 5, {2, 2}, false, false);
  primap::TaskStack<5, 2, 2> td(Eigen::Matrix<double, 4, 5>(in.J),
                                Eigen::Matrix<double, 5, 5>(in.W));
  primap::BasicTaskStack<float, 5, 2, 2> tf(Eigen::Matrix<double, 4, 5>(in.J).cast<float>(),
                                            Eigen::Matrix<double, 5, 5>(in.W).cast<float>());
  Eigen::Matrix<double, 5, 1> qd_;
  Eigen::Matrix<float, 5, 1> qf;
  ASSERT_EQ(td.map(Eigen::Matrix<double, 4, 1>(in.v), Eigen::Matrix<double, 5, 1>(in.qd),
                   Eigen::Matrix<double, 5, 1>(in.lo), Eigen::Matrix<double, 5, 1>(in.hi), qd_),
            primap::Status::ok);
  ASSERT_EQ(tf.map(Eigen::Matrix<double, 4, 1>(in.v).cast<float>(),
                   Eigen::Matrix<double, 5, 1>(in.qd).cast<float>(),
                   Eigen::Matrix<double, 5, 1>(in.lo).cast<float>(),
                   Eigen::Matrix<double, 5, 1>(in.hi).cast<float>(), qf),
            primap::Status::ok);
  EXPECT_LE((qf.cast<double>() - qd_).norm(), 1e-3 * (1 + qd_.norm()));
}

// No allocation in set_jacobian + map (both paths), by Eigen's guard and the process-wide
// counter; each guard is shown to fire first (tests/test_no_malloc.cpp does the same).
TEST(TaskStack, NoAllocationPerCycle) {
  EXPECT_DEATH(
      {
        Eigen::internal::set_is_malloc_allowed(false);
        Eigen::MatrixXd m(8, 8);
        m.setZero();
      },
      "is_malloc_allowed");
  long deliberate = 0;
  {
    primap_test::AllocationCounter c;
    auto* p = new double[4];
    deliberate = c.count();
    delete[] p;
  }
  using TS = primap::TaskStack<7, 3, 3>;
  std::mt19937_64 rng(18);
  const Instance a = random_instance(rng, 7, {3, 3}, false, true);
  const Instance b = random_instance(rng, 7, {3, 3}, true, true);
  TS ts(TS::TaskJacobian(a.J), TS::JointWeight(a.W));
  const TS::TaskJacobian Ja = a.J, Jb = b.J;
  const TS::TaskVector v = a.v;
  const TS::JointVector qd = a.qd, lo = a.lo, hi = a.hi;
  TS::JointVector q;
  TS::Report rep;
  int box = 0;
  Eigen::internal::set_is_malloc_allowed(false);
  long count = 0;
  {
    primap_test::AllocationCounter c;
    for (int r = 0; r < 4; ++r) {
      (void)ts.set_jacobian(r % 2 ? Jb : Ja);
      (void)ts.map(v, qd, q, rep);
      (void)ts.map(v, qd, lo, hi, q, rep);
      box += rep.box_active ? 1 : 0;
    }
    count = c.count();
  }
  Eigen::internal::set_is_malloc_allowed(true);
  EXPECT_GE(box, 1);
  PRIMAP_SKIP_WITHOUT_ALLOC_GUARD();
  EXPECT_GE(deliberate, 1);
  EXPECT_EQ(count, 0);
}

}  // namespace
