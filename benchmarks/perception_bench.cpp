// Perception speed (issue 4): the two Radon transforms side by side on the same ROI,
// one pass over a frame's bytes (the memory-bound floor), and a rendered frame through
// the whole pipeline with a prior ROI. One thread.
#include <benchmark/benchmark.h>

#include <numeric>
#include <opencv2/core.hpp>

#include "palletdock/model/scenario.h"
#include "palletdock/perception/pipeline.h"
#include "palletdock/perception/stripe.h"
#include "palletdock/sim/renderer.h"

namespace palletdock::perception {
namespace {

struct Fixture {
  Scenario scenario;
  cv::Mat frame;
  cv::Mat roi_red;       // the red filter of the no-prior band (1280 x ~180)
  cv::Mat roi_filtered;  // its ridge heights, what the pipeline's Radon transform reads
  Gaussian3 prior;
  Fixture() {
    cv::setNumThreads(1);  // one thread, for OpenCV's parallel Radon too
    scenario = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json");
    scenario.sensor_noise.calibration_error = false;
    const sim::Scene scene(scenario, 7);
    const sim::Renderer renderer(scene, sim::DrawTrueCamera(scenario.camera, scenario.sensor_noise, 7),
                                 scenario.render);
    const Pose2 X{2.5, 0.05, 0.1};
    frame = renderer.Render(X, 11).image;
    const Roi roi = RoiWithoutPrior(RangeCamera(scenario.camera));
    roi_red = RedFilter(frame, 2.0, roi.Rect());
    roi_filtered = RidgeFilter(roi_red, PeakOptions{}.ridge_gap_px);
    prior.mean = Eigen::Vector3d(2.52, 0.04, 0.09);
    prior.covariance = Eigen::Vector3d(0.03 * 0.03, 0.03 * 0.03, 0.035 * 0.035).asDiagonal();
  }
};

const Fixture& Get() {
  static const Fixture f;
  return f;
}

void BM_RadonOpenCV(benchmark::State& state) {
  const Fixture& f = Get();
  for (auto _ : state) benchmark::DoNotOptimize(RadonLineOpenCV(f.roi_filtered));
  state.SetLabel(std::to_string(f.roi_filtered.cols) + "x" + std::to_string(f.roi_filtered.rows) +
                 " ROI, +-6 deg band");
}
BENCHMARK(BM_RadonOpenCV)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_RadonOwn(benchmark::State& state) {
  const Fixture& f = Get();
  for (auto _ : state) benchmark::DoNotOptimize(RadonLine(f.roi_filtered));
  state.SetLabel(std::to_string(f.roi_filtered.cols) + "x" + std::to_string(f.roi_filtered.rows) +
                 " ROI, +-6 deg band");
}
BENCHMARK(BM_RadonOwn)->Unit(benchmark::kMillisecond);

void BM_RidgeFilter(benchmark::State& state) {
  const Fixture& f = Get();
  for (auto _ : state) benchmark::DoNotOptimize(RidgeFilter(f.roi_red, PeakOptions{}.ridge_gap_px));
  state.SetLabel(std::to_string(f.roi_red.cols) + "x" + std::to_string(f.roi_red.rows) + " ROI");
}
BENCHMARK(BM_RidgeFilter)->Unit(benchmark::kMillisecond);

void BM_FramePass(benchmark::State& state) {
  const Fixture& f = Get();
  for (auto _ : state) {
    const std::uint8_t* p = f.frame.ptr<std::uint8_t>(0);
    const std::size_t n = f.frame.total() * f.frame.elemSize();
    std::uint64_t sum = 0;
    for (std::size_t i = 0; i < n; ++i) sum += p[i];
    benchmark::DoNotOptimize(sum);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * f.frame.total() * f.frame.elemSize()));
}
BENCHMARK(BM_FramePass)->Unit(benchmark::kMillisecond);

void BM_FrameToObservation(benchmark::State& state) {
  const Fixture& f = Get();
  const Perception p(f.scenario.camera, f.scenario.pallet, f.scenario.sensor_noise);
  int ok = 0;
  for (auto _ : state) {
    const Observation o = p.Process(f.frame, f.prior);
    ok += o.HasPose();
    benchmark::DoNotOptimize(o);
  }
  state.counters["with_pose"] = benchmark::Counter(ok, benchmark::Counter::kAvgIterations);
}
BENCHMARK(BM_FrameToObservation)->Unit(benchmark::kMillisecond)->Repetitions(5)->ReportAggregatesOnly(true);

void BM_FrameToObservationNoPrior(benchmark::State& state) {
  const Fixture& f = Get();
  const Perception p(f.scenario.camera, f.scenario.pallet, f.scenario.sensor_noise);
  for (auto _ : state) benchmark::DoNotOptimize(p.Process(f.frame));
}
BENCHMARK(BM_FrameToObservationNoPrior)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace palletdock::perception
