#include "palletdock/model/motion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <Eigen/Cholesky>
#include <random>

#include "palletdock/model/se2.h"

namespace palletdock {
namespace {

// Central differences of f at x, column by column.
template <class F>
Eigen::Matrix3d NumericJacobian(F f, const Eigen::Vector3d& x) {
  Eigen::Matrix3d j;
  for (int c = 0; c < 3; ++c) {
    Eigen::Vector3d h = Eigen::Vector3d::Zero();
    h(c) = 1e-6;
    j.col(c) = (f(x + h) - f(x - h)) / 2e-6;
  }
  return j;
}

TEST(Motion, MovingToThePalletLeavesItAtTheOrigin) {
  const Eigen::Vector3d x(3.0, 0.5, 0.3);
  const Eigen::Vector3d next = MoveRelativePose(x, ControlTo(3.0, 0.5, 0.3));
  EXPECT_NEAR(next.norm(), 0.0, 1e-12);
}

TEST(Motion, AgreesWithPoseComposition) {
  // x_{k+1} = X_{V'P} = inv(X_VV') * X_VP.
  const Eigen::Vector3d x(2.5, -0.3, 0.2);
  const Control u{0.7, 0.1, -0.25};
  const Pose2 expect = Compose(Inverse(Pose2{u.tx_m, u.ty_m, u.phi_rad}), Pose2::FromVector(x));
  const Eigen::Vector3d got = MoveRelativePose(x, u);
  EXPECT_NEAR(got.x(), expect.x, 1e-12);
  EXPECT_NEAR(got.y(), expect.y, 1e-12);
  EXPECT_NEAR(got.z(), expect.theta, 1e-12);
}

TEST(Motion, StateJacobianMatchesFiniteDifferences) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> a(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Vector3d x(2.0 + a(rng), a(rng), 0.5 * a(rng));
    const Control u{a(rng), 0.3 * a(rng), 0.4 * a(rng)};
    const Eigen::Matrix3d num = NumericJacobian([&](const Eigen::Vector3d& v) { return MoveRelativePose(v, u); }, x);
    EXPECT_LT((num - MotionJacobianState(x, u)).cwiseAbs().maxCoeff(), 1e-8);
  }
}

TEST(Motion, ControlJacobianMatchesFiniteDifferences) {
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> a(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Vector3d x(2.0 + a(rng), a(rng), 0.5 * a(rng));
    const Eigen::Vector3d u(a(rng), 0.3 * a(rng), 0.4 * a(rng));
    const Eigen::Matrix3d num =
        NumericJacobian([&](const Eigen::Vector3d& v) { return MoveRelativePose(x, Control::FromVector(v)); }, u);
    EXPECT_LT((num - MotionJacobianControl(x, Control::FromVector(u))).cwiseAbs().maxCoeff(), 1e-8);
  }
}

TEST(Motion, ControlCovarianceFollowsTheBriefsExecutionError) {
  const MotionNoise n;  // defaults: BRIEF section 8
  const Eigen::Matrix3d q = ControlCovariance(n, {2.0, 0.0, 0.0});
  EXPECT_NEAR(std::sqrt(q(0, 0)), 0.002 * 2.0, 1e-12);
  EXPECT_NEAR(std::sqrt(q(1, 1)), 0.0005 + 0.002 * 2.0, 1e-12);
  EXPECT_NEAR(std::sqrt(q(2, 2)), (0.02 + 0.1 * 2.0) * M_PI / 180.0, 1e-12);
  // Along-track follows the translation's direction.
  const Eigen::Matrix3d r = ControlCovariance(n, {0.0, 2.0, 0.0});
  EXPECT_NEAR(std::sqrt(r(1, 1)), 0.004, 1e-12);
  // A longer driven path (a curve) costs more than the straight displacement.
  EXPECT_GT(ControlCovariance(n, {2.0, 0.0, 0.0}, 3.0)(0, 0), q(0, 0));
}

TEST(Motion, PropagationMatchesMonteCarlo) {
  // Linearisation check: 2e5 samples of prior and execution error through eq. 1.
  Gaussian3 prior{{3.0, 0.2, 0.15}, Eigen::Vector3d(0.1 * 0.1, 0.1 * 0.1, 0.15 * 0.15).asDiagonal()};
  const Control u{1.0, 0.1, 0.1};
  const Eigen::Matrix3d q = ControlCovariance(MotionNoise{}, u);
  const Gaussian3 pred = PropagateMotion(prior, u, q);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> z;
  const Eigen::Matrix3d lp = prior.covariance.llt().matrixL(), lq = q.llt().matrixL();
  const int n = 200000;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  std::vector<Eigen::Vector3d> xs(n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d x = prior.mean + lp * Eigen::Vector3d(z(rng), z(rng), z(rng));
    const Eigen::Vector3d e = lq * Eigen::Vector3d(z(rng), z(rng), z(rng));
    xs[i] = MoveRelativePose(x, Control::FromVector(u.Vector() + e));
    mean += xs[i] / n;
  }
  for (const auto& x : xs) cov += (x - mean) * (x - mean).transpose() / (n - 1);
  // Sample-variance tolerance: sd(s^2)/s^2 = sqrt(2/n) = 0.3%; the first-order
  // model itself is off by O(sigma_theta^2) = 2% for this 0.15 rad prior, so 5%.
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(cov(i, i) / pred.covariance(i, i), 1.0, 0.05) << i;
  EXPECT_NEAR(mean.z(), pred.mean.z(), 4.0 * std::sqrt(pred.covariance(2, 2) / n));
}

}  // namespace
}  // namespace palletdock
