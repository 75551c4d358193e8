// Unit tests of the simulated amplifiers (tools/sim_amplifiers.hpp) against the protocol's
// specification, docs/can-protocol.md section 5, and its example frames (section 4.5).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <vector>

#include "primap_bus/amplifier_bank.hpp"

namespace {

using primap::bus::AmplifierBank;
using primap::bus::AmplifierBankParameters;
using primap::bus::AmplifierState;
using primap::bus::AmplifierStatus;
using primap::bus::CanFrame;
using primap::bus::DecodeStatus;
using primap::bus::StrutCommand;

constexpr std::int64_t kMs = 1000000;  // [ns]

CanFrame fd_command(std::uint16_t seq, std::array<std::int16_t, 6> dac, std::uint8_t request = 0,
                    bool enable = true, bool clear = false) {
  StrutCommand c{};
  c.sequence = seq;
  c.flags = static_cast<std::uint8_t>((enable ? primap::bus::kCommandEnable : 0) |
                                      (clear ? primap::bus::kCommandClearFault : 0));
  c.status_request = request;
  c.dac = dac;
  CanFrame f{};
  EXPECT_EQ(primap::bus::encode_command(c, f), primap::Status::ok);
  return f;
}

// The frames the bank queued, less the thermal status frames (4.6), which the tests of the
// thermal protection below take with take_all().
std::vector<CanFrame> take(AmplifierBank& bank) {
  std::vector<CanFrame> out;
  for (std::size_t i = 0; i < bank.outbox_size(); ++i) {
    if (primap::bus::message_kind(bank.outbox()[i]) != primap::bus::MessageKind::thermal)
      out.push_back(bank.outbox()[i]);
  }
  bank.clear_outbox();
  return out;
}

std::vector<CanFrame> take_all(AmplifierBank& bank) {
  std::vector<CanFrame> out(bank.outbox(), bank.outbox() + bank.outbox_size());
  bank.clear_outbox();
  return out;
}

std::vector<std::uint8_t> bytes(const CanFrame& f) {
  return {f.data.begin(), f.data.begin() + f.len};
}

TEST(SimAmplifiers, FdCommandLatchesAllSixAndReportsTheDocumentedStatusBytes) {
  AmplifierBank bank;
  // 127 earlier status frames of amplifier 2 bring its heartbeat to 127, as in the example.
  for (int i = 0; i < 127; ++i) {
    bank.on_frame(
        fd_command(static_cast<std::uint16_t>(0x1234 - 127 + i), {0, 0, 5, 0, 0, 0}, 0x04),
        i * kMs / 2);
    ASSERT_EQ(take(bank).size(), 1u);
  }
  EXPECT_EQ(bank.stats().outbox_overflows, 0u);
  const std::array<std::int16_t, 6> dac{1000, -1000, -1234, -32767, 0, 256};
  EXPECT_EQ(bank.on_frame(fd_command(0x1234, dac, 0x04), 64 * kMs), DecodeStatus::ok);
  EXPECT_EQ(bank.drive_counts(), dac);
  const auto out = take(bank);
  ASSERT_EQ(out.size(), 1u);
  // docs/can-protocol.md 4.5: "Status of amplifier 2, enabled, no fault, current -1234 counts,
  // last sequence 0x1234, heartbeat 127: 182 [8] 11 00 2E FB 34 12 7F 22" (FD + BRS format here).
  EXPECT_EQ(out[0].id, 0x182u);
  EXPECT_EQ(out[0].flags, primap::bus::kCanFlagFd | primap::bus::kCanFlagBrs);
  EXPECT_THAT(bytes(out[0]), testing::ElementsAre(0x11, 0x00, 0x2E, 0xFB, 0x34, 0x12, 0x7F, 0x22));
  EXPECT_EQ(bank.stats().commands_applied, 128u);
  EXPECT_EQ(bank.stats().sequence_gaps, 0u);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(bank.channel(i).state, AmplifierState::enabled);
}

TEST(SimAmplifiers, EveryRequestedAmplifierReportsItsOwnCurrent) {
  AmplifierBank bank;
  const std::array<std::int16_t, 6> dac{11, -22, 33, -44, 55, -66};
  bank.on_frame(fd_command(9, dac, primap::bus::kStatusRequestAll), 0);
  const auto out = take(bank);
  ASSERT_EQ(out.size(), 6u);
  for (int i = 0; i < 6; ++i) {
    AmplifierStatus s{};
    ASSERT_EQ(primap::bus::decode_status(out[static_cast<std::size_t>(i)], s), DecodeStatus::ok);
    EXPECT_EQ(s.index, i);
    EXPECT_EQ(s.measured_current, dac[static_cast<std::size_t>(i)]);
    EXPECT_EQ(s.last_sequence, 9);
    EXPECT_EQ(s.heartbeat, 0);
  }
  bank.on_frame(fd_command(10, dac, 0x01), kMs / 2);
  const auto again = take(bank);
  ASSERT_EQ(again.size(), 1u);
  AmplifierStatus s{};
  ASSERT_EQ(primap::bus::decode_status(again[0], s), DecodeStatus::ok);
  EXPECT_EQ(s.heartbeat, 1);  // +1 per status frame sent
}

TEST(SimAmplifiers, SafeCommandDrivesZeroAndDisables) {
  AmplifierBank bank;
  bank.on_frame(fd_command(1, {100, 200, 300, 400, 500, 600}), 0);
  bank.on_frame(fd_command(2, {0, 0, 0, 0, 0, 0}, 0, false), kMs / 2);
  EXPECT_EQ(bank.drive_counts(), (std::array<std::int16_t, 6>{}));
  for (int i = 0; i < 6; ++i) EXPECT_EQ(bank.channel(i).state, AmplifierState::disabled);
  EXPECT_EQ(bank.stats().safe_commands, 1u);
  EXPECT_EQ(bank.stats().enabled_commands, 1u);
}

TEST(SimAmplifiers, RejectedCommandKeepsTheLastOneAndRaisesTheWarning) {
  AmplifierBank bank;
  const std::array<std::int16_t, 6> dac{7, 8, 9, 10, 11, 12};
  bank.on_frame(fd_command(1, dac), 0);
  CanFrame bad = fd_command(2, {-7, -8, -9, -10, -11, -12});
  bad.data[8] ^= 0x01;  // breaks the CRC
  EXPECT_EQ(bank.on_frame(bad, kMs / 2), DecodeStatus::bad_checksum);
  EXPECT_EQ(bank.drive_counts(), dac);
  EXPECT_EQ(bank.last_command().sequence, 1);
  EXPECT_EQ(bank.stats().commands_rejected, 1u);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(bank.channel(i).faults, primap::bus::kWarningBadCommand);
  bank.on_frame(fd_command(3, dac, 0x01), kMs);
  for (int i = 0; i < 6; ++i)
    EXPECT_EQ(bank.channel(i).faults, 0);  // cleared by the next valid command
  const auto out = take(bank);
  ASSERT_EQ(out.size(), 1u);
  AmplifierStatus s{};
  ASSERT_EQ(primap::bus::decode_status(out[0], s), DecodeStatus::ok);
  EXPECT_EQ(s.state, AmplifierState::enabled);
}

TEST(SimAmplifiers, WatchdogTripsAfterTheTimeoutNotBefore) {
  AmplifierBankParameters p;
  p.watchdog_timeout_s = 0.005;
  p.on_command_loss = primap::bus::CommandLossReaction::zero;
  AmplifierBank bank(p);
  EXPECT_FALSE(bank.poll_watchdog(1000 * kMs));  // disarmed until the first command
  bank.on_frame(fd_command(1, {1, 2, 3, 4, 5, 6}), 10 * kMs);
  EXPECT_FALSE(bank.poll_watchdog(10 * kMs + 5 * kMs));  // exactly the timeout: still fine
  EXPECT_EQ(bank.drive_counts(), (std::array<std::int16_t, 6>{1, 2, 3, 4, 5, 6}));
  EXPECT_TRUE(bank.poll_watchdog(10 * kMs + 5 * kMs + 1000));
  EXPECT_FALSE(bank.poll_watchdog(20 * kMs));  // one trip, not one per poll
  EXPECT_EQ(bank.stats().watchdog_trips, 1u);
  EXPECT_EQ(bank.drive_counts(), (std::array<std::int16_t, 6>{}));
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(bank.channel(i).state, AmplifierState::faulted);
    EXPECT_TRUE(bank.channel(i).faults & primap::bus::kFaultCommandTimeout);
  }
  // 5.5: each amplifier sends an emergency at once, repeated 3 times (4.4).
  const auto out = take(bank);
  ASSERT_EQ(out.size(), 18u);
  std::array<int, 6> per_source{};
  for (std::size_t k = 0; k < out.size(); ++k) {
    primap::bus::EmergencyStop e{};
    ASSERT_EQ(primap::bus::decode_emergency(out[k], e), DecodeStatus::ok);
    EXPECT_EQ(e.reason, primap::bus::EmergencyReason::amplifier_fault);
    EXPECT_TRUE(e.faults & primap::bus::kFaultCommandTimeout);
    EXPECT_EQ(e.repeat, k % 3);
    EXPECT_EQ(e.sequence, 1);
    const int src = static_cast<int>(e.source) - 1;
    ASSERT_GE(src, 0);
    ASSERT_LT(src, 6);
    ++per_source[static_cast<std::size_t>(src)];
  }
  EXPECT_EQ(per_source, (std::array<int, 6>{3, 3, 3, 3, 3, 3}));
}

// 5.4 with the default reaction: the last command is held for the watchdog time (a late frame
// changes nothing), then the current ramps linearly to zero over ramp_down_s (quick stop).
TEST(SimAmplifiers, CommandLossHoldsThenRampsToZero) {
  AmplifierBankParameters p;
  p.watchdog_timeout_s = 0.004;
  p.ramp_down_s = 0.004;
  ASSERT_EQ(p.on_command_loss, primap::bus::CommandLossReaction::ramp);
  AmplifierBank bank(p);
  const std::array<std::int16_t, 6> dac{4000, -4000, 2000, -2000, 800, 0};
  bank.on_frame(fd_command(1, dac), 10 * kMs);
  // Ride-through: a command 3.9 ms late keeps the loop going without a fault.
  EXPECT_FALSE(bank.poll_watchdog(13 * kMs + 900000));
  bank.on_frame(fd_command(2, dac), 13 * kMs + 900000);
  EXPECT_FALSE(bank.poll_watchdog(17 * kMs + 800000));
  EXPECT_EQ(bank.drive_counts(), dac);
  EXPECT_FALSE(bank.any_faulted());
  // Now silence: expiry at 13.9 + 4 = 17.9 ms; ramp over [17.9, 21.9] ms.
  EXPECT_TRUE(bank.poll_watchdog(18 * kMs));
  EXPECT_TRUE(bank.any_faulted());
  for (const double frac : {0.25, 0.5, 0.75}) {
    const auto t = static_cast<std::int64_t>(17.9e6 + frac * 4e6);
    EXPECT_FALSE(bank.poll_watchdog(t));
    for (int i = 0; i < 6; ++i) {
      EXPECT_NEAR(bank.drive_counts()[i], (1.0 - frac) * dac[i], 1.0)
          << "strut " << i << " at " << frac;
    }
  }
  bank.on_frame(fd_command(3, {9, 9, 9, 9, 9, 9}), 20 * kMs);  // faulted: ignored, ramp goes on
  EXPECT_FALSE(bank.poll_watchdog(21 * kMs + 900000));
  EXPECT_EQ(bank.drive_counts(), (std::array<std::int16_t, 6>{}));
  EXPECT_EQ(bank.stats().watchdog_trips, 1u);
  // Silence to zero: from the last valid command (13.9 ms) to the poll that saw all zero.
  EXPECT_EQ(bank.stats().max_silence_to_zero_ns, 21 * kMs + 900000 - (13 * kMs + 900000));
}

TEST(SimAmplifiers, ZeroReactionAndAlreadyZeroDriveGiveTheirSilenceToZero) {
  AmplifierBankParameters p;
  p.on_command_loss = primap::bus::CommandLossReaction::zero;
  AmplifierBank bank(p);
  EXPECT_EQ(bank.stats().max_silence_to_zero_ns, -1);  // no trip yet
  bank.on_frame(fd_command(1, {100, 0, 0, 0, 0, 0}), 0);
  ASSERT_FALSE(bank.poll_watchdog(6 * kMs + 500000));  // the default 6.5 ms hold
  ASSERT_TRUE(bank.poll_watchdog(7 * kMs));
  EXPECT_EQ(bank.drive_counts(), (std::array<std::int16_t, 6>{}));
  // On the amplifiers' clock the current was zero at the expiry, 6.5 ms after the command,
  // although the caller looked only at 7 ms.
  EXPECT_EQ(bank.stats().max_silence_to_zero_ns, 6 * kMs + 500000);
  // After a safe (zero) last command a trip changes nothing: 0 from silence to zero.
  AmplifierBank safe_last;
  safe_last.on_frame(fd_command(1, {0, 0, 0, 0, 0, 0}, 0, false), 0);
  ASSERT_TRUE(safe_last.poll_watchdog(10 * kMs));
  EXPECT_EQ(safe_last.stats().max_silence_to_zero_ns, 0);
}

TEST(SimAmplifiers, StartupPeakCoversTheFirst100msAfterTheFirstEnable) {
  AmplifierBank bank;
  EXPECT_EQ(bank.stats().startup_peak_counts, -1);
  bank.on_frame(fd_command(1, {0, 0, 0, 0, 0, 0}, 0, false), 0);  // safe frames do not start it
  EXPECT_EQ(bank.stats().startup_peak_counts, -1);
  bank.on_frame(fd_command(2, {10, -300, 0, 0, 0, 0}), 1 * kMs);
  bank.on_frame(fd_command(3, {10, -200, 500, 0, 0, 0}), 50 * kMs);
  bank.on_frame(fd_command(4, {30000, 0, 0, 0, 0, 0}), 102 * kMs);  // after the window
  EXPECT_EQ(bank.stats().startup_peak_counts, 500);
}

TEST(SimAmplifiers, AFailedAmplifierStaysFaultedWhileItsSiblingsClear) {
  AmplifierBank bank;
  bank.on_frame(fd_command(1, {100, 200, 300, 400, 500, 600}), 0);
  take(bank);
  bank.fail(2, primap::bus::kFaultOvercurrent);
  EXPECT_EQ(bank.drive_counts(),
            (std::array<std::int16_t, 6>{}));  // its emergency stops all six (5.6)
  const auto out = take(bank);
  ASSERT_EQ(out.size(), 3u);
  primap::bus::EmergencyStop e{};
  ASSERT_EQ(primap::bus::decode_emergency(out[0], e), DecodeStatus::ok);
  EXPECT_EQ(static_cast<int>(e.source), 3);
  EXPECT_TRUE(e.faults & primap::bus::kFaultOvercurrent);
  // CLEAR_FAULT clears the siblings' emergency, not the overcurrent whose cause persists.
  bank.on_frame(fd_command(2, {0, 0, 0, 0, 0, 0}, 0, false, true), 1 * kMs);
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(bank.channel(i).state, i == 2 ? AmplifierState::faulted : AmplifierState::disabled)
        << i;
  }
  bank.on_frame(fd_command(3, {10, 20, 30, 40, 50, 60}), 2 * kMs);
  EXPECT_EQ(bank.drive_counts(), (std::array<std::int16_t, 6>{10, 20, 0, 40, 50, 60}));
}

TEST(SimAmplifiers, AMutedAmplifierActsButSendsNoStatus) {
  AmplifierBank bank;
  bank.mute(4);
  bank.on_frame(fd_command(1, {1, 2, 3, 4, 5, 6}, primap::bus::kStatusRequestAll), 0);
  const auto out = take(bank);
  EXPECT_EQ(out.size(), 5u);
  for (const CanFrame& f : out) EXPECT_NE(f.id, primap::bus::kCanIdStatusBase + 4);
  EXPECT_EQ(bank.drive_counts()[4], 5);
  bank.mute(4, false);
  bank.on_frame(fd_command(2, {1, 2, 3, 4, 5, 6}, primap::bus::kStatusRequestAll), 1 * kMs);
  EXPECT_EQ(take(bank).size(), 6u);
}

TEST(SimAmplifiers, FaultStaysLatchedUntilClearFaultThenEnableResumes) {
  AmplifierBank bank;
  bank.on_frame(fd_command(1, {1, 2, 3, 4, 5, 6}), 0);
  ASSERT_TRUE(bank.poll_watchdog(50 * kMs));
  take(bank);
  bank.on_frame(fd_command(2, {9, 9, 9, 9, 9, 9}, 0x01), 51 * kMs);
  EXPECT_EQ(bank.drive_counts(), (std::array<std::int16_t, 6>{}));  // faulted: not driven
  EXPECT_EQ(bank.stats().commands_ignored_faulted, 1u);
  auto out = take(bank);
  ASSERT_EQ(out.size(), 1u);
  AmplifierStatus s{};
  ASSERT_EQ(primap::bus::decode_status(out[0], s), DecodeStatus::ok);
  EXPECT_EQ(s.state, AmplifierState::faulted);
  EXPECT_EQ(s.measured_current, 0);
  EXPECT_EQ(s.last_sequence, 1);  // the last command it applied
  bank.on_frame(fd_command(3, {0, 0, 0, 0, 0, 0}, 0, false, true), 52 * kMs);  // CLEAR_FAULT
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(bank.channel(i).state, AmplifierState::disabled);
    EXPECT_EQ(bank.channel(i).faults, 0);
  }
  EXPECT_EQ(bank.stats().fault_clears, 1u);
  bank.on_frame(fd_command(4, {9, 8, 7, 6, 5, 4}), 53 * kMs);
  EXPECT_EQ(bank.drive_counts(), (std::array<std::int16_t, 6>{9, 8, 7, 6, 5, 4}));
}

TEST(SimAmplifiers, SequenceGapsCountMissedCyclesAcrossTheWrap) {
  AmplifierBank bank;
  const std::uint16_t seqs[] = {65533, 65534, 65535, 0, 2, 2, 9};  // wrap ok, gap 1, repeat, gap 6
  std::int64_t t = 0;
  for (std::uint16_t s : seqs) bank.on_frame(fd_command(s, {0, 0, 0, 0, 0, 0}), t += kMs / 2);
  EXPECT_EQ(bank.stats().sequence_gaps, 2u);
  EXPECT_EQ(bank.stats().sequences_missed, 1u + 6u);
  EXPECT_EQ(bank.stats().sequence_repeats, 1u);
}

TEST(SimAmplifiers, ClassicPairLatchesOnPartBAndRepliesInClassicFormat) {
  AmplifierBank bank;
  StrutCommand c{};
  c.sequence = 0x1234;
  c.flags = primap::bus::kCommandEnable;
  c.status_request = 0x04;
  c.dac = {1000, -1000, 32767, -32767, 0, 256};
  CanFrame a{}, b{};
  ASSERT_EQ(primap::bus::encode_command_classic(c, a, b), primap::Status::ok);
  EXPECT_EQ(bank.on_frame(b, 0), DecodeStatus::unmatched_half);  // B alone: nothing
  EXPECT_FALSE(bank.has_command());
  EXPECT_EQ(bank.on_frame(a, 1000), DecodeStatus::ok);
  EXPECT_FALSE(bank.has_command());  // A is only buffered
  EXPECT_EQ(bank.drive_counts(), (std::array<std::int16_t, 6>{}));
  EXPECT_EQ(bank.on_frame(b, 2000), DecodeStatus::ok);
  EXPECT_EQ(bank.drive_counts(), c.dac);
  EXPECT_TRUE(bank.last_command_classic());
  const auto out = take(bank);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].flags, 0);  // classic
  AmplifierStatus s{};
  ASSERT_EQ(primap::bus::decode_status(out[0], s), DecodeStatus::ok);
  EXPECT_EQ(s.index, 2);
  EXPECT_EQ(s.last_sequence, 0x34);  // the classic bus carries 8 bits
  EXPECT_EQ(s.measured_current, 32767);
}

TEST(SimAmplifiers, EmergencyFromAnotherNodeStopsAllWithoutAnEmergencyStorm) {
  AmplifierBank bank;
  bank.on_frame(fd_command(1, {5, 5, 5, 5, 5, 5}), 0);
  primap::bus::EmergencyStop e{};
  e.source = primap::bus::EmergencySource::controller;
  e.reason = primap::bus::EmergencyReason::operator_request;
  CanFrame f{};
  ASSERT_EQ(primap::bus::encode_emergency(e, f), primap::Status::ok);
  EXPECT_EQ(bank.on_frame(f, kMs / 2), DecodeStatus::ok);
  EXPECT_EQ(bank.drive_counts(), (std::array<std::int16_t, 6>{}));
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(bank.channel(i).state, AmplifierState::faulted);
    EXPECT_EQ(bank.channel(i).faults, primap::bus::kFaultEmergency);
  }
  EXPECT_EQ(bank.outbox_size(), 0u);
  EXPECT_EQ(bank.stats().emergencies_received, 1u);
}

TEST(SimAmplifiers, StatusFramesOfOtherAmplifiersAreIgnored) {
  AmplifierBank bank;
  AmplifierStatus s{};
  s.index = 3;
  CanFrame f{};
  ASSERT_EQ(primap::bus::encode_status(s, f), primap::Status::ok);
  EXPECT_EQ(bank.on_frame(f, 0), DecodeStatus::ok);
  EXPECT_EQ(bank.stats().other_frames, 1u);
  EXPECT_FALSE(bank.has_command());
  EXPECT_EQ(bank.outbox_size(), 0u);
}

// --- thermal protection (docs/can-protocol.md 5.9, model/thermal.hpp) ---

std::vector<primap::bus::ThermalStatus> thermal_frames(const std::vector<CanFrame>& frames) {
  std::vector<primap::bus::ThermalStatus> out;
  for (const CanFrame& f : frames) {
    if (primap::bus::message_kind(f) != primap::bus::MessageKind::thermal) continue;
    primap::bus::ThermalStatus t{};
    EXPECT_EQ(primap::bus::decode_thermal(f, t), DecodeStatus::ok);
    out.push_back(t);
  }
  return out;
}

TEST(SimAmplifiers, ThermalStatusFollowsAStatusAtMostEveryReportPeriod) {
  AmplifierBank bank;  // thermal_report_period_s = 50 ms
  bank.on_frame(fd_command(1, {0, 0, 0, 0, 0, 0}, 0x01), 0);
  auto out = take_all(bank);
  ASSERT_EQ(out.size(), 2u);  // status, then thermal status
  EXPECT_EQ(out[0].id, 0x180u);
  EXPECT_EQ(out[1].id, 0x190u);
  EXPECT_EQ(out[1].flags, out[0].flags);  // same frame format as the status
  auto t = thermal_frames(out);
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].index, 0);
  EXPECT_EQ(t[0].winding_centi_c, 2500);  // starts at the 25 C ambient
  EXPECT_EQ(t[0].housing_centi_c, 2500);
  EXPECT_EQ(t[0].current_limit, 32767);
  EXPECT_EQ(t[0].flags, 0);
  for (int k = 1; k < 100; ++k) {  // 49.5 ms of polls: statuses only
    bank.on_frame(fd_command(static_cast<std::uint16_t>(1 + k), {0, 0, 0, 0, 0, 0}, 0x01),
                  k * kMs / 2);
    EXPECT_EQ(take_all(bank).size(), 1u) << k;
  }
  bank.on_frame(fd_command(101, {0, 0, 0, 0, 0, 0}, 0x01), 50 * kMs);
  EXPECT_EQ(thermal_frames(take_all(bank)).size(), 1u);
  EXPECT_EQ(bank.stats().thermal_sent, 2u);
  // A muted amplifier sends no thermal status either; the others keep their own period.
  bank.mute(1);
  bank.on_frame(fd_command(102, {0, 0, 0, 0, 0, 0}, 0x03), 51 * kMs);
  out = take_all(bank);
  t = thermal_frames(out);
  ASSERT_EQ(t.size(), 0u);  // amplifier 0 reported 1 ms ago; amplifier 1 is muted
  // Period 0: a thermal status with every status.
  AmplifierBankParameters p;
  p.thermal_report_period_s = 0.0;
  AmplifierBank every(p);
  for (int k = 0; k < 5; ++k) {
    every.on_frame(fd_command(static_cast<std::uint16_t>(k), {0, 0, 0, 0, 0, 0},
                              primap::bus::kStatusRequestAll),
                   k * kMs / 2);
    EXPECT_EQ(thermal_frames(take_all(every)).size(), 6u);
  }
}

TEST(SimAmplifiers, CoilsHeatFromTheDriveAsTheThermalModel) {
  AmplifierBank bank;
  const std::array<std::int16_t, 6> dac{0, 20000, 0, -10000, 0, 0};
  bank.on_frame(fd_command(1, dac), 0);
  primap::CoilThermalModel ref1, ref3;  // the same coil, standalone
  const double amps_per_count = primap::ActuatorChain{}.current_per_count_a();
  for (int k = 0; k < 120000; ++k) {  // 60 s at 2 kHz
    EXPECT_FALSE(bank.advance_thermal(0.0005));
    ref1.advance(20000 * amps_per_count, 0.0005);
    ref3.advance(-10000 * amps_per_count, 0.0005);
  }
  EXPECT_DOUBLE_EQ(bank.channel(1).winding_c, ref1.winding_c());
  EXPECT_DOUBLE_EQ(bank.channel(1).housing_c, ref1.housing_c());
  EXPECT_DOUBLE_EQ(bank.channel(3).winding_c, ref3.winding_c());
  EXPECT_GT(bank.channel(1).winding_c, 33.0);  // 1.53 A: about 4.7 W, 10 K in the first minute
  EXPECT_GT(bank.channel(1).winding_c - 25.0, 3.5 * (bank.channel(3).winding_c - 25.0));  // I^2 R
  EXPECT_DOUBLE_EQ(bank.channel(0).winding_c, 25.0);
  EXPECT_DOUBLE_EQ(bank.channel(1).winding_peak_c, bank.channel(1).winding_c);
  EXPECT_EQ(bank.drive_counts(), dac);  // far below the derating temperature
  EXPECT_EQ(bank.stats().derated_ticks, 0u);
  // The report carries the model's temperatures, rounded to 0.01 C.
  bank.on_frame(fd_command(2, dac, 0x02), 60 * primap::bus::AmplifierBank::kStartupWindowNs);
  const auto t = thermal_frames(take_all(bank));
  ASSERT_EQ(t.size(), 1u);
  EXPECT_NEAR(primap::bus::celsius_from_centi(t[0].winding_centi_c), bank.channel(1).winding_c,
              0.005);
  EXPECT_NEAR(primap::bus::celsius_from_centi(t[0].housing_centi_c), bank.channel(1).housing_c,
              0.005);
  // Bad steps change nothing.
  const double before = bank.channel(1).winding_c;
  EXPECT_FALSE(bank.advance_thermal(0.0));
  EXPECT_FALSE(bank.advance_thermal(-1.0));
  EXPECT_FALSE(bank.advance_thermal(NAN));
  EXPECT_EQ(bank.channel(1).winding_c, before);
}

TEST(SimAmplifiers, DeratesAboveTheStartTemperatureAndRecoversWhenCool) {
  AmplifierBankParameters p;
  p.coils[2].ambient_c = 105.0;  // strut 3 next to a heat source: 25 % into the derating ramp
  AmplifierBank bank(p);
  EXPECT_EQ(bank.channel(2).current_limit, 24575);  // floor(0.75 x 32767)
  bank.on_frame(fd_command(1, {30000, 30000, 30000, -30000, 0, 0}, 0x04), 0);
  EXPECT_EQ(bank.drive_counts(), (std::array<std::int16_t, 6>{30000, 30000, 24575, -30000, 0, 0}));
  auto out = take_all(bank);
  ASSERT_EQ(out.size(), 2u);
  AmplifierStatus s{};
  ASSERT_EQ(primap::bus::decode_status(out[0], s), DecodeStatus::ok);
  EXPECT_EQ(s.state, AmplifierState::enabled);  // derating is a warning, not a fault
  EXPECT_EQ(s.faults, primap::bus::kWarningDerating);
  EXPECT_EQ(s.measured_current, 24575);  // what it drives, not what was asked
  const auto t = thermal_frames(out);
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].flags, primap::bus::kThermalWarning | primap::bus::kThermalDerating);
  EXPECT_EQ(t[0].current_limit, 24575);
  EXPECT_EQ(t[0].winding_centi_c, 10500);
  // A negative command is limited symmetrically.
  bank.on_frame(fd_command(2, {0, 0, -32000, 0, 0, 0}), kMs / 2);
  EXPECT_EQ(bank.drive_counts()[2], -24575);
  // Heating further lowers the limit while the amplifier drives (every tick re-clamps).
  for (int k = 0; k < 2000; ++k) bank.advance_thermal(0.0005);
  EXPECT_GT(bank.channel(2).winding_c, 105.0);
  EXPECT_LT(bank.channel(2).current_limit, 24575);
  EXPECT_EQ(bank.drive_counts()[2], -bank.channel(2).current_limit);
  EXPECT_GT(bank.stats().derated_ticks, 0u);
  // The heat source goes away, but the command keeps 2.4 A asked: the amplifier regulates
  // itself inside the derating band (the limit holds the coil's losses where they balance).
  ASSERT_EQ(bank.set_ambient_c(2, 25.0), primap::Status::ok);
  for (int k = 0; k < 4000; ++k) bank.advance_thermal(0.5);  // 2000 s
  EXPECT_GT(bank.channel(2).winding_c, 100.0);
  EXPECT_LT(bank.channel(2).winding_c, 120.0);
  EXPECT_EQ(bank.drive_counts()[2], -bank.channel(2).current_limit);
  EXPECT_EQ(bank.channel(2).state, AmplifierState::enabled);
  // Zero current: the winding cools, the limit returns to full scale, the warning bit clears,
  // and the command is driven in full again.
  bank.on_frame(fd_command(3, {0, 0, 0, 0, 0, 0}), kMs);
  for (int k = 0; k < 4000; ++k) bank.advance_thermal(0.5);
  EXPECT_LT(bank.channel(2).winding_c, 26.0);
  EXPECT_EQ(bank.channel(2).current_limit, 32767);
  EXPECT_EQ(bank.channel(2).faults & primap::bus::kWarningDerating, 0);
  bank.on_frame(fd_command(4, {0, 0, -32000, 0, 0, 0}), 2 * kMs);
  EXPECT_EQ(bank.drive_counts()[2], -32000);
  EXPECT_GT(bank.channel(2).winding_peak_c, 105.0);
  EXPECT_EQ(bank.set_ambient_c(6, 25.0), primap::Status::out_of_range);
}

TEST(SimAmplifiers, OvertemperatureLatchesAndClearsOnlyWhenCooled) {
  AmplifierBankParameters p;
  p.coils[4].ambient_c = 126.0;  // above fault_c = 125 C
  AmplifierBank bank(p);
  bank.on_frame(fd_command(1, {100, 100, 100, 100, 100, 100}), 0);
  EXPECT_EQ(bank.drive_counts()[4], 0);  // limit 0 above derate_end_c
  EXPECT_TRUE(bank.advance_thermal(0.0005));
  EXPECT_EQ(bank.channel(4).state, AmplifierState::faulted);
  EXPECT_NE(bank.channel(4).faults & primap::bus::kFaultOvertemperature, 0);
  EXPECT_EQ(bank.stats().overtemperature_trips, 1u);
  // 5.5: an emergency from amplifier 4 with its fault bits; the siblings latch the emergency.
  auto out = take_all(bank);
  ASSERT_EQ(out.size(), 3u);
  primap::bus::EmergencyStop e{};
  ASSERT_EQ(primap::bus::decode_emergency(out[0], e), DecodeStatus::ok);
  EXPECT_EQ(e.source, static_cast<primap::bus::EmergencySource>(5));
  EXPECT_NE(e.faults & primap::bus::kFaultOvertemperature, 0);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(bank.channel(i).state, AmplifierState::faulted);
  EXPECT_FALSE(bank.advance_thermal(0.0005));  // latched once
  // Cooler, but not below fault_clear_c = 90 C: CLEAR_FAULT clears the siblings, not it.
  ASSERT_EQ(bank.set_ambient_c(4, 25.0), primap::Status::ok);
  bank.advance_thermal(1.0);
  ASSERT_GT(bank.channel(4).winding_c, 90.0);
  bank.on_frame(fd_command(2, {0, 0, 0, 0, 0, 0}, 0, false, true), kMs);
  EXPECT_EQ(bank.channel(0).state, AmplifierState::disabled);
  EXPECT_EQ(bank.channel(4).state, AmplifierState::faulted);
  EXPECT_EQ(bank.channel(4).faults & primap::bus::kFaultLatchingMask,
            primap::bus::kFaultOvertemperature);
  // Below 90 C it clears, and the next ENABLE drives it again.
  for (int k = 0; k < 2000; ++k) bank.advance_thermal(0.5);
  ASSERT_LT(bank.channel(4).winding_c, 90.0);
  bank.on_frame(fd_command(3, {0, 0, 0, 0, 0, 0}, 0, false, true), 2 * kMs);
  EXPECT_EQ(bank.channel(4).state, AmplifierState::disabled);
  EXPECT_EQ(bank.channel(4).faults, 0);
  bank.on_frame(fd_command(4, {100, 100, 100, 100, 100, 100}), 3 * kMs);
  EXPECT_EQ(bank.drive_counts()[4], 100);
  // reset() is power-up at ambient.
  bank.reset();
  EXPECT_DOUBLE_EQ(bank.channel(4).winding_c, 25.0);
}

TEST(SimAmplifiers, BadParametersAreRejectedByName) {
  AmplifierBankParameters p;
  p.ramp_down_s = 2.0;
  EXPECT_THAT([&] { AmplifierBank b(p); },
              testing::ThrowsMessage<primap::invalid_argument>(testing::HasSubstr("ramp_down_s")));
  p = AmplifierBankParameters{};
  p.watchdog_timeout_s = 0.0;
  EXPECT_THAT([&] { AmplifierBank b(p); }, testing::ThrowsMessage<primap::invalid_argument>(
                                               testing::HasSubstr("watchdog_timeout_s")));
  p = {};
  p.emergency_repeats = 0;
  EXPECT_THAT([&] { AmplifierBank b(p); }, testing::ThrowsMessage<primap::invalid_argument>(
                                               testing::HasSubstr("emergency_repeats")));
  p = {};
  p.thermal_report_period_s = -1.0;
  EXPECT_THAT([&] { AmplifierBank b(p); }, testing::ThrowsMessage<primap::invalid_argument>(
                                               testing::HasSubstr("thermal_report_period_s")));
  p = {};
  p.coils[5].housing_to_ambient_k_per_w = 0.0;
  EXPECT_THAT([&] { AmplifierBank b(p); }, testing::ThrowsMessage<primap::invalid_argument>(
                                               testing::HasSubstr("housing_to_ambient_k_per_w")));
  p = {};
  p.thermal_protection.derate_end_c = 90.0;
  EXPECT_THAT([&] { AmplifierBank b(p); }, testing::ThrowsMessage<primap::invalid_argument>(
                                               testing::HasSubstr("derate_start_c")));
}

}  // namespace
