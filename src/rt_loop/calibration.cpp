/// \file calibration.cpp
/// See calibration.hpp and docs/calibration.md.

#include "calibration.hpp"

#include <Eigen/SVD>
#include <climits>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "rt_policy.hpp"

namespace primap {
// This file names the bus, message, support and lock-free buffer components unqualified
// (headers qualify them).
namespace bus {}
namespace msg {}
namespace support {}
namespace rt {}
namespace daemon {
using namespace primap::bus;
using namespace primap::msg;
using namespace primap::support;
using namespace primap::rt;

const char* to_string(CalibrationAbort a) noexcept {
  switch (a) {
    case CalibrationAbort::none:
      return "none";
    case CalibrationAbort::not_ready:
      return "not_ready";
    case CalibrationAbort::stale_psd:
      return "stale_psd";
    case CalibrationAbort::invalid_psd:
      return "invalid_psd";
    case CalibrationAbort::amplifier_fault:
      return "amplifier_fault";
    case CalibrationAbort::amplifier_silent:
      return "amplifier_silent";
    case CalibrationAbort::write_failures:
      return "write_failures";
    case CalibrationAbort::stop_requested:
      return "stop_requested";
  }
  return "unknown";
}

const char* to_string(CalibrationPhase p) noexcept {
  switch (p) {
    case CalibrationPhase::ready:
      return "ready";
    case CalibrationPhase::exciting:
      return "exciting";
    case CalibrationPhase::done:
      return "done";
    case CalibrationPhase::aborted:
      return "aborted";
  }
  return "unknown";
}

namespace {

void require(bool ok, const std::string& what) {
  if (!ok) throw invalid_argument("calibration: " + what);
}

std::int64_t ns_of(double s) {
  return static_cast<std::int64_t>(std::llround(s * 1e9));
}

}  // namespace

CalibrationSequencer::CalibrationSequencer(const CalibrationConfig& c) : cfg_(c) {
  c.actuator.validate("calibration");
  amplitude_m_ = excitation_amplitude(c.fraction, c.actuator.stroke_m);  // throws on fraction
  require(c.repeats >= 1, "--calibrate-repeats must be >= 1, got " + std::to_string(c.repeats));
  const int steps = excitation_steps_per_repeat(c.pattern) * c.repeats;
  require(steps <= kMaxSteps, "--calibrate-repeats " + std::to_string(c.repeats) + " gives " +
                                  std::to_string(steps) + " steps, at most " +
                                  std::to_string(kMaxSteps));
  require(c.period_ns > 0, "period must be > 0 ns");
  require(std::isfinite(c.settle_s) && c.settle_s >= 0.0 && c.settle_s <= 10.0,
          "--calibrate-settle-s must be in [0, 10] [s]");
  require(
      std::isfinite(c.average_s) && ns_of(c.average_s) >= 2 * c.period_ns && c.average_s <= 10.0,
      "--calibrate-average-s must be in [2 periods, 10] [s]");
  require(std::isfinite(c.ready_timeout_s) && c.ready_timeout_s >= 0.1 && c.ready_timeout_s <= 60.0,
          "ready timeout must be in [0.1, 60] [s]");
  require(c.status_polls >= 1 && c.status_polls <= kAmplifierCount,
          "--status-polls must be 1..6 to calibrate (the amplifiers' liveness is checked)");
  require(c.stale_after_ns > 0 && c.amplifier_silence_ns > 0 && c.max_write_failures >= 1 &&
              c.outage_hold_ns >= 0 && c.silence_grace_ns >= 0,
          "stale, silence and write-failure limits must be > 0");
  // Every entry of the design is +/- amplitude; the DAC word must hold it without clipping.
  const double cpm = c.actuator.counts_per_metre();
  require(amplitude_m_ * cpm < static_cast<double>(c.actuator.dac_full_scale_counts),
          "the excitation amplitude exceeds the DAC's full scale");
  const Eigen::Matrix<double, 6, Eigen::Dynamic> d =
      design_excitation(c.pattern, amplitude_m_, c.repeats);
  steps_ = steps;
  for (int k = 0; k < steps_; ++k) {
    for (int i = 0; i < 6; ++i) {
      // Toward zero: the word never exceeds the amplitude (the stated bound holds exactly).
      const long w = static_cast<long>(std::trunc(d(i, k) * cpm));
      counts_[k][i] = static_cast<std::int16_t>(w);
      dl_[k](i) = static_cast<double>(w) / cpm;
    }
    y_sum_[k].setZero();
    y_n_[k] = 0;
  }
  settle_ns_ = ns_of(c.settle_s);
  average_ns_ = ns_of(c.average_s);
  ready_timeout_ns_ = ns_of(c.ready_timeout_s);
}

StrutCommand CalibrationSequencer::frame(bool enable, bool clear) noexcept {
  StrutCommand f = make_safe_command(
      seq_, round_robin_status_request(static_cast<std::uint64_t>(cycle_), cfg_.status_polls),
      clear);
  if (enable) {
    f.flags = kCommandEnable;
    f.dac = counts_[step_];
  }
  return f;
}

void CalibrationSequencer::abort(CalibrationAbort why) noexcept {
  phase_ = CalibrationPhase::aborted;
  abort_ = why;
}

StrutCommand CalibrationSequencer::safe_frame() noexcept {
  const StrutCommand f = make_safe_command(seq_, 0, false);
  ++seq_;
  return f;
}

void CalibrationSequencer::on_write_result(int failed) noexcept {
  consecutive_write_failures_ = failed > 0 ? consecutive_write_failures_ + 1 : 0;
  if (phase_ == CalibrationPhase::exciting &&
      consecutive_write_failures_ >= cfg_.max_write_failures)
    abort(CalibrationAbort::write_failures);
}

StrutCommand CalibrationSequencer::step(const CalibrationInput& in) noexcept {
  const std::int64_t now = in.wake_ns;
  if (start_ns_ < 0) start_ns_ = now;
  const std::int64_t now_us = now / 1000;
  const PsdSample& s = in.sample;
  const bool stale =
      psd_sample_stale(s, now_us, cfg_.stale_after_ns / 1000, cfg_.limits.max_future_us);
  const bool invalid = !stale && check_psd_sample(s, cfg_.limits, now_us) != MessageCheck::ok;
  // Amplifiers: any latched fault or emergency; silent = no status for the silence limit plus
  // one round of polls (each is polled every 6 / status_polls cycles).
  const std::int64_t round = (kAmplifierCount / cfg_.status_polls + 1) * cfg_.period_ns;
  bool all_reported = true;
  std::int64_t newest = -1, oldest = INT64_MAX;
  for (int i = 0; i < kAmplifierCount; ++i) {
    const std::int64_t rx = in.status_rx_ns[static_cast<std::size_t>(i)];
    if (rx < 0) all_reported = false;
    if (rx > newest) newest = rx;
    if (rx < oldest) oldest = rx;
  }
  const std::int64_t quiet = cfg_.amplifier_silence_ns + round;
  // One silent while the others answer: gone. All silent together: a stall, ridden through.
  const bool gone = all_reported && newest - oldest > quiet + cfg_.silence_grace_ns;
  const bool all_quiet = all_reported && now - newest > quiet;
  const bool faulted = in.amplifier_faults != 0;
  if (!stale) last_fresh_ns_ = now;

  if (phase_ == CalibrationPhase::ready) {
    if (in.stop_requested) {
      abort(CalibrationAbort::stop_requested);
    } else if (all_reported && !faulted && !gone && !all_quiet && !stale && !invalid) {
      phase_ = CalibrationPhase::exciting;
      step_ = 0;
      step_start_ns_ = now;
      last_seq_ = s.seq;
    } else if (now - start_ns_ > ready_timeout_ns_) {
      abort(CalibrationAbort::not_ready);
    } else {
      // As RtCycle before it first engages: clear what this daemon may clear, never a hard stop.
      const bool clear = safe_command_clears_faults(in.amplifier_faults, false, 0);
      const StrutCommand f = frame(false, clear);
      ++cycle_;
      ++seq_;
      return f;
    }
  }
  if (phase_ == CalibrationPhase::exciting) {
    if (in.stop_requested) {
      abort(CalibrationAbort::stop_requested);
    } else if (faulted) {
      abort(CalibrationAbort::amplifier_fault);
    } else if (gone || !all_reported || (all_quiet && now - newest > quiet + cfg_.outage_hold_ns)) {
      abort(CalibrationAbort::amplifier_silent);
    } else if (stale && now - last_fresh_ns_ > cfg_.outage_hold_ns) {
      abort(CalibrationAbort::stale_psd);
    } else if (invalid) {
      abort(CalibrationAbort::invalid_psd);
    } else if (stale || all_quiet) {
      ++outage_cycles_;  // ride-through: the step held, nothing averaged, its clock running
    } else {
      const std::int64_t t = now - step_start_ns_;
      if (t >= settle_ns_ + average_ns_) {
        ++completed_;
        ++step_;
        if (step_ >= steps_) {
          phase_ = CalibrationPhase::done;
        } else {
          step_start_ns_ = now;
        }
      } else if (t >= settle_ns_ && s.seq != last_seq_) {
        y_sum_[step_] += Eigen::Vector2d(s.alpha, s.beta);
        ++y_n_[step_];
        ++samples_used_;
      }
      last_seq_ = s.seq;
    }
  }
  StrutCommand f;
  if (phase_ == CalibrationPhase::exciting) {
    f = frame(true, false);
    for (int i = 0; i < 6; ++i) {
      const int c = std::abs(static_cast<int>(f.dac[i]));
      if (c > max_counts_) max_counts_ = c;
      const double m = std::abs(dl_[step_](i));
      if (m > max_commanded_m_) max_commanded_m_ = m;
    }
  } else {
    f = frame(false, false);  // done or aborted: the safe command from this cycle on
  }
  ++cycle_;
  ++seq_;
  return f;
}

JacobianEstimate CalibrationSequencer::estimate(const JacobianCalibrationOptions& o) const {
  int k_used = 0;
  for (int k = 0; k < completed_; ++k)
    if (y_n_[k] > 0) ++k_used;
  Eigen::Matrix<double, 6, Eigen::Dynamic> dl(6, k_used);
  Eigen::Matrix<double, 2, Eigen::Dynamic> y(2, k_used);
  int j = 0;
  for (int k = 0; k < completed_; ++k) {
    if (y_n_[k] == 0) continue;
    dl.col(j) = dl_[k];
    y.col(j) = y_sum_[k] / static_cast<double>(y_n_[k]);
    ++j;
  }
  return estimate_pointing_jacobian(dl, y, o);
}

namespace {

support::Json matrix_json(const Eigen::Matrix<double, 2, 6>& m) {
  support::Json rows = support::Json::array();
  for (int i = 0; i < 2; ++i) {
    support::Json r = support::Json::array();
    for (int j = 0; j < 6; ++j) r.push_back(m(i, j));
    rows.push_back(r);
  }
  return rows;
}

const char* pattern_name(ExcitationPattern p) {
  return p == ExcitationPattern::hadamard ? "hadamard" : "one-strut";
}

}  // namespace

support::Json calibration_json(const CalibrationSequencer& seq, const JacobianEstimate& e,
                               const Eigen::Matrix<double, 2, 6>& nominal) {
  const bool complete = seq.phase() == CalibrationPhase::done;
  support::Json j;
  j["format"] = "primap-jacobian-calibration-1";
  j["verdict"] = complete ? to_string(e.verdict) : "aborted";
  j["message"] =
      complete ? e.message : std::string("calibration aborted: ") + to_string(seq.abort_reason());
  j["units"] = "jm [rad/m], offset [rad], standard_error [rad/m]";
  j["jm"] = matrix_json(e.jm);
  j["standard_error"] = matrix_json(e.standard_error);
  j["offset_rad"] = {e.offset(0), e.offset(1)};
  j["residual_rms_rad"] = {std::sqrt(e.residual_covariance(0, 0)),
                           std::sqrt(e.residual_covariance(1, 1))};
  j["relative_uncertainty"] = e.relative_uncertainty;
  j["excitation_rank"] = e.excitation_rank;
  j["excitation_condition"] = e.excitation_condition;
  j["estimate_condition"] = e.estimate_condition;
  j["samples"] = e.samples;
  j["nominal_jm"] = matrix_json(nominal);
  j["relative_deviation_from_nominal"] = relative_deviation(e.jm, nominal);
  support::Json x;
  const CalibrationConfig& c = seq.config();
  x["pattern"] = pattern_name(c.pattern);
  x["fraction_of_stroke"] = c.fraction;
  x["amplitude_m"] = seq.amplitude_m();
  x["max_commanded_m"] = seq.max_commanded_m();
  x["max_counts"] = seq.max_counts();
  x["repeats"] = c.repeats;
  x["steps"] = seq.steps();
  x["steps_completed"] = seq.steps_completed();
  x["settle_s"] = c.settle_s;
  x["average_s"] = c.average_s;
  x["psd_samples_used"] = seq.samples_used();
  x["outage_cycles"] = seq.outage_cycles();
  x["cycles"] = seq.cycles();
  x["abort_reason"] = to_string(seq.abort_reason());
  j["excitation"] = x;
  return j;
}

Eigen::Matrix<double, 2, 6> load_jacobian_file(const std::string& path,
                                               const Eigen::Matrix<double, 2, 6>& nominal,
                                               const JacobianCalibrationOptions& o) {
  const std::string who = "--jacobian " + path + ": ";
  std::ifstream in(path);
  if (!in) throw invalid_argument(who + "cannot be read (missing or no permission)");
  std::stringstream text;
  text << in.rdbuf();
  support::Json j;
  try {
    j = support::Json::parse(text.str());
  } catch (const std::exception& e) {
    throw invalid_argument(who + "malformed JSON: " + e.what());
  }
  if (!j.is_object()) throw invalid_argument(who + "not a JSON object");
  if (j.contains("verdict") && !(j["verdict"].is_string() && j["verdict"] == "ok"))
    throw invalid_argument(who + "the estimate was refused when it was made (verdict " +
                           j["verdict"].dump() + ")");
  if (!j.contains("jm")) throw invalid_argument(who + "no \"jm\" key");
  const support::Json& m = j["jm"];
  if (!m.is_array() || m.size() != 2)
    throw invalid_argument(who + "\"jm\" must be 2 rows of 6 numbers (wrong shape)");
  Eigen::Matrix<double, 2, 6> jm;
  for (int i = 0; i < 2; ++i) {
    const support::Json& r = m[static_cast<std::size_t>(i)];
    if (!r.is_array() || r.size() != 6)
      throw invalid_argument(who + "\"jm\" must be 2 rows of 6 numbers (wrong shape)");
    for (int k = 0; k < 6; ++k) {
      const support::Json& v = r[static_cast<std::size_t>(k)];
      if (!v.is_number())
        throw invalid_argument(who + "\"jm\"[" + std::to_string(i) + "][" + std::to_string(k) +
                               "] is not a finite number (" + v.dump() + ")");
      jm(i, k) = v.get<double>();
      if (!std::isfinite(jm(i, k)))
        throw invalid_argument(who + "\"jm\" holds a non-finite number");
    }
  }
  Eigen::JacobiSVD<Eigen::Matrix<double, 2, 6>> svd(jm);
  const Eigen::Vector2d s = svd.singularValues();
  const double cond = s(1) > 0.0 ? s(0) / s(1) : INFINITY;
  char buf[160];
  if (!(cond <= o.max_estimate_condition)) {
    std::snprintf(buf, sizeof buf, "Jm is ill-conditioned: condition %.4g above %.4g", cond,
                  o.max_estimate_condition);
    throw invalid_argument(who + buf);
  }
  const double dev = relative_deviation(jm, nominal);
  if (!(dev <= kMaxJacobianDeviation)) {
    std::snprintf(buf, sizeof buf,
                  "Jm deviates from the nominal by %.4g (relative, Frobenius), above %.4g", dev,
                  kMaxJacobianDeviation);
    throw invalid_argument(who + buf);
  }
  return jm;
}

CalibrationConfig calibration_config(const DaemonConfig& cfg, const MessageLimits& limits) {
  CalibrationConfig c;
  c.pattern = cfg.calibrate_pattern == "one-strut" ? ExcitationPattern::one_strut_at_a_time
                                                   : ExcitationPattern::hadamard;
  c.fraction = cfg.calibrate_fraction;
  c.repeats = cfg.calibrate_repeats;
  c.settle_s = cfg.calibrate_settle_s;
  c.average_s = cfg.calibrate_average_s;
  c.period_ns = cfg.period_ns();
  c.stale_after_ns = cfg.stale_after_us * 1000;
  c.amplifier_silence_ns = static_cast<std::int64_t>(std::llround(cfg.amplifier_silence_ms * 1e6));
  c.outage_hold_ns = static_cast<std::int64_t>(std::llround(cfg.keep_state_within_ms * 1e6));
  c.silence_grace_ns = static_cast<std::int64_t>(std::llround(cfg.silence_lock_ms * 1e6));
  c.status_polls = cfg.status_polls;
  c.max_write_failures = cfg.max_write_failures;
  c.limits = limits;
  return c;
}

int finish_calibration(const CalibrationSequencer& seq, const std::string& file,
                       const Eigen::Matrix<double, 2, 6>& nominal, std::uint64_t rt_allocations) {
  JacobianEstimate e;
  const bool complete = seq.phase() == CalibrationPhase::done;
  if (complete) e = seq.estimate();
  support::Json j = calibration_json(seq, e, nominal);
  j["excitation"]["rt_allocations"] = rt_allocations;
  try {
    support::write_json_file(file, j);
  } catch (const std::exception& ex) {
    std::fprintf(stderr, "primap-rt-loop: --calibrate %s\n", ex.what());
    return 1;
  }
  const bool ok = complete && e.ok();
  std::fprintf(stderr, "primap-rt-loop: calibration %s: %s; written to %s\n",
               ok ? "done" : "REFUSED", j["message"].get<std::string>().c_str(), file.c_str());
  std::fputs(support::to_json_text(j).c_str(), stdout);
  std::fflush(stdout);
  return ok ? 0 : 3;
}

}  // namespace daemon
}  // namespace primap
