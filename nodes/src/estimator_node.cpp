#include "palletdock/nodes/estimator_node.h"

namespace palletdock::nodes {

EstimatorNode::EstimatorNode(zmq::context_t& context, NodeOptions options, const EstimatorNodeEndpoints& e,
                             estimator::Estimator& estimator, double republish_period_s)
    : estimator_(estimator), node_(context, std::move(options)) {
  publisher_.emplace(node_.Advertise<Belief>(streams::Beliefs(), e.beliefs));
  if (!e.heartbeats.empty()) node_.EnableHeartbeat(e.heartbeats);
  node_.Subscribe<Observation>(streams::Observations(), e.observations, [this](const Observation& o) {
    try {
      estimator_.Update(o);
      ++updates_;
      PublishBelief();
    } catch (const ValidationError& error) {
      ++rejected_;
      last_error_ = error.what();
    }
  });
  node_.Subscribe<proto::OdometryReading>(streams::Odometry(), e.odometry, [this](const proto::OdometryReading& r) {
    try {
      estimator_.Predict(r.u, r.covariance, r.duration_s);
      ++predictions_;
      PublishBelief();
    } catch (const ValidationError& error) {
      ++rejected_;
      last_error_ = error.what();
    }
  });
  if (republish_period_s > 0.0) node_.Every(republish_period_s, [this] { PublishBelief(); });
}

void EstimatorNode::PublishBelief() {
  publisher_->Publish(estimator_.belief());
  ++published_;
}

}  // namespace palletdock::nodes
