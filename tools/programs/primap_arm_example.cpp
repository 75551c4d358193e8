/// \file primap_arm_example.cpp
/// primap-arm-example: a 7-DOF arm (Franka Emika Panda, tools/programs/arm/panda_kinematics.hpp)
/// tracks a Cartesian circle while the tool turns about its axis (yaw 2.8 sin(2 pi t / T) rad, a
/// screwdriver-like motion), which drives joint 7 into its upper limit, with three priorities:
/// flange position > flange orientation > posture (docs/arm-example.md). Per 1 ms cycle:
///  - primap::TaskStack<7, 3, 3>: J = [J_v; J_w] of the present q, v = (pdot_d + Kp e_p,
///    w_d + Ko e_o),
///    posture through qd = Kq (q_rest - q) (the weight level, W = I), and the box
///    max(-qdot_max, (q_min - q) / dt) <= qdot <= min(qdot_max, (q_max - q) / dt): the joint and
///    velocity limits of the next step;
///  - KDL's ChainIkSolverVel_pinv_nso (posture in the null space, opt_pos = q_rest, alpha = Kq)
///    and ChainIkSolverVel_wdls (damped least squares) on the same path and feedback, as KDL
///    users run them: qdot clamped to the velocity limits, q clamped to the joint limits after
///    the step ("clamped"), and once without the position clamp ("unclamped", to show what the
///    solver asks for).
/// Reports per method the task error per level (position, orientation, posture), the limit
/// violations and the time per cycle; --json prints one JSON document, --csv FILE writes the
/// time series for tools/plot_arm.py. Without KDL (PRIMAP_HAVE_KDL undefined) the KDL methods
/// are skipped with a message.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <string>
#include <vector>

#include "arm/panda_kinematics.hpp"
#include "primap/mapping/task_stack.hpp"
#include "primap_support/cli.hpp"
#include "primap_support/json.hpp"

#ifdef PRIMAP_HAVE_KDL
#include <kdl/chainiksolvervel_pinv_nso.hpp>
#include <kdl/chainiksolvervel_wdls.hpp>
#include <kdl/frames.hpp>
#include <kdl/jntarray.hpp>

#include "arm/panda_kdl.hpp"
#endif

namespace {

namespace cli = primap::support::cli;
using primap::arm::Jacobian6x7;
using primap::arm::PandaKinematics;
using primap::arm::PandaParameters;
using primap::arm::Vector7;
using primap::support::Json;
using Vector6 = Eigen::Matrix<double, 6, 1>;

/// The path and the loop (defaults: docs/arm-example.md).
struct Scenario {
  double dt_s = 1e-3;     ///< control period [s]
  double radius_m = 0.1;  ///< circle radius [m]
  double yaw_rad = 2.8;   ///< amplitude of the tool's turn about its axis [rad]
  double period_s = 8.0;  ///< one lap [s]
  double laps = 2.0;      ///< laps run
  double kp = 50.0;       ///< position feedback [1/s]
  double ko = 50.0;       ///< orientation feedback [1/s]
  double kq = 1.0;        ///< posture gain [1/s]
  double lambda = 0.01;   ///< wdls damping
  Vector7 q_rest = (Vector7() << 0.0, -0.78539816339744831, 0.0, -2.3561944901923448, 0.0,
                    1.5707963267948966, 0.78539816339744831)
                       .finished();  ///< Franka's "ready" pose: the start and the posture
};

/// The path: the flange point on the circle in the horizontal plane through the start point
/// p0, centre p0 - r x, and the flange orientation R0 RotZ(A sin(theta)), theta = w t (the
/// tool turns about its own axis, z of the flange, back and forth once per lap).
struct Circle {
  Eigen::Vector3d p0;
  Eigen::Matrix3d R0;
  double r, w, A;
  void at(double t, Eigen::Vector3d& p, Eigen::Vector3d& v, Eigen::Matrix3d& R,
          Eigen::Vector3d& om) const {
    const double th = w * t;
    p = p0 + Eigen::Vector3d(r * (std::cos(th) - 1.0), r * std::sin(th), 0.0);
    v = Eigen::Vector3d(-r * w * std::sin(th), r * w * std::cos(th), 0.0);
    R = R0 * Eigen::AngleAxisd(A * std::sin(th), Eigen::Vector3d::UnitZ()).toRotationMatrix();
    om = R0 * Eigen::Vector3d(0.0, 0.0, A * w * std::cos(th));  // base-frame angular velocity
  }
};

/// One method's figures.
struct Result {
  std::string name;
  bool available = true;
  std::string skipped;
  double pos_err_max_mm = 0, pos_err_rms_mm = 0;
  double ori_err_max_mrad = 0, ori_err_rms_mrad = 0;
  double posture_rms_rad = 0;  ///< RMS of ||q - q_rest||
  /// Per level, max over the cycles of ||J_k qdot - v_k|| with qdot the joint velocity applied
  /// (after any clamp): level 1 position [m/s], level 2 orientation [rad/s].
  double pos_residual_max = 0, ori_residual_max = 0;
  long limit_violation_cycles = 0;  ///< cycles ending with q outside [q_min, q_max]
  double max_limit_violation_rad = 0;
  long clamped_cycles = 0;  ///< cycles in which the position clamp acted (clamped runs)
  long velocity_clamped_cycles = 0;
  std::array<double, 7> q_min_reached{}, q_max_reached{};
  double time_mean_us = 0, time_median_us = 0, time_max_us = 0;
  long solver_errors = 0;  ///< non-ok statuses / negative KDL return codes
  long step_cap_hits = 0;  ///< TaskStack: rep.step_cap_hit
  int max_iterations = 0;  ///< TaskStack: largest rep.iterations
  long samples = 0;
  // time series (for the CSV)
  std::vector<std::array<double, 9>> series;  ///< q1..q7, pos err [mm], ori err [mrad]
};

/// The solver of one cycle: from q, J, the task velocity v and the posture velocity qd, the
/// joint velocity; returns false on a solver failure (the cycle then holds qdot = 0).
using Solve = std::function<bool(const Vector7& q, const Jacobian6x7& J, const Vector6& v,
                                 const Vector7& qd, Vector7& qdot, Result& r)>;

Result run(const std::string& name, const Scenario& sc, bool clamp_position, bool velocity_clamp,
           const Solve& solve) {
  const PandaKinematics kin;
  const PandaParameters& P = kin.parameters();
  Result r;
  r.name = name;
  Vector7 q = sc.q_rest;
  const Eigen::Isometry3d T0 = kin.fk(q);
  const Eigen::Matrix3d R0 = T0.linear();
  const Circle c{T0.translation(), R0, sc.radius_m, 2.0 * M_PI / sc.period_s, sc.yaw_rad};
  const long n = std::lround(sc.laps * sc.period_s / sc.dt_s);
  r.samples = n;
  std::vector<double> times;
  times.reserve(static_cast<std::size_t>(n));
  for (int j = 0; j < 7; ++j) r.q_min_reached[j] = r.q_max_reached[j] = q(j);
  double pe2 = 0, oe2 = 0, po2 = 0;
  for (long k = 0; k < n; ++k) {
    const double t = static_cast<double>(k) * sc.dt_s;
    Eigen::Vector3d pd, vd, wd;
    Eigen::Matrix3d Rd;
    c.at(t, pd, vd, Rd, wd);
    const auto t_start = std::chrono::steady_clock::now();
    Eigen::Isometry3d T;
    const Jacobian6x7 J = kin.jacobian(q, &T);
    const Eigen::Vector3d ep = pd - T.translation();
    const Eigen::Vector3d eo = primap::arm::rotation_vector(Rd * T.linear().transpose());
    Vector6 v;
    v << vd + sc.kp * ep, wd + sc.ko * eo;
    const Vector7 qd = sc.kq * (sc.q_rest - q);
    Vector7 qdot = Vector7::Zero();
    if (!solve(q, J, v, qd, qdot, r)) {
      ++r.solver_errors;
      qdot.setZero();
    }
    const auto t_end = std::chrono::steady_clock::now();
    times.push_back(std::chrono::duration<double, std::micro>(t_end - t_start).count());
    // Errors at the start of the cycle (the pose the cycle acted from).
    const double pe = 1e3 * ep.norm(), oe = 1e3 * eo.norm();
    r.pos_err_max_mm = std::max(r.pos_err_max_mm, pe);
    r.ori_err_max_mrad = std::max(r.ori_err_max_mrad, oe);
    pe2 += pe * pe;
    oe2 += oe * oe;
    po2 += (q - sc.q_rest).squaredNorm();
    std::array<double, 9> row{};
    for (int j = 0; j < 7; ++j) row[static_cast<std::size_t>(j)] = q(j);
    row[7] = pe;
    row[8] = oe;
    r.series.push_back(row);
    if (velocity_clamp) {
      bool vc = false;
      for (int j = 0; j < 7; ++j) {
        const double m = P.qdot_max[static_cast<std::size_t>(j)];
        if (qdot(j) > m || qdot(j) < -m) vc = true;
        qdot(j) = std::clamp(qdot(j), -m, m);
      }
      r.velocity_clamped_cycles += vc;
    }
    const Vector7 q_before = q;
    q += sc.dt_s * qdot;
    bool clamped = false;
    double viol = 0;
    for (int j = 0; j < 7; ++j) {
      const auto jj = static_cast<std::size_t>(j);
      const double lo = P.q_min[jj], hi = P.q_max[jj];
      if (clamp_position && (q(j) < lo || q(j) > hi)) {
        clamped = true;
        q(j) = std::clamp(q(j), lo, hi);
      }
      viol = std::max({viol, lo - q(j), q(j) - hi});
      r.q_min_reached[jj] = std::min(r.q_min_reached[jj], q(j));
      r.q_max_reached[jj] = std::max(r.q_max_reached[jj], q(j));
    }
    r.clamped_cycles += clamped;
    const Vector7 applied = (q - q_before) / sc.dt_s;
    const Vector6 res = J * applied - v;
    r.pos_residual_max = std::max(r.pos_residual_max, res.head<3>().norm());
    r.ori_residual_max = std::max(r.ori_residual_max, res.tail<3>().norm());
    // Round-off tolerance: a step that ends on a bound may land 1e-16 rad past it.
    if (viol > 1e-12) {
      ++r.limit_violation_cycles;
      r.max_limit_violation_rad = std::max(r.max_limit_violation_rad, viol);
    }
  }
  const double nn = static_cast<double>(std::max(1L, n));
  r.pos_err_rms_mm = std::sqrt(pe2 / nn);
  r.ori_err_rms_mrad = std::sqrt(oe2 / nn);
  r.posture_rms_rad = std::sqrt(po2 / nn);
  std::sort(times.begin(), times.end());
  double sum = 0;
  for (double x : times) sum += x;
  r.time_mean_us = sum / nn;
  r.time_median_us = times.empty() ? 0 : times[times.size() / 2];
  r.time_max_us = times.empty() ? 0 : times.back();
  return r;
}

Result run_task_stack(const Scenario& sc) {
  using Stack = primap::TaskStack<7, 3, 3>;
  const PandaKinematics kin;
  const PandaParameters& P = kin.parameters();
  Stack ts(kin.jacobian(sc.q_rest), Eigen::Matrix<double, 7, 7>::Identity());
  Stack::Report rep;
  return run("task_stack", sc, false, false,
             [&](const Vector7& q, const Jacobian6x7& J, const Vector6& v, const Vector7& qd,
                 Vector7& qdot, Result& r) {
               if (ts.set_jacobian(J) != primap::Status::ok) return false;
               Vector7 lo, hi;
               for (int j = 0; j < 7; ++j) {
                 const auto jj = static_cast<std::size_t>(j);
                 lo(j) = std::max(-P.qdot_max[jj], (P.q_min[jj] - q(j)) / sc.dt_s);
                 hi(j) = std::min(P.qdot_max[jj], (P.q_max[jj] - q(j)) / sc.dt_s);
               }
               const primap::Status st = ts.map(v, qd, lo, hi, qdot, rep);
               r.step_cap_hits += rep.step_cap_hit;
               r.max_iterations = std::max(r.max_iterations, rep.iterations);
               return st == primap::Status::ok;
             });
}

#ifdef PRIMAP_HAVE_KDL
KDL::Twist to_twist(const Vector6& v) {
  return KDL::Twist(KDL::Vector(v(0), v(1), v(2)), KDL::Vector(v(3), v(4), v(5)));
}

Result run_kdl(const std::string& name, const Scenario& sc, bool clamp, bool nso) {
  const KDL::Chain chain = primap::arm::kdl_panda();
  KDL::JntArray opt(7), w(7), qk(7), qdk(7);
  for (int j = 0; j < 7; ++j) {
    opt(j) = sc.q_rest(j);
    w(j) = 1.0;
  }
  KDL::ChainIkSolverVel_pinv_nso pinv(chain, opt, w, 1e-5, 150, sc.kq);
  KDL::ChainIkSolverVel_wdls wdls(chain, 1e-5, 150);
  wdls.setLambda(sc.lambda);
  return run(name, sc, clamp, true,
             [&](const Vector7& q, const Jacobian6x7&, const Vector6& v, const Vector7&,
                 Vector7& qdot, Result&) {
               for (int j = 0; j < 7; ++j) qk(j) = q(j);
               const int rc = nso ? pinv.CartToJnt(qk, to_twist(v), qdk)
                                  : wdls.CartToJnt(qk, to_twist(v), qdk);
               for (int j = 0; j < 7; ++j) qdot(j) = qdk(j);
               return rc >= 0;
             });
}
#endif

Json result_json(const Result& r) {
  if (!r.available) return {{"available", false}, {"skipped", r.skipped}};
  return {{"available", true},
          {"position_error_max_mm", r.pos_err_max_mm},
          {"position_error_rms_mm", r.pos_err_rms_mm},
          {"orientation_error_max_mrad", r.ori_err_max_mrad},
          {"orientation_error_rms_mrad", r.ori_err_rms_mrad},
          {"posture_rms_rad", r.posture_rms_rad},
          {"position_residual_max_m_per_s", r.pos_residual_max},
          {"orientation_residual_max_rad_per_s", r.ori_residual_max},
          {"limit_violation_cycles", r.limit_violation_cycles},
          {"max_limit_violation_rad", r.max_limit_violation_rad},
          {"position_clamped_cycles", r.clamped_cycles},
          {"velocity_clamped_cycles", r.velocity_clamped_cycles},
          {"q_min_reached", r.q_min_reached},
          {"q_max_reached", r.q_max_reached},
          {"time_per_cycle_us",
           {{"mean", r.time_mean_us}, {"median", r.time_median_us}, {"max", r.time_max_us}}},
          {"solver_errors", r.solver_errors},
          {"step_cap_hits", r.step_cap_hits},
          {"max_iterations", r.max_iterations},
          {"samples", r.samples}};
}

void write_csv(const std::string& path, const std::vector<Result>& rs, double dt) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) throw std::runtime_error("cannot write " + path);
  std::fputs("t_s", f);
  for (const Result& r : rs) {
    if (!r.available) continue;
    for (int j = 1; j <= 7; ++j) std::fprintf(f, ",%s_q%d", r.name.c_str(), j);
    std::fprintf(f, ",%s_pos_err_mm,%s_ori_err_mrad", r.name.c_str(), r.name.c_str());
  }
  std::fputc('\n', f);
  const std::size_t n = rs.front().series.size();
  for (std::size_t k = 0; k < n; ++k) {
    std::fprintf(f, "%.4f", static_cast<double>(k) * dt);
    for (const Result& r : rs) {
      if (!r.available) continue;
      for (double x : r.series[k]) std::fprintf(f, ",%.9g", x);
    }
    std::fputc('\n', f);
  }
  if (std::fclose(f) != 0) throw std::runtime_error("error writing " + path);
}

}  // namespace

int main(int argc, char** argv) {
  Scenario sc;
  bool json = false;
  std::string csv;
  CLI::App app{
      "A Franka Emika Panda (published modified-DH parameters and joint limits) tracks a\n"
      "horizontal circle while the tool turns about its axis, which drives joint 7 into its\n"
      "upper limit: position > orientation >\n"
      "posture with primap::TaskStack<7, 3, 3> inside the joint and velocity limits, against\n"
      "KDL's ChainIkSolverVel_pinv_nso and ChainIkSolverVel_wdls with clamping (and without the\n"
      "position clamp). Prints task error per level, limit violations and time per cycle.\n"
      "docs/arm-example.md. Exit status: 0 on success, 2 on a bad option, 1 on another error.",
      "primap-arm-example"};
  cli::add_help_flag(app, "this text");
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  app.add_flag("--json", json, "one JSON document on stdout instead of the table")
      ->transform(cli::boolean());
  app.add_option("--csv", csv,
                 "also write FILE: per cycle t_s and, per method, q1..q7 [rad], position error "
                 "[mm], orientation error [mrad] (tools/plot_arm.py)")
      ->type_name("FILE")
      ->transform(cli::non_empty("file name"));
  app.add_option("--radius", sc.radius_m, "circle radius [m]")
      ->type_name("M")
      ->capture_default_str()
      ->transform(cli::number_in(0.0, 0.4, "[m]"));
  app.add_option("--yaw", sc.yaw_rad, "amplitude of the tool's turn about its axis [rad]")
      ->type_name("RAD")
      ->capture_default_str()
      ->transform(cli::number_in(0.0, 3.1, "[rad]"));
  app.add_option("--laps", sc.laps, "laps of the circle")
      ->type_name("N")
      ->capture_default_str()
      ->transform(cli::number_in(0.01, 100.0, ""));
  app.add_option("--period", sc.period_s, "one lap [s]")
      ->type_name("S")
      ->capture_default_str()
      ->transform(cli::number_in(0.5, 600.0, "[s]"));
  const int status = cli::parse_command_line(app, argc, argv);
  if (status >= 0) return status;
  try {
    std::vector<Result> rs;
    rs.push_back(run_task_stack(sc));
#ifdef PRIMAP_HAVE_KDL
    rs.push_back(run_kdl("kdl_pinv_nso", sc, true, true));
    rs.push_back(run_kdl("kdl_wdls", sc, true, false));
    rs.push_back(run_kdl("kdl_pinv_nso_unclamped", sc, false, true));
    rs.push_back(run_kdl("kdl_wdls_unclamped", sc, false, false));
#else
    for (const char* n :
         {"kdl_pinv_nso", "kdl_wdls", "kdl_pinv_nso_unclamped", "kdl_wdls_unclamped"}) {
      Result r;
      r.name = n;
      r.available = false;
      r.skipped = "built without KDL (liborocos-kdl-dev not found by CMake)";
      rs.push_back(r);
    }
    std::fprintf(stderr, "primap-arm-example: built without KDL: the KDL columns are skipped\n");
#endif
    if (!csv.empty()) write_csv(csv, rs, sc.dt_s);
    const PandaParameters P;
    if (json) {
      Json j;
      j["scenario"] = {{"dt_s", sc.dt_s},
                       {"radius_m", sc.radius_m},
                       {"yaw_rad", sc.yaw_rad},
                       {"period_s", sc.period_s},
                       {"laps", sc.laps},
                       {"kp", sc.kp},
                       {"ko", sc.ko},
                       {"kq", sc.kq},
                       {"wdls_lambda", sc.lambda},
                       {"q_rest", std::vector<double>(sc.q_rest.data(), sc.q_rest.data() + 7)},
                       {"q_min", P.q_min},
                       {"q_max", P.q_max},
                       {"qdot_max", P.qdot_max}};
      Json m = Json::object();
      for (const Result& r : rs) m[r.name] = result_json(r);
      j["methods"] = m;
      std::fputs(primap::support::to_json_text(j).c_str(), stdout);
      return 0;
    }
    std::printf(
        "primap-arm-example: Panda, circle r = %.3g m, tool yaw +/- %.3g rad, %.3g s per lap, "
        "%.3g laps, dt = %.3g ms; position > orientation > posture\n\n",
        sc.radius_m, sc.yaw_rad, sc.period_s, sc.laps, 1e3 * sc.dt_s);
    std::printf(
        "| method | pos err max [mm] | pos err RMS [mm] | ori err max [mrad] | posture RMS [rad] "
        "| limit violations [cycles] | max violation [rad] | clamped [cycles] | time/cycle median "
        "[us] |\n|---|---|---|---|---|---|---|---|---|\n");
    for (const Result& r : rs) {
      if (!r.available) {
        std::printf("| %s | skipped: %s |\n", r.name.c_str(), r.skipped.c_str());
        continue;
      }
      std::printf("| %s | %.3g | %.3g | %.3g | %.3f | %ld | %.3g | %ld | %.2f |\n", r.name.c_str(),
                  r.pos_err_max_mm, r.pos_err_rms_mm, r.ori_err_max_mrad, r.posture_rms_rad,
                  r.limit_violation_cycles, r.max_limit_violation_rad, r.clamped_cycles,
                  r.time_median_us);
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "primap-arm-example: %s\n", e.what());
    return 1;
  }
}
