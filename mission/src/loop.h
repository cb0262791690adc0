// The closed loop's bookkeeping, shared by the direct-call wiring (mission.cpp) and the
// node graph (node_graph.cpp) so that both run the same mission logic: the trial's
// simulated world, the mission clock, the per-step records, the limits and the verdict.
#pragma once

#include <cstdint>

#include "palletdock/estimator/estimator.h"
#include "palletdock/mission/mission.h"
#include "palletdock/perception/pipeline.h"
#include "palletdock/planner/policy.h"
#include "palletdock/sim/renderer.h"
#include "palletdock/sim/scene.h"
#include "palletdock/sim/vehicle.h"

namespace palletdock::mission::internal {

/// Independent streams from one trial seed (splitmix64).
std::uint64_t Derive(std::uint64_t seed, std::uint64_t tag);

inline std::uint64_t FrameSeed(std::uint64_t seed, std::uint64_t index) { return TrialFrameSeed(seed, index); }
using mission::Trial;

/// Where the vehicle is sent for a plan: the straight drive for kDock, else the target.
inline Pose2 DriveTarget(const planner::Plan& plan) {
  return plan.decision == planner::Decision::kDock ? Pose2{plan.next_target_V.x, 0.0, 0.0} : plan.next_target_V;
}

/// The mission's state between the components: the clock, the frames to take next,
/// the counters and the result.
class Loop {
 public:
  Loop(const Scenario& scenario, const MissionOptions& options, Pose2 X_WP);

  /// A new step's record at the vehicle's true pose; counts a stop if frames are due.
  StepRecord Begin(int step, const sim::Vehicle& vehicle);
  /// The clock after one frame.
  void FrameTaken() { t_ += 1.0 / scenario_.camera.fps; }
  /// The belief after the step's frames is lost: re-acquire where the vehicle stands
  /// (returns true, the record is kept) or give up (false, outcome lost_pallet).
  bool Reacquire(StepRecord&& record);
  /// After the plan: false ends the mission (planner error, back-up limit; the record is
  /// kept), true: drive.
  bool AfterPlan(StepRecord& record);
  /// After the drive: advances the clock, keeps the record; true when the mission is
  /// over (docked and judged on the truth `X_VP_after`).
  bool AfterDrive(StepRecord&& record, const Pose2& X_VP_after);
  /// true when the time limit is passed.
  bool OutOfTime() const { return t_ > options_.max_time_s; }
  /// The result after the last step.
  MissionResult Finish();

  double t() const { return t_; }
  int frames() const { return frames_; }
  MissionResult& result() { return r_; }

 private:
  const Scenario& scenario_;
  MissionOptions options_;
  MissionResult r_{};
  double t_{0.0};
  int frames_{1};  // the first look, where the vehicle starts
  bool first_plan_{true};
  bool judged_{false};
};

/// What both wirings of one docking share (direct calls and the node graph), built the
/// same way so that they run the same components: the trial, the loop's state,
/// perception, the measurement model, the estimator from the scenario's prior, and the
/// planner's world model.
struct Components {
  Components(const Scenario& sc, std::uint64_t seed, const MissionOptions& opt)
      : trial(sc, seed),
        loop(sc, opt, trial.X_WP),
        perception(sc.camera, sc.pallet, sc.sensor_noise),
        model(sc.MakeMeasurementModel()),
        estimator(estimator::EstimatorOptions{}, sc.initial.Prior(), &model, 0.0),
        world(sc) {}
  Trial trial;
  Loop loop;
  const perception::Perception perception;
  const MeasurementModel model;
  estimator::Estimator estimator;
  const planner::WorldModel world;
};

}  // namespace palletdock::mission::internal
