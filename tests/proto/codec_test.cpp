// The codec: every message round-trips, and each kind of bad input is rejected with
// an error that names the field and the value.
#include "palletdock/proto/codec.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace palletdock::proto {
namespace {
namespace v1 = palletdock::v1;

Belief TwoComponentBelief() {
  Belief b;
  b.sequence = 42;
  b.time_s = 12.5;
  Eigen::Matrix3d c;
  c << 0.01, 0.002, 0.0, 0.002, 0.02, 0.001, 0.0, 0.001, 0.003;
  b.mixture.components.push_back({0.7, {Eigen::Vector3d(3.0, 0.1, 0.05), c}, "R-M-L"});
  b.mixture.components.push_back({0.3, {Eigen::Vector3d(3.1, -0.2, -0.02), 2.0 * c}, "M-L"});
  b.roi = b.mixture.MomentMatched();
  b.lost = false;
  return b;
}

Observation AnObservation() {
  Observation o;
  o.sequence = 7;
  o.time_s = 3.25;
  o.status = ObservationStatus::kAmbiguous;
  o.message = "two close hypotheses";
  PoseHypothesis h;
  h.X_VP = {2.5, 0.3, 0.1};
  h.covariance = Eigen::Vector3d(1e-4, 2e-4, 3e-5).asDiagonal();
  h.log_likelihood = -12.25;
  h.label = "R-M-L";
  h.segment_of_block = {0, 1, -1};
  o.hypotheses = {h, h};
  Eigen::Matrix<double, 3, 4> sens;
  sens << 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.5;
  o.hypotheses[0].calibration_sensitivity = sens;  // the second hypothesis has none
  Eigen::Matrix<double, 3, 9> sizes;
  for (int k = 0; k < 27; ++k) sizes(k / 9, k % 9) = 0.25 * k - 3.0;
  o.hypotheses[1].size_sensitivity = sizes;  // and only the second one has these
  o.hypotheses[1].label = "M-L";
  o.hypotheses[1].anchor_covariance = Eigen::Vector3d(4e-4, 9e-4, 2.5e-3).asDiagonal();
  o.processing_time_s = 0.012;
  return o;
}

template <class T>
T RoundTrip(const T& value) {
  const std::string bytes = EncodeEnvelope(Wrap("t", value));
  std::string topic;
  T back = DecodeAs<T>(bytes, {}, &topic);
  EXPECT_EQ(topic, "t");
  return back;
}

void ExpectRejected(const v1::Envelope& e, const std::string& field, const std::string& value_text) {
  try {
    DecodeEnvelope(EncodeEnvelope(e));
    FAIL() << "accepted; expected a rejection naming " << field;
  } catch (const ValidationError& error) {
    EXPECT_EQ(error.field(), field) << error.what();
    EXPECT_NE(std::string(error.what()).find(value_text), std::string::npos) << error.what();
  }
}

TEST(Codec, BeliefRoundTripsExactly) {
  const Belief b = TwoComponentBelief();
  const Belief r = RoundTrip(b);
  EXPECT_EQ(r.sequence, b.sequence);
  EXPECT_EQ(r.time_s, b.time_s);
  ASSERT_EQ(r.mixture.components.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(r.mixture.components[i].weight, b.mixture.components[i].weight);
    EXPECT_EQ(r.mixture.components[i].gaussian.mean, b.mixture.components[i].gaussian.mean);
    EXPECT_EQ(r.mixture.components[i].gaussian.covariance, b.mixture.components[i].gaussian.covariance);
    EXPECT_EQ(r.mixture.components[i].label, b.mixture.components[i].label);
  }
  EXPECT_EQ(r.roi.mean, b.roi.mean);
  EXPECT_EQ(r.roi.covariance, b.roi.covariance);
  EXPECT_FALSE(r.lost);
}

TEST(Codec, LostBeliefWithoutComponentsRoundTrips) {
  Belief b;
  b.lost = true;
  b.lost_reason = "5 misses";
  b.time_s = 1.0;
  const Belief r = RoundTrip(b);
  EXPECT_TRUE(r.lost);
  EXPECT_EQ(r.lost_reason, "5 misses");
  EXPECT_TRUE(r.mixture.components.empty());
}

TEST(Codec, ObservationRoundTripsExactly) {
  const Observation o = AnObservation();
  const Observation r = RoundTrip(o);
  EXPECT_EQ(r.status, o.status);
  EXPECT_EQ(r.message, o.message);
  EXPECT_EQ(r.sequence, o.sequence);
  EXPECT_EQ(r.time_s, o.time_s);
  EXPECT_EQ(r.processing_time_s, o.processing_time_s);
  ASSERT_EQ(r.hypotheses.size(), 2u);
  EXPECT_EQ(r.hypotheses[1].label, "M-L");
  EXPECT_EQ(r.hypotheses[0].X_VP.x, 2.5);
  EXPECT_EQ(r.hypotheses[0].X_VP.theta, 0.1);
  EXPECT_EQ(r.hypotheses[0].covariance, o.hypotheses[0].covariance);
  EXPECT_EQ(r.hypotheses[0].log_likelihood, -12.25);
  EXPECT_EQ(r.hypotheses[0].segment_of_block, (std::vector<int>{0, 1, -1}));
  ASSERT_TRUE(r.hypotheses[0].calibration_sensitivity.has_value());
  EXPECT_EQ(*r.hypotheses[0].calibration_sensitivity, *o.hypotheses[0].calibration_sensitivity);
  EXPECT_FALSE(r.hypotheses[1].calibration_sensitivity.has_value());
  EXPECT_FALSE(r.hypotheses[0].size_sensitivity.has_value());
  ASSERT_TRUE(r.hypotheses[1].size_sensitivity.has_value());
  EXPECT_EQ(*r.hypotheses[1].size_sensitivity, *o.hypotheses[1].size_sensitivity);
  EXPECT_FALSE(r.hypotheses[0].anchor_covariance.has_value());
  ASSERT_TRUE(r.hypotheses[1].anchor_covariance.has_value());
  EXPECT_EQ(*r.hypotheses[1].anchor_covariance, *o.hypotheses[1].anchor_covariance);
  EXPECT_FALSE(r.none_log_likelihood.has_value());  // absent stays absent
  Observation with_none = o;
  with_none.none_log_likelihood = -3.75;
  const Observation rn = RoundTrip(with_none);
  ASSERT_TRUE(rn.none_log_likelihood.has_value());
  EXPECT_EQ(*rn.none_log_likelihood, -3.75);
}

TEST(Codec, NoneLogLikelihoodNotFiniteIsNamed) {
  v1::Envelope e = Wrap("t", AnObservation());
  e.mutable_observation()->set_none_log_likelihood(std::nan(""));
  ExpectRejected(e, "observation.none_log_likelihood", "nan");
}

TEST(Codec, CalibrationSensitivityOfWrongSizeOrNotFiniteIsNamed) {
  v1::Envelope e = Wrap("t", AnObservation());
  e.mutable_observation()->mutable_hypotheses(0)->mutable_calibration_sensitivity()->RemoveLast();
  ExpectRejected(e, "observation.hypotheses[0].calibration_sensitivity", "has 11 values; expected 12 or none");
  v1::Envelope n = Wrap("t", AnObservation());
  n.mutable_observation()->mutable_hypotheses(0)->set_calibration_sensitivity(5, std::nan(""));
  ExpectRejected(n, "observation.hypotheses[0].calibration_sensitivity[5]", "nan");
}

TEST(Codec, AnchorCovarianceOfWrongSizeOrNotPositiveDefiniteIsNamed) {
  v1::Envelope e = Wrap("t", AnObservation());
  e.mutable_observation()->mutable_hypotheses(1)->mutable_anchor_covariance()->RemoveLast();
  ExpectRejected(e, "observation.hypotheses[1].anchor_covariance", "has 8 entries, expected 9");
  v1::Envelope n = Wrap("t", AnObservation());
  n.mutable_observation()->mutable_hypotheses(1)->set_anchor_covariance(4, -1e-4);
  ExpectRejected(n, "observation.hypotheses[1].anchor_covariance", "positive");
}

TEST(Codec, SizeSensitivityOfWrongSizeOrNotFiniteIsNamed) {
  v1::Envelope e = Wrap("t", AnObservation());
  e.mutable_observation()->mutable_hypotheses(1)->mutable_size_sensitivity()->RemoveLast();
  ExpectRejected(e, "observation.hypotheses[1].size_sensitivity", "has 26 values; expected 27 or none");
  v1::Envelope n = Wrap("t", AnObservation());
  n.mutable_observation()->mutable_hypotheses(1)->set_size_sensitivity(20, std::numeric_limits<double>::infinity());
  ExpectRejected(n, "observation.hypotheses[1].size_sensitivity[20]", "inf");
}

TEST(Codec, EveryObservationStatusMapsToItself) {
  for (int s = 0; s <= static_cast<int>(ObservationStatus::kUnobservable); ++s) {
    Observation o = AnObservation();
    o.status = static_cast<ObservationStatus>(s);
    EXPECT_EQ(static_cast<int>(RoundTrip(o).status), s);
    EXPECT_EQ(static_cast<int>(ToProto(o).status()), s);
  }
}

TEST(Codec, OdometryRoundTripsExactly) {
  OdometryReading r;
  r.sequence = 3;
  r.time_s = 4.5;
  r.u = {0.2, -0.01, 0.03};
  r.covariance = ControlCovariance(MotionNoise{}, r.u);
  r.path_length_m = 0.21;
  const OdometryReading back = RoundTrip(r);
  EXPECT_EQ(back.u.Vector(), r.u.Vector());
  EXPECT_EQ(back.covariance, r.covariance);
  EXPECT_EQ(back.path_length_m, r.path_length_m);
  EXPECT_EQ(back.time_s, r.time_s);
  EXPECT_EQ(back.sequence, r.sequence);
}

TEST(Codec, MessageOnlyTypesRoundTrip) {
  v1::Frame f;
  f.set_encoding("rgb8");
  f.set_width(4);
  f.set_height(2);
  f.set_data(std::string(24, '\x7f'));
  f.set_time_s(1.0);
  f.set_sequence(9);
  EXPECT_EQ(RoundTrip(f).SerializeAsString(), f.SerializeAsString());

  v1::PlanRequest q;
  *q.mutable_belief() = ToProto(TwoComponentBelief());
  q.mutable_options()->set_policy("greedy");
  q.mutable_options()->set_accepted_failure_probability(1e-3);
  q.set_request_id(5);
  EXPECT_EQ(RoundTrip(q).SerializeAsString(), q.SerializeAsString());

  v1::Plan p;
  v1::Posture* posture = p.add_postures();
  posture->mutable_target()->set_x_m(1.5);
  posture->set_frames(3);
  posture->set_kind(v1::POSTURE_KIND_MEASURE);
  p.set_decision(v1::DECISION_MEASURE);
  p.set_p_fail(2e-4);
  p.set_log10_p_fail(std::log10(2e-4));
  p.set_expected_time_s(20.0);
  p.set_request_id(5);
  EXPECT_EQ(RoundTrip(p).SerializeAsString(), p.SerializeAsString());

  v1::PostureCommand c;
  c.set_decision(v1::DECISION_DOCK);
  *c.mutable_posture() = *posture;
  c.set_time_s(2.0);
  EXPECT_EQ(RoundTrip(c).SerializeAsString(), c.SerializeAsString());

  v1::Heartbeat h;
  h.set_node("planner");
  h.set_incarnation(77);
  h.set_state(v1::NODE_STATE_RUNNING);
  EXPECT_EQ(RoundTrip(h).SerializeAsString(), h.SerializeAsString());
}

TEST(Codec, GarbageAndTruncatedBytesAreMalformed) {
  EXPECT_THROW(DecodeEnvelope("\xff\xff\xff\xff garbage"), MalformedMessage);
  const std::string good = EncodeEnvelope(Wrap("belief", TwoComponentBelief()));
  EXPECT_THROW(DecodeEnvelope(std::string_view(good).substr(0, good.size() / 2)), MalformedMessage);
  EXPECT_EQ(CheckUntrustedBytes(std::string_view(good).substr(0, good.size() - 3)), v1::ERROR_CODE_MALFORMED);
  EXPECT_EQ(CheckUntrustedBytes(good), v1::ERROR_CODE_OK);
}

TEST(Codec, OversizedBytesAreMalformedBeforeParsing) {
  ValidationContext c;
  c.limits.max_message_bytes = 100;
  const std::string good = EncodeEnvelope(Wrap("belief", TwoComponentBelief()));
  ASSERT_GT(good.size(), 100u);
  try {
    DecodeEnvelope(good, c);
    FAIL();
  } catch (const MalformedMessage& e) {
    EXPECT_NE(std::string(e.what()).find("more than the limit 100"), std::string::npos) << e.what();
  }
}

TEST(Codec, WrongVersionIsNamed) {
  v1::Envelope e = Wrap("belief", TwoComponentBelief());
  e.set_version(2);
  EXPECT_THROW(DecodeEnvelope(EncodeEnvelope(e)), WrongVersion);
  ExpectRejected(e, "envelope.version", "protocol version 2");
}

TEST(Codec, NanInAMeanIsNamed) {
  v1::Envelope e = Wrap("belief", TwoComponentBelief());
  e.mutable_belief()->mutable_components(1)->mutable_mean()->set_y_m(std::numeric_limits<double>::quiet_NaN());
  ExpectRejected(e, "belief.components[1].mean.y_m", "nan");
}

TEST(Codec, NonPositiveDefiniteCovarianceIsNamed) {
  v1::Envelope e = Wrap("belief", TwoComponentBelief());
  // diag(1, 1, -1): symmetric, indefinite.
  auto* cov = e.mutable_belief()->mutable_components(0)->mutable_covariance();
  for (int i = 0; i < 9; ++i) cov->Set(i, i % 4 == 0 ? 1.0 : 0.0);
  cov->Set(8, -1.0);
  ExpectRejected(e, "belief.components[0].covariance", "not positive definite (smallest eigenvalue -1)");
}

TEST(Codec, AsymmetricCovarianceIsNamed) {
  v1::Envelope e = Wrap("belief", TwoComponentBelief());
  e.mutable_belief()->mutable_components(0)->mutable_covariance()->Set(1, 0.5);
  ExpectRejected(e, "belief.components[0].covariance", "not symmetric");
}

TEST(Codec, WeightsNotSummingToOneAreNamed) {
  v1::Envelope e = Wrap("belief", TwoComponentBelief());
  e.mutable_belief()->mutable_components(1)->set_weight(0.2);
  ExpectRejected(e, "belief.components[].weight", "weights sum to 0.9");
}

TEST(Codec, CovarianceOfWrongSizeIsNamed) {
  v1::Envelope e = Wrap("belief", TwoComponentBelief());
  e.mutable_belief()->mutable_components(0)->mutable_covariance()->RemoveLast();
  ExpectRejected(e, "belief.components[0].covariance", "has 8 entries, expected 9");
}

TEST(Codec, TooManyComponentsAreNamed) {
  v1::Envelope e = Wrap("belief", TwoComponentBelief());
  v1::Belief* b = e.mutable_belief();
  while (b->components_size() <= 64) *b->add_components() = b->components(0);
  ExpectRejected(e, "belief.components", "65 entries, more than the limit 64");
}

TEST(Codec, EnumOutOfRangeIsNamed) {
  v1::Envelope e = Wrap("observation", AnObservation());
  e.mutable_observation()->set_status(static_cast<v1::ObservationStatus>(17));
  ExpectRejected(e, "observation.status", "enum value 17 out of range");
}

TEST(Codec, ImageBytesMustMatchTheSize) {
  v1::Frame f;
  f.set_encoding("mono8");
  f.set_width(10);
  f.set_height(10);
  f.set_data(std::string(99, '\0'));
  ExpectRejected(Wrap("frame", f), "frame.data", "99 bytes, expected width*height*channels = 100");
  f.set_encoding("yuv422");
  ExpectRejected(Wrap("frame", f), "frame.encoding", "unknown encoding \"yuv422\"");
}

TEST(Codec, TimesMustBePlausible) {
  Belief b = TwoComponentBelief();
  b.time_s = -1.0;
  ExpectRejected(Wrap("belief", b), "belief.time_s", "negative (-1)");
  b.time_s = 100.0;
  ValidationContext c;
  c.now_s = 10.0;
  try {
    DecodeEnvelope(EncodeEnvelope(Wrap("belief", b)), c);
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), "belief.time_s");
    EXPECT_NE(std::string(e.what()).find("100 s is more than 1 s ahead"), std::string::npos) << e.what();
  }
  // Within the allowed lead (1 s) it is accepted.
  b.time_s = 10.5;
  EXPECT_NO_THROW(DecodeEnvelope(EncodeEnvelope(Wrap("belief", b)), c));
}

TEST(Codec, PlanRequestNeedsABeliefAndAnId) {
  v1::PlanRequest q;
  q.set_request_id(0);
  *q.mutable_belief() = ToProto(TwoComponentBelief());
  ExpectRejected(Wrap("plan_request", q), "plan_request.request_id", "non-zero (0)");
  q.set_request_id(1);
  q.clear_belief();
  ExpectRejected(Wrap("plan_request", q), "plan_request.belief", "missing");
  *q.mutable_belief() = ToProto(TwoComponentBelief());
  q.mutable_options()->set_accepted_failure_probability(1.5);
  ExpectRejected(Wrap("plan_request", q), "plan_request.options.accepted_failure_probability", "(1.5)");
}

TEST(Codec, EmptyEnvelopeHasNoBody) {
  v1::Envelope e;
  e.set_version(kProtocolVersion);
  ExpectRejected(e, "envelope.body", "not set");
}

TEST(Codec, DecodeAsRefusesAnotherBody) {
  const std::string bytes = EncodeEnvelope(Wrap("observation", AnObservation()));
  EXPECT_THROW(DecodeAs<Belief>(bytes), ValidationError);
}

}  // namespace
}  // namespace palletdock::proto
