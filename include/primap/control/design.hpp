#pragma once
/// \file design.hpp
/// The default pointing-loop design for the simulated rig, a low-rate
/// design for loops at 100 .. 500 Hz, and the open/closed-loop analysis used to check them.
///
/// ## The loop (paper, Figure 3; docs/rig-model.md)
/// Per axis (alpha shown; beta alike) the discrete loop at the loop rate fs is
///     L(z) = G_alpha(z) z^-d P(z),
///     P(z) = C_alpha (z I - Phi)^-1 Gamma k Gm e_alpha,
/// with Phi, Gamma the plant's exact ZOH discretisation (sim/plant.hpp), k the strut stiffness
/// (the controller's DAC conversion makes strut force = k x commanded displacement), Gm the
/// mapping's MDOF gain (Theorem 2.4 with the weighting in use), C_alpha = [row 0 of J, 0] the
/// alpha output, and z^-d the computation delay (d = 1). P has unity DC gain: a static command
/// of d alpha_d tilts the payload by d alpha_d.
///
/// For the cubic FJH the task-space mass (Mx + ms Jl^T Jl), damping and stiffness are diagonal,
/// and Jl^T k Gm has alpha row k (L^2/2) e_alpha^T for every Gm with Jm Gm = I, so P(z) is the
/// same for every weighting and the alpha and beta loops do not interact: the SISO design is
/// exact and unchanged across Wa, Wb, Wc (as the paper keeps it).
///
/// ## The default design (PointingLoopDesign)
/// P is the 15.9 Hz tilt mode (5 % damping): flat below, a -180 degree "mass line" above. The
/// compensator is the model page's "double integrator with a lead and a roll-off":
///     G(s) = K ((s + w_i)/s)^2  (s/w_z + 1)/(s/w_p + 1)  w_r^2/(s^2 + 2 zeta_r w_r s + w_r^2)
///   - ((s + w_i)/s)^2, w_i = 2 pi 2 Hz: a double integrator (type-2 loop: the spiral, whose
///     curvature acts like a slowly varying acceleration, is followed with a small error) whose
///     zeros give the phase back well below the crossover;
///   - a 60 degree lead centred at 40 Hz (w_z = 2 pi 10.7 Hz, w_p = 2 pi 149 Hz): above the
///     tilt mode the plant and the double integrator both sit near -180 degrees, so the lead
///     makes the phase margin;
///   - a second-order roll-off at 500 Hz (zeta 0.5) to stop the lead's high-frequency gain
///     amplifying PSD noise into the coils;
///   - K sets |L| = 1 at 30 Hz, computed from the discrete plant response (with the delay).
/// Discretised by Tustin prewarped at the crossover (so G(e^{j w_c T}) = G(j w_c) exactly).
/// Resulting figures for the default plant (test_loop_design prints them): crossover 30.0 Hz,
/// phase margin 44.0 deg, gain margin 16.6 dB at 116 Hz, no lower gain margin (the phase stays
/// above -180 degrees between DC and the crossover); closed-loop spectral radius 0.99904, which
/// is the open-loop translation modes (9.9 Hz, 3 % damping): the SDOF are not controlled.
///
/// ## The low-rate design (low_rate_pointing_loop_design)
/// A 30 Hz crossover needs about 1 kHz: each sample of delay costs 360 fc / fs degrees there, and
/// the default design has 13 deg of phase margin at 500 Hz and is unstable below about 400 Hz.
/// For 100 .. 500 Hz loops with several samples of delay (the emulated guest of the vcan test
/// sustains 220-275 cycles/s, with wake-ups tens of ms late under load) the loop crosses over
/// BELOW the tilt mode, where P is flat (unity gain), so the compensator supplies the slope:
///     G(s) = K (s + w_i)/s^2  N(s)  w_r^2/(s^2 + 2 zeta_r w_r s + w_r^2)
///   - (s + w_i)/s^2, w_i = 0.3 w_c (integrator_zeros = 1): -20 dB/decade and about -107 deg
///     at the crossover, -40 dB/decade far below (type 2, as the default);
///   - N(s) = (s^2 + 2 zeta_z w_n s + w_n^2)/(s^2 + 2 zeta_p w_n s + w_n^2), a notch on the tilt
///     mode w_n (tilt_mode_hz(), 15.85 Hz), zeta_z = 0.2, zeta_p = 0.7: without it the mode's
///     20 dB peak brings |L| back to about 1 near 16 Hz with the phase past -180 deg. The notch
///     (depth 0.29) gain-stabilises the mode, which is robust to delay (delay only turns the phase
///     there) and, being wide, to a +-10 % error in the mode frequency. Its continuous frequency
///     is predistorted (c tan(pi f_n / fs), Tustin constant c) so the discrete notch is on f_n;
///   - roll-off at 0.35 fs, damping 0.7; no lead;
///   - crossover 2.5 Hz for fs >= 200 Hz, fs / 80 below (the same phase per sample of delay).
/// Figures at 200 Hz (test_loop_design prints them): with 1 sample of delay phase margin
/// 53.9 deg, gain margin 13.3 dB at 11.4 Hz; with 4 samples 40.4 deg and 8.3 dB at 6.3 Hz; no
/// lower gain margin; closed-loop spectral radius 0.99043 (the translation modes again).
/// The price: the loop leaves the tilt mode its passive 5 % damping, so the simulator's
/// strut-force disturbance rings it. The 8 s spiral at 200 Hz tracks with 28-31 urad RMS
/// (7 urad without the disturbance; primap-experiment --rate 200 --compensator low-rate),
/// against 4 urad for the default design at 2 kHz. (The simulated disturbance is white per
/// sample with a fixed RMS, so at 200 Hz its spectral density is 10 x the 2 kHz calibration.)
///
/// Everything here runs at configuration time and may allocate; nothing is per-cycle.

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <string>
#include <vector>

#include "primap/control/compensator.hpp"
#include "primap/control/compensator_choice.hpp"
#include "primap/control/controller.hpp"
#include "primap/detail/format.hpp"
#include "primap/model/linear_plant.hpp"
#include "primap/status.hpp"

namespace primap {

/// Parameters of G_alpha / G_beta (see the file comment). Frequencies [Hz]. The defaults are the
/// default design; low_rate_pointing_loop_design() gives the low-rate one.
struct PointingLoopDesign {
  double crossover_hz = 30.0;       ///< |L| = 1 here; in (0, fs/2)
  double integrator_zero_hz = 2.0;  ///< zero(s) of the integrators; in (0, crossover_hz)
  /// How many of the two integrators have their zero at integrator_zero_hz: 2 (the default) is
  /// the double integrator ((s + w_i)/s)^2, flat above w_i, for a crossover above the tilt mode
  /// where the plant's mass line gives the slope; 1 is (s + w_i)/s^2 (a PI times an integrator),
  /// -20 dB/decade through a crossover below the tilt mode where the plant is flat. In {1, 2}.
  int integrator_zeros = 2;
  double lead_phase_deg = 60.0;  ///< peak lead phase [deg]; in [0, 90) (0: no lead section)
  double lead_centre_hz = 40.0;  ///< frequency of the peak lead; in (0, fs/2)
  /// Centre of a notch on the tilt mode [Hz]; 0 (the default) means no notch, else in
  /// (crossover_hz, fs/2). Placed so that the DISCRETE notch sits exactly here (file comment).
  double notch_hz = 0.0;
  /// Damping ratio of the notch's zeros; in [0, notch_pole_damping). The depth at notch_hz is
  /// notch_zero_damping / notch_pole_damping; a larger value gives a shallower, wider notch.
  double notch_zero_damping = 0.2;
  double notch_pole_damping = 0.7;  ///< damping ratio of the notch's poles; > 0
  double rolloff_hz = 500.0;        ///< second-order roll-off; in (crossover_hz, fs/2)
  double rolloff_damping = 0.5;     ///< its damping ratio; > 0
};

/// Both compensators and the controller configuration of a designed loop.
struct PointingLoop {
  PointingCompensator g_alpha;
  PointingCompensator g_beta;
  ControllerParameters controller;
  PointingLoopDesign design;
};

/// Stability margins of a SISO loop L(f), from its frequency response on the unit circle.
struct LoopMargins {
  /// Lowest frequency with |L| = 1 [Hz] (NaN if |L| never crosses 1).
  double crossover_hz = std::numeric_limits<double>::quiet_NaN();
  /// min over all gain crossovers of 180 + arg L, arg in (-180, 180] [deg].
  double phase_margin_deg = std::numeric_limits<double>::quiet_NaN();
  /// Factor (in dB) by which the loop gain can grow before a phase crossover (L on the negative
  /// real axis) with |L| < 1 reaches -1; +inf if there is none.
  double gain_margin_db = std::numeric_limits<double>::infinity();
  /// Where that phase crossover is [Hz] (NaN if none).
  double phase_crossover_hz = std::numeric_limits<double>::quiet_NaN();
  /// Factor (in dB) by which the gain can shrink before a phase crossover with |L| > 1 reaches
  /// -1 (conditional stability); +inf if there is none.
  double lower_gain_margin_db = std::numeric_limits<double>::infinity();
  int gain_crossovers = 0;  ///< number of frequencies with |L| = 1
};

/// Analysis of a designed loop on a plant.
struct PointingLoopAnalysis {
  LoopMargins alpha;             ///< alpha loop, beta loop open
  LoopMargins beta;              ///< beta loop, alpha loop open
  double spectral_radius = 0.0;  ///< max |pole| of the closed loop (both axes closed) [-]
  std::vector<std::complex<double>> closed_loop_poles;
};

/// A discrete state-space model x' = A x + B u, y = C x + D u (dynamic sizes).
struct DiscreteStateSpace {
  Eigen::MatrixXd a, b, c, d;
};

namespace detail {
namespace design {

using detail::fmt;  // detail/format.hpp

[[noreturn]] inline void fail(const std::string& what) {
  throw invalid_argument("PointingLoopDesign: " + what);
}

/// Bisection for a sign change of g on [lo, hi] (g(lo), g(hi) of opposite sign).
template <typename G>
double bisect(G&& g, double lo, double hi) {
  double glo = g(lo);
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    const double gm = g(mid);
    if ((gm < 0.0) == (glo < 0.0)) {
      lo = mid;
      glo = gm;
    } else {
      hi = mid;
    }
  }
  return 0.5 * (lo + hi);
}

}  // namespace design
}  // namespace detail

/// Controller parameters matching a plant: its J, stroke, stiffness and DAC chain (so the
/// conversion gives strut force = k x commanded displacement), weights Wa = I, W2 = 0.
inline ControllerParameters controller_parameters_for(const RigParameters& p) {
  ControllerParameters c;
  c.jacobian = CubicHexapod(p.geometry()).jacobian();
  c.actuator = p.actuator;
  return c;
}

/// Discrete response at f_hz [Hz] of the plant from the commanded MDOF displacement `in`
/// (0 = alpha, 1 = beta) [rad] to the true angle `out` (0 = alpha, 1 = beta) [rad]: the ZOH
/// plant, the ideal DAC conversion (force = k dl), the mapping gain `gm` (6 x 2, e.g.
/// PointingMapping::major_gain()) and the computation delay z^-d (file comment).
/// Throws primap::invalid_argument for in/out outside {0, 1}.
inline std::complex<double> mdof_plant_response(const LinearPlant& plant,
                                                const Eigen::Matrix<double, 6, 2>& gm, int out,
                                                int in, double f_hz) {
  if (out < 0 || out > 1 || in < 0 || in > 1) {
    throw invalid_argument("mdof_plant_response: out and in must be 0 (alpha) or 1 (beta), got " +
                           std::to_string(out) + " and " + std::to_string(in));
  }
  using C = std::complex<double>;
  const double w = 2.0 * 3.14159265358979323846 * f_hz * plant.sample_time_s();
  const C z = std::polar(1.0, w);
  const Eigen::Matrix<C, 12, 12> m =
      z * Eigen::Matrix<C, 12, 12>::Identity() - plant.discrete_state_matrix().cast<C>();
  const Eigen::Matrix<double, 12, 1> b =
      plant.discrete_input_matrix() *
      (plant.parameters().actuator.strut_stiffness_n_per_m * gm.col(in));
  const Eigen::Matrix<C, 12, 1> x =
      Eigen::PartialPivLU<Eigen::Matrix<C, 12, 12>>(m).solve(b.cast<C>());
  C y(0.0, 0.0);
  for (int i = 0; i < 6; ++i) y += plant.jacobian()(out, i) * x(i);
  return y * std::pow(z, -plant.parameters().computation_delay_samples);
}

/// mdof_plant_response for many frequencies (the loop analysis' grids): the same P(z), with the
/// state matrix reduced once to upper Hessenberg form, Phi = Q H Q^T (Q orthogonal), so that each
/// frequency solves (z I - H) x~ = Q^T b in O(n^2) (elimination with partial pivoting between
/// adjacent rows, back substitution) instead of the O(n^3) LU, and P = (Q^T c)^T x~ z^-d.
/// Equal to mdof_plant_response to round-off (test_loop_design checks it over a grid). The
/// construction throws primap::invalid_argument for in/out outside {0, 1}.
class MdofPlantResponse {
 public:
  MdofPlantResponse(const LinearPlant& plant, const Eigen::Matrix<double, 6, 2>& gm, int out,
                    int in)
      : sample_time_s_(plant.sample_time_s()),
        delay_(plant.parameters().computation_delay_samples) {
    if (out < 0 || out > 1 || in < 0 || in > 1) {
      throw invalid_argument("MdofPlantResponse: out and in must be 0 (alpha) or 1 (beta), got " +
                             std::to_string(out) + " and " + std::to_string(in));
    }
    const Eigen::HessenbergDecomposition<Eigen::Matrix<double, 12, 12>> hd(
        plant.discrete_state_matrix());
    const Eigen::Matrix<double, 12, 12> q = hd.matrixQ();
    h_ = hd.matrixH();
    b_ = q.transpose() * (plant.discrete_input_matrix() *
                          (plant.parameters().actuator.strut_stiffness_n_per_m * gm.col(in)));
    Eigen::Matrix<double, 12, 1> c = Eigen::Matrix<double, 12, 1>::Zero();
    c.head<6>() = plant.jacobian().row(out).transpose();
    c_ = q.transpose() * c;
  }

  /// P at f_hz [Hz].
  std::complex<double> operator()(double f_hz) const {
    using C = std::complex<double>;
    const C z = std::polar(1.0, 2.0 * 3.14159265358979323846 * f_hz * sample_time_s_);
    Eigen::Matrix<C, 12, 12> m = -h_.cast<C>();
    m.diagonal().array() += z;
    Eigen::Matrix<C, 12, 1> x = b_.cast<C>();
    // Upper Hessenberg: only m(k + 1, k) lies below the diagonal in column k.
    for (int k = 0; k < 11; ++k) {
      if (std::abs(m(k + 1, k)) > std::abs(m(k, k))) {
        m.row(k).tail(12 - k).swap(m.row(k + 1).tail(12 - k));
        std::swap(x(k), x(k + 1));
      }
      if (m(k + 1, k) == C(0.0, 0.0)) continue;
      const C l = m(k + 1, k) / m(k, k);
      m.row(k + 1).tail(11 - k) -= l * m.row(k).tail(11 - k);
      x(k + 1) -= l * x(k);
    }
    for (int k = 11; k >= 0; --k) {
      C acc = x(k);
      for (int j = k + 1; j < 12; ++j) acc -= m(k, j) * x(j);
      x(k) = acc / m(k, k);
    }
    return c_.cast<C>().dot(x) * std::pow(z, -delay_);
  }

 private:
  Eigen::Matrix<double, 12, 12> h_;
  Eigen::Matrix<double, 12, 1> b_, c_;
  double sample_time_s_;
  int delay_;
};

/// The continuous G(s) of `d` with gain K = 1 (file comment). Throws primap::invalid_argument
/// naming the design parameter that is out of range for the sample rate fs [Hz].
inline ContinuousDesign pointing_compensator_shape(const PointingLoopDesign& d, double fs) {
  namespace dd = detail::design;
  const double nyq = 0.5 * fs;
  if (!(std::isfinite(d.crossover_hz) && d.crossover_hz > 0.0 && d.crossover_hz < nyq)) {
    dd::fail("crossover_hz must be in (0, fs/2 = " + dd::fmt(nyq) + ") Hz, got " +
             dd::fmt(d.crossover_hz));
  }
  if (!(std::isfinite(d.integrator_zero_hz) && d.integrator_zero_hz > 0.0 &&
        d.integrator_zero_hz < d.crossover_hz)) {
    dd::fail("integrator_zero_hz must be in (0, crossover_hz = " + dd::fmt(d.crossover_hz) +
             ") Hz, got " + dd::fmt(d.integrator_zero_hz));
  }
  if (!(std::isfinite(d.lead_phase_deg) && d.lead_phase_deg >= 0.0 && d.lead_phase_deg < 90.0)) {
    dd::fail("lead_phase_deg must be in [0, 90) deg, got " + dd::fmt(d.lead_phase_deg));
  }
  if (!(std::isfinite(d.lead_centre_hz) && d.lead_centre_hz > 0.0 && d.lead_centre_hz < nyq)) {
    dd::fail("lead_centre_hz must be in (0, fs/2 = " + dd::fmt(nyq) + ") Hz, got " +
             dd::fmt(d.lead_centre_hz));
  }
  if (!(std::isfinite(d.rolloff_hz) && d.rolloff_hz > d.crossover_hz && d.rolloff_hz < nyq)) {
    dd::fail("rolloff_hz must be in (crossover_hz = " + dd::fmt(d.crossover_hz) +
             ", fs/2 = " + dd::fmt(nyq) + ") Hz, got " + dd::fmt(d.rolloff_hz));
  }
  if (!(std::isfinite(d.rolloff_damping) && d.rolloff_damping > 0.0)) {
    dd::fail("rolloff_damping must be finite and > 0, got " + dd::fmt(d.rolloff_damping));
  }
  if (d.integrator_zeros != 1 && d.integrator_zeros != 2) {
    dd::fail("integrator_zeros must be 1 or 2, got " + std::to_string(d.integrator_zeros));
  }
  if (!(std::isfinite(d.notch_hz) &&
        (d.notch_hz == 0.0 || (d.notch_hz > d.crossover_hz && d.notch_hz < nyq)))) {
    dd::fail("notch_hz must be 0 (no notch) or in (crossover_hz = " + dd::fmt(d.crossover_hz) +
             ", fs/2 = " + dd::fmt(nyq) + ") Hz, got " + dd::fmt(d.notch_hz));
  }
  if (d.notch_hz > 0.0) {
    if (!(std::isfinite(d.notch_pole_damping) && d.notch_pole_damping > 0.0)) {
      dd::fail("notch_pole_damping must be finite and > 0, got " + dd::fmt(d.notch_pole_damping));
    }
    if (!(std::isfinite(d.notch_zero_damping) && d.notch_zero_damping >= 0.0 &&
          d.notch_zero_damping < d.notch_pole_damping)) {
      dd::fail("notch_zero_damping must be in [0, notch_pole_damping = " +
               dd::fmt(d.notch_pole_damping) + "), got " + dd::fmt(d.notch_zero_damping));
    }
  }
  const double pi = detail::compensator::pi;
  const double wi = 2.0 * pi * d.integrator_zero_hz;
  ContinuousDesign g;
  if (d.integrator_zeros == 2) {
    g.sections.push_back({1.0, 2.0 * wi, wi * wi, 1.0, 0.0, 0.0});  // ((s + w_i)/s)^2
  } else {
    g.sections.push_back({0.0, 1.0, wi, 1.0, 0.0, 0.0});  // (s + w_i)/s^2
  }
  if (d.lead_phase_deg > 0.0)
    g.sections.push_back(lead_lag_section(d.lead_centre_hz, d.lead_phase_deg));
  if (d.notch_hz > 0.0) {
    // Tustin maps the continuous w to the discrete w_d with w = c tan(w_d T / 2): a continuous
    // notch at c tan(pi f_n / fs) lands on f_n (2 % lower otherwise at 200 Hz).
    const double c = detail::compensator::tustin_constant(Discretization{fs, d.crossover_hz});
    const double wn = c * std::tan(pi * d.notch_hz / fs);
    g.sections.push_back({1.0 / (wn * wn), 2.0 * d.notch_zero_damping / wn, 1.0, 1.0 / (wn * wn),
                          2.0 * d.notch_pole_damping / wn, 1.0});
  }
  g.sections.push_back(second_order_low_pass_section(d.rolloff_hz, d.rolloff_damping));
  g.gain = 1.0;
  return g;
}

/// The default design parameters for a loop rate fs [Hz]: PointingLoopDesign{} with the roll-off
/// lowered to 0.35 fs when 500 Hz would be too close to (or above) Nyquist, so that the default
/// design exists for any rate above about 200 Hz (the margins shrink at low rates: at 1 kHz the
/// phase margin is about 34 deg, at 500 Hz 13 deg, and below about 400 Hz the loop is unstable;
/// use low_rate_pointing_loop_design() there).
inline PointingLoopDesign pointing_loop_design_for(double loop_rate_hz) noexcept {
  PointingLoopDesign d;
  if (std::isfinite(loop_rate_hz) && d.rolloff_hz > 0.35 * loop_rate_hz)
    d.rolloff_hz = 0.35 * loop_rate_hz;
  return d;
}

/// The delay-tolerant design (the middle step of the daemon's timing fallback, docs/rt-loop.md
/// "Timing fallback"): pointing_loop_design_for(fs) with a 70 deg lead instead of 60. The same
/// 30 Hz crossover, so the tilt mode stays actively damped (a crossover between the mode and
/// 30 Hz is not an option: the mode's peak then makes further gain crossovers with the phase
/// near -180 deg), and 10 deg more phase at it, bought with more high-frequency gain (a wider
/// lead). Each sample of delay costs 5.4 deg at 30 Hz; at 2 kHz (analyze_pointing_loop, Wa):
///     delay [samples]      1     2     4     6     8
///     default  PM/GM   44.0/16.6 38.6/13.5 27.8/9.1 17.0/5.5 6.2/2.1  [deg/dB]
///     this     PM/GM   54.3/17.2 48.9/14.3 38.1/10.2 27.3/7.0 16.5/4.2
/// so it keeps the start-up check's 30 deg / 6 dB with 4 samples of delay where the default
/// keeps them with about 3.
inline PointingLoopDesign delay_tolerant_pointing_loop_design(double loop_rate_hz) noexcept {
  PointingLoopDesign d = pointing_loop_design_for(loop_rate_hz);
  d.lead_phase_deg = 70.0;
  return d;
}

/// Natural frequency [Hz] of the plant's alpha tilt mode. In task space the plant is
/// (Mx + ms Q) x'' + b Q x' + k Q x = J^-T f with Q = J^-T J^-1 (sim/plant.hpp's joint-space
/// model with dl = J^-1 x); for the cubic FJH Q is diagonal (file comment), so the alpha mode is
/// w_n = sqrt(k Q_00 / (Ixx + ms Q_00)). 15.85 Hz for the default plant (docs/rig-model.md:
/// "about 15.9 Hz"). Precondition: a cubic geometry (the only one CubicHexapod builds). Throws
/// primap::invalid_argument on bad plant parameters.
inline double tilt_mode_hz(const LinearPlantParameters& p) {
  const LinearPlant plant(p);  // validates p
  const Eigen::Matrix<double, 6, 6> jinv = plant.hexapod().inverse_jacobian();
  const double q00 = (jinv.transpose() * jinv)(0, 0);
  return std::sqrt(p.actuator.strut_stiffness_n_per_m * q00 /
                   (p.payload_inertia_xx_kgm2 + p.strut_moving_mass_kg * q00)) /
         (2.0 * detail::compensator::pi);
}

/// The low-rate design (file comment, "The low-rate design") for the plant's loop rate
/// fs = p.loop_rate_hz, meant for 100 .. 500 Hz and for delays of several samples:
///   - crossover 2.5 Hz (fs / 80 below 200 Hz, so that a delay of a given number of samples costs
///     the same phase at the crossover), six times below the tilt mode;
///   - integrator_zeros = 1: (s + w_i)/s^2 with w_i at 0.3 x the crossover (type 2);
///   - no lead;
///   - a notch at tilt_mode_hz(p), zero damping 0.2, pole damping 0.7 (depth 0.29, wide enough
///     that a +-10 % error in the mode frequency keeps the margins; test_loop_design);
///   - roll-off at 0.35 fs, damping 0.7.
/// Throws primap::invalid_argument on bad plant parameters (design_pointing_loop checks the
/// resulting design against fs).
inline PointingLoopDesign low_rate_pointing_loop_design(const LinearPlantParameters& p) {
  PointingLoopDesign d;
  const double fs = p.loop_rate_hz;
  d.crossover_hz = std::isfinite(fs) ? std::min(2.5, fs / 80.0) : 2.5;
  d.integrator_zero_hz = 0.3 * d.crossover_hz;
  d.integrator_zeros = 1;
  d.lead_phase_deg = 0.0;
  d.lead_centre_hz = d.crossover_hz;  // unused without a lead; kept valid
  d.notch_hz = tilt_mode_hz(p);
  d.notch_zero_damping = 0.2;
  d.notch_pole_damping = 0.7;
  d.rolloff_hz = 0.35 * fs;
  d.rolloff_damping = 0.7;
  return d;
}

/// The design parameters of `choice` for the plant's loop rate fs = p.loop_rate_hz:
/// pointing_loop_design_for(fs) or low_rate_pointing_loop_design(p). Throws
/// primap::invalid_argument on bad plant parameters (low-rate only; the default design needs
/// only fs).
inline PointingLoopDesign pointing_loop_design_of(CompensatorChoice choice,
                                                  const LinearPlantParameters& p) {
  return choice == CompensatorChoice::low_rate ? low_rate_pointing_loop_design(p)
                                               : pointing_loop_design_for(p.loop_rate_hz);
}

/// Designs G_alpha and G_beta for `plant` (file comment) with the Wa mapping and returns them
/// with the matching controller parameters. Output limits (anti-windup): per axis, the pure tilt
/// that takes the most loaded strut to the DAC's full-scale displacement F_fs / k under Wa.
/// Throws primap::invalid_argument on bad plant or design parameters (strict: a roll-off at or
/// above Nyquist is an error here; see the one-argument overload).
inline PointingLoop design_pointing_loop(const LinearPlantParameters& plant_parameters,
                                         const PointingLoopDesign& d) {
  const LinearPlant plant(plant_parameters);
  const double fs = plant_parameters.loop_rate_hz;
  PointingLoop loop;
  loop.design = d;
  loop.controller = controller_parameters_for(plant_parameters);
  const PointingMapping wa(loop.controller.jacobian, Eigen::Matrix<double, 6, 6>::Identity(),
                           Eigen::Matrix<double, 4, 4>::Zero());
  const ContinuousDesign shape = pointing_compensator_shape(d, fs);
  const Discretization disc{fs, d.crossover_hz};
  const double full_scale_dl = plant_parameters.actuator.full_scale_displacement_m();
  for (int axis = 0; axis < 2; ++axis) {
    const PointingCompensator unit = PointingCompensator::from_continuous(shape, disc);
    const double l1 =
        std::abs(unit.frequency_response(d.crossover_hz) *
                 mdof_plant_response(plant, wa.major_gain(), axis, axis, d.crossover_hz));
    if (!(std::isfinite(l1) && l1 > 0.0)) {
      detail::design::fail("the loop has no finite, non-zero gain at crossover_hz = " +
                           detail::design::fmt(d.crossover_hz) + " Hz");
    }
    ContinuousDesign g = shape;
    g.gain = 1.0 / l1;
    const double limit = full_scale_dl / wa.major_gain().col(axis).cwiseAbs().maxCoeff();
    const PointingCompensator c = PointingCompensator::from_continuous(g, disc, {-limit, limit});
    (axis == 0 ? loop.g_alpha : loop.g_beta) = c;
  }
  return loop;
}

/// The default design at the plant's loop rate: design_pointing_loop(p,
/// pointing_loop_design_for(p.loop_rate_hz)). At 2 kHz this is exactly PointingLoopDesign{}.
inline PointingLoop design_pointing_loop(const LinearPlantParameters& plant_parameters) {
  return design_pointing_loop(plant_parameters,
                              pointing_loop_design_for(plant_parameters.loop_rate_hz));
}

/// Margins of a SISO loop from its response `open_loop(f_hz)` on [f_min, f_max] [Hz], scanned
/// on `points` log-spaced frequencies and refined by bisection. Crossings closer together than
/// the grid can be missed; 20000 points resolve 0.05 % of frequency.
template <typename OpenLoop>
LoopMargins loop_margins(OpenLoop&& open_loop, double f_min, double f_max, int points = 20000) {
  if (!(f_min > 0.0 && f_max > f_min && points >= 2)) {
    throw invalid_argument("loop_margins: need 0 < f_min < f_max and points >= 2");
  }
  using C = std::complex<double>;
  namespace dd = detail::design;
  LoopMargins m;
  const double ratio = std::log(f_max / f_min) / (points - 1);
  double f_prev = f_min;
  C l_prev = open_loop(f_min);
  const auto mag_db = [&](double f) { return 20.0 * std::log10(std::abs(open_loop(f))); };
  const auto imag = [&](double f) { return open_loop(f).imag(); };
  for (int i = 1; i < points; ++i) {
    const double f = i == points - 1 ? f_max : f_min * std::exp(ratio * i);
    const C l = open_loop(f);
    if ((std::abs(l_prev) > 1.0) != (std::abs(l) > 1.0)) {
      const double fc = dd::bisect(mag_db, f_prev, f);
      double pm = 180.0 + std::arg(open_loop(fc)) * 180.0 / detail::compensator::pi;
      if (pm > 180.0) pm -= 360.0;  // distance from -180 deg, in (-180, 180]
      if (m.gain_crossovers == 0) m.crossover_hz = fc;
      if (!(pm >= m.phase_margin_deg)) m.phase_margin_deg = pm;  // NaN-safe min
      ++m.gain_crossovers;
    }
    if ((l_prev.imag() < 0.0) != (l.imag() < 0.0) && l_prev.real() < 0.0 && l.real() < 0.0) {
      const double fp = dd::bisect(imag, f_prev, f);
      const double mag = std::abs(open_loop(fp));
      const double margin = -20.0 * std::log10(mag);
      if (mag < 1.0) {
        if (margin < m.gain_margin_db) {
          m.gain_margin_db = margin;
          m.phase_crossover_hz = fp;
        }
      } else if (-margin < m.lower_gain_margin_db) {
        m.lower_gain_margin_db = -margin;
      }
    }
    f_prev = f;
    l_prev = l;
  }
  return m;
}

/// State-space form of a discrete compensator that reproduces Compensator::step exactly (without
/// the output limits): each section in transposed direct form II with states (s1, s2),
///     y = b0 x + s1,   s1' = (b1 - a1 b0) x - a1 s1 + s2,   s2' = (b2 - a2 b0) x - a2 s1,
/// the sections in cascade, the output times the gain.
inline DiscreteStateSpace state_space(const PointingCompensator& g) {
  const int n = g.section_count();
  DiscreteStateSpace ss;
  ss.a = Eigen::MatrixXd::Zero(2 * n, 2 * n);
  ss.b = Eigen::MatrixXd::Zero(2 * n, 1);
  ss.c = Eigen::MatrixXd::Zero(1, 2 * n);
  ss.d = Eigen::MatrixXd::Zero(1, 1);
  // Track the current signal v = cv x_state + dv u through the cascade.
  Eigen::RowVectorXd cv = Eigen::RowVectorXd::Zero(2 * n);
  double dv = 1.0;
  for (int i = 0; i < n; ++i) {
    const DiscreteSection s = g.section(i);
    const int k = 2 * i;
    // Section input x = cv state + dv u; output y = b0 x + s1.
    Eigen::RowVectorXd cy = s.b0 * cv;
    cy(k) += 1.0;
    const double dy = s.b0 * dv;
    // s1' = b1 x - a1 y + s2 ; s2' = b2 x - a2 y
    ss.a.row(k) = s.b1 * cv - s.a1 * cy;
    ss.a(k, k + 1) += 1.0;
    ss.b(k, 0) = s.b1 * dv - s.a1 * dy;
    ss.a.row(k + 1) = s.b2 * cv - s.a2 * cy;
    ss.b(k + 1, 0) = s.b2 * dv - s.a2 * dy;
    cv = cy;
    dv = dy;
  }
  ss.c = g.gain() * cv;
  ss.d(0, 0) = g.gain() * dv;
  return ss;
}

/// Poles of the closed loop with both axes closed (plant, delay line, mapping gain gm, both
/// compensators times gain_scale; no noise or limits), from the eigenvalues of the closed-loop
/// state matrix. States: plant (12), G_alpha, G_beta, and 2 d delay states.
inline std::vector<std::complex<double>> closed_loop_poles(const LinearPlant& plant,
                                                           const Eigen::Matrix<double, 6, 2>& gm,
                                                           const PointingCompensator& ga,
                                                           const PointingCompensator& gb,
                                                           double gain_scale = 1.0) {
  const DiscreteStateSpace ca = state_space(ga), cb = state_space(gb);
  const int na = static_cast<int>(ca.a.rows()), nb = static_cast<int>(cb.a.rows());
  const int d = plant.parameters().computation_delay_samples;
  const int n = 12 + na + nb + 2 * d;
  const int ia = 12, ib = 12 + na, id = 12 + na + nb;
  // Output y = Cy z (alpha, beta); error e = -y; u = Cc xc + Dc e (2 x 1).
  Eigen::MatrixXd cy = Eigen::MatrixXd::Zero(2, 12);
  cy.leftCols(6) = plant.jacobian().topRows(2);
  // u as a row combination of the full state: u = U x.
  Eigen::MatrixXd u = Eigen::MatrixXd::Zero(2, n);
  u.block(0, ia, 1, na) = gain_scale * ca.c;
  u.block(1, ib, 1, nb) = gain_scale * cb.c;
  u.block(0, 0, 1, 12) -= gain_scale * ca.d(0, 0) * cy.row(0);
  u.block(1, 0, 1, 12) -= gain_scale * cb.d(0, 0) * cy.row(1);
  const Eigen::MatrixXd bw = plant.discrete_input_matrix() *
                             (plant.parameters().actuator.strut_stiffness_n_per_m * gm);  // 12 x 2
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(n, n);
  a.topLeftCorner(12, 12) = plant.discrete_state_matrix();
  if (d == 0) {
    a.topRows(12) += bw * u;
  } else {
    a.block(0, id + 2 * (d - 1), 12, 2) += bw;  // the oldest delayed command drives the plant
    a.block(id, 0, 2, n) += u;                  // newest delay state <- u_k
    for (int j = 1; j < d; ++j) a.block(id + 2 * j, id + 2 * (j - 1), 2, 2).setIdentity();
  }
  a.block(ia, ia, na, na) += ca.a;
  a.block(ia, 0, na, 12) -= ca.b * cy.row(0);  // the scale acts on the output only (u above)
  a.block(ib, ib, nb, nb) += cb.a;
  a.block(ib, 0, nb, 12) -= cb.b * cy.row(1);
  const Eigen::EigenSolver<Eigen::MatrixXd> es(a, false);
  std::vector<std::complex<double>> poles(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) poles[static_cast<std::size_t>(i)] = es.eigenvalues()(i);
  return poles;
}

/// Margins of both SISO loops (other loop open) from the discrete plant response and the
/// closed-loop poles with both closed, for the MDOF gain `gm` (6 x 2: the mapping's gain from the
/// (alpha, beta) command to the strut displacements; MdofPlantResponse). `points`: the frequency
/// grid of loop_margins (crossings then refined by bisection); the default resolves every
/// design of this file, a coarser one suits a quick start-up check of a smooth low-bandwidth
/// loop (the daemon's timing fallback uses 2000).
inline PointingLoopAnalysis analyze_pointing_loop_with_gain(
    const LinearPlantParameters& plant_parameters, const PointingLoop& loop,
    const Eigen::Matrix<double, 6, 2>& gm, int points = 20000) {
  const LinearPlant plant(plant_parameters);
  const double f_max = 0.5 * plant_parameters.loop_rate_hz * (1.0 - 1e-6);
  const MdofPlantResponse p_alpha(plant, gm, 0, 0), p_beta(plant, gm, 1, 1);
  PointingLoopAnalysis r;
  r.alpha = loop_margins([&](double f) { return loop.g_alpha.frequency_response(f) * p_alpha(f); },
                         0.1, f_max, points);
  r.beta = loop_margins([&](double f) { return loop.g_beta.frequency_response(f) * p_beta(f); },
                        0.1, f_max, points);
  r.closed_loop_poles = closed_loop_poles(plant, gm, loop.g_alpha, loop.g_beta);
  for (const auto& p : r.closed_loop_poles)
    r.spectral_radius = std::max(r.spectral_radius, std::abs(p));
  return r;
}

/// analyze_pointing_loop_with_gain for the two-level mapping's MDOF gain Gm under W1 (W2 = 0).
inline PointingLoopAnalysis analyze_pointing_loop(
    const LinearPlantParameters& plant_parameters, const PointingLoop& loop,
    const Eigen::Matrix<double, 6, 6>& W1 = Eigen::Matrix<double, 6, 6>::Identity(),
    int points = 20000) {
  const PointingMapping map(loop.controller.jacobian, W1, Eigen::Matrix<double, 4, 4>::Zero());
  return analyze_pointing_loop_with_gain(plant_parameters, loop, map.major_gain(), points);
}

}  // namespace primap
