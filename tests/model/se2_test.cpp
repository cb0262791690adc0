#include "palletdock/model/se2.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace palletdock {
namespace {

TEST(WrapAngle, MapsIntoHalfOpenInterval) {
  EXPECT_NEAR(WrapAngle(3.0 * std::numbers::pi), std::numbers::pi, 1e-12);
  EXPECT_NEAR(WrapAngle(-std::numbers::pi), std::numbers::pi, 1e-12);
  EXPECT_NEAR(WrapAngle(0.5), 0.5, 1e-15);
  EXPECT_NEAR(WrapAngle(-7.0), -7.0 + 2.0 * std::numbers::pi, 1e-12);
}

TEST(Pose2, ComposeWithInverseIsIdentity) {
  const Pose2 a{1.2, -0.4, 0.7};
  const Pose2 e = Compose(a, Inverse(a));
  EXPECT_NEAR(e.x, 0.0, 1e-12);
  EXPECT_NEAR(e.y, 0.0, 1e-12);
  EXPECT_NEAR(e.theta, 0.0, 1e-12);
}

TEST(Pose2, RelativeRecoversTheSecondPose) {
  const Pose2 X_WA{0.3, 2.0, -1.1}, X_AB{-0.5, 0.25, 2.9};
  const Pose2 X_WB = Compose(X_WA, X_AB);
  const Pose2 r = Relative(X_WA, X_WB);
  EXPECT_NEAR(r.x, X_AB.x, 1e-12);
  EXPECT_NEAR(r.y, X_AB.y, 1e-12);
  EXPECT_NEAR(r.theta, WrapAngle(X_AB.theta), 1e-12);
}

TEST(Pose2, TransformPointRotatesThenTranslates) {
  const Pose2 X{1.0, 2.0, std::numbers::pi / 2};
  const Eigen::Vector2d p = X.TransformPoint({1.0, 0.0});
  EXPECT_NEAR(p.x(), 1.0, 1e-12);
  EXPECT_NEAR(p.y(), 3.0, 1e-12);
}

TEST(CrossMatrix2, IsCrossProductWithEz) {
  const Eigen::Vector2d v(0.3, -0.8);
  const Eigen::Vector2d s = CrossMatrix2() * v;
  EXPECT_DOUBLE_EQ(s.x(), 0.8);   // e_z x (x, y) = (-y, x)
  EXPECT_DOUBLE_EQ(s.y(), 0.3);
}

}  // namespace
}  // namespace palletdock
