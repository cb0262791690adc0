// palletdock model-table: the measurement model over the working range (the seed's
// Fig. 7 and its r^2 / r / r^2.5 laws), for a scenario.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <Eigen/LU>
#include <nlohmann/json.hpp>

#include "command_registry.h"
#include "palletdock/model/docking.h"
#include "palletdock/model/scenario.h"

namespace palletdock::apps {
namespace {

struct Options {
  std::string scenario{"scenarios/default.json"};
  double step_m{0.25};
  std::string json_out{};
};

int Run(const Options& o) {
  const Scenario s = LoadScenario(o.scenario);
  const MeasurementModel model = s.MakeMeasurementModel();
  const double d = s.docking_distance_m;
  std::printf("palletdock model-table: scenario %s (%s), pallet on the vehicle's axis, one frame\n", s.name.c_str(),
              o.scenario.c_str());
  std::printf("  model = seed eqs. 9-16 (random pixel noise); CRLB = exact Fisher bound; sys = calibration term\n");
  std::printf("  dock y = cross-range std at the docking point %.2f m before the pallet after driving there on this\n"
              "  one frame's estimate (seed Fig. 7); at pallet = after the straight drive in\n\n", d);
  std::printf("%6s %7s | %8s %8s %8s | %8s %8s %8s | %8s %8s %8s | %8s | %8s %9s\n", "range", "samples", "x mm",
              "y mm", "th mrad", "crlb x", "crlb y", "crlb th", "sys x", "sys y", "sys th", "vol/1m", "dock y", "at pallet");
  nlohmann::json rows = nlohmann::json::array();
  double vol1 = 0.0;
  for (double r = s.camera.min_range_m; r <= s.camera.max_range_m + 1e-9; r += o.step_m) {
    const Pose2 X_VP{r, 0.0, 0.0};
    const MeasurementPrediction m = model.Predict(X_VP);
    const MeasurementPrediction c = model.CramerRaoBound(X_VP);
    if (!m.valid) {
      std::printf("%6.2f  not measurable: %s\n", r, m.reason.c_str());
      continue;
    }
    const Eigen::Matrix3d total = m.Covariance(1);
    const double vol = std::sqrt(m.random.determinant());
    if (vol1 == 0.0) vol1 = vol;
    const Eigen::Matrix3d dock = DockingPointCovariance(X_VP, total, d);
    const Eigen::Matrix3d at_pallet = AfterStraightDrive(dock, d);
    auto sd = [](const Eigen::Matrix3d& a, int i) { return std::sqrt(std::max(0.0, a(i, i))); };
    std::printf("%6.2f %7d | %8.3f %8.3f %8.3f | %8.3f %8.3f %8.3f | %8.3f %8.3f %8.3f | %8.1f | %8.3f %9.3f\n", r,
                m.samples, 1e3 * sd(m.random, 0), 1e3 * sd(m.random, 1), 1e3 * sd(m.random, 2), 1e3 * sd(c.random, 0),
                1e3 * sd(c.random, 1), 1e3 * sd(c.random, 2), 1e3 * sd(m.systematic, 0), 1e3 * sd(m.systematic, 1),
                1e3 * sd(m.systematic, 2), vol / vol1, 1e3 * sd(dock, 1), 1e3 * sd(at_pallet, 1));
    rows.push_back({{"range_m", r},
                    {"samples", m.samples},
                    {"model_std", {sd(m.random, 0), sd(m.random, 1), sd(m.random, 2)}},
                    {"crlb_std", {sd(c.random, 0), sd(c.random, 1), sd(c.random, 2)}},
                    {"systematic_std", {sd(m.systematic, 0), sd(m.systematic, 1), sd(m.systematic, 2)}},
                    {"volume_rel_1m", vol / vol1},
                    {"dock_cross_range_std_m", sd(dock, 1)},
                    {"pallet_cross_range_std_m", sd(at_pallet, 1)}});
  }
  std::printf("\n(mm for x and y, mrad for theta; the docking columns include the calibration term)\n");
  if (!o.json_out.empty()) {
    WriteOutputFile(o.json_out, nlohmann::json{{"scenario", s.name}, {"ranges", rows}}.dump(2) + "\n", "--json");
  }
  return 0;
}

const CommandRegistration kRegistration("model-table", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("model-table", "the measurement model's one-frame uncertainty over the working range");
  cmd->add_option("--scenario", opts->scenario, "scenario file")->capture_default_str();
  cmd->add_option("--step", opts->step_m, "range step, m")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--json", opts->json_out, "also write the table as JSON");
  cmd->callback([opts, exit_code] { *exit_code = Run(*opts); });
});

}  // namespace
}  // namespace palletdock::apps
