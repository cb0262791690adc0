// The planner node's safety deadline: with a fresh belief the planner's command goes
// out; when the newest belief is older than the deadline, a lost track, or no belief
// yet, the node commands a stop and says why. Mechanism alone (a fake planner), then
// through sockets as the planner node will run it.
#include <gtest/gtest.h>

#include "palletdock/nodes/liveness.h"
#include "palletdock/nodes/node.h"
#include "test_support.h"

namespace palletdock::nodes {
namespace {
namespace v1 = palletdock::v1;
using namespace std::chrono_literals;
using testing::Eventually;
using testing::ValidBelief;

v1::PostureCommand FakePlanner(const Belief& b) {
  v1::PostureCommand c;
  c.set_decision(v1::DECISION_MEASURE);
  c.mutable_posture()->mutable_target()->set_x_m(b.mixture.components[0].gaussian.mean.x() - 1.0);
  c.set_reason("fake planner");
  return c;
}

TEST(BeliefDeadline, StopsWithoutABelief) {
  BeliefDeadline guard({.deadline_s = 0.5}, FakePlanner);
  const v1::PostureCommand c = guard.Tick(1.0);
  EXPECT_EQ(c.decision(), v1::DECISION_STOP);
  EXPECT_EQ(c.reason(), "no belief received yet");
}

TEST(BeliefDeadline, PlansOnAFreshBeliefAndStopsOnAStaleOne) {
  int planner_calls = 0;
  BeliefDeadline guard({.deadline_s = 0.5}, [&](const Belief& b) {
    ++planner_calls;
    return FakePlanner(b);
  });
  guard.OnBelief(ValidBelief(4, 10.0));
  v1::PostureCommand c = guard.Tick(10.5);  // exactly at the deadline: still fresh
  EXPECT_EQ(c.decision(), v1::DECISION_MEASURE);
  EXPECT_EQ(c.belief_sequence(), 4u);
  EXPECT_DOUBLE_EQ(c.posture().target().x_m(), 2.0);
  c = guard.Tick(10.75);
  EXPECT_EQ(c.decision(), v1::DECISION_STOP);
  EXPECT_EQ(c.reason(), "newest belief (sequence 4, time 10 s) is 0.75 s old, more than the deadline 0.5 s");
  EXPECT_EQ(planner_calls, 1);
  // An older belief arriving late does not refresh it.
  guard.OnBelief(ValidBelief(3, 10.6));
  guard.OnBelief(ValidBelief(2, 9.0));
  EXPECT_EQ(guard.Tick(10.8).decision(), v1::DECISION_MEASURE);
  EXPECT_EQ(guard.Tick(10.8).belief_sequence(), 3u);
}

TEST(BeliefDeadline, StopsOnALostTrack) {
  BeliefDeadline guard({.deadline_s = 0.5}, FakePlanner);
  Belief lost;
  lost.sequence = 9;
  lost.time_s = 5.0;
  lost.lost = true;
  lost.lost_reason = "5 frames without the pallet";
  guard.OnBelief(lost);
  const v1::PostureCommand c = guard.Tick(5.1);
  EXPECT_EQ(c.decision(), v1::DECISION_STOP);
  EXPECT_EQ(c.reason(), "belief 9 says the track is lost: 5 frames without the pallet");
}

TEST(BeliefDeadline, RejectsANonPositiveDeadline) {
  EXPECT_THROW(BeliefDeadline({.deadline_s = 0.0}, FakePlanner), ValidationError);
}

TEST(BeliefDeadline, PlannerNodeCommandsAStopWhenBeliefsStopComing) {
  zmq::context_t ctx;
  double now_s = 20.0;
  auto options = [&](const std::string& name) {
    NodeOptions o;
    o.name = name;
    o.security.curve = false;
    o.clock = [&now_s] { return now_s; };
    return o;
  };
  Node estimator(ctx, options("estimator"));
  Publisher<Belief> beliefs = estimator.Advertise<Belief>(streams::Beliefs(), "tcp://127.0.0.1:*");

  // The planner node as the lead will wire it: beliefs in, the guard on a timer, commands out.
  Node planner(ctx, options("planner"));
  BeliefDeadline guard({.deadline_s = 0.3}, FakePlanner);
  Publisher<v1::PostureCommand> commands =
      planner.Advertise<v1::PostureCommand>(streams::PostureCommands(), "tcp://127.0.0.1:*");
  planner.Subscribe<Belief>(streams::Beliefs(), beliefs.endpoint(), [&](const Belief& b) { guard.OnBelief(b); });
  planner.Every(0.05, [&] { commands.Publish(guard.Tick(now_s)); });

  Node vehicle(ctx, options("vehicle"));
  std::vector<v1::PostureCommand> received;
  vehicle.Subscribe<v1::PostureCommand>(streams::PostureCommands(), commands.endpoint(),
                                        [&](const v1::PostureCommand& c) { received.push_back(c); });

  // Beliefs flowing: the vehicle gets the planner's commands.
  ASSERT_TRUE(Eventually(200, [&] {
    now_s += 0.05;
    beliefs.Publish(ValidBelief(1, now_s));
    planner.SpinOnce(5ms);
    vehicle.SpinOnce(5ms);
    return !received.empty() && received.back().decision() == v1::DECISION_MEASURE;
  }));
  // The estimator goes silent: within the deadline a stop, with the reason.
  ASSERT_TRUE(Eventually(200, [&] {
    now_s += 0.05;
    planner.SpinOnce(5ms);
    vehicle.SpinOnce(5ms);
    return received.back().decision() == v1::DECISION_STOP;
  }));
  EXPECT_NE(received.back().reason().find("more than the deadline 0.3 s"), std::string::npos)
      << received.back().reason();
  EXPECT_GE(guard.stops(), 1u);
}

}  // namespace
}  // namespace palletdock::nodes
