#pragma once
/// \file can_codec.hpp
/// The amplifier bus protocol's codec (docs/can-protocol.md section 4): byte packing and
/// checksums, the encoders and decoders of every message, and the receiver's classic latch.
///
/// Every multi-byte field is little-endian and packed byte by byte (never a memcpy of a struct),
/// so the wire format does not depend on the host's endianness, padding or compiler.
///
/// Per-frame functions are noexcept, allocate nothing, and write their output only on success
/// (a rejected frame leaves the caller's last good value untouched). Part of can_protocol.hpp.

#include <array>
#include <cstddef>
#include <cstdint>

#include "primap/status.hpp"
#include "primap_bus/can_frame.hpp"
#include "primap_bus/can_messages.hpp"

namespace primap {
namespace bus {

// ------------------------------------------------------------------------------------------------
// Byte packing and checksums (docs/can-protocol.md section 4)
// ------------------------------------------------------------------------------------------------

namespace detail {

constexpr void put_u16le(std::uint8_t* p, std::uint16_t v) noexcept {
  p[0] = static_cast<std::uint8_t>(v & 0xFFu);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
constexpr std::uint16_t get_u16le(const std::uint8_t* p) noexcept {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
constexpr void put_i16le(std::uint8_t* p, std::int16_t v) noexcept {
  put_u16le(p, static_cast<std::uint16_t>(v));  // two's complement bit pattern
}
constexpr std::int16_t get_i16le(const std::uint8_t* p) noexcept {
  const std::uint16_t u = get_u16le(p);
  // Explicit two's complement decode: no implementation-defined narrowing.
  return u <= 0x7FFFu ? static_cast<std::int16_t>(u)
                      : static_cast<std::int16_t>(static_cast<int>(u) - 65536);
}

/// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor; check value of
/// "123456789" is 0x29B1), continued from `crc`.
constexpr std::uint16_t crc16_ccitt_false(const std::uint8_t* p, std::size_t n,
                                          std::uint16_t crc = 0xFFFF) noexcept {
  for (std::size_t i = 0; i < n; ++i) {
    crc = static_cast<std::uint16_t>(crc ^ (p[i] << 8));
    for (int b = 0; b < 8; ++b) {
      crc = (crc & 0x8000u) ? static_cast<std::uint16_t>((crc << 1) ^ 0x1021u)
                            : static_cast<std::uint16_t>(crc << 1);
    }
  }
  return crc;
}

/// CRC-8/SAE-J1850 register update (poly 0x1D, init 0xFF, no reflection); the final xor 0xFF is
/// applied by crc8_sae_j1850_final. Check value of "123456789" is 0x4B.
constexpr std::uint8_t crc8_sae_j1850_update(const std::uint8_t* p, std::size_t n,
                                             std::uint8_t reg = 0xFF) noexcept {
  for (std::size_t i = 0; i < n; ++i) {
    reg = static_cast<std::uint8_t>(reg ^ p[i]);
    for (int b = 0; b < 8; ++b) {
      reg = (reg & 0x80u) ? static_cast<std::uint8_t>((reg << 1) ^ 0x1Du)
                          : static_cast<std::uint8_t>(reg << 1);
    }
  }
  return reg;
}
constexpr std::uint8_t crc8_sae_j1850(const std::uint8_t* p, std::size_t n) noexcept {
  return static_cast<std::uint8_t>(crc8_sae_j1850_update(p, n) ^ 0xFFu);
}

/// The frame checksums cover the 11-bit identifier (2 bytes, little-endian) before the payload,
/// so a frame delivered under the wrong identifier fails the check (AUTOSAR E2E "data id" idea).
constexpr std::uint16_t command_crc(std::uint32_t id, const std::uint8_t* payload,
                                    std::size_t n) noexcept {
  const std::uint8_t idb[2] = {static_cast<std::uint8_t>(id & 0xFFu),
                               static_cast<std::uint8_t>((id >> 8) & 0xFFu)};
  return crc16_ccitt_false(payload, n, crc16_ccitt_false(idb, 2));
}
constexpr std::uint8_t short_frame_crc(std::uint32_t id, const std::uint8_t* payload,
                                       std::size_t n) noexcept {
  const std::uint8_t idb[2] = {static_cast<std::uint8_t>(id & 0xFFu),
                               static_cast<std::uint8_t>((id >> 8) & 0xFFu)};
  return static_cast<std::uint8_t>(
      crc8_sae_j1850_update(payload, n, crc8_sae_j1850_update(idb, 2)) ^ 0xFFu);
}

}  // namespace detail

// ------------------------------------------------------------------------------------------------
// Decode results
// ------------------------------------------------------------------------------------------------

/// Why a frame was rejected.
enum class DecodeStatus : std::uint8_t {
  ok = 0,
  wrong_id,           ///< identifier is not the message's (or frame uses a 29-bit id)
  wrong_format,       ///< FD/classic/RTR flags do not match the message
  wrong_length,       ///< payload length is not the message's
  bad_magic,          ///< first byte of the FD command is not kProtocolMagic
  bad_version,        ///< protocol version is not kProtocolVersion
  bad_checksum,       ///< CRC mismatch
  reserved_bits_set,  ///< a reserved bit or byte is not zero
  out_of_range,       ///< a field holds a value outside its documented range or contradicts another
  unmatched_half,     ///< classic command: part B without a matching part A
};

constexpr const char* to_string(DecodeStatus s) noexcept {
  switch (s) {
    case DecodeStatus::ok:
      return "ok";
    case DecodeStatus::wrong_id:
      return "wrong_id";
    case DecodeStatus::wrong_format:
      return "wrong_format";
    case DecodeStatus::wrong_length:
      return "wrong_length";
    case DecodeStatus::bad_magic:
      return "bad_magic";
    case DecodeStatus::bad_version:
      return "bad_version";
    case DecodeStatus::bad_checksum:
      return "bad_checksum";
    case DecodeStatus::reserved_bits_set:
      return "reserved_bits_set";
    case DecodeStatus::out_of_range:
      return "out_of_range";
    case DecodeStatus::unmatched_half:
      return "unmatched_half";
  }
  return "unknown";
}
namespace detail {
constexpr bool dac_valid(std::int16_t v) noexcept {
  return v >= -kDacMaxCount;
}
constexpr bool command_fields_valid(const StrutCommand& c) noexcept {
  if ((c.flags & ~kCommandFlagsKnown) != 0) return false;
  if ((c.status_request & ~kStatusRequestAll) != 0) return false;
  const bool enabled = (c.flags & kCommandEnable) != 0;
  if (enabled && (c.flags & kCommandClearFault)) return false;  // clear only while disabled
  for (std::int16_t v : c.dac) {
    if (!dac_valid(v)) return false;
    if (!enabled && v != 0) return false;
  }
  return true;
}
constexpr bool source_valid(std::uint8_t s) noexcept {
  return s <= 6 || s == 15;
}
constexpr bool reason_valid(std::uint8_t r) noexcept {
  return r >= 1 && r <= 5;
}
/// A data frame with an 11-bit identifier whose flags a CAN controller could have produced: no
/// unknown flag bit, BRS and ESI only on FD frames (can_frame_valid's flag rules; the decoders
/// check the exact identifier and length themselves). Found by fuzz/fuzz_can_command: without
/// the flag rules the decoders accepted e.g. a classic part A carrying the FD-only BRS bit.
constexpr bool plain_standard(const CanFrame& f) noexcept {
  if ((f.flags & ~kCanFlagsKnown) != 0) return false;
  if (!(f.flags & kCanFlagFd) && (f.flags & (kCanFlagBrs | kCanFlagEsi))) return false;
  return (f.flags & (kCanFlagExtended | kCanFlagRtr)) == 0;
}
}  // namespace detail

// ---- FD command (section 4.1) ----

/// Encodes `c` as the CAN FD command frame (id 0x100, 20 bytes, FD + BRS).
/// Returns Status::out_of_range (and leaves `out`) when `c` breaks a StrutCommand invariant.
constexpr Status encode_command(const StrutCommand& c, CanFrame& out) noexcept {
  if (!detail::command_fields_valid(c)) return Status::out_of_range;
  CanFrame f{};
  f.id = kCanIdCommand;
  f.flags = kCanFlagFd | kCanFlagBrs;
  f.len = static_cast<std::uint8_t>(kCommandFdLen);
  f.data[0] = kProtocolMagic;
  f.data[1] = kProtocolVersion;
  f.data[2] = c.flags;
  f.data[3] = c.status_request;
  detail::put_u16le(&f.data[4], c.sequence);
  for (int i = 0; i < kAmplifierCount; ++i) detail::put_i16le(&f.data[6 + 2 * i], c.dac[i]);
  detail::put_u16le(&f.data[18], detail::command_crc(f.id, f.data.data(), 18));
  out = f;
  return Status::ok;
}

/// Decodes the CAN FD command frame. Writes `out` only when the result is DecodeStatus::ok.
constexpr DecodeStatus decode_command(const CanFrame& f, StrutCommand& out) noexcept {
  if (f.id != kCanIdCommand || (f.flags & kCanFlagExtended)) return DecodeStatus::wrong_id;
  if (!(f.flags & kCanFlagFd) || !detail::plain_standard(f)) return DecodeStatus::wrong_format;
  if (f.len != kCommandFdLen) return DecodeStatus::wrong_length;
  if (f.data[0] != kProtocolMagic) return DecodeStatus::bad_magic;
  if (f.data[1] != kProtocolVersion) return DecodeStatus::bad_version;
  if (detail::get_u16le(&f.data[18]) != detail::command_crc(f.id, f.data.data(), 18)) {
    return DecodeStatus::bad_checksum;
  }
  if ((f.data[2] & ~kCommandFlagsKnown) != 0 || (f.data[3] & ~kStatusRequestAll) != 0) {
    return DecodeStatus::reserved_bits_set;
  }
  StrutCommand c{};
  c.flags = f.data[2];
  c.status_request = f.data[3];
  c.sequence = detail::get_u16le(&f.data[4]);
  for (int i = 0; i < kAmplifierCount; ++i) c.dac[i] = detail::get_i16le(&f.data[6 + 2 * i]);
  if (!detail::command_fields_valid(c)) return DecodeStatus::out_of_range;
  out = c;
  return DecodeStatus::ok;
}

// ---- classic command pair (section 4.2) ----

/// Encodes `c` as the two classic frames (ids 0x101 then 0x102, 8 bytes each). Only the low 8
/// bits of the sequence travel; at most one status request bit may be set (the classic budget).
/// Send part A, then part B, in that order, from one socket, in the same cycle.
/// Returns Status::out_of_range (and leaves both outputs) on a broken invariant.
constexpr Status encode_command_classic(const StrutCommand& c, CanFrame& part_a,
                                        CanFrame& part_b) noexcept {
  if (!detail::command_fields_valid(c)) return Status::out_of_range;
  std::uint8_t poll = 0x0F;  // none
  if (c.status_request != 0) {
    if ((c.status_request & (c.status_request - 1)) != 0) return Status::out_of_range;  // > 1 bit
    poll = 0;
    while (((c.status_request >> poll) & 1u) == 0) ++poll;
  }
  CanFrame a{};
  CanFrame b{};
  a.id = kCanIdCommandClassicA;
  b.id = kCanIdCommandClassicB;
  a.len = b.len = static_cast<std::uint8_t>(kCommandClassicLen);
  a.data[0] = b.data[0] = static_cast<std::uint8_t>(c.sequence & 0xFFu);
  a.data[1] = static_cast<std::uint8_t>((kProtocolVersion << 4) | c.flags);
  b.data[1] = static_cast<std::uint8_t>((kProtocolVersion << 4) | poll);
  for (int i = 0; i < 3; ++i) {
    detail::put_i16le(&a.data[2 + 2 * i], c.dac[i]);
    detail::put_i16le(&b.data[2 + 2 * i], c.dac[3 + i]);
  }
  part_a = a;
  part_b = b;
  return Status::ok;
}

/// Receiver side of the classic latch rule: part A (0x101) is buffered; part B (0x102) with the
/// same 8-bit sequence completes the command and all six amplifiers apply it at that moment.
/// Fixed-size state, no allocation.
class ClassicCommandLatch {
 public:
  /// Feeds a classic command frame. On DecodeStatus::ok, `latched` tells whether `out` now holds
  /// a complete command (true only on a matching part B; `out` is untouched otherwise). Any
  /// rejected part discards a buffered part A, so a half from another cycle can never complete it.
  constexpr DecodeStatus push(const CanFrame& f, StrutCommand& out, bool& latched) noexcept {
    latched = false;
    const bool is_a = f.id == kCanIdCommandClassicA;
    if ((!is_a && f.id != kCanIdCommandClassicB) || (f.flags & kCanFlagExtended))
      return DecodeStatus::wrong_id;
    const DecodeStatus st = check(f, is_a);
    if (st != DecodeStatus::ok) {
      have_a_ = false;
      return st;
    }
    if (is_a) {
      have_a_ = true;
      seq_ = f.data[0];
      flags_ = static_cast<std::uint8_t>(f.data[1] & 0x0Fu);
      for (int i = 0; i < 3; ++i) dac_a_[i] = detail::get_i16le(&f.data[2 + 2 * i]);
      return DecodeStatus::ok;
    }
    if (!have_a_ || seq_ != f.data[0]) {
      have_a_ = false;
      return DecodeStatus::unmatched_half;
    }
    have_a_ = false;
    StrutCommand c{};
    c.sequence = seq_;
    c.flags = flags_;
    const std::uint8_t poll = static_cast<std::uint8_t>(f.data[1] & 0x0Fu);
    c.status_request = poll == 0x0F ? std::uint8_t{0} : static_cast<std::uint8_t>(1u << poll);
    for (int i = 0; i < 3; ++i) {
      c.dac[i] = dac_a_[i];
      c.dac[3 + i] = detail::get_i16le(&f.data[2 + 2 * i]);
    }
    if (!detail::command_fields_valid(c))
      return DecodeStatus::out_of_range;  // e.g. safe A, nonzero B
    out = c;
    latched = true;
    return DecodeStatus::ok;
  }

  /// Forgets a buffered part A.
  constexpr void reset() noexcept { have_a_ = false; }
  /// True while a part A waits for its part B.
  constexpr bool pending() const noexcept { return have_a_; }

 private:
  static constexpr DecodeStatus check(const CanFrame& f, bool is_a) noexcept {
    if ((f.flags & kCanFlagFd) || !detail::plain_standard(f)) return DecodeStatus::wrong_format;
    if (f.len != kCommandClassicLen) return DecodeStatus::wrong_length;
    if ((f.data[1] >> 4) != kProtocolVersion) return DecodeStatus::bad_version;
    const std::uint8_t low = static_cast<std::uint8_t>(f.data[1] & 0x0Fu);
    if (is_a && (low & ~kCommandFlagsKnown) != 0) return DecodeStatus::reserved_bits_set;
    if (!is_a && low > 5 && low != 0x0F) return DecodeStatus::out_of_range;
    for (int i = 0; i < 3; ++i) {
      if (!detail::dac_valid(detail::get_i16le(&f.data[2 + 2 * i])))
        return DecodeStatus::out_of_range;
    }
    return DecodeStatus::ok;
  }

  bool have_a_ = false;
  std::uint8_t seq_ = 0;
  std::uint8_t flags_ = 0;
  std::array<std::int16_t, 3> dac_a_{};
};

// ---- status (section 4.3) ----

/// Encodes amplifier status `s` (id 0x180 + index, 8 bytes; FD + BRS or classic).
/// Returns Status::out_of_range (and leaves `out`) on a broken AmplifierStatus invariant.
constexpr Status encode_status(const AmplifierStatus& s, CanFrame& out,
                               FrameFormat fmt = FrameFormat::fd) noexcept {
  const auto state = static_cast<std::uint8_t>(s.state);
  if (s.index >= kAmplifierCount || state > 2 || (s.faults & ~kFaultKnownMask) != 0 ||
      !detail::dac_valid(s.measured_current) ||
      ((s.faults & kFaultLatchingMask) != 0) != (s.state == AmplifierState::faulted)) {
    return Status::out_of_range;
  }
  CanFrame f{};
  f.id = kCanIdStatusBase + s.index;
  f.flags = fmt == FrameFormat::fd ? static_cast<std::uint8_t>(kCanFlagFd | kCanFlagBrs)
                                   : std::uint8_t{0};
  f.len = static_cast<std::uint8_t>(kStatusLen);
  f.data[0] = static_cast<std::uint8_t>((kProtocolVersion << 4) | state);
  f.data[1] = s.faults;
  detail::put_i16le(&f.data[2], s.measured_current);
  detail::put_u16le(&f.data[4], s.last_sequence);
  f.data[6] = s.heartbeat;
  f.data[7] = detail::short_frame_crc(f.id, f.data.data(), 7);
  out = f;
  return Status::ok;
}

/// Decodes a status frame of any amplifier (classic or FD). Writes `out` only on DecodeStatus::ok.
constexpr DecodeStatus decode_status(const CanFrame& f, AmplifierStatus& out) noexcept {
  if (f.id < kCanIdStatusBase || f.id >= kCanIdStatusBase + kAmplifierCount ||
      (f.flags & kCanFlagExtended)) {
    return DecodeStatus::wrong_id;
  }
  if (!detail::plain_standard(f)) return DecodeStatus::wrong_format;
  if (f.len != kStatusLen) return DecodeStatus::wrong_length;
  if ((f.data[0] >> 4) != kProtocolVersion) return DecodeStatus::bad_version;
  if (f.data[7] != detail::short_frame_crc(f.id, f.data.data(), 7))
    return DecodeStatus::bad_checksum;
  if ((f.data[1] & ~kFaultKnownMask) != 0) return DecodeStatus::reserved_bits_set;
  const std::uint8_t state = static_cast<std::uint8_t>(f.data[0] & 0x0Fu);
  if (state > 2) return DecodeStatus::out_of_range;
  AmplifierStatus s{};
  s.index = static_cast<std::uint8_t>(f.id - kCanIdStatusBase);
  s.state = static_cast<AmplifierState>(state);
  s.faults = f.data[1];
  s.measured_current = detail::get_i16le(&f.data[2]);
  s.last_sequence = detail::get_u16le(&f.data[4]);
  s.heartbeat = f.data[6];
  if (!detail::dac_valid(s.measured_current) ||
      ((s.faults & kFaultLatchingMask) != 0) != (s.state == AmplifierState::faulted)) {
    return DecodeStatus::out_of_range;
  }
  out = s;
  return DecodeStatus::ok;
}

// ---- thermal status (section 4.6) ----

namespace detail {
constexpr bool thermal_fields_valid(const ThermalStatus& t) noexcept {
  return t.index < kAmplifierCount && (t.flags & ~kThermalFlagsKnown) == 0 &&
         t.winding_centi_c >= kCentiCelsiusMin && t.housing_centi_c >= kCentiCelsiusMin &&
         t.current_limit >= 0 &&
         ((t.flags & kThermalDerating) != 0) == (t.current_limit < kDacMaxCount);
}
}  // namespace detail

/// Encodes thermal status `t` (id 0x190 + index, 8 bytes; FD + BRS or classic).
/// Returns Status::out_of_range (and leaves `out`) on a broken ThermalStatus invariant.
constexpr Status encode_thermal(const ThermalStatus& t, CanFrame& out,
                                FrameFormat fmt = FrameFormat::fd) noexcept {
  if (!detail::thermal_fields_valid(t)) return Status::out_of_range;
  CanFrame f{};
  f.id = kCanIdThermalBase + t.index;
  f.flags = fmt == FrameFormat::fd ? static_cast<std::uint8_t>(kCanFlagFd | kCanFlagBrs)
                                   : std::uint8_t{0};
  f.len = static_cast<std::uint8_t>(kThermalLen);
  f.data[0] = static_cast<std::uint8_t>((kProtocolVersion << 4) | t.flags);
  detail::put_i16le(&f.data[1], t.winding_centi_c);
  detail::put_i16le(&f.data[3], t.housing_centi_c);
  detail::put_i16le(&f.data[5], t.current_limit);
  f.data[7] = detail::short_frame_crc(f.id, f.data.data(), 7);
  out = f;
  return Status::ok;
}

/// Decodes a thermal status frame of any amplifier (classic or FD). Writes `out` only on
/// DecodeStatus::ok.
constexpr DecodeStatus decode_thermal(const CanFrame& f, ThermalStatus& out) noexcept {
  if (f.id < kCanIdThermalBase || f.id >= kCanIdThermalBase + kAmplifierCount ||
      (f.flags & kCanFlagExtended)) {
    return DecodeStatus::wrong_id;
  }
  if (!detail::plain_standard(f)) return DecodeStatus::wrong_format;
  if (f.len != kThermalLen) return DecodeStatus::wrong_length;
  if ((f.data[0] >> 4) != kProtocolVersion) return DecodeStatus::bad_version;
  if (f.data[7] != detail::short_frame_crc(f.id, f.data.data(), 7))
    return DecodeStatus::bad_checksum;
  if ((f.data[0] & 0x0Fu & ~kThermalFlagsKnown) != 0) return DecodeStatus::reserved_bits_set;
  ThermalStatus t{};
  t.index = static_cast<std::uint8_t>(f.id - kCanIdThermalBase);
  t.flags = static_cast<std::uint8_t>(f.data[0] & 0x0Fu);
  t.winding_centi_c = detail::get_i16le(&f.data[1]);
  t.housing_centi_c = detail::get_i16le(&f.data[3]);
  t.current_limit = detail::get_i16le(&f.data[5]);
  if (!detail::thermal_fields_valid(t)) return DecodeStatus::out_of_range;
  out = t;
  return DecodeStatus::ok;
}

// ---- emergency (section 4.4) ----

/// Encodes emergency stop `e` (id 0x080, 8 bytes). Returns Status::out_of_range on a bad source,
/// reason or fault field (and leaves `out`).
constexpr Status encode_emergency(const EmergencyStop& e, CanFrame& out,
                                  FrameFormat fmt = FrameFormat::fd) noexcept {
  const auto src = static_cast<std::uint8_t>(e.source);
  const auto why = static_cast<std::uint8_t>(e.reason);
  if (!detail::source_valid(src) || !detail::reason_valid(why) ||
      (e.faults & ~kFaultKnownMask) != 0) {
    return Status::out_of_range;
  }
  CanFrame f{};
  f.id = kCanIdEmergency;
  f.flags = fmt == FrameFormat::fd ? static_cast<std::uint8_t>(kCanFlagFd | kCanFlagBrs)
                                   : std::uint8_t{0};
  f.len = static_cast<std::uint8_t>(kEmergencyLen);
  f.data[0] = static_cast<std::uint8_t>((kProtocolVersion << 4) | src);
  f.data[1] = why;
  f.data[2] = e.faults;
  f.data[3] = 0;
  detail::put_u16le(&f.data[4], e.sequence);
  f.data[6] = e.repeat;
  f.data[7] = detail::short_frame_crc(f.id, f.data.data(), 7);
  out = f;
  return Status::ok;
}

/// Decodes an emergency frame (classic or FD). Writes `out` only on DecodeStatus::ok.
constexpr DecodeStatus decode_emergency(const CanFrame& f, EmergencyStop& out) noexcept {
  if (f.id != kCanIdEmergency || (f.flags & kCanFlagExtended)) return DecodeStatus::wrong_id;
  if (!detail::plain_standard(f)) return DecodeStatus::wrong_format;
  if (f.len != kEmergencyLen) return DecodeStatus::wrong_length;
  if ((f.data[0] >> 4) != kProtocolVersion) return DecodeStatus::bad_version;
  if (f.data[7] != detail::short_frame_crc(f.id, f.data.data(), 7))
    return DecodeStatus::bad_checksum;
  if (f.data[3] != 0 || (f.data[2] & ~kFaultKnownMask) != 0) return DecodeStatus::reserved_bits_set;
  const std::uint8_t src = static_cast<std::uint8_t>(f.data[0] & 0x0Fu);
  if (!detail::source_valid(src) || !detail::reason_valid(f.data[1]))
    return DecodeStatus::out_of_range;
  EmergencyStop e{};
  e.source = static_cast<EmergencySource>(src);
  e.reason = static_cast<EmergencyReason>(f.data[1]);
  e.faults = f.data[2];
  e.sequence = detail::get_u16le(&f.data[4]);
  e.repeat = f.data[6];
  out = e;
  return DecodeStatus::ok;
}

}  // namespace bus
}  // namespace primap
