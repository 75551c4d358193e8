// The arm example (tools/programs/primap_arm_example.cpp, docs/arm-example.md): the Panda
// kinematics of tools/programs/arm/panda_kinematics.hpp against central finite differences of its
// own forward kinematics and against KDL (an independently built chain: ChainFkSolverPos_recursive,
// ChainJntToJacSolver); then the program's --json against the claims of the docs.

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <random>
#include <string>

#include "arm/panda_kinematics.hpp"

#ifdef PRIMAP_HAVE_KDL
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>

#include "arm/panda_kdl.hpp"
#endif
#ifdef PRIMAP_ARM_EXAMPLE_EXE
#include <nlohmann/json.hpp>
#endif

namespace {

using primap::arm::PandaKinematics;
using primap::arm::PandaParameters;
using primap::arm::Vector7;

Vector7 random_q(std::mt19937_64& rng) {
  const PandaParameters P;
  Vector7 q;
  for (int j = 0; j < 7; ++j) {
    const auto jj = static_cast<std::size_t>(j);
    q(j) = std::uniform_real_distribution<double>(P.q_min[jj], P.q_max[jj])(rng);
  }
  return q;
}

TEST(PandaKinematics, JacobianMatchesFiniteDifferencesOfTheForwardKinematics) {
  const PandaKinematics kin;
  std::mt19937_64 rng(3);
  const double h = 1e-6;
  for (int trial = 0; trial < 50; ++trial) {
    const Vector7 q = random_q(rng);
    Eigen::Isometry3d T;
    const primap::arm::Jacobian6x7 J = kin.jacobian(q, &T);
    EXPECT_LT((T.matrix() - kin.fk(q).matrix()).norm(), 1e-15);
    for (int i = 0; i < 7; ++i) {
      Vector7 qp = q, qm = q;
      qp(i) += h;
      qm(i) -= h;
      const Eigen::Isometry3d Tp = kin.fk(qp), Tm = kin.fk(qm);
      const Eigen::Vector3d v = (Tp.translation() - Tm.translation()) / (2 * h);
      const Eigen::Vector3d w =
          primap::arm::rotation_vector(Tp.linear() * Tm.linear().transpose()) / (2 * h);
      EXPECT_LT((J.block<3, 1>(0, i) - v).norm(), 1e-8) << "joint " << i + 1;
      EXPECT_LT((J.block<3, 1>(3, i) - w).norm(), 1e-8) << "joint " << i + 1;
    }
  }
}

TEST(PandaKinematics, MatchesKdl) {
#ifndef PRIMAP_HAVE_KDL
  GTEST_SKIP() << "built without KDL (liborocos-kdl-dev not found by CMake)";
#else
  const PandaKinematics kin;
  const KDL::Chain chain = primap::arm::kdl_panda();
  ASSERT_EQ(chain.getNrOfJoints(), 7u);
  KDL::ChainFkSolverPos_recursive fk(chain);
  KDL::ChainJntToJacSolver jac(chain);
  std::mt19937_64 rng(5);
  for (int trial = 0; trial < 100; ++trial) {
    const Vector7 q = random_q(rng);
    KDL::JntArray qk(7);
    for (int j = 0; j < 7; ++j) qk(j) = q(j);
    KDL::Frame F;
    ASSERT_GE(fk.JntToCart(qk, F), 0);
    KDL::Jacobian Jk(7);
    ASSERT_GE(jac.JntToJac(qk, Jk), 0);
    Eigen::Isometry3d T;
    const primap::arm::Jacobian6x7 J = kin.jacobian(q, &T);
    for (int r = 0; r < 3; ++r) {
      EXPECT_NEAR(T.translation()(r), F.p(r), 1e-12);
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(T.linear()(r, c), F.M(r, c), 1e-12);
    }
    EXPECT_LT((J - Jk.data).norm(), 1e-12) << "trial " << trial;
  }
#endif
}

#ifdef PRIMAP_ARM_EXAMPLE_EXE
TEST(ArmExample, TaskStackKeepsTheLimitsAndTheTasksWhereKdlDoesNot) {
  const std::string cmd = std::string("'") + PRIMAP_ARM_EXAMPLE_EXE + "' --json 2>/dev/null";
  std::FILE* p = popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::string out;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  const int st = pclose(p);
  ASSERT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << out;
  const nlohmann::json j = nlohmann::json::parse(out);
  const nlohmann::json& m = j["methods"];
  const nlohmann::json& ts = m["task_stack"];
  const double q7_max = PandaParameters{}.q_max[6];
  // TaskStack: never outside the limits, yet joint 7 is driven to its upper limit ...
  EXPECT_EQ(ts["limit_violation_cycles"].get<long>(), 0);
  EXPECT_EQ(ts["position_clamped_cycles"].get<long>(), 0);
  EXPECT_NEAR(ts["q_max_reached"][6].get<double>(), q7_max, 1e-9);
  // ... and both task levels are met by the applied velocity to round-off (feasible here), so
  // the errors are the 1 kHz feedback's lag alone (below 0.05 mm and 0.05 mrad).
  EXPECT_LT(ts["position_residual_max_m_per_s"].get<double>(), 1e-9);
  EXPECT_LT(ts["orientation_residual_max_rad_per_s"].get<double>(), 1e-9);
  EXPECT_LT(ts["position_error_max_mm"].get<double>(), 0.05);
  EXPECT_LT(ts["orientation_error_max_mrad"].get<double>(), 0.05);
  EXPECT_EQ(ts["step_cap_hits"].get<long>(), 0);
  EXPECT_EQ(ts["solver_errors"].get<long>(), 0);
  if (!m["kdl_pinv_nso"]["available"].get<bool>()) {
    GTEST_SKIP() << "KDL columns skipped: " << m["kdl_pinv_nso"]["skipped"];
  }
  // KDL without the clamp: past the limit (measured 0.27 rad for pinv_nso, 1.2 for wdls).
  EXPECT_GT(m["kdl_pinv_nso_unclamped"]["limit_violation_cycles"].get<long>(), 100);
  EXPECT_GT(m["kdl_pinv_nso_unclamped"]["max_limit_violation_rad"].get<double>(), 0.1);
  EXPECT_GT(m["kdl_wdls_unclamped"]["max_limit_violation_rad"].get<double>(), 0.1);
  // KDL clamped: inside the limits, but the clamp costs a task level: pinv_nso loses the
  // orientation (measured 56 mrad), wdls the position (4.7 mm).
  EXPECT_EQ(m["kdl_pinv_nso"]["limit_violation_cycles"].get<long>(), 0);
  EXPECT_GT(m["kdl_pinv_nso"]["position_clamped_cycles"].get<long>(), 100);
  EXPECT_GT(m["kdl_pinv_nso"]["orientation_error_max_mrad"].get<double>(),
            100 * ts["orientation_error_max_mrad"].get<double>());
  EXPECT_GT(m["kdl_wdls"]["position_error_max_mm"].get<double>(), 1.0);
}
#endif

}  // namespace
