/// \file daemon_lifecycle.cpp
/// The lifecycle's configure, start, wait and stop phases and run_daemon's one catch
/// (daemon_lifecycle.hpp); report() is in daemon_report.cpp.

#include "daemon_lifecycle.hpp"

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <lcm/lcm-cpp.hpp>
#include <stdexcept>
#include <string>
#include <thread>

#include "alloc_probe.hpp"
#include "calibration.hpp"
#include "config.hpp"
#include "controller_setup.hpp"
#include "fault_injecting_bus.hpp"
#include "primap/control/command.hpp"
#include "primap/control/controller.hpp"
#include "primap/status.hpp"
#include "primap_support/files.hpp"
#include "rt_cycle.hpp"
#include "rt_thread.hpp"
#include "telemetry_columns.hpp"

namespace primap {
namespace daemon {
namespace {

constexpr std::size_t kRtStackBytes = 512 * 1024;
constexpr std::size_t kHeapPrefault = 64u * 1024u * 1024u;

/// [ns] `seconds` after `from_ns`.
std::int64_t after_ns(std::int64_t from_ns, double seconds) {
  return from_ns + static_cast<std::int64_t>(std::llround(seconds * 1e9));
}

/// The real-time cycle's parameters from the daemon's configuration.
CycleConfig cycle_config(const DaemonConfig& cfg, const msg::MessageLimits& limits) {
  CycleConfig c;
  c.period_ns = cfg.period_ns();
  c.warmup_cycles = cfg.warmup_cycles();
  c.stale_after_ns = cfg.stale_after_us * 1000;
  c.sensor_hold_ns = static_cast<std::int64_t>(std::llround(cfg.keep_state_within_ms * 1e6));
  c.status_polls =
      cfg.bus_format == bus::FrameFormat::classic && cfg.status_polls > 1 ? 1 : cfg.status_polls;
  c.amplifier_silence_ns = static_cast<std::int64_t>(std::llround(cfg.amplifier_silence_ms * 1e6));
  c.max_write_failures = cfg.max_write_failures;
  c.status_every = cfg.status_every;
  c.command_from_lcm = cfg.command == CommandSource::lcm;
  c.classic_sequences = cfg.bus_format == bus::FrameFormat::classic;
  c.max_slew_rad_per_s = cfg.max_slew_urad_per_s * 1e-6;
  c.reconfigure_on_strut_failure = cfg.on_strut_failure == StrutFailureAction::reconfigure;
  c.silence_lock_ns = static_cast<std::int64_t>(std::llround(cfg.silence_lock_ms * 1e6));
  c.hold_point = PointingAngles{cfg.hold_alpha_urad * 1e-6, cfg.hold_beta_urad * 1e-6};
  c.limits = limits;
  c.weight_transition_cycles = cfg.thermal_transition_cycles();
  return c;
}

/// The generated command (--command; `lcm` starts from the hold point).
CommandGenerator command_generator(const DaemonConfig& cfg) {
  switch (cfg.command) {
    case CommandSource::spiral:
      return SpiralCommand(SpiralParameters{cfg.spiral_amplitude_urad * 1e-6, cfg.spiral_turns,
                                            cfg.spiral_duration_s});
    case CommandSource::step:
      return StepCommand({cfg.hold_alpha_urad * 1e-6, cfg.hold_beta_urad * 1e-6},
                         {cfg.step_alpha_urad * 1e-6, cfg.step_beta_urad * 1e-6}, cfg.step_time_s);
    case CommandSource::hold:
    case CommandSource::lcm:
      break;
  }
  return HoldCommand(cfg.hold_alpha_urad * 1e-6, cfg.hold_beta_urad * 1e-6);
}

/// The host refused a real-time property: without --allow-degraded the run is refused,
/// with it the reason is noted in the summary.
void degrade_or_refuse(const DaemonConfig& cfg, RunSummary& summary, const std::string& why) {
  if (!cfg.allow_degraded) {
    throw std::runtime_error("refusing to run: " + why + "; or pass --allow-degraded");
  }
  std::fprintf(stderr, "primap-rt-loop: WARNING: running degraded: %s\n", why.c_str());
  summary.degraded_reasons.push_back(why);
}

/// Raises `t` to SCHED_FIFO `priority`; a refusal is a warning naming `who`.
void raise_to_fifo(JoiningThread& t, int priority, const char* who) {
  sched_param sp{};
  sp.sched_priority = priority;
  const int rc = pthread_setschedparam(t.native_handle(), SCHED_FIFO, &sp);
  if (rc != 0) std::fprintf(stderr, "primap-rt-loop: WARNING: %s: %s\n", who, std::strerror(rc));
}

}  // namespace

Daemon::Daemon(const DaemonConfig& cfg) : cfg_(cfg) {}

Daemon::~Daemon() {
  stop();
}

void Daemon::configure() {
  std::fprintf(stderr, "primap-rt-loop: bus %s, %.6g Hz, SCHED_FIFO %d%s, weights %s, command %s\n",
               cfg_.bus.c_str(), cfg_.rate_hz, cfg_.priority,
               cfg_.cpu >= 0 ? (", cpu " + std::to_string(cfg_.cpu)).c_str() : "",
               cfg_.weights_name.c_str(), to_string(cfg_.command));
  summary_.alloc_probe_installed = alloc_probe::installed();

  // Signals: every thread inherits the blocked set; wait() takes them with sigtimedwait.
  sigemptyset(&stop_signals_);
  // SIGHUP (the terminal went away) and SIGQUIT end the run like SIGTERM: safe frames last.
  for (const int sig : {SIGINT, SIGTERM, SIGHUP, SIGQUIT}) sigaddset(&stop_signals_, sig);
  pthread_sigmask(SIG_BLOCK, &stop_signals_, nullptr);
  ::signal(SIGPIPE, SIG_IGN);

  // Memory first, so that every later mapping (sockets, LCM, thread stacks) is locked too.
  const support::MemoryLockReport mem = support::lock_process_memory(kHeapPrefault);
  summary_.memory_locked = mem.locked;
  if (!mem.locked) degrade_or_refuse(cfg_, summary_, mem.message);

  // Resources, each failure reported before anything runs.
  limits_.psd_max_age_us = cfg_.stale_after_us;
  ControllerSetup setup = setup_pointing_controller(cfg_);  // the start-up loop check
  controller_ = std::move(setup.controller);
  limits_.command_max_abs_angle = setup.command_limit_rad;
  summary_.phase_margin_deg =
      std::min(setup.analysis.alpha.phase_margin_deg, setup.analysis.beta.phase_margin_deg);
  summary_.gain_margin_db =
      std::min(setup.analysis.alpha.gain_margin_db, setup.analysis.beta.gain_margin_db);
  summary_.spectral_radius = setup.analysis.spectral_radius;
  summary_.command_reach_urad = setup.command_reach_rad * 1e6;
  summary_.command_limit_urad = setup.command_limit_rad * 1e6;
  bus_ = bus::open_bus(cfg_.bus);
  // The status reader hears only statuses and emergencies, and the controller's error frames.
  bus::BusOptions status_options;
  status_options.status_and_emergency_only = true;
  status_options.error_frames = true;
  status_bus_ = bus::open_bus(cfg_.bus, status_options);
  hold_bus_ = bus::open_bus(cfg_.bus);
  if (cfg_.bus_format == bus::FrameFormat::fd && !bus_->supports_fd()) {
    throw std::runtime_error(cfg_.bus +
                             ": the interface carries classic CAN only (MTU 16); "
                             "use --bus-format classic or an FD interface");
  }
  lcm_rx_ = std::make_unique<lcm::LCM>(cfg_.lcm_url);
  lcm_tx_ = std::make_unique<lcm::LCM>(cfg_.lcm_url);
  if (!lcm_rx_->good() || !lcm_tx_->good()) {
    throw std::runtime_error("LCM: cannot open provider '" + cfg_.lcm_url + "'");
  }
  if (!cfg_.log_file.empty()) {
    log_.reset(support::open_output_file(cfg_.log_file));  // refuses a symbolic link
    std::setvbuf(log_.get(), nullptr, _IOLBF, 1 << 12);    // a failing write shows at its record
    std::fputs(telemetry_csv_header().c_str(), log_.get());
  }

  shared_ = std::make_unique<Shared>();
  loop_stats_ = std::make_unique<LoopStats>();
  rx_stats_ = std::make_unique<ReceiveStats>();
  amp_stats_ = std::make_unique<AmplifierStats>();
  receiver_ = std::make_unique<Receiver>(*shared_, *rx_stats_, limits_);
  cycle_ = std::make_unique<RtCycle>(cycle_config(cfg_, limits_), *controller_,
                                     command_generator(cfg_), *loop_stats_);
  if (cfg_.timing_fallback && cfg_.compensator_choice == CompensatorChoice::standard) {
    const PointingLoop fallback = timing_fallback_loop(cfg_);
    cycle_->set_fallback_compensators(fallback.g_alpha, fallback.g_beta);
    const PointingLoop intermediate = timing_intermediate_loop(cfg_);
    cycle_->set_intermediate_compensators(intermediate.g_alpha, intermediate.g_beta);
  }
  // Thermal re-weighting: the hand-over starts with copies of the controller's mapping (its
  // Jacobian, weights and no locked strut); the supervisor prepares the free slot from there.
  if (cfg_.thermal_reweighting) {
    ThermalWeightLaw law;
    law.knee_c = cfg_.thermal_knee_c;
    law.full_c = cfg_.thermal_full_c;
    law.gain = cfg_.thermal_gain;
    law.max_weight = cfg_.thermal_max_weight;
    law.max_rate_per_s = cfg_.thermal_max_rate_per_s;
    handover_ = std::make_unique<WeightHandover>(PreparedWeights(controller_->mapping()));
    supervisor_ = std::make_unique<ThermalSupervisor>(
        law, cfg_.weights, controller_->parameters().secondary_weight, *handover_);
    cycle_->set_weight_handover(handover_.get());
  }
  if (!cfg_.calibrate_file.empty()) {
    calibration_ = std::make_unique<CalibrationSequencer>(calibration_config(cfg_, limits_));
  }
}

void Daemon::start() {
  start_ns_ = support::monotonic_ns();
  ctx_.cfg = &cfg_;
  ctx_.shared = shared_.get();
  ctx_.bus = bus_.get();
  ctx_.shutdown_bus = bus_.get();
  ctx_.cycle = cycle_.get();
  ctx_.stats = loop_stats_.get();
  ctx_.calibration = calibration_.get();
  if (cfg_.inject_write_errors_at_s >= 0.0) {
    WriteFaultWindow window;
    window.from_ns = after_ns(start_ns_, cfg_.inject_write_errors_at_s);
    window.to_ns = after_ns(window.from_ns, cfg_.inject_write_errors_for_ms * 1e-3);
    faulty_bus_ = std::make_unique<FaultInjectingBus>(*bus_, window);
    ctx_.bus = faulty_bus_.get();
  }

  support::RtThreadOptions opts;
  opts.fifo = true;
  opts.priority = cfg_.priority;
  opts.cpu = cfg_.cpu;
  opts.stack_bytes = kRtStackBytes;
  const support::RtThreadReport rep =
      support::start_rt_thread(rt_thread_.handle(), opts, cfg_.allow_degraded,
                               calibration_ ? &calibration_main : &rt_main, &ctx_);
  if (!rep.started) {
    throw std::runtime_error("refusing to run: " + rep.message +
                             (cfg_.allow_degraded ? "" : "; or pass --allow-degraded"));
  }
  rt_thread_.mark_started();
  summary_.sched_fifo = rep.fifo;
  summary_.cpu_pinned = rep.pinned;
  if (!rep.message.empty()) {
    std::fprintf(stderr, "primap-rt-loop: WARNING: running degraded: %s\n", rep.message.c_str());
    summary_.degraded_reasons.push_back(rep.message);
  }
  start_aux_threads(rep.fifo);

  for (int i = 0; i < 1000 && shared_->rt_tid.load(std::memory_order_acquire) == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  summary_.rt_tid = shared_->rt_tid.load(std::memory_order_acquire);
  std::fprintf(
      stderr,
      "primap-rt-loop: real-time thread tid %ld (name primap-rt after %lld warm-up cycles)\n",
      summary_.rt_tid, static_cast<long long>(cfg_.warmup_cycles()));
}

void Daemon::start_aux_threads(bool rt_fifo) {
  rx_thread_ =
      JoiningThread(receive_main, lcm_rx_.get(), shared_.get(), &cfg_, receiver_.get(), &rx_start_);
  for (int i = 0; i < 5000 && rx_start_.state.load(std::memory_order_acquire) == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  if (rx_start_.state.load(std::memory_order_acquire) != 1) {
    throw std::runtime_error("LCM: cannot subscribe on " + cfg_.lcm_url);
  }
  if (cfg_.rx_priority > 0) {
    // Below the real-time thread, above everything under normal scheduling: PSD samples must
    // reach the loop within --stale-after-us also on a loaded host.
    const int rc = rx_start_.sched_rc;
    summary_.rx_sched_fifo = rc == 0;
    if (rc != 0) {
      const std::string why = "LCM receive thread: SCHED_FIFO priority " +
                              std::to_string(cfg_.rx_priority) + " refused: " + std::strerror(rc) +
                              " (normal scheduling)";
      std::fprintf(stderr, "primap-rt-loop: WARNING: %s\n", why.c_str());
      // Without FIFO for the real-time thread the run is degraded already; say it once.
      if (rt_fifo) summary_.degraded_reasons.push_back(why);
    }
  }
  std::int64_t stall_from = -1, stall_to = -1;
  if (cfg_.stall_publisher_at_s >= 0) {
    stall_from = after_ns(start_ns_, cfg_.stall_publisher_at_s);
    stall_to = after_ns(stall_from, cfg_.stall_publisher_for_s);
  }
  pub_thread_ = JoiningThread(publish_main, lcm_tx_.get(), cfg_.status_channel, shared_.get(),
                              log_.get(), &pub_counts_, stall_from, stall_to);
  bus_thread_ = JoiningThread(status_main, status_bus_.get(), shared_.get(), amp_stats_.get());
  hold_thread_ = JoiningThread(hold_main, hold_bus_.get(), shared_.get(), &cfg_);
  if (supervisor_) {
    thermal_thread_ =
        JoiningThread(thermal_main, shared_.get(), supervisor_.get(), cfg_.thermal_rate_hz);
  }
  if (cfg_.keep_state_within_ms > 0 && rt_fifo) {
    raise_to_fifo(hold_thread_, std::max(cfg_.priority - 1, 1), "hold sender: SCHED_FIFO refused");
  }
  if (cfg_.rx_priority > 0) {
    // The amplifiers' statuses and emergencies feed the liveness and fault decisions of every
    // cycle: the bus reader runs SCHED_FIFO too, between the receive and the real-time thread.
    const int priority = std::min(cfg_.rx_priority + 2, std::max(cfg_.priority - 1, 1));
    const std::string who =
        "bus status reader: SCHED_FIFO priority " + std::to_string(priority) + " refused";
    raise_to_fifo(bus_thread_, priority, who.c_str());
  }
}

void Daemon::wait() {
  int signal_number = 0;
  for (;;) {
    if (calibration_ && shared_->rt_done.load(std::memory_order_acquire)) break;
    timespec timeout{0, 100 * 1000 * 1000};
    if (cfg_.duration_s > 0.0) {
      const double left =
          cfg_.duration_s - static_cast<double>(support::monotonic_ns() - start_ns_) * 1e-9;
      if (left <= 0.0) break;
      if (left < 0.1) timeout.tv_nsec = static_cast<long>(left * 1e9) + 1;
    }
    const int s = sigtimedwait(&stop_signals_, nullptr, &timeout);
    if (s > 0) {
      signal_number = s;
      break;
    }
  }
  if (signal_number != 0) {
    std::fprintf(stderr, "primap-rt-loop: SIG%s: stopping\n", sigabbrev_np(signal_number));
  }
}

void Daemon::stop() noexcept {
  if (stopped_ || !shared_) return;
  stopped_ = true;
  shared_->stop_rt.store(true, std::memory_order_relaxed);
  rt_thread_.join();
  summary_.run_time_s = static_cast<double>(support::monotonic_ns() - start_ns_) * 1e-9;
  shared_->stop_aux.store(true, std::memory_order_release);
  rx_thread_.join();
  pub_thread_.join();
  bus_thread_.join();
  hold_thread_.join();
  thermal_thread_.join();
  log_.reset();
}

int run_daemon(int argc, const char* const* argv) {
  try {
    const DaemonConfig cfg = parse_daemon_config(argc, argv);
    if (cfg.help) {
      std::fputs(daemon_usage().c_str(), stdout);
      return 0;
    }
    Daemon lifecycle(cfg);
    lifecycle.configure();
    lifecycle.start();
    lifecycle.wait();
    lifecycle.stop();
    return lifecycle.report();
  } catch (const invalid_argument& e) {
    std::fprintf(stderr, "primap-rt-loop: configuration error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "primap-rt-loop: %s\n", e.what());
    return 1;
  }
}

}  // namespace daemon
}  // namespace primap
