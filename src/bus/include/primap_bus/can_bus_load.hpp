#pragma once
/// \file can_bus_load.hpp
/// The amplifier bus's load: worst-case frame lengths on the wire and the fraction of bus time
/// the protocol uses per cycle (docs/can-protocol.md section 7). Part of can_protocol.hpp.

#include <cstdint>

#include "primap_bus/can_messages.hpp"
#include "primap_bus/can_params.hpp"

namespace primap {
namespace bus {

// ------------------------------------------------------------------------------------------------
// Bus load (docs/can-protocol.md section 7)
// ------------------------------------------------------------------------------------------------

/// Worst-case length of one frame on the wire, split by bit rate phase.
struct FrameBits {
  int nominal_bits = 0;  ///< [bits] sent at the nominal (arbitration) bit rate
  int data_bits = 0;     ///< [bits] sent at the data bit rate when BRS is set (else nominal)
  constexpr int total() const noexcept { return nominal_bits + data_bits; }
};

/// Worst-case bits of a classic CAN data frame with `payload_bytes` (0..8), including the
/// worst-case stuff bits and the 3-bit interframe space:
///   g + 8n + 13 + floor((g + 8n - 1) / 4),  g = 34 (11-bit id) or 54 (29-bit id),
/// where g counts the stuffed control bits (SOF..CRC) and 13 = CRC delimiter, ACK slot, ACK
/// delimiter, 7 EOF, 3 IFS. 8 bytes, 11-bit id: 135 bits. Returns {0, 0} for n outside 0..8.
constexpr FrameBits classic_frame_bits(int payload_bytes, bool extended_id = false) noexcept {
  if (payload_bytes < 0 || payload_bytes > 8) return {};
  const int g = extended_id ? 54 : 34;
  const int stuffed = g + 8 * payload_bytes;
  return {stuffed + 13 + (stuffed - 1) / 4, 0};
}

/// Worst-case bits of a CAN FD data frame (ISO 11898-1:2015 CRC field) with `payload_bytes`
/// rounded up to a legal FD length:
///   a = 17 (11-bit id: SOF, 11 id, RRS, IDE, FDF, res, BRS) or 36 (29-bit id) stuffed header bits,
///   dynamic stuffing over a + 5 + 8n bits (header, ESI, 4 DLC, data): S = floor((a + 4 + 8n) / 4),
///   of which s_a = floor((a - 1) / 4) fall inside the header and are counted at the nominal rate,
///   CRC field = 4 stuff-count bits + 17 (n <= 16) or 21 CRC bits + 6 or 7 fixed stuff bits = 27 /
///   32, nominal = a + s_a + 13 (CRC delimiter, ACK, ACK delimiter, 7 EOF, 3 IFS), data = 5 + 8n +
///   (S - s_a) + CRC field.
/// Counting BRS and the CRC delimiter whole at the nominal rate makes this an upper bound.
/// 20 bytes: 34 nominal + 238 data; 8 bytes: 34 + 113. Returns {0, 0} for n outside 0..64.
constexpr FrameBits fd_frame_bits(int payload_bytes, bool extended_id = false) noexcept {
  if (payload_bytes < 0 || payload_bytes > 64) return {};
  const int n = static_cast<int>(can_fd_round_up_length(static_cast<std::size_t>(payload_bytes)));
  const int a = extended_id ? 36 : 17;
  const int stuff_total = (a + 5 + 8 * n - 1) / 4;
  const int stuff_header = (a - 1) / 4;
  const int crc_field = n <= 16 ? 4 + 17 + 6 : 4 + 21 + 7;
  return {a + stuff_header + 13, 5 + 8 * n + (stuff_total - stuff_header) + crc_field};
}

/// [s] time on the wire of a frame of `bits`; data-phase bits at `data_bps` when `brs`.
constexpr double frame_time_s(FrameBits bits, double nominal_bps, double data_bps,
                              bool brs = true) noexcept {
  return bits.nominal_bits / nominal_bps + bits.data_bits / (brs ? data_bps : nominal_bps);
}

/// Fraction of bus time (1.0 = 100 percent) the protocol uses per loop cycle: one command (the FD
/// frame, or the classic pair) plus p.status_frames_per_cycle 8-byte status frames in the same
/// format (FD frames with BRS at p.data_bitrate_bps). Emergency frames are sporadic and excluded.
constexpr double protocol_bus_load(const CanProtocolParams& p, FrameFormat fmt) noexcept {
  double t = 0.0;
  if (fmt == FrameFormat::fd) {
    t = frame_time_s(fd_frame_bits(static_cast<int>(kCommandFdLen)), p.nominal_bitrate_bps,
                     p.data_bitrate_bps) +
        p.status_frames_per_cycle * frame_time_s(fd_frame_bits(static_cast<int>(kStatusLen)),
                                                 p.nominal_bitrate_bps, p.data_bitrate_bps);
  } else {
    const double one =
        frame_time_s(classic_frame_bits(8), p.nominal_bitrate_bps, p.nominal_bitrate_bps, false);
    t = (2 + p.status_frames_per_cycle) * one;
  }
  return t * p.loop_rate_hz;
}

/// Fraction of bus time the thermal status frames use when each of the six amplifiers sends
/// one every `report_period_s` [s] (section 7; 50 ms, the amplifiers' default: 0.68 % on CAN FD,
/// 1.62 % classic). 0 for a non-positive period.
constexpr double thermal_bus_load(const CanProtocolParams& p, FrameFormat fmt,
                                  double report_period_s) noexcept {
  if (!(report_period_s > 0.0)) return 0.0;
  const double one = fmt == FrameFormat::fd
                         ? frame_time_s(fd_frame_bits(static_cast<int>(kThermalLen)),
                                        p.nominal_bitrate_bps, p.data_bitrate_bps)
                         : frame_time_s(classic_frame_bits(8), p.nominal_bitrate_bps,
                                        p.nominal_bitrate_bps, false);
  return kAmplifierCount * one / report_period_s;
}
}  // namespace bus
}  // namespace primap
