#pragma once
/// \file config.hpp
/// Configuration of the real-time daemon `primap-rt-loop`: command
/// line flags (CLI11) plus an optional config file of `key = value` lines whose keys are the
/// long flag names without the leading dashes (`rate = 2000`, `weights = Wb`,
/// `allow-degraded = true`; `#` starts a comment), read by CLI11's config reader.
///
/// Precedence: built-in defaults < config file (`--config FILE`) < flags on the command line,
/// whatever the position of `--config` among the flags; of a repeated flag the last one wins.
///
/// Every problem is reported, before anything starts, as primap::invalid_argument whose message
/// begins with where the value came from and names the key, the value and what is allowed:
/// `--rate: 'abc': not a number; allowed: 10 .. 20000 [Hz]` for a flag,
/// `FILE:LINE: rate: 'abc': ...` for a config file line; unknown options, missing values and
/// stray arguments in CLI11's words (`The following argument was not expected: --frobnicate`).
/// The daemon prints it and exits 2.

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "primap/control/compensator_choice.hpp"
#include "primap/status.hpp"
#include "primap_bus/can_protocol.hpp"

namespace primap {
namespace daemon {

/// Where the pointing command comes from.
enum class CommandSource { spiral, hold, step, lcm };

constexpr const char* to_string(CommandSource c) noexcept {
  switch (c) {
    case CommandSource::spiral:
      return "spiral";
    case CommandSource::hold:
      return "hold";
    case CommandSource::step:
      return "step";
    case CommandSource::lcm:
      return "lcm";
  }
  return "unknown";
}

/// What the loop does when one amplifier fails for good or falls silent (docs/rt-loop.md,
/// "Strut failure").
enum class StrutFailureAction {
  reconfigure,  ///< lock the strut (PointingController::lock_struts), continue on the others
  safe,         ///< zero current on every strut until the daemon restarts
};

constexpr const char* to_string(StrutFailureAction a) noexcept {
  return a == StrutFailureAction::reconfigure ? "reconfigure" : "safe";
}

/// Everything the daemon needs to know, with the documented defaults (the values `--help`
/// prints). Angles are given in [urad] on the command line and stored in [urad] here.
struct DaemonConfig {
  // --- buses ---
  std::string bus;  ///< `--bus socketcan:IFACE|udp:PORT` (required)
  bus::FrameFormat bus_format =
      bus::FrameFormat::fd;  ///< `--bus-format fd|classic` (protocol 4.1 / 4.2)
  std::string lcm_url = "udpm://239.255.76.67:7667?ttl=0";  ///< `--lcm-url`
  std::string psd_channel = "PRIMAP_PSD";                   ///< `--psd-channel`
  std::string command_channel = "PRIMAP_COMMAND";           ///< `--command-channel`
  std::string status_channel = "PRIMAP_STATUS";             ///< `--status-channel`

  // --- real-time thread ---
  double rate_hz = 2000.0;  ///< `--rate` [Hz] loop rate, 10..20000 (paper: 2 kHz)
  int priority = 80;        ///< `--priority` SCHED_FIFO priority 1..99
  int cpu = -1;             ///< `--cpu` CPU to pin the RT thread to; -1: no affinity
  /// `--rx-priority` SCHED_FIFO priority of the LCM receive thread, 0..98 and below `priority`;
  /// 0: normal scheduling; -1 (default): `priority` - 10 (`priority` - 1 when that is <= 10),
  /// resolved by the parser, so 70 with the default `priority`. The PSD path must keep up too:
  /// a receive thread under normal scheduling on a loaded host delivers samples late and the
  /// loop sees them stale.
  int rx_priority = -1;
  bool allow_degraded = false;  ///< `--allow-degraded`: run without SCHED_FIFO / mlockall
  double warmup_s = 0.5;  ///< `--warmup-s` [s] cycles before steady state (stats, alloc probe)

  // --- control ---
  std::array<double, 6> weights{1, 1, 1, 1, 1, 1};  ///< `--weights`: diagonal of W1, struts 1..6
  std::string weights_name = "Wa";                  ///< "Wa", "Wb", "Wc" or "custom"
  std::string compensator = "default";              ///< `--compensator` (see daemon_usage())
  /// What `compensator` names, parsed once by parse_daemon_config() (the name stays for the
  /// summary and the messages; the daemon decides on this).
  CompensatorChoice compensator_choice = CompensatorChoice::standard;
  /// `--levels 2|3` (docs/rt-loop.md, "Levels"): 2 (default, the paper's loop): alpha, beta
  /// exact > min ||W1 dl||^2; 3: alpha, beta exact > the image-plane translations tx, ty held at
  /// 0 > min ||W1 dl||^2 (ControllerParameters::levels, control/controller.hpp "Three levels").
  /// 3 excludes --thermal-reweighting on (its weight transitions need the two-level mapping).
  int levels = 2;
  /// Start-up loop check (controller_setup.hpp): the chosen compensator at the chosen rate is
  /// analysed on the rig model with `loop_delay_samples` of delay and refused (exit 2) unless the
  /// closed loop is stable with at least these margins. `--min-phase-margin-deg` 0 .. 90,
  /// `--min-gain-margin-db` 0 .. 40, `--loop-delay-samples` 1 .. 8: one sample of computation
  /// delay (the model's) plus one because the daemon's period is not aligned with the sensor's
  /// samples, so a sample waits up to a period before it is used.
  double min_phase_margin_deg = 30.0;
  double min_gain_margin_db = 6.0;
  int loop_delay_samples = 2;
  /// `--max-command-urad` [urad] largest |alpha_d|, |beta_d| the loop accepts (LCM commands beyond
  /// it are rejected, generator parameters beyond it refused at start-up). Default (< 0): the
  /// reach of the DAC, the tilt whose struts stay within full scale in every direction under the
  /// configured weights (controller_setup.hpp), at most the PSD's 5 mrad; an explicit value may
  /// only be lower.
  double max_command_urad = -1.0;
  /// `--max-slew-urad-per-s` [urad/s] the command in force follows the requested one at most this
  /// fast (every source: generators and LCM), 1 .. 1e7; the paper's spiral needs 393 urad/s.
  double max_slew_urad_per_s = 20000.0;
  CommandSource command = CommandSource::spiral;  ///< `--command spiral|hold|step|lcm`
  double spiral_amplitude_urad = 500.0;  ///< `--spiral-amplitude-urad` a [urad] (uw-fjh-model.md)
  double spiral_turns = 2.0;             ///< `--spiral-turns` N
  double spiral_duration_s = 16.0;       ///< `--spiral-duration-s` T [s]
  double hold_alpha_urad = 0.0;          ///< `--hold-alpha-urad` [urad] hold point / step start
  double hold_beta_urad = 0.0;           ///< `--hold-beta-urad` [urad]
  double step_alpha_urad = 100.0;        ///< `--step-alpha-urad` [urad] step target
  double step_beta_urad = 0.0;           ///< `--step-beta-urad` [urad]
  double step_time_s = 1.0;              ///< `--step-time-s` [s] step instant after loop start
  std::int64_t stale_after_us = 2000;    ///< `--stale-after-us` [us] oldest usable PSD sample
  /// `--keep-state-within-ms` [ms] ride-through of a sensor outage: while the last sample the
  /// loop ran on is at most this old, stale or invalid samples make the loop hold its last
  /// output with the compensator states frozen, and it continues with those states when data
  /// returns (rt_cycle.hpp, "holding"); longer outages go safe and re-engage from the measured
  /// state. 0: safe at once. Default 50 ms (100 cycles at 2 kHz, under one period of the
  /// 15.85 Hz tilt mode): the whole-VM freezes of the shared development host (19-44 ms seen)
  /// are ridden through with the payload held where it was, where going safe drops it by up to
  /// 700 urad; at most 100 ms.
  double keep_state_within_ms = 50.0;
  /// `--amplifier-silence-ms` [ms] an amplifier that leaves a status poll unanswered this long
  /// while other amplifiers answer is silent: safe output. When none answers (the rig side or
  /// the receive path stalled) the loop rides through as for a sensor outage. Default 1 ms (a
  /// reply takes at most ~0.6 ms at 2 kHz); with 2 polls per cycle each amplifier is polled
  /// every 1.5 ms, so a dead one makes the loop safe within 1.5 + 1 + 0.5 = 3 ms. 0.2 .. 50.
  double amplifier_silence_ms = 1.0;
  /// `--max-write-failures` consecutive failed bus writes after which the loop is safe (and
  /// re-engages from the measured state once writes succeed again), 1 .. 1000.
  int max_write_failures = 3;
  /// `--on-strut-failure reconfigure|safe`: an amplifier with a latched fault the daemon may not
  /// clear (overcurrent, overtemperature, supply) or one that falls silent while the others
  /// answer: `reconfigure` (default) takes its strut out of the task (lock_struts, in the cycle
  /// that sees it), clears the others and continues on five struts; `safe` keeps every strut at
  /// zero current until the daemon restarts (the behaviour of versions without strut
  /// reconfiguration).
  StrutFailureAction on_strut_failure = StrutFailureAction::reconfigure;
  /// `--silence-lock-ms` [ms] with `reconfigure`: an amplifier individually silent this long
  /// (the loop is safe meanwhile, --amplifier-silence-ms) has its strut locked, and the loop
  /// engages on the others. Long enough that a status delayed by a host stall never locks a
  /// healthy strut (a lock lasts until restart). 2 .. 1000, default 10.
  double silence_lock_ms = 10.0;
  /// `--inject-write-errors AT_S:FOR_MS` (test hook): every bus write fails with ENOBUFS for
  /// FOR_MS milliseconds from AT_S seconds after start. at < 0: off.
  double inject_write_errors_at_s = -1.0;
  double inject_write_errors_for_ms = 0.0;
  /// `--stall-publisher AT_S:FOR_S` (test hook): the telemetry publisher stops taking records
  /// for FOR_S seconds from AT_S after start (the drop accounting test). at < 0: off.
  double stall_publisher_at_s = -1.0;
  double stall_publisher_for_s = 0.0;

  // --- thermal re-weighting (docs/rt-loop.md, "Thermal re-weighting") ---
  /// `--thermal-reweighting on|off`: a supervisor thread maps the amplifiers' reported winding
  /// temperatures to W1 (control/thermal_weights.hpp, multiplied into --weights) and the
  /// real-time thread blends the prepared gains in. Default off: the configured weights
  /// throughout (a rig whose amplifiers send no thermal status gains nothing).
  bool thermal_reweighting = false;
  /// `--timing-fallback on|off` (docs/rt-loop.md, "Timing fallback"): with --compensator
  /// default, a host that makes too many cycles late switches the loop to the low-rate
  /// compensators until it has been quiet again. Default on: off, such a host can make the loop
  /// diverge.
  bool timing_fallback = true;
  /// `--thermal-rate` [Hz] supervisor rate, 0.1 .. 10 (the upper limit).
  double thermal_rate_hz = 10.0;
  /// `--thermal-transition-ms` [ms] each new configuration is blended in over this long, 0.5 ..
  /// 10000 (at least one cycle).
  double thermal_transition_ms = 100.0;
  /// The law (ThermalWeightLaw): `--thermal-knee-c`, `--thermal-full-c`, `--thermal-gain`,
  /// `--thermal-max-weight`, `--thermal-max-rate-per-s`; validated together by ThermalWeightLaw.
  double thermal_knee_c = 60.0;
  double thermal_full_c = 80.0;
  double thermal_gain = 3.0;
  double thermal_max_weight = 4.0;
  double thermal_max_rate_per_s = 0.5;

  /// The thermal transition length [cycles], max(1, round(thermal_transition_ms x rate_hz / 1000)).
  int thermal_transition_cycles() const noexcept;

  // --- amplifier bus traffic ---
  /// `--status-polls` status frames requested per cycle, 0..6 (protocol 6). Default (< 0): 2 on
  /// CAN FD (each amplifier reports every 1.5 ms at 2 kHz, 39 % bus load), 1 with the classic pair
  /// (it carries one request). 0: none, and then no liveness check either (unsafe on a rig).
  int status_polls = -1;
  int safe_frames = 3;  ///< `--safe-frames` zero-current frames sent at shutdown, 1..100

  // --- calibration of Jm (docs/calibration.md) ---
  /// `--calibrate FILE`: instead of the loop, excite the struts (small bounded steps), estimate
  /// the pointing rows Jm from the PSD's responses and write the estimate as JSON to FILE; exit
  /// 0 when the estimate is usable, 3 when it was refused or the excitation aborted ("" = off).
  std::string calibrate_file;
  /// `--jacobian FILE`: run the loop with the Jm of FILE (written by --calibrate) in place of
  /// the nominal rows 0, 1 of J; a bad file is a configuration error (exit 2).
  std::string jacobian_file;
  std::string calibrate_pattern = "hadamard";  ///< `--calibrate-pattern hadamard|one-strut`
  double calibrate_fraction = 0.02;            ///< `--calibrate-fraction` of the stroke, (0, 0.1]
  int calibrate_repeats = 2;  ///< `--calibrate-repeats` of the design, 1 .. 16 (2: 9 residual dof)
  double calibrate_settle_s = 1.2;    ///< `--calibrate-settle-s` per step before averaging [s]
  double calibrate_average_s = 0.25;  ///< `--calibrate-average-s` per step [s]

  // --- run and outputs ---
  double duration_s = 0.0;         ///< `--duration` [s]; 0: until SIGINT/SIGTERM
  std::string summary_json;        ///< `--summary-json FILE` ("" = none)
  std::string log_file;            ///< `--log-file FILE` per-cycle telemetry CSV ("" = none)
  int status_every = 1;            ///< `--status-every N`: publish telemetry every N-th cycle
  bool selftest_rt_alloc = false;  ///< `--selftest-rt-alloc`: RT thread allocates once after
                                   ///< warm-up, to show the allocation probe fires (tests only)

  bool help = false;        ///< `--help` was given (nothing else is validated then)
  std::string config_file;  ///< `--config FILE` that was read ("" = none)

  /// [ns] loop period, round(1e9 / rate_hz).
  std::int64_t period_ns() const noexcept;
  /// Number of warm-up cycles, ceil(warmup_s * rate_hz).
  std::int64_t warmup_cycles() const noexcept;
};

/// Compensator names accepted by `--compensator`.
std::vector<std::string> compensator_names();

/// Parses the arguments after argv[0]. Throws primap::invalid_argument (see the file comment).
/// With `--help` anywhere, returns at once with help = true.
DaemonConfig parse_daemon_config(const std::vector<std::string>& args);

/// Convenience overload for main().
DaemonConfig parse_daemon_config(int argc, const char* const* argv);

/// The `--help` text (CLI11's): every key with its default and allowed values.
std::string daemon_usage();

/// Parses `--weights` text: "Wa", "Wb", "Wc" (paper Sec. 4: I, diag(2,1,2,1,2,1),
/// diag(1,2,1,2,1,2)) or six comma-separated finite positive numbers; `*name` becomes the name
/// or "custom". Throws primap::invalid_argument `'TEXT': PROBLEM; allowed: ...` on anything else.
std::array<double, 6> parse_weights(const std::string& text, std::string* name = nullptr);

}  // namespace daemon
}  // namespace primap
