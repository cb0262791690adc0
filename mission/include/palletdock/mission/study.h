/// @file
/// The posture-selection study (issue 8): Monte Carlo of closed-loop dockings
/// (RunMission), every policy on the same trial seeds, aggregated per policy: the
/// success rate with its 95 % Wilson interval, failures by cause, mean stops,
/// back-ups, path length, time, and the mean predicted failure against the observed
/// rate. A study can be split into shards (trial i belongs to shard i mod n and is
/// seeded seed + i whatever the shard), and the shards merged into exactly the
/// single run's result: every shard keeps its per-trial records, and the summary is
/// always computed from the records in trial order. Also: the study's plots, drawn
/// with OpenCV.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "palletdock/mission/mission.h"
#include "palletdock/model/scenario.h"

namespace palletdock::mission {

/// The Wilson score interval of a binomial proportion k / n at normal quantile z
/// (1.96: 95 %); [0, 1] when n = 0.
std::array<double, 2> WilsonInterval(int successes, int trials, double z = 1.96);

/// A fingerprint of a scenario: FNV-1a (64 bit) of ScenarioToJson, as 16 hex digits.
/// Two shards are of the same study only if their fingerprints agree.
std::string ScenarioFingerprint(const Scenario& scenario);

struct StudyOptions {
  std::vector<std::string> policies{"optimised", "paper", "straight", "reaim"};
  int trials{100};          ///< per policy, over all shards
  std::uint64_t seed{1};    ///< trial i is seeded seed + i
  int shard_index{0};       ///< this run holds the trials i with i mod shard_count == shard_index
  int shard_count{1};
  int threads{1};
  MissionOptions mission{};  ///< its policy is set per trial

  /// @throws ValidationError naming the field (no policy, a duplicate or empty policy
  /// name, trials < 1, shard_count < 1, shard_index outside [0, shard_count), threads < 1).
  void Validate() const;
};

/// Parses "i/n" (e.g. "3/16") into shard_index and shard_count.
/// @throws ValidationError naming `field` if the text is not two integers 0 <= i < n.
void ParseShard(const std::string& text, StudyOptions* options, const std::string& field = "shard");

/// The trial indices of a shard: i in [0, trials) with i mod count == index, ascending.
std::vector<int> ShardTrials(int trials, int index, int count);

/// What a study keeps of one docking.
struct TrialRecord {
  int trial{0};                 ///< global index; seed = study seed + trial
  std::string policy{};
  Outcome outcome{Outcome::kStepLimit};
  Eigen::Vector3d final_error{Eigen::Vector3d::Zero()};
  int stops{0};
  int backups{0};
  int reacquisitions{0};
  double time_s{0.0};
  double path_m{0.0};
  double first_predicted_failure{1.0};
};

struct PolicySummary {
  std::string name{};
  int trials{0};
  int successes{0};
  double failure_rate{0.0};
  std::array<double, 2> success_interval95{};  ///< Wilson
  double failure_upper95{1.0};                 ///< 1 - lower end of the success interval
  double mean_time_s{0.0};
  double mean_path_m{0.0};
  double mean_stops{0.0};
  int backups{0};            ///< total over the trials
  double mean_backups{0.0};
  double mean_predicted_failure{0.0};  ///< mean of the first plan's predicted P_fail
  std::map<std::string, int> failures_by_cause{};  ///< every failure outcome, zeros included
};

/// A study run, a shard of one, or shards merged.
struct StudyResult {
  std::string scenario_name{};
  std::string scenario_fingerprint{};
  std::vector<std::string> policies{};
  int trials{0};             ///< per policy, of the whole study
  std::uint64_t seed{1};
  int shard_count{1};
  std::vector<int> shards{};  ///< the shard indices held (all of them once merged)
  MissionOptions mission{};   ///< the limits the trials ran with (policy unused)
  std::vector<TrialRecord> records{};  ///< ascending trial, then policy order

  /// True when every trial of the study is present.
  bool Complete() const { return static_cast<int>(shards.size()) == shard_count; }
};

/// Called after each docking with (done, total) of this run.
using StudyProgress = std::function<void(int done, int total)>;

/// Runs options' shard of the study: for each trial of the shard and each policy,
/// RunMission(scenario, seed + trial, mission with that policy), on options.threads
/// threads. The records do not depend on the thread count.
/// @throws ValidationError if the options, the scenario or a policy name is invalid.
StudyResult RunStudy(const Scenario& scenario, const StudyOptions& options, const StudyProgress& progress = {});

/// The per-policy summary, in the study's policy order, summing the records in trial
/// order (so merged shards give bit-identical figures).
std::vector<PolicySummary> Summarise(const StudyResult& result);

/// The study as JSON: `scenario`, `scenario_fingerprint`, `trials`, `seed`,
/// `shard_count`, `shards`, `mission` (its limits), `policies[]` with `name, trials,
/// successes, failure_rate, success_interval95, failure_upper95, mean_time_s,
/// mean_path_m, mean_stops, backups, mean_backups, mean_predicted_failure,
/// failures_by_cause`, and `records[]` (one per docking, what merging needs).
nlohmann::json StudyToJson(const StudyResult& result);

/// Reads what StudyToJson wrote (only the study's identity and the records; the
/// summary is recomputed).
/// @throws ValidationError naming `origin` and the field if something is missing or malformed.
StudyResult StudyFromJson(const nlohmann::json& json, const std::string& origin);

/// Merges shards of one study into one result. Refuses (ValidationError naming the
/// field and both values) shards of different scenarios, seeds, trial counts, policy
/// lists, shard counts or mission limits, a shard given twice, and, unless
/// `allow_incomplete`, a set that lacks a shard (the message lists the missing ones).
StudyResult MergeShards(const std::vector<StudyResult>& shards, bool allow_incomplete = false);

/// One row per docking: trial, seed, policy, outcome, final error, stops, back-ups,
/// re-acquisitions, time, path, first predicted failure.
std::string StudyCsv(const StudyResult& result);

/// The table printed by `palletdock study`.
std::string StudyTable(const StudyResult& result);

/// Success rate with the Wilson 95 % bars (left) and mean time (right), per policy.
cv::Mat PlotSuccessAndTime(const std::vector<PolicySummary>& summary);

/// The seed's Fig. 7: the cross-range standard deviation at the docking point after
/// driving there on one frame's estimate (DockingPointCovariance of the measurement
/// model's covariance, calibration term included), and after the straight drive into
/// the pallet, against the measurement distance (pallet on the vehicle's axis).
cv::Mat PlotCrossRangeAtDocking(const Scenario& scenario);

/// Calibration: observed failure rate (with its Wilson 95 % bar) against the mean
/// predicted failure per policy, log-log, with the diagonal and the factor-2 band.
cv::Mat PlotCalibration(const std::vector<PolicySummary>& summary);

/// Writes success_time.png, cross_range.png and calibration.png into `directory`
/// (created if missing); returns the paths written.
/// @throws ValidationError if the directory cannot be created or a file not written.
std::vector<std::string> WriteStudyPlots(const Scenario& scenario, const StudyResult& result,
                                         const std::string& directory);

}  // namespace palletdock::mission
