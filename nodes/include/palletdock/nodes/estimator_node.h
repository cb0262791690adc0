/// @file
/// The estimator node: a thin adapter over palletdock::estimator::Estimator. Every
/// Observation is fused (Estimator::Update), every Odometry predicts the belief over
/// the motion (Estimator::Predict with the odometry's control, covariance and
/// duration), and after each the belief is published; its region of interest is the
/// prior perception uses for the next frame. An input the estimator rejects (e.g. an
/// observation older than the belief) is counted and leaves the belief unchanged.
#pragma once

#include <cstdint>
#include <string>
#include <zmq.hpp>

#include "palletdock/estimator/estimator.h"
#include "palletdock/nodes/node.h"

namespace palletdock::nodes {

struct EstimatorNodeEndpoints {
  std::string observations{};  ///< connect: perception's Observation stream
  std::string odometry{};      ///< connect: the vehicle's Odometry stream
  std::string beliefs{};       ///< bind: this node's Belief stream
  std::string heartbeats{};    ///< bind: Heartbeats; empty: none
};

class EstimatorNode {
 public:
  /// `estimator` must outlive the node. `republish_period_s` > 0 republishes the current
  /// belief that often (so a restarted subscriber gets it without waiting for new input);
  /// 0: publish on change only.
  EstimatorNode(zmq::context_t& context, NodeOptions options, const EstimatorNodeEndpoints& endpoints,
                estimator::Estimator& estimator, double republish_period_s = 0.0);

  /// Publishes the current belief now.
  void PublishBelief();

  Node& node() { return node_; }
  const Belief& belief() const { return estimator_.belief(); }
  std::uint64_t updates() const { return updates_; }
  std::uint64_t predictions() const { return predictions_; }
  std::uint64_t published() const { return published_; }
  std::uint64_t rejected() const { return rejected_; }
  const std::string& last_error() const { return last_error_; }

 private:
  estimator::Estimator& estimator_;
  Node node_;
  std::optional<Publisher<Belief>> publisher_{};
  std::uint64_t updates_{0};
  std::uint64_t predictions_{0};
  std::uint64_t published_{0};
  std::uint64_t rejected_{0};
  std::string last_error_{};
};

}  // namespace palletdock::nodes
