/// @file
/// The codec between palletdock's wire messages (palletdock/v1/messages.proto) and the
/// model's types, and the one validation of everything that enters from a socket or a
/// file. Every received byte string goes through DecodeEnvelope(), which parses with
/// a size and recursion limit and validates the whole message: finite numbers,
/// symmetric positive-definite covariances, weights summing to 1, sizes and enum
/// values in range, plausible times. After that the library types are built with
/// FromProto() without further checks.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "palletdock/model/belief.h"
#include "palletdock/model/gaussian.h"
#include "palletdock/model/motion.h"
#include "palletdock/model/observation.h"
#include "palletdock/model/se2.h"
#include "palletdock/v1/messages.pb.h"

namespace palletdock::proto {

/// The protocol version every Envelope must carry.
inline constexpr std::uint32_t kProtocolVersion = 1;

/// The bytes could not be parsed as an Envelope (garbage, truncated, over the size limit).
class MalformedMessage : public ValidationError {
 public:
  using ValidationError::ValidationError;
};

/// The Envelope parsed but carries another protocol version.
class WrongVersion : public ValidationError {
 public:
  using ValidationError::ValidationError;
};

/// Bounds on what a message may contain. The defaults fit palletdock's largest
/// legitimate messages with a wide margin (docs/protocol.md, "Size limits").
struct Limits {
  std::size_t max_message_bytes{8u << 20};  ///< parse limit; a 1280x960 rgb8 frame is 3.7 MB
  std::size_t max_components{64};          ///< belief mixture components
  std::size_t max_hypotheses{64};          ///< observation hypotheses
  std::size_t max_postures{64};            ///< plan postures
  std::size_t max_string_bytes{1024};      ///< any string field
  std::uint32_t max_image_side_px{8192};   ///< frame width and height
  std::uint32_t max_frames_per_posture{1000};
  double max_future_s{1.0};                ///< a time may lead the receiver's clock by this much

  /// @throws ValidationError naming the field if a limit is zero or not finite.
  void Validate() const;
};

/// What validation needs besides the message: the limits and, when known, the
/// receiver's clock (the docking's shared clock, seconds). Without a clock only
/// "finite and not negative" is checked for times.
struct ValidationContext {
  Limits limits{};
  std::optional<double> now_s{};
};

/// Parses and validates one Envelope.
/// @throws MalformedMessage if the bytes are not an Envelope or exceed max_message_bytes.
/// @throws WrongVersion if version != kProtocolVersion.
/// @throws ValidationError naming the field and the value for any other problem.
palletdock::v1::Envelope DecodeEnvelope(std::string_view bytes, const ValidationContext& context = {});

/// Parses one Envelope with the size and recursion limits, without validating it.
/// @throws MalformedMessage as DecodeEnvelope.
palletdock::v1::Envelope ParseEnvelope(std::string_view bytes, const Limits& limits = {});

/// Validates an Envelope already in memory (DecodeEnvelope's checks after parsing).
void ValidateEnvelope(const palletdock::v1::Envelope& envelope, const ValidationContext& context = {});

/// Per-message validation; `field` is the name used in errors (e.g. "belief").
void ValidateFrame(const palletdock::v1::Frame& m, const ValidationContext& c, const std::string& field);
void ValidateOdometry(const palletdock::v1::Odometry& m, const ValidationContext& c, const std::string& field);
void ValidateObservation(const palletdock::v1::Observation& m, const ValidationContext& c, const std::string& field);
void ValidateBelief(const palletdock::v1::Belief& m, const ValidationContext& c, const std::string& field);
void ValidatePlanRequest(const palletdock::v1::PlanRequest& m, const ValidationContext& c, const std::string& field);
void ValidatePlan(const palletdock::v1::Plan& m, const ValidationContext& c, const std::string& field);
void ValidatePostureCommand(const palletdock::v1::PostureCommand& m, const ValidationContext& c,
                            const std::string& field);
void ValidateHeartbeat(const palletdock::v1::Heartbeat& m, const ValidationContext& c, const std::string& field);

/// Bytes per pixel of a Frame encoding ("rgb8", "bgr8": 3; "mono8": 1), 0 if unknown.
int ChannelsOf(std::string_view encoding);

/// The error code a rejected message is answered with.
palletdock::v1::ErrorCode ErrorCodeOf(const ValidationError& error);

/// Serialises an Envelope (deterministic field order, so equal messages give equal bytes).
std::string EncodeEnvelope(const palletdock::v1::Envelope& envelope);

// ---- model types <-> messages. FromProto's precondition: the message passed validation.

/// Odometry as the estimator consumes it: the measured motion and its covariance Q_u.
struct OdometryReading {
  std::uint64_t sequence{0};
  double time_s{0.0};
  Control u{};
  Eigen::Matrix3d covariance{Eigen::Matrix3d::Zero()};  ///< of (tx_m, ty_m, phi_rad)
  double path_length_m{0.0};
  double duration_s{0.0};  ///< how long the motion took: the estimator's prediction step dt_s
};

palletdock::v1::Pose2 ToProto(const Pose2& pose);
Pose2 FromProto(const palletdock::v1::Pose2& pose);
palletdock::v1::Gaussian3 ToProto(const Gaussian3& gaussian);
Gaussian3 FromProto(const palletdock::v1::Gaussian3& gaussian);
palletdock::v1::MixtureComponent ToProto(const MixtureComponent& component);
MixtureComponent FromProto(const palletdock::v1::MixtureComponent& component);
palletdock::v1::Belief ToProto(const Belief& belief);
Belief FromProto(const palletdock::v1::Belief& belief);
/// LaserPoint lists are perception's diagnostics and are not carried on the wire.
palletdock::v1::Observation ToProto(const Observation& observation);
Observation FromProto(const palletdock::v1::Observation& observation);
palletdock::v1::Odometry ToProto(const OdometryReading& odometry);
OdometryReading FromProto(const palletdock::v1::Odometry& odometry);

/// A row-major 9-vector as a matrix; precondition: 9 entries.
Eigen::Matrix3d MatrixFromRowMajor(const google::protobuf::RepeatedField<double>& values);
void MatrixToRowMajor(const Eigen::Matrix3d& m, google::protobuf::RepeatedField<double>* values);

// ---- typed bodies: Wire<T> says which Envelope body carries T and converts it.

template <class T>
struct Wire;

#define PALLETDOCK_PROTO_WIRE_NATIVE(Type, Case, member)                                                  \
  template <>                                                                                            \
  struct Wire<palletdock::v1::Type> {                                                                    \
    static constexpr auto kBody = palletdock::v1::Envelope::Case;                                        \
    static constexpr const char* kName = #member;                                                        \
    static void Put(const palletdock::v1::Type& m, palletdock::v1::Envelope* e) { *e->mutable_##member() = m; } \
    static palletdock::v1::Type Take(const palletdock::v1::Envelope& e) { return e.member(); }           \
  };
PALLETDOCK_PROTO_WIRE_NATIVE(Frame, kFrame, frame)
PALLETDOCK_PROTO_WIRE_NATIVE(Odometry, kOdometry, odometry)
PALLETDOCK_PROTO_WIRE_NATIVE(Observation, kObservation, observation)
PALLETDOCK_PROTO_WIRE_NATIVE(Belief, kBelief, belief)
PALLETDOCK_PROTO_WIRE_NATIVE(PlanRequest, kPlanRequest, plan_request)
PALLETDOCK_PROTO_WIRE_NATIVE(Plan, kPlan, plan)
PALLETDOCK_PROTO_WIRE_NATIVE(PostureCommand, kPostureCommand, posture_command)
PALLETDOCK_PROTO_WIRE_NATIVE(Heartbeat, kHeartbeat, heartbeat)
#undef PALLETDOCK_PROTO_WIRE_NATIVE

#define PALLETDOCK_PROTO_WIRE_MODEL(Type, ProtoType, Case, member)                                        \
  template <>                                                                                            \
  struct Wire<Type> {                                                                                    \
    static constexpr auto kBody = palletdock::v1::Envelope::Case;                                        \
    static constexpr const char* kName = #member;                                                        \
    static void Put(const Type& m, palletdock::v1::Envelope* e) { *e->mutable_##member() = ToProto(m); } \
    static Type Take(const palletdock::v1::Envelope& e) { return FromProto(e.member()); }                \
  };
PALLETDOCK_PROTO_WIRE_MODEL(Belief, Belief, kBelief, belief)
PALLETDOCK_PROTO_WIRE_MODEL(Observation, Observation, kObservation, observation)
PALLETDOCK_PROTO_WIRE_MODEL(OdometryReading, Odometry, kOdometry, odometry)
#undef PALLETDOCK_PROTO_WIRE_MODEL

/// An Envelope of the current version carrying `body` under `topic`.
template <class T>
palletdock::v1::Envelope Wrap(const std::string& topic, const T& body) {
  palletdock::v1::Envelope e;
  e.set_version(kProtocolVersion);
  e.set_topic(topic);
  Wire<T>::Put(body, &e);
  return e;
}

/// Decodes, validates and converts in one step.
/// @throws ValidationError (or a subclass) as DecodeEnvelope, and naming "envelope.body" if
/// the body is not a T.
template <class T>
T DecodeAs(std::string_view bytes, const ValidationContext& context = {}, std::string* topic = nullptr) {
  const palletdock::v1::Envelope e = DecodeEnvelope(bytes, context);
  if (e.body_case() != Wire<T>::kBody)
    throw ValidationError("envelope.body", std::string("expected ") + Wire<T>::kName + ", got body case " +
                                               std::to_string(static_cast<int>(e.body_case())));
  if (topic != nullptr) *topic = e.topic();
  return Wire<T>::Take(e);
}

/// The decode + validate + convert + re-encode path on arbitrary bytes, for the fuzzer
/// and the corpus replay test: returns ERROR_CODE_OK or the code the bytes were
/// rejected with. Aborts (a bug) if an accepted message does not survive a round trip.
palletdock::v1::ErrorCode CheckUntrustedBytes(std::string_view bytes);

}  // namespace palletdock::proto
