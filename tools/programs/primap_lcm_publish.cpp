/// \file primap_lcm_publish.cpp
/// `primap-lcm-publish`: a publisher of the project's LCM types (lcmtypes/) for recordings and
/// tests (docs/recordings.md).
///
///   --what command-spiral  pointing_command_t on --channel (PRIMAP_COMMAND) at --rate for
///                          --duration: the spiral of include/primap/control/command.hpp
///                          (SpiralCommand) sampled at the publishing time, seq 0, 1, 2, ...
///                          The external command source of the daemon's `--command lcm`.
///   --what known           --count messages of each project type (psd_sample_t on PRIMAP_PSD,
///                          pointing_command_t on PRIMAP_COMMAND, rt_status_t on PRIMAP_STATUS)
///                          whose every field follows from the message index, and --expect-json
///                          FILE: exactly what was published, for a reader to be compared with
///                          (tests/lcm/reader_test.sh). Doubles are written with round-trip
///                          precision; NaN is written as null.
///   --what replay-commands the pointing_command_t events of --channel in the LCM log --log FILE
///                          (read with LCM's own lcm::LogFile), published again on --channel with
///                          their recorded spacing, seq and angles, but utime re-stamped to now.
///                          lcm-logplayer replays the bytes as recorded, so their utime is as old
///                          as the recording and the daemon rejects every one as stale (a
///                          command older than 100 ms, src/messages/include/primap_msg/
///                          messages.hpp MessageLimits); this is the deliberate way to drive the
///                          daemon's `--command lcm` from a recording (docs/recordings.md,
///                          "Replay").
///
/// Encoding is lcm-gen's C++ (an encoder independent of the Python reader's decoder).

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <lcm/lcm-cpp.hpp>
#include <limits>
#include <string>

#include "primap/control/command.hpp"
#include "primap_lcm/pointing_command_t.hpp"
#include "primap_lcm/psd_sample_t.hpp"
#include "primap_lcm/rt_status_t.hpp"
#include "primap_support/cli.hpp"
#include "primap_support/clock.hpp"
#include "primap_support/json.hpp"
#include "primap_support/signals.hpp"

namespace {

using primap::support::Json;

struct Options {
  std::string what = "command-spiral";
  std::string lcm_url = "udpm://239.255.76.67:7667?ttl=0";
  std::string channel = "PRIMAP_COMMAND";
  double rate_hz = 500.0;
  double duration_s = 4.0;
  double amplitude_urad = 500.0;
  double turns = 2.0;
  double spiral_duration_s = 4.0;
  int count = 20;
  double interval_ms = 2.0;
  std::string expect_json;
  std::string log;
};

Options parse(int argc, char** argv) {
  namespace cli = primap::support::cli;
  Options o;
  CLI::App app{
      "Publishes the project's LCM messages: a spiral pointing command for the daemon's\n"
      "--command lcm, or a known set of every type for a reader test.",
      "primap-lcm-publish"};
  cli::add_help_flag(app, "this text");
  app.option_defaults()->always_capture_default()->multi_option_policy(
      CLI::MultiOptionPolicy::TakeLast);
  app.add_option("--what", o.what, "command-spiral, known or replay-commands")
      ->transform(cli::one_of({"command-spiral", "known", "replay-commands"}, "message set"));
  app.add_option("--log", o.log, "replay-commands: the LCM log to replay")->type_name("FILE");
  app.add_option("--lcm-url", o.lcm_url, "LCM provider URL")->type_name("URL");
  app.add_option("--channel", o.channel, "channel of the spiral command")->type_name("NAME");
  app.add_option("--rate", o.rate_hz, "command rate [Hz], 1 .. 10000")
      ->transform(cli::number_in(1, 10000, "[Hz]"));
  app.add_option("--duration", o.duration_s, "publish this long [s], 0.01 .. 1e6")
      ->transform(cli::number_in(0.01, 1e6, "[s]"));
  app.add_option("--spiral-amplitude-urad", o.amplitude_urad, "spiral radius a [urad], 0 .. 5000")
      ->transform(cli::number_in(0, 5000, "[urad]"));
  app.add_option("--spiral-turns", o.turns, "spiral revolutions, 0 .. 1000")
      ->transform(cli::number_in(0, 1000, ""));
  app.add_option("--spiral-duration-s", o.spiral_duration_s, "spiral duration T [s], 0.001 .. 1e6")
      ->transform(cli::number_in(0.001, 1e6, "[s]"));
  app.add_option("--count", o.count, "known: messages of each type, 1 .. 100000")
      ->transform(cli::integer_in(1, 100000, ""));
  app.add_option("--interval-ms", o.interval_ms, "known: pause between messages [ms], 0 .. 1000")
      ->transform(cli::number_in(0, 1000, "[ms]"));
  app.add_option("--expect-json", o.expect_json, "known: write what was published to FILE")
      ->type_name("FILE");
  const int status = cli::parse_command_line(app, argc, argv);
  if (status >= 0) std::exit(status);
  return o;
}

/// A double that JSON can hold: NaN becomes null (the reader test reads null as NaN).
Json number(double v) {
  return std::isfinite(v) ? Json(v) : Json(nullptr);
}

/// Message i of the known set: every field a different function of i, with negative values,
/// values that are not exact in decimal, the int16 extremes and (for one field) NaN.
primap_lcm::psd_sample_t known_psd(int i) {
  primap_lcm::psd_sample_t m{};
  m.utime = 1000000000LL + 500LL * i;
  m.seq = i;
  m.alpha = (i - 7) * 1.0e-6 / 3.0;
  m.beta = -std::ldexp(1.0 + i, -20) + 0.1;
  m.status = primap_lcm::psd_sample_t::STATUS_VALID | (i % 2 ? 8 : 0);
  return m;
}
primap_lcm::pointing_command_t known_command(int i) {
  primap_lcm::pointing_command_t m{};
  m.utime = 2000000000LL + 1000LL * i;
  m.seq = 100 + i;
  m.alpha_d = 5e-4 * std::cos(0.1 * i);
  m.beta_d = -5e-4 * std::sin(0.1 * i);
  return m;
}
primap_lcm::rt_status_t known_status(int i) {
  primap_lcm::rt_status_t m{};
  m.utime = 3000000000LL + 500LL * i;
  m.cycle = i;
  m.wake_latency_last_ns = 1000 + i;
  m.wake_latency_max_ns = 5000 + 2 * i;
  m.cycle_last_ns = -1;
  m.cycle_max_ns = std::numeric_limits<std::int64_t>::max() - i;
  m.last_status = -i;
  for (int k = 0; k < 6; ++k) {
    const int v = (k == 0) ? 32767 : (k == 1) ? -32768 : (i * 131 + k * 977) % 65536 - 32768;
    m.dac[k] = static_cast<std::int16_t>(v);
  }
  m.flags = i % 64;
  m.overruns = i / 3;
  m.stale_samples = i / 5;
  m.invalid_samples = i / 7;
  m.write_errors = 0;
  m.saturations = i;
  m.psd_seq = i - 1;
  m.command_seq = 100 + i;
  m.alpha = 1.0 / (i + 1);
  m.beta = -1.0 / (i + 3);
  m.alpha_d = 1e-300 * i;
  m.beta_d = -0.0;
  m.mode = i % 4;
  m.telemetry_drops = i;
  m.publish_failures = 2 * i;
  m.log_write_failures = 3 * i;
  m.psd_overwritten = 4 * i;
  m.psd_sequence_gaps = 5 * i;
  m.psd_resyncs = 6 * i;
  m.bus_kernel_drops = 7 * i;
  m.held_cycles = 8 * i;
  m.safe_cycles = 9 * i;
  m.engagements = 10 * i;
  m.amplifier_silent_cycles = 11 * i;
  m.locked_struts = i % 63;
  m.reconfigurations = i % 6;
  for (int k = 0; k < 6; ++k) {
    m.weights[k] = 1.0 + 0.125 * k + 1e-3 * i;
    m.strut_temperature_c[k] = (k == 5) ? std::nan("") : 20.0 + 0.7 * k + 0.01 * i;
  }
  m.weight_swaps = i / 2;
  return m;
}

Json to_json(const primap_lcm::psd_sample_t& m) {
  return Json{{"utime", m.utime},
              {"seq", m.seq},
              {"alpha", number(m.alpha)},
              {"beta", number(m.beta)},
              {"status", m.status}};
}
Json to_json(const primap_lcm::pointing_command_t& m) {
  return Json{{"utime", m.utime},
              {"seq", m.seq},
              {"alpha_d", number(m.alpha_d)},
              {"beta_d", number(m.beta_d)}};
}
Json to_json(const primap_lcm::rt_status_t& m) {
  Json dac = Json::array(), w = Json::array(), temp = Json::array();
  for (int k = 0; k < 6; ++k) {
    dac.push_back(m.dac[k]);
    w.push_back(number(m.weights[k]));
    temp.push_back(number(m.strut_temperature_c[k]));
  }
  return Json{{"utime", m.utime},
              {"cycle", m.cycle},
              {"wake_latency_last_ns", m.wake_latency_last_ns},
              {"wake_latency_max_ns", m.wake_latency_max_ns},
              {"cycle_last_ns", m.cycle_last_ns},
              {"cycle_max_ns", m.cycle_max_ns},
              {"last_status", m.last_status},
              {"dac", dac},
              {"flags", m.flags},
              {"overruns", m.overruns},
              {"stale_samples", m.stale_samples},
              {"invalid_samples", m.invalid_samples},
              {"write_errors", m.write_errors},
              {"saturations", m.saturations},
              {"psd_seq", m.psd_seq},
              {"command_seq", m.command_seq},
              {"alpha", number(m.alpha)},
              {"beta", number(m.beta)},
              {"alpha_d", number(m.alpha_d)},
              {"beta_d", number(m.beta_d)},
              {"mode", m.mode},
              {"telemetry_drops", m.telemetry_drops},
              {"publish_failures", m.publish_failures},
              {"log_write_failures", m.log_write_failures},
              {"psd_overwritten", m.psd_overwritten},
              {"psd_sequence_gaps", m.psd_sequence_gaps},
              {"psd_resyncs", m.psd_resyncs},
              {"bus_kernel_drops", m.bus_kernel_drops},
              {"held_cycles", m.held_cycles},
              {"safe_cycles", m.safe_cycles},
              {"engagements", m.engagements},
              {"amplifier_silent_cycles", m.amplifier_silent_cycles},
              {"locked_struts", m.locked_struts},
              {"reconfigurations", m.reconfigurations},
              {"weights", w},
              {"weight_swaps", m.weight_swaps},
              {"strut_temperature_c", temp}};
}

int publish_known(lcm::LCM& lcm, const Options& o) {
  Json psd = Json::array(), cmd = Json::array(), st = Json::array();
  const auto pause_ns = static_cast<std::int64_t>(o.interval_ms * 1e6);
  std::int64_t next = primap::support::monotonic_ns();
  for (int i = 0; i < o.count; ++i) {
    const auto p = known_psd(i);
    const auto c = known_command(i);
    const auto s = known_status(i);
    if (lcm.publish("PRIMAP_PSD", &p) != 0 || lcm.publish("PRIMAP_COMMAND", &c) != 0 ||
        lcm.publish("PRIMAP_STATUS", &s) != 0) {
      std::fprintf(stderr, "primap-lcm-publish: publish failed at message %d\n", i);
      return 1;
    }
    psd.push_back(to_json(p));
    cmd.push_back(to_json(c));
    st.push_back(to_json(s));
    next += pause_ns;
    primap::support::sleep_until(next);
  }
  if (!o.expect_json.empty()) {
    primap::support::write_json_file(
        o.expect_json, Json{{"PRIMAP_PSD", {{"type", "psd_sample_t"}, {"messages", psd}}},
                            {"PRIMAP_COMMAND", {{"type", "pointing_command_t"}, {"messages", cmd}}},
                            {"PRIMAP_STATUS", {{"type", "rt_status_t"}, {"messages", st}}}});
  }
  std::printf("primap-lcm-publish: published %d messages of each of 3 types\n", o.count);
  return 0;
}

int publish_spiral(lcm::LCM& lcm, const Options& o) {
  primap::SpiralParameters sp;
  sp.amplitude_rad = o.amplitude_urad * 1e-6;
  sp.turns = o.turns;
  sp.duration_s = o.spiral_duration_s;
  const primap::SpiralCommand spiral(sp);
  const auto period_ns = static_cast<std::int64_t>(1e9 / o.rate_hz);
  const std::int64_t t0 = primap::support::monotonic_ns();
  const auto end = t0 + static_cast<std::int64_t>(o.duration_s * 1e9);
  std::int64_t seq = 0, failures = 0;
  for (std::int64_t next = t0; next < end && !primap::support::stop_requested();
       next += period_ns) {
    primap::support::sleep_until(next);
    const std::int64_t now = primap::support::monotonic_ns();
    const primap::PointingAngles a = spiral.sample(static_cast<double>(now - t0) * 1e-9);
    primap_lcm::pointing_command_t m{};
    m.utime = now / 1000;
    m.seq = seq++;
    m.alpha_d = a.alpha;
    m.beta_d = a.beta;
    if (lcm.publish(o.channel, &m) != 0) ++failures;
  }
  std::printf("primap-lcm-publish: published %lld commands on %s (%lld failed)\n",
              static_cast<long long>(seq), o.channel.c_str(), static_cast<long long>(failures));
  return failures == 0 ? 0 : 1;
}

int replay_commands(lcm::LCM& lcm, const Options& o) {
  if (o.log.empty()) {
    std::fprintf(stderr, "primap-lcm-publish: --what replay-commands needs --log FILE\n");
    return 2;
  }
  lcm::LogFile log(o.log, "r");
  if (!log.good()) {
    std::fprintf(stderr, "primap-lcm-publish: cannot read the LCM log %s\n", o.log.c_str());
    return 1;
  }
  std::int64_t first_us = -1, t0 = 0, published = 0, skipped = 0, failures = 0;
  for (const lcm::LogEvent* e = log.readNextEvent();
       e != nullptr && !primap::support::stop_requested(); e = log.readNextEvent()) {
    if (e->channel != o.channel) continue;
    primap_lcm::pointing_command_t m{};
    if (m.decode(e->data, 0, static_cast<int>(e->datalen)) < 0) {
      ++skipped;  // not a pointing_command_t
      continue;
    }
    if (first_us < 0) {
      first_us = e->timestamp;
      t0 = primap::support::monotonic_ns();
    }
    primap::support::sleep_until(t0 + (e->timestamp - first_us) * 1000);
    m.utime = primap::support::monotonic_us();
    if (lcm.publish(o.channel, &m) == 0) {
      ++published;
    } else {
      ++failures;
    }
  }
  std::printf(
      "primap-lcm-publish: replayed %lld commands of %s on %s (re-stamped; %lld not "
      "decodable, %lld failed)\n",
      static_cast<long long>(published), o.log.c_str(), o.channel.c_str(),
      static_cast<long long>(skipped), static_cast<long long>(failures));
  return failures == 0 && published > 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  try {
    o = parse(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "primap-lcm-publish: %s\n", e.what());
    return 2;
  }
  try {
    primap::support::install_stop_handlers();
    lcm::LCM lcm(o.lcm_url);
    if (!lcm.good()) {
      std::fprintf(stderr, "primap-lcm-publish: cannot open LCM at %s\n", o.lcm_url.c_str());
      return 1;
    }
    if (o.what == "known") return publish_known(lcm, o);
    if (o.what == "replay-commands") return replay_commands(lcm, o);
    return publish_spiral(lcm, o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "primap-lcm-publish: %s\n", e.what());
    return 1;
  }
}
