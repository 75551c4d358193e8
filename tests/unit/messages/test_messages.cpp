// Tests of the LCM message types (generated at build time from lcmtypes/*.lcm) and of the
// receive-thread validation in src/rt_loop/messages.hpp.
//
// Encoding is checked against LCM's wire format written out by hand: an 8-byte fingerprint,
// then each field big-endian in declaration order, fixed arrays element by element.

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

#include "primap_msg/messages.hpp"

namespace {

using primap::msg::CommandValidator;
using primap::msg::MessageCheck;
using primap::msg::MessageLimits;
using primap::msg::PointingCommand;
using primap::msg::PsdSample;
using primap::msg::PsdSampleValidator;
using primap::msg::RtTelemetry;
using primap::msg::SequenceGate;
namespace psd_status = primap::msg::psd_status;

// ---------------------------------------------------------------- wire format helpers

std::uint64_t bits_of(double d) {
  std::uint64_t u = 0;
  std::memcpy(&u, &d, sizeof u);
  return u;
}

// Big-endian value of `width` bytes at `offset`.
std::uint64_t read_be(const std::vector<std::uint8_t>& buf, std::size_t offset, int width) {
  std::uint64_t v = 0;
  for (int i = 0; i < width; ++i) v = (v << 8) | buf.at(offset + static_cast<std::size_t>(i));
  return v;
}

template <typename M>
std::vector<std::uint8_t> encode(const M& m) {
  std::vector<std::uint8_t> buf(static_cast<std::size_t>(m.getEncodedSize()));
  const int n = m.encode(buf.data(), 0, static_cast<int>(buf.size()));
  EXPECT_EQ(n, static_cast<int>(buf.size()));
  return buf;
}

// Sizes from the .lcm files: int64 8, double 8, int32 4, int16 2 bytes; plus the fingerprint.
constexpr int kHash = 8;
constexpr int kPsdSize = kHash + 8 + 8 + 8 + 8 + 4;  // utime seq alpha beta status
constexpr int kCommandSize = kHash + 8 + 8 + 8 + 8;  // utime seq alpha_d beta_d
constexpr int kStatusSize = kHash + 8 + 8            // utime cycle
                            + 4 * 8                  // timing
                            + 4 + 6 * 2 + 4          // last_status dac[6] flags
                            + 5 * 8                  // counters
                            + 2 * 8                  // psd_seq command_seq
                            + 4 * 8                  // alpha beta alpha_d beta_d
                            + 4 + 11 * 8             // mode, the drop and ride-through counters
                            + 4 + 8                  // locked_struts, reconfigurations
                            + 6 * 8 + 8 +
                            6 * 8;  // weights[6], weight_swaps, strut_temperature_c[6]
constexpr int kBetaDEnd =
    kStatusSize - 4 - 11 * 8 - 4 - 8 - (6 * 8 + 8 + 6 * 8);  // where the original field list ends

primap_lcm::psd_sample_t sample_psd() {
  primap_lcm::psd_sample_t m{};
  m.utime = 0x0102030405060708LL;
  m.seq = -42;
  m.alpha = -1.25e-3;
  m.beta = std::numeric_limits<double>::denorm_min();
  m.status = psd_status::valid | psd_status::simulated;
  return m;
}

primap_lcm::rt_status_t sample_status() {
  primap_lcm::rt_status_t m{};
  m.utime = 1234567890123LL;
  m.cycle = 987654321LL;
  m.wake_latency_last_ns = 12345;
  m.wake_latency_max_ns = 67890;
  m.cycle_last_ns = 4321;
  m.cycle_max_ns = 8765;
  m.last_status = static_cast<std::int32_t>(primap::Status::saturated);
  const std::int16_t dac[6] = {-32768, -1, 0, 1, 12345, 32767};
  for (int i = 0; i < 6; ++i) m.dac[i] = dac[i];
  m.flags = primap::msg::rt_flags::saturation | primap::msg::rt_flags::stale;
  m.overruns = 1;
  m.stale_samples = 2;
  m.invalid_samples = 3;
  m.write_errors = 4;
  m.saturations = 5;
  m.psd_seq = 1000;
  m.command_seq = -1;
  m.alpha = 1e-4;
  m.beta = -2e-4;
  m.alpha_d = 3e-4;
  m.beta_d = -0.0;
  m.locked_struts = 0x4;  // strut 3 locked
  m.reconfigurations = 1;
  for (int i = 0; i < 6; ++i) {
    m.weights[i] = 1.0 + 0.5 * i;
    m.strut_temperature_c[i] = 25.0 + i;
  }
  m.weight_swaps = 17;
  return m;
}

// ---------------------------------------------------------------- LCM types

TEST(LcmMessages, EncodedSizesMatchTheFieldList) {
  EXPECT_EQ(primap_lcm::psd_sample_t{}.getEncodedSize(), kPsdSize);
  EXPECT_EQ(primap_lcm::pointing_command_t{}.getEncodedSize(), kCommandSize);
  EXPECT_EQ(primap_lcm::rt_status_t{}.getEncodedSize(), kStatusSize);
  EXPECT_EQ(kPsdSize, 44);
  EXPECT_EQ(kCommandSize, 40);
  EXPECT_EQ(kBetaDEnd, 164);
  EXPECT_EQ(kStatusSize, 372);
}

TEST(LcmMessages, FingerprintsDifferBetweenTypes) {
  const std::int64_t a = primap_lcm::psd_sample_t::getHash();
  const std::int64_t b = primap_lcm::pointing_command_t::getHash();
  const std::int64_t c = primap_lcm::rt_status_t::getHash();
  EXPECT_NE(a, b);
  EXPECT_NE(a, c);
  EXPECT_NE(b, c);
}

TEST(LcmMessages, PsdSampleWireLayoutIsBigEndianInDeclarationOrder) {
  const primap_lcm::psd_sample_t m = sample_psd();
  const auto buf = encode(m);
  ASSERT_EQ(buf.size(), static_cast<std::size_t>(kPsdSize));
  EXPECT_EQ(read_be(buf, 0, 8), static_cast<std::uint64_t>(primap_lcm::psd_sample_t::getHash()));
  EXPECT_EQ(read_be(buf, 8, 8), 0x0102030405060708ULL);
  EXPECT_EQ(buf[8], 0x01) << "most significant byte first";
  EXPECT_EQ(read_be(buf, 16, 8), static_cast<std::uint64_t>(std::int64_t{-42}));
  EXPECT_EQ(read_be(buf, 24, 8), bits_of(m.alpha));
  EXPECT_EQ(read_be(buf, 32, 8), bits_of(m.beta));
  EXPECT_EQ(read_be(buf, 40, 4), static_cast<std::uint64_t>(m.status));
}

TEST(LcmMessages, PsdSampleRoundTrip) {
  const primap_lcm::psd_sample_t m = sample_psd();
  const auto buf = encode(m);
  primap_lcm::psd_sample_t d{};
  ASSERT_EQ(d.decode(buf.data(), 0, static_cast<int>(buf.size())), kPsdSize);
  EXPECT_EQ(d.utime, m.utime);
  EXPECT_EQ(d.seq, m.seq);
  EXPECT_EQ(bits_of(d.alpha), bits_of(m.alpha));
  EXPECT_EQ(bits_of(d.beta), bits_of(m.beta));
  EXPECT_EQ(d.status, m.status);
}

TEST(LcmMessages, PointingCommandRoundTripAndLayout) {
  primap_lcm::pointing_command_t m{};
  m.utime = 5000000;
  m.seq = 17;
  m.alpha_d = 5e-4;
  m.beta_d = -std::numeric_limits<double>::max();
  const auto buf = encode(m);
  ASSERT_EQ(buf.size(), static_cast<std::size_t>(kCommandSize));
  EXPECT_EQ(read_be(buf, 8, 8), 5000000U);
  EXPECT_EQ(read_be(buf, 16, 8), 17U);
  EXPECT_EQ(read_be(buf, 24, 8), bits_of(m.alpha_d));
  EXPECT_EQ(read_be(buf, 32, 8), bits_of(m.beta_d));
  primap_lcm::pointing_command_t d{};
  ASSERT_EQ(d.decode(buf.data(), 0, static_cast<int>(buf.size())), kCommandSize);
  EXPECT_EQ(d.utime, m.utime);
  EXPECT_EQ(d.seq, m.seq);
  EXPECT_EQ(bits_of(d.alpha_d), bits_of(m.alpha_d));
  EXPECT_EQ(bits_of(d.beta_d), bits_of(m.beta_d));
}

TEST(LcmMessages, RtStatusRoundTripAndDacLayout) {
  const primap_lcm::rt_status_t m = sample_status();
  const auto buf = encode(m);
  ASSERT_EQ(buf.size(), static_cast<std::size_t>(kStatusSize));
  // dac[6] follows hash, utime, cycle, 4 timing words and last_status: offset 8+16+32+4 = 60.
  EXPECT_EQ(read_be(buf, 56, 4), static_cast<std::uint64_t>(m.last_status));
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(read_be(buf, 60 + 2 * static_cast<std::size_t>(i), 2),
              static_cast<std::uint16_t>(m.dac[i]))
        << "dac[" << i << "]";
  }
  EXPECT_EQ(read_be(buf, 72, 4), static_cast<std::uint64_t>(m.flags));
  EXPECT_EQ(read_be(buf, kBetaDEnd - 8, 8), bits_of(m.beta_d))
      << "beta_d ends the original field list";

  primap_lcm::rt_status_t d{};
  ASSERT_EQ(d.decode(buf.data(), 0, static_cast<int>(buf.size())), kStatusSize);
  // Re-encoding the decoded message reproduces every byte: all fields survived.
  EXPECT_EQ(encode(d), buf);
  EXPECT_EQ(d.cycle, m.cycle);
  EXPECT_EQ(d.cycle_max_ns, m.cycle_max_ns);
  EXPECT_EQ(d.dac[0], -32768);
  EXPECT_EQ(d.dac[5], 32767);
  EXPECT_EQ(d.saturations, 5);
  EXPECT_EQ(d.command_seq, -1);
  EXPECT_TRUE(std::signbit(d.beta_d));
}

TEST(LcmMessages, DecodeRejectsWrongTypeAndTruncatedBuffers) {
  primap_lcm::pointing_command_t c{};
  c.utime = 1;
  c.seq = 2;
  c.alpha_d = 0.0;
  c.beta_d = 0.0;
  const auto cbuf = encode(c);
  std::vector<std::uint8_t> padded(cbuf);
  padded.resize(64, 0);  // long enough for a psd_sample_t: only the fingerprint can reject it
  primap_lcm::psd_sample_t p{};
  EXPECT_LT(p.decode(padded.data(), 0, static_cast<int>(padded.size())), 0);

  const auto pbuf = encode(sample_psd());
  EXPECT_LT(p.decode(pbuf.data(), 0, kPsdSize - 1), 0);
  std::vector<std::uint8_t> small(kPsdSize - 1);
  EXPECT_LT(sample_psd().encode(small.data(), 0, static_cast<int>(small.size())), 0);
}

// ---------------------------------------------------------------- conversions

TEST(MessageConversion, PsdAndCommandMirrorsCopyEveryField) {
  const primap_lcm::psd_sample_t m = sample_psd();
  const PsdSample s = primap::msg::to_psd_sample(m);
  EXPECT_EQ(s.utime_us, m.utime);
  EXPECT_EQ(s.seq, m.seq);
  EXPECT_EQ(bits_of(s.alpha), bits_of(m.alpha));
  EXPECT_EQ(bits_of(s.beta), bits_of(m.beta));
  EXPECT_EQ(s.status, m.status);
  EXPECT_EQ(encode(primap::msg::to_lcm(s)), encode(m));

  const PointingCommand c{111, 222, 1e-3, -2e-3};
  const primap_lcm::pointing_command_t mc = primap::msg::to_lcm(c);
  EXPECT_EQ(mc.utime, 111);
  EXPECT_EQ(mc.seq, 222);
  EXPECT_EQ(mc.alpha_d, 1e-3);
  EXPECT_EQ(mc.beta_d, -2e-3);
  const PointingCommand back = primap::msg::to_pointing_command(mc);
  EXPECT_EQ(back.utime_us, c.utime_us);
  EXPECT_EQ(back.seq, c.seq);
  EXPECT_EQ(back.alpha_d, c.alpha_d);
  EXPECT_EQ(back.beta_d, c.beta_d);
}

TEST(MessageConversion, TelemetryMirrorCopiesEveryField) {
  const primap_lcm::rt_status_t m = sample_status();
  const RtTelemetry t = primap::msg::to_rt_telemetry(m);
  EXPECT_EQ(t.wake_latency_last_ns, m.wake_latency_last_ns);
  EXPECT_EQ(t.dac[4], m.dac[4]);
  EXPECT_EQ(t.alpha_d, m.alpha_d);
  // Both directions together reproduce the encoded bytes, so no field is dropped or swapped.
  EXPECT_EQ(encode(primap::msg::to_lcm(t)), encode(m));
}

// ---------------------------------------------------------------- validation

constexpr std::int64_t kNow = 10'000'000'000LL;  // [us] an arbitrary receiver time

PsdSample good_psd(std::int64_t seq = 1) {
  return PsdSample{kNow - 100, seq, 1e-3, -2e-3, psd_status::valid};
}
PointingCommand good_command(std::int64_t seq = 1) {
  return PointingCommand{kNow - 1000, seq, -4e-3, 3e-3};
}

TEST(MessageValidation, DefaultLimitsAreValidAndAcceptGoodMessages) {
  const MessageLimits lim;
  EXPECT_NO_THROW(primap::msg::validate_limits(lim));
  EXPECT_EQ(primap::msg::check_psd_sample(good_psd(), lim, kNow), MessageCheck::ok);
  EXPECT_EQ(primap::msg::check_pointing_command(good_command(), lim, kNow), MessageCheck::ok);
  PsdSample sim = good_psd();
  sim.status |= psd_status::simulated;  // informational bit, not in the default reject mask
  EXPECT_EQ(primap::msg::check_psd_sample(sim, lim, kNow), MessageCheck::ok);
}

TEST(MessageValidation, NonFiniteAnglesAreRejected) {
  const MessageLimits lim;
  const double bad[] = {std::numeric_limits<double>::quiet_NaN(),
                        std::numeric_limits<double>::infinity(),
                        -std::numeric_limits<double>::infinity()};
  for (double b : bad) {
    PsdSample s = good_psd();
    s.alpha = b;
    EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::non_finite);
    s = good_psd();
    s.beta = b;
    EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::non_finite);
    PointingCommand c = good_command();
    c.alpha_d = b;
    EXPECT_EQ(primap::msg::check_pointing_command(c, lim, kNow), MessageCheck::non_finite);
    c = good_command();
    c.beta_d = b;
    EXPECT_EQ(primap::msg::check_pointing_command(c, lim, kNow), MessageCheck::non_finite);
  }
  // Non-finite wins over a missing valid flag (first check in the documented order).
  PsdSample s = good_psd();
  s.alpha = std::numeric_limits<double>::quiet_NaN();
  s.status = 0;
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::non_finite);
}

TEST(MessageValidation, MissingValidFlagIsRejected) {
  const MessageLimits lim;
  PsdSample s = good_psd();
  s.status = 0;
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::not_valid);
  s.status = psd_status::simulated | psd_status::saturated;
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::not_valid);
}

TEST(MessageValidation, SensorFlagsInTheRejectMaskAreRejected) {
  MessageLimits lim;
  PsdSample s = good_psd();
  s.status = psd_status::valid | psd_status::saturated;
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::sensor_flagged);
  s.status = psd_status::valid | psd_status::low_light;
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::sensor_flagged);
  lim.psd_reject_flags = psd_status::low_light;  // saturated now tolerated
  s.status = psd_status::valid | psd_status::saturated;
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::ok);
  lim.psd_reject_flags = psd_status::simulated;
  s.status = psd_status::valid | psd_status::simulated;
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::sensor_flagged);
}

TEST(MessageValidation, AnglesBeyondTheLimitAreRejectedAndTheLimitItselfPasses) {
  MessageLimits lim;
  lim.psd_max_abs_angle = 4e-3;
  lim.command_max_abs_angle = 2e-3;
  const double above = std::nextafter(4e-3, 1.0);
  PsdSample s = good_psd();
  s.alpha = 4e-3;
  s.beta = -4e-3;
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::ok);
  s.alpha = above;
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::out_of_range);
  s.alpha = 0.0;
  s.beta = -above;
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::out_of_range);

  PointingCommand c = good_command();
  c.alpha_d = -2e-3;
  c.beta_d = 2e-3;
  EXPECT_EQ(primap::msg::check_pointing_command(c, lim, kNow), MessageCheck::ok);
  c.beta_d = std::nextafter(2e-3, 1.0);
  EXPECT_EQ(primap::msg::check_pointing_command(c, lim, kNow), MessageCheck::out_of_range);
  c.beta_d = 0.0;
  c.alpha_d = 3e-3;  // fine for a PSD sample under these limits, too far for a command
  EXPECT_EQ(primap::msg::check_pointing_command(c, lim, kNow), MessageCheck::out_of_range);
}

TEST(MessageValidation, AgeAndFutureLimitsAreExactAndOverflowSafe) {
  const MessageLimits lim;  // psd age 2000 us, command age 100000 us, future 1000 us
  PsdSample s = good_psd();
  s.utime_us = kNow - lim.psd_max_age_us;
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::ok);
  s.utime_us = kNow - lim.psd_max_age_us - 1;
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::stale);
  s.utime_us = kNow + lim.max_future_us;
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::ok);
  s.utime_us = kNow + lim.max_future_us + 1;
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, kNow), MessageCheck::from_future);
  // Extreme timestamps must not overflow the age arithmetic.
  s.utime_us = std::numeric_limits<std::int64_t>::min();
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, std::numeric_limits<std::int64_t>::max()),
            MessageCheck::stale);
  s.utime_us = std::numeric_limits<std::int64_t>::max();
  EXPECT_EQ(primap::msg::check_psd_sample(s, lim, std::numeric_limits<std::int64_t>::min()),
            MessageCheck::from_future);

  PointingCommand c = good_command();
  c.utime_us = kNow - lim.command_max_age_us;
  EXPECT_EQ(primap::msg::check_pointing_command(c, lim, kNow), MessageCheck::ok);
  c.utime_us = kNow - lim.command_max_age_us - 1;
  EXPECT_EQ(primap::msg::check_pointing_command(c, lim, kNow), MessageCheck::stale);
  c.utime_us = kNow + lim.max_future_us + 1;
  EXPECT_EQ(primap::msg::check_pointing_command(c, lim, kNow), MessageCheck::from_future);
}

TEST(MessageValidation, SequenceMustIncreaseAndRejectsDoNotAdvanceIt) {
  MessageLimits lim;
  lim.resync_after = 0;  // strict
  PsdSampleValidator v(lim);
  EXPECT_EQ(v.check(good_psd(5), kNow), MessageCheck::ok);
  EXPECT_EQ(v.check(good_psd(5), kNow), MessageCheck::sequence_not_increasing) << "duplicate";
  EXPECT_EQ(v.check(good_psd(4), kNow), MessageCheck::sequence_not_increasing) << "reordered";
  EXPECT_EQ(v.check(good_psd(7), kNow), MessageCheck::ok);
  EXPECT_EQ(v.sequence().last(), 7);
  EXPECT_EQ(v.sequence().gaps(), 1U) << "seq 6 never arrived";
  PsdSample bad = good_psd(8);
  bad.beta = std::numeric_limits<double>::infinity();
  EXPECT_EQ(v.check(bad, kNow), MessageCheck::non_finite);
  EXPECT_EQ(v.sequence().last(), 7) << "a rejected message must not advance the sequence";
  EXPECT_EQ(v.check(good_psd(8), kNow), MessageCheck::ok);
  for (int i = 0; i < 100; ++i) {
    EXPECT_EQ(v.check(good_psd(0), kNow), MessageCheck::sequence_not_increasing);
  }
  EXPECT_EQ(v.sequence().resyncs(), 0U) << "resync_after = 0 never resynchronises";
  v.sequence().reset();
  EXPECT_EQ(v.check(good_psd(0), kNow), MessageCheck::ok) << "after reset any seq starts";
}

TEST(MessageValidation, RestartedPublisherIsResynchronisedAfterTheConfiguredRun) {
  MessageLimits lim;
  lim.resync_after = 3;
  CommandValidator v(lim);
  EXPECT_EQ(v.check(good_command(100), kNow), MessageCheck::ok);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(v.check(good_command(i), kNow), MessageCheck::sequence_not_increasing) << i;
  }
  EXPECT_EQ(v.check(good_command(3), kNow), MessageCheck::ok) << "4th in a row: resync";
  EXPECT_EQ(v.sequence().resyncs(), 1U);
  EXPECT_EQ(v.sequence().last(), 3);
  EXPECT_EQ(v.check(good_command(4), kNow), MessageCheck::ok);
  EXPECT_EQ(v.sequence().gaps(), 0U);
  // Stale replays never count toward a resync: they fail the age check first.
  for (int i = 0; i < 10; ++i) {
    PointingCommand old = good_command(1);
    old.utime_us = kNow - 10 * lim.command_max_age_us;
    EXPECT_EQ(v.check(old, kNow), MessageCheck::stale);
  }
  EXPECT_EQ(v.sequence().last(), 4);
  // An accepted message in between restarts the count of consecutive rejections.
  EXPECT_EQ(v.check(good_command(2), kNow), MessageCheck::sequence_not_increasing);
  EXPECT_EQ(v.check(good_command(2), kNow), MessageCheck::sequence_not_increasing);
  EXPECT_EQ(v.check(good_command(9), kNow), MessageCheck::ok);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(v.check(good_command(1), kNow), MessageCheck::sequence_not_increasing);
  }
  EXPECT_EQ(v.sequence().gaps(), 4U) << "5..8 skipped";
}

TEST(MessageValidation, SequenceGapCountIsExactAtInt64Extremes) {
  SequenceGate g;
  EXPECT_FALSE(g.has_last());
  EXPECT_EQ(g.pass(std::numeric_limits<std::int64_t>::min()), MessageCheck::ok);
  EXPECT_EQ(g.pass(std::numeric_limits<std::int64_t>::max()), MessageCheck::ok);
  EXPECT_EQ(g.gaps(), std::numeric_limits<std::uint64_t>::max() - 1U);
}

TEST(MessageValidation, BadLimitsThrowNamingTheField) {
  const auto expect_throw_naming = [](const MessageLimits& lim, const std::string& field) {
    try {
      primap::msg::validate_limits(lim);
      ADD_FAILURE() << "no exception for bad " << field;
    } catch (const primap::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
    EXPECT_THROW(PsdSampleValidator{lim}, primap::invalid_argument);
    EXPECT_THROW(CommandValidator{lim}, primap::invalid_argument);
  };
  MessageLimits l;
  l.psd_max_abs_angle = 0.0;
  expect_throw_naming(l, "psd_max_abs_angle");
  l = MessageLimits{};
  l.psd_max_abs_angle = std::numeric_limits<double>::quiet_NaN();
  expect_throw_naming(l, "psd_max_abs_angle");
  l = MessageLimits{};
  l.command_max_abs_angle = -1e-3;
  expect_throw_naming(l, "command_max_abs_angle");
  l = MessageLimits{};
  l.command_max_abs_angle = std::numeric_limits<double>::infinity();
  expect_throw_naming(l, "command_max_abs_angle");
  l = MessageLimits{};
  l.psd_max_age_us = 0;
  expect_throw_naming(l, "psd_max_age_us");
  l = MessageLimits{};
  l.command_max_age_us = -5;
  expect_throw_naming(l, "command_max_age_us");
  l = MessageLimits{};
  l.max_future_us = -1;
  expect_throw_naming(l, "max_future_us");
  l = MessageLimits{};
  l.psd_reject_flags = psd_status::valid | psd_status::saturated;
  expect_throw_naming(l, "psd_reject_flags");
  l = MessageLimits{};
  l.max_future_us = 0;  // zero tolerance is allowed
  EXPECT_NO_THROW(primap::msg::validate_limits(l));
}

TEST(MessageValidation, CheckNamesAreDistinct) {
  const MessageCheck all[] = {MessageCheck::ok,           MessageCheck::non_finite,
                              MessageCheck::not_valid,    MessageCheck::sensor_flagged,
                              MessageCheck::out_of_range, MessageCheck::from_future,
                              MessageCheck::stale,        MessageCheck::sequence_not_increasing};
  for (std::size_t i = 0; i < std::size(all); ++i) {
    for (std::size_t j = i + 1; j < std::size(all); ++j) {
      EXPECT_STRNE(primap::msg::to_string(all[i]), primap::msg::to_string(all[j]));
    }
    EXPECT_STRNE(primap::msg::to_string(all[i]), "unknown");
  }
}

TEST(MessageClock, MonotonicNowMatchesSteadyClock) {
  // On Linux std::chrono::steady_clock reads CLOCK_MONOTONIC: an independent reading.
  const auto before = std::chrono::duration_cast<std::chrono::microseconds>(
                          std::chrono::steady_clock::now().time_since_epoch())
                          .count();
  const std::int64_t t = primap::msg::monotonic_now_us();
  const auto after = std::chrono::duration_cast<std::chrono::microseconds>(
                         std::chrono::steady_clock::now().time_since_epoch())
                         .count();
  EXPECT_GE(t, before);
  EXPECT_LE(t, after);
  EXPECT_LE(t, primap::msg::monotonic_now_us());
}

}  // namespace
