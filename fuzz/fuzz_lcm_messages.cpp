/// \file fuzz_lcm_messages.cpp
/// libFuzzer target: the LCM messages the daemon decodes, as its receive thread handles them
/// (src/rt_loop/receive_thread.cpp Receiver): lcm-gen's decode() of primap_lcm::psd_sample_t and
/// pointing_command_t on the received bytes, the conversion to the plain structs, and the
/// stateful validators (primap::msg::MessageValidator: content, age and sequence checks), then
/// the real-time thread's re-check (check_psd_sample). Also rt_status_t, the daemon's telemetry,
/// which the simulator decodes.
///
/// Input: [u16 LE: PSD age limit] then records [selector u8][clock step u8][message bytes...];
/// each message is decoded from the rest of the input (as from a datagram that may carry more
/// bytes), and the next record starts after the bytes it consumed. The receiver's clock starts
/// at the first decoded message's time (so acceptance is reachable) and only moves forward.
///
/// Invariants beyond "no crash, no sanitizer report":
///  - decode consumes exactly getEncodedSize() bytes or fails; re-encoding gives the same bytes;
///  - to_lcm(to_plain(m)) is m, field by field and bit for bit (no field lost in the mirrors);
///  - each validator's verdict equals an independent model of messages.hpp's rules (checked in
///    the documented order; the sequence gate with gap counting and the resync rule);
///  - an accepted PSD sample also passes the real-time thread's re-check at the same time.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

#include "fuzz_common.hpp"
#include "primap_msg/messages.hpp"

namespace msg = primap::msg;
using msg::MessageCheck;

namespace {

template <typename T>
bool bits_equal(const T& a, const T& b) {
  return std::memcmp(&a, &b, sizeof(T)) == 0;
}

/// messages.hpp's time rule, in 128-bit arithmetic (no overflow for any int64 pair).
MessageCheck model_time(std::int64_t utime, std::int64_t now, std::int64_t max_age,
                        std::int64_t max_future) {
  const __int128 ahead = static_cast<__int128>(utime) - now;
  if (ahead > max_future) return MessageCheck::from_future;
  if (-ahead > max_age) return MessageCheck::stale;
  return MessageCheck::ok;
}

MessageCheck model_psd(const msg::PsdSample& s, const msg::MessageLimits& l, std::int64_t now) {
  if (!std::isfinite(s.alpha) || !std::isfinite(s.beta)) return MessageCheck::non_finite;
  if ((s.status & 1) == 0) return MessageCheck::not_valid;
  if ((s.status & l.psd_reject_flags) != 0) return MessageCheck::sensor_flagged;
  if (std::fabs(s.alpha) > l.psd_max_abs_angle || std::fabs(s.beta) > l.psd_max_abs_angle) {
    return MessageCheck::out_of_range;
  }
  return model_time(s.utime_us, now, l.psd_max_age_us, l.max_future_us);
}

MessageCheck model_command(const msg::PointingCommand& c, const msg::MessageLimits& l,
                           std::int64_t now) {
  if (!std::isfinite(c.alpha_d) || !std::isfinite(c.beta_d)) return MessageCheck::non_finite;
  if (std::fabs(c.alpha_d) > l.command_max_abs_angle ||
      std::fabs(c.beta_d) > l.command_max_abs_angle) {
    return MessageCheck::out_of_range;
  }
  return model_time(c.utime_us, now, l.command_max_age_us, l.max_future_us);
}

/// The sequence gate: strictly increasing, gaps counted, resync after `resync` rejections.
struct GateModel {
  std::uint32_t resync;
  bool has_last = false;
  std::int64_t last = 0;
  std::uint32_t rejections = 0;
  std::uint64_t gaps = 0;
  std::uint64_t resyncs = 0;

  MessageCheck pass(std::int64_t seq) {
    if (!has_last || seq > last) {
      if (has_last) gaps += static_cast<std::uint64_t>(static_cast<__int128>(seq) - last - 1);
      accept(seq);
      return MessageCheck::ok;
    }
    ++rejections;
    if (resync != 0 && rejections > resync) {
      ++resyncs;
      accept(seq);
      return MessageCheck::ok;
    }
    return MessageCheck::sequence_not_increasing;
  }
  void accept(std::int64_t seq) {
    has_last = true;
    last = seq;
    rejections = 0;
  }
};

template <typename Lcm>
void check_reencode(const Lcm& m, const std::uint8_t* at, int consumed) {
  FUZZ_CHECK(consumed == m.getEncodedSize());
  std::vector<std::uint8_t> buf(static_cast<std::size_t>(consumed));
  FUZZ_CHECK(m.encode(buf.data(), 0, consumed) == consumed);
  FUZZ_CHECK(std::memcmp(buf.data(), at, buf.size()) == 0);
}

struct State {
  msg::MessageLimits limits;
  msg::PsdSampleValidator psd;
  msg::CommandValidator command;
  GateModel psd_gate;
  GateModel command_gate;
  bool clock_set = false;
  std::int64_t now = 0;

  explicit State(const msg::MessageLimits& l)
      : limits(l), psd(l), command(l), psd_gate{l.resync_after}, command_gate{l.resync_after} {}

  void tick(std::int64_t utime, std::uint8_t step) {
    if (!clock_set) {
      clock_set = true;
      const __int128 t = static_cast<__int128>(utime) + (static_cast<int>(step) - 128) * 100;
      now = t > INT64_MAX ? INT64_MAX : t < INT64_MIN ? INT64_MIN : static_cast<std::int64_t>(t);
    } else if (now < INT64_MAX - 12800) {
      now += static_cast<std::int64_t>(step) * 50;
    }
  }
};

/// Returns the bytes consumed, or 0 when the rest of the input is no message of this type.
int handle_psd(State& st, const std::uint8_t* at, int avail, std::uint8_t step) {
  primap_lcm::psd_sample_t m;
  const int n = m.decode(at, 0, avail);
  if (n < 0) return 0;
  check_reencode(m, at, n);
  const msg::PsdSample s = msg::to_psd_sample(m);
  const primap_lcm::psd_sample_t back = msg::to_lcm(s);
  FUZZ_CHECK(back.utime == m.utime && back.seq == m.seq && back.status == m.status &&
             bits_equal(back.alpha, m.alpha) && bits_equal(back.beta, m.beta));
  st.tick(s.utime_us, step);
  const MessageCheck got = st.psd.check(s, st.now);
  MessageCheck want = model_psd(s, st.limits, st.now);
  if (want == MessageCheck::ok) want = st.psd_gate.pass(s.seq);
  FUZZ_CHECK(got == want);
  FUZZ_CHECK(st.psd.sequence().gaps() == st.psd_gate.gaps &&
             st.psd.sequence().resyncs() == st.psd_gate.resyncs);
  if (got == MessageCheck::ok)
    FUZZ_CHECK(msg::check_psd_sample(s, st.limits, st.now) == MessageCheck::ok);
  return n;
}

int handle_command(State& st, const std::uint8_t* at, int avail, std::uint8_t step) {
  primap_lcm::pointing_command_t m;
  const int n = m.decode(at, 0, avail);
  if (n < 0) return 0;
  check_reencode(m, at, n);
  const msg::PointingCommand c = msg::to_pointing_command(m);
  const primap_lcm::pointing_command_t back = msg::to_lcm(c);
  FUZZ_CHECK(back.utime == m.utime && back.seq == m.seq && bits_equal(back.alpha_d, m.alpha_d) &&
             bits_equal(back.beta_d, m.beta_d));
  st.tick(c.utime_us, step);
  const MessageCheck got = st.command.check(c, st.now);
  MessageCheck want = model_command(c, st.limits, st.now);
  if (want == MessageCheck::ok) want = st.command_gate.pass(c.seq);
  FUZZ_CHECK(got == want);
  FUZZ_CHECK(st.command.sequence().gaps() == st.command_gate.gaps);
  return n;
}

int handle_status(const std::uint8_t* at, int avail) {
  primap_lcm::rt_status_t m;
  const int n = m.decode(at, 0, avail);
  if (n < 0) return 0;
  check_reencode(m, at, n);
  // The telemetry mirror loses nothing: plain struct and back encodes to the same bytes.
  const primap_lcm::rt_status_t back = msg::to_lcm(msg::to_rt_telemetry(m));
  check_reencode(back, at, n);
  return n;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size > (1u << 16)) return 0;
  primap_fuzz::Reader r(data, size);
  msg::MessageLimits limits;
  limits.psd_max_age_us = 1 + static_cast<std::int64_t>(r.u16()) * 153;  // the daemon's 1 .. 1e7 us
  State st(limits);
  for (int records = 0; records < 32 && r.remaining() >= 2; ++records) {
    const std::uint8_t selector = r.u8();
    const std::uint8_t step = r.u8();
    const int avail = static_cast<int>(r.remaining());
    int n = 0;
    switch (selector % 3) {
      case 0:
        n = handle_psd(st, r.here(), avail, step);
        break;
      case 1:
        n = handle_command(st, r.here(), avail, step);
        break;
      default:
        n = handle_status(r.here(), avail);
        break;
    }
    if (n <= 0) break;
    r.skip(static_cast<std::size_t>(n));
  }
  return 0;
}
