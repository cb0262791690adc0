// The plan endpoint over real tcp sockets on 127.0.0.1: each kind of bad client input
// gets an error reply (or, oversized, its connection dropped), and a correct client
// interleaved with the bad ones gets every one of its replies. Retries are answered
// from the reply cache.
#include "palletdock/nodes/plan_service.h"

#include <gtest/gtest.h>

#include <atomic>
#include <limits>
#include <thread>

#include "test_support.h"

namespace palletdock::nodes {
namespace {
namespace v1 = palletdock::v1;
using testing::ValidRequest;
using namespace std::chrono_literals;

// The server in its own thread, as in deployment.
class ServerThread {
 public:
  ServerThread(zmq::context_t& ctx, PlanHandler handler, PlanServerOptions options = {},
               const SecurityConfig& security = {.curve = false})
      : server_(ctx, "tcp://127.0.0.1:*", std::move(handler), std::move(options), security),
        thread_([this] {
          while (!stop_) server_.ServeOnce(10ms);
        }) {}
  ~ServerThread() {
    stop_ = true;
    thread_.join();
  }
  const std::string& endpoint() const { return server_.endpoint(); }
  // Read after the thread is joined or for monotone counters only.
  const PlanServerStats& stats() const { return server_.stats(); }

 private:
  PlanServer server_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

v1::Plan DecodeReply(const std::string& bytes) { return proto::DecodeAs<v1::Plan>(bytes); }

std::string RequestBytes(const v1::PlanRequest& q) { return proto::EncodeEnvelope(proto::Wrap("plan_request", q)); }

TEST(PlanService, AcceptsAValidRequestAndEchoesItsId) {
  zmq::context_t ctx;
  ServerThread server(ctx, AcceptingHandler);
  PlanClient client(ctx, server.endpoint());
  const std::optional<v1::Plan> plan = client.Request(ValidRequest(11));
  ASSERT_TRUE(plan.has_value());
  EXPECT_EQ(plan->request_id(), 11u);
  EXPECT_EQ(plan->error_code(), v1::ERROR_CODE_OK);
  EXPECT_EQ(plan->reason(), "accepted: belief with 2 components validated");
  EXPECT_EQ(client.last_attempts(), 1);
}

struct BadInput {
  std::string what;
  std::string bytes;
  v1::ErrorCode code;
  std::string message_part;
  std::uint64_t request_id;
};

std::vector<BadInput> BadInputs() {
  std::vector<BadInput> bad;
  const std::string good = RequestBytes(ValidRequest(100));
  bad.push_back({"garbage", "\xde\xad\xbe\xef not protobuf", v1::ERROR_CODE_MALFORMED, "not a parsable", 0});
  bad.push_back({"truncated", good.substr(0, good.size() - 7), v1::ERROR_CODE_MALFORMED, "not a parsable", 0});
  {
    v1::PlanRequest q = ValidRequest(101);
    q.mutable_belief()->mutable_components(0)->mutable_mean()->set_x_m(std::numeric_limits<double>::quiet_NaN());
    bad.push_back({"nan", RequestBytes(q), v1::ERROR_CODE_INVALID_ARGUMENT,
                   "plan_request.belief.components[0].mean.x_m: not finite (nan)", 101});
  }
  {
    v1::PlanRequest q = ValidRequest(102);
    q.mutable_belief()->mutable_components(1)->mutable_covariance()->Set(4, -0.02);
    bad.push_back({"non-psd", RequestBytes(q), v1::ERROR_CODE_INVALID_ARGUMENT,
                   "plan_request.belief.components[1].covariance: not positive definite", 102});
  }
  {
    v1::PlanRequest q = ValidRequest(103);
    q.mutable_belief()->mutable_components(1)->set_weight(0.5);
    bad.push_back({"weights", RequestBytes(q), v1::ERROR_CODE_INVALID_ARGUMENT, "weights sum to 1.1, not 1", 103});
  }
  {
    v1::Envelope e = proto::Wrap("plan_request", ValidRequest(104));
    e.set_version(3);
    bad.push_back({"wrong version", proto::EncodeEnvelope(e), v1::ERROR_CODE_WRONG_VERSION,
                   "envelope.version: protocol version 3, expected 1", 104});
  }
  {
    bad.push_back({"wrong body", proto::EncodeEnvelope(proto::Wrap("belief", testing::ValidBelief())),
                   v1::ERROR_CODE_WRONG_BODY, "expected plan_request", 0});
  }
  return bad;
}

TEST(PlanService, EachBadInputGetsItsErrorAndTheGoodClientLosesNothing) {
  zmq::context_t ctx;
  std::atomic<int> handled{0};
  ServerThread server(ctx, [&](const v1::PlanRequest& q) {
    ++handled;
    return AcceptingHandler(q);
  });
  PlanClient bad_client(ctx, server.endpoint(), {.timeout = 500ms, .attempts = 1});
  PlanClient good_client(ctx, server.endpoint(), {.timeout = 500ms, .attempts = 1});
  std::uint64_t good_id = 1;
  for (const BadInput& b : BadInputs()) {
    SCOPED_TRACE(b.what);
    const std::optional<std::string> raw = bad_client.RequestRaw(b.bytes);
    ASSERT_TRUE(raw.has_value()) << "no reply";
    const v1::Plan reply = DecodeReply(*raw);
    EXPECT_EQ(reply.error_code(), b.code) << reply.error_message();
    EXPECT_NE(reply.error_message().find(b.message_part), std::string::npos) << reply.error_message();
    EXPECT_EQ(reply.request_id(), b.request_id);
    EXPECT_EQ(reply.decision(), v1::DECISION_STOP);
    // The good client, between every two bad inputs.
    const std::optional<v1::Plan> ok = good_client.Request(ValidRequest(good_id));
    ASSERT_TRUE(ok.has_value());
    EXPECT_EQ(ok->request_id(), good_id);
    EXPECT_EQ(ok->error_code(), v1::ERROR_CODE_OK);
    ++good_id;
  }
  EXPECT_EQ(handled.load(), static_cast<int>(good_id - 1)) << "only valid requests reach the handler";
}

TEST(PlanService, OversizedRequestDropsTheConnectionAndOthersAreServed) {
  zmq::context_t ctx;
  PlanServerOptions options;
  options.max_message_bytes = 4096;
  ServerThread server(ctx, AcceptingHandler, options);
  PlanClient bad_client(ctx, server.endpoint(), {.timeout = 200ms, .attempts = 1});
  PlanClient good_client(ctx, server.endpoint(), {.timeout = 500ms, .attempts = 1});
  // ZMQ_MAXMSGSIZE: libzmq closes the connection at the frame header; no reply.
  EXPECT_FALSE(bad_client.RequestRaw(std::string(8192, 'x')).has_value());
  for (std::uint64_t id = 1; id <= 5; ++id) {
    const std::optional<v1::Plan> ok = good_client.Request(ValidRequest(id));
    ASSERT_TRUE(ok.has_value()) << id;
    EXPECT_EQ(ok->request_id(), id);
  }
  // The refused client itself can come back with a proper request.
  const std::optional<std::string> again = bad_client.RequestRaw(RequestBytes(ValidRequest(9)));
  ASSERT_TRUE(again.has_value());
  EXPECT_EQ(DecodeReply(*again).error_code(), v1::ERROR_CODE_OK);
}

TEST(PlanService, ARetriedRequestIsAnsweredFromTheCacheWithTheSameReply) {
  zmq::context_t ctx;
  std::atomic<int> handled{0};
  ServerThread server(ctx, [&](const v1::PlanRequest& q) {
    v1::Plan p = AcceptingHandler(q);
    p.set_reason("handled " + std::to_string(++handled));
    return p;
  });
  // A client that retried: first on one socket, then (Lazy Pirate) on a new socket
  // with the same routing id.
  const std::string bytes = RequestBytes(ValidRequest(77));
  std::optional<std::string> a;
  {
    PlanClient first(ctx, server.endpoint(), {.client_id = "vehicle-7"});
    a = first.RequestRaw(bytes);
    ASSERT_TRUE(a.has_value());
  }
  PlanClient retry(ctx, server.endpoint(), {.client_id = "vehicle-7"});
  const std::optional<std::string> b = retry.RequestRaw(bytes);
  ASSERT_TRUE(b.has_value());
  EXPECT_EQ(*a, *b);
  EXPECT_EQ(DecodeReply(*b).reason(), "handled 1");
  EXPECT_EQ(handled.load(), 1);
  // Another client with the same request id is another request.
  PlanClient other(ctx, server.endpoint(), {.client_id = "vehicle-8"});
  const std::optional<std::string> c = other.RequestRaw(bytes);
  ASSERT_TRUE(c.has_value());
  EXPECT_EQ(DecodeReply(*c).reason(), "handled 2");
}

TEST(PlanService, LazyPirateClientRetriesUntilTheServerAnswers) {
  zmq::context_t ctx;
  std::atomic<int> handled{0};
  // A handler slower than the client's timeout on the first call: the client gives up
  // on attempt 1, reconnects and resends; the retry is answered from the cache (the
  // planner ran once) and the late first reply is discarded by request id.
  ServerThread server(ctx, [&](const v1::PlanRequest& q) {
    if (++handled == 1) std::this_thread::sleep_for(150ms);
    return AcceptingHandler(q);
  });
  PlanClient client(ctx, server.endpoint(), {.timeout = 100ms, .attempts = 4, .client_id = "pirate"});
  const std::optional<v1::Plan> plan = client.Request(ValidRequest(5));
  ASSERT_TRUE(plan.has_value());
  EXPECT_EQ(plan->request_id(), 5u);
  EXPECT_GE(client.last_attempts(), 2);
  EXPECT_EQ(handled.load(), 1);
  // The next request on the same client is not confused by a stale reply.
  const std::optional<v1::Plan> next = client.Request(ValidRequest(6));
  ASSERT_TRUE(next.has_value());
  EXPECT_EQ(next->request_id(), 6u);
}

TEST(PlanService, ClientGivesUpAfterItsAttemptsWhenNoServerRuns) {
  zmq::context_t ctx;
  std::string endpoint;
  {
    zmq::socket_t probe(ctx, zmq::socket_type::router);
    probe.bind("tcp://127.0.0.1:*");
    endpoint = LastEndpoint(probe);
  }
  PlanClient client(ctx, endpoint, {.timeout = 30ms, .attempts = 3});
  EXPECT_FALSE(client.Request(ValidRequest(1)).has_value());
  EXPECT_EQ(client.last_attempts(), 3);
}

}  // namespace
}  // namespace palletdock::nodes
