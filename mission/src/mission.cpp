#include "palletdock/mission/mission.h"

#include <cmath>
#include <memory>
#include <random>

#include "palletdock/estimator/estimator.h"
#include "palletdock/perception/pipeline.h"
#include "palletdock/planner/policy.h"
#include "loop.h"

namespace palletdock::mission {

const char* ToString(Outcome o) {
  switch (o) {
    case Outcome::kDocked: return "docked";
    case Outcome::kLateral: return "lateral";
    case Outcome::kHeading: return "heading";
    case Outcome::kDepth: return "depth";
    case Outcome::kLostPallet: return "lost_pallet";
    case Outcome::kBackupLimit: return "backup_limit";
    case Outcome::kPlannerError: return "planner_error";
    case Outcome::kStepLimit: return "step_limit";
  }
  return "unknown";
}

MissionResult RunMission(const Scenario& sc, std::uint64_t seed, const MissionOptions& opt) {
  internal::Components c(sc, seed, opt);
  auto& [trial, loop, perception, model, estimator, world] = c;
  auto policy = planner::MakePolicy(opt.policy, world);

  std::uint64_t frame_seq = 0;
  for (int step = 0; step < opt.max_steps; ++step) {
    StepRecord rec = loop.Begin(step, trial.vehicle);
    for (int k = 0; k < rec.frames; ++k) {
      const sim::RenderedFrame f = trial.renderer.Render(rec.true_X_VP, internal::FrameSeed(seed, frame_seq));
      const auto& b = estimator.belief();
      const std::optional<Gaussian3> prior =
          b.mixture.components.empty() ? std::optional<Gaussian3>{} : std::optional<Gaussian3>{b.roi};
      Observation obs = perception.Process(f.image, prior);
      rec.priors.push_back(prior);
      obs.sequence = ++frame_seq;
      obs.time_s = loop.t();
      estimator.Update(obs);
      loop.FrameTaken();
      if (opt.keep_frames) rec.images.push_back(f.image);
      rec.observations.push_back(std::move(obs));
    }
    rec.belief = estimator.belief();
    rec.time_s = loop.t();
    if (rec.belief.lost) {
      if (loop.Reacquire(std::move(rec))) continue;
      break;
    }
    rec.plan = policy->MakePlan(rec.belief.mixture);
    if (!loop.AfterPlan(rec)) break;
    const planner::Decision d = rec.plan.decision;
    rec.drive = trial.vehicle.Drive(internal::DriveTarget(rec.plan));
    if (rec.drive.ok() && d != planner::Decision::kDock)
      estimator.Predict(rec.drive.odometry, rec.drive.odometry_covariance, rec.drive.duration_s);
    if (loop.AfterDrive(std::move(rec), trial.vehicle.TrueRelativePose(trial.X_WP))) break;
    if (loop.OutOfTime()) break;
  }
  return loop.Finish();
}

}  // namespace palletdock::mission
