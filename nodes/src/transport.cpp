#include "palletdock/nodes/transport.h"

#include <array>
#include <vector>
#include <zmq_addon.hpp>

namespace palletdock::nodes {
namespace v1 = palletdock::v1;

void ApplyCommonOptions(zmq::socket_t& s, const std::string& endpoint) {
  s.set(zmq::sockopt::linger, 0);
  s.set(zmq::sockopt::reconnect_ivl, 50);
  s.set(zmq::sockopt::reconnect_ivl_max, 1000);
  if (endpoint.rfind("tcp://", 0) == 0) {
    s.set(zmq::sockopt::heartbeat_ivl, 250);
    s.set(zmq::sockopt::heartbeat_timeout, 1000);
    s.set(zmq::sockopt::heartbeat_ttl, 2000);
  }
}

std::string LastEndpoint(const zmq::socket_t& s) { return s.get(zmq::sockopt::last_endpoint); }

namespace {
// Binds (server side of the security) or connects (client side); returns the endpoint
// actually used (a bound wildcard port resolved).
std::string BindOrConnect(zmq::socket_t& socket, const std::string& endpoint, bool bind,
                          const SecurityConfig& security) {
  if (bind) {
    ApplyServerSecurity(socket, endpoint, security);
    socket.bind(endpoint);
    return LastEndpoint(socket);
  }
  ApplyClientSecurity(socket, endpoint, security);
  socket.connect(endpoint);
  return endpoint;
}
}  // namespace

std::string ConflatedPrefix(const std::string& topic) {
  v1::Envelope e;
  e.set_version(proto::kProtocolVersion);
  e.set_topic(topic);
  return proto::EncodeEnvelope(e);
}

StreamPublisher::StreamPublisher(zmq::context_t& context, StreamSpec spec, const std::string& endpoint, bool bind,
                                 const SecurityConfig& security)
    : spec_(std::move(spec)), socket_(context, zmq::socket_type::pub) {
  ApplyCommonOptions(socket_, endpoint);
  socket_.set(zmq::sockopt::sndhwm, spec_.hwm);
  // A PUB at its HWM drops the newest message; for a latest-value stream the outbound
  // queue must keep the newest instead.
  if (spec_.conflate) socket_.set(zmq::sockopt::conflate, 1);
  endpoint_ = BindOrConnect(socket_, endpoint, bind, security);
}

void StreamPublisher::Send(v1::Envelope e) {
  e.set_version(proto::kProtocolVersion);
  e.set_topic(spec_.topic);
  Write(proto::EncodeEnvelope(e));
}

void StreamPublisher::Write(const std::string& payload) {
  // Conflated streams are single-part (ZMQ_CONFLATE keeps whole messages only); the
  // others carry the topic frame first.
  if (spec_.conflate) {
    socket_.send(zmq::buffer(payload), zmq::send_flags::dontwait);
  } else {
    std::array<zmq::const_buffer, 2> parts{zmq::buffer(spec_.topic), zmq::buffer(payload)};
    zmq::send_multipart(socket_, parts, zmq::send_flags::dontwait);
  }
  ++sent_;
}

void StreamPublisher::SendEncoded(const std::string& bytes) {
  proto::ValidationContext c;
  c.limits.max_message_bytes = static_cast<std::size_t>(spec_.max_message_bytes);
  const v1::Envelope e = proto::DecodeEnvelope(bytes, c);
  if (e.topic() != spec_.topic) throw ValidationError("envelope.topic", "\"" + e.topic() + "\" on stream " + spec_.topic);
  Write(bytes);
}

StreamSpec streams::ByTopic(const std::string& topic) {
  for (const StreamSpec& s : {Frames(), Odometry(), Observations(), Beliefs(), PostureCommands(), Heartbeats(),
                              PlanRequests(), Plans()})
    if (s.topic == topic) return s;
  throw ValidationError("topic", "no stream named \"" + topic + "\"");
}

StreamSubscriber::StreamSubscriber(zmq::context_t& context, StreamSpec spec, const std::string& endpoint, bool bind,
                                   const SecurityConfig& security)
    : spec_(std::move(spec)), socket_(context, zmq::socket_type::sub) {
  ApplyCommonOptions(socket_, endpoint);
  socket_.set(zmq::sockopt::rcvhwm, spec_.hwm);
  socket_.set(zmq::sockopt::maxmsgsize, spec_.max_message_bytes);
  if (spec_.conflate) {
    socket_.set(zmq::sockopt::conflate, 1);
    socket_.set(zmq::sockopt::subscribe, ConflatedPrefix(spec_.topic));
  } else {
    socket_.set(zmq::sockopt::subscribe, spec_.topic);
  }
  endpoint_ = BindOrConnect(socket_, endpoint, bind, security);
}

std::optional<v1::Envelope> StreamSubscriber::Receive(std::chrono::milliseconds timeout,
                                                      const proto::ValidationContext& context, std::string* raw) {
  std::array<zmq::pollitem_t, 1> items{{{socket_.handle(), 0, ZMQ_POLLIN, 0}}};
  if (zmq::poll(items.data(), items.size(), timeout) == 0) return std::nullopt;
  std::vector<zmq::message_t> parts;
  if (!zmq::recv_multipart(socket_, std::back_inserter(parts), zmq::recv_flags::dontwait)) return std::nullopt;
  ++stats_.received;
  const std::size_t expected_parts = spec_.conflate ? 1 : 2;
  if (parts.size() != expected_parts || (!spec_.conflate && parts[0].to_string_view() != spec_.topic)) {
    ++stats_.rejected;
    stats_.last_error = "stream " + spec_.topic + ": " + std::to_string(parts.size()) + " frames, expected " +
                        std::to_string(expected_parts);
    return std::nullopt;
  }
  proto::ValidationContext c = context;
  c.limits.max_message_bytes = static_cast<std::size_t>(spec_.max_message_bytes);
  try {
    v1::Envelope e = proto::DecodeEnvelope(parts.back().to_string_view(), c);
    if (e.topic() != spec_.topic)
      throw ValidationError("envelope.topic", "\"" + e.topic() + "\" on stream " + spec_.topic);
    ++stats_.accepted;
    if (raw != nullptr) *raw = parts.back().to_string();
    return e;
  } catch (const ValidationError& error) {
    ++stats_.rejected;
    stats_.last_error = error.what();
    return std::nullopt;
  }
}

}  // namespace palletdock::nodes
