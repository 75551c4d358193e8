/// \file receive_thread.cpp
/// The LCM receive thread (daemon_threads.hpp): owns the receiving lcm::LCM, decodes and
/// validates PSD samples and commands (messages.hpp) and writes the accepted ones into the
/// mailboxes.

#include <pthread.h>
#include <sched.h>

#include <chrono>
#include <lcm/lcm-cpp.hpp>
#include <thread>

#include "config.hpp"
#include "daemon_threads.hpp"
#include "rt_policy.hpp"
#include "summary.hpp"

namespace primap {
namespace daemon {

Receiver::Receiver(Shared& sh, ReceiveStats& st, const msg::MessageLimits& limits)
    : sh_(sh), st_(st), psd_validator_(limits), command_validator_(limits) {}

void Receiver::on_psd(const lcm::ReceiveBuffer* rbuf, const std::string& /*channel*/) {
  ++st_.psd_received;
  primap_lcm::psd_sample_t m;
  if (m.decode(rbuf->data, 0, rbuf->data_size) < 0) {
    ++st_.psd_decode_errors;
    sh_.rx_psd_rejected.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  const msg::PsdSample s = msg::to_psd_sample(m);
  const msg::MessageCheck r = psd_validator_.check(s, msg::monotonic_now_us());
  if (r != msg::MessageCheck::ok) {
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

void Receiver::on_command(const lcm::ReceiveBuffer* rbuf, const std::string& /*channel*/) {
  ++st_.command_received;
  primap_lcm::pointing_command_t m;
  if (m.decode(rbuf->data, 0, rbuf->data_size) < 0) {
    ++st_.command_decode_errors;
    return;
  }
  const msg::PointingCommand c = msg::to_pointing_command(m);
  const msg::MessageCheck r = command_validator_.check(c, msg::monotonic_now_us());
  if (r != msg::MessageCheck::ok) {
    ++st_.command_rejected[static_cast<std::size_t>(r)];
    return;
  }
  ++st_.command_accepted;
  sh_.command.write(c);
}

/// It makes itself SCHED_FIFO at --rx-priority BEFORE subscribing: liblcm's udpm provider
/// starts its own socket-reading thread at the first subscribe, and that thread inherits the
/// policy of the thread that creates it (pthread's default inheritance), so the whole sample
/// path runs at the documented real-time priority (docs/rt-loop.md, "Threads").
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

}  // namespace daemon
}  // namespace primap
