/// @file
/// The docking task (BRIEF sections 1 and 7): the docking point D lies
/// `docking_distance_m` in front of the pallet's front face on its axis, heading into
/// the pallet; from D the vehicle drives straight in without steering, and the task is
/// judged on the vehicle's pose in the pallet frame at the end of that drive against a
/// tolerance box around the goal X_g = (0, 0, 0) (reference point at the front face).
#pragma once

#include <Eigen/Core>
#include <string>

#include "palletdock/model/se2.h"

namespace palletdock {

/// Half-widths of the tolerance box around the goal, pallet frame.
struct Tolerance {
  double x_m{0.01};
  double y_m{0.01};
  double theta_rad{1.0 * 3.14159265358979323846 / 180.0};
  Eigen::Vector3d Vector() const { return {x_m, y_m, theta_rad}; }
  bool Contains(const Eigen::Vector3d& error) const;
  void Validate(const std::string& name = "tolerance") const;
};

/// X_PD: the docking pose in the pallet frame.
Pose2 DockingPose(double docking_distance_m);

/// The vehicle's pose in the pallet frame after it drives straight ahead `drive_m`
/// from where it stands, with the pallet truly at `X_VP`: the final error against X_g.
Eigen::Vector3d FinalError(const Pose2& X_VP, double drive_m);

/// Covariance, in the pallet frame, of the vehicle's pose error at the docking point
/// when it drives there exactly as the estimate says, the estimate of X_VP having
/// covariance `cov_VP` (first order, about the estimate).
Eigen::Matrix3d DockingPointCovariance(const Pose2& X_VP, const Eigen::Matrix3d& cov_VP, double docking_distance_m);

/// Covariance of the error after the straight drive of length `drive_m` from a pose
/// error with covariance `cov_at_dock` (pallet frame): y grows by drive * theta.
Eigen::Matrix3d AfterStraightDrive(const Eigen::Matrix3d& cov_at_dock, double drive_m);

}  // namespace palletdock
