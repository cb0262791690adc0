#include "palletdock/model/se2.h"

#include <cmath>
#include <numbers>

namespace palletdock {

double WrapAngle(double a) {
  a = std::remainder(a, 2.0 * std::numbers::pi);  // [-pi, pi]
  if (a <= -std::numbers::pi) a += 2.0 * std::numbers::pi;
  return a;
}

Eigen::Matrix2d Rotation2(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Eigen::Matrix2d r;
  r << c, -s, s, c;
  return r;
}

Eigen::Matrix2d CrossMatrix2() {
  Eigen::Matrix2d s;
  s << 0.0, -1.0, 1.0, 0.0;
  return s;
}

Eigen::Vector2d Pose2::TransformPoint(const Eigen::Vector2d& p_B) const {
  return Translation() + Rotation2(theta) * p_B;
}

Eigen::Vector2d Pose2::RotateVector(const Eigen::Vector2d& v_B) const { return Rotation2(theta) * v_B; }

Pose2 Compose(const Pose2& X_AB, const Pose2& X_BC) {
  const Eigen::Vector2d p = X_AB.TransformPoint(X_BC.Translation());
  return {p.x(), p.y(), WrapAngle(X_AB.theta + X_BC.theta)};
}

Pose2 Inverse(const Pose2& X_AB) {
  const Eigen::Vector2d p = -(Rotation2(-X_AB.theta) * X_AB.Translation());
  return {p.x(), p.y(), WrapAngle(-X_AB.theta)};
}

Pose2 Relative(const Pose2& X_WA, const Pose2& X_WB) { return Compose(Inverse(X_WA), X_WB); }

}  // namespace palletdock
