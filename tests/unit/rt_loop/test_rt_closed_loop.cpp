/// \file test_rt_closed_loop.cpp
/// The daemon's cycle (RtCycle, src/rt_loop/rt_cycle.hpp) closing the loop over the simulated
/// amplifiers (AmplifierBank) and the simulated hexapod (HexapodPlant) in virtual time: the
/// pieces primap-rt-loop and primap-hexapod-sim run, wired as those two processes wire them, but
/// on a clock the test owns. Host behaviour (late wake-ups, a whole process stopped) is injected
/// exactly, and every run repeats bit for bit, so "no divergence, ever" is checked over seeded
/// sweeps instead of being hoped for on a noisy machine (integration_hostile_host_udp does the
/// same with real processes).
///
/// The two processes, as modelled (10 us time resolution):
///  - simulator (primap_hexapod_sim.cpp, run()): at tick k (t_k = k T) it publishes the PSD
///    sample of x(t_k) with utime t_k, latches the command frames that have arrived, polls the
///    watchdog and sends the status replies, then sleeps to t_{k+1}; woken late (a stop), it
///    steps the plant for every missed tick with the drive latched by then and publishes only
///    the newest sample.
///  - daemon: a receive thread validates each PSD sample when it arrives (PsdSampleValidator, as
///    Receiver::on_psd: stale ones rejected, the beyond-range count) into a mailbox; a bus
///    reader folds statuses and emergencies into the fault word, sequences and reception times
///    (as status_main); the real-time thread wakes at its deadlines (late by the scenario's
///    latency), steps RtCycle and writes the frame, skipping missed deadlines (next_deadline).
///    A stopped daemon does nothing of this until it continues; then the backlog comes in.
///    The hold sender (primap-hold, on the other CPU) repeats the last frame each period while
///    the real-time thread's last write is 3 periods to --keep-state-within-ms old.
///  - CPU theft (Scenario::theft_*): a burst on the real-time thread's CPU holds only that
///    thread; one on both CPUs holds every thread of both processes.
/// Transport delays: 20 us each way.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <random>
#include <vector>

#include "controller_setup.hpp"
#include "primap/control/command.hpp"
#include "primap/sim/experiment.hpp"
#include "primap/sim/plant.hpp"
#include "primap_bus/amplifier_bank.hpp"
#include "primap_bus/can_protocol.hpp"
#include "rt_cycle.hpp"
#include "rt_policy.hpp"
#include "rt_thread.hpp"
#include "sanitizer.hpp"

namespace {

using namespace primap;
using namespace primap::daemon;
using primap::bus::AmplifierBank;
using primap::bus::AmplifierStatus;
using primap::bus::CanFrame;
using primap::bus::EmergencyStop;
using primap::msg::MessageCheck;
using primap::msg::PsdSample;
using primap::msg::PsdSampleValidator;

constexpr std::int64_t kT = 500000;    // [ns] 2 kHz, daemon and simulator
constexpr std::int64_t kDt = 10000;    // [ns] time resolution of the model
constexpr std::int64_t kWire = 20000;  // [ns] one way through a socket
constexpr std::int64_t kMs = 1000000;

struct Stop {
  std::int64_t from_ns, to_ns;  ///< a whole process stopped in [from, to)
};

struct Scenario {
  std::uint64_t seed = 1;
  double duration_s = 8.0;
  std::vector<Stop> daemon_stops, sim_stops;
  bool timing_fallback = true;  ///< the daemon's --timing-fallback
  /// The fallback's middle step (RtCycle::set_intermediate_compensators), as the daemon sets it;
  /// false: the daemon before it (one jump from the nominal to the low-rate design).
  bool intermediate = true;
  bool weights_wb = false;  ///< --weights Wb (else the default Wa)
  /// > 0: CycleConfig::fallback_enter_delay (and half of it the exit) instead of the daemon's
  /// 0.3 / 0.1 periods, so that the fallback's first step engages on a host where, in virtual
  /// time, it would not (the live host's extra jitter did engage it: docs/rt-loop.md "Regimes").
  double fallback_enter_delay = 0;
  /// CPU theft (tests/integration/host_noise.py, the live table of docs/rt-loop.md): from
  /// theft_from_ns on, a SCHED_FIFO 99 process spins theft_burst_ns every theft_period_ns, from
  /// theft_phase_ns on, either on the daemon's real-time CPU only (theft_both false: its receive
  /// threads and the simulator run on the other CPU and keep going) or on both CPUs (every
  /// thread of both processes waits). 0: none.
  std::int64_t theft_burst_ns = 0, theft_period_ns = 0, theft_from_ns = 0, theft_phase_ns = 0;
  bool theft_both = false;
  bool in_burst(std::int64_t t) const {
    if (theft_burst_ns <= 0 || t < theft_from_ns) return false;
    return (t - theft_from_ns + theft_phase_ns) % theft_period_ns < theft_burst_ns;
  }
  /// Wake-up latency of either process: 10 us + exponential with this mean [ns]; inside
  /// [noisy_from, noisy_to) a wake-up is instead late by U(1, 5) ms with probability hiccup_p.
  double latency_mean_ns = 30000;
  std::int64_t noisy_from_ns = 0, noisy_to_ns = 0;
  double hiccup_p = 0.0;
  /// Start of the window of Result::tail_rms_* [ns]; -1: 1 s after the last disturbance.
  std::int64_t tail_from_ns = -1;
  std::int64_t tail_from() const {
    return tail_from_ns >= 0 ? tail_from_ns : last_disturbance_ns() + 3000 * kMs;
  }
  std::int64_t last_disturbance_ns() const {
    std::int64_t t = noisy_to_ns;
    for (const Stop& s : daemon_stops) t = std::max(t, s.to_ns);
    for (const Stop& s : sim_stops) t = std::max(t, s.to_ns);
    return t;
  }
};

struct Result {
  double peak_psd_urad = 0;    ///< largest |(alpha, beta)| the PSD read over the run
  double reach_urad = 0;       ///< largest |command in force| over the run
  double max_strut_um = 0;     ///< largest |strut displacement| over the run
  bool within_stroke = true;   ///< HexapodPlant::within_stroke() at every tick
  std::int64_t saturated = 0;  ///< LoopStats::saturated_cycles
  std::int64_t closed = 0;     ///< LoopStats::closed_loop_cycles
  std::int64_t engagements = 0;
  std::int64_t out_of_range_cycles = 0;
  std::int64_t fallbacks = 0, recoveries = 0, fallback_cycles = 0;
  std::uint64_t watchdog_trips = 0;
  double tail_rms_alpha_urad = 0, tail_rms_beta_urad = 0;  ///< from last disturbance + 1 s
  std::int64_t tail_samples = 0;
  int final_mode = -1;
  /// The daemon's own whole-run figures (summary alpha_rms_urad / beta_rms_urad: every fresh
  /// sample in closed loop against the command at its timestamp).
  double run_rms_alpha_urad = 0, run_rms_beta_urad = 0;
  std::int64_t overruns = 0, intermediate_entries = 0, intermediate_cycles = 0;
  std::int64_t max_late_ns = 0;  ///< the real-time thread's largest wake-up latency
  std::int64_t hold_frames = 0;  ///< frames the hold sender repeated
};

bool stopped(const std::vector<Stop>& stops, std::int64_t t) {
  for (const Stop& s : stops)
    if (t >= s.from_ns && t < s.to_ns) return true;
  return false;
}
std::int64_t resume_at(const std::vector<Stop>& stops, std::int64_t t) {
  for (const Stop& s : stops)
    if (t >= s.from_ns && t < s.to_ns) return s.to_ns;
  return t;
}

Result run(const Scenario& sc) {
  DaemonConfig dcfg;  // the daemon's defaults: Wa, default compensator at 2 kHz
  dcfg.timing_fallback = sc.timing_fallback;
  if (sc.weights_wb) {
    dcfg.weights = {2, 1, 2, 1, 2, 1};
    dcfg.weights_name = "Wb";
  }
  ControllerSetup setup = setup_pointing_controller(dcfg);
  PointingController& controller = *setup.controller;
  CycleConfig cc;
  cc.period_ns = kT;
  cc.warmup_cycles = 0;
  cc.stale_after_ns = static_cast<std::int64_t>(dcfg.stale_after_us) * 1000;
  cc.sensor_hold_ns = static_cast<std::int64_t>(std::llround(dcfg.keep_state_within_ms * 1e6));
  cc.amplifier_silence_ns =
      static_cast<std::int64_t>(std::llround(dcfg.amplifier_silence_ms * 1e6));
  cc.max_slew_rad_per_s = dcfg.max_slew_urad_per_s * 1e-6;
  cc.silence_lock_ns = static_cast<std::int64_t>(std::llround(dcfg.silence_lock_ms * 1e6));
  const CommandGenerator generator = SpiralCommand(SpiralParameters{500e-6, 2.0, sc.duration_s});
  if (sc.fallback_enter_delay > 0) {  // a fallback that engages (Scenario)
    cc.fallback_enter_delay = sc.fallback_enter_delay;
    cc.fallback_exit_delay = sc.fallback_enter_delay / 2;
  }
  LoopStats stats;
  RtCycle cycle(cc, controller, generator, stats);
  if (dcfg.timing_fallback && dcfg.compensator == "default") {  // as primap_rt_loop.cpp
    const PointingLoop fallback = timing_fallback_loop(dcfg);
    cycle.set_fallback_compensators(fallback.g_alpha, fallback.g_beta);
    if (sc.intermediate) {
      const PointingLoop intermediate = timing_intermediate_loop(dcfg);
      cycle.set_intermediate_compensators(intermediate.g_alpha, intermediate.g_beta);
    }
  }

  PlantParameters pp;
  pp.computation_delay_samples = 0;  // the bus and the daemon provide the delay (as the simulator)
  pp.seed = sc.seed;
  HexapodPlant plant(pp);
  AmplifierBank bank;

  std::mt19937_64 rng(sc.seed * 7919 + 13);
  std::exponential_distribution<double> expo(1.0 / sc.latency_mean_ns);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const auto latency = [&](std::int64_t t) {
    if (t >= sc.noisy_from_ns && t < sc.noisy_to_ns && uni(rng) < sc.hiccup_p)
      return static_cast<std::int64_t>((1.0 + 4.0 * uni(rng)) * kMs);
    return static_cast<std::int64_t>(10000 + expo(rng));
  };

  struct Timed {
    std::int64_t at;
    CanFrame frame;
  };
  struct TimedSample {
    std::int64_t at;
    PsdSample sample;
  };
  std::deque<Timed> to_sim, to_daemon;
  std::deque<TimedSample> psd_wire;
  PsdSampleValidator validator(cc.limits);
  PsdSample mailbox = PsdSample{};
  mailbox.seq = -1;
  std::int64_t out_of_range_rejects = 0;
  CycleInput in;
  CycleOutput out;
  std::uint64_t packed = 0;

  const std::int64_t end = static_cast<std::int64_t>(sc.duration_s * 1e9);
  const std::int64_t t0 = 10 * kMs;  // both start 10 ms in (the daemon first, as in the tests)
  std::int64_t k = 0;                // simulator tick
  std::int64_t sim_wake = t0, sim_publish_k = 0;
  bool sim_publish_due = true;
  std::int64_t deadline = t0 + kT / 2, rt_wake = deadline + latency(deadline);
  std::int64_t psd_seq = 0;
  std::int64_t hold_wake = t0 + kT / 4, last_write_ns = -1;  // the hold sender
  CanFrame last_frame{};

  Result r;
  double sum_a = 0, sum_b = 0;
  std::int64_t last_seq = -1;
  const std::int64_t tail_from = sc.tail_from();
  for (std::int64_t t = t0; t < t0 + end; t += kDt) {
    // --- simulator ---
    const bool all_cpus_taken = sc.theft_both && sc.in_burst(t);
    if (!stopped(sc.sim_stops, t) && !all_cpus_taken && t >= sim_wake) {
      if (!sim_publish_due) {  // woken after a sleep: step the plant over every due tick
        std::int64_t due = (t - t0) / kT;
        if (due <= k) due = k + 1;
        while (k < due) {
          plant.step(bank.drive_counts());
          const PsdReading& p = plant.psd();
          r.peak_psd_urad = std::max(r.peak_psd_urad, std::hypot(p.alpha, p.beta) * 1e6);
          r.within_stroke = r.within_stroke && plant.within_stroke();
          r.max_strut_um =
              std::max(r.max_strut_um, plant.strut_displacements().cwiseAbs().maxCoeff() * 1e6);
          ++k;
        }
      }
      // publish the sample of tick k (utime = t_k), drain the bus, watchdog, replies
      const PsdReading& p = plant.psd();
      PsdSample s;
      s.utime_us = (t0 + k * kT) / 1000;
      s.seq = psd_seq++;
      s.alpha = p.alpha;
      s.beta = p.beta;
      s.status = msg::psd_status::valid | msg::psd_status::simulated;
      if (p.alpha_clipped || p.beta_clipped) s.status |= msg::psd_status::saturated;
      psd_wire.push_back({t + kWire, s});
      while (!to_sim.empty() && to_sim.front().at <= t) {
        bank.on_frame(to_sim.front().frame, t);
        to_sim.pop_front();
      }
      bank.poll_watchdog(t);
      for (std::size_t i = 0; i < bank.outbox_size(); ++i)
        to_daemon.push_back({t + kWire, bank.outbox()[i]});
      bank.clear_outbox();
      sim_publish_due = false;
      const std::int64_t next = t0 + (k + 1) * kT;
      sim_wake = next + latency(next);
    }
    (void)sim_publish_k;
    const bool daemon_stopped = stopped(sc.daemon_stops, t) || all_cpus_taken;
    if (daemon_stopped) continue;
    // --- daemon: receive thread and bus reader ---
    while (!psd_wire.empty() && psd_wire.front().at <= t) {
      const PsdSample& s = psd_wire.front().sample;
      const MessageCheck c = validator.check(s, t / 1000);
      if (c == MessageCheck::ok) {
        mailbox = s;
      } else if (psd_beyond_range(s, c)) {
        ++out_of_range_rejects;
      }
      psd_wire.pop_front();
    }
    while (!to_daemon.empty() && to_daemon.front().at <= t) {
      const CanFrame& f = to_daemon.front().frame;
      if (primap::bus::message_kind(f) == primap::bus::MessageKind::status) {
        AmplifierStatus s;
        if (primap::bus::decode_status(f, s) == primap::bus::DecodeStatus::ok) {
          packed = with_status(packed, s);
          const auto i = static_cast<std::size_t>(s.index);
          in.status_rx_ns[i] = t;
          in.status_sequence[i] = s.last_sequence;
          in.measured_current[i] = s.measured_current;
        }
      } else if (primap::bus::message_kind(f) == primap::bus::MessageKind::emergency) {
        EmergencyStop e;
        if (primap::bus::decode_emergency(f, e) == primap::bus::DecodeStatus::ok)
          packed = with_emergency(packed, e);
      }
      to_daemon.pop_front();
    }
    // --- daemon: the hold sender (primap-hold, hold_main), on the other CPU: each period, when
    // the real-time thread's last write is more than 3 periods but at most
    // --keep-state-within-ms old, it repeats that frame ---
    if (t >= hold_wake) {
      if (last_write_ns >= 0 && t - last_write_ns > 3 * kT &&
          t - last_write_ns <= cc.sensor_hold_ns) {
        to_sim.push_back({t + kWire, last_frame});
        ++r.hold_frames;
      }
      hold_wake = t + kT;
    }
    // --- daemon: real-time thread ---
    if (t >= rt_wake && !sc.in_burst(t)) {
      r.max_late_ns = std::max(r.max_late_ns, t - deadline);
      in.wake_ns = t;
      in.deadline_ns = deadline;
      in.sample = mailbox;
      in.amplifier_faults = packed;
      in.receive_out_of_range = out_of_range_rejects;
      cycle.step(in, out);
      CanFrame f;
      EXPECT_EQ(primap::bus::encode_command(out.frame, f), Status::ok);
      to_sim.push_back({t + kWire, f});
      last_frame = f;
      last_write_ns = t;
      cycle.on_write_result(0, 10000, 0);
      r.reach_urad = std::max(r.reach_urad, std::hypot(out.command.alpha, out.command.beta) * 1e6);
      if (out.mode == CycleMode::closed && t >= tail_from && in.sample.seq != last_seq) {
        const double ea = (out.command.alpha - in.sample.alpha) * 1e6;
        const double eb = (out.command.beta - in.sample.beta) * 1e6;
        sum_a += ea * ea;
        sum_b += eb * eb;
        ++r.tail_samples;
      }
      last_seq = in.sample.seq;
      r.final_mode = static_cast<int>(out.mode);
      std::int64_t missed = 0;
      deadline = next_deadline(deadline, kT, t + 10000, missed);
      r.overruns += missed;
      rt_wake = resume_at(sc.daemon_stops, deadline + latency(deadline));
    }
  }
  r.saturated = stats.saturated_cycles;
  r.closed = stats.closed_loop_cycles;
  r.engagements = cycle.counters().engagements;
  r.out_of_range_cycles = cycle.counters().psd_out_of_range_cycles;
  r.fallbacks = cycle.counters().timing_fallbacks;
  r.recoveries = cycle.counters().timing_recoveries;
  r.fallback_cycles = cycle.counters().timing_fallback_cycles;
  r.watchdog_trips = bank.stats().watchdog_trips;
  r.intermediate_entries = cycle.counters().timing_intermediate_entries;
  r.intermediate_cycles = cycle.counters().timing_intermediate_cycles;
  r.run_rms_alpha_urad = stats.alpha_error_rad.rms() * 1e6;
  r.run_rms_beta_urad = stats.beta_error_rad.rms() * 1e6;
  if (r.tail_samples > 0) {
    r.tail_rms_alpha_urad = std::sqrt(sum_a / static_cast<double>(r.tail_samples));
    r.tail_rms_beta_urad = std::sqrt(sum_b / static_cast<double>(r.tail_samples));
  }
  return r;
}

/// A host like the worst CI met, and worse: three 38 ms daemon stops and three 84 ms simulator
/// stops in a seeded order 0.6-0.9 s apart from 1.5 s (as integration_hostile_host_udp), and a
/// noisy phase over the same time in which a fraction `hiccup_p` of the wake-ups of either
/// process come 1-5 ms late (the worst CI run: the daemon 18% of its periods late). A 10 s
/// spiral, so that the last 1.5 s lie 3 s after the last disturbance.
Scenario hostile(std::uint64_t seed, double hiccup_p) {
  Scenario sc;
  sc.seed = seed;
  sc.duration_s = 10.0;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> gap(0.6, 0.9);
  std::vector<bool> order{true, true, true, false, false, false};
  std::shuffle(order.begin(), order.end(), rng);
  double t = 1.5 + gap(rng) / 2;
  for (const bool daemon : order) {
    const auto from = static_cast<std::int64_t>(t * 1e9);
    (daemon ? sc.daemon_stops : sc.sim_stops).push_back({from, from + (daemon ? 38 : 84) * kMs});
    t += gap(rng);
  }
  sc.noisy_from_ns = 1500 * kMs;
  sc.noisy_to_ns = static_cast<std::int64_t>(t * 1e9);
  sc.hiccup_p = hiccup_p;
  return sc;
}

void print_run(const char* what, std::uint64_t seed, const Result& r) {
  std::printf(
      "  %-22s seed %llu: whole-run RMS %6.2f / %6.2f urad, overruns %5lld, latest wake-up %5.2f "
      "ms, intermediate %lld (%lld cycles), low-rate %lld (%lld cycles), saturated %lld, trips "
      "%llu, hold frames %lld\n",
      what, static_cast<unsigned long long>(seed), r.run_rms_alpha_urad, r.run_rms_beta_urad,
      static_cast<long long>(r.overruns), static_cast<double>(r.max_late_ns) * 1e-6,
      static_cast<long long>(r.intermediate_entries), static_cast<long long>(r.intermediate_cycles),
      static_cast<long long>(r.fallbacks), static_cast<long long>(r.fallback_cycles),
      static_cast<long long>(r.saturated), static_cast<unsigned long long>(r.watchdog_trips),
      static_cast<long long>(r.hold_frames));
}

TEST(RtClosedLoop, UndisturbedTheModelTracksAsTheOfflineExperiment) {
  // The harness itself, against the offline experiment (primap::run_weighting: the same plant
  // model and compensators in one loop, no processes, no bus, one sample of computation delay).
  // With nothing injected the two processes here have that same delay (a command computed from
  // the sample of t_k reaches the simulator before t_k+1 and acts over [t_k+1, t_k+2)) and the
  // same noise seed, so the RMS must agree closely (5%; the spiral's origin differs by the
  // engagement time); and the loop never saturates, engages once, never falls back, and the
  // amplifiers never trip.
  Scenario sc;
  sc.seed = 3;
  sc.tail_from_ns = 0;  // the whole run
  const Result r = run(sc);
  ExperimentConfig ec;
  ec.spiral = SpiralParameters{500e-6, 2.0, 8.0};
  ec.duration_s = 8.0;
  ec.plant.seed = 3;
  const PointingLoop loop = design_pointing_loop(ec.plant, ec.design);
  const WeightingResult off = run_weighting(ec, loop, paper_weightings()[0]);
  std::printf("undisturbed: RMS %.2f/%.2f urad over %lld samples; offline %.2f/%.2f urad\n",
              r.tail_rms_alpha_urad, r.tail_rms_beta_urad, static_cast<long long>(r.tail_samples),
              off.alpha_rms_urad, off.beta_rms_urad);
  EXPECT_EQ(r.engagements, 1);
  EXPECT_EQ(r.saturated, 0);
  EXPECT_EQ(r.watchdog_trips, 0u);
  EXPECT_EQ(r.fallbacks, 0);
  EXPECT_GT(r.tail_samples, 15000);  // every cycle has a fresh sample
  EXPECT_NEAR(r.tail_rms_alpha_urad, off.alpha_rms_urad, 0.05 * off.alpha_rms_urad);
  EXPECT_NEAR(r.tail_rms_beta_urad, off.beta_rms_urad, 0.05 * off.beta_rms_urad);
  EXPECT_EQ(r.final_mode, static_cast<int>(CycleMode::closed));
}

/// No divergence: the bounds of one run (the sweep's assertions).
void expect_bounded(const Scenario& sc, const Result& r) {
  // Released from the spiral the payload swings about its rest position by at most the
  // distance it was released from; a loop out of control goes far beyond (5 mrad: the range).
  EXPECT_LE(r.peak_psd_urad, r.reach_urad + 600.0);
  EXPECT_LE(r.reach_urad, 500.0 + 1e-6);  // never engaged from beyond the spiral
  EXPECT_TRUE(r.within_stroke);
  EXPECT_EQ(r.out_of_range_cycles, 0);
  EXPECT_LE(r.saturated, r.closed / 200) << "saturated cycles";
  // Each daemon stop outlasts the amplifiers' 6.5 ms hold: a trip each, and an engagement.
  EXPECT_GE(r.watchdog_trips, sc.daemon_stops.size());
  EXPECT_GE(r.engagements, 1 + static_cast<std::int64_t>(sc.daemon_stops.size()));
  EXPECT_EQ(r.final_mode, static_cast<int>(CycleMode::closed));
}

void print(std::uint64_t seed, const Result& r, const Result& ref) {
  std::printf(
      "seed %llu: peak PSD %.0f urad (command reach %.0f), strut %.1f um, saturated %lld of "
      "%lld, trips %llu, engagements %lld, fallbacks %lld/%lld back (%lld cycles), tail RMS "
      "%.2f/%.2f urad (undisturbed %.2f/%.2f)\n",
      static_cast<unsigned long long>(seed), r.peak_psd_urad, r.reach_urad, r.max_strut_um,
      static_cast<long long>(r.saturated), static_cast<long long>(r.closed),
      static_cast<unsigned long long>(r.watchdog_trips), static_cast<long long>(r.engagements),
      static_cast<long long>(r.fallbacks), static_cast<long long>(r.recoveries),
      static_cast<long long>(r.fallback_cycles), r.tail_rms_alpha_urad, r.tail_rms_beta_urad,
      ref.tail_rms_alpha_urad, ref.tail_rms_beta_urad);
}

TEST(RtClosedLoop, NoDivergenceUnderTheWorstHostSeededSweep) {
  // 30% of the wake-ups 1-5 ms late: with the default compensators alone the loop diverges
  // from about 10% (the next test); the timing fallback takes over within a few tens of ms and
  // hands back once the host has been quiet for 2 s.
  // 8 seeds; 3 in a sanitized build (ten times slower, the same code paths).
  const std::uint64_t seeds = primap_test::kSanitizerName[0] == '\0' ? 8 : 3;
  for (std::uint64_t seed = 1; seed <= seeds; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const Scenario sc = hostile(seed, 0.3);
    const Result r = run(sc);
    Scenario jump = sc;
    jump.intermediate = false;
    const Result before = run(jump);
    print_run("30 % late, one jump", seed, before);
    print_run("30 % late, ladder", seed, r);
    Scenario quiet;  // the same spiral, plant and noise, nothing injected, the same window
    quiet.seed = seed;
    quiet.duration_s = sc.duration_s;
    quiet.tail_from_ns = sc.tail_from();
    const Result ref = run(quiet);
    print(seed, r, ref);
    expect_bounded(sc, r);
    EXPECT_GE(r.fallbacks, 1);
    EXPECT_EQ(r.recoveries, r.fallbacks);  // back on the default compensators at the end
    EXPECT_EQ(ref.fallbacks, 0);
    // Recovered: from 3 s after the last disturbance, as the undisturbed run over that stretch.
    ASSERT_GT(r.tail_samples, 1000);
    EXPECT_LE(r.tail_rms_alpha_urad, 1.2 * ref.tail_rms_alpha_urad + 0.5);
    EXPECT_LE(r.tail_rms_beta_urad, 1.2 * ref.tail_rms_beta_urad + 0.5);
  }
}

/// The CPU theft of the live table (docs/rt-loop.md, "Regimes"): burst / period, on the
/// daemon's real-time CPU or on both.
struct Theft {
  const char* name;
  std::int64_t burst_ms, period_ms;
  bool both;
};
constexpr Theft kTheft[] = {{"1 ms / 10 ms, CPU 1", 1, 10, false},
                            {"3 ms / 20 ms, CPU 1", 3, 20, false},
                            {"8 ms / 60 ms, CPU 1", 8, 60, false},
                            {"3 ms / 20 ms, both", 3, 20, true},
                            {"8 ms / 60 ms, both", 8, 60, true}};

/// The live measurement in virtual time: the 16 s Wb spiral at 2 kHz, the theft from 0.5 s to
/// the end (its phase seeded), whole-run figures.
Scenario theft_scenario(const Theft& th, std::uint64_t seed, bool intermediate) {
  Scenario sc;
  sc.seed = seed;
  sc.duration_s = 16.0;
  sc.weights_wb = true;
  sc.tail_from_ns = 0;
  sc.intermediate = intermediate;
  if (th.burst_ms > 0) {
    sc.theft_burst_ns = th.burst_ms * kMs;
    sc.theft_period_ns = th.period_ms * kMs;
    sc.theft_from_ns = 500 * kMs;
    sc.theft_phase_ns = static_cast<std::int64_t>(seed * 7777777) % sc.theft_period_ns;
    sc.theft_both = th.both;
  }
  return sc;
}

TEST(RtClosedLoop, FifteenPercentLateWakeUpsWithTheLadder) {
  // The sweep's host with 15 % of the wake-ups 1-5 ms late (where the nominal design alone
  // diverges, the next test but one), the daemon's fallback on: bounded, recovered, and the
  // whole-run RMS beside the one-jump fallback's.
  const std::uint64_t seeds = primap_test::kSanitizerName[0] == '\0' ? 4 : 1;
  for (std::uint64_t seed = 1; seed <= seeds; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const Scenario sc = hostile(seed, 0.15);
    const Result r = run(sc);
    Scenario jump = sc;
    jump.intermediate = false;
    const Result before = run(jump);
    print_run("15 % late, one jump", seed, before);
    print_run("15 % late, ladder", seed, r);
    expect_bounded(sc, r);
  }
}

TEST(RtClosedLoop, CpuTheftInBurstsKeepsThePointingWithinTheGoal) {
  // The live table's five disturbances (docs/rt-loop.md, "Regimes") on the 16 s Wb spiral, the
  // daemon before (one jump to the low-rate design) and after (the ladder). In virtual time
  // the fallback stays out in all of them (the bursts alone keep the mean extra delay below
  // 0.3 periods), so before and after agree; the next test makes it engage.
  if (primap_test::kSanitizerName[0] != '\0') {
    // Many runs of the 16 s spiral (31 in the theft test, 12 in the forced one): minutes under a
    // sanitizer, on the code paths the sweeps already run sanitized (swaps, catch-up, the ladder).
    GTEST_SKIP() << "virtual-time figures of the CPU theft: release builds only";
  }
  const std::uint64_t seeds = 3;
  for (std::uint64_t seed = 1; seed <= seeds; ++seed) {
    const Result calm = run(theft_scenario(Theft{"calm", 0, 0, false}, seed, true));
    print_run("calm", seed, calm);
    EXPECT_EQ(calm.intermediate_entries + calm.fallbacks, 0);
    for (const Theft& th : kTheft) {
      SCOPED_TRACE(std::string(th.name) + ", seed " + std::to_string(seed));
      const Result before = run(theft_scenario(th, seed, false));
      const Result after = run(theft_scenario(th, seed, true));
      std::printf("%s\n", th.name);
      print_run("before (one jump)", seed, before);
      print_run("after (ladder)", seed, after);
      EXPECT_EQ(after.saturated, 0);
      EXPECT_EQ(after.fallbacks, 0);
      // The goal: 5 urad (the calm run's 2.1 plus what the theft costs: 0.1-0.4 measured), but
      // 10 for 8 ms stalls of both CPUs: they outlast the amplifiers' 6.5 ms hold with the hold
      // sender stopped too, and at some phases of the bursts against the simulator's ticks every
      // stall trips them (257-258 trips, 8.4-8.6 urad; seed 2: 1 trip, 2.7-2.9 urad), which no
      // compensator changes: the harness's simulator reads the bus before the daemon's first frame
      // after the stall can arrive (docs/rt-loop.md, "Regimes", "Not done").
      const double bound = th.both && th.burst_ms >= 8 ? 10.0 : 5.0;
      EXPECT_LE(after.run_rms_alpha_urad, bound);
      EXPECT_LE(after.run_rms_beta_urad, bound);
    }
  }
}

TEST(RtClosedLoop, AFallbackThatEngagesUnderCpuTheftCostsLittle) {
  // The live table's regression: under the same theft the loop held 2.5 urad while the fallback
  // stayed out and 9-58 urad when its mean happened to pass 0.3 periods (the host's jitter on
  // top of the bursts) and the 2.5 Hz design took over. Here the fallback's first step is made to
  // engage early (entry at 0.002 periods) and stay in (exit at 0.001): the one-jump daemon runs
  // the low-rate design, the ladder the delay-tolerant one, for nearly the whole run. Bound: the
  // goal's 5 urad; the ladder measured 2.3-2.7 urad, the one jump 10.5-13.3 urad.
  if (primap_test::kSanitizerName[0] != '\0') {
    // Many runs of the 16 s spiral (31 in the theft test, 12 in the forced one): minutes under a
    // sanitizer, on the code paths the sweeps already run sanitized (swaps, catch-up, the ladder).
    GTEST_SKIP() << "virtual-time figures of the CPU theft: release builds only";
  }
  const std::uint64_t seeds = 2;
  for (std::uint64_t seed = 1; seed <= seeds; ++seed) {
    for (std::size_t i = 0; i < 3; ++i) {  // the CPU 1 thefts (the both-CPU ones never engage it)
      const Theft& th = kTheft[i];
      SCOPED_TRACE(std::string(th.name) + ", seed " + std::to_string(seed));
      Scenario jump = theft_scenario(th, seed, false);
      jump.fallback_enter_delay = 0.002;
      Scenario ladder = jump;
      ladder.intermediate = true;
      const Result before = run(jump);
      const Result after = run(ladder);
      std::printf("%s, the fallback engaged\n", th.name);
      print_run("before (one jump)", seed, before);
      print_run("after (ladder)", seed, after);
      EXPECT_EQ(before.fallbacks, 1);  // the low-rate design ran
      EXPECT_EQ(after.intermediate_entries, 1);
      EXPECT_EQ(after.fallbacks, 0);
      EXPECT_GT(after.intermediate_cycles, after.closed * 8 / 10);
      EXPECT_EQ(after.saturated, 0);
      EXPECT_LE(after.run_rms_alpha_urad, 5.0);
      EXPECT_LE(after.run_rms_beta_urad, 5.0);
      // and the ladder's step costs far less than the jump it replaces
      EXPECT_LT(after.run_rms_alpha_urad, 0.5 * before.run_rms_alpha_urad);
      EXPECT_LT(after.run_rms_beta_urad, 0.5 * before.run_rms_beta_urad);
    }
  }
}

TEST(RtClosedLoop, WithoutTheTimingFallbackAHostLikeThatMakesTheLoopDiverge) {
  // The sweep above can fail: the same kind of host (15% of the wake-ups late), the daemon
  // with --timing-fallback off. Most seeds end with the payload at the PSD's rails and the DAC
  // saturated for hundreds of cycles: exactly what the bounds catch.
  int diverged = 0;
  const bool sanitized = primap_test::kSanitizerName[0] != '\0';
  const std::uint64_t seeds = sanitized ? 2 : 4;  // a sanitized build is ten times slower
  for (std::uint64_t seed = 1; seed <= seeds; ++seed) {
    Scenario sc = hostile(seed, 0.15);
    sc.timing_fallback = false;
    const Result r = run(sc);
    print(seed, r, Result{});
    EXPECT_EQ(r.fallbacks, 0);
    if (r.peak_psd_urad > r.reach_urad + 600.0 || r.saturated > r.closed / 200 ||
        r.reach_urad > 500.0 + 1e-6)
      ++diverged;
  }
  EXPECT_GE(diverged, sanitized ? 1 : 2);
}

}  // namespace
