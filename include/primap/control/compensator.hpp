#pragma once
/// \file compensator.hpp
/// Discrete single-input single-output compensators for the per-axis pointing loops.
///
/// The paper (Section 3, Figure 3) closes one SISO loop per pointing axis, G_alpha(s) and
/// G_beta(s), "found using textbook single-input, single-output compensator designs" and kept
/// unchanged across the experiments. The rig model (docs/control.md)
/// proposes a double integrator, a lead and a roll-off per axis for a 30 Hz crossover at 2 kHz.
///
/// A Compensator is a cascade of at most `MaxSections` second-order sections (biquads) run in
/// transposed direct form II (fixed-size storage inside the object), times an overall gain,
/// followed by an output limiter with anti-windup. It is designed once (throwing
/// primap::invalid_argument on bad configuration) from one of
///   a) a continuous zero/pole/gain design (ZpkDesign), discretised by Tustin's method,
///   b) continuous second-order sections (ContinuousDesign), discretised by Tustin's method,
///   c) discrete second-order sections given directly (DiscreteSection).
/// and then stepped once per control cycle by noexcept, allocation-free, lock-free code.
///
/// The designs (sections, Tustin, building blocks) are compensator_design.hpp, included here.

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <limits>
#include <type_traits>

#include "primap/control/compensator_design.hpp"
#include "primap/status.hpp"

namespace primap {

// ---------------------------------------------------------------------------------------------

/// A discrete SISO compensator: gain * (cascade of at most MaxSections biquads), followed by an
/// output limiter with anti-windup.
///
/// Per cycle (`step`), each section runs in transposed direct form II
///   y = b0 x + s1;   s1' = b1 x - a1 y + s2;   s2' = b2 x - a2 y,
/// which needs two states per section and no history buffers.
///
/// Anti-windup (conditional state update, "clamping"): the candidate output u and the candidate
/// next state are computed; the output is clamped to [lower, upper]. When u is above `upper`
/// and the error drives the output further up (sigma * error > 0), or below `lower` and the error
/// drives it further down (sigma * error < 0), the state update is discarded: the states stay
/// where they were when the limit was reached instead of integrating the error further. Any
/// other sample (inside the limits, or saturated with an error of the opposite sign or zero)
/// commits the update, so as soon as the error reverses the integrators unwind from where the
/// saturation began and the output leaves the limit after a number of samples that does not
/// grow with the time spent saturated. sigma = low_frequency_sign() is the sign of the
/// compensator's low-frequency gain (of lim_{z->1} (1 - z^-1)^m H(z) for m integrators), i.e.
/// the direction in which a constant positive error drives the output.
///
/// Thread-safety: none (one owner, the control thread). All per-cycle members are noexcept and
/// never allocate, lock or block.
///
/// \tparam MaxSections compile-time capacity of the cascade (>= 1).
/// \tparam Scalar      floating-point type of the run-time coefficients, states and signals.
///                     Designs are computed in double and rounded to Scalar once. With float,
///                     poles close to z = 1 (integrators, corners far below fs) lose accuracy
///                     to coefficient rounding; prefer double for such designs.
template <int MaxSections = 4, typename Scalar = double>
class Compensator {
  static_assert(MaxSections >= 1, "MaxSections must be at least 1");
  static_assert(std::is_floating_point<Scalar>::value, "Scalar must be a floating-point type");

 public:
  static constexpr int max_sections = MaxSections;

  /// Unconfigured compensator: no sections, gain 0, so it outputs 0 (a safe default for
  /// members that are configured later); sample_rate_hz() is 0.
  Compensator() noexcept = default;

  /// From a zero/pole/gain continuous design, discretised by (prewarped) Tustin.
  /// Throws primap::invalid_argument (see to_continuous_design and from_continuous).
  static Compensator from_zpk(const ZpkDesign& zpk, const Discretization& disc,
                              const OutputLimits& limits = {}) {
    return from_continuous(to_continuous_design(zpk), disc, limits);
  }

  /// From continuous second-order sections, each discretised by (prewarped) Tustin.
  /// Throws primap::invalid_argument on a bad discretisation (sample rate, prewarp at or above
  /// Nyquist), a bad section (see tustin()), a zero or non-finite gain, more sections than
  /// MaxSections or bad limits.
  static Compensator from_continuous(const ContinuousDesign& design, const Discretization& disc,
                                     const OutputLimits& limits = {}) {
    namespace dc = detail::compensator;
    dc::tustin_constant(disc);  // validate the discretisation before anything else
    check_count(design.sections.size());
    std::vector<DiscreteSection> discrete;
    discrete.reserve(design.sections.size());
    for (std::size_t i = 0; i < design.sections.size(); ++i) {
      try {
        discrete.push_back(tustin(design.sections[i], disc));
      } catch (const invalid_argument& e) {
        dc::fail("section " + std::to_string(i) + ": " +
                 std::string(e.what()).substr(sizeof("Compensator: ") - 1));
      }
    }
    return from_discrete(discrete, design.gain, disc.sample_rate_hz, limits);
  }

  /// From discrete sections H_i(z) directly: C(z) = gain * prod_i H_i(z) at sample_rate_hz [Hz].
  /// Throws primap::invalid_argument on non-finite coefficients, a0 = 0, an all-zero numerator,
  /// more sections than MaxSections, a zero or non-finite gain, a bad sample rate or bad limits.
  static Compensator from_discrete(const std::vector<DiscreteSection>& sections, double gain,
                                   double sample_rate_hz, const OutputLimits& limits = {}) {
    namespace dc = detail::compensator;
    if (!std::isfinite(sample_rate_hz) || sample_rate_hz <= 0.0) {
      dc::fail("sample_rate_hz must be finite and > 0, got " + dc::fmt(sample_rate_hz));
    }
    if (!std::isfinite(gain) || gain == 0.0) {
      dc::fail("gain must be finite and non-zero, got " + dc::fmt(gain));
    }
    check_count(sections.size());
    if (std::isnan(limits.lower) || std::isnan(limits.upper) || !(limits.lower < limits.upper)) {
      dc::fail("output limits must satisfy lower < upper (infinite values allowed), got lower = " +
               dc::fmt(limits.lower) + ", upper = " + dc::fmt(limits.upper));
    }
    Compensator c;
    c.fs_ = sample_rate_hz;
    c.gain_ = static_cast<Scalar>(gain);
    c.lo_ = static_cast<Scalar>(limits.lower);
    c.hi_ = static_cast<Scalar>(limits.upper);
    c.n_ = static_cast<int>(sections.size());
    double sign = gain > 0.0 ? 1.0 : -1.0;
    for (int i = 0; i < c.n_; ++i) {
      const DiscreteSection& s = sections[i];
      const double v[6] = {s.b0, s.b1, s.b2, s.a0, s.a1, s.a2};
      const char* names[6] = {"b0", "b1", "b2", "a0", "a1", "a2"};
      for (int k = 0; k < 6; ++k) {
        if (!std::isfinite(v[k])) {
          dc::fail("discrete section " + std::to_string(i) + ": coefficient " + names[k] +
                   " is not finite (" + dc::fmt(v[k]) + ")");
        }
      }
      if (s.a0 == 0.0) {
        dc::fail("discrete section " + std::to_string(i) +
                 ": a0 must be non-zero (it is the "
                 "coefficient of the current output)");
      }
      if (s.b0 == 0.0 && s.b1 == 0.0 && s.b2 == 0.0) {
        dc::fail("discrete section " + std::to_string(i) +
                 ": numerator is zero (b0 = b1 = b2 = 0): the section blocks everything");
      }
      const double b0 = s.b0 / s.a0, b1 = s.b1 / s.a0, b2 = s.b2 / s.a0;
      const double a1 = s.a1 / s.a0, a2 = s.a2 / s.a0;
      c.c_[i] = {static_cast<Scalar>(b0), static_cast<Scalar>(b1), static_cast<Scalar>(b2),
                 static_cast<Scalar>(a1), static_cast<Scalar>(a2)};
      int num_roots = 0, den_roots = 0;
      const double num_lf = dc::deflated_value_at_one(b0, b1, b2, num_roots);
      const double den_lf = dc::deflated_value_at_one(1.0, a1, a2, den_roots);
      if ((num_lf > 0.0) != (den_lf > 0.0)) sign = -sign;
      c.integrating_[i] = den_roots > 0;
      // DC gain of a non-integrating section (0 if it has a zero at z = 1).
      c.dc_gain_[i] = c.integrating_[i]
                          ? Scalar(0)
                          : static_cast<Scalar>(num_roots > 0 ? 0.0 : num_lf / den_lf);
    }
    c.lf_sign_ = static_cast<Scalar>(sign);
    // Bumpless re-initialisation puts the free output on the last integrating section if the
    // non-integrating sections after it pass DC; otherwise on the last section.
    int last_integrating = -1;
    for (int i = 0; i < c.n_; ++i) {
      if (c.integrating_[i]) last_integrating = i;
    }
    double downstream = 1.0;
    if (last_integrating >= 0) {
      for (int i = last_integrating + 1; i < c.n_; ++i)
        downstream *= static_cast<double>(c.dc_gain_[i]);
    }
    if (last_integrating >= 0 && downstream != 0.0) {
      c.free_ = last_integrating;
      c.free_gain_ = static_cast<Scalar>(downstream * gain);
    } else {
      c.free_ = c.n_ - 1;
      c.free_gain_ = static_cast<Scalar>(gain);
    }
    return c;
  }

  /// One control cycle: feeds `error` [input units] and returns the (limited) output
  /// [output units]. Non-finite error: the state is not updated, the last output is returned and
  /// last_status() is Status::non_finite_input. See step(Scalar, Scalar&) for all outcomes.
  Scalar step(Scalar error) noexcept {
    Scalar out;
    step(error, out);
    return out;
  }

  /// One control cycle reporting its outcome:
  ///  - Status::ok: `output` is the linear output (within the limits), state advanced;
  ///  - Status::saturated: `output` is the limit; the state advanced or was held per the
  ///    anti-windup rule (class comment);
  ///  - Status::non_finite_input: `error` was NaN/Inf; state unchanged, `output` = last output;
  ///  - Status::out_of_range: the result would overflow (unstable design); state unchanged,
  ///    `output` = last output.
  /// The status is also kept for last_status().
  Status step(Scalar error, Scalar& output) noexcept {
    if (!std::isfinite(error)) {
      status_ = Status::non_finite_input;
      output = last_;
      return status_;
    }
    std::array<State, MaxSections> next{};
    Scalar v = error;
    bool finite = true;
    for (int i = 0; i < n_; ++i) {
      const Coeffs& k = c_[i];
      const State& s = s_[i];
      const Scalar y = k.b0 * v + s.s1;
      next[i].s1 = k.b1 * v - k.a1 * y + s.s2;
      next[i].s2 = k.b2 * v - k.a2 * y;
      finite = finite && std::isfinite(next[i].s1) && std::isfinite(next[i].s2);
      v = y;
    }
    const Scalar u = gain_ * v;
    if (!finite || !std::isfinite(u)) {
      status_ = Status::out_of_range;
      output = last_;
      return status_;
    }
    Scalar y = u;
    bool freeze = false;
    saturated_ = false;
    if (u > hi_) {
      y = hi_;
      saturated_ = true;
      freeze = lf_sign_ * error > Scalar(0);
    } else if (u < lo_) {
      y = lo_;
      saturated_ = true;
      freeze = lf_sign_ * error < Scalar(0);
    }
    prev_ = s_;
    if (!freeze) {
      for (int i = 0; i < n_; ++i) s_[i] = next[i];
    }
    last_ = y;
    status_ = saturated_ ? Status::saturated : Status::ok;
    output = y;
    return status_;
  }

  /// Conditional integration from outside: undoes the state update of the last step() (its
  /// output stands), for when a later stage could not deliver that output (e.g. a bounded
  /// mapping that scaled the command down): the integrators then do not wind up on an error
  /// the actuators cannot remove. Only the last step can be undone; a second call changes
  /// nothing more. noexcept.
  void hold_last_step() noexcept { s_ = prev_; }

  /// Zeroes every state and the last output; clears saturation and status. Limits are kept.
  void reset() noexcept {
    for (State& s : s_) s = State{};
    prev_ = s_;
    last_ = Scalar(0);
    saturated_ = false;
    status_ = Status::ok;
  }

  /// Bumpless re-initialisation: sets the states so that the next step(error) returns exactly
  /// `output` (up to rounding) and continues smoothly from there.
  ///
  /// Each section i is given an input x_i and an output y_i and the states
  ///   s1 = y_i - b0 x_i,  s2 = b2 x_i - a2 y_i
  /// (so that its next output with input x_i is y_i; for y_i = H_i(1) x_i this is the section's
  /// equilibrium). Sections are at equilibrium with their input, except that the output offset
  /// is carried by the last integrating section when the sections after it pass DC (the usual
  /// case: an integrator holding the operating point), else by the last section; integrating
  /// sections before it start at output 0.
  /// Returns Status::non_finite_input for NaN/Inf arguments, Status::out_of_range when `output`
  /// lies outside the limits, when the compensator has no state (no sections) or when the
  /// state would overflow; in all those cases nothing changes. On success the last output
  /// becomes `output`, saturated() false and last_status() ok.
  Status initialize(Scalar output, Scalar error) noexcept {
    if (!std::isfinite(output) || !std::isfinite(error)) return Status::non_finite_input;
    if (output < lo_ || output > hi_ || n_ == 0) return Status::out_of_range;
    std::array<State, MaxSections> next{};
    Scalar v = error;
    for (int i = 0; i < n_; ++i) {
      Scalar y;
      if (i == free_) {
        y = output / free_gain_;
      } else if (i < free_ && integrating_[i]) {
        y = Scalar(0);
      } else {
        y = dc_gain_[i] * v;
      }
      next[i].s1 = y - c_[i].b0 * v;
      next[i].s2 = c_[i].b2 * v - c_[i].a2 * y;
      if (!std::isfinite(next[i].s1) || !std::isfinite(next[i].s2)) return Status::out_of_range;
      v = y;
    }
    s_ = next;
    prev_ = next;
    last_ = output;
    saturated_ = false;
    status_ = Status::ok;
    return Status::ok;
  }

  /// Sets the output limits [output units]; -inf/+inf disable a side. Returns
  /// Status::non_finite_input for NaN, Status::out_of_range unless lower < upper; then the old
  /// limits stay. The state is not touched (the next step clamps to the new limits).
  Status set_output_limits(Scalar lower, Scalar upper) noexcept {
    if (std::isnan(lower) || std::isnan(upper)) return Status::non_finite_input;
    if (!(lower < upper)) return Status::out_of_range;
    lo_ = lower;
    hi_ = upper;
    return Status::ok;
  }

  Scalar lower_limit() const noexcept { return lo_; }
  Scalar upper_limit() const noexcept { return hi_; }
  /// True when the last successful step's output was clamped to a limit.
  bool saturated() const noexcept { return saturated_; }
  /// Outcome of the last step() (ok after construction, reset and initialize).
  Status last_status() const noexcept { return status_; }
  /// The output returned by the last step() (0 after construction and reset).
  Scalar last_output() const noexcept { return last_; }

  /// Frequency response of the discrete compensator (without limits) on the unit circle,
  /// C(e^{j 2 pi f_hz / fs}) for f_hz [Hz], from the coefficients actually run. Infinite at a
  /// pole on the unit circle (f_hz = 0 with an integrator). Unconfigured: 0.
  std::complex<double> frequency_response(double f_hz) const noexcept {
    std::complex<double> h(static_cast<double>(gain_), 0.0);
    if (n_ == 0) return h;
    const std::complex<double> w = std::polar(1.0, -2.0 * detail::compensator::pi * f_hz / fs_);
    const std::complex<double> w2 = w * w;
    for (int i = 0; i < n_; ++i) {
      const Coeffs& k = c_[i];
      h *= (static_cast<double>(k.b0) + static_cast<double>(k.b1) * w +
            static_cast<double>(k.b2) * w2) /
           (1.0 + static_cast<double>(k.a1) * w + static_cast<double>(k.a2) * w2);
    }
    return h;
  }

  int section_count() const noexcept { return n_; }
  /// Discrete section i (normalised, a0 = 1) as run; the identity section for i out of range.
  DiscreteSection section(int i) const noexcept {
    if (i < 0 || i >= n_) return DiscreteSection{};
    const Coeffs& k = c_[i];
    return {static_cast<double>(k.b0), static_cast<double>(k.b1), static_cast<double>(k.b2), 1.0,
            static_cast<double>(k.a1), static_cast<double>(k.a2)};
  }
  /// Overall gain multiplying the cascade.
  double gain() const noexcept { return static_cast<double>(gain_); }
  /// Sample rate fs [Hz] (0 when unconfigured).
  double sample_rate_hz() const noexcept { return fs_; }
  /// +1 or -1: direction a constant positive error drives the output at low frequency (0 when
  /// unconfigured). Used by the anti-windup rule.
  int low_frequency_sign() const noexcept {
    return lf_sign_ > Scalar(0) ? 1 : (lf_sign_ < Scalar(0) ? -1 : 0);
  }

 private:
  struct Coeffs {
    Scalar b0, b1, b2, a1, a2;
  };
  struct State {
    Scalar s1 = Scalar(0);
    Scalar s2 = Scalar(0);
  };

  static void check_count(std::size_t n) {
    if (n > static_cast<std::size_t>(MaxSections)) {
      detail::compensator::fail("design needs " + std::to_string(n) +
                                " second-order sections but MaxSections is " +
                                std::to_string(MaxSections));
    }
  }

  std::array<Coeffs, MaxSections> c_{};
  std::array<State, MaxSections> s_{};
  std::array<State, MaxSections> prev_{};        // the states before the last step (hold_last_step)
  std::array<Scalar, MaxSections> dc_gain_{};    // DC gain of each non-integrating section
  std::array<bool, MaxSections> integrating_{};  // section has a pole at z = 1
  int n_ = 0;
  int free_ = -1;                 // section carrying the initialize() offset
  Scalar free_gain_ = Scalar(1);  // gain from that section's output to the output
  Scalar gain_ = Scalar(0);
  Scalar lf_sign_ = Scalar(0);
  double fs_ = 0.0;
  Scalar lo_ = -std::numeric_limits<Scalar>::infinity();
  Scalar hi_ = std::numeric_limits<Scalar>::infinity();
  Scalar last_ = Scalar(0);
  bool saturated_ = false;
  Status status_ = Status::ok;
};

}  // namespace primap
