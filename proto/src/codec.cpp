#include "palletdock/proto/codec.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>

#include <Eigen/Eigenvalues>
#include <cassert>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>

namespace palletdock::proto {
namespace v1 = palletdock::v1;

namespace {


std::string Idx(const std::string& field, int i) { return field + "[" + std::to_string(i) + "]"; }

void CheckFinite(double v, const std::string& field) {
  if (!std::isfinite(v)) throw ValidationError(field, "not finite (" + FormatNumber(v) + ")");
}

void CheckNonNegative(double v, const std::string& field) {
  CheckFinite(v, field);
  if (v < 0.0) throw ValidationError(field, "negative (" + FormatNumber(v) + ")");
}

void CheckString(const std::string& s, const ValidationContext& c, const std::string& field) {
  if (s.size() > c.limits.max_string_bytes)
    throw ValidationError(field, std::to_string(s.size()) + " bytes, more than the limit " +
                                     std::to_string(c.limits.max_string_bytes));
}

void CheckTime(double t, const ValidationContext& c, const std::string& field) {
  CheckNonNegative(t, field);
  if (c.now_s && t > *c.now_s + c.limits.max_future_s)
    throw ValidationError(field, FormatNumber(t) + " s is more than " + FormatNumber(c.limits.max_future_s) +
                                     " s ahead of the receiver's clock (" + FormatNumber(*c.now_s) + " s)");
}

void CheckCount(std::size_t n, std::size_t limit, const std::string& field) {
  if (n > limit)
    throw ValidationError(field, std::to_string(n) + " entries, more than the limit " + std::to_string(limit));
}

void CheckPose(const v1::Pose2& p, const std::string& field) {
  CheckFinite(p.x_m(), field + ".x_m");
  CheckFinite(p.y_m(), field + ".y_m");
  CheckFinite(p.theta_rad(), field + ".theta_rad");
}

void CheckCovarianceSize(const google::protobuf::RepeatedField<double>& v, const std::string& field) {
  if (v.size() != 9)
    throw ValidationError(field, "has " + std::to_string(v.size()) + " entries, expected 9 (3x3 row-major)");
}

// 9 entries, finite, symmetric, positive definite.
void CheckCovariance(const google::protobuf::RepeatedField<double>& v, const std::string& field) {
  CheckCovarianceSize(v, field);
  ValidateCovariance(MatrixFromRowMajor(v), field);
}

template <class Enum>
void CheckEnum(int value, bool (*is_valid)(int), const std::string& field) {
  if (!is_valid(value)) throw ValidationError(field, "enum value " + std::to_string(value) + " out of range");
}

void CheckGaussian(const v1::Gaussian3& g, const std::string& field) {
  CheckPose(g.mean(), field + ".mean");
  CheckCovariance(g.covariance(), field + ".covariance");
}

void CheckPosture(const v1::Posture& p, const ValidationContext& c, const std::string& field) {
  CheckPose(p.target(), field + ".target");
  if (p.frames() > c.limits.max_frames_per_posture)
    throw ValidationError(field + ".frames", std::to_string(p.frames()) + " more than the limit " +
                                                 std::to_string(c.limits.max_frames_per_posture));
  CheckEnum<v1::PostureKind>(p.kind(), v1::PostureKind_IsValid, field + ".kind");
}

}  // namespace

void Limits::Validate() const {
  auto positive = [](std::size_t v, const char* f) {
    if (v == 0) throw ValidationError(std::string("limits.") + f, "must be > 0 (0)");
  };
  positive(max_message_bytes, "max_message_bytes");
  positive(max_components, "max_components");
  positive(max_hypotheses, "max_hypotheses");
  positive(max_postures, "max_postures");
  positive(max_string_bytes, "max_string_bytes");
  positive(max_image_side_px, "max_image_side_px");
  positive(max_frames_per_posture, "max_frames_per_posture");
  CheckNonNegative(max_future_s, "limits.max_future_s");
}

int ChannelsOf(std::string_view encoding) {
  if (encoding == "rgb8" || encoding == "bgr8") return 3;
  if (encoding == "mono8") return 1;
  return 0;
}

void ValidateFrame(const v1::Frame& m, const ValidationContext& c, const std::string& f) {
  CheckString(m.encoding(), c, f + ".encoding");
  const int channels = ChannelsOf(m.encoding());
  if (channels == 0)
    throw ValidationError(f + ".encoding", "unknown encoding \"" + m.encoding() + "\" (rgb8, bgr8, mono8)");
  if (m.width() == 0 || m.width() > c.limits.max_image_side_px)
    throw ValidationError(f + ".width", std::to_string(m.width()) + " px not in [1, " +
                                            std::to_string(c.limits.max_image_side_px) + "]");
  if (m.height() == 0 || m.height() > c.limits.max_image_side_px)
    throw ValidationError(f + ".height", std::to_string(m.height()) + " px not in [1, " +
                                             std::to_string(c.limits.max_image_side_px) + "]");
  const std::uint64_t expected = std::uint64_t{m.width()} * m.height() * static_cast<std::uint64_t>(channels);
  if (m.data().size() != expected)
    throw ValidationError(f + ".data", std::to_string(m.data().size()) + " bytes, expected width*height*channels = " +
                                           std::to_string(expected));
  CheckTime(m.time_s(), c, f + ".time_s");
}

void ValidateOdometry(const v1::Odometry& m, const ValidationContext& c, const std::string& f) {
  CheckFinite(m.tx_m(), f + ".tx_m");
  CheckFinite(m.ty_m(), f + ".ty_m");
  CheckFinite(m.phi_rad(), f + ".phi_rad");
  CheckCovarianceSize(m.covariance(), f + ".covariance");
  // Standing still may be reported with an exactly zero covariance; anything else must
  // be a proper covariance.
  bool all_zero = true;
  for (double v : m.covariance()) all_zero = all_zero && v == 0.0;
  if (!all_zero) ValidateCovariance(MatrixFromRowMajor(m.covariance()), f + ".covariance");
  CheckNonNegative(m.path_length_m(), f + ".path_length_m");
  CheckNonNegative(m.duration_s(), f + ".duration_s");
  CheckTime(m.time_s(), c, f + ".time_s");
}

void ValidateObservation(const v1::Observation& m, const ValidationContext& c, const std::string& f) {
  CheckEnum<v1::ObservationStatus>(m.status(), v1::ObservationStatus_IsValid, f + ".status");
  CheckString(m.message(), c, f + ".message");
  CheckCount(static_cast<std::size_t>(m.hypotheses_size()), c.limits.max_hypotheses, f + ".hypotheses");
  const bool has_pose =
      m.status() == v1::OBSERVATION_STATUS_OK || m.status() == v1::OBSERVATION_STATUS_AMBIGUOUS;
  if (has_pose && m.hypotheses_size() == 0)
    throw ValidationError(f + ".hypotheses", "empty, but status " + std::to_string(m.status()) + " says a pose was found");
  for (int i = 0; i < m.hypotheses_size(); ++i) {
    const v1::PoseHypothesis& h = m.hypotheses(i);
    const std::string hf = Idx(f + ".hypotheses", i);
    CheckPose(h.pose(), hf + ".pose");
    CheckCovariance(h.covariance(), hf + ".covariance");
    CheckFinite(h.log_likelihood(), hf + ".log_likelihood");
    CheckString(h.label(), c, hf + ".label");
    CheckCount(static_cast<std::size_t>(h.segment_of_block_size()), 3, hf + ".segment_of_block");
    for (int j = 0; j < h.segment_of_block_size(); ++j)
      if (h.segment_of_block(j) < -1)
        throw ValidationError(Idx(hf + ".segment_of_block", j),
                              std::to_string(h.segment_of_block(j)) + " is neither a segment index nor -1");
    if (h.calibration_sensitivity_size() != 0 && h.calibration_sensitivity_size() != 12)
      throw ValidationError(hf + ".calibration_sensitivity",
                            "has " + std::to_string(h.calibration_sensitivity_size()) + " values; expected 12 or none");
    for (int j = 0; j < h.calibration_sensitivity_size(); ++j)
      CheckFinite(h.calibration_sensitivity(j), Idx(hf + ".calibration_sensitivity", j));
    if (h.size_sensitivity_size() != 0 && h.size_sensitivity_size() != 3 * kSizeParameters)
      throw ValidationError(hf + ".size_sensitivity",
                            "has " + std::to_string(h.size_sensitivity_size()) + " values; expected 27 or none");
    for (int j = 0; j < h.size_sensitivity_size(); ++j)
      CheckFinite(h.size_sensitivity(j), Idx(hf + ".size_sensitivity", j));
    if (h.posture_covariance_size() != 0) {
      CheckCovarianceSize(h.posture_covariance(), hf + ".posture_covariance");
      ValidateCovariance(MatrixFromRowMajor(h.posture_covariance()), hf + ".posture_covariance",
                         /*semidefinite_ok=*/true);
    }
    if (h.anchor_covariance_size() != 0) CheckCovariance(h.anchor_covariance(), hf + ".anchor_covariance");
  }
  if (m.has_none_log_likelihood()) CheckFinite(m.none_log_likelihood(), f + ".none_log_likelihood");
  CheckTime(m.time_s(), c, f + ".time_s");
  CheckNonNegative(m.processing_time_s(), f + ".processing_time_s");
}

void ValidateBelief(const v1::Belief& m, const ValidationContext& c, const std::string& f) {
  CheckCount(static_cast<std::size_t>(m.components_size()), c.limits.max_components, f + ".components");
  for (int i = 0; i < m.components_size(); ++i) {
    const std::string cf = Idx(f + ".components", i);
    CheckPose(m.components(i).mean(), cf + ".mean");
    CheckCovarianceSize(m.components(i).covariance(), cf + ".covariance");
    CheckString(m.components(i).label(), c, cf + ".label");
  }
  if (m.has_roi()) CheckGaussian(m.roi(), f + ".roi");
  // Sizes are checked above, so the mixture can be built for the model's own checks.
  if (!m.lost() || m.components_size() > 0) {
    GaussianMixture mixture;
    for (const v1::MixtureComponent& c : m.components()) mixture.components.push_back(FromProto(c));
    mixture.Validate(f);
  }
  CheckString(m.lost_reason(), c, f + ".lost_reason");
  CheckTime(m.time_s(), c, f + ".time_s");
}

void ValidatePlanRequest(const v1::PlanRequest& m, const ValidationContext& c, const std::string& f) {
  if (m.request_id() == 0) throw ValidationError(f + ".request_id", "must be non-zero (0)");
  if (!m.has_belief()) throw ValidationError(f + ".belief", "missing");
  ValidateBelief(m.belief(), c, f + ".belief");
  const v1::PlanOptions& o = m.options();
  CheckString(o.policy(), c, f + ".options.policy");
  const double p = o.accepted_failure_probability();
  if (!std::isfinite(p) || p < 0.0 || p >= 1.0)
    throw ValidationError(f + ".options.accepted_failure_probability", "not in [0, 1) (" + FormatNumber(p) + ")");
  if (o.max_postures() > c.limits.max_postures)
    throw ValidationError(f + ".options.max_postures", std::to_string(o.max_postures()) + " more than the limit " +
                                                           std::to_string(c.limits.max_postures));
  CheckNonNegative(o.time_budget_s(), f + ".options.time_budget_s");
}

void ValidatePlan(const v1::Plan& m, const ValidationContext& c, const std::string& f) {
  CheckCount(static_cast<std::size_t>(m.postures_size()), c.limits.max_postures, f + ".postures");
  for (int i = 0; i < m.postures_size(); ++i) CheckPosture(m.postures(i), c, Idx(f + ".postures", i));
  CheckEnum<v1::Decision>(m.decision(), v1::Decision_IsValid, f + ".decision");
  const double p = m.p_fail();
  if (!std::isfinite(p) || p < 0.0 || p > 1.0) throw ValidationError(f + ".p_fail", "not in [0, 1] (" + FormatNumber(p) + ")");
  if (std::isnan(m.log10_p_fail()) || m.log10_p_fail() > 0.0)
    throw ValidationError(f + ".log10_p_fail", "not in [-inf, 0] (" + FormatNumber(m.log10_p_fail()) + ")");
  CheckNonNegative(m.expected_time_s(), f + ".expected_time_s");
  CheckString(m.reason(), c, f + ".reason");
  CheckEnum<v1::ErrorCode>(m.error_code(), v1::ErrorCode_IsValid, f + ".error_code");
  CheckString(m.error_message(), c, f + ".error_message");
  CheckEnum<v1::PlanStatus>(m.status(), v1::PlanStatus_IsValid, f + ".status");
  CheckString(m.policy(), c, f + ".policy");
  const double a = m.accept_probability();
  if (!std::isfinite(a) || a < 0.0 || a > 1.0)
    throw ValidationError(f + ".accept_probability", "not in [0, 1] (" + FormatNumber(a) + ")");
  CheckNonNegative(m.path_length_m(), f + ".path_length_m");
  CheckCount(static_cast<std::size_t>(m.stops_size()), c.limits.max_postures, f + ".stops");
  for (int i = 0; i < m.stops_size(); ++i) {
    const std::string sf = Idx(f + ".stops", i);
    CheckPose(m.stops(i).vehicle_in_pallet(), sf + ".vehicle_in_pallet");
    if (m.stops(i).frames() > c.limits.max_frames_per_posture)
      throw ValidationError(sf + ".frames", std::to_string(m.stops(i).frames()) + " more than the limit " +
                                                std::to_string(c.limits.max_frames_per_posture));
  }
  if (m.dock_frames() > c.limits.max_frames_per_posture)
    throw ValidationError(f + ".dock_frames", std::to_string(m.dock_frames()) + " more than the limit " +
                                                  std::to_string(c.limits.max_frames_per_posture));
  const double r = m.dock_risk();
  if (!std::isfinite(r) || r < 0.0 || r > 1.0)
    throw ValidationError(f + ".dock_risk", "not in [0, 1] (" + FormatNumber(r) + ")");
  const double k = m.check_sigmas();
  if (!std::isfinite(k) || k < 0.0 || k > 10.0)
    throw ValidationError(f + ".check_sigmas", "not in [0, 10] (" + FormatNumber(k) + ")");
}

void ValidatePostureCommand(const v1::PostureCommand& m, const ValidationContext& c, const std::string& f) {
  CheckEnum<v1::Decision>(m.decision(), v1::Decision_IsValid, f + ".decision");
  if (m.has_posture()) CheckPosture(m.posture(), c, f + ".posture");
  CheckString(m.reason(), c, f + ".reason");
  CheckTime(m.time_s(), c, f + ".time_s");
  CheckTime(m.belief_time_s(), c, f + ".belief_time_s");
}

void ValidateHeartbeat(const v1::Heartbeat& m, const ValidationContext& c, const std::string& f) {
  if (m.node().empty()) throw ValidationError(f + ".node", "empty");
  CheckString(m.node(), c, f + ".node");
  CheckEnum<v1::NodeState>(m.state(), v1::NodeState_IsValid, f + ".state");
  CheckString(m.status(), c, f + ".status");
  CheckTime(m.time_s(), c, f + ".time_s");
}

void ValidateEnvelope(const v1::Envelope& e, const ValidationContext& c) {
  if (e.version() != kProtocolVersion)
    throw WrongVersion("envelope.version",
                       "protocol version " + std::to_string(e.version()) + ", expected " + std::to_string(kProtocolVersion));
  CheckString(e.topic(), c, "envelope.topic");
  switch (e.body_case()) {
    case v1::Envelope::kFrame: return ValidateFrame(e.frame(), c, "frame");
    case v1::Envelope::kOdometry: return ValidateOdometry(e.odometry(), c, "odometry");
    case v1::Envelope::kObservation: return ValidateObservation(e.observation(), c, "observation");
    case v1::Envelope::kBelief: return ValidateBelief(e.belief(), c, "belief");
    case v1::Envelope::kPlanRequest: return ValidatePlanRequest(e.plan_request(), c, "plan_request");
    case v1::Envelope::kPlan: return ValidatePlan(e.plan(), c, "plan");
    case v1::Envelope::kPostureCommand: return ValidatePostureCommand(e.posture_command(), c, "posture_command");
    case v1::Envelope::kHeartbeat: return ValidateHeartbeat(e.heartbeat(), c, "heartbeat");
    case v1::Envelope::BODY_NOT_SET: throw ValidationError("envelope.body", "not set");
  }
  throw ValidationError("envelope.body", "unknown body case " + std::to_string(static_cast<int>(e.body_case())));
}

v1::Envelope ParseEnvelope(std::string_view bytes, const Limits& limits) {
  if (bytes.size() > limits.max_message_bytes)
    throw MalformedMessage("envelope", std::to_string(bytes.size()) + " bytes, more than the limit " +
                                           std::to_string(limits.max_message_bytes));
  google::protobuf::io::ArrayInputStream raw(bytes.data(), static_cast<int>(bytes.size()));
  google::protobuf::io::CodedInputStream in(&raw);
  in.SetTotalBytesLimit(static_cast<int>(limits.max_message_bytes));
  in.SetRecursionLimit(16);
  v1::Envelope e;
  if (!e.ParseFromCodedStream(&in) || !in.ConsumedEntireMessage())
    throw MalformedMessage("envelope", "not a parsable palletdock.v1.Envelope (" + std::to_string(bytes.size()) +
                                           " bytes)");
  return e;
}

v1::Envelope DecodeEnvelope(std::string_view bytes, const ValidationContext& c) {
  v1::Envelope e = ParseEnvelope(bytes, c.limits);
  ValidateEnvelope(e, c);
  return e;
}

v1::ErrorCode ErrorCodeOf(const ValidationError& error) {
  if (dynamic_cast<const MalformedMessage*>(&error) != nullptr) return v1::ERROR_CODE_MALFORMED;
  if (dynamic_cast<const WrongVersion*>(&error) != nullptr) return v1::ERROR_CODE_WRONG_VERSION;
  return v1::ERROR_CODE_INVALID_ARGUMENT;
}

std::string EncodeEnvelope(const v1::Envelope& e) {
  std::string out;
  {
    google::protobuf::io::StringOutputStream raw(&out);
    google::protobuf::io::CodedOutputStream os(&raw);
    os.SetSerializationDeterministic(true);
    e.SerializeToCodedStream(&os);
  }
  return out;
}

// ---- conversions

Eigen::Matrix3d MatrixFromRowMajor(const google::protobuf::RepeatedField<double>& v) {
  assert(v.size() == 9);
  Eigen::Matrix3d m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m(i, j) = v.Get(3 * i + j);
  return m;
}

void MatrixToRowMajor(const Eigen::Matrix3d& m, google::protobuf::RepeatedField<double>* v) {
  v->Clear();
  v->Reserve(9);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) v->Add(m(i, j));
}

v1::Pose2 ToProto(const Pose2& p) {
  v1::Pose2 m;
  m.set_x_m(p.x);
  m.set_y_m(p.y);
  m.set_theta_rad(p.theta);
  return m;
}

Pose2 FromProto(const v1::Pose2& m) { return {m.x_m(), m.y_m(), m.theta_rad()}; }

v1::Gaussian3 ToProto(const Gaussian3& g) {
  v1::Gaussian3 m;
  *m.mutable_mean() = ToProto(Pose2::FromVector(g.mean));
  MatrixToRowMajor(g.covariance, m.mutable_covariance());
  return m;
}

Gaussian3 FromProto(const v1::Gaussian3& m) {
  return {FromProto(m.mean()).Vector(), MatrixFromRowMajor(m.covariance())};
}

v1::MixtureComponent ToProto(const MixtureComponent& c) {
  v1::MixtureComponent m;
  m.set_weight(c.weight);
  *m.mutable_mean() = ToProto(Pose2::FromVector(c.gaussian.mean));
  MatrixToRowMajor(c.gaussian.covariance, m.mutable_covariance());
  m.set_label(c.label);
  return m;
}

MixtureComponent FromProto(const v1::MixtureComponent& m) {
  return {m.weight(), {FromProto(m.mean()).Vector(), MatrixFromRowMajor(m.covariance())}, m.label()};
}

v1::Belief ToProto(const Belief& b) {
  v1::Belief m;
  for (const MixtureComponent& c : b.mixture.components) *m.add_components() = ToProto(c);
  m.set_sequence(b.sequence);
  m.set_time_s(b.time_s);
  *m.mutable_roi() = ToProto(b.roi);
  m.set_lost(b.lost);
  m.set_lost_reason(b.lost_reason);
  return m;
}

Belief FromProto(const v1::Belief& m) {
  Belief b;
  b.sequence = m.sequence();
  b.time_s = m.time_s();
  b.mixture.components.reserve(static_cast<std::size_t>(m.components_size()));
  for (const v1::MixtureComponent& c : m.components()) b.mixture.components.push_back(FromProto(c));
  if (m.has_roi()) b.roi = FromProto(m.roi());
  b.lost = m.lost();
  b.lost_reason = m.lost_reason();
  return b;
}

v1::Observation ToProto(const Observation& o) {
  v1::Observation m;
  m.set_status(static_cast<v1::ObservationStatus>(static_cast<int>(o.status)));
  m.set_message(o.message);
  for (const PoseHypothesis& h : o.hypotheses) {
    v1::PoseHypothesis* mh = m.add_hypotheses();
    *mh->mutable_pose() = ToProto(h.X_VP);
    MatrixToRowMajor(h.covariance, mh->mutable_covariance());
    mh->set_log_likelihood(h.log_likelihood);
    mh->set_label(h.label);
    for (int s : h.segment_of_block) mh->add_segment_of_block(s);
    if (h.calibration_sensitivity)
      for (int r = 0; r < 3; ++r)
        for (int k = 0; k < 4; ++k) mh->add_calibration_sensitivity((*h.calibration_sensitivity)(r, k));
    if (h.size_sensitivity)
      for (int r = 0; r < 3; ++r)
        for (int k = 0; k < kSizeParameters; ++k) mh->add_size_sensitivity((*h.size_sensitivity)(r, k));
    if (h.posture_covariance) MatrixToRowMajor(*h.posture_covariance, mh->mutable_posture_covariance());
    if (h.anchor_covariance) MatrixToRowMajor(*h.anchor_covariance, mh->mutable_anchor_covariance());
  }
  m.set_sequence(o.sequence);
  m.set_time_s(o.time_s);
  m.set_processing_time_s(o.processing_time_s);
  if (o.none_log_likelihood) m.set_none_log_likelihood(*o.none_log_likelihood);
  return m;
}

Observation FromProto(const v1::Observation& m) {
  Observation o;
  o.status = static_cast<ObservationStatus>(static_cast<int>(m.status()));
  o.message = m.message();
  for (const v1::PoseHypothesis& mh : m.hypotheses()) {
    PoseHypothesis h;
    h.X_VP = FromProto(mh.pose());
    h.covariance = MatrixFromRowMajor(mh.covariance());
    h.log_likelihood = mh.log_likelihood();
    h.label = mh.label();
    h.segment_of_block.assign(mh.segment_of_block().begin(), mh.segment_of_block().end());
    if (mh.calibration_sensitivity_size() == 12) {
      Eigen::Matrix<double, 3, 4> sens;
      for (int r = 0; r < 3; ++r)
        for (int k = 0; k < 4; ++k) sens(r, k) = mh.calibration_sensitivity(4 * r + k);
      h.calibration_sensitivity = sens;
    }
    if (mh.size_sensitivity_size() == 3 * kSizeParameters) {
      Eigen::Matrix<double, 3, kSizeParameters> sens;
      for (int r = 0; r < 3; ++r)
        for (int k = 0; k < kSizeParameters; ++k) sens(r, k) = mh.size_sensitivity(kSizeParameters * r + k);
      h.size_sensitivity = sens;
    }
    if (mh.posture_covariance_size() == 9) h.posture_covariance = MatrixFromRowMajor(mh.posture_covariance());
    if (mh.anchor_covariance_size() == 9) h.anchor_covariance = MatrixFromRowMajor(mh.anchor_covariance());
    o.hypotheses.push_back(std::move(h));
  }
  o.sequence = m.sequence();
  o.time_s = m.time_s();
  o.processing_time_s = m.processing_time_s();
  if (m.has_none_log_likelihood()) o.none_log_likelihood = m.none_log_likelihood();
  return o;
}

v1::Odometry ToProto(const OdometryReading& r) {
  v1::Odometry m;
  m.set_tx_m(r.u.tx_m);
  m.set_ty_m(r.u.ty_m);
  m.set_phi_rad(r.u.phi_rad);
  MatrixToRowMajor(r.covariance, m.mutable_covariance());
  m.set_path_length_m(r.path_length_m);
  m.set_time_s(r.time_s);
  m.set_sequence(r.sequence);
  m.set_duration_s(r.duration_s);
  return m;
}

OdometryReading FromProto(const v1::Odometry& m) {
  OdometryReading r;
  r.sequence = m.sequence();
  r.time_s = m.time_s();
  r.u = {m.tx_m(), m.ty_m(), m.phi_rad()};
  r.covariance = MatrixFromRowMajor(m.covariance());
  r.path_length_m = m.path_length_m();
  r.duration_s = m.duration_s();
  return r;
}

namespace {
[[noreturn]] void RoundTripBug(const char* what) {
  std::fprintf(stderr, "CheckUntrustedBytes: accepted message did not round-trip (%s)\n", what);
  std::abort();
}

template <class T>
void CheckModelRoundTrip(const v1::Envelope& e) {
  const T model = Wire<T>::Take(e);
  v1::Envelope again;
  again.set_version(e.version());
  again.set_topic(e.topic());
  Wire<T>::Put(model, &again);
  try {
    ValidateEnvelope(again);
  } catch (const ValidationError&) {
    RoundTripBug(Wire<T>::kName);
  }
}
}  // namespace

v1::ErrorCode CheckUntrustedBytes(std::string_view bytes) {
  v1::Envelope e;
  try {
    e = DecodeEnvelope(bytes);
  } catch (const ValidationError& error) {
    return ErrorCodeOf(error);
  }
  // Accepted: the library types built from it must validate again, and the canonical
  // encoding must decode to the same message.
  switch (e.body_case()) {
    case v1::Envelope::kBelief: CheckModelRoundTrip<Belief>(e); break;
    case v1::Envelope::kObservation: CheckModelRoundTrip<Observation>(e); break;
    case v1::Envelope::kOdometry: CheckModelRoundTrip<OdometryReading>(e); break;
    default: break;
  }
  const std::string canonical = EncodeEnvelope(e);
  v1::Envelope reparsed;
  try {
    reparsed = DecodeEnvelope(canonical);
  } catch (const ValidationError&) {
    RoundTripBug("re-encode");
  }
  if (EncodeEnvelope(reparsed) != canonical) RoundTripBug("canonical bytes");
  return v1::ERROR_CODE_OK;
}

}  // namespace palletdock::proto
