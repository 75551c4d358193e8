// Tests of the thermal re-weighting law (control/thermal_weights.hpp): the documented values,
// monotonicity and bounds, the rate limit, when new weights are published, unknown temperatures,
// and the effect on the pointing mapping (a hot strut is asked for less, the MDOF stay exact).

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "alloc_guard.hpp"
#include "primap/control/controller.hpp"
#include "primap/control/thermal_weights.hpp"

namespace {

using primap::thermal_weight;
using primap::ThermalWeightLaw;
using primap::ThermalWeightScheduler;
using Temps = ThermalWeightScheduler::Weights;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

TEST(ThermalWeightLaw, DocumentedValues) {
  const ThermalWeightLaw law;  // knee 60 C, full 80 C, gain 3, cap 4
  EXPECT_DOUBLE_EQ(thermal_weight(law, -20.0), 1.0);
  EXPECT_DOUBLE_EQ(thermal_weight(law, 25.0), 1.0);
  EXPECT_DOUBLE_EQ(thermal_weight(law, 60.0), 1.0);
  EXPECT_DOUBLE_EQ(thermal_weight(law, 65.0), 1.75);
  EXPECT_DOUBLE_EQ(thermal_weight(law, 70.0), 2.5);
  EXPECT_DOUBLE_EQ(thermal_weight(law, 80.0), 4.0);
  EXPECT_DOUBLE_EQ(thermal_weight(law, 95.0), 4.0);  // capped
  EXPECT_DOUBLE_EQ(thermal_weight(law, std::numeric_limits<double>::infinity()), 4.0);
  EXPECT_TRUE(std::isnan(thermal_weight(law, kNaN)));
  ThermalWeightLaw lower = law;
  lower.max_weight = 2.0;
  EXPECT_DOUBLE_EQ(thermal_weight(lower, 80.0), 2.0);
}

TEST(ThermalWeightLaw, MonotoneAndBounded) {
  for (const ThermalWeightLaw& law :
       {ThermalWeightLaw{}, ThermalWeightLaw{40.0, 45.0, 10.0, 8.0, 1.0, 0.0},
        ThermalWeightLaw{0.0, 100.0, 0.5, 1.2, 0.1, 0.5}}) {
    double prev = 0.0;
    for (double T = -50.0; T <= 200.0; T += 0.01) {
      const double w = thermal_weight(law, T);
      EXPECT_GE(w, prev) << T;
      EXPECT_GE(w, 1.0);
      EXPECT_LE(w, law.max_weight);
      prev = w;
    }
  }
}

TEST(ThermalWeightScheduler, RateLimitedTowardsTheTarget) {
  ThermalWeightScheduler s;  // 0.5 per second
  EXPECT_EQ(s.weights(), (Temps{1, 1, 1, 1, 1, 1}));
  const Temps temps{25, 100, 25, 70, 25, 25};  // strut 2 far above the warning, strut 4 half-way
  const double dt = 0.1;                       // a 10 Hz supervisor
  Temps prev = s.weights();
  for (int k = 1; k <= 100; ++k) {
    s.update(temps, dt);
    for (std::size_t i = 0; i < 6; ++i) {
      EXPECT_LE(std::fabs(s.weights()[i] - prev[i]), 0.5 * dt + 1e-12);
      EXPECT_GE(s.weights()[i], prev[i]);  // towards a higher target only
    }
    prev = s.weights();
    if (k == 10) {
      EXPECT_NEAR(s.weights()[1], 1.5, 1e-12);  // after 1 s
    }
  }
  EXPECT_DOUBLE_EQ(s.weights()[1], 4.0);  // reached after 6 s and held
  EXPECT_DOUBLE_EQ(s.weights()[3], 2.5);
  EXPECT_DOUBLE_EQ(s.weights()[0], 1.0);
  // Cooling brings the weight back down at the same rate.
  const Temps cool{25, 25, 25, 25, 25, 25};
  s.update(cool, 1.0);
  EXPECT_NEAR(s.weights()[1], 3.5, 1e-12);
  for (int k = 0; k < 10; ++k) s.update(cool, 1.0);
  EXPECT_EQ(s.weights(), (Temps{1, 1, 1, 1, 1, 1}));
  const Eigen::Matrix<double, 6, 6> W = s.joint_weight();
  EXPECT_TRUE(W.isIdentity());
}

TEST(ThermalWeightScheduler, PublishesEveryOnePercentAndTheSettledValue) {
  ThermalWeightScheduler s;
  Temps temps{25, 25, 25, 25, 25, 25};
  EXPECT_FALSE(s.update(temps, 0.1));  // nothing to publish at W1 = I
  int publications = 0;
  double last_published = 1.0;
  // Strut 5 heats slowly from 60 C to 66 C over 60 s (a weight drift of 0.015 per second).
  for (int k = 1; k <= 600; ++k) {
    temps[4] = 60.0 + 6.0 * k / 600.0;
    if (s.update(temps, 0.1)) {
      ++publications;
      EXPECT_GE(std::fabs(s.weights()[4] - last_published) / last_published, 0.01 - 1e-12);
      last_published = s.weights()[4];
      s.published();
    }
  }
  // Weight 1 -> 1.9: about ln(1.9) / ln(1.01) = 64 one-percent steps, not 600.
  EXPECT_GE(publications, 55);
  EXPECT_LE(publications, 70);
  // Then it stays: the last small step is published once, then nothing.
  EXPECT_TRUE(s.update(temps, 0.1) || s.published_weights()[4] == s.weights()[4]);
  s.published();
  EXPECT_DOUBLE_EQ(s.published_weights()[4], thermal_weight(s.law(), 66.0));
  for (int k = 0; k < 20; ++k) EXPECT_FALSE(s.update(temps, 0.1));
  // Bad steps change nothing.
  temps[4] = 90.0;
  EXPECT_FALSE(s.update(temps, 0.0));
  EXPECT_FALSE(s.update(temps, kNaN));
  EXPECT_DOUBLE_EQ(s.weights()[4], thermal_weight(s.law(), 66.0));
}

TEST(ThermalWeightScheduler, AnUnknownTemperatureKeepsItsWeight) {
  ThermalWeightScheduler s;
  for (int k = 0; k < 100; ++k) s.update(Temps{80, 25, 25, 25, 25, 25}, 0.1);
  ASSERT_DOUBLE_EQ(s.weights()[0], 4.0);
  for (int k = 0; k < 100; ++k) s.update(Temps{kNaN, 25, 25, 25, 25, kNaN}, 0.1);
  EXPECT_DOUBLE_EQ(s.weights()[0], 4.0);
  EXPECT_DOUBLE_EQ(s.weights()[5], 1.0);
}

TEST(ThermalWeightScheduler, AHotStrutIsAskedForLessAndTheMajorDofsStayExact) {
  ThermalWeightScheduler s;
  for (int k = 0; k < 100; ++k) s.update(Temps{30, 75, 30, 30, 62, 30}, 0.1);
  primap::ControllerParameters cp;
  primap::PointingMapping vm(cp.jacobian, Eigen::Matrix<double, 6, 6>::Identity(),
                             Eigen::Matrix4d::Zero());
  const Eigen::Matrix<double, 6, 2> g0 = vm.major_gain();
  ASSERT_EQ(vm.set_weights(s.joint_weight(), Eigen::Matrix4d::Zero()), primap::Status::ok);
  const Eigen::Matrix<double, 6, 2> g = vm.major_gain();
  EXPECT_LT(g.row(1).norm(), 0.3 * g0.row(1).norm());  // strut 2 at w = 3.25
  EXPECT_LT(g.row(4).norm(),
            g0.row(4).norm() * 1.2);  // strut 5 (its antiparallel partner) a little up, not more
  EXPECT_LT((cp.jacobian.topRows<2>() * g - Eigen::Matrix2d::Identity()).cwiseAbs().maxCoeff(),
            1e-12);
}

TEST(ThermalWeightScheduler, UpdateDoesNotAllocate) {
  PRIMAP_SKIP_WITHOUT_ALLOC_GUARD();
  ThermalWeightScheduler s;
  primap_test::AllocationCounter c;
  for (int k = 0; k < 1000; ++k) {
    if (s.update(Temps{25.0 + 0.1 * k, 25, 25, 25, 25, 25}, 0.1)) s.published();
  }
  EXPECT_EQ(c.count(), 0);
}

TEST(ThermalWeightLaw, ValidationNamesTheParameter) {
  const auto expect_throw = [](ThermalWeightLaw l, const std::string& name) {
    try {
      ThermalWeightScheduler s(l);
      ADD_FAILURE() << "no exception for " << name;
    } catch (const primap::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  };
  ThermalWeightLaw l;
  l.full_c = 60.0;
  expect_throw(l, "full_c");
  l = {};
  l.knee_c = kNaN;
  expect_throw(l, "knee_c");
  l = {};
  l.gain = 0.0;
  expect_throw(l, "gain");
  l = {};
  l.max_weight = 0.5;
  expect_throw(l, "max_weight");
  l = {};
  l.max_rate_per_s = -1.0;
  expect_throw(l, "max_rate_per_s");
  l = {};
  l.min_change = 1.0;
  expect_throw(l, "min_change");
}

}  // namespace
