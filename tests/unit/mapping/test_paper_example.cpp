// The paper's example (Sections 3-4): the UW hexapod's J (eq. 16), major DOFs (alpha, beta),
// secondary (gamma, tx, ty, tz), Theorem 2.4 with W2 = 0 and the three weightings Wa, Wb, Wc.
// Checks: the MDOF are produced exactly; under Wb struts 1,3,5 move less than under Wa
// (and 2,4,6 more: the price); under Wc struts 2,4,6 move less than under Wb.

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>
#include <primap/control/experiment_weights.hpp>
#include <primap/hexapod.hpp>
#include <primap/primap.hpp>

namespace {

using VM = primap::VelocityMapping<6, 2, 4>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

struct SpiralStats {
  Vec6 rms = Vec6::Zero();
  double max_mdof_err = 0;
};

// Maps the paper's 16 s, 500 urad, 2-turn spiral (model page) sample by sample.
SpiralStats map_spiral(const VM& vm) {
  SpiralStats s;
  const int n = 4000;
  for (int k = 0; k < n; ++k) {
    const double t = 16.0 * k / n;
    const double r = 500e-6 * t / 16.0, ph = 2 * M_PI * 2 * t / 16.0;
    const Eigen::Vector2d vmd(r * std::cos(ph), r * std::sin(ph));
    const Vec6 dl = vm.map(vmd, Eigen::Vector4d::Zero(), Vec6::Zero());
    s.rms += dl.cwiseAbs2();
    s.max_mdof_err =
        std::max(s.max_mdof_err, (vm.major_jacobian() * dl - vmd).cwiseAbs().maxCoeff());
  }
  s.rms = (s.rms / n).cwiseSqrt();
  return s;
}

TEST(PaperExample, WeightingsShiftStrutMotionWithoutTouchingMdof) {
  const primap::CubicHexapod hex;
  SpiralStats st[3];
  for (int i = 0; i < 3; ++i) {
    const auto w = primap::kExperimentWeightings[i];
    VM vm(hex.jacobian(), primap::experiment_weight(w), Eigen::Matrix4d::Zero());
    ASSERT_EQ(vm.solution_case(), primap::SolutionCase::theorem_2_4);
    st[i] = map_spiral(vm);
    std::printf("%s: max MDOF error %.2e rad, strut RMS [um]:", primap::to_string(w),
                st[i].max_mdof_err);
    for (int j = 0; j < 6; ++j) std::printf(" %.4f", st[i].rms(j) * 1e6);
    std::printf("\n");
    // Round-off level relative to the 500 urad command.
    EXPECT_LE(st[i].max_mdof_err, 1e-15) << primap::to_string(w);
  }
  const Vec6 &a = st[0].rms, &b = st[1].rms, &c = st[2].rms;
  for (int j : {0, 2, 4}) EXPECT_LT(b(j), a(j)) << "strut " << j + 1 << ": Wb should reduce it";
  for (int j : {1, 3, 5}) EXPECT_GT(b(j), a(j)) << "strut " << j + 1 << ": the price under Wb";
  for (int j : {1, 3, 5}) EXPECT_LT(c(j), b(j)) << "strut " << j + 1 << ": Wc should reduce it";
}

// Wa = I: Theorem 2.4 with qd = 0 is the minimum-norm displacement Jm+ vmd.
TEST(PaperExample, WaIsMinimumNormStrutMotion) {
  const primap::CubicHexapod hex;
  VM vm(hex.jacobian(), Eigen::Matrix<double, 6, 6>::Identity(), Eigen::Matrix4d::Zero());
  const Eigen::Matrix<double, 2, 6> Jm = hex.jacobian().topRows<2>();
  const Eigen::Vector2d vmd(300e-6, -200e-6);
  const Vec6 ref = Jm.transpose() * (Jm * Jm.transpose()).inverse() * vmd;
  EXPECT_LE((vm.map(vmd, Eigen::Vector4d::Zero(), Vec6::Zero()) - ref).norm(), 1e-12 * ref.norm());
}

}  // namespace
