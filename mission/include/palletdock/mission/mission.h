/// @file
/// The closed loop (issue 8): simulator frame -> perception -> estimator -> planner ->
/// vehicle controller -> odometry -> ..., until docked, failed or aborted. Success is
/// judged on the truth at the end: the vehicle's pose in the pallet frame against the
/// scenario's tolerance box around the goal. This is the direct-call wiring of the
/// components, used by large studies; mission/node_graph.h wires the same components as
/// ZeroMQ nodes (the demo runs that), with the same results for the same seed.
#pragma once

#include <cstdint>
#include <optional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "palletdock/model/belief.h"
#include "palletdock/model/observation.h"
#include "palletdock/model/scenario.h"
#include "palletdock/planner/plan.h"
#include "palletdock/sim/renderer.h"
#include "palletdock/sim/scene.h"
#include "palletdock/sim/vehicle.h"

namespace palletdock::mission {

enum class Outcome {
  kDocked = 0,        ///< inside the tolerance
  kLateral = 1,       ///< docked, cross-range error outside the tolerance
  kHeading = 2,       ///< docked, heading error outside (cross range inside)
  kDepth = 3,         ///< docked, depth error outside (cross range and heading inside)
  kLostPallet = 4,    ///< the estimator lost the pallet
  kBackupLimit = 5,   ///< more back-ups than allowed
  kPlannerError = 6,  ///< the planner aborted or stopped
  kStepLimit = 7,     ///< more steps or time than allowed
};
const char* ToString(Outcome o);

struct MissionOptions {
  std::string policy{"optimised"};
  int max_steps{40};
  /// Back-ups after failed checks at the docking point before the mission gives up. On
  /// the default scenario about one approach in four fails the check (the arrival at the
  /// docking point is execution-limited), so 4 back-ups aborted about 0.25^5 = 1e-3 of
  /// the dockings, as often as the plans' predicted failures, which take retries as
  /// unlimited; with 8 the limit costs about 0.25^9 = 4e-6 (docs/study.md).
  int max_backups{8};
  /// Times the vehicle may stop and re-acquire the pallet after the estimator lost it
  /// (the estimator reinitialises from the next observation); beyond: lost_pallet.
  int max_reacquisitions{2};
  double max_time_s{600.0};
  bool keep_frames{false};  ///< keep each step's camera frames and perception details
};

/// One step: the frames taken where the vehicle stands, the plan made after them, and
/// the motion that followed.
struct StepRecord {
  int step{0};
  double time_s{0.0};            ///< mission time when the plan was made
  Pose2 true_X_WV{};             ///< true vehicle pose (world = start frame)
  Pose2 true_X_VP{};             ///< true pallet pose, vehicle frame
  Belief belief{};               ///< after this step's frames
  int frames{0};
  std::vector<Observation> observations{};
  planner::Plan plan{};
  sim::DriveResult drive{};      ///< the motion commanded after the plan (if any)
  std::vector<cv::Mat> images{};  ///< when keep_frames
  /// The region-of-interest prior perception got with each frame (none before the
  /// estimator holds a belief).
  std::vector<std::optional<Gaussian3>> priors{};
};

struct MissionResult {
  Outcome outcome{Outcome::kStepLimit};
  std::string message{};
  Eigen::Vector3d final_error{Eigen::Vector3d::Zero()};  ///< vehicle in the pallet frame at the end
  int stops{0};          ///< postures where frames were taken
  int backups{0};
  int reacquisitions{0};
  double time_s{0.0};
  double path_m{0.0};
  double first_predicted_failure{1.0};  ///< the first plan's predicted P_fail
  Pose2 X_WP{};                          ///< the true pallet in the world (start frame)
  std::vector<StepRecord> steps{};
  bool Success() const { return outcome == Outcome::kDocked; }
};

/// The simulated world of trial `seed` as the mission draws it: the true pallet
/// (uniform within the scenario's initial uncertainty of the nominal pose), the scene,
/// the renderer with the trial's true camera, and the vehicle at the origin.
struct Trial {
  Trial(const Scenario& scenario, std::uint64_t seed);
  Pose2 X_WP;
  sim::Scene scene;
  sim::Renderer renderer;
  sim::Vehicle vehicle;
};

/// The noise seed of trial `seed`'s frame number `frame_index` (0, 1, ...).
std::uint64_t TrialFrameSeed(std::uint64_t seed, std::uint64_t frame_index);

/// Runs one docking from the scenario's initial uncertainty, trial `seed`.
/// @throws ValidationError for a bad policy name or options.
MissionResult RunMission(const Scenario& scenario, std::uint64_t seed, const MissionOptions& options);

/// The top view of a docking (the seed's Figs. 8-9): pallet, true and estimated poses,
/// uncertainty ellipses at each stop, the path driven.
cv::Mat DrawTopView(const Scenario& scenario, const MissionResult& result);

}  // namespace palletdock::mission
