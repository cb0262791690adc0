#include "palletdock/planner/plan.h"

namespace palletdock::planner {

const char* ToString(Decision d) {
  switch (d) {
    case Decision::kMeasure: return "measure";
    case Decision::kDock: return "dock";
    case Decision::kBackUp: return "back_up";
    case Decision::kStop: return "stop";
    case Decision::kAbort: return "abort";
  }
  return "unknown";
}

const char* ToString(PlanStatus s) {
  switch (s) {
    case PlanStatus::kOk: return "ok";
    case PlanStatus::kToleranceNotMet: return "tolerance_not_met";
    case PlanStatus::kInvalidBelief: return "invalid_belief";
    case PlanStatus::kInfeasible: return "infeasible";
  }
  return "unknown";
}

}  // namespace palletdock::planner
