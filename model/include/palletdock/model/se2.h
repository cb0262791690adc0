/// @file
/// SE(2) poses for palletdock: the pallet's posture relative to the vehicle, the
/// vehicle's motion, the camera's mounting. Angles in radians, lengths in metres.
/// Naming follows Drake: `X_AB` is frame B's pose expressed in frame A.
#pragma once

#include <Eigen/Core>

namespace palletdock {

/// Wraps an angle to (-pi, pi].
double WrapAngle(double angle_rad);

/// The 2-D rotation matrix R(a).
Eigen::Matrix2d Rotation2(double angle_rad);

/// S = [[0,-1],[1,0]]: S v = e_z x v (seed, after eq. 5).
Eigen::Matrix2d CrossMatrix2();

/// A rigid transform in the plane: the pose of frame B in frame A.
struct Pose2 {
  double x{0.0};
  double y{0.0};
  double theta{0.0};

  static Pose2 FromVector(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }
  Eigen::Vector3d Vector() const { return {x, y, theta}; }
  Eigen::Vector2d Translation() const { return {x, y}; }

  /// p_A = X_AB * p_B.
  Eigen::Vector2d TransformPoint(const Eigen::Vector2d& p_B) const;
  /// Direction (no translation) from B to A.
  Eigen::Vector2d RotateVector(const Eigen::Vector2d& v_B) const;
};

/// X_AC = X_AB * X_BC.
Pose2 Compose(const Pose2& X_AB, const Pose2& X_BC);

/// X_BA from X_AB.
Pose2 Inverse(const Pose2& X_AB);

/// X_AB = inverse(X_WA) * X_WB: B relative to A, both given in W.
Pose2 Relative(const Pose2& X_WA, const Pose2& X_WB);

}  // namespace palletdock
