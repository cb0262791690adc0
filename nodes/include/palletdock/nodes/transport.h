/// @file
/// palletdock's ZeroMQ transport: the streams (PUB/SUB) with their topics, queue
/// limits and size limits, and the socket options every palletdock socket gets.
///
/// A stream message is either two frames, [topic][Envelope] (ordinary streams), or one
/// frame, [Envelope] (conflated streams, where ZMQ_CONFLATE keeps only the newest
/// message and multi-part messages are not allowed). In both forms the Envelope names
/// its topic; for conflated streams the subscription prefix is the Envelope's own
/// first bytes (version and topic fields, serialised deterministically in field order),
/// so filtering still happens at the publisher. docs/protocol.md lists the streams.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>
#include <zmq.hpp>

#include "palletdock/nodes/security.h"
#include "palletdock/proto/codec.h"

namespace palletdock::nodes {

/// A stream: its topic, whether only the newest message matters, and its queue bound.
struct StreamSpec {
  std::string topic{};
  bool conflate{false};
  int hwm{1000};  ///< ZMQ_SNDHWM of the publisher and ZMQ_RCVHWM of each subscriber (messages)
  std::int64_t max_message_bytes{1 << 20};  ///< ZMQ_MAXMSGSIZE of each subscriber and the parse limit
};

/// The streams of palletdock (docs/protocol.md, "Streams"). HWMs: frames are large and
/// only the newest is useful (conflated, 2); odometry and observations must not be lost
/// (1000 = 30 s at 30 Hz before a stalled subscriber loses data); beliefs and commands
/// are states where only the newest counts (conflated); heartbeats from several peers
/// share a topic (not conflated, 100).
namespace streams {
inline StreamSpec Frames() { return {"frame", true, 2, 16 << 20}; }
inline StreamSpec Odometry() { return {"odometry", false, 1000, 64 << 10}; }
inline StreamSpec Observations() { return {"observation", false, 1000, 1 << 20}; }
inline StreamSpec Beliefs() { return {"belief", true, 1, 1 << 20}; }
inline StreamSpec PostureCommands() { return {"posture_command", true, 1, 64 << 10}; }
inline StreamSpec Heartbeats() { return {"heartbeat", false, 100, 16 << 10}; }
inline StreamSpec PlanRequests() { return {"plan_request", false, 100, 256 << 10}; }
inline StreamSpec Plans() { return {"plan", false, 100, 256 << 10}; }
/// The spec of a stream by its topic.
/// @throws ValidationError naming "topic" if no stream has that topic.
StreamSpec ByTopic(const std::string& topic);
}  // namespace streams

/// Options every palletdock socket gets: linger 0 (a stopping node does not block on
/// undelivered messages), fast reconnect, and on tcp ZMTP heartbeats so that a dead
/// peer's connection is dropped and re-established.
void ApplyCommonOptions(zmq::socket_t& socket, const std::string& endpoint);

/// The endpoint a socket is bound to, with the port resolved (ZMQ_LAST_ENDPOINT).
std::string LastEndpoint(const zmq::socket_t& socket);

/// The subscription prefix of a conflated stream (its Envelopes' first bytes).
std::string ConflatedPrefix(const std::string& topic);

/// Counters of what a receiving socket did with its input.
struct InboundStats {
  std::uint64_t received{0};
  std::uint64_t accepted{0};
  std::uint64_t rejected{0};
  std::string last_error{};  ///< the last rejection's message (names the field and value)
};

/// The publishing end of one stream. Binds or connects its own PUB socket.
class StreamPublisher {
 public:
  /// @param bind true: bind `endpoint` (tcp://127.0.0.1:* picks a free port); false: connect.
  StreamPublisher(zmq::context_t& context, StreamSpec spec, const std::string& endpoint, bool bind,
                  const SecurityConfig& security);

  /// Sends one Envelope (version and topic are set here).
  void Send(palletdock::v1::Envelope envelope);

  /// Sends bytes that already are an Envelope of this stream's topic (a replay).
  /// @throws ValidationError if they do not decode and validate, or name another topic.
  void SendEncoded(const std::string& envelope_bytes);

  template <class T>
  void Publish(const T& body) {
    Send(proto::Wrap(spec_.topic, body));
  }

  const StreamSpec& spec() const { return spec_; }
  const std::string& endpoint() const { return endpoint_; }
  std::uint64_t sent() const { return sent_; }

 private:
  void Write(const std::string& payload);

  StreamSpec spec_;
  zmq::socket_t socket_;
  std::string endpoint_{};
  std::uint64_t sent_{0};
};

/// The receiving end of one stream: its own SUB socket, validation of every message.
class StreamSubscriber {
 public:
  StreamSubscriber(zmq::context_t& context, StreamSpec spec, const std::string& endpoint, bool bind,
                   const SecurityConfig& security);

  /// Waits up to `timeout` for one message; returns it when it arrived and passed
  /// validation (wrong topic and body included), nothing otherwise (see stats()).
  /// `raw`, when given, receives the accepted message's bytes as they travelled.
  std::optional<palletdock::v1::Envelope> Receive(std::chrono::milliseconds timeout,
                                                 const proto::ValidationContext& context = {},
                                                 std::string* raw = nullptr);

  zmq::socket_t& socket() { return socket_; }
  const StreamSpec& spec() const { return spec_; }
  const std::string& endpoint() const { return endpoint_; }
  const InboundStats& stats() const { return stats_; }

 private:
  StreamSpec spec_;
  zmq::socket_t socket_;
  std::string endpoint_{};
  InboundStats stats_{};
};

}  // namespace palletdock::nodes
