// palletdock calibration-response: how perception's pose moves when the camera is off
// its calibration by a known amount, parameter by parameter, against the measurement
// model's sensitivity S (MeasurementModel::CalibrationSensitivity), which the estimator
// and the planner use for the calibration term. Where the two differ, the filter's
// calibration covariance points the wrong way (docs/estimator.md).
#include <Eigen/Core>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "command_registry.h"
#include "palletdock/model/scenario.h"
#include "palletdock/perception/pipeline.h"
#include "palletdock/sim/renderer.h"
#include "palletdock/sim/scene.h"

namespace palletdock::apps {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

struct Options : PosedFramesOptions {
  Options() : PosedFramesOptions("1,2.5,4", 40, 5) {}
  double sigmas{5.0};
};

// The mean pose error of the best hypothesis over `frames` frames rendered with `camera`.
Eigen::Vector3d MeanError(const Scenario& s, const sim::Scene& scene, const sim::TrueCamera& camera,
                          const perception::Perception& perception, const Pose2& X, int frames, std::uint64_t seed,
                          int* valid, Eigen::Matrix<double, 3, 4>* reported_sensitivity = nullptr) {
  const sim::Renderer renderer(scene, camera, s.render);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jit(-0.003, 0.003);  // vary the edges' pixel phase
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix<double, 3, 4> sens = Eigen::Matrix<double, 3, 4>::Zero();
  int with_sens = 0;
  *valid = 0;
  for (int f = 0; f < frames; ++f) {
    const Pose2 Xf{X.x + jit(rng), X.y + jit(rng), X.theta + jit(rng) / 0.35};
    const sim::RenderedFrame frame = renderer.Render(Xf, seed * 100000 + static_cast<std::uint64_t>(f));
    Gaussian3 prior;
    prior.mean = Xf.Vector();
    prior.covariance = Eigen::Vector3d(0.03 * 0.03, 0.03 * 0.03, 2.0 * kDeg * 2.0 * kDeg).asDiagonal();
    const Observation o = perception.Process(frame.image, prior);
    if (!o.HasPose()) continue;
    Eigen::Vector3d e = o.hypotheses.front().X_VP.Vector() - Xf.Vector();
    e.z() = WrapAngle(e.z());
    sum += e;
    ++*valid;
    if (o.hypotheses.front().calibration_sensitivity) {
      sens += *o.hypotheses.front().calibration_sensitivity;
      ++with_sens;
    }
  }
  if (reported_sensitivity != nullptr)
    *reported_sensitivity = with_sens > 0 ? Eigen::Matrix<double, 3, 4>(sens / with_sens)
                                          : Eigen::Matrix<double, 3, 4>::Constant(std::nan(""));
  return *valid > 0 ? Eigen::Vector3d(sum / *valid) : Eigen::Vector3d::Constant(std::nan(""));
}

int Run(const Options& o) {
  const Scenario s = LoadScenario(o.scenario);
  const std::vector<double> ranges = ParseRanges(o.ranges, "--ranges");
  Scenario nominal = s;
  nominal.sensor_noise.calibration_error = false;
  const MeasurementModel model = s.MakeMeasurementModel();
  const perception::Perception perception(s.camera, s.pallet, s.sensor_noise);
  const SensorNoise& n = s.sensor_noise;
  const char* names[4] = {"baseline", "tilt", "focal", "yaw"};
  const double sigma[4] = {n.baseline_sigma_m, n.tilt_sigma_rad, n.focal_sigma_px, n.yaw_sigma_rad};
  std::printf(
      "palletdock calibration-response: scenario %s, %d frames per case, each parameter off by %.1f sigma,\n"
      "  pallet at lateral %.3f m, yaw %.1f deg; perception's mean pose change against the S delta_c that\n"
      "  perception reports (its fit's own sensitivity, mean over the frames) and the model's\n"
      "  (mm, mm, mrad; the mean of %d frames has std about std_frame / sqrt(%d / 2) per difference)\n\n",
      s.name.c_str(), o.frames, o.sigmas, o.lateral_m, o.yaw_deg, o.frames, o.frames);
  std::printf("%5s %-8s | %9s %9s %9s | %9s %9s %9s | %9s %9s %9s\n", "range", "param", "perc dx", "perc dy", "perc dth",
              "rep dx", "rep dy", "rep dth", "model dx", "model dy", "model dth");
  nlohmann::json rows = nlohmann::json::array();
  for (const double r : ranges) {
    const Pose2 X{r, o.lateral_m, o.yaw_deg * kDeg};
    const sim::Scene scene(nominal, o.seed);
    sim::TrueCamera base;
    base.params = s.camera;
    int valid0 = 0;
    const Eigen::Vector3d e0 = MeanError(s, scene, base, perception, X, o.frames, o.seed, &valid0);
    const Eigen::Matrix<double, 3, 4> S = model.CalibrationSensitivity(X);
    for (int p = 0; p < 4; ++p) {
      sim::TrueCamera tc = base;
      const double d = o.sigmas * sigma[p];
      if (p == 0) tc.baseline_error_m = d, tc.params.baseline_m += d;
      if (p == 1) tc.tilt_error_rad = d, tc.params.tilt_rad += d;
      if (p == 2) tc.focal_error_px = d, tc.params.focal_px += d;
      if (p == 3) tc.yaw_error_rad = d, tc.params.mount_yaw_rad += d;
      int valid = 0;
      Eigen::Matrix<double, 3, 4> reported_S;
      const Eigen::Vector3d e = MeanError(s, scene, tc, perception, X, o.frames, o.seed, &valid, &reported_S);
      const Eigen::Vector3d got = e - e0;
      Eigen::Vector4d dc = Eigen::Vector4d::Zero();
      dc(p) = d;
      const Eigen::Vector3d want = S * dc;
      const Eigen::Vector3d rep = reported_S * dc;
      std::printf("%5.2f %-8s | %9.3f %9.3f %9.3f | %9.3f %9.3f %9.3f | %9.3f %9.3f %9.3f\n", r, names[p], 1e3 * got(0),
                  1e3 * got(1), 1e3 * got(2), 1e3 * rep(0), 1e3 * rep(1), 1e3 * rep(2), 1e3 * want(0), 1e3 * want(1),
                  1e3 * want(2));
      rows.push_back({{"range_m", r},
                      {"parameter", names[p]},
                      {"offset", d},
                      {"valid_frames", std::min(valid, valid0)},
                      {"perception", {got(0), got(1), got(2)}},
                      {"reported", {rep(0), rep(1), rep(2)}},
                      {"model", {want(0), want(1), want(2)}}});
    }
  }
  if (!o.json_out.empty()) {
    const nlohmann::json out{{"scenario", s.name}, {"frames", o.frames}, {"sigmas", o.sigmas}, {"rows", rows}};
    WriteOutputFile(o.json_out, out.dump(2) + "\n", "--json");
  }
  return 0;
}

const CommandRegistration kRegistration("calibration-response", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("calibration-response",
                                     "perception's pose change per calibration error against its reported and the model's sensitivity");
  AddPosedFramesOptions(cmd, opts.get(), "frames per case", "seed of the scene and the noise");
  cmd->add_option("--sigmas", opts->sigmas, "each parameter's offset, in its calibration sigmas")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->callback([opts, exit_code] { *exit_code = Run(*opts); });
});

}  // namespace
}  // namespace palletdock::apps
