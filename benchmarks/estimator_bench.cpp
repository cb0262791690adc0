// Benchmarks of the estimator: one predict and one update of a mixture of 1..8
// components, with the calibration carried as consider parameters (the default) and
// without (kIgnore: the bare EKF arithmetic). The update evaluates the model's
// calibration sensitivity once per hypothesis.
#include <benchmark/benchmark.h>

#include "palletdock/estimator/estimator.h"

namespace palletdock::estimator {
namespace {

// An estimator holding `n` components (initialised from n well-separated hypotheses,
// so neither pruning nor merging removes any).
Estimator WithComponents(int n, SystematicNoise t, const MeasurementModel& model) {
  EstimatorOptions o;
  o.systematic = t;
  o.reduction.max_components = 8;
  Estimator est(o, std::nullopt, &model);
  Observation obs;
  obs.status = ObservationStatus::kAmbiguous;
  for (int i = 0; i < n; ++i)
    obs.hypotheses.push_back({{3.0, 0.35 * (i - 0.5 * (n - 1)), 0.02}, Eigen::Vector3d(1e-6, 1e-6, 1e-5).asDiagonal(),
                              0.0, std::string(1, static_cast<char>('a' + i)), {}});
  est.Update(obs);
  return est;
}

void BM_EstimatorPredict(benchmark::State& state) {
  const MeasurementModel model(CameraParams{}, PalletDescription{}, SensorNoise{});
  Estimator est = WithComponents(static_cast<int>(state.range(0)), SystematicNoise::kConsider, model);
  const Control u{0.3, 0.02, 0.01};
  const Eigen::Matrix3d q = ControlCovariance(MotionNoise{}, u);
  for (auto _ : state) {
    Estimator copy = est;
    copy.Predict(u, q, 1.0);
    benchmark::DoNotOptimize(copy.belief());
  }
}
BENCHMARK(BM_EstimatorPredict)->Arg(1)->Arg(2)->Arg(4)->Arg(8);

// One frame with two hypotheses (the true one and a block-shifted one) into n components.
void Update(benchmark::State& state, SystematicNoise t) {
  const MeasurementModel model(CameraParams{}, PalletDescription{}, SensorNoise{});
  Estimator est = WithComponents(static_cast<int>(state.range(0)), t, model);
  Observation obs;
  obs.time_s = 0.1;
  obs.status = ObservationStatus::kAmbiguous;
  obs.hypotheses = {{{3.001, 0.0, 0.021}, Eigen::Vector3d(1e-6, 1e-6, 1e-5).asDiagonal(), 0.0, "R-M-L", {}},
                    {{3.001, 0.35, 0.021}, Eigen::Vector3d(1e-6, 1e-6, 1e-5).asDiagonal(), -1.0, "M-L-x", {}}};
  for (auto _ : state) {
    Estimator copy = est;
    benchmark::DoNotOptimize(copy.Update(obs));
  }
}
void BM_EstimatorUpdateConsider(benchmark::State& state) { Update(state, SystematicNoise::kConsider); }
void BM_EstimatorUpdateIgnore(benchmark::State& state) { Update(state, SystematicNoise::kIgnore); }
BENCHMARK(BM_EstimatorUpdateConsider)->Arg(1)->Arg(2)->Arg(4)->Arg(8);
BENCHMARK(BM_EstimatorUpdateIgnore)->Arg(1)->Arg(2)->Arg(4)->Arg(8);

}  // namespace
}  // namespace palletdock::estimator
