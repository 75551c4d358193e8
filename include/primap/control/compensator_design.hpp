#pragma once
/// \file compensator_design.hpp
/// The design side of the pointing loops' SISO compensators (compensator.hpp runs them): the
/// continuous and discrete second-order sections, zero/pole/gain designs, Tustin's
/// discretisation, frequency responses, and the continuous building blocks (integrators,
/// low-passes, lead-lag). Everything here runs at configuration time and throws
/// primap::invalid_argument on bad parameters.
///
/// Conventions
///  - Continuous section: H(s) = (n2 s^2 + n1 s + n0) / (d2 s^2 + d1 s + d0), s in [rad/s].
///  - Discrete section:   H(z) = (b0 + b1 z^-1 + b2 z^-2) / (a0 + a1 z^-1 + a2 z^-2); stored
///    normalised to a0 = 1.
///  - Tustin's map s = c (z - 1)/(z + 1) with c = 2 fs [1/s] (no prewarp) or, prewarping at f_p,
///    c = w_p / tan(w_p / (2 fs)), w_p = 2 pi f_p, so that the discrete response on the unit
///    circle equals the continuous one exactly at f_p:  H_d(e^{j w T}) = H_c(j c tan(w T / 2)).

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <cstdio>
#include <limits>
#include <string>
#include <type_traits>
#include <vector>

#include "primap/detail/format.hpp"
#include "primap/status.hpp"

namespace primap {

/// A continuous second-order section H(s) = (n2 s^2 + n1 s + n0) / (d2 s^2 + d1 s + d0), with s
/// in [rad/s]. Lower-order sections set the leading coefficients to zero. The default value is
/// the unity section H(s) = 1.
struct ContinuousSection {
  double n2 = 0.0;  ///< numerator coefficient of s^2 [s^2]
  double n1 = 0.0;  ///< numerator coefficient of s [s]
  double n0 = 1.0;  ///< numerator constant
  double d2 = 0.0;  ///< denominator coefficient of s^2 [s^2]
  double d1 = 0.0;  ///< denominator coefficient of s [s]
  double d0 = 1.0;  ///< denominator constant
};

/// A discrete second-order section H(z) = (b0 + b1 z^-1 + b2 z^-2) / (a0 + a1 z^-1 + a2 z^-2).
/// a0 must be non-zero; the compensator normalises the section to a0 = 1. Default: H(z) = 1.
struct DiscreteSection {
  double b0 = 1.0;
  double b1 = 0.0;
  double b2 = 0.0;
  double a0 = 1.0;
  double a1 = 0.0;
  double a2 = 0.0;
};

/// A continuous design in zero/pole/gain form:
///   C(s) = gain * prod_i (s - zeros[i]) / prod_j (s - poles[j]),   s in [rad/s].
/// `gain` is the multiplicative (root-locus) constant k of that expression, NOT the DC gain and
/// not a gain at some frequency: with no pole at s = 0 the DC gain is
/// k prod(-z_i) / prod(-p_j). Use with_magnitude_at() to pick k for a given |C| at a frequency
/// (e.g. a crossover). Poles and zeros are in [rad/s]; complex values must come in conjugate
/// pairs; s = 0 is allowed (integrators, differentiators). Proper: zeros.size() <= poles.size().
struct ZpkDesign {
  std::vector<std::complex<double>> zeros;  ///< [rad/s]
  std::vector<std::complex<double>> poles;  ///< [rad/s]
  double gain = 1.0;                        ///< k, finite and non-zero
};

/// A continuous design as a product of second-order sections times a constant:
///   C(s) = gain * prod_i sections[i](s).
/// `gain` multiplies the product exactly as written (the sections' own coefficients carry their
/// own gains); the design helpers below return sections of unity DC gain (or unity
/// high-frequency gain where the DC gain is infinite), so `gain` is then the loop gain.
struct ContinuousDesign {
  std::vector<ContinuousSection> sections;
  double gain = 1.0;  ///< finite and non-zero
};

/// How a continuous design is turned into a discrete one (Tustin, optionally prewarped).
struct Discretization {
  double sample_rate_hz = 2000.0;  ///< fs [Hz] > 0; default: the rig's 2 kHz loop rate
  double prewarp_hz = 0.0;         ///< f_p [Hz] in [0, fs/2); 0 means no prewarping (c = 2 fs)
};

/// Output limits [output units]; -inf / +inf mean "no limit". Invariant: lower < upper.
struct OutputLimits {
  double lower = -std::numeric_limits<double>::infinity();
  double upper = std::numeric_limits<double>::infinity();
};

namespace detail {
namespace compensator {

constexpr double pi = 3.14159265358979323846;
/// Relative tolerance for "this polynomial vanishes at z = 1" (a pole/zero at s = 0 maps there
/// exactly in exact arithmetic; rounding of the Tustin coefficients leaves ~1e-16).
constexpr double unit_root_tolerance = 1e-9;
/// Relative tolerance for matching complex-conjugate partners and for "imaginary part is zero".
constexpr double conjugate_tolerance = 1e-9;

using detail::fmt;  // detail/format.hpp

inline std::string fmt(std::complex<double> v) {
  return "(" + fmt(v.real()) + (std::signbit(v.imag()) ? " - " : " + ") + fmt(std::abs(v.imag())) +
         "j)";
}

[[noreturn]] inline void fail(const std::string& what) {
  throw invalid_argument("Compensator: " + what);
}

inline bool finite(std::complex<double> v) noexcept {
  return std::isfinite(v.real()) && std::isfinite(v.imag());
}

/// Effective degree of c2 x^2 + c1 x + c0 (-1 for the zero polynomial).
inline int degree(double c2, double c1, double c0) noexcept {
  if (c2 != 0.0) return 2;
  if (c1 != 0.0) return 1;
  if (c0 != 0.0) return 0;
  return -1;
}

/// Tustin constant c [1/s] of s = c (z - 1)/(z + 1); validates the discretisation.
inline double tustin_constant(const Discretization& d) {
  if (!std::isfinite(d.sample_rate_hz) || d.sample_rate_hz <= 0.0) {
    fail("sample_rate_hz must be finite and > 0, got " + fmt(d.sample_rate_hz));
  }
  const double nyquist = 0.5 * d.sample_rate_hz;
  if (!std::isfinite(d.prewarp_hz) || d.prewarp_hz < 0.0 || d.prewarp_hz >= nyquist) {
    fail("prewarp_hz must be in [0, Nyquist = " + fmt(nyquist) +
         " Hz) (0 means no prewarping), got " + fmt(d.prewarp_hz));
  }
  if (d.prewarp_hz == 0.0) return 2.0 * d.sample_rate_hz;
  const double wp = 2.0 * pi * d.prewarp_hz;
  return wp / std::tan(wp / (2.0 * d.sample_rate_hz));
}

/// Value at x = 1 of the polynomial c0 + c1 x + c2 x^2 after dividing out every root at x = 1,
/// i.e. the leading coefficient of its expansion in (1 - x); `roots` receives how many roots at
/// x = 1 were removed. Used for the low-frequency behaviour of a section in w = z^-1.
inline double deflated_value_at_one(double c0, double c1, double c2, int& roots) noexcept {
  const double scale = std::abs(c0) + std::abs(c1) + std::abs(c2);
  const double v0 = c0 + c1 + c2;  // p(1)
  roots = 0;
  if (std::abs(v0) > unit_root_tolerance * scale) return v0;
  roots = 1;
  const double v1 = -(c1 + 2.0 * c2);  // p(x) = (1 - x) q(x)  =>  q(1) = -p'(1)
  if (std::abs(v1) > unit_root_tolerance * scale) return v1;
  roots = 2;
  return c2;  // p(x) = c2 (1 - x)^2
}

}  // namespace compensator
}  // namespace detail

/// Tustin discretisation of one continuous section with the map s = c (z - 1)/(z + 1)
/// (c from `d`, see the file comment). Returns the discrete section normalised to a0 = 1.
/// Throws primap::invalid_argument on a bad discretisation, non-finite coefficients, an
/// all-zero numerator or denominator, an improper section (numerator degree above denominator
/// degree), or a pole at s = +c (it would map to z = infinity).
inline DiscreteSection tustin(const ContinuousSection& s, const Discretization& d) {
  namespace dc = detail::compensator;
  const double c = dc::tustin_constant(d);
  const double coeffs[6] = {s.n2, s.n1, s.n0, s.d2, s.d1, s.d0};
  const char* names[6] = {"n2", "n1", "n0", "d2", "d1", "d0"};
  for (int i = 0; i < 6; ++i) {
    if (!std::isfinite(coeffs[i])) {
      dc::fail(std::string("continuous section coefficient ") + names[i] + " is not finite (" +
               dc::fmt(coeffs[i]) + ")");
    }
  }
  const int num_deg = dc::degree(s.n2, s.n1, s.n0);
  const int den_deg = dc::degree(s.d2, s.d1, s.d0);
  if (den_deg < 0) dc::fail("continuous section denominator is zero (d2 = d1 = d0 = 0)");
  if (num_deg < 0) {
    dc::fail(
        "continuous section numerator is zero (n2 = n1 = n0 = 0): the section blocks "
        "everything");
  }
  if (num_deg > den_deg) {
    dc::fail("improper continuous section: numerator degree " + std::to_string(num_deg) +
             " exceeds denominator degree " + std::to_string(den_deg) +
             " (more zeros than poles cannot be realised causally)");
  }
  // Substitute s = c (z - 1)/(z + 1) and multiply through by ((z + 1)/z)^order, order = the
  // denominator degree (using 2 for a first-order section would add a cancelled pole/zero pair
  // at z = -1, a hidden marginally stable mode). With w = z^-1:
  //   order 2: (z-1)^2/z^2 = 1 - 2w + w^2,  (z^2-1)/z^2 = 1 - w^2,  (z+1)^2/z^2 = 1 + 2w + w^2;
  //   order 1: (z-1)/z = 1 - w,  (z+1)/z = 1 + w.
  const double c2 = c * c;
  DiscreteSection out;
  double a0 = 0.0, a_scale = 0.0;
  if (den_deg == 2) {
    out.b0 = s.n2 * c2 + s.n1 * c + s.n0;
    out.b1 = 2.0 * (s.n0 - s.n2 * c2);
    out.b2 = s.n2 * c2 - s.n1 * c + s.n0;
    a0 = s.d2 * c2 + s.d1 * c + s.d0;
    out.a1 = 2.0 * (s.d0 - s.d2 * c2);
    out.a2 = s.d2 * c2 - s.d1 * c + s.d0;
    a_scale = std::abs(s.d2) * c2 + std::abs(s.d1) * c + std::abs(s.d0);
  } else if (den_deg == 1) {
    out.b0 = s.n1 * c + s.n0;
    out.b1 = s.n0 - s.n1 * c;
    out.b2 = 0.0;
    a0 = s.d1 * c + s.d0;
    out.a1 = s.d0 - s.d1 * c;
    out.a2 = 0.0;
    a_scale = std::abs(s.d1) * c + std::abs(s.d0);
  } else {
    out.b0 = s.n0;
    out.b1 = out.b2 = 0.0;
    a0 = s.d0;
    out.a1 = out.a2 = 0.0;
    a_scale = std::abs(s.d0);
  }
  if (std::abs(a0) <= 1e-12 * a_scale) {
    dc::fail("continuous section has a pole at s = +c = " + dc::fmt(c) +
             " rad/s, which Tustin's map sends to z = infinity (non-causal)");
  }
  out.a0 = 1.0;
  out.a1 /= a0;
  out.a2 /= a0;
  out.b0 /= a0;
  out.b1 /= a0;
  out.b2 /= a0;
  return out;
}

/// Response of one continuous section at s = j 2 pi f_hz (f_hz [Hz]). Evaluates the rational
/// function directly; a pole on the imaginary axis at that frequency gives an infinite value.
inline std::complex<double> continuous_response(const ContinuousSection& s, double f_hz) noexcept {
  const std::complex<double> jw(0.0, 2.0 * detail::compensator::pi * f_hz);
  return (s.n2 * jw * jw + s.n1 * jw + s.n0) / (s.d2 * jw * jw + s.d1 * jw + s.d0);
}

/// Response of a continuous section design, gain * prod sections(j 2 pi f_hz), f_hz [Hz].
inline std::complex<double> continuous_response(const ContinuousDesign& d, double f_hz) noexcept {
  std::complex<double> h(d.gain, 0.0);
  for (const ContinuousSection& s : d.sections) h *= continuous_response(s, f_hz);
  return h;
}

/// Response of a zero/pole/gain design, k prod(jw - z) / prod(jw - p), w = 2 pi f_hz [rad/s].
inline std::complex<double> continuous_response(const ZpkDesign& d, double f_hz) noexcept {
  const std::complex<double> jw(0.0, 2.0 * detail::compensator::pi * f_hz);
  std::complex<double> h(d.gain, 0.0);
  for (const std::complex<double>& z : d.zeros) h *= (jw - z);
  for (const std::complex<double>& p : d.poles) h /= (jw - p);
  return h;
}

/// Returns `d` with its gain rescaled so that |C(j 2 pi f_hz)| = magnitude (the phase is
/// unchanged; the sign of the gain is kept). Typical use: magnitude = 1 / |P(j w_c)| for a
/// crossover at w_c. Throws if f_hz or magnitude are not finite and > 0 or |C| is 0 or infinite
/// there.
template <typename Design>
Design with_magnitude_at(Design d, double f_hz, double magnitude) {
  namespace dc = detail::compensator;
  if (!std::isfinite(f_hz) || f_hz <= 0.0) {
    dc::fail("with_magnitude_at: f_hz must be finite and > 0, got " + dc::fmt(f_hz));
  }
  if (!std::isfinite(magnitude) || magnitude <= 0.0) {
    dc::fail("with_magnitude_at: magnitude must be finite and > 0, got " + dc::fmt(magnitude));
  }
  if (!std::isfinite(d.gain) || d.gain == 0.0) {
    dc::fail("with_magnitude_at: design gain must be finite and non-zero, got " + dc::fmt(d.gain));
  }
  const double now = std::abs(continuous_response(d, f_hz));
  if (!std::isfinite(now) || now == 0.0) {
    dc::fail("with_magnitude_at: |C| at " + dc::fmt(f_hz) + " Hz is " + dc::fmt(now) +
             " (a pole or zero on the imaginary axis there); cannot scale it");
  }
  d.gain *= magnitude / now;
  return d;
}

/// Splits a zero/pole/gain design into monic continuous second-order sections (complex pairs
/// and pairs of real roots make quadratics, an odd real root a linear factor; each section gets
/// a numerator of degree <= its denominator's) with the design's k as the overall gain.
/// Throws on non-finite values, unmatched complex roots, a zero gain or more zeros than poles.
inline ContinuousDesign to_continuous_design(const ZpkDesign& zpk) {
  namespace dc = detail::compensator;
  if (!std::isfinite(zpk.gain) || zpk.gain == 0.0) {
    dc::fail("zpk gain must be finite and non-zero, got " + dc::fmt(zpk.gain));
  }
  if (zpk.zeros.size() > zpk.poles.size()) {
    dc::fail("improper zpk design: " + std::to_string(zpk.zeros.size()) + " zeros but only " +
             std::to_string(zpk.poles.size()) +
             " poles (a causal compensator needs at most as many zeros as poles)");
  }
  struct Quad {
    double c2, c1, c0;
  };
  // Factor a root list into quadratics (complex pairs first, then pairs of reals) and at most one
  // linear factor, in that order, so that degrees are non-increasing along the list.
  auto factor = [](const std::vector<std::complex<double>>& roots, const char* what) {
    std::vector<Quad> quads;
    std::vector<double> reals;
    std::vector<bool> used(roots.size(), false);
    for (std::size_t i = 0; i < roots.size(); ++i) {
      if (!dc::finite(roots[i])) {
        dc::fail(std::string(what) + "[" + std::to_string(i) +
                 "] is not finite: " + dc::fmt(roots[i]));
      }
    }
    for (std::size_t i = 0; i < roots.size(); ++i) {
      if (used[i]) continue;
      const std::complex<double> r = roots[i];
      const double tol = dc::conjugate_tolerance * std::max(1.0, std::abs(r));
      used[i] = true;
      if (std::abs(r.imag()) <= tol) {
        reals.push_back(r.real());
        continue;
      }
      std::size_t partner = roots.size();
      for (std::size_t j = i + 1; j < roots.size(); ++j) {
        if (!used[j] && std::abs(roots[j] - std::conj(r)) <= tol) {
          partner = j;
          break;
        }
      }
      if (partner == roots.size()) {
        dc::fail(std::string(what) + "[" + std::to_string(i) + "] = " + dc::fmt(r) +
                 " has no complex-conjugate partner (complex roots must come in conjugate pairs)");
      }
      used[partner] = true;
      const std::complex<double> m = 0.5 * (r + std::conj(roots[partner]));  // symmetric average
      quads.push_back({1.0, -2.0 * m.real(), std::norm(m)});
    }
    std::size_t k = 0;
    for (; k + 1 < reals.size(); k += 2) {
      quads.push_back({1.0, -(reals[k] + reals[k + 1]), reals[k] * reals[k + 1]});
    }
    if (k < reals.size()) quads.push_back({0.0, 1.0, -reals[k]});
    return quads;
  };
  const std::vector<Quad> num = factor(zpk.zeros, "zeros");
  const std::vector<Quad> den = factor(zpk.poles, "poles");
  ContinuousDesign out;
  out.gain = zpk.gain;
  for (std::size_t i = 0; i < den.size(); ++i) {
    ContinuousSection s;
    s.d2 = den[i].c2;
    s.d1 = den[i].c1;
    s.d0 = den[i].c0;
    if (i < num.size()) {
      s.n2 = num[i].c2;
      s.n1 = num[i].c1;
      s.n0 = num[i].c0;
    }
    out.sections.push_back(s);
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Design helpers (continuous building blocks). Frequencies in [Hz], angles in [deg].
// ---------------------------------------------------------------------------------------------

/// 1/s [s]: a single integrator (pole at s = 0).
inline ContinuousSection integrator_section() noexcept {
  return {0.0, 0.0, 1.0, 0.0, 1.0, 0.0};
}

/// 1/s^2 [s^2]: a double integrator (double pole at s = 0).
inline ContinuousSection double_integrator_section() noexcept {
  return {0.0, 0.0, 1.0, 1.0, 0.0, 0.0};
}

/// (s + w_i)/s, w_i = 2 pi zero_hz: an integrator with a zero ("PI"), unity high-frequency gain.
/// Throws unless zero_hz is finite and > 0.
inline ContinuousSection integrator_with_zero_section(double zero_hz) {
  namespace dc = detail::compensator;
  if (!std::isfinite(zero_hz) || zero_hz <= 0.0) {
    dc::fail("integrator_with_zero_section: zero_hz must be finite and > 0, got " +
             dc::fmt(zero_hz));
  }
  return {0.0, 1.0, 2.0 * dc::pi * zero_hz, 0.0, 1.0, 0.0};
}

/// w_c / (s + w_c), w_c = 2 pi corner_hz: first-order low-pass, unity DC gain.
/// Throws unless corner_hz is finite and > 0.
inline ContinuousSection first_order_low_pass_section(double corner_hz) {
  namespace dc = detail::compensator;
  if (!std::isfinite(corner_hz) || corner_hz <= 0.0) {
    dc::fail("first_order_low_pass_section: corner_hz must be finite and > 0, got " +
             dc::fmt(corner_hz));
  }
  const double w = 2.0 * dc::pi * corner_hz;
  return {0.0, 0.0, w, 0.0, 1.0, w};
}

/// w_n^2 / (s^2 + 2 zeta w_n s + w_n^2), w_n = 2 pi natural_hz: second-order low-pass roll-off,
/// unity DC gain. Throws unless natural_hz is finite and > 0 and damping is finite and > 0.
inline ContinuousSection second_order_low_pass_section(double natural_hz, double damping) {
  namespace dc = detail::compensator;
  if (!std::isfinite(natural_hz) || natural_hz <= 0.0) {
    dc::fail("second_order_low_pass_section: natural_hz must be finite and > 0, got " +
             dc::fmt(natural_hz));
  }
  if (!std::isfinite(damping) || damping <= 0.0) {
    dc::fail("second_order_low_pass_section: damping must be finite and > 0, got " +
             dc::fmt(damping));
  }
  const double w = 2.0 * dc::pi * natural_hz;
  return {0.0, 0.0, w * w, 1.0, 2.0 * damping * w, w * w};
}

/// Lead (phase_deg > 0) or lag (phase_deg < 0) section with unity DC gain,
///   (s / w_z + 1) / (s / w_p + 1),  w_z = w_c / sqrt(r),  w_p = w_c sqrt(r),
///   r = (1 + sin phi) / (1 - sin phi),  w_c = 2 pi centre_hz,
/// whose phase peaks at exactly phi = phase_deg at centre_hz (the geometric mean of the zero and
/// the pole), where its magnitude is sqrt(r); the high-frequency gain is r.
/// Throws unless centre_hz is finite and > 0 and phase_deg is finite with |phase_deg| < 90.
inline ContinuousSection lead_lag_section(double centre_hz, double phase_deg) {
  namespace dc = detail::compensator;
  if (!std::isfinite(centre_hz) || centre_hz <= 0.0) {
    dc::fail("lead_lag_section: centre_hz must be finite and > 0, got " + dc::fmt(centre_hz));
  }
  if (!std::isfinite(phase_deg) || !(std::abs(phase_deg) < 90.0)) {
    dc::fail("lead_lag_section: phase_deg must be finite and in (-90, 90) degrees, got " +
             dc::fmt(phase_deg));
  }
  const double sp = std::sin(phase_deg * dc::pi / 180.0);
  const double ratio = (1.0 + sp) / (1.0 - sp);
  const double wc = 2.0 * dc::pi * centre_hz;
  const double wz = wc / std::sqrt(ratio);
  const double wp = wc * std::sqrt(ratio);
  return {0.0, 1.0 / wz, 1.0, 0.0, 1.0 / wp, 1.0};
}

}  // namespace primap
