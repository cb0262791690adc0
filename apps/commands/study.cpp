// palletdock study: Monte Carlo of closed-loop dockings, every policy on the same
// seeds (mission/study.h), optionally one shard of it; and `palletdock study merge`,
// which merges shard files into exactly the single run's result.
#include <chrono>
#include <cstdio>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>

#include "command_registry.h"
#include "palletdock/mission/study.h"

namespace palletdock::apps {
namespace {

struct Options {
  std::string scenario{"scenarios/default.json"};
  int trials{100};
  std::string policies{"optimised,paper,straight,reaim"};
  std::uint64_t seed{1};
  int threads{2};
  std::string shard{"0/1"};
  std::string json_out{};
  std::string csv_out{};
  std::string plots_dir{};
  int max_backups{mission::MissionOptions{}.max_backups};
};

struct MergeOptions {
  std::vector<std::string> inputs{};
  std::string json_out{};
  std::string csv_out{};
  std::string plots_dir{};
  std::string scenario{};
  bool allow_incomplete{false};
};

/// The progress bar on stderr: done/total, elapsed and the time left at the mean rate so far.
class ProgressBar {
 public:
  void operator()(int done, int total) {
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    const int width = 30, filled = width * done / std::max(1, total);
    const double left = done > 0 ? elapsed / done * (total - done) : 0.0;
    std::fprintf(stderr, "\r[%s%s] %d/%d  %s elapsed, %s left   ", std::string(filled, '#').c_str(),
                 std::string(width - filled, '.').c_str(), done, total, Clock(elapsed).c_str(), Clock(left).c_str());
    if (done == total) std::fprintf(stderr, "\n");
  }

 private:
  static std::string Clock(double s) {
    char b[32];
    const long t = static_cast<long>(s + 0.5);
    if (t >= 3600)
      std::snprintf(b, sizeof b, "%ldh%02ldm", t / 3600, t / 60 % 60);
    else
      std::snprintf(b, sizeof b, "%ldm%02lds", t / 60, t % 60);
    return b;
  }
  std::chrono::steady_clock::time_point start_{std::chrono::steady_clock::now()};
};


void Outputs(const Scenario* scenario, const mission::StudyResult& result, const std::string& json_out,
             const std::string& csv_out, const std::string& plots_dir) {
  std::printf("%s", mission::StudyTable(result).c_str());
  if (!json_out.empty()) WriteOutputFile(json_out, mission::StudyToJson(result).dump(1) + "\n", "--json");
  if (!csv_out.empty()) WriteOutputFile(csv_out, mission::StudyCsv(result), "--csv");
  if (!plots_dir.empty()) {
    if (scenario == nullptr) throw ValidationError("plots", "needs --scenario (the cross-range figure is of a scenario)");
    for (const std::string& p : mission::WriteStudyPlots(*scenario, result, plots_dir)) std::printf("wrote %s\n", p.c_str());
  }
}

int Run(const Options& o) {
  const Scenario sc = LoadScenario(o.scenario);
  mission::StudyOptions so;
  so.policies.clear();
  std::stringstream ss(o.policies);
  for (std::string p; std::getline(ss, p, ',');) so.policies.push_back(p);
  so.trials = o.trials;
  so.seed = o.seed;
  so.threads = o.threads;
  so.mission.max_backups = o.max_backups;
  mission::ParseShard(o.shard, &so, "--shard");
  so.Validate();
  const std::size_t mine = mission::ShardTrials(so.trials, so.shard_index, so.shard_count).size();
  std::fprintf(stderr, "palletdock study: %zu trials x %zu policies (shard %d/%d) on %d thread(s)\n", mine,
               so.policies.size(), so.shard_index, so.shard_count, so.threads);
  ProgressBar bar;
  const mission::StudyResult result = mission::RunStudy(sc, so, std::ref(bar));
  Outputs(&sc, result, o.json_out, o.csv_out, o.plots_dir);
  return 0;
}

int Merge(const MergeOptions& o) {
  std::vector<mission::StudyResult> shards;
  for (const std::string& f : o.inputs) {
    std::ifstream in(f);
    if (!in) throw ValidationError("merge", "cannot read '" + f + "'");
    nlohmann::json j;
    try {
      in >> j;
    } catch (const nlohmann::json::exception& e) {
      throw ValidationError(f, std::string("not JSON: ") + e.what());
    }
    shards.push_back(mission::StudyFromJson(j, f));
  }
  const mission::StudyResult merged = mission::MergeShards(shards, o.allow_incomplete);
  std::optional<Scenario> sc;
  if (!o.scenario.empty()) {
    sc = LoadScenario(o.scenario);
    if (mission::ScenarioFingerprint(*sc) != merged.scenario_fingerprint)
      throw ValidationError("--scenario", "'" + o.scenario + "' is not the scenario the shards ran (fingerprint " +
                                              mission::ScenarioFingerprint(*sc) + " against " +
                                              merged.scenario_fingerprint + ")");
  }
  std::printf("merged %zu shard file(s): %zu dockings\n", o.inputs.size(), merged.records.size());
  Outputs(sc ? &*sc : nullptr, merged, o.json_out, o.csv_out, o.plots_dir);
  return 0;
}

const CommandRegistration kRegistration("study", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("study", "Monte Carlo of closed-loop dockings, policies side by side");
  cmd->add_option("--scenario", opts->scenario, "scenario file")->capture_default_str();
  cmd->add_option("--trials", opts->trials, "trials per policy (of the whole study)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--policies", opts->policies, "comma-separated policies")->capture_default_str();
  cmd->add_option("--seed", opts->seed, "first trial seed (trial i: seed + i)")->capture_default_str();
  cmd->add_option("--threads", opts->threads, "worker threads")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--max-backups", opts->max_backups, "back-ups before a docking is given up")
      ->capture_default_str()
      ->check(CLI::Range(0, 100));
  cmd->add_option("--shard", opts->shard, "run shard i of n (trials with index mod n = i), e.g. 3/16")
      ->capture_default_str();
  cmd->add_option("--json", opts->json_out, "write the summary and the per-trial records as JSON");
  cmd->add_option("--csv", opts->csv_out, "write one row per docking");
  cmd->add_option("--plots", opts->plots_dir, "write success_time.png, cross_range.png, calibration.png here");

  auto mopts = std::make_shared<MergeOptions>();
  CLI::App* merge = cmd->add_subcommand("merge", "merge shard JSON files into the whole study's result");
  merge->add_option("shards", mopts->inputs, "shard JSON files")->required()->check(CLI::ExistingFile);
  merge->add_option("--json", mopts->json_out, "write the merged study as JSON");
  merge->add_option("--csv", mopts->csv_out, "write one row per docking");
  merge->add_option("--plots", mopts->plots_dir, "write the plots here (needs --scenario)");
  merge->add_option("--scenario", mopts->scenario, "the scenario file, checked against the shards' fingerprint");
  merge->add_flag("--allow-incomplete", mopts->allow_incomplete, "merge even if shards are missing");
  merge->callback([mopts, exit_code] { *exit_code = Merge(*mopts); });

  cmd->callback([cmd, merge, opts, exit_code] {
    if (merge->parsed()) return;
    *exit_code = Run(*opts);
  });
});

}  // namespace
}  // namespace palletdock::apps
