#pragma once
/// \file loop_analysis.hpp
/// The open/closed-loop analysis of a designed pointing loop (control/design.hpp, file comment:
/// L(z) = G(z) z^-d P(z) per axis): the plant response P over a frequency grid, the margins of
/// each SISO loop, and the poles of the closed loop with both axes closed. Apart from design.hpp
/// so that a TU that only designs does not compile its eigen-solver (docs/verification.md,
/// "Build time"). Configuration time only: may allocate, throws primap::invalid_argument.

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <complex>
#include <string>
#include <vector>

#include "primap/control/compensator.hpp"
#include "primap/control/controller.hpp"
#include "primap/control/design.hpp"
#include "primap/model/linear_plant.hpp"
#include "primap/status.hpp"

namespace primap {

/// A discrete state-space model x' = A x + B u, y = C x + D u (dynamic sizes).
struct DiscreteStateSpace {
  Eigen::MatrixXd a, b, c, d;
};

/// mdof_plant_response for many frequencies (the loop analysis' grids): the same P(z), with the
/// state matrix reduced once to upper Hessenberg form, Phi = Q H Q^T (Q orthogonal), so that each
/// frequency solves (z I - H) x~ = Q^T b in O(n^2) (elimination with partial pivoting between
/// adjacent rows, back substitution) instead of the O(n^3) LU, and P = (Q^T c)^T x~ z^-d.
/// Equal to mdof_plant_response to round-off (test_loop_design checks it over a grid). The
/// construction throws primap::invalid_argument for in/out outside {0, 1}.
class MdofPlantResponse {
 public:
  MdofPlantResponse(const LinearPlant& plant, const Eigen::Matrix<double, 6, 2>& gm, int out,
                    int in)
      : sample_time_s_(plant.sample_time_s()),
        delay_(plant.parameters().computation_delay_samples) {
    if (out < 0 || out > 1 || in < 0 || in > 1) {
      throw invalid_argument("MdofPlantResponse: out and in must be 0 (alpha) or 1 (beta), got " +
                             std::to_string(out) + " and " + std::to_string(in));
    }
    const Eigen::HessenbergDecomposition<Eigen::Matrix<double, 12, 12>> hd(
        plant.discrete_state_matrix());
    const Eigen::Matrix<double, 12, 12> q = hd.matrixQ();
    h_ = hd.matrixH();
    b_ = q.transpose() * (plant.discrete_input_matrix() *
                          (plant.parameters().actuator.strut_stiffness_n_per_m * gm.col(in)));
    Eigen::Matrix<double, 12, 1> c = Eigen::Matrix<double, 12, 1>::Zero();
    c.head<6>() = plant.jacobian().row(out).transpose();
    c_ = q.transpose() * c;
  }

  /// P at f_hz [Hz].
  std::complex<double> operator()(double f_hz) const {
    using C = std::complex<double>;
    const C z = std::polar(1.0, 2.0 * 3.14159265358979323846 * f_hz * sample_time_s_);
    Eigen::Matrix<C, 12, 12> m = -h_.cast<C>();
    m.diagonal().array() += z;
    Eigen::Matrix<C, 12, 1> x = b_.cast<C>();
    // Upper Hessenberg: only m(k + 1, k) lies below the diagonal in column k.
    for (int k = 0; k < 11; ++k) {
      if (std::abs(m(k + 1, k)) > std::abs(m(k, k))) {
        m.row(k).tail(12 - k).swap(m.row(k + 1).tail(12 - k));
        std::swap(x(k), x(k + 1));
      }
      if (m(k + 1, k) == C(0.0, 0.0)) continue;
      const C l = m(k + 1, k) / m(k, k);
      m.row(k + 1).tail(11 - k) -= l * m.row(k).tail(11 - k);
      x(k + 1) -= l * x(k);
    }
    for (int k = 11; k >= 0; --k) {
      C acc = x(k);
      for (int j = k + 1; j < 12; ++j) acc -= m(k, j) * x(j);
      x(k) = acc / m(k, k);
    }
    return c_.cast<C>().dot(x) * std::pow(z, -delay_);
  }

 private:
  Eigen::Matrix<double, 12, 12> h_;
  Eigen::Matrix<double, 12, 1> b_, c_;
  double sample_time_s_;
  int delay_;
};

/// Margins of a SISO loop from its response `open_loop(f_hz)` on [f_min, f_max] [Hz], scanned
/// on `points` log-spaced frequencies and refined by bisection. Crossings closer together than
/// the grid can be missed; 20000 points resolve 0.05 % of frequency.
template <typename OpenLoop>
LoopMargins loop_margins(OpenLoop&& open_loop, double f_min, double f_max, int points = 20000) {
  if (!(f_min > 0.0 && f_max > f_min && points >= 2)) {
    throw invalid_argument("loop_margins: need 0 < f_min < f_max and points >= 2");
  }
  using C = std::complex<double>;
  namespace dd = detail::design;
  LoopMargins m;
  const double ratio = std::log(f_max / f_min) / (points - 1);
  double f_prev = f_min;
  C l_prev = open_loop(f_min);
  const auto mag_db = [&](double f) { return 20.0 * std::log10(std::abs(open_loop(f))); };
  const auto imag = [&](double f) { return open_loop(f).imag(); };
  for (int i = 1; i < points; ++i) {
    const double f = i == points - 1 ? f_max : f_min * std::exp(ratio * i);
    const C l = open_loop(f);
    if ((std::abs(l_prev) > 1.0) != (std::abs(l) > 1.0)) {
      const double fc = dd::bisect(mag_db, f_prev, f);
      double pm = 180.0 + std::arg(open_loop(fc)) * 180.0 / detail::compensator::pi;
      if (pm > 180.0) pm -= 360.0;  // distance from -180 deg, in (-180, 180]
      if (m.gain_crossovers == 0) m.crossover_hz = fc;
      if (!(pm >= m.phase_margin_deg)) m.phase_margin_deg = pm;  // NaN-safe min
      ++m.gain_crossovers;
    }
    if ((l_prev.imag() < 0.0) != (l.imag() < 0.0) && l_prev.real() < 0.0 && l.real() < 0.0) {
      const double fp = dd::bisect(imag, f_prev, f);
      const double mag = std::abs(open_loop(fp));
      const double margin = -20.0 * std::log10(mag);
      if (mag < 1.0) {
        if (margin < m.gain_margin_db) {
          m.gain_margin_db = margin;
          m.phase_crossover_hz = fp;
        }
      } else if (-margin < m.lower_gain_margin_db) {
        m.lower_gain_margin_db = -margin;
      }
    }
    f_prev = f;
    l_prev = l;
  }
  return m;
}

/// State-space form of a discrete compensator that reproduces Compensator::step exactly (without
/// the output limits): each section in transposed direct form II with states (s1, s2),
///     y = b0 x + s1,   s1' = (b1 - a1 b0) x - a1 s1 + s2,   s2' = (b2 - a2 b0) x - a2 s1,
/// the sections in cascade, the output times the gain.
inline DiscreteStateSpace state_space(const PointingCompensator& g) {
  const int n = g.section_count();
  DiscreteStateSpace ss;
  ss.a = Eigen::MatrixXd::Zero(2 * n, 2 * n);
  ss.b = Eigen::MatrixXd::Zero(2 * n, 1);
  ss.c = Eigen::MatrixXd::Zero(1, 2 * n);
  ss.d = Eigen::MatrixXd::Zero(1, 1);
  // Track the current signal v = cv x_state + dv u through the cascade.
  Eigen::RowVectorXd cv = Eigen::RowVectorXd::Zero(2 * n);
  double dv = 1.0;
  for (int i = 0; i < n; ++i) {
    const DiscreteSection s = g.section(i);
    const int k = 2 * i;
    // Section input x = cv state + dv u; output y = b0 x + s1.
    Eigen::RowVectorXd cy = s.b0 * cv;
    cy(k) += 1.0;
    const double dy = s.b0 * dv;
    // s1' = b1 x - a1 y + s2 ; s2' = b2 x - a2 y
    ss.a.row(k) = s.b1 * cv - s.a1 * cy;
    ss.a(k, k + 1) += 1.0;
    ss.b(k, 0) = s.b1 * dv - s.a1 * dy;
    ss.a.row(k + 1) = s.b2 * cv - s.a2 * cy;
    ss.b(k + 1, 0) = s.b2 * dv - s.a2 * dy;
    cv = cy;
    dv = dy;
  }
  ss.c = g.gain() * cv;
  ss.d(0, 0) = g.gain() * dv;
  return ss;
}

/// Poles of the closed loop with both axes closed (plant, delay line, mapping gain gm, both
/// compensators times gain_scale; no noise or limits), from the eigenvalues of the closed-loop
/// state matrix. States: plant (12), G_alpha, G_beta, and 2 d delay states.
inline std::vector<std::complex<double>> closed_loop_poles(const LinearPlant& plant,
                                                           const Eigen::Matrix<double, 6, 2>& gm,
                                                           const PointingCompensator& ga,
                                                           const PointingCompensator& gb,
                                                           double gain_scale = 1.0) {
  const DiscreteStateSpace ca = state_space(ga), cb = state_space(gb);
  const int na = static_cast<int>(ca.a.rows()), nb = static_cast<int>(cb.a.rows());
  const int d = plant.parameters().computation_delay_samples;
  const int n = 12 + na + nb + 2 * d;
  const int ia = 12, ib = 12 + na, id = 12 + na + nb;
  // Output y = Cy z (alpha, beta); error e = -y; u = Cc xc + Dc e (2 x 1).
  Eigen::MatrixXd cy = Eigen::MatrixXd::Zero(2, 12);
  cy.leftCols(6) = plant.jacobian().topRows(2);
  // u as a row combination of the full state: u = U x.
  Eigen::MatrixXd u = Eigen::MatrixXd::Zero(2, n);
  u.block(0, ia, 1, na) = gain_scale * ca.c;
  u.block(1, ib, 1, nb) = gain_scale * cb.c;
  u.block(0, 0, 1, 12) -= gain_scale * ca.d(0, 0) * cy.row(0);
  u.block(1, 0, 1, 12) -= gain_scale * cb.d(0, 0) * cy.row(1);
  const Eigen::MatrixXd bw = plant.discrete_input_matrix() *
                             (plant.parameters().actuator.strut_stiffness_n_per_m * gm);  // 12 x 2
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(n, n);
  a.topLeftCorner(12, 12) = plant.discrete_state_matrix();
  if (d == 0) {
    a.topRows(12) += bw * u;
  } else {
    a.block(0, id + 2 * (d - 1), 12, 2) += bw;  // the oldest delayed command drives the plant
    a.block(id, 0, 2, n) += u;                  // newest delay state <- u_k
    for (int j = 1; j < d; ++j) a.block(id + 2 * j, id + 2 * (j - 1), 2, 2).setIdentity();
  }
  a.block(ia, ia, na, na) += ca.a;
  a.block(ia, 0, na, 12) -= ca.b * cy.row(0);  // the scale acts on the output only (u above)
  a.block(ib, ib, nb, nb) += cb.a;
  a.block(ib, 0, nb, 12) -= cb.b * cy.row(1);
  const Eigen::EigenSolver<Eigen::MatrixXd> es(a, false);
  std::vector<std::complex<double>> poles(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) poles[static_cast<std::size_t>(i)] = es.eigenvalues()(i);
  return poles;
}

/// Margins of both SISO loops (other loop open) from the discrete plant response and the
/// closed-loop poles with both closed, for the MDOF gain `gm` (6 x 2: the mapping's gain from the
/// (alpha, beta) command to the strut displacements; MdofPlantResponse). `points`: the frequency
/// grid of loop_margins (crossings then refined by bisection); the default resolves every
/// design of this file, a coarser one suits a quick start-up check of a smooth low-bandwidth
/// loop (the daemon's timing fallback uses 2000).
inline PointingLoopAnalysis analyze_pointing_loop_with_gain(
    const LinearPlantParameters& plant_parameters, const PointingLoop& loop,
    const Eigen::Matrix<double, 6, 2>& gm, int points = 20000) {
  const LinearPlant plant(plant_parameters);
  const double f_max = 0.5 * plant_parameters.loop_rate_hz * (1.0 - 1e-6);
  const MdofPlantResponse p_alpha(plant, gm, 0, 0), p_beta(plant, gm, 1, 1);
  PointingLoopAnalysis r;
  r.alpha = loop_margins([&](double f) { return loop.g_alpha.frequency_response(f) * p_alpha(f); },
                         0.1, f_max, points);
  r.beta = loop_margins([&](double f) { return loop.g_beta.frequency_response(f) * p_beta(f); },
                        0.1, f_max, points);
  r.closed_loop_poles = closed_loop_poles(plant, gm, loop.g_alpha, loop.g_beta);
  for (const auto& p : r.closed_loop_poles)
    r.spectral_radius = std::max(r.spectral_radius, std::abs(p));
  return r;
}

/// analyze_pointing_loop_with_gain for the two-level mapping's MDOF gain Gm under W1 (W2 = 0).
inline PointingLoopAnalysis analyze_pointing_loop(
    const LinearPlantParameters& plant_parameters, const PointingLoop& loop,
    const Eigen::Matrix<double, 6, 6>& W1 = Eigen::Matrix<double, 6, 6>::Identity(),
    int points = 20000) {
  const PointingMapping map(loop.controller.jacobian, W1, Eigen::Matrix<double, 4, 4>::Zero());
  return analyze_pointing_loop_with_gain(plant_parameters, loop, map.major_gain(), points);
}

}  // namespace primap
