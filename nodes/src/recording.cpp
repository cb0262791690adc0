#include "palletdock/nodes/recording.h"

#include <cmath>
#include <thread>
#include <vector>

namespace palletdock::nodes {
namespace v1 = palletdock::v1;

Recorder::Recorder(zmq::context_t& context, const std::vector<RecordedStream>& streams,
                   const SecurityConfig& security, const std::string& path)
    : writer_(path), start_(std::chrono::steady_clock::now()) {
  for (const RecordedStream& s : streams)
    subscribers_.push_back(std::make_unique<StreamSubscriber>(context, s.spec, s.endpoint, false, security));
}

double BodyTime(const v1::Envelope& e) {
  switch (e.body_case()) {
    case v1::Envelope::kFrame: return e.frame().time_s();
    case v1::Envelope::kOdometry: return e.odometry().time_s();
    case v1::Envelope::kObservation: return e.observation().time_s();
    case v1::Envelope::kBelief: return e.belief().time_s();
    case v1::Envelope::kPostureCommand: return e.posture_command().time_s();
    case v1::Envelope::kHeartbeat: return e.heartbeat().time_s();
    default: return 0.0;
  }
}

int Recorder::RecordFor(std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  int written = 0;
  std::vector<zmq::pollitem_t> items;
  for (auto& s : subscribers_) items.push_back({s->socket().handle(), 0, ZMQ_POLLIN, 0});
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now());
    if (left.count() <= 0) return written;
    if (zmq::poll(items.data(), items.size(), left) == 0) continue;
    for (std::size_t i = 0; i < subscribers_.size(); ++i) {
      if (!(items[i].revents & ZMQ_POLLIN)) continue;
      std::string raw;
      const std::optional<v1::Envelope> e = subscribers_[i]->Receive(std::chrono::milliseconds(0), {}, &raw);
      if (!e) continue;
      const auto log_ns = static_cast<std::uint64_t>(
          std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - start_).count());
      const double body_s = BodyTime(*e);
      const std::uint64_t publish_ns = body_s > 0.0 ? static_cast<std::uint64_t>(std::llround(body_s * 1e9)) : log_ns;
      writer_.Write(e->topic(), log_ns, publish_ns, raw);
      ++written;
    }
  }
}

std::vector<InboundStats> Recorder::inbound_stats() const {
  std::vector<InboundStats> out;
  for (const auto& s : subscribers_) out.push_back(s->stats());
  return out;
}

std::uint64_t Replay(const McapFile& file, const std::map<std::string, StreamPublisher*>& publishers, double speed) {
  std::uint64_t sent = 0;
  const auto start = std::chrono::steady_clock::now();
  const std::uint64_t t0 = file.messages.empty() ? 0 : file.messages.front().log_time_ns;
  for (const McapMessage& m : file.messages) {
    const auto it = publishers.find(m.topic);
    if (it == publishers.end()) continue;
    if (speed > 0.0 && m.log_time_ns >= t0) {
      const auto due = start + std::chrono::nanoseconds(static_cast<std::int64_t>(
                                   static_cast<double>(m.log_time_ns - t0) / speed));
      std::this_thread::sleep_until(due);
    }
    it->second->SendEncoded(m.data);
    ++sent;
  }
  return sent;
}

}  // namespace palletdock::nodes
