// Tests of include/primap/sim/model_error.hpp (docs/model-error.md): the seeded model error, the
// true rig it gives and the plant built on it. References are independent of the code under
// test: the true Jacobian against central differences of the exact inverse kinematics of the
// offset attachments (written out here), zero error against the nominal plant sample for sample.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>

#include "primap/sim/model_error.hpp"
#include "primap/sim/model_error_experiment.hpp"
#include "primap/sim/plant.hpp"
#include "test_util.hpp"

#ifdef PRIMAP_EXPERIMENT_EXE
#include <sys/wait.h>

#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#endif

namespace {

using primap::CubicHexapod;
using primap::DacCommand;
using primap::HexapodGeometry;
using primap::HexapodPlant;
using primap::ModelError;
using primap::ModelErrorSpec;
using primap::PlantParameters;
using primap::PointingMapping;
using primap::TrueRig;
using primap_test::message_of;
using testing::HasSubstr;
using Matrix6 = Eigen::Matrix<double, 6, 6>;
using Vector6 = Eigen::Matrix<double, 6, 1>;
using Matrix3x6 = Eigen::Matrix<double, 3, 6>;

/// A deterministic, varied strut command sequence (words within +/- 3000 counts).
DacCommand words_at(long k) {
  DacCommand d{};
  for (int i = 0; i < 6; ++i) {
    d[static_cast<std::size_t>(i)] = static_cast<std::int16_t>(
        std::lround(3000.0 * std::sin(0.0021 * static_cast<double>(k) * (i + 1) + i)));
  }
  return d;
}

TEST(ModelError, ZeroSpecDrawsExactlyNothing) {
  ModelErrorSpec s;
  s.seed = 77;
  const ModelError e = primap::draw_model_error(s);
  EXPECT_TRUE(e.is_zero());
  EXPECT_TRUE(e.top_offsets_m.isZero(0.0));
  EXPECT_TRUE(e.bottom_offsets_m.isZero(0.0));
  EXPECT_EQ(e.psd_map(), Eigen::Matrix2d::Identity());
}

TEST(ModelError, ZeroErrorReproducesTheNominalPlantExactly) {
  for (bool exact : {false, true}) {
    PlantParameters nominal;  // with noise and disturbance: the same streams must be consumed
    nominal.exact_kinematics = exact;
    PlantParameters zero = nominal;
    zero.model_error = primap::draw_model_error(ModelErrorSpec{});
    HexapodPlant a(nominal), b(zero);
    EXPECT_EQ(a.jacobian(), b.jacobian());
    EXPECT_EQ(a.discrete_state_matrix(), b.discrete_state_matrix());
    EXPECT_EQ(a.discrete_input_matrix(), b.discrete_input_matrix());
    for (long k = 0; k < 2000; ++k) {
      const DacCommand d = words_at(k);
      a.step(d);
      b.step(d);
      ASSERT_EQ(a.state(), b.state()) << "sample " << k;
      ASSERT_EQ(a.pose(), b.pose()) << "sample " << k;
      ASSERT_EQ(a.psd().alpha_counts, b.psd().alpha_counts) << "sample " << k;
      ASSERT_EQ(a.psd().beta_counts, b.psd().beta_counts) << "sample " << k;
    }
  }
}

TEST(ModelError, ZeroErrorTrueRigIsTheNominalCube) {
  // The other code path (offset attachments, a given J) with a zero error is the cube too.
  const HexapodGeometry g;
  const CubicHexapod cube(g);
  const TrueRig rig(g, ModelError{});
  EXPECT_EQ(rig.jacobian(), cube.jacobian());
  EXPECT_EQ(rig.hexapod().nominal_lengths(), Vector6::Constant(g.strut_length));
  EXPECT_EQ(rig.effective_pointing_rows(), cube.jacobian().topRows<2>());
  const CubicHexapod offset(g, Matrix3x6::Zero(), Matrix3x6::Zero());
  EXPECT_EQ(offset.inverse_jacobian(), cube.inverse_jacobian());
  EXPECT_EQ(offset.top_nodes(), cube.top_nodes());
  EXPECT_EQ(offset.bottom_nodes(), cube.bottom_nodes());
  const primap::LinearPlantParameters lp;
  const primap::LinearPlant a(lp), b(lp, cube.jacobian());
  EXPECT_EQ(a.discrete_state_matrix(), b.discrete_state_matrix());
  EXPECT_EQ(a.discrete_input_matrix(), b.discrete_input_matrix());
}

/// Strut lengths of the offset attachments, written out here (not CubicHexapod's code).
Vector6 lengths_of(const HexapodGeometry& g, const ModelError& e, const Vector6& pose) {
  const CubicHexapod cube(g);
  const Eigen::Matrix3d R = CubicHexapod::rotation(pose);
  Vector6 l;
  for (int i = 0; i < 6; ++i) {
    const Eigen::Vector3d p = cube.top_node(i) + e.top_offsets_m.col(i);
    const Eigen::Vector3d q = cube.bottom_node(i) + e.bottom_offsets_m.col(i);
    l(i) = (pose.tail<3>() + R * p - q).norm();
  }
  return l;
}

TEST(ModelError, TrueJacobianMatchesFiniteDifferenceOfTheKinematics) {
  const HexapodGeometry g;
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    ModelErrorSpec s = ModelErrorSpec::default_tolerance(seed);
    s.geometry_mm = 2.0;  // large enough that the true J is far from the nominal one
    const ModelError e = primap::draw_model_error(s);
    const TrueRig rig(g, e);
    Matrix6 jl_fd;
    const double h = 1e-6;
    for (int c = 0; c < 6; ++c) {
      Vector6 xp = Vector6::Zero(), xm = Vector6::Zero();
      xp(c) = h;
      xm(c) = -h;
      jl_fd.col(c) = (lengths_of(g, e, xp) - lengths_of(g, e, xm)) / (2 * h);
    }
    const Matrix6 j_fd = jl_fd.inverse();
    EXPECT_LT((rig.jacobian() - j_fd).norm() / j_fd.norm(), 1e-8) << "seed " << seed;
    // The perturbation is visible: far above the FD error.
    const CubicHexapod cube(g);
    EXPECT_GT((rig.jacobian() - cube.jacobian()).norm() / cube.jacobian().norm(), 1e-3);
    // The rest lengths are the offset attachments' lengths at x = 0.
    EXPECT_LT((rig.hexapod().nominal_lengths() - lengths_of(g, e, Vector6::Zero())).norm(), 1e-15);
  }
}

TEST(ModelError, SeedsAreReproducibleAndIndependentPerKind) {
  const ModelErrorSpec s = ModelErrorSpec::default_tolerance(5);
  const ModelError a = primap::draw_model_error(s), b = primap::draw_model_error(s);
  EXPECT_EQ(a.top_offsets_m, b.top_offsets_m);
  EXPECT_EQ(a.bottom_offsets_m, b.bottom_offsets_m);
  EXPECT_EQ(a.actuator_gain, b.actuator_gain);
  EXPECT_EQ(a.psd_rotation_rad, b.psd_rotation_rad);
  EXPECT_EQ(a.psd_scale, b.psd_scale);
  ModelErrorSpec other = s;
  other.seed = 6;
  EXPECT_NE(primap::draw_model_error(other).top_offsets_m, a.top_offsets_m);
  // Changing one magnitude leaves the other kinds' draws unchanged.
  ModelErrorSpec no_gain = s;
  no_gain.gain_pct = 0.0;
  const ModelError c = primap::draw_model_error(no_gain);
  EXPECT_EQ(c.top_offsets_m, a.top_offsets_m);
  EXPECT_EQ(c.psd_rotation_rad, a.psd_rotation_rad);
  EXPECT_TRUE(c.gains_are_nominal());
  // Doubling a magnitude doubles the draw (same normal deviates).
  const ModelError d = primap::draw_model_error(s.scaled(2.0));
  EXPECT_LT((d.top_offsets_m - 2.0 * a.top_offsets_m).norm(), 1e-18);
  EXPECT_DOUBLE_EQ(d.psd_rotation_rad, 2.0 * a.psd_rotation_rad);
}

TEST(ModelError, DrawStatisticsMatchTheMagnitudes) {
  // Over many seeds the sample standard deviation of each kind is its magnitude.
  const ModelErrorSpec base = ModelErrorSpec::default_tolerance();
  double g2 = 0, k2 = 0, r2 = 0;
  double ng = 0, nk = 0;
  const int n = 400;
  for (int seed = 0; seed < n; ++seed) {
    ModelErrorSpec s = base;
    s.seed = static_cast<std::uint64_t>(seed);
    const ModelError e = primap::draw_model_error(s);
    g2 += e.top_offsets_m.squaredNorm() + e.bottom_offsets_m.squaredNorm();
    ng += 36;
    for (double g : e.actuator_gain) k2 += (g - 1) * (g - 1);
    nk += 6;
    r2 += e.psd_rotation_rad * e.psd_rotation_rad;
  }
  EXPECT_NEAR(1e3 * std::sqrt(g2 / ng), base.geometry_mm, 0.05 * base.geometry_mm);
  EXPECT_NEAR(1e2 * std::sqrt(k2 / nk), base.gain_pct, 0.05 * base.gain_pct);
  EXPECT_NEAR(1e3 * std::sqrt(r2 / n), base.psd_rotation_mrad, 0.1 * base.psd_rotation_mrad);
}

TEST(ModelError, ValidationNamesTheField) {
  ModelErrorSpec s;
  s.geometry_mm = -1;
  EXPECT_THAT(message_of([&] { (void)primap::draw_model_error(s); }), HasSubstr("geometry_mm"));
  s = {};
  s.gain_pct = NAN;
  EXPECT_THAT(message_of([&] { (void)primap::draw_model_error(s); }), HasSubstr("gain_pct"));
  s = {};
  s.psd_rotation_mrad = 1000;
  EXPECT_THAT(message_of([&] { (void)primap::draw_model_error(s); }),
              HasSubstr("psd_rotation_mrad"));
  s = {};
  s.psd_scale_pct = 31;
  EXPECT_THAT(message_of([&] { (void)primap::draw_model_error(s); }), HasSubstr("psd_scale_pct"));
  ModelError e;
  e.actuator_gain[3] = 2.0;
  EXPECT_THAT(message_of([&] { TrueRig r(HexapodGeometry{}, e); }), HasSubstr("actuator_gain"));
  e = {};
  e.top_offsets_m(0, 0) = 1.0;
  PlantParameters p;
  p.model_error = e;
  EXPECT_THAT(message_of([&] { HexapodPlant plant(p); }), HasSubstr("top_offsets_m"));
}

TEST(ModelError, PlantAppliesGainsAndPsdMap) {
  PlantParameters p;
  p.psd_noise_rms_rad = 0;
  p.disturbance_force_rms_n = 0;
  p.model_error = primap::draw_model_error(ModelErrorSpec::default_tolerance(9).scaled(3.0));
  HexapodPlant plant(p);
  const TrueRig& rig = plant.true_rig();
  // Hold a constant word until the plant settles: dl = gain x force / k, and the PSD reads
  // M J_true dl (within a converter step).
  DacCommand d{};
  for (int i = 0; i < 6; ++i)
    d[static_cast<std::size_t>(i)] = static_cast<std::int16_t>(500 * (i - 2));
  for (int k = 0; k < 20000; ++k) plant.step(d);
  Vector6 dl_expected;
  for (int i = 0; i < 6; ++i)
    dl_expected(i) = rig.actuator_gain()(i) * plant.force_per_count_n() *
                     d[static_cast<std::size_t>(i)] / p.actuator.strut_stiffness_n_per_m;
  EXPECT_LT((plant.strut_displacements() - dl_expected).norm(), 1e-9);
  const Eigen::Vector2d seen =
      rig.psd_map() * (rig.jacobian() * plant.strut_displacements()).head<2>();
  EXPECT_NEAR(plant.psd().alpha, seen(0), p.psd_step_rad());
  EXPECT_NEAR(plant.psd().beta, seen(1), p.psd_step_rad());
  // The effective rows map the commanded displacement word / counts_per_metre to the PSD.
  Vector6 commanded;
  for (int i = 0; i < 6; ++i)
    commanded(i) = d[static_cast<std::size_t>(i)] / p.actuator.counts_per_metre();
  const Eigen::Vector2d eff = rig.effective_pointing_rows() * commanded;
  EXPECT_NEAR(plant.psd().alpha, eff(0), p.psd_step_rad() + 1e-9);
  EXPECT_NEAR(plant.psd().beta, eff(1), p.psd_step_rad() + 1e-9);
}

/// Gm of min ||W1 dl||^2 subject to Jm dl = v, written out here: dl = M^-1 Jm^T (Jm M^-1
/// Jm^T)^-1 v with M = W1^T W1 (W1 diagonal in the paper's weightings, so M = W1^2).
Eigen::Matrix<double, 6, 2> reference_major_gain(const Eigen::Matrix<double, 2, 6>& jm,
                                                 const Matrix6& w1) {
  const Matrix6 m_inv = (w1.transpose() * w1).inverse();
  return m_inv * jm.transpose() * (jm * m_inv * jm.transpose()).inverse();
}

TEST(ModelErrorLeakage, MatchesADirectComputationOverTheSpiral) {
  const CubicHexapod cube;
  const auto ws = primap::paper_weightings();
  const primap::SpiralParameters sp;  // a = 500 urad, 2 turns, 16 s
  const double rate = 2000.0, duration = 16.0;
  const TrueRig rig(HexapodGeometry{},
                    primap::draw_model_error(ModelErrorSpec::default_tolerance(4).scaled(4.0)));
  const Eigen::Matrix<double, 2, 6> jt = rig.effective_pointing_rows();
  for (const auto& w : ws) {
    const PointingMapping m(cube.jacobian(), w.w1, Eigen::Matrix<double, 4, 4>::Zero());
    const Eigen::Matrix<double, 6, 2> gm = reference_major_gain(cube.jacobian().topRows<2>(), w.w1);
    ASSERT_LT((m.major_gain() - gm).norm() / gm.norm(), 1e-10) << w.name;
    // The spiral's closed form (control/command.hpp), differenced sample to sample.
    const double two_pi = 2.0 * std::acos(-1.0);
    const auto x = [&](double t) {
      const double tau = std::min(t / sp.duration_s, 1.0);
      return Eigen::Vector2d(sp.amplitude_rad * tau * std::cos(two_pi * sp.turns * tau),
                             sp.amplitude_rad * tau * std::sin(two_pi * sp.turns * tau));
    };
    double sum = 0;
    long n = 0;
    for (long k = 1; k <= 32000; ++k) {
      const Eigen::Vector2d v =
          x(static_cast<double>(k) / rate) - x(static_cast<double>(k - 1) / rate);
      if (v.norm() == 0.0) continue;
      sum += (jt * gm * v - v).squaredNorm() / v.squaredNorm();
      ++n;
    }
    const double direct = 100.0 * std::sqrt(sum / static_cast<double>(n));
    const double got = primap::pointing_leakage_pct(jt, m, sp, rate, duration);
    EXPECT_NEAR(got, direct, 1e-9 * direct) << w.name;
    EXPECT_GT(got, 0.5) << w.name;  // a 4x-tolerance rig leaks visibly
    // No error, no leakage.
    EXPECT_LT(primap::pointing_leakage_pct(cube.jacobian().topRows<2>(), m, sp, rate, duration),
              1e-10);
  }
}

TEST(ModelErrorLeakage, ClosedFormsForAUniformGainAndAPsdRotation) {
  const CubicHexapod cube;
  const PointingMapping m(cube.jacobian(),
                          primap::experiment_weight(primap::ExperimentWeighting::Wb),
                          Eigen::Matrix<double, 4, 4>::Zero());
  ModelError e;
  e.actuator_gain.fill(1.03);  // Jm_true = 1.03 Jm: every command is 3 % long
  EXPECT_NEAR(
      primap::pointing_leakage_pct(TrueRig({}, e).effective_pointing_rows(), m, {}, 2000, 16), 3.0,
      1e-9);
  e = {};
  e.psd_rotation_rad = 0.01;  // |R(phi) v - v| = 2 sin(phi / 2) |v|
  EXPECT_NEAR(
      primap::pointing_leakage_pct(TrueRig({}, e).effective_pointing_rows(), m, {}, 2000, 16),
      200.0 * std::sin(0.005), 1e-9);
}

TEST(ModelErrorCalibration, RecoversTheTrueJmWithinItsStatedUncertainty) {
  // Ten rigs at 4x the default tolerance, with PSD noise and the strut-force disturbance. The
  // z-scores use the estimate's own standard errors, whose residual variance has K - 7 = 9
  // degrees of freedom: each z^2 is then about t_9^2, mean 9/7 and standard deviation 2.3.
  double chi2 = 0;
  int terms = 0;
  const CubicHexapod cube;
  for (std::uint64_t seed = 11; seed <= 20; ++seed) {
    PlantParameters p;
    p.seed = seed;
    p.model_error = primap::draw_model_error(ModelErrorSpec::default_tolerance(seed).scaled(4.0));
    const TrueRig rig(p.geometry(), p.model_error);
    const Eigen::Matrix<double, 2, 6> jt = rig.effective_pointing_rows();
    const primap::RigCalibration c = primap::calibrate_pointing_rows(p, cube.jacobian());
    ASSERT_TRUE(c.accepted) << c.message;
    ASSERT_EQ(c.estimate.samples, 16);
    const Eigen::Matrix<double, 2, 6> est = c.estimate.jm;
    for (int a = 0; a < 2; ++a)
      for (int j = 0; j < 6; ++j) {
        const double z = (est(a, j) - jt(a, j)) / c.estimate.standard_error(a, j);
        EXPECT_LT(std::abs(z), 6.0) << "seed " << seed << " Jm(" << a << "," << j << ")";
        chi2 += z * z;
        ++terms;
      }
    // Far better than the nominal Jm, and the controller's J keeps the nominal Js.
    EXPECT_LT(primap::relative_deviation(est, jt),
              0.1 * primap::relative_deviation(cube.jacobian().topRows<2>(), jt));
    EXPECT_EQ(c.jacobian.topRows<2>(), est);
    EXPECT_EQ(c.jacobian.bottomRows<4>(), cube.jacobian().bottomRows<4>());
    // Bounded: the commanded +/- 10 % of the stroke times the strut's true gain, plus the
    // disturbance's few micrometres (2 % of the stroke is 13 um).
    EXPECT_LT(c.peak_stroke_fraction,
              primap::kMaxExcitationFraction * rig.actuator_gain().maxCoeff() + 0.02);
  }
  ASSERT_EQ(terms, 120);
  const double mean = 120.0 * 9.0 / 7.0, sd = std::sqrt(120.0) * 2.3;
  EXPECT_LT(chi2, mean + 4.0 * sd) << "stated uncertainty too small";
  EXPECT_GT(chi2, mean - 3.0 * sd) << "stated uncertainty too large";
}

TEST(ModelErrorCalibration, RefusedWhenTheExcitationIsRankDeficient) {
  PlantParameters p;
  p.model_error = primap::draw_model_error(ModelErrorSpec::default_tolerance(3));
  const CubicHexapod cube;
  primap::RigCalibrationConfig cfg;
  const double a = 0.05 * p.actuator.stroke_m;
  // Hadamard columns, but struts 1 and 4 always move together: rank 5.
  cfg.design = primap::design_excitation(primap::ExcitationPattern::hadamard, a, 2);
  cfg.design.row(3) = cfg.design.row(0);
  cfg.settle_s = 0.2;
  cfg.average_s = 0.2;
  const primap::RigCalibration c = primap::calibrate_pointing_rows(p, cube.jacobian(), cfg);
  EXPECT_FALSE(c.accepted);
  EXPECT_EQ(c.estimate.verdict, primap::CalibrationVerdict::rank_deficient_excitation);
  EXPECT_THAT(c.message, HasSubstr("rank"));
  EXPECT_EQ(c.jacobian, cube.jacobian());  // the old J kept
  // An excitation beyond the bound is not run at all.
  cfg.design(2, 0) = 0.2 * p.actuator.stroke_m;
  EXPECT_THAT(message_of([&] { (void)primap::calibrate_pointing_rows(p, cube.jacobian(), cfg); }),
              HasSubstr("design"));
}

#ifdef PRIMAP_EXPERIMENT_EXE
std::string run_tool(const std::string& args, int& status) {
  const std::string cmd = std::string("'") + PRIMAP_EXPERIMENT_EXE + "' " + args;
  std::FILE* f = popen(cmd.c_str(), "r");
  std::string out;
  if (f == nullptr) {
    status = -1;
    return out;
  }
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) out.append(buf, n);
  const int st = pclose(f);
  status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return out;
}

TEST(ModelErrorTool, ScenarioJsonHasTheKeysAndCalibrationReducesTheLeakage) {
  int status = 0;
  const std::string out = run_tool("--scenario model-error --json --seeds 2 --levels 0,2", status);
  ASSERT_EQ(status, 0) << out;
  const nlohmann::json j = nlohmann::json::parse(out);
  const nlohmann::json& levels = j.at("model_error").at("levels");
  ASSERT_EQ(levels.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    const nlohmann::json& l = levels[i];
    for (const char* k : {"geometry_mm", "gain_pct", "psd_rotation_mrad", "spread_pct",
                          "leakage_pct", "weightings", "calibrated"})
      EXPECT_TRUE(l.contains(k)) << k;
    for (const nlohmann::json* f : {&l, &l.at("calibrated")}) {
      for (const char* w : {"Wa", "Wb", "Wc"}) {
        for (const char* k : {"alpha_rms_urad", "beta_rms_urad"}) {
          const double v = f->at("weightings").at(w).at(k).get<double>();
          EXPECT_GT(v, 1.0) << w << " " << k;  // noise and disturbance alone give about 2 urad
          EXPECT_LT(v, 10.0) << w << " " << k;
        }
      }
      EXPECT_GE(f->at("spread_pct").get<double>(), 0.0);
    }
  }
  // Level 0 is the nominal rig: no leakage; at twice the tolerance the calibration removes most.
  EXPECT_EQ(levels[0].at("geometry_mm").get<double>(), 0.0);
  EXPECT_LT(levels[0].at("leakage_pct").get<double>(), 1e-9);
  const double before = levels[1].at("leakage_pct").get<double>();
  const double after = levels[1].at("calibrated").at("leakage_pct").get<double>();
  EXPECT_GT(before, 0.5);
  EXPECT_LT(after, 0.5 * before);
  EXPECT_EQ(levels[1].at("calibrated").at("refused").get<int>(), 0);
}
#endif

}  // namespace
