/// \file test_controller_setup.cpp
/// The daemon's controller set-up (src/rt_loop/controller_setup.cpp): the controller built from
/// the configuration is, cycle for cycle, the one built directly from
/// include/primap/control/design.hpp for the named compensator at the configured rate, with W1 =
/// diag(--weights); a configuration the design rejects fails naming the daemon's keys.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "config.hpp"
#include "controller_setup.hpp"
#include "primap/control/design.hpp"
#include "primap/control/experiment_weights.hpp"
#include "primap/hexapod/cubic_hexapod.hpp"
#include "primap/sim/plant.hpp"

namespace {

using primap::ControlOutput;
using primap::PointingController;
using primap::PointingLoop;
using Pointing = primap::PointingAngles;
using ::testing::HasSubstr;

primap::daemon::DaemonConfig parse(std::vector<std::string> args) {
  args.insert(args.begin(), {"--bus", "udp:1"});
  return primap::daemon::parse_daemon_config(args);
}

PointingLoop design_for(const std::string& compensator, double rate_hz) {
  primap::PlantParameters plant;
  plant.loop_rate_hz = rate_hz;
  return compensator == "low-rate"
             ? primap::design_pointing_loop(plant, primap::low_rate_pointing_loop_design(plant))
             : primap::design_pointing_loop(plant);
}

PointingController direct(const std::string& compensator, double rate_hz,
                          const Eigen::Matrix<double, 6, 6>& w1) {
  const PointingLoop loop = design_for(compensator, rate_hz);
  primap::ControllerParameters p = loop.controller;
  p.joint_weight = w1;
  return PointingController(p, loop.g_alpha, loop.g_beta);
}

// Runs both controllers on the same seeded measurements (+/- 40 urad around a slow circle) and
// returns the largest difference of their DAC words; `steps` cycles.
int max_dac_difference(PointingController& a, PointingController& b, int steps, unsigned seed,
                       double* largest_word = nullptr) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-40e-6, 40e-6);
  int worst = 0;
  double largest = 0.0;
  for (int k = 0; k < steps; ++k) {
    const double t = 1e-3 * k;
    const Pointing command{100e-6 * std::cos(t), 100e-6 * std::sin(t)};
    const Pointing measured{command.alpha + u(rng), command.beta + u(rng)};
    const ControlOutput oa = a.step(measured, command);
    const ControlOutput ob = b.step(measured, command);
    EXPECT_EQ(oa.status, ob.status) << "cycle " << k;
    for (std::size_t i = 0; i < 6; ++i) {
      worst = std::max(worst, std::abs(int{oa.dac[i]} - int{ob.dac[i]}));
      largest = std::max(largest, std::fabs(static_cast<double>(oa.dac[i])));
    }
  }
  if (largest_word != nullptr) *largest_word = largest;
  return worst;
}

TEST(ControllerSetup, EachCompensatorNameIsItsDesignAtTheConfiguredRate) {
  struct Case {
    std::string name;
    double rate_hz;
  };
  for (const Case& c : {Case{"default", 2000.0}, Case{"default", 1000.0}, Case{"low-rate", 200.0},
                        Case{"low-rate", 500.0}}) {
    const auto cfg = parse({"--rate", std::to_string(c.rate_hz), "--compensator", c.name});
    auto built = primap::daemon::make_pointing_controller(cfg);
    PointingController ref = direct(c.name, c.rate_hz, Eigen::Matrix<double, 6, 6>::Identity());
    double largest = 0.0;
    EXPECT_EQ(max_dac_difference(*built, ref, 2000, 7, &largest), 0)
        << c.name << " at " << c.rate_hz;
    EXPECT_GT(largest, 100.0) << "the sequence must drive the DACs (" << c.name << ")";
  }
}

TEST(ControllerSetup, TheNamesGiveDifferentControllers) {
  // At 500 Hz both designs exist; the same inputs must give different outputs.
  auto d = primap::daemon::make_pointing_controller(
      parse({"--rate", "500", "--compensator", "default"}));
  auto l = primap::daemon::make_pointing_controller(
      parse({"--rate", "500", "--compensator", "low-rate"}));
  EXPECT_GT(max_dac_difference(*d, *l, 500, 11), 100);
  // And the rate matters: the default design at 1 kHz is not the one at 2 kHz.
  auto d1 = primap::daemon::make_pointing_controller(parse({"--rate", "1000"}));
  auto d2 = primap::daemon::make_pointing_controller(parse({"--rate", "2000"}));
  EXPECT_GT(max_dac_difference(*d1, *d2, 500, 13), 0);
}

TEST(ControllerSetup, WeightsBecomeTheJointWeightOfTheMapping) {
  for (const primap::ExperimentWeighting w : primap::kExperimentWeightings) {
    auto built =
        primap::daemon::make_pointing_controller(parse({"--weights", primap::to_string(w)}));
    PointingController ref = direct("default", 2000.0, primap::experiment_weight(w));
    EXPECT_EQ(max_dac_difference(*built, ref, 1000, 3), 0) << primap::to_string(w);
  }
  // A custom diagonal, and Wb really differs from Wa.
  auto custom = primap::daemon::make_pointing_controller(parse({"--weights", "1,2,3,4,5,6"}));
  Eigen::Matrix<double, 6, 1> d;
  d << 1, 2, 3, 4, 5, 6;
  PointingController ref = direct("default", 2000.0, d.asDiagonal());
  EXPECT_EQ(max_dac_difference(*custom, ref, 1000, 5), 0);
  auto wa = primap::daemon::make_pointing_controller(parse({"--weights", "Wa"}));
  auto wb = primap::daemon::make_pointing_controller(parse({"--weights", "Wb"}));
  EXPECT_GT(max_dac_difference(*wa, *wb, 1000, 9), 100);
}

TEST(ControllerSetup, ARejectedDesignNamesTheDaemonsKeys) {
  // 20 Hz: the default design's 30 Hz crossover lies above the Nyquist frequency.
  const auto cfg = parse({"--rate", "20", "--weights", "Wc"});
  try {
    primap::daemon::make_pointing_controller(cfg);
    FAIL() << "the default design at 20 Hz must be rejected";
  } catch (const primap::invalid_argument& e) {
    const std::string m = e.what();
    EXPECT_THAT(m, HasSubstr("--rate = '20', --weights = 'Wc', --compensator = 'default'"));
    EXPECT_THAT(m, HasSubstr("no pointing controller for this configuration"));
    EXPECT_THAT(m, HasSubstr("PointingLoopDesign"));  // the design's own reason follows
  }
}

TEST(ControllerSetup, ThreeLevelsHoldTheImagePlaneInEveryMappedCommand) {
  // --levels 3: the controller maps with alpha, beta > tx, ty = 0 > W1. Every cycle's strut
  // request keeps J_tx,ty dl = 0 to round-off and J_alpha,beta dl = the MDOF command; the
  // two-level controller of the same configuration moves tx, ty; both are the directly built
  // controllers (levels 2 and 3) cycle for cycle.
  const Eigen::Matrix<double, 6, 6> J = primap::CubicHexapod{}.jacobian();
  auto three =
      primap::daemon::make_pointing_controller(parse({"--weights", "Wb", "--levels", "3"}));
  auto two = primap::daemon::make_pointing_controller(parse({"--weights", "Wb"}));
  ASSERT_NE(three->three_level_mapping(), nullptr);
  EXPECT_EQ(two->three_level_mapping(), nullptr);
  const PointingLoop loop = design_for("default", 2000.0);
  primap::ControllerParameters p = loop.controller;
  p.joint_weight = primap::experiment_weight(primap::ExperimentWeighting::Wb);
  p.levels = 3;
  PointingController ref(p, loop.g_alpha, loop.g_beta);
  double two_txty = 0.0;
  for (int k = 0; k < 1000; ++k) {
    const double t = 1e-3 * k;
    const Pointing command{300e-6 * std::cos(t), 300e-6 * std::sin(t)};
    const Pointing measured{command.alpha + 20e-6 * std::sin(7 * t), command.beta};
    const ControlOutput o3 = three->step(measured, command);
    const ControlOutput o2 = two->step(measured, command);
    const ControlOutput orf = ref.step(measured, command);
    ASSERT_EQ(o3.status, primap::Status::ok) << k;
    EXPECT_LT((J.middleRows<2>(3) * o3.strut_request).cwiseAbs().maxCoeff(), 1e-15) << k;
    EXPECT_LT((J.topRows<2>() * o3.strut_request - o3.mdof_command).cwiseAbs().maxCoeff(), 1e-15)
        << k;
    EXPECT_EQ(o3.dac, orf.dac) << k;
    two_txty = std::max(two_txty, (J.middleRows<2>(3) * o2.strut_request).cwiseAbs().maxCoeff());
  }
  EXPECT_GT(two_txty, 1e-6);
  // The start-up checks pass with three levels, and the reach is the three-level gain's.
  const primap::daemon::ControllerSetup s =
      primap::daemon::setup_pointing_controller(parse({"--weights", "Wb", "--levels", "3"}));
  const primap::daemon::ControllerSetup s2 =
      primap::daemon::setup_pointing_controller(parse({"--weights", "Wb"}));
  EXPECT_LT(s.analysis.spectral_radius, 1.0);
  const Eigen::Matrix<double, 6, 2> gh =
      s.controller->three_level_mapping()->major_gain().leftCols<2>();
  double worst = 0;
  for (int i = 0; i < 6; ++i) worst = std::max(worst, std::abs(gh(i, 0)) + std::abs(gh(i, 1)));
  EXPECT_NEAR(s.command_reach_rad,
              std::min(s.controller->parameters().strut_limit_m() / worst, 5e-3), 1e-15);
  EXPECT_NE(s.command_reach_rad, s2.command_reach_rad);
}

}  // namespace
