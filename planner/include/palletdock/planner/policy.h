/// @file
/// Docking policies behind one interface, so they run side by side in one study
/// (BRIEF section 7): `optimised` (the predicted failure probability minimised over
/// measurement postures with NLopt), `paper` (the seed's law), `straight` (one
/// measurement, then straight to the docking point and in) and `reaim` (measure at
/// every smallest step and re-aim at the docking point, as common docking servers do).
/// A policy is called after every measurement (receding horizon) with the current
/// belief and returns the plan and the decision for now.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "palletdock/model/gaussian.h"
#include "palletdock/planner/plan.h"
#include "palletdock/planner/prediction.h"

namespace palletdock::planner {

/// What the optimised policy minimises.
enum class Objective {
  /// Expected time subject to P_fail <= P_r (the scenario's accepted failure
  /// probability); where no plan reaches P_r, the least ln P_fail.
  kTime = 0,
  /// ln P_fail alone (the most reliable plan within K_max stops).
  kFailure = 1,
  /// ln P_fail + lambda * expected time (lambda per second): the trade-off between them.
  kLambda = 2,
};
const char* ToString(Objective o);
/// "time", "failure" or "lambda". @throws ValidationError (field "objective").
Objective ParseObjective(const std::string& name);

struct OptimisedOptions {
  int max_stops{3};                        ///< K_max of the outer search
  std::vector<int> frame_choices{1, 3};    ///< frames per stop tried by the outer search
  int dock_frames{3};                      ///< frames of the check at the docking point
  int max_evaluations_cold{150};           ///< NLopt evaluations per candidate, first plan
  int max_evaluations_warm{60};            ///< per candidate when warm-starting
  /// The NLopt algorithm, by measurement (docs/planner.md, "Algorithm comparison"):
  /// "cobyla" (LN_COBYLA, penalty form), "bobyqa" (LN_BOBYQA, penalty form), "slsqp"
  /// (LD_SLSQP), "mma" (LD_MMA) — these two with forward-difference gradients and
  /// P_fail <= P_r as a true constraint in the time objective — or "mlsl" (G_MLSL_LDS,
  /// a low-discrepancy multistart with LN_COBYLA local searches).
  std::string algorithm{"bobyqa"};
  Objective objective{Objective::kTime};
  double lambda{0.1};                      ///< per second, for Objective::kLambda
  std::uint64_t seed{7};                   ///< nlopt::srand, for reproducible runs
  /// @throws ValidationError naming the field.
  void Validate() const;
};

/// The algorithm names OptimisedOptions::algorithm accepts.
std::vector<std::string> OptimiserAlgorithms();

class Policy {
 public:
  virtual ~Policy() = default;
  virtual std::string Name() const = 0;
  /// The plan from `belief` (X_VP in the current vehicle frame).
  /// @throws ValidationError if the belief is invalid (field named).
  virtual Plan MakePlan(const GaussianMixture& belief) = 0;
  /// Forget any warm start (a new docking begins).
  virtual void Reset() {}
};

/// Names of the policies: optimised, paper, straight, reaim.
std::vector<std::string> PolicyNames();

/// @throws ValidationError (field "policy") for an unknown name.
std::unique_ptr<Policy> MakePolicy(const std::string& name, const WorldModel& world,
                                   const OptimisedOptions& options = {});

}  // namespace palletdock::planner
