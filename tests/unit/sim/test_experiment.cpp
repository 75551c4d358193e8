// The paper's experiment on the simulated rig: the full 16 s
// spiral for Wa, Wb, Wc through the library code, and the primap-experiment tool's interface.
// Summary figures are recomputed here from the recorded time series (independent of the
// runner's own accumulation).

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "primap/sim/experiment.hpp"

#ifdef PRIMAP_EXPERIMENT_EXE
#include <nlohmann/json.hpp>
#endif

namespace {

using primap::ExperimentConfig;
using primap::ExperimentSample;
using primap::WeightingResult;
using testing::HasSubstr;

/// One full run of the three weightings with the defaults, shared by the tests below.
const std::array<WeightingResult, 3>& default_run() {
  static const std::array<WeightingResult, 3> r = primap::run_paper_experiment(ExperimentConfig{});
  return r;
}

double odd_rms(const WeightingResult& r, int first) {  // struts first+1, first+3, first+5
  double s = 0;
  for (int i = first; i < 6; i += 2) s += r.strut_input_rms_pct[static_cast<std::size_t>(i)];
  return s / 3;
}

TEST(PaperExperiment, TrackingErrorOfThePapersOrderAndAlmostIdentical) {
  const auto& r = default_run();
  double amin = 1e9, amax = 0, bmin = 1e9, bmax = 0;
  for (const WeightingResult& w : r) {
    std::printf("%s: alpha %.3f urad, beta %.3f urad (true: %.3f, %.3f)\n", w.name.c_str(),
                w.alpha_rms_urad, w.beta_rms_urad, w.alpha_true_rms_urad, w.beta_true_rms_urad);
    EXPECT_GE(w.alpha_rms_urad, 1.0) << w.name;
    EXPECT_LE(w.alpha_rms_urad, 5.0) << w.name;
    EXPECT_GE(w.beta_rms_urad, 1.0) << w.name;
    EXPECT_LE(w.beta_rms_urad, 5.0) << w.name;
    EXPECT_EQ(w.samples, 32000);
    amin = std::min(amin, w.alpha_rms_urad);
    amax = std::max(amax, w.alpha_rms_urad);
    bmin = std::min(bmin, w.beta_rms_urad);
    bmax = std::max(bmax, w.beta_rms_urad);
  }
  EXPECT_LE(amax, 1.2 * amin);
  EXPECT_LE(bmax, 1.2 * bmin);
}

TEST(PaperExperiment, WeightingsMoveTheInputsBetweenStrutFamilies) {
  const auto& r = default_run();
  const WeightingResult &wa = r[0], &wb = r[1], &wc = r[2];
  for (int i = 0; i < 6; i += 2) {
    // Wb weights struts 1, 3, 5 twice: their inputs drop below Wa's ...
    EXPECT_LT(wb.strut_input_rms_pct[i], wa.strut_input_rms_pct[i]) << "strut " << i + 1;
    // ... and struts 2, 4, 6 pay for it (paper: "the price paid for this decrease").
    EXPECT_GT(wb.strut_input_rms_pct[i + 1], wa.strut_input_rms_pct[i + 1]) << "strut " << i + 2;
    // Wc weights struts 2, 4, 6: their inputs drop below Wb's.
    EXPECT_LT(wc.strut_input_rms_pct[i + 1], wb.strut_input_rms_pct[i + 1]) << "strut " << i + 2;
    EXPECT_GT(wc.strut_input_rms_pct[i], wb.strut_input_rms_pct[i]) << "strut " << i + 1;
  }
  std::printf(
      "mean RMS input of struts 1,3,5 / 2,4,6 [%%]: Wa %.2f / %.2f, Wb %.2f / %.2f, "
      "Wc %.2f / %.2f\n",
      odd_rms(wa, 0), odd_rms(wa, 1), odd_rms(wb, 0), odd_rms(wb, 1), odd_rms(wc, 0),
      odd_rms(wc, 1));
}

TEST(PaperExperiment, InsideTheStrokeAndNoSaturation) {
  for (const WeightingResult& w : default_run()) {
    EXPECT_LT(w.peak_stroke_fraction, 1.0) << w.name;
    EXPECT_GT(w.peak_stroke_fraction, 0.05) << w.name;  // the spiral does move the struts
    EXPECT_EQ(w.dac_saturated_samples, 0) << w.name;
    EXPECT_EQ(w.stroke_limited_samples, 0) << w.name;
    EXPECT_EQ(w.compensator_saturated_samples, 0) << w.name;
    EXPECT_EQ(w.psd_clipped_samples, 0) << w.name;
    for (double p : w.strut_input_peak_pct) EXPECT_LT(p, 100.0) << w.name;
  }
}

TEST(PaperExperiment, SummaryMatchesTheRecordedTimeSeries) {
  const ExperimentConfig cfg;
  const primap::PointingLoop loop = primap::design_pointing_loop(cfg.plant, cfg.design);
  const auto ws = primap::paper_weightings();
  std::vector<ExperimentSample> rec;
  const WeightingResult r =
      primap::run_weighting(cfg, loop, ws[1], [&](const ExperimentSample& s) { rec.push_back(s); });
  ASSERT_EQ(rec.size(), 32000u);
  double ea = 0, eb = 0;
  std::array<double, 6> in2{}, peak{}, dl{};
  for (const ExperimentSample& s : rec) {
    // The command is the model page's spiral, by its closed form.
    const double tau = s.t_s / 16.0, ph = 2 * std::acos(-1.0) * 2 * tau;
    ASSERT_NEAR(s.command.alpha, 500e-6 * tau * std::cos(ph), 1e-15);
    ASSERT_NEAR(s.command.beta, 500e-6 * tau * std::sin(ph), 1e-15);
    ea += std::pow(s.command.alpha - s.measured.alpha, 2);
    eb += std::pow(s.command.beta - s.measured.beta, 2);
    for (std::size_t i = 0; i < 6; ++i) {
      const double pct = 100.0 * s.dac[i] / 32767.0;
      in2[i] += pct * pct;
      peak[i] = std::max(peak[i], std::abs(pct));
      dl[i] = std::max(dl[i], std::abs(s.strut_displacement(static_cast<int>(i))));
    }
  }
  const double n = static_cast<double>(rec.size());
  EXPECT_NEAR(r.alpha_rms_urad, 1e6 * std::sqrt(ea / n), 1e-9);
  EXPECT_NEAR(r.beta_rms_urad, 1e6 * std::sqrt(eb / n), 1e-9);
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_NEAR(r.strut_input_rms_pct[i], std::sqrt(in2[i] / n), 1e-9);
    EXPECT_EQ(r.strut_input_peak_pct[i], peak[i]);
    EXPECT_EQ(r.strut_peak_displacement_m[i], dl[i]);
  }
  // Same weighting and seed as default_run(): deterministic.
  EXPECT_EQ(r.alpha_rms_urad, default_run()[1].alpha_rms_urad);
}

TEST(PaperExperiment, ExactKinematicsAndOtherSeedsKeepTheProperties) {
  ExperimentConfig cfg;
  cfg.plant.exact_kinematics = true;
  const auto exact = primap::run_paper_experiment(cfg);
  for (std::size_t w = 0; w < 3; ++w) {
    EXPECT_EQ(exact[w].kinematics_failures, 0);
    // The paper's claim that J is constant over the workspace: the error changes by < 2 %.
    EXPECT_NEAR(exact[w].alpha_rms_urad, default_run()[w].alpha_rms_urad,
                0.02 * default_run()[w].alpha_rms_urad);
    EXPECT_NEAR(exact[w].beta_rms_urad, default_run()[w].beta_rms_urad,
                0.02 * default_run()[w].beta_rms_urad);
  }
  // Three separate noise realisations, like three separate experiments.
  std::array<WeightingResult, 3> sep;
  const primap::PointingLoop loop = primap::design_pointing_loop(cfg.plant, cfg.design);
  for (std::size_t w = 0; w < 3; ++w) {
    ExperimentConfig c;
    c.plant.seed = 10 + w;
    sep[w] = primap::run_weighting(c, loop, primap::paper_weightings()[w]);
    EXPECT_GE(sep[w].alpha_rms_urad, 1.0);
    EXPECT_LE(sep[w].beta_rms_urad, 5.0);
  }
  for (std::size_t a = 0; a < 3; ++a) {
    for (std::size_t b = 0; b < 3; ++b)
      EXPECT_LE(sep[a].alpha_rms_urad, 1.2 * sep[b].alpha_rms_urad);
  }
  for (int i = 0; i < 6; i += 2)
    EXPECT_LT(sep[1].strut_input_rms_pct[i], sep[0].strut_input_rms_pct[i]);
}

TEST(PaperExperiment, ThreeWeightingsRunUnderFiveSeconds) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto r = primap::run_paper_experiment(ExperimentConfig{});
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("three 16 s weightings (with the loop design) in %.3f s\n", s);
  RecordProperty("run_time_s", std::to_string(s));
#ifdef NDEBUG
  EXPECT_LT(s, 5.0);  // the budget, for an optimised build (Release: about 0.06 s)
#else
  EXPECT_LT(s, 60.0);  // unoptimised Eigen is ~60x slower (Debug: about 4 s)
#endif
  EXPECT_EQ(r[2].samples, 32000);
}

TEST(PaperExperiment, RejectsBadDuration) {
  ExperimentConfig cfg;
  cfg.duration_s = 0.0;
  EXPECT_THROW(primap::run_paper_experiment(cfg), primap::invalid_argument);
}

// ---- Limits: saturation and a strut failure -----------------------------------------

using primap::LimitsRunResult;

/// Both axes of `a` at most `factor` x those of `b`.
void expect_rms_at_most(const LimitsRunResult& a, double factor, const LimitsRunResult& b) {
  EXPECT_LE(a.alpha_rms_urad, factor * b.alpha_rms_urad) << a.name << " vs " << b.name;
  EXPECT_LE(a.beta_rms_urad, factor * b.beta_rms_urad) << a.name << " vs " << b.name;
}

void print_run(const LimitsRunResult& r) {
  std::printf(
      "%-12s alpha %7.3f beta %7.3f urad, DAC clipped %6.2f %%, major scale min %.4f, SDOF error "
      "RMS "
      "gamma %.1f urad, tx %.1f ty %.1f tz %.1f um\n",
      r.name.c_str(), r.alpha_rms_urad, r.beta_rms_urad, r.dac_clipped_pct, r.major_scale_min,
      1e6 * r.sdof_error_rms[0], 1e6 * r.sdof_error_rms[1], 1e6 * r.sdof_error_rms[2],
      1e6 * r.sdof_error_rms[3]);
}

const primap::SaturationScenarioResult& saturation_run() {
  static const primap::SaturationScenarioResult r =
      primap::run_saturation_scenario(primap::SaturationScenarioConfig{});
  return r;
}

TEST(SaturationScenario, ThePlainMappingClipsAndTheBoundedOneMeetsTheSpiral) {
  const primap::SaturationScenarioConfig cfg;
  // The spiral is within what the rig can do: the command within the daemon's and the PSD's
  // +/- 5 mrad, and (checked below) the box admits it all the time.
  EXPECT_LT(cfg.spiral.amplitude_rad, 5e-3);
  EXPECT_EQ(cfg.weighting, primap::ExperimentWeighting::Wb);
  const auto& r = saturation_run();
  for (const LimitsRunResult* x : {&r.unsaturated, &r.clipped, &r.bounded}) print_run(*x);
  // The goals.
  EXPECT_GE(r.clipped.dac_clipped_pct, 5.0);
  EXPECT_EQ(r.bounded.dac_clipped_samples, 0);
  EXPECT_EQ(r.bounded.dac_clipped_pct, 0.0);
  expect_rms_at_most(r.bounded, 0.5, r.clipped);
  expect_rms_at_most(r.bounded, 1.5, r.unsaturated);
  // Why: the box never had to scale the demand, and nothing else limited.
  EXPECT_EQ(r.bounded.major_scale_min, 1.0);
  EXPECT_EQ(r.bounded.major_scaled_samples, 0);
  EXPECT_EQ(r.bounded.stroke_limited_samples, 0);
  EXPECT_EQ(r.bounded.compensator_saturated_samples, 0);
  EXPECT_GT(r.clipped.compensator_saturated_samples, 0);  // clipping cost the loop its authority
  EXPECT_EQ(r.clipped.major_scale_min, 1.0);              // (the plain mapping never scales)
  for (const LimitsRunResult* x : {&r.unsaturated, &r.clipped, &r.bounded}) {
    EXPECT_EQ(x->psd_clipped_samples, 0) << x->name;
    EXPECT_LT(x->peak_stroke_fraction, 1.0) << x->name;  // the plant stayed inside the stroke
  }
  EXPECT_EQ(r.unsaturated.dac_clipped_samples, 0);
  EXPECT_EQ(r.unsaturated.samples, 32000);
  EXPECT_EQ(r.clipped.samples, 80000);
  // The unsaturated run is the paper's Wb run.
  EXPECT_NEAR(r.unsaturated.alpha_rms_urad, default_run()[1].alpha_rms_urad, 1e-12);
  EXPECT_NEAR(r.unsaturated.beta_rms_urad, default_run()[1].beta_rms_urad, 1e-12);
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_NEAR(r.unsaturated.strut_input_rms_pct[i], default_run()[1].strut_input_rms_pct[i],
                1e-12);
  }
  // The bounded mapping uses all of the box: struts 2, 4, 6 at its edge, 1, 3, 5 take more load.
  for (std::size_t i = 1; i < 6; i += 2)
    EXPECT_GT(r.bounded.strut_input_peak_pct[i], 99.99) << i + 1;
  EXPECT_GT(r.bounded.strut_input_peak_pct[4], r.clipped.strut_input_peak_pct[4] + 5.0);
}

TEST(SaturationScenario, FiguresMatchTheRecordedTimeSeries) {
  primap::SaturationScenarioConfig cfg;
  cfg.duration_s = 30.0;  // part of the spiral: another window, the same definitions
  std::map<std::string, std::vector<ExperimentSample>> rec;
  const auto r = primap::run_saturation_scenario(
      cfg, [&](const char* run, const ExperimentSample& s) { rec[run].push_back(s); });
  const double cpm = 52427200.0;
  const Eigen::Matrix<double, 4, 6> Js = primap::CubicHexapod{}.jacobian().bottomRows<4>();
  for (const LimitsRunResult* x : {&r.unsaturated, &r.clipped, &r.bounded}) {
    const std::vector<ExperimentSample>& v = rec[x->name];
    ASSERT_EQ(static_cast<long>(v.size()), x->samples) << x->name;
    double ea = 0, eb = 0, smin = 1;
    long clipped = 0;
    std::array<double, 4> es{};
    for (const ExperimentSample& s : v) {
      ea += std::pow(s.command.alpha - s.measured.alpha, 2);
      eb += std::pow(s.command.beta - s.measured.beta, 2);
      bool full = false;
      Eigen::Matrix<double, 6, 1> dl;
      for (std::size_t i = 0; i < 6; ++i) {
        full = full || std::abs(s.dac[i]) == 32767;
        dl(static_cast<int>(i)) = s.dac[i] / cpm;
      }
      if (s.dac_saturated != 0) {
        EXPECT_TRUE(full);  // a clamped word sits at full scale
      }
      clipped += s.dac_saturated != 0;
      smin = std::min(smin, s.major_scale);
      const Eigen::Vector4d e = Js * dl;  // dxs = 0
      for (int j = 0; j < 4; ++j) es[static_cast<std::size_t>(j)] += e(j) * e(j);
    }
    const double n = static_cast<double>(v.size());
    EXPECT_NEAR(x->alpha_rms_urad, 1e6 * std::sqrt(ea / n), 1e-9) << x->name;
    EXPECT_NEAR(x->beta_rms_urad, 1e6 * std::sqrt(eb / n), 1e-9) << x->name;
    EXPECT_EQ(x->dac_clipped_samples, clipped) << x->name;
    EXPECT_NEAR(x->dac_clipped_pct, 100.0 * static_cast<double>(clipped) / n, 1e-12) << x->name;
    EXPECT_EQ(x->major_scale_min, smin) << x->name;
    for (std::size_t j = 0; j < 4; ++j) {
      EXPECT_NEAR(x->sdof_error_rms[j], std::sqrt(es[j] / n), 1e-12) << x->name << " " << j;
    }
  }
}

TEST(SaturationScenario, PastTheCompensatorLimitsTheBoundedMappingStillNeverClips) {
  // 4.5 mrad: beyond the compensators' output limits (design.hpp: the pure tilt that takes the
  // most loaded strut to full scale under Wa: 3.77 mrad for alpha, 4.35 for beta), which cap the
  // demand before the box does. Tracking suffers, but no word is ever clamped.
  primap::SaturationScenarioConfig cfg;
  cfg.spiral.amplitude_rad = 4.5e-3;
  const auto r = primap::run_saturation_scenario(cfg);
  print_run(r.bounded);
  EXPECT_GT(r.bounded.compensator_saturated_samples, 0);
  EXPECT_EQ(r.bounded.dac_clipped_samples, 0);
  EXPECT_EQ(r.bounded.stroke_limited_samples, 0);
  EXPECT_GT(r.clipped.dac_clipped_pct, 30.0);
}

const primap::StrutFailureScenarioResult& failure_run() {
  static const primap::StrutFailureScenarioResult r =
      primap::run_strut_failure_scenario(primap::StrutFailureScenarioConfig{});
  return r;
}

TEST(StrutFailureScenario, ReconfiguredKeepsPointingOnFiveStruts) {
  const primap::StrutFailureScenarioConfig cfg;
  EXPECT_EQ(cfg.failed_strut, 2);  // strut 3
  EXPECT_EQ(cfg.failure_time_s, 8.0);
  const auto& r = failure_run();
  for (const LimitsRunResult* x : {&r.healthy, &r.unadapted, &r.reconfigured}) print_run(*x);
  // The goals: at most 2x the healthy RMS after the failure, zero input on strut 3.
  expect_rms_at_most(r.reconfigured, 2.0, r.healthy);
  EXPECT_EQ(r.reconfigured.strut_input_rms_pct[2], 0.0);
  EXPECT_EQ(r.reconfigured.strut_input_peak_pct[2], 0.0);
  EXPECT_EQ(r.reconfigured.lock_status, primap::Status::ok);
  EXPECT_EQ(r.reconfigured.lock_sample, 16000);
  EXPECT_EQ(r.reconfigured.failure_sample, 16000);
  // Unadapted: the loop still commands the dead strut and tracks worse.
  EXPECT_GT(r.unadapted.strut_input_rms_pct[2], 1.0);
  EXPECT_GT(r.unadapted.alpha_rms_urad, r.reconfigured.alpha_rms_urad);
  EXPECT_GT(r.unadapted.beta_rms_urad, 1.2 * r.reconfigured.beta_rms_urad);
  EXPECT_EQ(r.unadapted.lock_sample, -1);
  // The other five struts take over (more input than healthy), nothing saturates.
  for (std::size_t i : {0u, 1u, 3u, 4u, 5u}) {
    EXPECT_GT(r.reconfigured.strut_input_rms_pct[i], r.healthy.strut_input_rms_pct[i]) << i + 1;
  }
  for (const LimitsRunResult* x : {&r.healthy, &r.unadapted, &r.reconfigured}) {
    EXPECT_EQ(x->samples, 16000) << x->name;  // the window: t >= 8 s
    EXPECT_EQ(x->dac_clipped_samples, 0) << x->name;
    EXPECT_EQ(x->psd_clipped_samples, 0) << x->name;
  }
  EXPECT_EQ(r.healthy.failure_sample, -1);
}

TEST(StrutFailureScenario, TheFailedAmplifierGetsNoCurrentAndALateLockStillRecovers) {
  primap::StrutFailureScenarioConfig cfg;
  cfg.failed_strut = 0;
  cfg.failure_time_s = 4.0;
  cfg.detection_delay_cycles = 6;  // the daemon's worst case for one status poll per cycle
  cfg.base.duration_s = 10.0;
  std::map<std::string, std::vector<ExperimentSample>> rec;
  const auto r = primap::run_strut_failure_scenario(
      cfg, [&](const char* run, const ExperimentSample& s) { rec[run].push_back(s); });
  print_run(r.reconfigured);
  EXPECT_EQ(r.reconfigured.lock_sample, 8006);
  expect_rms_at_most(r.reconfigured, 2.0, r.healthy);
  // Strut 1's words: nonzero only in the 6 detection cycles after the failure.
  const std::vector<ExperimentSample>& v = rec["reconfigured"];
  ASSERT_EQ(v.size(), 20000u);
  int nonzero_after = 0;
  for (std::size_t k = 8000; k < v.size(); ++k) {
    nonzero_after += v[k].dac[0] != 0;
    if (k >= 8006) {
      ASSERT_EQ(v[k].dac[0], 0) << k;
    }
  }
  EXPECT_LE(nonzero_after, 6);
  EXPECT_GT(r.reconfigured.strut_input_peak_pct[0], 0.0);
  // The healthy and failed runs share everything before the failure.
  for (std::size_t k = 0; k < 8000; k += 97) {
    ASSERT_EQ(rec["healthy"][k].dac, rec["unadapted"][k].dac) << k;
    ASSERT_EQ(rec["healthy"][k].measured.alpha, rec["reconfigured"][k].measured.alpha) << k;
  }
  EXPECT_NE(rec["healthy"][8100].measured.alpha, rec["unadapted"][8100].measured.alpha);
}

TEST(StrutFailureScenario, RejectsBadSpecs) {
  primap::LimitsRunSpec spec;
  const ExperimentConfig cfg;
  const primap::PointingLoop loop = primap::design_pointing_loop(cfg.plant, cfg.design);
  spec.failed_strut = 6;
  EXPECT_THROW(primap::run_limits_case(cfg, loop, spec), primap::invalid_argument);
  spec.failed_strut = 1;
  spec.detection_delay_cycles = -1;
  EXPECT_THROW(primap::run_limits_case(cfg, loop, spec), primap::invalid_argument);
  spec.detection_delay_cycles = 0;
  spec.window_start_s = 16.0;
  EXPECT_THROW(primap::run_limits_case(cfg, loop, spec), primap::invalid_argument);
}

// ---- Thermal protection by re-weighting ----------------------------------------------
using primap::ThermalRunResult;
using primap::ThermalSample;

struct ThermalRecorded {
  primap::ThermalScenarioResult r;
  std::map<std::string, std::vector<ThermalSample>> rec;
};

/// The full default thermal scenario (600 s of simulated time, about a second), with its records.
const ThermalRecorded& thermal_run() {
  static const ThermalRecorded t = [] {
    ThermalRecorded x;
    x.r = primap::run_thermal_scenario(
        primap::ThermalScenarioConfig{},
        [&](const char* run, const ThermalSample& s) { x.rec[run].push_back(s); });
    return x;
  }();
  return t;
}

void print_thermal_run(const ThermalRunResult& r) {
  std::printf("%s: alpha %.3f urad, beta %.3f urad, %ld swaps; peak T / input RMS / weight:",
              r.name.c_str(), r.alpha_rms_urad, r.beta_rms_urad, r.weight_swaps);
  for (std::size_t i = 0; i < 6; ++i) {
    std::printf(" %.1f C / %.2f %% / %.3f%s", r.strut_temperature_peak_c[i],
                r.strut_input_rms_pct[i], r.final_weights[i], i < 5 ? "," : "\n");
  }
}

TEST(ThermalScenario, AdaptiveWeightsKeepTheHotStrutBelowTheWarningAndThePointingUnchanged) {
  const primap::ThermalScenarioConfig cfg;
  ASSERT_EQ(cfg.hot_strut, 0);  // strut 1, in 55 C air
  ASSERT_EQ(cfg.hot_coil.ambient_c, 55.0);
  ASSERT_EQ(cfg.protection.warning_c, 80.0);
  const ThermalRecorded& t = thermal_run();
  const ThermalRunResult &f = t.r.fixed, &a = t.r.adaptive;
  print_thermal_run(f);
  print_thermal_run(a);
  const double warning = cfg.protection.warning_c;
  // The goals. Fixed: the hot strut passes the warning ...
  EXPECT_GT(f.strut_temperature_peak_c[0], warning);
  EXPECT_GT(f.first_warning_s[0], 60.0);
  EXPECT_GT(f.time_above_warning_s[0], 60.0);
  // ... adaptive keeps every strut below it, cuts the hot strut's input RMS by at least 30 % and
  // keeps the pointing RMS within 1.2 x fixed.
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_LT(a.strut_temperature_peak_c[i], warning) << "strut " << i + 1;
    EXPECT_EQ(a.first_warning_s[i], -1.0) << "strut " << i + 1;
    EXPECT_EQ(a.time_above_warning_s[i], 0.0) << "strut " << i + 1;
  }
  EXPECT_LE(a.strut_input_rms_pct[0], 0.7 * f.strut_input_rms_pct[0]);
  EXPECT_LE(a.alpha_rms_urad, 1.2 * f.alpha_rms_urad);
  EXPECT_LE(a.beta_rms_urad, 1.2 * f.beta_rms_urad);
  // The work moved to the cool struts; none of it is lost to the amplifiers' protection.
  for (std::size_t i = 1; i < 6; ++i) {
    EXPECT_GT(a.strut_input_rms_pct[i], f.strut_input_rms_pct[i]) << "strut " << i + 1;
  }
  for (const ThermalRunResult* x : {&f, &a}) {
    EXPECT_EQ(x->samples, 1200000) << x->name;
    EXPECT_EQ(x->supervisor_ticks, 5999) << x->name;
    EXPECT_EQ(x->derated_samples, 0) << x->name;
    EXPECT_EQ(x->dac_clipped_samples, 0) << x->name;
    EXPECT_EQ(x->psd_clipped_samples, 0) << x->name;
    EXPECT_EQ(x->weight_swap_refusals, 0) << x->name;
  }
  // Fixed: Wa throughout. Adaptive: the hot strut's weight rose, its cool neighbours' did not
  // (struts 2, 3, 5, 6 stay below the knee; strut 4, opposite the hot one, passes it a little).
  EXPECT_EQ(f.weight_swaps, 0);
  EXPECT_EQ(f.final_weights, (std::array<double, 6>{1, 1, 1, 1, 1, 1}));
  EXPECT_GT(a.weight_swaps, 10);
  EXPECT_LT(a.weight_swaps, 600);  // published on a 1 % change, not every tick
  EXPECT_GT(a.final_weights[0], 1.3);
  EXPECT_LE(a.peak_weights[0], cfg.law.max_weight);
  for (std::size_t i : {1u, 2u, 4u, 5u}) EXPECT_EQ(a.peak_weights[i], 1.0) << "strut " << i + 1;
}

TEST(ThermalScenario, RecordsAgreeWithTheSummaryAndThePointingIsTheSameEveryTick) {
  const ThermalRecorded& t = thermal_run();
  const std::vector<ThermalSample>& f = t.rec.at("fixed");
  const std::vector<ThermalSample>& a = t.rec.at("adaptive");
  ASSERT_EQ(f.size(), 6000u);  // every 0.1 s and at the end, each over 200 cycles
  ASSERT_EQ(a.size(), 6000u);
  for (const auto& [run, v] : t.rec) {
    const ThermalRunResult& r = run == "fixed" ? t.r.fixed : t.r.adaptive;
    double sa = 0, sb = 0;
    std::array<double, 6> peak{}, in2{};
    for (const ThermalSample& s : v) {
      sa += s.alpha_error_rms_rad * s.alpha_error_rms_rad;
      sb += s.beta_error_rms_rad * s.beta_error_rms_rad;
      for (std::size_t i = 0; i < 6; ++i) {
        peak[i] = std::max(peak[i], s.winding_c[i]);
        in2[i] += s.input_rms_pct[i] * s.input_rms_pct[i];
        EXPECT_EQ(s.current_limit_fraction[i], 1.0);
      }
    }
    const double n = static_cast<double>(v.size());
    EXPECT_NEAR(1e6 * std::sqrt(sa / n), r.alpha_rms_urad, 1e-9) << run;
    EXPECT_NEAR(1e6 * std::sqrt(sb / n), r.beta_rms_urad, 1e-9) << run;
    for (std::size_t i = 0; i < 6; ++i) {
      EXPECT_NEAR(std::sqrt(in2[i] / n), r.strut_input_rms_pct[i], 1e-9)
          << run << " strut " << i + 1;
      EXPECT_LE(peak[i], r.strut_temperature_peak_c[i]) << run;
      EXPECT_GE(peak[i], r.strut_temperature_peak_c[i] - 0.01)
          << run;  // heats by < 0.01 K per 0.1 s
    }
    EXPECT_EQ(v.back().t_s, 600.0);
    EXPECT_EQ(v.back().weights, r.final_weights);
  }
  // Re-weighting moves strut work, not the pointing: W1 does not enter the MDOF (Jm Gm = I for
  // every W1 and every blend), so each tick's RMS error matches the fixed run's, apart from the
  // DAC rounding of other words.
  for (std::size_t k = 0; k < f.size(); ++k) {
    ASSERT_LE(a[k].alpha_error_rms_rad, 1.05 * f[k].alpha_error_rms_rad + 0.02e-6) << f[k].t_s;
    ASSERT_LE(a[k].beta_error_rms_rad, 1.05 * f[k].beta_error_rms_rad + 0.02e-6) << f[k].t_s;
  }
  // The weights follow the law: the hot strut's stays 1 until its coil passes the knee, then grows
  // by at most max_rate_per_s per supervisor period.
  const primap::ThermalWeightLaw law;
  for (std::size_t k = 1; k < a.size(); ++k) {
    ASSERT_LE(a[k].weights[0] - a[k - 1].weights[0], law.max_rate_per_s * 0.1 + 1e-12) << a[k].t_s;
    if (a[k].winding_c[0] < law.knee_c && a[k].t_s < 60.0) {
      ASSERT_EQ(a[k].weights[0], 1.0) << a[k].t_s;
    }
  }
}

TEST(ThermalScenario, SpiralAimsAtTheHotStrutAndBadConfigsAreRefused) {
  const primap::ControllerParameters cp;
  const primap::SpiralParameters s = primap::thermal_spiral_toward(0, cp.jacobian, 2000e-6, 30.0);
  EXPECT_NEAR(s.turns, 11.0 / 6.0, 1e-12);  // ThermalScenarioConfig's default
  EXPECT_NEAR(primap::ThermalScenarioConfig{}.spiral.turns, s.turns, 1e-12);
  const primap::PointingMapping m(cp.jacobian, Eigen::Matrix<double, 6, 6>::Identity(),
                                  Eigen::Matrix4d::Zero());
  for (int i = 0; i < 6; ++i) {
    // The end point lies along strut i's row of Gm: that strut's share is the largest.
    const primap::SpiralParameters si =
        primap::thermal_spiral_toward(i, cp.jacobian, 2000e-6, 30.0);
    const primap::PointingAngles end = primap::SpiralCommand(si).sample(1e9);
    const Eigen::Matrix<double, 6, 1> dl = m.major_gain() * Eigen::Vector2d(end.alpha, end.beta);
    EXPECT_NEAR(std::fabs(dl(i)), dl.cwiseAbs().maxCoeff(), 1e-12) << i;
    EXPECT_NEAR(std::fabs(dl(i)), 2000e-6 * m.major_gain().row(i).norm(), 1e-12) << i;
  }
  EXPECT_THROW(primap::thermal_spiral_toward(6, cp.jacobian, 1e-3, 1.0), primap::invalid_argument);
  const ExperimentConfig base;
  const primap::PointingLoop loop = primap::design_pointing_loop(base.plant, base.design);
  const auto bad = [&](auto change) {
    primap::ThermalScenarioConfig c;
    c.duration_s = 1.0;
    change(c);
    EXPECT_THROW(primap::run_thermal_case(c, loop, true), primap::invalid_argument);
  };
  bad([](primap::ThermalScenarioConfig& c) { c.hot_strut = 6; });
  bad([](primap::ThermalScenarioConfig& c) { c.duration_s = 0.0; });
  bad([](primap::ThermalScenarioConfig& c) { c.supervisor_rate_hz = 20.0; });  // above 10 Hz
  bad([](primap::ThermalScenarioConfig& c) { c.supervisor_rate_hz = 3.0; });   // 666.7 cycles
  bad([](primap::ThermalScenarioConfig& c) { c.transition_cycles = -1; });
  bad([](primap::ThermalScenarioConfig& c) { c.hot_coil.housing_to_ambient_k_per_w = 0.0; });
  bad([](primap::ThermalScenarioConfig& c) { c.protection.derate_start_c = 70.0; });  // < warning
  bad([](primap::ThermalScenarioConfig& c) { c.law.full_c = c.law.knee_c; });
}

// ---- Hierarchy scenario (experiment.hpp, "Hierarchy") ------------------------------------

const primap::HierarchyScenarioResult& hierarchy_run() {
  static const primap::HierarchyScenarioResult r =
      primap::run_hierarchy_scenario(primap::HierarchyScenarioConfig{});
  return r;
}

TEST(HierarchyScenario, ThreeLevelsPointAsTwoAndHoldTheImagePlane) {
  const auto& r = hierarchy_run();
  const primap::HierarchyRunResult& a = r.two_level;
  const primap::HierarchyRunResult& b = r.three_level;
  // Both meet J_{alpha,beta} dl = dxm exactly, so on the same noise realisation the pointing
  // is the same within the noise (the paired difference is far below the PSD noise).
  EXPECT_NEAR(b.alpha_rms_urad, a.alpha_rms_urad, 0.05 * a.alpha_rms_urad);
  EXPECT_NEAR(b.beta_rms_urad, a.beta_rms_urad, 0.05 * a.beta_rms_urad);
  EXPECT_NEAR(b.alpha_true_rms_urad, a.alpha_true_rms_urad, 0.05 * a.alpha_true_rms_urad);
  // ... and both of the order of the paper's Table 1 (Wb: 2.24, 3.27 urad).
  EXPECT_LT(a.alpha_rms_urad, 2.0 * primap::PaperTable1::alpha_rms_urad[1]);
  // The open-loop check: the mapped displacements of three levels have J_{tx,ty} dl = 0 to
  // round-off (|dl| ~ 1e-4 m); two levels move the image plane by tens of um.
  EXPECT_LT(b.mapped_txty_max_m, 1e-12);
  EXPECT_GT(a.mapped_txty_max_m, 10e-6);
  EXPECT_LT(a.mapped_mdof_error_max_rad, 1e-15);
  EXPECT_LT(b.mapped_mdof_error_max_rad, 1e-15);
  // The true image-plane translation: what is left with three levels is the plant's dynamics
  // and disturbance response, far below the two-level mapping's.
  EXPECT_LT(b.tx_rms_um, 0.1 * a.tx_rms_um);
  EXPECT_LT(b.ty_rms_um, 0.1 * a.ty_rms_um);
  EXPECT_GT(a.tx_rms_um, 10.0);
  EXPECT_EQ(a.dac_saturated_samples + b.dac_saturated_samples, 0);
}

TEST(HierarchyScenario, ThePriceIsPaidOnTheStrutsWbMakesExpensive) {
  // Wb = diag(2,1,2,1,2,1) makes struts 1, 3, 5 expensive: two levels put the pointing on
  // struts 2, 4, 6; holding tx, ty takes away that freedom, so three levels load the odd
  // struts more and the Wb-weighted input grows (level 3 minimises it over a smaller set).
  const auto& r = hierarchy_run();
  const auto& a = r.two_level.strut_input_rms_pct;
  const auto& b = r.three_level.strut_input_rms_pct;
  double wa = 0, wb = 0;
  const double w[6] = {2, 1, 2, 1, 2, 1};
  for (std::size_t i = 0; i < 6; ++i) {
    wa += w[i] * w[i] * a[i] * a[i];
    wb += w[i] * w[i] * b[i] * b[i];
    if (i % 2 == 0) {
      EXPECT_GT(b[i], 1.5 * a[i]) << "strut " << i + 1;
    } else {
      EXPECT_LT(b[i], a[i]) << "strut " << i + 1;
    }
  }
  EXPECT_GT(wb, 1.2 * wa);
}

TEST(HierarchyScenario, WithoutTheStrutDisturbanceTheImagePlaneStaysAtTheDacResolution) {
  // The residual tx, ty of three levels is the response to the strut-force disturbance: without
  // it (and without PSD noise) the true tx, ty stay within the DAC rounding (1 count = 0.019 um
  // of one strut), while two levels still move them by ~25 um RMS.
  primap::HierarchyScenarioConfig c;
  c.base.plant.disturbance_force_rms_n = 0.0;
  c.base.plant.psd_noise_rms_rad = 0.0;
  const primap::HierarchyScenarioResult r = primap::run_hierarchy_scenario(c);
  EXPECT_LT(r.three_level.tx_rms_um, 0.005);
  EXPECT_LT(r.three_level.ty_rms_um, 0.005);
  EXPECT_GT(r.two_level.tx_rms_um, 10.0);
  EXPECT_NEAR(r.three_level.alpha_rms_urad, r.two_level.alpha_rms_urad,
              0.01 * r.two_level.alpha_rms_urad);
}

TEST(HierarchyScenario, FiguresMatchTheRecordedTimeSeries) {
  ExperimentConfig cfg;
  cfg.duration_s = 2.0;
  const primap::PointingLoop loop = primap::design_pointing_loop(cfg.plant, cfg.design);
  std::vector<ExperimentSample> rec;
  const primap::HierarchyRunResult r = primap::run_hierarchy_case(
      cfg, loop, primap::experiment_weight(primap::ExperimentWeighting::Wb), 3,
      [&](const ExperimentSample& s) { rec.push_back(s); });
  ASSERT_EQ(static_cast<long>(rec.size()), r.samples);
  double ea2 = 0, in2 = 0;
  for (const ExperimentSample& s : rec) {
    ea2 += std::pow(s.command.alpha - s.measured.alpha, 2);
    in2 += std::pow(100.0 * s.dac[0] / 32767.0, 2);
  }
  EXPECT_NEAR(r.alpha_rms_urad, 1e6 * std::sqrt(ea2 / rec.size()), 1e-9);
  EXPECT_NEAR(r.strut_input_rms_pct[0], std::sqrt(in2 / rec.size()), 1e-9);
  EXPECT_EQ(r.name, "three_level");
  EXPECT_THROW(primap::run_hierarchy_case(cfg, loop, Eigen::Matrix<double, 6, 6>::Identity(), 4),
               primap::invalid_argument);
}

#ifdef PRIMAP_EXPERIMENT_EXE
struct ToolRun {
  int status;
  std::string out;
};

ToolRun run_tool(const std::string& args) {
  const std::string cmd = std::string("'") + PRIMAP_EXPERIMENT_EXE + "' " + args + " 2>&1";
  std::FILE* p = popen(cmd.c_str(), "r");
  if (p == nullptr) return {-1, ""};
  std::string out;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  const int st = pclose(p);
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, out};
}

/// The tool's --json output, parsed (throws, failing the test, if it is not one JSON document).
nlohmann::json parse_json(const ToolRun& r) {
  return nlohmann::json::parse(r.out);
}

TEST(ExperimentTool, JsonMatchesTheLibraryRun) {
  const ToolRun r = run_tool("--json --duration 4 --seed 5");
  ASSERT_EQ(r.status, 0) << r.out;
  ExperimentConfig cfg;
  cfg.duration_s = 4.0;
  cfg.plant.seed = 5;
  const auto lib = primap::run_paper_experiment(cfg);
  const nlohmann::json j = parse_json(r);
  const char* names[3] = {"Wa", "Wb", "Wc"};
  for (std::size_t w = 0; w < 3; ++w) {
    const nlohmann::json& jw = j["weightings"][names[w]];
    // The same run: the same numbers (the JSON carries full-precision doubles; the tolerance
    // only allows for another compilation of the same code).
    EXPECT_NEAR(jw["alpha_rms_urad"].get<double>(), lib[w].alpha_rms_urad, 1e-9) << names[w];
    EXPECT_NEAR(jw["beta_rms_urad"].get<double>(), lib[w].beta_rms_urad, 1e-9) << names[w];
    EXPECT_NEAR(jw["alpha_true_rms_urad"].get<double>(), lib[w].alpha_true_rms_urad, 1e-9)
        << names[w];
    EXPECT_NEAR(jw["beta_true_rms_urad"].get<double>(), lib[w].beta_true_rms_urad, 1e-9)
        << names[w];
    EXPECT_EQ(jw["paper_alpha_rms_urad"].get<double>(), primap::PaperTable1::alpha_rms_urad[w]);
    EXPECT_EQ(jw["samples"], lib[w].samples);
    const std::array<double, 6> rms = jw["strut_input_rms_pct"];
    const std::array<double, 6> peak = jw["strut_input_peak_pct"];
    for (std::size_t i = 0; i < 6; ++i) {
      EXPECT_NEAR(rms[i], lib[w].strut_input_rms_pct[i], 1e-9) << names[w] << " strut " << i + 1;
      EXPECT_NEAR(peak[i], lib[w].strut_input_peak_pct[i], 1e-9) << names[w] << " strut " << i + 1;
    }
  }
  EXPECT_EQ(j["parameters"]["seed"], 5);
  EXPECT_EQ(j["parameters"]["duration_s"], 4.0);
  EXPECT_EQ(j["parameters"]["compensator"], "default");
  EXPECT_NEAR(j["loop"]["crossover_hz"].get<double>(), 30.0, 0.01);
  EXPECT_EQ(r.out.substr(r.out.size() - 2), "}\n");
}

TEST(ExperimentTool, LowRateCompensatorRunsTheLowRateDesign) {
  // The offline reference of the daemon's low-rate runs (tests/vcan): same numbers as the
  // library run with design.hpp's low-rate design at the same rate.
  const ToolRun r = run_tool("--json --duration 4 --seed 5 --rate 200 --compensator low-rate");
  ASSERT_EQ(r.status, 0) << r.out;
  ExperimentConfig cfg;
  cfg.duration_s = 4.0;
  cfg.plant.seed = 5;
  cfg.plant.loop_rate_hz = 200.0;
  cfg.design = primap::low_rate_pointing_loop_design(cfg.plant);
  const auto lib = primap::run_paper_experiment(cfg);
  const nlohmann::json j = parse_json(r);
  const char* names[3] = {"Wa", "Wb", "Wc"};
  for (std::size_t w = 0; w < 3; ++w) {
    EXPECT_NEAR(j["weightings"][names[w]]["alpha_rms_urad"].get<double>(), lib[w].alpha_rms_urad,
                1e-9);
    EXPECT_NEAR(j["weightings"][names[w]]["beta_rms_urad"].get<double>(), lib[w].beta_rms_urad,
                1e-9);
  }
  EXPECT_EQ(j["parameters"]["compensator"], "low-rate");
  EXPECT_NEAR(j["loop"]["crossover_hz"].get<double>(), 2.5, 0.01);
  EXPECT_NEAR(j["parameters"]["design"]["notch_hz"].get<double>(), primap::tilt_mode_hz(cfg.plant),
              1e-3);
  // The default design at the same rate is another loop.
  const ToolRun d = run_tool("--json --duration 4 --seed 5 --rate 200");
  ASSERT_EQ(d.status, 0) << d.out;
  const nlohmann::json jd = parse_json(d);
  EXPECT_EQ(jd["parameters"]["compensator"], "default");
  EXPECT_GT(std::fabs(jd["loop"]["crossover_hz"].get<double>() - 2.5), 1.0);
  const ToolRun bad = run_tool("--compensator Low-Rate");
  EXPECT_EQ(bad.status, 2);
  EXPECT_THAT(
      bad.out,
      HasSubstr("--compensator: 'Low-Rate': unknown compensator; allowed: default, low-rate"));
}

TEST(ExperimentTool, TablePrintsThePapersValues) {
  const ToolRun r = run_tool("--duration 2");
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_THAT(r.out, HasSubstr("(2.45)"));
  EXPECT_THAT(r.out, HasSubstr("(3.27)"));
  EXPECT_THAT(r.out, HasSubstr("| Wc |"));
}

TEST(ExperimentTool, CsvHasOneRowPerSample) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("primap_experiment_csv_" + std::to_string(::getpid()));
  const ToolRun r = run_tool("--duration 0.5 --csv '" + dir.string() + "'");
  ASSERT_EQ(r.status, 0) << r.out;
  for (const char* w : {"Wa", "Wb", "Wc"}) {
    std::ifstream f(dir / (std::string("figure4_") + w + ".csv"));
    ASSERT_TRUE(f.good()) << w;
    std::string line;
    std::getline(f, line);
    EXPECT_EQ(line,
              "t_s,alpha_d_urad,beta_d_urad,alpha_urad,beta_urad,input1_pct,input2_pct,"
              "input3_pct,input4_pct,input5_pct,input6_pct");
    int rows = 0;
    while (std::getline(f, line)) {
      ++rows;
      EXPECT_EQ(std::count(line.begin(), line.end(), ','), 10);
    }
    EXPECT_EQ(rows, 1000) << w;
  }
  std::filesystem::remove_all(dir);
}

TEST(ExperimentTool, SaturationScenarioJsonIsTheLibraryRunAndMeetsTheGoals) {
  const ToolRun r = run_tool("--scenario saturation --json");  // the real, full-length scenario
  ASSERT_EQ(r.status, 0) << r.out;
  const nlohmann::json j = parse_json(r);
  EXPECT_EQ(j["scenario"], "saturation");
  const nlohmann::json& sat = j["saturation"];
  EXPECT_EQ(sat["weighting"], "Wb");
  EXPECT_EQ(sat["spiral"]["amplitude_urad"].get<double>(), 3500.0);
  EXPECT_EQ(sat["unsaturated_spiral"]["amplitude_urad"].get<double>(), 500.0);
  const auto& lib = saturation_run();
  const std::pair<const char*, const LimitsRunResult*> runs[] = {
      {"unsaturated", &lib.unsaturated}, {"clipped", &lib.clipped}, {"bounded", &lib.bounded}};
  for (const auto& [name, x] : runs) {
    const nlohmann::json& jr = sat[name];
    EXPECT_NEAR(jr["alpha_rms_urad"].get<double>(), x->alpha_rms_urad, 1e-9) << name;
    EXPECT_NEAR(jr["beta_rms_urad"].get<double>(), x->beta_rms_urad, 1e-9) << name;
    EXPECT_NEAR(jr["dac_clipped_pct"].get<double>(), x->dac_clipped_pct, 1e-9) << name;
    EXPECT_EQ(jr["major_scale_min"].get<double>(), x->major_scale_min) << name;
    EXPECT_NEAR(jr["sdof_error_rms"]["gamma_urad"].get<double>(), 1e6 * x->sdof_error_rms[0], 1e-9)
        << name;
    EXPECT_NEAR(jr["sdof_error_rms"]["tz_um"].get<double>(), 1e6 * x->sdof_error_rms[3], 1e-9)
        << name;
    EXPECT_EQ(jr["strut_input_rms_pct"].size(), 6u) << name;
  }
  EXPECT_GE(sat["clipped"]["dac_clipped_pct"].get<double>(), 5.0);
  EXPECT_EQ(sat["bounded"]["dac_clipped_pct"].get<double>(), 0.0);
  EXPECT_TRUE(sat["goals"]["met"].get<bool>()) << sat["goals"].dump();
  // The table form.
  const ToolRun t = run_tool("--scenario saturation --duration 20");
  ASSERT_EQ(t.status, 0) << t.out;
  EXPECT_THAT(t.out, HasSubstr("| bounded |"));
  EXPECT_THAT(t.out, HasSubstr("a = 3500 urad"));
}

TEST(ExperimentTool, StrutFailureScenarioJson) {
  const ToolRun r = run_tool("--scenario strut-failure --json");
  ASSERT_EQ(r.status, 0) << r.out;
  const nlohmann::json j = parse_json(r);
  const nlohmann::json& f = j["strut_failure"];
  EXPECT_EQ(f["failed_strut"], 3);
  EXPECT_EQ(f["at_s"].get<double>(), 8.0);
  const auto& lib = failure_run();
  const std::pair<const char*, const LimitsRunResult*> runs[] = {
      {"healthy", &lib.healthy},
      {"unadapted", &lib.unadapted},
      {"reconfigured", &lib.reconfigured}};
  for (const auto& [name, x] : runs) {
    const nlohmann::json& jr = f[name];
    EXPECT_NEAR(jr["alpha_rms_urad"].get<double>(), x->alpha_rms_urad, 1e-9) << name;
    EXPECT_NEAR(jr["beta_rms_urad"].get<double>(), x->beta_rms_urad, 1e-9) << name;
    const std::array<double, 6> in = jr["strut_input_rms_pct_after_failure"];
    for (std::size_t i = 0; i < 6; ++i)
      EXPECT_NEAR(in[i], x->strut_input_rms_pct[i], 1e-9) << name << i;
    EXPECT_EQ(jr["samples_after_failure"], 16000) << name;
  }
  EXPECT_EQ(f["reconfigured"]["strut_input_rms_pct_after_failure"][2].get<double>(), 0.0);
  EXPECT_EQ(f["reconfigured"]["lock_after_cycles"], 0);
  EXPECT_EQ(f["reconfigured"]["lock_status"], "ok");
  EXPECT_TRUE(f["unadapted"]["lock_s"].is_null());
  EXPECT_TRUE(f["goals"]["met"].get<bool>());
  // Another strut, time and a detection delay.
  const ToolRun d =
      run_tool("--scenario strut-failure --json --fail-strut 5@3 --detect-cycles 4 --duration 6");
  ASSERT_EQ(d.status, 0) << d.out;
  const nlohmann::json jd = parse_json(d);
  EXPECT_EQ(jd["strut_failure"]["failed_strut"], 5);
  EXPECT_EQ(jd["strut_failure"]["reconfigured"]["lock_after_cycles"], 4);
  EXPECT_NEAR(jd["strut_failure"]["reconfigured"]["lock_s"].get<double>(), 3.002, 1e-12);
  EXPECT_EQ(jd["strut_failure"]["healthy"]["samples_after_failure"], 6000);
}

TEST(ExperimentTool, ScenarioCsvFiles) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("primap_limits_csv_" + std::to_string(::getpid()));
  const ToolRun r = run_tool("--scenario strut-failure --duration 1 --fail-strut 2@0.5 --csv '" +
                             dir.string() + "'");
  ASSERT_EQ(r.status, 0) << r.out;
  const ToolRun s = run_tool("--scenario saturation --duration 0.5 --csv '" + dir.string() + "'");
  ASSERT_EQ(s.status, 0) << s.out;
  for (const char* f : {"limits_failure_healthy", "limits_failure_unadapted",
                        "limits_failure_reconfigured", "limits_saturation_unsaturated",
                        "limits_saturation_clipped", "limits_saturation_bounded"}) {
    std::ifstream in(dir / (std::string(f) + ".csv"));
    ASSERT_TRUE(in.good()) << f;
    std::string line;
    std::getline(in, line);
    EXPECT_EQ(line,
              "t_s,alpha_d_urad,beta_d_urad,alpha_urad,beta_urad,input1_pct,input2_pct,input3_pct,"
              "input4_pct,"
              "input5_pct,input6_pct,major_scale,dac_clipped");
    int rows = 0;
    while (std::getline(in, line)) {
      ++rows;
      EXPECT_EQ(std::count(line.begin(), line.end(), ','), 12);
    }
    // The unsaturated run is the paper's 16 s spiral whatever --duration says.
    EXPECT_EQ(rows, std::string(f) == "limits_saturation_unsaturated"        ? 32000
                    : std::string(f).find("saturation") != std::string::npos ? 1000
                                                                             : 2000)
        << f;
  }
  std::filesystem::remove_all(dir);
}

TEST(ExperimentTool, ThermalScenarioJsonIsTheLibraryRunAndMeetsTheGoals) {
  const ToolRun r = run_tool("--scenario thermal --json");  // the real, full-length scenario
  ASSERT_EQ(r.status, 0) << r.out;
  const nlohmann::json j = parse_json(r);
  EXPECT_EQ(j["scenario"], "thermal");
  const nlohmann::json& th = j["thermal"];
  EXPECT_EQ(th["hot_strut"], 1);
  EXPECT_EQ(th["warning_c"].get<double>(), 80.0);
  EXPECT_EQ(th["hot_coil"]["ambient_c"].get<double>(), 55.0);
  EXPECT_EQ(th["coil"]["ambient_c"].get<double>(), 25.0);
  EXPECT_EQ(th["supervisor_rate_hz"].get<double>(), 10.0);
  EXPECT_EQ(th["transition_cycles"], 200);
  EXPECT_EQ(th["duration_s"].get<double>(), 600.0);
  const ThermalRecorded& t = thermal_run();
  const std::pair<const char*, const ThermalRunResult*> runs[] = {{"fixed", &t.r.fixed},
                                                                  {"adaptive", &t.r.adaptive}};
  for (const auto& [name, x] : runs) {
    const nlohmann::json& jr = th[name];
    EXPECT_NEAR(jr["alpha_rms_urad"].get<double>(), x->alpha_rms_urad, 1e-9) << name;
    EXPECT_NEAR(jr["beta_rms_urad"].get<double>(), x->beta_rms_urad, 1e-9) << name;
    const std::array<double, 6> peak = jr["strut_temperature_peak_c"];
    const std::array<double, 6> in = jr["strut_input_rms_pct"];
    const std::array<double, 6> w = jr["final_weights"];
    for (std::size_t i = 0; i < 6; ++i) {
      EXPECT_NEAR(peak[i], x->strut_temperature_peak_c[i], 1e-9) << name << i;
      EXPECT_NEAR(in[i], x->strut_input_rms_pct[i], 1e-9) << name << i;
      EXPECT_NEAR(w[i], x->final_weights[i], 1e-12) << name << i;
    }
    EXPECT_EQ(jr["weight_swaps"], x->weight_swaps) << name;
    EXPECT_EQ(jr["samples"], 1200000) << name;
  }
  EXPECT_GT(th["fixed"]["strut_temperature_peak_c"][0].get<double>(), 80.0);
  EXPECT_TRUE(th["fixed"]["first_warning_s"][0].is_number());
  EXPECT_TRUE(th["adaptive"]["first_warning_s"][0].is_null());
  EXPECT_LE(th["hot_strut_input_rms_ratio"].get<double>(), 0.7);
  EXPECT_TRUE(th["goals"]["met"].get<bool>()) << th["goals"].dump();
  // Another hot strut: the spiral aims at it and the goals still hold.
  const ToolRun o = run_tool("--scenario thermal --json --hot-strut 4 --duration 400");
  ASSERT_EQ(o.status, 0) << o.out;
  const nlohmann::json jo = parse_json(o);
  EXPECT_EQ(jo["thermal"]["hot_strut"], 4);
  EXPECT_NEAR(jo["thermal"]["spiral"]["turns"].get<double>(), 1.0 + 1.0 / 3.0, 1e-9);
  EXPECT_TRUE(jo["thermal"]["goals"]["met"].get<bool>()) << jo["thermal"]["goals"].dump();
  // The table form.
  const ToolRun tab = run_tool("--scenario thermal --duration 5");
  ASSERT_EQ(tab.status, 0) << tab.out;
  EXPECT_THAT(tab.out, HasSubstr("| adaptive |"));
  EXPECT_THAT(tab.out, HasSubstr("strut 1's coil in 55 C air"));
}

TEST(ExperimentTool, ThermalCsvHasOneRowPerSupervisorTick) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("primap_thermal_csv_" + std::to_string(::getpid()));
  const ToolRun r = run_tool("--scenario thermal --duration 2 --csv '" + dir.string() + "'");
  ASSERT_EQ(r.status, 0) << r.out;
  for (const char* run : {"fixed", "adaptive"}) {
    std::ifstream in(dir / (std::string("thermal_") + run + ".csv"));
    ASSERT_TRUE(in.good()) << run;
    std::string line;
    std::getline(in, line);
    EXPECT_EQ(line.rfind("t_s,alpha_d_urad,beta_d_urad,alpha_urad,beta_urad,alpha_error_rms_urad,"
                         "beta_error_rms_urad,"
                         "winding1_c,",
                         0),
              0u)
        << line;
    EXPECT_THAT(line, HasSubstr(",weight1,"));
    EXPECT_THAT(line, HasSubstr(",input6_rms_pct,current_limit1_pct,"));
    int rows = 0;
    while (std::getline(in, line)) {
      ++rows;
      EXPECT_EQ(std::count(line.begin(), line.end(), ','), 30);
    }
    EXPECT_EQ(rows, 20) << run;  // ticks at 0.1 .. 1.9 s and the end
  }
  std::filesystem::remove_all(dir);
}

TEST(ExperimentTool, HierarchyScenarioJsonIsTheLibraryRunAndMeetsTheGoals) {
  const ToolRun r = run_tool("--scenario hierarchy --json");  // the real, full-length scenario
  ASSERT_EQ(r.status, 0) << r.out;
  const nlohmann::json j = parse_json(r);
  EXPECT_EQ(j["scenario"], "hierarchy");
  const nlohmann::json& h = j["hierarchy"];
  EXPECT_EQ(h["weighting"], "Wb");
  const auto& lib = hierarchy_run();
  const std::pair<const char*, const primap::HierarchyRunResult*> runs[] = {
      {"two_level", &lib.two_level}, {"three_level", &lib.three_level}};
  for (const auto& [name, x] : runs) {
    const nlohmann::json& jr = h[name];
    EXPECT_EQ(jr["levels"], x->levels) << name;
    EXPECT_NEAR(jr["alpha_rms_urad"].get<double>(), x->alpha_rms_urad, 1e-9) << name;
    EXPECT_NEAR(jr["beta_rms_urad"].get<double>(), x->beta_rms_urad, 1e-9) << name;
    EXPECT_NEAR(jr["tx_rms_um"].get<double>(), x->tx_rms_um, 1e-9) << name;
    EXPECT_NEAR(jr["ty_rms_um"].get<double>(), x->ty_rms_um, 1e-9) << name;
    const std::array<double, 6> in = jr["strut_input_rms_pct"];
    for (std::size_t i = 0; i < 6; ++i)
      EXPECT_NEAR(in[i], x->strut_input_rms_pct[i], 1e-9) << name << " strut " << i + 1;
  }
  EXPECT_LT(h["three_level"]["mapped_txty_max_um"].get<double>(), 1e-6);
  EXPECT_TRUE(h["goals"]["met"].get<bool>()) << h["goals"].dump();
  const ToolRun t = run_tool("--scenario hierarchy --duration 2 --weighting Wa");
  ASSERT_EQ(t.status, 0) << t.out;
  EXPECT_THAT(t.out, HasSubstr("| three_level |"));
  EXPECT_THAT(t.out, HasSubstr("--scenario hierarchy: Wa"));
}

TEST(ExperimentTool, ScenarioOptionsAreChecked) {
  const std::pair<const char*, const char*> bad[] = {
      {"--scenario bogus",
       "--scenario: 'bogus': unknown scenario; allowed: paper, saturation, strut-failure, thermal"},
      {"--scenario thermal --weighting Wb", "need --scenario saturation or strut-failure"},
      {"--scenario paper --hot-strut 2", "--hot-strut and --hot-ambient-c need --scenario thermal"},
      {"--scenario thermal --hot-strut 7", "--hot-strut: '7': out of range"},
      {"--scenario thermal --hot-ambient-c 200", "--hot-ambient-c: '200': out of range"},
      {"--weighting Wb", "need --scenario saturation or strut-failure"},
      {"--scenario saturation --fail-strut 3@2", "need --scenario strut-failure"},
      {"--scenario strut-failure --fail-strut 7@2",
       "--fail-strut: '7@2': allowed: I@T with I in 1 .. 6"},
      {"--scenario strut-failure --fail-strut 3", "--fail-strut: '3': no '@'"},
      {"--scenario strut-failure --fail-strut 3@20", "must come before the end of the run"},
      {"--scenario saturation --independent-seeds", "--independent-seeds needs --scenario paper"},
      {"--scenario saturation --weighting Wd", "unknown weighting; allowed: Wa, Wb, Wc"},
  };
  for (const auto& [args, msg] : bad) {
    const ToolRun r = run_tool(args);
    EXPECT_EQ(r.status, 2) << args << ": " << r.out;
    EXPECT_THAT(r.out, HasSubstr(msg)) << args;
  }
}

TEST(ExperimentTool, BadOptionsExitWithStatusTwo) {
  for (const char* args : {"--bogus", "--seed", "--seed x", "--rate -5", "--noise-urad nan",
                           "--delay 9", "--duration 0"}) {
    const ToolRun r = run_tool(args);
    EXPECT_EQ(r.status, 2) << args << ": " << r.out;
    EXPECT_THAT(r.out, HasSubstr("primap-experiment:")) << args;
  }
  EXPECT_THAT(run_tool("--bogus").out, HasSubstr("not expected: --bogus"));
  EXPECT_THAT(run_tool("--rate -5").out,
              HasSubstr("--rate: '-5': out of range; allowed: 100 .. 100000 [Hz]"));
  EXPECT_EQ(run_tool("--rate -5 --help").status, 0);  // --help wins
  const ToolRun help = run_tool("--help");
  EXPECT_EQ(help.status, 0);
  EXPECT_THAT(help.out, HasSubstr("--exact-kinematics"));
}
#endif

}  // namespace
