/// \file controller_setup.cpp
/// See controller_setup.hpp.

#include "controller_setup.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "calibration.hpp"
#include "primap/control/design.hpp"
#include "primap/control/loop_analysis.hpp"
#include "primap/model/linear_plant.hpp"
#include "primap_support/format.hpp"

namespace primap {
// This file names the bus, message, support and lock-free buffer components unqualified
// (headers qualify them).
namespace bus {}
namespace msg {}
namespace support {}
namespace rt {}
namespace daemon {
using namespace primap::bus;
using namespace primap::msg;
using namespace primap::support;
using namespace primap::rt;
namespace {

PointingLoop design_for(const DaemonConfig& cfg, LinearPlantParameters& plant) {
  plant.loop_rate_hz = cfg.rate_hz;
  return design_pointing_loop(plant, pointing_loop_design_of(cfg.compensator_choice, plant));
}

ControllerParameters parameters_for(const DaemonConfig& cfg, const PointingLoop& loop) {
  ControllerParameters params = loop.controller;
  Eigen::Matrix<double, 6, 1> w;
  for (int i = 0; i < 6; ++i) w(i) = cfg.weights[static_cast<std::size_t>(i)];
  params.joint_weight = w.asDiagonal();
  params.levels = cfg.levels;  // 3: ControllerParameters::levels (controller.hpp, "Three levels")
  if (!cfg.jacobian_file.empty()) {
    // The calibrated pointing rows (docs/calibration.md); the secondary rows stay nominal.
    params.jacobian.topRows<2>() =
        load_jacobian_file(cfg.jacobian_file, params.jacobian.topRows<2>());
  }
  return params;
}

std::string keys(const DaemonConfig& cfg) {
  return "--rate = '" + format_number(cfg.rate_hz) + "', --weights = '" + cfg.weights_name +
         "', --compensator = '" + cfg.compensator + "', --levels = '" + std::to_string(cfg.levels) +
         "'";
}

/// The gain from the MDOF command to the strut displacements of `c`'s mapping: Gm of the
/// two-level mapping, or with three levels the (alpha, beta) columns of the three-level gain
/// (tx = ty = 0 held).
Eigen::Matrix<double, 6, 2> mdof_gain(const PointingController& c) {
  const PointingThreeLevelMapping* three = c.three_level_mapping();
  if (three != nullptr) return three->major_gain().leftCols<2>();
  return c.mapping().major_gain();
}

}  // namespace

std::unique_ptr<PointingController> make_pointing_controller(const DaemonConfig& cfg) {
  // The compensators are designed for the rig model's plant (the simulator runs the same
  // model); only the loop rate comes from the daemon's configuration.
  // Errors are re-thrown naming the daemon's keys that fed the design.
  try {
    LinearPlantParameters plant;
    const PointingLoop loop = design_for(cfg, plant);
    return std::make_unique<PointingController>(parameters_for(cfg, loop), loop.g_alpha,
                                                loop.g_beta);
  } catch (const invalid_argument& e) {
    throw invalid_argument(keys(cfg) +
                           ": no pointing controller for this configuration: " + e.what());
  }
}

PointingLoop timing_fallback_loop(const DaemonConfig& cfg) {
  LinearPlantParameters plant;
  plant.loop_rate_hz = cfg.rate_hz;
  PointingLoop loop;
  try {
    loop = design_pointing_loop(plant, low_rate_pointing_loop_design(plant));
  } catch (const invalid_argument& e) {
    throw invalid_argument(keys(cfg) +
                           ", --timing-fallback = 'on': no fallback design: " + e.what());
  }
  plant.computation_delay_samples = LinearPlantParameters::kMaxComputationDelaySamples;
  Eigen::Matrix<double, 6, 1> w;
  for (int i = 0; i < 6; ++i) w(i) = cfg.weights[static_cast<std::size_t>(i)];
  // A coarser grid than the main check's (2000 points): this smooth 2.5 Hz loop needs no more,
  // and the start-up stays quick (under ThreadSanitizer the full grid took 1.5 s).
  const PointingLoopAnalysis a = analyze_pointing_loop(plant, loop, w.asDiagonal(), 2000);
  const double pm = std::min(a.alpha.phase_margin_deg, a.beta.phase_margin_deg);
  const double gm = std::min(a.alpha.gain_margin_db, a.beta.gain_margin_db);
  if (!(a.spectral_radius < 1.0) || !(pm >= cfg.min_phase_margin_deg) ||
      !(gm >= cfg.min_gain_margin_db)) {
    throw invalid_argument(keys(cfg) + ", --timing-fallback = 'on': the fallback design with " +
                           std::to_string(plant.computation_delay_samples) +
                           " samples of delay has spectral radius " +
                           format_number(a.spectral_radius) + ", phase margin " +
                           format_number(pm) + " deg, gain margin " + format_number(gm) +
                           " dB (required: < 1, >= --min-phase-margin-deg, >= "
                           "--min-gain-margin-db); use --timing-fallback off");
  }
  return loop;
}

PointingLoop timing_intermediate_loop(const DaemonConfig& cfg) {
  LinearPlantParameters plant;
  plant.loop_rate_hz = cfg.rate_hz;
  PointingLoop loop;
  try {
    loop = design_pointing_loop(plant, delay_tolerant_pointing_loop_design(cfg.rate_hz));
  } catch (const invalid_argument& e) {
    throw invalid_argument(keys(cfg) +
                           ", --timing-fallback = 'on': no intermediate design: " + e.what());
  }
  plant.computation_delay_samples = kTimingIntermediateDelaySamples;
  Eigen::Matrix<double, 6, 1> w;
  for (int i = 0; i < 6; ++i) w(i) = cfg.weights[static_cast<std::size_t>(i)];
  const PointingLoopAnalysis a = analyze_pointing_loop(plant, loop, w.asDiagonal(), 4000);
  const double pm = std::min(a.alpha.phase_margin_deg, a.beta.phase_margin_deg);
  const double gm = std::min(a.alpha.gain_margin_db, a.beta.gain_margin_db);
  if (!(a.spectral_radius < 1.0) || !(pm >= cfg.min_phase_margin_deg) ||
      !(gm >= cfg.min_gain_margin_db)) {
    throw invalid_argument(keys(cfg) + ", --timing-fallback = 'on': the intermediate design with " +
                           std::to_string(plant.computation_delay_samples) +
                           " samples of delay has spectral radius " +
                           format_number(a.spectral_radius) + ", phase margin " +
                           format_number(pm) + " deg, gain margin " + format_number(gm) +
                           " dB (required: < 1, >= --min-phase-margin-deg, >= "
                           "--min-gain-margin-db); use --timing-fallback off");
  }
  return loop;
}

ControllerSetup setup_pointing_controller(const DaemonConfig& cfg) {
  ControllerSetup s;
  s.controller = make_pointing_controller(cfg);
  // The loop check, with the delay the daemon really has.
  LinearPlantParameters plant;
  const PointingLoop loop = design_for(cfg, plant);
  plant.computation_delay_samples = cfg.loop_delay_samples;
  // Two levels: analyze_pointing_loop with the configured W1; three levels: the same analysis
  // with the three-level MDOF gain (the loop sees the plant through the mapping's gain).
  s.analysis = cfg.levels == 3
                   ? analyze_pointing_loop_with_gain(plant, loop, mdof_gain(*s.controller))
                   : analyze_pointing_loop(plant, loop, s.controller->mapping().joint_weight());
  const PointingLoopAnalysis& a = s.analysis;
  const double pm = std::min(a.alpha.phase_margin_deg, a.beta.phase_margin_deg);
  const double gm = std::min(a.alpha.gain_margin_db, a.beta.gain_margin_db);
  const bool stable = a.spectral_radius < 1.0;
  const bool pm_ok = std::isfinite(pm) && pm >= cfg.min_phase_margin_deg;
  const bool gm_ok = !std::isnan(gm) && gm >= cfg.min_gain_margin_db;
  if (!stable || !pm_ok || !gm_ok) {
    std::string why = keys(cfg) + " with " + std::to_string(cfg.loop_delay_samples) +
                      " samples of loop delay (--loop-delay-samples): ";
    if (!stable)
      why += "the closed loop is unstable (spectral radius " + format_number(a.spectral_radius, 5) +
             "); ";
    why += "phase margin " +
           (std::isfinite(pm) ? format_number(pm, 3) + " deg" : std::string("none")) +
           " (required >= " + format_number(cfg.min_phase_margin_deg) +
           " deg, --min-phase-margin-deg), gain margin " +
           (std::isfinite(gm) ? format_number(gm, 3) + " dB" : std::string("infinite")) +
           " (required >= " + format_number(cfg.min_gain_margin_db) +
           " dB, --min-gain-margin-db): refusing to drive the struts";
    if (cfg.compensator_choice == CompensatorChoice::standard && cfg.rate_hz < 1500.0) {
      why += "; below about 1.5 kHz use --compensator low-rate";
    }
    throw invalid_argument(why);
  }
  // The command's reach under these weights (and levels: with three, the (alpha, beta) columns
  // of the three-level gain, tx = ty = 0).
  const Eigen::Matrix<double, 6, 2> gm_gain = mdof_gain(*s.controller);
  double worst = 0;
  for (int i = 0; i < 6; ++i)
    worst = std::max(worst, std::abs(gm_gain(i, 0)) + std::abs(gm_gain(i, 1)));
  const double limit_m = s.controller->parameters().strut_limit_m();
  s.command_reach_rad = std::min(limit_m / worst, 5e-3);
  s.command_limit_rad = s.command_reach_rad;
  if (cfg.max_command_urad > 0) {
    if (cfg.max_command_urad * 1e-6 > s.command_reach_rad) {
      throw invalid_argument("--max-command-urad: '" + format_number(cfg.max_command_urad) +
                             "': beyond what the DAC can reach with " + keys(cfg) + " (" +
                             format_number(s.command_reach_rad * 1e6, 4) +
                             " urad); allowed: 1 .. " +
                             format_number(std::floor(s.command_reach_rad * 1e6)));
    }
    s.command_limit_rad = cfg.max_command_urad * 1e-6;
  }
  const double lim_urad = s.command_limit_rad * 1e6;
  const auto within = [&](const char* key, double v_urad) {
    if (std::abs(v_urad) > lim_urad) {
      throw invalid_argument(std::string(key) + ": '" + format_number(v_urad) +
                             "': beyond the command limit " + format_number(lim_urad, 4) +
                             " urad (the DAC's reach or --max-command-urad)");
    }
  };
  within("--spiral-amplitude-urad",
         cfg.command == CommandSource::spiral ? cfg.spiral_amplitude_urad : 0.0);
  within("--hold-alpha-urad", cfg.hold_alpha_urad);
  within("--hold-beta-urad", cfg.hold_beta_urad);
  if (cfg.command == CommandSource::step) {
    within("--step-alpha-urad", cfg.step_alpha_urad);
    within("--step-beta-urad", cfg.step_beta_urad);
  }
  return s;
}

}  // namespace daemon
}  // namespace primap
