#include "palletdock/mission/mission.h"

#include <cmath>
#include <memory>
#include <random>

#include "palletdock/estimator/estimator.h"
#include "palletdock/perception/pipeline.h"
#include "palletdock/planner/policy.h"
#include "palletdock/sim/renderer.h"
#include "palletdock/sim/scene.h"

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

namespace {
// Independent streams from one trial seed (splitmix64).
std::uint64_t Derive(std::uint64_t seed, std::uint64_t tag) {
  std::uint64_t z = seed * 0x9E3779B97F4A7C15ull + tag * 0xBF58476D1CE4E5B9ull + 0x94D049BB133111EBull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
}  // namespace

MissionResult RunMission(const Scenario& sc, std::uint64_t seed, const MissionOptions& opt) {
  MissionResult r;
  // The true pallet: uniform within the initial uncertainty of the nominal pose.
  std::mt19937_64 rng(Derive(seed, 1));
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Pose2& nominal = sc.initial.nominal_X_VP;
  r.X_WP = {nominal.x + sc.initial.half_range.x() * u(rng), nominal.y + sc.initial.half_range.y() * u(rng),
            nominal.theta + sc.initial.half_range.z() * u(rng)};

  const sim::Scene scene(sc, Derive(seed, 2));
  const sim::Renderer renderer(scene, sim::DrawTrueCamera(sc.camera, sc.sensor_noise, Derive(seed, 3)), sc.render);
  sim::Vehicle vehicle(sc, Pose2{}, Derive(seed, 4));
  const perception::Perception perception(sc.camera, sc.pallet, sc.sensor_noise);
  const MeasurementModel model = sc.MakeMeasurementModel();
  estimator::Estimator estimator(estimator::EstimatorOptions{}, sc.initial.Prior(), &model, 0.0);
  const planner::WorldModel world(sc);
  auto policy = planner::MakePolicy(opt.policy, world);

  double t = 0.0;
  int frames = 1;  // the first look, where the vehicle starts
  std::uint64_t frame_seq = 0;
  bool first_plan = true;
  for (int step = 0; step < opt.max_steps; ++step) {
    StepRecord rec;
    rec.step = step;
    rec.true_X_WV = vehicle.TruePose();
    rec.true_X_VP = vehicle.TrueRelativePose(r.X_WP);
    rec.frames = frames;
    if (frames > 0) ++r.stops;
    for (int k = 0; k < frames; ++k) {
      const sim::RenderedFrame f = renderer.Render(rec.true_X_VP, Derive(seed, 1000 + frame_seq));
      const auto& b = estimator.belief();
      const std::optional<Gaussian3> prior =
          b.mixture.components.empty() ? std::optional<Gaussian3>{} : std::optional<Gaussian3>{b.roi};
      Observation obs = perception.Process(f.image, prior);
      rec.priors.push_back(prior);
      obs.sequence = ++frame_seq;
      obs.time_s = t;
      estimator.Update(obs);
      t += 1.0 / sc.camera.fps;
      if (opt.keep_frames) rec.images.push_back(f.image);
      rec.observations.push_back(std::move(obs));
    }
    rec.belief = estimator.belief();
    rec.time_s = t;
    if (rec.belief.lost) {
      // Stop and look again where the vehicle stands: the estimator reinitialises
      // from the next observation with a pose.
      if (++r.reacquisitions > opt.max_reacquisitions) {
        r.outcome = Outcome::kLostPallet;
        r.message = rec.belief.lost_reason;
        r.steps.push_back(std::move(rec));
        break;
      }
      rec.plan.reason = "pallet lost (" + rec.belief.lost_reason + "): re-acquire here";
      rec.plan.decision = planner::Decision::kStop;
      frames = 1;
      t += sc.vehicle.stop_overhead_s;
      r.steps.push_back(std::move(rec));
      continue;
    }
    rec.plan = policy->MakePlan(rec.belief.mixture);
    if (first_plan) r.first_predicted_failure = rec.plan.predicted_failure;
    first_plan = false;
    const planner::Decision d = rec.plan.decision;
    if (d == planner::Decision::kStop || d == planner::Decision::kAbort) {
      r.outcome = Outcome::kPlannerError;
      r.message = rec.plan.reason;
      r.steps.push_back(std::move(rec));
      break;
    }
    if (d == planner::Decision::kBackUp && ++r.backups > opt.max_backups) {
      r.outcome = Outcome::kBackupLimit;
      r.message = "more than " + std::to_string(opt.max_backups) + " back-ups";
      r.steps.push_back(std::move(rec));
      break;
    }
    rec.drive = vehicle.Drive(d == planner::Decision::kDock ? Pose2{rec.plan.next_target_V.x, 0.0, 0.0}
                                                             : rec.plan.next_target_V);
    if (rec.drive.ok()) {
      t += rec.drive.duration_s + sc.vehicle.stop_overhead_s;
      r.path_m += rec.drive.path_length_m;
      if (d != planner::Decision::kDock)
        estimator.Predict(rec.drive.odometry, rec.drive.odometry_covariance, rec.drive.duration_s);
    }
    // The frames the plan asks for at the next posture (0: move on without looking,
    // as the straight policy does on its way to the docking point).
    frames = d == planner::Decision::kDock ? 0 : rec.plan.next_frames;
    r.steps.push_back(std::move(rec));
    if (d == planner::Decision::kDock) {
      const Pose2 X_VP = vehicle.TrueRelativePose(r.X_WP);
      r.final_error = Inverse(X_VP).Vector();
      const Tolerance& tol = sc.tolerance;
      if (std::abs(r.final_error.y()) > tol.y_m) r.outcome = Outcome::kLateral;
      else if (std::abs(WrapAngle(r.final_error.z())) > tol.theta_rad) r.outcome = Outcome::kHeading;
      else if (std::abs(r.final_error.x()) > tol.x_m) r.outcome = Outcome::kDepth;
      else r.outcome = Outcome::kDocked;
      r.message = r.Success() ? "inside the tolerance" : std::string("outside the tolerance: ") + ToString(r.outcome);
      r.time_s = t;
      return r;
    }
    if (t > opt.max_time_s) break;
  }
  r.time_s = t;
  if (r.outcome == Outcome::kStepLimit) r.message = "step or time limit reached";
  return r;
}

}  // namespace palletdock::mission
