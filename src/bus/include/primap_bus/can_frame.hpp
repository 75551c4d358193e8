#pragma once
/// \file can_frame.hpp
/// The raw CAN / CAN FD frame as the bus layer moves it, independent of the protocol carried:
/// flags, identifier widths, legal payload lengths, structural validity. Part of
/// can_protocol.hpp (docs/can-protocol.md).

#include <array>
#include <cstddef>
#include <cstdint>
#include <type_traits>

namespace primap {
namespace bus {

// ------------------------------------------------------------------------------------------------
// Raw frame
// ------------------------------------------------------------------------------------------------

/// CanFrame::flags bits.
inline constexpr std::uint8_t kCanFlagFd = 0x01;   ///< CAN FD frame (FDF); else classic CAN
inline constexpr std::uint8_t kCanFlagBrs = 0x02;  ///< FD only: data phase at the data bit rate
inline constexpr std::uint8_t kCanFlagEsi = 0x04;  ///< FD only: sender is error passive
inline constexpr std::uint8_t kCanFlagExtended = 0x08;  ///< 29-bit identifier; else 11-bit
inline constexpr std::uint8_t kCanFlagRtr = 0x10;       ///< classic only: remote request frame
inline constexpr std::uint8_t kCanFlagsKnown =
    kCanFlagFd | kCanFlagBrs | kCanFlagEsi | kCanFlagExtended | kCanFlagRtr;

inline constexpr std::uint32_t kCanStandardIdMask = 0x7FFu;       ///< 11-bit identifier range
inline constexpr std::uint32_t kCanExtendedIdMask = 0x1FFFFFFFu;  ///< 29-bit identifier range
inline constexpr std::size_t kCanClassicMaxLen = 8;               ///< [bytes]
inline constexpr std::size_t kCanFdMaxLen = 64;                   ///< [bytes]

/// One CAN or CAN FD frame as the bus layer moves it (transport independent).
/// Invariant when valid (see can_frame_valid): `id` fits the identifier width chosen by
/// kCanFlagExtended, `len` is a legal payload length for the format, bytes of `data` at and past
/// `len` are ignored.
struct CanFrame {
  std::uint32_t id = 0;                 ///< identifier without flag bits
  std::uint8_t flags = 0;               ///< kCanFlag* bits
  std::uint8_t len = 0;                 ///< [bytes] payload length
  std::array<std::uint8_t, 64> data{};  ///< payload; only the first `len` bytes are meaningful
};
static_assert(std::is_trivially_copyable_v<CanFrame>, "CanFrame is copied as plain bytes");

/// True when `n` is a payload length a CAN FD frame can carry (0..8, 12, 16, 20, 24, 32, 48, 64).
constexpr bool can_fd_length_valid(std::size_t n) noexcept {
  return n <= 8 || n == 12 || n == 16 || n == 20 || n == 24 || n == 32 || n == 48 || n == 64;
}

/// Smallest legal CAN FD payload length >= n (the controller pads up to it); 0 when n > 64.
constexpr std::size_t can_fd_round_up_length(std::size_t n) noexcept {
  constexpr std::size_t steps[] = {12, 16, 20, 24, 32, 48, 64};
  if (n <= 8) return n;
  for (std::size_t s : steps) {
    if (n <= s) return s;
  }
  return 0;
}

/// Structural validity of a frame, independent of this protocol: identifier width, payload
/// length for the format, no unknown flag bits, BRS/ESI only on FD, RTR only on classic.
constexpr bool can_frame_valid(const CanFrame& f) noexcept {
  if ((f.flags & ~kCanFlagsKnown) != 0) return false;
  const std::uint32_t mask = (f.flags & kCanFlagExtended) ? kCanExtendedIdMask : kCanStandardIdMask;
  if ((f.id & ~mask) != 0) return false;
  if (f.flags & kCanFlagFd) {
    if (f.flags & kCanFlagRtr) return false;
    return can_fd_length_valid(f.len);
  }
  if (f.flags & (kCanFlagBrs | kCanFlagEsi)) return false;
  return f.len <= kCanClassicMaxLen;
}
}  // namespace bus
}  // namespace primap
