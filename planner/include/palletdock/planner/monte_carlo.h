/// @file
/// Monte Carlo of a plan with the models (no rendering), the reference the a-priori
/// prediction is validated against: sampled truth, sampled measurements (random
/// noise per frame, a calibration error drawn once per trial), a Kalman filter on the
/// vehicle, the corrections it makes from its estimate, the execution and odometry
/// errors, the check at the docking point with the planner's own docking rule, and
/// the straight drive in.
#pragma once

#include <cstdint>

#include "palletdock/model/gaussian.h"
#include "palletdock/planner/plan.h"
#include "palletdock/planner/prediction.h"

namespace palletdock::planner {

struct MonteCarloResult {
  std::int64_t samples{0};
  std::int64_t accepted{0};  ///< passed the check (all, without a check)
  std::int64_t failures{0};  ///< accepted and outside the tolerance
  double Failure() const { return accepted > 0 ? static_cast<double>(failures) / accepted : 1.0; }
  double AcceptRate() const { return samples > 0 ? static_cast<double>(accepted) / samples : 0.0; }
};

/// Simulates `spec` `samples` times from `belief` (X_VP, current vehicle frame; the
/// vehicle's filter starts on the most likely component), seeded by `seed`.
MonteCarloResult SimulatePlan(const PlanPredictor& predictor, const GaussianMixture& belief, const PlanSpec& spec,
                              std::int64_t samples, std::uint64_t seed);

}  // namespace palletdock::planner
