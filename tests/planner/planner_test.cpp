#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "palletdock/model/docking.h"
#include "palletdock/model/scenario.h"
#include "palletdock/planner/monte_carlo.h"
#include "palletdock/planner/policy.h"
#include "palletdock/planner/prediction.h"

namespace palletdock::planner {
namespace {

Scenario Default() { return LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json"); }

GaussianMixture OneFrameBelief(const WorldModel& w, const Pose2& X_VP) {
  GaussianMixture b;
  b.components.push_back({1.0, {X_VP.Vector(), w.measurement.Predict(X_VP).Covariance(1)}, "start"});
  return b;
}

// Wilson score interval for a binomial proportion at z sigmas.
std::pair<double, double> Wilson(double k, double n, double z) {
  const double p = k / n, d = 1 + z * z / n;
  const double c = (p + z * z / (2 * n)) / d, h = z * std::sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d;
  return {c - h, c + h};
}

TEST(PlanPrediction, MatchesMonteCarloOfTheSamePlan) {
  // The a-priori prediction against a Monte Carlo with the models (per-trial
  // calibration error, a Kalman filter on the vehicle, execution and odometry noise).
  // Goal (issue 6): within a factor 1.5. With 6000 samples the empirical rate at
  // p ~ 0.07 has a relative std of 5 %, at p ~ 0.4 of 2 %; we require the factor
  // 1.5 band and that the prediction lies in the 4-sigma Wilson interval widened by
  // that factor.
  const WorldModel w(Default());
  const PlanPredictor pred(w);
  const GaussianMixture b = OneFrameBelief(w, {4.0, 0.0, 0.0});
  struct Case {
    std::vector<double> stops;
  };
  for (const Case& c : {Case{{3.0}}, Case{{2.0}}, Case{{3.0, 2.0}}}) {
    PlanSpec spec;
    spec.check_at_dock = false;
    for (double d : c.stops) spec.stops.push_back({LookingPosture(d, 0.0, 0.0), 1});
    const PlanPrediction p = pred.Predict(b, spec);
    ASSERT_TRUE(p.feasible) << p.reason;
    const MonteCarloResult mc = SimulatePlan(pred, b, spec, 6000, 42);
    const auto [lo, hi] = Wilson(mc.failures, mc.accepted, 4.0);
    EXPECT_GT(p.failure, lo / 1.5) << c.stops.size() << " stops";
    EXPECT_LT(p.failure, hi * 1.5) << c.stops.size() << " stops";
  }
}

TEST(PlanPrediction, MoreMeasurementsCloserInLowerTheFailure) {
  const WorldModel w(Default());
  const PlanPredictor pred(w);
  const GaussianMixture b = OneFrameBelief(w, {4.0, 0.0, 0.0});
  PlanSpec far, near;
  far.check_at_dock = near.check_at_dock = false;
  far.stops.push_back({LookingPosture(3.0, 0.0, 0.0), 1});
  near.stops.push_back({LookingPosture(1.5, 0.0, 0.0), 1});
  EXPECT_LT(pred.Predict(b, near).failure, 0.1 * pred.Predict(b, far).failure);
}

TEST(PlanPrediction, RejectsAStopUnderTheSmallestStep) {
  const WorldModel w(Default());
  const PlanPredictor pred(w);
  const GaussianMixture b = OneFrameBelief(w, {2.0, 0.0, 0.0});
  PlanSpec spec;
  spec.stops.push_back({LookingPosture(1.9, 0.0, 0.0), 1});
  const PlanPrediction p = pred.Predict(b, spec);
  EXPECT_FALSE(p.feasible);
  EXPECT_NE(p.reason.find("under the smallest step"), std::string::npos) << p.reason;
}

TEST(Policy, DocksWhenTheBeliefIsWithinToleranceAtTheDockingPoint) {
  const WorldModel w(Default());
  auto policy = MakePolicy("optimised", w);
  GaussianMixture b;
  b.components.push_back({1.0, {{1.0, 0.0005, 0.0002}, Eigen::Vector3d(1e-8, 1e-8, 1e-8).asDiagonal()}, "close"});
  const Plan p = policy->MakePlan(b);
  EXPECT_EQ(p.decision, Decision::kDock) << p.reason;
  EXPECT_NEAR(p.next_target_V.x, 1.0, 1e-12);
  EXPECT_LT(p.predicted_failure, w.scenario.accepted_failure_probability);
}

TEST(Policy, BacksUpWhenOffAxisTooCloseToSteer) {
  // 0.3 m off the pallet's axis at 1.2 m: no forward path corrects that before the
  // docking point (issue 6).
  const WorldModel w(Default());
  for (const std::string name : {"optimised", "paper"}) {
    auto policy = MakePolicy(name, w);
    GaussianMixture b;
    b.components.push_back({1.0, {{1.2, 0.3, 0.0}, Eigen::Vector3d(1e-6, 1e-6, 1e-6).asDiagonal()}, "off"});
    const Plan p = policy->MakePlan(b);
    EXPECT_EQ(p.decision, Decision::kBackUp) << name << ": " << ToString(p.decision) << " " << p.reason;
  }
}

TEST(Policy, OptimisedPlansRespectTheConstraints) {
  const WorldModel w(Default());
  auto policy = MakePolicy("optimised", w);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 6; ++trial) {
    const Pose2 X{3.6 + 0.3 * u(rng), 0.3 * u(rng), 0.3 * u(rng)};
    policy->Reset();
    const Plan p = policy->MakePlan(OneFrameBelief(w, X));
    ASSERT_NE(p.decision, Decision::kAbort) << p.reason;
    double last = -Inverse(X).x;
    Pose2 from = Inverse(X);
    for (const Stop& s : p.spec.stops) {
      const double d = -s.X_PV.x;
      EXPECT_GE(d, w.scenario.camera.min_range_m - 1e-9);
      EXPECT_LE(d, w.scenario.camera.max_range_m + 1e-9);
      EXPECT_GE(MoveBetween(w, from, s.X_PV).length_m, w.scenario.vehicle.min_step_m - 1e-9);
      EXPECT_TRUE(w.measurement.View(Inverse(s.X_PV)).all_blocks_visible);
      from = s.X_PV;
      last = d;
    }
    EXPECT_GE(last, w.scenario.docking_distance_m);
  }
}

TEST(Policy, RejectsBadBeliefsNamingTheField) {
  const WorldModel w(Default());
  auto policy = MakePolicy("optimised", w);
  auto message = [&](const GaussianMixture& b) {
    try {
      policy->MakePlan(b);
    } catch (const ValidationError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  GaussianMixture nan;
  nan.components.push_back({1.0, {{std::numeric_limits<double>::quiet_NaN(), 0, 0}, Eigen::Matrix3d::Identity()}, ""});
  EXPECT_EQ(message(nan), "belief.components[0].mean[0]: not finite (nan)");
  GaussianMixture psd;
  Eigen::Matrix3d c = Eigen::Matrix3d::Identity();
  c(1, 1) = -1.0;
  psd.components.push_back({1.0, {{2, 0, 0}, c}, ""});
  EXPECT_NE(message(psd).find("belief.components[0].covariance: not positive definite"), std::string::npos);
  GaussianMixture w2;
  w2.components.push_back({0.7, {{2, 0, 0}, Eigen::Matrix3d::Identity() * 1e-4}, ""});
  EXPECT_EQ(message(w2), "belief.components[].weight: weights sum to 0.7, not 1");
  EXPECT_THROW(MakePolicy("teleport", w), ValidationError);
}

}  // namespace
}  // namespace palletdock::planner
