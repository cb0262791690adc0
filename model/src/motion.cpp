#include "palletdock/model/motion.h"

#include <cmath>

#include "palletdock/model/se2.h"

namespace palletdock {

Eigen::Vector3d MoveRelativePose(const Eigen::Vector3d& x, const Control& u) {
  const Eigen::Vector2d p = Rotation2(-u.phi_rad) * (x.head<2>() - Eigen::Vector2d(u.tx_m, u.ty_m));
  return {p.x(), p.y(), WrapAngle(x.z() - u.phi_rad)};
}

Eigen::Matrix3d MotionJacobianState(const Eigen::Vector3d& /*x*/, const Control& u) {
  Eigen::Matrix3d f = Eigen::Matrix3d::Identity();
  f.topLeftCorner<2, 2>() = Rotation2(-u.phi_rad);
  return f;
}

Eigen::Matrix3d MotionJacobianControl(const Eigen::Vector3d& x, const Control& u) {
  const Eigen::Vector3d next = MoveRelativePose(x, u);
  Eigen::Matrix3d g = Eigen::Matrix3d::Zero();
  g.topLeftCorner<2, 2>() = -Rotation2(-u.phi_rad);
  g.block<2, 1>(0, 2) = -CrossMatrix2() * next.head<2>();
  g(2, 2) = -1.0;
  return g;
}

void MotionNoise::Validate(const std::string& name) const {
  const std::pair<const char*, double> fields[] = {
      {"along_fraction", along_fraction},
      {"lateral_per_command_m", lateral_per_command_m},
      {"lateral_fraction", lateral_fraction},
      {"heading_per_command_rad", heading_per_command_rad},
      {"heading_per_m_rad", heading_per_m_rad},
      {"heading_fraction_of_turn", heading_fraction_of_turn}};
  for (const auto& [field, v] : fields)
    if (!std::isfinite(v) || v < 0.0)
      throw ValidationError(name + "." + field, "must be finite and >= 0 (" + std::to_string(v) + ")");
}

Eigen::Matrix3d ControlCovariance(const MotionNoise& n, const Control& u, double path_length_m) {
  const Eigen::Vector2d t(u.tx_m, u.ty_m);
  const double d = path_length_m >= 0.0 ? path_length_m : t.norm();
  const double s_along = n.along_fraction * d;
  const double s_lat = n.lateral_per_command_m + n.lateral_fraction * d;
  const double s_head =
      n.heading_per_command_rad + n.heading_per_m_rad * d + n.heading_fraction_of_turn * std::abs(u.phi_rad);
  const double dir = t.norm() > 1e-12 ? std::atan2(t.y(), t.x()) : 0.0;
  const Eigen::Matrix2d r = Rotation2(dir);
  Eigen::Matrix3d q = Eigen::Matrix3d::Zero();
  q.topLeftCorner<2, 2>() = r * Eigen::Vector2d(s_along * s_along, s_lat * s_lat).asDiagonal() * r.transpose();
  q(2, 2) = s_head * s_head;
  return q;
}

Gaussian3 PropagateMotion(const Gaussian3& prior, const Control& u, const Eigen::Matrix3d& Q_u,
                          const Eigen::Matrix3d& Q_w) {
  const Eigen::Matrix3d f = MotionJacobianState(prior.mean, u);
  const Eigen::Matrix3d g = MotionJacobianControl(prior.mean, u);
  Gaussian3 out;
  out.mean = MoveRelativePose(prior.mean, u);
  out.covariance = f * prior.covariance * f.transpose() + g * Q_u * g.transpose() + Q_w;
  out.covariance = 0.5 * (out.covariance + out.covariance.transpose());
  return out;
}

Control ControlTo(double x_m, double y_m, double theta_rad) { return {x_m, y_m, theta_rad}; }

}  // namespace palletdock
