#pragma once
/// \file mapping_common.hpp
/// Types shared by VelocityMapping and ForceMapping.

#include <Eigen/Core>

#include <cstdio>
#include <string>

#include "primap/detail/linalg.hpp"
#include "primap/status.hpp"

namespace primap {

/// Which theorem of the paper (Section 2; theorems.md) a mapping's weights select.
enum class SolutionCase : int {
  theorem_2_3,  ///< Problem 2.1, W1 and W2 nonsingular
  theorem_2_4,  ///< Problem 2.1, W1 nonsingular, W2 = 0
  theorem_2_5,  ///< Problem 2.1, W1 = 0, W2 nonsingular (minimum-norm solution)
  theorem_2_7,  ///< Problem 2.6, W3 and W4 nonsingular
  theorem_2_8,  ///< Problem 2.6, W3 nonsingular, W4 = 0
  theorem_2_9,  ///< Problem 2.6, W3 = 0, W4 nonsingular, Js of full row rank
};

constexpr const char* to_string(SolutionCase c) noexcept {
  switch (c) {
    case SolutionCase::theorem_2_3: return "Theorem 2.3";
    case SolutionCase::theorem_2_4: return "Theorem 2.4";
    case SolutionCase::theorem_2_5: return "Theorem 2.5";
    case SolutionCase::theorem_2_7: return "Theorem 2.7";
    case SolutionCase::theorem_2_8: return "Theorem 2.8";
    case SolutionCase::theorem_2_9: return "Theorem 2.9";
  }
  return "unknown";
}

/// What to do when the major Jacobian Jm lacks full row rank (a singular configuration).
enum class RankPolicy : int {
  reject,         ///< default: construction throws, set_weights returns rank_deficient_major
  least_squares,  ///< the paper's fallback: track the MDOF in the least-squares sense
                  ///< (minimise ||Jm q - vmd||), optimise the secondary goal over all such q
};

/// Options of a mapping, fixed at construction.
template <typename Scalar>
struct MappingOptions {
  RankPolicy rank_policy = RankPolicy::reject;
  /// Relative tolerance for rank and singularity decisions: a singular value s counts as zero
  /// when s <= tolerance * s_max. 0 selects eps * max(rows, cols) of the matrix concerned.
  Scalar rank_tolerance = Scalar(0);
};

namespace detail {

/// Diagnostic of a failed (re)configuration; numbers only so it can be filled without allocating.
struct Diagnostic {
  Status status = Status::ok;
  const char* what = "";  ///< static text naming the offending input
  long rank = 0;
  long rows = 0;
  double sigma_min = 0;
  double threshold = 0;
};

inline std::string format_diagnostic(const char* who, const Diagnostic& d) {
  char buf[512];
  switch (d.status) {
    case Status::non_finite_input:
      std::snprintf(buf, sizeof buf, "%s: %s contains a non-finite entry (NaN or Inf)", who,
                    d.what);
      break;
    case Status::singular_weight:
      std::snprintf(buf, sizeof buf,
                    "%s: weight %s is singular but not zero (smallest singular value %.3g, "
                    "tolerance %.3g); the theorems need each weight nonsingular or exactly zero",
                    who, d.what, d.sigma_min, d.threshold);
      break;
    case Status::all_weights_zero:
      std::snprintf(buf, sizeof buf, "%s: %s are both zero, so the problem has no objective", who,
                    d.what);
      break;
    case Status::rank_deficient_major:
      std::snprintf(buf, sizeof buf,
                    "%s: %s does not have full row rank: rank %ld of %ld, smallest singular value "
                    "%.3g (tolerance %.3g); choose RankPolicy::least_squares to accept it",
                    who, d.what, d.rank, d.rows, d.sigma_min, d.threshold);
      break;
    case Status::rank_deficient_secondary:
      std::snprintf(buf, sizeof buf,
                    "%s: %s does not have full row rank (rank %ld of %ld, smallest singular "
                    "value %.3g, tolerance %.3g), which Theorem 2.9 requires",
                    who, d.what, d.rank, d.rows, d.sigma_min, d.threshold);
      break;
    default:
      std::snprintf(buf, sizeof buf, "%s: %s: %s", who, d.what, to_string(d.status));
  }
  return std::string(buf);
}

/// Classification of a square weight: exactly zero, nonsingular, or neither (error).
enum class WeightKind { zero, nonsingular, invalid };

template <int K, typename Matrix>
WeightKind classify_weight(const Matrix& w, typename Matrix::Scalar tol, const char* name,
                           Diagnostic& d) noexcept {
  if (!w.allFinite()) {
    d = Diagnostic{Status::non_finite_input, name};
    return WeightKind::invalid;
  }
  if (is_exactly_zero(w)) return WeightKind::zero;
  const auto tol_used = tol > 0 ? tol : default_rank_tolerance<typename Matrix::Scalar>(w.rows(), w.cols());
  const auto info = rank_info<K>(w, tol_used);
  if (info.rank < w.rows()) {
    d = Diagnostic{Status::singular_weight, name, static_cast<long>(info.rank),
                   static_cast<long>(w.rows()), static_cast<double>(info.sigma_min),
                   static_cast<double>(info.threshold)};
    return WeightKind::invalid;
  }
  return WeightKind::nonsingular;
}

}  // namespace detail
}  // namespace primap
