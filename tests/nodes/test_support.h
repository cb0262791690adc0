// Shared fixtures of the service tests: valid messages and bounded waiting loops.
#pragma once

#include <chrono>
#include <functional>
#include <thread>

#include "palletdock/proto/codec.h"

namespace palletdock::nodes::testing {

inline Belief ValidBelief(std::uint64_t sequence = 1, double time_s = 1.0) {
  Belief b;
  b.sequence = sequence;
  b.time_s = time_s;
  const Eigen::Matrix3d c = Eigen::Vector3d(0.01, 0.02, 0.003).asDiagonal();
  b.mixture.components.push_back({0.6, {Eigen::Vector3d(3.0, 0.1, 0.05), c}, "R-M-L"});
  b.mixture.components.push_back({0.4, {Eigen::Vector3d(3.1, -0.1, 0.0), c}, "M-L"});
  b.roi = b.mixture.MomentMatched();
  return b;
}

inline palletdock::v1::PlanRequest ValidRequest(std::uint64_t id) {
  palletdock::v1::PlanRequest q;
  *q.mutable_belief() = proto::ToProto(ValidBelief());
  q.mutable_options()->set_accepted_failure_probability(1e-3);
  q.set_request_id(id);
  return q;
}

/// Calls `step` until it returns true, at most `max_steps` times. Each step is
/// expected to block for a bounded time (a poll with a timeout).
inline bool Eventually(int max_steps, const std::function<bool()>& step) {
  for (int i = 0; i < max_steps; ++i)
    if (step()) return true;
  return false;
}

}  // namespace palletdock::nodes::testing
