/// @file
/// The node framework: a node is a thin adapter that gets typed, validated inbound
/// messages and publishes typed outbound ones, so that a module's node is a few lines
/// over its pure library:
///
///     Node node(context, {.name = "planner"});
///     auto& commands = node.Advertise<v1::PostureCommand>(streams::PostureCommands(), "tcp://*:5560");
///     node.Subscribe<Belief>(streams::Beliefs(), "tcp://estimator:5550", [&](const Belief& b) { ... });
///     node.Every(0.05, [&] { commands.Publish(...); });
///     while (running) node.SpinOnce(std::chrono::milliseconds(10));
///
/// T is a model type with a codec (palletdock::Belief, palletdock::Observation,
/// proto::OdometryReading) or a message type (v1::Frame, v1::PostureCommand, ...);
/// proto::Wire<T> maps it to its Envelope body. Everything inbound is validated once,
/// against the node's clock; a rejected message is counted and dropped, never handed on.
/// Each node publishes Heartbeats and can watch its peers' heartbeats.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>
#include <zmq.hpp>

#include "palletdock/nodes/liveness.h"
#include "palletdock/nodes/security.h"
#include "palletdock/nodes/transport.h"

namespace palletdock::nodes {

struct NodeOptions {
  std::string name{};
  SecurityConfig security{};               ///< CURVE on tcp by default
  std::function<double()> clock{};         ///< the docking clock in seconds; empty: steady clock
  bool reject_future_times{true};          ///< validate times against the clock
  proto::Limits limits{};
  double heartbeat_period_s{0.1};
  double heartbeat_timeout_s{0.5};         ///< a peer silent this long is dead

  /// @throws ValidationError naming the field.
  void Validate() const;
};

/// A typed handle on one of the node's publishers.
template <class T>
class Publisher {
 public:
  explicit Publisher(StreamPublisher* publisher) : publisher_(publisher) {}
  void Publish(const T& message) { publisher_->Publish(message); }
  const std::string& endpoint() const { return publisher_->endpoint(); }
  std::uint64_t sent() const { return publisher_->sent(); }

 private:
  StreamPublisher* publisher_;
};

class Node {
 public:
  Node(zmq::context_t& context, NodeOptions options);
  Node(const Node&) = delete;
  Node& operator=(const Node&) = delete;

  /// A publisher of T on `spec`; binds `endpoint` (or connects when bind is false).
  template <class T>
  Publisher<T> Advertise(const StreamSpec& spec, const std::string& endpoint, bool bind = true) {
    publishers_.push_back(std::make_unique<StreamPublisher>(context_, spec, endpoint, bind, options_.security));
    return Publisher<T>(publishers_.back().get());
  }

  /// Calls `handler` for every valid T on `spec` from `endpoint` (connects, or binds).
  template <class T>
  void Subscribe(const StreamSpec& spec, const std::string& endpoint, std::function<void(const T&)> handler,
                 bool bind = false) {
    AddSubscription(spec, endpoint, bind, proto::Wire<T>::kBody,
                    [h = std::move(handler)](const palletdock::v1::Envelope& e) { h(proto::Wire<T>::Take(e)); });
  }

  /// Publishes this node's Heartbeat every heartbeat_period_s on `endpoint`.
  std::string EnableHeartbeat(const std::string& endpoint, bool bind = true);

  /// Watches the heartbeats published at `endpoint`; `on_event` (optional) hears of
  /// every first sighting, recovery and restart.
  void WatchPeers(const std::string& endpoint, std::function<void(const std::string&, PeerEvent)> on_event = {});

  /// Runs `fn` every `period_s` of the node's clock (first run at the first SpinOnce).
  void Every(double period_s, std::function<void()> fn);

  /// Waits up to `timeout` for input, dispatches everything that arrived, runs due
  /// timers; returns the number of messages handed to handlers.
  int SpinOnce(std::chrono::milliseconds timeout);

  double Now() const { return options_.clock(); }
  const std::string& name() const { return options_.name; }
  std::uint64_t incarnation() const { return incarnation_; }
  const HeartbeatMonitor& peers() const { return monitor_; }
  /// Inbound statistics of every subscription, in the order they were added.
  std::vector<InboundStats> inbound_stats() const;
  /// The resolved endpoint of the i-th subscription.
  const std::string& subscription_endpoint(std::size_t i) const { return subscriptions_.at(i).subscriber->endpoint(); }

 private:
  struct Subscription {
    std::unique_ptr<StreamSubscriber> subscriber;
    palletdock::v1::Envelope::BodyCase body;
    std::function<void(const palletdock::v1::Envelope&)> dispatch;
  };
  struct Timer {
    double period_s;
    double next_s;
    std::function<void()> fn;
  };

  void AddSubscription(const StreamSpec& spec, const std::string& endpoint, bool bind,
                       palletdock::v1::Envelope::BodyCase body,
                       std::function<void(const palletdock::v1::Envelope&)> dispatch);

  zmq::context_t& context_;
  NodeOptions options_;
  std::uint64_t incarnation_;
  HeartbeatMonitor monitor_;
  std::vector<std::unique_ptr<StreamPublisher>> publishers_{};
  std::vector<Subscription> subscriptions_{};
  std::vector<Timer> timers_{};
  std::uint64_t heartbeat_sequence_{0};
};

}  // namespace palletdock::nodes
