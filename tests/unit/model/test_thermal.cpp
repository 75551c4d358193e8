// Tests of the coil heating model and the amplifier's thermal protection (model/thermal.hpp)
// against closed-form solutions: the first-order step response, the two-node steady state
// dT = P R_th, the two-node step response from an independent modal solution, the steady state
// with the copper temperature coefficient, step-size invariance, the energy balance, the
// derating curve, parameter validation, and no allocation per step.

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <string>

#include "alloc_guard.hpp"
#include "primap/model/thermal.hpp"

namespace {

using primap::CoilThermalModel;
using primap::CoilThermalParameters;
using primap::Status;
using primap::ThermalProtection;

CoilThermalParameters linear_params() {
  CoilThermalParameters p;
  p.resistance_tempco_per_k = 0.0;  // constant resistance: the network is linear in the power
  return p;
}

TEST(CoilThermal, StartsAtAmbientAndDefaultsAreTheDocumentedOnes) {
  const CoilThermalParameters p;
  EXPECT_DOUBLE_EQ(p.coil_resistance_ohm, 2.0);  // uw-fjh-model.md: about 2 ohm
  EXPECT_DOUBLE_EQ(p.winding_time_constant_s(), 30.0);
  EXPECT_DOUBLE_EQ(p.housing_time_constant_s(), 150.0);
  EXPECT_DOUBLE_EQ(p.total_resistance_k_per_w(), 8.0);
  CoilThermalModel m(p);
  EXPECT_DOUBLE_EQ(m.winding_c(), 25.0);
  EXPECT_DOUBLE_EQ(m.housing_c(), 25.0);
  EXPECT_DOUBLE_EQ(m.resistance_ohm(), 2.0);
}

TEST(CoilThermal, FirstOrderStepResponseIsTheClosedForm) {
  CoilThermalParameters p = linear_params();
  p.housing_capacity_j_per_k = 0.0;  // massless housing: first order
  CoilThermalModel m(p);
  const double I = 1.5;
  const double P = I * I * p.coil_resistance_ohm;
  const double Rt = p.total_resistance_k_per_w();
  const double tau = p.winding_capacity_j_per_k * Rt;
  EXPECT_DOUBLE_EQ(m.time_constants_s()[0], tau);
  const double dt = 0.0005;
  for (int k = 1; k <= 240000; ++k) {  // 120 s at 2 kHz
    ASSERT_EQ(m.advance(I, dt), Status::ok);
    if (k % 20000 == 0) {
      const double t = k * dt;
      const double expected = p.ambient_c + P * Rt * (1.0 - std::exp(-t / tau));
      EXPECT_NEAR(m.winding_c(), expected, 1e-9) << "t = " << t;
      // The massless housing sits on the divider between winding and ambient.
      EXPECT_NEAR(m.housing_c() - p.ambient_c,
                  (expected - p.ambient_c) * p.housing_to_ambient_k_per_w / Rt, 1e-9);
    }
  }
}

TEST(CoilThermal, TwoNodeSteadyStateIsPowerTimesThermalResistance) {
  const CoilThermalParameters p = linear_params();
  CoilThermalModel m(p);
  const double I = 1.0;
  const double P = I * I * p.coil_resistance_ohm;  // 2 W
  // 20 slow time constants in 1 s steps (the discretisation is exact for any step).
  const double slow = m.time_constants_s()[1];
  for (int k = 0; k < static_cast<int>(20 * slow); ++k) ASSERT_EQ(m.advance(I, 1.0), Status::ok);
  EXPECT_NEAR(m.winding_c() - p.ambient_c,
              P * (p.winding_to_housing_k_per_w + p.housing_to_ambient_k_per_w), 1e-6);
  EXPECT_NEAR(m.housing_c() - p.ambient_c, P * p.housing_to_ambient_k_per_w, 1e-6);
  EXPECT_NEAR(m.steady_winding_c(I), p.ambient_c + 16.0, 1e-12);
  EXPECT_NEAR(m.steady_housing_c(I), p.ambient_c + 12.0, 1e-12);
}

TEST(CoilThermal, TwoNodeStepResponseMatchesAnIndependentModalSolution) {
  const CoilThermalParameters p = linear_params();
  CoilThermalModel m(p);
  const double I = 2.0;
  const double P = I * I * p.coil_resistance_ohm;
  const double Cw = p.winding_capacity_j_per_k, Ch = p.housing_capacity_j_per_k;
  const double Rwh = p.winding_to_housing_k_per_w, Rha = p.housing_to_ambient_k_per_w;
  Eigen::Matrix2d A;
  A << -1.0 / (Rwh * Cw), 1.0 / (Rwh * Cw), 1.0 / (Rwh * Ch), -(1.0 / Rwh + 1.0 / Rha) / Ch;
  const Eigen::Vector2d xss(p.ambient_c + P * (Rwh + Rha), p.ambient_c + P * Rha);
  const Eigen::Vector2d x0(p.ambient_c, p.ambient_c);
  Eigen::EigenSolver<Eigen::Matrix2d> es(A);
  const Eigen::Matrix2d V = es.eigenvectors().real();
  const Eigen::Vector2d lambda = es.eigenvalues().real();
  ASSERT_NEAR(es.eigenvalues().imag().norm(), 0.0, 0.0);
  const auto ts = m.time_constants_s();
  EXPECT_NEAR(std::min(-1.0 / lambda(0), -1.0 / lambda(1)), ts[0], 1e-9);
  EXPECT_NEAR(std::max(-1.0 / lambda(0), -1.0 / lambda(1)), ts[1], 1e-9);
  const double dt = 0.0005;
  for (int k = 1; k <= 1200000; ++k) {  // 600 s at 2 kHz
    ASSERT_EQ(m.advance(I, dt), Status::ok);
    if (k % 100000 == 0) {
      const double t = k * dt;
      const Eigen::Vector2d e(std::exp(lambda(0) * t), std::exp(lambda(1) * t));
      const Eigen::Vector2d x = xss + V * e.asDiagonal() * V.inverse() * (x0 - xss);
      EXPECT_NEAR(m.winding_c(), x(0), 1e-8) << "t = " << t;
      EXPECT_NEAR(m.housing_c(), x(1), 1e-8) << "t = " << t;
    }
  }
}

TEST(CoilThermal, ExactForAnyStepSize) {
  const CoilThermalParameters p = linear_params();
  CoilThermalModel fine(p), coarse(p);
  for (int k = 0; k < 120000; ++k) fine.advance(1.2, 0.0005);  // 60 s
  coarse.advance(1.2, 60.0);
  EXPECT_NEAR(fine.winding_c(), coarse.winding_c(), 1e-9);
  EXPECT_NEAR(fine.housing_c(), coarse.housing_c(), 1e-9);
  // Changing the step (the cached exponential is recomputed) changes nothing either.
  CoilThermalModel mixed(p);
  for (int k = 0; k < 60; ++k) {
    mixed.advance(1.2, 0.25);
    mixed.advance(1.2, 0.75);
  }
  EXPECT_NEAR(mixed.winding_c(), coarse.winding_c(), 1e-9);
}

TEST(CoilThermal, SteadyStateWithTheCopperTemperatureCoefficient) {
  const CoilThermalParameters p;  // a = 0.00393 / K
  CoilThermalModel m(p);
  const double I = 1.6;
  for (int k = 0; k < 10000; ++k) m.advance(I, 1.0);  // over 30 slow time constants
  const double k = I * I * p.coil_resistance_ohm * p.total_resistance_k_per_w();
  const double a = p.resistance_tempco_per_k;
  const double expected = (p.ambient_c + k * (1.0 - a * p.resistance_reference_c)) / (1.0 - k * a);
  EXPECT_NEAR(m.winding_c(), expected, 1e-6);
  EXPECT_NEAR(m.steady_winding_c(I), expected, 1e-12);
  // Self-consistent: the rise is P(T_w) Rt with the resistance at that temperature.
  EXPECT_NEAR(m.winding_c() - p.ambient_c, m.power_w(I) * p.total_resistance_k_per_w(), 1e-6);
  EXPECT_GT(m.resistance_ohm(), p.coil_resistance_ohm);
  // Runaway (I^2 R0 a Rt >= 1): no steady state.
  EXPECT_TRUE(std::isinf(m.steady_winding_c(8.0)));
}

TEST(CoilThermal, EnergyBalance) {
  const CoilThermalParameters p = linear_params();
  CoilThermalModel m(p);
  const double I = 1.3;
  const double P = I * I * p.coil_resistance_ohm;
  const double dt = 0.001;
  double lost = 0.0;  // heat passed to ambient [J], midpoint rule
  double th_prev = m.housing_c();
  const int n = 200000;  // 200 s
  for (int k = 0; k < n; ++k) {
    m.advance(I, dt);
    lost += 0.5 * ((th_prev - p.ambient_c) + (m.housing_c() - p.ambient_c)) /
            p.housing_to_ambient_k_per_w * dt;
    th_prev = m.housing_c();
  }
  const double stored = p.winding_capacity_j_per_k * (m.winding_c() - p.ambient_c) +
                        p.housing_capacity_j_per_k * (m.housing_c() - p.ambient_c);
  EXPECT_NEAR(stored + lost, P * n * dt, 1e-6 * P * n * dt);
}

TEST(CoilThermal, CoolsMonotonicallyToAmbient) {
  CoilThermalModel m;
  ASSERT_EQ(m.reset(110.0, 70.0), Status::ok);
  double prev = m.winding_c();
  for (int k = 0; k < 8000; ++k) {
    m.advance(0.0, 1.0);
    EXPECT_LE(m.winding_c(), prev + 1e-12);
    prev = m.winding_c();
  }
  EXPECT_NEAR(m.winding_c(), 25.0, 1e-6);
  EXPECT_NEAR(m.housing_c(), 25.0, 1e-6);
  ASSERT_EQ(m.set_ambient_c(40.0), Status::ok);
  for (int k = 0; k < 8000; ++k) m.advance(0.0, 1.0);
  EXPECT_NEAR(m.winding_c(), 40.0, 1e-6);
}

TEST(CoilThermal, TimeScaleIsMinutes) {
  // The documented, demonstrable time scale: under a constant current the winding covers 63 %
  // of its steady rise in one to five minutes (the housing dominates), and the fast winding
  // mode is tens of seconds.
  CoilThermalModel m;
  const auto ts = m.time_constants_s();
  EXPECT_GT(ts[0], 5.0);
  EXPECT_LT(ts[0], 60.0);
  EXPECT_GT(ts[1], 60.0);
  EXPECT_LT(ts[1], 300.0);
  const double I = 1.33;
  const double target =
      m.parameters().ambient_c + 0.632 * (m.steady_winding_c(I) - m.parameters().ambient_c);
  double t63 = -1.0;
  for (int k = 1; k <= 3000 && t63 < 0.0; ++k) {
    m.advance(I, 0.1);
    if (m.winding_c() >= target) t63 = 0.1 * k;
  }
  EXPECT_GT(t63, 60.0);
  EXPECT_LT(t63, 300.0);
}

TEST(CoilThermal, RejectedInputsChangeNothing) {
  CoilThermalModel m;
  m.advance(1.0, 10.0);
  const double tw = m.winding_c(), th = m.housing_c();
  EXPECT_EQ(m.advance(std::numeric_limits<double>::quiet_NaN(), 0.001), Status::non_finite_input);
  EXPECT_EQ(m.advance(1.0, 0.0), Status::out_of_range);
  EXPECT_EQ(m.advance(1.0, -1.0), Status::out_of_range);
  EXPECT_EQ(m.advance(1.0, std::numeric_limits<double>::infinity()), Status::out_of_range);
  EXPECT_EQ(m.reset(std::numeric_limits<double>::quiet_NaN(), 30.0), Status::non_finite_input);
  EXPECT_EQ(m.set_ambient_c(-300.0), Status::out_of_range);
  EXPECT_EQ(m.winding_c(), tw);
  EXPECT_EQ(m.housing_c(), th);
}

TEST(CoilThermal, AdvanceDoesNotAllocate) {
  PRIMAP_SKIP_WITHOUT_ALLOC_GUARD();
  CoilThermalModel m;
  primap_test::AllocationCounter c;
  for (int k = 0; k < 1000; ++k) m.advance(0.001 * k, k % 2 ? 0.0005 : 0.001);
  EXPECT_EQ(c.count(), 0);
}

TEST(CoilThermal, ValidationNamesTheParameter) {
  const auto expect_throw = [](CoilThermalParameters p, const std::string& name) {
    try {
      CoilThermalModel m(p);
      ADD_FAILURE() << "no exception for " << name;
    } catch (const primap::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  };
  CoilThermalParameters p;
  p.coil_resistance_ohm = 0.0;
  expect_throw(p, "coil_resistance_ohm");
  p = {};
  p.resistance_tempco_per_k = -0.001;
  expect_throw(p, "resistance_tempco_per_k");
  p = {};
  p.winding_to_housing_k_per_w = std::numeric_limits<double>::quiet_NaN();
  expect_throw(p, "winding_to_housing_k_per_w");
  p = {};
  p.winding_capacity_j_per_k = 0.0;
  expect_throw(p, "winding_capacity_j_per_k");
  p = {};
  p.housing_to_ambient_k_per_w = -1.0;
  expect_throw(p, "housing_to_ambient_k_per_w");
  p = {};
  p.housing_capacity_j_per_k = -1.0;
  expect_throw(p, "housing_capacity_j_per_k");
  p = {};
  p.ambient_c = -274.0;
  expect_throw(p, "ambient_c");
  p = {};
  p.resistance_reference_c = std::numeric_limits<double>::infinity();
  expect_throw(p, "resistance_reference_c");
}

TEST(ThermalProtection, CurrentLimitFallsLinearlyFromStartToEnd) {
  const ThermalProtection t;  // 100 C -> 120 C (ODrive's defaults)
  EXPECT_DOUBLE_EQ(t.current_limit_fraction(25.0), 1.0);
  EXPECT_DOUBLE_EQ(t.current_limit_fraction(100.0), 1.0);
  EXPECT_DOUBLE_EQ(t.current_limit_fraction(105.0), 0.75);
  EXPECT_DOUBLE_EQ(t.current_limit_fraction(110.0), 0.5);
  EXPECT_DOUBLE_EQ(t.current_limit_fraction(120.0), 0.0);
  EXPECT_DOUBLE_EQ(t.current_limit_fraction(150.0), 0.0);
  EXPECT_DOUBLE_EQ(t.current_limit_fraction(std::numeric_limits<double>::quiet_NaN()),
                   0.0);  // fail safe
  double prev = 1.0;
  for (double T = 0.0; T < 140.0; T += 0.01) {
    const double f = t.current_limit_fraction(T);
    EXPECT_LE(f, prev);
    EXPECT_GE(f, 0.0);
    prev = f;
  }
}

TEST(ThermalProtection, ValidationNamesTheThreshold) {
  const auto expect_throw = [](ThermalProtection t, const std::string& name) {
    try {
      t.validate("test");
      ADD_FAILURE() << "no exception for " << name;
    } catch (const primap::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  };
  ThermalProtection().validate("defaults");
  ThermalProtection t;
  t.warning_c = 101.0;
  expect_throw(t, "warning_c");
  t = {};
  t.derate_end_c = 100.0;
  expect_throw(t, "derate_start_c");
  t = {};
  t.fault_c = 110.0;
  expect_throw(t, "derate_end_c");
  t = {};
  t.fault_clear_c = 125.0;
  expect_throw(t, "fault_clear_c");
  t = {};
  t.fault_c = std::numeric_limits<double>::quiet_NaN();
  expect_throw(t, "fault_c");
}

}  // namespace
