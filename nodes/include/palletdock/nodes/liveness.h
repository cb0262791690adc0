/// @file
/// Liveness between nodes and the planner's safety deadline.
///
/// HeartbeatMonitor keeps, per peer node, when its last Heartbeat arrived and the
/// peer's incarnation (a random number drawn at process start): a peer silent for
/// longer than the timeout is dead; a heartbeat with a new incarnation means the peer
/// restarted (ZeroMQ reconnects by itself; this says that it happened).
///
/// BeliefDeadline is the planner node's guard: when the newest belief is older than the
/// configured deadline (or there is none, or it is lost), the node must command a stop
/// and say why; otherwise it hands the belief to the planner.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "palletdock/model/belief.h"
#include "palletdock/proto/codec.h"

namespace palletdock::nodes {

enum class PeerEvent {
  kFirstSeen,  ///< first heartbeat of this peer
  kAlive,      ///< an ordinary heartbeat
  kRecovered,  ///< the same incarnation after a silence longer than the timeout
  kRestarted,  ///< a new incarnation
};

enum class PeerState { kUnknown, kAlive, kDead };

const char* ToString(PeerEvent event);
const char* ToString(PeerState state);

class HeartbeatMonitor {
 public:
  /// @throws ValidationError if timeout_s is not positive and finite.
  explicit HeartbeatMonitor(double timeout_s);

  PeerEvent OnHeartbeat(const palletdock::v1::Heartbeat& heartbeat, double now_s);
  PeerState State(const std::string& node, double now_s) const;
  /// Peers seen before whose last heartbeat is older than the timeout.
  std::vector<std::string> DeadPeers(double now_s) const;
  std::uint64_t restarts(const std::string& node) const;

 private:
  struct Peer {
    std::uint64_t incarnation{0};
    double last_seen_s{0.0};
    std::uint64_t restarts{0};
  };
  double timeout_s_;
  std::map<std::string, Peer> peers_{};
};

/// A random incarnation number for this process start (never 0).
std::uint64_t NewIncarnation();

struct BeliefDeadlineOptions {
  double deadline_s{0.5};  ///< the newest belief may be at most this old (belief.time_s vs the clock)

  /// @throws ValidationError naming the field.
  void Validate() const;
};

class BeliefDeadline {
 public:
  using Planner = std::function<palletdock::v1::PostureCommand(const Belief&)>;

  /// @throws ValidationError if the options are invalid.
  BeliefDeadline(BeliefDeadlineOptions options, Planner planner);

  /// Keeps the belief if it is newer (by time_s) than the one held.
  void OnBelief(const Belief& belief);

  /// Why a stop is needed now, or nothing when the newest belief is fresh.
  std::optional<std::string> StopReason(double now_s) const;

  /// The command for now: a DECISION_STOP with the reason when StopReason() says so,
  /// else the planner's command for the newest belief. time_s is set to now_s,
  /// belief_sequence to the newest belief's sequence.
  palletdock::v1::PostureCommand Tick(double now_s);

  std::uint64_t stops() const { return stops_; }

 private:
  BeliefDeadlineOptions options_;
  Planner planner_;
  std::optional<Belief> newest_{};
  std::uint64_t stops_{0};
  std::uint64_t sequence_{0};
};

}  // namespace palletdock::nodes
