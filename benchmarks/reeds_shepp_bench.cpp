// Reeds-Shepp shortest-path length: palletdock's own (model/reeds_shepp.h) beside
// OMPL's ReedsSheppStateSpace::distance on the same 1024 pose pairs (one thread).
#include <benchmark/benchmark.h>

#include <memory>
#include <numbers>
#include <ompl/base/spaces/ReedsSheppStateSpace.h>
#include <random>
#include <vector>

#include "palletdock/model/reeds_shepp.h"

namespace palletdock {
namespace {

constexpr double kRadius = 1.3;

// Goals within the working range (+-4 m, any heading) of a start at the origin.
const std::vector<Pose2>& Goals() {
  static const std::vector<Pose2> goals = [] {
    std::mt19937_64 rng(99);
    std::uniform_real_distribution<double> pos(-4.0, 4.0), yaw(-std::numbers::pi, std::numbers::pi);
    std::vector<Pose2> g(1024);
    for (Pose2& p : g) p = {pos(rng), pos(rng), yaw(rng)};
    return g;
  }();
  return goals;
}

void BM_ReedsShepp(benchmark::State& state) {
  const std::vector<Pose2>& goals = Goals();
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(ReedsSheppDistance({0.0, 0.0, 0.0}, goals[i], kRadius));
    i = (i + 1) % goals.size();
  }
}
BENCHMARK(BM_ReedsShepp);

void BM_ReedsSheppOmpl(benchmark::State& state) {
  using ompl::base::ReedsSheppStateSpace;
  const auto space = std::make_shared<ReedsSheppStateSpace>(kRadius);
  ompl::base::State* start = space->allocState();
  start->as<ReedsSheppStateSpace::StateType>()->setXY(0.0, 0.0);
  start->as<ReedsSheppStateSpace::StateType>()->setYaw(0.0);
  std::vector<ompl::base::State*> goals;
  for (const Pose2& p : Goals()) {
    goals.push_back(space->allocState());
    goals.back()->as<ReedsSheppStateSpace::StateType>()->setXY(p.x, p.y);
    goals.back()->as<ReedsSheppStateSpace::StateType>()->setYaw(p.theta);
  }
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(space->distance(start, goals[i]));
    i = (i + 1) % goals.size();
  }
  for (ompl::base::State* g : goals) space->freeState(g);
  space->freeState(start);
}
BENCHMARK(BM_ReedsSheppOmpl);

// The full path with its 0.05 m samples, as the vehicle's controller and plots use it.
void BM_ReedsSheppPathAndSamples(benchmark::State& state) {
  const std::vector<Pose2>& goals = Goals();
  std::size_t i = 0;
  for (auto _ : state) {
    const ReedsSheppPath path = ShortestReedsShepp({0.0, 0.0, 0.0}, goals[i], kRadius);
    benchmark::DoNotOptimize(path.Sample(0.05));
    i = (i + 1) % goals.size();
  }
}
BENCHMARK(BM_ReedsSheppPathAndSamples);

}  // namespace
}  // namespace palletdock
