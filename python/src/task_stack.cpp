/// \file python/src/task_stack.cpp
/// primap.TaskStack (docs/task-stack.md, docs/python.md "TaskStack") for any n <= 12 joints and
/// K = 1 .. 4 levels of at most 12 rows each, from eight instantiations in two size families:
/// TaskStack<6, 6, .., 6> (K levels of 6 rows over 6 joints) when n <= 6 and every level has
/// <= 6 rows, else TaskStack<12, 12, .., 12>; the small family keeps the padding cheap for the
/// common small problems (docs/python.md, "Speed"). The padding (docs/python.md, "TaskStack"):
///  - each level is padded with zero rows and v = 0 there: a zero row adds 0 to the level's
///    residual ||J_k q - v_k|| and nothing to its rank or to any B_k's row space;
///  - padding joints n .. NP-1 get zero Jacobian columns, W is block-diagonal with c I on the
///    padding (c = max |w_ij|, bind_common.hpp pad_weight) and qd = 0 there: in z = W (q - qd)
///    the padding coordinates meet no level, so the minimum-norm z is 0 there and q_i = 0;
///  - for the box, lo_i = hi_i = 0 on the padding (the joint is held, docs/task-stack.md).
/// The options are those of the unpadded class TaskStack<n, m_1, .., m_K>: rank tolerance
/// 16 eps max(n, sum m_k) and step cap 8 (n + 1) (K + 1), passed explicitly because the padded
/// class's defaults use N = NP and M = NP K. The remaining tolerances (feasibility, independence,
/// multipliers) use N = NP: at most NP / n looser than the unpadded class's.

#include "primap/mapping/task_stack.hpp"

#include <nanobind/stl/pair.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>

#include "bind_common.hpp"
#include "primap/detail/dense.hpp"

namespace primap::python {

namespace {

constexpr int kN = kMaxJoints;
constexpr int kLevelRows = 12;  ///< rows of each padded level (the large family)
constexpr int kSmall = 6;       ///< joints and rows per level of the small family
constexpr int kMaxLevels = 4;
constexpr int kMaxStackRows = kLevelRows * kMaxLevels;

using StackMatrix = Eigen::Matrix<double, kMaxStackRows, kN>;  // leading K * 12 rows used
using StackVector = Eigen::Matrix<double, kMaxStackRows, 1>;

/// What one map() call did, for any K (the C++ Report with its K-vectors copied out).
struct StackReport {
  int levels = 0;
  std::array<double, kMaxLevels> residual{};
  std::array<int, kMaxLevels> rank{};
  int iterations = 0;
  JointMask at_lower = 0, at_upper = 0;
  bool box_active = false, step_cap_hit = false, optimal = true;
  int capped_level = 0;
};

/// The padded TaskStack of any K.
class StackBase {
 public:
  virtual ~StackBase() = default;
  virtual Status set_jacobian(const StackMatrix& J) noexcept = 0;
  virtual Status map(const StackVector& v, const PadVector& qd, PadVector& q,
                     StackReport& rep) noexcept = 0;
  virtual Status map(const StackVector& v, const PadVector& qd, const PadVector& lo,
                     const PadVector& hi, PadVector& q, StackReport& rep) noexcept = 0;
  virtual int max_steps() const noexcept = 0;
  virtual double rank_tolerance() const noexcept = 0;
  /// NP: the joints of the instantiation (6 or 12).
  virtual int padded_joints() const noexcept = 0;
};

/// TaskStack<NP, Ms...> on the leading NP joints and sum(Ms) rows of the padded storage; q is
/// 0 past NP.
template <int NP, int... Ms>
class StackImpl final : public StackBase {
 public:
  using TS = TaskStack<NP, Ms...>;
  static constexpr int K = TS::K;
  StackImpl(const StackMatrix& J, const PadMatrix& W, const TaskStackOptions<double>& o)
      : ts_(J.template topLeftCorner<TS::M, NP>(), W.template topLeftCorner<NP, NP>(), o) {}
  Status set_jacobian(const StackMatrix& J) noexcept override {
    return ts_.set_jacobian(J.template topLeftCorner<TS::M, NP>());
  }
  Status map(const StackVector& v, const PadVector& qd, PadVector& q,
             StackReport& rep) noexcept override {
    typename TS::Report r;
    typename TS::JointVector x;
    const Status st = ts_.map(v.template head<TS::M>(), qd.template head<NP>(), x, r);
    if (st == Status::ok) commit(x, r, q, rep);
    return st;
  }
  Status map(const StackVector& v, const PadVector& qd, const PadVector& lo, const PadVector& hi,
             PadVector& q, StackReport& rep) noexcept override {
    typename TS::Report r;
    typename TS::JointVector x;
    const Status st = ts_.map(v.template head<TS::M>(), qd.template head<NP>(),
                              lo.template head<NP>(), hi.template head<NP>(), x, r);
    if (st == Status::ok) commit(x, r, q, rep);
    return st;
  }
  int padded_joints() const noexcept override { return NP; }
  int max_steps() const noexcept override { return ts_.max_steps(); }
  double rank_tolerance() const noexcept override { return ts_.rank_tolerance(); }

 private:
  static void commit(const typename TS::JointVector& x, const typename TS::Report& r, PadVector& q,
                     StackReport& rep) noexcept {
    q.setZero();
    q.template head<NP>() = x;
    rep.levels = K;
    for (int k = 0; k < K; ++k) {
      rep.residual[k] = r.residual[k];
      rep.rank[k] = r.rank[k];
    }
    rep.iterations = r.iterations;
    rep.at_lower = r.at_lower;
    rep.at_upper = r.at_upper;
    rep.box_active = r.box_active;
    rep.step_cap_hit = r.step_cap_hit;
    rep.capped_level = r.capped_level;
    rep.optimal = r.optimal;
  }
  TS ts_;
};

/// The padded class for K levels: the small family <6, 6, ..> (lr == 6) or <12, 12, ..>.
std::unique_ptr<StackBase> make_stack(int K, int lr, const StackMatrix& J, const PadMatrix& W,
                                      const TaskStackOptions<double>& o) {
  if (lr == kSmall) {
    switch (K) {
      case 1:
        return std::make_unique<StackImpl<6, 6>>(J, W, o);
      case 2:
        return std::make_unique<StackImpl<6, 6, 6>>(J, W, o);
      case 3:
        return std::make_unique<StackImpl<6, 6, 6, 6>>(J, W, o);
      default:
        return std::make_unique<StackImpl<6, 6, 6, 6, 6>>(J, W, o);
    }
  }
  switch (K) {
    case 1:
      return std::make_unique<StackImpl<12, 12>>(J, W, o);
    case 2:
      return std::make_unique<StackImpl<12, 12, 12>>(J, W, o);
    case 3:
      return std::make_unique<StackImpl<12, 12, 12, 12>>(J, W, o);
    default:
      return std::make_unique<StackImpl<12, 12, 12, 12, 12>>(J, W, o);
  }
}

class PyTaskStack {
 public:
  PyTaskStack(nb::handle J, nb::handle W, nb::handle levels) {
    const char* who = "TaskStack";
    // levels: a sequence of K positive ints, each <= 12.
    nb::sequence seq;
    if (!nb::try_cast(levels, seq) || nb::isinstance<nb::str>(levels))
      throw nb::type_error("TaskStack: levels must be a sequence of ints (rows of each level)");
    const size_t K = nb::len(seq);
    if (K < 1 || K > static_cast<size_t>(kMaxLevels))
      throw nb::value_error(("TaskStack: levels has " + std::to_string(K) + " entries; 1 .. " +
                             std::to_string(kMaxLevels) +
                             " levels are supported (docs/python.md, \"TaskStack\")")
                                .c_str());
    K_ = static_cast<int>(K);
    m_ = 0;
    for (int k = 0; k < K_; ++k) {
      int r = 0;
      if (!nb::try_cast(seq[k], r) || nb::isinstance<nb::bool_>(seq[k]))
        throw nb::type_error("TaskStack: levels must be a sequence of ints (rows of each level)");
      if (r < 1 || r > kLevelRows)
        throw nb::value_error(("TaskStack: level " + std::to_string(k + 1) + " has " +
                               std::to_string(r) + " rows; each level needs 1 .. " +
                               std::to_string(kLevelRows) + " rows (docs/python.md)")
                                  .c_str());
      rows_[k] = r;
      m_ += r;
    }
    const auto [rows, cols] = matrix_shape(J, who, "J", kMaxStackRows, kN);
    if (rows != m_)
      throw nb::value_error(("TaskStack: J must have shape (sum(levels), n) = (" +
                             std::to_string(m_) + ", n), got " + std::to_string(rows) + " rows")
                                .c_str());
    n_ = cols;
    bool small = n_ <= kSmall;
    for (int k = 0; k < K_; ++k) small = small && rows_[k] <= kSmall;
    lr_ = small ? kSmall : kLevelRows;
    StackMatrix j;
    read_jacobian(J, who, j);
    PadMatrix w = PadMatrix::Zero();
    read_matrix(W, who, "W", n_, n_, w.data(), kN);
    check_weight(w);
    auto wp = w.topLeftCorner(kN, kN);
    pad_weight(wp, n_, false);
    TaskStackOptions<double> o;
    // The unpadded class's defaults (file comment).
    o.rank_tolerance = 16 * std::numeric_limits<double>::epsilon() * (n_ > m_ ? n_ : m_);
    o.max_steps = 8 * (n_ + 1) * (K_ + 1);
    // Every call cold (docs/task-stack.md, "Warm start"): a Python call's q depends on its own
    // inputs only, bit for bit, as before the warm start existed.
    o.warm_start = false;
    impl_ = make_stack(K_, lr_, j, w, o);
  }

  std::pair<nb::object, StackReport> map(nb::handle v, nb::handle qd, nb::handle lo,
                                         nb::handle hi) {
    PadVector q;
    StackReport rep;
    solve("TaskStack.map", v, qd, lo, hi, q, rep);
    const JointMask real = (JointMask{1} << n_) - 1;
    rep.at_lower &= real;
    rep.at_upper &= real;
    return {new_vector(q.data(), n_), rep};
  }

  /// The padded solution (all 12 joints), for the test that the padding comes out 0.
  nb::object map_padded(nb::handle v, nb::handle qd, nb::handle lo, nb::handle hi) {
    PadVector q;
    StackReport rep;
    solve("TaskStack._map_padded", v, qd, lo, hi, q, rep);
    return new_vector(q.data(), impl_->padded_joints());
  }

  void set_jacobian(nb::handle J) {
    StackMatrix j;
    read_jacobian(J, "TaskStack.set_jacobian", j);
    const Status st = impl_->set_jacobian(j);
    if (st != Status::ok)
      raise_status("TaskStack.set_jacobian", st,
                   "J holds NaN or Inf; the previous Jacobian is kept");
  }

  int n() const noexcept { return n_; }
  int K() const noexcept { return K_; }
  nb::tuple levels() const {
    nb::list l;
    for (int k = 0; k < K_; ++k) l.append(rows_[k]);
    return nb::tuple(l);
  }
  const StackBase& impl() const noexcept { return *impl_; }

 private:
  void solve(const char* fn, nb::handle v, nb::handle qd, nb::handle lo, nb::handle hi,
             PadVector& q, StackReport& rep) {
    const bool box = !lo.is_none() || !hi.is_none();
    if (box && (lo.is_none() || hi.is_none()))
      throw nb::type_error((std::string(fn) + ": give both lo and hi, or neither").c_str());
    StackVector vp = StackVector::Zero();
    PadVector c = PadVector::Zero();
    read_v(v, fn, vp);
    read_vector(qd, fn, "qd", n_, c.data());
    Status st;
    if (box) {
      // lo_i = hi_i = 0 holds the padding joints at 0 (file comment).
      PadVector l = PadVector::Zero(), h = PadVector::Zero();
      read_vector(lo, fn, "lo", n_, l.data());
      read_vector(hi, fn, "hi", n_, h.data());
      st = impl_->map(vp, c, l, h, q, rep);
    } else {
      st = impl_->map(vp, c, q, rep);
    }
    if (st != Status::ok)
      raise_status(fn, st,
                   st == Status::out_of_range ? "lo_i > hi_i for some joint"
                                              : "v, qd, lo or hi holds NaN or Inf");
  }
  /// J (m x n) into the padded rows: level k's rows start at 12 k; the rest stays 0.
  void read_jacobian(nb::handle h, const char* fn, StackMatrix& j) const {
    Eigen::Matrix<double, kMaxStackRows, kN> dense =
        Eigen::Matrix<double, kMaxStackRows, kN>::Zero();
    read_matrix(h, fn, "J", m_, n_, dense.data(), kMaxStackRows);
    j.setZero();
    int src = 0;
    for (int k = 0; k < K_; ++k) {
      j.block(lr_ * k, 0, rows_[k], kN) = dense.block(src, 0, rows_[k], kN);
      src += rows_[k];
    }
  }
  void read_v(nb::handle h, const char* fn, StackVector& vp) const {
    double d[kMaxStackRows];
    read_vector(h, fn, "v", m_, d);
    int src = 0;
    for (int k = 0; k < K_ && k < kMaxLevels; ++k)
      for (int i = 0; i < rows_[k] && i < kLevelRows; ++i) vp[lr_ * k + i] = d[src++];
  }
  /// W's check at its real size n: the test and the message of TaskStack<n, ...>'s constructor.
  void check_weight(const PadMatrix& w) const {
    for (int j = 0; j < n_; ++j)
      for (int i = 0; i < n_; ++i)
        if (!std::isfinite(w(i, j)))
          throw invalid_argument("TaskStack: W contains a non-finite entry (NaN or Inf)");
    double inv[kN * kN], work[kN * kN];
    const double rcond = detail::lu_inverse(detail::ConstMatrixView<double>{w.data(), n_, n_, kN},
                                            detail::MatrixView<double>{inv, n_, n_, n_}, work);
    const double rcond_min = std::numeric_limits<double>::epsilon() * n_;
    if (!(rcond > rcond_min)) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "TaskStack: W must be nonsingular (1-norm reciprocal condition number %.3g, "
                    "needs > %.3g)",
                    rcond, rcond_min);
      throw invalid_argument(buf);
    }
  }

  int n_ = 0, K_ = 0, m_ = 0;
  int lr_ = kLevelRows;  ///< rows (and joints) per padded level: kSmall or kLevelRows
  std::array<int, kMaxLevels> rows_{};
  std::unique_ptr<StackBase> impl_;
};

nb::object residual_array(const StackReport& r) {
  return new_vector(r.residual.data(), r.levels);
}

nb::object rank_array(const StackReport& r) {
  static nb::object* array = new nb::object(nb::module_::import_("numpy").attr("array"));
  nb::list l;
  for (int k = 0; k < r.levels; ++k) l.append(r.rank[k]);
  return (*array)(l, "int64");
}

}  // namespace

void bind_task_stack(nb::module_& m) {
  using namespace nb::literals;
  m.attr("MAX_LEVELS") = kMaxLevels;
  m.attr("MAX_LEVEL_ROWS") = kLevelRows;

  nb::class_<StackReport>(m, "TaskStackReport",
                          "What one TaskStack.map() call did (docs/task-stack.md). Masks: bit i "
                          "= joint i.")
      .def_prop_ro("residual", &residual_array,
                   "(K,) float64: ||J_k q - v_k|| of each level at the returned q")
      .def_prop_ro("rank", &rank_array,
                   "(K,) int64: directions level k adds to the levels above (rank rule); 0 "
                   "for a level that repeats them")
      .def_ro("iterations", &StackReport::iterations, "active-set steps (0 without the box)")
      .def_ro("at_lower", &StackReport::at_lower, "joints at their lower bound (0 without box)")
      .def_ro("at_upper", &StackReport::at_upper, "joints at their upper bound (0 without box)")
      .def_ro("box_active", &StackReport::box_active,
              "the unbounded solution was outside the box and the active-set method ran")
      .def_ro("step_cap_hit", &StackReport::step_cap_hit,
              "max_steps was reached: q is in the box and meets the levels before capped_level")
      .def_ro("capped_level", &StackReport::capped_level,
              "1..K: the level the cap interrupted; K + 1: the weight level; 0: not capped")
      .def_ro("optimal", &StackReport::optimal,
              "q is the lexicographic optimum (False only with step_cap_hit)")
      .def("__repr__", [](const StackReport& r) {
        std::string s = "primap.TaskStackReport(rank=[";
        for (int k = 0; k < r.levels; ++k) s += (k ? ", " : "") + std::to_string(r.rank[k]);
        return s + "], iterations=" + std::to_string(r.iterations) +
               ", box_active=" + (r.box_active ? "True" : "False") +
               ", optimal=" + (r.optimal ? "True" : "False") + ")";
      });

  nb::class_<PyTaskStack>(
      m, "TaskStack",
      "Lexicographic (strict-priority) task stack of K levels over n joints\n"
      "(docs/task-stack.md): level 1 minimises ||J_1 q - v_1||^2, level k minimises\n"
      "||J_k q - v_k||^2 over the minimisers of the levels above (a conflicting or repeated\n"
      "level never disturbs them), and among all of those q minimises ||W (q - qd)||^2.\n"
      "With lo and hi, everything holds inside the box lo <= q <= hi (lo_i == hi_i holds\n"
      "joint i), solved by an active-set method of at most 8 (n + 1) (K + 1) steps.\n\n"
      "Shapes: J (sum(levels), n) with level 1's rows first, W (n, n) nonsingular,\n"
      "1 <= n <= 12, 1 <= K = len(levels) <= 4, 1 <= levels[k] <= 12 (so at most 48 rows).\n"
      "Invalid configurations raise ValueError with the C++ message.")
      .def(nb::init<nb::handle, nb::handle, nb::handle>(), "J"_a, "W"_a, "levels"_a,
           nb::sig("def __init__(self, J: numpy.typing.ArrayLike, W: numpy.typing.ArrayLike, "
                   "levels: collections.abc.Sequence[int]) -> None"),
           "Builds and validates the stack (J finite, W finite and nonsingular).")
      .def("map", &PyTaskStack::map, "v"_a, "qd"_a, "lo"_a = nb::none(), "hi"_a = nb::none(),
           nb::sig("def map(self, v: numpy.typing.ArrayLike, qd: numpy.typing.ArrayLike, "
                   "lo: numpy.typing.ArrayLike | None = None, hi: numpy.typing.ArrayLike | "
                   "None = None) -> tuple[numpy.typing.NDArray[numpy.float64], "
                   "TaskStackReport]"),
           "(q, report) for v (sum(levels),) and qd (n,); with lo, hi (n,) the box\n"
           "lo <= q <= hi. Raises ValueError naming the status: non_finite_input (NaN or\n"
           "Inf), out_of_range (lo_i > hi_i); nothing is changed then.")
      .def("_map_padded", &PyTaskStack::map_padded, "v"_a, "qd"_a, "lo"_a = nb::none(),
           "hi"_a = nb::none(), "The padded 12-joint solution (tests only).")
      .def_prop_ro(
          "_padded_joints", [](const PyTaskStack& t) { return t.impl().padded_joints(); },
          "joints of the padded instantiation, 6 or 12 (tests only)")
      .def("set_jacobian", &PyTaskStack::set_jacobian, "J"_a,
           nb::sig("def set_jacobian(self, J: numpy.typing.ArrayLike) -> None"),
           "Replaces J (same shape; every cycle on an arm). Raises ValueError\n"
           "(non_finite_input) and keeps the old J on NaN or Inf.")
      .def_prop_ro("n", &PyTaskStack::n, "number of joints")
      .def_prop_ro("K", &PyTaskStack::K, "number of levels")
      .def_prop_ro("levels", &PyTaskStack::levels, "rows of each level")
      .def_prop_ro(
          "max_steps", [](const PyTaskStack& t) { return t.impl().max_steps(); },
          "cap on active-set steps per bounded call: 8 (n + 1) (K + 1)")
      .def_prop_ro(
          "rank_tolerance", [](const PyTaskStack& t) { return t.impl().rank_tolerance(); },
          "relative rank threshold: 16 eps max(n, sum(levels))")
      .def("__repr__", [](const PyTaskStack& t) {
        std::string s = "primap.TaskStack(n=" + std::to_string(t.n()) + ", levels=(";
        nb::tuple l = t.levels();
        for (size_t k = 0; k < l.size(); ++k)
          s += (k ? ", " : "") + std::to_string(nb::cast<int>(l[k]));
        return s + (l.size() == 1 ? ",))" : "))");
      });
}

}  // namespace primap::python
