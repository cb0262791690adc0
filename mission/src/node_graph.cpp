#include "palletdock/mission/node_graph.h"

#include <atomic>
#include <functional>
#include <initializer_list>
#include <stdexcept>
#include <vector>
#include <zmq.hpp>

#include "loop.h"
#include "palletdock/estimator/estimator.h"
#include "palletdock/nodes/estimator_node.h"
#include "palletdock/nodes/perception_node.h"
#include "palletdock/nodes/plan_codec.h"
#include "palletdock/nodes/planner_node.h"
#include "palletdock/nodes/sim_vehicle_node.h"

namespace palletdock::mission {
namespace v1 = palletdock::v1;

namespace {

// Spins `nodes` until `done` holds; a message that does not come is an error.
void SpinUntil(std::initializer_list<nodes::Node*> spun, const std::function<bool()>& done, const std::string& what,
               std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (!done()) {
    for (nodes::Node* n : spun) n->SpinOnce(std::chrono::milliseconds(1));
    if (std::chrono::steady_clock::now() > end)
      throw std::runtime_error("node graph: no " + what + " within " + std::to_string(timeout.count()) + " ms");
  }
}

// A graph's endpoints, unique in the process (graphs may run side by side in threads).
std::string Endpoint(const std::string& stream) {
  static std::atomic<std::uint64_t> graphs{0};
  thread_local std::uint64_t id = 0;
  if (stream.empty()) id = ++graphs;
  return "inproc://palletdock.graph" + std::to_string(id) + "." + stream;
}

std::uint64_t Rejected(const nodes::Node& n) {
  std::uint64_t r = 0;
  for (const nodes::InboundStats& s : n.inbound_stats()) r += s.rejected;
  return r;
}

}  // namespace

MissionResult RunMissionOnNodeGraph(const Scenario& sc, std::uint64_t seed, const NodeGraphOptions& opt,
                                    NodeGraphStats* stats) {
  const MissionOptions& mo = opt.mission;
  internal::Components c(sc, seed, mo);
  auto& [trial, loop, perception, model, estimator, world] = c;

  zmq::context_t context(1);
  Endpoint("");  // a new graph id for this thread
  const std::string frames = Endpoint("frames"), observations = Endpoint("observations"),
                    beliefs = Endpoint("beliefs"), odometry = Endpoint("odometry"), commands = Endpoint("commands"),
                    plans = Endpoint("plans");
  auto options = [&loop](const char* name) {
    nodes::NodeOptions o;
    o.name = name;
    o.security.curve = false;  // inproc: the peers share the process
    o.clock = [&loop] { return loop.t(); };
    return o;
  };
  // Construction order: a node binds its outputs and connects to its inputs, and every
  // stream whose subscriber connects before its publisher binds is one without
  // ZMQ_CONFLATE (observations, odometry): an inproc connect before the bind loses a
  // conflated subscription in libzmq 4.3.
  nodes::EstimatorNode filter(context, options("estimator"), {observations, odometry, beliefs, ""}, estimator);
  nodes::PlannerNodeOptions po;
  po.policy = mo.policy;
  po.deadline_s = opt.belief_deadline_s;
  po.command_period_s = 0.0;  // lockstep: ticked by the loop
  nodes::PlannerNode planner(context, options("planner"), po, {beliefs, commands, plans, "", ""}, world);

  nodes::SimVehicleNodeOptions vo;
  vo.fps = sc.camera.fps;
  vo.stop_overhead_s = sc.vehicle.stop_overhead_s;
  nodes::SimVehicleNode vehicle(context, options("vehicle"), vo, {commands, frames, odometry, ""}, trial.renderer,
                                trial.vehicle, trial.X_WP,
                                [seed](std::uint64_t i) { return internal::FrameSeed(seed, i); });
  nodes::PerceptionNode perceiver(context, options("perception"), {frames, beliefs, observations, ""}, perception);
  // The mission's own view of the messages: the beliefs and plans it records.
  nodes::Node monitor(context, options("mission"));
  std::optional<Belief> newest_belief;
  std::optional<planner::Plan> newest_plan;
  std::optional<std::pair<std::uint64_t, double>> monitor_id;
  std::uint64_t monitor_plans = 0;
  monitor.Subscribe<Belief>(nodes::streams::Beliefs(), beliefs, [&](const Belief& b) {
    newest_belief = b;
    monitor_id = std::make_pair(b.sequence, b.time_s);
  });
  std::vector<Observation> observed;
  monitor.Subscribe<Observation>(nodes::streams::Observations(), observations,
                                 [&](const Observation& o) { observed.push_back(o); });
  monitor.Subscribe<v1::Plan>(nodes::streams::Plans(), plans, [&](const v1::Plan& p) {
    newest_plan = nodes::PlanFromProto(p);
    ++monitor_plans;
  });

  // Every subscriber holds the estimator's current belief: the same (sequence, time_s),
  // unique per published belief (an update takes the frame's sequence, a prediction
  // moves the time on).
  const auto belief_everywhere = [&] {
    const std::pair<std::uint64_t, double> id{filter.belief().sequence, filter.belief().time_s};
    return perceiver.belief_id() == id && planner.belief_id() == id && monitor_id == id;
  };
  // First the estimator's initial belief, so that the first frame gets the prior's ROI
  // as in the direct wiring; sent again while a subscription may still be on its way.
  {
    const auto end = std::chrono::steady_clock::now() + opt.message_timeout;
    for (int i = 0; !belief_everywhere(); ++i) {
      if (i % 20 == 0) filter.PublishBelief();
      for (nodes::Node* n : {&perceiver.node(), &planner.node(), &monitor}) n->SpinOnce(std::chrono::milliseconds(1));
      if (std::chrono::steady_clock::now() > end) {
        std::string why;
        for (nodes::Node* n : {&perceiver.node(), &planner.node(), &monitor})
          for (const nodes::InboundStats& s : n->inbound_stats())
            if (s.rejected > 0) why += "; " + n->name() + " rejected: " + s.last_error;
        throw std::runtime_error("node graph: the nodes did not connect" + why);
      }
    }
  }

  std::uint64_t observations_expected = 0;
  for (int step = 0; step < mo.max_steps; ++step) {
    StepRecord rec = loop.Begin(step, trial.vehicle);
    for (int k = 0; k < rec.frames; ++k) {
      rec.priors.push_back(perceiver.prior());
      cv::Mat image = vehicle.TakeFrame(loop.t());
      ++observations_expected;
      SpinUntil({&perceiver.node()}, [&] { return perceiver.observations() >= observations_expected; }, "observation",
                opt.message_timeout);
      const std::uint64_t handled = filter.updates() + filter.rejected();
      SpinUntil({&filter.node()}, [&] { return filter.updates() + filter.rejected() > handled; },
                "observation at the estimator", opt.message_timeout);
      SpinUntil({&perceiver.node(), &planner.node(), &monitor}, belief_everywhere, "belief after a frame",
                opt.message_timeout);
      SpinUntil({&monitor}, [&] { return observed.size() >= observations_expected; }, "observation at the mission",
                opt.message_timeout);
      rec.observations.push_back(observed.back());  // as it travelled: without perception's laser points
      loop.FrameTaken();
      if (mo.keep_frames) rec.images.push_back(std::move(image));
    }
    rec.belief = *newest_belief;
    rec.time_s = loop.t();
    // The planner's command for now: a stop when the belief is lost (or stale), the
    // policy's plan otherwise.
    const std::uint64_t plans_before = planner.plans_made();
    const v1::PostureCommand command = planner.Tick();
    if (rec.belief.lost) {
      if (!loop.Reacquire(std::move(rec))) break;
      // The vehicle stands and looks again (the stop overhead is on the loop's clock).
      SpinUntil({&vehicle.node()}, [&] { return vehicle.commands_received() > vehicle.commands_executed(); },
                "stop command", opt.message_timeout);
      vehicle.Execute(*vehicle.TakeCommand());
      continue;
    }
    if (planner.plans_made() > plans_before) {
      SpinUntil({&monitor}, [&] { return monitor_plans >= planner.plans_made(); }, "plan", opt.message_timeout);
      rec.plan = *newest_plan;
    } else {
      rec.plan = {};
      rec.plan.decision = nodes::DecisionFromProto(command.decision());
      rec.plan.reason = command.reason();
    }
    if (!loop.AfterPlan(rec)) break;
    SpinUntil({&vehicle.node()}, [&] { return vehicle.commands_received() > vehicle.commands_executed(); },
              "posture command", opt.message_timeout);
    const planner::Decision d = rec.plan.decision;
    rec.drive = vehicle.Execute(*vehicle.TakeCommand());
    const bool driven = rec.drive.ok();
    const double duration_s = rec.drive.duration_s;
    if (loop.AfterDrive(std::move(rec), trial.vehicle.TrueRelativePose(trial.X_WP))) break;
    if (driven && d != planner::Decision::kDock) {
      const std::uint64_t predictions = filter.predictions() + filter.rejected();
      vehicle.PublishOdometry(loop.result().steps.back().drive, loop.t(), duration_s);
      SpinUntil({&filter.node()}, [&] { return filter.predictions() + filter.rejected() > predictions; }, "odometry",
                opt.message_timeout);
      SpinUntil({&perceiver.node(), &planner.node(), &monitor}, belief_everywhere, "belief after a motion",
                opt.message_timeout);
    }
    if (loop.OutOfTime()) break;
  }
  if (stats != nullptr) {
    stats->frames = vehicle.frames();
    stats->observations = perceiver.observations();
    stats->beliefs = filter.published();
    stats->commands = vehicle.commands_received();
    stats->plans = monitor_plans;
    stats->odometry = filter.predictions();
    stats->rejected = Rejected(vehicle.node()) + Rejected(perceiver.node()) + Rejected(filter.node()) +
                      Rejected(planner.node()) + Rejected(monitor) + filter.rejected();
  }
  return loop.Finish();
}

}  // namespace palletdock::mission
