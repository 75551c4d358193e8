/// \file primap_hexapod_sim.cpp
/// `primap-hexapod-sim`: the rig on the bus. Six simulated amplifiers
/// (tools/sim_amplifiers.hpp, docs/can-protocol.md section 5) on the daemon's bus drive the
/// simulated flexure jointed hexapod (primap::HexapodPlant, include/primap/sim/plant.hpp) in real
/// time, and the PSD reading (alpha, beta) goes out over LCM (psd_sample_t) at the sensor rate.
///
/// Timing. One periodic loop at the sensor rate (default 2 kHz, woken by clock_nanosleep on
/// CLOCK_MONOTONIC with an absolute deadline). At tick k (time t_k = t0 + k T) the plant holds its
/// state x(t_k); the loop
///   1. publishes the PSD sample of x(t_k) with utime = t_k [us],
///   2. drains the bus: commands latch at once into the amplifiers' drive (section 5.1),
///      status/emergency replies go out, the watchdog is checked,
///   3. drains LCM (the daemon's rt_status_t, or pointing commands) to learn the command,
///   4. sleeps to t_{k+1} and steps the plant over [t_k, t_{k+1}) with the drive latched by then.
/// So a command computed from the sample of t_k and received before t_{k+1} acts over
/// [t_{k+1}, t_{k+2}): exactly the one sample of computation delay of the offline model
/// (uw-fjh-model.md), which is why the plant runs here with computation_delay_samples = 0 (the
/// bus and the daemon provide the delay). A late daemon adds a sample, as on the rig.
/// When the loop wakes late by more than a period, the plant is stepped for every missed tick
/// (simulated time stays wall time) but only the newest PSD sample is published.
///
/// Tracking error against the command: the daemon's status messages carry the command in force
/// (alpha_d, beta_d) and the cycle time; each is matched to the simulator tick nearest to that
/// time and compared with the PSD reading there (summary keys `alpha_rms_urad`, `beta_rms_urad`,
/// the daemon's quantity) and with the true pointing (no sensor noise: `alpha_true_rms_urad`,
/// `beta_true_rms_urad`, as in primap-experiment). With --command-channel the pointing commands
/// on that channel are used instead (held from their utime on).
///
/// Coil heating (model/thermal.hpp, docs/can-protocol.md 4.6 and 5.9): every tick the
/// amplifiers advance their coil models with the current they drove (advance_thermal), derate
/// and trip as real ones do, and send thermal status frames after their status frames.
/// `--hot-strut I` makes amplifier I run hot: its coil's ambient is `--hot-ambient-c` (a heat
/// source next to it; default 70 C, above the re-weighting knee of 60 C and below the 80 C
/// warning) and its heat sink `--hot-heat-sink-factor` times worse (the housing-to-ambient
/// resistance; default 1). Every coil starts in equilibrium with its ambient (the rig has been
/// standing there). The summary's `thermal` object reports the per-strut peak and final winding
/// temperatures.
///
/// Model error (--model-error-geometry-mm, --model-error-gain-pct, --model-error-psd-rotation-mrad,
/// --model-error-psd-scale-pct, --model-error-seed; sim/model_error.hpp, docs/calibration.md): the
/// simulated rig is drawn apart from the nominal model the daemon keeps; all zero (the default)
/// is the nominal rig. The summary's `model_error` holds the magnitudes and the true rig's
/// effective pointing rows, the Jm a calibration should find.
///
/// Fault injection (--fail-strut, --mute-amplifier, --pause-psd-at) runs on a clock that starts
/// at the first tick or, with `--events-from engaged`, at the first ENABLE command latched (the
/// integration tests use it: a sanitized daemon can take seconds to start, and an event meant for
/// the middle of the closed loop would otherwise come before it). The pause statistics (before,
/// during, after) follow the same clock; the summary's `events` object gives its origin.

#include <sched.h>
#include <sys/mman.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <lcm/lcm-cpp.hpp>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "primap/sim/plant.hpp"
#include "primap_bus/amplifier_bank.hpp"
#include "primap_bus/transport.hpp"
#include "primap_msg/messages.hpp"
#include "primap_support/cli.hpp"
#include "primap_support/clock.hpp"
#include "primap_support/files.hpp"
#include "primap_support/json.hpp"
#include "primap_support/rt_setup.hpp"
#include "primap_support/signals.hpp"
#include "primap_support/spec.hpp"
#include "primap_support/stats.hpp"

namespace {

using primap::support::Json;
using primap::support::monotonic_ns;
using primap::support::RmsAccumulator;
using primap::support::sleep_until;
namespace cli = primap::support::cli;

constexpr double kUrad = 1e6;  // rad -> urad

/// Command-line configuration; defaults are the documented ones.
struct Options {
  std::string bus;
  std::string lcm_url = "udpm://239.255.76.67:7667?ttl=0";
  double duration_s = -1.0;  ///< < 0: until SIGINT/SIGTERM
  std::string summary_json;
  std::string csv;
  double rate_hz = 2000.0;
  std::string psd_channel = "PRIMAP_PSD";
  std::string status_channel = "PRIMAP_STATUS";
  std::string command_channel;  ///< empty: take the command from the status channel
  double watchdog_ms = 6.5;     ///< the amplifiers' hold time before they react to command loss
  std::string on_command_loss = "ramp";
  double ramp_ms = 2.5;
  int fail_strut = 0;  ///< --fail-strut I@T: strut I (1-based) fails at T [s]; 0: none
  double fail_at_s = -1.0;
  int hot_strut = 0;            ///< --hot-strut I: amplifier I (1-based) runs hot; 0: none
  double hot_ambient_c = 70.0;  ///< --hot-ambient-c [C] its coil's ambient
  double hot_heat_sink_factor =
      1.0;                  ///< --hot-heat-sink-factor: its housing-to-ambient resistance x this
  double ambient_c = 25.0;  ///< --ambient-c [C] every other coil's ambient
  int mute_strut = 0;       ///< --mute-amplifier I@T: amplifier I stops sending status at T [s]
  double mute_at_s = -1.0;
  std::uint64_t seed = 1;
  double pause_at_s = -1.0;
  double pause_for_s = 0.0;
  /// --events-from: the clock of the fault-injection times (--fail-strut, --mute-amplifier,
  /// --pause-psd-at): "start" (the first tick) or "engaged" (the tick of the first ENABLE
  /// command latched, so that a controller's start-up time, long under the sanitizers, cannot
  /// move an event ahead of its closed loop)
  std::string events_from = "start";
  double pause_grace_ms = 20.0;
  double settle_s = 0.5;
  double csv_max_s = 120.0;      ///< rows kept in memory for --csv (written at exit)
  double disturbance_n = -1.0;   ///< < 0: plant default
  double psd_noise_urad = -1.0;  ///< < 0: plant default
  /// --model-error-*: the true rig departs from the nominal model (sim/model_error.hpp,
  /// docs/calibration.md); all zero: the nominal rig.
  primap::ModelErrorSpec model_error{};
  int priority = 75;
  int cpu = -1;
  bool mlock = true;
  bool quiet = false;
};

/// The command line (CLI11). Exits with 0 after --help, 2 on a bad option (cli.hpp).
Options parse_options(int argc, char** argv) {
  Options o;
  CLI::App app{
      "The simulated hexapod rig on the amplifier bus: six amplifiers (docs/can-protocol.md\n"
      "section 5) driving the plant simulator in real time, the PSD published over LCM.",
      "primap-hexapod-sim"};
  app.get_formatter()->column_width(30);
  cli::add_help_flag(app, "this text");
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  const auto seconds = cli::number_in(0.0, 1e7, "[s]");
  const auto channel = cli::non_empty("channel name");
  const primap::PlantParameters plant;
  double disturbance_n = plant.disturbance_force_rms_n;
  double psd_noise_urad = plant.psd_noise_rms_rad * 1e6;

  app.add_option("--bus", o.bus, "socketcan:IFACE or udp:PORT (same as the daemon's)")
      ->type_name("SPEC")
      ->required()
      ->transform(cli::validator([](const std::string& v) -> std::string {
        try {
          (void)primap::bus::parse_bus_spec(v);
        } catch (const primap::invalid_argument& e) {
          return cli::bad_value(v, e.what());
        }
        return "";
      }));
  app.add_option("--lcm-url", o.lcm_url, "LCM provider")->type_name("URL")->capture_default_str();
  app.add_option("--duration", o.duration_s,
                 "run S seconds, then exit as on SIGTERM (default: until a signal)")
      ->type_name("S")
      ->transform(seconds);
  app.add_option("--summary-json", o.summary_json, "write the exit summary as one JSON document")
      ->type_name("FILE");
  app.add_option("--csv", o.csv,
                 "time series, one row per tick whose command is known, in the columns of "
                 "primap-experiment "
                 "--csv (tools/plot_figure4.py reads them) plus the true pointing; kept in memory, "
                 "written at exit")
      ->type_name("FILE");
  app.add_option("--csv-max-s", o.csv_max_s, "at most S seconds of rows (or --duration if shorter)")
      ->type_name("S")
      ->capture_default_str()
      ->transform(cli::number_in(0.0, 3600.0, "[s]"));
  app.add_option("--rate", o.rate_hz, "plant and sensor rate [Hz]")
      ->type_name("HZ")
      ->capture_default_str()
      ->transform(cli::number_in(10.0, 20000.0, "[Hz]"));
  app.add_option("--psd-channel", o.psd_channel, "PSD channel")
      ->type_name("CH")
      ->capture_default_str()
      ->transform(channel);
  app.add_option("--status-channel", o.status_channel,
                 "daemon status channel, source of the command; 'none': do not listen (no tracking "
                 "figures; "
                 "saves CPU under emulation)")
      ->type_name("CH")
      ->capture_default_str()
      ->transform(channel);
  app.add_option("--command-channel", o.command_channel,
                 "take the command from pointing_command_t on CH instead")
      ->type_name("CH");
  app.add_option("--watchdog-ms", o.watchdog_ms,
                 "amplifier command watchdog: the last command is held this long, then the "
                 "reaction below [ms]")
      ->type_name("MS")
      ->capture_default_str()
      ->transform(cli::number_in(0.01, 60000.0, "[ms]"));
  app.add_option("--on-command-loss", o.on_command_loss,
                 "reaction when the watchdog expires (CiA 402 0x6007): ramp (quick stop over "
                 "--ramp-ms) or zero")
      ->type_name("ramp|zero")
      ->capture_default_str()
      ->check(CLI::IsMember({"ramp", "zero"}));
  app.add_option("--ramp-ms", o.ramp_ms, "quick-stop ramp from the held current to zero [ms]")
      ->type_name("MS")
      ->capture_default_str()
      ->transform(cli::number_in(0.01, 1000.0, "[ms]"));
  std::string fail_spec, mute_spec;
  app.add_option("--fail-strut", fail_spec,
                 "fault injection: strut I's amplifier (1..6) fails for good (overcurrent) T "
                 "seconds after start")
      ->type_name("I@T");
  app.add_option(
         "--mute-amplifier", mute_spec,
         "fault injection: amplifier I (1..6) stops sending status frames T seconds after start")
      ->type_name("I@T");
  app.add_option(
         "--hot-strut", o.hot_strut,
         "amplifier I (1..6) runs hot: its coil's ambient is --hot-ambient-c and its heat sink "
         "--hot-heat-sink-factor times worse (thermal re-weighting tests); 0: none")
      ->type_name("I")
      ->capture_default_str()
      ->transform(cli::integer_in(0, 6));
  app.add_option("--hot-ambient-c", o.hot_ambient_c,
                 "ambient of the --hot-strut coil [C], -40 .. 110")
      ->type_name("C")
      ->capture_default_str()
      ->transform(cli::number_in(-40.0, 110.0, "[C]"));
  app.add_option(
         "--hot-heat-sink-factor", o.hot_heat_sink_factor,
         "the --hot-strut coil's housing-to-ambient thermal resistance times this, 1 .. 100")
      ->type_name("F")
      ->capture_default_str()
      ->transform(cli::number_in(1.0, 100.0, ""));
  app.add_option("--ambient-c", o.ambient_c, "ambient of every other coil [C], -40 .. 110")
      ->type_name("C")
      ->capture_default_str()
      ->transform(cli::number_in(-40.0, 110.0, "[C]"));
  app.add_option("--seed", o.seed, "plant noise and disturbance seed")
      ->type_name("N")
      ->capture_default_str()
      ->transform(cli::integer_in(0, std::numeric_limits<long long>::max()));
  app.add_option("--events-from", o.events_from,
                 "clock of --fail-strut, --mute-amplifier and --pause-psd-at: start (the first "
                 "tick) or engaged (the first ENABLE command latched)")
      ->type_name("start|engaged")
      ->capture_default_str()
      ->check(CLI::IsMember({"start", "engaged"}));
  CLI::Option* pause_at = app.add_option("--pause-psd-at", o.pause_at_s,
                                         "stop publishing PSD samples S seconds after start ...")
                              ->type_name("S")
                              ->transform(seconds);
  CLI::Option* pause_for =
      app.add_option("--pause-psd-for", o.pause_for_s, "... for S seconds (stale-sensor test)")
          ->type_name("S")
          ->transform(seconds);
  pause_at->needs(pause_for);
  pause_for->needs(pause_at);
  app.add_option("--pause-grace-ms", o.pause_grace_ms,
                 "commands in the first MS of the pause are not judged")
      ->type_name("MS")
      ->capture_default_str()
      ->transform(cli::number_in(0.0, 1e7, "[ms]"));
  app.add_option("--settle-s", o.settle_s, "tracking after the pause is judged from S after it")
      ->type_name("S")
      ->capture_default_str()
      ->transform(seconds);
  CLI::Option* disturbance = app.add_option("--disturbance-n", disturbance_n,
                                            "strut-force disturbance RMS [N] (the plant's)")
                                 ->type_name("N")
                                 ->capture_default_str()
                                 ->transform(cli::number_in(0.0, 100.0, "[N]"));
  CLI::Option* noise =
      app.add_option("--psd-noise-urad", psd_noise_urad, "PSD noise RMS [urad] (the plant's)")
          ->type_name("U")
          ->capture_default_str()
          ->transform(cli::number_in(0.0, 1000.0, "[urad]"));
  app.add_option("--model-error-geometry-mm", o.model_error.geometry_mm,
                 "true rig: attachment-point error, 1-sigma per coordinate [mm], 0 .. 10")
      ->type_name("MM")
      ->capture_default_str()
      ->transform(cli::number_in(0.0, 10.0, "[mm]"));
  app.add_option("--model-error-gain-pct", o.model_error.gain_pct,
                 "true rig: per-strut actuator gain error, 1-sigma [%], 0 .. 30")
      ->type_name("PCT")
      ->capture_default_str()
      ->transform(cli::number_in(0.0, 30.0, "[%]"));
  app.add_option("--model-error-psd-rotation-mrad", o.model_error.psd_rotation_mrad,
                 "true rig: PSD rotation about the optical axis, 1-sigma [mrad], 0 .. 100")
      ->type_name("MRAD")
      ->capture_default_str()
      ->transform(cli::number_in(0.0, 100.0, "[mrad]"));
  app.add_option("--model-error-psd-scale-pct", o.model_error.psd_scale_pct,
                 "true rig: per-axis PSD scale error, 1-sigma [%], 0 .. 30")
      ->type_name("PCT")
      ->capture_default_str()
      ->transform(cli::number_in(0.0, 30.0, "[%]"));
  app.add_option("--model-error-seed", o.model_error.seed,
                 "seed of the model error's draw (the same seed, the same rig)")
      ->type_name("S")
      ->capture_default_str();
  app.add_option("--priority", o.priority, "SCHED_FIFO priority 1..99; 0: normal scheduling")
      ->type_name("N")
      ->capture_default_str()
      ->transform(cli::integer_in(0, 99));
  app.add_option("--cpu", o.cpu, "pin to CPU N (default: no affinity)")
      ->type_name("N")
      ->transform(cli::integer_in(0, CPU_SETSIZE - 1));
  app.add_flag("--mlock,!--no-mlock", o.mlock, "mlockall(MCL_CURRENT | MCL_FUTURE) (default on)");
  app.add_flag("--quiet", o.quiet, "no summary on stdout")->transform(cli::boolean());

  const int status = cli::parse_command_line(app, argc, argv);
  if (status >= 0) std::exit(status);
  // I@T (primap_support/spec.hpp): strut I in 1 .. 6 from T >= 0 [s] on.
  const auto strut_at = [](const std::string& flag, const std::string& v, int& strut, double& at) {
    primap::support::NumberSpec n;
    const std::string problem = primap::support::number_spec_problem(
        v, '@', primap::support::SpecBounds{1, 6, false, true}, primap::support::SpecBounds{0.0},
        "I@T with I in 1 .. 6 and T >= 0 [s]", &n);
    if (!problem.empty()) {
      std::fprintf(stderr, "primap-hexapod-sim: %s: %s\n", flag.c_str(), problem.c_str());
      std::exit(2);
    }
    strut = static_cast<int>(n.first);
    at = n.second;
  };
  if (!fail_spec.empty()) strut_at("--fail-strut", fail_spec, o.fail_strut, o.fail_at_s);
  if (!mute_spec.empty()) strut_at("--mute-amplifier", mute_spec, o.mute_strut, o.mute_at_s);
  if (disturbance->count() > 0) o.disturbance_n = disturbance_n;
  if (noise->count() > 0) o.psd_noise_urad = psd_noise_urad;
  return o;
}

/// RMS and peak of `r` for JSON: null without samples.
Json rms_or_null(const RmsAccumulator& r) {
  return r.count() > 0 ? Json(r.rms()) : Json(nullptr);
}
Json peak_or_null(const RmsAccumulator& r) {
  return r.count() > 0 ? Json(r.peak()) : Json(nullptr);
}

/// Tracking error figures of one phase [urad]: the command minus the PSD reading (`alpha`,
/// `beta`: what the daemon's alpha_rms_urad measures) and minus the true pointing (`*_true`: no
/// sensor noise, what only the simulator knows).
struct TrackingStats {
  RmsAccumulator alpha_true, beta_true, alpha_meas, beta_meas;
  void add(double ad, double bd, double at, double bt, double am, double bm) noexcept {
    alpha_true.add((at - ad) * kUrad);
    beta_true.add((bt - bd) * kUrad);
    alpha_meas.add((am - ad) * kUrad);
    beta_meas.add((bm - bd) * kUrad);
  }
  Json to_json() const {
    return {{"samples", alpha_true.count()},
            {"alpha_rms_urad", rms_or_null(alpha_meas)},
            {"beta_rms_urad", rms_or_null(beta_meas)},
            {"alpha_peak_urad", peak_or_null(alpha_meas)},
            {"beta_peak_urad", peak_or_null(beta_meas)},
            {"alpha_true_rms_urad", rms_or_null(alpha_true)},
            {"beta_true_rms_urad", rms_or_null(beta_true)},
            {"alpha_true_peak_urad", peak_or_null(alpha_true)},
            {"beta_true_peak_urad", peak_or_null(beta_true)}};
  }
};

/// One tick as recorded for matching commands and for the CSV.
struct TickRecord {
  std::int64_t tick = -1;
  std::int64_t utime_us = 0;
  double alpha_true = 0.0, beta_true = 0.0;  ///< [rad]
  double alpha_meas = 0.0, beta_meas = 0.0;  ///< [rad] PSD
  std::array<std::int16_t, 6> drive{};       ///< [counts] driven over [t_k, t_{k+1})
  bool published = false;
  bool has_command = false;
  double alpha_d = 0.0, beta_d = 0.0;  ///< [rad]
};

enum class Phase { before_pause, pause, after_pause_settling, after_pause };

class Simulator {
 public:
  explicit Simulator(const Options& o)
      : opt_(o),
        period_ns_(static_cast<std::int64_t>(std::llround(1e9 / o.rate_hz))),
        plant_(plant_parameters(o)),
        bank_(bank_parameters(o)),
        bus_(primap::bus::open_bus(o.bus)),
        lcm_(o.lcm_url) {
    if (!lcm_.good()) throw std::runtime_error("LCM: cannot open provider '" + o.lcm_url + "'");
    if (!o.command_channel.empty()) {
      lcm_.subscribe(o.command_channel, &Simulator::on_command, this);
    } else if (o.status_channel != "none") {
      lcm_.subscribe(o.status_channel, &Simulator::on_status, this);
    } else {
      listening_ = false;  // LCM opens no receive socket without a subscription
    }
    if (o.events_from == "start") event_origin_k_ = 0;
    ring_.resize(kRing);
    if (!o.csv.empty()) {
      csv_ = primap::support::open_output_file(o.csv);  // refuses a symbolic link
      std::setvbuf(csv_, nullptr, _IOFBF, 1 << 16);
      // All rows are reserved now (no allocation and no file I/O in the loop: a write() to a
      // slow disk would stall the rig's clock).
      const double keep_s =
          o.duration_s >= 0.0 ? std::min(o.duration_s + 1.0, o.csv_max_s) : o.csv_max_s;
      csv_rows_.reserve(static_cast<std::size_t>(keep_s * o.rate_hz) + 16);
    }
  }

  ~Simulator() {
    if (csv_ != nullptr) std::fclose(csv_);
  }

  void run() {
    t0_ns_ = (monotonic_ns() / 1000000 + 2) * 1000000;  // a whole millisecond, 1-2 ms ahead
    sleep_until(t0_ns_);
    std::int64_t k = 0;
    for (;;) {
      const std::int64_t t_k = t0_ns_ + k * period_ns_;
      const double t_s = static_cast<double>(k) / opt_.rate_hz;
      TickRecord& rec = record(k, t_k);
      if (in_pause(k)) {
        ++psd_paused_;
      } else {
        publish_psd(k, t_k);
        rec.published = true;
      }
      if (opt_.fail_strut > 0 && !failed_ && event_s(k) >= opt_.fail_at_s) {
        failed_ = true;
        fail_ns_ = t_k;  // CLOCK_MONOTONIC of the tick: the daemon's telemetry uses the same clock
        bank_.fail(opt_.fail_strut - 1, primap::bus::kFaultOvercurrent);
        flush_outbox();
      }
      if (opt_.mute_strut > 0 && !muted_ && event_s(k) >= opt_.mute_at_s) {
        muted_ = true;
        bank_.mute(opt_.mute_strut - 1);
      }
      drain_bus(t_s);
      rec.drive = bank_.drive_counts();
      drain_lcm();
      account_drive(rec.drive);
      if (primap::support::stop_requested() || (opt_.duration_s >= 0.0 && t_s >= opt_.duration_s))
        break;

      const std::int64_t next = t_k + period_ns_;
      sleep_until(next);
      const std::int64_t now = monotonic_ns();
      const std::int64_t late = now - next;
      const double late_us = static_cast<double>(late) * 1e-3;
      wake_.add(late_us);
      wake_sum_us_ += late_us;
      wake_min_us_ = std::min(wake_min_us_, late_us);
      std::int64_t due = (now - t0_ns_) / period_ns_;
      if (due <= k) due = k + 1;
      if (due > k + 1) ++late_wakeups_;
      while (k < due) {
        // The coils heat with the current driven over the tick (may derate it, or trip).
        if (bank_.advance_thermal(1.0 / opt_.rate_hz)) flush_outbox();
        plant_.step(bank_.drive_counts());
        track_stroke();
        ++k;
        if (k < due) {  // missed tick: simulated, not published
          TickRecord& missed = record(k, t0_ns_ + k * period_ns_);
          missed.drive = bank_.drive_counts();
          ++skipped_ticks_;
          if (in_pause(k)) ++psd_paused_;
        }
      }
    }
    ticks_ = k + 1;
    flush_csv_all();
  }

  void report() const {
    if (!opt_.summary_json.empty()) primap::support::write_json_file(opt_.summary_json, summary());
    if (!opt_.quiet) print_summary();
  }

 private:
  static constexpr std::size_t kRing = 8192;  ///< ticks kept for command matching (4 s at 2 kHz)
  static constexpr std::int64_t kCsvDelay =
      4096;  ///< a tick's CSV row is taken this many ticks later

  static primap::PlantParameters plant_parameters(const Options& o) {
    primap::PlantParameters p;
    p.loop_rate_hz = o.rate_hz;
    p.computation_delay_samples = 0;  // the bus and the daemon provide the delay (file comment)
    p.seed = o.seed;
    if (o.disturbance_n >= 0.0) p.disturbance_force_rms_n = o.disturbance_n;
    if (o.psd_noise_urad >= 0.0) p.psd_noise_rms_rad = o.psd_noise_urad * 1e-6;
    p.model_error = primap::draw_model_error(o.model_error);
    return p;
  }
  static primap::bus::AmplifierBankParameters bank_parameters(const Options& o) {
    primap::bus::AmplifierBankParameters p;
    p.watchdog_timeout_s = o.watchdog_ms * 1e-3;
    p.on_command_loss = o.on_command_loss == "zero" ? primap::bus::CommandLossReaction::zero
                                                    : primap::bus::CommandLossReaction::ramp;
    p.ramp_down_s = o.ramp_ms * 1e-3;
    for (int i = 0; i < 6; ++i) {
      primap::CoilThermalParameters& c = p.coils[static_cast<std::size_t>(i)];
      c.ambient_c = o.ambient_c;
      if (i + 1 == o.hot_strut) {
        c.ambient_c = o.hot_ambient_c;
        c.housing_to_ambient_k_per_w *= o.hot_heat_sink_factor;
      }
    }
    return p;
  }

  /// True if tick k lies in the --pause-psd-at/--pause-psd-for window (its sample is withheld).
  bool in_pause(std::int64_t k) const noexcept {
    const double t_s = event_s(k);
    return opt_.pause_at_s >= 0.0 && t_s >= opt_.pause_at_s &&
           t_s < opt_.pause_at_s + opt_.pause_for_s;
  }

  /// [s] tick k on the fault-injection clock (--events-from); -infinity before its origin.
  double event_s(std::int64_t k) const noexcept {
    if (event_origin_k_ < 0) return -std::numeric_limits<double>::infinity();
    return static_cast<double>(k - event_origin_k_) / opt_.rate_hz;
  }

  Phase phase_of(double t_s) const noexcept {
    if (opt_.pause_at_s < 0.0 || t_s < opt_.pause_at_s) return Phase::before_pause;
    const double end = opt_.pause_at_s + opt_.pause_for_s;
    if (t_s < end) return Phase::pause;
    if (t_s < end + opt_.settle_s) return Phase::after_pause_settling;
    return Phase::after_pause;
  }

  /// Fresh ring slot for tick k (writing out the CSV row of an old tick first).
  TickRecord& record(std::int64_t k, std::int64_t t_ns) {
    if (csv_ != nullptr && k >= kCsvDelay)
      keep_csv_row(ring_[static_cast<std::size_t>(k - kCsvDelay) % kRing]);
    TickRecord& r = ring_[static_cast<std::size_t>(k) % kRing];
    r = TickRecord{};
    r.tick = k;
    r.utime_us = t_ns / 1000;
    const auto pose = plant_.pointing();
    r.alpha_true = pose(0);
    r.beta_true = pose(1);
    r.alpha_meas = plant_.psd().alpha;
    r.beta_meas = plant_.psd().beta;
    return r;
  }

  void publish_psd(std::int64_t k, std::int64_t t_ns) {
    const primap::PsdReading& r = plant_.psd();
    primap_lcm::psd_sample_t m{};
    m.utime = t_ns / 1000;
    m.seq = psd_seq_++;
    m.alpha = r.alpha;
    m.beta = r.beta;
    m.status = primap::msg::psd_status::valid | primap::msg::psd_status::simulated;
    if (r.alpha_clipped || r.beta_clipped) m.status |= primap::msg::psd_status::saturated;
    (void)k;
    if (lcm_.publish(opt_.psd_channel, &m) == 0) {
      ++psd_published_;
    } else {
      ++psd_publish_errors_;
    }
  }

  void drain_bus(double t_s) {
    primap::bus::CanFrame f{};
    for (int n = 0; n < 512; ++n) {
      const primap::bus::BusResult r = bus_->read(f);
      if (r == primap::bus::BusResult::would_block) break;
      if (r == primap::bus::BusResult::error) {
        ++bus_read_errors_;
        break;
      }
      const std::uint64_t applied_before = bank_.stats().commands_applied;
      bank_.on_frame(f, monotonic_ns());
      if (bank_.stats().commands_applied != applied_before) on_command_latched(t_s);
      flush_outbox();
    }
    bank_.poll_watchdog(monotonic_ns());
    flush_outbox();
  }

  void on_command_latched(double t_s) {
    const primap::bus::StrutCommand& c = bank_.last_command();
    const std::int64_t k = static_cast<std::int64_t>(std::llround(t_s * opt_.rate_hz));
    if (event_origin_k_ < 0 && (c.flags & primap::bus::kCommandEnable) != 0) event_origin_k_ = k;
    const double ev = event_s(k);
    if (phase_of(ev) == Phase::pause && ev >= opt_.pause_at_s + opt_.pause_grace_ms * 1e-3) {
      ++pause_commands_;
      bool nonzero = false;
      for (std::int16_t v : c.dac) nonzero = nonzero || v != 0;
      if (nonzero) ++pause_nonzero_commands_;
      if (c.flags & primap::bus::kCommandEnable) ++pause_enabled_commands_;
    }
    if (first_command_tick_ < 0) first_command_tick_ = k;
  }

  void flush_outbox() {
    for (std::size_t i = 0; i < bank_.outbox_size(); ++i) {
      const primap::bus::BusResult r = bus_->write(bank_.outbox()[i]);
      if (r == primap::bus::BusResult::ok) {
        ++frames_sent_;
      } else {
        ++bus_write_errors_;
      }
    }
    bank_.clear_outbox();
  }

  void drain_lcm() {
    if (!listening_) return;
    for (int n = 0; n < 64; ++n) {
      if (lcm_.handleTimeout(0) <= 0) break;
    }
  }

  /// The ring slot of tick k if it is still held.
  TickRecord* slot(std::int64_t k) noexcept {
    if (k < 0) return nullptr;
    TickRecord& r = ring_[static_cast<std::size_t>(k) % kRing];
    return r.tick == k ? &r : nullptr;
  }

  std::int64_t tick_of(std::int64_t utime_us) const noexcept {
    const double dt = static_cast<double>(utime_us * 1000 - t0_ns_);
    return static_cast<std::int64_t>(std::llround(dt / static_cast<double>(period_ns_)));
  }

  void match(std::int64_t k, double alpha_d, double beta_d) {
    TickRecord* r = slot(k);
    if (r == nullptr) {
      ++commands_unmatched_;
      return;
    }
    r->has_command = true;
    r->alpha_d = alpha_d;
    r->beta_d = beta_d;
    const Phase ph = phase_of(event_s(k));
    overall_.add(alpha_d, beta_d, r->alpha_true, r->beta_true, r->alpha_meas, r->beta_meas);
    if (ph == Phase::before_pause)
      before_.add(alpha_d, beta_d, r->alpha_true, r->beta_true, r->alpha_meas, r->beta_meas);
    if (ph == Phase::pause)
      during_.add(alpha_d, beta_d, r->alpha_true, r->beta_true, r->alpha_meas, r->beta_meas);
    if (ph == Phase::after_pause)
      after_.add(alpha_d, beta_d, r->alpha_true, r->beta_true, r->alpha_meas, r->beta_meas);
    ++commands_matched_;
  }

  void on_status(const lcm::ReceiveBuffer*, const std::string&, const primap_lcm::rt_status_t* m) {
    ++status_messages_;
    if (!std::isfinite(m->alpha_d) || !std::isfinite(m->beta_d)) return;
    if (m->command_seq < 0) return;  // no command in force yet
    match(tick_of(m->utime), m->alpha_d, m->beta_d);
  }

  void on_command(const lcm::ReceiveBuffer*, const std::string&,
                  const primap_lcm::pointing_command_t* m) {
    ++status_messages_;
    if (!std::isfinite(m->alpha_d) || !std::isfinite(m->beta_d)) return;
    // Held from its utime on: fill every tick from there to now that has no command yet.
    const std::int64_t from = std::max<std::int64_t>(tick_of(m->utime), last_held_tick_ + 1);
    const std::int64_t now_k = tick_of(monotonic_ns() / 1000);
    for (std::int64_t k = from; k <= now_k; ++k) match(k, m->alpha_d, m->beta_d);
    last_held_tick_ = std::max(last_held_tick_, now_k);
  }

  void account_drive(const std::array<std::int16_t, 6>& d) noexcept {
    if (first_command_tick_ < 0) return;
    for (int i = 0; i < 6; ++i) strut_input_[i].add(100.0 * d[i] / 32767.0);
  }

  void track_stroke() noexcept {
    max_dl_ = std::max(max_dl_, plant_.strut_displacements().cwiseAbs().maxCoeff());
  }

  /// Keeps a finished tick for the CSV (capacity reserved up front; beyond it rows are counted).
  void keep_csv_row(const TickRecord& r) noexcept {
    if (r.tick < 0 || !r.has_command) return;
    if (csv_rows_.size() < csv_rows_.capacity()) {
      csv_rows_.push_back(r);
    } else {
      ++csv_rows_dropped_;
    }
  }

  /// One CSV row: primap-experiment's columns (t_s from the first row, angles [urad], strut
  /// inputs = 100 x driven counts / 32767 [percent]), then the true pointing and whether the
  /// PSD sample of the tick was published.
  void write_csv_row(const TickRecord& r, std::int64_t first_tick) const {
    const double t = static_cast<double>(r.tick - first_tick) / opt_.rate_hz;
    std::fprintf(csv_, "%.6f,%.4f,%.4f,%.4f,%.4f", t, r.alpha_d * kUrad, r.beta_d * kUrad,
                 r.alpha_meas * kUrad, r.beta_meas * kUrad);
    for (std::int16_t v : r.drive) std::fprintf(csv_, ",%.4f", 100.0 * v / 32767.0);
    std::fprintf(csv_, ",%.4f,%.4f,%d\n", r.alpha_true * kUrad, r.beta_true * kUrad,
                 r.published ? 1 : 0);
  }

  void flush_csv_all() {
    if (csv_ == nullptr) return;
    for (std::int64_t k = std::max<std::int64_t>(0, ticks_ - kCsvDelay); k < ticks_; ++k) {
      if (TickRecord* r = slot(k)) keep_csv_row(*r);
    }
    std::fprintf(csv_,
                 "t_s,alpha_d_urad,beta_d_urad,alpha_urad,beta_urad,input1_pct,input2_pct,input3_"
                 "pct,input4_pct,"
                 "input5_pct,input6_pct,alpha_true_urad,beta_true_urad,psd_published\n");
    const std::int64_t first = csv_rows_.empty() ? 0 : csv_rows_.front().tick;
    for (const TickRecord& r : csv_rows_) write_csv_row(r, first);
    if (std::fflush(csv_) != 0) throw std::runtime_error(opt_.csv + ": write failed");
    if (csv_rows_dropped_ > 0) {
      std::fprintf(stderr,
                   "primap-hexapod-sim: --csv kept the first %zu rows (%.0f s), %llu later rows "
                   "dropped (--csv-max-s)\n",
                   csv_rows_.size(), opt_.csv_max_s, ull(csv_rows_dropped_));
    }
  }

  Json summary() const {
    const primap::bus::AmplifierBankStats& s = bank_.stats();
    Json j;
    j["program"] = "primap-hexapod-sim";
    j["bus"] = opt_.bus;
    j["rate_hz"] = opt_.rate_hz;
    j["ticks"] = ticks_;
    j["simulated_s"] = static_cast<double>(ticks_ - 1) / opt_.rate_hz;
    j["frames_received"] = s.frames_received;
    j["frames_sent"] = frames_sent_;
    j["commands_applied"] = s.commands_applied;
    j["enabled_commands"] = s.enabled_commands;
    j["safe_commands"] = s.safe_commands;
    j["commands_rejected"] = s.commands_rejected;
    j["commands_ignored_faulted"] = s.commands_ignored_faulted;
    j["unmatched_halves"] = s.unmatched_halves;
    j["sequence_gaps"] = s.sequence_gaps;
    j["sequences_missed"] = s.sequences_missed;
    j["sequence_repeats"] = s.sequence_repeats;
    j["watchdog_trips"] = s.watchdog_trips;
    // Over the trips: last accepted command -> zero output, on the amplifiers' clock [ms].
    j["max_silence_to_zero_ms"] = s.max_silence_to_zero_ns >= 0
                                      ? Json(static_cast<double>(s.max_silence_to_zero_ns) * 1e-6)
                                      : Json(nullptr);
    // Peak |DAC| over the first 100 ms after the first ENABLE command [% of full scale].
    j["startup_peak_dac_pct"] =
        s.startup_peak_counts >= 0 ? Json(100.0 * s.startup_peak_counts / 32767.0) : Json(nullptr);
    j["amplifiers"] = {
        {"watchdog_ms", opt_.watchdog_ms},
        {"on_command_loss", opt_.on_command_loss},
        {"ramp_ms", opt_.ramp_ms},
        {"failed_strut", opt_.fail_strut > 0 ? Json(opt_.fail_strut) : Json(nullptr)},
        {"fail_at_s", opt_.fail_strut > 0 ? Json(opt_.fail_at_s) : Json(nullptr)},
        // [us] CLOCK_MONOTONIC of the failure (null: none happened), to line it up
        // with the daemon's telemetry and --log-file (utime_us, the same clock)
        {"fail_utime_us", fail_ns_ >= 0 ? Json(fail_ns_ / 1000) : Json(nullptr)},
        {"muted_amplifier", opt_.mute_strut > 0 ? Json(opt_.mute_strut) : Json(nullptr)},
        {"mute_at_s", opt_.mute_strut > 0 ? Json(opt_.mute_at_s) : Json(nullptr)}};
    // The fault-injection clock: its origin [s after the first tick] (null: not reached).
    j["events"] = {{"from", opt_.events_from},
                   {"origin_s", event_origin_k_ >= 0
                                    ? Json(static_cast<double>(event_origin_k_) / opt_.rate_hz)
                                    : Json(nullptr)}};
    {
      Json peak = Json::array(), last = Json::array(), limit = Json::array();
      for (int i = 0; i < 6; ++i) {
        peak.push_back(bank_.channel(i).winding_peak_c);
        last.push_back(bank_.channel(i).winding_c);
        limit.push_back(bank_.channel(i).current_limit);
      }
      j["thermal"] = {{"hot_strut", opt_.hot_strut > 0 ? Json(opt_.hot_strut) : Json(nullptr)},
                      {"hot_ambient_c", opt_.hot_ambient_c},
                      {"hot_heat_sink_factor", opt_.hot_heat_sink_factor},
                      {"ambient_c", opt_.ambient_c},
                      {"warning_c", primap::ThermalProtection{}.warning_c},
                      {"strut_temperature_peak_c", peak},
                      {"strut_temperature_final_c", last},
                      {"current_limit_counts", limit},
                      {"thermal_sent", s.thermal_sent},
                      {"derated_ticks", s.derated_ticks},
                      {"overtemperature_trips", s.overtemperature_trips}};
    }
    j["fault_clears"] = s.fault_clears;
    j["emergencies_received"] = s.emergencies_received;
    j["emergencies_sent"] = s.emergencies_sent;
    j["status_sent"] = s.status_sent;
    j["other_frames"] = s.other_frames;
    j["bus_write_errors"] = bus_write_errors_;
    j["bus_read_errors"] = bus_read_errors_;
    j["bus_kernel_drops"] = bus_->stats().rx_kernel_drops;
    const primap::bus::StrutCommand& c = bank_.last_command();
    j["last_dac"] = c.dac;
    j["last_command"] = {
        {"received", bank_.has_command()},
        {"sequence", c.sequence},
        {"enable", (c.flags & primap::bus::kCommandEnable) != 0},
        {"clear_fault", (c.flags & primap::bus::kCommandClearFault) != 0},
        {"classic", bank_.last_command_classic()},
        {"age_ms", bank_.has_command()
                       ? Json(static_cast<double>(monotonic_ns() - bank_.last_command_ns()) * 1e-6)
                       : Json(nullptr)}};
    j["drive_counts"] = bank_.drive_counts();
    Json faults = Json::array();
    for (int i = 0; i < 6; ++i) faults.push_back(bank_.channel(i).faults);
    j["amplifier_faults"] = faults;
    j["any_faulted"] = bank_.any_faulted();
    Json rms = Json::array();
    Json peak = Json::array();
    for (const RmsAccumulator& r : strut_input_) {
      rms.push_back(rms_or_null(r));
      peak.push_back(peak_or_null(r));
    }
    j["strut_input_rms_pct"] = rms;
    j["strut_input_peak_pct"] = peak;
    {
      // The true rig (docs/calibration.md): what a calibration should find, M Jm_true diag(g).
      const primap::TrueRig& rig = plant_.true_rig();
      const primap::ModelErrorSpec& me = opt_.model_error;
      Json rows = Json::array();
      for (int i = 0; i < 2; ++i) {
        Json r = Json::array();
        for (int k = 0; k < 6; ++k) r.push_back(rig.effective_pointing_rows()(i, k));
        rows.push_back(r);
      }
      j["model_error"] = {{"geometry_mm", me.geometry_mm},
                          {"gain_pct", me.gain_pct},
                          {"psd_rotation_mrad", me.psd_rotation_mrad},
                          {"psd_scale_pct", me.psd_scale_pct},
                          {"seed", me.seed},
                          {"psd_rotation_rad", rig.error().psd_rotation_rad},
                          {"effective_pointing_rows", rows}};
    }
    j["max_strut_displacement_m"] = max_dl_;
    j["within_stroke"] = max_dl_ <= plant_.parameters().actuator.stroke_m;
    const bool woke = wake_.count() > 0;
    j["timing"] = {{"late_wakeups", late_wakeups_},
                   {"skipped_ticks", skipped_ticks_},
                   {"wake_latency_min_us", woke ? Json(wake_min_us_) : Json(nullptr)},
                   {"wake_latency_avg_us",
                    woke ? Json(wake_sum_us_ / static_cast<double>(wake_.count())) : Json(nullptr)},
                   {"wake_latency_max_us", woke ? Json(wake_.peak()) : Json(nullptr)}};
    j["psd"] = {{"channel", opt_.psd_channel},
                {"published", psd_published_},
                {"publish_errors", psd_publish_errors_},
                {"paused_ticks", psd_paused_}};
    j["pause"] = {{"at_s", opt_.pause_at_s},
                  {"for_s", opt_.pause_for_s},
                  {"grace_ms", opt_.pause_grace_ms},
                  {"commands", pause_commands_},
                  {"nonzero_commands", pause_nonzero_commands_},
                  {"enabled_commands", pause_enabled_commands_}};
    Json tracking = {{"source", opt_.command_channel.empty() ? "status:" + opt_.status_channel
                                                             : "command:" + opt_.command_channel},
                     {"messages", status_messages_},
                     {"matched", commands_matched_},
                     {"unmatched", commands_unmatched_}};
    tracking.update(overall_.to_json());
    tracking["before_pause"] = before_.to_json();
    tracking["during_pause"] = during_.to_json();
    tracking["after_pause"] = after_.to_json();
    j["tracking"] = tracking;
    return j;
  }

  void print_summary() const {
    const primap::bus::AmplifierBankStats& s = bank_.stats();
    std::printf("primap-hexapod-sim: %lld ticks at %.0f Hz (%.2f s) on %s\n",
                static_cast<long long>(ticks_), opt_.rate_hz,
                static_cast<double>(ticks_ - 1) / opt_.rate_hz, opt_.bus.c_str());
    std::printf(
        "  bus: frames_received %llu, commands_applied %llu (enabled %llu, safe %llu), rejected "
        "%llu, "
        "frames_sent %llu, write_errors %llu\n",
        ull(s.frames_received), ull(s.commands_applied), ull(s.enabled_commands),
        ull(s.safe_commands), ull(s.commands_rejected), ull(frames_sent_), ull(bus_write_errors_));
    std::printf(
        "  sequence_gaps %llu (missed %llu, repeats %llu), watchdog_trips %llu, emergencies sent "
        "%llu "
        "received %llu, fault_clears %llu\n",
        ull(s.sequence_gaps), ull(s.sequences_missed), ull(s.sequence_repeats),
        ull(s.watchdog_trips), ull(s.emergencies_sent), ull(s.emergencies_received),
        ull(s.fault_clears));
    const primap::bus::StrutCommand& c = bank_.last_command();
    std::printf("  last_dac [%d %d %d %d %d %d] (sequence %u, %s)\n", c.dac[0], c.dac[1], c.dac[2],
                c.dac[3], c.dac[4], c.dac[5], static_cast<unsigned>(c.sequence),
                !bank_.has_command()                      ? "no command received"
                : (c.flags & primap::bus::kCommandEnable) ? "enabled"
                                                          : "safe");
    std::printf(
        "  psd: published %llu on %s, paused %llu ticks; late wake-ups %llu, skipped ticks %llu, "
        "wake latency max %.1f us\n",
        ull(psd_published_), opt_.psd_channel.c_str(), ull(psd_paused_), ull(late_wakeups_),
        ull(skipped_ticks_), wake_.peak());
    if (overall_.alpha_true.count() > 0) {
      std::printf(
          "  tracking RMS error vs command (%llu samples): PSD reading alpha %.2f, beta %.2f urad; "
          "true pointing alpha %.2f, beta %.2f urad\n",
          ull(overall_.alpha_true.count()), overall_.alpha_meas.rms(), overall_.beta_meas.rms(),
          overall_.alpha_true.rms(), overall_.beta_true.rms());
    } else {
      std::printf("  tracking: command unknown (no messages on %s)\n",
                  opt_.command_channel.empty() ? opt_.status_channel.c_str()
                                               : opt_.command_channel.c_str());
    }
    std::printf("  strut input RMS [%%]:");
    for (const RmsAccumulator& r : strut_input_) std::printf(" %.2f", r.rms());
    std::printf("; max strut displacement %.1f um\n", max_dl_ * 1e6);
    if (opt_.pause_at_s >= 0.0) {
      std::printf("  psd pause %.2f s from %.2f s: %llu commands judged, %llu nonzero\n",
                  opt_.pause_for_s, opt_.pause_at_s, ull(pause_commands_),
                  ull(pause_nonzero_commands_));
    }
    std::fflush(stdout);
  }

  static unsigned long long ull(std::uint64_t v) noexcept {
    return static_cast<unsigned long long>(v);
  }

  Options opt_;
  std::int64_t period_ns_;
  primap::HexapodPlant plant_;
  primap::bus::AmplifierBank bank_;
  std::unique_ptr<primap::bus::Bus> bus_;
  lcm::LCM lcm_;
  std::FILE* csv_ = nullptr;
  bool listening_ = true;
  bool failed_ = false;        // --fail-strut applied
  std::int64_t fail_ns_ = -1;  // [ns] CLOCK_MONOTONIC tick of the failure (-1: none)
  bool muted_ = false;         // --mute-amplifier applied
  std::vector<TickRecord> ring_;
  std::vector<TickRecord> csv_rows_;
  std::uint64_t csv_rows_dropped_ = 0;
  std::int64_t t0_ns_ = 0;
  std::int64_t ticks_ = 0;
  std::int64_t psd_seq_ = 0;
  std::int64_t first_command_tick_ = -1;
  std::int64_t event_origin_k_ = -1;  // tick of --events-from's origin (-1: not yet)
  std::int64_t last_held_tick_ = -1;
  std::uint64_t psd_published_ = 0, psd_publish_errors_ = 0, psd_paused_ = 0;
  std::uint64_t frames_sent_ = 0, bus_write_errors_ = 0, bus_read_errors_ = 0;
  std::uint64_t late_wakeups_ = 0, skipped_ticks_ = 0;
  std::uint64_t pause_commands_ = 0, pause_nonzero_commands_ = 0, pause_enabled_commands_ = 0;
  std::uint64_t status_messages_ = 0, commands_matched_ = 0, commands_unmatched_ = 0;
  RmsAccumulator wake_;  ///< [us] wake-up lateness (count and peak used)
  double wake_min_us_ = 1e300;
  double wake_sum_us_ = 0.0;
  std::array<RmsAccumulator, 6> strut_input_{};
  double max_dl_ = 0.0;
  TrackingStats overall_, before_, during_, after_;
};

void setup_realtime(const Options& o) {
  // The programs' one real-time set-up (primap_support/rt_setup.hpp), applied to this thread.
  if (o.mlock) {
    const primap::support::MemoryLockReport mem = primap::support::lock_process_memory(0);
    if (!mem.locked) {
      std::fprintf(stderr,
                   "primap-hexapod-sim: warning: mlockall failed: %s (continuing unlocked)\n",
                   std::strerror(mem.lock_errno));
    }
  }
  primap::support::RtThreadOptions rt;
  rt.fifo = o.priority > 0;
  rt.priority = o.priority;
  rt.cpu = o.cpu;
  const primap::support::CurrentThreadReport rep =
      primap::support::make_current_thread_realtime(rt);
  if (rep.affinity_errno != 0) {
    throw std::runtime_error("--cpu " + std::to_string(o.cpu) +
                             ": sched_setaffinity failed: " + std::strerror(rep.affinity_errno));
  }
  if (rep.fifo_errno != 0) {
    std::fprintf(
        stderr,
        "primap-hexapod-sim: warning: SCHED_FIFO priority %d refused: %s (running with normal "
        "scheduling)\n",
        o.priority, std::strerror(rep.fifo_errno));
  }
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  try {
    opt = parse_options(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "primap-hexapod-sim: %s\n", e.what());
    return 2;
  }
  try {
    primap::support::install_stop_handlers();
    // Real time first: threads created later (liblcm's receive thread, created at subscribe)
    // inherit the policy, so every thread of the simulator runs at --priority.
    setup_realtime(opt);
    Simulator sim(opt);
    sim.run();
    sim.report();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "primap-hexapod-sim: %s\n", e.what());
    return 1;
  }
  return 0;
}
