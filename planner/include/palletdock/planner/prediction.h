/// @file
/// A-priori prediction of a plan's outcome (LQG-MP style, BRIEF section 7): before
/// anything moves, propagate every belief component through the planned moves, the
/// measurements at each stop, the corrections the vehicle makes from its estimate,
/// the check at the docking point and the straight drive in, and predict the final
/// error's distribution in the pallet frame, the failure probability and the
/// expected time. docs/planner.md derives the stages.
///
/// State of the prediction, per component: s = [e; d] (6-D Gaussian), e the deviation
/// of the vehicle's true pose from the planned posture (pallet frame), d the error of
/// the vehicle's estimate of X_VP (estimate - truth, vehicle frame).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "palletdock/model/gaussian.h"
#include "palletdock/model/measurement_model.h"
#include "palletdock/model/scenario.h"
#include "palletdock/planner/plan.h"

namespace palletdock::planner {

/// What the planner knows of the world: the scenario and its measurement model.
struct WorldModel {
  explicit WorldModel(const Scenario& s) : scenario(s), measurement(s.MakeMeasurementModel()) {}
  Scenario scenario;
  MeasurementModel measurement;
};

/// A move between two postures (pallet frame) along the shortest Reeds-Shepp path.
struct MoveCost {
  double length_m{0.0};
  double reverse_m{0.0};
  double time_s{0.0};
  int cusps{0};
};
MoveCost MoveBetween(const WorldModel& world, const Pose2& from_P, const Pose2& to_P);

struct PlanPrediction {
  bool feasible{false};
  std::string reason{};              ///< why the plan is infeasible
  double failure{1.0};               ///< per docking: P(fail | docked), retries included
  double log_failure{0.0};           ///< natural log of `failure`, accurate when small
  double accept_probability{1.0};    ///< P(pass the check at the docking point)
  double expected_time_s{0.0};
  double path_length_m{0.0};
  GaussianMixture final_error{};     ///< final pose error (pallet frame), unconditioned
  /// Predicted estimate covariance (vehicle frame) after each stop's measurement.
  std::vector<Eigen::Matrix3d> stop_covariance{};
};

/// What the measurement model says of one posture, everything a prediction needs:
/// the filter's measurement covariance (random / frames + systematic), the random
/// part alone, and the calibration sensitivity that carries the calibration error
/// shared by all stops of a trial.
struct PostureMeasurement {
  bool valid{false};
  std::string reason{};
  Eigen::Matrix3d random{Eigen::Matrix3d::Zero()};
  Eigen::Matrix3d per_posture{Eigen::Matrix3d::Zero()};  ///< the part of random common to a posture's frames
  Eigen::Matrix3d systematic{Eigen::Matrix3d::Zero()};
  Eigen::Matrix<double, 3, 4> sensitivity{Eigen::Matrix<double, 3, 4>::Zero()};
};

/// The last few postures' measurement models, for one optimiser (not shared between
/// threads): successive objective evaluations often move one stop and keep the
/// others, and the frame choices of the outer search share postures.
class MeasurementCache {
 public:
  const PostureMeasurement* Find(const Pose2& X_PV) const;
  void Insert(const Pose2& X_PV, const PostureMeasurement& z);
  std::int64_t hits() const { return hits_; }
  std::int64_t misses() const { return misses_; }

 private:
  static constexpr int kSize = 16;
  Pose2 key_[kSize]{};
  PostureMeasurement value_[kSize]{};
  int used_{0};
  int next_{0};
  mutable std::int64_t hits_{0};
  mutable std::int64_t misses_{0};
};

class PlanPredictor {
 public:
  /// Precomputes what every plan shares: the measurement at the docking point, the
  /// straight drive in from it and the cost of a retry after a failed check.
  /// `min_blocks_in_view`: a stop measures only where the camera sees at least this
  /// many front blocks (3: the association is unambiguous; 2: perception also gives a
  /// pose from two, which a policy that measures wherever it stands relies on).
  explicit PlanPredictor(const WorldModel& world, int min_blocks_in_view = 3);

  /// Predicts `spec` from the current belief (X_VP, current vehicle frame). The vehicle
  /// navigates on the mean of its most likely component; each component is predicted
  /// as the truth with that navigation. Precondition: `belief` is valid. `cache`, if
  /// given, is consulted and filled (its owner's thread only).
  PlanPrediction Predict(const GaussianMixture& belief, const PlanSpec& spec,
                         MeasurementCache* cache = nullptr) const;

  /// The default rule of the check at the docking point: dock when the probability of
  /// failing given the estimate is at most P_r (the accepted dockings then fail at a
  /// rate below P_r, as most pass well inside; docs/planner.md).
  double DockRisk() const { return world_.scenario.accepted_failure_probability; }

  /// The seed's docking rule (PlanSpec::check_sigmas): from the estimate X_VP with
  /// covariance P, the final error of driving straight in (FinalError), cross range
  /// and heading each with `sigmas` of the estimate's current cross-range and heading
  /// standard deviations added, inside the scenario's tolerance.
  bool SigmaRuleAccepts(const Pose2& nav_VP, const Eigen::Matrix3d& P, double sigmas) const;

  /// The probability of failing if the vehicle drives straight in now, from a belief
  /// (X_VP) whose mean is at (or near) the docking point.
  double FailureIfDockingNow(const GaussianMixture& belief) const;

  /// The measurement model at the vehicle posture `X_PV` (pallet frame): range and
  /// view checked, the model evaluated once (the calibration sensitivity is not
  /// computed twice). The docking point's is precomputed.
  PostureMeasurement MeasureAt(const Pose2& X_PV, MeasurementCache* cache = nullptr) const;

  const WorldModel& world() const { return world_; }

 private:
  PostureMeasurement Measure(const Pose2& X_PV) const;

  const WorldModel& world_;
  /// The same model without the calibration term: its Predict gives the random part
  /// without the sensitivity, which Measure computes once and composes itself.
  MeasurementModel random_only_;
  Pose2 dock_{};
  PostureMeasurement dock_measurement_{};
  double retry_base_s_{0.0};  ///< back-up and return, overheads; frames added per plan
  int min_blocks_{3};
};

/// The vehicle's pose in the pallet frame that looks at the pallet's origin from
/// distance `d_m` (along the pallet's -x axis) and lateral offset `y_m`, turned by
/// `dpsi_rad` from the look-at heading.
Pose2 LookingPosture(double d_m, double y_m, double dpsi_rad);

}  // namespace palletdock::planner
