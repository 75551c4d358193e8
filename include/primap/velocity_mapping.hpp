#pragma once
/// \file velocity_mapping.hpp
/// Problem 2.1 of the paper (theorems.md, "Problem 2.1"): the prioritized velocity mapping.
///
/// Given a task Jacobian J = [Jm; Js] (Jm: the first M1 rows, the major DOFs; Js: the M2
/// secondary rows), find joint velocities q with Jm q = vmd exactly (eq. 5) that minimise
/// ||W1 (q - qd)||^2 + ||W2 (Js q - vsd)||^2 (eq. 6). Section 3 of the paper uses the same
/// mapping with small displacements in place of velocities.
///
/// The solution is linear in (vmd, qd, vsd) for fixed J and weights:
///     q = Gm vmd + Gq qd + Gs vsd
/// so every pseudo-inverse and null-space basis is computed in the constructor and in
/// set_weights()/set_jacobian(), and map() is three fixed-size matrix-vector products.

#include <Eigen/Core>

#include <cmath>

#include "primap/detail/linalg.hpp"
#include "primap/mapping_common.hpp"
#include "primap/status.hpp"

namespace primap {

/// Prioritized velocity (or small-displacement) mapping of Problem 2.1.
///
/// \tparam N  number of joints (struts) [>= 2]
/// \tparam M1 number of major task rows, 1 <= M1 < N (M1 == N leaves nothing to prioritise)
/// \tparam M2 number of secondary task rows, >= 1
///
/// Case selection (which theorem applies) follows from the weights:
///  - W1, W2 nonsingular: Theorem 2.3 (eq. 7), unique solution;
///  - W1 nonsingular, W2 == 0: Theorem 2.4 (eq. 10), unique solution;
///  - W1 == 0, W2 nonsingular: Theorem 2.5 (eq. 11), the minimum-norm minimiser (also when
///    M2 < N - M1 and the minimiser is not unique).
/// "== 0" means every entry exactly zero; a weight that is neither zero nor nonsingular is an
/// error, as is W1 == W2 == 0.
///
/// Invariant: after successful construction the gains always describe a valid, fully checked
/// configuration; a failed set_weights()/set_jacobian() leaves them untouched.
template <int N, int M1, int M2, typename Scalar = double>
class VelocityMapping {
  static_assert(N >= 2, "VelocityMapping: N (number of joints) must be at least 2");
  static_assert(M1 >= 1, "VelocityMapping: M1 (number of major task rows) must be at least 1");
  static_assert(M1 < N,
                "VelocityMapping: M1 must be less than N; with M1 == N the major task fixes the "
                "joint motion and nothing is left to prioritise");
  static_assert(M2 >= 1, "VelocityMapping: M2 (number of secondary task rows) must be at least 1");
  static_assert(std::is_floating_point_v<Scalar>, "VelocityMapping: Scalar must be float or double");

 public:
  static constexpr int M = M1 + M2;  ///< task-space dimension
  using TaskJacobian = Eigen::Matrix<Scalar, M, N>;
  using MajorJacobian = Eigen::Matrix<Scalar, M1, N>;
  using SecondaryJacobian = Eigen::Matrix<Scalar, M2, N>;
  using JointWeight = Eigen::Matrix<Scalar, N, N>;          ///< W1
  using SecondaryWeight = Eigen::Matrix<Scalar, M2, M2>;    ///< W2
  using JointVector = Eigen::Matrix<Scalar, N, 1>;
  using MajorVector = Eigen::Matrix<Scalar, M1, 1>;
  using SecondaryVector = Eigen::Matrix<Scalar, M2, 1>;
  using MajorGain = Eigen::Matrix<Scalar, N, M1>;           ///< Gm
  using JointGain = Eigen::Matrix<Scalar, N, N>;            ///< Gq
  using SecondaryGain = Eigen::Matrix<Scalar, N, M2>;       ///< Gs
  using MajorSubspace = Eigen::Matrix<Scalar, M1, M>;       ///< Sm (orthonormal rows)
  using TaskBasis = Eigen::Matrix<Scalar, M, M>;            ///< [Sm; Ss], orthogonal
  using Options = MappingOptions<Scalar>;

  /// \param J  task Jacobian (M x N); rows 0..M1-1 are the major DOFs (Jm), the rest Js.
  /// \param W1 joint-space weight (N x N), nonsingular or zero.
  /// \param W2 secondary-task weight (M2 x M2), nonsingular or zero.
  /// \throws primap::invalid_argument naming the problem (non-finite input, singular weight,
  ///         both weights zero, Jm rank-deficient under RankPolicy::reject).
  VelocityMapping(const TaskJacobian& J, const JointWeight& W1, const SecondaryWeight& W2,
                  const Options& options = Options{})
      : options_(options) {
    basis_.setIdentity();
    detail::Diagnostic d;
    if (!configure(J, W1, W2, d)) throw invalid_argument(detail::format_diagnostic("VelocityMapping", d));
  }

  /// Mapping for a general major subspace (the paper: "MDOFs ... can be a mixture of position
  /// and orientation"). The major DOFs are the M1 coordinates vm = Sm v of the task velocity
  /// v = J_full q; the secondary DOFs are vs = Ss v with Ss an orthonormal basis of the orthogonal
  /// complement of Sm's row space (see secondary_subspace()).
  /// \param J_full task Jacobian (M x N) in the original task coordinates
  /// \param Sm     M1 x M with orthonormal rows (Sm Sm^T = I to ~sqrt(eps))
  static VelocityMapping from_major_subspace(const TaskJacobian& J_full, const MajorSubspace& Sm,
                                             const JointWeight& W1, const SecondaryWeight& W2,
                                             const Options& options = Options{}) {
    if (!Sm.allFinite())
      throw invalid_argument("VelocityMapping::from_major_subspace: Sm contains a non-finite entry");
    const Scalar orth_err =
        (Sm * Sm.transpose() - Eigen::Matrix<Scalar, M1, M1>::Identity()).cwiseAbs().maxCoeff();
    const Scalar orth_tol = Scalar(100) * std::sqrt(std::numeric_limits<Scalar>::epsilon());
    if (!(orth_err <= orth_tol)) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "VelocityMapping::from_major_subspace: Sm must have orthonormal rows, but "
                    "max |Sm Sm^T - I| = %.3g (tolerance %.3g)",
                    static_cast<double>(orth_err), static_cast<double>(orth_tol));
      throw invalid_argument(buf);
    }
    // Orthonormal complement: the right singular vectors of Sm beyond its rank M1.
    Eigen::Matrix<Scalar, M, M1> sm_pinv;
    detail::DynColMatrix<Scalar, M, M> complement;
    detail::pinv_and_null_space<K>(Sm, sm_pinv, complement, detail::default_rank_tolerance<Scalar>(M1, M));
    TaskBasis basis;
    basis.template topRows<M1>() = Sm;
    basis.template bottomRows<M2>() = complement.transpose();  // exactly M2 columns: Sm has rank M1
    VelocityMapping vm(basis * J_full, W1, W2, options);
    vm.basis_ = basis;
    return vm;
  }

  /// q = Gm vmd + Gq qd + Gs vsd: eq. (7), (10) or (11) depending on solution_case().
  /// Inputs are not checked (use try_map() for that); no allocation.
  JointVector map(const MajorVector& vmd, const SecondaryVector& vsd,
                  const JointVector& qd) const noexcept {
    JointVector q;
    q.noalias() = gm_ * vmd;
    q.noalias() += gq_ * qd;
    q.noalias() += gs_ * vsd;
    return q;
  }

  /// As map(), but rejects non-finite inputs: returns Status::non_finite_input and leaves `q`
  /// untouched (so a caller keeps its last good command).
  Status try_map(const MajorVector& vmd, const SecondaryVector& vsd, const JointVector& qd,
                 JointVector& q) const noexcept {
    if (!vmd.allFinite() || !vsd.allFinite() || !qd.allFinite()) return Status::non_finite_input;
    q = map(vmd, vsd, qd);
    return Status::ok;
  }

  /// Replace both weights. noexcept and allocation-free (fixed-size SVDs on the stack).
  /// On failure returns why and keeps the previous weights, gains and case.
  /// Jm+ and Ñm depend on J alone and are reused: only the weight-dependent factors are
  /// recomputed (the rank decision on Jm stays that of the last set_jacobian()/constructor).
  Status set_weights(const JointWeight& W1, const SecondaryWeight& W2) noexcept {
    detail::Diagnostic d;
    detail::WeightKind kinds[2];
    return check_weights(W1, W2, d, kinds) &&
                   configure_weights(J_, jm_pinv_, nm_, static_cast<Eigen::Index>(major_rank_), W1,
                                     W2, kinds, d)
               ? Status::ok
               : d.status;
  }

  /// Replace the Jacobian (e.g. after a large pose change), keeping the weights.
  /// On failure returns why and keeps the previous configuration.
  Status set_jacobian(const TaskJacobian& J) noexcept {
    detail::Diagnostic d;
    return configure(J, W1_, W2_, d) ? Status::ok : d.status;
  }

  SolutionCase solution_case() const noexcept { return case_; }
  /// Rank of Jm found at the last configuration (M1 unless RankPolicy::least_squares accepted less).
  int major_rank() const noexcept { return major_rank_; }
  bool major_task_exact() const noexcept { return major_rank_ == M1; }

  const MajorGain& major_gain() const noexcept { return gm_; }
  const JointGain& joint_gain() const noexcept { return gq_; }
  const SecondaryGain& secondary_gain() const noexcept { return gs_; }
  const TaskJacobian& jacobian() const noexcept { return J_; }
  MajorJacobian major_jacobian() const noexcept { return J_.template topRows<M1>(); }
  SecondaryJacobian secondary_jacobian() const noexcept { return J_.template bottomRows<M2>(); }
  const JointWeight& joint_weight() const noexcept { return W1_; }
  const SecondaryWeight& secondary_weight() const noexcept { return W2_; }
  /// [Sm; Ss]: rows of the task coordinates used (identity unless from_major_subspace()).
  const TaskBasis& task_basis() const noexcept { return basis_; }
  /// Ss (M2 x M): secondary coordinates are vs = Ss v for a task velocity v.
  Eigen::Matrix<Scalar, M2, M> secondary_subspace() const noexcept {
    return basis_.template bottomRows<M2>();
  }
  /// Jm+ and an orthonormal basis of null(Jm) (N x (N - rank)), as used by the theorems.
  const Eigen::Matrix<Scalar, N, M1>& major_pseudo_inverse() const noexcept { return jm_pinv_; }
  const detail::DynColMatrix<Scalar, N, N>& major_null_space() const noexcept { return nm_; }

 private:
  static constexpr int K = N + M2;  // work size of every decomposition (see detail/linalg.hpp)
  using NullBasis = detail::DynColMatrix<Scalar, N, N>;

  Scalar tol(Eigen::Index rows, Eigen::Index cols) const noexcept {
    return options_.rank_tolerance > 0 ? options_.rank_tolerance
                                       : detail::default_rank_tolerance<Scalar>(rows, cols);
  }

  /// Validates and computes everything into locals, then commits. Returns false with `d` filled
  /// (and nothing changed) on failure.
  bool configure(const TaskJacobian& J, const JointWeight& W1, const SecondaryWeight& W2,
                 detail::Diagnostic& d) noexcept {
    if (!J.allFinite()) {
      d = detail::Diagnostic{Status::non_finite_input, "J"};
      return false;
    }
    // The weights are checked first, so that their errors win over a rank problem of Jm.
    detail::WeightKind kinds[2];
    if (!check_weights(W1, W2, d, kinds)) return false;
    const MajorJacobian Jm = J.template topRows<M1>();
    Eigen::Matrix<Scalar, N, M1> jm_pinv;
    NullBasis nm;  // Ñm: orthonormal columns spanning null(Jm); every solution is Jm+ vmd + Ñm z
    const auto info = detail::pinv_and_null_space<K>(Jm, jm_pinv, nm, tol(M1, N));
    if (info.rank < M1 && options_.rank_policy == RankPolicy::reject) {
      d = detail::Diagnostic{Status::rank_deficient_major, "Jm (the first M1 rows of J)",
                             static_cast<long>(info.rank), static_cast<long>(M1),
                             static_cast<double>(info.sigma_min), static_cast<double>(info.threshold)};
      return false;
    }
    // Under RankPolicy::least_squares with rank < M1, Jm+ vmd is the minimum-norm least-squares
    // solution and Ñm spans the (larger) null space: all MDOF-least-squares q = Jm+ vmd + Ñm z.
    return configure_weights(J, jm_pinv, nm, info.rank, W1, W2, kinds, d);
  }

  /// Classifies both weights (zero or nonsingular); false with `d` filled otherwise.
  bool check_weights(const JointWeight& W1, const SecondaryWeight& W2, detail::Diagnostic& d,
                     detail::WeightKind (&kinds)[2]) const noexcept {
    const detail::WeightKind k1 = detail::classify_weight<K>(W1, options_.rank_tolerance, "W1", d);
    if (k1 == detail::WeightKind::invalid) return false;
    const detail::WeightKind k2 = detail::classify_weight<K>(W2, options_.rank_tolerance, "W2", d);
    if (k2 == detail::WeightKind::invalid) return false;
    if (k1 == detail::WeightKind::zero && k2 == detail::WeightKind::zero) {
      d = detail::Diagnostic{Status::all_weights_zero, "W1 and W2"};
      return false;
    }
    kinds[0] = k1;
    kinds[1] = k2;
    return true;
  }

  /// The gains of the case the weights select (`kinds` from check_weights()), from J's factors
  /// (Jm+, Ñm, rank of Jm); commits J, the factors, the weights and the gains on success,
  /// changes nothing on failure.
  bool configure_weights(const TaskJacobian& J, const Eigen::Matrix<Scalar, N, M1>& jm_pinv,
                         const NullBasis& nm, Eigen::Index major_rank, const JointWeight& W1,
                         const SecondaryWeight& W2, const detail::WeightKind (&kinds)[2],
                         detail::Diagnostic& d) noexcept {
    const detail::WeightKind k1 = kinds[0];
    const detail::WeightKind k2 = kinds[1];
    const SecondaryJacobian Js = J.template bottomRows<M2>();

    MajorGain gm;
    JointGain gq;
    SecondaryGain gs;
    SolutionCase c;
    const Eigen::Index k = nm.cols();  // dim null(Jm)
    if (k1 == detail::WeightKind::nonsingular && k2 == detail::WeightKind::nonsingular) {
      // Theorem 2.3, eq. (7): A = [W1 Ñm; W2 Js Ñm], B = [W1 Jm+; W2 Js Jm+],
      // q = (Jm+ - Ñm A+ B) vmd + Ñm A+ [W1 qd; W2 vsd].
      c = SolutionCase::theorem_2_3;
      detail::DynColMatrix<Scalar, N + M2, N> a(N + M2, k);
      a.template topRows<N>().noalias() = W1 * nm;
      a.template bottomRows<M2>().noalias() = W2 * (Js * nm);
      Eigen::Matrix<Scalar, N + M2, M1> b;
      b.template topRows<N>().noalias() = W1 * jm_pinv;
      b.template bottomRows<M2>().noalias() = W2 * (Js * jm_pinv);
      // A has full column rank (W1 nonsingular, Ñm orthonormal): QR, SVD only as the fallback.
      Eigen::Matrix<Scalar, Eigen::Dynamic, N + M2, Eigen::ColMajor, N, N + M2> a_pinv;
      if (!detail::full_column_rank_pseudo_inverse(a, a_pinv, tol(N + M2, k)))
        detail::pseudo_inverse<K>(a, a_pinv, tol(N + M2, k));
      const Eigen::Matrix<Scalar, N, N + M2> nm_a_pinv = nm * a_pinv;
      gm = jm_pinv - nm_a_pinv * b;
      gq.noalias() = nm_a_pinv.template leftCols<N>() * W1;
      gs.noalias() = nm_a_pinv.template rightCols<M2>() * W2;
    } else if (k1 == detail::WeightKind::nonsingular) {
      // Theorem 2.4, eq. (10): q = (Jm+ - Ñm (W1 Ñm)+ W1 Jm+) vmd + Ñm (W1 Ñm)+ W1 qd.
      c = SolutionCase::theorem_2_4;
      const detail::DynColMatrix<Scalar, N, N> a = W1 * nm;
      // W1 Ñm has full column rank (W1 nonsingular, Ñm orthonormal): QR, SVD only as fallback.
      Eigen::Matrix<Scalar, Eigen::Dynamic, N, Eigen::ColMajor, N, N> a_pinv;
      if (!detail::full_column_rank_pseudo_inverse(a, a_pinv, tol(N, k)))
        detail::pseudo_inverse<K>(a, a_pinv, tol(N, k));
      const Eigen::Matrix<Scalar, N, N> p = nm * a_pinv * W1;  // Ñm (W1 Ñm)+ W1
      gm = jm_pinv - p * jm_pinv;
      gq = p;
      gs.setZero();
    } else {
      // Theorem 2.5, eq. (11): A = W2 Js Ñm, B = W2 Js Jm+,
      // x0 = (Jm+ - Ñm A+ B) vmd + Ñm A+ W2 vsd, q = (I - Ñm Ã (Ñm Ã)+) x0 with Ã an orthonormal
      // basis of null(A). Because Ñm and Ã have orthonormal columns, Ñm Ã does too, so
      // (Ñm Ã)+ = (Ñm Ã)^T and Ã Ã^T = I - A+ A: the projector is I - Ñm (I - A+ A) Ñm^T, which
      // is fixed-size and needs no second rank-dependent basis.
      c = SolutionCase::theorem_2_5;
      const detail::DynColMatrix<Scalar, M2, N> a = W2 * (Js * nm);
      const Eigen::Matrix<Scalar, M2, M1> b = W2 * (Js * jm_pinv);
      Eigen::Matrix<Scalar, Eigen::Dynamic, M2, Eigen::ColMajor, N, M2> a_pinv;
      detail::pseudo_inverse<K>(a, a_pinv, tol(M2, k));
      const Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, N, N> null_a =
          Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, N, N>::Identity(k, k) -
          a_pinv * a;
      const Eigen::Matrix<Scalar, N, N> proj =
          Eigen::Matrix<Scalar, N, N>::Identity() - nm * null_a * nm.transpose();
      const Eigen::Matrix<Scalar, N, M2> nm_a_pinv = nm * a_pinv;
      gm.noalias() = proj * (jm_pinv - nm_a_pinv * b);
      gs.noalias() = proj * (nm_a_pinv * W2);
      gq.setZero();
    }
    if (!gm.allFinite() || !gq.allFinite() || !gs.allFinite()) {
      d = detail::Diagnostic{Status::non_finite_input, "the computed gains (overflow)"};
      return false;
    }
    // Commit.
    J_ = J;
    W1_ = W1;
    W2_ = W2;
    jm_pinv_ = jm_pinv;
    nm_ = nm;
    major_rank_ = static_cast<int>(major_rank);
    gm_ = gm;
    gq_ = gq;
    gs_ = gs;
    case_ = c;
    return true;
  }

  Options options_;
  TaskJacobian J_;
  JointWeight W1_;
  SecondaryWeight W2_;
  TaskBasis basis_;
  Eigen::Matrix<Scalar, N, M1> jm_pinv_;
  NullBasis nm_;
  int major_rank_ = 0;
  MajorGain gm_;
  JointGain gq_;
  SecondaryGain gs_;
  SolutionCase case_ = SolutionCase::theorem_2_4;
};

}  // namespace primap
