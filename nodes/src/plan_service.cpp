#include "palletdock/nodes/plan_service.h"

#include <array>
#include <random>
#include <vector>
#include <zmq_addon.hpp>

namespace palletdock::nodes {
namespace v1 = palletdock::v1;

void PlanServerOptions::Validate() const {
  if (max_message_bytes <= 0)
    throw ValidationError("plan_server.max_message_bytes", "must be > 0 (" + std::to_string(max_message_bytes) + ")");
  if (hwm <= 0) throw ValidationError("plan_server.hwm", "must be > 0 (" + std::to_string(hwm) + ")");
  if (reply_cache_entries == 0) throw ValidationError("plan_server.reply_cache_entries", "must be > 0 (0)");
  limits.Validate();
}

PlanServer::PlanServer(zmq::context_t& context, const std::string& endpoint, PlanHandler handler,
                       PlanServerOptions options, const SecurityConfig& security)
    : handler_(std::move(handler)), options_(std::move(options)), socket_(context, zmq::socket_type::router) {
  options_.Validate();
  options_.limits.max_message_bytes = static_cast<std::size_t>(options_.max_message_bytes);
  ApplyCommonOptions(socket_, endpoint);
  socket_.set(zmq::sockopt::maxmsgsize, options_.max_message_bytes);
  socket_.set(zmq::sockopt::sndhwm, options_.hwm);
  socket_.set(zmq::sockopt::rcvhwm, options_.hwm);
  // A retrying client reconnects with the same routing id: the new connection takes over.
  socket_.set(zmq::sockopt::router_handover, 1);
  // Replies to a vanished peer are dropped, not an error.
  socket_.set(zmq::sockopt::router_mandatory, 0);
  ApplyServerSecurity(socket_, endpoint, security);
  socket_.bind(endpoint);
  endpoint_ = LastEndpoint(socket_);
}

int PlanServer::ServeFor(std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  int n = 0;
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now());
    if (left.count() <= 0) return n;
    if (ServeOnce(left)) ++n;
  }
}

bool PlanServer::ServeOnce(std::chrono::milliseconds timeout) {
  std::array<zmq::pollitem_t, 1> items{{{socket_.handle(), 0, ZMQ_POLLIN, 0}}};
  if (zmq::poll(items.data(), items.size(), timeout) == 0) return false;
  std::vector<zmq::message_t> frames;
  if (!zmq::recv_multipart(socket_, std::back_inserter(frames), zmq::recv_flags::dontwait)) return false;
  ++stats_.requests;
  // [routing id][...][empty][request] from DEALER or REQ; a message without an empty
  // delimiter after the routing id cannot be answered in kind and is dropped.
  std::size_t delimiter = 1;
  while (delimiter < frames.size() && frames[delimiter].size() != 0) ++delimiter;
  if (frames.size() < 3 || delimiter != frames.size() - 2) {
    ++stats_.dropped;
    stats_.last_error = "request with " + std::to_string(frames.size()) + " frames and no [empty][body] tail";
    return false;
  }
  // Cache key: authenticated key (CURVE), routing id.
  std::string prefix;
  if (const char* user = zmq_msg_gets(frames.back().handle(), "User-Id"); user != nullptr) prefix = user;
  prefix += '\x1f';
  prefix += frames[0].to_string();
  prefix += '\x1f';
  const std::string reply = Answer(prefix, frames.back().to_string_view());
  std::vector<zmq::const_buffer> out;
  for (std::size_t i = 0; i + 1 < frames.size(); ++i) out.push_back(zmq::buffer(frames[i].data(), frames[i].size()));
  out.push_back(zmq::buffer(reply));
  zmq::send_multipart(socket_, out, zmq::send_flags::dontwait);
  return true;
}

std::string PlanServer::Answer(const std::string& prefix, std::string_view request) {
  v1::Plan plan;
  std::uint64_t request_id = 0;
  std::string key;
  try {
    const v1::Envelope e = proto::ParseEnvelope(request, options_.limits);
    // The request id as soon as the bytes parse, so that even a rejection is matched.
    if (e.has_plan_request()) request_id = e.plan_request().request_id();
    key = prefix + std::to_string(request_id);
    if (request_id != 0) {
      if (const std::string* cached = CacheGet(key)) {
        ++stats_.cache_hits;
        return *cached;
      }
    }
    proto::ValidationContext context{options_.limits, std::nullopt};
    if (options_.clock) context.now_s = options_.clock();
    proto::ValidateEnvelope(e, context);
    if (e.body_case() != v1::Envelope::kPlanRequest)
      throw ValidationError("envelope.body", "expected plan_request, got body case " +
                                                 std::to_string(static_cast<int>(e.body_case())));
    ++stats_.handled;
    plan = handler_(e.plan_request());
  } catch (const ValidationError& error) {
    ++stats_.rejected;
    stats_.last_error = error.what();
    plan.Clear();
    plan.set_decision(v1::DECISION_STOP);
    plan.set_error_code(proto::ErrorCodeOf(error));
    if (error.field() == "envelope.body") plan.set_error_code(v1::ERROR_CODE_WRONG_BODY);
    plan.set_error_message(error.what());
    plan.set_reason("request rejected");
  }
  plan.set_request_id(request_id);
  const std::string reply = proto::EncodeEnvelope(proto::Wrap("plan", plan));
  if (request_id != 0) CachePut(key, reply);
  return reply;
}

void PlanServer::CachePut(const std::string& key, const std::string& reply) {
  lru_.emplace_front(key, reply);
  cache_[key] = lru_.begin();
  while (lru_.size() > options_.reply_cache_entries) {
    cache_.erase(lru_.back().first);
    lru_.pop_back();
  }
}

const std::string* PlanServer::CacheGet(const std::string& key) {
  const auto it = cache_.find(key);
  if (it == cache_.end()) return nullptr;
  lru_.splice(lru_.begin(), lru_, it->second);
  return &it->second->second;
}

PlanClient::PlanClient(zmq::context_t& context, std::string endpoint, PlanClientOptions options,
                       SecurityConfig security)
    : context_(context), endpoint_(std::move(endpoint)), options_(std::move(options)), security_(std::move(security)) {
  if (options_.attempts < 1) throw ValidationError("plan_client.attempts", "must be >= 1 (" + std::to_string(options_.attempts) + ")");
  if (options_.timeout.count() <= 0)
    throw ValidationError("plan_client.timeout", "must be > 0 ms (" + std::to_string(options_.timeout.count()) + ")");
  if (options_.client_id.empty()) {
    std::random_device rd;
    const std::uint64_t r = (std::uint64_t{rd()} << 32) ^ rd();
    options_.client_id = "client-" + std::to_string(r);
  }
  Open();
}

void PlanClient::Open() {
  socket_.reset();
  socket_.emplace(context_, zmq::socket_type::dealer);
  ApplyCommonOptions(*socket_, endpoint_);
  socket_->set(zmq::sockopt::routing_id, options_.client_id);
  socket_->set(zmq::sockopt::maxmsgsize, options_.max_message_bytes);
  ApplyClientSecurity(*socket_, endpoint_, security_);
  socket_->connect(endpoint_);
}

std::optional<std::string> PlanClient::RequestRaw(std::string_view bytes) {
  std::array<zmq::const_buffer, 2> parts{zmq::const_buffer(nullptr, 0), zmq::buffer(bytes.data(), bytes.size())};
  zmq::send_multipart(*socket_, parts, zmq::send_flags::dontwait);
  std::array<zmq::pollitem_t, 1> items{{{socket_->handle(), 0, ZMQ_POLLIN, 0}}};
  if (zmq::poll(items.data(), items.size(), options_.timeout) == 0) {
    Open();  // the connection may have been dropped (oversized message): start clean
    return std::nullopt;
  }
  std::vector<zmq::message_t> reply;
  if (!zmq::recv_multipart(*socket_, std::back_inserter(reply), zmq::recv_flags::dontwait) || reply.empty())
    return std::nullopt;
  return reply.back().to_string();
}

std::optional<v1::Plan> PlanClient::Request(v1::PlanRequest request) {
  if (request.request_id() == 0) request.set_request_id(next_request_id_++);
  const std::uint64_t id = request.request_id();
  const std::string bytes = proto::EncodeEnvelope(proto::Wrap("plan_request", request));
  proto::ValidationContext context;
  context.limits.max_message_bytes = static_cast<std::size_t>(options_.max_message_bytes);
  for (last_attempts_ = 1; last_attempts_ <= options_.attempts; ++last_attempts_) {
    std::array<zmq::const_buffer, 2> parts{zmq::const_buffer(nullptr, 0), zmq::buffer(bytes)};
    zmq::send_multipart(*socket_, parts, zmq::send_flags::dontwait);
    const auto deadline = std::chrono::steady_clock::now() + options_.timeout;
    for (;;) {
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      std::array<zmq::pollitem_t, 1> items{{{socket_->handle(), 0, ZMQ_POLLIN, 0}}};
      if (left.count() <= 0 || zmq::poll(items.data(), items.size(), left) == 0) break;
      std::vector<zmq::message_t> reply;
      if (!zmq::recv_multipart(*socket_, std::back_inserter(reply), zmq::recv_flags::dontwait) || reply.empty())
        continue;
      v1::Plan plan = proto::DecodeAs<v1::Plan>(reply.back().to_string_view(), context);
      if (plan.request_id() != id) continue;  // a late reply to an earlier request
      return plan;
    }
    Open();  // Lazy Pirate: a fresh socket, same routing id, same request id
  }
  last_attempts_ = options_.attempts;
  return std::nullopt;
}

v1::Plan AcceptingHandler(const v1::PlanRequest& request) {
  v1::Plan plan;
  plan.set_decision(v1::DECISION_MEASURE);
  plan.set_error_code(v1::ERROR_CODE_OK);
  plan.set_reason("accepted: belief with " + std::to_string(request.belief().components_size()) +
                  " components validated");
  plan.set_p_fail(1.0);
  plan.set_log10_p_fail(0.0);
  return plan;
}

}  // namespace palletdock::nodes
