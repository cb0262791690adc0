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

TEST(Policy, EveryAlgorithmReturnsAPlanThatMeetsTheConstraints) {
  // The NLopt algorithms of the comparison (docs/planner.md): each result is
  // re-predicted and re-checked after optimize(), so whatever the algorithm reports,
  // the plan returned is feasible; on these beliefs P_r = 1e-3 is reachable (a stop
  // near the docking point and the check there), so each must meet it.
  const WorldModel w(Default());
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Pose2 X{3.7 + 0.2 * u(rng), 0.1 * u(rng), 0.2 * u(rng)};
  for (const std::string& algorithm : OptimiserAlgorithms()) {
    OptimisedOptions o;
    o.algorithm = algorithm;
    auto policy = MakePolicy("optimised", w, o);
    const Plan p = policy->MakePlan(OneFrameBelief(w, X));
    ASSERT_EQ(p.status, PlanStatus::kOk) << algorithm << ": " << p.reason;
    EXPECT_GT(p.evaluations, 0) << algorithm;
    const PlanPrediction again = PlanPredictor(w).Predict(OneFrameBelief(w, X), p.spec);
    ASSERT_TRUE(again.feasible) << algorithm << ": " << again.reason;
    EXPECT_LE(again.failure, w.scenario.accepted_failure_probability) << algorithm;
    EXPECT_DOUBLE_EQ(again.failure, p.predicted_failure) << algorithm;
  }
  OptimisedOptions bad;
  bad.algorithm = "simplex";
  EXPECT_THROW(MakePolicy("optimised", w, bad), ValidationError);
}

TEST(Policy, SameSeedSamePlan) {
  // nlopt::srand before every search: the multistart (random low-discrepancy starts)
  // gives the same plan twice.
  const WorldModel w(Default());
  OptimisedOptions o;
  o.algorithm = "mlsl";
  const GaussianMixture b = OneFrameBelief(w, {3.8, 0.08, -0.1});
  const Plan a = MakePolicy("optimised", w, o)->MakePlan(b);
  const Plan c = MakePolicy("optimised", w, o)->MakePlan(b);
  ASSERT_EQ(a.spec.stops.size(), c.spec.stops.size());
  for (std::size_t i = 0; i < a.spec.stops.size(); ++i) {
    EXPECT_EQ(a.spec.stops[i].X_PV.x, c.spec.stops[i].X_PV.x);
    EXPECT_EQ(a.spec.stops[i].X_PV.y, c.spec.stops[i].X_PV.y);
    EXPECT_EQ(a.spec.stops[i].X_PV.theta, c.spec.stops[i].X_PV.theta);
  }
  EXPECT_EQ(a.evaluations, c.evaluations);
}

TEST(Policy, WarmBackUpIsAsGoodAsACold) {
  // The replan after a failed check at the docking point (3 mm off axis: docking now
  // would fail with ~4e-3 > P_r), warm-started from the stop the approach used,
  // against the same replan searched cold. The warm one must back up, meet P_r, take
  // fewer predictions, and lose at most 2 % of expected time (the search tolerances
  // are 1e-3 s, the rest is where the local searches end).
  const WorldModel w(Default());
  auto policy = MakePolicy("optimised", w);
  policy->MakePlan(OneFrameBelief(w, {3.9, 0.05, 0.1}));
  const Pose2 X_VP = Inverse(Pose2{-w.scenario.docking_distance_m, 0.003, 0.0});
  GaussianMixture at_dock;
  at_dock.components.push_back({1.0, {X_VP.Vector(), w.measurement.Predict(X_VP).Covariance(3)}, "dock"});
  const Plan warm = policy->MakePlan(at_dock);
  policy->Reset();
  const Plan cold = policy->MakePlan(at_dock);
  for (const Plan* p : {&warm, &cold}) {
    EXPECT_EQ(p->decision, Decision::kBackUp) << p->reason;
    EXPECT_EQ(p->status, PlanStatus::kOk) << p->reason;
    ASSERT_FALSE(p->spec.stops.empty());
    EXPECT_GE(-p->spec.stops.front().X_PV.x, w.scenario.docking_distance_m + w.scenario.vehicle.min_step_m - 1e-9);
  }
  EXPECT_LT(warm.evaluations, cold.evaluations);
  EXPECT_LT(warm.expected_time_s, 1.02 * cold.expected_time_s);
}

// The lambda objective's value of a plan: ln P_fail + lambda * expected time.
double LambdaValue(const Plan& p, double lambda) { return std::log(p.predicted_failure) + lambda * p.expected_time_s; }

TEST(Objective, NamesAndBadValues) {
  EXPECT_EQ(ParseObjective("time"), Objective::kTime);
  EXPECT_EQ(ParseObjective("failure"), Objective::kFailure);
  EXPECT_EQ(ParseObjective("lambda"), Objective::kLambda);
  for (Objective o : {Objective::kTime, Objective::kFailure, Objective::kLambda}) EXPECT_EQ(ParseObjective(ToString(o)), o);
  try {
    ParseObjective("speed");
    ADD_FAILURE() << "no error";
  } catch (const ValidationError& e) {
    EXPECT_NE(std::string(e.what()).find("objective"), std::string::npos) << e.what();
  }
  const WorldModel w(Default());
  for (double bad : {-0.5, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    OptimisedOptions o;
    o.objective = Objective::kLambda;
    o.lambda = bad;
    try {
      MakePolicy("optimised", w, o);
      ADD_FAILURE() << "no error for lambda " << bad;
    } catch (const ValidationError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("lambda", 0), 0u) << e.what();
    }
  }
}

TEST(Objective, LambdaTradesFailureAgainstTime) {
  const WorldModel w(Default());
  const GaussianMixture b = OneFrameBelief(w, {3.9, 0.05, 0.1});
  auto plan = [&](Objective objective, double lambda) {
    OptimisedOptions o;
    o.objective = objective;
    o.lambda = lambda;
    return MakePolicy("optimised", w, o)->MakePlan(b);
  };
  const Plan by_time = plan(Objective::kTime, 0.0);
  const Plan by_failure = plan(Objective::kFailure, 0.0);
  // lambda = 0 is the failure objective: the same searches, the same plan.
  const Plan zero = plan(Objective::kLambda, 0.0);
  ASSERT_EQ(zero.spec.stops.size(), by_failure.spec.stops.size());
  EXPECT_EQ(zero.predicted_failure, by_failure.predicted_failure);
  EXPECT_EQ(zero.expected_time_s, by_failure.expected_time_s);
  // The failure objective finds a plan at least as reliable as the time objective's
  // (which only has to meet P_r), and the time objective one at least as fast.
  EXPECT_LE(by_failure.predicted_failure, by_time.predicted_failure);
  EXPECT_LE(by_time.expected_time_s, by_failure.expected_time_s);
  // Each lambda's plan is at least as good under its own objective as the two plans
  // above (up to the searches' tolerance, 1e-3 in the objective), and a larger lambda
  // does not give a slower plan.
  double previous_time = std::numeric_limits<double>::infinity();
  for (double lambda : {0.01, 0.1, 1.0}) {
    const Plan p = plan(Objective::kLambda, lambda);
    ASSERT_NE(p.decision, Decision::kAbort) << p.reason;
    EXPECT_LE(LambdaValue(p, lambda), LambdaValue(by_time, lambda) + 1e-2) << lambda;
    EXPECT_LE(LambdaValue(p, lambda), LambdaValue(by_failure, lambda) + 1e-2) << lambda;
    EXPECT_LE(p.expected_time_s, previous_time + 0.05) << lambda;
    previous_time = p.expected_time_s;
  }
}

}  // namespace
}  // namespace palletdock::planner
