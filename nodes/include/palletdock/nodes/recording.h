/// @file
/// Recording and replay of palletdock's streams: a Recorder subscribes to streams and
/// writes every accepted Envelope, byte for byte, to an MCAP file (nodes/mcap.h); Replay
/// publishes a recording's messages again with their recorded spacing, so a docking can
/// be studied offline and reproduced.
#pragma once

#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>
#include <zmq.hpp>

#include "palletdock/nodes/mcap.h"
#include "palletdock/nodes/transport.h"

namespace palletdock::nodes {

/// One stream to record: its spec (streams::ByTopic) and the endpoint to connect to.
struct RecordedStream {
  StreamSpec spec{};
  std::string endpoint{};
};

class Recorder {
 public:
  /// Connects to every stream and opens `path`. Log times are steady-clock nanoseconds
  /// since the recorder started; the publish time is the Envelope body's time_s in ns
  /// where it has one, else the log time.
  Recorder(zmq::context_t& context, const std::vector<RecordedStream>& streams, const SecurityConfig& security,
           const std::string& path);

  /// Records what arrives within `timeout`; returns the number of messages written.
  int RecordFor(std::chrono::milliseconds timeout);

  /// Finishes the file (summary, footer).
  void Close() { writer_.Close(); }

  std::uint64_t messages() const { return writer_.messages(); }
  /// Rejected inbound messages per stream (never written).
  std::vector<InboundStats> inbound_stats() const;

 private:
  std::vector<std::unique_ptr<StreamSubscriber>> subscribers_{};
  McapWriter writer_;
  std::chrono::steady_clock::time_point start_;
};

/// The time_s of an Envelope's body (0 when it has none).
double BodyTime(const palletdock::v1::Envelope& envelope);

/// Publishes `file`'s messages on `publishers` (by topic; topics without a publisher are
/// skipped), waiting between messages their recorded log-time difference divided by
/// `speed` (speed <= 0: no waiting). Every message is validated again before it is sent.
/// @returns the number of messages published.
/// @throws ValidationError if a recorded message does not validate.
std::uint64_t Replay(const McapFile& file, const std::map<std::string, StreamPublisher*>& publishers, double speed);

}  // namespace palletdock::nodes
