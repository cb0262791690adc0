#include "palletdock/nodes/perception_node.h"

#include <cstring>
#include <opencv2/imgproc.hpp>

namespace palletdock::nodes {
namespace v1 = palletdock::v1;

cv::Mat FrameImage(const v1::Frame& f) {
  const int channels = proto::ChannelsOf(f.encoding());
  const int rows = static_cast<int>(f.height()), cols = static_cast<int>(f.width());
  cv::Mat raw(rows, cols, channels == 3 ? CV_8UC3 : CV_8UC1);
  std::memcpy(raw.data, f.data().data(), f.data().size());
  if (f.encoding() == "bgr8") return raw;
  cv::Mat bgr;
  cv::cvtColor(raw, bgr, f.encoding() == "rgb8" ? cv::COLOR_RGB2BGR : cv::COLOR_GRAY2BGR);
  return bgr;
}

v1::Frame MakeFrame(const cv::Mat& bgr, std::uint64_t sequence, double time_s) {
  if (bgr.empty() || bgr.type() != CV_8UC3)
    throw ValidationError("image", "expected a non-empty CV_8UC3 BGR image (type " + std::to_string(bgr.type()) + ")");
  const cv::Mat c = bgr.isContinuous() ? bgr : bgr.clone();
  v1::Frame f;
  f.set_data(c.data, c.total() * c.elemSize());
  f.set_encoding("bgr8");
  f.set_width(static_cast<std::uint32_t>(c.cols));
  f.set_height(static_cast<std::uint32_t>(c.rows));
  f.set_time_s(time_s);
  f.set_sequence(sequence);
  return f;
}

PerceptionNode::PerceptionNode(zmq::context_t& context, NodeOptions options, const PerceptionNodeEndpoints& e,
                               const perception::Perception& perception)
    : perception_(perception), node_(context, std::move(options)) {
  publisher_.emplace(node_.Advertise<Observation>(streams::Observations(), e.observations));
  if (!e.heartbeats.empty()) node_.EnableHeartbeat(e.heartbeats);
  node_.Subscribe<v1::Frame>(streams::Frames(), e.frames, [this](const v1::Frame& f) { OnFrame(f); });
  if (!e.beliefs.empty())
    node_.Subscribe<Belief>(streams::Beliefs(), e.beliefs, [this](const Belief& b) {
      ++beliefs_;
      belief_id_ = std::make_pair(b.sequence, b.time_s);
      prior_ = b.mixture.components.empty() ? std::optional<Gaussian3>{} : std::optional<Gaussian3>{b.roi};
    });
}

void PerceptionNode::OnFrame(const v1::Frame& f) {
  Observation obs = perception_.Process(FrameImage(f), prior_);
  obs.sequence = f.sequence();
  obs.time_s = f.time_s();
  obs.points.clear();  // diagnostics; not carried on the wire
  publisher_->Publish(obs);
  ++observations_;
}

}  // namespace palletdock::nodes
