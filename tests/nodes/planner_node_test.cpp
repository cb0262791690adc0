// The planner node over inproc: a belief in, a command (and plan) out; a stale or lost
// belief gives a stop; plan requests are answered from their own belief.
#include "palletdock/nodes/planner_node.h"

#include <gtest/gtest.h>

#include "test_support.h"

namespace palletdock::nodes {
namespace {
namespace v1 = palletdock::v1;
using namespace std::chrono_literals;

struct Fixture {
  Scenario sc = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json");
  planner::WorldModel world{sc};
  zmq::context_t context{1};
  double now_s = 10.0;
  NodeOptions Options(const char* name) {
    NodeOptions o;
    o.name = name;
    o.clock = [this] { return now_s; };
    return o;
  }
};

Belief NearBelief(double time_s, std::uint64_t sequence) {
  Belief b;
  b.sequence = sequence;
  b.time_s = time_s;
  b.mixture.components.push_back(
      {1.0, {Eigen::Vector3d(3.0, 0.05, 0.1), Eigen::Vector3d(0.0025, 0.0025, 0.0025).asDiagonal()}, "R-M-L"});
  b.roi = b.mixture.MomentMatched();
  return b;
}

TEST(PlannerNode, PlansOnAFreshBeliefOnceAndStopsWhenItIsStaleOrLost) {
  Fixture f;
  PlannerNodeOptions po;
  po.policy = "paper";
  po.deadline_s = 0.5;
  po.command_period_s = 0.0;
  // The publisher binds first: an inproc SUB connecting before the bind would lose its
  // conflated subscription (docs/protocol.md, "The nodes").
  Node estimator(f.context, f.Options("estimator"));
  auto beliefs = estimator.Advertise<Belief>(streams::Beliefs(), "inproc://b");
  PlannerNode planner(f.context, f.Options("planner"), po, {"inproc://b", "inproc://c", "", "", ""}, f.world);

  // No belief yet: stop, and say so.
  v1::PostureCommand c = planner.Tick();
  EXPECT_EQ(c.decision(), v1::DECISION_STOP);
  EXPECT_EQ(c.reason(), "no belief received yet");

  ASSERT_TRUE(testing::Eventually(200, [&] {
    beliefs.Publish(NearBelief(9.9, 1));
    planner.SpinOnce(5ms);
    return planner.beliefs() > 0;
  }));
  c = planner.Tick();
  EXPECT_NE(c.decision(), v1::DECISION_STOP) << c.reason();
  EXPECT_EQ(c.belief_sequence(), 1u);
  EXPECT_EQ(c.belief_time_s(), 9.9);
  EXPECT_EQ(planner.plans_made(), 1u);
  // The same belief again: the same command, no new plan.
  const v1::PostureCommand again = planner.Tick();
  EXPECT_EQ(planner.plans_made(), 1u);
  EXPECT_EQ(again.decision(), c.decision());
  EXPECT_GT(again.sequence(), c.sequence());

  // 0.6 s later without a new belief: older than the 0.5 s deadline.
  f.now_s = 10.5;
  c = planner.Tick();
  EXPECT_EQ(c.decision(), v1::DECISION_STOP);
  EXPECT_NE(c.reason().find("more than the deadline 0.5 s"), std::string::npos) << c.reason();

  Belief lost;
  lost.sequence = 2;
  lost.time_s = 10.5;
  lost.lost = true;
  lost.lost_reason = "5 frames without the pallet";
  const std::uint64_t before = planner.beliefs();
  ASSERT_TRUE(testing::Eventually(200, [&] {
    beliefs.Publish(lost);
    planner.SpinOnce(5ms);
    return planner.beliefs() > before;
  }));
  c = planner.Tick();
  EXPECT_EQ(c.decision(), v1::DECISION_STOP);
  EXPECT_NE(c.reason().find("5 frames without the pallet"), std::string::npos) << c.reason();
  EXPECT_EQ(planner.plans_made(), 1u);
}

TEST(PlannerNode, AnswersPlanRequestsAndNamesTheFieldOfAnOptionItCannotHonour) {
  Fixture f;
  v1::PlanRequest q;
  *q.mutable_belief() = proto::ToProto(NearBelief(1.0, 1));
  q.set_request_id(5);
  const v1::Plan plan = AnswerPlanRequest(f.world, "paper", q);
  EXPECT_EQ(plan.error_code(), v1::ERROR_CODE_OK);
  EXPECT_EQ(plan.policy(), "paper");
  q.mutable_options()->set_policy("fastest");
  try {
    AnswerPlanRequest(f.world, "paper", q);
    ADD_FAILURE() << "an unknown policy was accepted";
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), "plan_request.options.policy");
  }
  q.mutable_options()->set_policy("");
  q.mutable_options()->set_time_budget_s(0.01);
  try {
    AnswerPlanRequest(f.world, "paper", q);
    ADD_FAILURE() << "a time budget was accepted";
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), "plan_request.options.time_budget_s");
  }
}

}  // namespace
}  // namespace palletdock::nodes
