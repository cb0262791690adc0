/// @file
/// The perception node: a thin adapter over palletdock::perception::Perception. It
/// turns every Frame it receives into an Observation (same sequence and time as the
/// frame) and keeps the newest Belief from the estimator, whose region of interest is
/// the prior for the next frame (BRIEF section 2: the predicted ROI goes back to
/// perception). A belief without components (lost, or none yet) gives no prior.
#pragma once

#include <cstdint>
#include <optional>
#include <opencv2/core.hpp>
#include <string>
#include <utility>
#include <zmq.hpp>

#include "palletdock/nodes/node.h"
#include "palletdock/perception/pipeline.h"

namespace palletdock::nodes {

/// Endpoints of the perception node: it connects to its inputs and binds its outputs.
struct PerceptionNodeEndpoints {
  std::string frames{};        ///< connect: the camera's Frame stream
  std::string beliefs{};       ///< connect: the estimator's Belief stream (ROI prior); empty: never a prior
  std::string observations{};  ///< bind: this node's Observation stream
  std::string heartbeats{};    ///< bind: this node's Heartbeats; empty: none
};

/// A frame's pixels as perception reads them: a BGR CV_8UC3 image (a copy; rgb8 and
/// mono8 are converted). Precondition: the frame passed validation.
cv::Mat FrameImage(const palletdock::v1::Frame& frame);

/// A BGR CV_8UC3 image as a "bgr8" Frame.
/// @throws ValidationError naming "image" if it is not a non-empty CV_8UC3 image.
palletdock::v1::Frame MakeFrame(const cv::Mat& bgr, std::uint64_t sequence, double time_s);

class PerceptionNode {
 public:
  /// `perception` must outlive the node.
  PerceptionNode(zmq::context_t& context, NodeOptions options, const PerceptionNodeEndpoints& endpoints,
                 const perception::Perception& perception);

  Node& node() { return node_; }
  /// Observations published so far.
  std::uint64_t observations() const { return observations_; }
  /// Beliefs received so far.
  std::uint64_t beliefs() const { return beliefs_; }
  /// The prior the next frame gets.
  const std::optional<Gaussian3>& prior() const { return prior_; }
  /// (sequence, time_s) of the newest belief received (none yet: nullopt).
  const std::optional<std::pair<std::uint64_t, double>>& belief_id() const { return belief_id_; }

 private:
  void OnFrame(const palletdock::v1::Frame& frame);

  const perception::Perception& perception_;
  Node node_;
  std::optional<Publisher<Observation>> publisher_{};
  std::optional<Gaussian3> prior_{};
  std::optional<std::pair<std::uint64_t, double>> belief_id_{};
  std::uint64_t observations_{0};
  std::uint64_t beliefs_{0};
};

}  // namespace palletdock::nodes
