#include "palletdock/model/docking.h"

#include <cmath>

#include "palletdock/model/gaussian.h"

namespace palletdock {

bool Tolerance::Contains(const Eigen::Vector3d& e) const {
  return std::abs(e.x()) <= x_m && std::abs(e.y()) <= y_m && std::abs(WrapAngle(e.z())) <= theta_rad;
}

void Tolerance::Validate(const std::string& name) const {
  const std::pair<const char*, double> f[] = {{"x_m", x_m}, {"y_m", y_m}, {"theta_deg", theta_rad}};
  for (const auto& [field, v] : f)
    if (!std::isfinite(v) || v <= 0.0) throw ValidationError(name + "." + field, "must be > 0 (" + std::to_string(v) + ")");
}

Pose2 DockingPose(double d) { return {-d, 0.0, 0.0}; }

Eigen::Vector3d FinalError(const Pose2& X_VP, double drive_m) {
  return Compose(Inverse(X_VP), Pose2{drive_m, 0.0, 0.0}).Vector();
}

Eigen::Matrix3d DockingPointCovariance(const Pose2& X_VP, const Eigen::Matrix3d& cov_VP, double d) {
  // The vehicle goes to X_VD = X_VP_est * X_PD; the pallet is truly at X_VP_est - delta.
  // Error: X_PV_final = inv(X_VP_true) * X_VP_est * X_PD, as a function of delta.
  const Pose2 X_PD = DockingPose(d);
  auto error = [&](const Eigen::Vector3d& delta) {
    const Pose2 truth = Pose2::FromVector(X_VP.Vector() - delta);
    const Pose2 reached = Compose(Compose(Inverse(truth), X_VP), X_PD);
    Eigen::Vector3d e = reached.Vector() - X_PD.Vector();
    e.z() = WrapAngle(e.z());
    return e;
  };
  Eigen::Matrix3d j;
  for (int c = 0; c < 3; ++c) {
    Eigen::Vector3d h = Eigen::Vector3d::Zero();
    h(c) = 1e-6;
    j.col(c) = (error(h) - error(-h)) / 2e-6;
  }
  Eigen::Matrix3d out = j * cov_VP * j.transpose();
  return 0.5 * (out + out.transpose());
}

Eigen::Matrix3d AfterStraightDrive(const Eigen::Matrix3d& c, double drive_m) {
  Eigen::Matrix3d a = Eigen::Matrix3d::Identity();
  a(1, 2) = drive_m;
  return a * c * a.transpose();
}

}  // namespace palletdock
