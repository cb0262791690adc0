// palletdock render: one rendered range-camera frame and its truth, so a person can
// look at it (docs/sim-render.md).
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "command_registry.h"
#include "palletdock/model/scenario.h"
#include "palletdock/sim/renderer.h"
#include "palletdock/sim/scene.h"

namespace palletdock::apps {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

struct Options {
  std::string scenario{"scenarios/default.json"};
  std::string pose{"2,0,0"};
  std::string out{"frame.png"};
  std::string truth{};
  std::uint64_t seed{0};
  bool seed_given{false};
};

Pose2 ParsePose(const std::string& text) {
  std::stringstream ss(text);
  double v[3];
  char comma = 0;
  if (!(ss >> v[0]) || !(ss >> comma) || comma != ',' || !(ss >> v[1]) || !(ss >> comma) || comma != ',' ||
      !(ss >> v[2]) || !ss.eof() || !std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2]))
    throw ValidationError("--pose", "must be x_m,y_m,yaw_deg (got \"" + text + "\")");
  return {v[0], v[1], v[2] * kDeg};
}

nlohmann::json TruthJson(const sim::FrameTruth& t, std::uint64_t seed) {
  using nlohmann::json;
  json columns = json::array();
  for (std::size_t u = 0; u < t.columns.size(); ++u) {
    const sim::ColumnTruth& c = t.columns[u];
    if (c.label == sim::SurfaceLabel::kNone) continue;
    columns.push_back({{"u", u},
                       {"label", sim::ToString(c.label)},
                       {"block", c.block},
                       {"p_V_m", {c.p_V.x(), c.p_V.y()}},
                       {"row_px", c.row_px},
                       {"range_m", c.range_m},
                       {"peak_dn", c.peak_dn},
                       {"occluded", c.occluded},
                       {"drawn", c.drawn},
                       {"visible_rows_px", std::isfinite(c.visible_from_px)
                                               ? json{c.visible_from_px, c.visible_to_px}
                                               : json(nullptr)}});
  }
  json edges = json::array();
  for (const sim::BlockEdgeTruth& e : t.block_edges)
    edges.push_back({{"block", e.block},
                     {"right_V_m", {e.edge_V[0].x(), e.edge_V[0].y()}},
                     {"left_V_m", {e.edge_V[1].x(), e.edge_V[1].y()}},
                     {"right_uv_px", {e.edge_uv[0].x(), e.edge_uv[0].y()}},
                     {"left_uv_px", {e.edge_uv[1].x(), e.edge_uv[1].y()}},
                     {"in_image", {e.in_image[0], e.in_image[1]}}});
  json blocks = json::array();
  for (const Block& b : t.true_pallet.front_blocks)
    blocks.push_back({{"y_m", b.center_y_m}, {"width_m", b.width_m}, {"bevel_m", b.bevel_m}});
  const CameraParams& cp = t.camera.params;
  return {{"seed", seed},
          {"X_VP", {t.X_VP.x, t.X_VP.y, t.X_VP.theta / kDeg}},
          {"image", "CV_8UC3, channel order B, G, R; PNG stored as RGB"},
          {"true_camera",
           {{"baseline_m", cp.baseline_m},
            {"tilt_deg", cp.tilt_rad / kDeg},
            {"focal_px", cp.focal_px},
            {"mount_yaw_deg", cp.mount_yaw_rad / kDeg},
            {"errors",
             {{"baseline_m", t.camera.baseline_error_m},
              {"tilt_deg", t.camera.tilt_error_rad / kDeg},
              {"focal_px", t.camera.focal_error_px},
              {"yaw_deg", t.camera.yaw_error_rad / kDeg}}}}},
          {"true_front_blocks", blocks},
          {"block_edges", edges},
          {"columns", columns}};
}

int Run(const Options& o) {
  const Scenario s = LoadScenario(o.scenario);
  const std::uint64_t seed = o.seed_given ? o.seed : s.seed;
  const Pose2 X_VP = ParsePose(o.pose);
  const sim::Scene scene(s, seed);
  const sim::TrueCamera camera = sim::DrawTrueCamera(s.camera, s.sensor_noise, seed);
  const sim::Renderer renderer(scene, camera, s.render);
  const sim::RenderedFrame frame = renderer.Render(X_VP, seed);
  if (!cv::imwrite(o.out, frame.image)) {
    std::fprintf(stderr, "palletdock render: cannot write %s\n", o.out.c_str());
    return 1;
  }
  int hits = 0;
  for (const sim::ColumnTruth& c : frame.truth.columns) hits += c.drawn ? 1 : 0;
  std::printf("palletdock render: scenario %s, pose (%.3f m, %.3f m, %.2f deg), seed %llu\n", s.name.c_str(), X_VP.x,
              X_VP.y, X_VP.theta / kDeg, static_cast<unsigned long long>(seed));
  std::printf("  wrote %s (%dx%d, BGR), stripe in %d of %d columns\n", o.out.c_str(), frame.image.cols, frame.image.rows,
              hits, frame.image.cols);
  if (!o.truth.empty()) {
    std::ofstream(o.truth) << TruthJson(frame.truth, seed).dump(1) << "\n";
    std::printf("  wrote %s\n", o.truth.c_str());
  }
  return 0;
}

const CommandRegistration kRegistration("render", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("render", "render one range-camera frame and its truth");
  cmd->add_option("--scenario", opts->scenario, "scenario file")->capture_default_str();
  cmd->add_option("--pose", opts->pose, "true pallet pose in the vehicle frame: x_m,y_m,yaw_deg")->capture_default_str();
  cmd->add_option("--out", opts->out, "output image (PNG)")->capture_default_str();
  cmd->add_option("--truth", opts->truth, "also write the truth as JSON");
  cmd->add_option("--seed", opts->seed, "seed of the scene, the calibration error and the noise (default: the scenario's)")
      ->each([opts](const std::string&) { opts->seed_given = true; });
  cmd->callback([opts, exit_code] { *exit_code = Run(*opts); });
});

}  // namespace
}  // namespace palletdock::apps
