#pragma once
/// \file can_messages.hpp
/// The amplifier bus protocol's messages (docs/can-protocol.md sections 2 and 4): identifiers,
/// constants, flag and fault bits, the message types with their invariants, and which message an
/// identifier carries. Their wire form is can_codec.hpp. Part of can_protocol.hpp.

#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "primap/status.hpp"
#include "primap_bus/can_frame.hpp"

namespace primap {
namespace bus {

// ------------------------------------------------------------------------------------------------
// Identifiers and constants (docs/can-protocol.md section 2)
// ------------------------------------------------------------------------------------------------

inline constexpr int kAmplifierCount = 6;                      ///< one amplifier per strut
inline constexpr std::uint32_t kCanIdEmergency = 0x080;        ///< emergency stop, any node
inline constexpr std::uint32_t kCanIdCommand = 0x100;          ///< CAN FD command, all six struts
inline constexpr std::uint32_t kCanIdCommandClassicA = 0x101;  ///< classic command, struts 0..2
inline constexpr std::uint32_t kCanIdCommandClassicB =
    0x102;                                                ///< classic command, struts 3..5 (latch)
inline constexpr std::uint32_t kCanIdStatusBase = 0x180;  ///< status of amplifier i is 0x180 + i
inline constexpr std::uint32_t kCanIdThermalBase =
    0x190;  ///< thermal status of amplifier i is 0x190 + i

inline constexpr std::uint8_t kProtocolMagic = 0x50;  ///< 'P', first byte of the FD command
inline constexpr std::uint8_t kProtocolVersion = 1;   ///< 4-bit version carried by every frame
inline constexpr std::size_t kCommandFdLen = 20;      ///< [bytes] FD command payload
inline constexpr std::size_t kCommandClassicLen = 8;  ///< [bytes] each classic command half
inline constexpr std::size_t kStatusLen = 8;          ///< [bytes] status payload
inline constexpr std::size_t kThermalLen = 8;         ///< [bytes] thermal status payload
inline constexpr std::size_t kEmergencyLen = 8;       ///< [bytes] emergency payload

/// DAC range [counts]: +/-32767 = +/- full scale. -32768 is never sent (keeps the range
/// symmetric, so negating a command cannot overflow) and is rejected by the decoders.
inline constexpr std::int16_t kDacMaxCount = 32767;

/// Command flags (StrutCommand::flags).
inline constexpr std::uint8_t kCommandEnable =
    0x01;  ///< drive the commanded currents; clear = safe
inline constexpr std::uint8_t kCommandClearFault =
    0x02;  ///< clear latched faults (only with enable clear)
inline constexpr std::uint8_t kCommandFlagsKnown = kCommandEnable | kCommandClearFault;
/// StrutCommand::status_request: bit i asks amplifier i for its status after it latches.
inline constexpr std::uint8_t kStatusRequestAll = 0x3F;

/// Amplifier fault bits (AmplifierStatus::faults, EmergencyStop::faults). Bits 0..4 latch: the
/// amplifier drives zero current until a clear-fault command. Bits 5 and 6 are warnings.
inline constexpr std::uint8_t kFaultOvercurrent = 0x01;
inline constexpr std::uint8_t kFaultOvertemperature = 0x02;
inline constexpr std::uint8_t kFaultSupply = 0x04;          ///< supply under/over voltage
inline constexpr std::uint8_t kFaultCommandTimeout = 0x08;  ///< watchdog: no valid command in time
inline constexpr std::uint8_t kFaultEmergency = 0x10;       ///< an emergency frame was received
inline constexpr std::uint8_t kWarningBadCommand = 0x20;    ///< last command frame was rejected
/// The thermal protection limits the current below full scale (section 5.9; CiA 402 statusword
/// bit 11 "internal limit active"). Not latching: it follows the winding temperature.
inline constexpr std::uint8_t kWarningDerating = 0x40;
inline constexpr std::uint8_t kFaultLatchingMask = 0x1F;
inline constexpr std::uint8_t kFaultKnownMask = 0x7F;

/// Thermal status flags (ThermalStatus::flags, section 4.6).
inline constexpr std::uint8_t kThermalWarning =
    0x01;  ///< winding at or above the warning temperature
inline constexpr std::uint8_t kThermalDerating = 0x02;  ///< current limit below full scale
inline constexpr std::uint8_t kThermalOvertemperature =
    0x04;  ///< winding at or above the fault temperature
inline constexpr std::uint8_t kThermalFlagsKnown =
    kThermalWarning | kThermalDerating | kThermalOvertemperature;
/// Lowest temperature a thermal status can carry: absolute zero in 0.01 C.
inline constexpr std::int16_t kCentiCelsiusMin = -27315;

// ------------------------------------------------------------------------------------------------
// Message types (docs/can-protocol.md section 4)
// ------------------------------------------------------------------------------------------------

/// Frame format used to send short (8-byte) messages: classic CAN, or CAN FD with bit-rate switch.
enum class FrameFormat : std::uint8_t { classic, fd };

/// One cycle's command to all six amplifiers (docs/can-protocol.md section 4.1).
/// Invariants (checked by encoders and decoders): every dac entry in [-32767, 32767]; only
/// kCommandFlagsKnown flags; status_request within kStatusRequestAll; when kCommandEnable is clear
/// (the safe command) every dac entry is 0.
struct StrutCommand {
  std::uint16_t sequence = 0;                       ///< incremented by 1 per cycle, wraps at 2^16
  std::uint8_t flags = 0;                           ///< kCommand* bits
  std::uint8_t status_request = 0;                  ///< bit i: amplifier i reports after latching
  std::array<std::int16_t, kAmplifierCount> dac{};  ///< [counts] per strut, 32767 = full scale
};

/// The safe (zero-current) command: enable clear, all counts zero.
constexpr StrutCommand make_safe_command(std::uint16_t sequence, std::uint8_t status_request = 0,
                                         bool clear_fault = false) noexcept {
  StrutCommand c{};
  c.sequence = sequence;
  c.flags = clear_fault ? kCommandClearFault : std::uint8_t{0};
  c.status_request = status_request;
  return c;
}

/// Status request mask for cycle `cycle` when `per_cycle` (0..6) amplifiers are polled per cycle in
/// round robin: amplifiers (cycle*per_cycle + k) mod 6 for k < per_cycle. Out-of-range per_cycle
/// is clamped to [0, 6].
constexpr std::uint8_t round_robin_status_request(std::uint64_t cycle, int per_cycle = 1) noexcept {
  if (per_cycle <= 0) return 0;
  if (per_cycle >= kAmplifierCount) return kStatusRequestAll;
  std::uint8_t mask = 0;
  const std::uint64_t first = (cycle % kAmplifierCount) * static_cast<std::uint64_t>(per_cycle);
  for (int k = 0; k < per_cycle; ++k) {
    mask = static_cast<std::uint8_t>(
        mask | (1u << ((first + static_cast<std::uint64_t>(k)) % kAmplifierCount)));
  }
  return mask;
}

/// Amplifier state carried in a status frame.
enum class AmplifierState : std::uint8_t { disabled = 0, enabled = 1, faulted = 2 };

/// Status report of one amplifier (docs/can-protocol.md section 4.3).
/// Invariants: index < 6; faults within kFaultKnownMask; state == faulted exactly when a latching
/// fault bit is set; measured_current in [-32767, 32767].
struct AmplifierStatus {
  std::uint8_t index = 0;  ///< amplifier / strut 0..5 (from the identifier)
  AmplifierState state = AmplifierState::disabled;
  std::uint8_t faults = 0;            ///< kFault* / kWarning* bits
  std::int16_t measured_current = 0;  ///< [counts] same scale as the DAC (32767 = 2.5 A)
  std::uint16_t last_sequence = 0;    ///< sequence of the last command latched
  std::uint8_t heartbeat = 0;         ///< +1 per status frame sent, wraps at 256
};

/// Thermal status of one amplifier's coil (docs/can-protocol.md section 4.6): the winding and
/// housing temperatures of the amplifier's thermal model (model/thermal.hpp), the current limit
/// its protection allows now, and flags.
/// Invariants: index < 6; flags within kThermalFlagsKnown; temperatures >= kCentiCelsiusMin;
/// current_limit in [0, 32767]; kThermalDerating set exactly when current_limit < 32767.
struct ThermalStatus {
  std::uint8_t index = 0;               ///< amplifier / strut 0..5 (from the identifier)
  std::uint8_t flags = 0;               ///< kThermal* bits
  std::int16_t winding_centi_c = 2500;  ///< [0.01 C] winding temperature
  std::int16_t housing_centi_c = 2500;  ///< [0.01 C] housing temperature
  std::int16_t current_limit =
      kDacMaxCount;  ///< [counts] |current| allowed now, same scale as the DAC
};

/// [C] of a temperature field in 0.01 C.
constexpr double celsius_from_centi(std::int16_t centi) noexcept {
  return 0.01 * centi;
}

/// [0.01 C] nearest field value for `celsius` [C]. Returns Status::non_finite_input (and leaves
/// `out`) for NaN, Status::saturated with `out` at the range's end outside
/// [kCentiCelsiusMin, 32767] (-273.15 .. 327.67 C; +Inf saturates high), else Status::ok.
inline Status centi_from_celsius(double celsius, std::int16_t& out) noexcept {
  if (std::isnan(celsius)) return Status::non_finite_input;
  const double x = std::round(celsius * 100.0);
  if (!(x <= 32767.0)) {
    out = 32767;
    return Status::saturated;
  }
  if (x < kCentiCelsiusMin) {
    out = kCentiCelsiusMin;
    return Status::saturated;
  }
  out = static_cast<std::int16_t>(x);
  return Status::ok;
}

/// Who sent an emergency frame.
enum class EmergencySource : std::uint8_t {
  controller = 0,      ///< the control daemon
  amplifier0 = 1,      ///< amplifier i is amplifier0 + i (1..6)
  operator_stop = 15,  ///< an external stop button / supervisor
};
/// Why.
enum class EmergencyReason : std::uint8_t {
  operator_request = 1,  ///< stop button or supervisor
  controller_fault = 2,  ///< daemon detected a fault (deadline overrun, non-finite output, ...)
  amplifier_fault = 3,   ///< an amplifier latched a fault (faults field says which)
  watchdog = 4,          ///< command watchdog expired
  shutdown = 5,          ///< orderly stop
};

/// Emergency stop (docs/can-protocol.md section 4.4). Every amplifier that receives one drives
/// zero current and latches kFaultEmergency.
struct EmergencyStop {
  EmergencySource source = EmergencySource::controller;
  EmergencyReason reason = EmergencyReason::operator_request;
  std::uint8_t faults = 0;     ///< amplifier fault bits when source is an amplifier, else 0
  std::uint16_t sequence = 0;  ///< last command sequence sent (controller) or latched (amplifier)
  std::uint8_t repeat = 0;     ///< repetition counter: an emergency is sent several times
};
/// Which protocol message an identifier carries (dispatch helper for receive loops).
enum class MessageKind : std::uint8_t {
  unknown,
  emergency,
  command,
  command_classic_a,
  command_classic_b,
  status,
  thermal
};

constexpr MessageKind message_kind(const CanFrame& f) noexcept {
  if (f.flags & kCanFlagExtended) return MessageKind::unknown;
  if (f.id == kCanIdEmergency) return MessageKind::emergency;
  if (f.id == kCanIdCommand) return MessageKind::command;
  if (f.id == kCanIdCommandClassicA) return MessageKind::command_classic_a;
  if (f.id == kCanIdCommandClassicB) return MessageKind::command_classic_b;
  if (f.id >= kCanIdStatusBase && f.id < kCanIdStatusBase + kAmplifierCount)
    return MessageKind::status;
  if (f.id >= kCanIdThermalBase && f.id < kCanIdThermalBase + kAmplifierCount)
    return MessageKind::thermal;
  return MessageKind::unknown;
}

}  // namespace bus
}  // namespace primap
