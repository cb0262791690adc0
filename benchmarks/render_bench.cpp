// The simulator's frame rate: one 1280x960 range-camera frame of the default scenario,
// pallet at 2 m, one thread.
#include <benchmark/benchmark.h>

#include "palletdock/model/scenario.h"
#include "palletdock/sim/renderer.h"
#include "palletdock/sim/scene.h"

namespace {

void BM_RenderFrame(benchmark::State& state) {
  const palletdock::Scenario s;
  const palletdock::sim::Scene scene(s, 1);
  const palletdock::sim::Renderer renderer(scene, palletdock::sim::DrawTrueCamera(s.camera, s.sensor_noise, 1), s.render);
  const palletdock::Pose2 X_VP{2.0, 0.03, 0.05};
  std::uint64_t frame = 0;
  for (auto _ : state) {
    palletdock::sim::RenderedFrame f = renderer.Render(X_VP, ++frame);
    benchmark::DoNotOptimize(f.image.data);
  }
  state.counters["frames_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_RenderFrame)->Unit(benchmark::kMillisecond);

}  // namespace
