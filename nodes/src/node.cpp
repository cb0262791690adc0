#include "palletdock/nodes/node.h"

#include <cmath>
#include <thread>

namespace palletdock::nodes {
namespace v1 = palletdock::v1;

void NodeOptions::Validate() const {
  if (name.empty()) throw ValidationError("node.name", "empty");
  if (!std::isfinite(heartbeat_period_s) || heartbeat_period_s <= 0.0)
    throw ValidationError("node.heartbeat_period_s", "must be positive (" + std::to_string(heartbeat_period_s) + ")");
  if (!std::isfinite(heartbeat_timeout_s) || heartbeat_timeout_s <= heartbeat_period_s)
    throw ValidationError("node.heartbeat_timeout_s",
                          "must exceed the period (" + std::to_string(heartbeat_timeout_s) + ")");
  limits.Validate();
  security.Validate();
}

namespace {
NodeOptions WithClock(NodeOptions o) {
  if (!o.clock) {
    const auto start = std::chrono::steady_clock::now();
    o.clock = [start] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(); };
  }
  return o;
}
}  // namespace

Node::Node(zmq::context_t& context, NodeOptions options)
    : context_(context),
      options_(WithClock(std::move(options))),
      incarnation_(NewIncarnation()),
      monitor_(options_.heartbeat_timeout_s) {
  options_.Validate();
}

void Node::AddSubscription(const StreamSpec& spec, const std::string& endpoint, bool bind, v1::Envelope::BodyCase body,
                           std::function<void(const v1::Envelope&)> dispatch) {
  subscriptions_.push_back(
      {std::make_unique<StreamSubscriber>(context_, spec, endpoint, bind, options_.security), body, std::move(dispatch)});
}

std::string Node::EnableHeartbeat(const std::string& endpoint, bool bind) {
  Publisher<v1::Heartbeat> pub = Advertise<v1::Heartbeat>(streams::Heartbeats(), endpoint, bind);
  Every(options_.heartbeat_period_s, [this, pub]() mutable {
    v1::Heartbeat hb;
    hb.set_node(options_.name);
    hb.set_incarnation(incarnation_);
    hb.set_sequence(++heartbeat_sequence_);
    hb.set_time_s(std::max(0.0, Now()));
    hb.set_state(v1::NODE_STATE_RUNNING);
    pub.Publish(hb);
  });
  return pub.endpoint();
}

void Node::WatchPeers(const std::string& endpoint, std::function<void(const std::string&, PeerEvent)> on_event) {
  Subscribe<v1::Heartbeat>(streams::Heartbeats(), endpoint,
                           [this, on_event = std::move(on_event)](const v1::Heartbeat& hb) {
                             if (hb.node() == options_.name && hb.incarnation() == incarnation_) return;
                             const PeerEvent e = monitor_.OnHeartbeat(hb, Now());
                             if (on_event && e != PeerEvent::kAlive) on_event(hb.node(), e);
                           });
}

void Node::Every(double period_s, std::function<void()> fn) {
  if (!std::isfinite(period_s) || period_s <= 0.0)
    throw ValidationError("timer.period_s", "must be positive (" + std::to_string(period_s) + ")");
  timers_.push_back({period_s, -INFINITY, std::move(fn)});
}

int Node::SpinOnce(std::chrono::milliseconds timeout) {
  std::vector<zmq::pollitem_t> items;
  items.reserve(subscriptions_.size());
  for (Subscription& s : subscriptions_) items.push_back({s.subscriber->socket().handle(), 0, ZMQ_POLLIN, 0});
  int handled = 0;
  if (!items.empty()) {
    zmq::poll(items.data(), items.size(), timeout);
  } else if (timeout.count() > 0) {
    std::this_thread::sleep_for(timeout);  // a node with timers only
  }
  proto::ValidationContext context{options_.limits, std::nullopt};
  if (options_.reject_future_times) context.now_s = Now();
  for (std::size_t i = 0; i < subscriptions_.size(); ++i) {
    if (!(items[i].revents & ZMQ_POLLIN)) continue;
    Subscription& s = subscriptions_[i];
    // Drain what is queued now; bounded by the HWM.
    for (int n = 0; n < s.subscriber->spec().hwm + 1; ++n) {
      std::optional<v1::Envelope> e = s.subscriber->Receive(std::chrono::milliseconds(0), context);
      if (!e) {
        if (!(s.subscriber->socket().get(zmq::sockopt::events) & ZMQ_POLLIN)) break;
        continue;  // rejected; more may be waiting
      }
      if (e->body_case() != s.body) continue;
      s.dispatch(*e);
      ++handled;
    }
  }
  const double now = Now();
  for (Timer& t : timers_) {
    if (now >= t.next_s) {
      t.fn();
      t.next_s = (std::isinf(t.next_s) ? now : t.next_s) + t.period_s;
      if (t.next_s < now) t.next_s = now + t.period_s;  // fell behind: do not burst
    }
  }
  return handled;
}

std::vector<InboundStats> Node::inbound_stats() const {
  std::vector<InboundStats> out;
  for (const Subscription& s : subscriptions_) out.push_back(s.subscriber->stats());
  return out;
}

}  // namespace palletdock::nodes
