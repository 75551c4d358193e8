#pragma once
/// \file can_params.hpp
/// The amplifier bus's physical and timing parameters and the DAC scaling they give
/// (docs/can-protocol.md sections 3 and 7). Part of can_protocol.hpp.

#include <cmath>
#include <cstdint>
#include <string>

#include "primap/model/rig.hpp"
#include "primap/status.hpp"
#include "primap_bus/can_messages.hpp"

namespace primap {
namespace bus {

// ------------------------------------------------------------------------------------------------
// Parameters (proposed; docs/can-protocol.md sections 3 and 7)
// ------------------------------------------------------------------------------------------------

/// Physical and timing parameters of the amplifier bus, all proposed (docs/rig-model.md) unless
/// noted; a user with a real rig replaces them. Validate with validate_can_protocol_params().
struct CanProtocolParams {
  /// The actuator chain (include/primap/model/rig.hpp): DAC volts and amplifier gain give the
  /// current scale of the command and status frames.
  ActuatorChain actuator{};
  double loop_rate_hz = 2000.0;        ///< [Hz] one command per cycle (paper: 2 kHz)
  double nominal_bitrate_bps = 1.0e6;  ///< [bit/s] arbitration phase / classic CAN
  double data_bitrate_bps = 5.0e6;     ///< [bit/s] CAN FD data phase (with BRS)
  int watchdog_cycles = 10;            ///< [cycles] no valid command this long: zero current (5 ms)
  int status_frames_per_cycle = 1;     ///< [frames] statuses polled per cycle, 0..6 (round robin)
};

/// Throws primap::invalid_argument naming the first bad field, its value and what is allowed.
inline void validate_can_protocol_params(const CanProtocolParams& p) {
  auto positive = [](double v, const char* name, const char* unit) {
    if (!(std::isfinite(v) && v > 0.0)) {
      throw invalid_argument(std::string("CanProtocolParams::") + name + " = " + std::to_string(v) +
                             ": must be finite and > 0 " + unit);
    }
  };
  p.actuator.validate("CanProtocolParams::actuator");
  positive(p.loop_rate_hz, "loop_rate_hz", "[Hz]");
  positive(p.nominal_bitrate_bps, "nominal_bitrate_bps", "[bit/s]");
  positive(p.data_bitrate_bps, "data_bitrate_bps", "[bit/s]");
  if (p.data_bitrate_bps < p.nominal_bitrate_bps) {
    throw invalid_argument(
        "CanProtocolParams::data_bitrate_bps = " + std::to_string(p.data_bitrate_bps) +
        ": must be >= nominal_bitrate_bps = " + std::to_string(p.nominal_bitrate_bps));
  }
  if (p.watchdog_cycles < 1 || p.watchdog_cycles > 65535) {
    throw invalid_argument("CanProtocolParams::watchdog_cycles = " +
                           std::to_string(p.watchdog_cycles) + ": must be in [1, 65535] cycles");
  }
  if (p.status_frames_per_cycle < 0 || p.status_frames_per_cycle > kAmplifierCount) {
    throw invalid_argument("CanProtocolParams::status_frames_per_cycle = " +
                           std::to_string(p.status_frames_per_cycle) + ": must be in [0, 6]");
  }
}

// ------------------------------------------------------------------------------------------------
// Scaling (docs/can-protocol.md section 3)
// ------------------------------------------------------------------------------------------------

/// [A] coil current per DAC count: full scale volts x amplifier gain / 32767.
constexpr double amps_per_count(const CanProtocolParams& p = {}) noexcept {
  return p.actuator.dac_full_scale_volts * p.actuator.amplifier_gain_a_per_v / kDacMaxCount;
}
/// [V] DAC output for `counts`.
constexpr double volts_from_counts(std::int16_t counts, const CanProtocolParams& p = {}) noexcept {
  return p.actuator.dac_full_scale_volts * counts / kDacMaxCount;
}
/// [A] commanded (or measured) coil current for `counts`.
constexpr double amps_from_counts(std::int16_t counts, const CanProtocolParams& p = {}) noexcept {
  return amps_per_count(p) * counts;
}
/// [percent] the paper's "strut input": 100 x DAC input / maximum DAC input (paper, Sec. 5 plots).
constexpr double percent_from_counts(std::int16_t counts) noexcept {
  return 100.0 * counts / kDacMaxCount;
}

/// [counts] nearest DAC count for a coil current `amps` [A].
/// Returns Status::non_finite_input (and leaves `counts`) for NaN/Inf, Status::saturated with
/// `counts` = +/-32767 beyond full scale, else Status::ok.
inline Status counts_from_amps(double amps, std::int16_t& counts,
                               const CanProtocolParams& p = {}) noexcept {
  if (!std::isfinite(amps)) return Status::non_finite_input;
  const double x = std::round(amps / amps_per_count(p));
  if (x > kDacMaxCount) {
    counts = kDacMaxCount;
    return Status::saturated;
  }
  if (x < -kDacMaxCount) {
    counts = static_cast<std::int16_t>(-kDacMaxCount);
    return Status::saturated;
  }
  counts = static_cast<std::int16_t>(x);
  return Status::ok;
}

/// [counts] nearest DAC count for a DAC voltage `volts` [V]; same contract as counts_from_amps.
inline Status counts_from_volts(double volts, std::int16_t& counts,
                                const CanProtocolParams& p = {}) noexcept {
  if (!std::isfinite(volts)) return Status::non_finite_input;
  return counts_from_amps(volts * p.actuator.amplifier_gain_a_per_v, counts, p);
}

}  // namespace bus
}  // namespace primap
