// palletdock calibrate-prediction: the planner's a-priori failure prediction against a
// Monte Carlo of the same plans with the models, over a sweep of plans (few and many
// stops, near and far, with and without the check at the docking point).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "command_registry.h"
#include "palletdock/model/scenario.h"
#include "palletdock/planner/monte_carlo.h"
#include "palletdock/planner/prediction.h"

namespace palletdock::apps {
namespace {

struct Options {
  std::string scenario{"scenarios/default.json"};
  std::int64_t samples{100000};
  std::uint64_t seed{1};
  std::string json_out{};
};

struct SweepPlan {
  std::string name;
  Pose2 start_VP;  // the belief's mean
  planner::PlanSpec spec;
};

std::vector<SweepPlan> Sweep(const Scenario& s) {
  using planner::LookingPosture;
  const Pose2 on_axis{4.0, 0.0, 0.0};
  const Pose2 off_axis{3.5, 0.4, 0.15};
  auto stops = [](std::vector<double> d, int frames) {
    std::vector<planner::Stop> out;
    for (double x : d) out.push_back({LookingPosture(x, 0.0, 0.0), frames});
    return out;
  };
  (void)s;
  return {
      {"straight in from 4 m", on_axis, {{}, false, 1}},
      {"checked at D only", on_axis, {{}, true, 1}},
      {"stop 3.0", on_axis, {stops({3.0}, 1), false, 1}},
      {"stop 2.0", on_axis, {stops({2.0}, 1), false, 1}},
      {"stop 1.5", on_axis, {stops({1.5}, 1), false, 1}},
      {"stop 1.3, 5 frames", on_axis, {stops({1.3}, 5), false, 1}},
      {"stops 3.0 2.0", on_axis, {stops({3.0, 2.0}, 1), false, 1}},
      {"stops 3.0 2.0 1.4", on_axis, {stops({3.0, 2.0, 1.4}, 1), false, 1}},
      {"stop 2.0 + check", on_axis, {stops({2.0}, 1), true, 1}},
      {"stops 3.0 1.6 + check", on_axis, {stops({3.0, 1.6}, 1), true, 3}},
      {"off axis: stop 2.5", off_axis, {stops({2.5}, 1), false, 1}},
      {"off axis: stops 2.5 1.5", off_axis, {stops({2.5, 1.5}, 2), false, 1}},
      {"off axis: stop 2.0 + check", off_axis, {stops({2.0}, 1), true, 1}},
  };
}

int Run(const Options& o) {
  const Scenario s = LoadScenario(o.scenario);
  const planner::WorldModel world(s);
  const planner::PlanPredictor predictor(world);
  std::printf("palletdock calibrate-prediction: %s, %lld samples per plan\n", s.name.c_str(),
              static_cast<long long>(o.samples));
  std::printf("  belief: one frame at the start pose (the planner's first situation)\n\n");
  std::printf("%-28s %5s %6s | %12s %12s %9s %8s | %7s\n", "plan", "stops", "check", "predicted", "empirical",
              "95% CI x", "ratio", "accept");
  nlohmann::json plans = nlohmann::json::array();
  std::uint64_t seed = o.seed;
  for (const SweepPlan& p : Sweep(s)) {
    const MeasurementPrediction m = world.measurement.Predict(p.start_VP);
    GaussianMixture belief;
    belief.components.push_back({1.0, {p.start_VP.Vector(), m.Covariance(1)}, "start"});
    const planner::PlanPrediction pred = predictor.Predict(belief, p.spec);
    if (!pred.feasible) {
      std::printf("%-28s infeasible: %s\n", p.name.c_str(), pred.reason.c_str());
      continue;
    }
    const auto t0 = std::chrono::steady_clock::now();
    const planner::MonteCarloResult mc = planner::SimulatePlan(predictor, belief, p.spec, o.samples, seed++);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double emp = mc.Failure();
    // Wilson 95% interval half-width as a factor of the estimate.
    const double n = static_cast<double>(mc.accepted), z = 1.96;
    const double centre = (emp + z * z / (2 * n)) / (1 + z * z / n);
    const double half = z * std::sqrt(emp * (1 - emp) / n + z * z / (4 * n * n)) / (1 + z * z / n);
    std::printf("%-28s %5zu %6s | %12.3e %12.3e %4.2f-%4.2f %8.2f | %7.4f  (%.1f s)\n", p.name.c_str(),
                p.spec.stops.size(), p.spec.check_at_dock ? "yes" : "no", pred.failure, emp,
                emp > 0 ? (centre - half) / emp : 0.0, emp > 0 ? (centre + half) / emp : 0.0,
                emp > 0 ? pred.failure / emp : 0.0, mc.AcceptRate(), secs);
    std::fflush(stdout);
    plans.push_back({{"name", p.name},
                     {"stops", p.spec.stops.size()},
                     {"check_at_dock", p.spec.check_at_dock},
                     {"predicted_failure", pred.failure},
                     {"empirical_failure", emp},
                     {"samples", mc.samples},
                     {"accepted", mc.accepted},
                     {"failures", mc.failures},
                     {"predicted_accept", pred.accept_probability},
                     {"empirical_accept", mc.AcceptRate()}});
  }
  std::printf("\nratio = predicted / empirical; the goal is within [1/1.5, 1.5] where empirical lies in [1e-3, 0.5]\n");
  if (!o.json_out.empty()) {
    WriteOutputFile(o.json_out, nlohmann::json{{"scenario", s.name}, {"plans", plans}}.dump(2) + "\n", "--json");
  }
  return 0;
}

const CommandRegistration kRegistration("calibrate-prediction", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("calibrate-prediction",
                                     "the planner's predicted failure against a Monte Carlo of the same plans");
  cmd->add_option("--scenario", opts->scenario, "scenario file")->capture_default_str();
  cmd->add_option("--samples", opts->samples, "Monte Carlo samples per plan")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--seed", opts->seed, "seed")->capture_default_str();
  cmd->add_option("--json", opts->json_out, "write the sweep as JSON");
  cmd->callback([opts, exit_code] { *exit_code = Run(*opts); });
});

}  // namespace
}  // namespace palletdock::apps
