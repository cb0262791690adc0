// The service's cost over tcp loopback, side by side in one run:
//   BM_RawZmqPingPong          DEALER -> ROUTER -> DEALER of a plan request's bytes, no codec
//   BM_PlanRoundTripTcp        PlanClient -> PlanServer (decode, validate, echo handler,
//                              encode, cache) -> PlanClient (decode, validate)
//   BM_BeliefPublishSubscribe  one belief through PUB/SUB with validation, latency
//                              median and p99 as counters (microseconds)
// The ratio PlanRoundTrip / RawPingPong is the service's overhead on top of ZeroMQ.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <thread>
#include <vector>
#include <zmq_addon.hpp>

#include "palletdock/nodes/plan_service.h"
#include "palletdock/nodes/transport.h"

namespace palletdock::nodes {
namespace {
namespace v1 = palletdock::v1;
using namespace std::chrono_literals;

v1::PlanRequest BenchRequest(std::uint64_t id) {
  Belief b;
  b.sequence = 1;
  b.time_s = 1.0;
  const Eigen::Matrix3d c = Eigen::Vector3d(0.01, 0.02, 0.003).asDiagonal();
  b.mixture.components.push_back({0.5, {Eigen::Vector3d(3.0, 0.1, 0.05), c}, "R-M-L"});
  b.mixture.components.push_back({0.3, {Eigen::Vector3d(3.1, -0.1, 0.0), c}, "M-L"});
  b.mixture.components.push_back({0.2, {Eigen::Vector3d(2.9, 0.0, 0.1), c}, "R-M"});
  b.roi = b.mixture.MomentMatched();
  v1::PlanRequest q;
  *q.mutable_belief() = proto::ToProto(b);
  q.mutable_options()->set_accepted_failure_probability(1e-3);
  q.set_request_id(id);
  return q;
}

void BM_RawZmqPingPong(benchmark::State& state) {
  zmq::context_t ctx;
  zmq::socket_t router(ctx, zmq::socket_type::router);
  router.set(zmq::sockopt::linger, 0);
  router.bind("tcp://127.0.0.1:*");
  const std::string endpoint = LastEndpoint(router);
  std::atomic<bool> stop{false};
  std::thread echo([&] {
    std::array<zmq::pollitem_t, 1> items{{{router.handle(), 0, ZMQ_POLLIN, 0}}};
    while (!stop) {
      if (zmq::poll(items.data(), 1, 10ms) == 0) continue;
      std::vector<zmq::message_t> frames;
      if (zmq::recv_multipart(router, std::back_inserter(frames))) zmq::send_multipart(router, frames);
    }
  });
  zmq::socket_t dealer(ctx, zmq::socket_type::dealer);
  dealer.set(zmq::sockopt::linger, 0);
  dealer.connect(endpoint);
  const std::string payload = proto::EncodeEnvelope(proto::Wrap("plan_request", BenchRequest(1)));
  for (auto _ : state) {
    std::array<zmq::const_buffer, 2> parts{zmq::const_buffer(nullptr, 0), zmq::buffer(payload)};
    zmq::send_multipart(dealer, parts);
    std::vector<zmq::message_t> reply;
    if (!zmq::recv_multipart(dealer, std::back_inserter(reply))) state.SkipWithError("no reply");
    benchmark::DoNotOptimize(reply);
  }
  state.counters["bytes"] = static_cast<double>(payload.size());
  stop = true;
  echo.join();
}
BENCHMARK(BM_RawZmqPingPong)->UseRealTime();

void BM_PlanRoundTripTcp(benchmark::State& state) {
  zmq::context_t ctx;
  PlanServer server(ctx, "tcp://127.0.0.1:*", AcceptingHandler);
  std::atomic<bool> stop{false};
  std::thread serve([&] {
    while (!stop) server.ServeOnce(10ms);
  });
  PlanClient client(ctx, server.endpoint(), {.timeout = 1000ms, .attempts = 1});
  std::uint64_t id = 0;
  v1::PlanRequest request = BenchRequest(1);
  for (auto _ : state) {
    request.set_request_id(++id);  // a new request every time: no cache hits
    const std::optional<v1::Plan> plan = client.Request(request);
    if (!plan || plan->error_code() != v1::ERROR_CODE_OK) state.SkipWithError("no plan");
    benchmark::DoNotOptimize(plan);
  }
  state.counters["bytes"] =
      static_cast<double>(proto::EncodeEnvelope(proto::Wrap("plan_request", request)).size());
  stop = true;
  serve.join();
}
BENCHMARK(BM_PlanRoundTripTcp)->UseRealTime();

void BM_BeliefPublishSubscribe(benchmark::State& state) {
  zmq::context_t ctx;
  const SecurityConfig off{.curve = false};
  StreamPublisher pub(ctx, streams::Beliefs(), "tcp://127.0.0.1:*", true, off);
  StreamSubscriber sub(ctx, streams::Beliefs(), pub.endpoint(), false, off);
  v1::Belief belief = BenchRequest(1).belief();
  // Wait for the subscription to reach the publisher (bounded).
  for (int i = 0; i < 200 && !sub.Receive(5ms); ++i) pub.Publish(belief);
  std::vector<double> latencies_us;
  latencies_us.reserve(1 << 16);
  for (auto _ : state) {
    belief.set_sequence(belief.sequence() + 1);
    const auto t0 = std::chrono::steady_clock::now();
    pub.Publish(belief);
    const std::optional<v1::Envelope> e = sub.Receive(1000ms);
    const auto t1 = std::chrono::steady_clock::now();
    if (!e) {
      state.SkipWithError("belief lost");
      break;
    }
    latencies_us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
  }
  if (!latencies_us.empty()) {
    std::sort(latencies_us.begin(), latencies_us.end());
    state.counters["median_us"] = latencies_us[latencies_us.size() / 2];
    state.counters["p99_us"] = latencies_us[std::min(latencies_us.size() - 1, latencies_us.size() * 99 / 100)];
  }
}
BENCHMARK(BM_BeliefPublishSubscribe)->UseRealTime();

}  // namespace
}  // namespace palletdock::nodes

namespace palletdock::nodes {
namespace {
// The service's own CPU per plan request, free of scheduling noise: what the server and
// the client add to a ping-pong (decode + validate the request, encode the reply, decode
// + validate the reply), with the accepting handler.
void BM_PlanCodecPerRequest(benchmark::State& state) {
  const std::string request = proto::EncodeEnvelope(proto::Wrap("plan_request", BenchRequest(1)));
  for (auto _ : state) {
    const v1::Envelope e = proto::DecodeEnvelope(request);
    v1::Plan plan = AcceptingHandler(e.plan_request());
    plan.set_request_id(e.plan_request().request_id());
    const std::string reply = proto::EncodeEnvelope(proto::Wrap("plan", plan));
    benchmark::DoNotOptimize(proto::DecodeAs<v1::Plan>(reply));
  }
}
BENCHMARK(BM_PlanCodecPerRequest);
}  // namespace
}  // namespace palletdock::nodes
