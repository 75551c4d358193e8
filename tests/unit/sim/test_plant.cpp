// Tests of include/primap/sim/plant.hpp, the simulated UW FJH (docs/rig-model.md). References are
// independent of the plant's own code: the modes come from the generalized eigenproblem of mass
// and stiffness built here and from closed forms for the centred cube; the ZOH from a fine-step
// RK4 integration of the continuous ODE written here; the PSD from the converter formula.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <vector>

#include "alloc_guard.hpp"  // exactly one TU of this executable
#include "primap/sim/plant.hpp"

namespace {

using primap::DacCommand;
using primap::HexapodPlant;
using primap::PlantParameters;
using primap::Status;
using Vector6 = HexapodPlant::Vector6;
using Matrix6 = HexapodPlant::Matrix6;
using testing::HasSubstr;

const double kPi = std::acos(-1.0);

/// Noise-free, disturbance-free parameters: the deterministic linear plant.
PlantParameters quiet() {
  PlantParameters p;
  p.psd_noise_rms_rad = 0.0;
  p.disturbance_force_rms_n = 0.0;
  return p;
}

/// Joint-space mass matrix built here from the model page's formula.
Matrix6 reference_mass(const PlantParameters& p) {
  const primap::CubicHexapod hex(p.geometry());
  Matrix6 mx = Matrix6::Zero();
  mx.diagonal() << p.payload_inertia_xx_kgm2, p.payload_inertia_yy_kgm2, p.payload_inertia_zz_kgm2,
      p.payload_mass_kg, p.payload_mass_kg, p.payload_mass_kg;
  return hex.jacobian().transpose() * mx * hex.jacobian() +
         p.strut_moving_mass_kg * Matrix6::Identity();
}

/// Closed-form natural frequencies [Hz] of the centred cube: in task coordinates
/// Jl^T Jl = diag(L^2/2, L^2/2, 2 L^2, 2, 2, 2), so mass Mx + ms Jl^T Jl and stiffness
/// k Jl^T Jl are both diagonal.
struct Modes {
  double translation, tilt, twist;
};
Modes closed_form_modes(const PlantParameters& p) {
  const double L = p.strut_length_m, k = p.actuator.strut_stiffness_n_per_m,
               ms = p.strut_moving_mass_kg;
  const double tilt = std::sqrt(k * L * L / 2 / (p.payload_inertia_xx_kgm2 + ms * L * L / 2));
  const double twist = std::sqrt(k * 2 * L * L / (p.payload_inertia_zz_kgm2 + ms * 2 * L * L));
  const double trans = std::sqrt(2 * k / (p.payload_mass_kg + 2 * ms));
  return {trans / (2 * kPi), tilt / (2 * kPi), twist / (2 * kPi)};
}

DacCommand dac_of(int a, int b, int c, int d, int e, int f) {
  return {static_cast<std::int16_t>(a), static_cast<std::int16_t>(b), static_cast<std::int16_t>(c),
          static_cast<std::int16_t>(d), static_cast<std::int16_t>(e), static_cast<std::int16_t>(f)};
}

TEST(PlantParameters, RejectsBadValuesNamingTheParameter) {
  const auto expect_throw = [](PlantParameters p, const char* name) {
    try {
      HexapodPlant plant(p);
      ADD_FAILURE() << "no exception for " << name;
    } catch (const primap::invalid_argument& e) {
      EXPECT_THAT(e.what(), HasSubstr(name));
    }
  };
  PlantParameters p;
  p.payload_mass_kg = 0.0;
  expect_throw(p, "payload_mass_kg");
  p = PlantParameters{};
  p.actuator.strut_stiffness_n_per_m = std::numeric_limits<double>::quiet_NaN();
  expect_throw(p, "strut_stiffness_n_per_m");
  p = PlantParameters{};
  p.strut_damping_ns_per_m = -1.0;
  expect_throw(p, "strut_damping_ns_per_m");
  p = PlantParameters{};
  p.loop_rate_hz = -2000.0;
  expect_throw(p, "loop_rate_hz");
  p = PlantParameters{};
  p.computation_delay_samples = 9;
  expect_throw(p, "computation_delay_samples");
  p = PlantParameters{};
  p.actuator.dac_full_scale_counts = 40000;
  expect_throw(p, "dac_full_scale_counts");
  p = PlantParameters{};
  p.psd_bits = 1;
  expect_throw(p, "psd_bits");
  p = PlantParameters{};
  p.psd_noise_rms_rad = -1e-6;
  expect_throw(p, "psd_noise_rms_rad");
  p = PlantParameters{};
  p.disturbance_force_rms_n = std::numeric_limits<double>::infinity();
  expect_throw(p, "disturbance_force_rms_n");
  p = PlantParameters{};
  p.actuator.stroke_m = 0.0;
  expect_throw(p, "stroke");
}

TEST(PlantParameters, DefaultsAreTheModelPage) {
  const PlantParameters p;
  EXPECT_EQ(p.loop_rate_hz, 2000.0);
  EXPECT_EQ(p.computation_delay_samples, 1);
  EXPECT_DOUBLE_EQ(p.actuator.full_scale_force_n(), 10.0 * 0.25 * 5.0);  // 12.5 N
  // 0.1526 urad: 2^16 codes over +/- f tan(5 mrad) on the detector, read back through atan.
  EXPECT_NEAR(p.psd_step_rad(), std::atan(2 * std::tan(5e-3) / 65536.0), 1e-20);
  EXPECT_NEAR(p.psd_step_rad(), 10e-3 / 65536.0, 1e-5 * 10e-3 / 65536.0);
  EXPECT_EQ(p.psd_noise_rms_rad, 0.3e-6);
  EXPECT_EQ(p.disturbance_force_rms_n, 0.1);
}

// Model page: translations about 9.9 Hz, tilt about 15.9 Hz, twist about 23 Hz.
TEST(HexapodPlantModes, GeneralizedEigenproblemMatchesModelPageAndClosedForm) {
  const PlantParameters p = quiet();
  const Modes cf = closed_form_modes(p);
  EXPECT_NEAR(cf.translation, 9.9, 0.01 * 9.9);
  EXPECT_NEAR(cf.tilt, 15.9, 0.01 * 15.9);
  EXPECT_NEAR(cf.twist, 23.0, 0.01 * 23.0);

  // K v = w^2 M v with K = k I, M from the formula (independent of the plant).
  const Eigen::GeneralizedSelfAdjointEigenSolver<Matrix6> ges(
      p.actuator.strut_stiffness_n_per_m * Matrix6::Identity(), reference_mass(p));
  ASSERT_EQ(ges.info(), Eigen::Success);
  std::vector<double> f;
  for (int i = 0; i < 6; ++i) f.push_back(std::sqrt(ges.eigenvalues()(i)) / (2 * kPi));
  std::sort(f.begin(), f.end());
  const double expected[6] = {cf.translation, cf.translation, cf.translation,
                              cf.tilt,        cf.tilt,        cf.twist};
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(f[i], expected[i], 1e-9 * expected[i]) << i;

  // The plant's own mass matrix is the same one.
  const HexapodPlant plant(p);
  EXPECT_LT((plant.mass_matrix() - reference_mass(p)).norm(), 1e-12 * reference_mass(p).norm());
}

TEST(HexapodPlantModes, DiscreteStateMatrixEigenvaluesGiveTheModes) {
  const PlantParameters p = quiet();
  const HexapodPlant plant(p);
  const Modes cf = closed_form_modes(p);
  const Eigen::EigenSolver<HexapodPlant::StateMatrix> es(plant.discrete_state_matrix());
  std::vector<double> fn, zeta;
  for (int i = 0; i < 12; ++i) {
    const std::complex<double> s = std::log(es.eigenvalues()(i)) * p.loop_rate_hz;  // z = e^{sT}
    if (s.imag() <= 0) continue;                                                    // one per pair
    fn.push_back(std::abs(s) / (2 * kPi));
    zeta.push_back(-s.real() / std::abs(s));
  }
  ASSERT_EQ(fn.size(), 6u);
  std::vector<std::size_t> order(6);
  for (std::size_t i = 0; i < 6; ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](std::size_t a, std::size_t b) { return fn[a] < fn[b]; });
  const double expected[6] = {cf.translation, cf.translation, cf.translation,
                              cf.tilt,        cf.tilt,        cf.twist};
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_NEAR(fn[order[i]], expected[i], 1e-6 * expected[i]) << i;
    // Model page: lightly damped, 3 to 7 percent.
    EXPECT_GT(zeta[order[i]], 0.029);
    EXPECT_LT(zeta[order[i]], 0.075);
  }
  // Tilt damping ratio in closed form: c / (2 sqrt(k_t I_t)), c = b L^2/2, k_t = k L^2/2.
  const double L = p.strut_length_m;
  const double it = p.payload_inertia_xx_kgm2 + p.strut_moving_mass_kg * L * L / 2;
  const double zt = p.strut_damping_ns_per_m * L * L / 2 /
                    (2 * std::sqrt(p.actuator.strut_stiffness_n_per_m * L * L / 2 * it));
  EXPECT_NEAR(zeta[order[3]], zt, 1e-6);
}

/// Frequency [Hz] of a signal from its zero crossings (linear interpolation) between the first
/// and the last one.
double zero_crossing_frequency(const std::vector<double>& x, double fs) {
  std::vector<double> t;
  for (std::size_t i = 1; i < x.size(); ++i) {
    if ((x[i - 1] < 0) != (x[i] < 0)) {
      t.push_back((static_cast<double>(i - 1) + x[i - 1] / (x[i - 1] - x[i])) / fs);
    }
  }
  if (t.size() < 3) return 0.0;
  return 0.5 * static_cast<double>(t.size() - 1) / (t.back() - t.front());
}

TEST(HexapodPlantModes, FreeResponseZeroCrossingsGiveTheModes) {
  const PlantParameters p = quiet();
  HexapodPlant plant(p);
  const Modes cf = closed_form_modes(p);
  const Matrix6& jl = plant.hexapod().inverse_jacobian();
  const double L = p.strut_length_m;
  const double it = p.payload_inertia_xx_kgm2 + p.strut_moving_mass_kg * L * L / 2;
  const double zt = p.strut_damping_ns_per_m * L * L / 2 /
                    (2 * std::sqrt(p.actuator.strut_stiffness_n_per_m * L * L / 2 * it));
  struct Case {
    int axis;
    double fn;
  } cases[] = {{0, cf.tilt}, {1, cf.tilt}, {2, cf.twist}, {3, cf.translation}, {5, cf.translation}};
  for (const Case& c : cases) {
    plant.reset();
    Vector6 dx = Vector6::Zero();
    dx(c.axis) = c.axis < 3 ? 50e-6 : 20e-6;  // [rad] or [m]
    ASSERT_EQ(plant.set_state(jl * dx, Vector6::Zero()), Status::ok);
    std::vector<double> x;
    for (int k = 0; k < 4000; ++k) {
      plant.step(DacCommand{});
      x.push_back(plant.pose()(c.axis));
    }
    const double fd = zero_crossing_frequency(x, p.loop_rate_hz);
    // Damped frequency fn sqrt(1 - zeta^2) is within 0.3% of fn for zeta <= 7%: 1% test.
    EXPECT_NEAR(fd, c.fn, 0.01 * c.fn) << "axis " << c.axis;
    if (c.axis < 2) {
      EXPECT_NEAR(fd, c.fn * std::sqrt(1 - zt * zt), 0.002 * c.fn);
    }
  }
}

TEST(HexapodPlant, EnergyDecaysWithoutInputAtTheModalRate) {
  const PlantParameters p = quiet();
  HexapodPlant plant(p);
  // Random initial state: energy must never increase (dE/dt = -b |dl'|^2 <= 0).
  Vector6 dl, v;
  dl << 30e-6, -12e-6, 5e-6, 41e-6, -27e-6, 8e-6;
  v << 1e-3, 2e-3, -3e-3, 0.5e-3, -1e-3, 4e-3;
  ASSERT_EQ(plant.set_state(dl, v), Status::ok);
  double e_prev = plant.energy();
  const double e0 = e_prev;
  for (int k = 0; k < 20000; ++k) {
    plant.step(DacCommand{});
    const double e = plant.energy();
    ASSERT_LE(e, e_prev * (1 + 1e-12)) << "step " << k;
    e_prev = e;
  }
  EXPECT_LT(e_prev, 1e-6 * e0);

  // Pure tilt mode: over whole periods E decays as exp(-2 zeta wn t).
  plant.reset();
  const double L = p.strut_length_m;
  const double it = p.payload_inertia_xx_kgm2 + p.strut_moving_mass_kg * L * L / 2;
  const double decay = p.strut_damping_ns_per_m * L * L / 2 / (2 * it);  // zeta wn [1/s]
  Vector6 dx = Vector6::Zero();
  dx(0) = 100e-6;
  ASSERT_EQ(plant.set_state(plant.hexapod().inverse_jacobian() * dx, Vector6::Zero()), Status::ok);
  // Average the energy over one damped period at the start and after 1 s to remove the ripple.
  const Modes cf = closed_form_modes(p);
  const int period = static_cast<int>(std::lround(p.loop_rate_hz / cf.tilt));
  auto mean_energy_over_period = [&]() {
    double s = 0;
    for (int k = 0; k < period; ++k) {
      plant.step(DacCommand{});
      s += plant.energy();
    }
    return s / period;
  };
  const double e_a = mean_energy_over_period();
  for (int k = 0; k < 2000 - period; ++k) plant.step(DacCommand{});
  const double e_b = mean_energy_over_period();
  EXPECT_NEAR(std::log(e_b / e_a), -2 * decay * 1.0, 0.02 * 2 * decay);
}

TEST(HexapodPlant, StaticDeflectionIsForceOverStiffness) {
  const PlantParameters p = quiet();
  HexapodPlant plant(p);
  const DacCommand dac = dac_of(10000, -3000, 0, 32767, -32767, 1);
  for (int k = 0; k < 60000; ++k) plant.step(dac);  // 30 s: every mode decays by > e^-50
  const double fpc = 10.0 * 0.25 * 5.0 / 32767.0;   // DAC -> V -> A -> N, by hand
  for (int i = 0; i < 6; ++i) {
    const double f = fpc * dac[i];
    EXPECT_NEAR(plant.actuator_forces()(i), f, 1e-15);
    EXPECT_NEAR(plant.coil_currents()(i), dac[i] / 32767.0 * 10.0 * 0.25, 1e-15);
    // The joint-space stiffness is k I, so each strut deflects by its own force / k.
    EXPECT_NEAR(plant.strut_displacements()(i), f / p.actuator.strut_stiffness_n_per_m, 1e-12) << i;
  }
  EXPECT_NEAR(plant.coil_currents()(3), 2.5, 1e-12);  // full scale = 2.5 A = 12.5 N
  EXPECT_LT(plant.strut_velocities().norm(), 1e-12);
}

TEST(HexapodPlant, ComputationDelayShiftsTheAppliedWord) {
  PlantParameters p = quiet();
  HexapodPlant plant(p);  // d = 1
  const DacCommand a = dac_of(1, 2, 3, 4, 5, 6), b = dac_of(-7, 8, -9, 10, -11, 12);
  plant.step(a);
  EXPECT_EQ(plant.applied_dac(), DacCommand{});
  plant.step(b);
  EXPECT_EQ(plant.applied_dac(), a);
  plant.step(DacCommand{});
  EXPECT_EQ(plant.applied_dac(), b);
  p.computation_delay_samples = 0;
  HexapodPlant immediate(p);
  immediate.step(a);
  EXPECT_EQ(immediate.applied_dac(), a);
  p.computation_delay_samples = 3;
  HexapodPlant three(p);
  three.step(a);
  three.step(b);
  three.step(b);
  EXPECT_EQ(three.applied_dac(), DacCommand{});
  three.step(DacCommand{});
  EXPECT_EQ(three.applied_dac(), a);
  three.step(DacCommand{});
  EXPECT_EQ(three.applied_dac(), b);
}

// Classical RK4 on z' = A z + B w with A, B built here (not from the plant), 100 sub-steps per
// sample, against the plant's exact ZOH, with the forces the plant reports it applied.
TEST(HexapodPlant, ZeroOrderHoldMatchesFineStepRk4) {
  PlantParameters p;
  p.psd_noise_rms_rad = 0.0;
  p.disturbance_force_rms_n = 0.5;  // exercise the disturbance path too
  HexapodPlant plant(p);
  const Matrix6 m_inv = reference_mass(p).inverse();
  HexapodPlant::StateMatrix a = HexapodPlant::StateMatrix::Zero();
  a.topRightCorner<6, 6>().setIdentity();
  a.bottomLeftCorner<6, 6>() = -p.actuator.strut_stiffness_n_per_m * m_inv;
  a.bottomRightCorner<6, 6>() = -p.strut_damping_ns_per_m * m_inv;
  HexapodPlant::InputMatrix b = HexapodPlant::InputMatrix::Zero();
  b.bottomRows<6>() = m_inv;
  primap::detail::Xoshiro256 rng(42);
  HexapodPlant::StateVector z = HexapodPlant::StateVector::Zero();
  const int sub = 100;
  const double h = 1.0 / p.loop_rate_hz / sub;
  double worst = 0.0, scale = 0.0;
  for (int k = 0; k < 600; ++k) {
    DacCommand dac;
    for (auto& c : dac) c = static_cast<std::int16_t>(static_cast<int>(rng.next() % 20001) - 10000);
    plant.step(dac);
    const Vector6 w = plant.actuator_forces() + plant.disturbance_forces();
    for (int s = 0; s < sub; ++s) {
      const HexapodPlant::StateVector k1 = a * z + b * w;
      const HexapodPlant::StateVector k2 = a * (z + 0.5 * h * k1) + b * w;
      const HexapodPlant::StateVector k3 = a * (z + 0.5 * h * k2) + b * w;
      const HexapodPlant::StateVector k4 = a * (z + h * k3) + b * w;
      z += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
    }
    worst = std::max(worst, (plant.state().head<6>() - z.head<6>()).cwiseAbs().maxCoeff());
    scale = std::max(scale, z.head<6>().cwiseAbs().maxCoeff());
  }
  ASSERT_GT(scale, 1e-6);
  EXPECT_LT(worst, 1e-9 * scale);
}

TEST(HexapodPlantPsd, QuantisesThroughTheFocalLengthAndClips) {
  PlantParameters p = quiet();
  p.psd_focal_length_m = 2.0;  // the angle reading must not depend on f
  HexapodPlant plant(p);
  const Matrix6& jl = plant.hexapod().inverse_jacobian();
  const double dx_m = 2.0 * 2.0 * std::tan(5e-3) / 65536.0;  // detector step [m]
  for (double alpha : {0.0, 0.07e-6, 0.08e-6, 1.234567e-6, -250.0e-6, 4.99e-3}) {
    Vector6 x = Vector6::Zero();
    x(0) = alpha;
    x(1) = -0.5 * alpha;
    ASSERT_EQ(plant.set_state(jl * x, Vector6::Zero()), Status::ok);
    const double a_true = plant.pose()(0), b_true = plant.pose()(1);
    const long ca = std::lround(2.0 * std::tan(a_true) / dx_m);
    const long cb = std::lround(2.0 * std::tan(b_true) / dx_m);
    EXPECT_EQ(plant.psd().alpha_counts, ca) << alpha;
    EXPECT_EQ(plant.psd().beta_counts, cb) << alpha;
    EXPECT_NEAR(plant.psd().alpha, std::atan(static_cast<double>(ca) * dx_m / 2.0), 1e-15);
    EXPECT_NEAR(plant.psd().alpha, a_true, 0.5 * 0.1526e-6 + 1e-12);
    EXPECT_FALSE(plant.psd().alpha_clipped);
  }
  // Beyond +/- 5 mrad the reading rails at the converter's end codes.
  Vector6 x = Vector6::Zero();
  x(0) = 6e-3;
  x(1) = -7e-3;
  ASSERT_EQ(plant.set_state(jl * x, Vector6::Zero()), Status::ok);
  EXPECT_TRUE(plant.psd().alpha_clipped);
  EXPECT_TRUE(plant.psd().beta_clipped);
  EXPECT_EQ(plant.psd().alpha_counts, 32767);
  EXPECT_EQ(plant.psd().beta_counts, -32768);
}

TEST(HexapodPlantPsd, TranslationAndTwistDoNotMoveTheSpot) {
  HexapodPlant plant(quiet());
  Vector6 x;
  x << 0, 0, 300e-6, 100e-6, -80e-6, 60e-6;
  ASSERT_EQ(plant.set_state(plant.hexapod().inverse_jacobian() * x, Vector6::Zero()), Status::ok);
  EXPECT_EQ(plant.psd().alpha_counts, 0);
  EXPECT_EQ(plant.psd().beta_counts, 0);
}

TEST(HexapodPlantPsd, NoiseIsWhiteWithTheConfiguredRms) {
  PlantParameters p;
  p.disturbance_force_rms_n = 0.0;
  HexapodPlant plant(p);
  const int n = 100000;
  std::vector<double> a(n), b(n);
  for (int k = 0; k < n; ++k) {
    plant.step(DacCommand{});
    a[k] = plant.psd().alpha;
    b[k] = plant.psd().beta;
  }
  auto mean = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return s / static_cast<double>(v.size());
  };
  auto cov = [&](const std::vector<double>& u, const std::vector<double>& v, int lag) {
    const double mu = mean(u), mv = mean(v);
    double s = 0;
    for (std::size_t k = static_cast<std::size_t>(lag); k < u.size(); ++k)
      s += (u[k] - mu) * (v[k - lag] - mv);
    return s / static_cast<double>(u.size() - lag);
  };
  const double q = p.psd_step_rad();
  // Quantising N(0, s^2) with step q << s adds q^2/12 (Sheppard).
  const double expected = std::sqrt(0.3e-6 * 0.3e-6 + q * q / 12);
  for (const auto* v : {&a, &b}) {
    EXPECT_LT(std::abs(mean(*v)), 4 * 0.3e-6 / std::sqrt(double(n)));
    EXPECT_NEAR(std::sqrt(cov(*v, *v, 0)), expected, 0.015 * expected);
    EXPECT_LT(std::abs(cov(*v, *v, 1)) / cov(*v, *v, 0), 0.015);  // white
  }
  EXPECT_LT(std::abs(cov(a, b, 0)) / cov(a, a, 0), 0.015);  // independent axes
}

TEST(HexapodPlant, DisturbanceIsWhitePerStrutWithTheConfiguredRms) {
  PlantParameters p;
  p.psd_noise_rms_rad = 0.0;
  HexapodPlant plant(p);
  const int n = 60000;
  Vector6 sum = Vector6::Zero(), sq = Vector6::Zero();
  double cross = 0.0, lag = 0.0, prev0 = 0.0;
  for (int k = 0; k < n; ++k) {
    plant.step(DacCommand{});
    const Vector6& f = plant.disturbance_forces();
    sum += f;
    sq += f.cwiseProduct(f);
    cross += f(0) * f(1);
    lag += f(0) * prev0;
    prev0 = f(0);
  }
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(std::sqrt(sq(i) / n), 0.1, 0.015 * 0.1) << i;
    EXPECT_LT(std::abs(sum(i) / n), 4 * 0.1 / std::sqrt(double(n)));
  }
  EXPECT_LT(std::abs(cross / sq(0)), 0.015);
  EXPECT_LT(std::abs(lag / sq(0)), 0.015);
  // The disturbance alone moves the payload (it is not an inert counter).
  EXPECT_GT(plant.strut_displacements().norm(), 0.0);
}

TEST(HexapodPlant, SeededRunsAreReproducible) {
  PlantParameters p;  // noise and disturbance on
  HexapodPlant a(p), b(p);
  p.seed = 2;
  HexapodPlant c(p);
  bool differs = false;
  std::vector<double> first;
  for (int k = 0; k < 2000; ++k) {
    const DacCommand dac = dac_of(k % 300, -k % 200, 0, 50, -50, k % 7);
    a.step(dac);
    b.step(dac);
    c.step(dac);
    ASSERT_EQ(a.psd().alpha_counts, b.psd().alpha_counts);
    ASSERT_EQ(a.psd().beta_counts, b.psd().beta_counts);
    ASSERT_EQ(a.state(), b.state());
    differs = differs || a.psd().alpha_counts != c.psd().alpha_counts;
    first.push_back(a.psd().alpha);
  }
  EXPECT_TRUE(differs);
  a.reset();
  for (int k = 0; k < 2000; ++k) {
    a.step(dac_of(k % 300, -k % 200, 0, 50, -50, k % 7));
    ASSERT_EQ(a.psd().alpha, first[k]) << k;
  }
}

TEST(HexapodPlant, ExactKinematicsUsesForwardKinematicsOfTheStrutLengths) {
  PlantParameters p = quiet();
  p.exact_kinematics = true;
  HexapodPlant exact(p);
  HexapodPlant linear(quiet());
  Vector6 dl;
  dl << 300e-6, -250e-6, 400e-6, -100e-6, 350e-6, -420e-6;  // large, inside the stroke
  ASSERT_EQ(exact.set_state(dl, Vector6::Zero()), Status::ok);
  ASSERT_EQ(linear.set_state(dl, Vector6::Zero()), Status::ok);
  EXPECT_TRUE(exact.psd().kinematics_ok);
  // The pose reproduces the strut lengths through the exact inverse kinematics.
  const Vector6 lengths = exact.hexapod().strut_lengths(exact.pose());
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(lengths(i), p.strut_length_m + dl(i), 1e-13);
  // It differs from J dl only to second order (|dl| / L ~ 1e-3).
  const Vector6 small = exact.jacobian() * dl;
  EXPECT_EQ(linear.pose(), small);
  const double diff = (exact.pose() - small).cwiseAbs().maxCoeff();
  EXPECT_GT(diff, 0.0);
  EXPECT_LT(diff, 5e-3 * small.cwiseAbs().maxCoeff());
  // And the PSD reads the exact alpha.
  EXPECT_NEAR(exact.psd().alpha, exact.pose()(0), 0.5 * p.psd_step_rad() + 1e-12);
}

TEST(HexapodPlant, SetStateRejectsNonFiniteAndKeepsTheState) {
  HexapodPlant plant(quiet());
  Vector6 dl = Vector6::Constant(1e-5);
  ASSERT_EQ(plant.set_state(dl, Vector6::Zero()), Status::ok);
  Vector6 bad = dl;
  bad(2) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(plant.set_state(bad, Vector6::Zero()), Status::non_finite_input);
  EXPECT_EQ(plant.strut_displacements(), dl);
}

TEST(HexapodPlant, StepAndResetDoNotAllocate) {
  PlantParameters p;
  p.exact_kinematics = true;
  HexapodPlant plant(p);
  const DacCommand dac = dac_of(1000, -1000, 2000, -2000, 500, -500);
  primap_test::AllocationCounter counter;
  for (int k = 0; k < 1000; ++k) plant.step(dac);
  plant.reset();
  (void)plant.set_state(Vector6::Constant(1e-5), Vector6::Zero());
  PRIMAP_SKIP_WITHOUT_ALLOC_GUARD();
  EXPECT_EQ(counter.count(), 0);
}

}  // namespace
