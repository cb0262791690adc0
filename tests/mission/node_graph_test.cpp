// The node-graph wiring of the closed loop against the direct-call wiring: for the same
// scenario and seed both must drive the same trajectory and reach the same outcome. The
// messages carry every number as an IEEE double and each node runs the same library
// code on the same inputs in the same order, so the comparison is exact (EXPECT_EQ on
// doubles), not within a tolerance.
#include "palletdock/mission/node_graph.h"

#include <gtest/gtest.h>

namespace palletdock::mission {
namespace {

Scenario Default() { return LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json"); }

void ExpectSameMission(const MissionResult& direct, const MissionResult& graph) {
  ASSERT_EQ(direct.steps.size(), graph.steps.size());
  for (std::size_t i = 0; i < direct.steps.size(); ++i) {
    SCOPED_TRACE("step " + std::to_string(i));
    const StepRecord& a = direct.steps[i];
    const StepRecord& b = graph.steps[i];
    EXPECT_EQ(a.true_X_WV.x, b.true_X_WV.x);
    EXPECT_EQ(a.true_X_WV.y, b.true_X_WV.y);
    EXPECT_EQ(a.true_X_WV.theta, b.true_X_WV.theta);
    EXPECT_EQ(a.frames, b.frames);
    EXPECT_EQ(a.time_s, b.time_s);
    ASSERT_EQ(a.belief.mixture.components.size(), b.belief.mixture.components.size());
    for (std::size_t c = 0; c < a.belief.mixture.components.size(); ++c) {
      EXPECT_EQ(a.belief.mixture.components[c].weight, b.belief.mixture.components[c].weight);
      EXPECT_EQ(a.belief.mixture.components[c].gaussian.mean, b.belief.mixture.components[c].gaussian.mean);
      EXPECT_EQ(a.belief.mixture.components[c].gaussian.covariance, b.belief.mixture.components[c].gaussian.covariance);
    }
    ASSERT_EQ(a.observations.size(), b.observations.size());
    for (std::size_t k = 0; k < a.observations.size(); ++k) {
      EXPECT_EQ(a.observations[k].status, b.observations[k].status);
      EXPECT_EQ(a.observations[k].sequence, b.observations[k].sequence);
      ASSERT_EQ(a.observations[k].hypotheses.size(), b.observations[k].hypotheses.size());
      if (!a.observations[k].hypotheses.empty()) {
        EXPECT_EQ(a.observations[k].hypotheses[0].X_VP.Vector(), b.observations[k].hypotheses[0].X_VP.Vector());
      }
    }
    EXPECT_EQ(a.plan.decision, b.plan.decision);
    EXPECT_EQ(a.plan.predicted_failure, b.plan.predicted_failure);
    EXPECT_EQ(a.plan.next_target_V.x, b.plan.next_target_V.x);
    EXPECT_EQ(a.plan.next_target_V.y, b.plan.next_target_V.y);
    EXPECT_EQ(a.plan.next_target_V.theta, b.plan.next_target_V.theta);
    EXPECT_EQ(a.plan.reason, b.plan.reason);
    ASSERT_EQ(a.priors.size(), b.priors.size());
    for (std::size_t k = 0; k < a.priors.size(); ++k) {
      ASSERT_EQ(a.priors[k].has_value(), b.priors[k].has_value());
      if (a.priors[k]) {
        EXPECT_EQ(a.priors[k]->mean, b.priors[k]->mean);
      }
    }
    EXPECT_EQ(a.drive.status, b.drive.status);
    EXPECT_EQ(a.drive.X_W_end.x, b.drive.X_W_end.x);
    EXPECT_EQ(a.drive.X_W_end.y, b.drive.X_W_end.y);
    EXPECT_EQ(a.drive.X_W_end.theta, b.drive.X_W_end.theta);
  }
  EXPECT_EQ(direct.outcome, graph.outcome);
  EXPECT_EQ(direct.message, graph.message);
  EXPECT_EQ(direct.final_error, graph.final_error);
  EXPECT_EQ(direct.stops, graph.stops);
  EXPECT_EQ(direct.backups, graph.backups);
  EXPECT_EQ(direct.time_s, graph.time_s);
  EXPECT_EQ(direct.path_m, graph.path_m);
  EXPECT_EQ(direct.first_predicted_failure, graph.first_predicted_failure);
}

TEST(NodeGraph, GivesTheSameTrajectoryAndOutcomeAsDirectCallsForTheDemoSeed) {
  const Scenario sc = Default();
  NodeGraphOptions o;
  NodeGraphStats stats;
  const MissionResult direct = RunMission(sc, 1, o.mission);
  const MissionResult graph = RunMissionOnNodeGraph(sc, 1, o, &stats);
  ExpectSameMission(direct, graph);
  EXPECT_TRUE(graph.Success()) << graph.message;
  // Every frame went through perception and the estimator as a message, and no node
  // rejected anything.
  int frames = 0;
  for (const StepRecord& s : graph.steps) frames += s.frames;
  EXPECT_EQ(stats.frames, static_cast<std::uint64_t>(frames));
  EXPECT_EQ(stats.observations, stats.frames);
  EXPECT_EQ(stats.rejected, 0u);
  // One plan per step whose belief held the pallet (a lost belief is re-acquired without one).
  std::uint64_t planned = 0;
  for (const StepRecord& s : graph.steps) planned += s.belief.lost ? 0 : 1;
  EXPECT_EQ(stats.plans, planned);
}

TEST(NodeGraph, GivesTheSameResultAsDirectCallsForOtherSeedsAndPolicies) {
  const Scenario sc = Default();
  for (const auto& [seed, policy] : std::vector<std::pair<std::uint64_t, std::string>>{{2, "optimised"}, {3, "paper"}, {4, "straight"}}) {
    SCOPED_TRACE(policy + " seed " + std::to_string(seed));
    NodeGraphOptions o;
    o.mission.policy = policy;
    ExpectSameMission(RunMission(sc, seed, o.mission), RunMissionOnNodeGraph(sc, seed, o));
  }
}

}  // namespace
}  // namespace palletdock::mission
