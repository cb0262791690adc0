// palletdock plan: one plan from a belief file, for a scenario and a policy.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "command_registry.h"
#include "palletdock/model/belief_io.h"
#include "palletdock/model/scenario.h"
#include "palletdock/planner/policy.h"

namespace palletdock::apps {
namespace {

struct Options {
  std::string scenario{"scenarios/default.json"};
  std::string belief{};
  std::string policy{"optimised"};
  std::string objective{"time"};
  double lambda{planner::OptimisedOptions{}.lambda};
  std::string algorithm{planner::OptimisedOptions{}.algorithm};
  std::string json_out{};
};

int Run(const Options& o) {
  const Scenario s = LoadScenario(o.scenario);
  const GaussianMixture belief = LoadBeliefJson(o.belief);
  const planner::WorldModel world(s);
  planner::OptimisedOptions options;
  options.objective = planner::ParseObjective(o.objective);
  options.lambda = o.lambda;
  options.algorithm = o.algorithm;
  auto policy = planner::MakePolicy(o.policy, world, options);
  const auto t0 = std::chrono::steady_clock::now();
  const planner::Plan p = policy->MakePlan(belief);
  const double ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("policy %s: decision %s, status %s (%.1f ms)\n", o.policy.c_str(), planner::ToString(p.decision),
              planner::ToString(p.status), ms);
  std::printf("  reason: %s\n", p.reason.c_str());
  if (o.policy == "optimised")
    std::printf("  objective %s%s, algorithm %s, %d plan predictions\n", o.objective.c_str(),
                o.objective == "lambda" ? (" (lambda " + std::to_string(o.lambda) + " per s)").c_str() : "",
                o.algorithm.c_str(), p.evaluations);
  std::printf("  predicted failure %.3e, accept at the check %.3f, expected time %.1f s, path %.2f m\n",
              p.predicted_failure, p.accept_probability, p.expected_time_s, p.path_length_m);
  std::printf("  next command (vehicle frame): x %.3f m, y %.3f m, yaw %.2f deg, frames %d\n", p.next_target_V.x,
              p.next_target_V.y, p.next_target_V.theta * 180.0 / M_PI, p.next_frames);
  nlohmann::json stops = nlohmann::json::array();
  for (std::size_t i = 0; i < p.spec.stops.size(); ++i) {
    const auto& st = p.spec.stops[i];
    std::printf("  stop %zu (pallet frame): x %.3f m, y %.3f m, yaw %.2f deg, frames %d\n", i + 1, st.X_PV.x, st.X_PV.y,
                st.X_PV.theta * 180.0 / M_PI, st.frames);
    stops.push_back({{"x_m", st.X_PV.x}, {"y_m", st.X_PV.y}, {"yaw_rad", st.X_PV.theta}, {"frames", st.frames}});
  }
  if (p.spec.check_at_dock) std::printf("  then the check at the docking point (%d frames), and in\n", p.spec.dock_frames);
  if (!o.json_out.empty()) {
    nlohmann::json j = {{"policy", o.policy},
                        {"decision", planner::ToString(p.decision)},
                        {"status", planner::ToString(p.status)},
                        {"postures", stops},
                        {"check_at_dock", p.spec.check_at_dock},
                        {"dock_frames", p.spec.dock_frames},
                        {"next_target", {p.next_target_V.x, p.next_target_V.y, p.next_target_V.theta}},
                        {"next_frames", p.next_frames},
                        {"predicted_failure", p.predicted_failure},
                        {"expected_time_s", p.expected_time_s},
                        {"path_length_m", p.path_length_m},
                        {"reason", p.reason},
                        {"objective", o.objective},
                        {"lambda", o.lambda},
                        {"algorithm", o.algorithm},
                        {"evaluations", p.evaluations}};
    WriteOutputFile(o.json_out, j.dump(2) + "\n", "--json");
  }
  return p.decision == planner::Decision::kAbort ? 3 : 0;
}

const CommandRegistration kRegistration("plan", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("plan", "one plan from a belief file (docs/planner.md describes the file)");
  cmd->add_option("--scenario", opts->scenario, "scenario file")->capture_default_str();
  cmd->add_option("--belief", opts->belief, "belief JSON: components[] with weight, mean, covariance")->required();
  cmd->add_option("--policy", opts->policy, "optimised, paper, straight or reaim")->capture_default_str();
  cmd->add_option("--objective", opts->objective,
                  "optimised policy: time (expected time s.t. P_fail <= P_r), failure (ln P_fail) or lambda "
                  "(ln P_fail + lambda * time)")
      ->capture_default_str();
  cmd->add_option("--lambda", opts->lambda, "weight of the expected time (per second) in the lambda objective")
      ->capture_default_str();
  cmd->add_option("--algorithm", opts->algorithm, "optimised policy: cobyla, bobyqa, slsqp, mma or mlsl")
      ->capture_default_str();
  cmd->add_option("--json", opts->json_out, "write the plan as JSON");
  cmd->callback([opts, exit_code] { *exit_code = Run(*opts); });
});

}  // namespace
}  // namespace palletdock::apps
