#pragma once
/// \file sim/experiment.hpp
/// The paper's experiment (Section 4, Table 1, Figure 4) on the simulated FJH: the spiral command
/// tracked in closed loop (Figure 3) for the joint-space weightings Wa, Wb, Wc of the secondary
/// goal min ||Wi dl||^2 (Theorem 2.4, dld = 0, W2 = 0), with the same compensators for all three.
///
/// Each sample k (t_k = k T):
///   measured = plant.psd()            (PSD sample of the state at t_k)
///   command  = spiral(t_k)
///   words    = controller.step(measured, command).dac
///   plant.step(words)                 (applied one sample later: the computation delay)
/// Tracking error as in the paper: alpha_RMS = RMS(alpha_d - alpha) with alpha the PSD output
/// (the paper's Figure 4 plots PSD outputs); the error of the true angle is reported beside it.
/// Strut input as in the paper: 100 x DAC word / maximum allowable word (32767) [percent].
///
/// By default the three weightings see the same noise and disturbance realisation (same seed):
/// a paired comparison, so differences between them come from the weighting alone.
///
/// This is simulation code (not per-cycle real-time code): it may allocate for its results; the
/// loop itself runs the noexcept, allocation-free plant and controller.

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>

#include "primap/control/command.hpp"
#include "primap/control/controller.hpp"
#include "primap/control/design.hpp"
#include "primap/control/experiment_weights.hpp"
#include "primap/control/thermal_weights.hpp"
#include "primap/model/thermal.hpp"
#include "primap/sim/plant.hpp"

namespace primap {

/// A named joint-space weighting W1 (W2 = 0).
struct ExperimentWeightingSpec {
  const char* name;
  Eigen::Matrix<double, 6, 6> w1;
};

/// Wa = I, Wb = diag(2,1,2,1,2,1), Wc = diag(1,2,1,2,1,2) (paper, Section 4; theorems.md).
inline std::array<ExperimentWeightingSpec, 3> paper_weightings() {
  return {{{"Wa", experiment_weight(ExperimentWeighting::Wa)},
           {"Wb", experiment_weight(ExperimentWeighting::Wb)},
           {"Wc", experiment_weight(ExperimentWeighting::Wc)}}};
}

/// The paper's Table 1, RMS tracking error [urad], columns Wa, Wb, Wc.
struct PaperTable1 {
  static constexpr std::array<double, 3> alpha_rms_urad{2.45, 2.24, 2.31};
  static constexpr std::array<double, 3> beta_rms_urad{3.09, 3.27, 3.25};
};

/// What to run. Defaults: the model page's plant, the default loop design and the 16 s spiral.
struct ExperimentConfig {
  PlantParameters plant{};
  /// Compensator design; the default is pointing_loop_design_for(plant.loop_rate_hz).
  PointingLoopDesign design = pointing_loop_design_for(PlantParameters{}.loop_rate_hz);
  SpiralParameters spiral{};
  /// Length of the run [s], > 0 (default the spiral's 16 s; shorter runs stop part way).
  double duration_s = 16.0;
};

/// One sample of a run (what the CSV holds).
struct ExperimentSample {
  double t_s = 0.0;         ///< [s]
  PointingAngles command;   ///< (alpha_d, beta_d) [rad]
  PointingAngles measured;  ///< PSD reading (alpha, beta) [rad]
  PointingAngles truth;     ///< true (alpha, beta) [rad]
  DacCommand dac{};         ///< words produced this sample [counts]
  Eigen::Matrix<double, 6, 1> strut_displacement = Eigen::Matrix<double, 6, 1>::Zero();  ///< [m]
  double major_scale = 1.0;        ///< ControlOutput::major_scale of the cycle (limits runs)
  std::uint8_t dac_saturated = 0;  ///< ControlOutput::dac_saturated of the cycle
};

/// Summary of one weighting's run.
struct WeightingResult {
  std::string name;
  double alpha_rms_urad = 0.0;       ///< RMS(alpha_d - PSD alpha) [urad] (Table 1 definition)
  double beta_rms_urad = 0.0;        ///< RMS(beta_d - PSD beta) [urad]
  double alpha_true_rms_urad = 0.0;  ///< RMS(alpha_d - true alpha) [urad]
  double beta_true_rms_urad = 0.0;   ///< RMS(beta_d - true beta) [urad]
  std::array<double, 6> strut_input_rms_pct{};        ///< RMS of 100 x word / full scale [%]
  std::array<double, 6> strut_input_peak_pct{};       ///< max |100 x word / full scale| [%]
  std::array<double, 6> strut_peak_displacement_m{};  ///< max |dl_i| of the plant [m]
  double peak_stroke_fraction = 0.0;  ///< max_i strut_peak_displacement_m / stroke [-]
  long samples = 0;
  long dac_saturated_samples = 0;          ///< samples with any DAC word clamped
  long stroke_limited_samples = 0;         ///< samples with any command clamped to the stroke
  long compensator_saturated_samples = 0;  ///< samples with a compensator at its limit
  long psd_clipped_samples = 0;            ///< samples with the spot off the detector
  long kinematics_failures = 0;            ///< exact kinematics: samples where FK failed
};

/// Runs one weighting with a designed loop, calling `sink(const ExperimentSample&)` every
/// sample (pass a no-op to skip recording). Throws primap::invalid_argument for a bad
/// duration or bad plant/spiral parameters.
template <typename Sink>
WeightingResult run_weighting(const ExperimentConfig& cfg, const PointingLoop& loop,
                              const ExperimentWeightingSpec& w, Sink&& sink) {
  if (!(std::isfinite(cfg.duration_s) && cfg.duration_s > 0.0)) {
    throw invalid_argument("ExperimentConfig: duration_s must be finite and > 0 [s], got " +
                           std::to_string(cfg.duration_s));
  }
  const SpiralCommand spiral(cfg.spiral);
  HexapodPlant plant(cfg.plant);
  ControllerParameters cp = loop.controller;
  cp.joint_weight = w.w1;
  cp.secondary_weight.setZero();
  PointingController controller(cp, loop.g_alpha, loop.g_beta);
  const long n = std::lround(cfg.duration_s * cfg.plant.loop_rate_hz);
  const double full = static_cast<double>(cp.actuator.dac_full_scale_counts);
  WeightingResult r;
  r.name = w.name;
  r.samples = n;
  double ea2 = 0, eb2 = 0, ta2 = 0, tb2 = 0;
  std::array<double, 6> in2{};
  ExperimentSample s;
  for (long k = 0; k < n; ++k) {
    s.t_s = static_cast<double>(k) / cfg.plant.loop_rate_hz;
    const PsdReading& psd = plant.psd();
    s.measured = {psd.alpha, psd.beta};
    s.truth = {plant.pose()(0), plant.pose()(1)};
    s.command = spiral.sample(s.t_s);
    const ControlOutput& o = controller.step(s.measured, s.command);
    s.dac = o.dac;
    s.strut_displacement = plant.strut_displacements();
    sink(static_cast<const ExperimentSample&>(s));

    const double ea = s.command.alpha - s.measured.alpha, eb = s.command.beta - s.measured.beta;
    const double ta = s.command.alpha - s.truth.alpha, tb = s.command.beta - s.truth.beta;
    ea2 += ea * ea;
    eb2 += eb * eb;
    ta2 += ta * ta;
    tb2 += tb * tb;
    for (std::size_t i = 0; i < 6; ++i) {
      const double pct = 100.0 * static_cast<double>(o.dac[i]) / full;
      in2[i] += pct * pct;
      r.strut_input_peak_pct[i] = std::max(r.strut_input_peak_pct[i], std::abs(pct));
      r.strut_peak_displacement_m[i] = std::max(
          r.strut_peak_displacement_m[i], std::abs(s.strut_displacement(static_cast<int>(i))));
    }
    r.dac_saturated_samples += o.dac_saturated != 0;
    r.stroke_limited_samples += o.stroke_limited != 0;
    r.compensator_saturated_samples += o.compensator_saturated;
    r.psd_clipped_samples += psd.alpha_clipped || psd.beta_clipped;
    r.kinematics_failures += !psd.kinematics_ok;
    plant.step(o.dac);
  }
  const double nn = static_cast<double>(std::max(1L, n));
  r.alpha_rms_urad = 1e6 * std::sqrt(ea2 / nn);
  r.beta_rms_urad = 1e6 * std::sqrt(eb2 / nn);
  r.alpha_true_rms_urad = 1e6 * std::sqrt(ta2 / nn);
  r.beta_true_rms_urad = 1e6 * std::sqrt(tb2 / nn);
  double peak = 0;
  for (std::size_t i = 0; i < 6; ++i) {
    r.strut_input_rms_pct[i] = std::sqrt(in2[i] / nn);
    peak = std::max(peak, r.strut_peak_displacement_m[i]);
  }
  r.peak_stroke_fraction = peak / cfg.plant.actuator.stroke_m;
  return r;
}

/// As above without recording.
inline WeightingResult run_weighting(const ExperimentConfig& cfg, const PointingLoop& loop,
                                     const ExperimentWeightingSpec& w) {
  return run_weighting(cfg, loop, w, [](const ExperimentSample&) {});
}

/// The three weightings of the paper with one loop design (the compensators stay unchanged
/// across the experiments, paper Section 3).
inline std::array<WeightingResult, 3> run_paper_experiment(const ExperimentConfig& cfg) {
  const PointingLoop loop = design_pointing_loop(cfg.plant, cfg.design);
  const auto ws = paper_weightings();
  return {run_weighting(cfg, loop, ws[0]), run_weighting(cfg, loop, ws[1]),
          run_weighting(cfg, loop, ws[2])};
}

// ---- Limits of the loop: saturation and a strut failure ------------------------------
//
// Two scenarios beyond the paper's experiment, on the same plant, loop design and runner:
//  - saturation: a spiral large enough that the plain mapping's strut commands exceed the DAC
//    range, run with the paper's loop (the mapping's output clipped at the DAC: Jm dl != dxm while
//    a strut clips) and with the bounded mapping (ControllerParameters::bounded_mapping: the box
//    |dl_i| <= strut_limit_m() every cycle, Jm dl = s dxm with the largest s), beside the paper's
//    spiral as the unsaturated reference;
//  - strut failure: one amplifier fails at t_f; from that cycle on its strut gets zero force (the
//    experiment zeroes that strut's DAC word on its way to the plant, as the failed amplifier
//    does). "unadapted" keeps the mapping; "reconfigured" locks the strut
//    (PointingController::lock_struts) detection_delay_cycles after the failure.

/// How one limits run differs from the paper's loop.
struct LimitsRunSpec {
  std::string name;
  /// W1 of the run (W2 = 0, dld = dxs = 0 as in the paper).
  Eigen::Matrix<double, 6, 6> w1 = Eigen::Matrix<double, 6, 6>::Identity();
  /// BoundedVelocityMapping with the strut box instead of the plain mapping plus clipping.
  bool bounded_mapping = false;
  /// 0-based strut whose amplifier fails at failure_time_s (-1: none). From the first sample
  /// with t_k >= failure_time_s on, the plant receives word 0 for it (zero force).
  int failed_strut = -1;
  double failure_time_s = 0.0;  ///< [s]
  /// Lock the failed strut in the controller (both mappings solve over the other five) ...
  bool reconfigure = false;
  /// ... this many cycles after the failure (0: in the cycle of the failure).
  int detection_delay_cycles = 0;
  /// The figures cover the samples with t_k >= window_start_s [s] (0: the whole run).
  double window_start_s = 0.0;
};

/// Figures of one limits run, over its window (LimitsRunSpec::window_start_s).
struct LimitsRunResult {
  std::string name;
  double alpha_rms_urad = 0.0;       ///< RMS(alpha_d - PSD alpha) [urad] (Table 1 definition)
  double beta_rms_urad = 0.0;        ///< RMS(beta_d - PSD beta) [urad]
  double alpha_true_rms_urad = 0.0;  ///< RMS(alpha_d - true alpha) [urad]
  double beta_true_rms_urad = 0.0;   ///< RMS(beta_d - true beta) [urad]
  /// RMS and peak of 100 x commanded DAC word / full scale [%] (the controller's words; a failed
  /// amplifier ignores its word, the plant gets 0).
  std::array<double, 6> strut_input_rms_pct{};
  std::array<double, 6> strut_input_peak_pct{};
  /// The secondary-DOF error: RMS of Js dl_a - dxs [gamma rad, tx m, ty m, tz m], with
  /// dl_a = applied word / counts_per_metre (the strut displacements the words the amplifiers act
  /// on hold statically: after the DAC clamp, 0 for a failed amplifier) and dxs the SDOF target
  /// (0 in these runs). With W2 = 0 the SDOF are free: this shows how far the mapping, the
  /// clipping, the box or a lost strut move them.
  std::array<double, 4> sdof_error_rms{};
  long samples = 0;                 ///< samples in the window
  long dac_clipped_samples = 0;     ///< samples with any commanded word clamped at the DAC range
  double dac_clipped_pct = 0.0;     ///< 100 x dac_clipped_samples / samples [%]
  long stroke_limited_samples = 0;  ///< samples with any command clamped to the stroke
  long major_scaled_samples = 0;    ///< bounded mapping: samples with major_scale < 1
  double major_scale_min = 1.0;     ///< smallest ControlOutput::major_scale (1: never scaled)
  long compensator_saturated_samples = 0;
  long psd_clipped_samples = 0;  ///< samples with the spot off the detector (+/- psd_range_rad)
  double peak_stroke_fraction = 0.0;  ///< max |dl_i| of the plant / stroke, over the window
  /// Failure runs: the sample of the failure and of the lock (-1: none), the lock's status.
  long failure_sample = -1;
  long lock_sample = -1;
  Status lock_status = Status::ok;
};

namespace detail {
inline long first_sample_at(double t_s, double rate_hz) {
  return static_cast<long>(std::ceil(t_s * rate_hz - 1e-9));
}
}  // namespace detail

/// Runs one limits case: the loop of run_weighting() with the changes of `spec`, calling
/// `sink(const ExperimentSample&)` every sample (dac = the controller's words, major_scale and
/// dac_saturated of the cycle). Throws primap::invalid_argument for a bad duration, strut or
/// time, or bad plant/spiral parameters.
template <typename Sink>
LimitsRunResult run_limits_case(const ExperimentConfig& cfg, const PointingLoop& loop,
                                const LimitsRunSpec& spec, Sink&& sink) {
  if (!(std::isfinite(cfg.duration_s) && cfg.duration_s > 0.0)) {
    throw invalid_argument("ExperimentConfig: duration_s must be finite and > 0 [s], got " +
                           std::to_string(cfg.duration_s));
  }
  if (spec.failed_strut < -1 || spec.failed_strut > 5) {
    throw invalid_argument("LimitsRunSpec: failed_strut must be -1 or 0 .. 5, got " +
                           std::to_string(spec.failed_strut));
  }
  if (!(std::isfinite(spec.failure_time_s) && spec.failure_time_s >= 0.0) ||
      !(std::isfinite(spec.window_start_s) && spec.window_start_s >= 0.0 &&
        spec.window_start_s < cfg.duration_s)) {
    throw invalid_argument(
        "LimitsRunSpec: failure_time_s must be >= 0 and window_start_s in [0, duration_s) [s]");
  }
  if (spec.detection_delay_cycles < 0) {
    throw invalid_argument("LimitsRunSpec: detection_delay_cycles must be >= 0, got " +
                           std::to_string(spec.detection_delay_cycles));
  }
  const double rate = cfg.plant.loop_rate_hz;
  const SpiralCommand spiral(cfg.spiral);
  HexapodPlant plant(cfg.plant);
  ControllerParameters cp = loop.controller;
  cp.joint_weight = spec.w1;
  cp.secondary_weight.setZero();
  cp.bounded_mapping = spec.bounded_mapping;
  PointingController controller(cp, loop.g_alpha, loop.g_beta);
  const Eigen::Matrix<double, 4, 6> Js = cp.jacobian.bottomRows<4>();
  const long n = std::lround(cfg.duration_s * rate);
  const long k_window = detail::first_sample_at(spec.window_start_s, rate);
  const long k_fail =
      spec.failed_strut >= 0 ? detail::first_sample_at(spec.failure_time_s, rate) : -1;
  const long k_lock =
      (spec.failed_strut >= 0 && spec.reconfigure) ? k_fail + spec.detection_delay_cycles : -1;
  const double full = static_cast<double>(cp.actuator.dac_full_scale_counts);
  const double cpm = controller.counts_per_metre();
  LimitsRunResult r;
  r.name = spec.name;
  r.failure_sample = k_fail;
  double ea2 = 0, eb2 = 0, ta2 = 0, tb2 = 0;
  std::array<double, 6> in2{};
  std::array<double, 4> es2{};
  double peak_dl = 0.0;
  ExperimentSample s;
  for (long k = 0; k < n; ++k) {
    if (k == k_lock) {
      r.lock_status = controller.lock_struts(static_cast<JointMask>(1u << spec.failed_strut));
      r.lock_sample = k;
    }
    s.t_s = static_cast<double>(k) / rate;
    const PsdReading& psd = plant.psd();
    s.measured = {psd.alpha, psd.beta};
    s.truth = {plant.pose()(0), plant.pose()(1)};
    s.command = spiral.sample(s.t_s);
    const ControlOutput& o = controller.step(s.measured, s.command);
    s.dac = o.dac;
    s.major_scale = o.major_scale;
    s.dac_saturated = o.dac_saturated;
    s.strut_displacement = plant.strut_displacements();
    sink(static_cast<const ExperimentSample&>(s));
    DacCommand applied = o.dac;
    if (k_fail >= 0 && k >= k_fail)
      applied[static_cast<std::size_t>(spec.failed_strut)] = 0;  // the amplifier is dead
    if (k >= k_window) {
      ++r.samples;
      const double ea = s.command.alpha - s.measured.alpha, eb = s.command.beta - s.measured.beta;
      const double ta = s.command.alpha - s.truth.alpha, tb = s.command.beta - s.truth.beta;
      ea2 += ea * ea;
      eb2 += eb * eb;
      ta2 += ta * ta;
      tb2 += tb * tb;
      Eigen::Matrix<double, 6, 1> dlc;
      for (std::size_t i = 0; i < 6; ++i) {
        const double pct = 100.0 * static_cast<double>(o.dac[i]) / full;
        in2[i] += pct * pct;
        r.strut_input_peak_pct[i] = std::max(r.strut_input_peak_pct[i], std::abs(pct));
        dlc(static_cast<int>(i)) = static_cast<double>(applied[i]) / cpm;
        peak_dl = std::max(peak_dl, std::abs(s.strut_displacement(static_cast<int>(i))));
      }
      const Eigen::Vector4d es = Js * dlc - controller.secondary_target();
      for (int j = 0; j < 4; ++j) es2[static_cast<std::size_t>(j)] += es(j) * es(j);
      r.dac_clipped_samples += o.dac_saturated != 0;
      r.stroke_limited_samples += o.stroke_limited != 0;
      r.major_scaled_samples += o.major_scale < 1.0;
      r.major_scale_min = std::min(r.major_scale_min, o.major_scale);
      r.compensator_saturated_samples += o.compensator_saturated;
      r.psd_clipped_samples += psd.alpha_clipped || psd.beta_clipped;
    }
    plant.step(applied);
  }
  const double nn = static_cast<double>(std::max(1L, r.samples));
  r.alpha_rms_urad = 1e6 * std::sqrt(ea2 / nn);
  r.beta_rms_urad = 1e6 * std::sqrt(eb2 / nn);
  r.alpha_true_rms_urad = 1e6 * std::sqrt(ta2 / nn);
  r.beta_true_rms_urad = 1e6 * std::sqrt(tb2 / nn);
  for (std::size_t i = 0; i < 6; ++i) r.strut_input_rms_pct[i] = std::sqrt(in2[i] / nn);
  for (std::size_t j = 0; j < 4; ++j) r.sdof_error_rms[j] = std::sqrt(es2[j] / nn);
  r.dac_clipped_pct = 100.0 * static_cast<double>(r.dac_clipped_samples) / nn;
  r.peak_stroke_fraction = peak_dl / cfg.plant.actuator.stroke_m;
  return r;
}

/// As above without recording.
inline LimitsRunResult run_limits_case(const ExperimentConfig& cfg, const PointingLoop& loop,
                                       const LimitsRunSpec& spec) {
  return run_limits_case(cfg, loop, spec, [](const ExperimentSample&) {});
}

/// The saturation scenario (file section above). Defaults: see docs/experiment.md, "Limits".
struct SaturationScenarioConfig {
  /// Plant and loop design for all three runs; the unsaturated run also takes its spiral and
  /// duration from here (default: the paper's 500 urad, 2 turns, 16 s).
  ExperimentConfig base{};
  /// The weighting of all three runs (W1; W2 = 0).
  ExperimentWeighting weighting = ExperimentWeighting::Wb;
  /// The large spiral of the clipped and bounded runs, and their duration [s].
  SpiralParameters spiral{3500e-6, 2.0, 40.0};
  double duration_s = 40.0;
};

struct SaturationScenarioResult {
  LimitsRunResult unsaturated;  ///< the paper's spiral, plain mapping
  LimitsRunResult clipped;      ///< the large spiral, plain mapping clipped at the DAC
  LimitsRunResult bounded;      ///< the large spiral, bounded mapping
};

/// Runs the three saturation runs; `sink(const char* run, const ExperimentSample&)` sees every
/// sample of each (run = "unsaturated", "clipped", "bounded").
template <typename Sink>
SaturationScenarioResult run_saturation_scenario(const SaturationScenarioConfig& c, Sink&& sink) {
  const PointingLoop loop = design_pointing_loop(c.base.plant, c.base.design);
  ExperimentConfig large = c.base;
  large.spiral = c.spiral;
  large.duration_s = c.duration_s;
  LimitsRunSpec spec;
  spec.w1 = experiment_weight(c.weighting);
  SaturationScenarioResult r;
  spec.name = "unsaturated";
  r.unsaturated = run_limits_case(c.base, loop, spec,
                                  [&](const ExperimentSample& s) { sink("unsaturated", s); });
  spec.name = "clipped";
  r.clipped =
      run_limits_case(large, loop, spec, [&](const ExperimentSample& s) { sink("clipped", s); });
  spec.name = "bounded";
  spec.bounded_mapping = true;
  r.bounded =
      run_limits_case(large, loop, spec, [&](const ExperimentSample& s) { sink("bounded", s); });
  return r;
}

inline SaturationScenarioResult run_saturation_scenario(const SaturationScenarioConfig& c) {
  return run_saturation_scenario(c, [](const char*, const ExperimentSample&) {});
}

/// The strut-failure scenario (file section above).
struct StrutFailureScenarioConfig {
  /// Plant, loop design, spiral and duration (default: the paper's 16 s spiral).
  ExperimentConfig base{};
  ExperimentWeighting weighting = ExperimentWeighting::Wa;
  int failed_strut = 2;         ///< 0-based (2 = strut 3)
  double failure_time_s = 8.0;  ///< [s]; the figures cover t >= failure_time_s
  /// Cycles from the failure to the lock in "reconfigured" (0: the cycle of the failure; the
  /// daemon detects a fault from the amplifier's emergency frame or status poll a few cycles
  /// later, which costs little: tests/unit/sim/test_experiment.cpp runs 6).
  int detection_delay_cycles = 0;
};

struct StrutFailureScenarioResult {
  LimitsRunResult healthy;       ///< no failure
  LimitsRunResult unadapted;     ///< the failure, mapping unchanged
  LimitsRunResult reconfigured;  ///< the failure, the strut locked after the detection delay
};

/// Runs the three failure runs; `sink(const char* run, const ExperimentSample&)` as above
/// (run = "healthy", "unadapted", "reconfigured").
template <typename Sink>
StrutFailureScenarioResult run_strut_failure_scenario(const StrutFailureScenarioConfig& c,
                                                      Sink&& sink) {
  const PointingLoop loop = design_pointing_loop(c.base.plant, c.base.design);
  LimitsRunSpec spec;
  spec.w1 = experiment_weight(c.weighting);
  spec.window_start_s = c.failure_time_s;
  spec.failure_time_s = c.failure_time_s;
  spec.detection_delay_cycles = c.detection_delay_cycles;
  StrutFailureScenarioResult r;
  spec.name = "healthy";
  r.healthy =
      run_limits_case(c.base, loop, spec, [&](const ExperimentSample& s) { sink("healthy", s); });
  spec.name = "unadapted";
  spec.failed_strut = c.failed_strut;
  r.unadapted =
      run_limits_case(c.base, loop, spec, [&](const ExperimentSample& s) { sink("unadapted", s); });
  spec.name = "reconfigured";
  spec.reconfigure = true;
  r.reconfigured = run_limits_case(c.base, loop, spec,
                                   [&](const ExperimentSample& s) { sink("reconfigured", s); });
  return r;
}

inline StrutFailureScenarioResult run_strut_failure_scenario(const StrutFailureScenarioConfig& c) {
  return run_strut_failure_scenario(c, [](const char*, const ExperimentSample&) {});
}

// ---- Hierarchy: holding the image plane with a third level -----------------------------
//
// The paper's spiral with W1 = Wb, run twice on the same noise and disturbance realisation:
//  - two_level: the paper's mapping (Theorem 2.4): (alpha, beta) exact > min ||W1 dl||^2;
//  - three_level: (alpha, beta) exact > (tx, ty) = 0 > min ||W1 dl||^2
//    (ControllerParameters::levels = 3; control/controller.hpp, "Three levels").
// The figures: the pointing error as in Table 1, the RMS of the payload's true image-plane
// translations tx, ty (plant.pose(), rows 3 and 4 of eq. 16's coordinates), the strut inputs,
// and the open-loop check of the mapped displacements: max over the cycles of
// |J_{tx,ty} strut_request| (0 to round-off with three levels). docs/experiment.md,
// "Hierarchy".

/// Figures of one hierarchy run (over the whole run).
struct HierarchyRunResult {
  std::string name;
  int levels = 2;
  double alpha_rms_urad = 0.0;       ///< RMS(alpha_d - PSD alpha) [urad] (Table 1 definition)
  double beta_rms_urad = 0.0;        ///< RMS(beta_d - PSD beta) [urad]
  double alpha_true_rms_urad = 0.0;  ///< RMS(alpha_d - true alpha) [urad]
  double beta_true_rms_urad = 0.0;   ///< RMS(beta_d - true beta) [urad]
  double tx_rms_um = 0.0;            ///< RMS of the true payload tx [um]
  double ty_rms_um = 0.0;            ///< RMS of the true payload ty [um]
  double gamma_rms_urad = 0.0;       ///< RMS of the true payload gamma [urad]
  double tz_rms_um = 0.0;            ///< RMS of the true payload tz [um]
  /// max over the cycles of |(J_tx, J_ty) strut_request|_inf [m]: the mapping's own image-plane
  /// translation (before the stroke clamp, DAC rounding and the plant's dynamics).
  double mapped_txty_max_m = 0.0;
  /// max over the cycles of |J_{alpha,beta} strut_request - mdof_command|_inf [rad].
  double mapped_mdof_error_max_rad = 0.0;
  std::array<double, 6> strut_input_rms_pct{};   ///< RMS of 100 x word / full scale [%]
  std::array<double, 6> strut_input_peak_pct{};  ///< max |100 x word / full scale| [%]
  long samples = 0;
  long dac_saturated_samples = 0;  ///< samples with any DAC word clamped
  long stroke_limited_samples = 0;
  long psd_clipped_samples = 0;
};

/// Runs one hierarchy case (the loop of run_weighting() with W1 = `w1`, W2 = 0 and `levels`),
/// calling `sink(const ExperimentSample&)` every sample. Throws primap::invalid_argument for a
/// bad duration or level count, or bad plant/spiral parameters.
template <typename Sink>
HierarchyRunResult run_hierarchy_case(const ExperimentConfig& cfg, const PointingLoop& loop,
                                      const Eigen::Matrix<double, 6, 6>& w1, int levels,
                                      Sink&& sink) {
  if (!(std::isfinite(cfg.duration_s) && cfg.duration_s > 0.0)) {
    throw invalid_argument("ExperimentConfig: duration_s must be finite and > 0 [s], got " +
                           std::to_string(cfg.duration_s));
  }
  const SpiralCommand spiral(cfg.spiral);
  HexapodPlant plant(cfg.plant);
  ControllerParameters cp = loop.controller;
  cp.joint_weight = w1;
  cp.secondary_weight.setZero();
  cp.levels = levels;
  PointingController controller(cp, loop.g_alpha, loop.g_beta);
  const Eigen::Matrix<double, 2, 6> Jab = cp.jacobian.topRows<2>();
  const Eigen::Matrix<double, 2, 6> Jt = cp.jacobian.middleRows<2>(3);
  const long n = std::lround(cfg.duration_s * cfg.plant.loop_rate_hz);
  const double full = static_cast<double>(cp.actuator.dac_full_scale_counts);
  HierarchyRunResult r;
  r.name = levels == 3 ? "three_level" : "two_level";
  r.levels = levels;
  r.samples = n;
  double ea2 = 0, eb2 = 0, ta2 = 0, tb2 = 0, tx2 = 0, ty2 = 0, g2 = 0, tz2 = 0;
  std::array<double, 6> in2{};
  ExperimentSample s;
  for (long k = 0; k < n; ++k) {
    s.t_s = static_cast<double>(k) / cfg.plant.loop_rate_hz;
    const PsdReading& psd = plant.psd();
    const HexapodPlant::Pose& pose = plant.pose();
    s.measured = {psd.alpha, psd.beta};
    s.truth = {pose(0), pose(1)};
    s.command = spiral.sample(s.t_s);
    const ControlOutput& o = controller.step(s.measured, s.command);
    s.dac = o.dac;
    s.dac_saturated = o.dac_saturated;
    s.strut_displacement = plant.strut_displacements();
    sink(static_cast<const ExperimentSample&>(s));

    const double ea = s.command.alpha - s.measured.alpha, eb = s.command.beta - s.measured.beta;
    const double ta = s.command.alpha - s.truth.alpha, tb = s.command.beta - s.truth.beta;
    ea2 += ea * ea;
    eb2 += eb * eb;
    ta2 += ta * ta;
    tb2 += tb * tb;
    g2 += pose(2) * pose(2);
    tx2 += pose(3) * pose(3);
    ty2 += pose(4) * pose(4);
    tz2 += pose(5) * pose(5);
    r.mapped_txty_max_m =
        std::max(r.mapped_txty_max_m, (Jt * o.strut_request).cwiseAbs().maxCoeff());
    r.mapped_mdof_error_max_rad =
        std::max(r.mapped_mdof_error_max_rad,
                 (Jab * o.strut_request - o.mdof_command).cwiseAbs().maxCoeff());
    for (std::size_t i = 0; i < 6; ++i) {
      const double pct = 100.0 * static_cast<double>(o.dac[i]) / full;
      in2[i] += pct * pct;
      r.strut_input_peak_pct[i] = std::max(r.strut_input_peak_pct[i], std::abs(pct));
    }
    r.dac_saturated_samples += o.dac_saturated != 0;
    r.stroke_limited_samples += o.stroke_limited != 0;
    r.psd_clipped_samples += psd.alpha_clipped || psd.beta_clipped;
    plant.step(o.dac);
  }
  const double nn = static_cast<double>(std::max(1L, n));
  r.alpha_rms_urad = 1e6 * std::sqrt(ea2 / nn);
  r.beta_rms_urad = 1e6 * std::sqrt(eb2 / nn);
  r.alpha_true_rms_urad = 1e6 * std::sqrt(ta2 / nn);
  r.beta_true_rms_urad = 1e6 * std::sqrt(tb2 / nn);
  r.gamma_rms_urad = 1e6 * std::sqrt(g2 / nn);
  r.tx_rms_um = 1e6 * std::sqrt(tx2 / nn);
  r.ty_rms_um = 1e6 * std::sqrt(ty2 / nn);
  r.tz_rms_um = 1e6 * std::sqrt(tz2 / nn);
  for (std::size_t i = 0; i < 6; ++i) r.strut_input_rms_pct[i] = std::sqrt(in2[i] / nn);
  return r;
}

/// As above without recording.
inline HierarchyRunResult run_hierarchy_case(const ExperimentConfig& cfg, const PointingLoop& loop,
                                             const Eigen::Matrix<double, 6, 6>& w1, int levels) {
  return run_hierarchy_case(cfg, loop, w1, levels, [](const ExperimentSample&) {});
}

/// The hierarchy scenario (file section above). Defaults: the paper's spiral, W1 = Wb.
struct HierarchyScenarioConfig {
  ExperimentConfig base{};
  ExperimentWeighting weighting = ExperimentWeighting::Wb;
};

struct HierarchyScenarioResult {
  HierarchyRunResult two_level;    ///< (alpha, beta) > W1 (Theorem 2.4)
  HierarchyRunResult three_level;  ///< (alpha, beta) > (tx, ty) = 0 > W1
};

/// Runs both hierarchy runs; `sink(const char* run, const ExperimentSample&)` sees every sample
/// of each (run = "two_level", "three_level").
template <typename Sink>
HierarchyScenarioResult run_hierarchy_scenario(const HierarchyScenarioConfig& c, Sink&& sink) {
  const PointingLoop loop = design_pointing_loop(c.base.plant, c.base.design);
  const Eigen::Matrix<double, 6, 6> w1 = experiment_weight(c.weighting);
  HierarchyScenarioResult r;
  r.two_level = run_hierarchy_case(c.base, loop, w1, 2,
                                   [&](const ExperimentSample& s) { sink("two_level", s); });
  r.three_level = run_hierarchy_case(c.base, loop, w1, 3,
                                     [&](const ExperimentSample& s) { sink("three_level", s); });
  return r;
}

inline HierarchyScenarioResult run_hierarchy_scenario(const HierarchyScenarioConfig& c) {
  return run_hierarchy_scenario(c, [](const char*, const ExperimentSample&) {});
}

// ---- Thermal protection by re-weighting ----------------------------------------------
//
// One strut's coil runs hot (its air is warmer than the others': ThermalScenarioConfig::hot_coil)
// while the loop points at an off-axis target for minutes: the spiral of SpiralCommand out to it,
// then held. Each amplifier runs the two-node coil model of model/thermal.hpp with the current its
// word drives (ActuatorChain::current_per_count_a) and derates as ThermalProtection says (the
// word it acts on is clamped to the current limit of its winding temperature, as the simulated
// amplifiers of src/bus do). Two runs on the same noise and disturbance realisation:
//  - fixed: the paper's weighting (Wa) throughout;
//  - adaptive: a supervisor at supervisor_rate_hz (<= 10 Hz, simulated inside the loop at every
//    loop_rate_hz / supervisor_rate_hz-th cycle boundary) reads the six winding temperatures,
//    steps ThermalWeightScheduler (control/thermal_weights.hpp), and when it says so prepares a
//    second PointingMapping with set_weights(W1 = base x diag(w), 0) and hands it to the
//    controller with begin_weight_transition() over transition_cycles (bumpless, MDOF exact in
//    every cycle), as the daemon's supervisor does through its double buffer.
// docs/experiment.md, "Thermal", gives the parameters, their sources and the measured figures.

/// The thermal scenario (file section above). Defaults: docs/experiment.md, "Thermal".
struct ThermalScenarioConfig {
  /// Plant and loop design (the base's spiral and duration are not used).
  ExperimentConfig base{};
  /// The pointing task: a spiral out to 2000 urad in 30 s, 1 5/6 turns, ending at
  /// (alpha, beta) = 2000 urad x (cos -60 deg, sin -60 deg), where strut 1 carries the largest
  /// share (Gm's first row points there), then held to the end of the run.
  SpiralParameters spiral{2000e-6, 11.0 / 6.0, 30.0};
  double duration_s = 600.0;  ///< [s]
  /// The base weighting W1 (the fixed run's, and the adaptive run's before the thermal factors).
  ExperimentWeighting weighting = ExperimentWeighting::Wa;
  int hot_strut = 0;  ///< 0-based (0 = strut 1)
  /// The coils of the five other struts (model/thermal.hpp's defaults, 25 C air), and the hot
  /// one's: the same coil in 55 C air (30 K warmer: e.g. beside the amplifiers' heat sinks).
  CoilThermalParameters coil{};
  CoilThermalParameters hot_coil = [] {
    CoilThermalParameters p;
    p.ambient_c = 55.0;
    return p;
  }();
  ThermalProtection protection{};
  ThermalWeightLaw law{};
  double supervisor_rate_hz = 10.0;  ///< (0, 10] [Hz]; its period a whole number of cycles
  /// Length of each bumpless transition [cycles] (0: one supervisor period).
  int transition_cycles = 0;
};

/// One record of a thermal run, at each supervisor tick (and at the end): the state at that
/// cycle boundary and RMS figures over the period since the previous record.
struct ThermalSample {
  double t_s = 0.0;                   ///< [s]
  PointingAngles command;             ///< the last sample's (alpha_d, beta_d) [rad]
  PointingAngles measured;            ///< the last sample's PSD reading [rad]
  double alpha_error_rms_rad = 0.0;   ///< RMS(alpha_d - PSD alpha) over the period [rad]
  double beta_error_rms_rad = 0.0;    ///< RMS(beta_d - PSD beta) over the period [rad]
  std::array<double, 6> winding_c{};  ///< [C] coil winding temperatures now
  std::array<double, 6> weights{};  ///< diagonal of the W1 the controller is moving to (published)
  std::array<double, 6>
      input_rms_pct{};  ///< RMS of 100 x commanded word / full scale over the period [%]
  std::array<double, 6> current_limit_fraction{};  ///< the amplifiers' derating now (1: none)
};

/// Figures of one thermal run (over the whole run).
struct ThermalRunResult {
  std::string name;
  double alpha_rms_urad = 0.0;       ///< RMS(alpha_d - PSD alpha) [urad] (Table 1 definition)
  double beta_rms_urad = 0.0;        ///< RMS(beta_d - PSD beta) [urad]
  double alpha_true_rms_urad = 0.0;  ///< RMS(alpha_d - true alpha) [urad]
  double beta_true_rms_urad = 0.0;   ///< RMS(beta_d - true beta) [urad]
  /// RMS and peak of 100 x commanded DAC word / full scale [%].
  std::array<double, 6> strut_input_rms_pct{};
  std::array<double, 6> strut_input_peak_pct{};
  std::array<double, 6> strut_temperature_peak_c{};   ///< [C] highest winding temperature
  std::array<double, 6> strut_temperature_final_c{};  ///< [C] winding temperature at the end
  std::array<double, 6> time_above_warning_s{};       ///< [s] winding above protection.warning_c
  /// [s] first time the winding passed warning_c (-1: never).
  std::array<double, 6> first_warning_s{-1.0, -1.0, -1.0, -1.0, -1.0, -1.0};
  std::array<double, 6> final_weights{};  ///< diagonal of W1 at the end (published)
  std::array<double, 6> peak_weights{};   ///< largest published weight of each strut
  long weight_swaps = 0;                  ///< begin_weight_transition() calls accepted
  long weight_swap_refusals = 0;          ///< set_weights() or begin_weight_transition() refused
  long supervisor_ticks = 0;
  long samples = 0;
  long derated_samples = 0;      ///< samples with some amplifier's current limit < full scale
  long dac_clipped_samples = 0;  ///< samples with a commanded word clamped at the DAC range
  long compensator_saturated_samples = 0;
  long psd_clipped_samples = 0;
};

/// The thermal scenario's spiral aimed at `strut` (0-based): radius `amplitude_rad` reached at
/// `duration_s`, one full turn plus the fraction that ends it in the direction (alpha, beta) in
/// which that strut's row of Gm for W1 = I points (Theorem 2.4 with `jacobian`), where the strut
/// and its opposite carry the largest share of a held pointing offset. For the UW FJH and strut
/// 1 that is -60 deg: 1 5/6 turns (ThermalScenarioConfig's default).
inline SpiralParameters thermal_spiral_toward(int strut,
                                              const Eigen::Matrix<double, 6, 6>& jacobian,
                                              double amplitude_rad, double duration_s) {
  if (strut < 0 || strut > 5) {
    throw invalid_argument("thermal_spiral_toward: strut must be 0 .. 5, got " +
                           std::to_string(strut));
  }
  const PointingMapping m(jacobian, Eigen::Matrix<double, 6, 6>::Identity(),
                          Eigen::Matrix<double, 4, 4>::Zero());
  constexpr double two_pi = 6.28318530717958647692;
  double turns = std::atan2(m.major_gain()(strut, 1), m.major_gain()(strut, 0)) / two_pi;
  if (turns < 0.0) turns += 1.0;
  return SpiralParameters{amplitude_rad, 1.0 + turns, duration_s};
}

namespace detail {
inline long thermal_supervisor_period_cycles(const ThermalScenarioConfig& c) {
  if (!(std::isfinite(c.supervisor_rate_hz) && c.supervisor_rate_hz > 0.0 &&
        c.supervisor_rate_hz <= 10.0)) {
    throw invalid_argument(
        "ThermalScenarioConfig: supervisor_rate_hz must be in (0, 10] [Hz], got " +
        std::to_string(c.supervisor_rate_hz));
  }
  const double cycles = c.base.plant.loop_rate_hz / c.supervisor_rate_hz;
  const long n = std::lround(cycles);
  if (n < 1 || std::fabs(cycles - static_cast<double>(n)) > 1e-9 * cycles) {
    throw invalid_argument(
        "ThermalScenarioConfig: loop_rate_hz / supervisor_rate_hz must be a whole number, got " +
        std::to_string(cycles));
  }
  return n;
}
}  // namespace detail

/// Runs one thermal case (adaptive: the supervisor re-weights; else the base weighting
/// throughout), calling `sink(const ThermalSample&)` at every supervisor tick and at the end.
/// Throws primap::invalid_argument for a bad duration, strut, rate, transition length, coil,
/// protection or law parameter, or bad plant/spiral parameters.
template <typename Sink>
ThermalRunResult run_thermal_case(const ThermalScenarioConfig& c, const PointingLoop& loop,
                                  bool adaptive, Sink&& sink) {
  if (!(std::isfinite(c.duration_s) && c.duration_s > 0.0)) {
    throw invalid_argument("ThermalScenarioConfig: duration_s must be finite and > 0 [s], got " +
                           std::to_string(c.duration_s));
  }
  if (c.hot_strut < 0 || c.hot_strut > 5) {
    throw invalid_argument("ThermalScenarioConfig: hot_strut must be 0 .. 5, got " +
                           std::to_string(c.hot_strut));
  }
  const long period = detail::thermal_supervisor_period_cycles(c);
  const int tc = c.transition_cycles == 0 ? static_cast<int>(period) : c.transition_cycles;
  if (tc < 1 || tc > PointingController::kMaxTransitionCycles) {
    throw invalid_argument("ThermalScenarioConfig: transition_cycles must be 0 .. " +
                           std::to_string(PointingController::kMaxTransitionCycles) + ", got " +
                           std::to_string(c.transition_cycles));
  }
  c.protection.validate("ThermalScenarioConfig: protection");
  const double rate = c.base.plant.loop_rate_hz;
  const double dt = 1.0 / rate;
  const SpiralCommand spiral(c.spiral);
  HexapodPlant plant(c.base.plant);
  ControllerParameters cp = loop.controller;
  cp.joint_weight = experiment_weight(c.weighting);
  cp.secondary_weight.setZero();
  PointingController controller(cp, loop.g_alpha, loop.g_beta);
  PointingMapping prepared = controller.mapping();  // the supervisor's own second mapping
  ThermalWeightScheduler scheduler(c.law);
  std::array<CoilThermalModel, 6> coils{CoilThermalModel(c.coil), CoilThermalModel(c.coil),
                                        CoilThermalModel(c.coil), CoilThermalModel(c.coil),
                                        CoilThermalModel(c.coil), CoilThermalModel(c.coil)};
  coils[static_cast<std::size_t>(c.hot_strut)] = CoilThermalModel(c.hot_coil);
  const long n = std::lround(c.duration_s * rate);
  const double full = static_cast<double>(cp.actuator.dac_full_scale_counts);
  const double amps_per_count = cp.actuator.current_per_count_a();
  ThermalRunResult r;
  r.name = adaptive ? "adaptive" : "fixed";
  r.samples = n;
  std::array<double, 6> base{}, limit{};
  for (std::size_t i = 0; i < 6; ++i) {
    base[i] = cp.joint_weight(static_cast<int>(i), static_cast<int>(i));
    r.final_weights[i] = r.peak_weights[i] = base[i];
    r.strut_temperature_peak_c[i] = coils[i].winding_c();
    limit[i] = 1.0;
  }
  double ea2 = 0, eb2 = 0, ta2 = 0, tb2 = 0;
  std::array<double, 6> in2{};
  // The record of the period since the last tick.
  ThermalSample rec;
  double pa2 = 0, pb2 = 0;
  std::array<double, 6> pin2{};
  long pn = 0;
  const auto record = [&](long k) {
    rec.t_s = static_cast<double>(k) / rate;
    const double m = static_cast<double>(std::max(1L, pn));
    rec.alpha_error_rms_rad = std::sqrt(pa2 / m);
    rec.beta_error_rms_rad = std::sqrt(pb2 / m);
    for (std::size_t i = 0; i < 6; ++i) {
      rec.winding_c[i] = coils[i].winding_c();
      rec.weights[i] = r.final_weights[i];
      rec.input_rms_pct[i] = std::sqrt(pin2[i] / m);
      rec.current_limit_fraction[i] = limit[i];
    }
    sink(static_cast<const ThermalSample&>(rec));
    pa2 = pb2 = 0;
    pin2.fill(0.0);
    pn = 0;
  };
  const Eigen::Matrix<double, 4, 4> W2 = Eigen::Matrix<double, 4, 4>::Zero();
  for (long k = 0; k < n; ++k) {
    if (k > 0 && k % period == 0) {
      // The supervisor's tick at this cycle boundary: the temperatures the amplifiers report.
      ++r.supervisor_ticks;
      if (adaptive) {
        ThermalWeightScheduler::Weights temps{};
        for (std::size_t i = 0; i < 6; ++i) temps[i] = coils[i].winding_c();
        if (scheduler.update(temps, static_cast<double>(period) / rate)) {
          Eigen::Matrix<double, 6, 6> W1 = Eigen::Matrix<double, 6, 6>::Zero();
          for (std::size_t i = 0; i < 6; ++i) {
            W1(static_cast<int>(i), static_cast<int>(i)) = base[i] * scheduler.weights()[i];
          }
          Status st = prepared.set_weights(W1, W2);
          if (st == Status::ok) st = controller.begin_weight_transition(prepared, tc);
          if (st == Status::ok) {
            scheduler.published();
            ++r.weight_swaps;
            for (std::size_t i = 0; i < 6; ++i) {
              r.final_weights[i] = W1(static_cast<int>(i), static_cast<int>(i));
              r.peak_weights[i] = std::max(r.peak_weights[i], r.final_weights[i]);
            }
          } else {
            ++r.weight_swap_refusals;
          }
        }
      }
      record(k);
    }
    const double t = static_cast<double>(k) / rate;
    const PsdReading& psd = plant.psd();
    const PointingAngles measured{psd.alpha, psd.beta};
    const PointingAngles command = spiral.sample(t);
    const ControlOutput& o = controller.step(measured, command);
    rec.command = command;
    rec.measured = measured;
    // Each amplifier drives its word clamped to its thermal current limit.
    DacCommand applied = o.dac;
    bool derated = false;
    for (std::size_t i = 0; i < 6; ++i) {
      const double cl = std::floor(limit[i] * full);
      const double w = static_cast<double>(applied[i]);
      if (limit[i] < 1.0) derated = true;
      if (w > cl) applied[i] = static_cast<std::int16_t>(cl);
      if (w < -cl) applied[i] = static_cast<std::int16_t>(-cl);
    }
    const double ea = command.alpha - measured.alpha, eb = command.beta - measured.beta;
    const double ta = command.alpha - plant.pose()(0), tb = command.beta - plant.pose()(1);
    ea2 += ea * ea;
    eb2 += eb * eb;
    ta2 += ta * ta;
    tb2 += tb * tb;
    pa2 += ea * ea;
    pb2 += eb * eb;
    ++pn;
    for (std::size_t i = 0; i < 6; ++i) {
      const double pct = 100.0 * static_cast<double>(o.dac[i]) / full;
      in2[i] += pct * pct;
      pin2[i] += pct * pct;
      r.strut_input_peak_pct[i] = std::max(r.strut_input_peak_pct[i], std::abs(pct));
    }
    r.derated_samples += derated;
    r.dac_clipped_samples += o.dac_saturated != 0;
    r.compensator_saturated_samples += o.compensator_saturated;
    r.psd_clipped_samples += psd.alpha_clipped || psd.beta_clipped;
    plant.step(applied);
    // The coils heat with the current held over the sample; then the protection's new limit.
    for (std::size_t i = 0; i < 6; ++i) {
      (void)coils[i].advance(static_cast<double>(applied[i]) * amps_per_count, dt);
      const double tw = coils[i].winding_c();
      r.strut_temperature_peak_c[i] = std::max(r.strut_temperature_peak_c[i], tw);
      if (tw > c.protection.warning_c) {
        r.time_above_warning_s[i] += dt;
        if (r.first_warning_s[i] < 0.0) r.first_warning_s[i] = static_cast<double>(k + 1) / rate;
      }
      limit[i] = c.protection.current_limit_fraction(tw);
    }
  }
  record(n);
  const double nn = static_cast<double>(std::max(1L, n));
  r.alpha_rms_urad = 1e6 * std::sqrt(ea2 / nn);
  r.beta_rms_urad = 1e6 * std::sqrt(eb2 / nn);
  r.alpha_true_rms_urad = 1e6 * std::sqrt(ta2 / nn);
  r.beta_true_rms_urad = 1e6 * std::sqrt(tb2 / nn);
  for (std::size_t i = 0; i < 6; ++i) {
    r.strut_input_rms_pct[i] = std::sqrt(in2[i] / nn);
    r.strut_temperature_final_c[i] = coils[i].winding_c();
  }
  return r;
}

/// As above without recording.
inline ThermalRunResult run_thermal_case(const ThermalScenarioConfig& c, const PointingLoop& loop,
                                         bool adaptive) {
  return run_thermal_case(c, loop, adaptive, [](const ThermalSample&) {});
}

struct ThermalScenarioResult {
  ThermalRunResult fixed;     ///< the base weighting throughout
  ThermalRunResult adaptive;  ///< the supervisor re-weights
};

/// Runs both thermal runs; `sink(const char* run, const ThermalSample&)` sees the records of each
/// (run = "fixed", "adaptive").
template <typename Sink>
ThermalScenarioResult run_thermal_scenario(const ThermalScenarioConfig& c, Sink&& sink) {
  const PointingLoop loop = design_pointing_loop(c.base.plant, c.base.design);
  ThermalScenarioResult r;
  r.fixed = run_thermal_case(c, loop, false, [&](const ThermalSample& s) { sink("fixed", s); });
  r.adaptive =
      run_thermal_case(c, loop, true, [&](const ThermalSample& s) { sink("adaptive", s); });
  return r;
}

inline ThermalScenarioResult run_thermal_scenario(const ThermalScenarioConfig& c) {
  return run_thermal_scenario(c, [](const char*, const ThermalSample&) {});
}

}  // namespace primap
