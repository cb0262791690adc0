// palletdock demo: one closed-loop docking from a scenario over the ZeroMQ node graph
// (mission/node_graph.h), step by step, with the top view and the annotated camera
// frames written to an output folder.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "command_registry.h"
#include "palletdock/mission/mission.h"
#include "palletdock/mission/node_graph.h"
#include "palletdock/perception/pipeline.h"

namespace palletdock::apps {
namespace {

struct Options {
  std::string scenario{"scenarios/default.json"};
  std::uint64_t seed{1};
  std::string out{"out/demo"};
  std::string policy{"optimised"};
  int max_backups{mission::MissionOptions{}.max_backups};
};

void Annotate(const perception::Perception& perc, const std::optional<Gaussian3>& prior, cv::Mat* img) {
  perception::PerceptionDetails det;
  const Observation obs = perc.Process(*img, prior, &det);
  if (!det.roi.Empty()) cv::rectangle(*img, det.roi.Rect(), cv::Scalar(255, 255, 0), 1);
  for (const auto& p : det.peaks) cv::circle(*img, {int(std::lround(p.u_px)), int(std::lround(p.v_px))}, 0, cv::Scalar(0, 255, 255), -1);
  for (const auto& s : det.segments) {
    if (!s.candidate) continue;
    const auto& a = det.peaks[s.first];
    const auto& b = det.peaks[s.last];
    cv::line(*img, {int(a.u_px), int(a.v_px) + 8}, {int(b.u_px), int(b.v_px) + 8}, cv::Scalar(0, 255, 0), 2);
    // The segment's ends (block edges as perception located them).
    for (double u : {s.u_left_px, s.u_right_px})
      cv::line(*img, {int(std::lround(u)), int(a.v_px) - 14}, {int(std::lround(u)), int(a.v_px) + 14},
               cv::Scalar(255, 0, 255), 1);
  }
  char buf[200];
  std::snprintf(buf, sizeof buf, "%s: %zu hypotheses%s", ToString(obs.status), obs.hypotheses.size(),
                obs.hypotheses.empty() ? "" : (", best " + obs.hypotheses.front().label).c_str());
  cv::putText(*img, buf, {10, 25}, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(255, 255, 255), 1);
}

int Run(const Options& o) {
  const Scenario sc = LoadScenario(o.scenario);
  mission::NodeGraphOptions go;
  go.mission.policy = o.policy;
  go.mission.max_backups = o.max_backups;
  go.mission.keep_frames = true;
  std::printf("palletdock demo: scenario %s, seed %llu, policy %s (ZeroMQ node graph over inproc://)\n",
              sc.name.c_str(), static_cast<unsigned long long>(o.seed), o.policy.c_str());
  mission::NodeGraphStats stats;
  const mission::MissionResult r = mission::RunMissionOnNodeGraph(sc, o.seed, go, &stats);
  std::printf("true pallet in the start frame: x %.3f m, y %.3f m, yaw %.2f deg\n\n", r.X_WP.x, r.X_WP.y,
              r.X_WP.theta * 180 / M_PI);
  std::printf("%4s %6s | %-24s | %-38s | %9s %-8s | %s\n", "step", "t s", "true pallet (x y yaw)",
              "estimate +- 1 sigma (x mm, y mm, yaw deg)", "P_fail", "decision", "reason");
  for (const auto& s : r.steps) {
    std::string est = "(none)";
    if (!s.belief.mixture.components.empty()) {
      const Gaussian3 g = s.belief.mixture.components[s.belief.mixture.MostLikely()].gaussian;
      char b[160];
      std::snprintf(b, sizeof b, "%.3f+-%.1f %+.3f+-%.1f %+.2f+-%.2f", g.mean.x(), 1e3 * std::sqrt(g.covariance(0, 0)),
                    g.mean.y(), 1e3 * std::sqrt(g.covariance(1, 1)), g.mean.z() * 180 / M_PI,
                    std::sqrt(g.covariance(2, 2)) * 180 / M_PI);
      est = b;
    }
    std::printf("%4d %6.1f | %.3f %+.3f %+6.2f | %-38s | %9.2e %-8s | %s\n", s.step, s.time_s, s.true_X_VP.x,
                s.true_X_VP.y, s.true_X_VP.theta * 180 / M_PI, est.c_str(), s.plan.predicted_failure,
                planner::ToString(s.plan.decision), s.plan.reason.c_str());
  }
  std::printf("\nfinal error (vehicle in the pallet frame): x %+.1f mm, y %+.1f mm, yaw %+.3f deg; tolerance +-%.0f mm, "
              "+-%.0f mm, +-%.1f deg\n",
              1e3 * r.final_error.x(), 1e3 * r.final_error.y(), r.final_error.z() * 180 / M_PI, 1e3 * sc.tolerance.x_m,
              1e3 * sc.tolerance.y_m, sc.tolerance.theta_rad * 180 / M_PI);
  std::printf("verdict: %s (%s); %d stops, %d back-ups, %.1f s, %.2f m driven\n", r.Success() ? "DOCKED" : "FAILED",
              r.message.c_str(), r.stops, r.backups, r.time_s, r.path_m);
  std::printf("messages: %llu frames, %llu observations, %llu beliefs, %llu plans, %llu commands, %llu odometry; "
              "%llu rejected\n",
              static_cast<unsigned long long>(stats.frames), static_cast<unsigned long long>(stats.observations),
              static_cast<unsigned long long>(stats.beliefs), static_cast<unsigned long long>(stats.plans),
              static_cast<unsigned long long>(stats.commands), static_cast<unsigned long long>(stats.odometry),
              static_cast<unsigned long long>(stats.rejected));
  std::filesystem::create_directories(o.out);
  cv::imwrite(o.out + "/docking.png", mission::DrawTopView(sc, r));
  const perception::Perception perc(sc.camera, sc.pallet, sc.sensor_noise);
  int n = 0;
  for (const auto& s : r.steps) {
    for (std::size_t i = 0; i < s.images.size(); ++i) {
      cv::Mat copy = s.images[i].clone();
      Annotate(perc, s.priors[i], &copy);
      char name[64];
      std::snprintf(name, sizeof name, "/frame_%02d.png", n++);
      cv::imwrite(o.out + name, copy);
    }
  }
  std::printf("wrote %s/docking.png and %d frames\n", o.out.c_str(), n);
  return r.Success() ? 0 : 2;
}

const CommandRegistration kRegistration("demo", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("demo", "one closed-loop docking, step by step, with pictures");
  cmd->add_option("--scenario", opts->scenario, "scenario file")->capture_default_str();
  cmd->add_option("--seed", opts->seed, "trial seed")->capture_default_str();
  cmd->add_option("--out", opts->out, "output folder for docking.png and frame_NN.png")->capture_default_str();
  cmd->add_option("--policy", opts->policy, "optimised, paper, straight or reaim")->capture_default_str();
  cmd->add_option("--max-backups", opts->max_backups, "back-ups before the docking is given up")
      ->capture_default_str()
      ->check(CLI::Range(0, 100));
  cmd->callback([opts, exit_code] { *exit_code = Run(*opts); });
});

}  // namespace
}  // namespace palletdock::apps
