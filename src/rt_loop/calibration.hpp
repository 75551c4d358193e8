#pragma once
/// \file calibration.hpp
/// The daemon's calibration of the pointing rows Jm over the bus (`--calibrate FILE`,
/// docs/calibration.md) and the loading of an estimate (`--jacobian FILE`).
///
/// ## The sequencer (per cycle, on the real-time thread in place of the loop)
/// CalibrationSequencer::step() is called once per period with the newest PSD sample and the
/// amplifiers' state, and returns the cycle's command frame. It is noexcept, allocation-free
/// (the design and the sums live in fixed arrays, at most kMaxSteps steps), lock-free and does no
/// I/O, like RtCycle::step. Phases:
///  1. `ready`: the safe command (zero current, CLEAR_FAULT for the self-clearing faults, as
///     RtCycle before its first engagement) until all six amplifiers have reported without a
///     latched fault and a fresh PSD sample is in; at most ready_timeout_s, else aborted
///     (`not_ready`).
///  2. `exciting`: step k of the design (model/jacobian_calibration.hpp design_excitation, every
///     strut within +/- fraction x stroke of zero) as DAC words with ENABLE, held for
///     settle_s (the tilt mode rings out: 1.2 s is 6 time constants of the 5%-damped 15.85 Hz
///     mode, 0.25% of a step left) and then for average_s (0.25 s: 4 periods of that mode) while
///     every new PSD sample is summed. The regressor is the displacement of the DAC word actually
///     sent (counts / counts_per_metre), so the DAC's rounding is no error.
///  3. `done` or `aborted`: the safe command (zero current) from that cycle on.
/// Any fault aborts at once, in the cycle that sees it, with the safe command in that cycle's
/// frame: a stale PSD (no fresh sample, by stale_after_ns, for longer than outage_hold_ns: a
/// shorter outage, e.g. a host hiccup, holds the step and averages nothing, as the loop's
/// ride-through does), an invalid sample (out of the sensor's range, flagged, non-finite), an
/// amplifier with a latched fault or an emergency, an amplifier silent while others answer (its
/// last status older than the newest by amplifier_silence_ns, one poll round and
/// silence_grace_ns) or all silent
/// for longer than outage_hold_ns, max_write_failures consecutive failed writes, or the stop
/// request (a shutdown signal). The reason is kept (abort_reason()) and counted.
///
/// ## The estimate (main thread, after the sequencer has finished)
/// estimate() hands the K recorded pairs to estimate_pointing_jacobian (allocates; never on the
/// real-time thread). calibration_json() / write_calibration_file() write it; load_jacobian_file()
/// reads one back for `--jacobian` and refuses (primap::invalid_argument naming the problem) a
/// file that is missing, malformed, of the wrong shape, non-finite, ill-conditioned (checked
/// against the same limits as the estimator) or too far from the nominal Jm.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>

#include "config.hpp"
#include "primap/model/jacobian_calibration.hpp"
#include "primap/model/rig.hpp"
#include "primap_bus/can_protocol.hpp"
#include "primap_msg/messages.hpp"
#include "primap_support/json.hpp"

namespace primap {
namespace daemon {

/// The calibration's configuration (docs/calibration.md; daemon keys --calibrate-*).
struct CalibrationConfig {
  ExcitationPattern pattern = ExcitationPattern::hadamard;
  double fraction = 0.02;        ///< of the stroke, (0, kMaxExcitationFraction]
  int repeats = 2;               ///< of the design, steps x repeats <= kMaxSteps
  double settle_s = 1.2;         ///< per step before averaging [s], 0 .. 10
  double average_s = 0.25;       ///< per step [s], >= 2 periods, <= 10
  double ready_timeout_s = 3.0;  ///< [s] for the amplifiers and the PSD to be ready, 0.1 .. 60
  std::int64_t period_ns = 500000;
  std::int64_t stale_after_ns = 2000000;
  std::int64_t amplifier_silence_ns = 1000000;
  /// A sensor outage or all amplifiers silent together (a host stall) is ridden through this
  /// long, the step held and nothing averaged, as the loop does (--keep-state-within-ms).
  std::int64_t outage_hold_ns = 50000000;
  /// An amplifier behind the others' statuses by more than amplifier_silence_ns + one poll round
  /// + this is gone (--silence-lock-ms, the loop's own "individually silent" limit): a status
  /// delayed by the host's scheduling is not a dead amplifier.
  std::int64_t silence_grace_ns = 10000000;
  int status_polls = 1;  ///< 1..6 per cycle (0 refused: calibration needs liveness)
  int max_write_failures = 3;
  msg::MessageLimits limits{};
  ActuatorChain actuator{};
};

/// Why a calibration stopped before its end.
enum class CalibrationAbort : std::uint8_t {
  none = 0,
  not_ready,
  stale_psd,
  invalid_psd,
  amplifier_fault,
  amplifier_silent,
  write_failures,
  stop_requested,
};
const char* to_string(CalibrationAbort a) noexcept;

enum class CalibrationPhase : std::uint8_t { ready, exciting, done, aborted };
const char* to_string(CalibrationPhase p) noexcept;

/// One cycle's inputs (the real-time thread fills it like RtCycle's CycleInput).
struct CalibrationInput {
  std::int64_t wake_ns = 0;            ///< CLOCK_MONOTONIC [ns]
  msg::PsdSample sample{};             ///< newest from the mailbox (seq < 0: none yet)
  std::uint64_t amplifier_faults = 0;  ///< the packed word of rt_policy.hpp
  std::array<std::int64_t, bus::kAmplifierCount> status_rx_ns{};  ///< -1: never
  bool stop_requested = false;
};

class CalibrationSequencer {
 public:
  static constexpr int kMaxSteps = 192;

  /// Validates `c` and designs the excitation; throws primap::invalid_argument naming the key.
  explicit CalibrationSequencer(const CalibrationConfig& c);

  /// One cycle (file comment). noexcept, allocation-free.
  bus::StrutCommand step(const CalibrationInput& in) noexcept;
  /// After the cycle's write: `failed` frame writes (0 = all reached the bus).
  void on_write_result(int failed) noexcept;
  /// The zero-current frame for shutdown (after done or aborted).
  bus::StrutCommand safe_frame() noexcept;

  CalibrationPhase phase() const noexcept { return phase_; }
  bool finished() const noexcept {
    return phase_ == CalibrationPhase::done || phase_ == CalibrationPhase::aborted;
  }
  CalibrationAbort abort_reason() const noexcept { return abort_; }
  int steps() const noexcept { return steps_; }
  int steps_completed() const noexcept { return completed_; }
  double amplitude_m() const noexcept { return amplitude_m_; }
  std::int64_t cycles() const noexcept { return cycle_; }
  std::int64_t samples_used() const noexcept { return samples_used_; }
  /// Cycles ridden through a sensor outage or an all-silent bus (see the file comment).
  std::int64_t outage_cycles() const noexcept { return outage_cycles_; }
  /// Largest |dl_i| commanded [m] (<= amplitude_m, the stated bound) and largest |DAC word|.
  double max_commanded_m() const noexcept { return max_commanded_m_; }
  int max_counts() const noexcept { return max_counts_; }
  const CalibrationConfig& config() const noexcept { return cfg_; }

  /// The least-squares estimate from the completed steps (allocates: main thread only).
  JacobianEstimate estimate(const JacobianCalibrationOptions& o = {}) const;

 private:
  void abort(CalibrationAbort why) noexcept;
  bus::StrutCommand frame(bool enable, bool clear) noexcept;

  CalibrationConfig cfg_;
  double amplitude_m_ = 0;
  int steps_ = 0;
  std::array<std::array<std::int16_t, 6>, kMaxSteps> counts_{};  // DAC words of each step
  std::array<Eigen::Matrix<double, 6, 1>, kMaxSteps> dl_{};      // their displacements [m]
  std::array<Eigen::Vector2d, kMaxSteps> y_sum_{};
  std::array<int, kMaxSteps> y_n_{};
  std::int64_t settle_ns_ = 0, average_ns_ = 0, ready_timeout_ns_ = 0;

  CalibrationPhase phase_ = CalibrationPhase::ready;
  CalibrationAbort abort_ = CalibrationAbort::none;
  std::int64_t cycle_ = 0;
  std::uint16_t seq_ = 0;
  std::int64_t start_ns_ = -1;
  std::int64_t step_start_ns_ = -1;
  std::int64_t last_fresh_ns_ = -1;  // last cycle with a fresh PSD sample
  int step_ = 0;
  int completed_ = 0;
  std::int64_t last_seq_ = -1;
  std::int64_t samples_used_ = 0;
  std::int64_t outage_cycles_ = 0;
  int consecutive_write_failures_ = 0;
  double max_commanded_m_ = 0;
  int max_counts_ = 0;
};

/// The JSON document of `--calibrate FILE` (docs/calibration.md, "File"): the estimate, its
/// uncertainty and checks, the nominal Jm and the deviation from it, the design and the
/// sequencer's figures.
support::Json calibration_json(const CalibrationSequencer& seq, const JacobianEstimate& e,
                               const Eigen::Matrix<double, 2, 6>& nominal);

/// The largest relative deviation from the nominal Jm a loaded estimate may have: 0.5. Errors
/// of a few percent are what calibration is for; half the nominal's norm is a wrong rig, a
/// swapped cable or a sign error, not a calibration (docs/calibration.md, "Limits").
inline constexpr double kMaxJacobianDeviation = 0.5;

/// Reads an estimate written by `--calibrate` for `--jacobian`: throws primap::invalid_argument
/// "--jacobian FILE: PROBLEM" for a missing or unreadable file, malformed JSON, a "jm" that is
/// not 2 x 6 finite numbers, a verdict other than "ok", a Jm of rank < 2 or condition above
/// `o.max_estimate_condition`, or a relative deviation from `nominal` above
/// kMaxJacobianDeviation.
Eigen::Matrix<double, 2, 6> load_jacobian_file(const std::string& path,
                                               const Eigen::Matrix<double, 2, 6>& nominal,
                                               const JacobianCalibrationOptions& o = {});

/// The sequencer's configuration from the daemon's keys (--calibrate-*, --rate, --stale-after-us,
/// --amplifier-silence-ms, --status-polls, --max-write-failures) and the rig model's actuator
/// chain (model/rig.hpp, the one the controller converts with).
CalibrationConfig calibration_config(const DaemonConfig& cfg, const msg::MessageLimits& limits);

/// After the sequencer's thread has ended (main thread): the estimate, the JSON to `file`, one
/// line to stderr and the summary to stdout. Returns the exit status: 0 usable, 3 refused or
/// aborted (the file is written either way, with its verdict), 1 if the file cannot be written.
int finish_calibration(const CalibrationSequencer& seq, const std::string& file,
                       const Eigen::Matrix<double, 2, 6>& nominal, std::uint64_t rt_allocations);

}  // namespace daemon
}  // namespace primap
