#include "palletdock/nodes/plan_codec.h"

#include <algorithm>

namespace palletdock::nodes {
namespace v1 = palletdock::v1;

v1::Decision DecisionToProto(planner::Decision d) {
  switch (d) {
    case planner::Decision::kMeasure: return v1::DECISION_MEASURE;
    case planner::Decision::kDock: return v1::DECISION_DOCK;
    case planner::Decision::kBackUp: return v1::DECISION_BACK_UP;
    case planner::Decision::kStop: return v1::DECISION_STOP;
    case planner::Decision::kAbort: return v1::DECISION_ABORT;
  }
  return v1::DECISION_STOP;
}

planner::Decision DecisionFromProto(v1::Decision d) {
  switch (d) {
    case v1::DECISION_MEASURE: return planner::Decision::kMeasure;
    case v1::DECISION_DOCK: return planner::Decision::kDock;
    case v1::DECISION_BACK_UP: return planner::Decision::kBackUp;
    case v1::DECISION_ABORT: return planner::Decision::kAbort;
    default: return planner::Decision::kStop;
  }
}

namespace {
v1::PostureKind KindOf(planner::Decision d) {
  switch (d) {
    case planner::Decision::kMeasure: return v1::POSTURE_KIND_MEASURE;
    case planner::Decision::kDock: return v1::POSTURE_KIND_DOCK;
    case planner::Decision::kBackUp: return v1::POSTURE_KIND_BACK_UP;
    default: return v1::POSTURE_KIND_UNSPECIFIED;
  }
}
bool Moves(planner::Decision d) {
  return d == planner::Decision::kMeasure || d == planner::Decision::kDock || d == planner::Decision::kBackUp;
}
}  // namespace

Pose2 CommandTarget(const planner::Plan& p) {
  return p.decision == planner::Decision::kDock ? Pose2{p.next_target_V.x, 0.0, 0.0} : p.next_target_V;
}

v1::Plan PlanToProto(const planner::Plan& p) {
  v1::Plan m;
  v1::Posture* next = m.add_postures();
  *next->mutable_target() = proto::ToProto(p.next_target_V);
  next->set_frames(static_cast<std::uint32_t>(std::max(0, p.next_frames)));
  next->set_kind(KindOf(p.decision));
  m.set_decision(DecisionToProto(p.decision));
  m.set_p_fail(p.predicted_failure);
  m.set_log10_p_fail(p.log10_failure);
  m.set_expected_time_s(p.expected_time_s);
  m.set_reason(p.reason);
  m.set_status(static_cast<v1::PlanStatus>(static_cast<int>(p.status)));
  m.set_policy(p.policy);
  m.set_accept_probability(p.accept_probability);
  m.set_path_length_m(p.path_length_m);
  for (const planner::Stop& s : p.spec.stops) {
    v1::PlannedStop* ms = m.add_stops();
    *ms->mutable_vehicle_in_pallet() = proto::ToProto(s.X_PV);
    ms->set_frames(static_cast<std::uint32_t>(std::max(0, s.frames)));
  }
  m.set_check_at_dock(p.spec.check_at_dock);
  m.set_dock_frames(static_cast<std::uint32_t>(std::max(0, p.spec.dock_frames)));
  m.set_dock_risk(p.spec.dock_risk);
  m.set_check_sigmas(p.spec.check_sigmas);
  m.set_evaluations(static_cast<std::uint32_t>(std::max(0, p.evaluations)));
  switch (p.status) {
    case planner::PlanStatus::kInfeasible:
      m.set_error_code(v1::ERROR_CODE_INFEASIBLE);
      m.set_error_message(p.reason);
      break;
    case planner::PlanStatus::kInvalidBelief:
      m.set_error_code(v1::ERROR_CODE_INVALID_ARGUMENT);
      m.set_error_message(p.reason);
      break;
    default: m.set_error_code(v1::ERROR_CODE_OK);
  }
  return m;
}

planner::Plan PlanFromProto(const v1::Plan& m) {
  planner::Plan p;
  p.status = static_cast<planner::PlanStatus>(static_cast<int>(m.status()));
  p.decision = DecisionFromProto(m.decision());
  for (const v1::PlannedStop& s : m.stops())
    p.spec.stops.push_back({proto::FromProto(s.vehicle_in_pallet()), static_cast<int>(s.frames())});
  p.spec.check_at_dock = m.check_at_dock();
  p.spec.dock_frames = static_cast<int>(m.dock_frames());
  p.spec.dock_risk = m.dock_risk();
  p.spec.check_sigmas = m.check_sigmas();
  if (m.postures_size() > 0) {
    p.next_target_V = proto::FromProto(m.postures(0).target());
    p.next_frames = static_cast<int>(m.postures(0).frames());
  }
  p.predicted_failure = m.p_fail();
  p.log10_failure = m.log10_p_fail();
  p.accept_probability = m.accept_probability();
  p.expected_time_s = m.expected_time_s();
  p.path_length_m = m.path_length_m();
  p.policy = m.policy();
  p.reason = m.reason();
  p.evaluations = static_cast<int>(m.evaluations());
  return p;
}

v1::PostureCommand CommandFromPlan(const planner::Plan& p) {
  v1::PostureCommand c;
  c.set_decision(DecisionToProto(p.decision));
  if (Moves(p.decision)) {
    v1::Posture* posture = c.mutable_posture();
    *posture->mutable_target() = proto::ToProto(CommandTarget(p));
    posture->set_frames(static_cast<std::uint32_t>(p.decision == planner::Decision::kDock ? 0 : std::max(0, p.next_frames)));
    posture->set_kind(KindOf(p.decision));
  }
  c.set_reason(p.reason);
  return c;
}

}  // namespace palletdock::nodes
