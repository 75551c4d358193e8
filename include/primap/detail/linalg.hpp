#pragma once
/// \file detail/linalg.hpp
/// Internal fixed-size / max-size linear algebra used by the mappings' (re)configuration.
/// Everything here works on Eigen types whose storage is bounded at compile time, so it never
/// touches the heap (checked by tests/test_no_malloc.cpp).

#include <Eigen/Core>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>

namespace primap::detail {

/// Default relative rank tolerance, as in LAPACK/numpy: eps * max(rows, cols).
template <typename Scalar>
constexpr Scalar default_rank_tolerance(Eigen::Index rows, Eigen::Index cols) noexcept {
  return std::numeric_limits<Scalar>::epsilon() * static_cast<Scalar>(std::max(rows, cols));
}

/// A matrix type with the same compile-time maximum size as `Rows x Cols` but a runtime number
/// of columns (used for null-space bases whose width is only known after a rank decision).
template <typename Scalar, int Rows, int MaxCols>
using DynColMatrix = Eigen::Matrix<Scalar, Rows, Eigen::Dynamic, Eigen::ColMajor, Rows, MaxCols>;

/// Singular values and rank of a matrix.
template <typename Scalar>
struct RankInfo {
  Eigen::Index rank = 0;
  Scalar sigma_max = 0;
  Scalar sigma_min = 0;  ///< smallest of the min(rows, cols) singular values
  Scalar threshold = 0;  ///< singular values at or below this count as zero
};

/// Moore-Penrose pseudo-inverse by SVD with relative truncation `rel_tol * sigma_max`.
/// `out` gets size cols x rows. Works for fixed and max-size matrices without allocation.
template <typename InMatrix, typename OutMatrix>
RankInfo<typename InMatrix::Scalar> pseudo_inverse(const InMatrix& a, OutMatrix& out,
                                                   typename InMatrix::Scalar rel_tol) noexcept {
  using Scalar = typename InMatrix::Scalar;
  using Plain = Eigen::Matrix<Scalar, InMatrix::RowsAtCompileTime, InMatrix::ColsAtCompileTime,
                              Eigen::ColMajor, InMatrix::MaxRowsAtCompileTime,
                              InMatrix::MaxColsAtCompileTime>;
  RankInfo<Scalar> info;
  out.resize(a.cols(), a.rows());
  out.setZero();
  if (a.rows() == 0 || a.cols() == 0) return info;
  Eigen::JacobiSVD<Plain> svd(a, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const auto& s = svd.singularValues();
  info.sigma_max = s(0);
  info.sigma_min = s(s.size() - 1);
  info.threshold = rel_tol * info.sigma_max;
  for (Eigen::Index i = 0; i < s.size(); ++i) {
    if (s(i) > info.threshold) {
      out.noalias() += (svd.matrixV().col(i) / s(i)) * svd.matrixU().col(i).transpose();
      ++info.rank;
    }
  }
  return info;
}

/// Rank information only.
template <typename InMatrix>
RankInfo<typename InMatrix::Scalar> rank_info(const InMatrix& a,
                                              typename InMatrix::Scalar rel_tol) noexcept {
  using Scalar = typename InMatrix::Scalar;
  using Plain = Eigen::Matrix<Scalar, InMatrix::RowsAtCompileTime, InMatrix::ColsAtCompileTime,
                              Eigen::ColMajor, InMatrix::MaxRowsAtCompileTime,
                              InMatrix::MaxColsAtCompileTime>;
  RankInfo<Scalar> info;
  if (a.rows() == 0 || a.cols() == 0) return info;
  Eigen::JacobiSVD<Plain> svd(a);
  const auto& s = svd.singularValues();
  info.sigma_max = s(0);
  info.sigma_min = s(s.size() - 1);
  info.threshold = rel_tol * info.sigma_max;
  for (Eigen::Index i = 0; i < s.size(); ++i) info.rank += (s(i) > info.threshold) ? 1 : 0;
  return info;
}

/// Pseudo-inverse of a wide or square `M x N` matrix `a` (M <= N is not required) together with an
/// orthonormal basis of its null space (`basis` gets N - rank columns, each of unit length and
/// orthogonal to the row space of `a`). One SVD serves both.
template <typename InMatrix, typename PinvMatrix, typename BasisMatrix>
RankInfo<typename InMatrix::Scalar> pinv_and_null_space(const InMatrix& a, PinvMatrix& pinv,
                                                        BasisMatrix& basis,
                                                        typename InMatrix::Scalar rel_tol) noexcept {
  using Scalar = typename InMatrix::Scalar;
  using Plain = Eigen::Matrix<Scalar, InMatrix::RowsAtCompileTime, InMatrix::ColsAtCompileTime>;
  RankInfo<Scalar> info;
  Eigen::JacobiSVD<Plain> svd(a, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const auto& s = svd.singularValues();
  info.sigma_max = s(0);
  info.sigma_min = s(s.size() - 1);
  info.threshold = rel_tol * info.sigma_max;
  pinv.setZero();
  for (Eigen::Index i = 0; i < s.size(); ++i) {
    if (s(i) > info.threshold) {
      pinv.noalias() += (svd.matrixV().col(i) / s(i)) * svd.matrixU().col(i).transpose();
      ++info.rank;
    }
  }
  // Columns rank..N-1 of V span the null space (V is orthogonal, sorted by singular value).
  const Eigen::Index n = a.cols();
  basis.resize(n, n - info.rank);
  basis = svd.matrixV().rightCols(n - info.rank);
  return info;
}

/// True when every entry is exactly zero (the paper's "W = 0" cases are exact, not approximate).
template <typename Derived>
bool is_exactly_zero(const Eigen::MatrixBase<Derived>& m) noexcept {
  return (m.array() == typename Derived::Scalar(0)).all();
}

template <typename Derived>
bool all_finite(const Eigen::MatrixBase<Derived>& m) noexcept {
  return m.allFinite();
}

}  // namespace primap::detail
