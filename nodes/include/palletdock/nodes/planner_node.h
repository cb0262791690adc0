/// @file
/// The planner node: a thin adapter over a palletdock::planner::Policy. It keeps the
/// newest Belief from the estimator and, at every Tick(), publishes the PostureCommand
/// for now on the command stream:
///  - a DECISION_STOP with the reason when there is no belief, the newest one is older
///    than the deadline or says the track is lost (BeliefDeadline);
///  - otherwise the command of the policy's plan for the newest belief. The policy runs
///    once per new belief (a belief is new when its (sequence, time_s) differs from the
///    last one planned on); the plan itself goes out on the plan stream;
///  - a belief planned on before gets its command again (a keep-alive with a new
///    sequence and time; the vehicle recognises it by belief_sequence and belief_time_s).
/// Ticks come from a timer (command_period_s) in a service, or from the caller in a
/// lockstep simulation (command_period_s = 0).
///
/// The node also serves plan requests on a ROUTER endpoint (PlanServer: request ids,
/// reply cache, validation): each request is planned from its own belief by a fresh
/// policy, so a request's answer depends on the request alone.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <zmq.hpp>

#include "palletdock/nodes/liveness.h"
#include "palletdock/nodes/node.h"
#include "palletdock/nodes/plan_service.h"
#include "palletdock/planner/policy.h"

namespace palletdock::nodes {

struct PlannerNodeOptions {
  std::string policy{"optimised"};  ///< planner::PolicyNames()
  double deadline_s{0.5};           ///< the newest belief may be at most this old
  double command_period_s{0.05};    ///< Tick period of the service; 0: Tick only when called

  /// @throws ValidationError naming the field (planner.policy, planner.deadline_s, ...).
  void Validate() const;
};

struct PlannerNodeEndpoints {
  std::string beliefs{};       ///< connect: the estimator's Belief stream
  std::string commands{};      ///< bind: the PostureCommand stream
  std::string plans{};         ///< bind: the Plan stream (every plan made); empty: none
  std::string plan_service{};  ///< bind: the ROUTER plan endpoint; empty: none
  std::string heartbeats{};    ///< bind: Heartbeats; empty: none
};

/// Answers one (validated) plan request with a fresh policy: options.policy (empty: the
/// node's), options.accepted_failure_probability (0: the scenario's),
/// options.max_postures (0: the default; for `optimised`, its max_stops).
/// @throws ValidationError naming the field for an unknown policy or an option the
/// planner cannot honour (time_budget_s).
palletdock::v1::Plan AnswerPlanRequest(const planner::WorldModel& world, const std::string& default_policy,
                                       const palletdock::v1::PlanRequest& request);

class PlannerNode {
 public:
  /// `world` must outlive the node. A secured plan endpoint needs a ZapHandler running
  /// in `context` (as every secured server socket).
  PlannerNode(zmq::context_t& context, NodeOptions options, PlannerNodeOptions planner_options,
              const PlannerNodeEndpoints& endpoints, const planner::WorldModel& world,
              PlanServerOptions server_options = {});

  /// Publishes the command for now (see the file comment) and returns it.
  palletdock::v1::PostureCommand Tick();

  /// Waits up to `timeout` for input (beliefs, plan requests), handles it and runs due
  /// timers; returns the number of messages handled.
  int SpinOnce(std::chrono::milliseconds timeout);

  Node& node() { return node_; }
  std::uint64_t beliefs() const { return beliefs_; }
  /// (sequence, time_s) of the newest belief received (none yet: nullopt).
  const std::optional<std::pair<std::uint64_t, double>>& belief_id() const { return belief_id_; }
  std::uint64_t plans_made() const { return plans_made_; }
  std::uint64_t stops() const { return deadline_.stops(); }
  /// The command published last (an empty command before the first Tick).
  const palletdock::v1::PostureCommand& last_command() const { return published_; }
  /// The newest plan the policy made (none yet: nullopt).
  const std::optional<planner::Plan>& last_plan() const { return last_plan_; }
  const PlanServer* plan_server() const { return server_ ? &*server_ : nullptr; }

 private:
  palletdock::v1::PostureCommand CommandFor(const Belief& belief);

  const planner::WorldModel& world_;
  PlannerNodeOptions options_;
  Node node_;
  std::unique_ptr<planner::Policy> policy_;
  BeliefDeadline deadline_;
  std::optional<Publisher<palletdock::v1::PostureCommand>> commands_{};
  std::optional<Publisher<palletdock::v1::Plan>> plans_{};
  std::optional<PlanServer> server_{};
  std::optional<std::pair<std::uint64_t, double>> belief_id_{};
  std::optional<std::pair<std::uint64_t, double>> planned_on_{};  ///< (sequence, time_s) of the last belief planned on
  palletdock::v1::PostureCommand last_command_{};  ///< of the last plan
  palletdock::v1::PostureCommand published_{};
  std::optional<planner::Plan> last_plan_{};
  std::uint64_t beliefs_{0};
  std::uint64_t plans_made_{0};
};

}  // namespace palletdock::nodes
