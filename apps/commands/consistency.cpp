// palletdock consistency: the estimator's NEES on rendered frames along random
// approaches (issue 5). The simulator's vehicle drives with execution error and
// reports odometry into Predict; every frame is rendered at the true pose and run
// through perception with the predicted belief's region of interest.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "command_registry.h"
#include "palletdock/estimator/consistency.h"
#include "palletdock/mission/rendered_source.h"

namespace palletdock::apps {
namespace {

struct Options {
  std::string scenario{"scenarios/default.json"};
  int trials{200};
  std::uint64_t seed{1};
  int steps{6};
  int frames{3};
  std::string truth{"uniform"};
  std::string json_out{};
  int worst{10};
};

int Run(const Options& o) {
  const Scenario sc = LoadScenario(o.scenario);
  estimator::ConsistencyOptions co;
  co.trials = o.trials;
  co.seed = o.seed;
  co.steps = o.steps;
  co.frames_per_step = o.frames;
  co.frame_period_s = 1.0 / sc.camera.fps;
  co.worst = o.worst;
  co.truth = o.truth == "prior" ? estimator::ConsistencyOptions::Truth::kGaussianPrior
                                : estimator::ConsistencyOptions::Truth::kUniform;
  const estimator::EstimatorOptions eo;
  mission::RenderedObservationSource source(sc);
  mission::SimVehicleMotionSource motion(sc);
  std::fprintf(stderr, "palletdock consistency: %d trials x %d stops x %d frames, rendering...\n", o.trials, o.steps,
               o.frames);
  const auto t0 = std::chrono::steady_clock::now();
  const estimator::ConsistencyReport r = estimator::RunConsistency(sc, eo, co, source, motion);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const mission::RenderedSourceCounts& c = source.counts();

  std::printf("palletdock consistency: scenario %s (%s), %d trials, seed %llu, %d stops x %d frames,\n"
              "  truth %s, rendered frames + perception, the simulator's vehicle, estimator systematic=%s\n\n",
              sc.name.c_str(), o.scenario.c_str(), o.trials, static_cast<unsigned long long>(o.seed), o.steps,
              o.frames, o.truth.c_str(), estimator::ToString(eo.systematic));
  std::printf("%4s %7s %7s | %9s %9s %9s | %17s %6s | %8s | %8s %8s %8s | %17s\n", "stop", "samples", "dist m",
              "NEES top", "NEES mix", "top|true", "95% band (3N dof)", "inside", "true top", "rms x mm", "rms y mm",
              "rms th mrad", "e2/P x   y   th");
  for (const estimator::StepStatistics& s : r.steps)
    std::printf("%4d %7d %7.2f | %9.3f %9.3f %9.3f | %8.3f-%8.3f %6s | %8.3f | %8.2f %8.2f %8.2f | %5.2f %5.2f %5.2f\n",
                s.step, s.samples, s.distance_m, s.nees_top, s.nees_mixture, s.nees_top_true_association, s.band[0],
                s.band[1], s.in_band ? "yes" : "no", s.true_association_top_rate, 1e3 * s.rms.x(), 1e3 * s.rms.y(),
                1e3 * s.rms.z(), s.nees_axes.x(), s.nees_axes.y(), s.nees_axes.z());
  std::printf("\ntop|true = NEES of the top component over the trials whose top holds the true association;\n"
              "e2/P = per axis, the mean of e_i^2 / P_ii of the top component (1 when consistent)\n");
  std::printf("\noverall: mean NEES top %.3f, mixture %.3f, top|true %.3f, band [%.3f, %.3f]; steps inside %.2f;\n"
              "  true association on top at the end %.3f (%d of %d trials); rms %.2f mm, %.2f mm, %.2f mrad;\n"
              "  %d trial(s) ended lost, %d reinitialisation(s) after frames gated out or contradicting the track\n",
              r.nees_mean, r.nees_mixture_mean, r.nees_true_association_mean, r.nees_band[0], r.nees_band[1], r.fraction_in_band,
              r.true_association_top_rate, static_cast<int>(std::lround(r.true_association_top_rate * r.trials)),
              r.trials, 1e3 * r.rms.x(), 1e3 * r.rms.y(), 1e3 * r.rms.z(), r.lost_trials, r.reinitialisations);
  std::printf("  %d trial(s) end with a NEES beyond chi-square(3)'s 0.999 quantile (16.27: gross failures); the\n"
              "  other %d trials' mean NEES at the last stop %.3f\n",
              r.final_outlier_trials, r.trials - r.final_outlier_trials, r.final_nees_mean_without_outliers);
  if (!r.worst.empty()) {
    std::printf("\nthe %zu largest NEES (trial seed, stop): error and reported std of the top component\n",
                r.worst.size());
    std::printf("%6s %4s %6s %9s | %8s %8s %9s | %7s %7s %8s | %s\n", "seed", "stop", "dist m", "NEES", "e x mm",
                "e y mm", "e th mrad", "sd x mm", "sd y mm", "sd th mrad", "top history (true?)");
    for (const estimator::WorstStop& w : r.worst)
      std::printf("%6llu %4d %6.2f %9.2f | %8.2f %8.2f %9.2f | %7.2f %7.2f %8.2f | %s (%s)\n",
                  static_cast<unsigned long long>(w.seed), w.step, w.distance_m, w.nees, 1e3 * w.error.x(),
                  1e3 * w.error.y(), 1e3 * w.error.z(), 1e3 * w.std.x(), 1e3 * w.std.y(), 1e3 * w.std.z(),
                  w.label.c_str(), w.true_association ? "true" : "not true");
  }
  std::printf("frames: %d, with a pose %d, a true association offered %d (ranked first %d; with every block in\n"
              "  view assigned %d); refused moves %d; %.0f s\n",
              c.frames, c.with_pose, c.true_offered, c.true_best, c.complete_offered, motion.refused(), wall);
  if (!o.json_out.empty()) {
    nlohmann::json j = nlohmann::json::parse(estimator::ConsistencyReportToJson(r));
    j["scenario"] = sc.name;
    j["seed"] = o.seed;
    j["source"] = "rendered";
    j["frames"] = {{"total", c.frames},
                   {"with_pose", c.with_pose},
                   {"true_association_offered", c.true_offered},
                   {"true_association_first", c.true_best},
                   {"complete_association_offered", c.complete_offered}};
    j["seconds"] = wall;
    j["refused_moves"] = motion.refused();
    WriteOutputFile(o.json_out, j.dump(2) + "\n", "--json");
  }
  return 0;
}

const CommandRegistration kRegistration("consistency", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd =
      app.add_subcommand("consistency", "the estimator's NEES on rendered frames along random approaches");
  cmd->add_option("--scenario", opts->scenario, "scenario file")->capture_default_str();
  cmd->add_option("--trials", opts->trials, "approaches")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--seed", opts->seed, "trial t uses seed + t")->capture_default_str();
  cmd->add_option("--steps", opts->steps, "stops along each approach")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--frames", opts->frames, "frames fused at each stop")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--truth", opts->truth, "initial truth: uniform (the scenario's box) or prior (its Gaussian)")
      ->capture_default_str()
      ->check(CLI::IsMember({"uniform", "prior"}));
  cmd->add_option("--json", opts->json_out, "write the report as JSON");
  cmd->add_option("--worst", opts->worst, "list the N stops with the largest NEES")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->callback([opts, exit_code] { *exit_code = Run(*opts); });
});

}  // namespace
}  // namespace palletdock::apps
