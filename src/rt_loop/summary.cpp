/// \file summary.cpp
/// Exit summary formatting of primap-rt-loop (see summary.hpp).

#include "summary.hpp"

#include <cstdio>

#include "config.hpp"
#include "primap_msg/messages.hpp"
#include "thermal_supervisor.hpp"

namespace primap {
// This file names the bus, message, support and lock-free buffer components unqualified
// (headers qualify them).
namespace bus {}
namespace msg {}
namespace support {}
namespace rt {}
namespace daemon {
using namespace primap::bus;
using namespace primap::msg;
using namespace primap::support;
using namespace primap::rt;

namespace {

/// The configuration a summary echoes (RunSummary::config; DaemonConfig's defaults without one).
const DaemonConfig& config_of(const RunSummary& s) {
  static const DaemonConfig defaults{};
  return s.config != nullptr ? *s.config : defaults;
}

double us(std::int64_t ns) {
  return static_cast<double>(ns) / 1000.0;
}

/// Percentiles and moments of a [ns] histogram, in [us].
template <std::size_t Bins, std::size_t TailBins>
Json time_us(const Histogram<Bins, TailBins>& h) {
  return {{"p50", us(h.percentile(50.0))},
          {"p99", us(h.percentile(99.0))},
          {"max", us(h.max())},
          {"avg", h.mean() / 1000.0},
          {"min", us(h.min())},
          {"samples", h.count()}};
}

Json rejected_json(const std::array<std::int64_t, ReceiveStats::kChecks>& r) {
  Json j = Json::object();
  for (int i = 1; i < ReceiveStats::kChecks; ++i) {
    j[to_string(static_cast<MessageCheck>(i))] = r[static_cast<std::size_t>(i)];
  }
  return j;
}

}  // namespace

std::int64_t ReceiveStats::psd_rejected_total() const noexcept {
  std::int64_t n = 0;
  for (std::size_t i = 1; i < psd_rejected.size(); ++i) n += psd_rejected[i];
  return n;
}

std::int64_t ReceiveStats::command_rejected_total() const noexcept {
  std::int64_t n = 0;
  for (std::size_t i = 1; i < command_rejected.size(); ++i) n += command_rejected[i];
  return n;
}

Json summary_json(const RunSummary& s) {
  const LoopStats& l = *s.loop;
  const ReceiveStats& r = *s.receive;
  const AmplifierStats& a = *s.amplifiers;
  Json j;
  j["program"] = "primap-rt-loop";
  j["cycles"] = l.cycles;
  j["overruns"] = l.overruns;
  j["stale_samples"] = l.stale_samples;
  j["invalid_samples"] = l.invalid_samples + r.psd_rejected_total() + r.psd_decode_errors;
  j["write_errors"] = l.write_errors;
  j["wake_latency_us"] = {{"min", us(l.wake_latency_ns.min())},
                          {"avg", l.wake_latency_ns.mean() / 1000.0},
                          {"max", us(l.wake_latency_ns.max())},
                          {"p99", us(l.wake_latency_ns.percentile(99.0))},
                          {"p50", us(l.wake_latency_ns.percentile(50.0))},
                          {"p99_9", us(l.wake_latency_ns.percentile(99.9))},
                          {"samples", l.wake_latency_ns.count()}};
  j["compute_time_us"] = time_us(l.compute_ns);
  j["cycle_time_us"] = time_us(l.cycle_ns);
  j["alpha_rms_urad"] = l.alpha_error_rad.rms() * 1e6;
  j["beta_rms_urad"] = l.beta_error_rad.rms() * 1e6;
  Json rms = Json::array();
  Json peak = Json::array();
  for (const RmsAccumulator& x : l.strut_input_pct) {
    rms.push_back(x.rms());
    peak.push_back(x.peak());
  }
  j["strut_input_rms_pct"] = rms;
  j["strut_input_peak_pct"] = peak;
  j["tracking_samples"] = l.fresh_samples;
  Json bins = Json::array();
  for (std::size_t i = 0; i < l.wake_latency_ns.bins(); ++i) {
    if (l.wake_latency_ns.bin(i) != 0) bins.push_back({i, l.wake_latency_ns.bin(i)});
  }
  Json tail = Json::array();
  for (std::size_t i = 0; i < l.wake_latency_ns.tail_bins(); ++i) {
    if (l.wake_latency_ns.tail_bin(i) != 0) {
      tail.push_back({us(l.wake_latency_ns.tail_lower(i)), us(l.wake_latency_ns.tail_lower(i + 1)),
                      l.wake_latency_ns.tail_bin(i)});
    }
  }
  j["wake_latency_histogram"] = {{"bin_width_us", us(l.wake_latency_ns.bin_width())},
                                 {"bins", bins},
                                 {"overflow", l.wake_latency_ns.overflow()},
                                 {"tail_bins", tail},
                                 {"beyond_tail", l.wake_latency_ns.beyond_tail()}};
  j["warmup_cycles"] = l.warmup_cycles;
  j["safe_cycles"] = l.safe_cycles;
  j["closed_loop_cycles"] = l.closed_loop_cycles;
  j["resumes"] = l.resumes;
  j["restarts"] = l.restarts;
  j["kept_state_resumes"] = l.kept_state_resumes;
  j["saturated_cycles"] = l.saturated_cycles;
  j["amplifier_fault_cycles"] = l.amplifier_fault_cycles;
  j["controller_rejects"] = l.controller_rejects;
  j["shutdown_frames"] = l.shutdown_frames;
  j["telemetry_drops"] = l.telemetry_drops;
  j["telemetry_published"] = s.telemetry_published;
  j["telemetry_logged"] = s.telemetry_logged;
  // Every place data can be dropped: records produced = taken + dropped, exactly.
  j["drops"] = {{"telemetry_records", s.telemetry_records},
                {"telemetry_taken", s.telemetry_taken},
                {"telemetry_drops", l.telemetry_drops},
                {"publish_failures", s.publish_failures},
                {"log_write_failures", s.log_write_failures},
                {"psd_written", s.psd_written},
                {"psd_taken", s.psd_taken},
                {"psd_overwritten", s.psd_overwritten},
                {"psd_sequence_gaps", s.psd_sequence_gaps},
                {"psd_resyncs", s.psd_resyncs},
                {"bus_kernel_drops", s.bus_kernel_drops}};
  if (s.cycle != nullptr) {
    const CycleCounters& c = *s.cycle;
    j["held_cycles"] = c.held_cycles;
    j["held_resumes"] = c.held_resumes;
    j["amplifier_silent_cycles"] = c.amplifier_silent_cycles;
    j["bus_fault_cycles"] = c.bus_fault_cycles;
    j["sensor_timeouts"] = c.sensor_timeouts;
    j["psd_out_of_range_cycles"] = c.psd_out_of_range_cycles;
    j["catch_up_cycles"] = c.catch_up_cycles;
    j["catch_up_steps"] = c.catch_up_steps;
    j["timing_fallbacks"] = c.timing_fallbacks;
    j["timing_recoveries"] = c.timing_recoveries;
    j["timing_fallback_cycles"] = c.timing_fallback_cycles;
    j["timing_swap_refusals"] = c.timing_swap_refusals;
    j["timing_intermediate_entries"] = c.timing_intermediate_entries;
    j["timing_intermediate_exits"] = c.timing_intermediate_exits;
    j["timing_intermediate_cycles"] = c.timing_intermediate_cycles;
    j["engagements"] = c.engagements;
    j["max_consecutive_write_failures"] = c.max_consecutive_write_failures;
    j["first_closed_cycle"] = c.first_closed_cycle;
    j["slew_limited_cycles"] = c.slew_limited_cycles;
    // Strut failure (docs/rt-loop.md, "Strut failure").
    j["reconfigurations"] = c.reconfigurations;
    j["locked_struts"] = c.locked_struts;
    Json numbers = Json::array();
    for (int i = 0; i < kAmplifierCount; ++i) {
      if (((c.locked_struts >> i) & 1u) != 0) numbers.push_back(i + 1);
    }
    const auto us_or_null = [](std::int64_t ns) { return ns >= 0 ? Json(us(ns)) : Json(nullptr); };
    const auto or_null = [](std::int64_t n) { return n >= 0 ? Json(n) : Json(nullptr); };
    j["reconfiguration"] = {{"locked_strut_numbers", numbers},
                            {"refusals", c.reconfiguration_refusals},
                            {"lock_time_us_last", us_or_null(c.reconfiguration_lock_ns_last)},
                            {"lock_time_us_max", us_or_null(c.reconfiguration_lock_ns_max)},
                            {"cycles_to_closed_last", or_null(c.reconfiguration_cycles_last)},
                            {"cycles_to_closed_max", or_null(c.reconfiguration_cycles_max)},
                            {"clear_cycles", c.reconfiguration_clear_cycles}};
  }
  {
    // Thermal re-weighting (docs/rt-loop.md, "Thermal re-weighting"); the temperatures are the
    // amplifiers' reports (protocol 4.6), null where none came.
    Json temps = Json::array(), peaks = Json::array(), limits = Json::array(),
         flags = Json::array();
    for (std::size_t i = 0; i < static_cast<std::size_t>(kAmplifierCount); ++i) {
      const bool have = a.have_thermal[i];
      temps.push_back(have ? Json(celsius_from_centi(a.last_thermal[i].winding_centi_c))
                           : Json(nullptr));
      peaks.push_back(have ? Json(a.winding_peak_c[i]) : Json(nullptr));
      limits.push_back(have ? Json(a.last_thermal[i].current_limit) : Json(nullptr));
      flags.push_back(a.thermal_flags_seen[i]);
    }
    const DaemonConfig& cfg = config_of(s);
    const ThermalWeightLaw law{};  // min_change is the law's own; the others configured
    Json th = {{"enabled", cfg.thermal_reweighting},
               {"rate_hz", cfg.thermal_rate_hz},
               {"transition_cycles", cfg.thermal_transition_cycles()},
               {"law",
                {{"knee_c", cfg.thermal_knee_c},
                 {"full_c", cfg.thermal_full_c},
                 {"gain", cfg.thermal_gain},
                 {"max_weight", cfg.thermal_max_weight},
                 {"max_rate_per_s", cfg.thermal_max_rate_per_s},
                 {"min_change", law.min_change}}},
               {"thermal_frames", a.thermal_frames},
               {"strut_temperature_c", temps},
               {"strut_temperature_peak_c", peaks},
               {"current_limit_counts", limits},
               {"thermal_flags_seen", flags}};
    if (s.cycle != nullptr) {
      th["weights"] = s.cycle->weights;
      th["swaps"] = s.cycle->weight_swaps;
      th["refusals"] = s.cycle->weight_refusals;
      th["generation"] = s.cycle->weight_generation;
      th["take_us_max"] = us(s.cycle->weight_take_ns_max);
      j["weights"] = s.cycle->weights;
      j["weight_swaps"] = s.cycle->weight_swaps;
    }
    if (s.thermal != nullptr) {
      const ThermalSupervisorStats& t = *s.thermal;
      th["supervisor"] = {{"ticks", t.ticks},
                          {"publications", t.publications},
                          {"taken", s.thermal_taken},
                          {"prepare_failures", t.prepare_failures},
                          {"not_taken_waits", t.not_taken_waits},
                          {"mask_republications", t.mask_republications},
                          {"prepare_us_max", us(t.prepare_ns_max)}};
    } else {
      th["supervisor"] = nullptr;
    }
    j["thermal"] = th;
  }
  j["injected_write_failures"] = s.injected_write_failures;
  j["hold_frames"] = s.hold_frames;
  j["rt_allocations_after_warmup"] = s.alloc_probe_installed && l.alloc_probe_armed
                                         ? static_cast<std::int64_t>(l.rt_allocations)
                                         : -1;
  j["lcm"] = {{"psd_received", r.psd_received},
              {"psd_accepted", r.psd_accepted},
              {"psd_decode_errors", r.psd_decode_errors},
              {"psd_rejected", rejected_json(r.psd_rejected)},
              {"command_received", r.command_received},
              {"command_accepted", r.command_accepted},
              {"command_decode_errors", r.command_decode_errors},
              {"command_rejected", rejected_json(r.command_rejected)}};
  Json current = Json::array();
  for (std::size_t i = 0; i < static_cast<std::size_t>(kAmplifierCount); ++i) {
    current.push_back(a.have_status[i] ? Json(a.last[i].measured_current) : Json(nullptr));
  }
  j["bus"] = {{"tx_frames", s.bus_tx_frames},
              {"tx_would_block", s.bus_tx_would_block},
              {"tx_errors", s.bus_tx_errors},
              {"status_frames", a.status_frames},
              {"emergency_frames", a.emergency_frames},
              {"rejected_frames", a.rejected_frames},
              {"status_per_amplifier", a.status_per_amplifier},
              {"faults_seen", a.faults_seen},
              {"rx_filtered", s.bus_rx_filtered},
              {"error_frames", s.bus_error_frames},
              {"bus_off_events", s.bus_off_events},
              {"last_measured_current_counts", current}};
  j["environment"] = {{"memory_locked", s.memory_locked},
                      {"sched_fifo", s.sched_fifo},
                      {"rx_sched_fifo", s.rx_sched_fifo},
                      {"cpu_pinned", s.cpu_pinned},
                      {"degraded", !s.degraded_reasons.empty()},
                      {"degraded_reasons", s.degraded_reasons},
                      {"rt_tid", s.rt_tid},
                      {"run_time_s", s.run_time_s}};
  const DaemonConfig& cfg = config_of(s);
  j["config"] = {{"bus", cfg.bus},
                 {"bus_format", cfg.bus_format == FrameFormat::fd ? "fd" : "classic"},
                 {"command", to_string(cfg.command)},
                 {"weights_name", cfg.weights_name},
                 {"weights", cfg.weights},
                 {"compensator", cfg.compensator},
                 {"levels", cfg.levels},
                 {"timing_fallback", s.timing_fallback},
                 {"rate_hz", cfg.rate_hz},
                 {"priority", cfg.priority},
                 {"rx_priority", cfg.rx_priority},
                 {"cpu", cfg.cpu},
                 {"stale_after_us", cfg.stale_after_us},
                 {"keep_state_within_ms", cfg.keep_state_within_ms},
                 {"status_polls", s.status_polls},
                 {"amplifier_silence_ms", s.amplifier_silence_ms},
                 {"max_write_failures", cfg.max_write_failures},
                 {"loop_delay_samples", cfg.loop_delay_samples},
                 {"min_phase_margin_deg", cfg.min_phase_margin_deg},
                 {"min_gain_margin_db", cfg.min_gain_margin_db},
                 {"max_slew_urad_per_s", cfg.max_slew_urad_per_s},
                 {"on_strut_failure", to_string(cfg.on_strut_failure)},
                 {"silence_lock_ms", s.silence_lock_ms}};
  j["loop_check"] = {{"phase_margin_deg", s.phase_margin_deg},
                     {"gain_margin_db", s.gain_margin_db},
                     {"spectral_radius", s.spectral_radius},
                     {"delay_samples", cfg.loop_delay_samples}};
  j["command_reach_urad"] = s.command_reach_urad;
  j["command_limit_urad"] = s.command_limit_urad;
  return j;
}

std::string format_summary_json(const RunSummary& s) {
  return to_json_text(summary_json(s));
}

std::string format_summary_text(const RunSummary& s) {
  const LoopStats& l = *s.loop;
  const ReceiveStats& r = *s.receive;
  const AmplifierStats& a = *s.amplifiers;
  std::string t;
  char buf[512];
  auto line = [&](const char* f, auto... v) {
    std::snprintf(buf, sizeof buf, f, v...);
    t += buf;
  };
  const DaemonConfig& cfg = config_of(s);
  line("primap-rt-loop summary (%s, %s, %.6g Hz, weights %s, command %s)\n", cfg.bus.c_str(),
       cfg.bus_format == FrameFormat::fd ? "fd" : "classic", cfg.rate_hz, cfg.weights_name.c_str(),
       to_string(cfg.command));
  if (s.degraded_reasons.empty()) {
    line(
        "  real-time:        SCHED_FIFO %d (LCM receive thread %s), memory locked%s, rt thread tid "
        "%ld\n",
        cfg.priority,
        s.rx_sched_fifo ? ("SCHED_FIFO " + std::to_string(cfg.rx_priority)).c_str() : "normal",
        s.cpu_pinned ? (", cpu " + std::to_string(cfg.cpu)).c_str() : "", s.rt_tid);
  } else {
    t += "  real-time:        DEGRADED:";
    for (const std::string& d : s.degraded_reasons) t += " [" + d + "]";
    line("; rt thread tid %ld\n", s.rt_tid);
  }
  line("  run time:         %.3f s\n", s.run_time_s);
  line(
      "  cycles:           %lld (warm-up %lld, closed loop %lld, safe %lld, resumes %lld: "
      "%lld restarts, %lld with kept state)\n",
      static_cast<long long>(l.cycles), static_cast<long long>(l.warmup_cycles),
      static_cast<long long>(l.closed_loop_cycles), static_cast<long long>(l.safe_cycles),
      static_cast<long long>(l.resumes), static_cast<long long>(l.restarts),
      static_cast<long long>(l.kept_state_resumes));
  line("  overruns:         %lld\n", static_cast<long long>(l.overruns));
  line("  stale samples:    %lld cycles\n", static_cast<long long>(l.stale_samples));
  line(
      "  invalid samples:  %lld (receive: %lld rejected, %lld undecodable; real-time re-check: "
      "%lld)\n",
      static_cast<long long>(l.invalid_samples + r.psd_rejected_total() + r.psd_decode_errors),
      static_cast<long long>(r.psd_rejected_total()), static_cast<long long>(r.psd_decode_errors),
      static_cast<long long>(l.invalid_samples));
  if (s.cycle != nullptr) {
    line("  out of range:     %lld cycles safe at once (PSD beyond its range, no hold)\n",
         static_cast<long long>(s.cycle->psd_out_of_range_cycles));
  }
  line("  write errors:     %lld\n", static_cast<long long>(l.write_errors));
  line("  amplifier faults: %lld cycles held safe; status frames %lld, emergencies %lld\n",
       static_cast<long long>(l.amplifier_fault_cycles), static_cast<long long>(a.status_frames),
       static_cast<long long>(a.emergency_frames));
  if (s.cycle != nullptr) {
    const CycleCounters& c = *s.cycle;
    std::string locked;
    for (int i = 0; i < kAmplifierCount; ++i) {
      if (((c.locked_struts >> i) & 1u) != 0)
        locked += (locked.empty() ? "" : ",") + std::to_string(i + 1);
    }
    line(
        "  strut failures:   %lld reconfigurations (--on-strut-failure %s), locked struts [%s], "
        "lock_struts %.2f us (max), closed again %lld cycles after the lock (last), %lld refused\n",
        static_cast<long long>(c.reconfigurations), to_string(cfg.on_strut_failure), locked.c_str(),
        c.reconfiguration_lock_ns_max >= 0 ? us(c.reconfiguration_lock_ns_max) : 0.0,
        static_cast<long long>(c.reconfiguration_cycles_last),
        static_cast<long long>(c.reconfiguration_refusals));
  }
  if (s.cycle != nullptr) {
    const CycleCounters& c = *s.cycle;
    line(
        "  timing:           fallback %s: %lld swaps to the low-rate compensators, %lld back, "
        "%lld closed cycles on them (%lld refused); %lld to the intermediate ones, %lld back, "
        "%lld cycles on them; %lld late cycles caught up %lld steps\n",
        s.timing_fallback ? "on" : "off", static_cast<long long>(c.timing_fallbacks),
        static_cast<long long>(c.timing_recoveries),
        static_cast<long long>(c.timing_fallback_cycles),
        static_cast<long long>(c.timing_swap_refusals),
        static_cast<long long>(c.timing_intermediate_entries),
        static_cast<long long>(c.timing_intermediate_exits),
        static_cast<long long>(c.timing_intermediate_cycles),
        static_cast<long long>(c.catch_up_cycles), static_cast<long long>(c.catch_up_steps));
    line(
        "  thermal:          re-weighting %s, %lld swaps (%lld refused), weights [%.3g %.3g %.3g "
        "%.3g %.3g %.3g]",
        cfg.thermal_reweighting ? "on" : "off", static_cast<long long>(c.weight_swaps),
        static_cast<long long>(c.weight_refusals), c.weights[0], c.weights[1], c.weights[2],
        c.weights[3], c.weights[4], c.weights[5]);
    t += "; peak winding [C]";
    for (std::size_t i = 0; i < static_cast<std::size_t>(kAmplifierCount); ++i) {
      if (a.have_thermal[i]) {
        line(" %.1f", a.winding_peak_c[i]);
      } else {
        t += " -";
      }
    }
    t += "\n";
  }
  line("  saturated cycles: %lld; controller rejects %lld; telemetry drops %lld\n",
       static_cast<long long>(l.saturated_cycles), static_cast<long long>(l.controller_rejects),
       static_cast<long long>(l.telemetry_drops));
  if (s.alloc_probe_installed && l.alloc_probe_armed) {
    line("  rt allocations:   %llu after warm-up\n",
         static_cast<unsigned long long>(l.rt_allocations));
  } else {
    t += "  rt allocations:   not measured (run ended before warm-up)\n";
  }
  line("  wake latency:     min %.1f us, avg %.1f us, max %.1f us, p99 %.1f us (%llu samples)\n",
       us(l.wake_latency_ns.min()), l.wake_latency_ns.mean() / 1000.0, us(l.wake_latency_ns.max()),
       us(l.wake_latency_ns.percentile(99.0)),
       static_cast<unsigned long long>(l.wake_latency_ns.count()));
  line("  compute time:     p50 %.1f us, p99 %.1f us, max %.1f us (controller step, %llu cycles)\n",
       us(l.compute_ns.percentile(50.0)), us(l.compute_ns.percentile(99.0)), us(l.compute_ns.max()),
       static_cast<unsigned long long>(l.compute_ns.count()));
  line("  cycle time:       p50 %.1f us, p99 %.1f us, max %.1f us (wake-up to bus write done)\n",
       us(l.cycle_ns.percentile(50.0)), us(l.cycle_ns.percentile(99.0)), us(l.cycle_ns.max()));
  line("  tracking RMS:     alpha %.3f urad, beta %.3f urad (%lld samples)\n",
       l.alpha_error_rad.rms() * 1e6, l.beta_error_rad.rms() * 1e6,
       static_cast<long long>(l.fresh_samples));
  t += "  strut input RMS:  ";
  for (int i = 0; i < 6; ++i) {
    line("%s%d: %.2f %%", i ? ", " : "", i + 1,
         l.strut_input_pct[static_cast<std::size_t>(i)].rms());
  }
  t += "\n  wake latency histogram (us: cycles; empty bins omitted):\n";
  int printed = 0;
  for (std::size_t i = 0; i < l.wake_latency_ns.bins(); ++i) {
    if (l.wake_latency_ns.bin(i) == 0) continue;
    line("%s%06zu %06llu", printed % 4 == 0 ? "    " : "   ", i,
         static_cast<unsigned long long>(l.wake_latency_ns.bin(i)));
    if (++printed % 4 == 0) t += "\n";
  }
  if (printed % 4 != 0) t += "\n";
  line("    overflows (>= %lld us): %llu\n",
       static_cast<long long>(l.wake_latency_ns.bins() *
                              static_cast<std::size_t>(kWakeLatencyBinNs) / 1000),
       static_cast<unsigned long long>(l.wake_latency_ns.overflow()));
  for (std::size_t i = 0; i < l.wake_latency_ns.tail_bins(); ++i) {
    if (l.wake_latency_ns.tail_bin(i) == 0) continue;
    line("      [%.0f, %.0f) us: %llu\n", us(l.wake_latency_ns.tail_lower(i)),
         us(l.wake_latency_ns.tail_lower(i + 1)),
         static_cast<unsigned long long>(l.wake_latency_ns.tail_bin(i)));
  }
  if (l.wake_latency_ns.beyond_tail() != 0) {
    line("      >= %.0f us: %llu\n",
         us(l.wake_latency_ns.tail_lower(l.wake_latency_ns.tail_bins())),
         static_cast<unsigned long long>(l.wake_latency_ns.beyond_tail()));
  }
  return t;
}

}  // namespace daemon
}  // namespace primap
