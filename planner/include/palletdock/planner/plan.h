/// @file
/// What the planner says: the measurement postures it chose (where to stop, look and
/// correct), the decision for now (dock / measure / back up / stop), the predicted
/// failure probability and the expected time. Postures are the vehicle's pose in the
/// pallet frame P (x into the pallet, so postures in front of it have x < 0); the
/// next command is also given in the current vehicle frame, ready for the vehicle
/// controller.
#pragma once

#include <string>
#include <vector>

#include "palletdock/model/se2.h"

namespace palletdock::planner {

enum class Decision {
  kMeasure = 0,  ///< drive to the next posture and take frames there
  kDock = 1,     ///< drive straight in now
  kBackUp = 2,   ///< drive back to a posture from which the tolerance is reachable
  kStop = 3,     ///< do not move (stale or bad belief); the reason says why
  kAbort = 4,    ///< no plan reaches the tolerance and none can be found by backing up
};
const char* ToString(Decision d);

enum class PlanStatus {
  kOk = 0,              ///< the plan meets the accepted failure probability
  kToleranceNotMet = 1, ///< best plan found, but its predicted failure exceeds P_r
  kInvalidBelief = 2,   ///< the belief was rejected (reason says which field)
  kInfeasible = 3,      ///< no feasible plan at all
};
const char* ToString(PlanStatus s);

/// One stop of a plan: the vehicle's pose in the pallet frame and the frames taken.
struct Stop {
  Pose2 X_PV{};
  int frames{1};
};

/// The plan's shape, the planner's decision variables.
struct PlanSpec {
  std::vector<Stop> stops{};  ///< measurement postures before the docking point, in order
  bool check_at_dock{true};   ///< measure at the docking point and back up if it is not good enough
  int dock_frames{1};         ///< frames taken at the docking point when checking
  /// The check's rule: dock when the failure probability given the estimate is at most
  /// this; otherwise back up. 0: the predictor's default (PlanPredictor::DockRisk).
  double dock_risk{0.0};
  /// > 0: the check is the seed's rule instead (SigmaRuleAccepts): dock when the
  /// estimated final cross range and heading, each plus this many of the estimate's own
  /// standard deviations, are inside the tolerance; the final drive's execution error
  /// is not counted. dock_risk is then unused.
  double check_sigmas{0.0};
};

struct Plan {
  PlanStatus status{PlanStatus::kInfeasible};
  Decision decision{Decision::kStop};
  PlanSpec spec{};
  /// The next posture command in the current vehicle frame (target pose X_VT) and the
  /// frames to take there; for kDock the straight drive (x = distance, y = theta = 0).
  Pose2 next_target_V{};
  int next_frames{0};
  double predicted_failure{1.0};    ///< per docking (after any back-up retries)
  double log10_failure{0.0};
  double accept_probability{1.0};   ///< of passing the check at the docking point
  double expected_time_s{0.0};
  double path_length_m{0.0};
  std::string policy{};
  std::string reason{};
  int evaluations{0};  ///< plan predictions the policy made for this plan (optimiser cost)
};

}  // namespace palletdock::planner
