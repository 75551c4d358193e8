// Tests of include/primap/control/controller.hpp: one cycle of the paper's Figure 3. References:
// the DAC conversion worked by hand, the small-motion Jl of the cubic hexapod (for Wa the mapping
// is Jm+ = Jl[:, 0:2]), the weighted minimum-norm identity of Theorem 2.4 and the closed form Jm+
// vmd + (I - Jm+ Jm) qd for W1 = I, and an independent copy of each compensator.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>
#include <limits>

#include "alloc_guard.hpp"  // exactly one TU of this executable
#include "primap/control/controller.hpp"
#include "primap/mapping/task_stack.hpp"

namespace {

using primap::ControllerParameters;
using primap::ControlOutput;
using primap::CubicHexapod;
using primap::DacCommand;
using primap::DiscreteSection;
using primap::PointingAngles;
using primap::PointingCompensator;
using primap::PointingController;
using primap::Status;
using Vector2 = Eigen::Vector2d;
using Vector4 = Eigen::Vector4d;
using Vector6 = Eigen::Matrix<double, 6, 1>;
using Matrix6 = Eigen::Matrix<double, 6, 6>;
using Matrix4 = Eigen::Matrix<double, 4, 4>;
using Matrix26 = Eigen::Matrix<double, 2, 6>;
using testing::HasSubstr;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// u = gain * e: a pure gain, so the cycle's arithmetic can be checked by hand.
PointingCompensator proportional(double gain) {
  return PointingCompensator::from_discrete({DiscreteSection{}}, gain, 2000.0);
}

/// A compensator with memory (integrator plus lead), to check the controller drives it right.
PointingCompensator dynamic() {
  primap::ContinuousDesign d;
  d.sections = {primap::integrator_with_zero_section(5.0), primap::lead_lag_section(30.0, 40.0)};
  d.gain = 3.0;
  return PointingCompensator::from_continuous(d, primap::Discretization{2000.0, 30.0});
}

Matrix6 diag6(double a, double b, double c, double d, double e, double f) {
  Vector6 v;
  v << a, b, c, d, e, f;
  return v.asDiagonal();
}

Matrix26 jm() {
  return CubicHexapod{}.jacobian().topRows<2>();
}

TEST(PointingController, DacConversionByHand) {
  const PointingController c(ControllerParameters{}, proportional(1.0), proportional(1.0));
  // k N_fs / F_fs = 2e4 N/m * 32767 counts / 12.5 N.
  EXPECT_DOUBLE_EQ(c.counts_per_metre(), 52427200.0);
  PointingController ctl(ControllerParameters{}, proportional(1.0), proportional(1.0));
  const ControlOutput& o = ctl.step({0.0, 0.0}, {100e-6, -50e-6});
  ASSERT_EQ(o.status, Status::ok);
  EXPECT_NEAR(o.error(0), 100e-6, 1e-18);
  EXPECT_NEAR(o.error(1), -50e-6, 1e-18);
  EXPECT_NEAR(o.mdof_command(0), 100e-6, 1e-18);
  // Wa = I, W2 = 0: dl = Jm+ u, and for the centred cube Jm+ = Jl[:, 0:2] (J = D^-1 Jl^T).
  const Matrix6 jl = CubicHexapod{}.inverse_jacobian();
  const Vector6 dl = jl.leftCols<2>() * Vector2(100e-6, -50e-6);
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(o.strut_request(i), dl(i), 1e-16) << i;
    EXPECT_EQ(o.strut_command(i), o.strut_request(i));
    const double counts = dl(i) * 2e4 * 32767.0 / 12.5;
    EXPECT_EQ(o.dac[i], static_cast<std::int16_t>(std::lround(counts))) << i;
    // The word's force, f = 12.5 N * c / 32767, deflects the strut by f / k = dl (+- 1/2 count).
    EXPECT_NEAR(12.5 * o.dac[i] / 32767.0 / 2e4, dl(i), 0.5 / 52427200.0 + 1e-15);
  }
  EXPECT_EQ(o.stroke_limited, 0);
  EXPECT_EQ(o.dac_saturated, 0);
  // A worked number: 1 um of strut 1 alone is 52.4272 -> 52 counts.
  ControllerParameters p;
  PointingController one(p, proportional(1.0), proportional(1.0));
  ASSERT_EQ(one.set_joint_target(Vector6::Unit(0) * 1e-6), Status::ok);
  const ControlOutput& o1 = one.step({0.0, 0.0}, {0.0, 0.0});
  // u = 0, so dl = (I - Jm+ Jm) dld; check it maps to its own counts.
  const Matrix26 Jm = jm();
  const Eigen::Matrix<double, 6, 2> pinv = Jm.transpose() * (Jm * Jm.transpose()).inverse();
  const Vector6 expected = (Matrix6::Identity() - pinv * Jm) * (Vector6::Unit(0) * 1e-6);
  EXPECT_NEAR(o1.strut_request(0), expected(0), 1e-18);
  EXPECT_EQ(o1.dac[0], std::lround(expected(0) * 52427200.0));
}

TEST(PointingController, SaturationFlagsAndClamps) {
  // Large command: some struts beyond the DAC range (625 um) and some beyond the stroke (635 um).
  PointingController ctl(ControllerParameters{}, proportional(1.0), proportional(1.0));
  // Struts 2 and 5 at 630 um (DAC only), struts 3 and 6 at 675 um (DAC and stroke).
  const Vector2 u(3.8e-3, 2.5e-3);
  const ControlOutput& o = ctl.step({0.0, 0.0}, {u(0), u(1)});
  const Vector6 dl = CubicHexapod{}.inverse_jacobian().leftCols<2>() * u;
  EXPECT_EQ(o.status, Status::saturated);
  int n_stroke = 0, n_dac = 0;
  for (int i = 0; i < 6; ++i) {
    const bool over_stroke = std::abs(dl(i)) > 0.000635;
    const bool over_dac = std::abs(dl(i)) * 52427200.0 > 32767.5;
    n_stroke += over_stroke;
    n_dac += over_dac;
    EXPECT_EQ(((o.stroke_limited >> i) & 1) != 0, over_stroke) << i;
    EXPECT_EQ(((o.dac_saturated >> i) & 1) != 0, over_dac) << i;
    EXPECT_NEAR(o.strut_command(i), std::max(-0.000635, std::min(0.000635, dl(i))), 1e-18);
    if (over_dac) {
      EXPECT_EQ(std::abs(o.dac[i]), 32767) << i;
    }
  }
  EXPECT_GT(n_stroke, 0);
  EXPECT_GT(n_dac, n_stroke);  // the DAC range is the smaller one

  // With a stronger amplifier the stroke binds first: the word encodes exactly +/- stroke.
  ControllerParameters p;
  p.actuator.coil_force_constant_n_per_a = 8.0;  // 20 N at full scale
  PointingController strong(p, proportional(1.0), proportional(1.0));
  const ControlOutput& s = strong.step({0.0, 0.0}, {u(0), u(1)});
  EXPECT_EQ(s.dac_saturated, 0);
  EXPECT_NE(s.stroke_limited, 0);
  for (int i = 0; i < 6; ++i) {
    if ((s.stroke_limited >> i) & 1) {
      EXPECT_EQ(std::abs(s.dac[i]), std::lround(0.000635 * 2e4 * 32767 / 20.0)) << i;
    }
  }

  // Compensator limits are reported too.
  PointingCompensator limited =
      PointingCompensator::from_discrete({DiscreteSection{}}, 1.0, 2000.0, {-1e-4, 1e-4});
  PointingController lim(ControllerParameters{}, limited, limited);
  const ControlOutput& l = lim.step({0.0, 0.0}, {5e-4, 0.0});
  EXPECT_TRUE(l.compensator_saturated);
  EXPECT_EQ(l.status, Status::saturated);
  EXPECT_DOUBLE_EQ(l.mdof_command(0), 1e-4);
}

TEST(PointingController, MdofDisplacementIsExactForAnyWeightsAndTargets) {
  const Matrix26 Jm = jm();
  Matrix6 nondiag = diag6(1.5, 1, 2, 0.7, 1.2, 3);
  nondiag(0, 3) = 0.4;
  nondiag(2, 5) = -0.3;
  const Matrix6 weights[] = {Matrix6::Identity(), diag6(2, 1, 2, 1, 2, 1), diag6(1, 2, 1, 2, 1, 2),
                             nondiag};
  Vector4 dxs;
  dxs << 20e-6, 5e-6, -8e-6, 3e-6;
  Vector6 dld;
  dld << 10e-6, -20e-6, 5e-6, 0, 15e-6, -7e-6;
  for (const Matrix6& w1 : weights) {
    for (int withw2 = 0; withw2 < 2; ++withw2) {
      ControllerParameters p;
      p.joint_weight = w1;
      p.secondary_weight = withw2 ? Matrix4(Vector4(1, 3, 2, 0.5).asDiagonal()) : Matrix4::Zero();
      PointingController ctl(p, proportional(0.8), proportional(-1.3));
      ASSERT_EQ(ctl.set_secondary_target(dxs), Status::ok);
      ASSERT_EQ(ctl.set_joint_target(dld), Status::ok);
      const ControlOutput& o = ctl.step({30e-6, -10e-6}, {250e-6, 140e-6});
      ASSERT_EQ(o.status, Status::ok);
      const Vector2 achieved = Jm * o.strut_request;
      EXPECT_NEAR(achieved(0), o.mdof_command(0), 1e-12 * o.mdof_command.norm());
      EXPECT_NEAR(achieved(1), o.mdof_command(1), 1e-12 * o.mdof_command.norm());
      EXPECT_NEAR(o.mdof_command(0), 0.8 * 220e-6, 1e-18);
      EXPECT_NEAR(o.mdof_command(1), -1.3 * 150e-6, 1e-18);
    }
  }
}

TEST(PointingController, Theorem24MatchesWeightedMinimumNorm) {
  const Matrix26 Jm = jm();
  for (const Matrix6& w1 : {diag6(2, 1, 2, 1, 2, 1), diag6(1, 2, 1, 2, 1, 2)}) {
    ControllerParameters p;
    p.joint_weight = w1;
    PointingController ctl(p, proportional(1.0), proportional(1.0));
    const ControlOutput& o = ctl.step({0.0, 0.0}, {200e-6, -300e-6});
    // docs/theory.md: with qd = 0, q = W^-1 Jm^T (Jm W^-1 Jm^T)^-1 vmd, W = W1^T W1.
    const Matrix6 winv = (w1.transpose() * w1).inverse();
    const Vector6 ref =
        winv * Jm.transpose() * (Jm * winv * Jm.transpose()).inverse() * Vector2(200e-6, -300e-6);
    EXPECT_LT((o.strut_request - ref).norm(), 1e-12 * ref.norm());
  }
}

TEST(PointingController, JointTargetFollowsClosedFormForIdentityWeight) {
  // W1 = I, W2 = 0: q = Jm+ vmd + (I - Jm+ Jm) qd.
  const Matrix26 Jm = jm();
  const Eigen::Matrix<double, 6, 2> pinv = Jm.transpose() * (Jm * Jm.transpose()).inverse();
  PointingController ctl(ControllerParameters{}, proportional(1.0), proportional(1.0));
  Vector6 dld;
  dld << 10e-6, -20e-6, 5e-6, 0, 15e-6, -7e-6;
  ASSERT_EQ(ctl.set_joint_target(dld), Status::ok);
  const ControlOutput& o = ctl.step({0.0, 0.0}, {50e-6, 60e-6});
  const Vector6 ref = pinv * Vector2(50e-6, 60e-6) + (Matrix6::Identity() - pinv * Jm) * dld;
  EXPECT_LT((o.strut_request - ref).norm(), 1e-12 * ref.norm());
  Vector6 bad = dld;
  bad(4) = kNaN;
  EXPECT_EQ(ctl.set_joint_target(bad), Status::non_finite_input);
  EXPECT_EQ(ctl.joint_target(), dld);
  Vector4 bad4 = Vector4::Zero();
  bad4(1) = kNaN;
  EXPECT_EQ(ctl.set_secondary_target(bad4), Status::non_finite_input);
  EXPECT_EQ(ctl.secondary_target(), Vector4::Zero());
}

TEST(PointingController, RunsTheCompensatorsOnTheErrors) {
  PointingController ctl(ControllerParameters{}, dynamic(), dynamic());
  PointingCompensator ra = dynamic(), rb = dynamic();
  for (int k = 0; k < 200; ++k) {
    const PointingAngles meas{1e-6 * std::sin(0.1 * k), -2e-6 * std::cos(0.07 * k)};
    const PointingAngles cmd{5e-6, -3e-6};
    const ControlOutput& o = ctl.step(meas, cmd);
    EXPECT_DOUBLE_EQ(o.mdof_command(0), ra.step(cmd.alpha - meas.alpha)) << k;
    EXPECT_DOUBLE_EQ(o.mdof_command(1), rb.step(cmd.beta - meas.beta)) << k;
  }
}

TEST(PointingController, SwapCompensatorsIsBumplessThenRunsTheNewDynamics) {
  // The reference: a compensator of the new design initialised by hand the same way (its
  // next output = the old one's last output), stepped on the same errors.
  PointingController ctl(ControllerParameters{}, dynamic(), dynamic());
  const PointingAngles cmd{5e-6, -3e-6};
  for (int k = 0; k < 100; ++k) ctl.step({1e-6 * std::sin(0.1 * k), 0.5e-6 * k * 1e-2}, cmd);
  const double ua = ctl.g_alpha().last_output(), ub = ctl.g_beta().last_output();
  const DacCommand before = ctl.last().dac;
  const PointingCompensator slow = proportional(0.5);
  const PointingAngles meas{0.9e-6, 0.4e-6};
  ASSERT_EQ(ctl.swap_compensators(slow, slow, meas, cmd), Status::ok);
  const ControlOutput& o = ctl.step(meas, cmd);
  EXPECT_NEAR(o.mdof_command(0), ua, 1e-15);  // no jump
  EXPECT_NEAR(o.mdof_command(1), ub, 1e-15);
  for (int i = 0; i < 6; ++i)
    EXPECT_NEAR(o.dac[static_cast<std::size_t>(i)], before[static_cast<std::size_t>(i)], 2) << i;
  PointingCompensator ra = slow, rb = slow;
  ASSERT_EQ(ra.initialize(ua, cmd.alpha - meas.alpha), Status::ok);
  ASSERT_EQ(rb.initialize(ub, cmd.beta - meas.beta), Status::ok);
  (void)ra.step(cmd.alpha - meas.alpha);
  (void)rb.step(cmd.beta - meas.beta);
  for (int k = 0; k < 50; ++k) {
    const PointingAngles m{1e-6 * std::cos(0.2 * k), -1e-6};
    const ControlOutput& ok = ctl.step(m, cmd);
    EXPECT_DOUBLE_EQ(ok.mdof_command(0), ra.step(cmd.alpha - m.alpha)) << k;
    EXPECT_DOUBLE_EQ(ok.mdof_command(1), rb.step(cmd.beta - m.beta)) << k;
  }
  // A bad angle changes nothing.
  const double last = ctl.g_alpha().last_output();
  EXPECT_EQ(ctl.swap_compensators(dynamic(), dynamic(), {kNaN, 0.0}, cmd),
            Status::non_finite_input);
  EXPECT_EQ(ctl.g_alpha().last_output(), last);
}

TEST(PointingController, NonFiniteInputChangesNothing) {
  PointingController a(ControllerParameters{}, dynamic(), dynamic());
  PointingController b(ControllerParameters{}, dynamic(), dynamic());
  for (int k = 0; k < 10; ++k) {
    a.step({0.0, 0.0}, {10e-6, 5e-6});
    b.step({0.0, 0.0}, {10e-6, 5e-6});
  }
  const DacCommand before = a.last().dac;
  for (const PointingAngles& m : {PointingAngles{kNaN, 0.0}, PointingAngles{0.0, kNaN}}) {
    const ControlOutput& o = a.step(m, {10e-6, 5e-6});
    EXPECT_EQ(o.status, Status::non_finite_input);
    EXPECT_EQ(o.dac, before);
  }
  EXPECT_EQ(a.step({0.0, 0.0}, {std::numeric_limits<double>::infinity(), 0.0}).status,
            Status::non_finite_input);
  // Continues exactly like the controller that never saw the bad samples.
  for (int k = 0; k < 10; ++k) {
    const ControlOutput oa = a.step({1e-6, 0.0}, {10e-6, 5e-6});
    const ControlOutput& ob = b.step({1e-6, 0.0}, {10e-6, 5e-6});
    EXPECT_EQ(oa.dac, ob.dac);
    EXPECT_EQ(oa.mdof_command, ob.mdof_command);
  }
}

TEST(PointingController, SetWeightsBetweenCyclesAndRejectsSingular) {
  PointingController ctl(ControllerParameters{}, proportional(1.0), proportional(1.0));
  const ControlOutput wa = ctl.step({0.0, 0.0}, {300e-6, 0.0});
  ASSERT_EQ(ctl.set_weights(diag6(2, 1, 2, 1, 2, 1), Matrix4::Zero()), Status::ok);
  const ControlOutput wb = ctl.step({0.0, 0.0}, {300e-6, 0.0});
  // Heavier weight on struts 1, 3, 5: their share of the motion shrinks.
  double odd_a = 0, odd_b = 0, even_a = 0, even_b = 0;
  for (int i = 0; i < 6; i += 2) {
    odd_a += wa.strut_request(i) * wa.strut_request(i);
    odd_b += wb.strut_request(i) * wb.strut_request(i);
    even_a += wa.strut_request(i + 1) * wa.strut_request(i + 1);
    even_b += wb.strut_request(i + 1) * wb.strut_request(i + 1);
  }
  EXPECT_LT(odd_b, odd_a);
  EXPECT_GT(even_b, even_a);
  Matrix6 singular = Matrix6::Identity();
  singular(3, 3) = 0.0;
  EXPECT_EQ(ctl.set_weights(singular, Matrix4::Zero()), Status::singular_weight);
  EXPECT_EQ(ctl.set_weights(Matrix6::Zero(), Matrix4::Zero()), Status::all_weights_zero);
  EXPECT_EQ(ctl.mapping().joint_weight(), diag6(2, 1, 2, 1, 2, 1));  // kept
  const ControlOutput again = ctl.step({0.0, 0.0}, {300e-6, 0.0});
  EXPECT_EQ(again.strut_request, wb.strut_request);
}

TEST(PointingController, ResetAndSafeOutput) {
  PointingController ctl(ControllerParameters{}, dynamic(), dynamic());
  for (int k = 0; k < 50; ++k) ctl.step({0.0, 0.0}, {10e-6, -5e-6});
  EXPECT_NE(ctl.last().dac, DacCommand{});
  ctl.reset();
  EXPECT_EQ(ctl.last().dac, DacCommand{});
  PointingController fresh(ControllerParameters{}, dynamic(), dynamic());
  for (int k = 0; k < 20; ++k) {
    const ControlOutput a = ctl.step({1e-6, 2e-6}, {10e-6, -5e-6});
    EXPECT_EQ(a.dac, fresh.step({1e-6, 2e-6}, {10e-6, -5e-6}).dac);
  }
  constexpr DacCommand safe = PointingController::safe_output();
  for (std::int16_t w : safe) EXPECT_EQ(w, 0);
}

TEST(PointingController, ConstructionValidatesNamingTheParameter) {
  const auto expect_throw = [](const ControllerParameters& p, const PointingCompensator& a,
                               const PointingCompensator& b, const char* what) {
    try {
      PointingController c(p, a, b);
      ADD_FAILURE() << "no exception for " << what;
    } catch (const primap::invalid_argument& e) {
      EXPECT_THAT(e.what(), HasSubstr(what));
    }
  };
  const PointingCompensator g = proportional(1.0);
  ControllerParameters p;
  p.actuator.strut_stiffness_n_per_m = 0.0;
  expect_throw(p, g, g, "strut_stiffness_n_per_m");
  p = ControllerParameters{};
  p.actuator.coil_force_constant_n_per_a = kNaN;
  expect_throw(p, g, g, "coil_force_constant_n_per_a");
  p = ControllerParameters{};
  p.actuator.dac_full_scale_counts = 40000;
  expect_throw(p, g, g, "dac_full_scale_counts");
  p = ControllerParameters{};
  p.actuator.stroke_m = -1.0;
  expect_throw(p, g, g, "stroke_m");
  expect_throw(ControllerParameters{}, PointingCompensator{}, g, "g_alpha");
  expect_throw(ControllerParameters{}, g, PointingCompensator{}, "g_beta");
  expect_throw(ControllerParameters{}, g,
               PointingCompensator::from_discrete({DiscreteSection{}}, 1.0, 1000.0),
               "same sample rate");
  p = ControllerParameters{};
  p.joint_weight(2, 2) = 0.0;  // singular W1 with W2 = 0
  expect_throw(p, g, g, "W1");
}

// ---- bounded mapping in the loop
// ---------------------------------------

/// The largest s in [0, 1] with s u = Jm dl for some |dl_i| <= L, by the hexapod's structure
/// (independent of the bounded mapping's LP): the columns of Jm come in antiparallel pairs
/// (1-4, 2-5, 3-6), so Jm dl = C w with C = Jm[:, 0:3] and w_j = dl_j - dl_{j+3} in [-2L, 2L];
/// w = s C+ u + t n (n spanning null(C)), and a t exists iff the intervals of t meet.
double reference_scale(const Matrix26& Jm, const Vector2& u, double L) {
  const Eigen::Matrix<double, 2, 3> C = Jm.leftCols<3>();
  const Eigen::Vector3d a = C.transpose() * (C * C.transpose()).inverse() * u;
  const Eigen::Vector3d n = C.row(0).transpose().cross(C.row(1).transpose()).normalized();
  const auto feasible = [&](double s) {
    double lo = -1e300, hi = 1e300;
    for (int j = 0; j < 3; ++j) {
      const double t1 = (-2 * L - s * a(j)) / n(j), t2 = (2 * L - s * a(j)) / n(j);
      lo = std::max(lo, std::min(t1, t2));
      hi = std::min(hi, std::max(t1, t2));
    }
    return lo <= hi;
  };
  if (feasible(1.0)) return 1.0;
  double lo = 0.0, hi = 1.0;
  for (int i = 0; i < 200; ++i) (feasible(0.5 * (lo + hi)) ? lo : hi) = 0.5 * (lo + hi);
  return lo;
}

TEST(PointingControllerBounded, MeetsExactlyADemandThePlainMappingClips) {
  const Matrix26 Jm = jm();
  for (int p = 0; p < 3; ++p) {  // the antiparallel pairs reference_scale relies on
    ASSERT_LT((Jm.col(p) + Jm.col(p + 3)).norm(), 1e-12 * Jm.col(p).norm()) << p;
  }
  ControllerParameters plain_p;
  plain_p.joint_weight = diag6(2, 1, 2, 1, 2, 1);  // Wb: the plain mapping loads struts 2, 4, 6
  ControllerParameters bounded_p = plain_p;
  bounded_p.bounded_mapping = true;
  const double L = bounded_p.strut_limit_m();
  EXPECT_NEAR(L, 32766.0 / 52427200.0, 1e-15);  // the DAC range less one count (below the stroke)
  int demands = 0;
  for (double phase = 0.0; phase < 6.28; phase += 0.25) {
    const Vector2 u = 3.5e-3 * Vector2(std::cos(phase), std::sin(phase));
    PointingController plain(plain_p, proportional(1.0), proportional(1.0));
    const ControlOutput& op = plain.step({0.0, 0.0}, {u(0), u(1)});
    ASSERT_NE(op.dac_saturated, 0) << phase;                       // the plain mapping clips ...
    ASSERT_GT((Jm * op.strut_command - u).norm(), 1e-6) << phase;  // ... and misses the demand
    ASSERT_EQ(reference_scale(Jm, u, L), 1.0) << phase;            // the box admits it
    PointingController bounded(bounded_p, proportional(1.0), proportional(1.0));
    const ControlOutput& o = bounded.step({0.0, 0.0}, {u(0), u(1)});
    EXPECT_EQ(o.status, Status::ok) << phase;
    EXPECT_EQ(o.dac_saturated, 0) << phase;
    EXPECT_EQ(o.stroke_limited, 0) << phase;
    EXPECT_EQ(o.major_scale, 1.0) << phase;
    EXPECT_EQ(o.strut_command, o.strut_request) << phase;
    EXPECT_LE(o.strut_request.cwiseAbs().maxCoeff(), L) << phase;
    const Vector2 met = Jm * o.strut_request;  // Jm dl = dxm to round-off
    EXPECT_LT((met - o.mdof_command).norm(), 1e-14 * u.norm()) << phase;
    // The words encode dl to half a count.
    for (int i = 0; i < 6; ++i) {
      EXPECT_LE(std::abs(o.dac[i] - o.strut_request(i) * 52427200.0), 0.5)
          << phase << " strut " << i + 1;
      EXPECT_LT(std::abs(o.dac[i]), 32767) << phase;
    }
    ++demands;
  }
  EXPECT_EQ(demands, 26);
}

TEST(PointingControllerBounded, InfeasibleDemandIsScaledAlongItselfAndHoldsTheCompensators) {
  const Matrix26 Jm = jm();
  ControllerParameters p;
  p.bounded_mapping = true;
  const double L = p.strut_limit_m();
  for (double phase = 0.0; phase < 6.28; phase += 0.5) {
    const Vector2 u = 8e-3 * Vector2(std::cos(phase), std::sin(phase));  // beyond the box's reach
    PointingController ctl(p, proportional(1.0), proportional(1.0));
    const ControlOutput& o = ctl.step({0.0, 0.0}, {u(0), u(1)});
    const double s_ref = reference_scale(Jm, u, L);
    ASSERT_LT(s_ref, 1.0);
    EXPECT_EQ(o.status, Status::saturated) << phase;  // a limit acted, output valid
    EXPECT_LT(o.major_scale, 1.0) << phase;
    EXPECT_NEAR(o.major_scale, s_ref, 1e-12) << phase;
    EXPECT_EQ(o.dac_saturated, 0) << phase;
    EXPECT_EQ(o.stroke_limited, 0) << phase;
    EXPECT_LE(o.strut_request.cwiseAbs().maxCoeff(), L) << phase;
    EXPECT_NEAR(o.strut_request.cwiseAbs().maxCoeff(), L, 1e-15) << phase;  // some strut at the box
    const Vector2 met = Jm * o.strut_request;  // Jm dl = s dxm: shortened, not bent
    EXPECT_LT((met - o.major_scale * o.mdof_command).norm(), 1e-14 * u.norm()) << phase;
  }
  // Scaled cycles hold the compensator states (no windup): the same error gives the same output
  // again, where the plain loop's integrators keep growing.
  ControllerParameters plain_p;
  PointingController bounded(p, dynamic(), dynamic()), plain(plain_p, dynamic(), dynamic());
  const PointingAngles far{8e-3, 0.0};
  for (int k = 0; k < 20; ++k) {
    bounded.step({0.0, 0.0}, far);
    plain.step({0.0, 0.0}, far);
  }
  const ControlOutput b1 = bounded.step({0.0, 0.0}, far);
  const ControlOutput b2 = bounded.step({0.0, 0.0}, far);
  ASSERT_LT(b1.major_scale, 1.0);
  EXPECT_EQ(b2.mdof_command, b1.mdof_command);
  const ControlOutput p1 = plain.step({0.0, 0.0}, far);
  const ControlOutput p2 = plain.step({0.0, 0.0}, far);
  EXPECT_GT(p2.mdof_command(0), p1.mdof_command(0));
}

TEST(PointingControllerBounded, LockedStrutsGetZero) {
  const Matrix26 Jm = jm();
  for (int bounded = 0; bounded < 2; ++bounded) {
    for (int strut = 0; strut < 6; ++strut) {
      ControllerParameters p;
      p.bounded_mapping = bounded != 0;
      PointingController ctl(p, proportional(1.0), proportional(1.0));
      ASSERT_EQ(ctl.lock_struts(static_cast<primap::JointMask>(1u << strut)), Status::ok);
      EXPECT_EQ(ctl.locked_struts(), 1u << strut);
      // A feasible demand: exact on the other five; then one beyond the box: scaled (bounded).
      for (const Vector2& u : {Vector2(300e-6, -200e-6), Vector2(6e-3, 4e-3)}) {
        const ControlOutput& o = ctl.step({0.0, 0.0}, {u(0), u(1)});
        EXPECT_EQ(o.strut_request(strut), 0.0) << bounded << strut;
        EXPECT_EQ(o.strut_command(strut), 0.0) << bounded << strut;
        EXPECT_EQ(o.dac[static_cast<std::size_t>(strut)], 0) << bounded << strut;
        if (u.norm() < 1e-3 || bounded) {
          const Vector2 met = Jm * o.strut_request;
          EXPECT_LT((met - o.major_scale * o.mdof_command).norm(), 1e-14 * u.norm())
              << bounded << strut;
          EXPECT_EQ(o.dac_saturated, 0) << bounded << strut;
        }
        if (bounded && u.norm() > 1e-3) {
          EXPECT_LT(o.major_scale, 1.0) << strut;
        }
        if (u.norm() < 1e-3) {
          EXPECT_EQ(o.major_scale, 1.0) << bounded << strut;
        }
      }
    }
  }
  // Unlocking restores the six-strut solution; a mask above strut 6 changes nothing.
  ControllerParameters p;
  p.bounded_mapping = true;
  PointingController ctl(p, proportional(1.0), proportional(1.0)),
      ref(p, proportional(1.0), proportional(1.0));
  ASSERT_EQ(ctl.lock_struts(0x4), Status::ok);
  EXPECT_EQ(ctl.lock_struts(0x40), Status::out_of_range);
  EXPECT_EQ(ctl.locked_struts(), 0x4u);
  ASSERT_EQ(ctl.lock_struts(0), Status::ok);
  EXPECT_EQ(ctl.step({0.0, 0.0}, {300e-6, -200e-6}).dac,
            ref.step({0.0, 0.0}, {300e-6, -200e-6}).dac);
}

TEST(PointingControllerBounded, StepAndLockDoNotAllocate) {
  ControllerParameters p;
  p.bounded_mapping = true;
  PointingController ctl(p, dynamic(), dynamic());
  primap_test::AllocationCounter counter;
  for (int k = 0; k < 300; ++k) {
    ctl.step({0.0, 0.0}, {k < 150 ? 2e-4 : 8e-3, 1e-4});  // fast path, then scaled
    if (k == 100) (void)ctl.lock_struts(0x4);
    if (k == 200) (void)ctl.lock_struts(0);
  }
  PRIMAP_SKIP_WITHOUT_ALLOC_GUARD();
  EXPECT_EQ(counter.count(), 0);
}

TEST(PointingController, StepAndReconfigurationDoNotAllocate) {
  PointingController ctl(ControllerParameters{}, dynamic(), dynamic());
  const Matrix6 wb = diag6(2, 1, 2, 1, 2, 1), wc = diag6(1, 2, 1, 2, 1, 2);
  const Matrix4 w2 = Vector4(1, 2, 3, 4).asDiagonal();
  const PointingCompensator slow = proportional(0.5);  // built before the counter (it allocates)
  primap_test::AllocationCounter counter;
  for (int k = 0; k < 500; ++k) {
    ctl.step({1e-6 * k, -1e-6}, {2e-6, 3e-6});
    if (k == 100) (void)ctl.set_weights(wb, Matrix4::Zero());
    if (k == 200) (void)ctl.set_weights(wc, w2);
    if (k == 300) (void)ctl.set_secondary_target(Vector4::Constant(1e-6));
    if (k == 400) (void)ctl.set_joint_target(Vector6::Constant(1e-6));
    if (k == 450) (void)ctl.swap_compensators(slow, slow, {0, 0}, {0, 0});
  }
  ctl.reset();
  PRIMAP_SKIP_WITHOUT_ALLOC_GUARD();
  EXPECT_EQ(counter.count(), 0);
}

// ---- Three levels (controller.hpp, "Three levels") ---------------------------------------

/// The reference for levels = 3, solved directly: min ||W1 (dl - dld)||^2 subject to
/// J_{alpha,beta} dl = dxm and J_{tx,ty} dl = t (both levels feasible: J is nonsingular), as the
/// KKT system [W1'W1 Jh'; Jh 0] [dl; lambda] = [W1'W1 dld; (dxm, t)], with the struts of `locked`
/// fixed at 0 (their columns of Jh and rows/columns of W1'W1 dropped).
Vector6 three_level_reference(const Matrix6& J, const Matrix6& w1, const Vector2& dxm,
                              const Vector2& t, const Vector6& dld, unsigned locked = 0) {
  Eigen::Matrix<double, 4, 6> Jh;
  Jh << J.row(0), J.row(1), J.row(3), J.row(4);
  const Matrix6 H = w1.transpose() * w1;
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(10, 10);
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(10);
  K.topLeftCorner(6, 6) = H;
  K.topRightCorner(6, 4) = Jh.transpose();
  K.bottomLeftCorner(4, 6) = Jh;
  rhs.head(6) = H * dld;
  rhs.tail(4) << dxm, t;
  for (int i = 0; i < 6; ++i) {
    if ((locked >> i) & 1u) {  // dl_i = 0: replace its stationarity row by that constraint
      K.row(i).setZero();
      K(i, i) = 1.0;
      rhs(i) = 0.0;
      K.col(i).tail(4).setZero();
      K.block(6, i, 4, 1).setZero();
    }
  }
  return Eigen::FullPivLU<Eigen::MatrixXd>(K).solve(rhs).head(6);
}

TEST(PointingControllerThreeLevels, MatchesTheDirectLexicographicSolveAndHoldsTxTy) {
  const Matrix6 J = CubicHexapod{}.jacobian();
  Matrix6 nondiag = diag6(1.5, 1, 2, 0.7, 1.2, 3);
  nondiag(0, 3) = 0.4;
  for (const Matrix6& w1 : {Matrix6(Matrix6::Identity()), diag6(2, 1, 2, 1, 2, 1), nondiag}) {
    ControllerParameters p;
    p.joint_weight = w1;
    p.levels = 3;
    PointingController ctl(p, proportional(0.8), proportional(-1.3));
    ASSERT_NE(ctl.three_level_mapping(), nullptr);
    Vector6 dld;
    dld << 10e-6, -20e-6, 5e-6, 0, 15e-6, -7e-6;
    for (int withtargets = 0; withtargets < 2; ++withtargets) {
      const Vector4 dxs = withtargets ? Vector4(20e-6, 5e-6, -8e-6, 3e-6) : Vector4::Zero();
      ASSERT_EQ(ctl.set_secondary_target(dxs), Status::ok);
      ASSERT_EQ(ctl.set_joint_target(withtargets ? dld : Vector6::Zero()), Status::ok);
      const ControlOutput& o = ctl.step({30e-6, -10e-6}, {250e-6, 140e-6});
      ASSERT_EQ(o.status, Status::ok);
      const Vector6 ref = three_level_reference(J, w1, o.mdof_command, Vector2(dxs(1), dxs(2)),
                                                withtargets ? dld : Vector6::Zero());
      EXPECT_LT((o.strut_request - ref).norm(), 1e-10 * ref.norm());
      // Level 1 and level 2 exact to round-off.
      EXPECT_LT((J.topRows<2>() * o.strut_request - o.mdof_command).norm(), 1e-15);
      EXPECT_LT((J.middleRows<2>(3) * o.strut_request - Vector2(dxs(1), dxs(2))).norm(), 1e-15);
      ctl.reset();
    }
  }
}

TEST(PointingControllerThreeLevels, EqualsTheTaskStackOfTheSameThreeLevels) {
  // The same lexicographic problem solved by primap::TaskStack<6, 2, 2> (recursive null-space
  // projection, docs/task-stack.md): level 1 J_alpha,beta dl = dxm, level 2 J_tx,ty dl = t,
  // then ||W1 (dl - dld)||^2.
  const Matrix6 J = CubicHexapod{}.jacobian();
  Eigen::Matrix<double, 4, 6> Jh;
  Jh << J.row(0), J.row(1), J.row(3), J.row(4);
  Matrix6 nondiag = diag6(1.5, 1, 2, 0.7, 1.2, 3);
  nondiag(0, 3) = 0.4;
  for (const Matrix6& w1 : {diag6(2, 1, 2, 1, 2, 1), nondiag}) {
    ControllerParameters p;
    p.joint_weight = w1;
    p.levels = 3;
    PointingController ctl(p, proportional(0.8), proportional(-1.3));
    primap::TaskStack<6, 2, 2> ts(Jh, w1);
    Vector6 dld;
    dld << 10e-6, -20e-6, 5e-6, 0, 15e-6, -7e-6;
    ASSERT_EQ(ctl.set_secondary_target(Vector4(20e-6, 5e-6, -8e-6, 3e-6)), Status::ok);
    ASSERT_EQ(ctl.set_joint_target(dld), Status::ok);
    const ControlOutput& o = ctl.step({30e-6, -10e-6}, {250e-6, 140e-6});
    Vector4 v;
    v << o.mdof_command, 5e-6, -8e-6;
    Vector6 dl;
    primap::TaskStack<6, 2, 2>::Report rep;
    ASSERT_EQ(ts.map(v, dld, dl, rep), Status::ok);
    EXPECT_LT((o.strut_request - dl).norm(), 1e-10 * dl.norm());
  }
}

TEST(PointingControllerThreeLevels, CostsMoreWeightedInputThanTwoLevelsAndPointsTheSame) {
  // Level 3 minimises ||W1 dl|| over a smaller set than the two-level mapping does: never less
  // weighted norm, the same MDOF.
  ControllerParameters p;
  p.joint_weight = diag6(2, 1, 2, 1, 2, 1);
  PointingController two(p, proportional(1.0), proportional(1.0));
  p.levels = 3;
  PointingController three(p, proportional(1.0), proportional(1.0));
  for (int k = 0; k < 12; ++k) {
    const double a = 0.5 * k;
    const PointingAngles cmd{300e-6 * std::cos(a), 300e-6 * std::sin(a)};
    const Vector6 d2 = two.step({0.0, 0.0}, cmd).strut_request;
    const Vector6 d3 = three.step({0.0, 0.0}, cmd).strut_request;
    EXPECT_LT((jm() * (d3 - d2)).norm(), 1e-15);
    EXPECT_GE((p.joint_weight * d3).norm(), (p.joint_weight * d2).norm() * (1.0 - 1e-12));
    EXPECT_GT((CubicHexapod{}.jacobian().middleRows<2>(3) * d2).norm(),
              1e-6);  // 2 levels move tx, ty
  }
}

TEST(PointingControllerThreeLevels, LockedStrutGetsZeroAndTxTyStayHeld) {
  const Matrix6 J = CubicHexapod{}.jacobian();
  ControllerParameters p;
  p.joint_weight = diag6(2, 1, 2, 1, 2, 1);
  p.levels = 3;
  PointingController ctl(p, proportional(1.0), proportional(1.0));
  ASSERT_EQ(ctl.lock_struts(0x4), Status::ok);
  const ControlOutput& o = ctl.step({0.0, 0.0}, {200e-6, -100e-6});
  EXPECT_EQ(o.strut_request(2), 0.0);
  const Vector6 ref = three_level_reference(J, p.joint_weight, o.mdof_command, Vector2::Zero(),
                                            Vector6::Zero(), 0x4);
  EXPECT_LT((o.strut_request - ref).norm(), 1e-10 * ref.norm());
  EXPECT_LT((J.middleRows<2>(3) * o.strut_request).norm(), 1e-15);
}

TEST(PointingControllerThreeLevels, ConfigurationIsValidatedAndUnsupportedChangesRefused) {
  const auto throws_with = [](const ControllerParameters& p, const char* what) {
    try {
      PointingController c(p, proportional(1.0), proportional(1.0));
      ADD_FAILURE() << "no throw for " << what;
    } catch (const primap::invalid_argument& e) {
      EXPECT_THAT(e.what(), HasSubstr(what));
    }
  };
  ControllerParameters p;
  p.levels = 4;
  throws_with(p, "levels must be 2 or 3, got 4");
  p.levels = 3;
  p.bounded_mapping = true;
  throws_with(p, "levels = 3 needs bounded_mapping = false");
  p.bounded_mapping = false;
  p.secondary_weight = Matrix4::Identity();
  throws_with(p, "levels = 3 needs secondary_weight = 0");
  p.secondary_weight.setZero();
  PointingController ctl(p, proportional(1.0), proportional(1.0));
  const Vector6 before = ctl.step({0.0, 0.0}, {100e-6, 50e-6}).strut_request;
  // W2 != 0 is refused, and so are weight transitions; the mapping is unchanged.
  EXPECT_EQ(ctl.set_weights(diag6(2, 1, 2, 1, 2, 1), Matrix4::Identity()), Status::out_of_range);
  EXPECT_EQ(ctl.begin_weight_transition(ctl.mapping(), 10), Status::out_of_range);
  ctl.reset();
  EXPECT_EQ(ctl.step({0.0, 0.0}, {100e-6, 50e-6}).strut_request, before);
  // A new W1 applies to the three-level mapping.
  ASSERT_EQ(ctl.set_weights(diag6(2, 1, 2, 1, 2, 1), Matrix4::Zero()), Status::ok);
  ctl.reset();
  const ControlOutput& o = ctl.step({0.0, 0.0}, {100e-6, 50e-6});
  const Vector6 ref = three_level_reference(CubicHexapod{}.jacobian(), diag6(2, 1, 2, 1, 2, 1),
                                            o.mdof_command, Vector2::Zero(), Vector6::Zero());
  EXPECT_LT((o.strut_request - ref).norm(), 1e-10 * ref.norm());
}

TEST(PointingControllerThreeLevels, StepAndReconfigurationDoNotAllocate) {
  ControllerParameters p;
  p.levels = 3;
  PointingController ctl(p, dynamic(), dynamic());
  primap_test::AllocationCounter counter;
  for (int k = 0; k < 300; ++k) {
    ctl.step({1e-6 * k, -1e-6}, {2e-6, 3e-6});
    if (k == 100) (void)ctl.set_weights(diag6(2, 1, 2, 1, 2, 1), Matrix4::Zero());
    if (k == 150) (void)ctl.lock_struts(0x2);
    if (k == 200) (void)ctl.set_secondary_target(Vector4::Constant(1e-6));
  }
  PRIMAP_SKIP_WITHOUT_ALLOC_GUARD();
  EXPECT_EQ(counter.count(), 0);
}

}  // namespace
