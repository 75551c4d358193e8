#pragma once
/// \file tools/programs/arm/panda_kinematics.hpp
/// Forward kinematics and the geometric Jacobian of a Franka Emika Panda (7 revolute joints) from
/// its published modified (Craig) Denavit-Hartenberg parameters and joint limits
/// (docs/arm-example.md, "The arm", gives the source). Used by primap-arm-example; not part of
/// the library.
///
/// Frames (modified DH): T_i = RotX(alpha_i) TransX(a_i) RotZ(q_i) TransZ(d_i), i = 1..7, then
/// the flange TransZ(d_F). Joint i turns about the z axis of frame i, whose origin o_i lies on
/// that axis. The geometric Jacobian at the flange point p (base-frame coordinates) has columns
///     J_v,i = z_i x (p - o_i),   J_w,i = z_i
/// so that (v; w) = J qdot with v the flange point's linear velocity and w the angular velocity.
/// Everything is fixed-size; fk() and jacobian() are noexcept and do not allocate.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cmath>

namespace primap {
namespace arm {

/// The Panda's modified DH table [m, rad], joint limits [rad] and velocity limits [rad/s].
struct PandaParameters {
  static constexpr int kJoints = 7;
  std::array<double, 7> a{0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088};
  std::array<double, 7> d{0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0};
  std::array<double, 7> alpha{0.0,
                              -1.57079632679489662,
                              1.57079632679489662,
                              1.57079632679489662,
                              -1.57079632679489662,
                              1.57079632679489662,
                              1.57079632679489662};
  double flange_d = 0.107;
  std::array<double, 7> q_min{-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973};
  std::array<double, 7> q_max{2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973};
  std::array<double, 7> qdot_max{2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100};
};

using Vector7 = Eigen::Matrix<double, 7, 1>;
using Jacobian6x7 = Eigen::Matrix<double, 6, 7>;

/// Kinematics of one Panda (file comment).
class PandaKinematics {
 public:
  explicit PandaKinematics(const PandaParameters& p = PandaParameters{}) : p_(p) {}

  /// Flange pose in the base frame.
  Eigen::Isometry3d fk(const Vector7& q) const noexcept {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    for (int i = 0; i < 7; ++i) T = T * link(i, q(i));
    T.translate(Eigen::Vector3d(0.0, 0.0, p_.flange_d));
    return T;
  }

  /// Geometric Jacobian at the flange (file comment); also returns the flange pose.
  Jacobian6x7 jacobian(const Vector7& q, Eigen::Isometry3d* flange = nullptr) const noexcept {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    std::array<Eigen::Vector3d, 7> z, o;
    for (int i = 0; i < 7; ++i) {
      T = T * link(i, q(i));
      z[static_cast<std::size_t>(i)] = T.linear().col(2);
      o[static_cast<std::size_t>(i)] = T.translation();
    }
    T.translate(Eigen::Vector3d(0.0, 0.0, p_.flange_d));
    const Eigen::Vector3d pe = T.translation();
    Jacobian6x7 J;
    for (int i = 0; i < 7; ++i) {
      const auto k = static_cast<std::size_t>(i);
      J.block<3, 1>(0, i) = z[k].cross(pe - o[k]);
      J.block<3, 1>(3, i) = z[k];
    }
    if (flange != nullptr) *flange = T;
    return J;
  }

  const PandaParameters& parameters() const noexcept { return p_; }

 private:
  /// T_i = RotX(alpha_i) TransX(a_i) RotZ(q_i) TransZ(d_i).
  Eigen::Isometry3d link(int i, double qi) const noexcept {
    const auto k = static_cast<std::size_t>(i);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.rotate(Eigen::AngleAxisd(p_.alpha[k], Eigen::Vector3d::UnitX()));
    T.translate(Eigen::Vector3d(p_.a[k], 0.0, 0.0));
    T.rotate(Eigen::AngleAxisd(qi, Eigen::Vector3d::UnitZ()));
    T.translate(Eigen::Vector3d(0.0, 0.0, p_.d[k]));
    return T;
  }

  PandaParameters p_;
};

/// The rotation vector (axis times angle, |angle| <= pi) of R: log(R) as a vector.
inline Eigen::Vector3d rotation_vector(const Eigen::Matrix3d& R) noexcept {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

}  // namespace arm
}  // namespace primap
