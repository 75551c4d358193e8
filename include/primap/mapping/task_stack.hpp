#pragma once
/// \file mapping/task_stack.hpp
/// Any number of priority levels: the exact lexicographic ("hierarchical") least-squares mapping
/// of a stack of task levels, optionally inside a joint box (docs/task-stack.md).
///
/// Levels k = 1..K (level 1 highest) with Jacobians J_k (M_k x N, the rows of J in order) and
/// desired values v_k. The result q is defined by
///  1. level 1: q minimises ||J_1 q - v_1||^2 over the box lo <= q <= hi (or over R^N);
///  2. level k: q minimises ||J_k q - v_k||^2 over the minimisers of levels 1..k-1 (in the box);
///     a level that conflicts with, or repeats, the levels above is met in the least-squares
///     sense on what they leave free and does not disturb them;
///  3. among the minimisers of all levels, q minimises ||W (q - qd)||^2 (W nonsingular), which
///     makes q unique.
/// The minimisers of a convex least-squares level all share the value J_k q (strict convexity of
/// ||y - v||^2 in y), so the minimiser set of level k is S_k = S_{k-1} ∩ {J_k q = t_k}, t_k the
/// value reached: the levels can be solved in sequence, each one fixing J_k q for those below.
///
/// ## Unbounded map (no box): recursive null-space projection, exact
/// With z = W (q - qd), Jh_k = J_k W^-1 and w_k = v_k - J_k qd the problem is the unweighted
/// hierarchy in z with minimum ||z|| last. Keep an orthonormal basis Z of the directions the
/// levels above leave free (Z = I at first) and the point z reached (z = 0):
///     B_k = Jh_k Z,  y = B_k^+ (w_k - Jh_k z),  z += Z y,  Z <- Z null(B_k).
/// y is B_k's minimum-norm least-squares solution, so z stays orthogonal to every later Z and
/// the final z has minimum norm among the minimisers of all levels (docs/task-stack.md,
/// "Unbounded"). q = qd + W^-1 z. Cost: one small QR (SVD when the QR cannot prove full rank)
/// per level (detail::lex::min_norm_solve).
///
/// ## Bounded map: one primal active-set pass per level, every iterate inside the box
/// The box is level 0 (hard). Level L (the K task levels, then the weight level
/// ||W q - W qd||^2) is the convex QP
///     min ||A q - b||^2  s.t.  E q = E q_start,  lo <= q <= hi,
/// where the rows of E are an orthonormal basis of the row space of J_1..J_{L-1} (the equality
/// that defines S_{L-1} inside the box, by the remark above; E q is the same for every point of
/// S_{L-1}). Working set: joints held at a bound, chosen so that [E; I_W] has full row rank.
/// Each step: Z = orthonormal basis of null([E; I_W]) (build_z: from one QR of E_F^T when it
/// proves full row rank, else E's null space downdated one bound at a time; a blocker is one
/// detail::lex::downdate), p = Z (A Z)^+ (b - A q) (the minimum-norm minimiser of the level over
/// the working face), then
///  - blocked step: the largest alpha in [0, 1] keeping q + alpha p in the box; the blocking
///    bound joins W (independent of [E; I_W] because p_i != 0 and p is in null([E; I_W]));
///  - full step (alpha = 1): q is the optimum of the working face; multipliers from
///    A^T (A q - b) = E^T mu + sum_{i in W} lambda_i e_i (unique: full row rank); if one has the
///    wrong sign (lambda_i < 0 at a lower bound, > 0 at an upper one) the worst is dropped,
///    otherwise the level is solved. Held joints (lo_i == hi_i) are never dropped.
/// The starting point is the unbounded solution clipped to the box, with every bound it touches
/// in W. Every iterate is in the box and keeps E q fixed, so stopping anywhere leaves a q that
/// meets the box and the finished levels exactly.
///
/// ## Warm start (Options::warm_start, default on; docs/task-stack.md, "Warm start")
/// A bounded call remembers the working set each level ended with. The next bounded call starts
/// level 1 from the clipped unbounded solution with the joints of level 1's remembered working
/// set moved onto those bounds and exactly that working set, and at the start of every later
/// level frees the bounds that level's remembered set does not hold. Both are feasible starts
/// of the same per-level QPs (level 1 has no equality, any box point will do; freeing a bound
/// keeps q and E q), and each level's pass ends only at a certified optimum of its QP (a full
/// step with right-signed multipliers), so the optimum does not depend on them: only the path,
/// hence the number of steps and the round-off of q. On a smoothly changing J the active set of
/// one cycle is mostly that of the last, and a level takes one or two steps instead of one per
/// bound change. A warm call needs no unbounded solution: level 1 starts from the last returned
/// q clipped to the new box (any box point is a feasible start of level 1), which saves the
/// unbounded solve; if that solution is now inside the box the pass still ends at it (the
/// optimum), by dropping the bounds. A call inside the box, a pass that ends with no joint on a
/// bound (held joints aside), a capped call and reset_warm_start() make the next bounded call start
/// cold (the unbounded solution, its inside-the-box fast path, the clipped start with every
/// touched bound).
///
/// ## Work bound (proof sketch; docs/task-stack.md, "Step bound")
/// A call makes at most max_steps() steps in all levels together (default 8 (N + 1) (K + 1));
/// when that cap is reached it returns Status::ok with the current iterate (inside the box, the
/// levels before the interrupted one exact), rep.step_cap_hit = true and rep.optimal = false.
/// Without the cap, in exact arithmetic and without degeneracy, a level ends after at most
/// 3^n (n + 2) steps (n = N free joints): between two full steps there are at most n blocked
/// steps (each removes one dimension of Z) and one drop; the level value strictly decreases from
/// one full step to the next (a drop with a strictly wrong-signed multiplier opens a strict
/// descent direction, and a nondegenerate step along it has alpha > 0), so no working set
/// (each joint free, at lo or at hi: 3^n choices) is the working set of two full steps.
/// exact_step_bound() returns (K + 1) 3^N (N + 2), saturated. A free joint dependent on
/// [E; I_W] (its row of Z below the independence threshold) never blocks: q_i is constant on the
/// working face, so its bound holds there; hence every blocker joins W and removes one
/// dimension of Z, as the count assumes (docs/task-stack.md, "Dependent blockers"). Degenerate
/// vertices could still cycle in principle; one round-off guard ends a level instead of
/// repeating a step (a just-dropped bound that blocks at once: its multiplier was noise, q is
/// optimal to the tolerances), and the cap covers the rest.
///
/// ## Rank rule (docs/task-stack.md, "Rank rule")
/// A singular value of B_k counts as nonzero when it exceeds rho ||J_k W^-1||_F (unbounded path)
/// or rho ||J_k||_F (bounded path, the row space of J_k beyond E), rho = rank_tolerance (default
/// 16 eps max(N, M)). The threshold is relative to the level's own scale, so a level parallel to
/// a higher one gets rank 0 (and leaves q alone) whatever the units of either. A row of B_k
/// (or of J_k beyond E) at or below the threshold is zeroed before the SVD, so that its residual
/// cannot leak into q through the singular vectors of the other rows.
///
/// Storage: fixed-size members only; map() uses member scratch, so one object must not be used by
/// two threads at once.

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <type_traits>

#include "primap/detail/dense.hpp"
#include "primap/detail/lexicographic.hpp"
#include "primap/mapping/common.hpp"
#include "primap/status.hpp"

namespace primap {

/// Options of a TaskStack, fixed at construction.
template <typename Scalar>
struct TaskStackOptions {
  /// Relative rank threshold rho (file comment, "Rank rule"); 0 selects 16 eps max(N, M).
  Scalar rank_tolerance = 0;
  /// Cap on the active-set steps of one bounded map() call; 0 selects 8 (N + 1) (K + 1).
  int max_steps = 0;
  /// Multiplies the feasibility, independence and multiplier tolerances; 0 selects 1.
  Scalar tolerance_factor = 0;
  /// Start each bounded pass from the working sets the previous bounded call ended its levels
  /// with (file comment, "Warm start"). The optimum does not depend on it; the path to it, and
  /// so the round-off of q, does. false: every call starts cold, q depends on this call's
  /// inputs only.
  bool warm_start = true;
};

/// Lexicographic task-priority mapping with K = sizeof...(Ms) levels of Ms rows each over N
/// joints (file comment). TaskStack<N, Ms...> is the double version.
template <typename Scalar, int N, int... Ms>
class BasicTaskStack {
 public:
  static constexpr int K = static_cast<int>(sizeof...(Ms));
  static constexpr int M = (0 + ... + Ms);
  static_assert(K >= 1, "TaskStack: at least one level");
  static_assert(((Ms >= 1) && ...), "TaskStack: every level has at least one row");
  static_assert(N >= 1 && N <= 32, "TaskStack: N (number of joints) must be in [1, 32]");
  static_assert(std::is_floating_point<Scalar>::value, "TaskStack: Scalar is a floating type");

  using TaskJacobian = Eigen::Matrix<Scalar, M, N>;
  using JointWeight = Eigen::Matrix<Scalar, N, N>;
  using JointVector = Eigen::Matrix<Scalar, N, 1>;
  using TaskVector = Eigen::Matrix<Scalar, M, 1>;
  using LevelVector = Eigen::Matrix<Scalar, K, 1>;
  using LevelInts = Eigen::Matrix<int, K, 1>;
  using Options = TaskStackOptions<Scalar>;

  /// Rows of each level and the first row of each level in J and v.
  static constexpr std::array<int, K> level_rows = {Ms...};
  static constexpr std::array<int, K> level_offsets = [] {
    std::array<int, K> o{};
    int s = 0;
    for (int k = 0; k < K; ++k) {
      o[k] = s;
      s += level_rows[k];
    }
    return o;
  }();

  /// What one map() call did.
  struct Report {
    /// ||J_k q - v_k|| of each level at the returned q.
    LevelVector residual = LevelVector::Zero();
    /// Directions level k adds to the levels above it (rank rule): rank [J_1; ..; J_k] minus
    /// rank [J_1; ..; J_{k-1}]; 0 for a level that repeats the ones above it. (A capped warm
    /// call reports 0 for the levels it did not reach: it has no unbounded solve.)
    LevelInts rank = LevelInts::Zero();
    /// Active-set steps (0 when the box was not needed).
    int iterations = 0;
    /// Joints of the returned q at their lower / upper bound (bit i = joint i; a held joint,
    /// lo_i == hi_i, sets both). Zero without a box.
    JointMask at_lower = 0;
    JointMask at_upper = 0;
    /// The active-set method ran: the unbounded solution was outside the box, or the call was
    /// warm (warm_started: a warm call runs the pass without the unbounded solution).
    bool box_active = false;
    /// max_steps() was reached: q is inside the box and meets the levels before
    /// `capped_level` exactly, but is not the optimum.
    bool step_cap_hit = false;
    /// 1..K: the task level the cap interrupted; K + 1: the weight level; 0 when not capped.
    int capped_level = 0;
    /// q is the lexicographic optimum (false only with step_cap_hit).
    bool optimal = true;
    /// The active-set pass started from the previous call's working sets (Options::warm_start).
    bool warm_started = false;
  };

  /// \param J  stacked task Jacobian (M x N), level 1's rows first.
  /// \param W  joint weight (N x N), nonsingular: the last criterion is ||W (q - qd)||^2.
  /// \throws primap::invalid_argument naming the problem (non-finite J or W, singular W, bad
  ///         option).
  BasicTaskStack(const TaskJacobian& J, const JointWeight& W, const Options& options = Options{}) {
    if (!(options.rank_tolerance >= 0) || !std::isfinite(options.rank_tolerance))
      throw invalid_argument("TaskStack: options.rank_tolerance must be finite and >= 0");
    if (options.max_steps < 0) throw invalid_argument("TaskStack: options.max_steps must be >= 0");
    if (!(options.tolerance_factor >= 0) || !std::isfinite(options.tolerance_factor))
      throw invalid_argument("TaskStack: options.tolerance_factor must be finite and >= 0");
    rank_rel_ = options.rank_tolerance > 0
                    ? options.rank_tolerance
                    : Scalar(16) * std::numeric_limits<Scalar>::epsilon() * Scalar(N > M ? N : M);
    max_steps_ = options.max_steps > 0 ? options.max_steps : 8 * (N + 1) * (K + 1);
    tol_factor_ = options.tolerance_factor > 0 ? options.tolerance_factor : Scalar(1);
    warm_enabled_ = options.warm_start;
    if (!W.allFinite())
      throw invalid_argument("TaskStack: W contains a non-finite entry (NaN or Inf)");
    for (int j = 0; j < N; ++j)
      for (int i = 0; i < N; ++i) w_[i + j * N] = W(i, j);
    Scalar work[N * N];
    const Scalar rcond = detail::lu_inverse(detail::ConstMatrixView<Scalar>{w_, N, N, N},
                                            detail::MatrixView<Scalar>{winv_, N, N, N}, work);
    const Scalar rcond_min = std::numeric_limits<Scalar>::epsilon() * Scalar(N);
    if (!(rcond > rcond_min)) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "TaskStack: W must be nonsingular (1-norm reciprocal condition number %.3g, "
                    "needs > %.3g)",
                    static_cast<double>(rcond), static_cast<double>(rcond_min));
      throw invalid_argument(buf);
    }
    winv_diag_ = true;
    for (int j = 0; j < N; ++j)
      for (int i = 0; i < N; ++i) winv_diag_ = winv_diag_ && (i == j || winv_[i + j * N] == 0);
    wnorm_ = 0;
    for (int i = 0; i < N * N; ++i) wnorm_ += w_[i] * w_[i];
    wnorm_ = std::sqrt(wnorm_);
    if (set_jacobian(J) != Status::ok)
      throw invalid_argument("TaskStack: J contains a non-finite entry (NaN or Inf)");
  }

  /// Replaces J (every cycle on an arm). non_finite_input leaves the old J in place.
  /// noexcept, allocation-free: a copy, J W^-1 and the level norms (no decomposition).
  Status set_jacobian(const TaskJacobian& J) noexcept {
    for (int j = 0; j < N; ++j)
      for (int i = 0; i < M; ++i)
        if (!std::isfinite(J(i, j))) return Status::non_finite_input;
    for (int j = 0; j < N; ++j)
      for (int i = 0; i < M; ++i) j_[i + j * M] = J(i, j);
    // Jh = J W^-1; a diagonal W^-1 (exact zeros off the diagonal, so the same values) scales
    // the columns.
    if (winv_diag_) {
      for (int j = 0; j < N; ++j)
        for (int i = 0; i < M; ++i) jh_[i + j * M] = j_[i + j * M] * winv_[j + j * N];
    } else {
      for (int j = 0; j < N; ++j)
        for (int i = 0; i < M; ++i) {
          Scalar s = 0;
          for (int l = 0; l < N; ++l) s += j_[i + l * M] * winv_[l + j * N];
          jh_[i + j * M] = s;
        }
    }
    for (int k = 0; k < K; ++k) {
      Scalar a = 0, b = 0;
      for (int j = 0; j < N; ++j)
        for (int i = level_offsets[k]; i < level_offsets[k] + level_rows[k]; ++i) {
          a += j_[i + j * M] * j_[i + j * M];
          b += jh_[i + j * M] * jh_[i + j * M];
        }
      jnorm_[k] = std::sqrt(a);
      jhnorm_[k] = std::sqrt(b);
    }
    return Status::ok;
  }

  /// Unbounded lexicographic solution (file comment). non_finite_input (v or qd) leaves q and
  /// rep untouched. noexcept, allocation-free.
  Status map(const TaskVector& v, const JointVector& qd, JointVector& q, Report& rep) noexcept {
    if (!v.allFinite() || !qd.allFinite()) return Status::non_finite_input;
    Report out;
    Scalar x[N];
    unbounded(v, qd, x, out.rank);
    for (int i = 0; i < N; ++i)
      if (!std::isfinite(x[i])) return Status::non_finite_input;  // overflow of huge inputs
    residuals(v, x, out.residual);
    for (int i = 0; i < N; ++i) q[i] = x[i];
    rep = out;
    return Status::ok;
  }

  /// Bounded lexicographic solution, lo <= q <= hi (file comment). Statuses (anything but ok
  /// leaves q and rep untouched): non_finite_input (v, qd, lo or hi), out_of_range (lo_i > hi_i).
  /// lo_i == hi_i holds joint i. Reaching max_steps() is Status::ok with rep.step_cap_hit.
  /// noexcept, allocation-free.
  Status map(const TaskVector& v, const JointVector& qd, const JointVector& lo,
             const JointVector& hi, JointVector& q, Report& rep) noexcept {
    if (!v.allFinite() || !qd.allFinite() || !lo.allFinite() || !hi.allFinite())
      return Status::non_finite_input;
    for (int i = 0; i < N; ++i)
      if (lo[i] > hi[i]) return Status::out_of_range;
    Report out;
    Scalar x[N];
    bool inside = false;
    if (warm_enabled_ && warm_valid_) {
      // Warm (file comment, "Warm start"): the pass starts from the last returned q; the
      // unbounded solution is not needed.
      for (int i = 0; i < N; ++i) x[i] = q_[i];
    } else {
      unbounded(v, qd, x, out.rank);
      for (int i = 0; i < N; ++i)
        if (!std::isfinite(x[i])) return Status::non_finite_input;
      inside = true;
      for (int i = 0; i < N; ++i) inside = inside && x[i] >= lo[i] && x[i] <= hi[i];
    }
    if (!inside) {
      out.box_active = true;
      bounded(v, qd, lo, hi, x, out);
      // Overflow of huge inputs inside the pass (a warm call has no unbounded solve to catch
      // it first): the clamp keeps q in the box but lets a NaN through.
      for (int i = 0; i < N; ++i)
        if (!std::isfinite(x[i])) {
          warm_valid_ = false;
          return Status::non_finite_input;
        }
    } else {
      warm_valid_ = false;  // no working set to start the next call from
    }
    for (int i = 0; i < N; ++i) {
      if (x[i] == lo[i]) out.at_lower |= JointMask{1} << i;
      if (x[i] == hi[i]) out.at_upper |= JointMask{1} << i;
    }
    residuals(v, x, out.residual);
    for (int i = 0; i < N; ++i) q[i] = x[i];
    rep = out;
    return Status::ok;
  }

  /// The same without a report.
  Status map(const TaskVector& v, const JointVector& qd, JointVector& q) noexcept {
    Report rep;
    return map(v, qd, q, rep);
  }
  Status map(const TaskVector& v, const JointVector& qd, const JointVector& lo,
             const JointVector& hi, JointVector& q) noexcept {
    Report rep;
    return map(v, qd, lo, hi, q, rep);
  }

  /// Forgets the working sets of the last bounded call: the next one starts cold (as after a
  /// jump of the task or the box, when the last active set says nothing about the next).
  void reset_warm_start() noexcept { warm_valid_ = false; }

  /// The cap on active-set steps per bounded call.
  int max_steps() const noexcept { return max_steps_; }
  /// (K + 1) 3^N (N + 2), saturated at INT_MAX: the exact-arithmetic, nondegenerate step bound
  /// of the proof sketch in the file comment.
  static constexpr long long exact_step_bound() noexcept {
    long long p = 1;
    for (int i = 0; i < N; ++i) {
      p *= 3;
      if (p > (1LL << 40)) return std::numeric_limits<int>::max();
    }
    const long long b = p * (N + 2) * (K + 1);
    return b > std::numeric_limits<int>::max() ? std::numeric_limits<int>::max() : b;
  }
  /// The relative rank threshold rho in use.
  Scalar rank_tolerance() const noexcept { return rank_rel_; }
  /// The current J and W.
  TaskJacobian jacobian() const {
    TaskJacobian J;
    for (int j = 0; j < N; ++j)
      for (int i = 0; i < M; ++i) J(i, j) = j_[i + j * M];
    return J;
  }
  JointWeight weight() const {
    JointWeight W;
    for (int j = 0; j < N; ++j)
      for (int i = 0; i < N; ++i) W(i, j) = w_[i + j * N];
    return W;
  }

 private:
  static constexpr int kMaxRows = [] {
    int m = 0;
    for (int k = 0; k < K; ++k) m = level_rows[k] > m ? level_rows[k] : m;
    return m;
  }();
  static constexpr int kLd = kMaxRows > N ? kMaxRows : N;  // rows of any B (task level or W)

  detail::lex::SolveWork<Scalar> work() noexcept { return {sa_, sv_, ssig_, stau_}; }

  void residuals(const TaskVector& v, const Scalar* x, LevelVector& res) const noexcept {
    for (int k = 0; k < K; ++k) {
      Scalar s = 0;
      for (int i = level_offsets[k]; i < level_offsets[k] + level_rows[k]; ++i) {
        Scalar e = -v[i];
        for (int j = 0; j < N; ++j) e += j_[i + j * M] * x[j];
        s += e * e;
      }
      res[k] = std::sqrt(s);
    }
  }

  /// Recursive null-space projection in z = W (q - qd) (file comment, "Unbounded map").
  /// x = the lexicographic solution; rank[k] = rank of B_k.
  void unbounded(const TaskVector& v, const JointVector& qd, Scalar* x, LevelInts& rank) noexcept {
    Scalar* zb = z_;   // N x d: orthonormal basis of what the levels so far leave free
    Scalar* zn = z2_;  // the next one (zb is not read while zid: Z = I)
    int d = N;
    bool zid = true;  // Z = I and z = 0 (no level has moved z yet)
    Scalar z[N];
    for (int i = 0; i < N; ++i) z[i] = 0;
    for (int k = 0; k < K; ++k) {
      const int m = level_rows[k], off = level_offsets[k];
      rank[k] = 0;
      if (d == 0) continue;
      // r = w_k - Jh_k z = v_k - J_k qd - Jh_k z.
      for (int i = 0; i < m; ++i) {
        Scalar s = v[off + i];
        for (int l = 0; l < N; ++l) s -= j_[off + i + l * M] * qd[l] + jh_[off + i + l * M] * z[l];
        r_[i] = s;
      }
      // While Z = I (no level has added a direction yet) B_k = Jh_k, z = 0 and the next Z is
      // null(B_k) itself: the products with Z are skipped. The last level needs no null space.
      const bool identity = zid;
      if (identity) {
        for (int c = 0; c < N; ++c)
          for (int i = 0; i < m; ++i) b_[i + c * m] = jh_[off + i + c * M];
      } else {
        for (int c = 0; c < d; ++c)
          for (int i = 0; i < m; ++i) {
            Scalar s = 0;
            for (int l = 0; l < N; ++l) s += jh_[off + i + l * M] * zb[l + c * N];
            b_[i + c * m] = s;
          }
      }
      const bool last = k == K - 1;
      const int rho =
          detail::lex::min_norm_solve(b_, m, d, r_, rank_rel_ * jhnorm_[k], y_,
                                      last ? static_cast<Scalar*>(nullptr) : nb_, work());
      rank[k] = rho;
      if (rho == 0) continue;
      if (identity) {
        for (int l = 0; l < N; ++l) z[l] += y_[l];
      } else {
        for (int l = 0; l < N; ++l) {
          Scalar s = 0;
          for (int c = 0; c < d; ++c) s += zb[l + c * N] * y_[c];
          z[l] += s;
        }
      }
      if (last) break;
      const int dn = d - rho;
      if (identity) {
        for (int i = 0; i < N * dn; ++i) zn[i] = nb_[i];
      } else {
        for (int c = 0; c < dn; ++c)
          for (int l = 0; l < N; ++l) {
            Scalar s = 0;
            for (int e = 0; e < d; ++e) s += zb[l + e * N] * nb_[e + c * d];
            zn[l + c * N] = s;
          }
      }
      zid = false;
      Scalar* t = zb;
      zb = zn;
      zn = t;
      d = dn;
    }
    for (int i = 0; i < N; ++i) {
      Scalar s = qd[i];
      if (winv_diag_)
        s += winv_[i + i * N] * z[i];
      else
        for (int l = 0; l < N; ++l) s += winv_[i + l * N] * z[l];
      x[i] = s;
    }
  }

  // --- bounded path (file comment, "Bounded map") -----------------------------------------

  /// x: in, the unbounded solution; out, the bounded one (or the iterate at the cap).
  void bounded(const TaskVector& v, const JointVector& qd, const JointVector& lo,
               const JointVector& hi, Scalar* x, Report& rep) noexcept {
    const Scalar eps = std::numeric_limits<Scalar>::epsilon();
    Scalar X = 0;
    for (int i = 0; i < N; ++i) {
      const Scalar a[4] = {std::abs(lo[i]), std::abs(hi[i]), std::abs(qd[i]), std::abs(x[i])};
      for (Scalar e : a) X = e > X ? e : X;
    }
    scale_ = X;
    ftol_ = Scalar(256) * eps * X * tol_factor_;
    const Scalar tz = Scalar(1e4) * eps * Scalar(N) * tol_factor_;
    tz_ = tz;
    tz2_ = tz * tz;
    lo_ = lo.data();
    hi_ = hi.data();
    // Cold start: the unbounded solution clipped, every bound it touches in the working set.
    // Warm start (file comment, "Warm start"): x is the last returned q; clipped to this box,
    // with the joints of the working set the previous call ended level 1 with moved onto those
    // bounds, and exactly that working set (a touched bound outside it is free: it blocks at
    // once if it must).
    const bool warm = warm_enabled_ && warm_valid_;
    rep.warm_started = warm;
    for (int i = 0; i < N; ++i) {
      held_[i] = lo[i] == hi[i];
      q_[i] = x[i] < lo[i] ? lo[i] : (x[i] > hi[i] ? hi[i] : x[i]);
      side_[i] = held_[i] || q_[i] == lo[i] ? 1 : (q_[i] == hi[i] ? -1 : 0);
      if (warm && !held_[i]) {
        side_[i] = warm_side_[0][i];
        if (side_[i] != 0) q_[i] = side_[i] > 0 ? lo[i] : hi[i];
      }
    }
    me_ = 0;
    de_ = N;
    ze_stale_ = false;
    for (int j = 0; j < N; ++j)
      for (int i = 0; i < N; ++i) ze_[i + j * N] = i == j ? Scalar(1) : Scalar(0);
    for (int i = 0; i < N; ++i) {
      Scalar s = 0;
      for (int l = 0; l < N; ++l) s += w_[i + l * N] * qd[l];
      wqd_[i] = s;
    }
    int steps = 0;
    for (int level = 0; level <= K; ++level) {
      const bool task = level < K;
      const Scalar* a = task ? j_ + level_offsets[level] : w_;
      const int lda = task ? M : N;
      const int m = task ? level_rows[level] : N;
      const Scalar* b = task ? v.data() + level_offsets[level] : wqd_;
      const Scalar anorm = task ? jnorm_[level] : wnorm_;
      // Warm start, levels after the first: the bounds the previous call's pass of this level
      // did not end with leave the working set (always feasible: q stays; file comment).
      if (warm && level > 0)
        for (int i = 0; i < N; ++i)
          if (!held_[i] && side_[i] != 0 && side_[i] != warm_side_[level][i]) side_[i] = 0;
      if (!solve_level(a, lda, m, b, anorm, steps)) {
        rep.step_cap_hit = true;
        rep.capped_level = level + 1;
        rep.optimal = false;
        break;
      }
      for (int i = 0; i < N; ++i) warm_side_[level][i] = side_[i];
      if (task) rep.rank[level] = append_rows(a, lda, m, rank_rel_ * anorm);
    }
    rep.iterations = steps;
    // The next call starts warm unless this pass was capped (no finished working sets) or
    // ended with no joint on a bound but the held ones (the unbounded fast path may apply
    // again). On a bound, not in W: build_z leaves a bound dependent on E out of W.
    bool any_bound = false;
    for (int i = 0; i < N; ++i)
      any_bound = any_bound || (!held_[i] && (q_[i] == lo[i] || q_[i] == hi[i]));
    warm_valid_ = !rep.step_cap_hit && any_bound;
    for (int i = 0; i < N; ++i) x[i] = q_[i];
  }

  /// z_ <- orthonormal basis of null([E; I_W]). Returns its dimension d.
  ///
  /// Fast path: null([E; I_W]) is zero on the rows of W and, on the free joints F, null(E_F)
  /// (E_F: E's columns at F, me x |F|). When a Householder QR of E_F^T proves that E_F has full
  /// row rank (every singular value above the independence threshold tz, which for orthonormal
  /// E is the same scale as the row-norm test below; 1 / ||R^-1||_F bounds the smallest one),
  /// every bound of W is independent and Z = the complement of its Q, scattered into the rows
  /// of F: one QR of |F| x me instead of |W| downdates of an N x de basis (none at the first
  /// level, where E is empty and Z is a set of unit vectors). The QR is of the current working
  /// set, so a drop costs the same as a fresh start and nothing is recomputed per bound.
  ///
  /// Otherwise (E_F not provably of full row rank), the sequential rule: E's null space (ze_),
  /// downdated by the bounds of the working set, held joints first; a bound dependent on E and
  /// the bounds before it leaves the working set (p_i = 0 for every step on this face anyway).
  int build_z() noexcept {
    ef_valid_ = false;
    int nf = 0;
    for (int i = 0; i < N; ++i)
      if (side_[i] == 0) fidx_[nf++] = i;
    nf_ = nf;
    if (nf >= me_) {
      const int d = nf - me_;
      bool ok = true;
      if (me_ > 0) {
        for (int r = 0; r < me_; ++r)
          for (int f = 0; f < nf; ++f) efq_[f + r * nf] = et_[fidx_[f] + r * N];
        detail::lex::householder_qr(efq_, nf, me_, eftau_);
        ok = detail::lex::triangular_certifies_rank(efq_, nf, me_, tz_, ssig_);
        if (ok) detail::lex::complement_from_qr(efq_, nf, me_, nb_, eftau_);
        ef_valid_ = ok;  // the QR of E_F^T, kept for the multipliers of this working set
      }
      if (ok) {
        for (int i = 0; i < N * d; ++i) z_[i] = 0;
        for (int c = 0; c < d; ++c)
          for (int f = 0; f < nf; ++f)
            z_[fidx_[f] + c * N] = me_ > 0 ? nb_[f + c * nf] : (f == c ? Scalar(1) : Scalar(0));
        return d;
      }
    }
    if (ze_stale_) {
      for (int i = 0; i < N * me_; ++i) nb_[i] = et_[i];
      detail::lex::orthonormal_complement(nb_, N, me_, ze_, stau_);
      ze_stale_ = false;
    }
    for (int i = 0; i < N * de_; ++i) z_[i] = ze_[i];
    int d = de_;
    for (int pass = 0; pass < 2; ++pass)
      for (int i = 0; i < N; ++i) {
        if (side_[i] == 0 || held_[i] != (pass == 0)) continue;
        if (d > 0 && detail::lex::row_norm2(z_, N, d, i) > tz2_)
          d = detail::lex::downdate(z_, N, d, i, g_, hv_);
        else
          side_[i] = 0;
      }
    return d;
  }

  /// One level: min ||A q - b||^2 over {E q fixed} and the box, from the feasible q_ (file
  /// comment, "Bounded map"). false when the step cap stopped it.
  bool solve_level(const Scalar* a, int lda, int m, const Scalar* b, Scalar anorm,
                   int& steps) noexcept {
    const Scalar eps = std::numeric_limits<Scalar>::epsilon();
    const Scalar tol_rank = rank_rel_ * anorm;
    Scalar bnorm = 0;
    for (int i = 0; i < m; ++i) bnorm += b[i] * b[i];
    bnorm = std::sqrt(bnorm);
    const Scalar tau_mult =
        Scalar(1e3) * eps * tol_factor_ * anorm * (anorm * scale_ * std::sqrt(Scalar(N)) + bnorm);
    // The level's rows, row-major (row i at ar_ + i N): every product below is then over N
    // contiguous entries, N known at compile time.
    for (int i = 0; i < m; ++i)
      for (int l = 0; l < N; ++l) ar_[i * N + l] = a[i + l * lda];
    int d = build_z();
    int last_drop = -1;
    for (;;) {
      if (steps >= max_steps_) return false;
      ++steps;
      // p = Z (A Z)^+ (b - A q): the minimum-norm minimiser over the working face.
      for (int i = 0; i < m; ++i) {
        Scalar s = b[i];
        for (int l = 0; l < N; ++l) s -= ar_[i * N + l] * q_[l];
        r_[i] = s;
      }
      for (int l = 0; l < N; ++l) p_[l] = 0;
      if (d > 0) {
        for (int c = 0; c < d; ++c)
          for (int i = 0; i < m; ++i) {
            Scalar s = 0;
            for (int l = 0; l < N; ++l) s += ar_[i * N + l] * z_[l + c * N];
            b_[i + c * m] = s;
          }
        detail::lex::min_norm_solve(b_, m, d, r_, tol_rank, y_, static_cast<Scalar*>(nullptr),
                                    work());
        for (int l = 0; l < N; ++l) {
          Scalar s = 0;
          for (int c = 0; c < d; ++c) s += z_[l + c * N] * y_[c];
          p_[l] = s;
        }
      }
      // Ratio test over the joints outside the working set (lowest index on ties). A joint
      // whose row of Z is at or below the independence threshold is dependent on [E; I_W]: q_i
      // is constant on the working face, p_i is round-off, and its bound cannot block (it holds
      // at every point of the face; the clamp below keeps it exact). Invariant: a blocker is
      // always independent of [E; I_W], so it joins W and d drops by one; between two full
      // steps there are at most d blocked steps (docs/task-stack.md, "Dependent blockers").
      Scalar alpha = 1;
      int blk = -1;
      signed char bside = 0;
      for (int i = 0; i < N; ++i) {
        if (side_[i] != 0) continue;
        if (d == 0 || !(detail::lex::row_norm2(z_, N, d, i) > tz2_)) continue;
        const Scalar t = q_[i] + p_[i];
        if (t < lo_[i] - ftol_ && p_[i] < 0) {
          Scalar s = (lo_[i] - q_[i]) / p_[i];
          s = s > 0 ? s : Scalar(0);
          if (s < alpha) alpha = s, blk = i, bside = 1;
        } else if (t > hi_[i] + ftol_ && p_[i] > 0) {
          Scalar s = (hi_[i] - q_[i]) / p_[i];
          s = s > 0 ? s : Scalar(0);
          if (s < alpha) alpha = s, blk = i, bside = -1;
        }
      }
      for (int l = 0; l < N; ++l) {
        const Scalar t = q_[l] + alpha * p_[l];
        q_[l] = t < lo_[l] ? lo_[l] : (t > hi_[l] ? hi_[l] : t);
      }
      if (blk >= 0) {
        q_[blk] = bside > 0 ? lo_[blk] : hi_[blk];
        d = detail::lex::downdate(z_, N, d, blk, g_, hv_);
        ef_valid_ = false;  // F lost a joint: build_z's QR of E_F^T is no longer this E_F's
        side_[blk] = bside;
        // Round-off guard (exact arithmetic never gets here): the bound just dropped blocking
        // at once (its multiplier was noise: a true wrong sign makes p point inward). It would
        // repeat the same step; q is the optimum of the face to the tolerances, so the level
        // ends.
        if (blk == last_drop && alpha == Scalar(0)) return true;
        last_drop = -1;
        continue;
      }
      last_drop = -1;
      // Optimum of the working face. Multipliers of A^T (A q - b) = E^T mu + sum lambda_i e_i.
      bool any = false;
      for (int i = 0; i < N; ++i) any = any || (side_[i] != 0 && !held_[i]);
      if (!any) return true;
      for (int i = 0; i < m; ++i) {
        Scalar s = -b[i];
        for (int l = 0; l < N; ++l) s += ar_[i * N + l] * q_[l];
        r_[i] = s;
      }
      for (int l = 0; l < N; ++l) g_[l] = 0;
      for (int i = 0; i < m; ++i)
        for (int l = 0; l < N; ++l) g_[l] += ar_[i * N + l] * r_[i];
      for (int r = 0; r < N; ++r) mu_[r] = 0;
      if (me_ > 0 && ef_valid_) {
        // build_z's QR of this working set's E_F^T = Q [R; 0] (R certified nonsingular, every
        // singular value > tz): mu is the least-squares solution of E_F^T mu = g_F, i.e. of the
        // normal equations E_F E_F^T mu = E_F g_F below, R mu = (Q^T g_F)(0..me-1).
        const int nf = nf_;
        for (int f = 0; f < nf; ++f) r_[f] = g_[fidx_[f]];
        for (int j = 0; j < me_; ++j) detail::lex::apply_reflector(efq_, nf, j, eftau_, r_);
        for (int i = me_ - 1; i >= 0; --i) {
          Scalar s = r_[i];
          for (int l = i + 1; l < me_; ++l) s -= efq_[i + l * nf] * mu_[l];
          mu_[i] = s / efq_[i + i * nf];
        }
      } else if (me_ > 0) {
        // E_F E_F^T mu = E_F g_F, with E_F E_F^T = I - E_W E_W^T (E has orthonormal rows):
        // positive definite because E_F has full row rank (the invariant of W). The Jacobi
        // least-squares solve is the fallback when round-off says otherwise.
        for (int r = 0; r < me_; ++r) {
          Scalar h = 0;
          for (int i = 0; i < N; ++i)
            if (side_[i] == 0) h += et_[i + r * N] * g_[i];
          mu_[r] = h;
          for (int c = 0; c <= r; ++c) {
            Scalar s = r == c ? Scalar(1) : Scalar(0);
            for (int i = 0; i < N; ++i)
              if (side_[i] != 0) s -= et_[i + r * N] * et_[i + c * N];
            b_[r + c * me_] = s;
          }
        }
        if (!detail::lex::cholesky_solve(b_, me_, mu_, Scalar(1e3) * eps)) {
          int nf = 0;
          for (int i = 0; i < N; ++i)
            if (side_[i] == 0) fidx_[nf++] = i;
          for (int r = 0; r < me_; ++r)
            for (int f = 0; f < nf; ++f) b_[f + r * nf] = et_[fidx_[f] + r * N];
          for (int f = 0; f < nf; ++f) r_[f] = g_[fidx_[f]];
          detail::lex::min_norm_solve(b_, nf, me_, r_, rank_rel_, mu_,
                                      static_cast<Scalar*>(nullptr), work());
        }
      }
      int worst = -1;
      Scalar wscore = tau_mult;
      for (int i = 0; i < N; ++i) {
        if (side_[i] == 0 || held_[i]) continue;
        Scalar lam = g_[i];
        for (int r = 0; r < me_; ++r) lam -= et_[i + r * N] * mu_[r];
        const Scalar score = side_[i] > 0 ? -lam : lam;
        if (score > wscore) wscore = score, worst = i;
      }
      if (worst < 0) return true;
      side_[worst] = 0;
      last_drop = worst;
      d = build_z();
    }
  }

  /// After level L: E gains an orthonormal basis of the row space of A beyond E (rank rule,
  /// threshold tol), ze_ becomes E's null space. Returns the number of rows added.
  int append_rows(const Scalar* a, int lda, int m, Scalar tol) noexcept {
    // sa_ (N x m) = R^T, R = A - (A E^T) E.
    for (int i = 0; i < m; ++i) {
      for (int r = 0; r < me_; ++r) {
        Scalar s = 0;
        for (int l = 0; l < N; ++l) s += a[i + l * lda] * et_[l + r * N];
        mu_[r] = s;
      }
      for (int l = 0; l < N; ++l) {
        Scalar s = a[i + l * lda];
        for (int r = 0; r < me_; ++r) s -= mu_[r] * et_[l + r * N];
        sa_[l + i * N] = s;
      }
      // A row that repeats E (norm <= tol) is zero (as in detail::lex::min_norm_solve).
      Scalar n2 = 0;
      for (int l = 0; l < N; ++l) n2 += sa_[l + i * N] * sa_[l + i * N];
      if (!(n2 > tol * tol))
        for (int l = 0; l < N; ++l) sa_[l + i * N] = 0;
    }
    // Fast path (the common full-rank case): a Householder QR of R^T whose triangle proves
    // every singular value > tol (detail::lex::triangular_certifies_rank: 1 / ||R^-1||_F is a
    // lower bound of the smallest one) has rank m under the rank rule, and the first m columns
    // of its Q span the same row space as the m singular vectors the SVD would give. Possible
    // only when m <= N - me_ (the rows beyond E live in an (N - me_)-dimensional space) and no
    // row was zeroed (a zero column gives R_jj = 0, which the certificate rejects); otherwise,
    // or when the QR cannot prove it, the truncating Jacobi SVD.
    bool qr = m <= N - me_;
    if (qr) {
      for (int i = 0; i < N * m; ++i) sv_[i] = sa_[i];
      detail::lex::householder_qr(sv_, N, m, stau_);
      qr = detail::lex::triangular_certifies_rank(sv_, N, m, tol, ssig_);
      if (qr) {
        for (int k = 0; k < m; ++k) {
          Scalar* e = sa_ + k * N;
          for (int l = 0; l < N; ++l) e[l] = l == k ? Scalar(1) : Scalar(0);
          for (int j = m - 1; j >= 0; --j) detail::lex::apply_reflector(sv_, N, j, stau_, e);
          ssig_[k] = 1;  // e is a unit vector already
        }
      }
    }
    if (!qr)
      detail::jacobi_svd(detail::MatrixView<Scalar>{sa_, N, m, N}, ssig_,
                         detail::MatrixView<Scalar>{nullptr, m, m, m});
    int added = 0;
    for (int k = 0; k < m && me_ < N; ++k) {
      if (!qr && !(ssig_[k] > tol)) break;
      Scalar* e = et_ + me_ * N;
      for (int l = 0; l < N; ++l) e[l] = sa_[l + k * N] / ssig_[k];
      // One re-orthogonalisation pass against E, then renormalise.
      for (int r = 0; r < me_; ++r) {
        Scalar s = 0;
        for (int l = 0; l < N; ++l) s += et_[l + r * N] * e[l];
        for (int l = 0; l < N; ++l) e[l] -= s * et_[l + r * N];
      }
      Scalar n2 = 0;
      for (int l = 0; l < N; ++l) n2 += e[l] * e[l];
      const Scalar inv = Scalar(1) / std::sqrt(n2);
      for (int l = 0; l < N; ++l) e[l] *= inv;
      ++me_;
      ++added;
    }
    if (added > 0) {
      ze_stale_ = true;  // null(E) is rebuilt only when build_z() needs it
      de_ = N - me_;
    }
    return added;
  }

  Scalar j_[M * N] = {};
  Scalar jh_[M * N] = {};
  Scalar w_[N * N] = {};
  Scalar winv_[N * N] = {};
  Scalar jnorm_[K] = {};
  Scalar jhnorm_[K] = {};
  Scalar wnorm_ = 0;
  bool winv_diag_ = false;  // W^-1 has exact zeros off its diagonal
  Scalar rank_rel_ = 0;
  Scalar tol_factor_ = 1;
  int max_steps_ = 0;
  // Scratch.
  Scalar z_[N * N] = {};
  Scalar z2_[N * N] = {};
  Scalar nb_[N * N] = {};
  Scalar b_[kLd * N] = {};
  Scalar r_[kLd] = {};
  Scalar y_[N] = {};
  Scalar sa_[kLd * N] = {};
  Scalar ar_[kLd * N] = {};  // solve_level's A, row-major
  Scalar sv_[N * N] = {};
  Scalar ssig_[kLd] = {};
  Scalar stau_[kLd] = {};
  // Bounded path state (valid during one call).
  Scalar q_[N] = {};
  Scalar p_[N] = {};
  Scalar g_[N] = {};
  Scalar hv_[N] = {};
  Scalar mu_[N] = {};
  Scalar wqd_[N] = {};
  Scalar et_[N * N] = {};  // E^T: me_ orthonormal columns
  Scalar ze_[N * N] = {};  // null(E): de_ orthonormal columns
  int fidx_[N] = {};
  signed char side_[N] = {};  // 0 free, +1 lower bound in the working set, -1 upper
  bool held_[N] = {};
  int me_ = 0;
  int de_ = N;
  const Scalar* lo_ = nullptr;
  const Scalar* hi_ = nullptr;
  Scalar scale_ = 0;
  Scalar ftol_ = 0;
  Scalar tz_ = 0;
  Scalar tz2_ = 0;
  bool ze_stale_ = false;  // ze_ is not yet null(E) of the current E
  // build_z's Householder QR of E_F^T (nf_ x me_, ld nf_) for the free joints fidx_[0..nf_),
  // valid (ef_valid_) until the working set changes.
  Scalar efq_[N * N] = {};
  Scalar eftau_[N] = {};
  int nf_ = 0;
  bool ef_valid_ = false;
  // Warm start (across calls): the working set each level ended with in the last bounded call.
  signed char warm_side_[K + 1][N] = {};
  bool warm_valid_ = false;
  bool warm_enabled_ = true;
};

template <int N, int... Ms>
using TaskStack = BasicTaskStack<double, N, Ms...>;

}  // namespace primap
