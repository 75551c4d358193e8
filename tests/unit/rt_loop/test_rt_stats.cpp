// Statistics of the daemon (src/rt_loop/stats.hpp, rt_thread.hpp next_deadline, summary.hpp):
// histogram percentiles against a sorted-array nearest-rank reference, exact moments, RMS against
// a direct computation, cyclictest's overrun arithmetic against a step-by-step loop, the JSON
// summary's contract keys and values (parsed back); and the per-cycle decisions of rt_policy.hpp
// (stale samples, the packed amplifier fault word, when a safe command clears faults) against their
// documented rules.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <random>
#include <vector>

#include "config.hpp"
#include "primap_support/stats.hpp"
#include "rt_policy.hpp"
#include "rt_thread.hpp"
#include "summary.hpp"

namespace {

using primap::support::Histogram;
using primap::support::RmsAccumulator;
using testing::HasSubstr;

/// Nearest-rank percentile of the sorted samples: x_k, k = max(1, ceil(p/100 n)).
std::int64_t reference_percentile(std::vector<std::int64_t> v, double p) {
  std::sort(v.begin(), v.end());
  const double n = static_cast<double>(v.size());
  std::size_t k = static_cast<std::size_t>(std::ceil(p / 100.0 * n));
  k = std::clamp<std::size_t>(k, 1, v.size());
  return v[k - 1];
}

template <std::size_t Bins>
void check_against_reference(const std::vector<std::int64_t>& samples, std::int64_t width) {
  Histogram<Bins> h(width);
  for (std::int64_t s : samples) h.add(s);
  ASSERT_EQ(h.count(), samples.size());
  EXPECT_EQ(h.min(), *std::min_element(samples.begin(), samples.end()));
  EXPECT_EQ(h.max(), *std::max_element(samples.begin(), samples.end()));
  long double sum = 0;
  for (std::int64_t s : samples) sum += s;
  EXPECT_NEAR(h.mean(), static_cast<double>(sum / samples.size()),
              1e-9 * std::fabs(h.mean()) + 1e-9);
  const std::int64_t top = static_cast<std::int64_t>(Bins) * width;
  for (double p : {0.0, 0.1, 1.0, 10.0, 25.0, 50.0, 75.0, 90.0, 99.0, 99.9, 99.99, 100.0}) {
    const std::int64_t ref = reference_percentile(samples, p);
    const std::int64_t got = h.percentile(p);
    if (ref >= 0 && ref < top) {
      // The bin holding x_k gives an upper bound less than one bin width above it.
      EXPECT_LE(ref, got) << "p = " << p;
      EXPECT_LE(got, ref + width - 1) << "p = " << p;
    } else if (ref >= top) {
      EXPECT_EQ(got, h.max()) << "p = " << p;
      EXPECT_LE(ref, got) << "p = " << p;
    } else {
      EXPECT_LE(ref, got) << "p = " << p;  // negative samples live in bin 0
    }
  }
  EXPECT_EQ(h.percentile(100.0), h.max());
  std::uint64_t total = h.overflow();
  for (std::size_t i = 0; i < Bins; ++i) total += h.bin(i);
  EXPECT_EQ(total, samples.size());
}

TEST(Histogram, PercentilesMatchSortedArrayWithinOneBin) {
  std::mt19937_64 rng(12345);
  // Exponential-ish latencies in ns, mostly inside 1000 us, some overflow.
  std::exponential_distribution<double> expo(1.0 / 8000.0);
  std::vector<std::int64_t> lat;
  for (int i = 0; i < 50000; ++i) lat.push_back(static_cast<std::int64_t>(expo(rng)));
  for (int i = 0; i < 30; ++i) lat.push_back(2000000 + i * 1000);  // 2 ms outliers: overflow
  check_against_reference<1000>(lat, 1000);

  // Uniform integers over a range that straddles the top, small bins.
  std::uniform_int_distribution<std::int64_t> uni(0, 2500);
  std::vector<std::int64_t> u;
  for (int i = 0; i < 10007; ++i) u.push_back(uni(rng));
  check_against_reference<2000>(u, 1);  // width 1: exact below 2000
  check_against_reference<20>(u, 100);
}

TEST(Histogram, ExactWhenBinWidthIsOne) {
  Histogram<100> h(1);
  std::vector<std::int64_t> v = {5, 3, 3, 9, 0, 42, 7, 7, 7, 1};
  for (auto x : v) h.add(x);
  for (double p = 1.0; p <= 100.0; p += 1.0)
    EXPECT_EQ(h.percentile(p), reference_percentile(v, p)) << p;
}

TEST(Histogram, SmallCasesByHand) {
  Histogram<10> h(10);
  EXPECT_EQ(h.count(), 0u);
  EXPECT_EQ(h.percentile(50), 0);
  EXPECT_EQ(h.mean(), 0.0);
  h.add(15);                        // bin 1
  EXPECT_EQ(h.percentile(50), 15);  // clamped to max
  h.add(31);                        // bin 3
  h.add(-4);                        // bin 0, exact min
  EXPECT_EQ(h.min(), -4);
  EXPECT_EQ(h.max(), 31);
  EXPECT_EQ(h.sum(), 42);
  EXPECT_DOUBLE_EQ(h.mean(), 14.0);
  EXPECT_EQ(h.bin(0), 1u);
  EXPECT_EQ(h.bin(1), 1u);
  EXPECT_EQ(h.bin(3), 1u);
  EXPECT_EQ(h.bin(99), 0u);
  // ranks: p=33.3 -> k=1 (bin 0 -> upper 9), p=50 -> k=2 (bin 1 -> 19), p=100 -> max 31
  EXPECT_EQ(h.percentile(33.3), 9);
  EXPECT_EQ(h.percentile(50), 19);
  EXPECT_EQ(h.percentile(100), 31);
  EXPECT_EQ(h.percentile(std::nan("")), 31);
  h.add(1000);  // overflow
  EXPECT_EQ(h.overflow(), 1u);
  EXPECT_EQ(h.percentile(100), 1000);
  h.reset();
  EXPECT_EQ(h.count(), 0u);
  EXPECT_EQ(h.overflow(), 0u);
  EXPECT_EQ(h.bin(1), 0u);
}

TEST(Histogram, LogTailKeepsPercentilesDefinedOnAStarvedHost) {
  // The daemon's wake-up histogram (1 us bins to 1 ms, then 8 log bins per octave) against a
  // direct sort of the same samples, on a host whose wake-ups come milliseconds late: 40 % of
  // them beyond the linear bins (a log-uniform spread over 1-60 ms), so p50, p99 and p99.9 all
  // fall into the tail, where a linear histogram has only "overflow" to say.
  std::mt19937_64 rng(2026);
  std::exponential_distribution<double> expo(1.0 / 30000.0);
  std::uniform_real_distribution<double> lg(std::log(1.0e6), std::log(6.0e7));
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::vector<std::int64_t> v;
  for (int i = 0; i < 40000; ++i) {
    v.push_back(u01(rng) < 0.4 ? static_cast<std::int64_t>(std::exp(lg(rng)))
                               : static_cast<std::int64_t>(expo(rng)));
  }
  v.push_back(2000000000);  // one freeze of 2 s: beyond the tail (1.024 s)
  primap::daemon::WakeLatencyHistogram h(primap::daemon::kWakeLatencyBinNs);
  for (std::int64_t x : v) h.add(x);
  const std::int64_t top = 1000 * primap::daemon::kWakeLatencyBinNs;
  ASSERT_EQ(h.tail_lower(0), top);
  EXPECT_EQ(h.tail_lower(h.tail_bins()), 1024 * top);  // 2^(80/8) exactly
  std::uint64_t in_tail = 0, beyond = 0, linear = 0;
  for (std::int64_t x : v) (x < top ? linear : x < 1024 * top ? in_tail : beyond) += 1;
  std::uint64_t tail_sum = 0;
  for (std::size_t j = 0; j < h.tail_bins(); ++j) {
    tail_sum += h.tail_bin(j);
    EXPECT_LT(h.tail_lower(j), h.tail_lower(j + 1));
    // each bin spans 2^(1/8) (9 %), rounded up to whole ns
    EXPECT_NEAR(static_cast<double>(h.tail_lower(j + 1)) / static_cast<double>(h.tail_lower(j)),
                std::exp2(0.125), 1e-6);
  }
  EXPECT_EQ(tail_sum, in_tail);
  EXPECT_EQ(h.beyond_tail(), beyond);
  EXPECT_EQ(h.overflow(), in_tail + beyond);
  ASSERT_GT(in_tail, 15000u);
  for (double p : {1.0, 50.0, 59.0, 61.0, 75.0, 90.0, 99.0, 99.9, 99.99, 100.0}) {
    const std::int64_t ref = reference_percentile(v, p);
    const std::int64_t got = h.percentile(p);
    EXPECT_LE(ref, got) << "p = " << p;
    if (ref < top) {
      EXPECT_LE(got, ref + primap::daemon::kWakeLatencyBinNs - 1) << "p = " << p;
    } else if (ref < 1024 * top) {
      EXPECT_LT(static_cast<double>(got), static_cast<double>(ref) * std::exp2(0.125) + 1.0)
          << "p = " << p;  // within one log bin above x_k
    } else {
      EXPECT_EQ(got, h.max()) << "p = " << p;
    }
  }
  EXPECT_GT(h.percentile(99.0), 40 * primap::daemon::kWakeLatencyBinNs * 1000);  // > 40 ms
  // A tail-bin percentile is that bin's last value: check one bin by hand.
  Histogram<10, 8> small(10);  // linear to 100, tail edges 100, 110, 119, 130, 142, 155, 169, 184
  small.add(5);
  small.add(125);  // [119, 130)
  small.add(300);  // beyond the last edge (200)
  EXPECT_EQ(small.tail_lower(3), 130);
  EXPECT_EQ(small.tail_lower(8), 200);
  EXPECT_EQ(small.tail_bin(2), 1u);
  EXPECT_EQ(small.beyond_tail(), 1u);
  EXPECT_EQ(small.overflow(), 2u);
  EXPECT_EQ(small.percentile(50), 129);
  EXPECT_EQ(small.percentile(100), 300);
  small.reset();
  EXPECT_EQ(small.overflow() + small.beyond_tail() + small.tail_bin(2), 0u);
  EXPECT_THROW((Histogram<2, 8>(1)), primap::invalid_argument);  // edges 2, 3, 3: not distinct
}

TEST(Histogram, RejectsBadBinWidth) {
  EXPECT_THROW(Histogram<10>(0), primap::invalid_argument);
  EXPECT_THROW(Histogram<10>(-5), primap::invalid_argument);
  try {
    Histogram<4> h(INT64_MAX / 2);
    FAIL();
  } catch (const primap::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("bin_width = "));
    EXPECT_THAT(e.what(), HasSubstr("INT64_MAX / 4"));
  }
}

TEST(RmsAccumulator, MatchesDirectComputation) {
  std::mt19937 rng(7);
  std::normal_distribution<double> g(0.3, 2.0);
  RmsAccumulator a;
  std::vector<double> v;
  for (int i = 0; i < 1000; ++i) {
    v.push_back(g(rng));
    a.add(v.back());
  }
  double ss = 0.0, peak = 0.0;
  for (double x : v) {
    ss += x * x;
    peak = std::max(peak, std::fabs(x));
  }
  EXPECT_NEAR(a.rms(), std::sqrt(ss / 1000.0), 1e-12);
  EXPECT_EQ(a.peak(), peak);
  EXPECT_EQ(a.count(), 1000u);
  a.add(std::nan(""));
  a.add(INFINITY);
  EXPECT_EQ(a.rejected(), 2u);
  EXPECT_EQ(a.count(), 1000u);
  EXPECT_NEAR(a.rms(), std::sqrt(ss / 1000.0), 1e-12);
  a.reset();
  EXPECT_EQ(a.rms(), 0.0);
  // Constant signal: RMS = |c|.
  for (int i = 0; i < 10; ++i) a.add(-3.0);
  EXPECT_DOUBLE_EQ(a.rms(), 3.0);
}

TEST(NextDeadline, MatchesCyclictestLoop) {
  // Reference: cyclictest's "next += interval; while (now >= next) { next += interval; ++missed;
  // }".
  const std::int64_t period = 500000;
  std::mt19937_64 rng(99);
  std::uniform_int_distribution<std::int64_t> late(-period, 10 * period);
  for (int i = 0; i < 10000; ++i) {
    const std::int64_t deadline = 1000000000 + i * 7;
    const std::int64_t now = deadline + late(rng);
    std::int64_t ref_next = deadline + period;
    std::int64_t ref_missed = 0;
    while (now >= ref_next) {
      ref_next += period;
      ++ref_missed;
    }
    std::int64_t missed = -1;
    EXPECT_EQ(primap::daemon::next_deadline(deadline, period, now, missed), ref_next);
    EXPECT_EQ(missed, ref_missed);
  }
  std::int64_t m = 0;
  EXPECT_EQ(primap::daemon::next_deadline(0, 10, 10, m),
            20);  // ending exactly at the deadline misses it
  EXPECT_EQ(m, 1);
}

TEST(Summary, JsonCarriesTheContractKeys) {
  primap::daemon::LoopStats loop;
  primap::daemon::ReceiveStats rx;
  primap::daemon::AmplifierStats amp;
  loop.cycles = 4321;
  loop.overruns = 2;
  loop.stale_samples = 17;
  loop.invalid_samples = 1;
  loop.write_errors = 3;
  loop.resumes = 5;
  loop.restarts = 2;
  loop.kept_state_resumes = 3;
  for (std::int64_t v : {12000, 15000, 9000, 30000}) loop.wake_latency_ns.add(v);  // ns
  for (std::int64_t v : {2500, 2600, 4000}) loop.compute_ns.add(v);
  loop.alpha_error_rad.add(2e-6);
  loop.alpha_error_rad.add(-2e-6);
  loop.beta_error_rad.add(3e-6);
  loop.strut_input_pct[0].add(10.0);
  loop.strut_input_pct[5].add(-4.0);
  rx.psd_rejected[1] = 5;  // non_finite
  rx.psd_decode_errors = 1;
  primap::daemon::RunSummary s;
  s.loop = &loop;
  s.receive = &rx;
  s.amplifiers = &amp;
  primap::daemon::DaemonConfig cfg;  // the summary echoes the configuration
  cfg.bus = "udp:4\"7";
  cfg.weights_name = "Wb";
  cfg.levels = 3;
  cfg.keep_state_within_ms = 0.0;
  s.config = &cfg;
  s.degraded_reasons = {"mlockall failed"};
  const std::string text = primap::daemon::format_summary_json(s);
  EXPECT_EQ(text.front(), '{');
  EXPECT_EQ(text.substr(text.size() - 2), "}\n");
  const nlohmann::json j = nlohmann::json::parse(text);  // throws (fails the test) if not JSON
  EXPECT_EQ(j["program"], "primap-rt-loop");
  EXPECT_EQ(j["cycles"], 4321);
  EXPECT_EQ(j["overruns"], 2);
  EXPECT_EQ(j["stale_samples"], 17);
  EXPECT_EQ(j["invalid_samples"], 7);  // 1 RT + 5 rejected + 1 undecodable
  EXPECT_EQ(j["lcm"]["psd_rejected"]["non_finite"], 5);
  EXPECT_EQ(j["lcm"]["psd_decode_errors"], 1);
  EXPECT_EQ(j["write_errors"], 3);
  EXPECT_EQ(j["resumes"], 5);
  EXPECT_EQ(j["restarts"], 2);
  EXPECT_EQ(j["kept_state_resumes"], 3);
  EXPECT_EQ(j["environment"]["rx_sched_fifo"], false);
  EXPECT_EQ(j["environment"]["degraded"], true);
  EXPECT_EQ(j["environment"]["degraded_reasons"], nlohmann::json::array({"mlockall failed"}));
  EXPECT_EQ(j["config"]["keep_state_within_ms"], 0.0);
  EXPECT_EQ(j["config"]["bus"], "udp:4\"7");  // escaped on the way out, intact on the way back
  EXPECT_EQ(j["config"]["weights_name"], "Wb");
  EXPECT_EQ(j["config"]["levels"], 3);  // --levels
  EXPECT_EQ(j["config"]["on_strut_failure"], "reconfigure");
  EXPECT_FALSE(j.contains("reconfigurations"));  // cycle counters absent: s.cycle not set
  primap::daemon::CycleCounters cc;
  cc.reconfigurations = 1;
  cc.locked_struts = 0x4;
  cc.reconfiguration_lock_ns_last = 1500;
  cc.reconfiguration_lock_ns_max = 2500;
  cc.reconfiguration_cycles_last = 3;
  cc.reconfiguration_cycles_max = 3;
  cc.reconfiguration_clear_cycles = 3;
  s.cycle = &cc;
  const nlohmann::json jc = nlohmann::json::parse(primap::daemon::format_summary_json(s));
  EXPECT_EQ(jc["reconfigurations"], 1);
  EXPECT_EQ(jc["locked_struts"], 4);
  EXPECT_EQ(jc["reconfiguration"]["locked_strut_numbers"], nlohmann::json::array({3}));
  EXPECT_DOUBLE_EQ(jc["reconfiguration"]["lock_time_us_max"].get<double>(), 2.5);
  EXPECT_EQ(jc["reconfiguration"]["cycles_to_closed_last"], 3);
  EXPECT_EQ(jc["reconfiguration"]["refusals"], 0);
  EXPECT_THAT(primap::daemon::format_summary_text(s), testing::HasSubstr("1 reconfigurations"));
  const nlohmann::json& w = j["wake_latency_us"];
  EXPECT_DOUBLE_EQ(w["min"].get<double>(), 9.0);
  EXPECT_DOUBLE_EQ(w["avg"].get<double>(), 16.5);
  EXPECT_DOUBLE_EQ(w["max"].get<double>(), 30.0);
  EXPECT_DOUBLE_EQ(w["p99"].get<double>(), 30.0);
  EXPECT_EQ(w["samples"], 4);
  const nlohmann::json& c = j["compute_time_us"];  // the controller step
  EXPECT_DOUBLE_EQ(c["p50"].get<double>(),
                   2.699);  // rank 2 = 2600 ns, bin [2.6, 2.7) us -> bound 2.699
  EXPECT_DOUBLE_EQ(c["max"].get<double>(), 4.0);
  EXPECT_DOUBLE_EQ(c["min"].get<double>(), 2.5);
  EXPECT_EQ(c["samples"], 3);
  EXPECT_EQ(j["cycle_time_us"]["samples"], 0);
  EXPECT_DOUBLE_EQ(j["alpha_rms_urad"].get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(j["beta_rms_urad"].get<double>(), 3.0);
  const std::vector<double> rms = j["strut_input_rms_pct"];
  const std::vector<double> peak = j["strut_input_peak_pct"];
  ASSERT_EQ(rms.size(), 6u);
  ASSERT_EQ(peak.size(), 6u);
  EXPECT_DOUBLE_EQ(rms[0], 10.0);
  EXPECT_DOUBLE_EQ(rms[5], 4.0);
  EXPECT_DOUBLE_EQ(peak[5], 4.0);
  for (int i = 1; i < 5; ++i) EXPECT_EQ(rms[static_cast<std::size_t>(i)], 0.0);
  EXPECT_EQ(j["wake_latency_histogram"]["bins"],
            nlohmann::json::parse("[[9, 1], [12, 1], [15, 1], [30, 1]]"));
  EXPECT_EQ(j["wake_latency_histogram"]["overflow"], 0);
  EXPECT_EQ(j["wake_latency_histogram"]["tail_bins"], nlohmann::json::array());
  EXPECT_EQ(j["wake_latency_histogram"]["beyond_tail"], 0);
  EXPECT_DOUBLE_EQ(w["p50"].get<double>(), 12.999);  // rank 2 = 12 us, bin [12, 13) us
  EXPECT_DOUBLE_EQ(w["p99_9"].get<double>(), 30.0);
  EXPECT_EQ(j["bus"]["last_measured_current_counts"],
            nlohmann::json::parse("[null, null, null, null, null, null]"));
  EXPECT_EQ(j["rt_allocations_after_warmup"], -1);  // probe never armed
  const std::string t = primap::daemon::format_summary_text(s);
  EXPECT_THAT(t, HasSubstr("cycles:           4321"));
  EXPECT_THAT(t, HasSubstr("resumes 5: 2 restarts, 3 with kept state"));
  EXPECT_THAT(t, HasSubstr("DEGRADED: [mlockall failed]"));
  EXPECT_THAT(t, HasSubstr("000009 000001"));
}

TEST(Summary, JsonStringsAndNonFiniteNumbers) {
  // Control characters and quotes in strings survive; a NaN (e.g. from a failed clock read)
  // becomes null, not an invalid document.
  primap::daemon::LoopStats loop;
  primap::daemon::ReceiveStats rx;
  primap::daemon::AmplifierStats amp;
  primap::daemon::RunSummary s;
  s.loop = &loop;
  s.receive = &rx;
  s.amplifiers = &amp;
  s.degraded_reasons = {"a\"b\\c\nd\te\x01"};
  s.run_time_s = std::nan("");
  const nlohmann::json j = nlohmann::json::parse(primap::daemon::format_summary_json(s));
  EXPECT_EQ(j["environment"]["degraded_reasons"][0], "a\"b\\c\nd\te\x01");
  EXPECT_TRUE(j["environment"]["run_time_s"].is_null());
}

// ---- per-cycle policy (rt_policy.hpp) ----------------------------------------------------------

primap::msg::PsdSample sample_at(std::int64_t utime_us, std::int64_t seq = 1) {
  primap::msg::PsdSample s;
  s.utime_us = utime_us;
  s.seq = seq;
  s.status = primap::msg::psd_status::valid;
  return s;
}

TEST(CyclePolicy, StaleSampleBoundaries) {
  using primap::daemon::psd_sample_stale;
  const std::int64_t now = 5000000, limit = 2000, future = 1000;
  EXPECT_TRUE(psd_sample_stale(sample_at(now, -1), now, limit, future));  // none yet
  EXPECT_FALSE(psd_sample_stale(sample_at(now), now, limit, future));
  EXPECT_FALSE(psd_sample_stale(sample_at(now - limit), now, limit, future));  // exactly the limit
  EXPECT_TRUE(psd_sample_stale(sample_at(now - limit - 1), now, limit, future));
  EXPECT_FALSE(psd_sample_stale(sample_at(now + future), now, limit, future));
  EXPECT_TRUE(psd_sample_stale(sample_at(now + future + 1), now, limit, future));
  // No signed overflow at the extremes (a garbage timestamp is simply unusable).
  EXPECT_TRUE(psd_sample_stale(sample_at(INT64_MIN), INT64_MAX, limit, future));
  EXPECT_TRUE(psd_sample_stale(sample_at(INT64_MAX), INT64_MIN, limit, future));
}

primap::bus::AmplifierStatus status_of(int index, primap::bus::AmplifierState state,
                                       std::uint8_t faults) {
  primap::bus::AmplifierStatus s;
  s.index = static_cast<std::uint8_t>(index);
  s.state = state;
  s.faults = faults;
  return s;
}

TEST(CyclePolicy, PackedFaultWordFollowsStatusAndEmergencyFrames) {
  using namespace primap::bus;
  using namespace primap::daemon;
  using primap::daemon::amplifier_faults;
  std::uint64_t w = 0;
  w = primap::daemon::with_status(
      w, status_of(2, AmplifierState::faulted, kFaultOvercurrent | kWarningBadCommand));
  EXPECT_EQ(amplifier_faults(w, 2), kFaultOvercurrent);  // the warning is not a latched fault
  for (int i : {0, 1, 3, 4, 5}) EXPECT_EQ(amplifier_faults(w, i), 0) << i;
  w = primap::daemon::with_status(w, status_of(5, AmplifierState::faulted, kFaultCommandTimeout));
  EXPECT_EQ(amplifier_faults(w, 5), kFaultCommandTimeout);
  w = primap::daemon::with_status(w, status_of(2, AmplifierState::disabled, 0));  // cleared
  EXPECT_EQ(amplifier_faults(w, 2), 0);
  EXPECT_EQ(amplifier_faults(w, 5), kFaultCommandTimeout);
  EmergencyStop e;
  e.source = static_cast<EmergencySource>(1 + 3);  // amplifier 3
  e.reason = EmergencyReason::amplifier_fault;
  e.faults = kFaultOvertemperature;
  w = primap::daemon::with_emergency(w, e);
  EXPECT_EQ(amplifier_faults(w, 3), kFaultOvertemperature);
  EXPECT_EQ(w & primap::daemon::kHardStopBit, 0u);
  w = primap::daemon::with_status(w, status_of(3, AmplifierState::disabled, 0));
  EXPECT_EQ(amplifier_faults(w, 3), 0);
  e.source = EmergencySource::operator_stop;
  e.faults = 0;
  w = primap::daemon::with_emergency(w, e);
  EXPECT_NE(w & primap::daemon::kHardStopBit, 0u);
  for (int i = 0; i < 6; ++i)
    w = primap::daemon::with_status(w, status_of(i, AmplifierState::disabled, 0));
  EXPECT_EQ(w, primap::daemon::kHardStopBit);  // statuses never undo an operator stop
  e.source = EmergencySource::controller;      // another controller on the bus
  EXPECT_NE(primap::daemon::with_emergency(0, e) & primap::daemon::kHardStopBit, 0u);
}

TEST(CyclePolicy, WhenSafeCommandsClearFaults) {
  using namespace primap::bus;
  using namespace primap::daemon;
  using primap::daemon::safe_command_clears_faults;
  auto word = [](std::initializer_list<std::pair<int, std::uint8_t>> faults) {
    std::uint64_t w = 0;
    for (auto [i, f] : faults) w |= static_cast<std::uint64_t>(f) << (8 * i);
    return w;
  };
  // Before the loop first closes: clear anything (restart = reset), except after a hard stop.
  EXPECT_TRUE(safe_command_clears_faults(0, false));
  EXPECT_TRUE(safe_command_clears_faults(word({{1, kFaultOvercurrent}}), false));
  EXPECT_FALSE(safe_command_clears_faults(primap::daemon::kHardStopBit, false));
  // Afterwards: nothing to clear -> plain safe command.
  EXPECT_FALSE(safe_command_clears_faults(0, true));
  // A stall of the daemon: one watchdog, the others latched its emergency -> clear.
  EXPECT_TRUE(safe_command_clears_faults(word({{0, kFaultCommandTimeout},
                                               {1, kFaultEmergency},
                                               {2, kFaultEmergency | kFaultCommandTimeout}}),
                                         true));
  // Any hard fault anywhere keeps everything latched.
  for (std::uint8_t hard : {kFaultOvercurrent, kFaultOvertemperature, kFaultSupply}) {
    EXPECT_FALSE(safe_command_clears_faults(word({{0, kFaultCommandTimeout}, {4, hard}}), true))
        << int(hard);
    EXPECT_FALSE(safe_command_clears_faults(
        word({{4, static_cast<std::uint8_t>(hard | kFaultEmergency)}}), true));
  }
  EXPECT_FALSE(safe_command_clears_faults(
      word({{0, kFaultCommandTimeout}}) | primap::daemon::kHardStopBit, true));
  // the faults of locked struts (taken out after their amplifier failed) neither block
  // nor ask for the clearing of the others.
  const std::uint64_t failed3 =
      word({{2, kFaultOvercurrent}, {0, kFaultEmergency}, {5, kFaultEmergency}});
  EXPECT_FALSE(safe_command_clears_faults(failed3, true));
  EXPECT_TRUE(safe_command_clears_faults(failed3, true, 0x4));
  EXPECT_FALSE(safe_command_clears_faults(word({{2, kFaultOvercurrent}}), true,
                                          0x4));  // nothing else to clear
  EXPECT_FALSE(safe_command_clears_faults(failed3 | word({{4, kFaultSupply}}), true,
                                          0x4));  // another hard fault
  EXPECT_TRUE(safe_command_clears_faults(failed3 | word({{4, kFaultSupply}}), true, 0x14));
  EXPECT_FALSE(safe_command_clears_faults(failed3 | primap::daemon::kHardStopBit, true, 0x4));
  EXPECT_EQ(locked_fault_bytes(0x5), 0x0000'0000'00FF'00FFull);
  EXPECT_EQ(unclearable_amplifiers(failed3), 0x4);
  EXPECT_EQ(unclearable_amplifiers(failed3, 0x4), 0);
  EXPECT_EQ(unclearable_amplifiers(word({{1, kFaultOvertemperature}, {3, kFaultCommandTimeout}})),
            0x2);
}

TEST(CyclePolicy, ResumeKeepsStateOnlyAfterAShortSensorOutage) {
  using primap::daemon::resume_mode;
  using primap::daemon::ResumeMode;
  constexpr std::int64_t ms = 1000000;
  // Short sensor-only outage after the loop had closed: keep, up to and including the limit.
  EXPECT_EQ(resume_mode(true, true, 1, 20 * ms), ResumeMode::keep_state);
  EXPECT_EQ(resume_mode(true, true, 5 * ms, 20 * ms), ResumeMode::keep_state);
  EXPECT_EQ(resume_mode(true, true, 20 * ms, 20 * ms), ResumeMode::keep_state);
  // Longer: restart.
  EXPECT_EQ(resume_mode(true, true, 20 * ms + 1, 20 * ms), ResumeMode::restart);
  EXPECT_EQ(resume_mode(true, true, 1000 * ms, 20 * ms), ResumeMode::restart);
  // The first close (no state worth keeping), a fault or reject in the outage, an unknown
  // outage start, or the rule switched off: restart.
  EXPECT_EQ(resume_mode(false, true, 1 * ms, 20 * ms), ResumeMode::restart);
  EXPECT_EQ(resume_mode(true, false, 1 * ms, 20 * ms), ResumeMode::restart);
  EXPECT_EQ(resume_mode(true, true, -1, 20 * ms), ResumeMode::restart);
  EXPECT_EQ(resume_mode(true, true, 0, 0), ResumeMode::restart);
  static_assert(resume_mode(true, true, 0, 1) == ResumeMode::keep_state, "usable at compile time");
}

}  // namespace
