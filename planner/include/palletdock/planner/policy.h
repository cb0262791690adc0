/// @file
/// Docking policies behind one interface, so they run side by side in one study
/// (BRIEF section 7): `optimised` (the predicted failure probability minimised over
/// measurement postures with NLopt), `paper` (the seed's law), `straight` (one
/// measurement, then straight to the docking point and in) and `reaim` (measure at
/// every smallest step and re-aim at the docking point, as common docking servers do).
/// A policy is called after every measurement (receding horizon) with the current
/// belief and returns the plan and the decision for now.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "palletdock/model/gaussian.h"
#include "palletdock/planner/plan.h"
#include "palletdock/planner/prediction.h"

namespace palletdock::planner {

struct OptimisedOptions {
  int max_stops{3};                        ///< K_max of the outer search
  std::vector<int> frame_choices{1, 3};    ///< frames per stop tried by the outer search
  int dock_frames{3};                      ///< frames of the check at the docking point
  int max_evaluations_cold{150};           ///< NLopt evaluations per candidate, first plan
  int max_evaluations_warm{60};            ///< per candidate when warm-starting
  std::string algorithm{"cobyla"};         ///< "cobyla" or "bobyqa" (penalty form)
  std::uint64_t seed{7};                   ///< nlopt::srand, for reproducible runs
  /// @throws ValidationError naming the field.
  void Validate() const;
};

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
