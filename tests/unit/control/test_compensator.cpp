// Tests of primap::Compensator and its design helpers. Every expectation is checked against an
// independent reference: the analytic continuous response, the exact Tustin frequency-warping
// identity, a hand-written difference equation, or a closed-form value.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <limits>
#include <tuple>
#include <vector>

#include "primap/control/compensator.hpp"
#include "test_util.hpp"

namespace {

using primap::Compensator;
using primap::ContinuousDesign;
using primap::ContinuousSection;
using primap::DiscreteSection;
using primap::Discretization;
using primap::OutputLimits;
using primap::Status;
using primap::ZpkDesign;
using cplx = std::complex<double>;
using testing::HasSubstr;

constexpr double kPi = 3.14159265358979323846;
constexpr double kFs = 2000.0;
constexpr double kT = 1.0 / kFs;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

/// Continuous frequency [Hz] that Tustin with constant c maps to discrete frequency f [Hz]:
/// w_a = c tan(w T / 2) (the warping identity H_d(e^{jwT}) = H_c(j w_a)).
double warped_hz(double f_hz, double fs, double prewarp_hz) {
  const double c =
      prewarp_hz > 0.0 ? 2.0 * kPi * prewarp_hz / std::tan(kPi * prewarp_hz / fs) : 2.0 * fs;
  return c * std::tan(kPi * f_hz / fs) / (2.0 * kPi);
}

double rel_err(cplx a, cplx b) {
  return std::abs(a - b) / std::abs(b);
}

/// A representative stable design: lead at 30 Hz, second-order roll-off at 200 Hz.
ContinuousDesign lead_rolloff() {
  return {{primap::lead_lag_section(30.0, 50.0), primap::second_order_low_pass_section(200.0, 0.7)},
          3.0};
}

/// The rig-style design of docs/rig-model.md: double integrator, lead, second-order roll-off.
ContinuousDesign double_integrator_lead_rolloff() {
  return {{primap::double_integrator_section(), primap::lead_lag_section(30.0, 55.0),
           primap::second_order_low_pass_section(250.0, 0.6)},
          1.0};
}

/// Number of samples, counted from the first one fed, until the output is strictly below `hi`.
template <typename C>
int samples_to_leave_upper(C& c, double error, double hi, int max_samples) {
  for (int n = 0; n < max_samples; ++n) {
    if (c.step(error) < hi) return n;
  }
  return max_samples;
}

// ---------------------------------------------------------------------------------------------
// Time responses against the continuous analytic responses
// ---------------------------------------------------------------------------------------------

TEST(CompensatorStep, FirstOrderLowPassMatchesAnalyticResponse) {
  // C(s) = wc/(s + wc), step response 1 - exp(-wc t). Tustin is the trapezoidal rule; the
  // sampled step (0 at n = -1, 1 at n = 0) is averaged over [-T, 0], so the discrete response
  // follows the continuous one delayed by -T/2: y[n] ~ 1 - exp(-wc (n + 1/2) T), error O((wc T)^2).
  const double fc = 10.0, wc = 2.0 * kPi * fc;
  double worst_shifted[2] = {0.0, 0.0};
  const double rates[2] = {kFs, 2.0 * kFs};
  for (int r = 0; r < 2; ++r) {
    const double fs = rates[r], T = 1.0 / fs;
    auto c = Compensator<1>::from_continuous({{primap::first_order_low_pass_section(fc)}, 1.0},
                                             Discretization{fs, 0.0});
    for (int n = 0; n < static_cast<int>(0.5 * fs); ++n) {
      const double y = c.step(1.0);
      const double ref = 1.0 - std::exp(-wc * (n + 0.5) * T);
      worst_shifted[r] = std::max(worst_shifted[r], std::abs(y - ref));
      // Unshifted comparison: within the half-sample bound wc T / 2.
      EXPECT_LE(std::abs(y - (1.0 - std::exp(-wc * n * T))), 0.5 * wc * T + 1e-12);
    }
  }
  // The leading error is the first sample: wcT/(2 + wcT) against 1 - exp(-wcT/2), about
  // (wc T)^2 / 8; allow twice that.
  EXPECT_LT(worst_shifted[0], 0.25 * std::pow(wc * kT, 2));
  // Second-order accuracy: doubling the sample rate divides the error by about 4.
  EXPECT_NEAR(worst_shifted[0] / worst_shifted[1], 4.0, 0.5);
}

TEST(CompensatorStep, SecondOrderLowPassMatchesAnalyticResponse) {
  // wn^2/(s^2 + 2 z wn s + wn^2): y(t) = 1 - e^{-z wn t}(cos wd t + z/sqrt(1-z^2) sin wd t).
  const double fn = 20.0, zeta = 0.3, wn = 2.0 * kPi * fn, wd = wn * std::sqrt(1.0 - zeta * zeta);
  auto c = Compensator<1>::from_continuous({{primap::second_order_low_pass_section(fn, zeta)}, 1.0},
                                           Discretization{kFs, 0.0});
  double worst = 0.0;
  for (int n = 0; n < 1000; ++n) {
    const double y = c.step(1.0);
    const double t = (n + 0.5) * kT;  // half-sample shift of the trapezoidal rule (see above)
    const double ref =
        1.0 - std::exp(-zeta * wn * t) *
                  (std::cos(wd * t) + zeta / std::sqrt(1.0 - zeta * zeta) * std::sin(wd * t));
    worst = std::max(worst, std::abs(y - ref));
  }
  EXPECT_LT(worst, 0.25 * std::pow(wn * kT, 2));  // O((wn T)^2), as for the first-order case
}

// ---------------------------------------------------------------------------------------------
// Frequency response
// ---------------------------------------------------------------------------------------------

TEST(CompensatorFrequency, EqualsContinuousAtWarpedFrequencyWithoutPrewarp) {
  // zpk with a pole at 0, a complex pole pair, a real pole and a real and a complex zero pair.
  const double w1 = 2.0 * kPi * 12.0, w2 = 2.0 * kPi * 150.0, z = 0.5;
  ZpkDesign zpk{{cplx(-w1, 0.0), cplx(-60.0, 300.0), cplx(-60.0, -300.0)},
                {cplx(0.0, 0.0), cplx(-z * w2, w2 * std::sqrt(1 - z * z)),
                 cplx(-z * w2, -w2 * std::sqrt(1 - z * z)), cplx(-900.0, 0.0)},
                7.5};
  const auto c = Compensator<4>::from_zpk(zpk, Discretization{kFs, 0.0});
  EXPECT_EQ(c.section_count(), 2);
  for (double f : {0.5, 3.0, 30.0, 149.0, 400.0, 900.0, 990.0}) {
    const cplx hd = c.frequency_response(f);
    const cplx hc = primap::continuous_response(zpk, warped_hz(f, kFs, 0.0));
    EXPECT_LT(rel_err(hd, hc), 1e-10) << "f = " << f;
  }
}

TEST(CompensatorFrequency, ExactAtPrewarpFrequencyAndCloseBelow) {
  const ContinuousDesign d = double_integrator_lead_rolloff();
  const double fp = 30.0;
  const auto c = Compensator<4>::from_continuous(d, Discretization{kFs, fp});
  // Exact at the prewarp frequency.
  EXPECT_LT(rel_err(c.frequency_response(fp), primap::continuous_response(d, fp)), 1e-11);
  // Identity at any frequency with the prewarped constant.
  for (double f : {1.0, 10.0, 100.0, 500.0}) {
    EXPECT_LT(
        rel_err(c.frequency_response(f), primap::continuous_response(d, warped_hz(f, kFs, fp))),
        1e-10)
        << "f = " << f;
  }
  // Close to the continuous response at the same frequency well below Nyquist ...
  for (double f : {1.0, 5.0, 15.0, 45.0}) {
    EXPECT_LT(rel_err(c.frequency_response(f), primap::continuous_response(d, f)), 5e-3)
        << "f = " << f;
  }
  // ... and better than without prewarping at the prewarp frequency.
  const auto c0 = Compensator<4>::from_continuous(d, Discretization{kFs, 0.0});
  EXPECT_GT(rel_err(c0.frequency_response(fp), primap::continuous_response(d, fp)), 1e-4);
}

TEST(CompensatorFrequency, SinusoidSimulationMatchesFrequencyResponse) {
  auto c = Compensator<4>::from_continuous(lead_rolloff(), Discretization{kFs, 30.0});
  for (double f : {1.0, 30.0, 150.0, 600.0}) {
    c.reset();
    const double w = 2.0 * kPi * f;
    const cplx h = c.frequency_response(f);
    double worst = 0.0;
    const int n_total = 3000;  // 1.5 s: the slowest pole (~90 Hz) has long decayed
    for (int n = 0; n < n_total; ++n) {
      const double y = c.step(std::sin(w * n * kT));
      if (n >= n_total - 400) {
        const double ref = std::abs(h) * std::sin(w * n * kT + std::arg(h));
        worst = std::max(worst, std::abs(y - ref));
      }
    }
    EXPECT_LT(worst, 1e-9 * std::max(1.0, std::abs(h))) << "f = " << f;
  }
}

// ---------------------------------------------------------------------------------------------
// Integrators and direct coefficients against difference equations
// ---------------------------------------------------------------------------------------------

TEST(CompensatorIntegrator, TrapezoidalRuleAndRamp) {
  const double k = 4.0;
  auto c = Compensator<1>::from_continuous({{primap::integrator_section()}, k},
                                           Discretization{kFs, 0.0});
  EXPECT_EQ(c.low_frequency_sign(), 1);
  // Unit step: y[n] = k T (n + 1/2), the exact trapezoidal integral of the sampled step.
  for (int n = 0; n < 100; ++n) EXPECT_NEAR(c.step(1.0), k * kT * (n + 0.5), 1e-13);
  // Input back to zero: the trapezoid adds the last half step k T/2 once, then holds.
  const double held = c.last_output() + 0.5 * k * kT;
  for (int n = 0; n < 10; ++n) EXPECT_NEAR(c.step(0.0), held, 1e-15);
  // Arbitrary input: y[n] = y[n-1] + k T/2 (x[n] + x[n-1]).
  c.reset();
  double y_ref = 0.0, x_prev = 0.0;
  for (int n = 0; n < 500; ++n) {
    const double x = std::sin(0.013 * n) + 0.3 * std::cos(0.31 * n);
    y_ref += 0.5 * k * kT * (x + x_prev);
    x_prev = x;
    EXPECT_NEAR(c.step(x), y_ref, 1e-12);
  }
  // Frequency response: k / (j c tan(w T/2)), c = 2 fs.
  for (double f : {0.1, 10.0, 700.0}) {
    const cplx ref = k / cplx(0.0, 2.0 * kFs * std::tan(kPi * f / kFs));
    EXPECT_LT(rel_err(c.frequency_response(f), ref), 1e-12);
  }
  EXPECT_TRUE(std::isinf(std::abs(c.frequency_response(0.0))));
}

TEST(CompensatorIntegrator, DoubleIntegratorEqualsTwoTrapezoidalIntegrators) {
  auto c = Compensator<1>::from_continuous({{primap::double_integrator_section()}, 1.0},
                                           Discretization{kFs, 0.0});
  double y1 = 0.0, y2 = 0.0, x_prev = 0.0, y1_prev = 0.0;
  for (int n = 0; n < 2000; ++n) {
    const double x = 1.0 + 0.5 * std::sin(0.02 * n);
    y1 += 0.5 * kT * (x + x_prev);
    y2 += 0.5 * kT * (y1 + y1_prev);
    x_prev = x;
    y1_prev = y1;
    EXPECT_NEAR(c.step(x), y2, 1e-12 * std::max(1.0, y2));
  }
  // Unit-step check against t^2/2: with the half-sample shift the match is to O(T^2).
  c.reset();
  for (int n = 0; n < 2000; ++n) {
    const double y = c.step(1.0);
    const double t = (n + 0.5) * kT;
    EXPECT_NEAR(y, 0.5 * t * t, 1e-7);
  }
}

TEST(CompensatorDiscrete, DirectCoefficientsMatchDirectFormOneRecursion) {
  // Two sections with a0 != 1 (normalised internally) and an overall gain.
  const DiscreteSection s1{0.2, 0.1, -0.05, 2.0, -0.6, 0.2};  // a0 = 2
  const DiscreteSection s2{1.0, -0.3, 0.0, 1.0, -0.5, 0.0};
  const double g = -1.5;
  auto c = Compensator<2>::from_discrete({s1, s2}, g, kFs);
  // Direct form I, each section y = (b0 x + b1 x1 + b2 x2 - a1 y1 - a2 y2) / a0.
  double xa[3] = {0, 0, 0}, ya[3] = {0, 0, 0}, yb[3] = {0, 0, 0};
  for (int n = 0; n < 300; ++n) {
    xa[2] = xa[1];
    xa[1] = xa[0];
    xa[0] = std::cos(0.1 * n) + (n % 7 == 0 ? 1.0 : 0.0);
    ya[2] = ya[1];
    ya[1] = ya[0];
    ya[0] = (s1.b0 * xa[0] + s1.b1 * xa[1] + s1.b2 * xa[2] - s1.a1 * ya[1] - s1.a2 * ya[2]) / s1.a0;
    yb[2] = yb[1];
    yb[1] = yb[0];
    yb[0] = (s2.b0 * ya[0] + s2.b1 * ya[1] + s2.b2 * ya[2] - s2.a1 * yb[1] - s2.a2 * yb[2]) / s2.a0;
    EXPECT_NEAR(c.step(xa[0]), g * yb[0], 1e-12);
  }
  const DiscreteSection read = c.section(0);
  EXPECT_DOUBLE_EQ(read.b0, 0.1);
  EXPECT_DOUBLE_EQ(read.a1, -0.3);
  EXPECT_DOUBLE_EQ(read.a0, 1.0);
  EXPECT_DOUBLE_EQ(c.gain(), g);
  EXPECT_DOUBLE_EQ(c.sample_rate_hz(), kFs);
}

TEST(CompensatorDesign, ZpkEqualsSectionsOfSameTransferFunction) {
  // Three real poles and a complex zero pair: sections [pair/(p1 p2)], [1/(s - p3)].
  const ZpkDesign zpk{{cplx(-40.0, 80.0), cplx(-40.0, -80.0)},
                      {cplx(-10.0, 0.0), cplx(-200.0, 0.0), cplx(-3000.0, 0.0)},
                      1e4};
  const ContinuousDesign sec = primap::to_continuous_design(zpk);
  ASSERT_EQ(sec.sections.size(), 2u);
  for (double f : {0.0, 1.0, 20.0, 300.0, 5000.0}) {
    EXPECT_LT(rel_err(primap::continuous_response(sec, f), primap::continuous_response(zpk, f)),
              1e-13);
  }
  // Each section is proper.
  EXPECT_EQ(sec.sections[1].n2, 0.0);
  EXPECT_EQ(sec.sections[1].n1, 0.0);
  // DC gain: k prod(-z)/prod(-p) = 1e4 * (40^2 + 80^2) / (10 * 200 * 3000).
  EXPECT_NEAR(primap::continuous_response(zpk, 0.0).real(), 1e4 * 8000.0 / 6e6, 1e-12);
  EXPECT_EQ(Compensator<2>::from_zpk(zpk, {kFs, 0.0}).low_frequency_sign(), 1);
  ZpkDesign negative = zpk;
  negative.gain = -1e4;
  EXPECT_EQ(Compensator<2>::from_zpk(negative, {kFs, 0.0}).low_frequency_sign(), -1);
  // A differentiating design (zero at s = 0): the sign of its leading low-frequency term, k.
  EXPECT_EQ(Compensator<1>::from_zpk({{cplx(0, 0)}, {cplx(-100, 0)}, -3.0}, {kFs, 0.0})
                .low_frequency_sign(),
            -1);
  // A pure gain is a compensator without sections.
  auto g = Compensator<1>::from_zpk({{}, {}, 2.5}, {kFs, 0.0});
  EXPECT_EQ(g.section_count(), 0);
  EXPECT_DOUBLE_EQ(g.step(0.4), 1.0);
  EXPECT_DOUBLE_EQ(g.frequency_response(123.0).real(), 2.5);
}

TEST(CompensatorDesign, HelperSectionsHaveTheirDocumentedResponses) {
  // Lead: phase peaks at the centre with the requested value, magnitude sqrt(r) there.
  const double phi = 50.0, fc = 30.0;
  const ContinuousSection lead = primap::lead_lag_section(fc, phi);
  const double r = (1 + std::sin(phi * kPi / 180)) / (1 - std::sin(phi * kPi / 180));
  const cplx hc = primap::continuous_response(lead, fc);
  EXPECT_NEAR(std::arg(hc) * 180 / kPi, phi, 1e-10);
  EXPECT_NEAR(std::abs(hc), std::sqrt(r), 1e-10);
  EXPECT_LT(std::arg(primap::continuous_response(lead, 0.9 * fc)), std::arg(hc));
  EXPECT_LT(std::arg(primap::continuous_response(lead, 1.1 * fc)), std::arg(hc));
  EXPECT_NEAR(std::abs(primap::continuous_response(lead, 0.0)), 1.0, 1e-15);
  // Lag: negative phase.
  EXPECT_NEAR(
      std::arg(primap::continuous_response(primap::lead_lag_section(5.0, -20.0), 5.0)) * 180 / kPi,
      -20.0, 1e-10);
  // Low-pass sections.
  const cplx h1 = primap::continuous_response(primap::first_order_low_pass_section(50.0), 50.0);
  EXPECT_NEAR(std::abs(h1), 1 / std::sqrt(2.0), 1e-14);
  EXPECT_NEAR(std::arg(h1), -kPi / 4, 1e-14);
  const cplx h2 =
      primap::continuous_response(primap::second_order_low_pass_section(80.0, 0.25), 80.0);
  EXPECT_NEAR(std::abs(h2), 1 / (2 * 0.25), 1e-12);
  EXPECT_NEAR(std::arg(h2), -kPi / 2, 1e-12);
  // Integrators.
  const double w = 2 * kPi * 7.0;
  EXPECT_LT(
      rel_err(primap::continuous_response(primap::integrator_section(), 7.0), 1.0 / cplx(0, w)),
      1e-15);
  EXPECT_LT(rel_err(primap::continuous_response(primap::double_integrator_section(), 7.0),
                    cplx(-1.0 / (w * w), 0.0)),
            1e-15);
  EXPECT_LT(rel_err(primap::continuous_response(primap::integrator_with_zero_section(3.0), 7.0),
                    (cplx(0, w) + 2 * kPi * 3.0) / cplx(0, w)),
            1e-15);
  // with_magnitude_at sets |C| and keeps the phase.
  const ContinuousDesign d = double_integrator_lead_rolloff();
  const ContinuousDesign scaled = primap::with_magnitude_at(d, 30.0, 2.0e4);
  EXPECT_NEAR(std::abs(primap::continuous_response(scaled, 30.0)), 2.0e4, 1e-8);
  EXPECT_NEAR(std::arg(primap::continuous_response(scaled, 30.0)),
              std::arg(primap::continuous_response(d, 30.0)), 1e-12);
  // Rig-style design: the discrete compensator prewarped at the crossover has that exact gain.
  const auto c = Compensator<4>::from_continuous(scaled, {kFs, 30.0});
  EXPECT_NEAR(std::abs(c.frequency_response(30.0)), 2.0e4, 1e-6);
}

// ---------------------------------------------------------------------------------------------
// Limits and anti-windup
// ---------------------------------------------------------------------------------------------

/// PI compensator k (s + wi)/s with wi = 2 pi 5 rad/s.
ContinuousDesign pi_design(double k) {
  return {{primap::integrator_with_zero_section(5.0)}, k};
}

TEST(CompensatorAntiWindup, PiCoefficientsAreTheTrapezoidalPi) {
  // Tustin of k (s + wi)/s: y[n] = y[n-1] + k (1 + wi T/2) x[n] - k (1 - wi T/2) x[n-1].
  const double k = 2.0, wi = 2 * kPi * 5.0;
  auto c = Compensator<1>::from_continuous(pi_design(k), {kFs, 0.0});
  double y = 0.0, xp = 0.0;
  for (int n = 0; n < 200; ++n) {
    const double x = std::sin(0.05 * n);
    y += k * (1 + wi * kT / 2) * x - k * (1 - wi * kT / 2) * xp;
    xp = x;
    EXPECT_NEAR(c.step(x), y, 1e-12);
  }
  // A first-order continuous section stays first order (no cancelled pole/zero at z = -1).
  EXPECT_EQ(c.section(0).b2, 0.0);
  EXPECT_EQ(c.section(0).a2, 0.0);
  EXPECT_DOUBLE_EQ(c.section(0).a1, -1.0);
}

TEST(CompensatorAntiWindup, LeavesSaturationPromptlyWhereNaiveClampingStaysSaturated) {
  const double k = 2.0, hi = 1.0;
  for (int n_sat : {200, 2000}) {
    // With anti-windup: the compensator's own limits.
    auto aw = Compensator<1>::from_continuous(pi_design(k), {kFs, 0.0}, OutputLimits{-hi, hi});
    // Naive: unlimited compensator, output clamped outside (the integrator keeps integrating).
    auto naive = Compensator<1>::from_continuous(pi_design(k), {kFs, 0.0});
    auto clamp = [hi](double u) { return std::min(hi, std::max(-hi, u)); };
    // Drive with +0.4: the proportional part (0.8) is inside, the integral pushes it out.
    int first_saturated = -1;
    for (int n = 0; n < n_sat + 100; ++n) {
      const double u_aw = aw.step(0.4);
      const double u_naive = clamp(naive.step(0.4));
      if (first_saturated < 0 && aw.saturated()) first_saturated = n;
      if (first_saturated >= 0) {
        EXPECT_TRUE(aw.saturated());
        EXPECT_EQ(aw.last_status(), Status::saturated);
        EXPECT_DOUBLE_EQ(u_aw, hi);
      }
      EXPECT_DOUBLE_EQ(u_aw, u_naive);  // identical until the error reverses
    }
    // Integral reaches 0.2 at 0.4 k wi T = 0.01257 per sample: about 16 samples.
    EXPECT_NEAR(first_saturated, 0.2 / (0.4 * k * 2 * kPi * 5.0 * kT), 1.5);
    // Reverse the error to -0.1.
    int aw_samples = samples_to_leave_upper(aw, -0.1, hi, 100000);
    int naive_samples = 0;
    while (naive_samples < 100000 && clamp(naive.step(-0.1)) >= hi) ++naive_samples;
    EXPECT_LE(aw_samples, 1) << "n_sat = " << n_sat;
    EXPECT_FALSE(aw.saturated());
    // Naive: the integral grew by 0.4 k wi T per sample and unwinds at 0.1 k wi T: it stays
    // saturated about 4 n_sat samples.
    EXPECT_GT(naive_samples, 3 * n_sat) << "n_sat = " << n_sat;
    EXPECT_LT(naive_samples, 5 * n_sat + 100) << "n_sat = " << n_sat;
  }
}

TEST(CompensatorAntiWindup, LowerLimitAndNegativeGainAreSymmetric) {
  // Negative gain: a positive error drives the output down, so saturation at the lower limit
  // with a positive error freezes the state.
  auto aw = Compensator<1>::from_continuous(pi_design(-2.0), {kFs, 0.0}, OutputLimits{-1.0, 1.0});
  EXPECT_EQ(aw.low_frequency_sign(), -1);
  for (int n = 0; n < 1000; ++n) aw.step(0.4);
  EXPECT_TRUE(aw.saturated());
  EXPECT_DOUBLE_EQ(aw.last_output(), -1.0);
  // Error reverses: out of the lower limit on the first sample (the integral stayed ~ -0.2).
  const double u = aw.step(-0.1);
  EXPECT_GT(u, -1.0);
  EXPECT_FALSE(aw.saturated());
  // The state froze at the last unsaturated sample, so u = u_onset + b0 (x_new - x_old) with
  // b0 = -2 (1 + wi T/2), x_new - x_old = -0.5 and u_onset in [-1 - 0.4 * 2 wi T, -1].
  const double wi = 2 * kPi * 5.0;
  EXPECT_GE(u, wi * kT / 2 - 0.8 * wi * kT - 1e-12);
  EXPECT_LE(u, wi * kT / 2 + 1e-12);
}

TEST(CompensatorAntiWindup, ClosedLoopOvershootMuchSmallerThanNaive) {
  // Plant dy/dt = -y/tau + b u (Euler at fs), actuator limited to +-1, PI compensator 5 (s+w)/s
  // with the zero at 2 Hz, set-point step r = 1 (steady state needs u = r/(b tau) = 0.5, the
  // initial demand is 5). The actuator saturates for a long time; with naive clamping the
  // integrator winds up and the output overshoots by more than half the step.
  const double tau = 1.0, b = 2.0, r = 1.0;
  const ContinuousDesign pi2{{primap::integrator_with_zero_section(2.0)}, 5.0};
  auto run = [&](bool anti_windup) {
    auto c = anti_windup ? Compensator<1>::from_continuous(pi2, {kFs, 0.0}, OutputLimits{-1, 1})
                         : Compensator<1>::from_continuous(pi2, {kFs, 0.0});
    double y = 0.0, peak = 0.0;
    int saturated_samples = 0;
    for (int n = 0; n < 20000; ++n) {
      const double u = std::min(1.0, std::max(-1.0, c.step(r - y)));
      saturated_samples += std::abs(u) >= 1.0 ? 1 : 0;
      y += kT * (-y / tau + b * u);
      peak = std::max(peak, y);
    }
    return std::make_tuple(peak - r, std::abs(y - r), saturated_samples);
  };
  const auto [aw_overshoot, aw_final, aw_sat] = run(true);
  const auto [naive_overshoot, naive_final, naive_sat] = run(false);
  EXPECT_LT(aw_final, 1e-6);  // both settle on the set point (integral action)
  EXPECT_LT(naive_final, 1e-6);
  EXPECT_GT(aw_sat, 500);        // the scenario really saturates (over 0.25 s) ...
  EXPECT_GT(naive_sat, aw_sat);  // ... and naive clamping stays saturated longer
  EXPECT_GT(naive_overshoot, 0.5 * r);
  EXPECT_LT(aw_overshoot, 0.1 * naive_overshoot);
}

TEST(CompensatorLimits, SetOutputLimitsValidates) {
  auto c = Compensator<1>::from_continuous(pi_design(1.0), {kFs, 0.0});
  EXPECT_EQ(c.set_output_limits(-2.0, 3.0), Status::ok);
  EXPECT_EQ(c.set_output_limits(1.0, 1.0), Status::out_of_range);
  EXPECT_EQ(c.set_output_limits(2.0, 1.0), Status::out_of_range);
  EXPECT_EQ(c.set_output_limits(kNaN, 1.0), Status::non_finite_input);
  EXPECT_EQ(c.set_output_limits(0.0, kNaN), Status::non_finite_input);
  EXPECT_DOUBLE_EQ(c.lower_limit(), -2.0);  // unchanged by the rejected calls
  EXPECT_DOUBLE_EQ(c.upper_limit(), 3.0);
  EXPECT_EQ(c.set_output_limits(-kInf, 0.5), Status::ok);
  EXPECT_DOUBLE_EQ(c.step(10.0), 0.5);
  EXPECT_TRUE(c.saturated());
  EXPECT_LT(c.step(-100.0), -50.0);  // no lower limit
  EXPECT_FALSE(c.saturated());
}

// ---------------------------------------------------------------------------------------------
// Bumpless re-initialisation, reset, non-finite input
// ---------------------------------------------------------------------------------------------

TEST(CompensatorInitialize, PiContinuesFromGivenOutput) {
  const double k = 2.0, wi = 2 * kPi * 5.0;
  auto c = Compensator<1>::from_continuous(pi_design(k), {kFs, 0.0}, OutputLimits{-1, 1});
  for (int n = 0; n < 50; ++n) c.step(0.3);  // some history
  ASSERT_EQ(c.initialize(0.7, 0.05), Status::ok);
  EXPECT_DOUBLE_EQ(c.last_output(), 0.7);
  // Next output is exactly the given one, then the PI recursion from y[0] = 0.7, x[0] = 0.05.
  double y = c.step(0.05);
  EXPECT_NEAR(y, 0.7, 1e-15);
  double xp = 0.05;
  for (int n = 1; n < 100; ++n) {
    const double x = 0.05 - 0.001 * n;
    y += k * (1 + wi * kT / 2) * x - k * (1 - wi * kT / 2) * xp;
    xp = x;
    EXPECT_NEAR(c.step(x), y, 1e-12);
  }
}

TEST(CompensatorInitialize, CascadeWithIntegratorHoldsGivenOutputAtZeroError) {
  const ContinuousDesign d = primap::with_magnitude_at(double_integrator_lead_rolloff(), 30.0, 1e4);
  auto c = Compensator<4>::from_continuous(d, {kFs, 30.0}, OutputLimits{-5.0, 5.0});
  for (int n = 0; n < 200; ++n) c.step(1e-4 * std::sin(0.05 * n));
  ASSERT_EQ(c.initialize(1.25, 0.0), Status::ok);
  // Equilibrium of every section: with zero error the output stays at the given value.
  for (int n = 0; n < 2000; ++n) ASSERT_NEAR(c.step(0.0), 1.25, 1e-12) << "n = " << n;
  // With a non-zero error the first output is still exactly the given one.
  ASSERT_EQ(c.initialize(-0.5, 2e-5), Status::ok);
  const double y0 = c.step(2e-5);
  EXPECT_NEAR(y0, -0.5, 1e-12);
  // ... and then moves like a double integrator starting at rest: by far less than one sample
  // of the full error times the high-frequency gain.
  EXPECT_LT(std::abs(c.step(2e-5) - y0), 1e-3);
}

TEST(CompensatorInitialize, OffsetIsCarriedByTheIntegratorWhereverItIs) {
  // Integrator last, after a lead and a roll-off; and integrator first, followed by a section
  // of DC gain 2. In both, zero error must hold the given output (only an integrator can).
  const double w = 2 * kPi * 40.0;
  const ContinuousDesign last{
      {primap::lead_lag_section(30.0, 40.0), primap::second_order_low_pass_section(200.0, 0.7),
       primap::integrator_section()},
      50.0};
  const ContinuousDesign first{{primap::integrator_section(), {0.0, 0.0, 2.0 * w, 0.0, 1.0, w}},
                               -20.0};
  for (const ContinuousDesign& d : {last, first}) {
    auto c = Compensator<4>::from_continuous(d, {kFs, 0.0});
    for (int n = 0; n < 100; ++n) c.step(0.01 * std::sin(0.1 * n));
    ASSERT_EQ(c.initialize(-0.8, 0.0), Status::ok);
    for (int n = 0; n < 2000; ++n) ASSERT_NEAR(c.step(0.0), -0.8, 1e-12) << "n = " << n;
    // Linearity: from that state, the response to an error sequence is -0.8 plus the response
    // of a fresh compensator (zero state) to the same sequence.
    auto fresh = Compensator<4>::from_continuous(d, {kFs, 0.0});
    for (int n = 0; n < 500; ++n) {
      const double x = 1e-3 * std::cos(0.07 * n);
      ASSERT_NEAR(c.step(x), -0.8 + fresh.step(x), 1e-11) << "n = " << n;
    }
  }
}

TEST(CompensatorInitialize, NonIntegratingCascadeRelaxesToDcGain) {
  auto c = Compensator<4>::from_continuous(lead_rolloff(), {kFs, 0.0});
  ASSERT_EQ(c.initialize(2.0, 0.1), Status::ok);
  EXPECT_NEAR(c.step(0.1), 2.0, 1e-12);
  double y = 0.0;
  for (int n = 0; n < 4000; ++n) y = c.step(0.1);
  EXPECT_NEAR(y, 3.0 * 0.1, 1e-10);  // DC gain: gain 3 times unity-DC sections
}

TEST(CompensatorInitialize, RejectsBadArgumentsAndChangesNothing) {
  auto c = Compensator<1>::from_continuous(pi_design(1.0), {kFs, 0.0}, OutputLimits{-1, 1});
  auto twin = c;
  for (int n = 0; n < 20; ++n) {
    c.step(0.1);
    twin.step(0.1);
  }
  EXPECT_EQ(c.initialize(1.5, 0.0), Status::out_of_range);
  EXPECT_EQ(c.initialize(kNaN, 0.0), Status::non_finite_input);
  EXPECT_EQ(c.initialize(0.0, kInf), Status::non_finite_input);
  for (int n = 0; n < 20; ++n) EXPECT_DOUBLE_EQ(c.step(0.2), twin.step(0.2));
  // A pure gain has no state to align.
  auto g = Compensator<1>::from_zpk({{}, {}, 2.0}, {kFs, 0.0});
  EXPECT_EQ(g.initialize(1.0, 0.0), Status::out_of_range);
}

TEST(CompensatorReset, BehavesLikeFreshlyBuilt) {
  const ContinuousDesign d = primap::with_magnitude_at(double_integrator_lead_rolloff(), 30.0, 1e4);
  auto used = Compensator<4>::from_continuous(d, {kFs, 30.0}, OutputLimits{-2, 2});
  for (int n = 0; n < 300; ++n) used.step(1e-3 * std::cos(0.01 * n));
  used.reset();
  EXPECT_EQ(used.last_output(), 0.0);
  EXPECT_FALSE(used.saturated());
  EXPECT_EQ(used.last_status(), Status::ok);
  auto fresh = Compensator<4>::from_continuous(d, {kFs, 30.0}, OutputLimits{-2, 2});
  for (int n = 0; n < 300; ++n) {
    const double x = 1e-5 * std::sin(0.03 * n);
    EXPECT_EQ(used.step(x), fresh.step(x));
  }
}

TEST(CompensatorNonFinite, HoldsStateAndLastOutputAndReports) {
  auto c = Compensator<4>::from_continuous(lead_rolloff(), {kFs, 0.0});
  auto twin = c;
  for (int n = 0; n < 10; ++n) {
    c.step(0.01 * n);
    twin.step(0.01 * n);
  }
  const double last = c.last_output();
  EXPECT_DOUBLE_EQ(c.step(kNaN), last);
  EXPECT_EQ(c.last_status(), Status::non_finite_input);
  double out = 123.0;
  EXPECT_EQ(c.step(kInf, out), Status::non_finite_input);
  EXPECT_DOUBLE_EQ(out, last);
  EXPECT_EQ(c.step(-kInf, out), Status::non_finite_input);
  // The state was not touched: the sequence continues exactly as without the bad samples.
  for (int n = 0; n < 50; ++n) {
    EXPECT_EQ(c.step(std::sin(0.1 * n), out), Status::ok);
    EXPECT_EQ(out, twin.step(std::sin(0.1 * n)));
  }
}

TEST(CompensatorNonFinite, OverflowOfAnUnstableDesignKeepsLastGoodState) {
  // z-domain pole at 10: the output grows by 10x per sample until it overflows.
  auto c = Compensator<1>::from_discrete({{1.0, 0.0, 0.0, 1.0, -10.0, 0.0}}, 1.0, kFs);
  double last = 0.0;
  Status s = Status::ok;
  int n = 0;
  for (; n < 400 && s == Status::ok; ++n) {
    double out = 0.0;
    s = c.step(1.0, out);
    if (s == Status::ok) last = out;
  }
  EXPECT_EQ(s, Status::out_of_range);
  EXPECT_GT(n, 300);  // 10^308 takes ~308 samples
  EXPECT_DOUBLE_EQ(c.last_output(), last);
  EXPECT_TRUE(std::isfinite(last));
}

TEST(CompensatorDefault, UnconfiguredOutputsZero) {
  Compensator<2> c;
  EXPECT_EQ(c.section_count(), 0);
  EXPECT_EQ(c.step(5.0), 0.0);
  EXPECT_EQ(c.frequency_response(10.0), cplx(0.0, 0.0));
  EXPECT_EQ(c.sample_rate_hz(), 0.0);
  EXPECT_EQ(c.low_frequency_sign(), 0);
  EXPECT_EQ(c.initialize(1.0, 0.0), Status::out_of_range);
}

TEST(CompensatorFloat, SinglePrecisionTracksDoublePrecision) {
  const ContinuousDesign d = lead_rolloff();
  auto cd = Compensator<2, double>::from_continuous(d, {kFs, 30.0});
  auto cf = Compensator<2, float>::from_continuous(d, {kFs, 30.0});
  for (int n = 0; n < 2000; ++n) {
    const double x = std::sin(2 * kPi * 20.0 * n * kT);
    EXPECT_NEAR(static_cast<double>(cf.step(static_cast<float>(x))), cd.step(x), 1e-4);
  }
}

// ---------------------------------------------------------------------------------------------
// Bad configuration: every case throws primap::invalid_argument naming the problem
// ---------------------------------------------------------------------------------------------

using primap_test::message_of;

TEST(CompensatorValidation, DiscretizationAndLimits) {
  const ContinuousDesign d = lead_rolloff();
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous(d, {0.0, 0.0});
              }),
              HasSubstr("sample_rate_hz must be finite and > 0, got 0"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous(d, {-5.0, 0.0});
              }),
              HasSubstr("sample_rate_hz must be finite and > 0, got -5"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous(d, {kNaN, 0.0});
              }),
              HasSubstr("sample_rate_hz"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous(d, {kFs, 1000.0});
              }),
              HasSubstr("prewarp_hz must be in [0, Nyquist = 1000 Hz)"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous(d, {kFs, 1500.0});
              }),
              HasSubstr("got 1500"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous(d, {kFs, -1.0});
              }),
              HasSubstr("prewarp_hz"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous(d, {kFs, kInf});
              }),
              HasSubstr("prewarp_hz"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous(d, {kFs, 0.0}, {1.0, 1.0});
              }),
              HasSubstr("lower < upper"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous(d, {kFs, 0.0}, {2.0, -1.0});
              }),
              HasSubstr("got lower = 2, upper = -1"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous(d, {kFs, 0.0}, {kNaN, 1.0});
              }),
              HasSubstr("output limits"));
  EXPECT_THAT(message_of([&] { Compensator<4>::from_discrete({DiscreteSection{}}, 1.0, 0.0); }),
              HasSubstr("sample_rate_hz"));
}

TEST(CompensatorValidation, ZpkDesigns) {
  const Discretization disc{kFs, 0.0};
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_zpk({{cplx(-1, 0), cplx(-2, 0)}, {cplx(-3, 0)}, 1.0}, disc);
              }),
              HasSubstr("improper zpk design: 2 zeros but only 1 poles"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_zpk({{}, {cplx(-3, 0), cplx(kNaN, 0)}, 1.0}, disc);
              }),
              HasSubstr("poles[1] is not finite"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_zpk({{cplx(kInf, 1)}, {cplx(-3, 0)}, 1.0}, disc);
              }),
              HasSubstr("zeros[0] is not finite"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_zpk({{}, {cplx(-3, 4), cplx(-3, -4.1)}, 1.0}, disc);
              }),
              HasSubstr("poles[0] = (-3 + 4j) has no complex-conjugate partner"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_zpk({{}, {cplx(-3, 4)}, 1.0}, disc);
              }),
              HasSubstr("conjugate"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_zpk({{}, {cplx(-3, 0)}, 0.0}, disc);
              }),
              HasSubstr("zpk gain must be finite and non-zero, got 0"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_zpk({{}, {cplx(-3, 0)}, kNaN}, disc);
              }),
              HasSubstr("zpk gain"));
  std::vector<cplx> nine(9, cplx(-5.0, 0.0));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_zpk({{}, nine, 1.0}, disc);
              }),
              HasSubstr("design needs 5 second-order sections but MaxSections is 4"));
  // A real pole at s = +2 fs maps to z = infinity.
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_zpk({{}, {cplx(2 * kFs, 0)}, 1.0}, disc);
              }),
              HasSubstr("z = infinity"));
  // Poles and zeros at s = 0 are allowed (integrators, differentiator).
  EXPECT_NO_THROW(Compensator<4>::from_zpk({{cplx(0, 0)}, {cplx(0, 0), cplx(0, 0)}, 1.0}, disc));
}

TEST(CompensatorValidation, ContinuousAndDiscreteSections) {
  const Discretization disc{kFs, 0.0};
  EXPECT_THAT(
      message_of([&] {
        Compensator<4>::from_continuous({{ContinuousSection{}, {1, 0, 0, 0, 1, 1}}, 1.0}, disc);
      }),
      HasSubstr("section 1: improper continuous section: numerator degree 2 exceeds "
                "denominator degree 1"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous({{{0, 0, 1, 0, kInf, 1}}, 1.0}, disc);
              }),
              HasSubstr("section 0: continuous section coefficient d1 is not finite"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous({{{0, 0, 1, 0, 0, 0}}, 1.0}, disc);
              }),
              HasSubstr("denominator is zero"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous({{{0, 0, 0, 0, 1, 1}}, 1.0}, disc);
              }),
              HasSubstr("numerator is zero"));
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous({{ContinuousSection{}}, 0.0}, disc);
              }),
              HasSubstr("gain must be finite and non-zero, got 0"));
  std::vector<ContinuousSection> five(5);
  EXPECT_THAT(message_of([&] {
                Compensator<4>::from_continuous({five, 1.0}, disc);
              }),
              HasSubstr("MaxSections is 4"));
  EXPECT_THAT(message_of([&] {
                Compensator<2>::from_discrete({{1, 0, 0, 0, 1, 0}}, 1.0, kFs);
              }),
              HasSubstr("discrete section 0: a0 must be non-zero"));
  EXPECT_THAT(message_of([&] {
                Compensator<2>::from_discrete({DiscreteSection{}, {1, kNaN, 0, 1, 0, 0}}, 1.0, kFs);
              }),
              HasSubstr("discrete section 1: coefficient b1 is not finite"));
  EXPECT_THAT(message_of([&] {
                Compensator<2>::from_discrete({{0, 0, 0, 1, 0.5, 0}}, 1.0, kFs);
              }),
              HasSubstr("numerator is zero"));
  EXPECT_THAT(message_of([&] { Compensator<2>::from_discrete({DiscreteSection{}}, kInf, kFs); }),
              HasSubstr("gain must be finite and non-zero, got inf"));
  std::vector<DiscreteSection> three(3);
  EXPECT_THAT(message_of([&] { Compensator<2>::from_discrete(three, 1.0, kFs); }),
              HasSubstr("design needs 3 second-order sections but MaxSections is 2"));
}

TEST(CompensatorValidation, DesignHelpers) {
  EXPECT_THAT(message_of([] { primap::lead_lag_section(30.0, 90.0); }),
              HasSubstr("phase_deg must be finite and in (-90, 90) degrees, got 90"));
  EXPECT_THAT(message_of([] { primap::lead_lag_section(30.0, kNaN); }), HasSubstr("phase_deg"));
  EXPECT_THAT(message_of([] { primap::lead_lag_section(0.0, 30.0); }),
              HasSubstr("centre_hz must be finite and > 0, got 0"));
  EXPECT_THAT(message_of([] { primap::first_order_low_pass_section(-1.0); }),
              HasSubstr("corner_hz must be finite and > 0, got -1"));
  EXPECT_THAT(message_of([] { primap::second_order_low_pass_section(100.0, 0.0); }),
              HasSubstr("damping must be finite and > 0, got 0"));
  EXPECT_THAT(message_of([] { primap::second_order_low_pass_section(kInf, 0.5); }),
              HasSubstr("natural_hz"));
  EXPECT_THAT(message_of([] { primap::integrator_with_zero_section(0.0); }),
              HasSubstr("zero_hz must be finite and > 0"));
  const ContinuousDesign d = lead_rolloff();
  EXPECT_THAT(message_of([&] { primap::with_magnitude_at(d, 0.0, 1.0); }),
              HasSubstr("f_hz must be finite and > 0"));
  EXPECT_THAT(message_of([&] { primap::with_magnitude_at(d, 10.0, -1.0); }),
              HasSubstr("magnitude must be finite and > 0"));
  // |C| infinite at a pole on the imaginary axis (here the undamped 10 Hz pair).
  const ZpkDesign undamped{{}, {cplx(0, 2 * kPi * 10), cplx(0, -2 * kPi * 10)}, 1.0};
  EXPECT_THAT(message_of([&] { primap::with_magnitude_at(undamped, 10.0, 1.0); }),
              HasSubstr("cannot scale it"));
}

}  // namespace
