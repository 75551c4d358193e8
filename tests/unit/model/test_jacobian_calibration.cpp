// Tests of model/jacobian_calibration.hpp (docs/calibration.md): the estimate against a direct
// solve of the normal equations with the offset column, exact recovery without noise, the stated
// covariance (E3) against a Monte-Carlo of the estimator, the designs' bounds and orthogonality,
// and every refusal.

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <primap/hexapod/cubic_hexapod.hpp>
#include <primap/model/jacobian_calibration.hpp>
#include <primap/sim/random.hpp>

#include "test_util.hpp"

namespace {

using primap::CalibrationVerdict;
using primap::ExcitationPattern;
using Matrix26 = Eigen::Matrix<double, 2, 6>;
using Excitation = Eigen::Matrix<double, 6, Eigen::Dynamic>;
using Response = Eigen::Matrix<double, 2, Eigen::Dynamic>;

Matrix26 nominal_jm() {
  return primap::CubicHexapod{}.jacobian().topRows<2>();
}

// A rig not its model: the nominal Jm with a few percent of error per entry.
Matrix26 perturbed_jm(std::uint64_t seed) {
  primap::detail::NormalSource n(seed);
  Matrix26 jm = nominal_jm();
  const double scale = jm.cwiseAbs().maxCoeff();
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 6; ++j) jm(i, j) += 0.03 * scale * n.next();
  return jm;
}

Response respond(const Matrix26& jm, const Eigen::Vector2d& c, const Excitation& dl,
                 double noise_rad, primap::detail::NormalSource& n) {
  Response y(2, dl.cols());
  for (Eigen::Index k = 0; k < dl.cols(); ++k) {
    y.col(k) = jm * dl.col(k) + c;
    y(0, k) += noise_rad * n.next();
    y(1, k) += noise_rad * n.next();
  }
  return y;
}

// A generic (non-designed) excitation: uniform in +/- a.
Excitation random_excitation(int K, double a, std::uint64_t seed) {
  primap::detail::Xoshiro256 r(seed);
  Excitation d(6, K);
  for (int k = 0; k < K; ++k)
    for (int i = 0; i < 6; ++i) d(i, k) = a * (2.0 * r.uniform() - 1.0);
  return d;
}

TEST(JacobianCalibration, MatchesDirectSolveOfTheNormalEquationsWithOffsetColumn) {
  primap::detail::NormalSource n(7);
  const Matrix26 jm = perturbed_jm(1);
  const Excitation dl = random_excitation(40, 10e-6, 2);
  const Response y = respond(jm, Eigen::Vector2d(3e-4, -2e-4), dl, 1e-6, n);
  const auto e = primap::estimate_pointing_jacobian(dl, y);
  ASSERT_TRUE(e.ok()) << e.message;

  // Reference: X = [D 1] (K x 7), B = (X^T X)^-1 X^T Y by LDLT; S = R^T R / (K - 7);
  // Cov of row i = S_ii [(X^T X)^-1]_{0:6, 0:6}.
  Eigen::MatrixXd X(40, 7);
  X.leftCols(6) = dl.transpose();
  X.col(6).setOnes();
  const Eigen::MatrixXd XtX = X.transpose() * X;
  const Eigen::MatrixXd B = XtX.ldlt().solve(X.transpose() * y.transpose());
  const Eigen::MatrixXd R = y.transpose() - X * B;
  const Eigen::Matrix2d S = R.transpose() * R / 33.0;
  const Eigen::MatrixXd P = XtX.inverse();
  const double jscale = jm.norm();
  EXPECT_LT((e.jm - B.topRows(6).transpose()).norm(), 1e-10 * jscale);
  EXPECT_LT((e.offset - B.row(6).transpose()).norm(), 1e-12);
  EXPECT_LT((e.residual_covariance - S).norm(), 1e-9 * S.norm());
  for (int a = 0; a < 2; ++a)
    for (int b = 0; b < 2; ++b)
      EXPECT_LT((e.covariance.block<6, 6>(6 * a, 6 * b) - S(a, b) * P.topLeftCorner(6, 6)).norm(),
                1e-8 * (S(a, a) * P.topLeftCorner(6, 6)).norm());
  for (int j = 0; j < 6; ++j)
    EXPECT_NEAR(e.standard_error(1, j), std::sqrt(S(1, 1) * P(j, j)),
                1e-8 * e.standard_error(1, j));
  EXPECT_EQ(e.excitation_rank, 6);
  EXPECT_EQ(e.samples, 40);
  EXPECT_EQ(e.parameters_per_axis, 7);
}

TEST(JacobianCalibration, WithoutOffsetMatchesDirectSolveWithoutOffsetColumn) {
  primap::detail::NormalSource n(9);
  const Matrix26 jm = perturbed_jm(3);
  const Excitation dl = random_excitation(30, 10e-6, 4);
  const Response y = respond(jm, Eigen::Vector2d::Zero(), dl, 1e-6, n);
  primap::JacobianCalibrationOptions o;
  o.fit_offset = false;
  const auto e = primap::estimate_pointing_jacobian(dl, y, o);
  ASSERT_TRUE(e.ok()) << e.message;
  const Eigen::MatrixXd D = dl.transpose();
  const Eigen::MatrixXd B = (D.transpose() * D).ldlt().solve(D.transpose() * y.transpose());
  EXPECT_LT((e.jm - B.transpose()).norm(), 1e-10 * jm.norm());
  EXPECT_EQ(e.offset, Eigen::Vector2d::Zero());
  EXPECT_EQ(e.parameters_per_axis, 6);
}

TEST(JacobianCalibration, RecoversJmAndOffsetExactlyWithoutNoise) {
  primap::detail::NormalSource n(0);
  const Matrix26 jm = perturbed_jm(5);
  for (auto pattern : {ExcitationPattern::one_strut_at_a_time, ExcitationPattern::hadamard}) {
    const Excitation dl = primap::design_excitation(pattern, 6.35e-6);
    const Response y = respond(jm, Eigen::Vector2d(1e-3, 2e-3), dl, 0.0, n);
    const auto e = primap::estimate_pointing_jacobian(dl, y);
    ASSERT_TRUE(e.ok()) << e.message;
    EXPECT_LT((e.jm - jm).norm(), 1e-10 * jm.norm());
    EXPECT_LT((e.offset - Eigen::Vector2d(1e-3, 2e-3)).norm(), 1e-15);
    EXPECT_LT(e.relative_uncertainty, 1e-8);
  }
}

// (E3) states the covariance of the estimate; a Monte-Carlo of the estimator over fresh noise
// must show it: the sample covariance of vec(Jm) against Sigma (x) (Dc^T Dc)^-1 with the true
// Sigma, the mean stated S^ against Sigma, and the 95% intervals' coverage.
TEST(JacobianCalibration, StatedUncertaintyMatchesMonteCarlo) {
  const Matrix26 jm = perturbed_jm(11);
  const double a = 6.35e-6, sigma = 0.3e-6;
  const Excitation dl = primap::design_excitation(ExcitationPattern::hadamard, a, 2);  // K = 16
  const int trials = 4000;
  primap::detail::NormalSource n(12);
  Eigen::Matrix<double, 12, 1> mean = Eigen::Matrix<double, 12, 1>::Zero();
  Eigen::Matrix<double, 12, 12> second = Eigen::Matrix<double, 12, 12>::Zero();
  Eigen::Matrix<double, 12, 12> stated = Eigen::Matrix<double, 12, 12>::Zero();
  double mean_s00 = 0.0;
  int covered = 0;
  for (int t = 0; t < trials; ++t) {
    const Response y = respond(jm, Eigen::Vector2d(1e-4, 0.0), dl, sigma, n);
    const auto e = primap::estimate_pointing_jacobian(dl, y);
    ASSERT_TRUE(e.ok()) << e.message;
    Eigen::Matrix<double, 12, 1> v;
    v << e.jm.row(0).transpose(), e.jm.row(1).transpose();
    Eigen::Matrix<double, 12, 1> truth;
    truth << jm.row(0).transpose(), jm.row(1).transpose();
    mean += v;
    second += (v - truth) * (v - truth).transpose();
    stated += e.covariance;
    mean_s00 += e.residual_covariance(0, 0);
    for (int i = 0; i < 12; ++i)
      if (std::abs(v(i) - truth(i)) <= 1.96 * std::sqrt(e.covariance(i, i))) ++covered;
  }
  mean /= trials;
  second /= trials;
  stated /= trials;
  mean_s00 /= trials;
  // Hadamard with 2 repeats: Dc^T Dc = 16 a^2 I, so Var(Jm(i, j)) = sigma^2 / (16 a^2).
  const double var = sigma * sigma / (16.0 * a * a);
  for (int i = 0; i < 12; ++i) {
    // Monte-Carlo variance has a relative standard error sqrt(2 / trials) = 2.2%.
    EXPECT_NEAR(second(i, i) / var, 1.0, 0.09) << "entry " << i;
    EXPECT_NEAR(stated(i, i) / var, 1.0, 0.03) << "entry " << i;
  }
  // Off-diagonal: the noise is independent across axes and the design orthogonal, so 0.
  EXPECT_LT((second - Eigen::Matrix<double, 12, 12>(second.diagonal().asDiagonal()))
                .cwiseAbs()
                .maxCoeff(),
            0.09 * var);
  EXPECT_NEAR(mean_s00 / (sigma * sigma), 1.0, 0.03);  // (E2) unbiased
  // Student t with 9 dof at 1.96 covers about 91.8%; the Gaussian interval would give 95%.
  const double coverage = static_cast<double>(covered) / (12.0 * trials);
  EXPECT_NEAR(coverage, 0.918, 0.01);
}

TEST(JacobianCalibration, DesignsAreBoundedOrthogonalAndBalanced) {
  const double a = 6.35e-6;
  for (auto pattern : {ExcitationPattern::one_strut_at_a_time, ExcitationPattern::hadamard}) {
    const Excitation d = primap::design_excitation(pattern, a, 3);
    const int n = primap::excitation_steps_per_repeat(pattern);
    ASSERT_EQ(d.cols(), 3 * n);
    EXPECT_DOUBLE_EQ(d.cwiseAbs().maxCoeff(), a);
    // Every entry is +/- a or (one at a time) 0.
    for (Eigen::Index k = 0; k < d.cols(); ++k)
      for (int i = 0; i < 6; ++i)
        EXPECT_TRUE(d(i, k) == a || d(i, k) == -a ||
                    (pattern == ExcitationPattern::one_strut_at_a_time && d(i, k) == 0.0));
    const double per_repeat = pattern == ExcitationPattern::hadamard ? 8.0 : 2.0;
    EXPECT_LT(
        (d * d.transpose() - 3.0 * per_repeat * a * a * Eigen::Matrix<double, 6, 6>::Identity())
            .norm(),
        1e-12 * a * a);
    EXPECT_LT(d.rowwise().sum().cwiseAbs().maxCoeff(), 1e-18);
    // The pointing bound against brute force over the design's steps.
    const Matrix26 jm = perturbed_jm(21);
    const Eigen::Vector2d bound = primap::excitation_pointing_bound(jm, pattern, a);
    const Eigen::Vector2d seen = (jm * d).cwiseAbs().rowwise().maxCoeff();
    EXPECT_LE(seen(0), bound(0) * (1 + 1e-12));
    EXPECT_LE(seen(1), bound(1) * (1 + 1e-12));
    if (pattern == ExcitationPattern::one_strut_at_a_time) {  // attained exactly
      EXPECT_NEAR(seen(0), bound(0), 1e-12 * bound(0));
    }
  }
}

TEST(JacobianCalibration, AmplitudeAndDesignValidation) {
  using primap_test::message_of;
  EXPECT_DOUBLE_EQ(primap::excitation_amplitude(0.01, 635e-6), 6.35e-6);
  EXPECT_NE(message_of([] { primap::excitation_amplitude(0.2, 635e-6); }).find("fraction"),
            std::string::npos);
  EXPECT_NE(message_of([] { primap::excitation_amplitude(0.0, 635e-6); }).find("fraction"),
            std::string::npos);
  EXPECT_NE(message_of([] { primap::excitation_amplitude(0.01, -1.0); }).find("stroke"),
            std::string::npos);
  EXPECT_NE(message_of([] {
              primap::design_excitation(ExcitationPattern::hadamard, 1e-6, 0);
            }).find("repeats"),
            std::string::npos);
  EXPECT_NE(message_of([] {
              primap::design_excitation(ExcitationPattern::hadamard, std::nan(""), 1);
            }).find("amplitude"),
            std::string::npos);
  EXPECT_NE(message_of([] {
              primap::estimate_pointing_jacobian(Excitation::Zero(6, 10), Response::Zero(2, 9));
            }).find("10 excitations but 9 responses"),
            std::string::npos);
  primap::JacobianCalibrationOptions o;
  o.max_relative_uncertainty = 0.0;
  EXPECT_NE(message_of([&] { o.validate(); }).find("max_relative_uncertainty"), std::string::npos);
}

TEST(JacobianCalibration, RefusesBadInputsAndNamesTheReason) {
  primap::detail::NormalSource n(31);
  const Matrix26 jm = perturbed_jm(32);
  const double a = 6.35e-6;
  const Excitation good = primap::design_excitation(ExcitationPattern::one_strut_at_a_time, a);

  {  // NaN in a response
    Response y = respond(jm, Eigen::Vector2d::Zero(), good, 0.3e-6, n);
    y(1, 3) = std::nan("");
    const auto e = primap::estimate_pointing_jacobian(good, y);
    EXPECT_EQ(e.verdict, CalibrationVerdict::non_finite_input);
    EXPECT_NE(e.message.find("non_finite_input"), std::string::npos);
  }
  {  // 7 samples for 7 parameters
    const Excitation d = good.leftCols(7);
    const auto e = primap::estimate_pointing_jacobian(d, respond(jm, {0, 0}, d, 0.3e-6, n));
    EXPECT_EQ(e.verdict, CalibrationVerdict::too_few_samples);
    EXPECT_NE(e.message.find("at least 8"), std::string::npos) << e.message;
  }
  {  // strut 4 never moved
    Excitation d = primap::design_excitation(ExcitationPattern::hadamard, a, 2);
    d.row(3).setZero();
    const auto e = primap::estimate_pointing_jacobian(d, respond(jm, {0, 0}, d, 0.3e-6, n));
    EXPECT_EQ(e.verdict, CalibrationVerdict::rank_deficient_excitation) << e.message;
    EXPECT_EQ(e.excitation_rank, 5);
  }
  {  // strut 4 moves almost with strut 5: independent but ill-conditioned
    Excitation d = random_excitation(24, a, 33);
    d.row(3) = d.row(4) + 1e-5 * d.row(3);  // its own small independent part
    const auto e = primap::estimate_pointing_jacobian(d, respond(jm, {0, 0}, d, 0.3e-6, n));
    EXPECT_EQ(e.verdict, CalibrationVerdict::ill_conditioned_excitation) << e.message;
    EXPECT_EQ(e.excitation_rank, 6);
    EXPECT_GT(e.excitation_condition, 1e3);
  }
  {  // dead PSD beta axis: beta reads only noise -> Jm rank 1 (up to noise) -> refused
    Matrix26 dead = jm;
    dead.row(1).setZero();
    const auto e = primap::estimate_pointing_jacobian(good, respond(dead, {0, 0}, good, 0.0, n));
    EXPECT_EQ(e.verdict, CalibrationVerdict::rank_deficient_estimate) << e.message;
  }
  {  // beta axis nearly dead (1% gain): ill-conditioned estimate
    Matrix26 weak = jm;
    weak.row(1) *= 0.001;
    const auto e = primap::estimate_pointing_jacobian(good, respond(weak, {0, 0}, good, 0.0, n));
    EXPECT_EQ(e.verdict, CalibrationVerdict::ill_conditioned_estimate) << e.message;
    EXPECT_GT(e.estimate_condition, 100.0);
  }
  {  // noise far above the excitation's signal
    const auto e = primap::estimate_pointing_jacobian(good, respond(jm, {0, 0}, good, 50e-6, n));
    EXPECT_EQ(e.verdict, CalibrationVerdict::uncertainty_too_large) << e.message;
    EXPECT_GT(e.relative_uncertainty, 0.05);
  }
  {  // and the same design at realistic noise passes
    const auto e = primap::estimate_pointing_jacobian(good, respond(jm, {0, 0}, good, 0.3e-6, n));
    EXPECT_TRUE(e.ok()) << e.message;
    EXPECT_NEAR(e.excitation_condition, 1.0, 1e-12);
  }
}

TEST(JacobianCalibration, RelativeDeviation) {
  const Matrix26 b = nominal_jm();
  EXPECT_DOUBLE_EQ(primap::relative_deviation(b, b), 0.0);
  EXPECT_NEAR(primap::relative_deviation(1.1 * b, b), 0.1, 1e-12);
  EXPECT_TRUE(std::isinf(primap::relative_deviation(b, Matrix26::Zero())));
}

}  // namespace
