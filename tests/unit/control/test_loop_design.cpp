// Tests of include/primap/control/design.hpp: the default pointing-loop design for the simulated
// rig. The discrete open loop G(z) z^-d P(z) is computed from the plant model
// (its exact ZOH matrices), checked against a sine-sweep of the simulator itself, and must give
// gain margin >= 6 dB, phase margin >= 35 deg and closed-loop poles inside the unit circle. The
// margin finder is checked on an analytic loop, and the gain margin against the closed-loop
// eigenvalues (scaling the loop gain across the margin must cross |z| = 1).
// The low-rate design (100 .. 500 Hz, crossover below the tilt mode, notch on it) must meet gain
// margin >= 6 dB, phase margin >= 30 deg and closed-loop stability with 1 and with 4 samples of
// delay, also with the tilt mode 10 % off, and keep tracking under a randomly varying delay.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <string>
#include <vector>

#include "primap/control/command.hpp"
#include "primap/control/design.hpp"
#include "primap/control/loop_analysis.hpp"
#include "primap/sim/plant.hpp"
#include "primap/sim/random.hpp"

namespace {

using primap::DacCommand;
using primap::HexapodPlant;
using primap::LoopMargins;
using primap::PlantParameters;
using primap::PointingCompensator;
using primap::PointingLoop;
using primap::PointingLoopAnalysis;
using primap::PointingLoopDesign;
using primap::PointingMapping;
using cplx = std::complex<double>;
using Matrix6 = Eigen::Matrix<double, 6, 6>;
using Matrix4 = Eigen::Matrix<double, 4, 4>;
using Gain = Eigen::Matrix<double, 6, 2>;
using testing::HasSubstr;

const double kPi = std::acos(-1.0);

Matrix6 weighting(int which) {
  Eigen::Matrix<double, 6, 1> d;
  if (which == 0) d << 1, 1, 1, 1, 1, 1;
  if (which == 1) d << 2, 1, 2, 1, 2, 1;
  if (which == 2) d << 1, 2, 1, 2, 1, 2;
  return d.asDiagonal();
}

Gain major_gain(const Matrix6& w1) {
  return PointingMapping(primap::CubicHexapod{}.jacobian(), w1, Matrix4::Zero()).major_gain();
}

double spectral_radius(const std::vector<cplx>& poles) {
  double r = 0;
  for (const cplx& p : poles) r = std::max(r, std::abs(p));
  return r;
}

TEST(LoopMargins, AnalyticIntegratorWithDelay) {
  // L(jw) = wc / (jw) e^{-jw tau}: |L| = 1 at wc; PM = 90 deg - wc tau; the phase reaches
  // -180 deg at w = pi / (2 tau), where |L| = wc / w.
  const double wc = 2 * kPi * 10.0, tau = 5e-3;
  const auto l = [&](double f) {
    const double w = 2 * kPi * f;
    return wc / cplx(0.0, w) * std::polar(1.0, -w * tau);
  };
  const LoopMargins m = primap::loop_margins(l, 0.1, 80.0);
  EXPECT_EQ(m.gain_crossovers, 1);
  EXPECT_NEAR(m.crossover_hz, 10.0, 1e-9);
  EXPECT_NEAR(m.phase_margin_deg, 90.0 - wc * tau * 180.0 / kPi, 1e-6);
  EXPECT_NEAR(m.phase_crossover_hz, 1.0 / (4 * tau), 1e-9);
  EXPECT_NEAR(m.gain_margin_db, 20 * std::log10((kPi / (2 * tau)) / wc), 1e-6);
  EXPECT_TRUE(std::isinf(m.lower_gain_margin_db));
}

TEST(LoopMargins, AnalyticThirdOrderLoop) {
  // L(s) = K / (s (s + 1)(s + 2)): phase -180 deg at w = sqrt(2), |L| = K / 6 there.
  const double K = 2.0;
  const auto l = [&](double f) {
    const cplx s(0.0, 2 * kPi * f);
    return K / (s * (s + 1.0) * (s + 2.0));
  };
  const LoopMargins m = primap::loop_margins(l, 1e-3, 10.0);
  EXPECT_NEAR(m.phase_crossover_hz, std::sqrt(2.0) / (2 * kPi), 1e-9);
  EXPECT_NEAR(m.gain_margin_db, 20 * std::log10(6.0 / K), 1e-6);
  // |L(j wc)| = 1 holds at the reported crossover.
  EXPECT_NEAR(std::abs(l(m.crossover_hz)), 1.0, 1e-9);
}

TEST(CompensatorStateSpace, ReproducesStepExactly) {
  const PointingLoop loop = primap::design_pointing_loop(PlantParameters{});
  // Without limits, so the comparison is linear.
  PointingCompensator g = loop.g_alpha;
  ASSERT_EQ(g.set_output_limits(-INFINITY, INFINITY), primap::Status::ok);
  const primap::DiscreteStateSpace ss = primap::state_space(g);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(ss.a.rows());
  primap::detail::Xoshiro256 rng(7);
  double scale = 0.0;
  for (int k = 0; k < 2000; ++k) {
    const double e = (rng.uniform() - 0.5) * 1e-5;
    const double y_ss = (ss.c * x)(0) + ss.d(0, 0) * e;
    x = ss.a * x + ss.b * e;
    const double y = g.step(e);
    scale = std::max(scale, std::abs(y));
    // Same arithmetic in another order: rounding differences only (the double integrator
    // accumulates them, hence relative to the largest output so far).
    ASSERT_NEAR(y_ss, y, 1e-7 * scale) << k;
  }
  EXPECT_GT(scale, 1e-7);
}

// The analysis model P(z) (matrices of the plant) against the simulator itself: drive the
// commanded MDOF displacement with a sine through the DAC conversion (rounding included) and
// measure the alpha response by a DFT over whole periods in steady state. Under Wb, so the SDOF
// modes are excited too: alpha must not see them.
TEST(PlantResponse, MatchesSineSweepOfTheSimulator) {
  PlantParameters p;
  p.psd_noise_rms_rad = 0.0;
  p.disturbance_force_rms_n = 0.0;
  const HexapodPlant model(p);
  const Gain gm = major_gain(weighting(1));
  const double cpm = p.actuator.strut_stiffness_n_per_m * 32767.0 / p.actuator.full_scale_force_n();
  for (double f : {2.0, 5.0, 15.0, 16.0, 30.0, 100.0, 400.0}) {
    HexapodPlant plant(p);
    const double amp = 1e-3;  // [rad] 1 mrad: rounding to counts is below 1e-4 of the signal
    const int settle = 6000, n = 2000;  // 3 s transient (tilt decays by e^-15), 1 s window
    cplx y_dft(0, 0), u_dft(0, 0);
    for (int k = 0; k < settle + n; ++k) {
      // The output measured after step() belongs to time k + 1; the input handed in at k.
      const double u = amp * std::sin(2 * kPi * f * k / p.loop_rate_hz);
      const Eigen::Matrix<double, 6, 1> dl = gm.col(0) * u;
      DacCommand dac;
      for (int i = 0; i < 6; ++i) dac[i] = static_cast<std::int16_t>(std::lround(dl(i) * cpm));
      if (k >= settle) u_dft += u * std::polar(1.0, -2 * kPi * f * k / p.loop_rate_hz);
      plant.step(dac);
      if (k >= settle) {
        y_dft += plant.pose()(0) * std::polar(1.0, -2 * kPi * f * (k + 1) / p.loop_rate_hz);
      }
    }
    const cplx measured = y_dft / u_dft;
    const cplx predicted = primap::mdof_plant_response(model.model(), gm, 0, 0, f);
    EXPECT_NEAR(std::abs(measured / predicted), 1.0, 2e-3) << f << " Hz";
    EXPECT_NEAR(std::arg(measured / predicted) * 180 / kPi, 0.0, 0.1) << f << " Hz";
    // No cross-coupling into beta (the task-space dynamics are diagonal).
    EXPECT_LT(std::abs(primap::mdof_plant_response(model.model(), gm, 1, 0, f)),
              1e-9 * std::abs(predicted));
  }
  // Unit DC gain, and the tilt resonance at 15.85 Hz (peak ~ 1 / (2 zeta) = 10).
  EXPECT_NEAR(std::abs(primap::mdof_plant_response(model.model(), gm, 0, 0, 1e-3)), 1.0, 1e-6);
  EXPECT_GT(std::abs(primap::mdof_plant_response(model.model(), gm, 0, 0, 15.85)), 8.0);
}

// The Hessenberg evaluator the loop analysis uses against the direct 12 x 12 LU of
// mdof_plant_response, on both diagonal and cross paths, three weightings and a grid from DC to
// Nyquist that passes the tilt and translation modes.
TEST(PlantResponse, HessenbergEvaluatorEqualsTheDirectSolve) {
  const PlantParameters p;
  const HexapodPlant model(p);
  for (int w : {0, 1, 2}) {
    const Gain gm = major_gain(weighting(w));
    for (int out : {0, 1}) {
      for (int in : {0, 1}) {
        const primap::MdofPlantResponse fast(model.model(), gm, out, in);
        for (int i = 0; i <= 400; ++i) {
          const double f = 1e-3 * std::pow(0.5 * p.loop_rate_hz / 1e-3 * (1 - 1e-6), i / 400.0);
          const cplx direct = primap::mdof_plant_response(model.model(), gm, out, in, f);
          // Round-off scales with the diagonal path at f (the cross paths are ~0; near the
          // tilt mode both LU and Hessenberg solves lose digits with the resonance's peak).
          const double scale = std::abs(primap::mdof_plant_response(model.model(), gm, in, in, f));
          // ... and near Nyquist, where |P| ~ 5e-7, both carry an absolute ~1e-16 of the unit
          // DC gain (the ZOH zero's cancellation): a floor of 1e-15.
          EXPECT_LE(std::abs(fast(f) - direct), 1e-11 * std::max(scale, std::abs(direct)) + 1e-15)
              << "W" << w << " out " << out << " in " << in << " f " << f;
        }
      }
    }
  }
  EXPECT_THROW(primap::MdofPlantResponse(model.model(), major_gain(weighting(0)), 2, 0),
               primap::invalid_argument);
}

TEST(DefaultDesign, MeetsTheMarginsAndIsStable) {
  const PlantParameters p;
  const PointingLoop loop = primap::design_pointing_loop(p);
  const PointingLoopAnalysis a = primap::analyze_pointing_loop(p, loop);
  for (const LoopMargins* m : {&a.alpha, &a.beta}) {
    EXPECT_NEAR(m->crossover_hz, 30.0, 0.01);
    EXPECT_GE(m->phase_margin_deg, 35.0);
    EXPECT_GE(m->gain_margin_db, 6.0);
    EXPECT_GE(m->lower_gain_margin_db, 6.0);  // infinite: no conditional stability
    EXPECT_EQ(m->gain_crossovers, 1);
  }
  EXPECT_LT(a.spectral_radius, 1.0);
  std::printf(
      "default pointing loop at %.0f Hz, delay %d sample(s):\n"
      "  alpha: crossover %.2f Hz, phase margin %.1f deg, gain margin %.1f dB at %.1f Hz\n"
      "  beta:  crossover %.2f Hz, phase margin %.1f deg, gain margin %.1f dB at %.1f Hz\n"
      "  closed loop (both axes): %zu poles, spectral radius %.5f\n",
      p.loop_rate_hz, p.computation_delay_samples, a.alpha.crossover_hz, a.alpha.phase_margin_deg,
      a.alpha.gain_margin_db, a.alpha.phase_crossover_hz, a.beta.crossover_hz,
      a.beta.phase_margin_deg, a.beta.gain_margin_db, a.beta.phase_crossover_hz,
      a.closed_loop_poles.size(), a.spectral_radius);
  RecordProperty("crossover_hz", std::to_string(a.alpha.crossover_hz));
  RecordProperty("phase_margin_deg", std::to_string(a.alpha.phase_margin_deg));
  RecordProperty("gain_margin_db", std::to_string(a.alpha.gain_margin_db));
  // Closed loop: 12 plant + 2 x (3 sections x 2) compensator + 2 delay states.
  EXPECT_EQ(a.closed_loop_poles.size(), 12u + 12u + 2u);
}

TEST(DefaultDesign, GainMarginAgreesWithClosedLoopEigenvalues) {
  const PlantParameters p;
  const PointingLoop loop = primap::design_pointing_loop(p);
  const PointingLoopAnalysis a = primap::analyze_pointing_loop(p, loop);
  const HexapodPlant plant(p);
  const Gain gm = major_gain(Matrix6::Identity());
  const double g = std::pow(10.0, a.alpha.gain_margin_db / 20.0);
  EXPECT_LT(spectral_radius(
                primap::closed_loop_poles(plant.model(), gm, loop.g_alpha, loop.g_beta, 0.98 * g)),
            1.0);
  EXPECT_GT(spectral_radius(
                primap::closed_loop_poles(plant.model(), gm, loop.g_alpha, loop.g_beta, 1.02 * g)),
            1.0);
  // At exactly the margin a pole pair sits on the unit circle at the phase crossover frequency.
  const std::vector<cplx> marginal =
      primap::closed_loop_poles(plant.model(), gm, loop.g_alpha, loop.g_beta, g);
  double best = 1e9;
  for (const cplx& z : marginal) {
    if (std::abs(std::abs(z) - 1.0) < 1e-4) {
      best = std::min(
          best, std::abs(std::arg(z) * p.loop_rate_hz / (2 * kPi) - a.alpha.phase_crossover_hz));
    }
  }
  EXPECT_LT(best, 0.05);
}

TEST(DefaultDesign, IdenticalForTheThreeWeightings) {
  // The compensators stay unchanged across the experiments (paper, Section 3), which is right
  // because the MDOF loop does not depend on W1 for the cubic FJH (design.hpp file comment).
  const PlantParameters p;
  const PointingLoop loop = primap::design_pointing_loop(p);
  const PointingLoopAnalysis wa = primap::analyze_pointing_loop(p, loop, weighting(0));
  for (int w = 1; w < 3; ++w) {
    const PointingLoopAnalysis o = primap::analyze_pointing_loop(p, loop, weighting(w));
    EXPECT_NEAR(o.alpha.phase_margin_deg, wa.alpha.phase_margin_deg, 1e-6);
    EXPECT_NEAR(o.alpha.gain_margin_db, wa.alpha.gain_margin_db, 1e-6);
    EXPECT_NEAR(o.beta.crossover_hz, wa.beta.crossover_hz, 1e-6);
    EXPECT_LT(o.spectral_radius, 1.0);
  }
}

TEST(DefaultDesign, CompensatorShapeAndLimits) {
  const PlantParameters p;
  const PointingLoop loop = primap::design_pointing_loop(p);
  // Double integrator: |G| grows as 1/f^2 well below the integrator zeros.
  const double r = std::abs(loop.g_alpha.frequency_response(0.01)) /
                   std::abs(loop.g_alpha.frequency_response(0.02));
  EXPECT_NEAR(r, 4.0, 0.01);
  EXPECT_EQ(loop.g_alpha.section_count(), 3);
  EXPECT_EQ(loop.g_alpha.sample_rate_hz(), 2000.0);
  // Output limit: the pure tilt at which the most loaded strut reaches F_fs / k = 625 um.
  const Gain gm = major_gain(Matrix6::Identity());
  EXPECT_NEAR(loop.g_alpha.upper_limit(), 12.5 / 2e4 / gm.col(0).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_NEAR(loop.g_beta.lower_limit(), -12.5 / 2e4 / gm.col(1).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_GT(loop.g_alpha.upper_limit(), 3e-3);  // well beyond the 500 urad spiral
  EXPECT_EQ(loop.controller.actuator.full_scale_force_n(), 12.5);
  EXPECT_EQ(loop.controller.actuator.stroke_m, 0.000635);
}

TEST(DefaultDesign, OtherLoopRatesStayStableWithMargins) {
  for (double fs : {1000.0, 4000.0}) {
    PlantParameters p;
    p.loop_rate_hz = fs;
    // The one-argument overload lowers the roll-off to 0.35 fs at 1 kHz (below Nyquist).
    const PointingLoop loop = primap::design_pointing_loop(p);
    EXPECT_EQ(loop.design.rolloff_hz, fs < 2000.0 ? 350.0 : 500.0);
    const PointingLoopAnalysis a = primap::analyze_pointing_loop(p, loop);
    EXPECT_NEAR(a.alpha.crossover_hz, 30.0, 0.01) << fs;
    // At 1 kHz the sample of delay costs twice the phase (10.8 deg at 30 Hz instead of 5.4).
    EXPECT_GE(a.alpha.phase_margin_deg, fs < 2000.0 ? 30.0 : 35.0) << fs;
    EXPECT_GE(a.alpha.gain_margin_db, 6.0) << fs;
    EXPECT_LT(a.spectral_radius, 1.0) << fs;
  }
}

TEST(DefaultDesign, RejectsBadDesignParametersNamingThem) {
  const auto expect_throw = [](PointingLoopDesign d, const char* name) {
    try {
      (void)primap::design_pointing_loop(PlantParameters{}, d);
      ADD_FAILURE() << "no exception for " << name;
    } catch (const primap::invalid_argument& e) {
      EXPECT_THAT(e.what(), HasSubstr(name));
    }
  };
  PointingLoopDesign d;
  d.crossover_hz = 1500.0;
  expect_throw(d, "crossover_hz");
  d = PointingLoopDesign{};
  d.integrator_zero_hz = 40.0;
  expect_throw(d, "integrator_zero_hz");
  d = PointingLoopDesign{};
  d.lead_phase_deg = 95.0;
  expect_throw(d, "lead_phase_deg");
  d = PointingLoopDesign{};
  d.rolloff_hz = 20.0;
  expect_throw(d, "rolloff_hz");
  d = PointingLoopDesign{};
  d.rolloff_damping = 0.0;
  expect_throw(d, "rolloff_damping");
  d = PointingLoopDesign{};
  d.integrator_zeros = 0;
  expect_throw(d, "integrator_zeros");
  d = PointingLoopDesign{};
  d.notch_hz = 10.0;  // below the 30 Hz crossover
  expect_throw(d, "notch_hz");
  d.notch_hz = 1000.0;  // at Nyquist
  expect_throw(d, "notch_hz");
  d.notch_hz = -1.0;
  expect_throw(d, "notch_hz");
  d = PointingLoopDesign{};
  d.notch_hz = 100.0;
  d.notch_zero_damping = 0.7;  // not below the pole damping: no notch
  expect_throw(d, "notch_zero_damping");
  d.notch_zero_damping = 0.2;
  d.notch_pole_damping = 0.0;
  expect_throw(d, "notch_pole_damping");
  // Without a notch its dampings are not used, so not checked.
  d = PointingLoopDesign{};
  d.notch_pole_damping = -1.0;
  EXPECT_NO_THROW((void)primap::design_pointing_loop(PlantParameters{}, d));
}

// ---- low-rate design --------------------------------------------------------------------

PlantParameters at_rate(double fs, int delay = 1) {
  PlantParameters p;
  p.loop_rate_hz = fs;
  p.computation_delay_samples = delay;
  return p;
}

// The loop the daemon runs with --compensator low-rate: designed for one sample of delay.
PointingLoop low_rate_loop(double fs) {
  const PlantParameters p = at_rate(fs);
  return primap::design_pointing_loop(p, primap::low_rate_pointing_loop_design(p));
}

TEST(TiltMode, IsAnEigenvalueOfThePlant) {
  // Independent reference: the exact ZOH state matrix has eigenvalues exp(s T), |s| = w_n.
  for (double ixx : {0.15, 0.3}) {
    PlantParameters p;
    p.payload_inertia_xx_kgm2 = ixx;
    const double f = primap::tilt_mode_hz(p);
    const HexapodPlant plant(p);
    const Eigen::EigenSolver<Eigen::MatrixXd> es(plant.discrete_state_matrix(), false);
    double best = 1e9;
    for (int i = 0; i < es.eigenvalues().size(); ++i) {
      const double fn = std::abs(std::log(es.eigenvalues()(i))) * p.loop_rate_hz / (2 * kPi);
      best = std::min(best, std::abs(fn - f));
    }
    EXPECT_LT(best, 1e-6 * f) << ixx;
    if (ixx == 0.15) {
      EXPECT_NEAR(f, 15.9, 0.1);  // docs/rig-model.md, "Dynamics": tilt 15.85 Hz
    }
  }
  // The alpha response peaks there (at w_n sqrt(1 - 2 zeta^2), 0.3 % below for 5 % damping).
  const PlantParameters p;
  const HexapodPlant plant(p);
  const Gain gm = major_gain(Matrix6::Identity());
  const double f = primap::tilt_mode_hz(p);
  double f_peak = 0, peak = 0;
  for (double g = 0.95 * f; g < 1.05 * f; g += 1e-4 * f) {
    const double m = std::abs(primap::mdof_plant_response(plant.model(), gm, 0, 0, g));
    if (m > peak) {
      peak = m;
      f_peak = g;
    }
  }
  EXPECT_NEAR(f_peak / f, 1.0, 5e-3);
}

TEST(LowRateDesign, ParametersFollowTheRate) {
  const PointingLoopDesign d200 = primap::low_rate_pointing_loop_design(at_rate(200));
  EXPECT_EQ(d200.crossover_hz, 2.5);
  EXPECT_EQ(d200.integrator_zeros, 1);
  EXPECT_DOUBLE_EQ(d200.integrator_zero_hz, 0.75);
  EXPECT_EQ(d200.lead_phase_deg, 0.0);
  EXPECT_DOUBLE_EQ(d200.notch_hz, primap::tilt_mode_hz(PlantParameters{}));
  EXPECT_DOUBLE_EQ(d200.rolloff_hz, 70.0);
  // Below 200 Hz the crossover scales with the rate (same phase per sample of delay).
  EXPECT_DOUBLE_EQ(primap::low_rate_pointing_loop_design(at_rate(100)).crossover_hz, 1.25);
  EXPECT_EQ(primap::low_rate_pointing_loop_design(at_rate(500)).crossover_hz, 2.5);
}

// The name a program parses (--compensator) selects the design: default = PointingLoopDesign{}
// with the roll-off at min(500 Hz, 0.35 fs) (its doc), low-rate = the low-rate design's figures.
TEST(CompensatorChoice, NamesRoundTripAndSelectTheDesigns) {
  using primap::CompensatorChoice;
  EXPECT_STREQ(primap::to_string(CompensatorChoice::standard), "default");
  EXPECT_STREQ(primap::to_string(CompensatorChoice::low_rate), "low-rate");
  for (const CompensatorChoice c : primap::kCompensatorChoices)
    EXPECT_EQ(primap::compensator_choice_from_name(primap::to_string(c)), c);
  EXPECT_EQ(primap::compensator_choice_names(), (std::vector<std::string>{"default", "low-rate"}));
  const PointingLoopDesign d2k =
      primap::pointing_loop_design_of(CompensatorChoice::standard, at_rate(2000));
  EXPECT_EQ(d2k.crossover_hz, 30.0);
  EXPECT_EQ(d2k.integrator_zeros, 2);
  EXPECT_EQ(d2k.lead_phase_deg, 60.0);
  EXPECT_EQ(d2k.notch_hz, 0.0);
  EXPECT_EQ(d2k.rolloff_hz, 500.0);
  EXPECT_DOUBLE_EQ(
      primap::pointing_loop_design_of(CompensatorChoice::standard, at_rate(500)).rolloff_hz, 175.0);
  const PointingLoopDesign d200 =
      primap::pointing_loop_design_of(CompensatorChoice::low_rate, at_rate(200));
  EXPECT_EQ(d200.crossover_hz, 2.5);
  EXPECT_EQ(d200.integrator_zeros, 1);
  EXPECT_EQ(d200.lead_phase_deg, 0.0);
  EXPECT_DOUBLE_EQ(d200.notch_hz, primap::tilt_mode_hz(PlantParameters{}));
  EXPECT_DOUBLE_EQ(d200.rolloff_hz, 70.0);
}

TEST(CompensatorChoice, UnknownNamesAreRejectedNamingThem) {
  for (const char* bad : {"", "Low-Rate", "lowrate", "default ", "pid"}) {
    try {
      (void)primap::compensator_choice_from_name(bad);
      ADD_FAILURE() << "accepted '" << bad << "'";
    } catch (const primap::invalid_argument& e) {
      EXPECT_EQ(std::string(e.what()),
                std::string("compensator '") + bad + "': unknown; allowed: default, low-rate");
    }
  }
}

TEST(LowRateDesign, MeetsTheMarginsWithOneAndFourSamplesOfDelay) {
  // Intended rate 200 Hz (what the emulated guest sustains); also the ends of its range.
  for (double fs : {200.0, 100.0, 250.0, 500.0}) {
    const PointingLoop loop = low_rate_loop(fs);
    for (int delay : {1, 4}) {
      const PointingLoopAnalysis a = primap::analyze_pointing_loop(at_rate(fs, delay), loop);
      for (const LoopMargins* m : {&a.alpha, &a.beta}) {
        EXPECT_NEAR(m->crossover_hz, loop.design.crossover_hz, 1e-6) << fs << " " << delay;
        EXPECT_GE(m->phase_margin_deg, 30.0) << fs << " Hz, delay " << delay;
        EXPECT_GE(m->gain_margin_db, 6.0) << fs << " Hz, delay " << delay;
        EXPECT_GE(m->lower_gain_margin_db, 6.0) << fs << " Hz, delay " << delay;
        EXPECT_EQ(m->gain_crossovers, 1) << fs << " Hz, delay " << delay;
      }
      EXPECT_LT(a.spectral_radius, 1.0) << fs << " Hz, delay " << delay;
      // 12 plant + 2 x (3 sections x 2) compensator + 2 d delay states.
      EXPECT_EQ(a.closed_loop_poles.size(), 12u + 12u + 2u * static_cast<unsigned>(delay));
      if (fs == 200.0) {
        std::printf(
            "low-rate pointing loop at %.0f Hz, delay %d sample(s):\n"
            "  alpha: crossover %.2f Hz, phase margin %.1f deg, gain margin %.1f dB at %.2f Hz\n"
            "  beta:  crossover %.2f Hz, phase margin %.1f deg, gain margin %.1f dB at %.2f Hz\n"
            "  closed loop (both axes): %zu poles, spectral radius %.5f\n",
            fs, delay, a.alpha.crossover_hz, a.alpha.phase_margin_deg, a.alpha.gain_margin_db,
            a.alpha.phase_crossover_hz, a.beta.crossover_hz, a.beta.phase_margin_deg,
            a.beta.gain_margin_db, a.beta.phase_crossover_hz, a.closed_loop_poles.size(),
            a.spectral_radius);
        const std::string key = "delay" + std::to_string(delay) + "_";
        RecordProperty(key + "phase_margin_deg", std::to_string(a.alpha.phase_margin_deg));
        RecordProperty(key + "gain_margin_db", std::to_string(a.alpha.gain_margin_db));
      }
    }
  }
  // Why it exists: the default design diverges at 200 Hz.
  const PlantParameters p = at_rate(200);
  const PointingLoop def = primap::design_pointing_loop(p);
  EXPECT_GT(primap::analyze_pointing_loop(p, def).spectral_radius, 1.0);
}

TEST(LowRateDesign, GainMarginAgreesWithClosedLoopEigenvalues) {
  // With 4 samples of delay at 200 Hz: scaling the gain across the margin crosses |z| = 1.
  const PlantParameters p = at_rate(200, 4);
  const PointingLoop loop = low_rate_loop(200);
  const PointingLoopAnalysis a = primap::analyze_pointing_loop(p, loop);
  const HexapodPlant plant(p);
  const Gain gm = major_gain(Matrix6::Identity());
  const double g = std::pow(10.0, a.alpha.gain_margin_db / 20.0);
  EXPECT_LT(spectral_radius(
                primap::closed_loop_poles(plant.model(), gm, loop.g_alpha, loop.g_beta, 0.98 * g)),
            1.0);
  EXPECT_GT(spectral_radius(
                primap::closed_loop_poles(plant.model(), gm, loop.g_alpha, loop.g_beta, 1.02 * g)),
            1.0);
}

TEST(LowRateDesign, KeepsTheMarginsWithTheTiltModeTenPercentOff) {
  // The notch is designed for the nominal plant; the rig's mode may differ. Inertia x 0.81 and
  // x 1.21 move the tilt mode by +-10 % (w_n ~ 1 / sqrt(I) as ms Q_00 << Ixx).
  const PointingLoop loop = low_rate_loop(200);
  for (double scale : {0.81, 1.21}) {
    for (int delay : {1, 4}) {
      PlantParameters p = at_rate(200, delay);
      p.payload_inertia_xx_kgm2 *= scale;
      p.payload_inertia_yy_kgm2 *= scale;
      const PointingLoopAnalysis a = primap::analyze_pointing_loop(p, loop);
      EXPECT_GE(a.alpha.phase_margin_deg, 30.0) << scale << " " << delay;
      EXPECT_GE(a.alpha.gain_margin_db, 6.0) << scale << " " << delay;
      EXPECT_LT(a.spectral_radius, 1.0) << scale << " " << delay;
    }
  }
}

TEST(LowRateDesign, NotchSitsExactlyOnTheTiltModeAfterDiscretisation) {
  // The notch's discrete response at notch_hz is exactly zero damping / pole damping (its
  // continuous minimum, moved there by the Tustin predistortion), and it is the minimum.
  const double fs = 200;
  const PointingLoopDesign d = primap::low_rate_pointing_loop_design(at_rate(fs));
  PointingLoopDesign without = d;
  without.notch_hz = 0.0;
  const primap::Discretization disc{fs, d.crossover_hz};
  const PointingCompensator with_n =
      PointingCompensator::from_continuous(primap::pointing_compensator_shape(d, fs), disc);
  const PointingCompensator no_n =
      PointingCompensator::from_continuous(primap::pointing_compensator_shape(without, fs), disc);
  EXPECT_EQ(with_n.section_count(), 3);  // (s + w_i)/s^2, notch, roll-off
  const auto notch = [&](double f) {
    return std::abs(with_n.frequency_response(f) / no_n.frequency_response(f));
  };
  EXPECT_NEAR(notch(d.notch_hz), d.notch_zero_damping / d.notch_pole_damping, 1e-9);
  double f_min = 0, v_min = 1e9;
  for (double f = 0.8 * d.notch_hz; f < 1.2 * d.notch_hz; f += 1e-4 * d.notch_hz) {
    if (notch(f) < v_min) {
      v_min = notch(f);
      f_min = f;
    }
  }
  EXPECT_NEAR(f_min / d.notch_hz, 1.0, 2e-4);
  EXPECT_NEAR(notch(0.01), 1.0, 1e-6);  // unity DC gain
  // Type 2: |G| ~ 1/f^2 far below the PI zero; ~ 1/f between the zero and the crossover region.
  const double r =
      std::abs(with_n.frequency_response(0.005)) / std::abs(with_n.frequency_response(0.01));
  EXPECT_NEAR(r, 4.0, 0.01);
}

// One closed-loop run of the 8 s spiral at 200 Hz through the controller and the simulated
// plant. With `jitter`, each command reaches the amplifiers 0 to 3 samples late (uniformly at
// random, never older than the one already applied), as when the daemon's wake-ups are late.
struct JitterRun {
  double alpha_rms_urad = 0, beta_rms_urad = 0, peak_input_pct = 0;
  long dac_saturated = 0;
};
JitterRun run_spiral_200hz(const PointingLoop& loop, bool jitter) {
  const PlantParameters p = at_rate(200);
  HexapodPlant plant(p);
  primap::PointingController controller(loop.controller, loop.g_alpha, loop.g_beta);
  primap::SpiralParameters sp;
  sp.duration_s = 8.0;
  const primap::SpiralCommand spiral(sp);
  primap::detail::Xoshiro256 rng(11);
  const long n = 8 * 200;
  std::vector<DacCommand> sent;
  long applied = 0;
  double ea2 = 0, eb2 = 0;
  JitterRun r;
  for (long k = 0; k < n; ++k) {
    const primap::PointingAngles cmd = spiral.sample(static_cast<double>(k) / p.loop_rate_hz);
    const primap::PointingAngles meas{plant.psd().alpha, plant.psd().beta};
    const primap::ControlOutput& o = controller.step(meas, cmd);
    sent.push_back(o.dac);
    const long late = jitter ? static_cast<long>(rng.next() % 4) : 0;
    applied = std::max(applied, k - late);
    const DacCommand& dac = sent[static_cast<std::size_t>(applied)];
    if (o.dac_saturated != 0) ++r.dac_saturated;
    for (std::int16_t w : dac)
      r.peak_input_pct = std::max(r.peak_input_pct, 100.0 * std::abs(w) / 32767.0);
    plant.step(dac);
    ea2 += (cmd.alpha - meas.alpha) * (cmd.alpha - meas.alpha);
    eb2 += (cmd.beta - meas.beta) * (cmd.beta - meas.beta);
  }
  r.alpha_rms_urad = 1e6 * std::sqrt(ea2 / n);
  r.beta_rms_urad = 1e6 * std::sqrt(eb2 / n);
  return r;
}

TEST(LowRateDesign, TracksTheSpiralUnderRandomDelayJitter) {
  const PointingLoop loop = low_rate_loop(200);
  const JitterRun steady = run_spiral_200hz(loop, false);
  const JitterRun jittered = run_spiral_200hz(loop, true);
  std::printf(
      "low-rate loop, 8 s spiral at 200 Hz: RMS error alpha %.1f beta %.1f urad; with 0-3 samples "
      "of random extra delay %.1f / %.1f urad; peak strut input %.1f / %.1f %%\n",
      steady.alpha_rms_urad, steady.beta_rms_urad, jittered.alpha_rms_urad, jittered.beta_rms_urad,
      steady.peak_input_pct, jittered.peak_input_pct);
  // Reference: not tracking at all leaves the spiral's RMS radius a / sqrt(3) = 289 urad. The
  // steady run is dominated by the strut-force disturbance exciting the (notched, passively 5 %
  // damped) tilt mode; jitter may add to it but not double it, nor saturate anything.
  for (const JitterRun* r : {&steady, &jittered}) {
    EXPECT_LT(r->alpha_rms_urad, 0.15 * 289.0);
    EXPECT_LT(r->beta_rms_urad, 0.15 * 289.0);
    EXPECT_EQ(r->dac_saturated, 0);
    EXPECT_LT(r->peak_input_pct, 30.0);
  }
  EXPECT_LT(jittered.alpha_rms_urad, 1.5 * steady.alpha_rms_urad);
  EXPECT_LT(jittered.beta_rms_urad, 1.5 * steady.beta_rms_urad);
  // The default design under the same conditions diverges (it needs ~1 kHz).
  const JitterRun def = run_spiral_200hz(primap::design_pointing_loop(at_rate(200)), false);
  EXPECT_GT(def.alpha_rms_urad, 289.0);
}

}  // namespace
