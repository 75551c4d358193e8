// Tests of the daemon's calibration sequencer (src/rt_loop/calibration.hpp, docs/calibration.md)
// against a static rig model driven by its own frames: the estimate against the rig's true Jm,
// the excitation's bound, the abort on every fault with the safe command in that cycle's frame,
// and --jacobian's refusals.

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <primap/hexapod/cubic_hexapod.hpp>
#include <primap/sim/random.hpp>

#include "calibration.hpp"

namespace {

using primap::daemon::CalibrationAbort;
using primap::daemon::CalibrationConfig;
using primap::daemon::CalibrationInput;
using primap::daemon::CalibrationPhase;
using primap::daemon::CalibrationSequencer;
using Matrix26 = Eigen::Matrix<double, 2, 6>;

Matrix26 nominal_jm() {
  return primap::CubicHexapod{}.jacobian().topRows<2>();
}

CalibrationConfig fast_config() {
  CalibrationConfig c;
  c.settle_s = 0.01;
  c.average_s = 0.01;
  return c;
}

// A static rig: y = Jm_true (word / counts_per_metre) + c + noise; amplifiers answer each cycle.
struct Rig {
  Matrix26 jm;
  Eigen::Vector2d c{2e-4, -1e-4};
  double noise = 0.3e-6;
  primap::detail::NormalSource n{5};
  double cpm = primap::ActuatorChain{}.counts_per_metre();
  std::int64_t seq = 0;
  primap::msg::PsdSample sample(const primap::bus::StrutCommand& f, std::int64_t now_ns) {
    Eigen::Matrix<double, 6, 1> dl;
    for (int i = 0; i < 6; ++i)
      dl(i) = (f.flags & primap::bus::kCommandEnable) ? f.dac[i] / cpm : 0.0;
    const Eigen::Vector2d y = jm * dl + c;
    primap::msg::PsdSample s;
    s.status = primap::msg::psd_status::valid;
    s.seq = seq++;
    s.utime_us = now_ns / 1000;
    s.alpha = y(0) + noise * n.next();
    s.beta = y(1) + noise * n.next();
    return s;
  }
};

// Runs the sequencer against the rig until it finishes (or `fault_at` cycles, where `fault`
// changes the input); returns the number of cycles. `last` gets the last frame.
template <typename Fault>
std::int64_t run(CalibrationSequencer& seq, Rig& rig, std::int64_t fault_at, Fault fault,
                 primap::bus::StrutCommand* last = nullptr, double* max_abs_m = nullptr) {
  CalibrationInput in;
  in.sample.seq = -1;
  primap::bus::StrutCommand frame{};
  std::int64_t now = 1'000'000'000, k = 0;
  const std::int64_t period = seq.config().period_ns;
  while (!seq.finished() && k < 10'000'000) {
    in.wake_ns = now;
    for (auto& r : in.status_rx_ns) r = now - period;
    if (k > 2) in.sample = rig.sample(frame, now - period);  // the previous frame's response
    if (k >= fault_at) fault(in);
    frame = seq.step(in);
    seq.on_write_result(0);
    if (max_abs_m != nullptr && (frame.flags & primap::bus::kCommandEnable))
      for (int i = 0; i < 6; ++i)
        *max_abs_m = std::max(*max_abs_m, std::abs(frame.dac[i] / rig.cpm));
    now += period;
    ++k;
  }
  if (last != nullptr) *last = frame;
  return k;
}

TEST(CalibrationSequencer, EstimatesTheRigsJmWithinItsStatedUncertainty) {
  Rig rig;
  rig.jm = nominal_jm();
  rig.jm.col(2) *= 1.06;                  // a strut gain 6 % high
  rig.jm.row(0) += 0.01 * rig.jm.row(1);  // a PSD rotation of 10 mrad
  CalibrationSequencer seq(fast_config());
  double max_abs = 0.0;
  run(
      seq, rig, -1 + (1LL << 62), [](CalibrationInput&) {}, nullptr, &max_abs);
  ASSERT_EQ(seq.phase(), CalibrationPhase::done) << to_string(seq.abort_reason());
  EXPECT_EQ(seq.steps_completed(), 16);
  EXPECT_LE(max_abs, seq.amplitude_m());  // words rounded toward zero
  EXPECT_LE(seq.max_commanded_m(), seq.amplitude_m());
  const auto e = seq.estimate();
  ASSERT_TRUE(e.ok()) << e.message;
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 6; ++j)
      EXPECT_NEAR(e.jm(i, j), rig.jm(i, j), 5.0 * e.standard_error(i, j) + 1e-9) << i << "," << j;
  EXPECT_LT((e.offset - rig.c).norm(), 1e-7);
  EXPECT_GT(primap::relative_deviation(nominal_jm(), rig.jm), 10 * e.relative_uncertainty);
}

TEST(CalibrationSequencer, EveryFaultAbortsWithTheSafeCommand) {
  struct Case {
    const char* name;
    void (*fault)(CalibrationInput&);
    CalibrationAbort want;
  };
  const Case cases[] = {
      {"stale", [](CalibrationInput& in) { in.sample.utime_us -= 10'000; },
       CalibrationAbort::stale_psd},
      {"fault", [](CalibrationInput& in) { in.amplifier_faults = 1u << 8; },
       CalibrationAbort::amplifier_fault},
      {"silent", [](CalibrationInput& in) { in.status_rx_ns[4] = in.wake_ns - 50'000'000; },
       CalibrationAbort::amplifier_silent},
      {"signal", [](CalibrationInput& in) { in.stop_requested = true; },
       CalibrationAbort::stop_requested},
      {"range", [](CalibrationInput& in) { in.sample.alpha = 0.02; },
       CalibrationAbort::invalid_psd},
  };
  for (const Case& c : cases) {
    Rig rig;
    rig.jm = nominal_jm();
    CalibrationSequencer seq(fast_config());
    primap::bus::StrutCommand last{};
    run(seq, rig, 100, c.fault, &last);
    EXPECT_EQ(seq.phase(), CalibrationPhase::aborted) << c.name;
    EXPECT_EQ(seq.abort_reason(), c.want) << c.name << ": " << to_string(seq.abort_reason());
    EXPECT_EQ(last.flags & primap::bus::kCommandEnable, 0) << c.name;
    for (int i = 0; i < 6; ++i) EXPECT_EQ(last.dac[i], 0) << c.name;
    EXPECT_FALSE(seq.estimate().ok()) << c.name;  // too few steps
  }
}

TEST(CalibrationSequencer, NotReadyWithoutAmplifiersAborts) {
  CalibrationSequencer seq(fast_config());
  CalibrationInput in;
  in.sample.seq = -1;
  for (auto& r : in.status_rx_ns) r = -1;
  primap::bus::StrutCommand f{};
  for (std::int64_t k = 0; k < 20000 && !seq.finished(); ++k) {
    in.wake_ns = 1'000'000'000 + k * 500'000;
    f = seq.step(in);
    EXPECT_EQ(f.flags & primap::bus::kCommandEnable, 0);
  }
  EXPECT_EQ(seq.abort_reason(), CalibrationAbort::not_ready);
}

TEST(CalibrationSequencer, RefusesBadConfiguration) {
  CalibrationConfig c = fast_config();
  c.fraction = 0.5;
  EXPECT_THROW(CalibrationSequencer{c}, primap::invalid_argument);
  c = fast_config();
  c.status_polls = 0;
  EXPECT_THROW(CalibrationSequencer{c}, primap::invalid_argument);
  c = fast_config();
  c.repeats = 100;
  EXPECT_THROW(CalibrationSequencer{c}, primap::invalid_argument);
}

std::string load_error(const std::string& text) {
  const std::string path = ::testing::TempDir() + "jacobian_test.json";
  std::ofstream(path) << text;
  try {
    primap::daemon::load_jacobian_file(path, nominal_jm());
  } catch (const primap::invalid_argument& e) {
    return e.what();
  }
  return "<accepted>";
}

TEST(LoadJacobianFile, AcceptsAGoodFileAndRefusesEachBadOne) {
  const Matrix26 n = nominal_jm();
  auto rows = [](const Matrix26& m) {
    std::string s = "[";
    for (int i = 0; i < 2; ++i) {
      s += i ? ",[" : "[";
      for (int k = 0; k < 6; ++k) {
        char b[40];
        std::snprintf(b, sizeof b, "%s%.17g", k ? "," : "", m(i, k));
        s += b;
      }
      s += "]";
    }
    return s + "]";
  };
  EXPECT_EQ(load_error("{\"verdict\": \"ok\", \"jm\": " + rows(1.03 * n) + "}"), "<accepted>");
  EXPECT_NE(load_error("{\"jm\": [[1,2").find("malformed JSON"), std::string::npos);
  EXPECT_NE(load_error("{\"jm\": [[1,2,3,4,5,6]]}").find("wrong shape"), std::string::npos);
  EXPECT_NE(load_error("{\"jm\": [[null,2,3,4,5,6],[1,2,3,4,5,6]]}").find("not a finite number"),
            std::string::npos);
  Matrix26 ill = n;
  ill.row(1) = 1e-3 * n.row(0);
  EXPECT_NE(load_error("{\"jm\": " + rows(ill) + "}").find("ill-conditioned"), std::string::npos);
  EXPECT_NE(load_error("{\"jm\": " + rows(-n) + "}").find("deviates from the nominal"),
            std::string::npos);
  EXPECT_NE(load_error("{\"verdict\": \"aborted\", \"jm\": " + rows(n) + "}").find("refused"),
            std::string::npos);
  EXPECT_NE(load_error("[]").find("not a JSON object"), std::string::npos);
  const std::string missing = "/nonexistent/dir/jm.json";
  try {
    primap::daemon::load_jacobian_file(missing, n);
    ADD_FAILURE() << "missing file accepted";
  } catch (const primap::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("cannot be read"), std::string::npos);
  }
}

}  // namespace
