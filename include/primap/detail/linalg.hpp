#pragma once
/// \file detail/linalg.hpp
/// Internal linear algebra used by the mappings' (re)configuration.
///
/// Every decomposition runs on one square work type per mapping, `Work<Scalar, K>` (runtime size,
/// compile-time maximum K x K, so it lives on the stack and never touches the heap), and every
/// matrix is zero-padded to square before its SVD. Padding adds only exact zero singular values,
/// so pseudo-inverses, ranks and null spaces are unchanged, and one JacobiSVD without QR
/// preconditioner serves all shapes: this keeps compile times and code size small across the many
/// size combinations a user may instantiate.

#include <Eigen/Core>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>

namespace primap::detail {

template <typename Scalar, int K>
using Work = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, K, K>;

/// A matrix with `Rows` rows and a runtime number of columns, at most `MaxCols` (null-space
/// bases, whose width is known only after a rank decision).
/// (Eigen requires a compile-time row vector to be row-major.)
template <typename Scalar, int Rows, int MaxCols>
using DynColMatrix = Eigen::Matrix<Scalar, Rows, Eigen::Dynamic,
                                   Rows == 1 ? Eigen::RowMajor : Eigen::ColMajor, Rows, MaxCols>;

/// Default relative rank tolerance, as in LAPACK/numpy: eps * max(rows, cols).
template <typename Scalar>
constexpr Scalar default_rank_tolerance(Eigen::Index rows, Eigen::Index cols) noexcept {
  return std::numeric_limits<Scalar>::epsilon() * static_cast<Scalar>(std::max(rows, cols));
}

/// Singular values and rank of a matrix.
template <typename Scalar>
struct RankInfo {
  Eigen::Index rank = 0;
  Scalar sigma_max = 0;
  Scalar sigma_min = 0;  ///< smallest of the min(rows, cols) singular values of the unpadded matrix
  Scalar threshold = 0;  ///< singular values at or below this count as zero
};

/// SVD of `a` zero-padded to a square n x n, n = max(rows, cols) <= K.
template <int K, typename InMatrix>
Eigen::JacobiSVD<Work<typename InMatrix::Scalar, K>, Eigen::NoQRPreconditioner> padded_svd(
    const InMatrix& a, bool vectors) noexcept {
  using Scalar = typename InMatrix::Scalar;
  static_assert(InMatrix::MaxRowsAtCompileTime <= K && InMatrix::MaxColsAtCompileTime <= K,
                "primap::detail: work size K too small for this matrix");
  const Eigen::Index n = std::max(a.rows(), a.cols());
  Work<Scalar, K> w = Work<Scalar, K>::Zero(n, n);
  w.topLeftCorner(a.rows(), a.cols()) = a;
  const unsigned opts = vectors ? (Eigen::ComputeFullU | Eigen::ComputeFullV) : 0u;
  return Eigen::JacobiSVD<Work<Scalar, K>, Eigen::NoQRPreconditioner>(w, opts);
}

template <typename Svd, typename Scalar>
RankInfo<Scalar> rank_of(const Svd& svd, Eigen::Index min_dim, Scalar rel_tol) noexcept {
  RankInfo<Scalar> info;
  const auto& s = svd.singularValues();
  info.sigma_max = s(0);
  info.sigma_min = s(min_dim - 1);
  info.threshold = rel_tol * info.sigma_max;
  for (Eigen::Index i = 0; i < min_dim; ++i) info.rank += (s(i) > info.threshold) ? 1 : 0;
  return info;
}

/// Moore-Penrose pseudo-inverse by SVD with relative truncation `rel_tol * sigma_max`.
/// `out` is resized to cols x rows (fixed or max-size types: no allocation).
template <int K, typename InMatrix, typename OutMatrix>
RankInfo<typename InMatrix::Scalar> pseudo_inverse(const InMatrix& a, OutMatrix& out,
                                                   typename InMatrix::Scalar rel_tol) noexcept {
  using Scalar = typename InMatrix::Scalar;
  out.resize(a.cols(), a.rows());
  out.setZero();
  if (a.rows() == 0 || a.cols() == 0) return RankInfo<Scalar>{};
  const auto svd = padded_svd<K>(a, true);
  const auto info = rank_of(svd, std::min(a.rows(), a.cols()), rel_tol);
  const auto& s = svd.singularValues();
  for (Eigen::Index i = 0; i < info.rank; ++i)
    out.noalias() += (svd.matrixV().col(i).head(a.cols()) / s(i)) *
                     svd.matrixU().col(i).head(a.rows()).transpose();
  return info;
}

/// Pseudo-inverse of a tall matrix (rows >= cols) expected to have full column rank, by
/// Householder QR: a = Q R, a+ = R^-1 Q1^T (Q1: the first cols columns of Q). Backward stable
/// like the SVD route and several times cheaper for the small sizes here. Returns false, with
/// `out` unspecified, when R's diagonal does not confirm full column rank (min |R_ii| <=
/// rel_tol * max |R_ii|) or the result is not finite: the caller then uses pseudo_inverse(),
/// which truncates. With full column rank both give the same a+ up to rounding.
template <typename InMatrix, typename OutMatrix>
bool full_column_rank_pseudo_inverse(const InMatrix& a, OutMatrix& out,
                                     typename InMatrix::Scalar rel_tol) noexcept {
  using Scalar = typename InMatrix::Scalar;
  using Tall = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor,
                             InMatrix::MaxRowsAtCompileTime, InMatrix::MaxColsAtCompileTime>;
  using Square = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor,
                               InMatrix::MaxRowsAtCompileTime, InMatrix::MaxRowsAtCompileTime>;
  const Eigen::Index m = a.rows();
  const Eigen::Index n = a.cols();
  out.resize(n, m);
  if (n == 0) return true;
  if (m < n) return false;
  const Eigen::HouseholderQR<Tall> qr(a);
  const auto r = qr.matrixQR().topLeftCorner(n, n);
  const Scalar rmax = r.diagonal().cwiseAbs().maxCoeff();
  const Scalar rmin = r.diagonal().cwiseAbs().minCoeff();
  if (!(rmin > rel_tol * rmax)) return false;
  Square q = Square::Identity(m, m);
  q.applyOnTheLeft(qr.householderQ());
  out = q.leftCols(n).transpose();
  r.template triangularView<Eigen::Upper>().solveInPlace(out);
  return out.allFinite();
}

/// Rank information only.
template <int K, typename InMatrix>
RankInfo<typename InMatrix::Scalar> rank_info(const InMatrix& a,
                                              typename InMatrix::Scalar rel_tol) noexcept {
  using Scalar = typename InMatrix::Scalar;
  if (a.rows() == 0 || a.cols() == 0) return RankInfo<Scalar>{};
  // A square diagonal matrix (the usual weight) has singular values |a_ii|: no SVD needed.
  if (a.rows() == a.cols()) {
    bool diagonal = true;
    for (Eigen::Index j = 0; j < a.cols() && diagonal; ++j)
      for (Eigen::Index i = 0; i < a.rows(); ++i)
        if (i != j && a(i, j) != Scalar(0)) {
          diagonal = false;
          break;
        }
    if (diagonal) {
      RankInfo<Scalar> info;
      const auto d = a.diagonal().cwiseAbs();
      info.sigma_max = d.maxCoeff();
      info.sigma_min = d.minCoeff();
      info.threshold = rel_tol * info.sigma_max;
      for (Eigen::Index i = 0; i < d.size(); ++i) info.rank += (d(i) > info.threshold) ? 1 : 0;
      return info;
    }
  }
  return rank_of(padded_svd<K>(a, false), std::min(a.rows(), a.cols()), rel_tol);
}

/// Pseudo-inverse of an `M x N` matrix (M <= N) and an orthonormal basis of its null space:
/// `basis` gets N - rank columns of unit length, orthogonal to the row space. One SVD serves both.
template <int K, typename InMatrix, typename PinvMatrix, typename BasisMatrix>
RankInfo<typename InMatrix::Scalar> pinv_and_null_space(const InMatrix& a, PinvMatrix& pinv,
                                                        BasisMatrix& basis,
                                                        typename InMatrix::Scalar rel_tol) noexcept {
  const auto svd = padded_svd<K>(a, true);
  const auto info = rank_of(svd, std::min(a.rows(), a.cols()), rel_tol);
  const auto& s = svd.singularValues();
  pinv.setZero();
  for (Eigen::Index i = 0; i < info.rank; ++i)
    pinv.noalias() += (svd.matrixV().col(i).head(a.cols()) / s(i)) *
                      svd.matrixU().col(i).head(a.rows()).transpose();
  // Padding rows are zero, so V's first N rows and columns rank..N-1 (zero singular values,
  // sorted last) span null(a); with a.rows() <= a.cols() the padded matrix is N x N.
  const Eigen::Index n = a.cols();
  basis.resize(n, n - info.rank);
  basis = svd.matrixV().block(0, info.rank, n, n - info.rank);
  return info;
}

/// True when every entry is exactly zero (the paper's "W = 0" cases are exact, not approximate).
template <typename Derived>
bool is_exactly_zero(const Eigen::MatrixBase<Derived>& m) noexcept {
  return (m.array() == typename Derived::Scalar(0)).all();
}

}  // namespace primap::detail
