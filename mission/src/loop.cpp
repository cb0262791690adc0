#include "loop.h"

#include <cmath>
#include <random>

namespace palletdock::mission::internal {

std::uint64_t Derive(std::uint64_t seed, std::uint64_t tag) {
  std::uint64_t z = seed * 0x9E3779B97F4A7C15ull + tag * 0xBF58476D1CE4E5B9ull + 0x94D049BB133111EBull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

namespace {
Pose2 DrawTruePallet(const Scenario& sc, std::uint64_t seed) {
  std::mt19937_64 rng(Derive(seed, 1));
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Pose2& nominal = sc.initial.nominal_X_VP;
  // Evaluated in this order (x, y, theta) from one stream.
  const double x = nominal.x + sc.initial.half_range.x() * u(rng);
  const double y = nominal.y + sc.initial.half_range.y() * u(rng);
  const double theta = nominal.theta + sc.initial.half_range.z() * u(rng);
  return {x, y, theta};
}
}  // namespace

}  // namespace palletdock::mission::internal

namespace palletdock::mission {

std::uint64_t TrialFrameSeed(std::uint64_t seed, std::uint64_t index) { return internal::Derive(seed, 1000 + index); }

Trial::Trial(const Scenario& sc, std::uint64_t seed)
    : X_WP(internal::DrawTruePallet(sc, seed)),
      scene(sc, internal::Derive(seed, 2)),
      renderer(scene, sim::DrawTrueCamera(sc.camera, sc.sensor_noise, internal::Derive(seed, 3)), sc.render),
      vehicle(sc, Pose2{}, internal::Derive(seed, 4)) {}

}  // namespace palletdock::mission

namespace palletdock::mission::internal {

Loop::Loop(const Scenario& scenario, const MissionOptions& options, Pose2 X_WP)
    : scenario_(scenario), options_(options) {
  r_.X_WP = X_WP;
}

StepRecord Loop::Begin(int step, const sim::Vehicle& vehicle) {
  StepRecord rec;
  rec.step = step;
  rec.true_X_WV = vehicle.TruePose();
  rec.true_X_VP = vehicle.TrueRelativePose(r_.X_WP);
  rec.frames = frames_;
  if (frames_ > 0) ++r_.stops;
  return rec;
}

bool Loop::Reacquire(StepRecord&& rec) {
  rec.time_s = t_;
  // Stop and look again where the vehicle stands: the estimator reinitialises from
  // the next observation with a pose.
  if (++r_.reacquisitions > options_.max_reacquisitions) {
    r_.outcome = Outcome::kLostPallet;
    r_.message = rec.belief.lost_reason;
    r_.steps.push_back(std::move(rec));
    return false;
  }
  rec.plan.reason = "pallet lost (" + rec.belief.lost_reason + "): re-acquire here";
  rec.plan.decision = planner::Decision::kStop;
  frames_ = 1;
  t_ += scenario_.vehicle.stop_overhead_s;
  r_.steps.push_back(std::move(rec));
  return true;
}

bool Loop::AfterPlan(StepRecord& rec) {
  if (first_plan_) r_.first_predicted_failure = rec.plan.predicted_failure;
  first_plan_ = false;
  const planner::Decision d = rec.plan.decision;
  if (d == planner::Decision::kStop || d == planner::Decision::kAbort) {
    r_.outcome = Outcome::kPlannerError;
    r_.message = rec.plan.reason;
    r_.steps.push_back(std::move(rec));
    return false;
  }
  if (d == planner::Decision::kBackUp && ++r_.backups > options_.max_backups) {
    r_.outcome = Outcome::kBackupLimit;
    r_.message = "more than " + std::to_string(options_.max_backups) + " back-ups";
    r_.steps.push_back(std::move(rec));
    return false;
  }
  return true;
}

bool Loop::AfterDrive(StepRecord&& rec, const Pose2& X_VP_after) {
  const planner::Decision d = rec.plan.decision;
  if (rec.drive.ok()) {
    t_ += rec.drive.duration_s + scenario_.vehicle.stop_overhead_s;
    r_.path_m += rec.drive.path_length_m;
  }
  // The frames the plan asks for at the next posture (0: move on without looking,
  // as the straight policy does on its way to the docking point).
  frames_ = d == planner::Decision::kDock ? 0 : rec.plan.next_frames;
  r_.steps.push_back(std::move(rec));
  if (d != planner::Decision::kDock) return false;
  r_.final_error = Inverse(X_VP_after).Vector();
  const Tolerance& tol = scenario_.tolerance;
  if (std::abs(r_.final_error.y()) > tol.y_m) r_.outcome = Outcome::kLateral;
  else if (std::abs(WrapAngle(r_.final_error.z())) > tol.theta_rad) r_.outcome = Outcome::kHeading;
  else if (std::abs(r_.final_error.x()) > tol.x_m) r_.outcome = Outcome::kDepth;
  else r_.outcome = Outcome::kDocked;
  r_.message = r_.Success() ? "inside the tolerance" : std::string("outside the tolerance: ") + ToString(r_.outcome);
  judged_ = true;
  return true;
}

MissionResult Loop::Finish() {
  r_.time_s = t_;
  if (!judged_ && r_.outcome == Outcome::kStepLimit) r_.message = "step or time limit reached";
  return std::move(r_);
}

}  // namespace palletdock::mission::internal
