// Configuration parsing of primap-rt-loop (src/rt_loop/config.hpp, on CLI11): defaults, flags,
// config file, precedence, and every error message (each names where the value came from, the
// key, the value and what is allowed).

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "config.hpp"
#include "controller_setup.hpp"
#include "primap/control/loop_analysis.hpp"

namespace {

using primap::analyze_pointing_loop;
using primap::invalid_argument;
using primap::LinearPlantParameters;
using primap::PointingLoop;
using primap::PointingLoopAnalysis;
using primap::daemon::CommandSource;
using primap::daemon::DaemonConfig;
using primap::daemon::parse_daemon_config;
using primap::daemon::timing_fallback_loop;
using testing::HasSubstr;

DaemonConfig parse(std::vector<std::string> args) {
  return parse_daemon_config(args);
}

/// The message of the invalid_argument that parsing `args` throws ("" if none is thrown).
std::string error_of(const std::vector<std::string>& args) {
  try {
    (void)parse_daemon_config(args);
  } catch (const primap::invalid_argument& e) {
    return e.what();
  }
  return "";
}

/// A temporary config file, removed at scope exit.
class TempFile {
 public:
  explicit TempFile(const std::string& text) {
    char name[] = "/tmp/primap_rt_config_XXXXXX";
    const int fd = mkstemp(name);
    EXPECT_GE(fd, 0);
    close(fd);
    path_ = name;
    std::ofstream(path_) << text;
  }
  ~TempFile() { std::remove(path_.c_str()); }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

TEST(RtConfig, DefaultsMatchTheIssueContract) {
  const DaemonConfig c = parse({"--bus", "udp:47000"});
  EXPECT_EQ(c.bus, "udp:47000");
  EXPECT_EQ(c.bus_format, primap::bus::FrameFormat::fd);
  EXPECT_EQ(c.lcm_url, "udpm://239.255.76.67:7667?ttl=0");
  EXPECT_EQ(c.psd_channel, "PRIMAP_PSD");
  EXPECT_EQ(c.command_channel, "PRIMAP_COMMAND");
  EXPECT_EQ(c.status_channel, "PRIMAP_STATUS");
  EXPECT_DOUBLE_EQ(c.rate_hz, 2000.0);
  EXPECT_EQ(c.priority, 80);
  EXPECT_EQ(c.rx_priority, 70);  // resolved: priority - 10
  EXPECT_EQ(c.cpu, -1);
  EXPECT_FALSE(c.allow_degraded);
  EXPECT_EQ(c.command, CommandSource::spiral);
  EXPECT_EQ(c.weights_name, "Wa");
  for (double w : c.weights) EXPECT_EQ(w, 1.0);
  EXPECT_DOUBLE_EQ(c.spiral_amplitude_urad, 500.0);
  EXPECT_DOUBLE_EQ(c.spiral_turns, 2.0);
  EXPECT_DOUBLE_EQ(c.spiral_duration_s, 16.0);
  EXPECT_DOUBLE_EQ(c.duration_s, 0.0);
  EXPECT_EQ(c.stale_after_us, 2000);
  EXPECT_DOUBLE_EQ(c.keep_state_within_ms, 50.0);
  EXPECT_EQ(c.summary_json, "");
  EXPECT_EQ(c.status_polls, 2);  // CAN FD: each amplifier reports every 3 cycles
  EXPECT_EQ(c.amplifier_silence_ms, 1.0);
  EXPECT_EQ(c.max_write_failures, 3);
  EXPECT_EQ(c.on_strut_failure, primap::daemon::StrutFailureAction::reconfigure);
  EXPECT_EQ(c.silence_lock_ms, 10.0);
  EXPECT_EQ(c.safe_frames, 3);
  EXPECT_EQ(c.status_every, 1);
  EXPECT_FALSE(c.selftest_rt_alloc);
  EXPECT_FALSE(c.help);
  // Derived: 2 kHz -> 500 us; warm-up 0.5 s -> 1000 cycles.
  EXPECT_EQ(c.period_ns(), 500000);
  EXPECT_EQ(c.warmup_cycles(), 1000);
}

TEST(RtConfig, EveryFlagIsApplied) {
  const DaemonConfig c = parse({"--bus",
                                "socketcan:vcan0",
                                "--bus-format",
                                "classic",
                                "--lcm-url",
                                "udpm://239.255.76.67:7668?ttl=0",
                                "--psd-channel",
                                "P",
                                "--command-channel",
                                "C",
                                "--status-channel",
                                "S",
                                "--rate",
                                "1000",
                                "--priority",
                                "42",
                                "--rx-priority",
                                "41",
                                "--allow-degraded",
                                "--warmup-s",
                                "0.25",
                                "--weights",
                                "Wb",
                                "--command",
                                "lcm",
                                "--spiral-amplitude-urad",
                                "250",
                                "--spiral-turns",
                                "3",
                                "--spiral-duration-s",
                                "8",
                                "--hold-alpha-urad",
                                "-10",
                                "--hold-beta-urad",
                                "20",
                                "--step-alpha-urad",
                                "30",
                                "--step-beta-urad",
                                "-40",
                                "--step-time-s",
                                "2",
                                "--stale-after-us",
                                "3000",
                                "--keep-state-within-ms",
                                "7.5",
                                "--status-polls",
                                "0",
                                "--safe-frames",
                                "5",
                                "--duration",
                                "2.5",
                                "--summary-json",
                                "/tmp/s.json",
                                "--log-file",
                                "/tmp/l.csv",
                                "--status-every",
                                "4",
                                "--selftest-rt-alloc",
                                "--compensator",
                                "default"});
  EXPECT_EQ(c.bus, "socketcan:vcan0");
  EXPECT_EQ(c.bus_format, primap::bus::FrameFormat::classic);
  EXPECT_EQ(c.lcm_url, "udpm://239.255.76.67:7668?ttl=0");
  EXPECT_EQ(c.psd_channel, "P");
  EXPECT_EQ(c.command_channel, "C");
  EXPECT_EQ(c.status_channel, "S");
  EXPECT_DOUBLE_EQ(c.rate_hz, 1000.0);
  EXPECT_EQ(c.period_ns(), 1000000);
  EXPECT_EQ(c.priority, 42);
  EXPECT_EQ(c.rx_priority, 41);
  EXPECT_TRUE(c.allow_degraded);
  EXPECT_EQ(c.warmup_cycles(), 250);
  EXPECT_EQ(c.weights_name, "Wb");
  EXPECT_EQ(c.command, CommandSource::lcm);
  EXPECT_DOUBLE_EQ(c.spiral_amplitude_urad, 250.0);
  EXPECT_DOUBLE_EQ(c.spiral_turns, 3.0);
  EXPECT_DOUBLE_EQ(c.spiral_duration_s, 8.0);
  EXPECT_DOUBLE_EQ(c.hold_alpha_urad, -10.0);
  EXPECT_DOUBLE_EQ(c.hold_beta_urad, 20.0);
  EXPECT_DOUBLE_EQ(c.step_alpha_urad, 30.0);
  EXPECT_DOUBLE_EQ(c.step_beta_urad, -40.0);
  EXPECT_DOUBLE_EQ(c.step_time_s, 2.0);
  EXPECT_EQ(c.stale_after_us, 3000);
  EXPECT_DOUBLE_EQ(c.keep_state_within_ms, 7.5);
  EXPECT_EQ(c.status_polls, 0);
  EXPECT_EQ(c.safe_frames, 5);
  EXPECT_DOUBLE_EQ(c.duration_s, 2.5);
  EXPECT_EQ(c.summary_json, "/tmp/s.json");
  EXPECT_EQ(c.log_file, "/tmp/l.csv");
  EXPECT_EQ(c.status_every, 4);
  EXPECT_TRUE(c.selftest_rt_alloc);
  EXPECT_EQ(c.compensator, "default");
}

TEST(RtConfig, OnStrutFailure) {
  using primap::daemon::StrutFailureAction;
  EXPECT_EQ(parse({"--bus", "udp:1", "--on-strut-failure", "safe"}).on_strut_failure,
            StrutFailureAction::safe);
  EXPECT_EQ(parse({"--bus", "udp:1", "--on-strut-failure", "reconfigure"}).on_strut_failure,
            StrutFailureAction::reconfigure);
  EXPECT_STREQ(primap::daemon::to_string(StrutFailureAction::safe), "safe");
  const std::string e = error_of({"--bus", "udp:1", "--on-strut-failure", "lock"});
  EXPECT_THAT(e, HasSubstr("--on-strut-failure: 'lock'"));
  EXPECT_THAT(e, HasSubstr("allowed: reconfigure, safe"));
  TempFile f("on-strut-failure = safe\n");
  EXPECT_EQ(parse({"--bus", "udp:1", "--config", f.path()}).on_strut_failure,
            StrutFailureAction::safe);
  EXPECT_EQ(parse({"--bus", "udp:1", "--silence-lock-ms", "25"}).silence_lock_ms, 25.0);
  EXPECT_THAT(error_of({"--bus", "udp:1", "--silence-lock-ms", "1"}),
              HasSubstr("--silence-lock-ms: '1': out of range; allowed: 2 .. 1000 [ms]"));
}

TEST(RtConfig, ThermalReweighting) {  // docs/rt-loop.md "Thermal re-weighting"
  const DaemonConfig d = parse({"--bus", "udp:1"});
  EXPECT_FALSE(d.thermal_reweighting);  // default off: the configured weights throughout
  EXPECT_EQ(d.thermal_rate_hz, 10.0);
  EXPECT_EQ(d.thermal_transition_cycles(), 200);  // 100 ms at 2 kHz
  const DaemonConfig c = parse({"--bus", "udp:1", "--thermal-reweighting", "on", "--thermal-rate",
                                "2.5", "--thermal-transition-ms", "0.5", "--thermal-knee-c", "50",
                                "--thermal-full-c", "70", "--thermal-gain", "2",
                                "--thermal-max-weight", "3", "--thermal-max-rate-per-s", "0.25"});
  EXPECT_TRUE(c.thermal_reweighting);
  EXPECT_EQ(c.thermal_rate_hz, 2.5);
  EXPECT_EQ(c.thermal_transition_cycles(), 1);
  EXPECT_EQ(c.thermal_knee_c, 50.0);
  EXPECT_EQ(c.thermal_full_c, 70.0);
  EXPECT_EQ(c.thermal_gain, 2.0);
  EXPECT_EQ(c.thermal_max_weight, 3.0);
  EXPECT_EQ(c.thermal_max_rate_per_s, 0.25);
  EXPECT_THAT(error_of({"--bus", "udp:1", "--thermal-rate", "20"}),
              HasSubstr("--thermal-rate: '20': out of range; allowed: 0.1 .. 10 [Hz]"));
  EXPECT_THAT(error_of({"--bus", "udp:1", "--thermal-reweighting", "yes"}),
              HasSubstr("allowed: on, off"));
  EXPECT_THAT(error_of({"--bus", "udp:1", "--thermal-knee-c", "80", "--thermal-full-c", "80"}),
              HasSubstr("--thermal-full-c"));
  TempFile f("thermal-reweighting = on\n");
  EXPECT_TRUE(parse({"--bus", "udp:1", "--config", f.path()}).thermal_reweighting);
}

TEST(RtConfig, TimingFallback) {                           // docs/rt-loop.md "Timing fallback"
  EXPECT_TRUE(parse({"--bus", "udp:1"}).timing_fallback);  // default on
  EXPECT_FALSE(parse({"--bus", "udp:1", "--timing-fallback", "off"}).timing_fallback);
  EXPECT_THAT(error_of({"--bus", "udp:1", "--timing-fallback", "maybe"}),
              HasSubstr("--timing-fallback: 'maybe': unknown timing fallback; allowed: on, off"));
  TempFile f("timing-fallback = off\n");
  EXPECT_FALSE(parse({"--bus", "udp:1", "--config", f.path()}).timing_fallback);
  // The fallback design passes its start-up check at the default rate (8 samples of delay).
  const DaemonConfig d = parse({"--bus", "udp:1"});
  const PointingLoop fb = timing_fallback_loop(d);
  LinearPlantParameters plant;
  plant.loop_rate_hz = d.rate_hz;
  plant.computation_delay_samples = LinearPlantParameters::kMaxComputationDelaySamples;
  const PointingLoopAnalysis a = analyze_pointing_loop(plant, fb);  // the full grid: reference
  EXPECT_LT(a.spectral_radius, 1.0);
  EXPECT_GE(std::min(a.alpha.phase_margin_deg, a.beta.phase_margin_deg), d.min_phase_margin_deg);
  // The daemon checks it on a 2000-point grid: the same margins as the full grid's.
  const PointingLoopAnalysis c =
      analyze_pointing_loop(plant, fb, Eigen::Matrix<double, 6, 6>::Identity(), 2000);
  EXPECT_NEAR(c.alpha.phase_margin_deg, a.alpha.phase_margin_deg, 0.05);
  EXPECT_NEAR(c.alpha.gain_margin_db, a.alpha.gain_margin_db, 0.05);
  EXPECT_NEAR(c.alpha.crossover_hz, a.alpha.crossover_hz, 1e-3);
  // ... and is the low-rate design: crossover 2.5 Hz.
  EXPECT_NEAR(a.alpha.crossover_hz, 2.5, 0.3);
  // A rate the low-rate design cannot serve with 8 samples of delay is refused by name.
  DaemonConfig slow = d;
  slow.rate_hz = 100.0;
  EXPECT_THROW(
      {
        try {
          (void)timing_fallback_loop(slow);
        } catch (const invalid_argument& e) {
          EXPECT_THAT(e.what(), HasSubstr("--timing-fallback"));
          throw;
        }
      },
      invalid_argument);
}

TEST(RtConfig, EqualsFormAndLastFlagWins) {
  const DaemonConfig c =
      parse({"--bus=udp:1", "--rate=500", "--rate", "750", "--allow-degraded=false"});
  EXPECT_EQ(c.bus, "udp:1");
  EXPECT_DOUBLE_EQ(c.rate_hz, 750.0);
  EXPECT_FALSE(c.allow_degraded);
}

TEST(RtConfig, CommandSources) {
  EXPECT_EQ(parse({"--bus", "udp:1", "--command", "spiral"}).command, CommandSource::spiral);
  EXPECT_EQ(parse({"--bus", "udp:1", "--command", "hold"}).command, CommandSource::hold);
  EXPECT_EQ(parse({"--bus", "udp:1", "--command", "step"}).command, CommandSource::step);
  EXPECT_EQ(parse({"--bus", "udp:1", "--command", "lcm"}).command, CommandSource::lcm);
}

TEST(RtConfig, CompensatorNames) {
  // Exactly the two designs controller_setup.cpp knows (include/primap/control/design.hpp).
  EXPECT_EQ(primap::daemon::compensator_names(), (std::vector<std::string>{"default", "low-rate"}));
  EXPECT_EQ(parse({"--bus", "udp:1"}).compensator, "default");
  EXPECT_EQ(parse({"--bus", "udp:1", "--compensator", "low-rate"}).compensator, "low-rate");
  EXPECT_EQ(
      parse({"--bus", "udp:1", "--compensator=low-rate", "--compensator", "default"}).compensator,
      "default");
  const TempFile f("bus = udp:1\ncompensator = low-rate\nrate = 200\n");
  const DaemonConfig c = parse({"--config", f.path()});
  EXPECT_EQ(c.compensator, "low-rate");
  EXPECT_DOUBLE_EQ(c.rate_hz, 200.0);
  EXPECT_THAT(primap::daemon::daemon_usage(), HasSubstr("compensators: default, low-rate\n"));
}

TEST(RtConfig, WeightsOfThePaperAndCustomDiagonals) {
  // Paper Sec. 4: Wa = I, Wb = diag(2,1,2,1,2,1), Wc = diag(1,2,1,2,1,2).
  const std::array<double, 6> wa{1, 1, 1, 1, 1, 1}, wb{2, 1, 2, 1, 2, 1}, wc{1, 2, 1, 2, 1, 2};
  EXPECT_EQ(parse({"--bus", "udp:1", "--weights", "Wa"}).weights, wa);
  EXPECT_EQ(parse({"--bus", "udp:1", "--weights", "Wb"}).weights, wb);
  EXPECT_EQ(parse({"--bus", "udp:1", "--weights", "Wc"}).weights, wc);
  const DaemonConfig c = parse({"--bus", "udp:1", "--weights", "1, 2.5,3e0,0.25,5,6"});
  const std::array<double, 6> custom{1, 2.5, 3, 0.25, 5, 6};
  EXPECT_EQ(c.weights, custom);
  EXPECT_EQ(c.weights_name, "custom");
}

TEST(RtConfig, HelpWinsOverEverythingElse) {
  EXPECT_TRUE(parse({"--rate", "nonsense", "--help"}).help);
  EXPECT_TRUE(parse({"-h"}).help);
  const std::string u = primap::daemon::daemon_usage();
  for (const char* key : {"--bus",
                          "--bus-format",
                          "--lcm-url",
                          "--psd-channel",
                          "--command-channel",
                          "--status-channel",
                          "--rate",
                          "--priority",
                          "--rx-priority",
                          "--cpu",
                          "--allow-degraded",
                          "--warmup-s",
                          "--weights",
                          "--compensator",
                          "--command",
                          "--spiral-amplitude-urad",
                          "--spiral-turns",
                          "--spiral-duration-s",
                          "--hold-alpha-urad",
                          "--hold-beta-urad",
                          "--step-alpha-urad",
                          "--step-beta-urad",
                          "--step-time-s",
                          "--stale-after-us",
                          "--keep-state-within-ms",
                          "--status-polls",
                          "--safe-frames",
                          "--duration",
                          "--summary-json",
                          "--log-file",
                          "--status-every",
                          "--selftest-rt-alloc",
                          "--config",
                          "--help"}) {
    EXPECT_THAT(u, HasSubstr(std::string(key) + " ")) << key;
  }
  // Defaults are shown (CLI11: PLACEHOLDER=DEFAULT).
  for (const char* d : {"--rate HZ=2000 ", "--priority N=80 ", "--weights Wa|Wb|Wc|w1,...,w6=Wa ",
                        "--lcm-url URL=udpm://239.255.76.67:7667?ttl=0",
                        "--stale-after-us US=2000 ", "--keep-state-within-ms MS=50 ",
                        "--command spiral|hold|step|lcm=spiral", "--safe-frames N=3 "}) {
    EXPECT_THAT(u, HasSubstr(d)) << d;
  }
}

struct ErrorCase {
  std::vector<std::string> args;
  std::vector<std::string> expected;  // substrings of the message
};

TEST(RtConfig, EveryBadValueNamesTheKeyTheValueAndWhatIsAllowed) {
  const std::vector<ErrorCase> cases = {
      {{"--rate", "abc"}, {"--rate: 'abc'", "not a number", "allowed: 10 .. 20000 [Hz]"}},
      {{"--rate", ""}, {"--rate: ''", "empty value", "allowed: 10 .. 20000 [Hz]"}},
      {{"--rate", "5"}, {"--rate: '5'", "out of range", "allowed: 10 .. 20000 [Hz]"}},
      {{"--rate", "nan"}, {"--rate: 'nan'", "not a finite number"}},
      {{"--rate", "1e999"}, {"--rate: '1e999'", "not a finite number"}},
      {{"--rate", "100x"}, {"--rate: '100x'", "not a number"}},
      {{"--priority", "0"}, {"--priority: '0'", "out of range", "allowed: integer 1 .. 99"}},
      {{"--priority", "100"}, {"--priority: '100'", "out of range"}},
      {{"--priority", "5.5"}, {"--priority: '5.5'", "not an integer"}},
      {{"--priority", ""}, {"--priority: ''", "empty value"}},
      {{"--priority", "99999999999999999999"},
       {"--priority: '99999999999999999999'", "out of range"}},
      {{"--cpu", "-2"}, {"--cpu: '-2'", "out of range", "allowed: integer -1 .. 1023"}},
      {{"--cpu", "x"}, {"--cpu: 'x'", "not an integer"}},
      {{"--bus", "can0"}, {"--bus: 'can0'", "socketcan:IFACE", "udp:PORT"}},
      {{"--bus", "udp:0"}, {"--bus: 'udp:0'"}},
      {{"--bus-format", "fdx"}, {"--bus-format: 'fdx'", "allowed: fd, classic"}},
      {{"--lcm-url", "239.255.76.67"}, {"--lcm-url: '239.255.76.67'", "not an LCM URL"}},
      {{"--lcm-url", "://x"}, {"--lcm-url: '://x'", "not an LCM URL"}},
      {{"--psd-channel", ""}, {"--psd-channel: ''", "1 to 63 characters"}},
      {{"--command-channel", "A B"},
       {"--command-channel: 'A B'", "printable ASCII without spaces"}},
      {{"--status-channel", std::string(64, 'x')}, {"--status-channel: '", "1 to 63 characters"}},
      {{"--allow-degraded=maybe"},
       {"--allow-degraded: 'maybe'", "not a boolean", "allowed: true, false"}},
      {{"--selftest-rt-alloc=2"}, {"--selftest-rt-alloc: '2'", "not a boolean"}},
      {{"--warmup-s", "-1"}, {"--warmup-s: '-1'", "out of range", "allowed: 0 .. 60 [s]"}},
      {{"--weights", "Wd"},
       {"--weights: 'Wd'", "expected 6 weights, got 1", "allowed: Wa, Wb, Wc"}},
      {{"--weights", "1,2,3,4,5"}, {"--weights: '1,2,3,4,5'", "expected 6 weights, got 5"}},
      {{"--weights", "1,2,3,4,5,6,7"}, {"expected 6 weights, got 7"}},
      {{"--weights", "1,2,3,4,5,"}, {"weight w6 = ''", "not a finite number > 0"}},
      {{"--weights", "1,2,0,4,5,6"}, {"--weights: '1,2,0,4,5,6'", "weight w3 = '0'", "> 0"}},
      {{"--weights", "1,2,3,-4,5,6"}, {"weight w4 = '-4'"}},
      {{"--weights", "1,2,3,4,nan,6"}, {"weight w5 = 'nan'"}},
      {{"--weights", "1,2,3,4,5,x"}, {"weight w6 = 'x'"}},
      {{"--compensator", "pid"},
       {"--compensator: 'pid'", "unknown compensator", "allowed: default, low-rate"}},
      {{"--compensator", "Low-Rate"}, {"--compensator: 'Low-Rate'", "allowed: default, low-rate"}},
      {{"--compensator", ""}, {"--compensator: ''", "unknown compensator"}},
      {{"--command", "circle"}, {"--command: 'circle'", "allowed: spiral, hold, step, lcm"}},
      {{"--spiral-amplitude-urad", "6000"},
       {"--spiral-amplitude-urad: '6000'", "allowed: 0 .. 5000 [urad]"}},
      {{"--spiral-amplitude-urad", "-1"}, {"--spiral-amplitude-urad: '-1'", "out of range"}},
      {{"--spiral-turns", "-1"}, {"--spiral-turns: '-1'", "allowed: 0 .. 1000"}},
      {{"--spiral-duration-s", "0"}, {"--spiral-duration-s: '0'", "allowed: 0.001 .. 1000000 [s]"}},
      {{"--hold-alpha-urad", "5001"},
       {"--hold-alpha-urad: '5001'", "allowed: -5000 .. 5000 [urad]"}},
      {{"--hold-beta-urad", "-5001"},
       {"--hold-beta-urad: '-5001'", "allowed: -5000 .. 5000 [urad]"}},
      {{"--step-alpha-urad", "x"}, {"--step-alpha-urad: 'x'", "not a number"}},
      {{"--step-beta-urad", "9999"}, {"--step-beta-urad: '9999'", "out of range"}},
      {{"--step-time-s", "-0.5"}, {"--step-time-s: '-0.5'", "allowed: 0 .. 1000000 [s]"}},
      {{"--rx-priority", "99"}, {"--rx-priority: '99'", "allowed: integer 0 .. 98"}},
      {{"--rx-priority", "80"},
       {"--rx-priority: '80'", "must be below --priority (80)", "allowed: 0 .. 79"}},
      {{"--keep-state-within-ms", "-1"},
       {"--keep-state-within-ms: '-1'", "allowed: 0 .. 100 [ms]"}},
      {{"--keep-state-within-ms", "500"},
       {"--keep-state-within-ms: '500'", "allowed: 0 .. 100 [ms]"}},
      {{"--stale-after-us", "60000"},
       {"--stale-after-us: '60000'", "allowed: integer 1 .. 50000 [us]"}},
      {{"--amplifier-silence-ms", "0.1"},
       {"--amplifier-silence-ms: '0.1'", "allowed: 0.2 .. 50 [ms]"}},
      {{"--max-write-failures", "0"}, {"--max-write-failures: '0'", "allowed: integer 1 .. 1000"}},
      {{"--inject-write-errors", "2"}, {"--inject-write-errors: '2'", "AT_S:FOR_MS"}},
      {{"--keep-state-within-ms", "inf"}, {"--keep-state-within-ms: 'inf'", "not a finite number"}},
      {{"--stale-after-us", "0"}, {"--stale-after-us: '0'", "allowed: integer 1 .. 50000 [us]"}},
      {{"--status-polls", "7"}, {"--status-polls: '7'", "allowed: integer 0 .. 6"}},
      {{"--safe-frames", "0"}, {"--safe-frames: '0'", "allowed: integer 1 .. 100"}},
      {{"--duration", "-1"}, {"--duration: '-1'", "allowed: 0 .. 10000000 [s]"}},
      {{"--summary-json", ""}, {"--summary-json: ''", "empty file name"}},
      {{"--log-file", ""}, {"--log-file: ''", "empty file name"}},
      {{"--status-every", "0"}, {"--status-every: '0'", "allowed: integer 1 .. 1000000 [cycles]"}},
  };
  for (const ErrorCase& ec : cases) {
    std::vector<std::string> args = {"--bus", "udp:47000"};
    args.insert(args.end(), ec.args.begin(), ec.args.end());
    const std::string msg = error_of(args);
    ASSERT_FALSE(msg.empty()) << "no error for " << ec.args[0];
    for (const std::string& e : ec.expected) EXPECT_THAT(msg, HasSubstr(e)) << ec.args[0];
  }
}

TEST(RtConfig, StructuralErrors) {
  EXPECT_THAT(error_of({}), HasSubstr("--bus: required; allowed: socketcan:IFACE"));
  EXPECT_THAT(error_of({"--rate", "100"}), HasSubstr("--bus: required"));
  // Unknown options, stray arguments and missing values in CLI11's words.
  const std::string unknown = error_of({"--bus", "udp:1", "--frobnicate", "1"});
  EXPECT_THAT(unknown, HasSubstr("not expected"));
  EXPECT_THAT(unknown, HasSubstr("--frobnicate"));
  EXPECT_EQ(error_of({"--bus", "udp:1", "extra"}),
            "The following argument was not expected: extra");
  EXPECT_THAT(error_of({"--bus", "udp:1", "--", "extra"}),
              HasSubstr("extra"));  // "--" ends the options
  EXPECT_EQ(error_of({"--bus", "udp:1", "--rate"}), "--rate: 1 required HZ missing");
  EXPECT_EQ(error_of({"--bus"}), "--bus: 1 required SPEC missing");
  EXPECT_EQ(error_of({"--bus", "udp:1", "--config"}), "--config: 1 required FILE missing");
  EXPECT_THAT(error_of({"--bus", "udp:1", "--rate", "100", "200"}), HasSubstr("not expected: 200"));
  EXPECT_EQ(primap::daemon::parse_daemon_config(
                std::vector<std::string>{"--bus", "udp:1", "--bus-format", "classic"})
                .status_polls,
            1);  // the default with the classic pair: its one request
  EXPECT_THAT(error_of({"--bus", "udp:1", "--bus-format", "classic", "--status-polls", "2"}),
              HasSubstr("--status-polls: '2': the classic command pair carries at most 1 status "
                        "request per cycle"));
}

TEST(RtConfig, IntegersAreDecimal) {
  // CLI11 would read "010" as octal and "0x10" as hex; the daemon's integers are decimal.
  EXPECT_EQ(parse({"--bus", "udp:1", "--priority", "010"}).priority, 10);
  EXPECT_EQ(parse({"--bus", "udp:1", "--stale-after-us", "+0100"}).stale_after_us, 100);
  EXPECT_THAT(error_of({"--bus", "udp:1", "--priority", "0x10"}),
              HasSubstr("--priority: '0x10': not an integer"));
}

TEST(RtConfig, ReceiveThreadPriorityFollowsTheRealTimePriority) {
  // Unset: 10 below --priority, or 1 below it when that would leave none; always below it.
  for (int p = 1; p <= 99; ++p) {
    const DaemonConfig c = parse({"--bus", "udp:1", "--priority", std::to_string(p)});
    EXPECT_EQ(c.rx_priority, p > 10 ? p - 10 : p - 1) << "priority " << p;
    EXPECT_LT(c.rx_priority, c.priority);
    EXPECT_GE(c.rx_priority, 0);
  }
  // Explicit values are kept, in either order of the flags; 0 = normal scheduling.
  EXPECT_EQ(parse({"--bus", "udp:1", "--rx-priority", "0"}).rx_priority, 0);
  EXPECT_EQ(parse({"--bus", "udp:1", "--rx-priority", "20", "--priority", "30"}).rx_priority, 20);
  EXPECT_THAT(error_of({"--bus", "udp:1", "--rx-priority", "30", "--priority", "30"}),
              HasSubstr("--rx-priority: '30': must be below --priority (30)"));
}

TEST(RtConfig, CpuMustBeAvailableToTheProcess) {
  cpu_set_t set;
  CPU_ZERO(&set);
  ASSERT_EQ(sched_getaffinity(0, sizeof set, &set), 0);
  int allowed = -1;
  int refused = -1;
  for (int i = 0; i < CPU_SETSIZE; ++i) {
    if (CPU_ISSET(i, &set) && allowed < 0) allowed = i;
    if (!CPU_ISSET(i, &set)) refused = i;
  }
  ASSERT_GE(allowed, 0);
  EXPECT_EQ(parse({"--bus", "udp:1", "--cpu", std::to_string(allowed)}).cpu, allowed);
  EXPECT_EQ(parse({"--bus", "udp:1", "--cpu", "-1"}).cpu, -1);
  ASSERT_GE(refused, 0);
  const std::string msg = error_of({"--bus", "udp:1", "--cpu", std::to_string(refused)});
  EXPECT_THAT(msg,
              HasSubstr("--cpu: '" + std::to_string(refused) + "': CPU " + std::to_string(refused) +
                        " is not available to this process; allowed: "));
  EXPECT_THAT(msg, HasSubstr(std::to_string(allowed)));
  EXPECT_THAT(msg, HasSubstr("or -1 (no affinity)"));
}

TEST(RtConfig, Levels) {                           // docs/rt-loop.md "Levels"
  EXPECT_EQ(parse({"--bus", "udp:1"}).levels, 2);  // default: the paper's two levels
  EXPECT_EQ(parse({"--bus", "udp:1", "--levels", "3"}).levels, 3);
  EXPECT_EQ(parse({"--bus", "udp:1", "--levels", "3", "--levels", "2"}).levels, 2);
  EXPECT_THAT(error_of({"--bus", "udp:1", "--levels", "4"}),
              HasSubstr("--levels: '4': out of range; allowed: integer 2 .. 3"));
  EXPECT_THAT(error_of({"--bus", "udp:1", "--levels", "x"}), HasSubstr("--levels: 'x'"));
  EXPECT_THAT(error_of({"--bus", "udp:1", "--levels", "3", "--thermal-reweighting", "on"}),
              HasSubstr("--levels: '3': not with --thermal-reweighting on"));
  TempFile f("levels = 3\n");
  EXPECT_EQ(parse({"--bus", "udp:1", "--config", f.path()}).levels, 3);
  EXPECT_EQ(parse({"--bus", "udp:1", "--config", f.path(), "--levels", "2"}).levels, 2);
}

TEST(RtConfig, Calibration) {  // docs/calibration.md
  const DaemonConfig d = parse({"--bus", "udp:1"});
  EXPECT_EQ(d.calibrate_file, "");
  EXPECT_EQ(d.jacobian_file, "");
  EXPECT_EQ(d.calibrate_pattern, "hadamard");
  EXPECT_DOUBLE_EQ(d.calibrate_fraction, 0.02);
  EXPECT_EQ(d.calibrate_repeats, 2);
  const DaemonConfig c =
      parse({"--bus", "udp:1", "--calibrate", "out.json", "--calibrate-pattern", "one-strut",
             "--calibrate-fraction", "0.05", "--calibrate-repeats", "3", "--calibrate-settle-s",
             "0.5", "--calibrate-average-s", "0.1"});
  EXPECT_EQ(c.calibrate_file, "out.json");
  EXPECT_EQ(c.calibrate_pattern, "one-strut");
  EXPECT_DOUBLE_EQ(c.calibrate_fraction, 0.05);
  EXPECT_EQ(c.calibrate_repeats, 3);
  EXPECT_DOUBLE_EQ(c.calibrate_settle_s, 0.5);
  EXPECT_DOUBLE_EQ(c.calibrate_average_s, 0.1);
  EXPECT_THAT(error_of({"--bus", "udp:1", "--calibrate-fraction", "0.2"}),
              HasSubstr("--calibrate-fraction: '0.2'"));
  EXPECT_THAT(error_of({"--bus", "udp:1", "--calibrate-pattern", "random"}),
              HasSubstr("--calibrate-pattern: 'random'"));
  EXPECT_THAT(error_of({"--bus", "udp:1", "--calibrate", "a.json", "--jacobian", "b.json"}),
              HasSubstr("--calibrate and --jacobian: one at a time"));
  EXPECT_THAT(error_of({"--bus", "udp:1", "--calibrate", "a.json", "--status-polls", "0"}),
              HasSubstr("calibration needs the amplifiers' liveness"));
  EXPECT_THAT(error_of({"--bus", "udp:1", "--jacobian", "b.json", "--levels", "3"}),
              HasSubstr("--jacobian: not with --levels 3"));
  TempFile f("jacobian = j.json\n");
  EXPECT_EQ(parse({"--bus", "udp:1", "--config", f.path()}).jacobian_file, "j.json");
}

TEST(RtConfig, ConfigFileKeysAndPrecedence) {
  const TempFile f(
      "# daemon settings\n"
      "bus = udp:47001\n"
      "\n"
      "  rate   =  1000   # Hz\n"
      "weights = Wc\n"
      "allow-degraded = yes\n"
      "command = hold\n"
      "hold-alpha-urad = 12.5\n");
  // The flag overrides the file even when it comes before --config.
  const DaemonConfig c = parse({"--rate", "500", "--config", f.path(), "--priority", "10"});
  EXPECT_EQ(c.config_file, f.path());
  EXPECT_EQ(c.bus, "udp:47001");
  EXPECT_DOUBLE_EQ(c.rate_hz, 500.0);
  EXPECT_EQ(c.weights_name, "Wc");
  EXPECT_TRUE(c.allow_degraded);
  EXPECT_EQ(c.command, CommandSource::hold);
  EXPECT_DOUBLE_EQ(c.hold_alpha_urad, 12.5);
  EXPECT_EQ(c.priority, 10);
  EXPECT_EQ(parse({"--config=" + f.path()}).rate_hz, 1000.0);
}

TEST(RtConfig, ConfigFileValuesAreTakenWhole) {
  // CLI11's reader would split "1, 2,1,2,1,2" into an array; the weights stay one value.
  // Quotes around a value are removed.
  const TempFile f(
      "bus = \"udp:47002\"\nweights = 1, 2,1,2,1,2   # struts 2, 4, 6 favoured\n"
      "lcm-url = udpm://239.255.76.67:7667?ttl=0\n");
  const DaemonConfig c = parse({"--config", f.path()});
  EXPECT_EQ(c.bus, "udp:47002");
  EXPECT_EQ(c.weights_name, "custom");
  EXPECT_EQ(c.weights, (std::array<double, 6>{1, 2, 1, 2, 1, 2}));
  EXPECT_EQ(c.lcm_url, "udpm://239.255.76.67:7667?ttl=0");
}

TEST(RtConfig, ConfigFileErrorsNameFileLineAndKey) {
  {
    const TempFile f("bus = udp:1\nrate = fast\n");
    EXPECT_EQ(error_of({"--config", f.path()}),
              f.path() + ":2: rate: 'fast': not a number; allowed: 10 .. 20000 [Hz]");
  }
  {
    // A value the command line overrides is still checked: the file is wrong either way.
    const TempFile f("bus = udp:1\nrate = 5\n");
    EXPECT_THAT(error_of({"--config", f.path(), "--rate", "100"}),
                HasSubstr(f.path() + ":2: rate: '5': out of range"));
  }
  {
    const TempFile f("bus = udp:1\n\n# x\nspeed = 3\n");
    EXPECT_EQ(error_of({"--config", f.path()}),
              f.path() + ":4: unknown key 'speed' (keys are the long options of --help)");
  }
  {
    const TempFile f("bus udp:1\n");
    EXPECT_EQ(error_of({"--config", f.path()}),
              f.path() + ":1: 'bus udp:1': expected 'key = value'");
  }
  {
    const TempFile f("config = other.conf\n");
    EXPECT_EQ(error_of({"--config", f.path()}),
              f.path() + ":1: key 'config' is only allowed on the command line");
  }
  {
    const TempFile f("help = true\n");
    EXPECT_EQ(error_of({"--config", f.path()}),
              f.path() + ":1: key 'help' is only allowed on the command line");
  }
  {
    const TempFile f("bus = udp:1\nallow-degraded =\n");
    EXPECT_THAT(error_of({"--config", f.path()}),
                HasSubstr(f.path() + ":2: allow-degraded: '': not a boolean"));
  }
  {
    const TempFile f("rate = 100\n");  // no bus anywhere
    EXPECT_THAT(error_of({"--config", f.path()}), HasSubstr("--bus: required"));
  }
  EXPECT_EQ(error_of({"--config", "/nonexistent/primap.conf"}),
            "--config: '/nonexistent/primap.conf': cannot read: No such file or directory");
  EXPECT_EQ(error_of({"--config", "/tmp"}), "--config: '/tmp': cannot read: not a regular file");
  {
    const TempFile f("bus = udp:1\n");
    EXPECT_EQ(error_of({"--config", f.path(), "--config", f.path()}),
              "--config: At Most 1 required but received 2");
  }
}

TEST(RtConfig, ParseWeightsDirectly) {
  std::string name;
  const auto w = primap::daemon::parse_weights("Wb", &name);
  EXPECT_EQ(name, "Wb");
  EXPECT_EQ(w[0], 2.0);
  EXPECT_EQ(w[1], 1.0);
  try {
    (void)primap::daemon::parse_weights("1,1");
    FAIL() << "no throw";
  } catch (const primap::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("'1,1': expected 6 weights, got 2"));
  }
}

}  // namespace
