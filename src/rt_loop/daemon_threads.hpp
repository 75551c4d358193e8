#pragma once
/// \file daemon_threads.hpp
/// The daemon's threads (docs/rt-loop.md, "Threads"), one source file each, and the RAII owners
/// the lifecycle (daemon_lifecycle.hpp) keeps them in. Every thread gets its resources as
/// pointers that outlive it (the lifecycle joins before it frees them) and ends on the Shared
/// flags: stop_rt for the real-time thread, stop_aux (or rt_done) for the others.
///  - rt_thread_main.cpp: the real-time thread (the pointing loop, or `--calibrate`'s sequence)
///  - receive_thread.cpp: the LCM receive thread
///  - publish_thread.cpp: the telemetry publisher (LCM status channel and CSV log)
///  - status_thread.cpp:  the bus status reader
///  - hold_thread.cpp:    the hold sender
///  - thermal_thread.cpp: the thermal supervisor

#include <pthread.h>
#include <sys/prctl.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <string>
#include <thread>
#include <utility>

#include "primap_bus/transport.hpp"
#include "primap_msg/messages.hpp"
#include "shared_state.hpp"

namespace lcm {
class LCM;
struct ReceiveBuffer;
}  // namespace lcm

namespace primap {
namespace daemon {

struct DaemonConfig;  // config.hpp
class RtCycle;        // rt_cycle.hpp
class CalibrationSequencer;
struct LoopStats;
struct ReceiveStats;
struct AmplifierStats;
class ThermalSupervisor;

inline long this_tid() noexcept {
  return static_cast<long>(::syscall(SYS_gettid));
}

inline void set_thread_name(const char* name) noexcept {
  ::prctl(PR_SET_NAME, name, 0, 0, 0);
}

/// A std::thread that joins when it goes (a thread is never left running past its owner).
class JoiningThread {
 public:
  JoiningThread() = default;
  template <class F, class... Args>
  explicit JoiningThread(F&& f, Args&&... args)
      : t_(std::forward<F>(f), std::forward<Args>(args)...) {}
  JoiningThread(JoiningThread&&) = default;
  JoiningThread& operator=(JoiningThread&& other) noexcept {
    join();
    t_ = std::move(other.t_);
    return *this;
  }
  ~JoiningThread() { join(); }
  void join() {
    if (t_.joinable()) t_.join();
  }
  bool joinable() const noexcept { return t_.joinable(); }
  std::thread::native_handle_type native_handle() { return t_.native_handle(); }

 private:
  std::thread t_;
};

/// The real-time pthread (started by support::start_rt_thread with its scheduling), joined
/// when it goes.
class JoiningPthread {
 public:
  JoiningPthread() = default;
  JoiningPthread(const JoiningPthread&) = delete;
  JoiningPthread& operator=(const JoiningPthread&) = delete;
  ~JoiningPthread() { join(); }
  /// For start_rt_thread; then mark_started().
  pthread_t& handle() noexcept { return t_; }
  void mark_started() noexcept { started_ = true; }
  void join() noexcept {
    if (started_) ::pthread_join(t_, nullptr);
    started_ = false;
  }

 private:
  pthread_t t_{};
  bool started_ = false;
};

// --- the real-time thread (rt_thread_main.cpp) ---

struct RtContext {
  const DaemonConfig* cfg = nullptr;
  Shared* shared = nullptr;
  /// The loop's writes go here: the bus, or the --inject-write-errors decorator around it.
  bus::Bus* bus = nullptr;
  /// The shutdown frames go here: the bus itself (never fault-injected).
  bus::Bus* shutdown_bus = nullptr;
  RtCycle* cycle = nullptr;
  LoopStats* stats = nullptr;
  CalibrationSequencer* calibration = nullptr;  ///< --calibrate: calibration_main runs instead
};

/// The pointing loop: wake, read, step, write, push (rt_cycle.hpp has every decision), then
/// the shutdown frames. `arg`: RtContext.
void* rt_main(void* arg);
/// `--calibrate` (calibration.hpp): the same loop and shutdown with CalibrationSequencer::step,
/// until the sequencer is done or aborted. `arg`: RtContext.
void* calibration_main(void* arg);

// --- the LCM receive thread (receive_thread.cpp) ---

/// Decodes and validates PSD samples and commands and writes the accepted ones into the
/// mailboxes. Constructed (validating the limits: primap::invalid_argument) before any thread.
class Receiver {
 public:
  Receiver(Shared& sh, ReceiveStats& st, const msg::MessageLimits& limits);
  void on_psd(const lcm::ReceiveBuffer* rbuf, const std::string& channel);
  void on_command(const lcm::ReceiveBuffer* rbuf, const std::string& channel);

 private:
  Shared& sh_;
  ReceiveStats& st_;
  msg::PsdSampleValidator psd_validator_;
  msg::CommandValidator command_validator_;
};

/// Start-up handshake of the receive thread.
struct RxStart {
  std::atomic<int> state{0};  ///< 0 starting, 1 subscribed, -1 subscription failed
  int sched_rc = 0;           ///< pthread_setschedparam result (0: SCHED_FIFO)
};

void receive_main(lcm::LCM* lcm, Shared* sh, const DaemonConfig* cfg, Receiver* receiver,
                  RxStart* start);

// --- the publisher (publish_thread.cpp) ---

struct PublisherCounts {
  std::int64_t taken = 0;  ///< records taken from the ring
  std::int64_t published = 0;
  std::int64_t publish_failures = 0;  ///< LCM refused the message
  std::int64_t logged = 0;
  std::int64_t log_write_failures = 0;  ///< records the log file did not take
};

/// `stall_from_ns`/`stall_to_ns`: --stall-publisher's window (-1: none).
void publish_main(lcm::LCM* lcm, std::string channel, Shared* sh, std::FILE* log,
                  PublisherCounts* counts, std::int64_t stall_from_ns, std::int64_t stall_to_ns);

// --- the bus status reader (status_thread.cpp), the hold sender (hold_thread.cpp) ---

void status_main(bus::Bus* bus, Shared* sh, AmplifierStats* st);
void hold_main(bus::Bus* bus, Shared* sh, const DaemonConfig* cfg);

// --- the thermal supervisor (thermal_thread.cpp) ---

void thermal_main(Shared* sh, ThermalSupervisor* sup, double rate_hz);

}  // namespace daemon
}  // namespace primap
