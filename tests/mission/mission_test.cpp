#include "palletdock/mission/mission.h"

#include <gtest/gtest.h>

#include <random>

#include "palletdock/planner/policy.h"
#include "palletdock/sim/vehicle.h"

namespace palletdock::mission {
namespace {

Scenario Default() { return LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json"); }

TEST(Mission, SameSeedGivesTheSameTrajectory) {
  const Scenario sc = Default();
  MissionOptions o;
  const MissionResult a = RunMission(sc, 5, o), b = RunMission(sc, 5, o);
  ASSERT_EQ(a.steps.size(), b.steps.size());
  for (std::size_t i = 0; i < a.steps.size(); ++i) {
    EXPECT_EQ(a.steps[i].true_X_WV.x, b.steps[i].true_X_WV.x);
    EXPECT_EQ(a.steps[i].true_X_WV.y, b.steps[i].true_X_WV.y);
    EXPECT_EQ(a.steps[i].true_X_WV.theta, b.steps[i].true_X_WV.theta);
  }
  EXPECT_EQ(a.final_error, b.final_error);
  EXPECT_EQ(a.outcome, b.outcome);
}

TEST(Mission, OptimisedPolicyDocksTheDemoTrial) {
  // The README's demo trial: the optimised policy docks inside the tolerance, and its
  // last plan's predicted failure was within the accepted rate.
  const Scenario sc = Default();
  const MissionResult r = RunMission(sc, 1, MissionOptions{});
  ASSERT_TRUE(r.Success()) << ToString(r.outcome) << ": " << r.message;
  EXPECT_TRUE(sc.tolerance.Contains(r.final_error));
  EXPECT_LE(r.steps.back().plan.predicted_failure, sc.accepted_failure_probability);
}

TEST(Mission, ClutterTrialWhoseFirstLookSeesOnlyLoadsDoesNotDockABlockOff) {
  // Clutter study trial 13 (seed 14): at 3.9 m the first frame's hypotheses are loads
  // and block faces cut by them, the best one putting the pallet 0.34 m to the side.
  // Taken as the belief, it docked 0.32 m off. Perception's "no block seen" reading was
  // likelier than the best-ranked of them, and the estimator's missed child kept the
  // prior. Since the peaks read the right block's stripe under a load's bottom edge
  // (PeakOptions::two_surface_min), the first belief rests on that block alone, near
  // the truth. Later frames take a load for a block at 1.4 m; the mission backs up
  // instead of docking off.
  const Scenario sc = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/clutter.json");
  const MissionResult r = RunMission(sc, 14, MissionOptions{});
  ASSERT_FALSE(r.steps.empty());
  const GaussianMixture& first = r.steps.front().belief.mixture;
  const Gaussian3& top = first.components[first.MostLikely()].gaussian;
  Eigen::Vector3d e = top.mean - r.steps.front().true_X_VP.Vector();
  e.z() = WrapAngle(e.z());
  // Not a block off: within 4 sigma of the truth on every axis (not the 0.34 m shift).
  for (int i = 0; i < 3; ++i) EXPECT_LT(std::abs(e(i)), 4.0 * std::sqrt(top.covariance(i, i))) << "axis " << i;
  EXPECT_NE(r.outcome, Outcome::kLateral) << r.message;
  EXPECT_NE(r.outcome, Outcome::kHeading) << r.message;
  EXPECT_NE(r.outcome, Outcome::kDepth) << r.message;
}

TEST(Mission, EveryPlannedCommandIsAcceptedByTheVehicleController) {
  // Issue 6: every plan the planner returns must be executable by the simulator's
  // vehicle controller. Random beliefs over the approach; the next command of each
  // policy's plan is driven from a vehicle at the origin.
  const Scenario sc = Default();
  const planner::WorldModel w(sc);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int commands = 0;
  for (const std::string& name : planner::PolicyNames()) {
    auto policy = planner::MakePolicy(name, w);
    for (int i = 0; i < 6; ++i) {
      const Pose2 X{2.5 + 1.4 * u(rng), 0.25 * u(rng), 0.3 * u(rng)};
      GaussianMixture b;
      b.components.push_back({1.0, {X.Vector(), w.measurement.Predict(X).Covariance(1) + 1e-8 * Eigen::Matrix3d::Identity()}, ""});
      policy->Reset();
      const planner::Plan p = policy->MakePlan(b);
      if (p.decision == planner::Decision::kAbort || p.decision == planner::Decision::kStop) continue;
      sim::Vehicle v(sc, Pose2{}, 1);
      const sim::DriveResult d =
          v.Drive(p.decision == planner::Decision::kDock ? Pose2{p.next_target_V.x, 0.0, 0.0} : p.next_target_V);
      EXPECT_TRUE(d.ok()) << name << " at " << X.x << "," << X.y << "," << X.theta << ": " << d.reason;
      ++commands;
    }
  }
  EXPECT_GE(commands, 20);
}

}  // namespace
}  // namespace palletdock::mission
