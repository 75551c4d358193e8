/// \file config.cpp
/// Flag and config-file parsing for primap-rt-loop on CLI11 (see config.hpp).

#include "config.hpp"

#include <sched.h>
#include <sys/stat.h>

#include <CLI/CLI.hpp>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <sstream>
#include <system_error>
#include <utility>

#include "primap/control/experiment_weights.hpp"
#include "primap_bus/transport.hpp"
#include "primap_support/cli.hpp"
#include "primap_support/spec.hpp"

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

namespace cli = primap::support::cli;

constexpr double kMaxAngleUrad = 5000.0;  // PSD range +/- 5 mrad (messages.hpp MessageLimits)

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return {};
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

// ---- value checks beyond numbers (each returns "" or "'VALUE': PROBLEM") -----------------------

std::string bus_problem(const std::string& v) {
  try {
    (void)parse_bus_spec(v);
  } catch (const invalid_argument& e) {
    return cli::bad_value(v, e.what());
  }
  return "";
}

std::string lcm_url_problem(const std::string& v) {
  const auto p = v.find("://");
  if (p == std::string::npos || p == 0) {
    return cli::bad_value(v,
                          "not an LCM URL; expected PROVIDER://NETWORK?OPTIONS, e.g. "
                          "udpm://239.255.76.67:7667?ttl=0");
  }
  return "";
}

std::string channel_problem(const std::string& v) {
  if (v.empty() || v.size() > 63)
    return cli::bad_value(v, "an LCM channel name must have 1 to 63 characters");
  for (const char c : v) {
    if (c <= ' ' || c > '~')
      return cli::bad_value(v, "an LCM channel name must be printable ASCII without spaces");
  }
  return "";
}

/// --cpu: an integer -1 .. CPU_SETSIZE - 1 naming a CPU of the process's affinity mask.
CLI::Validator cpu_validator() {
  return CLI::Validator(
      [](std::string& v) -> std::string {
        long long n = 0;
        std::string problem = cli::integer_problem(v, -1, CPU_SETSIZE - 1, "", &n);
        if (!problem.empty()) return problem;
        v = std::to_string(n);
        if (n < 0) return "";
        cpu_set_t set;
        CPU_ZERO(&set);
        if (sched_getaffinity(0, sizeof set, &set) == 0 && !CPU_ISSET(static_cast<int>(n), &set)) {
          std::string avail;
          for (int i = 0; i < CPU_SETSIZE; ++i) {
            if (CPU_ISSET(i, &set)) avail += (avail.empty() ? "" : ",") + std::to_string(i);
          }
          return cli::bad_value(v, "CPU " + v + " is not available to this process; allowed: " +
                                       avail + " or -1 (no affinity)");
        }
        return "";
      },
      "");
}

/// --config: a readable regular file.
std::string config_file_problem(const std::string& v) {
  if (v.empty()) return cli::bad_value(v, "empty file name");
  struct stat st {};
  if (::stat(v.c_str(), &st) != 0) {
    return cli::bad_value(
        v, "cannot read: " + std::error_code(errno, std::generic_category()).message());
  }
  if (!S_ISREG(st.st_mode)) return cli::bad_value(v, "cannot read: not a regular file");
  std::ifstream in(v);
  if (!in)
    return cli::bad_value(
        v, "cannot read: " + std::error_code(errno, std::generic_category()).message());
  return "";
}

// ---- the config file ---------------------------------------------------------------------------

/// Reads `--config FILE` for CLI11: CLI11's own reader (CLI::ConfigBase: `key = value`, `#`
/// comments, quotes around a value removed) applied line by line, so that a problem names
/// FILE:LINE, with every key checked against the options and every value against its option's
/// validator before CLI11 applies it. Values are taken whole (no implicit arrays: a weight list
/// `1,2,1,2,1,2` stays one value). CLI11 skips the items whose option the command line gave:
/// flags override the file.
class ConfigFileReader : public CLI::ConfigBase {
 public:
  explicit ConfigFileReader(CLI::App& app) : app_(app) {
    arrayBounds('[', ']');
    arrayDelimiter(';');  // anything but ',' turns off CLI11's implicit comma and space arrays
  }

  std::vector<CLI::ConfigItem> from_config(std::istream& in) const override {
    const std::string path = app_.get_config_ptr()->as<std::string>();
    std::vector<CLI::ConfigItem> out;
    std::string line;
    int number = 0;
    while (std::getline(in, line)) {
      ++number;
      const std::string at = path + ":" + std::to_string(number) + ": ";
      const std::string text = trim(line);
      if (text.empty() || text.front() == '#') continue;
      if (text.find('=') == std::string::npos) {
        throw invalid_argument(at + "'" + text + "': expected 'key = value'");
      }
      std::istringstream one(line);
      std::vector<CLI::ConfigItem> parsed = CLI::ConfigBase::from_config(one);
      if (parsed.size() != 1 || !parsed[0].parents.empty() || parsed[0].inputs.size() != 1) {
        throw invalid_argument(at + "'" + text + "': expected 'key = value' with one value");
      }
      CLI::ConfigItem& item = parsed[0];
      if (item.name == "config" || item.name == "help") {
        throw invalid_argument(at + "key '" + item.name + "' is only allowed on the command line");
      }
      CLI::Option* opt = app_.get_option_no_throw("--" + item.name);
      if (opt == nullptr || !opt->get_configurable()) {
        throw invalid_argument(at + "unknown key '" + item.name +
                               "' (keys are the long options of --help)");
      }
      std::string value = item.inputs[0];
      const std::string problem = (*opt->get_validator())(value);
      if (!problem.empty()) throw invalid_argument(at + item.name + ": " + problem);
      out.push_back(std::move(item));
    }
    return out;
  }

 private:
  CLI::App& app_;
};

// ---- the options -------------------------------------------------------------------------------

/// Values kept as text by CLI11 and converted after parsing.
struct TextValues {
  std::string bus_format = "fd";
  std::string weights = "Wa";
  std::string command = "spiral";
  std::string inject_write_errors;
  std::string stall_publisher;
  std::string on_strut_failure = "reconfigure";
  std::string thermal_reweighting = "off";
  std::string timing_fallback = "on";
};

void define_options(CLI::App& app, DaemonConfig& c, TextValues& t) {
  app.description(
      "Hard-real-time pointing loop of the prioritized-manipulation hexapod: PSD samples arrive\n"
      "over LCM, six strut commands leave over the amplifier bus (docs/can-protocol.md) at\n"
      "--rate Hz from a SCHED_FIFO thread with locked memory. Stops on SIGINT/SIGTERM or after\n"
      "--duration, commands zero current on every strut, prints a summary and exits 0.\n"
      "Exit status: 0 ok, 1 runtime failure (bus, LCM, permissions), 2 bad configuration,\n"
      "3 --calibrate refused its estimate or aborted the excitation (docs/calibration.md).\n"
      "A config file takes the same keys without '--' ('rate = 1000'); flags override it.");
  app.get_formatter()->column_width(36);
  cli::add_help_flag(app, "this text");
  app.set_config("--config", "",
                 "read 'key = value' lines ('#' comments) with the keys below; flags override them")
      ->type_name("FILE")
      ->transform(cli::validator(config_file_problem));
  app.config_formatter(std::make_shared<ConfigFileReader>(app));
  // Every later option: shows its default in --help, the last of repeated flags wins.
  app.option_defaults()->always_capture_default()->multi_option_policy(
      CLI::MultiOptionPolicy::TakeLast);

  const auto number = [](double lo, double hi, const char* unit) {
    return cli::number_in(lo, hi, unit);
  };
  const auto integer = [](long long lo, long long hi, const char* unit) {
    return cli::integer_in(lo, hi, unit);
  };
  const auto channel = cli::validator(channel_problem);
  const auto path = cli::non_empty("file name");

  app.add_option("--bus", c.bus, "amplifier bus: socketcan:IFACE or udp:PORT (required)")
      ->type_name("SPEC")
      ->transform(cli::validator(bus_problem));
  app.add_option("--bus-format", t.bus_format,
                 "command frames: one CAN FD frame (fd) or the classic pair A+B")
      ->type_name("fd|classic")
      ->transform(cli::one_of({"fd", "classic"}, "bus format"));
  app.add_option("--lcm-url", c.lcm_url, "LCM provider URL")
      ->type_name("URL")
      ->transform(cli::validator(lcm_url_problem));
  app.add_option("--psd-channel", c.psd_channel, "LCM channel of PSD samples")
      ->type_name("NAME")
      ->transform(channel);
  app.add_option("--command-channel", c.command_channel, "LCM channel of pointing commands")
      ->type_name("NAME")
      ->transform(channel);
  app.add_option("--status-channel", c.status_channel, "LCM channel of the daemon's telemetry")
      ->type_name("NAME")
      ->transform(channel);
  app.add_option("--rate", c.rate_hz, "loop rate [Hz], 10 .. 20000")
      ->type_name("HZ")
      ->transform(number(10, 20000, "[Hz]"));
  app.add_option("--priority", c.priority, "SCHED_FIFO priority of the real-time thread, 1 .. 99")
      ->type_name("N")
      ->transform(integer(1, 99, ""));
  app.add_option(
         "--rx-priority", c.rx_priority,
         "SCHED_FIFO priority of the LCM receive thread (PSD samples, commands), 0 .. 98 and below "
         "--priority; 0 = normal scheduling (default: --priority minus 10, i.e. 70)")
      ->type_name("N")
      ->default_str("")
      ->transform(integer(0, 98, ""));
  app.add_option("--cpu", c.cpu, "pin the real-time thread to CPU N; -1 = no affinity")
      ->type_name("N")
      ->transform(cpu_validator());
  app.add_flag("--allow-degraded", c.allow_degraded,
               "run without SCHED_FIFO or locked memory when not permitted (default: refuse)")
      ->transform(cli::boolean());
  app.add_option("--warmup-s", c.warmup_s,
                 "warm-up before steady-state statistics and the allocation probe [s], 0 .. 60")
      ->type_name("SECONDS")
      ->transform(number(0, 60, "[s]"));
  app.add_option("--weights", t.weights,
                 "diagonal of W1: Wa = I, Wb = diag(2,1,2,1,2,1), Wc = diag(1,2,1,2,1,2), or six "
                 "positive numbers")
      ->type_name("Wa|Wb|Wc|w1,...,w6")
      ->transform(cli::validator([](const std::string& v) -> std::string {
        try {
          (void)parse_weights(v);
        } catch (const invalid_argument& e) {
          return e.what();
        }
        return "";
      }));
  app.add_option(
         "--compensator", c.compensator,
         "pointing-loop compensators: default (30 Hz crossover, for 1 kHz and up) or low-rate "
         "(2.5 Hz, for 100 .. 500 Hz; design.hpp)")
      ->type_name("NAME")
      ->transform(cli::one_of(compensator_names(), "compensator"));
  app.add_option("--levels", c.levels,
                 "priority levels of the mapping: 2 = alpha, beta > W1 (the paper's), 3 = alpha, "
                 "beta > tx, ty held at 0 (the image plane) > W1 (docs/rt-loop.md, \"Levels\")")
      ->type_name("2|3")
      ->transform(integer(2, 3, ""));
  app.add_option(
         "--command", t.command,
         "pointing command: internal spiral, hold, step generator, or the LCM command channel")
      ->type_name("spiral|hold|step|lcm")
      ->transform(cli::one_of({"spiral", "hold", "step", "lcm"}, "command source"));
  app.add_option("--spiral-amplitude-urad", c.spiral_amplitude_urad,
                 "spiral radius at its end [urad], 0 .. 5000")
      ->type_name("A")
      ->transform(number(0, kMaxAngleUrad, "[urad]"));
  app.add_option("--spiral-turns", c.spiral_turns, "spiral revolutions, 0 .. 1000")
      ->type_name("N")
      ->transform(number(0, 1000, ""));
  app.add_option("--spiral-duration-s", c.spiral_duration_s, "spiral duration [s], 0.001 .. 1e6")
      ->type_name("T")
      ->transform(number(0.001, 1e6, "[s]"));
  app.add_option("--hold-alpha-urad", c.hold_alpha_urad,
                 "hold point (and step start) alpha [urad], +/-5000")
      ->type_name("A")
      ->transform(number(-kMaxAngleUrad, kMaxAngleUrad, "[urad]"));
  app.add_option("--hold-beta-urad", c.hold_beta_urad,
                 "hold point (and step start) beta [urad], +/-5000")
      ->type_name("B")
      ->transform(number(-kMaxAngleUrad, kMaxAngleUrad, "[urad]"));
  app.add_option("--step-alpha-urad", c.step_alpha_urad, "step target alpha [urad], +/-5000")
      ->type_name("A")
      ->transform(number(-kMaxAngleUrad, kMaxAngleUrad, "[urad]"));
  app.add_option("--step-beta-urad", c.step_beta_urad, "step target beta [urad], +/-5000")
      ->type_name("B")
      ->transform(number(-kMaxAngleUrad, kMaxAngleUrad, "[urad]"));
  app.add_option("--step-time-s", c.step_time_s, "step instant after the loop closes [s], 0 .. 1e6")
      ->type_name("T")
      ->transform(number(0, 1e6, "[s]"));
  app.add_option(
         "--keep-state-within-ms", c.keep_state_within_ms,
         "ride through a PSD outage this long: hold the last output, states kept; longer -> safe, "
         "re-engage from the measured state [ms], 0 .. 100, 0 = safe at once")
      ->type_name("MS")
      ->transform(number(0, 100, "[ms]"));
  app.add_option("--stale-after-us", c.stale_after_us,
                 "a PSD sample older than this is stale [us], 1 .. 50000")
      ->type_name("US")
      ->transform(integer(1, 50000, "[us]"));
  app.add_option(
         "--status-polls", c.status_polls,
         "amplifier status frames requested per cycle, round robin, 0 .. 6 (classic: 0 .. 1); "
         "default 2 (classic 1); 0: no liveness check")
      ->type_name("N")
      ->transform(integer(0, kAmplifierCount, ""));
  app.add_option(
         "--amplifier-silence-ms", c.amplifier_silence_ms,
         "an amplifier that leaves a status poll unanswered this long while others answer is "
         "silent -> safe output [ms], 0.2 .. 50")
      ->type_name("MS")
      ->transform(number(0.2, 50, "[ms]"));
  app.add_option("--max-write-failures", c.max_write_failures,
                 "consecutive failed bus writes that make the loop safe, 1 .. 1000")
      ->type_name("N")
      ->transform(integer(1, 1000, ""));
  app.add_option("--on-strut-failure", t.on_strut_failure,
                 "an amplifier failed for good (overcurrent, overtemperature, supply) or silent "
                 "while the others "
                 "answer: reconfigure = lock its strut, clear the others, continue on five struts; "
                 "safe = zero "
                 "current on all until restart")
      ->type_name("reconfigure|safe")
      ->transform(cli::one_of({"reconfigure", "safe"}, "strut-failure action"));
  app.add_option(
         "--silence-lock-ms", c.silence_lock_ms,
         "with reconfigure: an amplifier silent this long while the others answer has its strut "
         "locked (the loop is safe meanwhile) [ms], 2 .. 1000")
      ->type_name("MS")
      ->transform(number(2, 1000, "[ms]"));
  app.add_option(
         "--timing-fallback", t.timing_fallback,
         "with --compensator default: when the closed cycles' mean extra delay (late wake-ups, "
         "old samples) exceeds 0.3 periods, swap bumplessly to the low-rate compensators, back "
         "after 2 s below 0.1 (docs/rt-loop.md, \"Timing fallback\")")
      ->type_name("on|off")
      ->transform(cli::one_of({"on", "off"}, "timing fallback"));
  app.add_option(
         "--thermal-reweighting", t.thermal_reweighting,
         "thermal re-weighting: a supervisor maps the amplifiers' reported coil temperatures to W1 "
         "(times --weights) and the loop blends the new gains in, pointing exact (docs/rt-loop.md)")
      ->type_name("on|off")
      ->transform(cli::one_of({"on", "off"}, "thermal re-weighting"));
  app.add_option("--thermal-rate", c.thermal_rate_hz, "thermal supervisor rate [Hz], 0.1 .. 10")
      ->type_name("HZ")
      ->transform(number(0.1, 10, "[Hz]"));
  app.add_option("--thermal-transition-ms", c.thermal_transition_ms,
                 "each new thermal weighting is blended in over this long [ms], 0.5 .. 10000")
      ->type_name("MS")
      ->transform(number(0.5, 10000, "[ms]"));
  app.add_option("--thermal-knee-c", c.thermal_knee_c,
                 "thermal law: weights grow above this winding temperature [C]")
      ->type_name("C")
      ->transform(number(-50, 300, "[C]"));
  app.add_option("--thermal-full-c", c.thermal_full_c,
                 "thermal law: weight 1 + gain at this temperature [C] (> knee)")
      ->type_name("C")
      ->transform(number(-50, 300, "[C]"));
  app.add_option("--thermal-gain", c.thermal_gain,
                 "thermal law: weight rise from knee to full, 0.01 .. 100")
      ->type_name("G")
      ->transform(number(0.01, 100, ""));
  app.add_option("--thermal-max-weight", c.thermal_max_weight,
                 "thermal law: largest weight, 1 .. 1000")
      ->type_name("W")
      ->transform(number(1, 1000, ""));
  app.add_option("--thermal-max-rate-per-s", c.thermal_max_rate_per_s,
                 "thermal law: largest change of a weight per second [1/s], 0.001 .. 100")
      ->type_name("R")
      ->transform(number(0.001, 100, "[1/s]"));
  app.add_option("--min-phase-margin-deg", c.min_phase_margin_deg,
                 "start-up loop check: refuse a design with less phase margin [deg], 0 .. 90")
      ->type_name("DEG")
      ->transform(number(0, 90, "[deg]"));
  app.add_option("--min-gain-margin-db", c.min_gain_margin_db,
                 "start-up loop check: refuse a design with less gain margin [dB], 0 .. 40")
      ->type_name("DB")
      ->transform(number(0, 40, "[dB]"));
  app.add_option("--loop-delay-samples", c.loop_delay_samples,
                 "the loop delay the start-up check assumes [samples], 1 .. 8")
      ->type_name("N")
      ->transform(integer(1, 8, "[samples]"));
  app.add_option(
         "--max-command-urad", c.max_command_urad,
         "largest commanded |alpha|, |beta| [urad], 1 .. 5000; default: what the DAC can reach")
      ->type_name("U")
      ->transform(number(1, 5000, "[urad]"));
  app.add_option("--max-slew-urad-per-s", c.max_slew_urad_per_s,
                 "the command in force moves at most this fast [urad/s], 1 .. 10000000")
      ->type_name("U")
      ->transform(number(1, 1e7, "[urad/s]"));
  app.add_option(
         "--stall-publisher", t.stall_publisher,
         "test hook: the telemetry publisher takes no records for FOR_S from AT_S after start")
      ->type_name("AT_S:FOR_S");
  app.add_option("--inject-write-errors", t.inject_write_errors,
                 "test hook: every bus write fails (ENOBUFS) for FOR_MS from AT_S after start")
      ->type_name("AT_S:FOR_MS");
  app.add_option("--safe-frames", c.safe_frames, "zero-current frames sent at shutdown, 1 .. 100")
      ->type_name("N")
      ->transform(integer(1, 100, ""));
  app.add_option("--calibrate", c.calibrate_file,
                 "calibrate Jm instead of running the loop: bounded strut steps, the PSD's "
                 "responses, the least-squares estimate written as JSON to FILE (exit 0 usable, "
                 "3 refused or aborted; docs/calibration.md)")
      ->type_name("FILE")
      ->transform(path);
  app.add_option("--jacobian", c.jacobian_file,
                 "run the loop with the Jm estimated by --calibrate in FILE instead of the "
                 "nominal one; a bad file is refused (exit 2)")
      ->type_name("FILE")
      ->transform(path);
  app.add_option("--calibrate-pattern", c.calibrate_pattern,
                 "excitation design: hadamard (8 steps, all struts) or one-strut (12 steps)")
      ->type_name("hadamard|one-strut")
      ->transform(cli::one_of({"hadamard", "one-strut"}, "calibration pattern"));
  app.add_option("--calibrate-fraction", c.calibrate_fraction,
                 "excitation amplitude as a fraction of the stroke, 0.001 .. 0.1")
      ->type_name("F")
      ->transform(number(0.001, 0.1, ""));
  app.add_option("--calibrate-repeats", c.calibrate_repeats, "repeats of the design, 1 .. 16")
      ->type_name("N")
      ->transform(integer(1, 16, ""));
  app.add_option("--calibrate-settle-s", c.calibrate_settle_s,
                 "each step is held this long before the PSD is averaged [s], 0 .. 10")
      ->type_name("SECONDS")
      ->transform(number(0, 10, "[s]"));
  app.add_option("--calibrate-average-s", c.calibrate_average_s,
                 "PSD averaging time per step [s], 0.005 .. 10")
      ->type_name("SECONDS")
      ->transform(number(0.005, 10, "[s]"));
  app.add_option("--duration", c.duration_s,
                 "run this long [s], then stop as on SIGTERM; 0 = until a signal")
      ->type_name("SECONDS")
      ->transform(number(0, 1e7, "[s]"));
  app.add_option("--summary-json", c.summary_json,
                 "write the exit summary as one JSON document to FILE")
      ->type_name("FILE")
      ->transform(path);
  app.add_option("--log-file", c.log_file,
                 "write the telemetry (every --status-every cycle) as CSV to FILE")
      ->type_name("FILE")
      ->transform(path);
  app.add_option("--status-every", c.status_every,
                 "publish telemetry every N-th cycle, 1 .. 1000000")
      ->type_name("N")
      ->transform(integer(1, 1000000, "[cycles]"));
  app.add_flag("--selftest-rt-alloc", c.selftest_rt_alloc,
               "test hook: the real-time thread allocates once after warm-up (the summary's "
               "rt_allocations_after_warmup must then be >= 1)")
      ->transform(cli::boolean());

  std::string names;
  for (const std::string& n : compensator_names()) names += (names.empty() ? "" : ", ") + n;
  app.footer("compensators: " + names + "\n");
}

/// "A:B" with two finite numbers, A >= 0, 0 < B <= b_max (primap_support/spec.hpp); throws
/// "KEY: 'V': [no ':'; ]allowed: FORM" otherwise.
std::pair<double, double> parse_pair(const std::string& key, const std::string& v, double b_max,
                                     const char* form) {
  support::NumberSpec n;
  const std::string problem = support::number_spec_problem(
      v, ':', support::SpecBounds{0.0}, support::SpecBounds{0.0, b_max, true}, form, &n);
  if (!problem.empty()) throw invalid_argument(key + ": " + problem);
  return {n.first, n.second};
}

void apply_text_values(DaemonConfig& c, const TextValues& t) {
  if (!t.stall_publisher.empty()) {
    const auto p = parse_pair("--stall-publisher", t.stall_publisher, 3600,
                              "AT_S:FOR_S with AT_S >= 0 and FOR_S in (0, 3600] [s]");
    c.stall_publisher_at_s = p.first;
    c.stall_publisher_for_s = p.second;
  }
  if (!t.inject_write_errors.empty()) {
    const auto p = parse_pair("--inject-write-errors", t.inject_write_errors, 10000,
                              "AT_S:FOR_MS with AT_S >= 0 [s] and FOR_MS in (0, 10000] [ms]");
    c.inject_write_errors_at_s = p.first;
    c.inject_write_errors_for_ms = p.second;
  }
  c.bus_format = t.bus_format == "classic" ? FrameFormat::classic : FrameFormat::fd;
  c.on_strut_failure =
      t.on_strut_failure == "safe" ? StrutFailureAction::safe : StrutFailureAction::reconfigure;
  c.thermal_reweighting = t.thermal_reweighting == "on";
  c.compensator_choice = compensator_choice_from_name(c.compensator);
  c.timing_fallback = t.timing_fallback == "on";
  c.weights = parse_weights(t.weights, &c.weights_name);
  if (t.command == "hold") {
    c.command = CommandSource::hold;
  } else if (t.command == "step") {
    c.command = CommandSource::step;
  } else if (t.command == "lcm") {
    c.command = CommandSource::lcm;
  } else {
    c.command = CommandSource::spiral;
  }
}

void validate_combination(DaemonConfig& c) {
  if (c.bus.empty()) {
    throw invalid_argument(
        "--bus: required; allowed: socketcan:IFACE (e.g. socketcan:vcan0) or udp:PORT");
  }
  if (c.rx_priority < 0) c.rx_priority = c.priority > 10 ? c.priority - 10 : c.priority - 1;
  if (c.rx_priority >= c.priority) {
    throw invalid_argument(
        "--rx-priority: '" + std::to_string(c.rx_priority) + "': must be below --priority (" +
        std::to_string(c.priority) +
        ") so that the real-time thread preempts the receive thread; allowed: 0 .. " +
        std::to_string(c.priority - 1));
  }
  if (!(c.thermal_full_c > c.thermal_knee_c)) {
    throw invalid_argument("--thermal-full-c: '" + std::to_string(c.thermal_full_c) +
                           "': must be above --thermal-knee-c (" +
                           std::to_string(c.thermal_knee_c) + ")");
  }
  if (c.levels == 3 && c.thermal_reweighting) {
    throw invalid_argument(
        "--levels: '3': not with --thermal-reweighting on (the thermal hand-over blends "
        "two-level mappings); use --levels 2 or --thermal-reweighting off");
  }
  if (c.status_polls < 0) c.status_polls = c.bus_format == FrameFormat::classic ? 1 : 2;
  if (!c.calibrate_file.empty() && !c.jacobian_file.empty()) {
    throw invalid_argument(
        "--calibrate and --jacobian: one at a time (calibration runs no loop); calibrate first, "
        "then run with --jacobian FILE");
  }
  if (!c.calibrate_file.empty() && c.status_polls == 0) {
    throw invalid_argument(
        "--status-polls: '0': calibration needs the amplifiers' liveness; allowed with "
        "--calibrate: 1 .. 6");
  }
  if (!c.jacobian_file.empty() && c.levels == 3) {
    throw invalid_argument("--jacobian: not with --levels 3 (the calibrated rows are Jm only)");
  }
  if (c.bus_format == FrameFormat::classic && c.status_polls > 1) {
    throw invalid_argument("--status-polls: '" + std::to_string(c.status_polls) +
                           "': the classic command pair carries at most 1 status request per cycle "
                           "(docs/can-protocol.md 4.2); allowed with --bus-format classic: 0 .. 1");
  }
}

}  // namespace

std::int64_t DaemonConfig::period_ns() const noexcept {
  return static_cast<std::int64_t>(std::llround(1e9 / rate_hz));
}

int DaemonConfig::thermal_transition_cycles() const noexcept {
  const long long n = std::llround(thermal_transition_ms * rate_hz / 1000.0);
  return n < 1 ? 1 : static_cast<int>(n);
}

std::int64_t DaemonConfig::warmup_cycles() const noexcept {
  return static_cast<std::int64_t>(std::ceil(warmup_s * rate_hz));
}

std::vector<std::string> compensator_names() {
  // control/compensator_choice.hpp; controller_setup.cpp designs each (control/design.hpp).
  return compensator_choice_names();
}

std::array<double, 6> parse_weights(const std::string& text, std::string* name) {
  std::array<double, 6> w{};
  for (const primap::ExperimentWeighting e : primap::kExperimentWeightings) {
    if (text == primap::to_string(e)) {
      const Eigen::Matrix<double, 6, 1> d = primap::experiment_weight_diagonal(e);
      for (std::size_t i = 0; i < 6; ++i) w[i] = d(static_cast<Eigen::Index>(i));
      if (name != nullptr) *name = text;
      return w;
    }
  }
  const std::string allowed =
      "allowed: Wa, Wb, Wc or six comma-separated finite numbers > 0 (w1,...,w6)";
  std::vector<std::string> parts;
  std::string item;
  std::istringstream ss(text);
  while (std::getline(ss, item, ',')) parts.push_back(trim(item));
  if (!text.empty() && text.back() == ',') parts.push_back("");
  if (parts.size() != 6) {
    throw invalid_argument(cli::bad_value(
        text, "expected 6 weights, got " + std::to_string(parts.size()) + "; " + allowed));
  }
  for (std::size_t i = 0; i < 6; ++i) {
    const std::string& p = parts[i];
    char* end = nullptr;
    errno = 0;
    const double d = p.empty() ? 0.0 : std::strtod(p.c_str(), &end);
    if (p.empty() || end == p.c_str() || *end != '\0' || errno == ERANGE || !std::isfinite(d) ||
        !(d > 0.0)) {
      throw invalid_argument(cli::bad_value(text, "weight w" + std::to_string(i + 1) + " = '" + p +
                                                      "' is not a finite number > 0; " + allowed));
    }
    w[i] = d;
  }
  if (name != nullptr) *name = "custom";
  return w;
}

DaemonConfig parse_daemon_config(const std::vector<std::string>& args) {
  DaemonConfig c;
  TextValues t;
  CLI::App app{"", "primap-rt-loop"};
  define_options(app, c, t);
  try {
    app.parse(std::vector<std::string>(args.rbegin(), args.rend()));  // CLI11 takes them last first
  } catch (const CLI::CallForHelp&) {
    DaemonConfig h;
    h.help = true;
    return h;
  } catch (const CLI::ParseError& e) {
    throw invalid_argument(e.what());
  }
  if (app.get_config_ptr()->count() > 0) c.config_file = app.get_config_ptr()->as<std::string>();
  apply_text_values(c, t);
  validate_combination(c);
  return c;
}

DaemonConfig parse_daemon_config(int argc, const char* const* argv) {
  std::vector<std::string> args;
  for (int i = 1; i < argc; ++i) args.emplace_back(argv[i]);
  return parse_daemon_config(args);
}

std::string daemon_usage() {
  DaemonConfig c;
  TextValues t;
  CLI::App app{"", "primap-rt-loop"};
  define_options(app, c, t);
  return app.help();
}

}  // namespace daemon
}  // namespace primap
