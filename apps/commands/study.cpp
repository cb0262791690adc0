// palletdock study: Monte Carlo of closed-loop dockings, every policy on the same
// seeds, with the success rate, its Wilson interval, failures by cause, stops,
// back-ups, path, time and the predicted failure against the observed rate.
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "command_registry.h"
#include "palletdock/mission/mission.h"

namespace palletdock::apps {
namespace {

struct Options {
  std::string scenario{"scenarios/default.json"};
  int trials{100};
  std::string policies{"optimised,paper,straight,reaim"};
  std::uint64_t seed{1};
  int threads{2};
  std::string json_out{};
  std::string csv_out{};
};

std::pair<double, double> Wilson(double k, double n) {
  if (n <= 0) return {0.0, 1.0};
  const double z = 1.96, p = k / n, d = 1 + z * z / n;
  const double c = (p + z * z / (2 * n)) / d, h = z * std::sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d;
  return {std::max(0.0, c - h), std::min(1.0, c + h)};
}

struct Row {
  std::string policy;
  std::uint64_t seed;
  mission::MissionResult r;
};

int Run(const Options& o) {
  const Scenario sc = LoadScenario(o.scenario);
  std::vector<std::string> policies;
  {
    std::stringstream ss(o.policies);
    for (std::string p; std::getline(ss, p, ',');) policies.push_back(p);
  }
  const int total = o.trials * static_cast<int>(policies.size());
  std::vector<Row> rows(total);
  std::atomic<int> next{0}, done{0};
  std::mutex print;
  const auto t0 = std::chrono::steady_clock::now();
  auto worker = [&] {
    for (int i = next++; i < total; i = next++) {
      const int trial = i / static_cast<int>(policies.size());
      const std::string& pol = policies[i % policies.size()];
      mission::MissionOptions mo;
      mo.policy = pol;
      rows[i] = {pol, o.seed + trial, mission::RunMission(sc, o.seed + trial, mo)};
      const int d = ++done;
      const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::lock_guard<std::mutex> lock(print);
      const int width = 30, filled = width * d / total;
      std::fprintf(stderr, "\r[%s%s] %d/%d  %.0f s elapsed, %.0f s left   ", std::string(filled, '#').c_str(),
                   std::string(width - filled, '.').c_str(), d, total, el, el / d * (total - d));
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < std::max(1, o.threads); ++t) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  std::fprintf(stderr, "\n");

  std::printf("palletdock study: scenario %s, %d trials per policy, seeds %llu..%llu\n\n", sc.name.c_str(), o.trials,
              static_cast<unsigned long long>(o.seed), static_cast<unsigned long long>(o.seed + o.trials - 1));
  std::printf("%-10s %7s %9s %17s %10s | %5s %5s %5s %5s %5s %5s %5s | %6s %7s %7s %7s | %10s\n", "policy", "trials",
              "success", "95% Wilson", "fail up95", "lat", "head", "depth", "lost", "bkup", "plan", "steps", "stops",
              "backups", "path m", "time s", "pred fail");
  nlohmann::json jp = nlohmann::json::array();
  for (const std::string& pol : policies) {
    int n = 0, ok = 0, stops = 0, backups = 0;
    double time = 0, path = 0, pred = 0;
    std::map<std::string, int> causes;
    for (const Row& r : rows)
      if (r.policy == pol) {
        ++n;
        ok += r.r.Success();
        if (!r.r.Success()) ++causes[mission::ToString(r.r.outcome)];
        stops += r.r.stops;
        backups += r.r.backups;
        time += r.r.time_s;
        path += r.r.path_m;
        pred += r.r.first_predicted_failure;
      }
    const auto [lo, hi] = Wilson(ok, n);
    const double fr = 1.0 - static_cast<double>(ok) / n;
    std::printf("%-10s %7d %9.4f %8.4f-%8.4f %10.2e | %5d %5d %5d %5d %5d %5d %5d | %6.2f %7.2f %7.2f %7.1f | %10.2e\n",
                pol.c_str(), n, 1.0 - fr, lo, hi, 1.0 - lo, causes["lateral"], causes["heading"], causes["depth"],
                causes["lost_pallet"], causes["backup_limit"], causes["planner_error"], causes["step_limit"],
                double(stops) / n, double(backups) / n, path / n, time / n, pred / n);
    jp.push_back({{"name", pol},
                  {"trials", n},
                  {"successes", ok},
                  {"failure_rate", fr},
                  {"failure_upper95", 1.0 - lo},
                  {"mean_time_s", time / n},
                  {"mean_path_m", path / n},
                  {"mean_stops", double(stops) / n},
                  {"backups", backups},
                  {"mean_predicted_failure", pred / n},
                  {"failures_by_cause", causes}});
  }
  std::printf("\nfail up95 = upper end of the 95%% Wilson interval of the failure rate; pred fail = mean of the first\n"
              "plan's predicted failure probability (before moving)\n");
  if (!o.json_out.empty()) {
    std::ofstream(o.json_out) << nlohmann::json{{"scenario", sc.name}, {"trials", o.trials}, {"seed", o.seed}, {"policies", jp}}.dump(2)
                              << "\n";
    std::printf("wrote %s\n", o.json_out.c_str());
  }
  if (!o.csv_out.empty()) {
    std::ofstream csv(o.csv_out);
    csv << "policy,seed,outcome,error_x_m,error_y_m,error_theta_rad,stops,backups,time_s,path_m,first_predicted_failure\n";
    for (const Row& r : rows)
      csv << r.policy << "," << r.seed << "," << mission::ToString(r.r.outcome) << "," << r.r.final_error.x() << ","
          << r.r.final_error.y() << "," << r.r.final_error.z() << "," << r.r.stops << "," << r.r.backups << ","
          << r.r.time_s << "," << r.r.path_m << "," << r.r.first_predicted_failure << "\n";
    std::printf("wrote %s\n", o.csv_out.c_str());
  }
  return 0;
}

const CommandRegistration kRegistration("study", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("study", "Monte Carlo of closed-loop dockings, policies side by side");
  cmd->add_option("--scenario", opts->scenario, "scenario file")->capture_default_str();
  cmd->add_option("--trials", opts->trials, "trials per policy")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--policies", opts->policies, "comma-separated policies")->capture_default_str();
  cmd->add_option("--seed", opts->seed, "first trial seed")->capture_default_str();
  cmd->add_option("--threads", opts->threads, "worker threads")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--json", opts->json_out, "write the summary as JSON");
  cmd->add_option("--csv", opts->csv_out, "write one row per trial");
  cmd->callback([opts, exit_code] { *exit_code = Run(*opts); });
});

}  // namespace
}  // namespace palletdock::apps
