// The node framework over real tcp sockets on 127.0.0.1 (security off: these tests are
// about delivery; tests/nodes/security_test.cpp covers CURVE): typed delivery, rejection
// of invalid messages, conflation, and a killed and restarted node being picked up
// again, with its restart seen through its heartbeats.
#include "palletdock/nodes/node.h"

#include <gtest/gtest.h>

#include <limits>

#include "test_support.h"

namespace palletdock::nodes {
namespace {
namespace v1 = palletdock::v1;
using namespace std::chrono_literals;
using testing::Eventually;
using testing::ValidBelief;

// A manual docking clock: the tests move time, so that nothing depends on the wall clock.
struct FakeClock {
  double now_s{10.0};
  std::function<double()> Fn() {
    return [this] { return now_s; };
  }
};

NodeOptions Options(const std::string& name, FakeClock& clock) {
  NodeOptions o;
  o.name = name;
  o.security.curve = false;
  o.clock = clock.Fn();
  o.heartbeat_period_s = 0.1;
  o.heartbeat_timeout_s = 0.5;
  return o;
}

TEST(Node, SubscriberGetsTypedValidatedBeliefs) {
  zmq::context_t ctx;
  FakeClock clock;
  Node estimator(ctx, Options("estimator", clock));
  Publisher<Belief> beliefs = estimator.Advertise<Belief>(streams::Beliefs(), "tcp://127.0.0.1:*");
  Node planner(ctx, Options("planner", clock));
  std::vector<Belief> got;
  planner.Subscribe<Belief>(streams::Beliefs(), beliefs.endpoint(), [&](const Belief& b) { got.push_back(b); });
  // Slow joiner: publish until the subscription has reached the publisher.
  std::uint64_t seq = 0;
  ASSERT_TRUE(Eventually(100, [&] {
    beliefs.Publish(ValidBelief(++seq, 9.9));
    planner.SpinOnce(10ms);
    return !got.empty();
  }));
  EXPECT_EQ(got.back().mixture.components.size(), 2u);
  EXPECT_EQ(got.back().mixture.components[0].label, "R-M-L");
  EXPECT_EQ(planner.inbound_stats()[0].rejected, 0u);
}

TEST(Node, InvalidMessagesAreCountedAndNeverHandedOn) {
  zmq::context_t ctx;
  FakeClock clock;
  Node estimator(ctx, Options("estimator", clock));
  // Observations are not conflated: every message arrives, in order.
  Publisher<v1::Observation> raw = estimator.Advertise<v1::Observation>(streams::Observations(), "tcp://127.0.0.1:*");
  Node node(ctx, Options("estimator-in", clock));
  std::vector<std::uint64_t> sequences;
  node.Subscribe<Observation>(streams::Observations(), raw.endpoint(),
                              [&](const Observation& o) { sequences.push_back(o.sequence); });
  v1::Observation good;
  good.set_status(v1::OBSERVATION_STATUS_NO_PALLET_IN_VIEW);
  good.set_time_s(9.0);
  ASSERT_TRUE(Eventually(100, [&] {
    raw.Publish(good);
    node.SpinOnce(10ms);
    return !sequences.empty();
  }));
  sequences.clear();
  v1::Observation nan_time = good;
  nan_time.set_time_s(std::numeric_limits<double>::quiet_NaN());
  v1::Observation future = good;
  future.set_time_s(clock.now_s + 60.0);
  v1::Observation bad_status = good;
  bad_status.set_status(static_cast<v1::ObservationStatus>(99));
  const std::uint64_t rejected_before = node.inbound_stats()[0].rejected;
  for (std::uint64_t i = 1; i <= 3; ++i) {
    good.set_sequence(i);
    raw.Publish(good);
    raw.Publish(nan_time);
    raw.Publish(future);
    raw.Publish(bad_status);
  }
  ASSERT_TRUE(Eventually(100, [&] {
    node.SpinOnce(10ms);
    return sequences.size() == 3 && node.inbound_stats()[0].rejected - rejected_before == 9;
  })) << sequences.size() << " " << node.inbound_stats()[0].last_error;
  EXPECT_EQ(sequences, (std::vector<std::uint64_t>{1, 2, 3}));
  EXPECT_NE(node.inbound_stats()[0].last_error.find("observation.status: enum value 99"), std::string::npos);
}

TEST(Node, ConflatedStreamDeliversOnlyTheNewest) {
  zmq::context_t ctx;
  FakeClock clock;
  Node estimator(ctx, Options("estimator", clock));
  Publisher<Belief> beliefs = estimator.Advertise<Belief>(streams::Beliefs(), "tcp://127.0.0.1:*");
  Node planner(ctx, Options("planner", clock));
  std::vector<std::uint64_t> got;
  planner.Subscribe<Belief>(streams::Beliefs(), beliefs.endpoint(), [&](const Belief& b) { got.push_back(b.sequence); });
  ASSERT_TRUE(Eventually(100, [&] {
    beliefs.Publish(ValidBelief(1, 9.0));
    planner.SpinOnce(10ms);
    return !got.empty();
  }));
  got.clear();
  for (std::uint64_t s = 100; s < 150; ++s) beliefs.Publish(ValidBelief(s, 9.5));
  // Let them all arrive before reading: with ZMQ_CONFLATE only the newest stays queued.
  std::this_thread::sleep_for(50ms);
  ASSERT_TRUE(Eventually(20, [&] {
    planner.SpinOnce(10ms);
    return !got.empty() && got.back() == 149;
  }));
  EXPECT_LT(got.size(), 50u) << "conflation dropped the stale beliefs";
}

TEST(Node, RestartedPublisherIsPickedUpAndItsRestartSeen) {
  zmq::context_t ctx;
  FakeClock clock;
  Node planner(ctx, Options("planner", clock));
  std::string belief_endpoint, heartbeat_endpoint;
  std::vector<std::uint64_t> got;
  std::vector<std::string> events;
  std::uint64_t first_incarnation = 0;
  {
    auto estimator = std::make_unique<Node>(ctx, Options("estimator", clock));
    Publisher<Belief> beliefs = estimator->Advertise<Belief>(streams::Beliefs(), "tcp://127.0.0.1:*");
    belief_endpoint = beliefs.endpoint();
    heartbeat_endpoint = estimator->EnableHeartbeat("tcp://127.0.0.1:*");
    first_incarnation = estimator->incarnation();
    planner.Subscribe<Belief>(streams::Beliefs(), belief_endpoint, [&](const Belief& b) { got.push_back(b.sequence); });
    planner.WatchPeers(heartbeat_endpoint,
                       [&](const std::string& node, PeerEvent e) { events.push_back(node + ":" + ToString(e)); });
    ASSERT_TRUE(Eventually(200, [&] {
      clock.now_s += 0.05;
      estimator->SpinOnce(0ms);  // its heartbeat timer
      beliefs.Publish(ValidBelief(1, clock.now_s));
      planner.SpinOnce(10ms);
      return !got.empty() && planner.peers().State("estimator", clock.now_s) == PeerState::kAlive;
    }));
    // Killed: the node and its sockets go away.
  }
  clock.now_s += 1.0;  // silence longer than the 0.5 s heartbeat timeout
  planner.SpinOnce(10ms);
  EXPECT_EQ(planner.peers().State("estimator", clock.now_s), PeerState::kDead);

  // Restarted on the same endpoints: the planner's sockets reconnect by themselves.
  got.clear();
  // libzmq closes a listener asynchronously in its I/O thread: within one process the
  // port may still be held for a moment, so binding is retried (bounded).
  std::unique_ptr<Node> restarted;
  std::optional<Publisher<Belief>> restarted_beliefs;
  ASSERT_TRUE(Eventually(100, [&] {
    try {
      restarted = std::make_unique<Node>(ctx, Options("estimator", clock));
      restarted_beliefs = restarted->Advertise<Belief>(streams::Beliefs(), belief_endpoint);
      restarted->EnableHeartbeat(heartbeat_endpoint);
      return true;
    } catch (const zmq::error_t& e) {
      if (e.num() != EADDRINUSE) throw;
      restarted.reset();
      std::this_thread::sleep_for(10ms);
      return false;
    }
  }));
  Node& estimator = *restarted;
  Publisher<Belief>& beliefs = *restarted_beliefs;
  ASSERT_NE(estimator.incarnation(), first_incarnation);
  ASSERT_TRUE(Eventually(300, [&] {
    clock.now_s += 0.05;
    estimator.SpinOnce(0ms);
    beliefs.Publish(ValidBelief(2, clock.now_s));
    planner.SpinOnce(10ms);
    return !got.empty() && planner.peers().State("estimator", clock.now_s) == PeerState::kAlive;
  }));
  EXPECT_EQ(got.back(), 2u);
  EXPECT_EQ(planner.peers().restarts("estimator"), 1u);
  ASSERT_GE(events.size(), 2u);
  EXPECT_EQ(events.front(), "estimator:first_seen");
  EXPECT_EQ(events.back(), "estimator:restarted");
}

TEST(Node, RestartedSubscriberResumesReceiving) {
  zmq::context_t ctx;
  FakeClock clock;
  Node estimator(ctx, Options("estimator", clock));
  Publisher<Belief> beliefs = estimator.Advertise<Belief>(streams::Beliefs(), "tcp://127.0.0.1:*");
  for (int incarnation = 0; incarnation < 2; ++incarnation) {
    Node planner(ctx, Options("planner", clock));
    std::vector<std::uint64_t> got;
    planner.Subscribe<Belief>(streams::Beliefs(), beliefs.endpoint(), [&](const Belief& b) { got.push_back(b.sequence); });
    const std::uint64_t seq = 10 * (incarnation + 1);
    ASSERT_TRUE(Eventually(100, [&] {
      beliefs.Publish(ValidBelief(seq, 9.0));
      planner.SpinOnce(10ms);
      return !got.empty();
    })) << "incarnation " << incarnation;
    EXPECT_EQ(got.back(), seq);
  }
}

TEST(HeartbeatMonitor, TellsFirstSightingRecoveryAndRestart) {
  HeartbeatMonitor m(0.5);
  v1::Heartbeat hb;
  hb.set_node("estimator");
  hb.set_incarnation(1);
  EXPECT_EQ(m.OnHeartbeat(hb, 0.0), PeerEvent::kFirstSeen);
  EXPECT_EQ(m.OnHeartbeat(hb, 0.4), PeerEvent::kAlive);
  EXPECT_EQ(m.State("estimator", 0.8), PeerState::kAlive);
  EXPECT_EQ(m.State("estimator", 0.95), PeerState::kDead);
  EXPECT_EQ(m.DeadPeers(0.95), std::vector<std::string>{"estimator"});
  EXPECT_EQ(m.OnHeartbeat(hb, 1.0), PeerEvent::kRecovered);
  hb.set_incarnation(2);
  EXPECT_EQ(m.OnHeartbeat(hb, 1.1), PeerEvent::kRestarted);
  EXPECT_EQ(m.restarts("estimator"), 1u);
  EXPECT_EQ(m.State("perception", 1.1), PeerState::kUnknown);
  EXPECT_THROW(HeartbeatMonitor(0.0), ValidationError);
}

}  // namespace
}  // namespace palletdock::nodes
