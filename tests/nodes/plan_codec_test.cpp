// The planner's Plan through the wire and back, and the command it gives the vehicle.
#include "palletdock/nodes/plan_codec.h"

#include <gtest/gtest.h>

#include "palletdock/planner/policy.h"

namespace palletdock::nodes {
namespace {
namespace v1 = palletdock::v1;

planner::Plan OptimisedPlan() {
  const Scenario sc = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json");
  const planner::WorldModel world(sc);
  auto policy = planner::MakePolicy("optimised", world);
  GaussianMixture b;
  b.components.push_back({1.0, {Eigen::Vector3d(3.0, 0.05, 0.1), Eigen::Vector3d(0.0025, 0.0025, 0.0025).asDiagonal()}, ""});
  return policy->MakePlan(b);
}

// The paper policy's plan carries the seed's 3-sigma check through the wire; a value
// outside [0, 10] is refused at the boundary, naming the field.
TEST(PlanCodec, CheckSigmasRoundTripsAndIsValidated) {
  const Scenario sc = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json");
  const planner::WorldModel world(sc);
  auto policy = planner::MakePolicy("paper", world);
  GaussianMixture b;
  b.components.push_back({1.0, {Eigen::Vector3d(3.9, 0.02, 0.05), Eigen::Vector3d(1e-4, 1e-5, 2e-5).asDiagonal()}, ""});
  const planner::Plan p = policy->MakePlan(b);
  ASSERT_EQ(p.spec.check_sigmas, 3.0);
  v1::Plan m = PlanToProto(p);
  proto::ValidatePlan(m, {}, "plan");
  EXPECT_EQ(PlanFromProto(m).spec.check_sigmas, 3.0);
  m.set_check_sigmas(-1.0);
  try {
    proto::ValidatePlan(m, {}, "plan");
    FAIL() << "accepted check_sigmas -1";
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), "plan.check_sigmas");
  }
}

TEST(PlanCodec, RoundTripsEveryFieldOfAPlannerPlanExactly) {
  const planner::Plan p = OptimisedPlan();
  ASSERT_FALSE(p.spec.stops.empty());
  const v1::Plan m = PlanToProto(p);
  proto::ValidatePlan(m, {}, "plan");  // what the planner makes passes the boundary checks
  const planner::Plan q = PlanFromProto(m);
  EXPECT_EQ(q.status, p.status);
  EXPECT_EQ(q.decision, p.decision);
  ASSERT_EQ(q.spec.stops.size(), p.spec.stops.size());
  for (std::size_t i = 0; i < p.spec.stops.size(); ++i) {
    EXPECT_EQ(q.spec.stops[i].X_PV.Vector(), p.spec.stops[i].X_PV.Vector());
    EXPECT_EQ(q.spec.stops[i].frames, p.spec.stops[i].frames);
  }
  EXPECT_EQ(q.spec.check_at_dock, p.spec.check_at_dock);
  EXPECT_EQ(q.spec.dock_frames, p.spec.dock_frames);
  EXPECT_EQ(q.spec.dock_risk, p.spec.dock_risk);
  EXPECT_EQ(q.spec.check_sigmas, p.spec.check_sigmas);
  EXPECT_EQ(q.next_target_V.Vector(), p.next_target_V.Vector());
  EXPECT_EQ(q.next_frames, p.next_frames);
  EXPECT_EQ(q.predicted_failure, p.predicted_failure);
  EXPECT_EQ(q.log10_failure, p.log10_failure);
  EXPECT_EQ(q.accept_probability, p.accept_probability);
  EXPECT_EQ(q.expected_time_s, p.expected_time_s);
  EXPECT_EQ(q.path_length_m, p.path_length_m);
  EXPECT_EQ(q.policy, p.policy);
  EXPECT_EQ(q.reason, p.reason);
  EXPECT_EQ(q.evaluations, p.evaluations);
  EXPECT_EQ(m.error_code(), v1::ERROR_CODE_OK);
}

TEST(PlanCodec, MapsEveryDecisionByNameBothWays) {
  for (planner::Decision d : {planner::Decision::kMeasure, planner::Decision::kDock, planner::Decision::kBackUp,
                              planner::Decision::kStop, planner::Decision::kAbort})
    EXPECT_EQ(DecisionFromProto(DecisionToProto(d)), d) << planner::ToString(d);
  EXPECT_EQ(DecisionToProto(planner::Decision::kMeasure), v1::DECISION_MEASURE);
  EXPECT_EQ(DecisionFromProto(v1::DECISION_UNSPECIFIED), planner::Decision::kStop);
}

TEST(PlanCodec, ADockCommandDrivesStraightInWithoutFrames) {
  planner::Plan p;
  p.decision = planner::Decision::kDock;
  p.next_target_V = {0.95, 0.004, 0.01};
  p.next_frames = 3;
  const v1::PostureCommand c = CommandFromPlan(p);
  EXPECT_EQ(c.decision(), v1::DECISION_DOCK);
  EXPECT_EQ(c.posture().target().x_m(), 0.95);
  EXPECT_EQ(c.posture().target().y_m(), 0.0);
  EXPECT_EQ(c.posture().target().theta_rad(), 0.0);
  EXPECT_EQ(c.posture().frames(), 0u);
  p.decision = planner::Decision::kStop;
  EXPECT_FALSE(CommandFromPlan(p).has_posture());
}

TEST(PlanCodec, AnInfeasiblePlanCarriesItsErrorCode) {
  planner::Plan p;
  p.status = planner::PlanStatus::kInfeasible;
  p.decision = planner::Decision::kAbort;
  p.reason = "no posture reaches the tolerance";
  const v1::Plan m = PlanToProto(p);
  EXPECT_EQ(m.error_code(), v1::ERROR_CODE_INFEASIBLE);
  EXPECT_EQ(m.error_message(), p.reason);
}

}  // namespace
}  // namespace palletdock::nodes
