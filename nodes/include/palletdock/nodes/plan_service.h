/// @file
/// The plan endpoint: a ROUTER server that answers PlanRequests with Plans, and its
/// client. Requests are idempotent: the server keeps a reply cache keyed by the
/// client's authenticated key (CURVE user id, when secured), its routing id and the
/// request id, so a client that retries after a timeout (the ZeroMQ guide's Lazy
/// Pirate pattern) gets exactly the reply the first attempt produced, and the
/// planner runs once. Every request is validated before the handler sees it; a
/// rejected one is answered with a Plan carrying an error code and a message naming
/// the field and the value (docs/protocol.md, "Errors").
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <list>
#include <optional>
#include <string>
#include <unordered_map>
#include <zmq.hpp>

#include "palletdock/nodes/security.h"
#include "palletdock/nodes/transport.h"
#include "palletdock/proto/codec.h"

namespace palletdock::nodes {

/// Computes a Plan for a validated request. It may return an error Plan (e.g.
/// ERROR_CODE_INFEASIBLE); request_id is filled in by the server.
using PlanHandler = std::function<palletdock::v1::Plan(const palletdock::v1::PlanRequest&)>;

struct PlanServerOptions {
  std::int64_t max_message_bytes{256 << 10};  ///< ZMQ_MAXMSGSIZE: larger requests drop the connection
  int hwm{100};                               ///< send and receive HWM (requests)
  std::size_t reply_cache_entries{1024};      ///< replies kept for retries (least recently used dropped)
  proto::Limits limits{};                     ///< validation limits (max_message_bytes set from above)
  std::function<double()> clock{};            ///< for "not in the future"; empty: not checked

  /// @throws ValidationError naming the field.
  void Validate() const;
};

struct PlanServerStats {
  std::uint64_t requests{0};
  std::uint64_t handled{0};        ///< handler calls
  std::uint64_t cache_hits{0};     ///< retries answered from the cache
  std::uint64_t rejected{0};       ///< answered with an error code before the handler
  std::uint64_t dropped{0};        ///< not even an envelope of frames we can answer
  std::string last_error{};
};

class PlanServer {
 public:
  /// Binds `endpoint` (tcp://127.0.0.1:* for a free port). For a secured tcp endpoint a
  /// ZapHandler must already run in `context`.
  PlanServer(zmq::context_t& context, const std::string& endpoint, PlanHandler handler,
             PlanServerOptions options = {}, const SecurityConfig& security = {.curve = false});

  /// Serves the requests that arrive within `timeout`; returns how many it answered.
  int ServeFor(std::chrono::milliseconds timeout);

  /// Handles one request if one is waiting (after waiting up to `timeout`).
  bool ServeOnce(std::chrono::milliseconds timeout);

  const std::string& endpoint() const { return endpoint_; }
  const PlanServerStats& stats() const { return stats_; }
  zmq::socket_t& socket() { return socket_; }

 private:
  std::string Answer(const std::string& cache_prefix, std::string_view request);
  void CachePut(const std::string& key, const std::string& reply);
  const std::string* CacheGet(const std::string& key);

  PlanHandler handler_;
  PlanServerOptions options_;
  zmq::socket_t socket_;
  std::string endpoint_{};
  PlanServerStats stats_{};
  std::list<std::pair<std::string, std::string>> lru_{};
  std::unordered_map<std::string, std::list<std::pair<std::string, std::string>>::iterator> cache_{};
};

struct PlanClientOptions {
  std::chrono::milliseconds timeout{500};  ///< per attempt
  int attempts{3};                         ///< Lazy Pirate: attempts before giving up
  std::string client_id{};                 ///< routing id; empty: a random one
  std::int64_t max_message_bytes{256 << 10};
};

/// A DEALER client with Lazy Pirate retries: after a timeout it closes the socket,
/// opens a new one with the same routing id and resends the same request id, so the
/// server answers from its cache if the first attempt reached it. Replies are matched
/// by request id; a late reply to an earlier attempt is discarded.
class PlanClient {
 public:
  PlanClient(zmq::context_t& context, std::string endpoint, PlanClientOptions options = {},
             SecurityConfig security = {.curve = false});

  /// Sends `request` (a request_id of 0 is replaced by the next id) and returns the
  /// validated reply, or nothing when every attempt timed out.
  /// @throws ValidationError if a reply arrives but fails validation.
  std::optional<palletdock::v1::Plan> Request(palletdock::v1::PlanRequest request);

  /// Sends raw bytes as a request body (for tests of the server's input checks) and
  /// returns the raw reply of one attempt, or nothing on timeout.
  std::optional<std::string> RequestRaw(std::string_view bytes);

  /// Attempts the last Request() took.
  int last_attempts() const { return last_attempts_; }
  const std::string& client_id() const { return options_.client_id; }

 private:
  void Open();

  zmq::context_t& context_;
  std::string endpoint_;
  PlanClientOptions options_;
  SecurityConfig security_;
  std::optional<zmq::socket_t> socket_{};
  std::uint64_t next_request_id_{1};
  int last_attempts_{0};
};

/// An echo/validate handler: accepts every (already validated) request with an empty
/// DECISION_MEASURE plan whose reason says so. The service's tests and benchmarks use
/// it where the planner plugs in.
palletdock::v1::Plan AcceptingHandler(const palletdock::v1::PlanRequest& request);

}  // namespace palletdock::nodes
