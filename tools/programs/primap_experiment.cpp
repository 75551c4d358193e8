/// \file primap_experiment.cpp
/// primap-experiment: the paper's experiment (Section 4, Table 1, Figure 4) on the simulated
/// UW FJH. Runs the 16 s spiral in closed loop (Figure 3) for the weightings Wa, Wb, Wc
/// (Theorem 2.4, dld = 0) and prints, per weighting, the alpha and beta RMS tracking errors
/// beside the paper's Table 1 and the RMS and peak normalised input of each strut.
/// --scenario saturation and --scenario strut-failure run the loop at its limits instead
/// (docs/experiment.md, "Limits"): a spiral the plain mapping clips at the DAC, against
/// the bounded mapping; an amplifier failing mid-run, with the mapping unchanged and with the
/// strut locked. --scenario thermal (docs/experiment.md, "Thermal"): one strut's coil
/// in warmer air while the loop holds an off-axis pointing for minutes, with the paper's Wa
/// throughout (fixed) and with a supervisor re-weighting W1 from the coil temperatures (adaptive).
/// --scenario hierarchy (docs/experiment.md, "Hierarchy"): the paper's spiral with Wb, the
/// two-level mapping (alpha, beta > W1) against three levels (alpha, beta > tx, ty = 0 > W1).
/// --scenario model-error (docs/model-error.md): the paper's spiral under Wa, Wb, Wc on seeded
/// rigs that are not their model, from no error to several times the default tolerance, with the
/// nominal J and with the pointing rows Jm calibrated on each rig.
/// See --help. Model: include/primap/sim/plant.hpp; loop: include/primap/control/design.hpp;
/// runner: include/primap/sim/experiment.hpp.

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "primap/control/design.hpp"
#include "primap/control/loop_analysis.hpp"
#include "primap/sim/experiment.hpp"
#include "primap/sim/model_error_experiment.hpp"
#include "primap_support/cli.hpp"
#include "primap_support/json.hpp"
#include "primap_support/spec.hpp"

namespace {

namespace cli = primap::support::cli;
using primap::support::Json;

struct Options {
  std::string scenario = "paper";
  bool json = false;
  std::string weighting;   // saturation / strut-failure / hierarchy: Wa|Wb|Wc ("": the default)
  int fail_strut = 3;      // strut-failure: 1-based strut ...
  double fail_at_s = 8.0;  // ... failing at this time [s]
  int detect_cycles = 0;   // strut-failure: cycles from the failure to the lock
  /// The saturation scenario's large spiral and duration (defaults of SaturationScenarioConfig,
  /// replaced by --amplitude-urad, --turns, --spiral-duration, --duration).
  primap::SpiralParameters large_spiral = primap::SaturationScenarioConfig{}.spiral;
  double large_duration_s = primap::SaturationScenarioConfig{}.duration_s;
  /// The thermal scenario (ThermalScenarioConfig; --hot-strut, --hot-ambient-c, and the spiral
  /// options give its spiral, aimed at the hot strut unless --turns says otherwise).
  int hot_strut = 1;  // 1-based
  double hot_ambient_c = primap::ThermalScenarioConfig{}.hot_coil.ambient_c;
  primap::SpiralParameters thermal_spiral = primap::ThermalScenarioConfig{}.spiral;
  bool thermal_turns_given = false;
  double thermal_duration_s = primap::ThermalScenarioConfig{}.duration_s;
  std::string compensator = "default";  ///< --compensator's name, as printed and in the JSON
  primap::CompensatorChoice compensator_choice = primap::CompensatorChoice::standard;
  bool independent_seeds = false;
  std::string csv_dir;
  /// The model-error scenario: rigs per level, multiples of the default tolerance, which kinds
  /// of error are scaled (all, geometry, gain, psd), calibration on or off.
  int seeds = 20;
  std::vector<double> levels{0.0, 0.5, 1.0, 2.0, 4.0, 8.0};
  std::string error_kind = "all";
  bool no_calibration = false;
  primap::ExperimentConfig cfg;
};

[[noreturn]] void usage_error(const std::string& msg) {
  std::fprintf(stderr, "primap-experiment: %s\n(see primap-experiment --help)\n", msg.c_str());
  std::exit(2);
}

/// What is wrong with `v` as I@T (strut I in 1 .. 6 failing at T in 0 .. 3600 [s];
/// primap_support/spec.hpp); "" if nothing.
std::string strut_at_problem(const std::string& v, int* strut = nullptr, double* at = nullptr) {
  primap::support::NumberSpec n;
  const std::string problem = primap::support::number_spec_problem(
      v, '@', primap::support::SpecBounds{1, 6, false, true},
      primap::support::SpecBounds{0.0, 3600.0}, "I@T with I in 1 .. 6 and T >= 0 [s]", &n);
  if (!problem.empty()) return problem;
  if (strut != nullptr) *strut = static_cast<int>(n.first);
  if (at != nullptr) *at = n.second;
  return "";
}

primap::ExperimentWeighting weighting_of(const std::string& name) {
  return name == "Wa"
             ? primap::ExperimentWeighting::Wa
             : (name == "Wb" ? primap::ExperimentWeighting::Wb : primap::ExperimentWeighting::Wc);
}

/// The command line (CLI11). Exits with 0 after --help, 2 on a bad option (cli.hpp).
Options parse(int argc, char** argv) {
  Options o;
  primap::ExperimentConfig& c = o.cfg;
  // Options in the units of the command line; the defaults are the model page's
  // (uw-fjh-model.md, include/primap/sim/plant.hpp).
  double noise_urad = 1e6 * c.plant.psd_noise_rms_rad;
  double amplitude_urad = 1e6 * c.spiral.amplitude_rad;
  CLI::App app{
      "Runs the paper's pointing experiment (Section 4: Table 1, Figure 4) on the simulated UW\n"
      "flexure jointed hexapod: the Archimedean spiral tracked in closed loop for the\n"
      "joint-space weightings Wa = I, Wb = diag(2,1,2,1,2,1), Wc = diag(1,2,1,2,1,2) (Theorem\n"
      "2.4, dld = 0), with the same compensators for all three. Prints the RMS tracking error\n"
      "of alpha and beta [urad] (command - PSD reading) beside Table 1 and the RMS and peak\n"
      "input of each strut [percent = 100 x DAC word / 32767].\n"
      "--scenario saturation: a spiral large enough that the plain mapping clips at the DAC,\n"
      "run with the plain mapping (clipped) and with the bounded mapping (bounded), beside the\n"
      "paper's spiral (unsaturated). --scenario strut-failure: an amplifier fails mid-run (zero\n"
      "force from then on); the loop with the mapping unchanged (unadapted) and with the strut\n"
      "locked (reconfigured), beside the healthy run. With --scenario saturation,\n"
      "--amplitude-urad, --turns, --spiral-duration and --duration give the large spiral\n"
      "(default 3500 urad, 2 turns, 40 s); the unsaturated run keeps the paper's.\n"
      "docs/experiment.md, \"Limits\".\n"
      "--scenario thermal: strut --hot-strut's coil in warmer air (--hot-ambient-c) while the\n"
      "loop holds an off-axis pointing (a spiral out to 2000 urad in 30 s aimed at the hot\n"
      "strut, then held; 600 s run): with Wa throughout (fixed) and with a 10 Hz supervisor\n"
      "re-weighting W1 from the six coil temperatures (adaptive). docs/experiment.md,\n"
      "\"Thermal\".\n"
      "--scenario hierarchy: the paper's spiral with Wb (--weighting), the paper's two-level\n"
      "mapping (alpha, beta > W1) against three levels (alpha, beta > tx, ty held at 0 > W1):\n"
      "pointing, RMS image-plane translation (true tx, ty) and strut inputs of both.\n"
      "docs/experiment.md, \"Hierarchy\".\n"
      "--scenario model-error: the paper's spiral under Wa, Wb, Wc on --seeds rigs per level\n"
      "that are not their model (attachment points, actuator gains, PSD rotation and scale drawn\n"
      "at --levels times the default tolerance, --error-kind of them), with the nominal J and\n"
      "with Jm calibrated on each rig. docs/model-error.md.\n"
      "Exit status: 0 on success, 2 on a bad option, 1 on another error.",
      "primap-experiment"};
  app.get_formatter()->column_width(30);
  cli::add_help_flag(app, "this text");
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  app.add_option(
         "--scenario", o.scenario,
         "paper (Table 1, Figure 4), saturation (clipped vs bounded mapping), strut-failure "
         "(unadapted vs reconfigured), thermal (fixed vs adaptive weights), hierarchy (two "
         "vs three levels) or model-error (rigs that are not their model)")
      ->group("scenario")
      ->type_name("NAME")
      ->capture_default_str()
      ->transform(cli::one_of(
          {"paper", "saturation", "strut-failure", "thermal", "hierarchy", "model-error"},
          "scenario"));
  CLI::Option* seeds = app.add_option("--seeds", o.seeds, "model-error: rigs (seeds) per level")
                           ->group("scenario")
                           ->type_name("N")
                           ->capture_default_str()
                           ->transform(cli::integer_in(1, 10000));
  CLI::Option* levels =
      app.add_option("--levels", o.levels,
                     "model-error: the levels as multiples of the default tolerance "
                     "(comma-separated, each in [0, 20])")
          ->group("scenario")
          ->type_name("X,...")
          ->delimiter(',')
          ->multi_option_policy(CLI::MultiOptionPolicy::TakeLast)
          ->check(CLI::Range(0.0, 20.0));
  CLI::Option* kind =
      app.add_option("--error-kind", o.error_kind,
                     "model-error: the errors scaled: all, geometry (attachment points), gain "
                     "(actuators) or psd (rotation and scale)")
          ->group("scenario")
          ->type_name("NAME")
          ->capture_default_str()
          ->transform(cli::one_of({"all", "geometry", "gain", "psd"}, "error kind"));
  CLI::Option* no_cal = app.add_flag("--no-calibration", o.no_calibration,
                                     "model-error: skip the runs with the calibrated Jm")
                            ->group("scenario")
                            ->transform(cli::boolean());
  CLI::Option* weighting = app.add_option("--weighting", o.weighting,
                                          "saturation, strut-failure and hierarchy: W1 of the "
                                          "runs (default Wb for saturation and hierarchy, Wa for "
                                          "strut-failure)")
                               ->group("scenario")
                               ->type_name("Wa|Wb|Wc")
                               ->transform(cli::one_of({"Wa", "Wb", "Wc"}, "weighting"));
  std::string fail_spec;
  CLI::Option* fail =
      app.add_option("--fail-strut", fail_spec,
                     "strut-failure: strut I's amplifier (1 .. 6) fails at T [s] (default 3@8)")
          ->group("scenario")
          ->type_name("I@T")
          ->transform(cli::validator([](const std::string& v) { return strut_at_problem(v); }));
  CLI::Option* detect = app.add_option("--detect-cycles", o.detect_cycles,
                                       "strut-failure: cycles from the failure to the lock in the "
                                       "reconfigured run (0: the same cycle)")
                            ->group("scenario")
                            ->type_name("N")
                            ->capture_default_str()
                            ->transform(cli::integer_in(0, 100000));
  CLI::Option* hot =
      app.add_option(
             "--hot-strut", o.hot_strut,
             "thermal: the strut (1 .. 6) whose coil sits in warmer air; the spiral aims at it")
          ->group("scenario")
          ->type_name("I")
          ->capture_default_str()
          ->transform(cli::integer_in(1, 6));
  CLI::Option* hot_ambient =
      app.add_option("--hot-ambient-c", o.hot_ambient_c,
                     "thermal: the air temperature at the hot strut's coil [C] (the others: 25 C)")
          ->group("scenario")
          ->type_name("C")
          ->capture_default_str()
          ->transform(cli::number_in(-50.0, 100.0, "[C]"));
  app.add_flag("--json", o.json, "one JSON document on stdout instead of the tables")
      ->group("output")
      ->transform(cli::boolean());
  app.add_option(
         "--csv", o.csv_dir,
         "also write DIR/figure4_Wa.csv, _Wb, _Wc (time series: t_s, alpha_d_urad, beta_d_urad, "
         "alpha_urad, beta_urad, input1_pct .. input6_pct) for tools/plot_figure4.py; with "
         "--scenario saturation or strut-failure DIR/limits_saturation_RUN.csv or "
         "limits_failure_RUN.csv (the same columns plus major_scale, dac_clipped) for "
         "tools/plot_limits.py; with --scenario thermal DIR/thermal_fixed.csv and "
         "thermal_adaptive.csv (one row per supervisor tick: temperatures, weights, RMS errors "
         "and inputs over the tick) for tools/plot_thermal.py; with --scenario hierarchy "
         "DIR/hierarchy_two_level.csv and hierarchy_three_level.csv (the figure4 columns)")
      ->group("output")
      ->type_name("DIR")
      ->transform(cli::non_empty("directory name"));
  CLI::Option* duration = app.add_option("--duration", c.duration_s,
                                         "length of the run [s] (16 = the spiral's duration)")
                              ->group("run")
                              ->type_name("S")
                              ->capture_default_str()
                              ->transform(cli::number_in(1e-3, 3600.0, "[s]"));
  app.add_option(
         "--seed", c.plant.seed,
         "seed of the PSD noise and the disturbance; all three weightings use the same realisation "
         "(a paired comparison)")
      ->group("run")
      ->type_name("N")
      ->capture_default_str()
      ->transform(cli::integer_in(0, 9007199254740991LL));  // 2^53 - 1: exact in JSON
  app.add_flag("--independent-seeds", o.independent_seeds,
               "weighting i (0, 1, 2) uses seed N + i instead, like three separate experiments")
      ->group("run")
      ->transform(cli::boolean());
  CLI::Option* noise =
      app.add_option("--noise-urad", noise_urad, "PSD white noise RMS per axis [urad]")
          ->group("model")
          ->type_name("X")
          ->capture_default_str()
          ->transform(cli::number_in(0.0, 1000.0, "[urad]"));
  app.add_option("--disturbance-n", c.plant.disturbance_force_rms_n,
                 "white strut-force disturbance RMS per strut [N]")
      ->group("model")
      ->type_name("X")
      ->capture_default_str()
      ->transform(cli::number_in(0.0, 100.0, "[N]"));
  app.add_option("--rate", c.plant.loop_rate_hz,
                 "loop rate [Hz], 100 .. 100000; the compensators are redesigned for it")
      ->group("model")
      ->type_name("HZ")
      ->capture_default_str()
      ->transform(cli::number_in(100.0, 100000.0, "[Hz]"));
  app.add_option("--compensator", o.compensator,
                 "default (30 Hz crossover; needs about 1 kHz or more) or low-rate (2.5 Hz "
                 "crossover below the "
                 "tilt mode with a notch on it, for 100 .. 500 Hz and delays of several samples); "
                 "see design.hpp")
      ->group("model")
      ->type_name("NAME")
      ->capture_default_str()
      ->transform(cli::one_of(primap::compensator_choice_names(), "compensator"));
  app.add_option("--delay", c.plant.computation_delay_samples, "computation delay [samples]")
      ->group("model")
      ->type_name("N")
      ->capture_default_str()
      ->transform(cli::integer_in(0, primap::HexapodPlant::kMaxDelaySamples));
  app.add_flag("--exact-kinematics", c.plant.exact_kinematics,
               "PSD angles from the exact forward kinematics (default: constant J)")
      ->group("model")
      ->transform(cli::boolean());
  CLI::Option* amplitude =
      app.add_option("--amplitude-urad", amplitude_urad, "spiral radius at its end [urad]")
          ->group("command")
          ->type_name("X")
          ->capture_default_str()
          ->transform(cli::number_in(0.0, 5000.0, "[urad]"));
  CLI::Option* turns = app.add_option("--turns", c.spiral.turns, "spiral turns")
                           ->group("command")
                           ->type_name("X")
                           ->capture_default_str()
                           ->transform(cli::number_in(0.0, 1000.0, ""));
  CLI::Option* spiral_duration =
      app.add_option("--spiral-duration", c.spiral.duration_s,
                     "spiral duration T [s] (also the run's, without --duration)")
          ->group("command")
          ->type_name("S")
          ->capture_default_str()
          ->transform(cli::number_in(1e-3, 3600.0, "[s]"));

  const int status = cli::parse_command_line(app, argc, argv);
  if (status >= 0) std::exit(status);
  if ((o.scenario == "paper" || o.scenario == "thermal") &&
      weighting->count() + fail->count() + detect->count() > 0) {
    usage_error(
        "--weighting, --fail-strut and --detect-cycles need --scenario saturation or "
        "strut-failure (--weighting also hierarchy)");
  }
  if (o.scenario != "paper" && o.independent_seeds)
    usage_error("--independent-seeds needs --scenario paper");
  if (o.scenario != "strut-failure" && fail->count() + detect->count() > 0) {
    usage_error("--fail-strut and --detect-cycles need --scenario strut-failure");
  }
  if (o.scenario != "thermal" && hot->count() + hot_ambient->count() > 0) {
    usage_error("--hot-strut and --hot-ambient-c need --scenario thermal");
  }
  if (o.scenario != "model-error" &&
      seeds->count() + levels->count() + kind->count() + no_cal->count() > 0) {
    usage_error("--seeds, --levels, --error-kind and --no-calibration need --scenario model-error");
  }
  if (o.scenario == "model-error" && !o.csv_dir.empty())
    usage_error("--csv: --scenario model-error writes no CSV (use --json)");
  if (!fail_spec.empty()) strut_at_problem(fail_spec, &o.fail_strut, &o.fail_at_s);
  if (o.weighting.empty())
    o.weighting = o.scenario == "saturation" || o.scenario == "hierarchy" ? "Wb" : "Wa";
  if (noise->count() > 0) c.plant.psd_noise_rms_rad = 1e-6 * noise_urad;
  if (amplitude->count() > 0) c.spiral.amplitude_rad = 1e-6 * amplitude_urad;
  if (spiral_duration->count() > 0 && duration->count() == 0) c.duration_s = c.spiral.duration_s;
  if (o.scenario == "saturation") {
    // The spiral options give the large spiral; the unsaturated reference keeps the paper's.
    if (amplitude->count() > 0) o.large_spiral.amplitude_rad = 1e-6 * amplitude_urad;
    if (turns->count() > 0) o.large_spiral.turns = c.spiral.turns;
    if (spiral_duration->count() > 0) o.large_spiral.duration_s = c.spiral.duration_s;
    o.large_duration_s = duration->count() > 0 ? c.duration_s : o.large_spiral.duration_s;
    c.spiral = primap::SpiralParameters{};
    c.duration_s = primap::ExperimentConfig{}.duration_s;
  }
  if (o.scenario == "thermal") {
    // The spiral options give the thermal task's spiral; the turns aim it at the hot strut
    // (run_thermal) unless --turns is given.
    if (amplitude->count() > 0) o.thermal_spiral.amplitude_rad = 1e-6 * amplitude_urad;
    if (turns->count() > 0) o.thermal_spiral.turns = c.spiral.turns;
    o.thermal_turns_given = turns->count() > 0;
    if (spiral_duration->count() > 0) o.thermal_spiral.duration_s = c.spiral.duration_s;
    if (duration->count() > 0) o.thermal_duration_s = c.duration_s;
    c.spiral = primap::SpiralParameters{};
    c.duration_s = primap::ExperimentConfig{}.duration_s;
  }
  if (o.scenario == "strut-failure" && !(o.fail_at_s < c.duration_s)) {
    usage_error("--fail-strut: the failure at " + primap::support::format_number(o.fail_at_s) +
                " s must come before the end of the run (--duration " +
                primap::support::format_number(c.duration_s) + " s)");
  }
  o.compensator_choice = primap::compensator_choice_from_name(o.compensator);  // one_of checked
  try {
    c.design = primap::pointing_loop_design_of(o.compensator_choice, c.plant);
  } catch (const primap::invalid_argument& e) {
    usage_error("--compensator " + o.compensator + ": " + e.what());
  }
  return o;
}

void write_csv(const std::string& path, const std::vector<primap::ExperimentSample>& samples,
               int full_scale) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) {
    throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
  }
  std::fputs(
      "t_s,alpha_d_urad,beta_d_urad,alpha_urad,beta_urad,input1_pct,input2_pct,input3_pct,"
      "input4_pct,input5_pct,input6_pct\n",
      f);
  const double k = 100.0 / full_scale;
  for (const primap::ExperimentSample& s : samples) {
    std::fprintf(f, "%.4f,%.4f,%.4f,%.4f,%.4f", s.t_s, 1e6 * s.command.alpha, 1e6 * s.command.beta,
                 1e6 * s.measured.alpha, 1e6 * s.measured.beta);
    for (std::int16_t w : s.dac) std::fprintf(f, ",%.4f", k * w);
    std::fputc('\n', f);
  }
  if (std::fclose(f) != 0) throw std::runtime_error("error writing " + path);
}

/// The "parameters" object of the --json documents.
Json parameters_json(const Options& o, const primap::PointingLoop& loop) {
  const primap::ExperimentConfig& cfg = o.cfg;
  const primap::PlantParameters& p = cfg.plant;
  const primap::PointingLoopDesign& d = loop.design;
  return {{"duration_s", cfg.duration_s},
          {"seed", p.seed},
          {"independent_seeds", o.independent_seeds},
          {"loop_rate_hz", p.loop_rate_hz},
          {"computation_delay_samples", p.computation_delay_samples},
          {"psd_noise_rms_urad", 1e6 * p.psd_noise_rms_rad},
          {"disturbance_force_rms_n", p.disturbance_force_rms_n},
          {"exact_kinematics", p.exact_kinematics},
          {"spiral",
           {{"amplitude_urad", 1e6 * cfg.spiral.amplitude_rad},
            {"turns", cfg.spiral.turns},
            {"duration_s", cfg.spiral.duration_s}}},
          {"plant",
           {{"payload_mass_kg", p.payload_mass_kg},
            {"inertia_kgm2",
             {p.payload_inertia_xx_kgm2, p.payload_inertia_yy_kgm2, p.payload_inertia_zz_kgm2}},
            {"strut_moving_mass_kg", p.strut_moving_mass_kg},
            {"strut_stiffness_n_per_m", p.actuator.strut_stiffness_n_per_m},
            {"strut_damping_ns_per_m", p.strut_damping_ns_per_m},
            {"strut_length_m", p.strut_length_m},
            {"stroke_m", p.actuator.stroke_m},
            {"dac_full_scale_counts", p.actuator.dac_full_scale_counts},
            {"full_scale_force_n", p.actuator.full_scale_force_n()},
            {"psd_focal_length_m", p.psd_focal_length_m},
            {"psd_range_mrad", 1e3 * p.psd_range_rad},
            {"psd_bits", p.psd_bits}}},
          {"compensator", o.compensator},
          {"design",
           {{"crossover_hz", d.crossover_hz},
            {"integrator_zero_hz", d.integrator_zero_hz},
            {"integrator_zeros", d.integrator_zeros},
            {"lead_phase_deg", d.lead_phase_deg},
            {"lead_centre_hz", d.lead_centre_hz},
            {"notch_hz", d.notch_hz},
            {"notch_zero_damping", d.notch_zero_damping},
            {"notch_pole_damping", d.notch_pole_damping},
            {"rolloff_hz", d.rolloff_hz},
            {"rolloff_damping", d.rolloff_damping}}}};
}

/// The "loop" object of the --json documents.
Json loop_json(const primap::PointingLoopAnalysis& an) {
  return {{"crossover_hz", an.alpha.crossover_hz},
          {"phase_margin_deg", an.alpha.phase_margin_deg},
          {"gain_margin_db", an.alpha.gain_margin_db},
          {"phase_crossover_hz", an.alpha.phase_crossover_hz},
          {"closed_loop_spectral_radius", an.spectral_radius}};
}

/// The --json document: parameters, loop design and analysis, per weighting the tracking and
/// strut-input figures beside the paper's Table 1.
Json report_json(const Options& o, const primap::PointingLoop& loop,
                 const primap::PointingLoopAnalysis& an,
                 const std::array<primap::WeightingResult, 3>& results, double design_s,
                 double run_s) {
  Json j;
  j["parameters"] = parameters_json(o, loop);
  j["loop"] = loop_json(an);
  Json weightings = Json::object();
  for (std::size_t w = 0; w < 3; ++w) {
    const primap::WeightingResult& r = results[w];
    weightings[r.name] = {{"alpha_rms_urad", r.alpha_rms_urad},
                          {"beta_rms_urad", r.beta_rms_urad},
                          {"paper_alpha_rms_urad", primap::PaperTable1::alpha_rms_urad[w]},
                          {"paper_beta_rms_urad", primap::PaperTable1::beta_rms_urad[w]},
                          {"alpha_true_rms_urad", r.alpha_true_rms_urad},
                          {"beta_true_rms_urad", r.beta_true_rms_urad},
                          {"strut_input_rms_pct", r.strut_input_rms_pct},
                          {"strut_input_peak_pct", r.strut_input_peak_pct},
                          {"peak_stroke_fraction", r.peak_stroke_fraction},
                          {"samples", r.samples},
                          {"dac_saturated_samples", r.dac_saturated_samples},
                          {"stroke_limited_samples", r.stroke_limited_samples},
                          {"psd_clipped_samples", r.psd_clipped_samples},
                          {"kinematics_failures", r.kinematics_failures}};
  }
  j["weightings"] = weightings;
  j["design_time_s"] = design_s;
  j["run_time_s"] = run_s;
  return j;
}

// ---- --scenario saturation | strut-failure -----------------------------------------

Json spiral_json(const primap::SpiralParameters& sp) {
  return {{"amplitude_urad", 1e6 * sp.amplitude_rad},
          {"turns", sp.turns},
          {"duration_s", sp.duration_s}};
}

/// One limits run. `failure`: the strut-input and sample keys say "after_failure" (the figures
/// cover t >= the failure), and the lock is reported.
Json limits_run_json(const primap::LimitsRunResult& r, bool failure, double rate_hz) {
  const std::string after = failure ? "_after_failure" : "";
  Json j;
  j["alpha_rms_urad"] = r.alpha_rms_urad;
  j["beta_rms_urad"] = r.beta_rms_urad;
  j["alpha_true_rms_urad"] = r.alpha_true_rms_urad;
  j["beta_true_rms_urad"] = r.beta_true_rms_urad;
  j["strut_input_rms_pct" + after] = r.strut_input_rms_pct;
  j["strut_input_peak_pct" + after] = r.strut_input_peak_pct;
  j["dac_clipped_pct"] = r.dac_clipped_pct;
  j["dac_clipped_samples"] = r.dac_clipped_samples;
  j["major_scale_min"] = r.major_scale_min;
  j["major_scaled_samples"] = r.major_scaled_samples;
  j["sdof_error_rms"] = {{"gamma_urad", 1e6 * r.sdof_error_rms[0]},
                         {"tx_um", 1e6 * r.sdof_error_rms[1]},
                         {"ty_um", 1e6 * r.sdof_error_rms[2]},
                         {"tz_um", 1e6 * r.sdof_error_rms[3]}};
  j["stroke_limited_samples"] = r.stroke_limited_samples;
  j["compensator_saturated_samples"] = r.compensator_saturated_samples;
  j["psd_clipped_samples"] = r.psd_clipped_samples;
  j["peak_stroke_fraction"] = r.peak_stroke_fraction;
  j["samples" + after] = r.samples;
  if (failure) {
    j["lock_s"] =
        r.lock_sample >= 0 ? Json(static_cast<double>(r.lock_sample) / rate_hz) : Json(nullptr);
    j["lock_after_cycles"] =
        r.lock_sample >= 0 ? Json(r.lock_sample - r.failure_sample) : Json(nullptr);
    j["lock_status"] = r.lock_sample >= 0 ? Json(primap::to_string(r.lock_status)) : Json(nullptr);
  }
  return j;
}

/// Per-sample CSV of a limits run: the Figure 4 columns plus major_scale and dac_clipped (1 when
/// a commanded word was clamped at the DAC range).
void write_limits_csv(const std::string& path, const std::vector<primap::ExperimentSample>& samples,
                      int full_scale) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
  std::fputs(
      "t_s,alpha_d_urad,beta_d_urad,alpha_urad,beta_urad,input1_pct,input2_pct,input3_pct,"
      "input4_pct,input5_pct,input6_pct,major_scale,dac_clipped\n",
      f);
  const double k = 100.0 / full_scale;
  for (const primap::ExperimentSample& s : samples) {
    std::fprintf(f, "%.4f,%.4f,%.4f,%.4f,%.4f", s.t_s, 1e6 * s.command.alpha, 1e6 * s.command.beta,
                 1e6 * s.measured.alpha, 1e6 * s.measured.beta);
    for (std::int16_t w : s.dac) std::fprintf(f, ",%.4f", k * w);
    std::fprintf(f, ",%.6f,%d\n", s.major_scale, s.dac_saturated != 0 ? 1 : 0);
  }
  if (std::fclose(f) != 0) throw std::runtime_error("error writing " + path);
}

/// Records each run's samples (only with --csv) and writes them as DIR/limits_PREFIX_RUN.csv.
struct LimitsRecorder {
  const Options& o;
  std::string prefix;
  std::map<std::string, std::vector<primap::ExperimentSample>> runs;
  void operator()(const char* run, const primap::ExperimentSample& s) {
    if (!o.csv_dir.empty()) runs[run].push_back(s);
  }
  void write(int full_scale) const {
    if (o.csv_dir.empty()) return;
    std::filesystem::create_directories(o.csv_dir);
    for (const auto& [run, samples] : runs) {
      write_limits_csv(
          (std::filesystem::path(o.csv_dir) / ("limits_" + prefix + "_" + run + ".csv")).string(),
          samples, full_scale);
    }
  }
};

void print_limits_table(const std::vector<const primap::LimitsRunResult*>& runs, bool failure) {
  std::printf(
      "| run | alpha RMS [urad] | beta RMS [urad] | DAC clipped [%% of cycles] | major scale min | "
      "SDOF error RMS (Js dl_applied): gamma [urad], tx, ty, tz [um] "
      "|\n|---|---|---|---|---|---|\n");
  for (const primap::LimitsRunResult* r : runs) {
    std::printf("| %s | %.2f | %.2f | %.2f | %.4f | %.1f, %.1f, %.1f, %.1f |\n", r->name.c_str(),
                r->alpha_rms_urad, r->beta_rms_urad, r->dac_clipped_pct, r->major_scale_min,
                1e6 * r->sdof_error_rms[0], 1e6 * r->sdof_error_rms[1], 1e6 * r->sdof_error_rms[2],
                1e6 * r->sdof_error_rms[3]);
  }
  std::printf("\nStrut inputs%s [percent = 100 x commanded DAC word / 32767], RMS / peak\n\n",
              failure ? " after the failure" : "");
  std::printf(
      "| run | strut 1 | strut 2 | strut 3 | strut 4 | strut 5 | strut 6 "
      "|\n|---|---|---|---|---|---|---|\n");
  for (const primap::LimitsRunResult* r : runs) {
    std::printf("| %s |", r->name.c_str());
    for (std::size_t i = 0; i < 6; ++i) {
      std::printf(" %.2f / %.2f |", r->strut_input_rms_pct[i], r->strut_input_peak_pct[i]);
    }
    std::printf("\n");
  }
}

bool at_most(const primap::LimitsRunResult& a, double factor, const primap::LimitsRunResult& b) {
  return a.alpha_rms_urad <= factor * b.alpha_rms_urad &&
         a.beta_rms_urad <= factor * b.beta_rms_urad;
}

int run_saturation(const Options& o, const primap::PointingLoop& loop, const Json& loop_report) {
  primap::SaturationScenarioConfig sc;
  sc.base = o.cfg;
  sc.weighting = weighting_of(o.weighting);
  sc.spiral = o.large_spiral;
  sc.duration_s = o.large_duration_s;
  LimitsRecorder rec{o, "saturation", {}};
  const auto t0 = std::chrono::steady_clock::now();
  const primap::SaturationScenarioResult r = primap::run_saturation_scenario(sc, std::ref(rec));
  const double run_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  rec.write(loop.controller.actuator.dac_full_scale_counts);
  const double rate = o.cfg.plant.loop_rate_hz;
  Json goals = {{"clipped_clips_in_at_least_5_pct_of_cycles", r.clipped.dac_clipped_pct >= 5.0},
                {"bounded_never_clips", r.bounded.dac_clipped_samples == 0},
                {"bounded_rms_at_most_half_of_clipped", at_most(r.bounded, 0.5, r.clipped)},
                {"bounded_rms_at_most_1_5x_unsaturated", at_most(r.bounded, 1.5, r.unsaturated)}};
  bool met = true;
  for (const auto& g : goals.items()) met = met && g.value().get<bool>();
  goals["met"] = met;
  if (o.json) {
    Json j;
    j["scenario"] = "saturation";
    j["parameters"] = parameters_json(o, loop);
    j["loop"] = loop_report;
    j["saturation"] = {{"weighting", o.weighting},
                       {"spiral", spiral_json(sc.spiral)},
                       {"duration_s", sc.duration_s},
                       {"unsaturated_spiral", spiral_json(sc.base.spiral)},
                       {"unsaturated_duration_s", sc.base.duration_s},
                       {"strut_limit_um", 1e6 * loop.controller.strut_limit_m()},
                       {"unsaturated", limits_run_json(r.unsaturated, false, rate)},
                       {"clipped", limits_run_json(r.clipped, false, rate)},
                       {"bounded", limits_run_json(r.bounded, false, rate)},
                       {"goals", goals}};
    j["run_time_s"] = run_s;
    std::fputs(primap::support::to_json_text(j).c_str(), stdout);
    return 0;
  }
  std::printf(
      "primap-experiment --scenario saturation: %s; clipped and bounded: spiral a = %.4g urad, "
      "%.3g turns, "
      "T = %.3g s, %.3g s run;\n  unsaturated: the paper's spiral (a = %.4g urad, %.3g turns, T = "
      "%.3g s). "
      "Strut box of the bounded mapping +/- %.2f um.\n\n",
      o.weighting.c_str(), 1e6 * sc.spiral.amplitude_rad, sc.spiral.turns, sc.spiral.duration_s,
      sc.duration_s, 1e6 * sc.base.spiral.amplitude_rad, sc.base.spiral.turns,
      sc.base.spiral.duration_s, 1e6 * loop.controller.strut_limit_m());
  print_limits_table({&r.unsaturated, &r.clipped, &r.bounded}, false);
  std::printf(
      "\ngoals (clipped clips >= 5 %% of cycles; bounded never clips, RMS <= 0.5 x clipped and "
      "<= 1.5 x unsaturated): %s\n",
      met ? "met" : "NOT met");
  std::printf("run time: %.2f s\n", run_s);
  if (!o.csv_dir.empty()) {
    std::printf("CSV written to %s/limits_saturation_{unsaturated,clipped,bounded}.csv\n",
                o.csv_dir.c_str());
  }
  return 0;
}

int run_strut_failure(const Options& o, const primap::PointingLoop& loop, const Json& loop_report) {
  primap::StrutFailureScenarioConfig fc;
  fc.base = o.cfg;
  fc.weighting = weighting_of(o.weighting);
  fc.failed_strut = o.fail_strut - 1;
  fc.failure_time_s = o.fail_at_s;
  fc.detection_delay_cycles = o.detect_cycles;
  LimitsRecorder rec{o, "failure", {}};
  const auto t0 = std::chrono::steady_clock::now();
  const primap::StrutFailureScenarioResult r =
      primap::run_strut_failure_scenario(fc, std::ref(rec));
  const double run_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  rec.write(loop.controller.actuator.dac_full_scale_counts);
  const double rate = o.cfg.plant.loop_rate_hz;
  const std::size_t f = static_cast<std::size_t>(fc.failed_strut);
  const bool rms_ok = at_most(r.reconfigured, 2.0, r.healthy);
  const bool zero = r.reconfigured.strut_input_peak_pct[f] == 0.0;
  const Json goals = {{"reconfigured_rms_at_most_2x_healthy", rms_ok},
                      {"reconfigured_failed_strut_input_zero", zero},
                      {"met", rms_ok && zero}};
  if (o.json) {
    Json j;
    j["scenario"] = "strut-failure";
    j["parameters"] = parameters_json(o, loop);
    j["loop"] = loop_report;
    j["strut_failure"] = {{"failed_strut", o.fail_strut},
                          {"at_s", o.fail_at_s},
                          {"detection_delay_cycles", o.detect_cycles},
                          {"weighting", o.weighting},
                          {"healthy", limits_run_json(r.healthy, true, rate)},
                          {"unadapted", limits_run_json(r.unadapted, true, rate)},
                          {"reconfigured", limits_run_json(r.reconfigured, true, rate)},
                          {"goals", goals}};
    j["run_time_s"] = run_s;
    std::fputs(primap::support::to_json_text(j).c_str(), stdout);
    return 0;
  }
  std::printf(
      "primap-experiment --scenario strut-failure: %s, spiral a = %.4g urad, %.3g turns, T = %.3g "
      "s, "
      "%.3g s run;\n  strut %d's amplifier fails at %.3g s (zero force from then on); reconfigured "
      "locks it "
      "%d cycle(s) later. Figures over t >= %.3g s.\n\n",
      o.weighting.c_str(), 1e6 * fc.base.spiral.amplitude_rad, fc.base.spiral.turns,
      fc.base.spiral.duration_s, fc.base.duration_s, o.fail_strut, o.fail_at_s, o.detect_cycles,
      o.fail_at_s);
  print_limits_table({&r.healthy, &r.unadapted, &r.reconfigured}, true);
  std::printf("\ngoals (reconfigured RMS <= 2 x healthy, zero input on strut %d): %s\n",
              o.fail_strut, rms_ok && zero ? "met" : "NOT met");
  std::printf("run time: %.2f s\n", run_s);
  if (!o.csv_dir.empty()) {
    std::printf("CSV written to %s/limits_failure_{healthy,unadapted,reconfigured}.csv\n",
                o.csv_dir.c_str());
  }
  return 0;
}

// ---- --scenario hierarchy ------------------------------------------------------------

Json hierarchy_run_json(const primap::HierarchyRunResult& r) {
  return {{"levels", r.levels},
          {"alpha_rms_urad", r.alpha_rms_urad},
          {"beta_rms_urad", r.beta_rms_urad},
          {"alpha_true_rms_urad", r.alpha_true_rms_urad},
          {"beta_true_rms_urad", r.beta_true_rms_urad},
          {"tx_rms_um", r.tx_rms_um},
          {"ty_rms_um", r.ty_rms_um},
          {"gamma_rms_urad", r.gamma_rms_urad},
          {"tz_rms_um", r.tz_rms_um},
          {"mapped_txty_max_um", 1e6 * r.mapped_txty_max_m},
          {"mapped_mdof_error_max_urad", 1e6 * r.mapped_mdof_error_max_rad},
          {"strut_input_rms_pct", r.strut_input_rms_pct},
          {"strut_input_peak_pct", r.strut_input_peak_pct},
          {"samples", r.samples},
          {"dac_saturated_samples", r.dac_saturated_samples},
          {"stroke_limited_samples", r.stroke_limited_samples},
          {"psd_clipped_samples", r.psd_clipped_samples}};
}

int run_hierarchy(const Options& o, const primap::PointingLoop& loop, const Json& loop_report) {
  primap::HierarchyScenarioConfig hc;
  hc.base = o.cfg;
  hc.weighting = weighting_of(o.weighting);
  std::map<std::string, std::vector<primap::ExperimentSample>> samples;
  const auto t0 = std::chrono::steady_clock::now();
  const primap::HierarchyScenarioResult r =
      primap::run_hierarchy_scenario(hc, [&](const char* run, const primap::ExperimentSample& s) {
        if (!o.csv_dir.empty()) samples[run].push_back(s);
      });
  const double run_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!o.csv_dir.empty()) {
    std::filesystem::create_directories(o.csv_dir);
    for (const auto& [run, v] : samples) {
      write_csv((std::filesystem::path(o.csv_dir) / ("hierarchy_" + run + ".csv")).string(), v,
                loop.controller.actuator.dac_full_scale_counts);
    }
  }
  const primap::HierarchyRunResult& a = r.two_level;
  const primap::HierarchyRunResult& b = r.three_level;
  const bool same_pointing =
      b.alpha_rms_urad <= 1.1 * a.alpha_rms_urad && b.beta_rms_urad <= 1.1 * a.beta_rms_urad;
  const bool held = b.tx_rms_um <= 0.1 * a.tx_rms_um && b.ty_rms_um <= 0.1 * a.ty_rms_um;
  const Json goals = {{"three_level_pointing_within_10_pct_of_two_level", same_pointing},
                      {"three_level_txty_rms_at_most_0_1x_two_level", held},
                      {"met", same_pointing && held}};
  if (o.json) {
    Json j;
    j["scenario"] = "hierarchy";
    j["parameters"] = parameters_json(o, loop);
    j["loop"] = loop_report;
    j["hierarchy"] = {{"weighting", o.weighting},
                      {"two_level", hierarchy_run_json(a)},
                      {"three_level", hierarchy_run_json(b)},
                      {"goals", goals}};
    j["run_time_s"] = run_s;
    std::fputs(primap::support::to_json_text(j).c_str(), stdout);
    return 0;
  }
  std::printf(
      "primap-experiment --scenario hierarchy: %s, spiral a = %.4g urad, %.3g turns, T = %.3g s, "
      "%.3g s run;\n  two_level: alpha, beta > W1 (Theorem 2.4); three_level: alpha, beta > tx, "
      "ty = 0 > W1.\n\n",
      o.weighting.c_str(), 1e6 * hc.base.spiral.amplitude_rad, hc.base.spiral.turns,
      hc.base.spiral.duration_s, hc.base.duration_s);
  std::printf(
      "| run | alpha RMS [urad] | beta RMS [urad] | tx RMS [um] | ty RMS [um] | mapped "
      "|J_txty dl| max [um] |\n|---|---|---|---|---|---|\n");
  for (const primap::HierarchyRunResult* x : {&a, &b}) {
    std::printf("| %s | %.3f | %.3f | %.4f | %.4f | %.3g |\n", x->name.c_str(), x->alpha_rms_urad,
                x->beta_rms_urad, x->tx_rms_um, x->ty_rms_um, 1e6 * x->mapped_txty_max_m);
  }
  std::printf(
      "\nStrut inputs [percent = 100 x DAC word / %d], RMS\n\n| run | strut 1 | strut 2 | strut 3 "
      "| strut 4 | strut 5 | strut 6 |\n|---|---|---|---|---|---|---|\n",
      loop.controller.actuator.dac_full_scale_counts);
  for (const primap::HierarchyRunResult* x : {&a, &b}) {
    std::printf("| %s |", x->name.c_str());
    for (double v : x->strut_input_rms_pct) std::printf(" %.2f |", v);
    std::printf("\n");
  }
  std::printf(
      "\ngoals (three_level pointing RMS <= 1.1 x two_level, tx and ty RMS <= 0.1 x two_level): "
      "%s\n",
      same_pointing && held ? "met" : "NOT met");
  std::printf("run time: %.2f s\n", run_s);
  if (!o.csv_dir.empty()) {
    std::printf("CSV written to %s/hierarchy_{two_level,three_level}.csv\n", o.csv_dir.c_str());
  }
  return 0;
}

// ---- --scenario thermal -------------------------------------------------------------

/// Per-tick CSV of a thermal run (ThermalSample): the last sample's command and PSD reading, the
/// RMS errors and inputs over the tick, the winding temperatures, the published weights and the
/// amplifiers' current limits.
void write_thermal_csv(const std::string& path, const std::vector<primap::ThermalSample>& samples) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
  std::fputs(
      "t_s,alpha_d_urad,beta_d_urad,alpha_urad,beta_urad,alpha_error_rms_urad,beta_error_rms_urad",
      f);
  for (const char* col : {"winding%d_c", "weight%d", "input%d_rms_pct", "current_limit%d_pct"}) {
    for (int i = 1; i <= 6; ++i) {
      std::fputc(',', f);
      std::fprintf(f, col, i);
    }
  }
  std::fputc('\n', f);
  for (const primap::ThermalSample& s : samples) {
    std::fprintf(f, "%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f", s.t_s, 1e6 * s.command.alpha,
                 1e6 * s.command.beta, 1e6 * s.measured.alpha, 1e6 * s.measured.beta,
                 1e6 * s.alpha_error_rms_rad, 1e6 * s.beta_error_rms_rad);
    for (double v : s.winding_c) std::fprintf(f, ",%.4f", v);
    for (double v : s.weights) std::fprintf(f, ",%.6f", v);
    for (double v : s.input_rms_pct) std::fprintf(f, ",%.4f", v);
    for (double v : s.current_limit_fraction) std::fprintf(f, ",%.4f", 100.0 * v);
    std::fputc('\n', f);
  }
  if (std::fclose(f) != 0) throw std::runtime_error("error writing " + path);
}

/// One thermal run. first_warning_s: null for a strut that never passed the warning.
Json thermal_run_json(const primap::ThermalRunResult& r) {
  Json first = Json::array();
  for (double t : r.first_warning_s) first.push_back(t >= 0.0 ? Json(t) : Json(nullptr));
  return {{"alpha_rms_urad", r.alpha_rms_urad},
          {"beta_rms_urad", r.beta_rms_urad},
          {"alpha_true_rms_urad", r.alpha_true_rms_urad},
          {"beta_true_rms_urad", r.beta_true_rms_urad},
          {"strut_temperature_peak_c", r.strut_temperature_peak_c},
          {"strut_temperature_final_c", r.strut_temperature_final_c},
          {"strut_input_rms_pct", r.strut_input_rms_pct},
          {"strut_input_peak_pct", r.strut_input_peak_pct},
          {"time_above_warning_s", r.time_above_warning_s},
          {"first_warning_s", first},
          {"final_weights", r.final_weights},
          {"peak_weights", r.peak_weights},
          {"weight_swaps", r.weight_swaps},
          {"weight_swap_refusals", r.weight_swap_refusals},
          {"supervisor_ticks", r.supervisor_ticks},
          {"samples", r.samples},
          {"derated_samples", r.derated_samples},
          {"dac_clipped_samples", r.dac_clipped_samples},
          {"compensator_saturated_samples", r.compensator_saturated_samples},
          {"psd_clipped_samples", r.psd_clipped_samples}};
}

Json coil_json(const primap::CoilThermalParameters& p) {
  return {{"coil_resistance_ohm", p.coil_resistance_ohm},
          {"resistance_tempco_per_k", p.resistance_tempco_per_k},
          {"winding_to_housing_k_per_w", p.winding_to_housing_k_per_w},
          {"winding_capacity_j_per_k", p.winding_capacity_j_per_k},
          {"housing_to_ambient_k_per_w", p.housing_to_ambient_k_per_w},
          {"housing_capacity_j_per_k", p.housing_capacity_j_per_k},
          {"ambient_c", p.ambient_c}};
}

int run_thermal(const Options& o, const primap::PointingLoop& loop, const Json& loop_report) {
  primap::ThermalScenarioConfig tc;
  tc.base = o.cfg;
  tc.duration_s = o.thermal_duration_s;
  tc.hot_strut = o.hot_strut - 1;
  tc.hot_coil.ambient_c = o.hot_ambient_c;
  tc.spiral = o.thermal_spiral;
  if (!o.thermal_turns_given) {
    tc.spiral =
        primap::thermal_spiral_toward(tc.hot_strut, loop.controller.jacobian,
                                      o.thermal_spiral.amplitude_rad, o.thermal_spiral.duration_s);
  }
  std::map<std::string, std::vector<primap::ThermalSample>> rec;
  const auto t0 = std::chrono::steady_clock::now();
  const primap::ThermalScenarioResult r =
      primap::run_thermal_scenario(tc, [&](const char* run, const primap::ThermalSample& s) {
        if (!o.csv_dir.empty()) rec[run].push_back(s);
      });
  const double run_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!o.csv_dir.empty()) {
    std::filesystem::create_directories(o.csv_dir);
    for (const auto& [run, samples] : rec) {
      write_thermal_csv((std::filesystem::path(o.csv_dir) / ("thermal_" + run + ".csv")).string(),
                        samples);
    }
  }
  const std::size_t h = static_cast<std::size_t>(tc.hot_strut);
  const double warning = tc.protection.warning_c;
  double adaptive_peak = 0.0;
  for (double t : r.adaptive.strut_temperature_peak_c) adaptive_peak = std::max(adaptive_peak, t);
  const double ratio = r.adaptive.strut_input_rms_pct[h] / r.fixed.strut_input_rms_pct[h];
  const bool fixed_warns = r.fixed.strut_temperature_peak_c[h] > warning;
  const bool adaptive_below = adaptive_peak < warning;
  const bool cut = ratio <= 0.7;
  const bool rms_ok = r.adaptive.alpha_rms_urad <= 1.2 * r.fixed.alpha_rms_urad &&
                      r.adaptive.beta_rms_urad <= 1.2 * r.fixed.beta_rms_urad;
  const Json goals = {{"fixed_hot_strut_passes_warning", fixed_warns},
                      {"adaptive_every_strut_below_warning", adaptive_below},
                      {"adaptive_cuts_hot_strut_input_rms_by_30_pct", cut},
                      {"adaptive_rms_at_most_1_2x_fixed", rms_ok},
                      {"met", fixed_warns && adaptive_below && cut && rms_ok}};
  if (o.json) {
    const primap::ThermalWeightLaw& law = tc.law;
    const primap::ThermalProtection& prot = tc.protection;
    Json j;
    j["scenario"] = "thermal";
    j["parameters"] = parameters_json(o, loop);
    j["loop"] = loop_report;
    j["thermal"] = {
        {"hot_strut", o.hot_strut},
        {"warning_c", warning},
        {"weighting", "Wa"},
        {"spiral", spiral_json(tc.spiral)},
        {"duration_s", tc.duration_s},
        {"coil", coil_json(tc.coil)},
        {"hot_coil", coil_json(tc.hot_coil)},
        {"protection",
         {{"warning_c", prot.warning_c},
          {"derate_start_c", prot.derate_start_c},
          {"derate_end_c", prot.derate_end_c},
          {"fault_c", prot.fault_c}}},
        {"law",
         {{"knee_c", law.knee_c},
          {"full_c", law.full_c},
          {"gain", law.gain},
          {"max_weight", law.max_weight},
          {"max_rate_per_s", law.max_rate_per_s},
          {"min_change", law.min_change}}},
        {"supervisor_rate_hz", tc.supervisor_rate_hz},
        {"transition_cycles", tc.transition_cycles == 0
                                  ? std::lround(tc.base.plant.loop_rate_hz / tc.supervisor_rate_hz)
                                  : static_cast<long>(tc.transition_cycles)},
        {"fixed", thermal_run_json(r.fixed)},
        {"adaptive", thermal_run_json(r.adaptive)},
        {"hot_strut_input_rms_ratio", ratio},
        {"goals", goals}};
    j["run_time_s"] = run_s;
    std::fputs(primap::support::to_json_text(j).c_str(), stdout);
    return 0;
  }
  std::printf(
      "primap-experiment --scenario thermal: strut %d's coil in %.3g C air (the others %.3g C); "
      "spiral "
      "a = %.4g urad, %.4g turns, T = %.3g s, then held; %.4g s run;\n  adaptive: %.3g Hz "
      "supervisor, "
      "law knee %.3g C, w = %.3g at %.3g C (cap %.3g); warning %.3g C, derating from %.3g C.\n\n",
      o.hot_strut, tc.hot_coil.ambient_c, tc.coil.ambient_c, 1e6 * tc.spiral.amplitude_rad,
      tc.spiral.turns, tc.spiral.duration_s, tc.duration_s, tc.supervisor_rate_hz, tc.law.knee_c,
      1.0 + tc.law.gain, tc.law.full_c, tc.law.max_weight, warning, tc.protection.derate_start_c);
  std::printf(
      "| run | alpha RMS [urad] | beta RMS [urad] | weight swaps | derated cycles "
      "|\n|---|---|---|---|---|\n");
  for (const primap::ThermalRunResult* x : {&r.fixed, &r.adaptive}) {
    std::printf("| %s | %.2f | %.2f | %ld | %ld |\n", x->name.c_str(), x->alpha_rms_urad,
                x->beta_rms_urad, x->weight_swaps, x->derated_samples);
  }
  std::printf("\nPer strut: peak winding temperature [C] / input RMS [%%] / final weight\n\n");
  std::printf(
      "| run | strut 1 | strut 2 | strut 3 | strut 4 | strut 5 | strut 6 "
      "|\n|---|---|---|---|---|---|---|\n");
  for (const primap::ThermalRunResult* x : {&r.fixed, &r.adaptive}) {
    std::printf("| %s |", x->name.c_str());
    for (std::size_t i = 0; i < 6; ++i) {
      std::printf(" %.1f / %.2f / %.3f |", x->strut_temperature_peak_c[i],
                  x->strut_input_rms_pct[i], x->final_weights[i]);
    }
    std::printf("\n");
  }
  std::printf(
      "\ngoals (fixed: strut %d passes %.3g C; adaptive: every strut below it, strut %d's input "
      "RMS "
      "<= 0.7 x fixed (%.3f), RMS <= 1.2 x fixed): %s\n",
      o.hot_strut, warning, o.hot_strut, ratio, goals["met"].get<bool>() ? "met" : "NOT met");
  std::printf("run time: %.2f s\n", run_s);
  if (!o.csv_dir.empty())
    std::printf("CSV written to %s/thermal_{fixed,adaptive}.csv\n", o.csv_dir.c_str());
  return 0;
}

}  // namespace

// ---- --scenario model-error ---------------------------------------------------------

/// The figures of one level with one J ("weightings", spread, leakage).
Json model_error_figures_json(const primap::ModelErrorFigures& f) {
  Json w = Json::object();
  for (const primap::ModelErrorWeightingFigures& g : f.weightings) {
    w[g.name] = {{"alpha_rms_urad", g.alpha_rms_urad},
                 {"beta_rms_urad", g.beta_rms_urad},
                 {"alpha_rms_std_urad", g.alpha_rms_std_urad},
                 {"beta_rms_std_urad", g.beta_rms_std_urad},
                 {"alpha_rms_max_urad", g.alpha_rms_max_urad},
                 {"beta_rms_max_urad", g.beta_rms_max_urad},
                 {"leakage_pct", g.leakage_pct},
                 {"leakage_max_pct", g.leakage_max_pct}};
  }
  return {{"weightings", w},
          {"spread_pct", f.spread_pct},
          {"spread_alpha_pct", f.spread_alpha_pct},
          {"spread_beta_pct", f.spread_beta_pct},
          {"paired_spread_pct", f.paired_spread_pct},
          {"beta_over_alpha", f.beta_over_alpha},
          {"leakage_pct", f.leakage_pct}};
}

/// The default tolerance with only the kinds of `kind` kept.
primap::ModelErrorSpec tolerance_of_kind(const std::string& kind) {
  primap::ModelErrorSpec t = primap::ModelErrorSpec::default_tolerance();
  if (kind != "all" && kind != "geometry") t.geometry_mm = 0.0;
  if (kind != "all" && kind != "gain") t.gain_pct = 0.0;
  if (kind != "all" && kind != "psd") t.psd_rotation_mrad = t.psd_scale_pct = 0.0;
  return t;
}

int run_model_error(const Options& o, const primap::PointingLoop& loop, const Json& loop_report) {
  primap::ModelErrorScenarioConfig mc;
  mc.base = o.cfg;
  mc.seeds = o.seeds;
  mc.first_seed = o.cfg.plant.seed;
  mc.calibrate = !o.no_calibration;
  const primap::ModelErrorSpec tol = tolerance_of_kind(o.error_kind);
  for (double f : o.levels) mc.levels.push_back(tol.scaled(f));
  const auto t0 = std::chrono::steady_clock::now();
  const primap::ModelErrorScenarioResult r = primap::run_model_error_scenario(mc);
  const double run_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const primap::RigCalibrationConfig& cc = mc.calibration;
  if (o.json) {
    Json levels = Json::array();
    for (std::size_t i = 0; i < r.levels.size(); ++i) {
      const primap::ModelErrorLevel& l = r.levels[i];
      Json j = model_error_figures_json(l.nominal);
      j["tolerance_multiple"] = o.levels[i];
      j["geometry_mm"] = l.spec.geometry_mm;
      j["gain_pct"] = l.spec.gain_pct;
      j["psd_rotation_mrad"] = l.spec.psd_rotation_mrad;
      j["psd_scale_pct"] = l.spec.psd_scale_pct;
      j["seeds"] = l.seeds;
      j["jm_error_pct"] = l.nominal_jm_error_pct;
      if (l.calibrated_run) {
        Json c = model_error_figures_json(l.calibrated);
        c["jm_error_pct"] = l.calibrated_jm_error_pct;
        c["jm_stated_uncertainty_pct"] = l.calibrated_jm_uncertainty_pct;
        c["refused"] = l.calibrations_refused;
        c["refusal_message"] = l.calibration_message;
        c["peak_stroke_fraction"] = l.calibration_peak_stroke_fraction;
        c["rig_time_s"] = l.calibration_duration_s;
        j["calibrated"] = c;
      }
      levels.push_back(j);
    }
    Json j;
    j["scenario"] = "model-error";
    j["parameters"] = parameters_json(o, loop);
    j["loop"] = loop_report;
    j["model_error"] = {
        {"error_kind", o.error_kind},
        {"tolerance",
         {{"geometry_mm", tol.geometry_mm},
          {"gain_pct", tol.gain_pct},
          {"psd_rotation_mrad", tol.psd_rotation_mrad},
          {"psd_scale_pct", tol.psd_scale_pct}}},
        {"seeds", o.seeds},
        {"first_seed", mc.first_seed},
        {"calibration",
         {{"enabled", mc.calibrate},
          {"pattern",
           cc.pattern == primap::ExcitationPattern::hadamard ? "hadamard" : "one_strut_at_a_time"},
          {"amplitude_fraction_of_stroke", cc.amplitude_fraction},
          {"repeats", cc.repeats},
          {"settle_s", cc.settle_s},
          {"average_s", cc.average_s}}},
        {"paper",
         {{"alpha_rms_urad", primap::PaperTable1::alpha_rms_urad},
          {"beta_rms_urad", primap::PaperTable1::beta_rms_urad}}},
        {"levels", levels}};
    j["run_time_s"] = run_s;
    std::fputs(primap::support::to_json_text(j).c_str(), stdout);
    return 0;
  }
  std::printf(
      "primap-experiment --scenario model-error: %d rigs per level, errors: %s, default tolerance "
      "(1-sigma) %.3g mm, %.3g %%, %.3g mrad, %.3g %%;\n  pointing RMS [urad] = mean over rigs of "
      "RMS(command - PSD); spread = 100 (max / min - 1) over Wa, Wb, Wc;\n  leakage = open-loop "
      "RMS |Jm_true dl - v| / |v| [%%]; cal = with Jm calibrated on the rig.\n\n",
      o.seeds, o.error_kind.c_str(), tol.geometry_mm, tol.gain_pct, tol.psd_rotation_mrad,
      tol.psd_scale_pct);
  std::printf(
      "| x tol | J | Wa alpha / beta | Wb alpha / beta | Wc alpha / beta | spread %% | leakage %% "
      "| Jm error %% |\n|---|---|---|---|---|---|---|---|\n");
  for (std::size_t i = 0; i < r.levels.size(); ++i) {
    const primap::ModelErrorLevel& l = r.levels[i];
    for (int pass = 0; pass < (l.calibrated_run ? 2 : 1); ++pass) {
      const primap::ModelErrorFigures& f = pass == 0 ? l.nominal : l.calibrated;
      std::printf("| %.3g | %s |", o.levels[i], pass == 0 ? "nominal" : "cal");
      for (const auto& g : f.weightings)
        std::printf(" %.3f / %.3f |", g.alpha_rms_urad, g.beta_rms_urad);
      std::printf(" %.2f | %.3g | %.3g |\n", f.spread_pct, f.leakage_pct,
                  pass == 0 ? l.nominal_jm_error_pct : l.calibrated_jm_error_pct);
    }
  }
  std::printf("\npaper (real rig): Wa 2.45 / 3.09, Wb 2.24 / 3.27, Wc 2.31 / 3.25\n");
  std::printf("run time: %.1f s\n", run_s);
  return 0;
}

int main(int argc, char** argv) {
  const Options o = parse(argc, argv);
  try {
    const primap::ExperimentConfig& cfg = o.cfg;
    const auto t0 = std::chrono::steady_clock::now();
    const primap::PointingLoop loop = primap::design_pointing_loop(cfg.plant, cfg.design);
    const auto t1 = std::chrono::steady_clock::now();
    if (o.scenario != "paper") {
      const Json loop_report = loop_json(primap::analyze_pointing_loop(cfg.plant, loop));
      if (o.scenario == "thermal") return run_thermal(o, loop, loop_report);
      if (o.scenario == "hierarchy") return run_hierarchy(o, loop, loop_report);
      if (o.scenario == "model-error") return run_model_error(o, loop, loop_report);
      return o.scenario == "saturation" ? run_saturation(o, loop, loop_report)
                                        : run_strut_failure(o, loop, loop_report);
    }
    const auto weightings = primap::paper_weightings();
    std::array<primap::WeightingResult, 3> results;
    std::vector<primap::ExperimentSample> samples;
    if (!o.csv_dir.empty()) {
      std::filesystem::create_directories(o.csv_dir);
      samples.reserve(static_cast<std::size_t>(cfg.duration_s * cfg.plant.loop_rate_hz) + 2);
    }
    double run_s = 0.0;
    for (std::size_t w = 0; w < 3; ++w) {
      samples.clear();
      primap::ExperimentConfig run = cfg;
      if (o.independent_seeds) run.plant.seed = cfg.plant.seed + w;
      const auto a = std::chrono::steady_clock::now();
      if (o.csv_dir.empty()) {
        results[w] = primap::run_weighting(run, loop, weightings[w]);
      } else {
        results[w] =
            primap::run_weighting(run, loop, weightings[w],
                                  [&](const primap::ExperimentSample& s) { samples.push_back(s); });
      }
      run_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - a).count();
      if (!o.csv_dir.empty()) {
        write_csv(
            (std::filesystem::path(o.csv_dir) / ("figure4_" + results[w].name + ".csv")).string(),
            samples, loop.controller.actuator.dac_full_scale_counts);
      }
    }
    const double design_s = std::chrono::duration<double>(t1 - t0).count();
    // Margins for the report (alpha and beta loops are identical for this plant).
    const primap::PointingLoopAnalysis an = primap::analyze_pointing_loop(cfg.plant, loop);
    const primap::PlantParameters& p = cfg.plant;

    if (o.json) {
      std::fputs(
          primap::support::to_json_text(report_json(o, loop, an, results, design_s, run_s)).c_str(),
          stdout);
      return 0;
    }

    std::printf(
        "primap-experiment: %.3g s of the %.3g s spiral (a = %.4g urad, %.3g turns), %.0f Hz loop, "
        "%d sample(s) delay,\n  PSD noise %.3g urad RMS, strut disturbance %.3g N RMS, seed "
        "%llu%s, %s\n",
        cfg.duration_s, cfg.spiral.duration_s, 1e6 * cfg.spiral.amplitude_rad, cfg.spiral.turns,
        p.loop_rate_hz, p.computation_delay_samples, 1e6 * p.psd_noise_rms_rad,
        p.disturbance_force_rms_n, static_cast<unsigned long long>(p.seed),
        o.independent_seeds ? " (+0, +1, +2 per weighting)" : " (all weightings)",
        p.exact_kinematics ? "exact kinematics" : "constant J");
    std::printf(
        "loop (alpha = beta, %s compensator): crossover %.1f Hz, phase margin %.1f deg, gain "
        "margin %.1f dB at %.0f Hz\n\n",
        o.compensator.c_str(), an.alpha.crossover_hz, an.alpha.phase_margin_deg,
        an.alpha.gain_margin_db, an.alpha.phase_crossover_hz);
    std::printf(
        "RMS tracking error [urad] (command - PSD reading; paper's Table 1 in brackets)\n\n");
    std::printf("| weighting | alpha RMS | beta RMS |\n|---|---|---|\n");
    for (std::size_t w = 0; w < 3; ++w) {
      std::printf("| %s | %.2f (%.2f) | %.2f (%.2f) |\n", results[w].name.c_str(),
                  results[w].alpha_rms_urad, primap::PaperTable1::alpha_rms_urad[w],
                  results[w].beta_rms_urad, primap::PaperTable1::beta_rms_urad[w]);
    }
    std::printf("\nStrut inputs [percent = 100 x DAC word / %d], RMS / peak\n\n",
                loop.controller.actuator.dac_full_scale_counts);
    std::printf(
        "| weighting | strut 1 | strut 2 | strut 3 | strut 4 | strut 5 | strut 6 |\n"
        "|---|---|---|---|---|---|---|\n");
    for (const primap::WeightingResult& r : results) {
      std::printf("| %s |", r.name.c_str());
      for (std::size_t i = 0; i < 6; ++i) {
        std::printf(" %.2f / %.2f |", r.strut_input_rms_pct[i], r.strut_input_peak_pct[i]);
      }
      std::printf("\n");
    }
    std::printf("\n");
    for (const primap::WeightingResult& r : results) {
      std::printf(
          "%s: peak strut displacement %.1f %% of the stroke, %ld samples with DAC "
          "saturation, %ld with the spot off the PSD\n",
          r.name.c_str(), 100.0 * r.peak_stroke_fraction, r.dac_saturated_samples,
          r.psd_clipped_samples);
    }
    std::printf("run time: %.2f s for the three weightings (%.2f s design)\n", run_s, design_s);
    if (!o.csv_dir.empty())
      std::printf("CSV written to %s/figure4_W{a,b,c}.csv\n", o.csv_dir.c_str());
    return 0;
  } catch (const primap::invalid_argument& e) {
    std::fprintf(stderr, "primap-experiment: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "primap-experiment: %s\n", e.what());
    return 1;
  }
}
