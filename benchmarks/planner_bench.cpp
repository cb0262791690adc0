// The planner's latency: one cold plan from the default scenario's first belief (one
// frame at the start) and one warm replan at mid-approach. Goals: warm median <= 5 ms,
// cold median <= 50 ms on one core.
#include <benchmark/benchmark.h>

#include "palletdock/model/scenario.h"
#include "palletdock/planner/policy.h"

namespace palletdock::planner {
namespace {

GaussianMixture OneFrame(const WorldModel& w, const Pose2& X, int frames = 1) {
  GaussianMixture b;
  b.components.push_back({1.0, {X.Vector(), w.measurement.Predict(X).Covariance(frames)}, "b"});
  return b;
}

void BM_PlanCold(benchmark::State& state) {
  const WorldModel w(LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json"));
  auto policy = MakePolicy("optimised", w);
  const GaussianMixture b = OneFrame(w, {3.9, 0.05, 0.1});
  for (auto _ : state) {
    policy->Reset();
    benchmark::DoNotOptimize(policy->MakePlan(b));
  }
}
// A fixed iteration count: each plan takes milliseconds to a few hundred.
BENCHMARK(BM_PlanCold)->Unit(benchmark::kMillisecond)->Iterations(10)->Repetitions(3)->ReportAggregatesOnly(true);

void BM_ReplanWarm(benchmark::State& state) {
  const WorldModel w(LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json"));
  auto policy = MakePolicy("optimised", w);
  // The first plan, then the belief at its first stop (as the vehicle would have it).
  const Plan first = policy->MakePlan(OneFrame(w, {3.9, 0.05, 0.1}));
  const Pose2 at_stop = first.spec.stops.empty() ? Pose2{2.0, 0.0, 0.0} : Inverse(first.spec.stops.front().X_PV);
  const GaussianMixture mid = OneFrame(w, at_stop, 3);
  const PlanSpec keep = first.spec;
  for (auto _ : state) {
    state.PauseTiming();
    policy->Reset();
    policy->MakePlan(OneFrame(w, {3.9, 0.05, 0.1}));  // restores the warm start
    state.ResumeTiming();
    benchmark::DoNotOptimize(policy->MakePlan(mid));
  }
  (void)keep;
}
// The untimed cold plan that restores the warm start dominates the run time.
BENCHMARK(BM_ReplanWarm)->Unit(benchmark::kMillisecond)->Iterations(10)->Repetitions(3)->ReportAggregatesOnly(true);

}  // namespace
}  // namespace palletdock::planner
