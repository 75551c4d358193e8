#pragma once
/// \file daemon_lifecycle.hpp
/// `primap-rt-loop`'s lifecycle (docs/rt-loop.md): configure, start, wait, stop, report, the
/// phases of a ros2_control node, each a member of Daemon.
///  - configure(): locks memory, designs and checks the controller, opens the buses, LCM and the
///    log, builds the real-time cycle (and the thermal supervisor, the calibration sequencer).
///    Every failure is reported before anything runs.
///  - start(): the threads (daemon_threads.hpp), the real-time one first.
///  - wait(): a stop signal (SIGINT/SIGTERM/SIGHUP/SIGQUIT, blocked for every thread and taken
///    with sigtimedwait), the end of --duration, or the end of the calibration.
///  - stop(): the real-time thread first (its last frames are --safe-frames zero-current
///    commands), then the others. Idempotent; the destructor calls it.
///  - report(): the summary (stdout, --summary-json) or the calibration's estimate; the exit code.
/// Resources are owned (unique_ptr, the log's File, JoiningThread): whatever phase throws, the
/// destructor stops the threads started and closes what was opened. run_daemon() maps a
/// configuration error (primap::invalid_argument) to exit 2 and any other failure to exit 1.

#include <signal.h>

#include <cstdint>
#include <cstdio>
#include <memory>

#include "daemon_threads.hpp"
#include "loop_stats.hpp"
#include "primap_bus/transport.hpp"
#include "primap_msg/messages.hpp"
#include "summary.hpp"
#include "thermal_supervisor.hpp"

namespace primap {
class PointingController;
namespace daemon {

struct DaemonConfig;
class FaultInjectingBus;

/// A FILE* that closes when it goes.
struct FileCloser {
  void operator()(std::FILE* f) const noexcept {
    if (f != nullptr) std::fclose(f);
  }
};
using File = std::unique_ptr<std::FILE, FileCloser>;

class Daemon {
 public:
  /// `cfg` must outlive the Daemon.
  explicit Daemon(const DaemonConfig& cfg);
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;
  ~Daemon();

  /// Throws primap::invalid_argument (a configuration error), std::runtime_error (a resource
  /// the OS refused, or the host without --allow-degraded).
  void configure();
  /// Precondition: configure() returned. Throws std::runtime_error when the real-time thread
  /// or the LCM subscription cannot start.
  void start();
  /// Blocks until a stop signal, --duration or the calibration's end.
  void wait();
  void stop() noexcept;
  /// Precondition: stop(). \return the exit code; throws std::runtime_error when
  /// --summary-json cannot be written.
  int report();

 private:
  void start_aux_threads(bool rt_fifo);
  void fill_summary();

  const DaemonConfig& cfg_;
  RunSummary summary_;
  sigset_t stop_signals_{};
  msg::MessageLimits limits_{};

  std::unique_ptr<PointingController> controller_;
  std::unique_ptr<bus::Bus> bus_;
  std::unique_ptr<bus::Bus> status_bus_;
  std::unique_ptr<bus::Bus> hold_bus_;
  std::unique_ptr<FaultInjectingBus> faulty_bus_;  ///< --inject-write-errors, around bus_
  std::unique_ptr<lcm::LCM> lcm_rx_;
  std::unique_ptr<lcm::LCM> lcm_tx_;
  File log_;

  std::unique_ptr<Shared> shared_;
  std::unique_ptr<LoopStats> loop_stats_;
  std::unique_ptr<ReceiveStats> rx_stats_;
  std::unique_ptr<AmplifierStats> amp_stats_;
  PublisherCounts pub_counts_;
  std::unique_ptr<Receiver> receiver_;
  std::unique_ptr<RtCycle> cycle_;
  std::unique_ptr<WeightHandover> handover_;
  std::unique_ptr<ThermalSupervisor> supervisor_;
  std::unique_ptr<CalibrationSequencer> calibration_;
  RtContext ctx_;
  RxStart rx_start_;
  std::int64_t start_ns_ = 0;

  // Last, so they go first (each joins; stop() has raised the flags they end on).
  JoiningPthread rt_thread_;
  JoiningThread rx_thread_;
  JoiningThread pub_thread_;
  JoiningThread bus_thread_;
  JoiningThread hold_thread_;
  JoiningThread thermal_thread_;
  bool stopped_ = false;
};

/// The daemon's command line (config.hpp) through the lifecycle; `--help` prints the usage.
/// \return the exit code (0, 1: the run failed, 2: a configuration error).
int run_daemon(int argc, const char* const* argv);

}  // namespace daemon
}  // namespace primap
