// The planner's latency (goals on one core: cold plan median <= 50 ms, warm replan
// median <= 5 ms; p99 reported beside the median):
//  - BM_PlanCold: one cold plan from the default scenario's first belief (one frame
//    where the vehicle starts, 3.9 m out, 5 cm off axis, 5.7 deg turned);
//  - BM_ReplanWarm: the replan after two stops of that approach, warm-started from the
//    previous plans: the vehicle stopped and measured where the cold plan said, drove
//    to the docking point and checked, and the check found the estimate 3 mm off axis
//    (failure if docking now 4e-3 > P_r, and too close to steer), so the planner must
//    choose where to back up to (a K >= 1 optimisation);
//  - BM_ReplanWarmAtStop: the replan at the cold plan's first stop (warm start from
//    its remaining stops; in the default scenario the cold plan has one stop, so what
//    remains is the move to the docking point and the check).
// Each repetition is one plan, so the repetitions' statistics are those of single
// plans: `--benchmark_filter=Plan --benchmark_repetitions` is fixed here (Repetitions).
//
// BM_PlanAlgorithm/<algorithm>: the same cold problem for each NLopt algorithm the
// policy offers, with its evaluations, expected time, predicted failure and whether
// it meets P_r as counters (docs/planner.md, "Algorithm comparison").
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "palletdock/model/scenario.h"
#include "palletdock/planner/policy.h"

namespace palletdock::planner {
namespace {

double Percentile(const std::vector<double>& v, double q) {
  if (v.empty()) return 0.0;
  std::vector<double> s = v;
  std::sort(s.begin(), s.end());
  // Nearest rank: the smallest value with at least q of the sample at or below it.
  const std::size_t rank = static_cast<std::size_t>(std::ceil(q * static_cast<double>(s.size())));
  return s[std::clamp<std::size_t>(rank, 1, s.size()) - 1];
}

const WorldModel& World() {
  static const WorldModel w(LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json"));
  return w;
}

GaussianMixture Belief(const Pose2& X_VP, const Eigen::Matrix3d& covariance) {
  GaussianMixture b;
  b.components.push_back({1.0, {X_VP.Vector(), covariance}, "b"});
  return b;
}

GaussianMixture FirstBelief(const WorldModel& w) {
  const Pose2 X{3.9, 0.05, 0.1};
  return Belief(X, w.measurement.Predict(X).Covariance(1));
}

// The belief after the cold plan's first stop: the vehicle arrived 1 sigma of the
// predicted arrival error off the planned posture (pallet frame), and its estimate
// has the predicted covariance after that stop's measurement.
GaussianMixture BeliefAtFirstStop(const WorldModel& w, const Plan& cold) {
  const PlanPredictor predictor(w);
  const PlanPrediction pred = predictor.Predict(FirstBelief(w), cold.spec);
  const Stop& stop = cold.spec.stops.front();
  const Pose2 arrived{stop.X_PV.x + 0.004, stop.X_PV.y - 0.006, stop.X_PV.theta + 0.003};
  return Belief(Inverse(arrived), pred.stop_covariance.front());
}

// The belief after the check at the docking point: 3 mm off axis with the covariance
// of three frames there; docking now would fail with 4e-3 > P_r (the planner backs up).
GaussianMixture BeliefAfterFailedCheck(const WorldModel& w) {
  const Pose2 X_VP = Inverse(Pose2{-w.scenario.docking_distance_m, 0.003, 0.0});
  return Belief(X_VP, w.measurement.Predict(X_VP).Covariance(3));
}

void AddP99(benchmark::internal::Benchmark* b) {
  b->ComputeStatistics("p99", [](const std::vector<double>& v) { return Percentile(v, 0.99); });
  b->ComputeStatistics("max", [](const std::vector<double>& v) { return *std::max_element(v.begin(), v.end()); });
}

/// One plan per repetition, R repetitions, reported as median, p99 and max.
template <int R>
void OnePlanPerRepetition(benchmark::internal::Benchmark* b) {
  b->Unit(benchmark::kMillisecond)->Iterations(1)->Repetitions(R)->ReportAggregatesOnly(true);
  AddP99(b);
}

/// The counters every plan benchmark reports.
void PlanCounters(benchmark::State& state, const Plan& p) {
  state.counters["evaluations"] = p.evaluations;
  state.counters["stops"] = static_cast<double>(p.spec.stops.size());
  state.counters["p_fail"] = p.predicted_failure;
}

void BM_PlanCold(benchmark::State& state) {
  const WorldModel& w = World();
  auto policy = MakePolicy("optimised", w);
  const GaussianMixture b = FirstBelief(w);
  Plan p;
  for (auto _ : state) {
    policy->Reset();
    p = policy->MakePlan(b);
    benchmark::DoNotOptimize(p);
  }
  PlanCounters(state, p);
  state.counters["expected_time_s"] = p.expected_time_s;
}
BENCHMARK(BM_PlanCold)->Apply(OnePlanPerRepetition<60>);

void BM_ReplanWarm(benchmark::State& state) {
  const WorldModel& w = World();
  auto policy = MakePolicy("optimised", w);
  const Plan cold = policy->MakePlan(FirstBelief(w));
  const GaussianMixture at_stop = BeliefAtFirstStop(w, cold);
  const GaussianMixture at_dock = BeliefAfterFailedCheck(w);
  Plan p;
  for (auto _ : state) {
    state.PauseTiming();
    policy->Reset();
    policy->MakePlan(FirstBelief(w));  // the approach so far: the cold plan,
    policy->MakePlan(at_stop);         // the replan at its stop
    state.ResumeTiming();
    p = policy->MakePlan(at_dock);     // and the replan after the check
    benchmark::DoNotOptimize(p);
  }
  PlanCounters(state, p);
  state.counters["back_up"] = p.decision == Decision::kBackUp;
}
BENCHMARK(BM_ReplanWarm)->Apply(OnePlanPerRepetition<60>);

void BM_ReplanWarmAtStop(benchmark::State& state) {
  const WorldModel& w = World();
  auto policy = MakePolicy("optimised", w);
  const Plan cold = policy->MakePlan(FirstBelief(w));
  const GaussianMixture at_stop = BeliefAtFirstStop(w, cold);
  Plan p;
  for (auto _ : state) {
    state.PauseTiming();
    policy->Reset();
    policy->MakePlan(FirstBelief(w));
    state.ResumeTiming();
    p = policy->MakePlan(at_stop);
    benchmark::DoNotOptimize(p);
  }
  PlanCounters(state, p);
}
BENCHMARK(BM_ReplanWarmAtStop)->Apply(OnePlanPerRepetition<60>);

void BM_PlanAlgorithm(benchmark::State& state) {
  const WorldModel& w = World();
  const std::string algorithm = OptimiserAlgorithms()[static_cast<std::size_t>(state.range(0))];
  state.SetLabel(algorithm);
  OptimisedOptions o;
  o.algorithm = algorithm;
  auto policy = MakePolicy("optimised", w, o);
  const GaussianMixture b = FirstBelief(w);
  Plan p;
  for (auto _ : state) {
    policy->Reset();
    p = policy->MakePlan(b);
    benchmark::DoNotOptimize(p);
  }
  PlanCounters(state, p);
  state.counters["expected_time_s"] = p.expected_time_s;
  state.counters["meets_p_r"] = p.status == PlanStatus::kOk;
}
BENCHMARK(BM_PlanAlgorithm)
    ->DenseRange(0, 4)
    ->Apply(OnePlanPerRepetition<10>);

// The same comparison over 16 first beliefs spread over the scenario's initial
// uncertainty (seeded): mean evaluations, expected time and predicted failure per
// plan, and the share of plans meeting P_r; items_per_second is plans per CPU second.
void BM_PlanAlgorithmSweep(benchmark::State& state) {
  const WorldModel& w = World();
  const std::string algorithm = OptimiserAlgorithms()[static_cast<std::size_t>(state.range(0))];
  state.SetLabel(algorithm);
  OptimisedOptions o;
  o.algorithm = algorithm;
  auto policy = MakePolicy("optimised", w, o);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const InitialUncertainty& init = w.scenario.initial;
  std::vector<GaussianMixture> beliefs;
  for (int i = 0; i < 16; ++i) {
    const Pose2 X{init.nominal_X_VP.x + init.half_range.x() * u(rng), init.nominal_X_VP.y + init.half_range.y() * u(rng),
                  init.nominal_X_VP.theta + init.half_range.z() * u(rng)};
    beliefs.push_back(Belief(X, w.measurement.Predict(X).Covariance(1)));
  }
  double evaluations = 0, time = 0, failure = 0, meets = 0, plans = 0;
  for (auto _ : state) {
    for (const GaussianMixture& b : beliefs) {
      policy->Reset();
      const Plan p = policy->MakePlan(b);
      evaluations += p.evaluations;
      time += p.expected_time_s;
      failure += p.predicted_failure;
      meets += p.status == PlanStatus::kOk;
      plans += 1;
    }
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(plans));
  state.counters["evaluations"] = evaluations / plans;
  state.counters["expected_time_s"] = time / plans;
  state.counters["p_fail"] = failure / plans;
  state.counters["meets_p_r"] = meets / plans;
}
BENCHMARK(BM_PlanAlgorithmSweep)->DenseRange(0, 4)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace
}  // namespace palletdock::planner
