#pragma once
/// \file tools/programs/arm/panda_kdl.hpp
/// The Panda of panda_kinematics.hpp as a KDL chain, built independently of that header's
/// product: the modified-DH product RotX(alpha_i) TransX(a_i) RotZ(q_i) TransZ(d_i) regrouped
/// into standard-DH segments RotZ(q_i) TransZ(d_i) TransX(a_{i+1}) RotX(alpha_{i+1})
/// (KDL::Frame::DH), alpha_1 = a_1 = 0, the flange's TransZ(d_F) added to the last segment.
/// Needs KDL (Debian liborocos-kdl-dev).

#include <kdl/chain.hpp>
#include <kdl/frames.hpp>

#include "arm/panda_kinematics.hpp"

namespace primap {
namespace arm {

inline KDL::Chain kdl_panda(const PandaParameters& P = PandaParameters{}) {
  KDL::Chain chain;
  for (std::size_t i = 0; i < 7; ++i) {
    const double a_next = i + 1 < 7 ? P.a[i + 1] : 0.0;
    const double alpha_next = i + 1 < 7 ? P.alpha[i + 1] : 0.0;
    const double d = P.d[i] + (i == 6 ? P.flange_d : 0.0);
    chain.addSegment(
        KDL::Segment(KDL::Joint(KDL::Joint::RotZ), KDL::Frame::DH(a_next, alpha_next, d, 0.0)));
  }
  return chain;
}

}  // namespace arm
}  // namespace primap
