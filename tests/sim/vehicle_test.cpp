#include "palletdock/sim/vehicle.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <numbers>
#include <random>

#include "palletdock/model/gaussian.h"
#include "palletdock/model/motion.h"

namespace palletdock::sim {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

Scenario NoiseFree() {
  Scenario s;
  s.execution_noise = {0, 0, 0, 0, 0, 0};
  s.odometry_noise = {0, 0, 0, 0, 0, 0};
  return s;
}

// Whitened-error statistics of n samples e_i ~ N(0, Q): with w = L^-1 e (Q = L L^T),
// w ~ N(0, I). Each mean has std 1/sqrt(n); each variance std sqrt(2/n); each
// off-diagonal covariance std 1/sqrt(n); the mean NEES e^T Q^-1 e has std sqrt(6/n).
// Four of those sigmas make a seeded false failure a ~6e-5 event per check.
void ExpectWhiteGaussian(const std::vector<Eigen::Vector3d>& w, const std::vector<double>& nees, const char* what) {
  const double n = static_cast<double>(w.size());
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& v : w) mean += v;
  mean /= n;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& v : w) cov += (v - mean) * (v - mean).transpose();
  cov /= n - 1.0;
  double mean_nees = 0.0;
  for (double e : nees) mean_nees += e;
  mean_nees /= n;
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT(std::abs(mean(i)), 4.0 / std::sqrt(n)) << what << " mean[" << i << "]";
    EXPECT_LT(std::abs(cov(i, i) - 1.0), 4.0 * std::sqrt(2.0 / n)) << what << " var[" << i << "]";
    for (int j = i + 1; j < 3; ++j) EXPECT_LT(std::abs(cov(i, j)), 4.0 / std::sqrt(n)) << what << " cov[" << i << j << "]";
  }
  EXPECT_LT(std::abs(mean_nees - 3.0), 4.0 * std::sqrt(6.0 / n)) << what << " NEES";
}

TEST(Vehicle, ExecutionAndOdometryErrorsMatchTheModelOverThousandsOfDrives) {
  // 1200 seeded drives for each of three commands (straight, a curve whose
  // translation is off the x axis so along/lateral mix x and y, and a reversing
  // manoeuvre): the execution error u_true - u_nominal must be N(0, Q_u(u_cmd, L)) and
  // the odometry error u_odo - u_true N(0, Q_u(odometry, u_true, L)).
  const Scenario scenario;  // defaults: BRIEF's execution-error row
  const Pose2 commands[] = {{2.0, 0.0, 0.0}, {1.8, 0.9, 35.0 * kDeg}, {-0.6, 0.4, -10.0 * kDeg}};
  const int n = 1200;
  for (const Pose2& cmd : commands) {
    std::vector<Eigen::Vector3d> w_exec, w_odo;
    std::vector<double> nees_exec, nees_odo;
    Eigen::Matrix3d q_first = Eigen::Matrix3d::Zero();
    for (int i = 0; i < n; ++i) {
      Vehicle vehicle(scenario, {0.0, 0.0, 0.0}, 5000 + static_cast<std::uint64_t>(i));
      const DriveResult r = vehicle.Drive(cmd);
      ASSERT_TRUE(r.ok()) << r.reason;
      // The covariance used is the model's, evaluated at the command and its path length.
      const Eigen::Matrix3d q = ControlCovariance(scenario.execution_noise, r.commanded, r.path_length_m);
      ASSERT_EQ(r.execution_covariance, q);
      if (i == 0) q_first = q;
      const Eigen::LLT<Eigen::Matrix3d> lq(q);
      const Eigen::Vector3d e = r.executed.Vector() - r.nominal.Vector();
      w_exec.push_back(lq.matrixL().solve(e));
      nees_exec.push_back(e.dot(lq.solve(e)));
      const Eigen::LLT<Eigen::Matrix3d> lo(r.odometry_covariance);
      const Eigen::Vector3d eo = r.odometry.Vector() - r.executed.Vector();
      w_odo.push_back(lo.matrixL().solve(eo));
      nees_odo.push_back(eo.dot(lo.solve(eo)));
    }
    SCOPED_TRACE(testing::Message() << "command " << cmd.x << "," << cmd.y << "," << cmd.theta
                                    << " sigma_theta=" << std::sqrt(q_first(2, 2)));
    ExpectWhiteGaussian(w_exec, nees_exec, "execution");
    ExpectWhiteGaussian(w_odo, nees_odo, "odometry");
  }
}

TEST(Vehicle, WithoutNoiseItReachesTheCommandedPosture) {
  // Integrating the kinematics along the Reeds-Shepp path ends on the target up to
  // roundoff over ~1000 exact arc steps; 1e-9 leaves a wide margin over that.
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> x(-3.0, 3.0), yaw(-std::numbers::pi, std::numbers::pi);
  Vehicle vehicle(NoiseFree(), {1.0, 2.0, 0.3}, 1);
  for (int i = 0; i < 200; ++i) {
    const Pose2 start = vehicle.TruePose();
    const Pose2 cmd{x(rng), x(rng), yaw(rng)};
    const DriveResult r = vehicle.Drive(cmd);
    if (!r.ok()) {
      ASSERT_EQ(r.status, DriveStatus::kTooShort) << r.reason;
      continue;
    }
    const Pose2 expect = Compose(start, cmd);
    EXPECT_NEAR(vehicle.TruePose().x, expect.x, 1e-9);
    EXPECT_NEAR(vehicle.TruePose().y, expect.y, 1e-9);
    EXPECT_NEAR(WrapAngle(vehicle.TruePose().theta - expect.theta), 0.0, 1e-9);
    EXPECT_LT((r.nominal.Vector() - r.commanded.Vector()).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_NEAR(r.driven.back().X_WV.x, expect.x, 1e-9);
  }
}

TEST(Vehicle, PathsRespectTheTurningRadiusAndNeverSlipSideways) {
  // Between consecutive samples of the integrated path, the chord c and heading change
  // d satisfy c = 2 rho sin(|d|/2) on an arc of radius rho; rho >= R_min is the
  // curvature bound. The chord must also point along the mean heading (forward or
  // reverse): the vehicle has no sideways motion. Tolerances: roundoff (1e-9).
  const Scenario s = NoiseFree();
  const double r_min = s.vehicle.min_turn_radius_m;
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> x(-2.5, 2.5), yaw(-std::numbers::pi, std::numbers::pi);
  Vehicle vehicle(s, {0.0, 0.0, 0.0}, 2);
  int curved = 0;
  for (int i = 0; i < 100; ++i) {
    const DriveResult r = vehicle.Drive({x(rng), x(rng), yaw(rng)});
    if (!r.ok()) continue;
    for (std::size_t k = 1; k < r.planned.size(); ++k) {
      const Pose2& a = r.planned[k - 1].X_WV;
      const Pose2& b = r.planned[k].X_WV;
      const double chord = std::hypot(b.x - a.x, b.y - a.y);
      const double dtheta = WrapAngle(b.theta - a.theta);
      const double ds = r.planned[k].s_m - r.planned[k - 1].s_m;
      if (ds == 0.0) {  // steering while standing
        EXPECT_LT(chord, 1e-12);
        EXPECT_LT(std::abs(dtheta), 1e-12);
        continue;
      }
      EXPECT_LE(std::abs(dtheta), ds / r_min + 1e-9);
      EXPECT_GE(chord, 2.0 * r_min * std::sin(0.5 * std::abs(dtheta)) - 1e-9);
      if (std::abs(dtheta) > 1e-6) ++curved;
      const double mid = a.theta + 0.5 * dtheta;
      const double sideways = -(b.x - a.x) * std::sin(mid) + (b.y - a.y) * std::cos(mid);
      EXPECT_LT(std::abs(sideways), 1e-9);
      EXPECT_LE(std::abs(r.planned[k].steer_rad), vehicle.MaxSteerRad() + 1e-15);
    }
  }
  EXPECT_GT(curved, 1000);  // the check ran on arcs, not only straights
}

TEST(Vehicle, RefusesTooShortCommandsWithTheReason) {
  Vehicle vehicle(Scenario{}, {0.0, 0.0, 0.0}, 3);
  const DriveResult r = vehicle.Drive({0.15, 0.0, 0.0});
  EXPECT_EQ(r.status, DriveStatus::kTooShort);
  EXPECT_EQ(r.reason, "path length 0.15 m is below vehicle.min_step_m 0.2");
  EXPECT_EQ(std::string(ToString(r.status)), "too_short");
  EXPECT_EQ(vehicle.TruePose().x, 0.0);
  // A reverse step just above the limit is driven.
  EXPECT_TRUE(vehicle.Drive({-0.21, 0.0, 0.0}).ok());
}

TEST(Vehicle, RefusesInfeasibleAndInvalidCommandsWithoutMoving) {
  Vehicle vehicle(Scenario{}, {0.5, 0.5, 0.1}, 4);
  const Pose2 before = vehicle.TruePose();
  const DriveResult far = vehicle.Drive({9.0, 0.0, 0.0});
  EXPECT_EQ(far.status, DriveStatus::kInfeasible);
  EXPECT_EQ(far.reason, "target distance 9 m exceeds max_command_distance_m 8");
  // Within the distance but needing a long manoeuvre: the path-length limit.
  VehicleOptions tight;
  tight.max_path_length_m = 2.0;
  Vehicle short_reach(Scenario{}, {0.0, 0.0, 0.0}, 4, tight);
  const DriveResult turn = short_reach.Drive({0.0, 0.5, std::numbers::pi});
  EXPECT_EQ(turn.status, DriveStatus::kInfeasible);
  EXPECT_NE(turn.reason.find("exceeds max_path_length_m 2"), std::string::npos) << turn.reason;
  const DriveResult nan = vehicle.Drive({1.0, std::nan(""), 0.0});
  EXPECT_EQ(nan.status, DriveStatus::kInvalidCommand);
  EXPECT_EQ(nan.reason, "target y_m is not finite (nan)");
  EXPECT_EQ(vehicle.TruePose().x, before.x);
  EXPECT_EQ(vehicle.TruePose().theta, before.theta);
  // Refusals leave the random stream alone: the next drive equals a fresh vehicle's.
  Vehicle fresh(Scenario{}, {0.5, 0.5, 0.1}, 4);
  EXPECT_EQ(vehicle.Drive({1.0, 0.2, 0.1}).executed.Vector(), fresh.Drive({1.0, 0.2, 0.1}).executed.Vector());
}

TEST(Vehicle, BadConstructionInputThrowsNamingTheField) {
  Scenario s;
  s.execution_noise.lateral_fraction = -1.0;
  try {
    Vehicle v(s, {0, 0, 0}, 1);
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), "execution_noise.lateral_fraction");
  }
  VehicleOptions o;
  o.integration_step_m = 0.0;
  EXPECT_THROW(Vehicle(Scenario{}, {0, 0, 0}, 1, o), ValidationError);
  EXPECT_THROW(Vehicle(Scenario{}, {0, std::nan(""), 0}, 1), ValidationError);
}

TEST(Vehicle, SameSeedSameBitsOtherSeedOtherErrors) {
  const Pose2 cmds[] = {{1.5, 0.3, 0.2}, {-0.8, -0.2, 0.0}, {2.0, -0.6, -0.4}};
  auto run = [&](std::uint64_t seed) {
    Vehicle v(Scenario{}, {0.2, -0.1, 0.05}, seed);
    std::vector<DriveResult> out;
    for (const Pose2& c : cmds) out.push_back(v.Drive(c));
    return out;
  };
  const auto a = run(42), b = run(42), c = run(43);
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].executed.Vector(), b[i].executed.Vector());
    EXPECT_EQ(a[i].odometry.Vector(), b[i].odometry.Vector());
    EXPECT_EQ(a[i].X_W_end.Vector(), b[i].X_W_end.Vector());
    ASSERT_EQ(a[i].driven.size(), b[i].driven.size());
    EXPECT_EQ(a[i].driven.back().X_WV.Vector(), b[i].driven.back().X_WV.Vector());
    EXPECT_NE(a[i].executed.Vector(), c[i].executed.Vector());
  }
}

TEST(Vehicle, TrueRelativePoseFollowsTheModelsMotionEquation) {
  // The estimator's eq. 1 applied with the true motion gives the vehicle's true
  // relative pallet pose after the drive.
  Vehicle vehicle(Scenario{}, {0.3, -0.2, 0.1}, 9);
  const Pose2 X_WP{4.2, 0.1, 0.15};
  const Eigen::Vector3d before = vehicle.TrueRelativePose(X_WP).Vector();
  const DriveResult r = vehicle.Drive({1.6, 0.25, 0.12});
  ASSERT_TRUE(r.ok());
  const Eigen::Vector3d predicted = MoveRelativePose(before, r.executed);
  const Eigen::Vector3d truth = vehicle.TrueRelativePose(X_WP).Vector();
  EXPECT_LT((predicted - truth).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(Vehicle, DurationFollowsTheSpeedLimitsAndSteering) {
  Vehicle vehicle(NoiseFree(), {0.0, 0.0, 0.0}, 1);
  EXPECT_NEAR(vehicle.Drive({1.2, 0.0, 0.0}).duration_s, 1.2 / 0.3, 1e-9);
  EXPECT_NEAR(vehicle.Drive({-1.0, 0.0, 0.0}).duration_s, 1.0 / 0.2, 1e-9);
  // A quarter circle left: steer to the limit while standing, then drive pi R / 2.
  const DriveResult q = vehicle.Drive({1.3, 1.3, std::numbers::pi / 2});
  ASSERT_EQ(q.path.num_segments(), 1);
  const double steer = std::atan(1.3 / 1.3);
  EXPECT_NEAR(q.duration_s, steer / 0.8 + std::numbers::pi * 1.3 / 2 / 0.3, 1e-9);
}

}  // namespace
}  // namespace palletdock::sim
