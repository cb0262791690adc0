// palletdock drive: one posture command to the simulated vehicle (the Reeds-Shepp
// path, the true end pose, the error against the target, odometry, time), or with
// --drives N the statistics of N seeded drives of that command beside the model's Q_u.
#include <Eigen/Cholesky>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <vector>

#include "command_registry.h"
#include "palletdock/model/scenario.h"
#include "palletdock/sim/vehicle.h"

namespace palletdock::apps {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

struct Options {
  std::string scenario{"scenarios/default.json"};
  std::vector<double> to{};
  std::uint64_t seed{0};
  bool seed_given{false};
  int drives{0};
  std::string path_csv{};
};

// Prints a 3x3 covariance of (x m, y m, theta rad) as std (mm, mm, mrad) and correlations.
void PrintCovariance(const char* label, const Eigen::Matrix3d& c) {
  const Eigen::Vector3d sd = c.diagonal().cwiseMax(0.0).cwiseSqrt();
  auto corr = [&](int i, int j) { return sd(i) > 0 && sd(j) > 0 ? c(i, j) / (sd(i) * sd(j)) : 0.0; };
  std::printf("  %-22s std %8.4f mm %8.4f mm %8.4f mrad | corr xy %+6.3f xth %+6.3f yth %+6.3f\n", label,
              1e3 * sd(0), 1e3 * sd(1), 1e3 * sd(2), corr(0, 1), corr(0, 2), corr(1, 2));
}

void WritePathCsv(const std::string& file, const sim::DriveResult& r) {
  std::ofstream out(file);
  out << "which,t_s,s_m,x_m,y_m,theta_rad,steer_rad\n";
  auto rows = [&](const char* which, const std::vector<sim::PathSample>& samples) {
    for (const sim::PathSample& p : samples)
      out << which << ',' << p.t_s << ',' << p.s_m << ',' << p.X_WV.x << ',' << p.X_WV.y << ',' << p.X_WV.theta << ','
          << p.steer_rad << '\n';
  };
  rows("planned", r.planned);
  rows("driven", r.driven);
  std::printf("wrote %s (%zu planned and %zu driven samples)\n", file.c_str(), r.planned.size(), r.driven.size());
}

int RunOne(const Scenario& s, const Pose2& target, std::uint64_t seed, const Options& o) {
  sim::Vehicle vehicle(s, {0.0, 0.0, 0.0}, seed);
  const sim::DriveResult r = vehicle.Drive(target);
  std::printf("  status %s%s%s\n", sim::ToString(r.status), r.reason.empty() ? "" : ": ", r.reason.c_str());
  if (!r.ok()) return 2;
  std::printf("  Reeds-Shepp path (R_min %.3f m): %s  length %.4f m, %d cusp(s)\n", s.vehicle.min_turn_radius_m,
              r.path.Describe().c_str(), r.path_length_m, r.cusps);
  for (int i = 0; i < r.path.num_segments(); ++i) {
    const ReedsSheppSegment& seg = r.path.segment(i);
    const char* steer = seg.steer == ReedsSheppSteer::kLeft ? "left" : (seg.steer == ReedsSheppSteer::kRight ? "right" : "straight");
    std::printf("    %d  %-8s %+8.4f m  %s\n", i + 1, steer, seg.length_m, seg.length_m < 0 ? "reverse" : "forward");
  }
  std::printf("  time %.2f s (speeds %.2f / %.2f m/s fwd / rev, steering while standing)\n", r.duration_s,
              s.vehicle.speed_forward_mps, s.vehicle.speed_reverse_mps);
  std::printf("  final true pose (start = origin): x %.5f m  y %.5f m  yaw %.4f deg\n", r.X_W_end.x, r.X_W_end.y,
              r.X_W_end.theta / kDeg);
  const Eigen::Vector3d err = r.executed.Vector() - r.commanded.Vector();
  const Pose2 in_target = Relative(Pose2{r.commanded.tx_m, r.commanded.ty_m, r.commanded.phi_rad}, r.X_W_end);
  std::printf("  error vs target (u_true - u_cmd): x %+.3f mm  y %+.3f mm  yaw %+.4f mrad\n", 1e3 * err(0),
              1e3 * err(1), 1e3 * err(2));
  std::printf("  error in the target's frame:      forward %+.3f mm  left %+.3f mm  yaw %+.4f mrad\n",
              1e3 * in_target.x, 1e3 * in_target.y, 1e3 * in_target.theta);
  PrintCovariance("model Q_u (1 sigma):", r.execution_covariance);
  std::printf("  odometry: tx %.5f m  ty %.5f m  phi %.4f deg  (odometry - true: %+.3f mm %+.3f mm %+.4f mrad)\n",
              r.odometry.tx_m, r.odometry.ty_m, r.odometry.phi_rad / kDeg, 1e3 * (r.odometry.tx_m - r.executed.tx_m),
              1e3 * (r.odometry.ty_m - r.executed.ty_m), 1e3 * (r.odometry.phi_rad - r.executed.phi_rad));
  if (!o.path_csv.empty()) WritePathCsv(o.path_csv, r);
  return 0;
}

struct Stats {
  Eigen::Vector3d mean{Eigen::Vector3d::Zero()};
  Eigen::Matrix3d cov{Eigen::Matrix3d::Zero()};
  double nees{0.0};
};

Stats Summarise(const std::vector<Eigen::Vector3d>& e, const std::vector<Eigen::Matrix3d>& q) {
  Stats st;
  const double n = static_cast<double>(e.size());
  for (const auto& v : e) st.mean += v / n;
  for (std::size_t i = 0; i < e.size(); ++i) {
    st.cov += (e[i] - st.mean) * (e[i] - st.mean).transpose() / (n - 1.0);
    st.nees += e[i].dot(Eigen::LLT<Eigen::Matrix3d>(q[i]).solve(e[i])) / n;
  }
  return st;
}

void PrintStats(const char* what, const Stats& st, const Eigen::Matrix3d& model, int n) {
  const Eigen::Vector3d sd = model.diagonal().cwiseSqrt();
  std::printf("\n  %s error over %d drives\n", what, n);
  std::printf("  %-22s     %8.4f mm %8.4f mm %8.4f mrad   (4 sigma/sqrt(n): %.4f %.4f %.4f)\n", "mean", 1e3 * st.mean(0),
              1e3 * st.mean(1), 1e3 * st.mean(2), 4e3 * sd(0) / std::sqrt(n), 4e3 * sd(1) / std::sqrt(n),
              4e3 * sd(2) / std::sqrt(n));
  PrintCovariance("sample covariance:", st.cov);
  PrintCovariance("model Q_u:", model);
  std::printf("  %-22s var x %.3f  var y %.3f  var th %.3f   (expect 1 +- %.3f at 4 sigma)\n", "sample / model",
              st.cov(0, 0) / model(0, 0), st.cov(1, 1) / model(1, 1), st.cov(2, 2) / model(2, 2),
              4.0 * std::sqrt(2.0 / n));
  std::printf("  %-22s %.3f   (expect 3 +- %.3f at 4 sigma)\n", "mean NEES e^T Q^-1 e", st.nees, 4.0 * std::sqrt(6.0 / n));
}

int RunMany(const Scenario& s, const Pose2& target, std::uint64_t seed, int n) {
  std::vector<Eigen::Vector3d> e_exec, e_odo;
  std::vector<Eigen::Matrix3d> q_exec, q_odo;
  Eigen::Matrix3d q_odo_mean = Eigen::Matrix3d::Zero();
  sim::DriveResult first;
  for (int i = 0; i < n; ++i) {
    sim::Vehicle vehicle(s, {0.0, 0.0, 0.0}, seed + static_cast<std::uint64_t>(i));
    const sim::DriveResult r = vehicle.Drive(target);
    if (!r.ok()) {
      std::printf("  status %s: %s\n", sim::ToString(r.status), r.reason.c_str());
      return 2;
    }
    if (i == 0) first = r;
    e_exec.push_back(r.executed.Vector() - r.nominal.Vector());
    q_exec.push_back(r.execution_covariance);
    e_odo.push_back(r.odometry.Vector() - r.executed.Vector());
    q_odo.push_back(r.odometry_covariance);
    q_odo_mean += r.odometry_covariance / n;
  }
  std::printf("  Reeds-Shepp path: %s  length %.4f m, time %.2f s; seeds %llu..%llu (one vehicle each)\n",
              first.path.Describe().c_str(), first.path_length_m, first.duration_s,
              static_cast<unsigned long long>(seed), static_cast<unsigned long long>(seed + n - 1));
  PrintStats("execution (u_true - u_nominal)", Summarise(e_exec, q_exec), first.execution_covariance, n);
  PrintStats("odometry (u_odo - u_true; model averaged over the drives)", Summarise(e_odo, q_odo), q_odo_mean, n);
  return 0;
}

int Run(const Options& o) {
  const Scenario s = LoadScenario(o.scenario);
  if (o.to.size() != 3) throw ValidationError("--to", "expects x_m,y_m,yaw_deg (" + std::to_string(o.to.size()) + " values)");
  const Pose2 target{o.to[0], o.to[1], o.to[2] * kDeg};
  const std::uint64_t seed = o.seed_given ? o.seed : s.seed;
  std::printf("palletdock drive: scenario %s (%s), seed %llu\n", s.name.c_str(), o.scenario.c_str(),
              static_cast<unsigned long long>(seed));
  std::printf("  command X_VT = (%.4f m, %.4f m, %.3f deg); wheelbase %.2f m, steering limit %.2f deg\n", target.x,
              target.y, o.to[2], s.vehicle.wheelbase_m,
              std::atan(s.vehicle.wheelbase_m / s.vehicle.min_turn_radius_m) / kDeg);
  return o.drives > 0 ? RunMany(s, target, seed, o.drives) : RunOne(s, target, seed, o);
}

const CommandRegistration kRegistration("drive", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("drive", "drive the simulated vehicle to a posture given in its own frame");
  cmd->add_option("--scenario", opts->scenario, "scenario file")->capture_default_str();
  cmd->add_option("--to", opts->to, "target x_m,y_m,yaw_deg in the vehicle frame")->delimiter(',')->expected(3)->required();
  cmd->add_option("--seed", opts->seed, "random seed (default: the scenario's)");
  cmd->add_option("--drives", opts->drives, "run N seeded drives and print the error statistics")
      ->check(CLI::Range(2, 10000000));
  cmd->add_option("--path", opts->path_csv, "write the planned and driven path samples as CSV");
  cmd->callback([opts, exit_code, cmd] {
    opts->seed_given = cmd->count("--seed") > 0;
    *exit_code = Run(*opts);
  });
});

}  // namespace
}  // namespace palletdock::apps
