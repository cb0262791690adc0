/// @file
/// What perception says about one frame, in the shared vocabulary: a status, and the
/// pose hypotheses of the pallet (one per plausible association of laser segments to
/// front blocks), each with its covariance and log-likelihood. The estimator turns
/// the hypotheses into mixture components; the service carries them in messages.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "palletdock/model/se2.h"

namespace palletdock {

enum class ObservationStatus {
  kOk = 0,            ///< at least one hypothesis
  kNoPalletInView,    ///< no laser stripe or no block-like segment
  kTooFewPoints,      ///< a stripe, but too few samples to fit
  kAmbiguous,         ///< hypotheses present, none clearly best (still usable)
  kBadImage,          ///< empty, wrong type or wrong size
  kUnobservable,      ///< the fit's covariance could not be computed (a direction unobservable)
};

/// Name of a status, e.g. "no_pallet_in_view".
const char* ToString(ObservationStatus status);

/// One association hypothesis: which image segment is which front block.
struct PoseHypothesis {
  Pose2 X_VP{};                                   ///< pallet pose in the vehicle frame
  Eigen::Matrix3d covariance{Eigen::Matrix3d::Identity()};  ///< of (x_m, y_m, theta_rad)
  double log_likelihood{0.0};                     ///< of the frame's data under this hypothesis
  std::string label{};                            ///< e.g. "R-M-L", "M-L (right hidden)"
  /// For each front block (right, middle, left) the index of the image segment
  /// assigned to it, or -1 when the hypothesis says it is not seen.
  std::vector<int> segment_of_block{};
  /// d(pose)/d(calibration error) of the fit that produced this pose, columns (baseline
  /// m, tilt rad, focal px, mount yaw rad) as MeasurementModel::CalibrationSensitivity;
  /// absent when the producer did not compute it (the estimator then uses the model's).
  std::optional<Eigen::Matrix<double, 3, 4>> calibration_sensitivity{};
  /// d(pose)/d(true block size - nominal) of that fit, for a worn pallet
  /// (PalletDescription::wear_sigma_m): columns kSizeParameters, the widths of the right,
  /// middle and left blocks, then each block's right and left bevel in that order. The
  /// part S Sigma S^T of `covariance` that every frame of this pallet shares (the
  /// estimator considers it). Absent when the producer did not compute it.
  std::optional<Eigen::Matrix<double, 3, 9>> size_sensitivity{};
  /// The part of `covariance` that every frame taken at this posture shares (the image
  /// features' errors that do not change while the vehicle stands still): frames at one
  /// posture do not average it down. Absent when the producer did not compute it (the
  /// estimator then splits `covariance` as the measurement model does).
  std::optional<Eigen::Matrix3d> posture_covariance{};
  /// The covariance of the pose that the hypothesis's first assigned block gives alone,
  /// from its segment's line and midpoint as `log_likelihood` holds them: that
  /// log-likelihood scores the other blocks given this one (their spacing, line and
  /// direction, with their slack), so a consumer that scores the pose against a
  /// prediction scores it with this covariance, and `covariance`, which counts every
  /// block rigidly, is what the pose is fused with. Absent when the producer did not
  /// compute it (the consumer then scores with `covariance`).
  std::optional<Eigen::Matrix3d> anchor_covariance{};
};

/// The block sizes of PoseHypothesis::size_sensitivity: 3 widths, then 6 bevels.
inline constexpr int kSizeParameters = 9;
/// The column of block `block`'s width, and of its bevel on `side` (0 right, 1 left).
inline constexpr int SizeWidthColumn(int block) { return block; }
inline constexpr int SizeBevelColumn(int block, int side) { return 3 + 2 * block + side; }

/// A laser sample used by perception: image position and the triangulated point.
struct LaserPoint {
  double u_px{0.0};
  double v_px{0.0};
  Eigen::Vector2d p_V{Eigen::Vector2d::Zero()};
};

struct Observation {
  std::uint64_t sequence{0};
  double time_s{0.0};
  ObservationStatus status{ObservationStatus::kNoPalletInView};
  std::string message{};
  std::vector<PoseHypothesis> hypotheses{};  ///< best first
  /// The log-likelihood, on the hypotheses' scale, that none of them is true: no block
  /// is seen, each block in view hidden (behind a nearer surface, an occluder, or
  /// unseen) at the best hypothesis's pose. The estimator weighs it against the
  /// hypotheses (EstimatorOptions::use_none_likelihood). Absent when the producer did
  /// not compute it.
  std::optional<double> none_log_likelihood{};
  std::vector<LaserPoint> points{};
  double processing_time_s{0.0};

  bool HasPose() const {
    return (status == ObservationStatus::kOk || status == ObservationStatus::kAmbiguous) && !hypotheses.empty();
  }
};

}  // namespace palletdock
