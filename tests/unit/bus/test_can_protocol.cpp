// Tests of src/rt_loop/can_protocol.hpp against independent references: byte arrays written by
// hand from docs/can-protocol.md (CRC bytes computed by a separate Python implementation checked
// against the catalogued check values), brute-force bit stuffing, and hand bus-load arithmetic.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <initializer_list>
#include <random>
#include <string>
#include <vector>

#include "primap_bus/can_protocol.hpp"

namespace primap {
namespace bus {
namespace {

void expect_payload(const CanFrame& f, std::initializer_list<std::uint8_t> expected) {
  ASSERT_EQ(f.len, expected.size());
  std::size_t i = 0;
  for (std::uint8_t b : expected) {
    EXPECT_EQ(f.data[i], b) << "byte " << i;
    ++i;
  }
}

CanFrame frame_of(std::uint32_t id, std::uint8_t flags, std::initializer_list<std::uint8_t> bytes) {
  CanFrame f{};
  f.id = id;
  f.flags = flags;
  f.len = static_cast<std::uint8_t>(bytes.size());
  std::size_t i = 0;
  for (std::uint8_t b : bytes) f.data[i++] = b;
  return f;
}

// Recomputes the checksum after a deliberate corruption, so the field checks behind the CRC run.
void reseal_command(CanFrame& f) {
  detail::put_u16le(&f.data[18], detail::command_crc(f.id, f.data.data(), 18));
}
void reseal_short(CanFrame& f) {
  f.data[7] = detail::short_frame_crc(f.id, f.data.data(), 7);
}

StrutCommand example_command() {
  StrutCommand c;
  c.sequence = 0x1234;
  c.flags = kCommandEnable;
  c.status_request = 0x04;
  c.dac = {1000, -1000, 32767, -32767, 0, 256};
  return c;
}

bool same(const StrutCommand& a, const StrutCommand& b) {
  return a.sequence == b.sequence && a.flags == b.flags && a.status_request == b.status_request &&
         a.dac == b.dac;
}
bool same(const AmplifierStatus& a, const AmplifierStatus& b) {
  return a.index == b.index && a.state == b.state && a.faults == b.faults &&
         a.measured_current == b.measured_current && a.last_sequence == b.last_sequence &&
         a.heartbeat == b.heartbeat;
}
bool same(const EmergencyStop& a, const EmergencyStop& b) {
  return a.source == b.source && a.reason == b.reason && a.faults == b.faults &&
         a.sequence == b.sequence && a.repeat == b.repeat;
}

// ---------------------------------------------------------------------------------------------
// Checksums and byte layout
// ---------------------------------------------------------------------------------------------

TEST(CanProtocolCrc, CatalogueCheckValues) {
  // reveng CRC catalogue: CRC-16/IBM-3740 (a.k.a. CCITT-FALSE) check 0x29B1, CRC-8/SAE-J1850 0x4B.
  const std::uint8_t msg[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  EXPECT_EQ(detail::crc16_ccitt_false(msg, sizeof msg), 0x29B1);
  EXPECT_EQ(detail::crc8_sae_j1850(msg, sizeof msg), 0x4B);
  // Continuation equals one pass.
  EXPECT_EQ(detail::crc16_ccitt_false(msg + 4, 5, detail::crc16_ccitt_false(msg, 4)), 0x29B1);
}

TEST(CanProtocolLayout, FdCommandMatchesHandWrittenBytes) {
  CanFrame f{};
  ASSERT_EQ(encode_command(example_command(), f), Status::ok);
  EXPECT_EQ(f.id, 0x100u);
  EXPECT_EQ(f.flags, kCanFlagFd | kCanFlagBrs);
  // docs/can-protocol.md 4.1: magic, version, flags, status request, seq LE, six int16 LE, CRC LE.
  expect_payload(f, {0x50, 0x01, 0x01, 0x04, 0x34, 0x12, 0xE8, 0x03, 0x18, 0xFC,
                     0xFF, 0x7F, 0x01, 0x80, 0x00, 0x00, 0x00, 0x01, 0x7D, 0xD0});
  StrutCommand back{};
  ASSERT_EQ(decode_command(f, back), DecodeStatus::ok);
  EXPECT_TRUE(same(back, example_command()));
}

TEST(CanProtocolLayout, SafeCommandMatchesHandWrittenBytes) {
  CanFrame f{};
  ASSERT_EQ(encode_command(make_safe_command(7, kStatusRequestAll, true), f), Status::ok);
  expect_payload(
      f, {0x50, 0x01, 0x02, 0x3F, 0x07, 0x00, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x06, 0x8D});
}

TEST(CanProtocolLayout, ClassicPairMatchesHandWrittenBytes) {
  CanFrame a{};
  CanFrame b{};
  ASSERT_EQ(encode_command_classic(example_command(), a, b), Status::ok);
  EXPECT_EQ(a.id, 0x101u);
  EXPECT_EQ(b.id, 0x102u);
  EXPECT_EQ(a.flags, 0);
  EXPECT_EQ(b.flags, 0);
  expect_payload(
      a, {0x34, 0x11, 0xE8, 0x03, 0x18, 0xFC, 0xFF, 0x7F});  // seq low, ver|enable, struts 0..2
  expect_payload(
      b, {0x34, 0x12, 0x01, 0x80, 0x00, 0x00, 0x00, 0x01});  // seq low, ver|poll 2, struts 3..5
}

TEST(CanProtocolLayout, StatusAndEmergencyMatchHandWrittenBytes) {
  AmplifierStatus s;
  s.index = 2;
  s.state = AmplifierState::enabled;
  s.measured_current = -1234;
  s.last_sequence = 0x1234;
  s.heartbeat = 0x7F;
  CanFrame f{};
  ASSERT_EQ(encode_status(s, f), Status::ok);
  EXPECT_EQ(f.id, 0x182u);
  EXPECT_EQ(f.flags, kCanFlagFd | kCanFlagBrs);
  expect_payload(f, {0x11, 0x00, 0x2E, 0xFB, 0x34, 0x12, 0x7F, 0x22});

  AmplifierStatus t;
  t.index = 5;
  t.state = AmplifierState::faulted;
  t.faults = kFaultOvercurrent | kWarningBadCommand;
  t.last_sequence = 0xFFFF;
  ASSERT_EQ(encode_status(t, f, FrameFormat::classic), Status::ok);
  EXPECT_EQ(f.id, 0x185u);
  EXPECT_EQ(f.flags, 0);
  expect_payload(f, {0x12, 0x21, 0x00, 0x00, 0xFF, 0xFF, 0x00, 0x1D});

  EmergencyStop e;
  e.source = static_cast<EmergencySource>(static_cast<int>(EmergencySource::amplifier0) + 3);
  e.reason = EmergencyReason::amplifier_fault;
  e.faults = kFaultOvercurrent;
  e.sequence = 0x0102;
  e.repeat = 2;
  ASSERT_EQ(encode_emergency(e, f), Status::ok);
  EXPECT_EQ(f.id, 0x080u);
  expect_payload(f, {0x14, 0x03, 0x01, 0x00, 0x02, 0x01, 0x02, 0x89});
}

// ---------------------------------------------------------------------------------------------
// Round trips
// ---------------------------------------------------------------------------------------------

TEST(CanProtocolRoundTrip, RandomFdCommands) {
  std::mt19937 rng(20240601u);
  std::uniform_int_distribution<int> dac(-32767, 32767);
  std::uniform_int_distribution<int> u16(0, 65535);
  std::uniform_int_distribution<int> mask(0, 63);
  for (int k = 0; k < 5000; ++k) {
    StrutCommand c;
    c.sequence = static_cast<std::uint16_t>(u16(rng));
    c.status_request = static_cast<std::uint8_t>(mask(rng));
    const int mode = k % 3;  // enabled / safe / safe + clear fault
    c.flags = mode == 0 ? kCommandEnable : (mode == 2 ? kCommandClearFault : std::uint8_t{0});
    for (auto& v : c.dac) v = mode == 0 ? static_cast<std::int16_t>(dac(rng)) : std::int16_t{0};
    CanFrame f{};
    ASSERT_EQ(encode_command(c, f), Status::ok);
    ASSERT_TRUE(can_frame_valid(f));
    StrutCommand back{};
    ASSERT_EQ(decode_command(f, back), DecodeStatus::ok);
    ASSERT_TRUE(same(back, c)) << "k=" << k;
  }
}

TEST(CanProtocolRoundTrip, RandomClassicPairsThroughTheLatch) {
  std::mt19937 rng(7u);
  std::uniform_int_distribution<int> dac(-32767, 32767);
  std::uniform_int_distribution<int> u16(0, 65535);
  std::uniform_int_distribution<int> poll(-1, 5);
  ClassicCommandLatch latch;
  for (int k = 0; k < 3000; ++k) {
    StrutCommand c;
    c.sequence = static_cast<std::uint16_t>(u16(rng));
    const int p = poll(rng);
    c.status_request = p < 0 ? std::uint8_t{0} : static_cast<std::uint8_t>(1u << p);
    c.flags = kCommandEnable;
    for (auto& v : c.dac) v = static_cast<std::int16_t>(dac(rng));
    CanFrame a{};
    CanFrame b{};
    ASSERT_EQ(encode_command_classic(c, a, b), Status::ok);
    StrutCommand out{};
    bool latched = true;
    ASSERT_EQ(latch.push(a, out, latched), DecodeStatus::ok);
    EXPECT_FALSE(latched);
    EXPECT_TRUE(latch.pending());
    ASSERT_EQ(latch.push(b, out, latched), DecodeStatus::ok);
    ASSERT_TRUE(latched);
    StrutCommand expect = c;
    expect.sequence = static_cast<std::uint16_t>(c.sequence & 0xFF);  // classic carries 8 bits
    ASSERT_TRUE(same(out, expect)) << "k=" << k;
    EXPECT_FALSE(latch.pending());
  }
}

TEST(CanProtocolRoundTrip, RandomStatusAndEmergency) {
  std::mt19937 rng(99u);
  std::uniform_int_distribution<int> cur(-32767, 32767);
  std::uniform_int_distribution<int> u16(0, 65535);
  std::uniform_int_distribution<int> u8(0, 255);
  std::uniform_int_distribution<int> idx(0, 5);
  std::uniform_int_distribution<int> faults(1, 0x7F);
  for (int k = 0; k < 3000; ++k) {
    AmplifierStatus s;
    s.index = static_cast<std::uint8_t>(idx(rng));
    s.state = static_cast<AmplifierState>(k % 3);
    s.faults = s.state == AmplifierState::faulted
                   ? static_cast<std::uint8_t>(faults(rng) | kFaultCommandTimeout)
                   : static_cast<std::uint8_t>(((k & 1) ? kWarningBadCommand : 0) |
                                               ((k & 4) ? kWarningDerating : 0));
    s.measured_current = static_cast<std::int16_t>(cur(rng));
    s.last_sequence = static_cast<std::uint16_t>(u16(rng));
    s.heartbeat = static_cast<std::uint8_t>(u8(rng));
    CanFrame f{};
    ASSERT_EQ(encode_status(s, f, (k & 2) ? FrameFormat::fd : FrameFormat::classic), Status::ok);
    ASSERT_TRUE(can_frame_valid(f));
    AmplifierStatus back{};
    ASSERT_EQ(decode_status(f, back), DecodeStatus::ok);
    ASSERT_TRUE(same(back, s)) << "k=" << k;

    EmergencyStop e;
    const int src = k % 8;  // 0..6 controller / amplifiers, 7 -> operator (15)
    e.source = static_cast<EmergencySource>(src == 7 ? 15 : src);
    e.reason = static_cast<EmergencyReason>(1 + k % 5);
    e.faults = static_cast<std::uint8_t>(u8(rng) & kFaultKnownMask);
    e.sequence = static_cast<std::uint16_t>(u16(rng));
    e.repeat = static_cast<std::uint8_t>(u8(rng));
    ASSERT_EQ(encode_emergency(e, f), Status::ok);
    EmergencyStop eb{};
    ASSERT_EQ(decode_emergency(f, eb), DecodeStatus::ok);
    ASSERT_TRUE(same(eb, e)) << "k=" << k;
  }
}

// ---------------------------------------------------------------------------------------------
// Rejection of malformed frames (and the output stays untouched)
// ---------------------------------------------------------------------------------------------

class CommandRejection : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_EQ(encode_command(example_command(), good_), Status::ok);
    sentinel_ = make_safe_command(0xBEEF, 0x15);
  }
  void expect_rejected(const CanFrame& f, DecodeStatus why) {
    StrutCommand out = sentinel_;
    EXPECT_EQ(decode_command(f, out), why) << to_string(decode_command(f, out));
    EXPECT_TRUE(same(out, sentinel_)) << "a rejected frame must not change the output";
  }
  CanFrame good_{};
  StrutCommand sentinel_{};
};

TEST_F(CommandRejection, WrongIdentifier) {
  CanFrame f = good_;
  f.id = 0x101;
  expect_rejected(f, DecodeStatus::wrong_id);
  f = good_;
  f.flags |= kCanFlagExtended;  // 29-bit 0x100 is a different identifier
  expect_rejected(f, DecodeStatus::wrong_id);
}

TEST_F(CommandRejection, WrongFormat) {
  CanFrame f = good_;
  f.flags = 0;  // classic frame cannot carry it
  expect_rejected(f, DecodeStatus::wrong_format);
  f = good_;
  f.flags |= kCanFlagRtr;
  expect_rejected(f, DecodeStatus::wrong_format);
}

TEST_F(CommandRejection, WrongLength) {
  for (int len : {0, 8, 16, 19, 21, 24, 64}) {
    CanFrame f = good_;
    f.len = static_cast<std::uint8_t>(len);
    expect_rejected(f, DecodeStatus::wrong_length);
  }
}

TEST_F(CommandRejection, BadMagicAndVersion) {
  CanFrame f = good_;
  f.data[0] = 0x51;
  expect_rejected(f, DecodeStatus::bad_magic);
  f = good_;
  f.data[1] = 2;
  expect_rejected(f, DecodeStatus::bad_version);
}

TEST_F(CommandRejection, EverySingleBitFlipIsCaught) {
  int caught = 0;
  for (int byte = 0; byte < 20; ++byte) {
    for (int bit = 0; bit < 8; ++bit) {
      CanFrame f = good_;
      f.data[byte] = static_cast<std::uint8_t>(f.data[byte] ^ (1u << bit));
      StrutCommand out = sentinel_;
      const DecodeStatus st = decode_command(f, out);
      EXPECT_NE(st, DecodeStatus::ok) << "byte " << byte << " bit " << bit;
      if (byte >= 2) {
        EXPECT_EQ(st, DecodeStatus::bad_checksum) << "byte " << byte << " bit " << bit;
      }
      EXPECT_TRUE(same(out, sentinel_));
      caught += st != DecodeStatus::ok;
    }
  }
  EXPECT_EQ(caught, 160);
}

TEST_F(CommandRejection, ChecksumCoversTheIdentifier) {
  // Same payload as the classic id 0x101 would fail even if it were an FD frame of 20 bytes; check
  // directly: the CRC over id 0x100 differs from the CRC over another id.
  EXPECT_NE(detail::command_crc(0x100, good_.data.data(), 18),
            detail::command_crc(0x101, good_.data.data(), 18));
}

TEST_F(CommandRejection, ReservedBits) {
  for (int flags : {0x04, 0x80}) {
    CanFrame f = good_;
    f.data[2] = static_cast<std::uint8_t>(f.data[2] | flags);
    reseal_command(f);
    expect_rejected(f, DecodeStatus::reserved_bits_set);
  }
  CanFrame f = good_;
  f.data[3] = 0x40;  // status request for a seventh amplifier
  reseal_command(f);
  expect_rejected(f, DecodeStatus::reserved_bits_set);
}

TEST_F(CommandRejection, OutOfRangeFields) {
  CanFrame f = good_;
  detail::put_i16le(&f.data[6 + 2 * 4], -32768);  // strut 4
  reseal_command(f);
  expect_rejected(f, DecodeStatus::out_of_range);

  f = good_;
  f.data[2] = 0;  // safe command ...
  reseal_command(f);
  expect_rejected(f, DecodeStatus::out_of_range);  // ... with nonzero counts

  f = good_;
  f.data[2] = kCommandEnable | kCommandClearFault;  // clear only while disabled
  reseal_command(f);
  expect_rejected(f, DecodeStatus::out_of_range);
}

TEST(CanProtocolEncode, RejectsBrokenCommandsAndLeavesOutput) {
  CanFrame keep{};
  keep.id = 0x7FF;
  keep.len = 3;
  auto check = [&](const StrutCommand& c) {
    CanFrame f = keep;
    EXPECT_EQ(encode_command(c, f), Status::out_of_range);
    EXPECT_EQ(f.id, keep.id);
    EXPECT_EQ(f.len, keep.len);
    CanFrame a = keep;
    CanFrame b = keep;
    EXPECT_EQ(encode_command_classic(c, a, b), Status::out_of_range);
    EXPECT_EQ(a.id, keep.id);
    EXPECT_EQ(b.id, keep.id);
  };
  StrutCommand c = example_command();
  c.dac[5] = -32768;
  check(c);
  c = example_command();
  c.flags = 0x08;
  check(c);
  c = example_command();
  c.status_request = 0x40;
  check(c);
  c = make_safe_command(1);
  c.dac[0] = 1;
  check(c);
  c = example_command();
  c.flags = kCommandEnable | kCommandClearFault;
  check(c);
  // Classic only: more than one status request bit does not fit the 4-bit poll field.
  c = example_command();
  c.status_request = 0x03;
  CanFrame a{};
  CanFrame b{};
  EXPECT_EQ(encode_command_classic(c, a, b), Status::out_of_range);
  CanFrame f{};
  EXPECT_EQ(encode_command(c, f), Status::ok);
}

TEST(CanProtocolClassicLatch, LatchRule) {
  StrutCommand c = example_command();
  CanFrame a1{}, b1{}, a2{}, b2{};
  ASSERT_EQ(encode_command_classic(c, a1, b1), Status::ok);
  c.sequence = 0x1235;
  c.dac[0] = 5;
  c.dac[5] = -5;
  ASSERT_EQ(encode_command_classic(c, a2, b2), Status::ok);

  ClassicCommandLatch latch;
  const StrutCommand sentinel = make_safe_command(0xAAAA);
  StrutCommand out = sentinel;
  bool latched = true;
  // B alone: nothing to latch.
  EXPECT_EQ(latch.push(b1, out, latched), DecodeStatus::unmatched_half);
  EXPECT_FALSE(latched);
  // A of cycle 1 then B of cycle 2: sequences differ, nothing applied.
  EXPECT_EQ(latch.push(a1, out, latched), DecodeStatus::ok);
  EXPECT_EQ(latch.push(b2, out, latched), DecodeStatus::unmatched_half);
  EXPECT_FALSE(latched);
  EXPECT_TRUE(same(out, sentinel));
  // The failed B consumed the pending A: B1 now no longer matches.
  EXPECT_EQ(latch.push(b1, out, latched), DecodeStatus::unmatched_half);
  // A newer A replaces an older one; the matching B latches the newer values for all six.
  EXPECT_EQ(latch.push(a1, out, latched), DecodeStatus::ok);
  EXPECT_EQ(latch.push(a2, out, latched), DecodeStatus::ok);
  EXPECT_EQ(latch.push(b2, out, latched), DecodeStatus::ok);
  ASSERT_TRUE(latched);
  EXPECT_EQ(out.sequence, 0x35);
  EXPECT_EQ(out.dac[0], 5);
  EXPECT_EQ(out.dac[5], -5);
  EXPECT_EQ(out.status_request, 0x04);
  // A malformed frame between A and B drops the pending A.
  out = sentinel;
  EXPECT_EQ(latch.push(a1, out, latched), DecodeStatus::ok);
  CanFrame bad = b1;
  bad.len = 7;
  EXPECT_EQ(latch.push(bad, out, latched), DecodeStatus::wrong_length);
  EXPECT_FALSE(latch.pending());
  EXPECT_EQ(latch.push(b1, out, latched), DecodeStatus::unmatched_half);
  EXPECT_TRUE(same(out, sentinel));
  // reset() forgets a pending A.
  EXPECT_EQ(latch.push(a1, out, latched), DecodeStatus::ok);
  latch.reset();
  EXPECT_EQ(latch.push(b1, out, latched), DecodeStatus::unmatched_half);
}

TEST(CanProtocolClassicLatch, RejectsMalformedHalves) {
  CanFrame a{}, b{};
  ASSERT_EQ(encode_command_classic(example_command(), a, b), Status::ok);
  ClassicCommandLatch latch;
  StrutCommand out{};
  bool latched = false;
  CanFrame f = a;
  f.id = 0x103;
  EXPECT_EQ(latch.push(f, out, latched), DecodeStatus::wrong_id);
  f = a;
  f.flags = kCanFlagFd;
  EXPECT_EQ(latch.push(f, out, latched), DecodeStatus::wrong_format);
  f = a;
  f.data[1] = 0x21;  // version 2
  EXPECT_EQ(latch.push(f, out, latched), DecodeStatus::bad_version);
  f = a;
  f.data[1] = 0x15;  // reserved flag bit 2
  EXPECT_EQ(latch.push(f, out, latched), DecodeStatus::reserved_bits_set);
  f = a;
  detail::put_i16le(&f.data[4], -32768);
  EXPECT_EQ(latch.push(f, out, latched), DecodeStatus::out_of_range);
  for (std::uint8_t poll = 6; poll < 15; ++poll) {
    f = b;
    f.data[1] = static_cast<std::uint8_t>(0x10 | poll);
    ASSERT_EQ(latch.push(a, out, latched), DecodeStatus::ok);
    EXPECT_EQ(latch.push(f, out, latched), DecodeStatus::out_of_range) << int(poll);
    EXPECT_FALSE(latched);
  }
  // A safe part A (enable clear, zero counts) with nonzero part B counts contradicts itself.
  CanFrame sa{}, sb{};
  ASSERT_EQ(encode_command_classic(make_safe_command(0x34), sa, sb), Status::ok);
  ASSERT_EQ(latch.push(sa, out, latched), DecodeStatus::ok);
  EXPECT_EQ(latch.push(b, out, latched), DecodeStatus::out_of_range);
  EXPECT_FALSE(latched);
}

TEST(CanProtocolStatusRejection, EveryKind) {
  AmplifierStatus s;
  s.index = 3;
  s.state = AmplifierState::enabled;
  s.measured_current = 321;
  s.last_sequence = 77;
  s.heartbeat = 9;
  CanFrame good{};
  ASSERT_EQ(encode_status(s, good), Status::ok);
  AmplifierStatus sentinel;
  sentinel.heartbeat = 0xEE;
  auto expect = [&](const CanFrame& f, DecodeStatus why) {
    AmplifierStatus out = sentinel;
    EXPECT_EQ(decode_status(f, out), why);
    EXPECT_TRUE(same(out, sentinel));
  };
  CanFrame f = good;
  f.id = 0x186;
  expect(f, DecodeStatus::wrong_id);
  f.id = 0x17F;
  expect(f, DecodeStatus::wrong_id);
  f = good;
  f.flags |= kCanFlagExtended;
  expect(f, DecodeStatus::wrong_id);
  f = good;
  f.flags = kCanFlagRtr;
  expect(f, DecodeStatus::wrong_format);
  f = good;
  f.len = 7;
  expect(f, DecodeStatus::wrong_length);
  f = good;
  f.data[0] = 0x21;
  reseal_short(f);
  expect(f, DecodeStatus::bad_version);
  f = good;
  f.data[6] ^= 0x01;
  expect(f, DecodeStatus::bad_checksum);
  f = good;
  f.id = 0x184;  // same bytes under another amplifier's id: the CRC covers the id
  expect(f, DecodeStatus::bad_checksum);
  f = good;
  f.data[1] = 0x80;  // bit 7 (bit 6 is the derating warning, section 4.3)
  reseal_short(f);
  expect(f, DecodeStatus::reserved_bits_set);
  f = good;
  f.data[0] = 0x13;  // state 3
  reseal_short(f);
  expect(f, DecodeStatus::out_of_range);
  f = good;
  f.data[0] = 0x12;  // faulted without a latching fault
  reseal_short(f);
  expect(f, DecodeStatus::out_of_range);
  f = good;
  f.data[1] = kFaultSupply;  // latching fault while claiming enabled
  reseal_short(f);
  expect(f, DecodeStatus::out_of_range);
  f = good;
  detail::put_i16le(&f.data[2], -32768);
  reseal_short(f);
  expect(f, DecodeStatus::out_of_range);

  // Encoder side: the same invariants.
  CanFrame keep = good;
  AmplifierStatus bad = s;
  bad.index = 6;
  EXPECT_EQ(encode_status(bad, keep), Status::out_of_range);
  bad = s;
  bad.faults = kFaultOvertemperature;  // but state enabled
  EXPECT_EQ(encode_status(bad, keep), Status::out_of_range);
  bad = s;
  bad.state = AmplifierState::faulted;  // without a fault bit
  EXPECT_EQ(encode_status(bad, keep), Status::out_of_range);
  bad = s;
  bad.measured_current = -32768;
  EXPECT_EQ(encode_status(bad, keep), Status::out_of_range);
  EXPECT_EQ(keep.id, good.id);
  EXPECT_EQ(keep.data, good.data);
}

TEST(CanProtocolEmergencyRejection, EveryKind) {
  EmergencyStop e;
  e.source = EmergencySource::controller;
  e.reason = EmergencyReason::controller_fault;
  e.sequence = 4242;
  CanFrame good{};
  ASSERT_EQ(encode_emergency(e, good, FrameFormat::classic), Status::ok);
  EmergencyStop sentinel;
  sentinel.repeat = 0x55;
  auto expect = [&](const CanFrame& f, DecodeStatus why) {
    EmergencyStop out = sentinel;
    EXPECT_EQ(decode_emergency(f, out), why);
    EXPECT_TRUE(same(out, sentinel));
  };
  CanFrame f = good;
  f.id = 0x081;
  expect(f, DecodeStatus::wrong_id);
  f = good;
  f.len = 5;
  expect(f, DecodeStatus::wrong_length);
  f = good;
  f.data[0] = 0x00;  // version 0
  reseal_short(f);
  expect(f, DecodeStatus::bad_version);
  f = good;
  f.data[4] ^= 0x80;
  expect(f, DecodeStatus::bad_checksum);
  f = good;
  f.data[3] = 1;
  reseal_short(f);
  expect(f, DecodeStatus::reserved_bits_set);
  for (int src : {7, 8, 14}) {
    f = good;
    f.data[0] = static_cast<std::uint8_t>(0x10 | src);
    reseal_short(f);
    expect(f, DecodeStatus::out_of_range);
  }
  for (int why : {0, 6, 255}) {
    f = good;
    f.data[1] = static_cast<std::uint8_t>(why);
    reseal_short(f);
    expect(f, DecodeStatus::out_of_range);
  }
  CanFrame keep = good;
  EmergencyStop bad = e;
  bad.reason = static_cast<EmergencyReason>(9);
  EXPECT_EQ(encode_emergency(bad, keep), Status::out_of_range);
  bad = e;
  bad.source = static_cast<EmergencySource>(7);
  EXPECT_EQ(encode_emergency(bad, keep), Status::out_of_range);
  EXPECT_EQ(keep.data, good.data);
}

// ---------------------------------------------------------------------------------------------
// Frames, dispatch, polling
// ---------------------------------------------------------------------------------------------

TEST(CanFrame, StructuralValidity) {
  const std::vector<std::size_t> legal = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};
  for (std::size_t n = 0; n <= 70; ++n) {
    const bool expect = std::find(legal.begin(), legal.end(), n) != legal.end();
    EXPECT_EQ(can_fd_length_valid(n), expect) << n;
  }
  EXPECT_EQ(can_fd_round_up_length(9), 12u);
  EXPECT_EQ(can_fd_round_up_length(18), 20u);
  EXPECT_EQ(can_fd_round_up_length(33), 48u);
  EXPECT_EQ(can_fd_round_up_length(64), 64u);
  EXPECT_EQ(can_fd_round_up_length(65), 0u);

  EXPECT_TRUE(can_frame_valid(frame_of(0x7FF, 0, {1, 2, 3})));
  EXPECT_FALSE(can_frame_valid(frame_of(0x800, 0, {1})));  // 12-bit id without EFF
  EXPECT_TRUE(can_frame_valid(frame_of(0x1FFFFFFF, kCanFlagExtended, {})));
  EXPECT_FALSE(can_frame_valid(frame_of(0x20000000, kCanFlagExtended, {})));
  CanFrame f = frame_of(0x10, 0, {});
  f.len = 9;
  EXPECT_FALSE(can_frame_valid(f));  // classic > 8
  f.flags = kCanFlagFd;
  EXPECT_FALSE(can_frame_valid(f));  // 9 is no FD length
  f.len = 12;
  EXPECT_TRUE(can_frame_valid(f));
  f.flags = kCanFlagFd | kCanFlagRtr;
  EXPECT_FALSE(can_frame_valid(f));  // no remote frames in FD
  f = frame_of(0x10, kCanFlagBrs, {1});
  EXPECT_FALSE(can_frame_valid(f));  // BRS needs FD
  f.flags = 0x40;
  EXPECT_FALSE(can_frame_valid(f));  // unknown flag
}

// Found by fuzz/fuzz_can_command: every decoder must reject a frame whose flags no CAN
// controller produces (BRS/ESI on a classic frame, unknown flag bits), even with a good CRC.
TEST(CanProtocolDecode, RejectsFlagsNoControllerProduces) {
  StrutCommand out = example_command();
  CanFrame fd{};
  ASSERT_EQ(encode_command(example_command(), fd), Status::ok);
  fd.flags = static_cast<std::uint8_t>(fd.flags | 0x20);  // unknown flag bit
  EXPECT_EQ(decode_command(fd, out), DecodeStatus::wrong_format);
  CanFrame a{}, b{};
  ASSERT_EQ(encode_command_classic(example_command(), a, b), Status::ok);
  ClassicCommandLatch latch;
  bool latched = false;
  CanFrame bad_a = a;
  bad_a.flags = kCanFlagBrs;  // BRS on a classic frame
  EXPECT_EQ(latch.push(bad_a, out, latched), DecodeStatus::wrong_format);
  EXPECT_FALSE(latch.pending());
  ASSERT_EQ(latch.push(a, out, latched), DecodeStatus::ok);
  CanFrame bad_b = b;
  bad_b.flags = kCanFlagEsi;
  EXPECT_EQ(latch.push(bad_b, out, latched), DecodeStatus::wrong_format);
  EXPECT_FALSE(latched);
  EXPECT_FALSE(latch.pending()) << "a rejected half discards the buffered part A";
  AmplifierStatus s{};
  s.index = 2;
  CanFrame st{};
  ASSERT_EQ(encode_status(s, st, FrameFormat::classic), Status::ok);
  st.flags = kCanFlagEsi;
  AmplifierStatus s_out{};
  EXPECT_EQ(decode_status(st, s_out), DecodeStatus::wrong_format);
  EmergencyStop e{};
  CanFrame em{};
  ASSERT_EQ(encode_emergency(e, em, FrameFormat::fd), Status::ok);
  em.flags = static_cast<std::uint8_t>(em.flags | 0x80);
  EmergencyStop e_out{};
  EXPECT_EQ(decode_emergency(em, e_out), DecodeStatus::wrong_format);
}

TEST(CanProtocolDispatch, MessageKind) {
  EXPECT_EQ(message_kind(frame_of(0x080, 0, {})), MessageKind::emergency);
  EXPECT_EQ(message_kind(frame_of(0x100, kCanFlagFd, {})), MessageKind::command);
  EXPECT_EQ(message_kind(frame_of(0x101, 0, {})), MessageKind::command_classic_a);
  EXPECT_EQ(message_kind(frame_of(0x102, 0, {})), MessageKind::command_classic_b);
  for (std::uint32_t i = 0; i < 6; ++i)
    EXPECT_EQ(message_kind(frame_of(0x180 + i, 0, {})), MessageKind::status);
  EXPECT_EQ(message_kind(frame_of(0x186, 0, {})), MessageKind::unknown);
  for (std::uint32_t i = 0; i < 6; ++i)
    EXPECT_EQ(message_kind(frame_of(0x190 + i, 0, {})), MessageKind::thermal);
  EXPECT_EQ(message_kind(frame_of(0x196, 0, {})), MessageKind::unknown);
  EXPECT_EQ(message_kind(frame_of(0x18F, 0, {})), MessageKind::unknown);
  EXPECT_EQ(message_kind(frame_of(0x100, kCanFlagFd | kCanFlagExtended, {})), MessageKind::unknown);
}

TEST(CanProtocolPolling, RoundRobinCoversEveryAmplifier) {
  EXPECT_EQ(round_robin_status_request(0), 0x01);
  EXPECT_EQ(round_robin_status_request(5), 0x20);
  EXPECT_EQ(round_robin_status_request(6), 0x01);
  EXPECT_EQ(round_robin_status_request(0, 2), 0x03);
  EXPECT_EQ(round_robin_status_request(1, 2), 0x0C);
  EXPECT_EQ(round_robin_status_request(2, 2), 0x30);
  EXPECT_EQ(round_robin_status_request(3, 2), 0x03);
  EXPECT_EQ(round_robin_status_request(123, 6), 0x3F);
  EXPECT_EQ(round_robin_status_request(123, 0), 0x00);
  for (int per = 1; per <= 6; ++per) {
    // Over 6 consecutive cycles every amplifier is asked exactly `per` times.
    int count[6] = {};
    for (std::uint64_t cyc = 1000; cyc < 1006; ++cyc) {
      const std::uint8_t m = round_robin_status_request(cyc, per);
      int bits = 0;
      for (int i = 0; i < 6; ++i) {
        if (m & (1u << i)) {
          ++count[i];
          ++bits;
        }
      }
      EXPECT_EQ(bits, per);
    }
    for (int c : count) EXPECT_EQ(c, per) << "per=" << per;
  }
}

// ---------------------------------------------------------------------------------------------
// Scaling
// ---------------------------------------------------------------------------------------------

TEST(CanProtocolScaling, CountsVoltsAmps) {
  const CanProtocolParams p;
  // Full scale: 32767 counts = 10 V = 10 V x 0.25 A/V = 2.5 A (docs/rig-model.md).
  EXPECT_DOUBLE_EQ(volts_from_counts(32767), 10.0);
  EXPECT_DOUBLE_EQ(amps_from_counts(32767), 2.5);
  EXPECT_DOUBLE_EQ(amps_from_counts(-32767), -2.5);
  EXPECT_DOUBLE_EQ(amps_per_count(p), 2.5 / 32767.0);
  EXPECT_DOUBLE_EQ(percent_from_counts(-16384), -100.0 * 16384 / 32767);
  std::int16_t c = 99;
  EXPECT_EQ(counts_from_amps(1.0, c), Status::ok);
  EXPECT_EQ(c, 13107);  // 1.0 / (2.5/32767) = 13106.8
  EXPECT_EQ(counts_from_amps(-0.5, c), Status::ok);
  EXPECT_EQ(c, -6553);  // -6553.4
  EXPECT_EQ(counts_from_volts(2.0, c), Status::ok);
  EXPECT_EQ(c, 6553);  // 2 V = 0.5 A
  EXPECT_EQ(counts_from_amps(3.0, c), Status::saturated);
  EXPECT_EQ(c, 32767);
  EXPECT_EQ(counts_from_amps(-1e9, c), Status::saturated);
  EXPECT_EQ(c, -32767);  // never -32768
  c = 42;
  EXPECT_EQ(counts_from_amps(std::nan(""), c), Status::non_finite_input);
  EXPECT_EQ(c, 42);
  EXPECT_EQ(counts_from_volts(INFINITY, c), Status::non_finite_input);
  EXPECT_EQ(c, 42);
  // Round trip within half a count for every count.
  for (int k = -32767; k <= 32767; k += 97) {
    std::int16_t back = 0;
    ASSERT_EQ(counts_from_amps(amps_from_counts(static_cast<std::int16_t>(k)), back), Status::ok);
    ASSERT_EQ(back, k);
  }
}

// ---------------------------------------------------------------------------------------------
// Thermal status (section 4.6) and the derating warning bit of the status (4.3)
// ---------------------------------------------------------------------------------------------

bool same(const ThermalStatus& a, const ThermalStatus& b) {
  return a.index == b.index && a.flags == b.flags && a.winding_centi_c == b.winding_centi_c &&
         a.housing_centi_c == b.housing_centi_c && a.current_limit == b.current_limit;
}

TEST(CanProtocolThermal, MatchesHandWrittenBytes) {
  // docs/can-protocol.md 4.5: thermal status of amplifier 2, warning, winding 87.65 C, housing
  // 61.20 C, full current: 192 [8] 11 3D 22 E8 17 FF 7F C5.
  ThermalStatus t;
  t.index = 2;
  t.flags = kThermalWarning;
  t.winding_centi_c = 8765;
  t.housing_centi_c = 6120;
  t.current_limit = 32767;
  CanFrame f{};
  ASSERT_EQ(encode_thermal(t, f), Status::ok);
  EXPECT_EQ(f.id, 0x192u);
  EXPECT_EQ(f.flags, kCanFlagFd | kCanFlagBrs);
  expect_payload(f, {0x11, 0x3D, 0x22, 0xE8, 0x17, 0xFF, 0x7F, 0xC5});
  ThermalStatus back{};
  ASSERT_EQ(decode_thermal(f, back), DecodeStatus::ok);
  EXPECT_TRUE(same(back, t));
  EXPECT_DOUBLE_EQ(celsius_from_centi(back.winding_centi_c), 87.65);
  // Amplifier 1 derating at 110 C (limit 16383 counts = 1.25 A), classic:
  // 191 [8] 13 F8 2A 4C 1D FF 3F 39.
  t.index = 1;
  t.flags = kThermalWarning | kThermalDerating;
  t.winding_centi_c = 11000;
  t.housing_centi_c = 7500;
  t.current_limit = 16383;
  ASSERT_EQ(encode_thermal(t, f, FrameFormat::classic), Status::ok);
  EXPECT_EQ(f.id, 0x191u);
  EXPECT_EQ(f.flags, 0);
  expect_payload(f, {0x13, 0xF8, 0x2A, 0x4C, 0x1D, 0xFF, 0x3F, 0x39});
  ASSERT_EQ(decode_thermal(f, back), DecodeStatus::ok);
  EXPECT_TRUE(same(back, t));
  // The status of a derating amplifier: bit 6 of the fault byte, not a fault (state enabled):
  // 182 [8] 11 40 FF 3F 34 12 7F A5.
  AmplifierStatus s;
  s.index = 2;
  s.state = AmplifierState::enabled;
  s.faults = kWarningDerating;
  s.measured_current = 16383;
  s.last_sequence = 0x1234;
  s.heartbeat = 127;
  ASSERT_EQ(encode_status(s, f), Status::ok);
  expect_payload(f, {0x11, 0x40, 0xFF, 0x3F, 0x34, 0x12, 0x7F, 0xA5});
  AmplifierStatus sb{};
  ASSERT_EQ(decode_status(f, sb), DecodeStatus::ok);
  EXPECT_TRUE(same(sb, s));
}

TEST(CanProtocolThermal, RandomRoundTripsAndEverySingleBitFlipIsCaught) {
  std::mt19937_64 rng(11);
  std::uniform_int_distribution<int> temp(kCentiCelsiusMin, 32767), limit(0, 32767), idx(0, 5),
      fl(0, 7);
  for (int n = 0; n < 2000; ++n) {
    ThermalStatus t;
    t.index = static_cast<std::uint8_t>(idx(rng));
    t.winding_centi_c = static_cast<std::int16_t>(temp(rng));
    t.housing_centi_c = static_cast<std::int16_t>(temp(rng));
    t.current_limit = static_cast<std::int16_t>(n % 3 == 0 ? 32767 : limit(rng));
    t.flags = static_cast<std::uint8_t>((fl(rng) & ~kThermalDerating) |
                                        (t.current_limit < 32767 ? kThermalDerating : 0));
    const FrameFormat fmt = n % 2 ? FrameFormat::fd : FrameFormat::classic;
    CanFrame f{};
    ASSERT_EQ(encode_thermal(t, f, fmt), Status::ok);
    EXPECT_EQ(message_kind(f), MessageKind::thermal);
    ThermalStatus back{};
    ASSERT_EQ(decode_thermal(f, back), DecodeStatus::ok);
    ASSERT_TRUE(same(back, t));
    for (int bit = 0; bit < 64; ++bit) {
      CanFrame g = f;
      g.data[static_cast<std::size_t>(bit / 8)] ^= static_cast<std::uint8_t>(1u << (bit % 8));
      ThermalStatus sentinel{};
      sentinel.index = 0xEE;
      ThermalStatus out = sentinel;
      EXPECT_NE(decode_thermal(g, out), DecodeStatus::ok) << "bit " << bit;
      EXPECT_TRUE(same(out, sentinel));
    }
  }
}

TEST(CanProtocolThermal, RejectionOfEveryKindLeavesTheOutput) {
  ThermalStatus t;
  t.index = 4;
  t.winding_centi_c = 4000;
  t.housing_centi_c = 3000;
  CanFrame good{};
  ASSERT_EQ(encode_thermal(t, good), Status::ok);
  ThermalStatus sentinel;
  sentinel.index = 0xEE;
  sentinel.current_limit = -5;
  auto expect = [&](const CanFrame& f, DecodeStatus why) {
    ThermalStatus out = sentinel;
    EXPECT_EQ(decode_thermal(f, out), why);
    EXPECT_TRUE(same(out, sentinel));
  };
  CanFrame f = good;
  f.id = 0x196;
  expect(f, DecodeStatus::wrong_id);
  f = good;
  f.id = 0x18F;
  expect(f, DecodeStatus::wrong_id);
  f = good;
  f.flags = kCanFlagFd | kCanFlagBrs | kCanFlagExtended;
  expect(f, DecodeStatus::wrong_id);
  f = good;
  f.flags = kCanFlagRtr;
  expect(f, DecodeStatus::wrong_format);
  f = good;
  f.len = 7;
  expect(f, DecodeStatus::wrong_length);
  f = good;
  f.data[0] = 0x20;  // version 2
  reseal_short(f);
  expect(f, DecodeStatus::bad_version);
  f = good;
  f.data[3] ^= 0x01;
  expect(f, DecodeStatus::bad_checksum);
  f = good;
  f.id = 0x193;  // same bytes under another amplifier's id
  expect(f, DecodeStatus::bad_checksum);
  f = good;
  f.data[0] = 0x18;  // reserved flag bit 3
  reseal_short(f);
  expect(f, DecodeStatus::reserved_bits_set);
  f = good;
  f.data[0] = 0x12;  // derating flag with the full current
  reseal_short(f);
  expect(f, DecodeStatus::out_of_range);
  f = good;
  detail::put_i16le(&f.data[5], 20000);  // a limit below full scale without the derating flag
  reseal_short(f);
  expect(f, DecodeStatus::out_of_range);
  f = good;
  f.data[0] = 0x12;
  detail::put_i16le(&f.data[5], -1);  // negative limit
  reseal_short(f);
  expect(f, DecodeStatus::out_of_range);
  f = good;
  detail::put_i16le(&f.data[1],
                    static_cast<std::int16_t>(kCentiCelsiusMin - 1));  // below absolute zero
  reseal_short(f);
  expect(f, DecodeStatus::out_of_range);
  f = good;
  detail::put_i16le(&f.data[3], -32768);
  reseal_short(f);
  expect(f, DecodeStatus::out_of_range);

  // Encoder side: the same invariants, output untouched.
  CanFrame keep = good;
  ThermalStatus bad = t;
  bad.index = 6;
  EXPECT_EQ(encode_thermal(bad, keep), Status::out_of_range);
  bad = t;
  bad.current_limit = 100;  // no derating flag
  EXPECT_EQ(encode_thermal(bad, keep), Status::out_of_range);
  bad = t;
  bad.flags = 0x08;
  EXPECT_EQ(encode_thermal(bad, keep), Status::out_of_range);
  bad = t;
  bad.housing_centi_c = -30000;
  EXPECT_EQ(encode_thermal(bad, keep), Status::out_of_range);
  EXPECT_EQ(keep.id, good.id);
  EXPECT_EQ(keep.data, good.data);
}

TEST(CanProtocolThermal, CentiCelsiusConversionSaturates) {
  std::int16_t c = 7;
  EXPECT_EQ(centi_from_celsius(87.654, c), Status::ok);
  EXPECT_EQ(c, 8765);
  EXPECT_EQ(centi_from_celsius(-5.004, c), Status::ok);
  EXPECT_EQ(c, -500);
  EXPECT_EQ(centi_from_celsius(400.0, c), Status::saturated);
  EXPECT_EQ(c, 32767);
  EXPECT_EQ(centi_from_celsius(INFINITY, c), Status::saturated);
  EXPECT_EQ(c, 32767);
  EXPECT_EQ(centi_from_celsius(-300.0, c), Status::saturated);
  EXPECT_EQ(c, kCentiCelsiusMin);
  c = 7;
  EXPECT_EQ(centi_from_celsius(NAN, c), Status::non_finite_input);
  EXPECT_EQ(c, 7);
}

TEST(CanBusLoad, ThermalFramesAtTwentyHertz) {
  const CanProtocolParams p;
  // 6 amplifiers x 20 Hz x 56.6 us (FD) or 135 us (classic) per second.
  EXPECT_NEAR(thermal_bus_load(p, FrameFormat::fd, 0.05), 6 * 20 * 56.6e-6, 1e-9);      // 0.68 %
  EXPECT_NEAR(thermal_bus_load(p, FrameFormat::classic, 0.05), 6 * 20 * 135e-6, 1e-9);  // 1.62 %
  EXPECT_EQ(thermal_bus_load(p, FrameFormat::fd, 0.0), 0.0);
  // The default FD traffic with the thermal frames stays below 50 %.
  EXPECT_LT(protocol_bus_load(p, FrameFormat::fd) + thermal_bus_load(p, FrameFormat::fd, 0.05),
            0.5);
}

TEST(CanProtocolParamsTest, ValidationNamesTheField) {
  EXPECT_NO_THROW(validate_can_protocol_params(CanProtocolParams{}));
  auto message_of = [](const CanProtocolParams& p) -> std::string {
    try {
      validate_can_protocol_params(p);
    } catch (const invalid_argument& e) {
      return e.what();
    }
    return "no exception";
  };
  CanProtocolParams p;
  p.actuator.dac_full_scale_volts = 0;
  EXPECT_NE(message_of(p).find("dac_full_scale_volts"), std::string::npos) << message_of(p);
  p = {};
  p.actuator.amplifier_gain_a_per_v = std::nan("");
  EXPECT_NE(message_of(p).find("amplifier_gain_a_per_v"), std::string::npos);
  p = {};
  p.loop_rate_hz = -1;
  EXPECT_NE(message_of(p).find("loop_rate_hz"), std::string::npos);
  p = {};
  p.data_bitrate_bps = 5e5;  // below nominal
  EXPECT_NE(message_of(p).find("data_bitrate_bps"), std::string::npos);
  p = {};
  p.watchdog_cycles = 0;
  EXPECT_NE(message_of(p).find("watchdog_cycles"), std::string::npos);
  p = {};
  p.status_frames_per_cycle = 7;
  const std::string m = message_of(p);
  EXPECT_NE(m.find("status_frames_per_cycle"), std::string::npos);
  EXPECT_NE(m.find("[0, 6]"), std::string::npos);
}

// ---------------------------------------------------------------------------------------------
// Bus load
// ---------------------------------------------------------------------------------------------

// Stuff bits a CAN transmitter inserts into `bits`: after five equal bits a complementary bit,
// which itself starts the next run.
int stuff_bits(const std::vector<int>& bits) {
  int stuffed = 0;
  int run = 0;
  int last = -1;
  for (int b : bits) {
    if (b == last) {
      ++run;
    } else {
      last = b;
      run = 1;
    }
    if (run == 5) {
      ++stuffed;
      last = 1 - b;  // the stuff bit
      run = 1;
    }
  }
  return stuffed;
}

TEST(CanBusLoad, WorstCaseStuffingFormulaByBruteForce) {
  // The frame-length formulas use floor((L - 1) / 4) stuff bits for L stuffed bits; check that
  // it is the maximum over every bit pattern (preceded by a recessive idle bus, so the SOF
  // dominant bit starts the first run).
  for (int len = 1; len <= 18; ++len) {
    int worst = 0;
    for (std::uint32_t pattern = 0; pattern < (1u << len); ++pattern) {
      std::vector<int> bits(static_cast<std::size_t>(len));
      for (int i = 0; i < len; ++i) bits[static_cast<std::size_t>(i)] = (pattern >> i) & 1u;
      worst = std::max(worst, stuff_bits(bits));
    }
    EXPECT_EQ(worst, (len - 1) / 4) << "L=" << len;
  }
}

TEST(CanBusLoad, FrameBitsAgainstHandArithmetic) {
  // Classic, 11-bit id, n bytes: 34 + 8n stuffed bits, +13 unstuffed, + floor((33 + 8n)/4).
  EXPECT_EQ(classic_frame_bits(8).total(), 135);        // 98 + 13 + 24
  EXPECT_EQ(classic_frame_bits(0).total(), 55);         // 34 + 13 + 8
  EXPECT_EQ(classic_frame_bits(8, true).total(), 160);  // 118 + 13 + 29
  EXPECT_EQ(classic_frame_bits(8).data_bits, 0);
  EXPECT_EQ(classic_frame_bits(9).total(), 0);
  // FD, 11-bit id, 20 bytes: nominal 17 + 4 + 13 = 34; S = floor((17+5+160-1)/4) = 45;
  // data = 5 + 160 + (45 - 4) + 32 (CRC-21 field) = 238.
  EXPECT_EQ(fd_frame_bits(20).nominal_bits, 34);
  EXPECT_EQ(fd_frame_bits(20).data_bits, 238);
  // 8 bytes: S = floor(85/4) = 21; data = 5 + 64 + 17 + 27 (CRC-17 field) = 113.
  EXPECT_EQ(fd_frame_bits(8).nominal_bits, 34);
  EXPECT_EQ(fd_frame_bits(8).data_bits, 113);
  // 16 bytes still CRC-17: S = floor(149/4) = 37; data = 5 + 128 + 33 + 27 = 193.
  EXPECT_EQ(fd_frame_bits(16).data_bits, 193);
  // 64 bytes: S = floor(533/4) = 133; data = 5 + 512 + 129 + 32 = 678.
  EXPECT_EQ(fd_frame_bits(64).data_bits, 678);
  // 18 bytes are padded to 20.
  EXPECT_EQ(fd_frame_bits(18).data_bits, 238);
  // 29-bit id, 8 bytes: a = 36, nominal 36 + 8 + 13 = 57; S = floor(104/4) = 26; data = 5+64+18+27
  // = 114.
  EXPECT_EQ(fd_frame_bits(8, true).nominal_bits, 57);
  EXPECT_EQ(fd_frame_bits(8, true).data_bits, 114);
  EXPECT_EQ(fd_frame_bits(65).total(), 0);
}

TEST(CanBusLoad, ProtocolLoadAtTwoKilohertz) {
  CanProtocolParams p;  // 2 kHz, 1 Mbit/s nominal, 5 Mbit/s data, one status per cycle
  // FD: command 34 us + 238/5 us = 81.6 us; status 34 + 113/5 = 56.6 us; 138.2 us per 500 us.
  EXPECT_NEAR(frame_time_s(fd_frame_bits(20), 1e6, 5e6), 81.6e-6, 1e-12);
  EXPECT_NEAR(protocol_bus_load(p, FrameFormat::fd), 138.2e-6 * 2000, 1e-9);  // 27.64 %
  // Classic: (2 command halves + 1 status) x 135 us = 405 us per 500 us.
  EXPECT_NEAR(protocol_bus_load(p, FrameFormat::classic), 405e-6 * 2000, 1e-9);  // 81 %
  p.status_frames_per_cycle = 0;
  EXPECT_NEAR(protocol_bus_load(p, FrameFormat::classic), 270e-6 * 2000,
              1e-9);  // 54 %: commands alone
  p.status_frames_per_cycle = 6;
  EXPECT_NEAR(protocol_bus_load(p, FrameFormat::fd), (81.6e-6 + 6 * 56.6e-6) * 2000,
              1e-9);                                                                 // 84.24 %
  EXPECT_NEAR(protocol_bus_load(p, FrameFormat::classic), 8 * 135e-6 * 2000, 1e-9);  // 216 %
  // The document's conclusion: the default FD traffic stays below 50 %, classic does not.
  EXPECT_LT(protocol_bus_load(CanProtocolParams{}, FrameFormat::fd), 0.5);
  EXPECT_GT(protocol_bus_load(CanProtocolParams{}, FrameFormat::classic), 0.5);
  // Without BRS the FD frame's data phase runs at 1 Mbit/s: 34 + 238 = 272 us.
  EXPECT_NEAR(frame_time_s(fd_frame_bits(20), 1e6, 5e6, false), 272e-6, 1e-12);
}

}  // namespace
}  // namespace bus
}  // namespace primap
