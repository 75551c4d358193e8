// Tests of include/primap/hexapod.hpp: cubic FJH geometry (docs/rig-model.md), the small-motion
// Jacobians of the paper's eq. (16), the exact inverse/forward kinematics, and the paper's
// Section 3 claim that J barely varies over the stroke.

// Heap allocations inside Eigen are counted (not aborted) so the per-cycle calls can be checked
// to be allocation-free even in a Release (NDEBUG) build. Must precede every Eigen include.
#define EIGEN_RUNTIME_NO_MALLOC
inline int& eigen_assert_failures() {
  static int count = 0;
  return count;
}
#define eigen_assert(x)                    \
  do {                                     \
    if (!(x)) ++::eigen_assert_failures(); \
  } while (false)

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <random>
#include <vector>

#include "primap/hexapod.hpp"

namespace {

using primap::CubicHexapod;
using primap::HexapodGeometry;
using primap::Status;
using Vector3 = Eigen::Vector3d;
using Vector6 = CubicHexapod::Vector6;
using Matrix6 = CubicHexapod::Matrix6;
using Pose = CubicHexapod::Pose;

constexpr double kL = 0.4064;
constexpr double kStroke = 0.000635;
const double kPi = std::acos(-1.0);

Pose make_pose(double a, double b, double g, double x, double y, double z) {
  Pose p;
  p << a, b, g, x, y, z;
  return p;
}

// Strut lengths computed independently of the header's rotation(): Eigen's AngleAxis product.
Vector6 reference_lengths(const CubicHexapod& hex, const Pose& x) {
  const Eigen::Matrix3d R =
      (Eigen::AngleAxisd(x(2), Vector3::UnitZ()) * Eigen::AngleAxisd(x(1), Vector3::UnitY()) *
       Eigen::AngleAxisd(x(0), Vector3::UnitX()))
          .toRotationMatrix();
  Vector6 l;
  for (int i = 0; i < 6; ++i) {
    l(i) = (x.tail<3>() + R * hex.top_node(i) - hex.bottom_node(i)).norm();
  }
  return l;
}

// Central differences of the exact inverse kinematics: d l / d x.
Matrix6 fd_inverse_jacobian(const CubicHexapod& hex, const Pose& x, double h) {
  Matrix6 jl;
  for (int k = 0; k < 6; ++k) {
    Pose xp = x, xm = x;
    xp(k) += h;
    xm(k) -= h;
    jl.col(k) = (reference_lengths(hex, xp) - reference_lengths(hex, xm)) / (2.0 * h);
  }
  return jl;
}

// Central differences of the forward kinematics: d x / d l (independent of jacobian_at, which
// forward_kinematics uses only as a Newton direction; the converged pose does not depend on it).
Matrix6 fd_jacobian(const CubicHexapod& hex, const Pose& x, double h) {
  const Vector6 l0 = hex.strut_lengths(x);
  Matrix6 j;
  for (int k = 0; k < 6; ++k) {
    Vector6 lp = l0, lm = l0;
    lp(k) += h;
    lm(k) -= h;
    Pose xp, xm;
    EXPECT_EQ(hex.forward_kinematics(lp, x, xp), Status::ok);
    EXPECT_EQ(hex.forward_kinematics(lm, x, xm), Status::ok);
    j.col(k) = (xp - xm) / (2.0 * h);
  }
  return j;
}

double relative_variation(const CubicHexapod& hex, const Pose& x) {
  return (hex.jacobian_at(x) - hex.jacobian()).norm() / hex.jacobian().norm();
}

// ---------------------------------------------------------------------------------------------
// Geometry

TEST(HexapodGeometry, NodesLieOnTheDocumentedPlanesAndCircle) {
  const CubicHexapod hex;
  const double h = kL / std::sqrt(3.0);
  const double r = kL * std::sqrt(2.0 / 3.0);
  EXPECT_NEAR(hex.node_plane_separation(), 0.23464, 5e-6);  // model page figures
  EXPECT_NEAR(hex.node_radius(), 0.33182, 5e-6);
  for (int k = 0; k < 3; ++k) {
    const Vector3 p = hex.payload_node(k);
    const Vector3 q = hex.base_node(k);
    EXPECT_NEAR(p.z(), h / 2, 1e-15);
    EXPECT_NEAR(q.z(), -h / 2, 1e-15);
    EXPECT_NEAR(p.head<2>().norm(), r, 1e-15);
    EXPECT_NEAR(q.head<2>().norm(), r, 1e-15);
    // Documented azimuths: q_k at (k-1) 120 deg, p_k 60 deg further counter-clockwise.
    const double phi_q = 2.0 * kPi * k / 3.0;
    EXPECT_NEAR(q.x(), r * std::cos(phi_q), 1e-15);
    EXPECT_NEAR(q.y(), r * std::sin(phi_q), 1e-15);
    const double turn = std::atan2(p.y(), p.x()) - std::atan2(q.y(), q.x());
    EXPECT_NEAR(std::remainder(turn - kPi / 3, 2 * kPi), 0.0, 1e-14) << "node " << k + 1;
    EXPECT_EQ(hex.payload_nodes().col(k), p);
    EXPECT_EQ(hex.base_nodes().col(k), q);
  }
}

TEST(HexapodGeometry, StrutsAreCubeEdgesOfNominalLength) {
  const CubicHexapod hex;
  const Vector6 l = hex.strut_lengths(Pose::Zero());
  for (int i = 0; i < 6; ++i) {
    const Vector3 d = hex.top_node(i) - hex.bottom_node(i);
    EXPECT_NEAR(d.norm(), kL, 1e-15) << "strut " << i + 1;
    EXPECT_NEAR(l(i), kL, 1e-15) << "strut " << i + 1;
    EXPECT_NEAR(hex.strut_unit(i).norm(), 1.0, 1e-15);
    EXPECT_NEAR(hex.strut_unit(i).dot(d), kL, 1e-15);  // points from base node to top node
    // Cube edges make the same angle with the body diagonal: cos = 1/sqrt(3).
    EXPECT_NEAR(hex.strut_unit(i).z(), 1.0 / std::sqrt(3.0), 1e-15);
    EXPECT_EQ(hex.top_nodes().col(i), hex.top_node(i));
    EXPECT_EQ(hex.bottom_nodes().col(i), hex.bottom_node(i));
    EXPECT_EQ(hex.strut_units().col(i), hex.strut_unit(i));
    EXPECT_EQ(hex.top_node(i), hex.payload_node(CubicHexapod::strut_top_node(i)));
    EXPECT_EQ(hex.bottom_node(i), hex.base_node(CubicHexapod::strut_bottom_node(i)));
  }
  EXPECT_NEAR(hex.strut_length_changes(Pose::Zero()).cwiseAbs().maxCoeff(), 0.0, 1e-15);
  // u1, u2, u3 are the three cube edge directions: an orthonormal basis.
  const Eigen::Matrix3d U = hex.strut_units().leftCols<3>();
  EXPECT_TRUE((U.transpose() * U).isApprox(Eigen::Matrix3d::Identity(), 1e-15));
}

TEST(HexapodGeometry, StrutsSharingANodeAreOrthogonalAndOfDifferentFamilies) {
  const CubicHexapod hex;
  int sharing_pairs = 0;
  for (int i = 0; i < 6; ++i) {
    for (int j = i + 1; j < 6; ++j) {
      // Decide "shares a node" from the positions, not from the index maps.
      const bool share_top = (hex.top_node(i) - hex.top_node(j)).norm() < 1e-12;
      const bool share_bottom = (hex.bottom_node(i) - hex.bottom_node(j)).norm() < 1e-12;
      if (!share_top && !share_bottom) continue;
      ++sharing_pairs;
      EXPECT_NEAR(hex.strut_unit(i).dot(hex.strut_unit(j)), 0.0, 1e-15)
          << "struts " << i + 1 << " and " << j + 1;
      EXPECT_NE(i % 2, j % 2) << "struts " << i + 1 << " and " << j + 1 << " share a node";
      EXPECT_NE(CubicHexapod::strut_family(i), CubicHexapod::strut_family(j));
    }
  }
  EXPECT_EQ(sharing_pairs, 6);  // three top and three bottom nodes, two struts each
}

TEST(HexapodGeometry, OppositeStrutsAreParallel) {
  const CubicHexapod hex;
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR((hex.strut_unit(i) - hex.strut_unit(i + 3)).norm(), 0.0, 1e-15)
        << "struts " << i + 1 << " and " << i + 4;
    // Opposite struts share no node and sit symmetrically about the cube centre.
    EXPECT_NEAR((hex.top_node(i) + hex.bottom_node(i + 3)).norm(), 0.0, 1e-15);
  }
}

TEST(HexapodGeometry, EachFamilyIsAThreeFoldSymmetricSet) {
  const CubicHexapod hex;
  const Eigen::Matrix3d Rz120 =
      Eigen::AngleAxisd(2.0 * kPi / 3.0, Vector3::UnitZ()).toRotationMatrix();
  for (int i = 0; i < 6; ++i) {
    const int next = (i + 2) % 6;  // 1 -> 3 -> 5 -> 1, 2 -> 4 -> 6 -> 2
    EXPECT_EQ(CubicHexapod::strut_family(i), CubicHexapod::strut_family(next));
    EXPECT_NEAR((Rz120 * hex.top_node(i) - hex.top_node(next)).norm(), 0.0, 1e-14);
    EXPECT_NEAR((Rz120 * hex.bottom_node(i) - hex.bottom_node(next)).norm(), 0.0, 1e-14);
  }
  // The rotation maps each strut onto exactly one strut, of its own family: the families are
  // closed under it and are not images of each other.
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j < 6; ++j) {
      const bool same = (Rz120 * hex.top_node(i) - hex.top_node(j)).norm() < 1e-12 &&
                        (Rz120 * hex.bottom_node(i) - hex.bottom_node(j)).norm() < 1e-12;
      EXPECT_EQ(same, j == (i + 2) % 6) << "strut " << i + 1 << " -> strut " << j + 1;
    }
  }
  // Odd struts run counter-clockwise (+60 deg) from their base node, even struts clockwise.
  for (int i = 0; i < 6; ++i) {
    const Vector3 q = hex.bottom_node(i), p = hex.top_node(i);
    const double turn = q.x() * p.y() - q.y() * p.x();  // z of q x p
    if (i % 2 == 0)
      EXPECT_GT(turn, 0.0) << "strut " << i + 1;
    else
      EXPECT_LT(turn, 0.0) << "strut " << i + 1;
  }
}

TEST(HexapodGeometry, InvalidGeometryThrowsNamingTheParameter) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  struct Case {
    HexapodGeometry g;
    const char* expected;
  };
  const std::vector<Case> cases = {
      {{0.0, kStroke}, "strut_length must be positive and finite"},
      {{-0.4, kStroke}, "strut_length must be positive and finite [m], got -0.4"},
      {{nan, kStroke}, "strut_length must be positive and finite"},
      {{inf, kStroke}, "strut_length must be positive and finite"},
      {{kL, 0.0}, "stroke must be positive and finite"},
      {{kL, -1e-3}, "stroke must be positive and finite [m], got -0.001"},
      {{kL, nan}, "stroke must be positive and finite"},
      {{kL, inf}, "stroke must be positive and finite"},
      {{kL, kL}, "stroke must be smaller than strut_length"},
      {{0.1, 0.2}, "stroke must be smaller than strut_length, got stroke 0.2"},
  };
  for (const Case& c : cases) {
    try {
      CubicHexapod hex(c.g);
      ADD_FAILURE() << "no exception for strut_length " << c.g.strut_length << ", stroke "
                    << c.g.stroke;
    } catch (const primap::invalid_argument& e) {
      EXPECT_THAT(e.what(), testing::HasSubstr(c.expected));
      EXPECT_THAT(e.what(), testing::HasSubstr("HexapodGeometry."));
    }
  }
  EXPECT_NO_THROW(CubicHexapod(HexapodGeometry{1.0, 0.999}));
}

TEST(HexapodGeometry, BadIndexThrows) {
  const CubicHexapod hex;
  try {
    (void)hex.top_node(6);
    ADD_FAILURE() << "no exception";
  } catch (const primap::invalid_argument& e) {
    EXPECT_THAT(e.what(), testing::HasSubstr("top_node: index 6 outside 0..5"));
  }
  try {
    (void)hex.base_node(-1);
    ADD_FAILURE() << "no exception";
  } catch (const primap::invalid_argument& e) {
    EXPECT_THAT(e.what(), testing::HasSubstr("base_node: index -1 outside 0..2"));
  }
  EXPECT_THROW((void)hex.strut_unit(-1), primap::invalid_argument);
  EXPECT_THROW((void)hex.bottom_node(6), primap::invalid_argument);
  EXPECT_THROW((void)hex.payload_node(3), primap::invalid_argument);
}

TEST(HexapodGeometry, ScalesWithTheStrutLength) {
  const CubicHexapod a(HexapodGeometry{1.0, 0.01});
  const CubicHexapod b;
  EXPECT_TRUE((a.top_nodes() * kL).isApprox(b.top_nodes(), 1e-15));
  EXPECT_TRUE(a.strut_units().isApprox(b.strut_units(), 1e-15));
  EXPECT_EQ(b.geometry().strut_length, kL);
  EXPECT_EQ(b.geometry().stroke, kStroke);
  EXPECT_EQ(a.geometry().stroke, 0.01);
}

// ---------------------------------------------------------------------------------------------
// Rotation and inverse kinematics

TEST(HexapodKinematics, RotationIsRzRyRx) {
  const Pose x = make_pose(0.3, -0.7, 1.1, 0.0, 0.0, 0.0);
  const Eigen::Matrix3d expected =
      (Eigen::AngleAxisd(1.1, Vector3::UnitZ()) * Eigen::AngleAxisd(-0.7, Vector3::UnitY()) *
       Eigen::AngleAxisd(0.3, Vector3::UnitX()))
          .toRotationMatrix();
  EXPECT_TRUE(CubicHexapod::rotation(x).isApprox(expected, 1e-15));
  // First order: R = I + [w]x with w = (alpha, beta, gamma).
  const double e = 1e-7;
  const Eigen::Matrix3d R = CubicHexapod::rotation(make_pose(e, 2 * e, 3 * e, 0, 0, 0));
  Eigen::Matrix3d expected_small;
  expected_small << 1, -3 * e, 2 * e, 3 * e, 1, -e, -2 * e, e, 1;
  EXPECT_LT((R - expected_small).cwiseAbs().maxCoeff(), 1e-13);
}

TEST(HexapodKinematics, StrutLengthsMatchADirectComputation) {
  const CubicHexapod hex;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int n = 0; n < 50; ++n) {
    const Pose x = make_pose(0.2 * u(rng), 0.2 * u(rng), 0.2 * u(rng), 0.02 * u(rng), 0.02 * u(rng),
                             0.02 * u(rng));
    const Vector6 l = hex.strut_lengths(x);
    EXPECT_LT((l - reference_lengths(hex, x)).cwiseAbs().maxCoeff(), 1e-15);
    EXPECT_LT((hex.strut_length_changes(x) - (l - Vector6::Constant(kL))).cwiseAbs().maxCoeff(),
              1e-17);
  }
  // Pure translation along z by d: l^2 = L^2 + 2 d L/sqrt(3) + d^2 for every strut (u_z =
  // 1/sqrt(3)).
  const double d = 1e-3;
  const double expected = std::sqrt(kL * kL + 2.0 * d * kL / std::sqrt(3.0) + d * d);
  const Vector6 l = hex.strut_lengths(make_pose(0, 0, 0, 0, 0, d));
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(l(i), expected, 1e-15);
}

TEST(HexapodKinematics, WithinStroke) {
  const CubicHexapod hex;
  EXPECT_TRUE(hex.within_stroke(Pose::Zero()));
  // tz moves every strut by u_z tz = tz / sqrt(3) to first order.
  EXPECT_TRUE(hex.within_stroke(make_pose(0, 0, 0, 0, 0, 0.99 * std::sqrt(3.0) * kStroke)));
  EXPECT_FALSE(hex.within_stroke(make_pose(0, 0, 0, 0, 0, 1.01 * std::sqrt(3.0) * kStroke)));
  EXPECT_FALSE(hex.within_stroke(make_pose(std::nan(""), 0, 0, 0, 0, 0)));
}

// ---------------------------------------------------------------------------------------------
// Nominal Jacobians (paper eq. 16, model page)

TEST(HexapodJacobian, RowsAreTheDocumentedFormula) {
  const CubicHexapod hex;
  for (int i = 0; i < 6; ++i) {
    const Vector3 p = hex.top_node(i), u = hex.strut_unit(i);
    const Vector3 m = p.cross(u);
    for (int k = 0; k < 3; ++k) {
      EXPECT_DOUBLE_EQ(hex.inverse_jacobian()(i, k), m(k));
      EXPECT_DOUBLE_EQ(hex.inverse_jacobian()(i, k + 3), u(k));
    }
  }
  EXPECT_TRUE(hex.inverse_jacobian_at(Pose::Zero()).isApprox(hex.inverse_jacobian(), 1e-15));
}

TEST(HexapodJacobian, GramMatrixIsTheCubeDiagonal) {
  const CubicHexapod hex;
  const Matrix6 gram = hex.inverse_jacobian().transpose() * hex.inverse_jacobian();
  Vector6 d;
  d << kL * kL / 2, kL * kL / 2, 2 * kL * kL, 2, 2, 2;
  EXPECT_LT((gram - Matrix6(d.asDiagonal())).cwiseAbs().maxCoeff(), 1e-15);
  // Hence J = Jl^-1 = diag(d)^-1 Jl^T, and J Jl = I.
  const Matrix6 j_closed = d.cwiseInverse().asDiagonal() * hex.inverse_jacobian().transpose();
  EXPECT_LT((hex.jacobian() - j_closed).cwiseAbs().maxCoeff(), 1e-14);
  EXPECT_LT((hex.jacobian() * hex.inverse_jacobian() - Matrix6::Identity()).cwiseAbs().maxCoeff(),
            1e-14);
}

TEST(HexapodJacobian, ConditionNumberIsTwoOverL) {
  const CubicHexapod hex;
  const Eigen::JacobiSVD<Matrix6> svd(hex.jacobian());
  const Vector6 s = svd.singularValues();
  const double cond = s(0) / s(5);
  // Singular values of Jl: L/sqrt(2) (twice), sqrt(2) L, sqrt(2) (three times); of J the
  // reciprocals.
  EXPECT_NEAR(s(0), std::sqrt(2.0) / kL, 1e-13);
  EXPECT_NEAR(s(5), 1.0 / std::sqrt(2.0), 1e-14);
  EXPECT_NEAR(cond, 2.0 / kL, 1e-13);
  EXPECT_NEAR(cond, 4.92, 0.005);  // model page: cond(J) = 4.92
  std::cout << "cond(J) = " << cond << " (2/L = " << 2.0 / kL << ")\n";
  ::testing::Test::RecordProperty("cond_J", std::to_string(cond));
}

TEST(HexapodJacobian, NominalJacobiansMatchFiniteDifferences) {
  const CubicHexapod hex;
  const Matrix6 fd = fd_inverse_jacobian(hex, Pose::Zero(), 1e-6);
  EXPECT_LT((hex.inverse_jacobian() - fd).cwiseAbs().maxCoeff(), 1e-9);
  const Matrix6 fdj = fd_jacobian(hex, Pose::Zero(), 1e-5);
  EXPECT_LT((hex.jacobian() - fdj).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(HexapodJacobian, OffsetPoseJacobiansMatchFiniteDifferences) {
  const CubicHexapod hex;
  // Inside the stroke, and far outside it (where a wrong Euler-rate map E(x) would show at O(1)).
  const std::vector<Pose> poses = {
      make_pose(2e-3, -1.5e-3, 1e-3, 2e-4, -3e-4, 4e-4),
      make_pose(-3e-3, 0.0, 0.0, 0.0, 0.0, -6e-4),
      make_pose(0.2, -0.15, 0.1, 0.02, -0.03, 0.01),
      make_pose(-0.1, 0.25, -0.12, -0.01, 0.015, -0.02),
      make_pose(0.05, 0.3, 0.15, 0.0, 0.0, 0.03),
  };
  for (const Pose& x : poses) {
    const Matrix6 jl = hex.inverse_jacobian_at(x);
    EXPECT_LT((jl - fd_inverse_jacobian(hex, x, 1e-6)).cwiseAbs().maxCoeff(), 1e-9)
        << "pose " << x.transpose();
    const Matrix6 j = hex.jacobian_at(x);
    EXPECT_LT((j - fd_jacobian(hex, x, 1e-5)).cwiseAbs().maxCoeff(), 2e-6)
        << "pose " << x.transpose();
    EXPECT_LT((j * jl - Matrix6::Identity()).cwiseAbs().maxCoeff(), 1e-12);
    Matrix6 checked = Matrix6::Zero();
    EXPECT_EQ(hex.jacobian_at(x, checked), Status::ok);
    EXPECT_EQ(checked, j);
  }
  // The large poses must really differ from the nominal J (else the test above proves little).
  EXPECT_GT((hex.jacobian_at(poses[2]) - hex.jacobian()).norm(), 0.1);
}

TEST(HexapodJacobian, CheckedJacobianRejectsBadPosesAndKeepsOutput) {
  const CubicHexapod hex;
  Matrix6 out = Matrix6::Constant(7.0);
  EXPECT_EQ(hex.jacobian_at(make_pose(0, std::nan(""), 0, 0, 0, 0), out), Status::non_finite_input);
  EXPECT_EQ(hex.jacobian_at(make_pose(0, 0, 0, HUGE_VAL, 0, 0), out), Status::non_finite_input);
  // beta = 90 deg: the Euler-rate map E loses rank (alpha and gamma rotate about the same axis).
  EXPECT_EQ(hex.jacobian_at(make_pose(0, kPi / 2, 0, 0, 0, 0), out), Status::out_of_range);
  // Twisting the payload by 90 deg about z: the classical twist singularity of the 3-3
  // (octahedral) hexapod. Check it with an independent SVD of finite differences first.
  const Pose twist = make_pose(0, 0, kPi / 2, 0, 0, 0);
  const Eigen::JacobiSVD<Matrix6> svd(fd_inverse_jacobian(hex, twist, 1e-6));
  EXPECT_LT(svd.singularValues()(5) / svd.singularValues()(0), 1e-8);
  // ... while a 30 deg twist is still well conditioned (the guard is not trivially tripped).
  EXPECT_EQ(hex.jacobian_at(make_pose(0, 0, kPi / 6, 0, 0, 0), out), Status::ok);
  out = Matrix6::Constant(7.0);
  EXPECT_EQ(hex.jacobian_at(twist, out), Status::out_of_range);
  EXPECT_EQ(out, Matrix6::Constant(7.0));
}

// ---------------------------------------------------------------------------------------------
// Forward kinematics

TEST(HexapodForwardKinematics, RoundTripsTheInverseKinematics) {
  const CubicHexapod hex;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int n = 0; n < 200; ++n) {
    // Up to 40x the stroke in rotation and 20x in translation: still converges from nominal.
    const Pose x = make_pose(0.05 * u(rng), 0.05 * u(rng), 0.05 * u(rng), 0.01 * u(rng),
                             0.01 * u(rng), 0.01 * u(rng));
    Pose solved = Pose::Constant(99.0);
    ASSERT_EQ(hex.forward_kinematics(hex.strut_lengths(x), solved), Status::ok);
    EXPECT_LT((solved - x).cwiseAbs().maxCoeff(), 1e-11) << "pose " << x.transpose();
    EXPECT_LT((hex.strut_lengths(solved) - hex.strut_lengths(x)).cwiseAbs().maxCoeff(),
              CubicHexapod::kForwardTolerance * kL);
  }
}

TEST(HexapodForwardKinematics, RejectsBadLengthsAndKeepsPose) {
  const CubicHexapod hex;
  const Pose keep = make_pose(1, 2, 3, 4, 5, 6);
  Pose pose = keep;
  Vector6 l = Vector6::Constant(kL);
  l(2) = std::nan("");
  EXPECT_EQ(hex.forward_kinematics(l, pose), Status::non_finite_input);
  l(2) = -kL;
  EXPECT_EQ(hex.forward_kinematics(l, pose), Status::out_of_range);
  // Lengths no pose can reach: one strut three times as long as the rest (the triangle inequality
  // through the rigid payload forbids it).
  l = Vector6::Constant(kL);
  l(0) = 3.0 * kL;
  EXPECT_EQ(hex.forward_kinematics(l, pose), Status::out_of_range);
  EXPECT_EQ(
      hex.forward_kinematics(Vector6::Constant(kL), make_pose(0, 0, std::nan(""), 0, 0, 0), pose),
      Status::non_finite_input);
  EXPECT_EQ(pose, keep);
  EXPECT_EQ(hex.forward_kinematics(Vector6::Constant(kL), pose), Status::ok);
  EXPECT_LT(pose.cwiseAbs().maxCoeff(), 1e-13);
}

// ---------------------------------------------------------------------------------------------
// Per-cycle calls do not allocate

TEST(HexapodRealTime, PerCycleCallsDoNotAllocate) {
  const CubicHexapod hex;
  const Pose x = make_pose(1e-3, -2e-3, 5e-4, 1e-4, 2e-4, -3e-4);
  const Vector6 l = hex.strut_lengths(x);
  Matrix6 j;
  Pose solved;
  const int before = eigen_assert_failures();
  Eigen::internal::set_is_malloc_allowed(false);
  const Vector6 l2 = hex.strut_lengths(x);
  const Vector6 dl = hex.strut_length_changes(x);
  const bool inside = hex.within_stroke(x);
  const Matrix6 jl = hex.inverse_jacobian_at(x);
  const Matrix6 j2 = hex.jacobian_at(x);
  const Status s1 = hex.jacobian_at(x, j);
  const Status s2 = hex.forward_kinematics(l, solved);
  const Eigen::Matrix3d R = CubicHexapod::rotation(x);
  Eigen::internal::set_is_malloc_allowed(true);
  EXPECT_EQ(eigen_assert_failures(), before);
  EXPECT_EQ(s1, Status::ok);
  EXPECT_EQ(s2, Status::ok);
  EXPECT_TRUE(inside);
  EXPECT_EQ(l2, l);
  EXPECT_TRUE(dl.allFinite() && jl.allFinite() && j2.allFinite() && R.allFinite());
  // The guard works: a dynamic-size Eigen matrix does allocate and is counted.
  Eigen::internal::set_is_malloc_allowed(false);
  Eigen::MatrixXd dynamic(6, 6);
  Eigen::internal::set_is_malloc_allowed(true);
  dynamic.setZero();
  EXPECT_GT(eigen_assert_failures(), before);
}

// ---------------------------------------------------------------------------------------------
// Paper, Section 3: "the Frobenius norms of variations on J are more than three orders of
// magnitude weaker than that of J" over the workspace.

// The s * direction on the boundary of `fraction` of the stroke (bisection on the exact IK,
// bracketed by twice the small-motion estimate).
Pose scale_to_stroke(const CubicHexapod& hex, const Pose& direction, double fraction) {
  const double limit = fraction * hex.geometry().stroke;
  double lo = 0.0;
  double hi = 2.0 * limit / (hex.inverse_jacobian() * direction).cwiseAbs().maxCoeff();
  EXPECT_GT(hex.strut_length_changes(hi * direction).cwiseAbs().maxCoeff(), limit);
  for (int it = 0; it < 56; ++it) {
    const double mid = 0.5 * (lo + hi);
    if (hex.strut_length_changes(mid * direction).cwiseAbs().maxCoeff() <= limit)
      lo = mid;
    else
      hi = mid;
  }
  return lo * direction;
}

// Poses spanning `fraction` of the stroke: the 64 vertices of the joint-space box (exact FK), the
// 12 extreme single-DOF poses, 400 random joint-space points and 400 random pose directions pushed
// to the stroke boundary. Same seed for every fraction, so the sets are scaled copies.
std::vector<Pose> workspace_samples(const CubicHexapod& hex, double fraction) {
  const double stroke = fraction * hex.geometry().stroke;
  std::vector<Pose> poses;
  auto from_lengths = [&](const Vector6& dl) {
    Pose x;
    EXPECT_EQ(hex.forward_kinematics(Vector6::Constant(hex.geometry().strut_length) + dl, x),
              Status::ok);
    poses.push_back(x);
  };
  for (int corner = 0; corner < 64; ++corner) {
    Vector6 dl;
    for (int i = 0; i < 6; ++i) dl(i) = ((corner >> i) & 1) ? stroke : -stroke;
    from_lengths(dl);
  }
  for (int k = 0; k < 6; ++k) {
    for (double sign : {-1.0, 1.0}) {
      Pose d = Pose::Zero();
      d(k) = sign * 0.1;  // far outside the stroke; bisection brings it back
      poses.push_back(scale_to_stroke(hex, d, fraction));
    }
  }
  std::mt19937 rng(2024);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int n = 0; n < 400; ++n) {
    Vector6 dl;
    for (int i = 0; i < 6; ++i) dl(i) = stroke * u(rng);
    from_lengths(dl);
  }
  for (int n = 0; n < 400; ++n) {
    Pose d;
    for (int i = 0; i < 3; ++i) d(i) = 0.1 * u(rng);
    for (int i = 3; i < 6; ++i) d(i) = 0.02 * u(rng);
    poses.push_back(scale_to_stroke(hex, d, fraction));
  }
  return poses;
}

double max_variation(const CubicHexapod& hex, const std::vector<Pose>& poses, double fraction) {
  double worst = 0.0;
  for (const Pose& x : poses) {
    EXPECT_LE(hex.strut_length_changes(x).cwiseAbs().maxCoeff(),
              fraction * hex.geometry().stroke * (1.0 + 1e-9));
    worst = std::max(worst, relative_variation(hex, x));
  }
  return worst;
}

TEST(HexapodJacobianVariation, OverTheStroke) {
  const CubicHexapod hex;
  const std::vector<Pose> full = workspace_samples(hex, 1.0);
  const std::vector<Pose> quarter = workspace_samples(hex, 0.25);
  const double v_full = max_variation(hex, full, 1.0);
  const double v_quarter = max_variation(hex, quarter, 0.25);

  // Independent first-order reference at the vertex dl = +stroke (pure heave tz): a translation v
  // turns strut i by dn_i = (I - u_i u_i^T) v / L, so dJl = [(p_i x dn_i)^T, dn_i^T] and
  // dJ = -J dJl J.
  const Pose heave = full[63];  // corner 63: every strut at +stroke
  EXPECT_LT(heave.head<5>().cwiseAbs().maxCoeff(), 1e-12);
  const double tz = heave(5);
  // Exact heave: (L + s)^2 = L^2 + 2 tz L / sqrt(3) + tz^2.
  const double tz_exact =
      -kL / std::sqrt(3.0) + std::sqrt(kL * kL / 3.0 + 2.0 * kL * kStroke + kStroke * kStroke);
  EXPECT_NEAR(tz, tz_exact, 1e-15);
  Matrix6 djl;
  for (int i = 0; i < 6; ++i) {
    const Vector3 u = hex.strut_unit(i);
    const Vector3 dn = (Eigen::Matrix3d::Identity() - u * u.transpose()) * Vector3::UnitZ() / kL;
    djl.row(i) << hex.top_node(i).cross(dn).transpose(), dn.transpose();
  }
  const double predicted =
      tz * (hex.jacobian() * djl * hex.jacobian()).norm() / hex.jacobian().norm();
  const double heave_measured = relative_variation(hex, heave);
  EXPECT_NEAR(heave_measured, predicted, 0.01 * predicted);

  // The variation is first order in the motion: the two scaled sample sets differ by 4x.
  EXPECT_NEAR(v_full / v_quarter, 4.0, 0.04);
  // The worst pose is a heave-like vertex: within 5% of the analytic heave figure.
  EXPECT_GE(v_full, heave_measured);
  EXPECT_LT(v_full, 1.05 * predicted);
  // The paper's claim (< 1e-3) holds over the operating range of the experiment (peak strut
  // motion about 15% of the stroke, model page), here checked out to 25% of the stroke ...
  EXPECT_LT(v_quarter, 1e-3);
  // ... but NOT over the whole stroke in this exact model: the figure there is about 3e-3, i.e.
  // about 2.5 orders of magnitude below ||J||_F.
  EXPECT_GT(v_full, 1e-3);
  EXPECT_LT(v_full, 4e-3);

  std::cout << "max ||J(x) - J(0)||_F / ||J(0)||_F over the full stroke (" << full.size()
            << " poses): " << v_full << "\n"
            << "  heave vertex (all struts +stroke, tz = " << tz << " m): " << heave_measured
            << " (first-order prediction " << predicted << ")\n"
            << "  within 25% of the stroke: " << v_quarter << "\n"
            << "  the 1e-3 claim holds up to " << 1e-3 / v_full * 100.0 << "% of the stroke\n";
  ::testing::Test::RecordProperty("max_relative_J_variation_full_stroke", std::to_string(v_full));
  ::testing::Test::RecordProperty("max_relative_J_variation_quarter_stroke",
                                  std::to_string(v_quarter));
  ::testing::Test::RecordProperty("heave_vertex_relative_J_variation",
                                  std::to_string(heave_measured));
}

}  // namespace
