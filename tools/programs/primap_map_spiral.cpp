// primap-map-spiral: maps the paper's spiral pointing command (model page: 16 s, 500 urad,
// 2 turns) through the UW hexapod's Jacobian (paper, Section 3, eq. 16) with the prioritized
// velocity mapping in displacement form (Theorem 2.4, W2 = 0, dld = 0) for the weightings Wa, Wb,
// Wc, and prints per weighting the largest MDOF error (round-off) and the RMS displacement of
// each strut. Open loop: no plant, no noise; see primap-experiment for the closed loop.

#include <array>
#include <cmath>
#include <cstdio>
#include <primap/control/experiment_weights.hpp>
#include <primap/hexapod.hpp>
#include <primap/primap.hpp>

#include "primap_support/cli.hpp"
#include "primap_support/stats.hpp"

int main(int argc, char** argv) {
  namespace cli = primap::support::cli;
  int samples = 32000;  // 2 kHz over 16 s
  CLI::App app{"Maps the paper's spiral open loop through the UW hexapod's J for Wa, Wb, Wc.",
               "primap-map-spiral"};
  cli::add_help_flag(app, "this text");
  app.add_option("--samples", samples, "samples of the 16 s spiral")
      ->type_name("N")
      ->capture_default_str()
      ->transform(cli::integer_in(1, 100000000));
  const int status = cli::parse_command_line(app, argc, argv);
  if (status >= 0) return status;
  const primap::CubicHexapod hex;
  const double T = 16.0, a = 500e-6, turns = 2.0;
  std::printf("Spiral %g urad, %g turns, %g s, %d samples, UW hexapod L = %.4f m, cond(J) = %.3f\n",
              a * 1e6, turns, T, samples, hex.geometry().strut_length,
              2.0 / hex.geometry().strut_length);
  std::printf("%-4s %-12s %s\n", "W", "max|MDOF err|", "RMS strut displacement [um], struts 1..6");
  for (const auto w : primap::kExperimentWeightings) {
    const primap::VelocityMapping<6, 2, 4> vm(hex.jacobian(), primap::experiment_weight(w),
                                              Eigen::Matrix4d::Zero());
    std::array<primap::support::RmsAccumulator, 6> strut_um;
    double max_err = 0;
    for (int k = 0; k < samples; ++k) {
      const double t = T * k / samples;
      const double r = a * t / T, ph = 2.0 * M_PI * turns * t / T;
      const Eigen::Vector2d dmd(r * std::cos(ph), r * std::sin(ph));
      const Eigen::Matrix<double, 6, 1> dl =
          vm.map(dmd, Eigen::Vector4d::Zero(), Eigen::Matrix<double, 6, 1>::Zero());
      for (int j = 0; j < 6; ++j) strut_um[static_cast<std::size_t>(j)].add(dl(j) * 1e6);
      max_err = std::max(max_err, (vm.major_jacobian() * dl - dmd).cwiseAbs().maxCoeff());
    }
    std::printf("%-4s %.2e rad  ", primap::to_string(w), max_err);
    for (const primap::support::RmsAccumulator& r : strut_um) std::printf(" %8.4f", r.rms());
    std::printf("   (%s)\n", primap::to_string(vm.solution_case()));
  }
  return 0;
}
