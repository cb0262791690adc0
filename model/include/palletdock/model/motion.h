/// @file
/// The vehicle's motion as it changes the pallet's relative posture (BRIEF section 3,
/// seed eqs. 1-5), and the execution-noise model Q_u(u) that grows with the distance
/// driven and the angle turned. Shared by the estimator (predict), the planner
/// (a-priori prediction) and the simulator (the errors it actually makes).
#pragma once

#include <Eigen/Core>
#include <string>

#include "palletdock/model/gaussian.h"

namespace palletdock {

/// A motion of the vehicle, expressed in the vehicle frame at its start: translation
/// (tx_m, ty_m) of the reference point and rotation phi_rad.
struct Control {
  double tx_m{0.0};
  double ty_m{0.0};
  double phi_rad{0.0};
  Eigen::Vector3d Vector() const { return {tx_m, ty_m, phi_rad}; }
  static Control FromVector(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }
};

/// Seed eq. 1 without noise: x_{k+1} = [R(-phi)(p_k - T); theta_k - phi] (theta wrapped).
Eigen::Vector3d MoveRelativePose(const Eigen::Vector3d& x_VP, const Control& u);

/// F = d x_{k+1} / d x_k = blockdiag(R(-phi), 1) (seed eq. 3).
Eigen::Matrix3d MotionJacobianState(const Eigen::Vector3d& x_VP, const Control& u);

/// G = d x_{k+1} / d u = [[-R(-phi), -S p_{k+1}], [0 0, -1]] (seed eqs. 4-5).
Eigen::Matrix3d MotionJacobianControl(const Eigen::Vector3d& x_VP, const Control& u);

/// One-sigma errors of an executed (or odometry-measured) motion. Defaults: BRIEF's
/// execution-error row; heading_fraction_of_turn is palletdock's own (docs/design.md).
struct MotionNoise {
  double along_fraction{0.002};          ///< along-track std per metre driven (docs/design.md)
  double lateral_per_command_m{0.0005};  ///< lateral std added once per command
  double lateral_fraction{0.002};        ///< lateral std per metre driven
  double heading_per_command_rad{0.02 * 3.14159265358979323846 / 180.0};
  double heading_per_m_rad{0.1 * 3.14159265358979323846 / 180.0};
  double heading_fraction_of_turn{0.005};  ///< heading std per radian turned

  /// @throws ValidationError naming the field if a value is negative or not finite.
  void Validate(const std::string& name = "motion_noise") const;
};

/// Q_u: the covariance of the error in (tx, ty, phi) of a motion `u` whose driven path
/// is `path_length_m` long (negative: use |T|). Along-track and lateral are taken along
/// the direction of T (the x axis for a pure rotation); the three sigmas add linearly
/// within each axis (per-command + per-metre), independent between axes.
Eigen::Matrix3d ControlCovariance(const MotionNoise& noise, const Control& u, double path_length_m = -1.0);

/// First-order propagation (seed eq. 5): mean moved by eq. 1, covariance
/// F P F^T + G Q_u G^T + Q_w, F and G evaluated at the prior mean.
Gaussian3 PropagateMotion(const Gaussian3& prior, const Control& u, const Eigen::Matrix3d& Q_u,
                          const Eigen::Matrix3d& Q_w = Eigen::Matrix3d::Zero());

/// The control that moves the vehicle from its current pose to `X_VT`, a target pose
/// expressed in the current vehicle frame: T = X_VT translation, phi = X_VT.theta.
Control ControlTo(double x_m, double y_m, double theta_rad);

}  // namespace palletdock
