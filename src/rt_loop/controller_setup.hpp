#pragma once
/// \file controller_setup.hpp
/// Builds the daemon's PointingController (include/primap/control/controller.hpp: one cycle of the
/// loop of docs/control.md) from its configuration, and refuses configurations under which the
/// loop would be unsafe. Configuration time only: allocates, throws primap::invalid_argument
/// naming the keys and the figures.
///
/// - The compensators: the design of include/primap/control/design.hpp named by --compensator
///   ("default" or "low-rate") for the rig model (docs/rig-model.md) at --rate; W1 =
///   diag(--weights), W2 = 0 (Theorem 2.4, the paper's experiment).
/// - The start-up loop check: both axes' loops are analysed on the rig model with the delay the
///   daemon really has (--loop-delay-samples, default 2: the model's one sample of computation
///   delay plus up to one period a sample waits because the daemon's clock is not aligned with
///   the sensor's). The closed loop must be stable (every pole inside the unit circle), and the
///   phase and gain margins at least --min-phase-margin-deg and --min-gain-margin-db.
/// - The command's reach: the largest |alpha_d|, |beta_d| whose struts stay within the DAC's full
///   scale (and the stroke) in every direction under the configured weights,
///   strut_limit / max_i (|Gm_i,alpha| + |Gm_i,beta|), at most the PSD's 5 mrad.

#include <memory>

#include "config.hpp"
#include "primap/control/controller.hpp"
#include "primap/control/design.hpp"

namespace primap {
namespace daemon {

/// The controller and what the checks found.
struct ControllerSetup {
  std::unique_ptr<PointingController> controller;
  PointingLoopAnalysis analysis;  ///< at loop_delay_samples
  double command_reach_rad = 0;   ///< see the file comment
  double command_limit_rad = 0;   ///< in force: --max-command-urad or the reach
};

/// The controller for `cfg` after the start-up checks (file comment); throws
/// primap::invalid_argument naming the keys, the margins found and the ones required.
ControllerSetup setup_pointing_controller(const DaemonConfig& cfg);

/// The timing fallback's design (rt_cycle.hpp, "Timing fallback"): the low-rate design
/// (design.hpp low_rate_pointing_loop_design) for the rig model at --rate, checked like the
/// main one but with the longest delay the model analyses (8 samples, 4 ms at 2 kHz; the main
/// design has no phase margin left there) against --min-phase-margin-deg and --min-gain-margin-db;
/// throws primap::invalid_argument naming --timing-fallback and the figures if it fails. Only for
/// --compensator default (the low-rate design has no slower fallback).
PointingLoop timing_fallback_loop(const DaemonConfig& cfg);

/// The timing fallback's middle step (rt_cycle.hpp, "Timing fallback"): the delay-tolerant
/// design (control/design.hpp) at --rate, checked on the rig model with
/// kTimingIntermediateDelaySamples of delay against --min-phase-margin-deg and
/// --min-gain-margin-db; throws primap::invalid_argument naming --timing-fallback and the
/// figures if it fails (the daemon then refuses to start). Only for --compensator default.
PointingLoop timing_intermediate_loop(const DaemonConfig& cfg);
/// The delay the middle step is checked with [samples]: 2 more than the nominal check's 2. The
/// ladder leaves it for the low-rate design above a mean extra delay of 0.6 periods (RtCycle),
/// where the nominal design's margin is gone on a host with scattered late cycles
/// (docs/rt-loop.md "Timing fallback"); the check covers late cycles that cluster.
inline constexpr int kTimingIntermediateDelaySamples = 4;

/// The controller for `cfg` (rate_hz, weights, compensator) without the loop check. Its
/// compensators start at rest.
std::unique_ptr<PointingController> make_pointing_controller(const DaemonConfig& cfg);

}  // namespace daemon
}  // namespace primap
