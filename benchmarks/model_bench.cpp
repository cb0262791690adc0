// Benchmarks of the model library: the measurement model is evaluated by the planner
// for every candidate posture, so its cost bounds the planner's.
#include <benchmark/benchmark.h>

#include "palletdock/model/measurement_model.h"

namespace palletdock {
namespace {

void BM_MeasurementModelPredict(benchmark::State& state) {
  const MeasurementModel m(CameraParams{}, PalletDescription{}, SensorNoise{});
  const Pose2 X{static_cast<double>(state.range(0)) / 100.0, 0.05, 0.1};
  for (auto _ : state) benchmark::DoNotOptimize(m.Predict(X));
}
BENCHMARK(BM_MeasurementModelPredict)->Arg(100)->Arg(250)->Arg(400);

void BM_CramerRaoBound(benchmark::State& state) {
  const MeasurementModel m(CameraParams{}, PalletDescription{}, SensorNoise{});
  const Pose2 X{static_cast<double>(state.range(0)) / 100.0, 0.05, 0.1};
  for (auto _ : state) benchmark::DoNotOptimize(m.CramerRaoBound(X));
}
BENCHMARK(BM_CramerRaoBound)->Arg(100)->Arg(400);

}  // namespace
}  // namespace palletdock
