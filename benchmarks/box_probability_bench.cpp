// The box probability is evaluated for every mixture component at every objective
// evaluation of the planner's optimiser: its cost, beside the deterministic Monte Carlo
// baseline of 1e5 samples (which is ~1e-3 accurate at best), on the same correlated case.
#include <benchmark/benchmark.h>

#include <Eigen/Cholesky>
#include <random>

#include "palletdock/planner/box_probability.h"

namespace palletdock::planner {
namespace {

struct BenchCase {
  Eigen::Vector3d mean{0.002, -0.001, 0.003};
  Eigen::Matrix3d cov;
  Eigen::Vector3d lower{-0.01, -0.01, -0.0175};
  Eigen::Vector3d upper{0.01, 0.01, 0.0175};
  BenchCase() {
    const Eigen::Vector3d sigma(0.004, 0.003, 0.006);
    Eigen::Matrix3d R;
    R << 1.0, 0.3, 0.2, 0.3, 1.0, 0.9, 0.2, 0.9, 1.0;
    cov = sigma.asDiagonal() * R * sigma.asDiagonal();
  }
};

void BM_BoxProbability(benchmark::State& state) {
  const BenchCase c;
  for (auto _ : state) benchmark::DoNotOptimize(BoxProbability(c.mean, c.cov, c.lower, c.upper));
}
BENCHMARK(BM_BoxProbability);

void BM_BoxFailure(benchmark::State& state) {
  const BenchCase c;
  for (auto _ : state) benchmark::DoNotOptimize(BoxFailure(c.mean, c.cov, c.lower, c.upper));
}
BENCHMARK(BM_BoxFailure);

void BM_BoxFailureSmall(benchmark::State& state) {
  // Failure ~1e-9: the planner's regime near a good plan.
  BenchCase c;
  c.cov *= 0.1;
  c.mean.setZero();
  for (auto _ : state) benchmark::DoNotOptimize(BoxFailure(c.mean, c.cov, c.lower, c.upper));
}
BENCHMARK(BM_BoxFailureSmall);

void BM_BoxProbabilityMonteCarlo1e5(benchmark::State& state) {
  const BenchCase c;
  const Eigen::Matrix3d L = c.cov.llt().matrixL();
  std::mt19937_64 rng(1);
  std::normal_distribution<double> z;
  for (auto _ : state) {
    long hits = 0;
    for (int s = 0; s < 100000; ++s) {
      const Eigen::Vector3d x = c.mean + L * Eigen::Vector3d(z(rng), z(rng), z(rng));
      hits += (x.array() >= c.lower.array()).all() && (x.array() <= c.upper.array()).all();
    }
    benchmark::DoNotOptimize(static_cast<double>(hits) / 1e5);
  }
}
BENCHMARK(BM_BoxProbabilityMonteCarlo1e5)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace palletdock::planner
