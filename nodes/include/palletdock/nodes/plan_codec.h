/// @file
/// The codec between the planner's Plan (palletdock/planner/plan.h) and the wire's
/// v1::Plan, and the posture command a plan gives the vehicle controller. The
/// conversion is lossless for every field the planner fills, so a plan read from the
/// wire is the plan the planner made (numbers bit for bit).
///
/// Decisions are numbered differently on the wire (DECISION_UNSPECIFIED = 0 is reserved
/// by proto3), so they are mapped by name, never cast.
#pragma once

#include "palletdock/planner/plan.h"
#include "palletdock/proto/codec.h"

namespace palletdock::nodes {

palletdock::v1::Decision DecisionToProto(planner::Decision decision);
/// DECISION_UNSPECIFIED (a message that said nothing) becomes kStop, the safe decision.
planner::Decision DecisionFromProto(palletdock::v1::Decision decision);

/// The wire form of a plan: postures[0] is the planner's next target and frames
/// (next_target_V, next_frames; kind POSTURE_KIND_UNSPECIFIED for kStop and kAbort, which
/// do not move), stops and the spec as planned. error_code is
/// ERROR_CODE_INFEASIBLE for PlanStatus::kInfeasible, ERROR_CODE_INVALID_ARGUMENT for
/// kInvalidBelief (with the reason as error_message), ERROR_CODE_OK otherwise.
palletdock::v1::Plan PlanToProto(const planner::Plan& plan);

/// The planner's plan from a validated v1::Plan (the inverse of PlanToProto).
planner::Plan PlanFromProto(const palletdock::v1::Plan& plan);

/// Where the vehicle is told to drive for `plan`, in the current vehicle frame: the
/// straight drive (x, 0, 0) for kDock, next_target_V otherwise.
Pose2 CommandTarget(const planner::Plan& plan);

/// The posture command for `plan` (decision, the posture with CommandTarget and the
/// frames to take there, the reason). sequence, time_s and belief_sequence are the caller's.
palletdock::v1::PostureCommand CommandFromPlan(const planner::Plan& plan);

}  // namespace palletdock::nodes
