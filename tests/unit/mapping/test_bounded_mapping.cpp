// BoundedVelocityMapping: Problem 2.1 with joint bounds, checked against an
// independent brute-force reference on random cases of several sizes, plus the fast path, locked
// and per-call fixed joints, off-centre boxes, bad input, the step bound and allocation freedom.
//
// The reference never uses the library's method:
//  - the scale s* by enumerating every vertex of {(q, s): Jm q = s vmd, lo <= q <= hi,
//    0 <= s <= 1} (at most M1 variables strictly inside their bounds, the others at a bound,
//    solved by complete orthogonal decomposition and kept when feasible): s* is the largest s of
//    a feasible vertex, and no feasible vertex means no s works;
//  - q at s* by enumerating all 3^n patterns {free, at lo, at hi} of the n unlocked joints: each
//    pattern is an equality-constrained least-squares problem (null space of Jm over the free
//    joints from a JacobiSVD, so rank-deficient patterns work too); the optimum is the feasible
//    pattern solution of least objective (it lies in the relative interior of one pattern).
// The randomized sweeps take --seed=S --count=C (or PRIMAP_TEST_SEED / PRIMAP_TEST_COUNT); count
// scales the per-size numbers of cases below (default 1000 = the numbers as written).

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <primap/hexapod.hpp>
#include <primap/primap.hpp>
#include <random>
#include <string>
#include <vector>

#include "alloc_guard.hpp"
#include "test_util.hpp"

namespace {

using namespace primap_test;
using MatX = Eigen::MatrixXd;
using VecX = Eigen::VectorXd;

// ------------------------------------------------------------------------------------------------
// Seeds and random matrices (only Eigen/Core and FullPivLU here, which keeps this file cheap to
// compile).

struct SweepConfig {
  std::uint64_t seed = 20261213;
  int count = 1000;
};
SweepConfig& sweep_config() {
  static SweepConfig c;
  return c;
}
void parse_sweep_args(int argc, char** argv) {
  if (const char* s = std::getenv("PRIMAP_TEST_SEED")) sweep_config().seed = std::stoull(s);
  if (const char* s = std::getenv("PRIMAP_TEST_COUNT")) sweep_config().count = std::stoi(s);
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.rfind("--seed=", 0) == 0) sweep_config().seed = std::stoull(a.substr(7));
    if (a.rfind("--count=", 0) == 0) sweep_config().count = std::stoi(a.substr(8));
  }
}

VecX random_vector(std::mt19937_64& rng, int n) {
  std::normal_distribution<double> g(0.0, 1.0);
  VecX v(n);
  for (int i = 0; i < n; ++i) v(i) = g(rng);
  return v;
}

/// Haar-ish random orthogonal matrix: Gram-Schmidt (twice) on Gaussian columns.
MatX random_orthogonal(std::mt19937_64& rng, int n) {
  MatX q(n, n);
  for (int j = 0; j < n; ++j) {
    VecX v = random_vector(rng, n);
    for (int pass = 0; pass < 2; ++pass)
      for (int k = 0; k < j; ++k) v -= q.col(k).dot(v) * q.col(k);
    q.col(j) = v / v.norm();
  }
  return q;
}

/// rows x cols with singular values uniform in [smin, smax].
MatX random_conditioned(std::mt19937_64& rng, int rows, int cols, double smin, double smax) {
  std::uniform_real_distribution<double> u(smin, smax);
  const MatX U = random_orthogonal(rng, rows), V = random_orthogonal(rng, cols);
  MatX S = MatX::Zero(rows, cols);
  for (int i = 0; i < std::min(rows, cols); ++i) S(i, i) = u(rng);
  return U * S * V.transpose();
}

MatX random_weight(std::mt19937_64& rng, int n, bool diagonal) {
  if (!diagonal) return random_conditioned(rng, n, n, 0.3, 3.0);
  std::uniform_real_distribution<double> u(0.3, 3.0);
  MatX w = MatX::Zero(n, n);
  for (int i = 0; i < n; ++i) w(i, i) = u(rng);
  return w;
}

/// A solution of a x = b if the system is consistent to `tol` (any shape, any rank); `kernel`
/// gets a basis of null(a) (no columns when a has full column rank).
bool solve_consistent(const MatX& a, const VecX& b, double tol, VecX& x, MatX* kernel = nullptr) {
  Eigen::FullPivLU<MatX> lu(a);
  lu.setThreshold(1e-11);
  x = lu.solve(b);
  if (!((a * x - b).norm() <= tol)) return false;
  if (kernel != nullptr) *kernel = lu.rank() < a.cols() ? MatX(lu.kernel()) : MatX(a.cols(), 0);
  return true;
}
using primap::JointMask;
using primap::Status;

// ------------------------------------------------------------------------------------------------
// Reference.

struct Case {
  MatX J, W1, W2;
  VecX vmd, vsd, qd, lo, hi;
  JointMask locked = 0;
};

struct Ref {
  bool feasible = false;
  double s = 0;
  VecX q;
  double f = 0;
};

double objective(const Case& c, int m1, const VecX& q) {
  const MatX Js = c.J.bottomRows(c.J.rows() - m1);
  return (c.W1 * (q - c.qd)).squaredNorm() + (c.W2 * (Js * q - c.vsd)).squaredNorm();
}

std::vector<int> unlocked_joints(const Case& c) {
  std::vector<int> u;
  for (int i = 0; i < c.lo.size(); ++i)
    if (((c.locked >> i) & 1u) == 0) u.push_back(i);
  return u;
}

double box_scale(const Case& c) {
  double x = 1e-300;
  for (int i : unlocked_joints(c)) x = std::max({x, std::abs(c.lo(i)), std::abs(c.hi(i))});
  return x;
}

/// Largest feasible s in [0, 1] by vertex enumeration; feasible = false when none.
double reference_scale(const Case& c, int m1, bool& feasible) {
  const std::vector<int> u = unlocked_joints(c);
  const int n = static_cast<int>(u.size()), nv = n + 1;
  MatX A(m1, nv);
  VecX lb(nv), ub(nv);
  for (int j = 0; j < n; ++j) {
    A.col(j) = c.J.topRows(m1).col(u[j]);
    lb(j) = c.lo(u[j]);
    ub(j) = c.hi(u[j]);
  }
  A.col(n) = -c.vmd;
  lb(n) = 0;
  ub(n) = 1;
  const double xs = std::max(box_scale(c), 1.0);
  const double tol_eq = 1e-10 * (A.cwiseAbs().maxCoeff() * xs + c.vmd.norm());
  const double tol_box = 1e-10 * xs;
  double best = -1;
  feasible = false;
  for (unsigned basic = 0; basic < (1u << nv); ++basic) {
    const int b = __builtin_popcount(basic);
    if (b > m1) continue;
    std::vector<int> S, Nb;
    for (int j = 0; j < nv; ++j) ((basic >> j) & 1u ? S : Nb).push_back(j);
    MatX AS(m1, b);
    for (int k = 0; k < b; ++k) AS.col(k) = A.col(S[k]);
    if (b > 0) {
      Eigen::FullPivLU<MatX> lu(AS);
      if (lu.rank() < b) continue;  // not a vertex: basic columns must be independent
    }
    for (unsigned pat = 0; pat < (1u << Nb.size()); ++pat) {
      VecX z(nv);
      for (size_t k = 0; k < Nb.size(); ++k) z(Nb[k]) = ((pat >> k) & 1u) ? ub(Nb[k]) : lb(Nb[k]);
      VecX rhs = VecX::Zero(m1);
      for (int j : Nb) rhs -= A.col(j) * z(j);
      VecX zs;
      if (b > 0) {
        if (!solve_consistent(AS, rhs, tol_eq, zs)) continue;
      } else if (rhs.norm() > tol_eq) {
        continue;
      }
      bool ok = true;
      for (int k = 0; k < b; ++k) {
        z(S[k]) = zs(k);
        ok = ok && zs(k) >= lb(S[k]) - tol_box && zs(k) <= ub(S[k]) + tol_box;
      }
      if (!ok) continue;
      feasible = true;
      best = std::max(best, std::min(z(n), 1.0));
    }
  }
  return best;
}

/// Minimiser at scale s by enumeration of the 3^n patterns.
Ref reference_solution(const Case& c, int m1, double s) {
  Ref ref;
  const std::vector<int> u = unlocked_joints(c);
  const int n = static_cast<int>(u.size()), N = static_cast<int>(c.lo.size());
  const MatX Jm = c.J.topRows(m1), Js = c.J.bottomRows(c.J.rows() - m1);
  const MatX H = c.W1.transpose() * c.W1 + Js.transpose() * c.W2.transpose() * c.W2 * Js;
  const VecX g = c.W1.transpose() * c.W1 * c.qd + Js.transpose() * c.W2.transpose() * c.W2 * c.vsd;
  const double xs = std::max(box_scale(c), 1.0);
  const double tol_eq = 1e-9 * (Jm.cwiseAbs().maxCoeff() * xs + c.vmd.norm());
  const double tol_box = 1e-9 * xs;
  int total = 1;
  for (int i = 0; i < n; ++i) total *= 3;
  ref.f = std::numeric_limits<double>::infinity();
  for (int code = 0; code < total; ++code) {
    VecX q = VecX::Zero(N);
    std::vector<int> F, X;
    int cc = code;
    for (int k = 0; k < n; ++k, cc /= 3) {
      const int st = cc % 3, j = u[k];
      if (st == 0) {
        F.push_back(j);
      } else {
        X.push_back(j);
        q(j) = st == 1 ? c.lo(j) : c.hi(j);
      }
    }
    VecX rhs = s * c.vmd - Jm * q;  // q holds the fixed joints only
    const int nf = static_cast<int>(F.size());
    if (nf == 0) {
      if (rhs.norm() > tol_eq) continue;
    } else {
      MatX JF(m1, nf), HFF(nf, nf);
      VecX gF(nf);
      for (int a = 0; a < nf; ++a) {
        JF.col(a) = Jm.col(F[a]);
        gF(a) = g(F[a]) - H.row(F[a]).dot(q);
        for (int b = 0; b < nf; ++b) HFF(a, b) = H(F[a], F[b]);
      }
      VecX qp;
      MatX Z;
      if (!solve_consistent(JF, rhs, tol_eq, qp, &Z)) continue;
      VecX qF = qp;
      if (Z.cols() > 0) {
        const MatX K = Z.transpose() * HFF * Z;
        qF += Z * Eigen::FullPivLU<MatX>(K).solve(Z.transpose() * (gF - HFF * qp));
      }
      bool ok = true;
      for (int a = 0; a < nf; ++a) {
        ok = ok && qF(a) >= c.lo(F[a]) - tol_box && qF(a) <= c.hi(F[a]) + tol_box;
        q(F[a]) = qF(a);
      }
      if (!ok) continue;
    }
    const double f = objective(c, m1, q);
    if (f < ref.f) {
      ref.f = f;
      ref.q = q;
      ref.feasible = true;
    }
  }
  return ref;
}

Ref reference(const Case& c, int m1) {
  bool feasible = false;
  const double s = reference_scale(c, m1, feasible);
  Ref ref;
  if (!feasible) return ref;
  ref = reference_solution(c, m1, s);
  ref.s = s;
  return ref;
}

// ------------------------------------------------------------------------------------------------
// Random cases.

double uniform(std::mt19937_64& rng, double a, double b) {
  return std::uniform_real_distribution<double>(a, b)(rng);
}

/// A mask of `count` joints whose removal keeps Jm of full row rank.
JointMask random_lock_mask(std::mt19937_64& rng, const MatX& Jm, int count) {
  const int n = static_cast<int>(Jm.cols());
  for (int attempt = 0; attempt < 50; ++attempt) {
    JointMask mask = 0;
    while (__builtin_popcount(mask) < count)
      mask |= JointMask{1} << std::uniform_int_distribution<int>(0, n - 1)(rng);
    MatX Jf(Jm.rows(), n - count);
    int k = 0;
    for (int j = 0; j < n; ++j)
      if (((mask >> j) & 1u) == 0) Jf.col(k++) = Jm.col(j);
    const MatX G = Jf * Jf.transpose();  // Jm over the free joints: keep it well conditioned
    Eigen::FullPivLU<MatX> lu(G);
    if (lu.rank() == Jm.rows() && lu.rcond() > 0.01) return mask;
  }
  return 0;
}

/// Kinds: 0 centred box with active bounds, 1 scaled, 2 off-centre, 3 locked joints, 4 per-call
/// fixed joints (lo == hi), 5 W2 = 0 (Theorem 2.4 inside), 6 scaled and off-centre, 7 scaled
/// with pairs of parallel columns in Jm (as the hexapod has: the scale LP is dual degenerate
/// and the optimal face at s* is more than one point).
Case random_case(std::mt19937_64& rng, int N, int M1, int M2, int kind) {
  Case c;
  c.J = random_conditioned(rng, M1 + M2, N, 0.5, 2.0);
  if (kind == 7)
    for (int j = 0; j + 1 < N - M1; j += 2)
      c.J.topRows(M1).col(j + 1) = -uniform(rng, 0.5, 2.0) * c.J.topRows(M1).col(j);
  c.W1 = random_weight(rng, N, rng() % 2 == 0);
  c.W2 = kind == 5 ? MatX::Zero(M2, M2) : random_weight(rng, M2, rng() % 2 == 0);
  c.vmd = random_vector(rng, M1);
  c.vsd = random_vector(rng, M2);
  c.qd = random_vector(rng, N) * 0.5;
  if (kind == 3 && N - M1 >= 2)
    c.locked = random_lock_mask(rng, c.J.topRows(M1), 1 + static_cast<int>(rng() % 2));
  // Unbounded solution (KKT of Problem 2.1 without bounds), to size the box.
  const MatX Jm = c.J.topRows(M1), Js = c.J.bottomRows(M2);
  MatX K = MatX::Zero(N + M1, N + M1);
  K.topLeftCorner(N, N) = c.W1.transpose() * c.W1 + Js.transpose() * c.W2.transpose() * c.W2 * Js;
  K.topRightCorner(N, M1) = Jm.transpose();
  K.bottomLeftCorner(M1, N) = Jm;
  VecX rhs(N + M1);
  rhs << c.W1.transpose() * c.W1 * c.qd + Js.transpose() * c.W2.transpose() * c.W2 * c.vsd, c.vmd;
  const VecX q0 = Eigen::FullPivLU<MatX>(K).solve(rhs).head(N);
  c.lo.resize(N);
  c.hi.resize(N);
  const double qmax = q0.cwiseAbs().maxCoeff() + 1e-3;
  for (int i = 0; i < N; ++i) {
    double w = (std::abs(q0(i)) + 0.1 * qmax) * uniform(rng, 0.3, 1.3);
    double centre = 0;
    if (kind == 2 || kind == 6) centre = uniform(rng, -1.0, 1.0) * 1.5 * w;
    c.lo(i) = centre - w;
    c.hi(i) = centre + w;
  }
  if (kind == 4) {
    const int j = static_cast<int>(rng() % N);
    const double v = uniform(rng, c.lo(j), c.hi(j)) * (rng() % 3 == 0 ? 0.0 : 1.0);
    c.lo(j) = c.hi(j) = v;
  }
  if (kind == 1 || kind == 6 || kind == 7) c.vmd *= uniform(rng, 1.5, 6.0);
  if (c.locked != 0) {
    for (int i = 0; i < N; ++i)
      if (((c.locked >> i) & 1u) != 0) {
        c.lo(i) = std::numeric_limits<double>::quiet_NaN();  // must not be read
        c.hi(i) = -7;
      }
  }
  return c;
}

// ------------------------------------------------------------------------------------------------
// Comparison.

struct SweepStats {
  int cases = 0, infeasible = 0, fast = 0, scaled = 0, scaled_vertex = 0, qp_only = 0,
      not_optimal = 0;
  int max_qp_steps = 0, max_lp_iterations = 0;
  double worst_scale_err = 0, worst_q_err = 0, worst_f_excess = 0, worst_eq_residual = 0;
  void print(const char* name) const {
    std::printf(
        "[ %s ] %d cases: %d infeasible, %d fast path, %d with bounds active at s = 1, %d scaled "
        "(%d of them a one-point face), %d not optimal; max qp steps %d, max lp iterations %d; "
        "worst |s - s_ref| %.2e, max|q - q_ref| / X %.2e, f excess %.2e, |Jm q - s vmd| / scale "
        "%.2e\n",
        name, cases, infeasible, fast, qp_only, scaled, scaled_vertex, not_optimal, max_qp_steps,
        max_lp_iterations, worst_scale_err, worst_q_err, worst_f_excess, worst_eq_residual);
  }
};

template <typename BM>
typename BM::JointVector to_fixed(const VecX& v) {
  return v.cast<typename BM::JointVector::Scalar>();
}

/// Runs bm on c, checks against the reference, accumulates the statistics.
template <typename BM>
void check_case(BM& bm, const Case& c, int M1, SweepStats& st, const std::string& what,
                double q_tol = 1e-7, double s_tol = 1e-9) {
  using JV = typename BM::JointVector;
  const Ref ref = reference(c, M1);
  JV q = JV::Constant(12345.0);
  typename BM::Report rep;
  const Status status = bm.map(c.vmd, c.vsd, c.qd, to_fixed<BM>(c.lo), to_fixed<BM>(c.hi), q, rep);
  ++st.cases;
  if (!ref.feasible) {
    ++st.infeasible;
    EXPECT_EQ(status, Status::infeasible) << what << ": the reference finds no feasible s";
    EXPECT_TRUE((q.array() == 12345.0).all()) << what << ": q changed on failure";
    return;
  }
  ASSERT_EQ(status, Status::ok) << what << ": reference s* = " << ref.s;
  st.fast += rep.fast_path ? 1 : 0;
  st.scaled += rep.scaled ? 1 : 0;
  st.scaled_vertex += (rep.scaled && rep.qp_runs == 1) ? 1 : 0;
  st.qp_only += (!rep.fast_path && !rep.scaled) ? 1 : 0;
  st.not_optimal += rep.optimal ? 0 : 1;
  st.max_qp_steps = std::max(st.max_qp_steps, rep.qp_steps);
  st.max_lp_iterations = std::max(st.max_lp_iterations, rep.lp_iterations);
  EXPECT_TRUE(rep.optimal) << what;
  EXPECT_FALSE(rep.iteration_limit_hit) << what;
  EXPECT_EQ(rep.iterations, rep.qp_steps + rep.lp_iterations) << what;
  EXPECT_LE(rep.qp_steps, bm.max_qp_steps()) << what;
  EXPECT_LE(rep.lp_iterations, bm.lp_iteration_bound()) << what;
  // Exact box, locked joints at zero.
  const int N = static_cast<int>(c.lo.size());
  for (int i = 0; i < N; ++i) {
    if (((c.locked >> i) & 1u) != 0) {
      EXPECT_EQ(q(i), 0.0) << what << ": locked joint " << i;
      continue;
    }
    EXPECT_GE(q(i), c.lo(i)) << what << " joint " << i;
    EXPECT_LE(q(i), c.hi(i)) << what << " joint " << i;
  }
  const double X = std::max(box_scale(c), 1e-12);
  const VecX qv = q.template cast<double>();
  const double scale_err = std::abs(rep.scale - ref.s);
  const double q_err = (qv - ref.q).cwiseAbs().maxCoeff() / X;
  const double f = objective(c, M1, qv);
  const double f_excess = (f - ref.f) / (1.0 + ref.f);
  const double eq = (c.J.topRows(M1) * qv - rep.scale * c.vmd).norm() /
                    (c.J.topRows(M1).cwiseAbs().maxCoeff() * X + c.vmd.norm());
  st.worst_scale_err = std::max(st.worst_scale_err, scale_err);
  st.worst_q_err = std::max(st.worst_q_err, q_err);
  st.worst_f_excess = std::max(st.worst_f_excess, f_excess);
  st.worst_eq_residual = std::max(st.worst_eq_residual, eq);
  EXPECT_LE(scale_err, s_tol) << what << ": s " << rep.scale << " vs reference " << ref.s;
  EXPECT_LE(q_err, q_tol) << what << "\nq     = " << qv.transpose()
                          << "\nq_ref = " << ref.q.transpose() << "\nscale " << rep.scale
                          << " steps " << rep.qp_steps << " lp " << rep.lp_iterations;
  EXPECT_LE(eq, 1e-9) << what;
  EXPECT_EQ(rep.scaled, rep.scale < 1.0) << what;
  if (rep.scaled) {
    EXPECT_GE(rep.limiting_joint, 0) << what;
  }
}

int scaled_count(int n) {
  return std::max(1, static_cast<int>(static_cast<long>(n) * sweep_config().count / 1000));
}

template <int N, int M1, int M2>
void random_sweep(int count, std::uint64_t salt) {
  using BM = primap::BoundedVelocityMapping<N, M1, M2>;
  std::mt19937_64 rng(sweep_config().seed ^ salt);
  SweepStats st;
  const int n = scaled_count(count);
  for (int i = 0; i < n; ++i) {
    const int kind = i % 8;
    const Case c = random_case(rng, N, M1, M2, kind);
    BM bm(c.J, c.W1, c.W2);
    if (c.locked != 0) {
      ASSERT_EQ(bm.lock_joints(c.locked), Status::ok);
    }
    char what[96];
    std::snprintf(what, sizeof what, "%d/%d/%d case %d kind %d", N, M1, M2, i, kind);
    check_case(bm, c, M1, st, what);
    if (::testing::Test::HasFatalFailure()) return;
  }
  char name[32];
  std::snprintf(name, sizeof name, "%d/%d/%d", N, M1, M2);
  st.print(name);
}

TEST(BoundedRandom, Size312) {
  random_sweep<3, 1, 2>(1600, 0x312);
}
TEST(BoundedRandom, Size624) {
  random_sweep<6, 2, 4>(800, 0x624);
}
TEST(BoundedRandom, Size733) {
  random_sweep<7, 3, 3>(240, 0x733);
}

// The hexapod's Jm has parallel columns (struts i and i + 3), so the scale LP is dual degenerate:
// at s* < 1 the feasible set is a segment, not a point, and stage 2 runs at s*.
TEST(BoundedHexapod, SymmetricAndAsymmetricBoxesAgainstReference) {
  using BM = primap::BoundedVelocityMapping<6, 2, 4>;
  const primap::CubicHexapod hex;
  std::mt19937_64 rng(sweep_config().seed ^ 0x4e8);
  SweepStats st;
  const int n = scaled_count(300);
  for (int i = 0; i < n; ++i) {
    Case c;
    c.J = hex.jacobian();
    const double wb[6] = {2, 1, 2, 1, 2, 1};
    c.W1 = MatX::Zero(6, 6);
    for (int j = 0; j < 6; ++j) c.W1(j, j) = i % 3 == 0 ? 1.0 : (i % 3 == 1 ? wb[j] : 3.0 - wb[j]);
    c.W2 = MatX::Identity(4, 4) * (i % 2 == 0 ? 0.0 : 1.0);
    const double ang = uniform(rng, 0, 2 * M_PI), amp = uniform(rng, 0.5, 8.0) * 1e-4;
    c.vmd = Eigen::Vector2d(amp * std::cos(ang), amp * std::sin(ang));
    if (i % 5 == 0) c.vmd = Eigen::Vector2d(amp, 0);  // along a symmetry axis
    c.vsd = i % 4 == 0 ? VecX::Zero(4) : VecX(random_vector(rng, 4) * 1e-5);
    c.qd = i % 4 == 1 ? VecX(random_vector(rng, 6) * 1e-5) : VecX::Zero(6);
    const double b = 1e-4 * (i % 2 == 0 ? 1.0 : uniform(rng, 0.5, 2.0));
    c.lo = VecX::Constant(6, -b);
    c.hi = VecX::Constant(6, b);
    if (i % 3 == 2)
      for (int j = 0; j < 6; ++j) c.hi(j) = b * uniform(rng, 0.3, 1.5);
    BM bm(c.J, c.W1, c.W2);
    char what[64];
    std::snprintf(what, sizeof what, "hexapod case %d", i);
    check_case(bm, c, 2, st, what);
    if (HasFatalFailure()) return;
  }
  st.print("hexapod 6/2/4");
}

// ------------------------------------------------------------------------------------------------
// Fast path, hand-solvable cases, report.

TEST(BoundedMapping, FastPathIsVelocityMappingExactly) {
  using BM = primap::BoundedVelocityMapping<6, 2, 4>;
  std::mt19937_64 rng(11);
  const MatX J = random_conditioned(rng, 6, 6, 0.5, 2.0);
  const MatX W1 = random_weight(rng, 6, true), W2 = random_weight(rng, 4, false);
  BM bm(J, W1, W2);
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector2d vmd = random_vector(rng, 2);
    const Eigen::Vector4d vsd = random_vector(rng, 4);
    const BM::JointVector qd = random_vector(rng, 6);
    const BM::JointVector q0 = bm.velocity_mapping().map(vmd, vsd, qd);
    BM::JointVector q;
    BM::Report rep;
    ASSERT_EQ(bm.map(vmd, vsd, qd, BM::JointVector::Constant(-100), BM::JointVector::Constant(100),
                     q, rep),
              Status::ok);
    EXPECT_TRUE(rep.fast_path);
    EXPECT_EQ(rep.iterations, 0);
    EXPECT_EQ(rep.scale, 1.0);
    EXPECT_TRUE((q.array() == q0.array()).all());
    // A box exactly at the unbounded solution is still the fast path, with both masks set.
    ASSERT_EQ(bm.map(vmd, vsd, qd, q0, q0, q, rep), Status::ok);
    EXPECT_TRUE(rep.fast_path);
    EXPECT_EQ(rep.at_lower, 0x3Fu);
    EXPECT_EQ(rep.at_upper, 0x3Fu);
  }
}

// J = I (N = 3, M1 = 1, M2 = 2), W1 = W2 = I: q0 = vmd on joint 0, q1,2 = (qd + vsd) / 2 unbounded.
// The problem separates per joint, so bounds just clip joints 1, 2 and scale joint 0.
TEST(BoundedMapping, SeparableCaseByHand) {
  using BM = primap::BoundedVelocityMapping<3, 1, 2>;
  BM bm(Eigen::Matrix3d::Identity(), Eigen::Matrix3d::Identity(), Eigen::Matrix2d::Identity());
  const Eigen::Matrix<double, 1, 1> vmd(2.0);
  const Eigen::Vector2d vsd(1.0, -2.0);
  const Eigen::Vector3d qd(0, 3.0, 4.0);  // joint 1 -> 2, joint 2 -> 1 unbounded
  Eigen::Vector3d q;
  BM::Report rep;
  ASSERT_EQ(
      bm.map(vmd, vsd, qd, Eigen::Vector3d(-1, -1, -0.5), Eigen::Vector3d(1, 1.5, 0.5), q, rep),
      Status::ok);
  EXPECT_DOUBLE_EQ(rep.scale, 0.5);  // joint 0 reaches only 1 of the 2 asked
  EXPECT_TRUE(rep.scaled);
  EXPECT_EQ(rep.limiting_joint, 0);
  EXPECT_EQ(rep.limiting_upper, 1u);
  EXPECT_EQ(rep.limiting_lower, 0u);
  EXPECT_DOUBLE_EQ(rep.limiting_sensitivity, 0.5);  // ds*/dhi_0 = 1 / vmd
  EXPECT_DOUBLE_EQ(q(0), 1.0);
  EXPECT_DOUBLE_EQ(q(1), 1.5);
  EXPECT_DOUBLE_EQ(q(2), 0.5);
  EXPECT_EQ(rep.at_upper, 0x7u);
  // Room for all of joint 0: not scaled, the other two still clipped.
  ASSERT_EQ(
      bm.map(vmd, vsd, qd, Eigen::Vector3d(-3, -1, -0.5), Eigen::Vector3d(3, 1.5, 0.5), q, rep),
      Status::ok);
  EXPECT_EQ(rep.scale, 1.0);
  EXPECT_FALSE(rep.scaled);
  EXPECT_DOUBLE_EQ(q(0), 2.0);
  EXPECT_DOUBLE_EQ(q(1), 1.5);
  EXPECT_DOUBLE_EQ(q(2), 0.5);
  EXPECT_EQ(rep.limiting_joint, -1);
  // Off-centre: joint 0 in [2.5, 3] cannot give s <= 1 ... so no s in [0, 1] works.
  EXPECT_EQ(
      bm.map(vmd, vsd, qd, Eigen::Vector3d(2.5, -1, -0.5), Eigen::Vector3d(3, 1.5, 0.5), q, rep),
      Status::infeasible);
  // ... but [1.5, 3] gives s = 1, and [0.4, 0.6] gives s = 0.3 (smallest box value / 2).
  ASSERT_EQ(
      bm.map(vmd, vsd, qd, Eigen::Vector3d(1.5, -1, -0.5), Eigen::Vector3d(3, 1.5, 0.5), q, rep),
      Status::ok);
  EXPECT_EQ(rep.scale, 1.0);
  ASSERT_EQ(
      bm.map(vmd, vsd, qd, Eigen::Vector3d(0.4, -1, -0.5), Eigen::Vector3d(0.6, 1.5, 0.5), q, rep),
      Status::ok);
  EXPECT_NEAR(rep.scale, 0.3, 1e-15);
  EXPECT_NEAR(q(0), 0.6, 1e-15);
}

// ------------------------------------------------------------------------------------------------
// Bad input and configuration errors.

TEST(BoundedMapping, BadInputLeavesOutputUntouched) {
  using BM = primap::BoundedVelocityMapping<6, 2, 4>;
  std::mt19937_64 rng(12);
  const MatX J = random_conditioned(rng, 6, 6, 0.5, 2.0);
  BM bm(J, MatX::Identity(6, 6), MatX::Zero(4, 4));
  const double nan = std::numeric_limits<double>::quiet_NaN(),
               inf = std::numeric_limits<double>::infinity();
  const Eigen::Vector2d vmd(0.1, 0.2);
  const Eigen::Vector4d vsd = Eigen::Vector4d::Zero();
  const BM::JointVector qd = BM::JointVector::Zero(), lo = BM::JointVector::Constant(-1),
                        hi = BM::JointVector::Constant(1);
  const BM::JointVector sentinel = BM::JointVector::Constant(42);
  BM::JointVector q = sentinel;
  BM::Report rep;
  rep.iterations = -77;
  auto untouched = [&] { return (q.array() == 42).all() && rep.iterations == -77; };
  for (double bad : {nan, inf, -inf}) {
    Eigen::Vector2d v = vmd;
    v(1) = bad;
    EXPECT_EQ(bm.map(v, vsd, qd, lo, hi, q, rep), Status::non_finite_input);
    Eigen::Vector4d s = vsd;
    s(2) = bad;
    EXPECT_EQ(bm.map(vmd, s, qd, lo, hi, q, rep), Status::non_finite_input);
    BM::JointVector x = qd;
    x(3) = bad;
    EXPECT_EQ(bm.map(vmd, vsd, x, lo, hi, q, rep), Status::non_finite_input);
    x = lo;
    x(4) = bad;
    EXPECT_EQ(bm.map(vmd, vsd, qd, x, hi, q, rep), Status::non_finite_input);
    x = hi;
    x(0) = bad;
    EXPECT_EQ(bm.map(vmd, vsd, qd, lo, x, q, rep), Status::non_finite_input);
    EXPECT_TRUE(untouched());
  }
  BM::JointVector swapped = lo;
  swapped(2) = 2;  // lo_2 > hi_2
  EXPECT_EQ(bm.map(vmd, vsd, qd, swapped, hi, q, rep), Status::out_of_range);
  // Every joint pinned at 1: Jm q = Jm 1 is almost surely not parallel to vmd.
  EXPECT_EQ(bm.map(vmd, vsd, qd, hi, hi, q, rep), Status::infeasible);
  // A box strictly on one side of a hyperplane through 0 that vmd points away from.
  const Eigen::Matrix<double, 2, 6> Jm = J.topRows<2>();
  BM::JointVector a, b;
  const Eigen::RowVector2d yv(-vmd(0), -vmd(1));
  for (int i = 0; i < 6; ++i) {
    const double dir = (yv * Jm.col(i))(0) >= 0 ? 1.0 : -1.0;  // y^T Jm q > 0 on the box
    a(i) = dir > 0 ? 0.5 : -1.0;
    b(i) = dir > 0 ? 1.0 : -0.5;
  }
  EXPECT_EQ(bm.map(vmd, vsd, qd, a, b, q, rep), Status::infeasible);
  EXPECT_TRUE(untouched());
  // Locked joints' bounds are not read, even when NaN or inverted.
  ASSERT_EQ(bm.lock_joints(0x1), Status::ok);
  BM::JointVector lo2 = lo, hi2 = hi;
  lo2(0) = nan;
  hi2(0) = -5;
  EXPECT_EQ(bm.map(vmd, vsd, qd, lo2, hi2, q, rep), Status::ok);
  EXPECT_EQ(q(0), 0.0);
}

TEST(BoundedMapping, ConfigurationErrors) {
  using BM = primap::BoundedVelocityMapping<6, 2, 4>;
  std::mt19937_64 rng(13);
  const MatX J = random_conditioned(rng, 6, 6, 0.5, 2.0);
  EXPECT_NE(message_of([&] {
              BM bm(J, MatX::Zero(6, 6), MatX::Identity(4, 4));
            }).find("W1 must be nonsingular"),
            std::string::npos);
  EXPECT_NE(message_of([&] {
              BM::TaskJacobian bad = J;
              bad.row(1) = bad.row(0);
              BM bm(bad, MatX::Identity(6, 6), MatX::Zero(4, 4));
            }).find("full row rank"),
            std::string::npos);
  EXPECT_NE(message_of([&] {
              primap::BoundedOptions<double> o;
              o.max_qp_steps = -1;
              BM bm(J, MatX::Identity(6, 6), MatX::Zero(4, 4), o);
            }).find("options"),
            std::string::npos);
  BM bm(J, MatX::Identity(6, 6), MatX::Zero(4, 4));
  const BM::JointMatrix p_before = bm.reduced_inverse_hessian();
  EXPECT_EQ(bm.set_weights(MatX::Zero(6, 6), MatX::Identity(4, 4)), Status::singular_weight);
  BM::JointWeight sing = BM::JointWeight::Identity();
  sing(3, 3) = 0;
  EXPECT_EQ(bm.set_weights(sing, MatX::Zero(4, 4)), Status::singular_weight);
  EXPECT_EQ(bm.lock_joints(0x3F), Status::rank_deficient_major);
  EXPECT_EQ(bm.lock_joints(1u << 6), Status::out_of_range);
  EXPECT_TRUE((bm.reduced_inverse_hessian().array() == p_before.array()).all());
  EXPECT_EQ(bm.locked_joints(), 0u);
}

// set_weights / set_jacobian / lock_joints give what a freshly constructed object gives.
TEST(BoundedMapping, ReconfigurationMatchesFreshObject) {
  using BM = primap::BoundedVelocityMapping<6, 2, 4>;
  std::mt19937_64 rng(14);
  for (int i = 0; i < 30; ++i) {
    const Case c1 = random_case(rng, 6, 2, 4, 0);
    Case c2 = random_case(rng, 6, 2, 4, i % 2 == 0 ? 0 : 1);
    BM bm(c1.J, c1.W1, c1.W2);
    ASSERT_EQ(bm.set_weights(c2.W1, c2.W2), Status::ok);
    ASSERT_EQ(bm.set_jacobian(c2.J), Status::ok);
    const JointMask mask = random_lock_mask(rng, c2.J.topRows(2), 1);
    ASSERT_EQ(bm.lock_joints(mask), Status::ok);
    BM fresh(c2.J, c2.W1, c2.W2);
    ASSERT_EQ(fresh.lock_joints(mask), Status::ok);
    BM::JointVector q1, q2;
    ASSERT_EQ(bm.map(c2.vmd, c2.vsd, c2.qd, c2.lo, c2.hi, q1), Status::ok);
    ASSERT_EQ(fresh.map(c2.vmd, c2.vsd, c2.qd, c2.lo, c2.hi, q2), Status::ok);
    EXPECT_LE((q1 - q2).cwiseAbs().maxCoeff(), 1e-12 * (1 + q2.cwiseAbs().maxCoeff())) << i;
    c2.locked = mask;
    SweepStats st;
    check_case(bm, c2, 2, st, "reconfigured " + std::to_string(i));
    // Unlocking again restores the full problem.
    ASSERT_EQ(bm.lock_joints(0), Status::ok);
    c2.locked = 0;
    check_case(bm, c2, 2, st, "unlocked " + std::to_string(i));
  }
}

// ------------------------------------------------------------------------------------------------
// The step bound.

TEST(BoundedMapping, StatedBounds) {
  using BM = primap::BoundedVelocityMapping<6, 2, 4>;
  BM bm(BM::TaskJacobian::Identity(), BM::JointWeight::Identity(), BM::SecondaryWeight::Zero());
  EXPECT_EQ(bm.max_qp_steps(), 28);
  EXPECT_EQ(bm.lp_iteration_bound(), 35);  // C(9, 2) - 1
  // (k + 1) sum_{a <= k} C(6, a) 2^a with k = 4: 5 (1 + 12 + 60 + 160 + 240).
  EXPECT_EQ(bm.qp_exact_step_bound(), 5 * 473);
  ASSERT_EQ(bm.lock_joints(0x4), Status::ok);
  EXPECT_EQ(bm.lp_iteration_bound(), 27);  // C(8, 2) - 1
  EXPECT_EQ(bm.qp_exact_step_bound(), 4 * (1 + 10 + 40 + 80));
}

// With a cap of s steps, a call that needs more returns Status::ok, a feasible q with the right
// scale, iteration_limit_hit and optimal = false; and the stated work is never exceeded.
TEST(BoundedMapping, StepCapReturnsFeasibleFlaggedResult) {
  constexpr int N = 7, M1 = 3, M2 = 3;
  using BM = primap::BoundedVelocityMapping<N, M1, M2>;
  std::mt19937_64 rng(15);
  int hit = 0;
  for (int i = 0; i < 200; ++i) {
    const Case c = random_case(rng, N, M1, M2, i % 3 == 0 ? 1 : 0);
    const Ref ref = reference(c, M1);
    ASSERT_TRUE(ref.feasible);
    for (int cap : {1, 2, 3}) {
      primap::BoundedOptions<double> o;
      o.max_qp_steps = cap;
      BM bm(c.J, c.W1, c.W2, o);
      BM::JointVector q;
      BM::Report rep;
      ASSERT_EQ(bm.map(c.vmd, c.vsd, c.qd, c.lo, c.hi, q, rep), Status::ok);
      EXPECT_LE(rep.qp_steps, cap);
      EXPECT_LE(rep.lp_iterations, bm.lp_iteration_bound());
      EXPECT_NEAR(rep.scale, ref.s, 1e-9);
      for (int j = 0; j < N; ++j) {
        EXPECT_GE(q(j), c.lo(j));
        EXPECT_LE(q(j), c.hi(j));
      }
      const VecX qv = q;
      EXPECT_LE((c.J.topRows(M1) * qv - rep.scale * c.vmd).norm(), 1e-9 * (1 + c.vmd.norm()));
      const double f = objective(c, M1, qv);
      EXPECT_GE(f, ref.f * (1 - 1e-9) - 1e-12);
      if (rep.iteration_limit_hit) {
        ++hit;
        EXPECT_FALSE(rep.optimal);
        EXPECT_EQ(rep.qp_steps, cap);
      } else {
        EXPECT_TRUE(rep.optimal);
        EXPECT_LE((qv - ref.q).cwiseAbs().maxCoeff(), 1e-7 * box_scale(c));
      }
    }
  }
  EXPECT_GT(hit, 50) << "the cap was hardly ever reached: the test does not test it";
}

// ------------------------------------------------------------------------------------------------
// Allocation freedom: the process-wide counter of alloc_guard.hpp (malloc, calloc, realloc and
// every operator new, so Eigen's heap too), first shown to fire.

TEST(BoundedNoMalloc, CounterFiresOnDeliberateAllocation) {
  PRIMAP_SKIP_WITHOUT_ALLOC_GUARD();
  long n_new = 0, n_malloc = 0;
  {
    AllocationCounter counter;
    auto* p = new double[16];
    n_new = counter.count();
    delete[] p;
  }
  {
    AllocationCounter counter;
    void* p = std::malloc(64);
    n_malloc = counter.count();
    std::free(p);
  }
  EXPECT_GE(n_new, 1);
  EXPECT_GE(n_malloc, 1);  // Eigen's heap goes through malloc: the counter sees it too
}

TEST(BoundedNoMalloc, EveryPathAndReconfiguration) {
  using BM = primap::BoundedVelocityMapping<6, 2, 4>;
  const primap::CubicHexapod hex;
  const BM::JointWeight wb = Eigen::Matrix<double, 6, 1>(2, 1, 2, 1, 2, 1).asDiagonal();
  BM bm(hex.jacobian(), wb, BM::SecondaryWeight::Zero());
  primap::BoundedOptions<double> capped;
  capped.max_qp_steps = 1;
  BM bm_capped(hex.jacobian(), wb, BM::SecondaryWeight::Identity(), capped);
  const BM::JointVector lo = BM::JointVector::Constant(-3e-5), hi = BM::JointVector::Constant(3e-5);
  const BM::JointVector wide = BM::JointVector::Constant(1.0);
  const Eigen::Vector4d vsd(1e-6, 0, -1e-6, 2e-6);
  const BM::JointVector qd = BM::JointVector::Zero();
  BM::JointVector q;
  BM::Report rep;
  bool seen_fast = false, seen_qp = false, seen_scaled = false, seen_cap = false;
  long count = 0;
  {
    AllocationCounter counter;
    for (int k = 0; k < 8; ++k) {
      const double amp = 4e-5 * (k + 1);
      const Eigen::Vector2d vmd(amp * std::cos(0.7 * k), amp * std::sin(0.7 * k));
      (void)bm.map(vmd, vsd, qd, -wide, wide, q, rep);
      seen_fast = seen_fast || rep.fast_path;
      (void)bm.map(vmd, vsd, qd, lo, hi, q, rep);
      seen_qp = seen_qp || (!rep.fast_path && !rep.scaled);
      seen_scaled = seen_scaled || rep.scaled;
      (void)bm_capped.map(vmd, vsd, qd, lo, hi, q, rep);
      seen_cap = seen_cap || rep.iteration_limit_hit;
      (void)bm.map(vmd, vsd, qd, hi, lo, q, rep);  // error path
    }
    (void)bm.lock_joints(0x1);
    (void)bm.map(Eigen::Vector2d(1e-4, 0), vsd, qd, lo, hi, q, rep);
    (void)bm.lock_joints(0);
    (void)bm.set_weights(BM::JointWeight::Identity(), BM::SecondaryWeight::Identity());
    (void)bm.set_weights(BM::JointWeight::Zero(), BM::SecondaryWeight::Identity());  // rejected
    (void)bm.set_jacobian(hex.jacobian());
    count = counter.count();
  }
  EXPECT_TRUE(seen_fast && seen_qp && seen_scaled && seen_cap)
      << seen_fast << seen_qp << seen_scaled << seen_cap;
  PRIMAP_SKIP_WITHOUT_ALLOC_GUARD();
  EXPECT_EQ(count, 0);
}

// ------------------------------------------------------------------------------------------------
// float.

TEST(BoundedFloat, Smoke624) {
  using BMf = primap::BoundedVelocityMapping<6, 2, 4, float>;
  std::mt19937_64 rng(16);
  SweepStats st;
  for (int i = 0; i < 60; ++i) {
    const Case c = random_case(rng, 6, 2, 4, i % 4);
    BMf bm(c.J.cast<float>(), c.W1.cast<float>(), c.W2.cast<float>());
    if (c.locked != 0) {
      ASSERT_EQ(bm.lock_joints(c.locked), Status::ok);
    }
    const Ref ref = reference(c, 2);
    BMf::JointVector q;
    BMf::Report rep;
    const Status s = bm.map(c.vmd.cast<float>(), c.vsd.cast<float>(), c.qd.cast<float>(),
                            c.lo.cast<float>(), c.hi.cast<float>(), q, rep);
    if (!ref.feasible) continue;
    ASSERT_EQ(s, Status::ok) << i;
    const double X = box_scale(c);
    for (int j = 0; j < 6; ++j) {
      if (((c.locked >> j) & 1u) != 0) continue;
      EXPECT_GE(q(j), static_cast<float>(c.lo(j)));
      EXPECT_LE(q(j), static_cast<float>(c.hi(j)));
    }
    EXPECT_NEAR(rep.scale, ref.s, 2e-4) << i;
    EXPECT_LE((q.cast<double>() - ref.q).cwiseAbs().maxCoeff(), 2e-3 * X) << i;
  }
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  parse_sweep_args(argc, argv);
  return RUN_ALL_TESTS();
}
