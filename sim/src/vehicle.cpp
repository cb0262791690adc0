#include "palletdock/sim/vehicle.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "palletdock/model/gaussian.h"

namespace palletdock::sim {
namespace {

std::string Num(double v) { return FormatNumber(v, 6); }

bool Finite(const Pose2& p) { return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.theta); }

DriveResult Refuse(DriveResult r, DriveStatus status, std::string reason) {
  r.status = status;
  r.reason = std::move(reason);
  r.X_W_end = r.X_W_start;
  return r;
}

}  // namespace

const char* ToString(DriveStatus status) {
  switch (status) {
    case DriveStatus::kOk:
      return "ok";
    case DriveStatus::kTooShort:
      return "too_short";
    case DriveStatus::kInfeasible:
      return "infeasible";
    case DriveStatus::kInvalidCommand:
      return "invalid_command";
  }
  return "unknown";
}

void VehicleOptions::Validate(const std::string& name) const {
  const std::pair<const char*, double> fields[] = {{"max_command_distance_m", max_command_distance_m},
                                                   {"max_path_length_m", max_path_length_m},
                                                   {"integration_step_m", integration_step_m},
                                                   {"steer_rate_rad_s", steer_rate_rad_s}};
  for (const auto& [field, v] : fields)
    if (!std::isfinite(v) || v <= 0.0) throw ValidationError(name + "." + field, "must be finite and > 0 (" + Num(v) + ")");
}

Pose2 BicycleStep(const Pose2& X_WV, double v_mps, double steer_rad, double wheelbase_m, double dt_s) {
  // The reference point sits on the unsteered (load-wheel) axis, so it moves along the
  // heading; the drive wheel one wheelbase behind, steered by `steer_rad`, sets the
  // curvature kappa = tan(steer) / wheelbase (positive steer: the vehicle turns left
  // driving forward, i.e. the rear wheel points to the right).
  const double ds = v_mps * dt_s;
  const double turn = std::tan(steer_rad) / wheelbase_m * ds;
  const double half = 0.5 * turn;
  const double sinc = std::abs(half) < 1e-8 ? 1.0 - half * half / 6.0 : std::sin(half) / half;
  const double dir = X_WV.theta + half;
  // The heading is kept unwrapped here so a path's samples are continuous.
  return {X_WV.x + ds * sinc * std::cos(dir), X_WV.y + ds * sinc * std::sin(dir), X_WV.theta + turn};
}

Eigen::Vector3d SampleGaussian(const Eigen::Matrix3d& covariance, std::mt19937_64& rng) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(0.5 * (covariance + covariance.transpose()));
  const Eigen::Vector3d sd = es.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Vector3d z;
  for (int i = 0; i < 3; ++i) z(i) = normal(rng);
  return es.eigenvectors() * sd.asDiagonal() * z;
}

Vehicle::Vehicle(const Scenario& scenario, const Pose2& X_W_start, std::uint64_t seed, const VehicleOptions& options)
    : params_(scenario.vehicle),
      execution_noise_(scenario.execution_noise),
      odometry_noise_(scenario.odometry_noise),
      options_(options),
      rng_(seed) {
  params_.Validate("vehicle");
  execution_noise_.Validate("execution_noise");
  odometry_noise_.Validate("odometry_noise");
  options_.Validate();
  SetTruePose(X_W_start);
}

void Vehicle::SetTruePose(const Pose2& X_WV) {
  if (!Finite(X_WV)) throw ValidationError("X_WV", "pose is not finite");
  X_WV_ = {X_WV.x, X_WV.y, WrapAngle(X_WV.theta)};
}

double Vehicle::MaxSteerRad() const { return std::atan(params_.wheelbase_m / params_.min_turn_radius_m); }

DriveResult Vehicle::Drive(const Pose2& X_VT) {
  DriveResult r;
  r.X_W_start = X_WV_;
  r.X_ST = X_VT;
  if (!Finite(X_VT)) {
    const char* field = !std::isfinite(X_VT.x) ? "x_m" : (!std::isfinite(X_VT.y) ? "y_m" : "theta_rad");
    const double value = !std::isfinite(X_VT.x) ? X_VT.x : (!std::isfinite(X_VT.y) ? X_VT.y : X_VT.theta);
    return Refuse(r, DriveStatus::kInvalidCommand, std::string("target ") + field + " is not finite (" + Num(value) + ")");
  }
  r.X_ST.theta = WrapAngle(X_VT.theta);
  r.commanded = ControlTo(r.X_ST.x, r.X_ST.y, r.X_ST.theta);
  const double distance = std::hypot(r.X_ST.x, r.X_ST.y);
  if (distance > options_.max_command_distance_m)
    return Refuse(r, DriveStatus::kInfeasible,
                  "target distance " + Num(distance) + " m exceeds max_command_distance_m " +
                      Num(options_.max_command_distance_m));

  r.path = ShortestReedsShepp({0.0, 0.0, 0.0}, r.X_ST, params_.min_turn_radius_m);
  r.path_length_m = r.path.Length();
  r.cusps = r.path.Cusps();
  if (r.path_length_m < params_.min_step_m)
    return Refuse(r, DriveStatus::kTooShort,
                  "path length " + Num(r.path_length_m) + " m is below vehicle.min_step_m " + Num(params_.min_step_m));
  if (r.path_length_m > options_.max_path_length_m)
    return Refuse(r, DriveStatus::kInfeasible,
                  "path length " + Num(r.path_length_m) + " m exceeds max_path_length_m " +
                      Num(options_.max_path_length_m));

  // The controller: for each segment, steer the drive wheel while standing, then drive
  // the segment at the speed limit of its direction, integrating the kinematics in S.
  const double max_steer = MaxSteerRad();
  Pose2 X_SV{0.0, 0.0, 0.0};
  double t = 0.0, s = 0.0;
  std::vector<PathSample> nominal{{0.0, 0.0, X_SV, steer_rad_}};
  for (const ReedsSheppSegment& seg : r.path.segments()) {
    const double steer =
        std::clamp(std::atan(seg.Curvature(params_.min_turn_radius_m) * params_.wheelbase_m), -max_steer, max_steer);
    if (steer != steer_rad_) {
      t += std::abs(steer - steer_rad_) / options_.steer_rate_rad_s;
      steer_rad_ = steer;
      nominal.push_back({t, s, X_SV, steer_rad_});
    }
    const double speed = seg.length_m >= 0.0 ? params_.speed_forward_mps : -params_.speed_reverse_mps;
    const double len = std::abs(seg.length_m);
    const int n = std::max(1, static_cast<int>(std::ceil(len / options_.integration_step_m)));
    const double dt = len / n / std::abs(speed);
    for (int k = 0; k < n; ++k) {
      X_SV = BicycleStep(X_SV, speed, steer_rad_, params_.wheelbase_m, dt);
      t += dt;
      s += len / n;
      nominal.push_back({t, s, X_SV, steer_rad_});
    }
  }
  r.duration_s = t;
  r.nominal = ControlTo(X_SV.x, X_SV.y, WrapAngle(X_SV.theta));

  // Execution error: e ~ N(0, Q_u(execution_noise, u_cmd, path length)), added to the
  // nominal end motion in S; odometry adds its own error, Q_u(odometry_noise, u_true,
  // path length). Both draw three normals each, always, so the stream stays aligned.
  r.execution_covariance = ControlCovariance(execution_noise_, r.commanded, r.path_length_m);
  r.execution_error = SampleGaussian(r.execution_covariance, rng_);
  r.executed = Control::FromVector(r.nominal.Vector() + r.execution_error);
  r.odometry_covariance = ControlCovariance(odometry_noise_, r.executed, r.path_length_m);
  r.odometry = Control::FromVector(r.executed.Vector() + SampleGaussian(r.odometry_covariance, rng_));

  // The true path for plots: the error grows in proportion to the path length driven.
  r.planned.reserve(nominal.size());
  r.driven.reserve(nominal.size());
  for (const PathSample& p : nominal) {
    PathSample world = p;
    world.X_WV = Compose(r.X_W_start, p.X_WV);
    r.planned.push_back(world);
    const double fraction = p.s_m / r.path_length_m;
    world.X_WV = Compose(r.X_W_start, Pose2::FromVector(p.X_WV.Vector() + fraction * r.execution_error));
    r.driven.push_back(world);
  }
  r.X_W_end = Compose(r.X_W_start, Pose2{r.executed.tx_m, r.executed.ty_m, r.executed.phi_rad});
  X_WV_ = r.X_W_end;
  return r;
}

}  // namespace palletdock::sim
