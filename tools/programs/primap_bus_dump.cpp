/// \file primap_bus_dump.cpp
/// `primap-bus-dump`: a listening node on the amplifier bus, like candump, for both transports
/// (`--bus socketcan:IFACE` or `--bus udp:PORT`, src/bus/include/primap_bus/transport.hpp). It
/// prints every frame in candump's layout (docs/can-protocol.md section 9), optionally decoded,
/// and on exit a summary: frames per kind, the last command seen and how many safe commands
/// closed the recording, so a test can check what the last frames on the bus were (e.g. zero
/// commands after the daemon's SIGTERM) from a node that is neither daemon nor amplifier.
/// `--timestamps` prefixes each line with the kernel's receive time of the frame, like
/// `candump -t a`: `(SECONDS.NANOSECONDS)` on CLOCK_REALTIME from SIOCGSTAMPNS, so the interval
/// between two frames does not depend on when this (normally scheduled) listener got to read
/// them; a `*` after the closing parenthesis marks a frame the kernel gave no stamp for (the
/// time of the read instead).

#include <linux/sockios.h>
#include <sys/ioctl.h>
#include <time.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <memory>
#include <string>

#include "primap_bus/transport.hpp"
#include "primap_support/cli.hpp"
#include "primap_support/clock.hpp"
#include "primap_support/json.hpp"
#include "primap_support/signals.hpp"

namespace {

struct Options {
  std::string bus;
  double duration_s = -1.0;
  std::string summary_json;
  bool quiet = false;
  bool decode = false;
  bool timestamps = false;
};

/// The command line (CLI11). Exits with 0 after --help, 2 on a bad option (cli.hpp).
Options parse(int argc, char** argv) {
  namespace cli = primap::support::cli;
  Options o;
  CLI::App app{
      "Listens on the amplifier bus and prints every frame like candump:\n"
      "  SPEC  ID  [LEN]  BYTES      (FD lengths with two digits, classic with one)\n"
      "SIGINT/SIGTERM end it; the summary goes to stderr (and --summary-json).",
      "primap-bus-dump"};
  cli::add_help_flag(app, "this text");
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  app.add_option("--bus", o.bus, "socketcan:IFACE or udp:PORT")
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
  app.add_option("--duration", o.duration_s, "listen S seconds (default: until a signal)")
      ->type_name("S")
      ->transform(cli::number_in(0.0, 1e7, "[s]"));
  app.add_option("--summary-json", o.summary_json, "write the summary as one JSON document")
      ->type_name("FILE");
  app.add_flag("--quiet", o.quiet, "no per-frame output, only the summary")
      ->transform(cli::boolean());
  app.add_flag("--decode", o.decode,
               "add the protocol decoding (docs/can-protocol.md) after each frame")
      ->transform(cli::boolean());
  app.add_flag("--timestamps", o.timestamps,
               "prefix each frame with its kernel receive time (SECONDS.NANOSECONDS) on "
               "CLOCK_REALTIME, like candump -t a")
      ->transform(cli::boolean());
  const int status = cli::parse_command_line(app, argc, argv);
  if (status >= 0) std::exit(status);
  return o;
}

struct Counts {
  std::uint64_t frames = 0, commands = 0, commands_invalid = 0, enabled_commands = 0,
                safe_commands = 0;
  std::uint64_t statuses = 0, statuses_invalid = 0, thermal = 0, thermal_invalid = 0,
                emergencies = 0, other = 0;
  std::uint64_t trailing_safe = 0;  ///< safe commands since the last enabled one
  bool have_command = false;
  primap::bus::StrutCommand last{};
  bool last_classic = false;
};

/// The kernel's receive time of the frame read last from `fd` (SIOCGSTAMPNS); `stamped` false
/// when there is none (then the time now).
timespec receive_time(int fd, bool& stamped) {
  timespec ts{};
  stamped = ::ioctl(fd, SIOCGSTAMPNS, &ts) == 0;
  if (!stamped) ::clock_gettime(CLOCK_REALTIME, &ts);
  return ts;
}

void print_frame(const std::string& spec, const primap::bus::CanFrame& f, bool decode,
                 const char* note, const timespec* ts = nullptr, bool stamped = true) {
  if (ts != nullptr) {
    std::printf("(%lld.%09ld)%s ", static_cast<long long>(ts->tv_sec), ts->tv_nsec,
                stamped ? "" : "*");
  }
  std::printf("%s  %03X  [%0*u] ", spec.c_str(), static_cast<unsigned>(f.id),
              (f.flags & primap::bus::kCanFlagFd) ? 2 : 1, static_cast<unsigned>(f.len));
  for (int i = 0; i < f.len; ++i) std::printf(" %02X", f.data[static_cast<std::size_t>(i)]);
  if (decode && note[0] != '\0') std::printf("   # %s", note);
  std::printf("\n");
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  try {
    o = parse(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "primap-bus-dump: %s\n", e.what());
    return 2;
  }
  try {
    primap::support::install_stop_handlers();
    std::unique_ptr<primap::bus::Bus> bus = primap::bus::open_bus(o.bus);
    if (o.timestamps) {
      // The first SIOCGSTAMPNS switches the socket's receive timestamps on (it fails with
      // ENOENT: nothing received yet); from then on every frame carries its kernel stamp.
      bool ignored = false;
      (void)receive_time(bus->fd(), ignored);
    }
    // Ready marker on stderr: scripts wait for it before starting the nodes they record.
    std::fprintf(stderr, "primap-bus-dump: listening on %s\n", o.bus.c_str());
    const std::int64_t t_end = o.duration_s >= 0 ? primap::support::monotonic_ns() +
                                                       static_cast<std::int64_t>(o.duration_s * 1e9)
                                                 : INT64_MAX;
    Counts c;
    primap::bus::ClassicCommandLatch latch;
    char note[160];
    while (!primap::support::stop_requested()) {
      const std::int64_t now = primap::support::monotonic_ns();
      if (now >= t_end) break;
      const std::int64_t left_ms = (t_end - now) / 1000000;
      if (!bus->wait_readable(static_cast<int>(left_ms < 100 ? left_ms + 1 : 100))) continue;
      primap::bus::CanFrame f{};
      while (bus->read(f) == primap::bus::BusResult::ok) {
        ++c.frames;
        note[0] = '\0';
        primap::bus::StrutCommand cmd{};
        bool latched = false;
        primap::bus::DecodeStatus st = primap::bus::DecodeStatus::ok;
        switch (primap::bus::message_kind(f)) {
          case primap::bus::MessageKind::command:
            st = primap::bus::decode_command(f, cmd);
            latched = st == primap::bus::DecodeStatus::ok;
            break;
          case primap::bus::MessageKind::command_classic_a:
          case primap::bus::MessageKind::command_classic_b:
            st = latch.push(f, cmd, latched);
            break;
          case primap::bus::MessageKind::status: {
            primap::bus::AmplifierStatus s{};
            st = primap::bus::decode_status(f, s);
            if (st == primap::bus::DecodeStatus::ok) {
              ++c.statuses;
              std::snprintf(
                  note, sizeof note, "status amp %u state %u faults 0x%02X current %d seq %u hb %u",
                  static_cast<unsigned>(s.index), static_cast<unsigned>(s.state),
                  static_cast<unsigned>(s.faults), s.measured_current,
                  static_cast<unsigned>(s.last_sequence), static_cast<unsigned>(s.heartbeat));
            } else {
              ++c.statuses_invalid;
            }
            break;
          }
          case primap::bus::MessageKind::thermal: {
            primap::bus::ThermalStatus t{};
            st = primap::bus::decode_thermal(f, t);
            if (st == primap::bus::DecodeStatus::ok) {
              ++c.thermal;
              std::snprintf(note, sizeof note,
                            "thermal amp %u winding %.2f C housing %.2f C limit %d flags 0x%02X",
                            static_cast<unsigned>(t.index),
                            primap::bus::celsius_from_centi(t.winding_centi_c),
                            primap::bus::celsius_from_centi(t.housing_centi_c), t.current_limit,
                            static_cast<unsigned>(t.flags));
            } else {
              ++c.thermal_invalid;
            }
            break;
          }
          case primap::bus::MessageKind::emergency: {
            primap::bus::EmergencyStop e{};
            st = primap::bus::decode_emergency(f, e);
            if (st == primap::bus::DecodeStatus::ok) {
              ++c.emergencies;
              std::snprintf(note, sizeof note,
                            "emergency source %u reason %u faults 0x%02X seq %u repeat %u",
                            static_cast<unsigned>(e.source), static_cast<unsigned>(e.reason),
                            static_cast<unsigned>(e.faults), static_cast<unsigned>(e.sequence),
                            static_cast<unsigned>(e.repeat));
            }
            break;
          }
          case primap::bus::MessageKind::unknown:
            ++c.other;
            break;
        }
        const primap::bus::MessageKind kind = primap::bus::message_kind(f);
        const bool is_command = kind == primap::bus::MessageKind::command ||
                                kind == primap::bus::MessageKind::command_classic_a ||
                                kind == primap::bus::MessageKind::command_classic_b;
        if (is_command && st != primap::bus::DecodeStatus::ok &&
            st != primap::bus::DecodeStatus::unmatched_half) {
          ++c.commands_invalid;
          std::snprintf(note, sizeof note, "invalid command: %s", primap::bus::to_string(st));
        }
        if (latched) {
          ++c.commands;
          c.have_command = true;
          c.last = cmd;
          c.last_classic = kind != primap::bus::MessageKind::command;
          if (cmd.flags & primap::bus::kCommandEnable) {
            ++c.enabled_commands;
            c.trailing_safe = 0;
          } else {
            ++c.safe_commands;
            ++c.trailing_safe;
          }
          std::snprintf(note, sizeof note, "command seq %u %s req 0x%02X dac %d %d %d %d %d %d",
                        static_cast<unsigned>(cmd.sequence),
                        (cmd.flags & primap::bus::kCommandEnable) ? "ENABLE" : "SAFE",
                        static_cast<unsigned>(cmd.status_request), cmd.dac[0], cmd.dac[1],
                        cmd.dac[2], cmd.dac[3], cmd.dac[4], cmd.dac[5]);
        }
        if (!o.quiet) {
          if (o.timestamps) {
            bool stamped = false;
            const timespec ts = receive_time(bus->fd(), stamped);
            print_frame(o.bus, f, o.decode, note, &ts, stamped);
          } else {
            print_frame(o.bus, f, o.decode, note);
          }
        }
      }
    }
    std::fflush(stdout);
    const primap::support::Json j = {
        {"program", "primap-bus-dump"},
        {"bus", o.bus},
        {"frames", c.frames},
        {"commands", c.commands},
        {"commands_invalid", c.commands_invalid},
        {"enabled_commands", c.enabled_commands},
        {"safe_commands", c.safe_commands},
        {"trailing_safe_commands", c.trailing_safe},
        {"statuses", c.statuses},
        {"statuses_invalid", c.statuses_invalid},
        {"thermal_statuses", c.thermal},
        {"thermal_statuses_invalid", c.thermal_invalid},
        {"emergencies", c.emergencies},
        {"other_frames", c.other},
        {"kernel_drops", bus->stats().rx_kernel_drops},
        {"last_command",
         {{"received", c.have_command},
          {"sequence", c.last.sequence},
          {"enable", (c.last.flags & primap::bus::kCommandEnable) != 0},
          {"classic", c.last_classic},
          {"dac", c.last.dac}}}};
    if (!o.summary_json.empty()) primap::support::write_json_file(o.summary_json, j);
    std::fprintf(stderr,
                 "primap-bus-dump: %llu frames: %llu commands (%llu enabled, %llu safe, %llu "
                 "trailing safe), "
                 "%llu statuses, %llu emergencies\n",
                 static_cast<unsigned long long>(c.frames),
                 static_cast<unsigned long long>(c.commands),
                 static_cast<unsigned long long>(c.enabled_commands),
                 static_cast<unsigned long long>(c.safe_commands),
                 static_cast<unsigned long long>(c.trailing_safe),
                 static_cast<unsigned long long>(c.statuses),
                 static_cast<unsigned long long>(c.emergencies));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "primap-bus-dump: %s\n", e.what());
    return 1;
  }
  return 0;
}
