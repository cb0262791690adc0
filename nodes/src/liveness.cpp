#include "palletdock/nodes/liveness.h"

#include <cmath>
#include <random>
#include <sstream>

#include "palletdock/model/gaussian.h"

namespace palletdock::nodes {
namespace v1 = palletdock::v1;

namespace {
std::string Num(double v) { return FormatNumber(v, 6); }
}  // namespace

const char* ToString(PeerEvent e) {
  switch (e) {
    case PeerEvent::kFirstSeen: return "first_seen";
    case PeerEvent::kAlive: return "alive";
    case PeerEvent::kRecovered: return "recovered";
    case PeerEvent::kRestarted: return "restarted";
  }
  return "unknown";
}

const char* ToString(PeerState s) {
  switch (s) {
    case PeerState::kUnknown: return "unknown";
    case PeerState::kAlive: return "alive";
    case PeerState::kDead: return "dead";
  }
  return "unknown";
}

HeartbeatMonitor::HeartbeatMonitor(double timeout_s) : timeout_s_(timeout_s) {
  if (!std::isfinite(timeout_s) || timeout_s <= 0.0)
    throw ValidationError("heartbeat.timeout_s", "must be positive and finite (" + Num(timeout_s) + ")");
}

PeerEvent HeartbeatMonitor::OnHeartbeat(const v1::Heartbeat& hb, double now_s) {
  auto [it, inserted] = peers_.try_emplace(hb.node());
  Peer& p = it->second;
  PeerEvent event = PeerEvent::kAlive;
  if (inserted) {
    event = PeerEvent::kFirstSeen;
  } else if (p.incarnation != hb.incarnation()) {
    event = PeerEvent::kRestarted;
    ++p.restarts;
  } else if (now_s - p.last_seen_s > timeout_s_) {
    event = PeerEvent::kRecovered;
  }
  p.incarnation = hb.incarnation();
  p.last_seen_s = now_s;
  return event;
}

PeerState HeartbeatMonitor::State(const std::string& node, double now_s) const {
  const auto it = peers_.find(node);
  if (it == peers_.end()) return PeerState::kUnknown;
  return now_s - it->second.last_seen_s > timeout_s_ ? PeerState::kDead : PeerState::kAlive;
}

std::vector<std::string> HeartbeatMonitor::DeadPeers(double now_s) const {
  std::vector<std::string> dead;
  for (const auto& [name, p] : peers_)
    if (now_s - p.last_seen_s > timeout_s_) dead.push_back(name);
  return dead;
}

std::uint64_t HeartbeatMonitor::restarts(const std::string& node) const {
  const auto it = peers_.find(node);
  return it == peers_.end() ? 0 : it->second.restarts;
}

std::uint64_t NewIncarnation() {
  std::random_device rd;
  std::uint64_t v = 0;
  while (v == 0) v = (std::uint64_t{rd()} << 32) ^ rd();
  return v;
}

void BeliefDeadlineOptions::Validate() const {
  if (!std::isfinite(deadline_s) || deadline_s <= 0.0)
    throw ValidationError("belief_deadline.deadline_s", "must be positive and finite (" + Num(deadline_s) + ")");
}

BeliefDeadline::BeliefDeadline(BeliefDeadlineOptions options, Planner planner)
    : options_(options), planner_(std::move(planner)) {
  options_.Validate();
}

void BeliefDeadline::OnBelief(const Belief& b) {
  if (!newest_ || b.time_s >= newest_->time_s) newest_ = b;
}

std::optional<std::string> BeliefDeadline::StopReason(double now_s) const {
  if (!newest_) return "no belief received yet";
  if (newest_->lost) return "belief " + std::to_string(newest_->sequence) + " says the track is lost: " + newest_->lost_reason;
  const double age = now_s - newest_->time_s;
  if (age > options_.deadline_s)
    return "newest belief (sequence " + std::to_string(newest_->sequence) + ", time " + Num(newest_->time_s) +
           " s) is " + Num(age) + " s old, more than the deadline " + Num(options_.deadline_s) + " s";
  return std::nullopt;
}

v1::PostureCommand BeliefDeadline::Tick(double now_s) {
  v1::PostureCommand cmd;
  if (const std::optional<std::string> why = StopReason(now_s)) {
    cmd.set_decision(v1::DECISION_STOP);
    cmd.set_reason(*why);
    ++stops_;
  } else {
    cmd = planner_(*newest_);
  }
  cmd.set_sequence(++sequence_);
  cmd.set_time_s(now_s);
  if (newest_) {
    cmd.set_belief_sequence(newest_->sequence);
    cmd.set_belief_time_s(newest_->time_s);
  }
  return cmd;
}

}  // namespace palletdock::nodes
