#include "palletdock/nodes/planner_node.h"

#include <algorithm>
#include <cmath>

#include "palletdock/nodes/plan_codec.h"

namespace palletdock::nodes {
namespace v1 = palletdock::v1;

void PlannerNodeOptions::Validate() const {
  const std::vector<std::string> names = planner::PolicyNames();
  if (std::find(names.begin(), names.end(), policy) == names.end())
    throw ValidationError("planner.policy", "unknown policy \"" + policy + "\" (optimised, paper, straight, reaim)");
  if (!std::isfinite(deadline_s) || deadline_s <= 0.0)
    throw ValidationError("planner.deadline_s", "must be positive and finite (" + FormatNumber(deadline_s) + ")");
  if (!std::isfinite(command_period_s) || command_period_s < 0.0)
    throw ValidationError("planner.command_period_s", "must be >= 0 (" + FormatNumber(command_period_s) + ")");
}

v1::Plan AnswerPlanRequest(const planner::WorldModel& world, const std::string& default_policy,
                           const v1::PlanRequest& request) {
  const v1::PlanOptions& o = request.options();
  if (o.time_budget_s() != 0.0)
    throw ValidationError("plan_request.options.time_budget_s",
                          "not supported by this planner (" + FormatNumber(o.time_budget_s()) + "); send 0");
  const std::string name = o.policy().empty() ? default_policy : o.policy();
  planner::OptimisedOptions optimised;
  if (o.max_postures() != 0) optimised.max_stops = static_cast<int>(o.max_postures());
  std::optional<planner::WorldModel> custom;
  const planner::WorldModel* w = &world;
  if (o.accepted_failure_probability() != 0.0) {
    Scenario sc = world.scenario;
    sc.accepted_failure_probability = o.accepted_failure_probability();
    custom.emplace(sc);
    w = &*custom;
  }
  std::unique_ptr<planner::Policy> policy;
  try {
    policy = planner::MakePolicy(name, *w, optimised);
  } catch (const ValidationError& error) {
    throw ValidationError("plan_request.options.policy", "\"" + name + "\": " + error.what());
  }
  const Belief belief = proto::FromProto(request.belief());
  if (belief.mixture.components.empty())
    throw ValidationError("plan_request.belief.components", "empty (the track is lost: nothing to plan from)");
  return PlanToProto(policy->MakePlan(belief.mixture));
}

PlannerNode::PlannerNode(zmq::context_t& context, NodeOptions options, PlannerNodeOptions planner_options,
                         const PlannerNodeEndpoints& e, const planner::WorldModel& world,
                         PlanServerOptions server_options)
    : world_(world),
      options_((planner_options.Validate(), std::move(planner_options))),
      node_(context, options),
      policy_(planner::MakePolicy(options_.policy, world_)),
      deadline_({options_.deadline_s}, [this](const Belief& b) { return CommandFor(b); }) {
  commands_.emplace(node_.Advertise<v1::PostureCommand>(streams::PostureCommands(), e.commands));
  if (!e.plans.empty()) plans_.emplace(node_.Advertise<v1::Plan>(streams::Plans(), e.plans));
  if (!e.heartbeats.empty()) node_.EnableHeartbeat(e.heartbeats);
  node_.Subscribe<Belief>(streams::Beliefs(), e.beliefs, [this](const Belief& b) {
    ++beliefs_;
    belief_id_ = std::make_pair(b.sequence, b.time_s);
    deadline_.OnBelief(b);
  });
  if (!e.plan_service.empty()) {
    if (!server_options.clock) server_options.clock = [this] { return node_.Now(); };
    server_.emplace(
        context, e.plan_service,
        [this](const v1::PlanRequest& q) { return AnswerPlanRequest(world_, options_.policy, q); },
        std::move(server_options), options.security);
  }
  if (options_.command_period_s > 0.0) node_.Every(options_.command_period_s, [this] { Tick(); });
}

v1::PostureCommand PlannerNode::CommandFor(const Belief& b) {
  const std::pair<std::uint64_t, double> id{b.sequence, b.time_s};
  if (planned_on_ && *planned_on_ == id) return last_command_;
  planner::Plan plan;
  try {
    plan = policy_->MakePlan(b.mixture);
  } catch (const ValidationError& error) {
    plan = {};
    plan.status = planner::PlanStatus::kInvalidBelief;
    plan.decision = planner::Decision::kStop;
    plan.reason = std::string("belief rejected by the planner: ") + error.what();
  }
  ++plans_made_;
  planned_on_ = id;
  if (plans_) plans_->Publish(PlanToProto(plan));
  last_command_ = CommandFromPlan(plan);
  last_plan_ = std::move(plan);
  return last_command_;
}

v1::PostureCommand PlannerNode::Tick() {
  published_ = deadline_.Tick(node_.Now());
  commands_->Publish(published_);
  return published_;
}

int PlannerNode::SpinOnce(std::chrono::milliseconds timeout) {
  if (!server_) return node_.SpinOnce(timeout);
  // Two inputs: the node's subscriptions and the plan endpoint, each polled in turn
  // with a short wait until one of them had something or the timeout is over.
  const auto end = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    int n = node_.SpinOnce(std::chrono::milliseconds(0));
    while (server_->ServeOnce(std::chrono::milliseconds(n > 0 ? 0 : 1))) ++n;
    if (n > 0 || std::chrono::steady_clock::now() >= end) return n;
  }
}

}  // namespace palletdock::nodes
