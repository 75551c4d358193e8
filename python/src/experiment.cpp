/// \file python/src/experiment.cpp
/// primap.run_experiment: the offline experiment of include/primap/sim/experiment.hpp with the
/// options of primap-experiment (tools/programs/primap_experiment.cpp maps its flags the same way;
/// keyword names are the flag names with '-' -> '_'), results as a dict of floats and numpy arrays
/// (docs/python.md, "run_experiment").

#include "primap/sim/experiment.hpp"

#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "bind_common.hpp"
#include "primap/control/design.hpp"

namespace primap::python {

namespace {

[[noreturn]] void option_error(const std::string& msg) {
  throw nb::value_error(("run_experiment: " + msg).c_str());
}

template <typename T>
void check_range(const char* name, const std::optional<T>& v, T lo, T hi, const char* unit) {
  if (!v) return;
  const double x = static_cast<double>(*v);
  if (!(x >= static_cast<double>(lo) && x <= static_cast<double>(hi))) {
    option_error(std::string(name) + " = " + std::to_string(x) + " is out of range: allowed " +
                 std::to_string(lo) + " .. " + std::to_string(hi) + " " + unit);
  }
}

void check_choice(const char* name, const std::string& v, std::initializer_list<const char*> c) {
  std::string allowed;
  for (const char* s : c) {
    if (v == s) return;
    allowed += allowed.empty() ? s : std::string(", ") + s;
  }
  option_error(std::string(name) + " = '" + v + "' is not one of: " + allowed);
}

ExperimentWeighting weighting_of(const std::string& name) {
  return name == "Wa" ? ExperimentWeighting::Wa
                      : (name == "Wb" ? ExperimentWeighting::Wb : ExperimentWeighting::Wc);
}

/// Numpy arrays from flat row-major data.
OutVector vec(const std::vector<double>& v) {
  return make_vector(v.data(), static_cast<int>(v.size()));
}
OutMatrix rows6(const std::vector<double>& v) {
  const size_t t = v.size() / 6;
  double* d = new double[v.size() > 0 ? v.size() : 1];
  std::copy(v.begin(), v.end(), d);
  nb::capsule owner(d, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  return OutMatrix(d, {t, size_t{6}}, owner);
}
template <std::size_t K>
OutVector arr(const std::array<double, K>& a) {
  return make_vector(a.data(), static_cast<int>(K));
}

/// The time series of a closed-loop run (ExperimentSample, one per cycle).
struct Series {
  std::vector<double> t, a, b, ac, bc, at, bt, input, scale, clipped;
  double full = 32767.0;
  void operator()(const ExperimentSample& s) {
    t.push_back(s.t_s);
    ac.push_back(1e6 * s.command.alpha);
    bc.push_back(1e6 * s.command.beta);
    a.push_back(1e6 * s.measured.alpha);
    b.push_back(1e6 * s.measured.beta);
    at.push_back(1e6 * s.truth.alpha);
    bt.push_back(1e6 * s.truth.beta);
    for (std::int16_t w : s.dac) input.push_back(100.0 * static_cast<double>(w) / full);
    scale.push_back(s.major_scale);
    clipped.push_back(s.dac_saturated != 0 ? 1.0 : 0.0);
  }
  void put(nb::dict& d, bool limits) const {
    d["time_s"] = vec(t);
    d["alpha_urad"] = vec(a);
    d["beta_urad"] = vec(b);
    d["alpha_cmd_urad"] = vec(ac);
    d["beta_cmd_urad"] = vec(bc);
    d["alpha_true_urad"] = vec(at);
    d["beta_true_urad"] = vec(bt);
    d["strut_input_pct"] = rows6(input);
    if (limits) {
      d["major_scale"] = vec(scale);
      d["dac_clipped"] = vec(clipped);
    }
  }
};

nb::dict limits_dict(const LimitsRunResult& r, const Series& s, double rate) {
  nb::dict d;
  d["alpha_rms_urad"] = r.alpha_rms_urad;
  d["beta_rms_urad"] = r.beta_rms_urad;
  d["alpha_true_rms_urad"] = r.alpha_true_rms_urad;
  d["beta_true_rms_urad"] = r.beta_true_rms_urad;
  d["strut_input_rms_pct"] = arr(r.strut_input_rms_pct);
  d["strut_input_peak_pct"] = arr(r.strut_input_peak_pct);
  d["dac_clipped_pct"] = r.dac_clipped_pct;
  d["dac_clipped_samples"] = r.dac_clipped_samples;
  d["major_scale_min"] = r.major_scale_min;
  d["major_scaled_samples"] = r.major_scaled_samples;
  const std::array<double, 4> sd{1e6 * r.sdof_error_rms[0], 1e6 * r.sdof_error_rms[1],
                                 1e6 * r.sdof_error_rms[2], 1e6 * r.sdof_error_rms[3]};
  d["sdof_error_rms_urad_um"] = arr(sd);
  d["stroke_limited_samples"] = r.stroke_limited_samples;
  d["compensator_saturated_samples"] = r.compensator_saturated_samples;
  d["psd_clipped_samples"] = r.psd_clipped_samples;
  d["peak_stroke_fraction"] = r.peak_stroke_fraction;
  d["samples"] = r.samples;
  if (r.failure_sample >= 0) d["failure_s"] = static_cast<double>(r.failure_sample) / rate;
  if (r.lock_sample >= 0) {
    d["lock_s"] = static_cast<double>(r.lock_sample) / rate;
    d["lock_status"] = std::string(to_string(r.lock_status));
  }
  s.put(d, true);
  return d;
}

/// Per-tick records of a thermal run.
struct ThermalSeries {
  std::vector<double> t, ac, bc, a, b, ae, be, winding, weights, input, limit;
  void operator()(const ThermalSample& s) {
    t.push_back(s.t_s);
    ac.push_back(1e6 * s.command.alpha);
    bc.push_back(1e6 * s.command.beta);
    a.push_back(1e6 * s.measured.alpha);
    b.push_back(1e6 * s.measured.beta);
    ae.push_back(1e6 * s.alpha_error_rms_rad);
    be.push_back(1e6 * s.beta_error_rms_rad);
    for (std::size_t i = 0; i < 6; ++i) {
      winding.push_back(s.winding_c[i]);
      weights.push_back(s.weights[i]);
      input.push_back(s.input_rms_pct[i]);
      limit.push_back(100.0 * s.current_limit_fraction[i]);
    }
  }
};

nb::dict thermal_dict(const ThermalRunResult& r, const ThermalSeries& s) {
  nb::dict d;
  d["alpha_rms_urad"] = r.alpha_rms_urad;
  d["beta_rms_urad"] = r.beta_rms_urad;
  d["alpha_true_rms_urad"] = r.alpha_true_rms_urad;
  d["beta_true_rms_urad"] = r.beta_true_rms_urad;
  d["strut_input_rms_pct"] = arr(r.strut_input_rms_pct);
  d["strut_input_peak_pct"] = arr(r.strut_input_peak_pct);
  d["strut_temperature_peak_c"] = arr(r.strut_temperature_peak_c);
  d["strut_temperature_final_c"] = arr(r.strut_temperature_final_c);
  d["time_above_warning_s"] = arr(r.time_above_warning_s);
  d["first_warning_s"] = arr(r.first_warning_s);
  d["final_weights"] = arr(r.final_weights);
  d["peak_weights"] = arr(r.peak_weights);
  d["weight_swaps"] = r.weight_swaps;
  d["weight_swap_refusals"] = r.weight_swap_refusals;
  d["supervisor_ticks"] = r.supervisor_ticks;
  d["samples"] = r.samples;
  d["derated_samples"] = r.derated_samples;
  d["dac_clipped_samples"] = r.dac_clipped_samples;
  d["compensator_saturated_samples"] = r.compensator_saturated_samples;
  d["psd_clipped_samples"] = r.psd_clipped_samples;
  // Per supervisor tick (ThermalSample): the state at the tick, RMS figures over the tick.
  d["time_s"] = vec(s.t);
  d["alpha_cmd_urad"] = vec(s.ac);
  d["beta_cmd_urad"] = vec(s.bc);
  d["alpha_urad"] = vec(s.a);
  d["beta_urad"] = vec(s.b);
  d["alpha_error_rms_urad"] = vec(s.ae);
  d["beta_error_rms_urad"] = vec(s.be);
  d["winding_c"] = rows6(s.winding);
  d["weights"] = rows6(s.weights);
  d["strut_input_rms_pct_series"] = rows6(s.input);
  d["current_limit_pct"] = rows6(s.limit);
  return d;
}

/// `weighting`: None, a name (Wa, Wb, Wc) or, for the paper scenario, W1 itself: 6 diagonal
/// entries or a (6, 6) array (W2 = 0 as in the paper). Returns the name ("custom" for an array).
std::optional<std::string> read_weighting(nb::handle h, const std::string& scenario,
                                          Eigen::Matrix<double, 6, 6>& w1) {
  if (h.is_none()) return std::nullopt;
  if (nb::isinstance<nb::str>(h)) {
    const std::string name = nb::cast<std::string>(h);
    check_choice("weighting", name, {"Wa", "Wb", "Wc"});
    w1 = experiment_weight(weighting_of(name));
    return name;
  }
  if (scenario != "paper")
    option_error("weighting: a W1 array needs scenario 'paper'; the others take Wa, Wb or Wc");
  const InArray a = as_array(h, "run_experiment", "weighting", 6, -1);
  w1.setZero();
  if (a.ndim() == 1) {
    Eigen::Matrix<double, 6, 1> d;
    read_vector(h, "run_experiment", "weighting", 6, d.data());
    w1 = d.asDiagonal();
  } else {
    read_matrix(h, "run_experiment", "weighting", 6, 6, w1.data(), 6);
  }
  return std::string("custom");
}

nb::dict run_experiment(const std::string& scenario, nb::handle weighting_arg,
                        std::optional<double> duration, std::optional<long long> seed,
                        bool independent_seeds, std::optional<double> noise_urad,
                        std::optional<double> disturbance_n, std::optional<double> rate,
                        const std::string& compensator, std::optional<int> delay,
                        bool exact_kinematics, std::optional<double> amplitude_urad,
                        std::optional<double> turns, std::optional<double> spiral_duration,
                        std::optional<std::string> fail_strut, std::optional<int> detect_cycles,
                        std::optional<int> hot_strut, std::optional<double> hot_ambient_c) {
  // The ranges of primap-experiment's options (tools/programs/primap_experiment.cpp).
  check_choice("scenario", scenario, {"paper", "saturation", "strut-failure", "thermal"});
  Eigen::Matrix<double, 6, 6> w1_custom = Eigen::Matrix<double, 6, 6>::Identity();
  const std::optional<std::string> weighting = read_weighting(weighting_arg, scenario, w1_custom);
  check_choice("compensator", compensator, {"default", "low-rate"});
  check_range("duration", duration, 1e-3, 3600.0, "[s]");
  check_range("seed", seed, 0LL, 9007199254740991LL, "");
  check_range("noise_urad", noise_urad, 0.0, 1000.0, "[urad]");
  check_range("disturbance_n", disturbance_n, 0.0, 100.0, "[N]");
  check_range("rate", rate, 100.0, 100000.0, "[Hz]");
  check_range("delay", delay, 0, HexapodPlant::kMaxDelaySamples, "[samples]");
  check_range("amplitude_urad", amplitude_urad, 0.0, 5000.0, "[urad]");
  check_range("turns", turns, 0.0, 1000.0, "");
  check_range("spiral_duration", spiral_duration, 1e-3, 3600.0, "[s]");
  check_range("detect_cycles", detect_cycles, 0, 100000, "[cycles]");
  check_range("hot_strut", hot_strut, 1, 6, "");
  check_range("hot_ambient_c", hot_ambient_c, -50.0, 100.0, "[C]");
  if (scenario == "thermal" && weighting)
    option_error("weighting needs scenario 'paper', 'saturation' or 'strut-failure'");
  if (scenario != "paper" && independent_seeds)
    option_error("independent_seeds needs scenario 'paper'");
  if (scenario != "strut-failure" && (fail_strut || detect_cycles))
    option_error("fail_strut and detect_cycles need scenario 'strut-failure'");
  if (scenario != "thermal" && (hot_strut || hot_ambient_c))
    option_error("hot_strut and hot_ambient_c need scenario 'thermal'");
  int fail_index = 3;
  double fail_at_s = 8.0;
  if (fail_strut) {
    const std::string& v = *fail_strut;
    const std::size_t at = v.find('@');
    bool ok = at != std::string::npos;
    if (ok) {
      try {
        std::size_t used = 0;
        fail_index = std::stoi(v.substr(0, at), &used);
        ok = used == at;
        std::size_t used2 = 0;
        fail_at_s = std::stod(v.substr(at + 1), &used2);
        ok = ok && used2 == v.size() - at - 1;
      } catch (const std::exception&) {
        ok = false;
      }
    }
    if (!ok || fail_index < 1 || fail_index > 6 || !(fail_at_s >= 0.0 && fail_at_s <= 3600.0))
      option_error("fail_strut = '" + v + "': allowed 'I@T' with I in 1 .. 6 and T >= 0 [s]");
  }

  ExperimentConfig c;
  if (duration) c.duration_s = *duration;
  if (seed) c.plant.seed = static_cast<std::uint64_t>(*seed);
  if (noise_urad) c.plant.psd_noise_rms_rad = 1e-6 * *noise_urad;
  if (disturbance_n) c.plant.disturbance_force_rms_n = *disturbance_n;
  if (rate) c.plant.loop_rate_hz = *rate;
  if (delay) c.plant.computation_delay_samples = *delay;
  c.plant.exact_kinematics = exact_kinematics;
  if (amplitude_urad) c.spiral.amplitude_rad = 1e-6 * *amplitude_urad;
  if (turns) c.spiral.turns = *turns;
  if (spiral_duration) {
    c.spiral.duration_s = *spiral_duration;
    if (!duration) c.duration_s = c.spiral.duration_s;
  }
  const std::string w = weighting.value_or(scenario == "saturation" ? "Wb" : "Wa");
  SpiralParameters large_spiral = SaturationScenarioConfig{}.spiral;
  double large_duration_s = SaturationScenarioConfig{}.duration_s;
  SpiralParameters thermal_spiral = ThermalScenarioConfig{}.spiral;
  double thermal_duration_s = ThermalScenarioConfig{}.duration_s;
  if (scenario == "saturation" || scenario == "thermal") {
    // The spiral options give the scenario's own spiral; the base run keeps the paper's.
    SpiralParameters& sp = scenario == "saturation" ? large_spiral : thermal_spiral;
    if (amplitude_urad) sp.amplitude_rad = 1e-6 * *amplitude_urad;
    if (turns) sp.turns = c.spiral.turns;
    if (spiral_duration) sp.duration_s = c.spiral.duration_s;
    if (scenario == "saturation") {
      large_duration_s = duration ? c.duration_s : large_spiral.duration_s;
    } else if (duration) {
      thermal_duration_s = c.duration_s;
    }
    c.spiral = SpiralParameters{};
    c.duration_s = ExperimentConfig{}.duration_s;
  }
  if (scenario == "strut-failure" && !(fail_at_s < c.duration_s))
    option_error("fail_strut: the failure must come before the end of the run (duration " +
                 std::to_string(c.duration_s) + " s)");
  if (compensator == "low-rate") {
    try {
      c.design = low_rate_pointing_loop_design(c.plant);
    } catch (const invalid_argument& e) {
      option_error(std::string("compensator 'low-rate': ") + e.what());
    }
  } else {
    c.design = pointing_loop_design_for(c.plant.loop_rate_hz);
  }

  nb::dict out;
  out["scenario"] = scenario;
  out["weighting"] = scenario == "thermal" ? std::string("Wa") : w;
  const double full = 32767.0;
  if (scenario == "paper") {
    const PointingLoop loop = design_pointing_loop(c.plant, c.design);
    const auto ws = paper_weightings();
    const bool custom = w == "custom";
    const std::size_t k = w == "Wa" || custom ? 0 : (w == "Wb" ? 1 : 2);
    const ExperimentWeightingSpec spec =
        custom ? ExperimentWeightingSpec{"custom", w1_custom} : ws[k];
    ExperimentConfig run = c;
    if (independent_seeds) run.plant.seed = c.plant.seed + k;
    Series s;
    s.full = static_cast<double>(loop.controller.actuator.dac_full_scale_counts);
    WeightingResult r;
    {
      nb::gil_scoped_release release;
      r = run_weighting(run, loop, spec, std::ref(s));
    }
    out["alpha_rms_urad"] = r.alpha_rms_urad;
    out["beta_rms_urad"] = r.beta_rms_urad;
    if (!custom) {
      out["paper_alpha_rms_urad"] = PaperTable1::alpha_rms_urad[k];
      out["paper_beta_rms_urad"] = PaperTable1::beta_rms_urad[k];
    }
    out["w1"] = make_matrix(spec.w1.data(), 6, 6, 6);
    out["alpha_true_rms_urad"] = r.alpha_true_rms_urad;
    out["beta_true_rms_urad"] = r.beta_true_rms_urad;
    out["strut_input_rms_pct"] = arr(r.strut_input_rms_pct);
    out["strut_input_peak_pct"] = arr(r.strut_input_peak_pct);
    out["strut_peak_displacement_m"] = arr(r.strut_peak_displacement_m);
    out["peak_stroke_fraction"] = r.peak_stroke_fraction;
    out["samples"] = r.samples;
    out["dac_saturated_samples"] = r.dac_saturated_samples;
    out["stroke_limited_samples"] = r.stroke_limited_samples;
    out["compensator_saturated_samples"] = r.compensator_saturated_samples;
    out["psd_clipped_samples"] = r.psd_clipped_samples;
    out["kinematics_failures"] = r.kinematics_failures;
    out["seed"] = run.plant.seed;
    s.put(out, false);
    return out;
  }
  nb::dict runs;
  if (scenario == "saturation" || scenario == "strut-failure") {
    std::map<std::string, Series> rec;
    const double rr = c.plant.loop_rate_hz;
    const auto sink = [&](const char* run, const ExperimentSample& x) { rec[run](x); };
    if (scenario == "saturation") {
      SaturationScenarioConfig sc;
      sc.base = c;
      sc.weighting = weighting_of(w);
      sc.spiral = large_spiral;
      sc.duration_s = large_duration_s;
      SaturationScenarioResult r;
      {
        nb::gil_scoped_release release;
        r = run_saturation_scenario(sc, sink);
      }
      runs["unsaturated"] = limits_dict(r.unsaturated, rec["unsaturated"], rr);
      runs["clipped"] = limits_dict(r.clipped, rec["clipped"], rr);
      runs["bounded"] = limits_dict(r.bounded, rec["bounded"], rr);
    } else {
      StrutFailureScenarioConfig fc;
      fc.base = c;
      fc.weighting = weighting_of(w);
      fc.failed_strut = fail_index - 1;
      fc.failure_time_s = fail_at_s;
      fc.detection_delay_cycles = detect_cycles.value_or(0);
      StrutFailureScenarioResult r;
      {
        nb::gil_scoped_release release;
        r = run_strut_failure_scenario(fc, sink);
      }
      out["failed_strut"] = fail_index;
      out["window_start_s"] = fail_at_s;
      runs["healthy"] = limits_dict(r.healthy, rec["healthy"], rr);
      runs["unadapted"] = limits_dict(r.unadapted, rec["unadapted"], rr);
      runs["reconfigured"] = limits_dict(r.reconfigured, rec["reconfigured"], rr);
    }
  } else {
    const PointingLoop loop = design_pointing_loop(c.plant, c.design);
    ThermalScenarioConfig tc;
    tc.base = c;
    tc.duration_s = thermal_duration_s;
    tc.hot_strut = hot_strut.value_or(1) - 1;
    if (hot_ambient_c) tc.hot_coil.ambient_c = *hot_ambient_c;
    tc.spiral = thermal_spiral;
    if (!turns) {
      tc.spiral = thermal_spiral_toward(tc.hot_strut, loop.controller.jacobian,
                                        thermal_spiral.amplitude_rad, thermal_spiral.duration_s);
    }
    std::map<std::string, ThermalSeries> rec;
    ThermalScenarioResult r;
    {
      nb::gil_scoped_release release;
      r = run_thermal_scenario(tc, [&](const char* run, const ThermalSample& x) { rec[run](x); });
    }
    out["hot_strut"] = tc.hot_strut + 1;
    out["warning_c"] = tc.protection.warning_c;
    runs["fixed"] = thermal_dict(r.fixed, rec["fixed"]);
    runs["adaptive"] = thermal_dict(r.adaptive, rec["adaptive"]);
  }
  out["runs"] = runs;
  return out;
}

}  // namespace

void bind_experiment(nb::module_& m) {
  using namespace nb::literals;
  m.def("run_experiment", &run_experiment, nb::kw_only(), "scenario"_a = "paper",
        "weighting"_a = nb::none(), "duration"_a = nb::none(), "seed"_a = nb::none(),
        "independent_seeds"_a = false, "noise_urad"_a = nb::none(), "disturbance_n"_a = nb::none(),
        "rate"_a = nb::none(), "compensator"_a = "default", "delay"_a = nb::none(),
        "exact_kinematics"_a = false, "amplitude_urad"_a = nb::none(), "turns"_a = nb::none(),
        "spiral_duration"_a = nb::none(), "fail_strut"_a = nb::none(),
        "detect_cycles"_a = nb::none(), "hot_strut"_a = nb::none(), "hot_ambient_c"_a = nb::none(),
        nb::sig("def run_experiment(*, scenario: str = 'paper', weighting: str | "
                "numpy.typing.ArrayLike | None = None, duration: float | None = None, seed: int | "
                "None = None, independent_seeds: bool = False, noise_urad: float | None = None, "
                "disturbance_n: float | None = None, rate: float | None = None, compensator: str "
                "= 'default', delay: int | None = None, exact_kinematics: bool = False, "
                "amplitude_urad: float | None = None, turns: float | None = None, "
                "spiral_duration: float | None = None, fail_strut: str | None = None, "
                "detect_cycles: int | None = None, hot_strut: int | None = None, hot_ambient_c: "
                "float | None = None) -> dict"),
        "Runs the offline experiment (docs/experiment.md) on the simulated UW FJH, with the\n"
        "options of primap-experiment (flag names with '-' -> '_'; None = the program's\n"
        "default). scenario='paper' (default) runs one weighting (weighting='Wa', 'Wb' or\n"
        "'Wc', default 'Wa'; or W1 itself as 6 diagonal entries or a (6, 6) array) and returns a "
        "dict with alpha_rms_urad, beta_rms_urad,\n"
        "strut_input_rms_pct (6,), strut_input_peak_pct (6,), the paper's Table 1 figures\n"
        "and per-cycle numpy arrays time_s, alpha_urad, beta_urad (PSD reading),\n"
        "alpha_cmd_urad, beta_cmd_urad, alpha_true_urad, beta_true_urad, strut_input_pct\n"
        "(T, 6). With the defaults the figures equal primap-experiment --json's.\n"
        "scenario='saturation' | 'strut-failure' | 'thermal' return {'scenario', 'weighting',\n"
        "'runs': {run name: dict of figures and time series}} (unsaturated/clipped/bounded,\n"
        "healthy/unadapted/reconfigured, fixed/adaptive; thermal series are per supervisor\n"
        "tick). fail_strut is 'I@T' (strut I fails at T s). Bad options raise ValueError\n"
        "naming the option and what is allowed.");
}

}  // namespace primap::python
