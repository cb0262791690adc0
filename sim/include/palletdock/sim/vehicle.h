/// @file
/// The simulated forklift: bicycle kinematics with a steering limit, an internal
/// controller that drives to a commanded posture along the shortest Reeds-Shepp path,
/// and seeded execution and odometry errors whose covariance is exactly the model
/// library's Q_u (model/motion.h), so the estimator's assumptions can be checked against
/// what the vehicle does. docs/sim-vehicle.md gives the equations.
///
/// Frames: W is the world (fixed), V the vehicle at its reference point (mid
/// load-wheel axis at the base of the forks; x forward along the forks, y left), S the
/// vehicle frame at the start of a command. The steered drive wheel is one wheelbase
/// behind the reference point, at (-wheelbase, 0) in V.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "palletdock/model/motion.h"
#include "palletdock/model/reeds_shepp.h"
#include "palletdock/model/scenario.h"
#include "palletdock/model/se2.h"

namespace palletdock::sim {

/// What happened to a posture command.
enum class DriveStatus {
  kOk,              ///< driven
  kTooShort,        ///< the path is shorter than vehicle.min_step_m: not driven
  kInfeasible,      ///< beyond the controller's reach (max distance or path length): not driven
  kInvalidCommand,  ///< the target is not finite: not driven
};

/// "ok", "too_short", "infeasible", "invalid_command".
const char* ToString(DriveStatus status);

/// The controller's settings beyond the scenario's VehicleParams.
struct VehicleOptions {
  double max_command_distance_m{8.0};  ///< |T| of a command beyond this is infeasible (twice the camera range)
  double max_path_length_m{16.0};      ///< a Reeds-Shepp path longer than this is infeasible
  double integration_step_m{0.01};     ///< path length per integration step of the kinematics
  double steer_rate_rad_s{0.8};        ///< the drive wheel's steering rate (it steers while standing)

  /// @throws ValidationError naming the field if a value is not finite and > 0.
  void Validate(const std::string& name = "vehicle_options") const;
};

/// One state along a driven path.
struct PathSample {
  double t_s{0.0};      ///< time since the command started
  double s_m{0.0};      ///< path length driven so far
  Pose2 X_WV{};         ///< the vehicle's pose
  double steer_rad{0};  ///< drive-wheel steering angle (positive turns the vehicle left when driving forward)
};

/// The outcome of one posture command.
struct DriveResult {
  DriveStatus status{DriveStatus::kOk};
  std::string reason{};                ///< why it was refused; empty when ok
  Pose2 X_ST{};                        ///< the commanded target in the start frame S
  Control commanded{};                 ///< u_cmd = ControlTo(X_ST)
  ReedsSheppPath path{};               ///< the planned path in S (starts at the identity)
  double path_length_m{0.0};
  int cusps{0};                        ///< changes of driving direction
  double duration_s{0.0};              ///< driving at the speed limits plus steering while standing
  Control nominal{};                   ///< where the integrated kinematics end without error (in S)
  Control executed{};                  ///< u_true: the true motion, in S
  Control odometry{};                  ///< what odometry reports, in S
  Eigen::Vector3d execution_error{Eigen::Vector3d::Zero()};  ///< u_true - u_nominal, (m, m, rad)
  Eigen::Matrix3d execution_covariance{Eigen::Matrix3d::Zero()};  ///< Q_u(execution_noise, u_cmd, length)
  Eigen::Matrix3d odometry_covariance{Eigen::Matrix3d::Zero()};   ///< Q_u(odometry_noise, u_true, length)
  Pose2 X_W_start{};
  Pose2 X_W_end{};                     ///< the true pose at the end (= X_W_start when refused)
  std::vector<PathSample> planned{};   ///< the error-free integrated path, in W
  std::vector<PathSample> driven{};    ///< the true path, in W (see docs/sim-vehicle.md)

  bool ok() const { return status == DriveStatus::kOk; }
};

/// A forklift in the world with its true pose, driven by posture commands. The same
/// scenario, start pose, seed and command sequence give the same results bit for bit.
class Vehicle {
 public:
  /// @throws ValidationError if the scenario's vehicle or noise parameters, the options
  /// or the start pose are invalid.
  Vehicle(const Scenario& scenario, const Pose2& X_W_start, std::uint64_t seed, const VehicleOptions& options = {});

  /// Drives to `X_VT`, a target pose in the vehicle's current frame. A refused command
  /// (status other than kOk) leaves the vehicle and its random stream untouched.
  DriveResult Drive(const Pose2& X_VT);

  /// The true pose of the vehicle in W.
  const Pose2& TruePose() const { return X_WV_; }
  /// The true pose of a pallet at X_WP relative to the vehicle (the estimator's state x_k).
  Pose2 TrueRelativePose(const Pose2& X_WP) const { return Relative(X_WV_, X_WP); }
  /// Places the vehicle (a new trial); keeps the random stream.
  /// @throws ValidationError if the pose is not finite.
  void SetTruePose(const Pose2& X_WV);

  /// The steering limit, from the wheelbase and the minimum turning radius:
  /// atan(wheelbase / min_turn_radius).
  double MaxSteerRad() const;
  const VehicleParams& params() const { return params_; }
  const VehicleOptions& options() const { return options_; }

 private:
  VehicleParams params_;
  MotionNoise execution_noise_;
  MotionNoise odometry_noise_;
  VehicleOptions options_;
  Pose2 X_WV_;
  double steer_rad_{0.0};
  std::mt19937_64 rng_;
};

/// One step of the bicycle kinematics at constant signed speed `v_mps` (of the
/// reference point) and steering angle `steer_rad` for `dt_s` seconds, integrated
/// exactly (an arc of curvature tan(steer) / wheelbase).
Pose2 BicycleStep(const Pose2& X_WV, double v_mps, double steer_rad, double wheelbase_m, double dt_s);

/// A zero-mean Gaussian sample with covariance `covariance` (PSD, possibly singular),
/// from three standard normal draws of `rng`: A z with A A^T = covariance.
Eigen::Vector3d SampleGaussian(const Eigen::Matrix3d& covariance, std::mt19937_64& rng);

}  // namespace palletdock::sim
