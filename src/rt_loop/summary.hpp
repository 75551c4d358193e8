#pragma once
/// \file summary.hpp
/// What the daemon measured, and its exit summary as text (stdout) and as one JSON document
/// (`--summary-json`; scripts rely on its keys: keep them).
///
/// LoopStats and CycleCounters (loop_stats.hpp) are filled by the real-time thread; ReceiveStats by
/// the LCM receive thread; AmplifierStats by the bus status reader. They are read, and the summary
/// formatted, after those threads are joined.

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "loop_stats.hpp"
#include "primap/control/thermal_weights.hpp"
#include "primap_bus/can_protocol.hpp"
#include "primap_support/json.hpp"
#include "primap_support/stats.hpp"

namespace primap {
namespace daemon {

/// Counters of the LCM receive thread (rejections by messages.hpp's MessageCheck).
struct ReceiveStats {
  static constexpr int kChecks = 8;  ///< number of MessageCheck values
  std::int64_t psd_received = 0;
  std::int64_t psd_accepted = 0;
  std::int64_t psd_decode_errors = 0;
  std::array<std::int64_t, kChecks> psd_rejected{};  ///< by MessageCheck value
  std::int64_t command_received = 0;
  std::int64_t command_accepted = 0;
  std::int64_t command_decode_errors = 0;
  std::array<std::int64_t, kChecks> command_rejected{};
  std::int64_t psd_rejected_total() const noexcept;
  std::int64_t command_rejected_total() const noexcept;
};

/// What the bus status reader saw from the amplifiers (docs/can-protocol.md 4.3, 4.4).
struct AmplifierStats {
  std::int64_t status_frames = 0;
  std::int64_t emergency_frames = 0;
  std::int64_t rejected_frames = 0;  ///< protocol frames failing decode
  std::int64_t other_frames = 0;     ///< command frames of other controllers, unknown ids
  std::array<std::int64_t, bus::kAmplifierCount> status_per_amplifier{};
  std::array<std::uint8_t, bus::kAmplifierCount> faults_seen{};  ///< OR of fault bits ever reported
  std::array<bool, bus::kAmplifierCount> have_status{};
  std::array<bus::AmplifierStatus, bus::kAmplifierCount> last{};  ///< last status of each amplifier
  // Thermal status frames (protocol 4.6).
  std::int64_t thermal_frames = 0;
  std::array<bool, bus::kAmplifierCount> have_thermal{};
  std::array<bus::ThermalStatus, bus::kAmplifierCount>
      last_thermal{};  ///< last thermal status of each amplifier
  std::array<double, bus::kAmplifierCount>
      winding_peak_c{};  ///< [C] highest winding temperature reported
  std::array<std::uint8_t, bus::kAmplifierCount>
      thermal_flags_seen{};  ///< OR of kThermal* flags ever reported
};

struct ThermalSupervisorStats;  // thermal_supervisor.hpp
struct DaemonConfig;            // config.hpp

/// Everything the exit summary prints.
struct RunSummary {
  /// The run's configuration (config.hpp), echoed as the summary's "config" object (nullptr:
  /// DaemonConfig's defaults). The four values below are derived from it as the cycle applies
  /// them (daemon_lifecycle.cpp cycle_config).
  const DaemonConfig* config = nullptr;
  bool timing_fallback = false;       ///< the timing fallback was configured (rt_cycle.hpp)
  int status_polls = 0;               ///< per cycle, in force (classic frames: at most 1)
  double amplifier_silence_ms = 0.0;  ///< the limit in force (derived when not configured)
  double silence_lock_ms = 0.0;       ///< --silence-lock-ms, in force
  // the start-up loop check (controller_setup.hpp)
  double phase_margin_deg = 0, gain_margin_db = 0, spectral_radius = 0;
  double command_reach_urad = 0, command_limit_urad = 0;
  // environment
  bool memory_locked = false;
  bool sched_fifo = false;
  bool rx_sched_fifo = false;  ///< the LCM receive thread runs SCHED_FIFO at rx_priority
  bool cpu_pinned = false;
  std::vector<std::string> degraded_reasons;  ///< empty: not degraded
  long rt_tid = 0;
  double run_time_s = 0.0;
  bool alloc_probe_installed = false;
  // measurements
  const LoopStats* loop = nullptr;
  const ReceiveStats* receive = nullptr;
  const AmplifierStats* amplifiers = nullptr;
  const CycleCounters* cycle = nullptr;
  // Thermal re-weighting (docs/rt-loop.md, "Thermal re-weighting").
  const ThermalSupervisorStats* thermal = nullptr;  ///< nullptr: re-weighting off
  std::int64_t thermal_taken = 0;                   ///< publications the real-time thread took
  std::int64_t injected_write_failures = 0;         ///< frames refused by --inject-write-errors
  std::int64_t hold_frames = 0;  ///< frames the hold sender repeated (real-time thread stalled)
  // Drop accounting (docs/rt-loop.md, "Counters")
  std::int64_t telemetry_records =
      0;                             ///< records the real-time thread produced (pushed or dropped)
  std::int64_t telemetry_taken = 0;  ///< records the publisher took from the ring
  std::int64_t publish_failures = 0;
  std::int64_t log_write_failures = 0;
  std::int64_t psd_written = 0;      ///< samples the receive thread put into the mailbox
  std::int64_t psd_taken = 0;        ///< ... of them the real-time thread read
  std::int64_t psd_overwritten = 0;  ///< samples written into the mailbox and never read
  std::int64_t psd_sequence_gaps = 0;
  std::int64_t psd_resyncs = 0;
  std::int64_t bus_kernel_drops = 0;
  std::uint64_t bus_rx_filtered = 0;   ///< status reader: frames outside its filter (udp)
  std::uint64_t bus_error_frames = 0;  ///< status reader: CAN error frames
  std::uint64_t bus_off_events = 0;    ///< status reader: bus-off error frames
  std::uint64_t bus_tx_frames = 0;
  std::uint64_t bus_tx_would_block = 0;
  std::uint64_t bus_tx_errors = 0;
  std::int64_t telemetry_published = 0;
  std::int64_t telemetry_logged = 0;
};

/// Human-readable summary (counters, latency min/avg/max/p99, a cyclictest-style histogram of
/// the non-empty bins, compute-time percentiles, tracking RMS, strut inputs).
/// Precondition: loop, receive and amplifiers are set.
std::string format_summary_text(const RunSummary& s);

/// The exit summary as JSON (docs/rt-loop.md, "The summary"), with at least the keys scripts
/// rely on: cycles, overruns, stale_samples, write_errors, wake_latency_us {min, avg, max,
/// p99}, compute_time_us {p50, p99, max} (the controller's step), alpha_rms_urad, beta_rms_urad
/// (command minus measured PSD), strut_input_rms_pct [6]; plus cycle_time_us (wake-up to bus
/// write done), the histogram, the other counters, the environment and the configuration.
/// Precondition as format_summary_text.
support::Json summary_json(const RunSummary& s);

/// summary_json(s) as text: one JSON document, indented, ending with a newline.
std::string format_summary_json(const RunSummary& s);

}  // namespace daemon
}  // namespace primap
