// The telemetry record (src/rt_loop/rules/telemetry.hpp): every field of msg::RtTelemetry from
// its documented source (lcmtypes/rt_status_t.lcm), each source given a distinct value so that
// a field filled from the wrong one shows.

#include <gtest/gtest.h>

#include <cstdint>

#include "rules/telemetry.hpp"

namespace {

using namespace primap;
using namespace primap::daemon;

TEST(RuleTelemetry, EveryFieldComesFromItsSource) {
  TelemetryFacts f;
  f.utime_us = 101;
  f.cycle = 102;
  f.wake_latency_last_ns = 103;
  f.wake_latency_max_ns = 104;
  f.cycle_last_ns = 105;
  f.cycle_max_ns = 106;
  f.last_status = 107;
  f.flags = 108;
  f.mode = CycleMode::holding;
  f.locked_struts = 0b010010;
  f.dac = DacCommand{1, -2, 3, -4, 5, -6};
  f.command = PointingAngles{1.5e-4, -2.5e-4};
  CycleInput in;
  in.sample.seq = 201;
  in.sample.alpha = 3.5e-4;
  in.sample.beta = -4.5e-4;
  in.have_lcm_command = true;
  in.lcm_command.seq = 202;
  in.receive_rejects = 203;
  in.telemetry_drops = 204;
  in.psd_overwritten = 205;
  in.psd_sequence_gaps = 206;
  in.psd_resyncs = 207;
  in.bus_kernel_drops = 208;
  CycleConfig cfg;
  cfg.command_from_lcm = true;
  LoopStats st;
  st.overruns = 301;
  st.stale_samples = 302;
  st.invalid_samples = 303;
  st.write_errors = 304;
  st.saturated_cycles = 305;
  st.safe_cycles = 306;
  CycleCounters c;
  c.held_cycles = 401;
  c.engagements = 402;
  c.amplifier_silent_cycles = 403;
  c.reconfigurations = 404;
  c.weight_swaps = 405;
  c.weights = {0.5, 1, 1.5, 2, 2.5, 3};

  const msg::RtTelemetry t = make_telemetry(f, in, cfg, st, c);
  EXPECT_EQ(t.utime_us, 101);
  EXPECT_EQ(t.cycle, 102);
  EXPECT_EQ(t.wake_latency_last_ns, 103);
  EXPECT_EQ(t.wake_latency_max_ns, 104);
  EXPECT_EQ(t.cycle_last_ns, 105);
  EXPECT_EQ(t.cycle_max_ns, 106);
  EXPECT_EQ(t.last_status, 107);
  EXPECT_EQ(t.flags, 108);
  EXPECT_EQ(t.mode, static_cast<std::int32_t>(CycleMode::holding));
  EXPECT_EQ(t.locked_struts, 0b010010);
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_EQ(t.dac[i], f.dac[i]);
    EXPECT_EQ(t.weights[i], c.weights[i]);
  }
  EXPECT_EQ(t.alpha_d, 1.5e-4);
  EXPECT_EQ(t.beta_d, -2.5e-4);
  EXPECT_EQ(t.alpha, 3.5e-4);
  EXPECT_EQ(t.beta, -4.5e-4);
  EXPECT_EQ(t.psd_seq, 201);
  EXPECT_EQ(t.command_seq, 202);
  EXPECT_EQ(t.invalid_samples, 303 + 203);  // the cycle's re-check plus the receiver's rejects
  EXPECT_EQ(t.telemetry_drops, 204);
  EXPECT_EQ(t.psd_overwritten, 205);
  EXPECT_EQ(t.psd_sequence_gaps, 206);
  EXPECT_EQ(t.psd_resyncs, 207);
  EXPECT_EQ(t.bus_kernel_drops, 208);
  EXPECT_EQ(t.overruns, 301);
  EXPECT_EQ(t.stale_samples, 302);
  EXPECT_EQ(t.write_errors, 304);
  EXPECT_EQ(t.saturations, 305);
  EXPECT_EQ(t.safe_cycles, 306);
  EXPECT_EQ(t.held_cycles, 401);
  EXPECT_EQ(t.engagements, 402);
  EXPECT_EQ(t.amplifier_silent_cycles, 403);
  EXPECT_EQ(t.reconfigurations, 404);
  EXPECT_EQ(t.weight_swaps, 405);
}

TEST(RuleTelemetry, SequencesWithoutASampleOrACommand) {
  TelemetryFacts f;
  CycleInput in;       // no LCM command
  in.sample.seq = -1;  // no sample yet
  CycleConfig cfg;
  cfg.command_from_lcm = true;
  EXPECT_EQ(make_telemetry(f, in, cfg, LoopStats{}, CycleCounters{}).psd_seq, -1);
  EXPECT_EQ(make_telemetry(f, in, cfg, LoopStats{}, CycleCounters{}).command_seq, -1);
  cfg.command_from_lcm = false;  // the generator: command_seq 0
  in.have_lcm_command = true;
  in.lcm_command.seq = 9;
  EXPECT_EQ(make_telemetry(f, in, cfg, LoopStats{}, CycleCounters{}).command_seq, 0);
}

}  // namespace
