// Tests of the pointing command generators against their closed forms
// (docs/control.md).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <type_traits>

#include "primap/control/command.hpp"
#include "test_util.hpp"

namespace {

using primap::CommandGenerator;
using primap::CommandKind;
using primap::HoldCommand;
using primap::PointingAngles;
using primap::SpiralCommand;
using primap::SpiralParameters;
using primap::Status;
using primap::StepCommand;
using testing::HasSubstr;

constexpr double kPi = 3.14159265358979323846;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
/// Absolute tolerance [rad]: rounding of the phase (up to ~20 rad) times amplitudes ~1e-4 rad.
constexpr double kTol = 1e-15;

double dist(const PointingAngles& a, const PointingAngles& b) {
  return std::hypot(a.alpha - b.alpha, a.beta - b.beta);
}

using primap_test::message_of;

TEST(SpiralCommand, DefaultsAreTheModelPageValues) {
  const SpiralCommand s;
  EXPECT_DOUBLE_EQ(s.parameters().amplitude_rad, 500e-6);
  EXPECT_DOUBLE_EQ(s.parameters().turns, 2.0);
  EXPECT_DOUBLE_EQ(s.parameters().duration_s, 16.0);
  EXPECT_DOUBLE_EQ(s.end_time_s(), 16.0);
  // Default-constructed and constructed from default parameters agree.
  const SpiralCommand p{SpiralParameters{}};
  for (double t : {0.3, 7.7, 15.9}) EXPECT_EQ(dist(s.sample(t), p.sample(t)), 0.0);
}

TEST(SpiralCommand, MatchesClosedForm) {
  const double a = 300e-6, N = 3.0, T = 12.0;
  const SpiralCommand s{{a, N, T}};
  for (int i = 0; i <= 1200; ++i) {
    const double t = 0.01 * i;
    const PointingAngles c = s.sample(t);
    EXPECT_NEAR(c.alpha, a * (t / T) * std::cos(2 * kPi * N * t / T), kTol) << "t = " << t;
    EXPECT_NEAR(c.beta, a * (t / T) * std::sin(2 * kPi * N * t / T), kTol) << "t = " << t;
    // Archimedean spiral: the radius grows linearly with time.
    EXPECT_NEAR(std::hypot(c.alpha, c.beta), a * t / T, kTol) << "t = " << t;
  }
  // Landmarks: after k half turns the point lies on the alpha axis, at radius a k / (2 N).
  for (int k = 1; k <= 6; ++k) {
    const double t = k * T / (2 * N);
    const PointingAngles c = s.sample(t);
    EXPECT_NEAR(c.alpha, (k % 2 == 0 ? 1.0 : -1.0) * a * k / (2 * N), kTol) << "k = " << k;
    EXPECT_NEAR(c.beta, 0.0, kTol) << "k = " << k;
  }
  // A quarter turn in: on the +beta axis.
  const PointingAngles q = s.sample(T / (4 * N));
  EXPECT_NEAR(q.alpha, 0.0, kTol);
  EXPECT_NEAR(q.beta, a / (4 * N), kTol);
}

TEST(SpiralCommand, StartAndEndBehaviour) {
  const double a = 500e-6, N = 2.25, T = 16.0;  // a non-integer number of turns
  const SpiralCommand s{{a, N, T}};
  for (double t : {-1e9, -5.0, -1e-12, 0.0, -kInf}) {
    EXPECT_EQ(s.sample(t).alpha, 0.0) << "t = " << t;
    EXPECT_EQ(s.sample(t).beta, 0.0) << "t = " << t;
  }
  // After T the end point (a cos(2 pi N), a sin(2 pi N)) = (0, a) for N = 2.25 is held.
  for (double t : {T, T + 1e-9, T + 3.0, 1e9, kInf}) {
    EXPECT_NEAR(s.sample(t).alpha, 0.0, kTol) << "t = " << t;
    EXPECT_NEAR(s.sample(t).beta, a, kTol) << "t = " << t;
  }
  EXPECT_EQ(dist(s.sample(T), s.sample(T + 100.0)), 0.0);
  // NaN time: value overload gives the start point, status overload reports and leaves out.
  EXPECT_EQ(dist(s.sample(kNaN), PointingAngles{}), 0.0);
  PointingAngles out{1.0, 2.0};
  EXPECT_EQ(s.sample(kNaN, out), Status::non_finite_input);
  EXPECT_EQ(out.alpha, 1.0);
  EXPECT_EQ(out.beta, 2.0);
  EXPECT_EQ(s.sample(T / 2, out), Status::ok);
  EXPECT_EQ(dist(out, s.sample(T / 2)), 0.0);
}

TEST(SpiralCommand, ContinuousWithBoundedRate) {
  // |d/dt (alpha, beta)| = (a/T) sqrt(1 + (2 pi N t/T)^2) <= (a/T) sqrt(1 + (2 pi N)^2) on (0, T),
  // and the command is constant outside: every increment is bounded by that rate times dt.
  const double a = 500e-6, N = 2.0, T = 16.0, dt = 1e-3;
  const SpiralCommand s{{a, N, T}};
  const double max_rate = (a / T) * std::sqrt(1.0 + std::pow(2 * kPi * N, 2));
  double worst = 0.0;
  for (int i = -1000; i < 18000; ++i) {
    const double t = i * dt;
    const double step = dist(s.sample(t + dt), s.sample(t));
    worst = std::max(worst, step / dt);
    ASSERT_LE(step, max_rate * dt * (1 + 1e-9)) << "t = " << t;
  }
  // The bound is attained at the end of the spiral (to within one step).
  EXPECT_GT(worst, 0.999 * max_rate);
}

TEST(SpiralCommand, DegenerateParametersAreAllowed) {
  // Zero turns: a straight ramp along alpha; zero amplitude: the origin.
  const SpiralCommand ramp{{1e-3, 0.0, 2.0}};
  EXPECT_NEAR(ramp.sample(1.0).alpha, 0.5e-3, kTol);
  EXPECT_EQ(ramp.sample(1.0).beta, 0.0);
  const SpiralCommand none{{0.0, 2.0, 2.0}};
  EXPECT_EQ(dist(none.sample(1.0), PointingAngles{}), 0.0);
}

TEST(SpiralCommand, ValidationNamesTheParameter) {
  EXPECT_THAT(message_of([] {
                SpiralCommand{{kNaN, 2.0, 16.0}};
              }),
              HasSubstr("SpiralCommand: amplitude_rad must be finite, got nan"));
  EXPECT_THAT(message_of([] {
                SpiralCommand{{-1e-6, 2.0, 16.0}};
              }),
              HasSubstr("amplitude_rad must be >= 0 [rad], got -1e-06"));
  EXPECT_THAT(message_of([] {
                SpiralCommand{{500e-6, kInf, 16.0}};
              }),
              HasSubstr("turns must be finite, got inf"));
  EXPECT_THAT(message_of([] {
                SpiralCommand{{500e-6, -1.0, 16.0}};
              }),
              HasSubstr("turns must be >= 0, got -1"));
  EXPECT_THAT(message_of([] {
                SpiralCommand{{500e-6, 2.0, 0.0}};
              }),
              HasSubstr("duration_s must be > 0 [s], got 0"));
  EXPECT_THAT(message_of([] {
                SpiralCommand{{500e-6, 2.0, -3.0}};
              }),
              HasSubstr("duration_s must be > 0 [s], got -3"));
  EXPECT_THAT(message_of([] {
                SpiralCommand{{500e-6, 2.0, kNaN}};
              }),
              HasSubstr("duration_s must be finite"));
}

TEST(HoldCommand, ConstantAndValidated) {
  const HoldCommand h{1e-4, -2e-4};
  for (double t : {-kInf, -3.0, 0.0, 5.0, 1e9, kInf, kNaN}) {
    EXPECT_EQ(h.sample(t).alpha, 1e-4);
    EXPECT_EQ(h.sample(t).beta, -2e-4);
  }
  EXPECT_EQ(h.end_time_s(), 0.0);
  EXPECT_EQ(dist(HoldCommand{}.sample(1.0), PointingAngles{}), 0.0);
  PointingAngles out{7.0, 7.0};
  EXPECT_EQ(h.sample(kNaN, out), Status::non_finite_input);
  EXPECT_EQ(out.alpha, 7.0);
  EXPECT_THAT(message_of([] { HoldCommand(kNaN, 0.0); }),
              HasSubstr("HoldCommand: alpha must be finite, got nan"));
  EXPECT_THAT(message_of([] { HoldCommand(0.0, -kInf); }),
              HasSubstr("HoldCommand: beta must be finite, got -inf"));
}

TEST(StepCommand, SwitchesAtT0AndValidates) {
  const PointingAngles from{1e-4, 2e-4}, to{-3e-4, 5e-5};
  const StepCommand s{from, to, 2.5};
  EXPECT_EQ(dist(s.sample(-kInf), from), 0.0);
  EXPECT_EQ(dist(s.sample(2.5 - 1e-12), from), 0.0);
  EXPECT_EQ(dist(s.sample(2.5), to), 0.0);
  EXPECT_EQ(dist(s.sample(1e6), to), 0.0);
  EXPECT_EQ(dist(s.sample(kNaN), from), 0.0);
  EXPECT_EQ(s.end_time_s(), 2.5);
  // Piecewise constant: the only change is the jump of |to - from| across t0.
  double total = 0.0;
  for (int i = 0; i < 5000; ++i) total += dist(s.sample((i + 1) * 1e-3), s.sample(i * 1e-3));
  EXPECT_NEAR(total, dist(from, to), kTol);
  EXPECT_THAT(message_of([&] {
                StepCommand({kNaN, 0.0}, to, 1.0);
              }),
              HasSubstr("StepCommand: from.alpha must be finite"));
  EXPECT_THAT(message_of([&] {
                StepCommand({0.0, kInf}, to, 1.0);
              }),
              HasSubstr("from.beta must be finite"));
  EXPECT_THAT(message_of([&] {
                StepCommand(from, {kInf, 0.0}, 1.0);
              }),
              HasSubstr("to.alpha must be finite"));
  EXPECT_THAT(message_of([&] {
                StepCommand(from, {0.0, kNaN}, 1.0);
              }),
              HasSubstr("to.beta must be finite"));
  EXPECT_THAT(message_of([&] { StepCommand(from, to, kNaN); }),
              HasSubstr("t0_s must be finite, got nan"));
}

TEST(CommandGenerator, ForwardsToTheHeldGenerator) {
  static_assert(std::is_trivially_copyable<CommandGenerator>::value, "no hidden ownership");
  static_assert(std::is_nothrow_copy_constructible<CommandGenerator>::value, "rt-safe copy");

  const CommandGenerator def;
  EXPECT_EQ(def.kind(), CommandKind::hold);
  EXPECT_EQ(dist(def.sample(3.0), PointingAngles{}), 0.0);

  const SpiralCommand spiral{{400e-6, 1.5, 8.0}};
  const HoldCommand hold{2e-4, 3e-4};
  const StepCommand step{{0, 0}, {1e-4, -1e-4}, 1.0};
  const CommandGenerator gens[3] = {spiral, hold, step};
  EXPECT_EQ(gens[0].kind(), CommandKind::spiral);
  EXPECT_EQ(gens[1].kind(), CommandKind::hold);
  EXPECT_EQ(gens[2].kind(), CommandKind::step);
  EXPECT_STREQ(primap::to_string(gens[0].kind()), "spiral");
  EXPECT_STREQ(primap::to_string(gens[1].kind()), "hold");
  EXPECT_STREQ(primap::to_string(gens[2].kind()), "step");
  EXPECT_EQ(gens[0].end_time_s(), 8.0);
  EXPECT_EQ(gens[1].end_time_s(), 0.0);
  EXPECT_EQ(gens[2].end_time_s(), 1.0);
  for (double t : {-1.0, 0.0, 0.5, 1.0, 4.0, 7.99, 8.0, 20.0}) {
    EXPECT_EQ(dist(gens[0].sample(t), spiral.sample(t)), 0.0);
    EXPECT_EQ(dist(gens[1].sample(t), hold.sample(t)), 0.0);
    EXPECT_EQ(dist(gens[2].sample(t), step.sample(t)), 0.0);
  }
  // The closed form through the wrapper (independent of SpiralCommand::sample).
  const PointingAngles c = gens[0].sample(2.0);
  EXPECT_NEAR(c.alpha, 400e-6 * 0.25 * std::cos(2 * kPi * 1.5 * 0.25), kTol);
  EXPECT_NEAR(c.beta, 400e-6 * 0.25 * std::sin(2 * kPi * 1.5 * 0.25), kTol);
  ASSERT_NE(gens[0].get_if<SpiralCommand>(), nullptr);
  EXPECT_EQ(gens[0].get_if<HoldCommand>(), nullptr);
  EXPECT_DOUBLE_EQ(gens[0].get_if<SpiralCommand>()->parameters().turns, 1.5);
  PointingAngles out{9.0, 9.0};
  EXPECT_EQ(gens[2].sample(kNaN, out), Status::non_finite_input);
  EXPECT_EQ(out.alpha, 9.0);
  EXPECT_EQ(gens[2].sample(2.0, out), Status::ok);
  EXPECT_EQ(dist(out, PointingAngles{1e-4, -1e-4}), 0.0);
  // Reassignment switches the kind at configuration time.
  CommandGenerator g;
  g = spiral;
  EXPECT_EQ(g.kind(), CommandKind::spiral);
}

}  // namespace
