/// \file primap_rt_loop.cpp
/// `primap-rt-loop`: the hard-real-time pointing daemon (docs/rt-loop.md).
///
/// Threads (all created after the configuration has been validated and every resource opened):
///  - real-time thread "primap-rt" (SCHED_FIFO, locked memory): wakes every period with
///    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME), takes the newest PSD sample and command
///    from LatestValue mailboxes, runs the PointingController (paper Figure 3) or commands the
///    safe output, writes the cycle's command frame(s) to the amplifier bus without blocking and
///    pushes telemetry into an SpscQueue. Steady-state system calls: clock_nanosleep, the
///    (vDSO) clock read and the bus write (sendto / send). No LCM, no allocation, no lock.
///  - LCM receive thread: owns the receiving lcm::LCM, decodes and validates PSD samples and
///    commands (messages.hpp) and writes the accepted ones into the mailboxes.
///  - publisher thread: drains the telemetry ring into the LCM status channel (its own
///    publish-only lcm::LCM) and the optional CSV log.
///  - bus status reader: a second node on the amplifier bus (so the RT thread never reads)
///    that decodes amplifier status and emergency frames and publishes the amplifiers' latched
///    fault bits to the RT thread through one atomic word.
///  - thermal supervisor "primap-thermal" (--thermal-reweighting on; normal scheduling, at most
///    10 Hz): maps the winding temperatures the bus reader decoded from the amplifiers' thermal
///    status frames to W1, prepares a second PointingMapping with them (set_weights, for the
///    struts the real-time thread has locked) and publishes it through a DoubleBuffer; the
///    real-time thread takes it at a cycle boundary (rt_cycle.hpp, "Thermal re-weighting").
///  - main thread: blocks SIGINT/SIGTERM/SIGHUP/SIGQUIT for every thread and waits for them
///  (sigtimedwait) or
///    for --duration, then stops the RT thread (which sends --safe-frames zero-current commands
///    as its last frames), stops the others and prints the summary.

#include <pthread.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <lcm/lcm-cpp.hpp>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>

#include "alloc_probe.hpp"
#include "calibration.hpp"
#include "config.hpp"
#include "controller_setup.hpp"
#include "daemon_namespaces.hpp"
#include "primap/control/command.hpp"
#include "primap/control/controller.hpp"
#include "primap/rt/latest_value.hpp"
#include "primap/rt/spsc_queue.hpp"
#include "primap_bus/can_protocol.hpp"
#include "primap_bus/transport.hpp"
#include "primap_msg/messages.hpp"
#include "primap_support/files.hpp"
#include "rt_cycle.hpp"
#include "rt_policy.hpp"
#include "rt_thread.hpp"
#include "summary.hpp"
#include "thermal_supervisor.hpp"

namespace primap {
namespace daemon {
namespace {

/// The controller's command/measurement pair type (command.hpp), not the LCM mirror
/// msg::PointingCommand of messages.hpp.
using Pointing = primap::PointingAngles;

constexpr std::size_t kTelemetryCapacity = 8192;  // 4 s of telemetry at 2 kHz
constexpr std::size_t kRtStackBytes = 512 * 1024;
constexpr std::size_t kRtStackPrefault = 256 * 1024;
constexpr std::size_t kHeapPrefault = 64u * 1024u * 1024u;

/// A PSD sample as handed to the RT thread (the mailbox's initial value has seq = -1: none).
PsdSample no_sample() {
  PsdSample s;
  s.seq = -1;
  return s;
}

/// State shared between the threads; allocated once before any thread starts.
struct Shared {
  LatestValue<PsdSample> psd{no_sample()};
  LatestValue<msg::PointingCommand> command{};
  SpscQueue<RtTelemetry, kTelemetryCapacity> telemetry;
  std::atomic<bool> stop_rt{false};
  std::atomic<bool> stop_aux{false};
  /// The RT thread has written its last (zero-current) frame.
  std::atomic<bool> rt_done{false};
  std::atomic<long> rt_tid{0};
  /// Receive-side rejections (PSD), for the telemetry's invalid_samples field.
  std::atomic<std::int64_t> rx_psd_rejected{0};
  std::atomic<std::int64_t> rx_psd_out_of_range{0};  ///< of those, psd_beyond_range()
  /// Byte i (0..5): latched fault bits (kFaultLatchingMask) last reported by amplifier i;
  /// kHardStopBit: an emergency stop from the operator or another controller was received.
  std::atomic<std::uint64_t> amplifier_faults{0};
  /// [ns] CLOCK_MONOTONIC reception time of amplifier i's last status (-1: none yet), and the
  /// current it reported [counts] (stored before the time, so a reader that sees the time sees
  /// that status's current or a newer one).
  std::array<std::atomic<std::int64_t>, kAmplifierCount> status_rx_ns{};
  std::array<std::atomic<std::int16_t>, kAmplifierCount> measured_current{};
  std::array<std::atomic<std::uint16_t>, kAmplifierCount> status_sequence{};
  /// The CAN controller reported bus-off (SocketCAN error frames).
  std::atomic<bool> bus_off{false};
  /// The hold sender (hold_main): the last frame the real-time thread wrote and when.
  LatestValue<StrutCommand> last_frame{};
  std::atomic<std::int64_t> last_write_ns{-1};
  /// Set by the real-time thread before its shutdown frames; hold_busy is up while the hold
  /// sender is between checking hold_enabled and finishing its write.
  std::atomic<bool> hold_enabled{true};
  std::atomic<int> hold_busy{0};
  std::atomic<std::int64_t> hold_frames{0};
  /// Drop accounting (docs/rt-loop.md, "Counters"): PSD samples written into the mailbox, the
  /// receive validator's sequence gaps and resyncs, the status socket's kernel drops.
  std::atomic<std::int64_t> psd_written{0};
  std::atomic<std::int64_t> psd_sequence_gaps{0};
  std::atomic<std::int64_t> psd_resyncs{0};
  std::atomic<std::int64_t> bus_kernel_drops{0};
  std::atomic<std::int64_t> psd_taken_final{
      0};  ///< new samples the real-time thread read, at its end
  /// Thermal status (protocol 4.6) of amplifier i, from the bus reader: winding temperature
  /// [0.01 C] (kNoTemperature: none yet) and flags. Read by the supervisor and the publisher.
  static constexpr std::int32_t kNoTemperature = INT32_MIN;
  std::array<std::atomic<std::int32_t>, kAmplifierCount> winding_centi_c{};
  std::array<std::atomic<std::uint8_t>, kAmplifierCount> thermal_flags{};
  /// The struts the real-time cycle has locked (RtCycle::locked_struts()), for the supervisor.
  std::atomic<std::uint8_t> locked_struts{0};
  /// The six winding temperatures [C], NaN where none was reported.
  std::array<double, 6> temperatures_c() const noexcept {
    std::array<double, 6> t{};
    for (std::size_t i = 0; i < 6; ++i) {
      const std::int32_t c = winding_centi_c[i].load(std::memory_order_relaxed);
      t[i] = c == kNoTemperature ? std::numeric_limits<double>::quiet_NaN() : 0.01 * c;
    }
    return t;
  }
  Shared() {
    for (auto& t : winding_centi_c) t.store(kNoTemperature, std::memory_order_relaxed);
    for (auto& t : status_rx_ns) t.store(-1, std::memory_order_relaxed);
    for (auto& m : measured_current) m.store(0, std::memory_order_relaxed);
  }
};

long this_tid() {
  return static_cast<long>(::syscall(SYS_gettid));
}

void set_thread_name(const char* name) {
  ::prctl(PR_SET_NAME, name, 0, 0, 0);
}

// ------------------------------------------------------------------------------------------------
// Real-time thread
// ------------------------------------------------------------------------------------------------

/// A test hook between the real-time thread and the bus (--inject-write-errors): within its
/// window every write fails as a full transmit queue (ENOBUFS) would, without reaching the bus.
struct WriteFaultInjector {
  std::int64_t from_ns = -1;  ///< [ns] CLOCK_MONOTONIC start of the window (-1: off)
  std::int64_t to_ns = -1;    ///< [ns] its end
  std::int64_t injected = 0;  ///< frames refused by the injector
  bool active(std::int64_t now_ns) const noexcept {
    return from_ns >= 0 && now_ns >= from_ns && now_ns < to_ns;
  }
};

struct RtContext {
  const DaemonConfig* cfg = nullptr;
  Shared* shared = nullptr;
  Bus* bus = nullptr;
  RtCycle* cycle = nullptr;
  LoopStats* stats = nullptr;
  WriteFaultInjector* inject = nullptr;
  CalibrationSequencer* calibration = nullptr;  ///< --calibrate: calibration_main runs instead
};

/// Writes one command (FD frame or classic pair); returns the number of failed frame writes.
int write_command(Bus& bus, FrameFormat fmt, const StrutCommand& c,
                  WriteFaultInjector* inject = nullptr, std::int64_t now_ns = 0) noexcept {
  if (inject != nullptr && inject->active(now_ns)) {
    const int n = fmt == FrameFormat::fd ? 1 : 2;
    inject->injected += n;
    return n;
  }
  int failed = 0;
  if (fmt == FrameFormat::fd) {
    CanFrame f;
    if (encode_command(c, f) != Status::ok) return 1;
    if (bus.write(f) != BusResult::ok) ++failed;
  } else {
    CanFrame a;
    CanFrame b;
    if (encode_command_classic(c, a, b) != Status::ok) return 2;
    if (bus.write(a) != BusResult::ok) ++failed;
    if (bus.write(b) != BusResult::ok) ++failed;
  }
  return failed;
}

/// The real-time thread: wake, read, step, write, push (rt_cycle.hpp has every decision).
void* rt_main(void* arg) {
  RtContext& c = *static_cast<RtContext*>(arg);
  const DaemonConfig& cfg = *c.cfg;
  Shared& sh = *c.shared;
  LoopStats& st = *c.stats;
  RtCycle& cycle = *c.cycle;
  set_thread_name("primap-rt-init");
  sh.rt_tid.store(this_tid(), std::memory_order_release);
  prefault_stack(kRtStackPrefault);

  const std::int64_t period = cfg.period_ns();
  const std::int64_t warmup = cfg.warmup_cycles();
  const FrameFormat fmt = cfg.bus_format;

  CycleInput in;
  CycleOutput out;
  in.sample = no_sample();
  std::int64_t psd_taken = 0;
  std::int64_t deadline = monotonic_ns() + period;
  while (!sh.stop_rt.load(std::memory_order_relaxed)) {
    sleep_until(deadline);
    in.wake_ns = monotonic_ns();
    in.deadline_ns = deadline;
    if (cycle.cycle() == warmup) {
      // Steady state from here: the name change is the marker the timing test looks for in
      // the thread's strace (the last system call that is not sleep, clock or bus write).
      set_thread_name("primap-rt");
      alloc_probe::arm_this_thread();
      st.alloc_probe_armed = true;
      if (cfg.selftest_rt_alloc) alloc_probe::allocate_once_for_selftest();
    }
    // --- read ---
    if (sh.psd.read(in.sample)) ++psd_taken;
    in.psd_overwritten =
        sh.psd_written.load(std::memory_order_acquire) - psd_taken;  // (one may still be in flight)
    in.psd_sequence_gaps = sh.psd_sequence_gaps.load(std::memory_order_relaxed);
    in.psd_resyncs = sh.psd_resyncs.load(std::memory_order_relaxed);
    in.bus_kernel_drops = sh.bus_kernel_drops.load(std::memory_order_relaxed);
    in.telemetry_drops = st.telemetry_drops;
    if (sh.command.read(in.lcm_command)) in.have_lcm_command = true;
    in.amplifier_faults = sh.amplifier_faults.load(std::memory_order_acquire);
    for (std::size_t i = 0; i < static_cast<std::size_t>(kAmplifierCount); ++i) {
      in.status_rx_ns[i] = sh.status_rx_ns[i].load(std::memory_order_acquire);
      in.measured_current[i] = sh.measured_current[i].load(std::memory_order_relaxed);
      in.status_sequence[i] = sh.status_sequence[i].load(std::memory_order_relaxed);
    }
    in.bus_off = sh.bus_off.load(std::memory_order_relaxed);
    in.receive_rejects = sh.rx_psd_rejected.load(std::memory_order_relaxed);
    in.receive_out_of_range = sh.rx_psd_out_of_range.load(std::memory_order_relaxed);
    // --- step, write ---
    cycle.step(in, out);
    if (cycle.locked_struts() != sh.locked_struts.load(std::memory_order_relaxed)) {
      sh.locked_struts.store(cycle.locked_struts(),
                             std::memory_order_release);  // for the thermal supervisor
    }
    const int failed = write_command(*c.bus, fmt, out.frame, c.inject, in.wake_ns);
    const std::int64_t end = monotonic_ns();
    std::int64_t missed = 0;
    deadline = next_deadline(deadline, period, end, missed);
    cycle.on_write_result(failed, end - in.wake_ns, missed);
    sh.last_frame.write(out.frame);
    sh.last_write_ns.store(end, std::memory_order_release);
    // --- push ---
    if (out.telemetry_due) {
      if (missed > 0) out.telemetry.flags |= rt_flags::overrun;
      if (!sh.telemetry.try_push(out.telemetry)) ++st.telemetry_drops;
    }
  }

  // --- shutdown: the last frames on the bus are zero-current commands, one per period ---
  // First the hold sender is switched off and any write of its still in flight waits out
  // (bounded: one frame write), so nothing it sends can follow the zero-current frames.
  sh.hold_enabled.store(false, std::memory_order_seq_cst);
  while (sh.hold_busy.load(std::memory_order_seq_cst) != 0) {
    sleep_until(monotonic_ns() + 20000);  // let a lower-priority hold sender on this CPU finish
  }
  for (int i = 0; i < cfg.safe_frames; ++i) {
    sleep_until(deadline);
    st.write_errors += write_command(*c.bus, fmt, cycle.shutdown_frame());
    deadline += period;
  }
  st.cycles = cycle.cycle();
  sh.psd_taken_final.store(psd_taken, std::memory_order_release);
  st.rt_allocations = alloc_probe::this_thread_count();
  alloc_probe::disarm_this_thread();
  set_thread_name("primap-rt-done");
  sh.rt_done.store(true, std::memory_order_release);
  return nullptr;
}

/// The real-time thread of `--calibrate` (calibration.hpp): the same wake/read/write/hold rules
/// as rt_main, with CalibrationSequencer::step in place of the loop, until the sequencer is done
/// or aborted (any fault, or stop_rt from a signal); then the zero-current frames.
void* calibration_main(void* arg) {
  RtContext& c = *static_cast<RtContext*>(arg);
  const DaemonConfig& cfg = *c.cfg;
  Shared& sh = *c.shared;
  CalibrationSequencer& seq = *c.calibration;
  set_thread_name("primap-calib");
  sh.rt_tid.store(this_tid(), std::memory_order_release);
  prefault_stack(kRtStackPrefault);
  const std::int64_t period = cfg.period_ns();
  CalibrationInput in;
  in.sample = no_sample();
  alloc_probe::arm_this_thread();
  std::int64_t deadline = monotonic_ns() + period;
  while (!seq.finished()) {
    sleep_until(deadline);
    in.wake_ns = monotonic_ns();
    sh.psd.read(in.sample);
    in.amplifier_faults = sh.amplifier_faults.load(std::memory_order_acquire);
    for (std::size_t i = 0; i < static_cast<std::size_t>(kAmplifierCount); ++i)
      in.status_rx_ns[i] = sh.status_rx_ns[i].load(std::memory_order_acquire);
    in.stop_requested = sh.stop_rt.load(std::memory_order_relaxed);
    const StrutCommand frame = seq.step(in);
    seq.on_write_result(write_command(*c.bus, cfg.bus_format, frame, c.inject, in.wake_ns));
    const std::int64_t end = monotonic_ns();
    std::int64_t missed = 0;
    deadline = next_deadline(deadline, period, end, missed);
    sh.last_frame.write(frame);
    sh.last_write_ns.store(end, std::memory_order_release);
  }
  sh.hold_enabled.store(false, std::memory_order_seq_cst);
  while (sh.hold_busy.load(std::memory_order_seq_cst) != 0) sleep_until(monotonic_ns() + 20000);
  for (int i = 0; i < cfg.safe_frames; ++i) {
    sleep_until(deadline);
    c.stats->write_errors += write_command(*c.bus, cfg.bus_format, seq.safe_frame());
    deadline += period;
  }
  c.stats->rt_allocations = alloc_probe::this_thread_count();
  alloc_probe::disarm_this_thread();
  sh.rt_done.store(true, std::memory_order_release);
  return nullptr;
}

// ------------------------------------------------------------------------------------------------
// LCM receive thread
// ------------------------------------------------------------------------------------------------

class Receiver {
 public:
  Receiver(Shared& sh, ReceiveStats& st, const MessageLimits& limits)
      : sh_(sh), st_(st), psd_validator_(limits), command_validator_(limits) {}

  void on_psd(const lcm::ReceiveBuffer* rbuf, const std::string& /*channel*/) {
    ++st_.psd_received;
    primap_lcm::psd_sample_t m;
    if (m.decode(rbuf->data, 0, rbuf->data_size) < 0) {
      ++st_.psd_decode_errors;
      sh_.rx_psd_rejected.fetch_add(1, std::memory_order_relaxed);
      return;
    }
    const PsdSample s = to_psd_sample(m);
    const MessageCheck r = psd_validator_.check(s, monotonic_now_us());
    if (r != MessageCheck::ok) {
      ++st_.psd_rejected[static_cast<std::size_t>(r)];
      if (psd_beyond_range(s, r)) sh_.rx_psd_out_of_range.fetch_add(1, std::memory_order_relaxed);
      sh_.rx_psd_rejected.fetch_add(1, std::memory_order_relaxed);
      return;
    }
    ++st_.psd_accepted;
    sh_.psd.write(s);
    sh_.psd_written.fetch_add(1, std::memory_order_release);
    sh_.psd_sequence_gaps.store(static_cast<std::int64_t>(psd_validator_.sequence().gaps()),
                                std::memory_order_relaxed);
    sh_.psd_resyncs.store(static_cast<std::int64_t>(psd_validator_.sequence().resyncs()),
                          std::memory_order_relaxed);
  }

  void on_command(const lcm::ReceiveBuffer* rbuf, const std::string& /*channel*/) {
    ++st_.command_received;
    primap_lcm::pointing_command_t m;
    if (m.decode(rbuf->data, 0, rbuf->data_size) < 0) {
      ++st_.command_decode_errors;
      return;
    }
    const msg::PointingCommand c = to_pointing_command(m);
    const MessageCheck r = command_validator_.check(c, monotonic_now_us());
    if (r != MessageCheck::ok) {
      ++st_.command_rejected[static_cast<std::size_t>(r)];
      return;
    }
    ++st_.command_accepted;
    sh_.command.write(c);
  }

 private:
  Shared& sh_;
  ReceiveStats& st_;
  PsdSampleValidator psd_validator_;
  CommandValidator command_validator_;
};

/// Start-up handshake of the receive thread.
struct RxStart {
  std::atomic<int> state{0};  ///< 0 starting, 1 subscribed, -1 subscription failed
  int sched_rc = 0;           ///< pthread_setschedparam result (0: SCHED_FIFO)
};

/// The LCM receive thread. It makes itself SCHED_FIFO at --rx-priority BEFORE subscribing:
/// liblcm's udpm provider starts its own socket-reading thread at the first subscribe, and that
/// thread inherits the policy of the thread that creates it (pthread's default inheritance), so
/// the whole sample path runs at the documented real-time priority (docs/rt-loop.md, "Threads").
void receive_main(lcm::LCM* lcm, Shared* sh, const DaemonConfig* cfg, Receiver* receiver,
                  RxStart* start) {
  set_thread_name("primap-lcm-rx");
  if (cfg->rx_priority > 0) {
    sched_param sp{};
    sp.sched_priority = cfg->rx_priority;
    start->sched_rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
  }
  const bool ok =
      lcm->subscribe(cfg->psd_channel, &Receiver::on_psd, receiver) != nullptr &&
      (cfg->command != CommandSource::lcm ||
       lcm->subscribe(cfg->command_channel, &Receiver::on_command, receiver) != nullptr);
  start->state.store(ok ? 1 : -1, std::memory_order_release);
  if (!ok) return;
  while (!sh->stop_aux.load(std::memory_order_relaxed)) {
    if (lcm->handleTimeout(20) < 0) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

// ------------------------------------------------------------------------------------------------
// Publisher thread
// ------------------------------------------------------------------------------------------------

struct PublisherCounts {
  std::int64_t taken = 0;  ///< records taken from the ring
  std::int64_t published = 0;
  std::int64_t publish_failures = 0;  ///< LCM refused the message
  std::int64_t logged = 0;
  std::int64_t log_write_failures = 0;  ///< records the log file did not take
};

/// Drains the telemetry ring into the status channel and the CSV log. Every record taken is
/// published or counted as a publish failure, and logged or counted as a log write failure; the
/// counts travel in the messages themselves. The log is line-buffered, so a failing write is
/// seen at the record it belongs to. `stall_from_ns`/`stall_to_ns`: --stall-publisher.
void publish_main(lcm::LCM* lcm, const std::string channel, Shared* sh, std::FILE* log,
                  PublisherCounts* counts, std::int64_t stall_from_ns, std::int64_t stall_to_ns) {
  set_thread_name("primap-publish");
  RtTelemetry t;
  for (;;) {
    const std::int64_t now = monotonic_ns();
    if (stall_from_ns >= 0 && now >= stall_from_ns && now < stall_to_ns) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
      continue;
    }
    bool any = false;
    while (sh->telemetry.try_pop(t)) {
      any = true;
      ++counts->taken;
      t.publish_failures = counts->publish_failures;
      t.log_write_failures = counts->log_write_failures;
      const std::array<double, 6> temps = sh->temperatures_c();
      for (std::size_t i = 0; i < 6; ++i) t.strut_temperature_c[i] = temps[i];
      const primap_lcm::rt_status_t m = to_lcm(t);
      if (lcm->publish(channel, &m) == 0) {
        ++counts->published;
      } else {
        ++counts->publish_failures;
      }
      if (log != nullptr) {
        const int n = std::fprintf(
            log,
            "%lld,%lld,%d,%lld,%lld,%.9g,%.9g,%.9g,%.9g,%d,%d,%d,%d,%d,%d,%lld,%lld,%lld,%lld,%lld,"
            "%lld,%d,%d,%lld",
            static_cast<long long>(t.utime_us), static_cast<long long>(t.cycle), t.flags,
            static_cast<long long>(t.psd_seq), static_cast<long long>(t.command_seq), t.alpha,
            t.beta, t.alpha_d, t.beta_d, t.dac[0], t.dac[1], t.dac[2], t.dac[3], t.dac[4], t.dac[5],
            static_cast<long long>(t.wake_latency_last_ns), static_cast<long long>(t.cycle_last_ns),
            static_cast<long long>(t.overruns), static_cast<long long>(t.stale_samples),
            static_cast<long long>(t.invalid_samples), static_cast<long long>(t.write_errors),
            t.mode, t.locked_struts, static_cast<long long>(t.reconfigurations));
        const int n2 =
            n < 0
                ? n
                : std::fprintf(
                      log, ",%lld,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.2f,%.2f,%.2f,%.2f,%.2f,%.2f\n",
                      static_cast<long long>(t.weight_swaps), t.weights[0], t.weights[1],
                      t.weights[2], t.weights[3], t.weights[4], t.weights[5],
                      t.strut_temperature_c[0], t.strut_temperature_c[1], t.strut_temperature_c[2],
                      t.strut_temperature_c[3], t.strut_temperature_c[4], t.strut_temperature_c[5]);
        if (n < 0 || n2 < 0 || std::ferror(log)) {
          ++counts->log_write_failures;
          std::clearerr(log);
        } else {
          ++counts->logged;
        }
      }
    }
    if (!any) {
      if (sh->stop_aux.load(std::memory_order_acquire) && sh->telemetry.empty_approx()) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }
}

// ------------------------------------------------------------------------------------------------
// Bus status reader
// ------------------------------------------------------------------------------------------------

/// The hold sender ("primap-hold", SCHED_FIFO one below the real-time thread, its own bus node).
/// A host that stops the real-time thread's CPU for a few ms must not look like a dead
/// controller to the amplifiers: when the real-time thread's last write is more than 3 periods
/// old but at most --keep-state-within-ms, this thread (woken every period, normally on the other
/// CPU) repeats that frame, the same hold of the last output the cycle itself applies to sensor
/// outages (docs/rt-loop.md, "Ride-through"). Beyond the hold, or when the whole process stops
/// (SIGSTOP, SIGKILL, a crash), nothing is sent and the amplifiers' watchdog acts.
void hold_main(Bus* bus, Shared* sh, const DaemonConfig* cfg) {
  set_thread_name("primap-hold");
  const std::int64_t period = cfg->period_ns();
  const std::int64_t after = 3 * period;
  const std::int64_t hold =
      static_cast<std::int64_t>(std::llround(cfg->keep_state_within_ms * 1e6));
  StrutCommand frame{};
  std::int64_t next = monotonic_ns() + period;
  while (!sh->stop_aux.load(std::memory_order_relaxed) &&
         sh->hold_enabled.load(std::memory_order_relaxed)) {
    sleep_until(next);
    next += period;
    const std::int64_t now = monotonic_ns();
    if (next < now) next = now + period;
    const std::int64_t last = sh->last_write_ns.load(std::memory_order_acquire);
    if (last < 0 || now - last <= after || now - last > hold) continue;
    sh->hold_busy.store(1, std::memory_order_seq_cst);
    if (sh->hold_enabled.load(std::memory_order_seq_cst)) {
      sh->last_frame.read(frame);
      if (write_command(*bus, cfg->bus_format, frame) == 0)
        sh->hold_frames.fetch_add(1, std::memory_order_relaxed);
    }
    sh->hold_busy.store(0, std::memory_order_seq_cst);
  }
}

void status_main(Bus* bus, Shared* sh, AmplifierStats* st) {
  set_thread_name("primap-bus-rx");
  std::uint64_t packed = 0;
  // Until the daemon's last frame: what the amplifiers report after it (their watchdog firing
  // once commands stop, by design) is not part of this run.
  while (!sh->stop_aux.load(std::memory_order_relaxed) &&
         !sh->rt_done.load(std::memory_order_acquire)) {
    const bool readable = bus->wait_readable(20);
    sh->bus_off.store(bus->bus_off(), std::memory_order_relaxed);
    sh->bus_kernel_drops.store(static_cast<std::int64_t>(bus->stats().rx_kernel_drops),
                               std::memory_order_relaxed);
    if (!readable) continue;
    CanFrame f;
    while (bus->read(f) == BusResult::ok) {
      switch (message_kind(f)) {
        case MessageKind::status: {
          AmplifierStatus s;
          if (decode_status(f, s) != DecodeStatus::ok) {
            ++st->rejected_frames;
            break;
          }
          ++st->status_frames;
          ++st->status_per_amplifier[s.index];
          st->faults_seen[s.index] = static_cast<std::uint8_t>(st->faults_seen[s.index] | s.faults);
          st->last[s.index] = s;
          st->have_status[s.index] = true;
          packed = with_status(packed, s);
          sh->amplifier_faults.store(packed, std::memory_order_release);
          sh->measured_current[s.index].store(s.measured_current, std::memory_order_relaxed);
          sh->status_sequence[s.index].store(s.last_sequence, std::memory_order_relaxed);
          sh->status_rx_ns[s.index].store(monotonic_ns(), std::memory_order_release);
          break;
        }
        case MessageKind::thermal: {  // protocol 4.6: for the thermal supervisor and the telemetry
          ThermalStatus t;
          if (decode_thermal(f, t) != DecodeStatus::ok) {
            ++st->rejected_frames;
            break;
          }
          ++st->thermal_frames;
          st->thermal_flags_seen[t.index] =
              static_cast<std::uint8_t>(st->thermal_flags_seen[t.index] | t.flags);
          const double w = celsius_from_centi(t.winding_centi_c);
          if (!st->have_thermal[t.index] || w > st->winding_peak_c[t.index])
            st->winding_peak_c[t.index] = w;
          st->have_thermal[t.index] = true;
          st->last_thermal[t.index] = t;
          sh->thermal_flags[t.index].store(t.flags, std::memory_order_relaxed);
          sh->winding_centi_c[t.index].store(t.winding_centi_c, std::memory_order_relaxed);
          break;
        }
        case MessageKind::emergency: {
          EmergencyStop e;
          if (decode_emergency(f, e) != DecodeStatus::ok) {
            ++st->rejected_frames;
            break;
          }
          ++st->emergency_frames;
          packed = with_emergency(packed, e);
          sh->amplifier_faults.store(packed, std::memory_order_release);
          break;
        }
        default:
          ++st->other_frames;
          break;
      }
    }
  }
}

// ------------------------------------------------------------------------------------------------
// main
// ------------------------------------------------------------------------------------------------

/// The thermal supervisor thread ("primap-thermal", normal scheduling, file comment): every
/// 1 / --thermal-rate seconds, the reported temperatures and the locked mask into
/// ThermalSupervisor::tick(), which prepares and publishes (thermal_supervisor.hpp).
void thermal_main(Shared* sh, ThermalSupervisor* sup, double rate_hz) {
  set_thread_name("primap-thermal");
  const std::int64_t period = static_cast<std::int64_t>(std::llround(1e9 / rate_hz));
  std::int64_t next = monotonic_ns() + period;
  std::int64_t last = -1;
  while (!sh->stop_aux.load(std::memory_order_relaxed) &&
         !sh->rt_done.load(std::memory_order_acquire)) {
    // Short sleeps, so that the end of the run is not delayed by a whole supervisor period.
    const std::int64_t now = monotonic_ns();
    if (now < next) {
      sleep_until(std::min(next, now + 20000000));
      continue;
    }
    next += period;
    if (next < now) next = now + period;
    const double dt = last < 0 ? 1.0 / rate_hz : static_cast<double>(now - last) * 1e-9;
    last = now;
    sup->tick(sh->temperatures_c(), sh->locked_struts.load(std::memory_order_acquire), dt);
  }
}

/// The real-time cycle's parameters from the daemon's configuration.
CycleConfig cycle_config(const DaemonConfig& cfg, const MessageLimits& limits) {
  CycleConfig c;
  c.period_ns = cfg.period_ns();
  c.warmup_cycles = cfg.warmup_cycles();
  c.stale_after_ns = cfg.stale_after_us * 1000;
  c.sensor_hold_ns = static_cast<std::int64_t>(std::llround(cfg.keep_state_within_ms * 1e6));
  c.status_polls =
      cfg.bus_format == FrameFormat::classic && cfg.status_polls > 1 ? 1 : cfg.status_polls;
  c.amplifier_silence_ns = static_cast<std::int64_t>(std::llround(cfg.amplifier_silence_ms * 1e6));
  c.max_write_failures = cfg.max_write_failures;
  c.status_every = cfg.status_every;
  c.command_from_lcm = cfg.command == CommandSource::lcm;
  c.classic_sequences = cfg.bus_format == FrameFormat::classic;
  c.max_slew_rad_per_s = cfg.max_slew_urad_per_s * 1e-6;
  c.reconfigure_on_strut_failure = cfg.on_strut_failure == StrutFailureAction::reconfigure;
  c.silence_lock_ns = static_cast<std::int64_t>(std::llround(cfg.silence_lock_ms * 1e6));
  c.hold_point = PointingAngles{cfg.hold_alpha_urad * 1e-6, cfg.hold_beta_urad * 1e-6};
  c.limits = limits;
  c.weight_transition_cycles = cfg.thermal_transition_cycles();
  return c;
}

int run_daemon(const DaemonConfig& cfg) {
  std::fprintf(stderr, "primap-rt-loop: bus %s, %.6g Hz, SCHED_FIFO %d%s, weights %s, command %s\n",
               cfg.bus.c_str(), cfg.rate_hz, cfg.priority,
               cfg.cpu >= 0 ? (", cpu " + std::to_string(cfg.cpu)).c_str() : "",
               cfg.weights_name.c_str(), to_string(cfg.command));
  RunSummary summary;
  summary.alloc_probe_installed = alloc_probe::installed();

  // Signals: every thread inherits the blocked set; main takes them with sigtimedwait.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  // SIGHUP (the terminal went away) and SIGQUIT end the run like SIGTERM: safe frames last.
  for (const int sig : {SIGINT, SIGTERM, SIGHUP, SIGQUIT}) sigaddset(&stop_signals, sig);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  ::signal(SIGPIPE, SIG_IGN);

  // Memory first, so that every later mapping (sockets, LCM, thread stacks) is locked too.
  const MemoryLockReport mem = lock_process_memory(kHeapPrefault);
  summary.memory_locked = mem.locked;
  if (!mem.locked) {
    if (!cfg.allow_degraded) {
      std::fprintf(stderr, "primap-rt-loop: refusing to run: %s; or pass --allow-degraded\n",
                   mem.message.c_str());
      return 1;
    }
    std::fprintf(stderr, "primap-rt-loop: WARNING: running degraded: %s\n", mem.message.c_str());
    summary.degraded_reasons.push_back(mem.message);
  }

  // Resources, each failure reported before anything runs.
  MessageLimits limits;
  limits.psd_max_age_us = cfg.stale_after_us;
  std::unique_ptr<PointingController> controller;
  std::unique_ptr<Bus> bus;
  std::unique_ptr<Bus> status_bus;
  std::unique_ptr<Bus> hold_bus;
  std::unique_ptr<lcm::LCM> lcm_rx;
  std::unique_ptr<lcm::LCM> lcm_tx;
  std::FILE* log = nullptr;
  try {
    ControllerSetup setup = setup_pointing_controller(cfg);  // the start-up loop check
    controller = std::move(setup.controller);
    limits.command_max_abs_angle = setup.command_limit_rad;
    summary.phase_margin_deg =
        std::min(setup.analysis.alpha.phase_margin_deg, setup.analysis.beta.phase_margin_deg);
    summary.gain_margin_db =
        std::min(setup.analysis.alpha.gain_margin_db, setup.analysis.beta.gain_margin_db);
    summary.spectral_radius = setup.analysis.spectral_radius;
    summary.command_reach_urad = setup.command_reach_rad * 1e6;
    summary.command_limit_urad = setup.command_limit_rad * 1e6;
    bus = open_bus(cfg.bus);
    // The status reader hears only statuses and emergencies, and the controller's error frames.
    BusOptions status_options;
    status_options.status_and_emergency_only = true;
    status_options.error_frames = true;
    status_bus = open_bus(cfg.bus, status_options);
    hold_bus = open_bus(cfg.bus);
    if (cfg.bus_format == FrameFormat::fd && !bus->supports_fd()) {
      throw std::runtime_error(cfg.bus +
                               ": the interface carries classic CAN only (MTU 16); "
                               "use --bus-format classic or an FD interface");
    }
    lcm_rx = std::make_unique<lcm::LCM>(cfg.lcm_url);
    lcm_tx = std::make_unique<lcm::LCM>(cfg.lcm_url);
    if (!lcm_rx->good() || !lcm_tx->good()) {
      throw std::runtime_error("LCM: cannot open provider '" + cfg.lcm_url + "'");
    }
    if (!cfg.log_file.empty()) {
      log = open_output_file(cfg.log_file);         // refuses a symbolic link
      std::setvbuf(log, nullptr, _IOLBF, 1 << 12);  // a failing write shows at its own record
      std::fprintf(
          log,
          "utime_us,cycle,flags,psd_seq,command_seq,alpha_rad,beta_rad,alpha_d_rad,beta_d_rad,"
          "dac1,dac2,dac3,dac4,dac5,dac6,wake_latency_ns,cycle_ns,overruns,stale_samples,"
          "invalid_samples,write_errors,mode,locked_struts,reconfigurations,weight_swaps,w1,w2,w3,"
          "w4,w5,w6,"
          "temp1_c,temp2_c,temp3_c,temp4_c,temp5_c,temp6_c\n");
    }
  } catch (const invalid_argument& e) {
    std::fprintf(stderr, "primap-rt-loop: configuration error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "primap-rt-loop: %s\n", e.what());
    return 1;
  }

  auto shared = std::make_unique<Shared>();
  auto loop_stats = std::make_unique<LoopStats>();
  auto rx_stats = std::make_unique<ReceiveStats>();
  auto amp_stats = std::make_unique<AmplifierStats>();
  PublisherCounts pub_counts;
  Receiver receiver(*shared, *rx_stats, limits);

  CommandGenerator generator;
  switch (cfg.command) {
    case CommandSource::spiral:
      generator = SpiralCommand(SpiralParameters{cfg.spiral_amplitude_urad * 1e-6, cfg.spiral_turns,
                                                 cfg.spiral_duration_s});
      break;
    case CommandSource::hold:
    case CommandSource::lcm:
      generator = HoldCommand(cfg.hold_alpha_urad * 1e-6, cfg.hold_beta_urad * 1e-6);
      break;
    case CommandSource::step:
      generator =
          StepCommand({cfg.hold_alpha_urad * 1e-6, cfg.hold_beta_urad * 1e-6},
                      {cfg.step_alpha_urad * 1e-6, cfg.step_beta_urad * 1e-6}, cfg.step_time_s);
      break;
  }
  std::unique_ptr<RtCycle> cycle;
  try {
    cycle =
        std::make_unique<RtCycle>(cycle_config(cfg, limits), *controller, generator, *loop_stats);
    if (cfg.timing_fallback && cfg.compensator_choice == CompensatorChoice::standard) {
      const PointingLoop fallback = timing_fallback_loop(cfg);
      cycle->set_fallback_compensators(fallback.g_alpha, fallback.g_beta);
      const PointingLoop intermediate = timing_intermediate_loop(cfg);
      cycle->set_intermediate_compensators(intermediate.g_alpha, intermediate.g_beta);
    }
  } catch (const invalid_argument& e) {
    std::fprintf(stderr, "primap-rt-loop: configuration error: %s\n", e.what());
    return 2;
  }
  // Thermal re-weighting: the hand-over starts with copies of the controller's mapping (its
  // Jacobian, weights and no locked strut); the supervisor prepares the free slot from there.
  std::unique_ptr<WeightHandover> handover;
  std::unique_ptr<ThermalSupervisor> supervisor;
  if (cfg.thermal_reweighting) {
    try {
      ThermalWeightLaw law;
      law.knee_c = cfg.thermal_knee_c;
      law.full_c = cfg.thermal_full_c;
      law.gain = cfg.thermal_gain;
      law.max_weight = cfg.thermal_max_weight;
      law.max_rate_per_s = cfg.thermal_max_rate_per_s;
      handover = std::make_unique<WeightHandover>(PreparedWeights(controller->mapping()));
      supervisor = std::make_unique<ThermalSupervisor>(
          law, cfg.weights, controller->parameters().secondary_weight, *handover);
    } catch (const invalid_argument& e) {
      std::fprintf(stderr, "primap-rt-loop: configuration error: %s\n", e.what());
      return 2;
    }
    cycle->set_weight_handover(handover.get());
  }
  std::unique_ptr<CalibrationSequencer> calibration;
  if (!cfg.calibrate_file.empty()) {
    try {
      calibration = std::make_unique<CalibrationSequencer>(calibration_config(cfg, limits));
    } catch (const invalid_argument& e) {
      std::fprintf(stderr, "primap-rt-loop: configuration error: %s\n", e.what());
      return 2;
    }
  }
  RtContext ctx;
  ctx.calibration = calibration.get();
  ctx.cfg = &cfg;
  ctx.shared = shared.get();
  ctx.bus = bus.get();
  ctx.cycle = cycle.get();
  ctx.stats = loop_stats.get();
  WriteFaultInjector injector;
  ctx.inject = &injector;

  RtThreadOptions opts;
  opts.fifo = true;
  opts.priority = cfg.priority;
  opts.cpu = cfg.cpu;
  opts.stack_bytes = kRtStackBytes;
  pthread_t rt_thread{};
  const std::int64_t start_ns = monotonic_ns();
  if (cfg.inject_write_errors_at_s >= 0.0) {
    injector.from_ns =
        start_ns + static_cast<std::int64_t>(std::llround(cfg.inject_write_errors_at_s * 1e9));
    injector.to_ns = injector.from_ns +
                     static_cast<std::int64_t>(std::llround(cfg.inject_write_errors_for_ms * 1e6));
  }
  const RtThreadReport rep = start_rt_thread(rt_thread, opts, cfg.allow_degraded,
                                             calibration ? &calibration_main : &rt_main, &ctx);
  if (!rep.started) {
    std::fprintf(stderr, "primap-rt-loop: refusing to run: %s%s\n", rep.message.c_str(),
                 cfg.allow_degraded ? "" : "; or pass --allow-degraded");
    if (log != nullptr) std::fclose(log);
    return 1;
  }
  summary.sched_fifo = rep.fifo;
  summary.cpu_pinned = rep.pinned;
  if (!rep.message.empty()) {
    std::fprintf(stderr, "primap-rt-loop: WARNING: running degraded: %s\n", rep.message.c_str());
    summary.degraded_reasons.push_back(rep.message);
  }
  RxStart rx_start;
  std::thread rx_thread(receive_main, lcm_rx.get(), shared.get(), &cfg, &receiver, &rx_start);
  for (int i = 0; i < 5000 && rx_start.state.load(std::memory_order_acquire) == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  if (rx_start.state.load(std::memory_order_acquire) != 1) {
    std::fprintf(stderr, "primap-rt-loop: LCM: cannot subscribe on %s\n", cfg.lcm_url.c_str());
    shared->stop_rt.store(true, std::memory_order_relaxed);
    pthread_join(rt_thread, nullptr);
    shared->stop_aux.store(true, std::memory_order_release);
    rx_thread.join();
    if (log != nullptr) std::fclose(log);
    return 1;
  }
  if (cfg.rx_priority > 0) {
    // Below the real-time thread, above everything under normal scheduling: PSD samples must
    // reach the loop within --stale-after-us also on a loaded host.
    const int rc = rx_start.sched_rc;
    summary.rx_sched_fifo = rc == 0;
    if (rc != 0) {
      const std::string why = "LCM receive thread: SCHED_FIFO priority " +
                              std::to_string(cfg.rx_priority) + " refused: " + std::strerror(rc) +
                              " (normal scheduling)";
      std::fprintf(stderr, "primap-rt-loop: WARNING: %s\n", why.c_str());
      // Without FIFO for the real-time thread the run is degraded already; say it once.
      if (rep.fifo) summary.degraded_reasons.push_back(why);
    }
  }
  std::int64_t stall_from = -1, stall_to = -1;
  if (cfg.stall_publisher_at_s >= 0) {
    stall_from = start_ns + static_cast<std::int64_t>(std::llround(cfg.stall_publisher_at_s * 1e9));
    stall_to =
        stall_from + static_cast<std::int64_t>(std::llround(cfg.stall_publisher_for_s * 1e9));
  }
  std::thread pub_thread(publish_main, lcm_tx.get(), cfg.status_channel, shared.get(), log,
                         &pub_counts, stall_from, stall_to);
  std::thread bus_thread(status_main, status_bus.get(), shared.get(), amp_stats.get());
  std::thread hold_thread(hold_main, hold_bus.get(), shared.get(), &cfg);
  std::thread thermal_thread;
  if (supervisor)
    thermal_thread = std::thread(thermal_main, shared.get(), supervisor.get(), cfg.thermal_rate_hz);
  if (cfg.keep_state_within_ms > 0 && rep.fifo) {
    sched_param sp{};
    sp.sched_priority = std::max(cfg.priority - 1, 1);
    const int rc = pthread_setschedparam(hold_thread.native_handle(), SCHED_FIFO, &sp);
    if (rc != 0)
      std::fprintf(stderr, "primap-rt-loop: WARNING: hold sender: SCHED_FIFO refused: %s\n",
                   std::strerror(rc));
  }
  if (cfg.rx_priority > 0) {
    // The amplifiers' statuses and emergencies feed the liveness and fault decisions of every
    // cycle: the bus reader runs SCHED_FIFO too, between the receive and the real-time thread.
    sched_param sp{};
    sp.sched_priority = std::min(cfg.rx_priority + 2, std::max(cfg.priority - 1, 1));
    const int rc = pthread_setschedparam(bus_thread.native_handle(), SCHED_FIFO, &sp);
    if (rc != 0) {
      std::fprintf(
          stderr,
          "primap-rt-loop: WARNING: bus status reader: SCHED_FIFO priority %d refused: %s\n",
          sp.sched_priority, std::strerror(rc));
    }
  }

  for (int i = 0; i < 1000 && shared->rt_tid.load(std::memory_order_acquire) == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  summary.rt_tid = shared->rt_tid.load(std::memory_order_acquire);
  std::fprintf(
      stderr,
      "primap-rt-loop: real-time thread tid %ld (name primap-rt after %lld warm-up cycles)\n",
      summary.rt_tid, static_cast<long long>(cfg.warmup_cycles()));

  // Wait for a signal or the end of --duration.
  int signal_number = 0;
  for (;;) {
    if (calibration && shared->rt_done.load(std::memory_order_acquire)) break;
    timespec timeout{0, 100 * 1000 * 1000};
    if (cfg.duration_s > 0.0) {
      const double left = cfg.duration_s - static_cast<double>(monotonic_ns() - start_ns) * 1e-9;
      if (left <= 0.0) break;
      if (left < 0.1) timeout.tv_nsec = static_cast<long>(left * 1e9) + 1;
    }
    const int s = sigtimedwait(&stop_signals, nullptr, &timeout);
    if (s > 0) {
      signal_number = s;
      break;
    }
  }
  if (signal_number != 0) {
    std::fprintf(stderr, "primap-rt-loop: SIG%s: stopping\n", sigabbrev_np(signal_number));
  }
  shared->stop_rt.store(true, std::memory_order_relaxed);
  pthread_join(rt_thread, nullptr);
  summary.run_time_s = static_cast<double>(monotonic_ns() - start_ns) * 1e-9;
  shared->stop_aux.store(true, std::memory_order_release);
  rx_thread.join();
  pub_thread.join();
  bus_thread.join();
  hold_thread.join();
  if (thermal_thread.joinable()) thermal_thread.join();
  if (log != nullptr) std::fclose(log);
  if (calibration) {
    return finish_calibration(*calibration, cfg.calibrate_file,
                              controller->parameters().jacobian.topRows<2>(),
                              loop_stats->rt_allocations);
  }

  summary.bus = cfg.bus;
  summary.bus_format = cfg.bus_format == FrameFormat::fd ? "fd" : "classic";
  summary.command = to_string(cfg.command);
  summary.weights_name = cfg.weights_name;
  summary.weights = cfg.weights;
  summary.compensator = cfg.compensator;
  summary.levels = cfg.levels;
  summary.timing_fallback =
      cfg.timing_fallback && cfg.compensator_choice == CompensatorChoice::standard;
  summary.rate_hz = cfg.rate_hz;
  summary.priority = cfg.priority;
  summary.rx_priority = cfg.rx_priority;
  summary.cpu = cfg.cpu;
  summary.stale_after_us = cfg.stale_after_us;
  summary.keep_state_within_ms = cfg.keep_state_within_ms;
  summary.status_polls = cycle->config().status_polls;
  summary.amplifier_silence_ms = static_cast<double>(cycle->config().amplifier_silence_ns) * 1e-6;
  summary.max_write_failures = cfg.max_write_failures;
  summary.loop_delay_samples = cfg.loop_delay_samples;
  summary.min_phase_margin_deg = cfg.min_phase_margin_deg;
  summary.min_gain_margin_db = cfg.min_gain_margin_db;
  summary.max_slew_urad_per_s = cfg.max_slew_urad_per_s;
  summary.on_strut_failure = to_string(cfg.on_strut_failure);
  summary.silence_lock_ms = static_cast<double>(cycle->config().silence_lock_ns) * 1e-6;
  summary.cycle = &cycle->counters();
  summary.thermal_reweighting = cfg.thermal_reweighting;
  summary.thermal_rate_hz = cfg.thermal_rate_hz;
  summary.thermal_transition_cycles = cfg.thermal_transition_cycles();
  summary.thermal_law = {cfg.thermal_knee_c, cfg.thermal_full_c, cfg.thermal_gain,
                         cfg.thermal_max_weight, cfg.thermal_max_rate_per_s};
  summary.thermal = supervisor ? &supervisor->stats() : nullptr;
  summary.thermal_taken = handover ? static_cast<std::int64_t>(handover->taken()) : 0;
  summary.injected_write_failures = injector.injected;
  summary.hold_frames = shared->hold_frames.load(std::memory_order_relaxed);
  summary.bus_rx_filtered = status_bus->stats().rx_filtered;
  summary.bus_error_frames = status_bus->stats().rx_error_frames;
  summary.bus_off_events = status_bus->stats().bus_off_events;
  summary.loop = loop_stats.get();
  summary.receive = rx_stats.get();
  summary.amplifiers = amp_stats.get();
  summary.bus_tx_frames = bus->stats().tx_frames;
  summary.bus_tx_would_block = bus->stats().tx_would_block;
  summary.bus_tx_errors = bus->stats().tx_errors;
  summary.telemetry_published = pub_counts.published;
  summary.telemetry_logged = pub_counts.logged;
  summary.telemetry_taken = pub_counts.taken;
  summary.publish_failures = pub_counts.publish_failures;
  summary.log_write_failures = pub_counts.log_write_failures;
  summary.telemetry_records = cycle->telemetry_records();
  // Exact now that both threads have stopped: a sample written last and never read is not lost.
  {
    PsdSample last;
    const bool unread = shared->psd.read(last);
    summary.psd_written = shared->psd_written.load();
    summary.psd_taken = shared->psd_taken_final.load();
    summary.psd_overwritten = summary.psd_written - summary.psd_taken - (unread ? 1 : 0);
  }
  summary.psd_sequence_gaps = shared->psd_sequence_gaps.load();
  summary.psd_resyncs = shared->psd_resyncs.load();
  summary.bus_kernel_drops = static_cast<std::int64_t>(status_bus->stats().rx_kernel_drops);

  std::fputs(format_summary_text(summary).c_str(), stdout);
  std::fflush(stdout);
  if (!cfg.summary_json.empty()) {
    try {
      write_text_file(cfg.summary_json, format_summary_json(summary));
    } catch (const std::exception& e) {
      std::fprintf(stderr, "primap-rt-loop: --summary-json %s\n", e.what());
      return 1;
    }
  }
  return 0;
}

}  // namespace

}  // namespace daemon
}  // namespace primap

int main(int argc, char** argv) {
  primap::daemon::DaemonConfig cfg;
  try {
    cfg = primap::daemon::parse_daemon_config(argc, argv);
  } catch (const primap::invalid_argument& e) {
    std::fprintf(stderr, "primap-rt-loop: configuration error: %s\n", e.what());
    return 2;
  }
  if (cfg.help) {
    std::fputs(primap::daemon::daemon_usage().c_str(), stdout);
    return 0;
  }
  return primap::daemon::run_daemon(cfg);
}
