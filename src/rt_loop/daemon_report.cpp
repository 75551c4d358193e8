/// \file daemon_report.cpp
/// The lifecycle's report phase (daemon_lifecycle.hpp): after stop(), the summary (text on
/// stdout, JSON with --summary-json) from the threads' statistics and the configuration, or
/// the calibration's estimate (calibration.hpp).

#include <cstdio>
#include <stdexcept>
#include <string>

#include "calibration.hpp"
#include "config.hpp"
#include "daemon_lifecycle.hpp"
#include "fault_injecting_bus.hpp"
#include "primap/control/controller.hpp"
#include "primap_support/files.hpp"
#include "rt_cycle.hpp"

namespace primap {
namespace daemon {

int Daemon::report() {
  if (calibration_) {
    return finish_calibration(*calibration_, cfg_.calibrate_file,
                              controller_->parameters().jacobian.topRows<2>(),
                              loop_stats_->rt_allocations);
  }
  fill_summary();
  std::fputs(format_summary_text(summary_).c_str(), stdout);
  std::fflush(stdout);
  if (!cfg_.summary_json.empty()) {
    try {
      support::write_text_file(cfg_.summary_json, format_summary_json(summary_));
    } catch (const std::exception& e) {
      throw std::runtime_error(std::string("--summary-json ") + e.what());
    }
  }
  return 0;
}

void Daemon::fill_summary() {
  RunSummary& s = summary_;
  s.config = &cfg_;
  s.timing_fallback =
      cfg_.timing_fallback && cfg_.compensator_choice == CompensatorChoice::standard;
  s.status_polls = cycle_->config().status_polls;
  s.amplifier_silence_ms = static_cast<double>(cycle_->config().amplifier_silence_ns) * 1e-6;
  s.silence_lock_ms = static_cast<double>(cycle_->config().silence_lock_ns) * 1e-6;
  s.cycle = &cycle_->counters();
  s.thermal = supervisor_ ? &supervisor_->stats() : nullptr;
  s.thermal_taken = handover_ ? static_cast<std::int64_t>(handover_->taken()) : 0;
  s.injected_write_failures = faulty_bus_ ? faulty_bus_->injected() : 0;
  s.hold_frames = shared_->hold_frames.load(std::memory_order_relaxed);
  s.bus_rx_filtered = status_bus_->stats().rx_filtered;
  s.bus_error_frames = status_bus_->stats().rx_error_frames;
  s.bus_off_events = status_bus_->stats().bus_off_events;
  s.loop = loop_stats_.get();
  s.receive = rx_stats_.get();
  s.amplifiers = amp_stats_.get();
  s.bus_tx_frames = bus_->stats().tx_frames;
  s.bus_tx_would_block = bus_->stats().tx_would_block;
  s.bus_tx_errors = bus_->stats().tx_errors;
  s.telemetry_published = pub_counts_.published;
  s.telemetry_logged = pub_counts_.logged;
  s.telemetry_taken = pub_counts_.taken;
  s.publish_failures = pub_counts_.publish_failures;
  s.log_write_failures = pub_counts_.log_write_failures;
  s.telemetry_records = cycle_->telemetry_records();
  // Exact now that both threads have stopped: a sample written last and never read is not lost.
  msg::PsdSample last;
  const bool unread = shared_->psd.read(last);
  s.psd_written = shared_->psd_written.load();
  s.psd_taken = shared_->psd_taken_final.load();
  s.psd_overwritten = s.psd_written - s.psd_taken - (unread ? 1 : 0);
  s.psd_sequence_gaps = shared_->psd_sequence_gaps.load();
  s.psd_resyncs = shared_->psd_resyncs.load();
  s.bus_kernel_drops = static_cast<std::int64_t>(status_bus_->stats().rx_kernel_drops);
}

}  // namespace daemon
}  // namespace primap
