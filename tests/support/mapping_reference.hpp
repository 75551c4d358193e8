#pragma once
// Independent reference solutions of Problems 2.1 and 2.6 (docs/theory.md) with dynamic-size dense
// solvers, and seeded random instance generation, shared by the randomized mapping tests.
//
// The references solve the optimisation problems directly and never use the theorems' formulas:
//  - Problem 2.1, unique cases (2.3, 2.4): the KKT system of the equality-constrained least
//    squares problem, solved by full-pivoting LU.
//  - Problem 2.1, Theorem 2.5 (minimiser not unique): parametrise Jm q = vmd by a Householder-QR
//    null-space basis and take the minimum-norm least-squares solution by complete orthogonal
//    decomposition.
//  - Problem 2.6: the stacked least-squares problem in fs, by complete orthogonal decomposition.

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cstdint>
#include <cstdlib>
#include <random>
#include <string>

namespace primap_test {

using MatX = Eigen::MatrixXd;
using VecX = Eigen::VectorXd;

/// Seed and count shared by the randomized tests; overridable by --seed=/--count= on the test's
/// command line or PRIMAP_TEST_SEED / PRIMAP_TEST_COUNT in the environment.
struct SweepConfig {
  std::uint64_t seed = 20261213;
  int count = 1000;
};
inline SweepConfig& sweep_config() {
  static SweepConfig c;
  return c;
}
inline void parse_sweep_args(int argc, char** argv) {
  if (const char* s = std::getenv("PRIMAP_TEST_SEED")) sweep_config().seed = std::stoull(s);
  if (const char* s = std::getenv("PRIMAP_TEST_COUNT")) sweep_config().count = std::stoi(s);
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.rfind("--seed=", 0) == 0) sweep_config().seed = std::stoull(a.substr(7));
    if (a.rfind("--count=", 0) == 0) sweep_config().count = std::stoi(a.substr(8));
  }
}

/// Random matrix with singular values drawn uniformly from [smin, smax] (rows x cols).
inline MatX random_conditioned(std::mt19937_64& rng, int rows, int cols, double smin, double smax) {
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(smin, smax);
  auto orth = [&](int n) {
    MatX a(n, n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) a(i, j) = g(rng);
    Eigen::HouseholderQR<MatX> qr(a);
    return MatX(qr.householderQ());
  };
  const MatX U = orth(rows), V = orth(cols);
  MatX S = MatX::Zero(rows, cols);
  for (int i = 0; i < std::min(rows, cols); ++i) S(i, i) = u(rng);
  return U * S * V.transpose();
}

inline VecX random_vector(std::mt19937_64& rng, int n) {
  std::normal_distribution<double> g(0.0, 1.0);
  VecX v(n);
  for (int i = 0; i < n; ++i) v(i) = g(rng);
  return v;
}

/// Random nonsingular weight: alternately a positive diagonal and a full, conditioned matrix.
inline MatX random_weight(std::mt19937_64& rng, int n, bool diagonal) {
  if (diagonal) {
    std::uniform_real_distribution<double> u(0.3, 3.0);
    MatX w = MatX::Zero(n, n);
    for (int i = 0; i < n; ++i) w(i, i) = u(rng);
    return w;
  }
  return random_conditioned(rng, n, n, 0.3, 3.0);
}

/// Orthonormal null-space basis of a full-row-rank wide matrix by Householder QR of its transpose.
inline MatX qr_null_space(const MatX& a) {
  Eigen::HouseholderQR<MatX> qr(a.transpose());
  const MatX Q = qr.householderQ();
  return Q.rightCols(a.cols() - a.rows());
}

/// Problem 2.1 by the KKT system (unique cases: W1 nonsingular).
inline VecX reference_velocity_kkt(const MatX& Jm, const MatX& Js, const MatX& W1, const MatX& W2,
                                   const VecX& vmd, const VecX& vsd, const VecX& qd) {
  const int n = static_cast<int>(Jm.cols()), m1 = static_cast<int>(Jm.rows());
  const MatX H = W1.transpose() * W1 + Js.transpose() * W2.transpose() * W2 * Js;
  const VecX g = W1.transpose() * W1 * qd + Js.transpose() * W2.transpose() * W2 * vsd;
  MatX K = MatX::Zero(n + m1, n + m1);
  K.topLeftCorner(n, n) = H;
  K.topRightCorner(n, m1) = Jm.transpose();
  K.bottomLeftCorner(m1, n) = Jm;
  VecX rhs(n + m1);
  rhs << g, vmd;
  return Eigen::FullPivLU<MatX>(K).solve(rhs).head(n);
}

/// Problem 2.1, minimum-norm minimiser (valid for every case, needed for Theorem 2.5).
inline VecX reference_velocity_min_norm(const MatX& Jm, const MatX& Js, const MatX& W1,
                                        const MatX& W2, const VecX& vmd, const VecX& vsd,
                                        const VecX& qd) {
  const int n = static_cast<int>(Jm.cols());
  // Minimum-norm particular solution (orthogonal to null(Jm)): Jm^T (Jm Jm^T)^-1 vmd.
  const VecX qp = Jm.transpose() * (Jm * Jm.transpose()).ldlt().solve(vmd);
  const MatX Z = qr_null_space(Jm);
  MatX A(n + Js.rows(), Z.cols());
  A << W1 * Z, W2 * Js * Z;
  VecX b(n + Js.rows());
  b << W1 * (qd - qp), W2 * (vsd - Js * qp);
  const VecX z = Eigen::CompleteOrthogonalDecomposition<MatX>(A).solve(b);
  return qp + Z * z;
}

/// Problem 2.6: tau = Jm^T fmd + Js^T fs with fs the (minimum-norm) least-squares minimiser.
inline VecX reference_force(const MatX& Jm, const MatX& Js, const MatX& W3, const MatX& W4,
                            const VecX& fmd, const VecX& fsd, const VecX& taud) {
  const int n = static_cast<int>(Jm.cols()), m2 = static_cast<int>(Js.rows());
  MatX C(n + m2, m2);
  C << W3 * Js.transpose(), W4;
  VecX b(n + m2);
  b << W3 * (taud - Jm.transpose() * fmd), W4 * fsd;
  const VecX fs = Eigen::CompleteOrthogonalDecomposition<MatX>(C).solve(b);
  return Jm.transpose() * fmd + Js.transpose() * fs;
}

inline double rel_err(const VecX& x, const VecX& ref) {
  return (x - ref).norm() / std::max(ref.norm(), 1e-300);
}

}  // namespace primap_test
