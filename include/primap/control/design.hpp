#pragma once
/// \file design.hpp
/// The default pointing-loop design for the simulated rig and a low-rate design for loops at
/// 100 .. 500 Hz, with the figures a loop is judged by (LoopMargins, PointingLoopAnalysis). The
/// open/closed-loop analysis that computes them is control/loop_analysis.hpp: its eigen-solver
/// and Hessenberg kernels are the heaviest templates of the library to compile, and most
/// includers (the daemon's cycle, the simulator, the experiment, their tests) only design.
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

/// The design parameters of `choice` for the plant's loop rate fs = p.loop_rate_hz:
/// pointing_loop_design_for(fs) or low_rate_pointing_loop_design(p). Throws
/// primap::invalid_argument on bad plant parameters (low-rate only; the default design needs
/// only fs).
inline PointingLoopDesign pointing_loop_design_of(CompensatorChoice choice,
                                                  const LinearPlantParameters& p) {
  return choice == CompensatorChoice::low_rate ? low_rate_pointing_loop_design(p)
                                               : pointing_loop_design_for(p.loop_rate_hz);
}

}  // namespace primap
