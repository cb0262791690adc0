// Writes fuzz/corpus/'s seed inputs: valid messages of each kind (ok_*) and one input
// per kind of bad input (bad_<error code>_<what>), as the corpus test expects.
// Usage: seed_corpus DIR
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <string>

#include "palletdock/proto/codec.h"

namespace v1 = palletdock::v1;
using palletdock::proto::EncodeEnvelope;
using palletdock::proto::Wrap;

namespace {
void Put(const std::string& dir, const std::string& name, const std::string& bytes) {
  std::ofstream(dir + "/" + name, std::ios::binary) << bytes;
}

palletdock::Belief ABelief() {
  palletdock::Belief b;
  b.sequence = 1;
  b.time_s = 2.0;
  const Eigen::Matrix3d c = Eigen::Vector3d(0.01, 0.02, 0.003).asDiagonal();
  b.mixture.components.push_back({0.6, {Eigen::Vector3d(3.0, 0.1, 0.05), c}, "R-M-L"});
  b.mixture.components.push_back({0.4, {Eigen::Vector3d(3.1, -0.1, 0.0), c}, "M-L"});
  b.roi = b.mixture.MomentMatched();
  return b;
}
}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: seed_corpus DIR\n");
    return 2;
  }
  const std::string dir = argv[1];
  const v1::Envelope belief = Wrap("belief", ABelief());
  Put(dir, "ok_belief", EncodeEnvelope(belief));

  palletdock::Observation o;
  o.status = palletdock::ObservationStatus::kOk;
  o.time_s = 1.0;
  palletdock::PoseHypothesis h;
  h.X_VP = {2.0, 0.1, 0.02};
  h.covariance = Eigen::Vector3d(1e-4, 1e-4, 1e-5).asDiagonal();
  h.segment_of_block = {0, 1, 2};
  o.hypotheses = {h};
  Put(dir, "ok_observation", EncodeEnvelope(Wrap("observation", o)));

  palletdock::proto::OdometryReading r;
  r.u = {0.2, 0.0, 0.01};
  r.covariance = palletdock::ControlCovariance(palletdock::MotionNoise{}, r.u);
  r.time_s = 1.5;
  Put(dir, "ok_odometry", EncodeEnvelope(Wrap("odometry", r)));

  v1::PlanRequest q;
  *q.mutable_belief() = belief.belief();
  q.set_request_id(1);
  Put(dir, "ok_plan_request", EncodeEnvelope(Wrap("plan_request", q)));

  v1::Frame f;
  f.set_encoding("mono8");
  f.set_width(4);
  f.set_height(3);
  f.set_data(std::string(12, '\x10'));
  Put(dir, "ok_frame", EncodeEnvelope(Wrap("frame", f)));

  v1::Heartbeat hb;
  hb.set_node("estimator");
  hb.set_incarnation(5);
  Put(dir, "ok_heartbeat", EncodeEnvelope(Wrap("heartbeat", hb)));

  const std::string good = EncodeEnvelope(belief);
  Put(dir, "bad_malformed_garbage", "\xff\xfe\xfd garbage bytes \x01\x02");
  Put(dir, "bad_malformed_truncated", good.substr(0, good.size() - 5));

  v1::Envelope e = belief;
  e.set_version(7);
  Put(dir, "bad_wrongversion_7", EncodeEnvelope(e));

  e = belief;
  e.mutable_belief()->mutable_components(0)->mutable_mean()->set_x_m(std::numeric_limits<double>::quiet_NaN());
  Put(dir, "bad_invalidargument_nan", EncodeEnvelope(e));

  e = belief;
  e.mutable_belief()->mutable_components(0)->mutable_covariance()->Set(8, -0.1);
  Put(dir, "bad_invalidargument_not_psd", EncodeEnvelope(e));

  e = belief;
  e.mutable_belief()->mutable_components(0)->set_weight(0.9);
  Put(dir, "bad_invalidargument_weights", EncodeEnvelope(e));

  e = belief;
  e.mutable_belief()->mutable_components(0)->mutable_covariance()->Add(0.0);
  Put(dir, "bad_invalidargument_cov_size", EncodeEnvelope(e));
  return 0;
}
