#include "palletdock/mission/study.h"

#include <gtest/gtest.h>

#include "palletdock/model/gaussian.h"

namespace palletdock::mission {
namespace {

Scenario Default() { return LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json"); }

StudyOptions Small() {
  StudyOptions o;
  o.policies = {"straight", "reaim"};
  o.trials = 5;
  o.seed = 11;
  o.threads = 2;
  return o;
}

void ExpectSameSummary(const std::vector<PolicySummary>& a, const std::vector<PolicySummary>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    // Exactly equal: the same records summed in the same order.
    EXPECT_EQ(a[i].name, b[i].name);
    EXPECT_EQ(a[i].trials, b[i].trials);
    EXPECT_EQ(a[i].successes, b[i].successes);
    EXPECT_EQ(a[i].failure_rate, b[i].failure_rate);
    EXPECT_EQ(a[i].failure_upper95, b[i].failure_upper95);
    EXPECT_EQ(a[i].mean_time_s, b[i].mean_time_s);
    EXPECT_EQ(a[i].mean_path_m, b[i].mean_path_m);
    EXPECT_EQ(a[i].mean_stops, b[i].mean_stops);
    EXPECT_EQ(a[i].backups, b[i].backups);
    EXPECT_EQ(a[i].mean_predicted_failure, b[i].mean_predicted_failure);
    EXPECT_EQ(a[i].failures_by_cause, b[i].failures_by_cause);
  }
}

TEST(Study, MergedShardsEqualTheSingleRunExactly) {
  const Scenario sc = Default();
  const StudyOptions whole = Small();
  const StudyResult single = RunStudy(sc, whole);
  ASSERT_EQ(single.records.size(), 10u);

  // Three shards (of sizes 2, 2, 1), each through its JSON text, merged out of order.
  std::vector<StudyResult> shards;
  for (const int i : {2, 0, 1}) {
    StudyOptions o = whole;
    o.shard_index = i;
    o.shard_count = 3;
    o.threads = 1;
    const std::string text = StudyToJson(RunStudy(sc, o)).dump();
    shards.push_back(StudyFromJson(nlohmann::json::parse(text), "shard" + std::to_string(i)));
  }
  const StudyResult merged = MergeShards(shards);
  ASSERT_TRUE(merged.Complete());
  ASSERT_EQ(merged.records.size(), single.records.size());
  for (std::size_t i = 0; i < single.records.size(); ++i) {
    EXPECT_EQ(merged.records[i].trial, single.records[i].trial);
    EXPECT_EQ(merged.records[i].policy, single.records[i].policy);
    EXPECT_EQ(merged.records[i].outcome, single.records[i].outcome);
    EXPECT_EQ(merged.records[i].final_error, single.records[i].final_error);
    EXPECT_EQ(merged.records[i].time_s, single.records[i].time_s);
  }
  ExpectSameSummary(Summarise(merged), Summarise(single));
  // The written summary and records agree to the last bit (the shard layout aside).
  const nlohmann::json jm = StudyToJson(merged), js = StudyToJson(single);
  EXPECT_EQ(jm.at("policies").dump(), js.at("policies").dump());
  EXPECT_EQ(jm.at("records").dump(), js.at("records").dump());
  EXPECT_EQ(jm.at("scenario_fingerprint"), js.at("scenario_fingerprint"));
}

TEST(Study, SummaryCountsEveryTrialOnceAndTheWilsonIntervalMatchesItsFormula) {
  StudyResult r;
  r.policies = {"a"};
  r.trials = 4;
  for (int i = 0; i < 4; ++i) {
    TrialRecord t;
    t.trial = i;
    t.policy = "a";
    t.outcome = i == 3 ? Outcome::kLateral : Outcome::kDocked;
    t.time_s = 10.0 * (i + 1);
    t.stops = i;
    r.records.push_back(t);
  }
  const PolicySummary s = Summarise(r).at(0);
  EXPECT_EQ(s.successes, 3);
  EXPECT_EQ(s.failures_by_cause.at("lateral"), 1);
  EXPECT_EQ(s.failures_by_cause.at("depth"), 0);
  EXPECT_DOUBLE_EQ(s.failure_rate, 0.25);
  EXPECT_DOUBLE_EQ(s.mean_time_s, 25.0);
  EXPECT_DOUBLE_EQ(s.mean_stops, 1.5);
  // Wilson, 3 of 4 at z = 1.96: (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n),
  // evaluated by hand: 0.30064 and 0.95441.
  EXPECT_NEAR(s.success_interval95[0], 0.30064, 1e-5);
  EXPECT_NEAR(s.success_interval95[1], 0.95441, 1e-5);
  // No failure in 3000: the upper end of the failure rate is about 1.28e-3 (the rule of three
  // would give 1e-3; Wilson's bound is z^2 / (n + z^2)).
  const auto w = WilsonInterval(3000, 3000);
  EXPECT_NEAR(1.0 - w[0], 1.96 * 1.96 / (3000 + 1.96 * 1.96), 1e-12);
}

TEST(Study, MergeRefusesShardsOfDifferentStudies) {
  StudyResult a;
  a.scenario_name = "default";
  a.scenario_fingerprint = "00000000000000aa";
  a.policies = {"straight"};
  a.trials = 4;
  a.seed = 1;
  a.shard_count = 2;
  a.shards = {0};
  for (const int i : ShardTrials(4, 0, 2)) a.records.push_back({i, "straight"});
  StudyResult b = a;
  b.shards = {1};
  b.records.clear();
  for (const int i : ShardTrials(4, 1, 2)) b.records.push_back({i, "straight"});
  EXPECT_NO_THROW(MergeShards({a, b}));

  auto message = [](const std::vector<StudyResult>& s) {
    try {
      MergeShards(s);
    } catch (const ValidationError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  StudyResult c = b;
  c.seed = 2;
  EXPECT_NE(message({a, c}).find("seed"), std::string::npos) << message({a, c});
  c = b;
  c.scenario_fingerprint = "00000000000000bb";
  EXPECT_NE(message({a, c}).find("scenario_fingerprint"), std::string::npos);
  c = b;
  c.policies = {"reaim"};
  EXPECT_NE(message({a, c}).find("policies"), std::string::npos);
  c = b;
  c.mission.max_backups = 1;
  EXPECT_NE(message({a, c}).find("mission"), std::string::npos);
  EXPECT_NE(message({a, a}).find("given twice"), std::string::npos);
  EXPECT_NE(message({a}).find("missing shard(s) 1 of 2"), std::string::npos) << message({a});
  EXPECT_NO_THROW(MergeShards({a}, /*allow_incomplete=*/true));
}

TEST(Study, ShardsPartitionTheTrials) {
  std::vector<int> seen(10, 0);
  for (int i = 0; i < 4; ++i)
    for (const int t : ShardTrials(10, i, 4)) ++seen[static_cast<std::size_t>(t)];
  for (const int n : seen) EXPECT_EQ(n, 1);
  StudyOptions o;
  ParseShard("3/16", &o);
  EXPECT_EQ(o.shard_index, 3);
  EXPECT_EQ(o.shard_count, 16);
  EXPECT_THROW(ParseShard("16/16", &o), ValidationError);
  EXPECT_THROW(ParseShard("1-4", &o), ValidationError);
}

TEST(Study, PlotsAreDrawn) {
  const Scenario sc = Default();
  StudyResult r;
  r.policies = {"a", "b"};
  r.trials = 2;
  for (int i = 0; i < 2; ++i) {
    r.records.push_back({i, "a", Outcome::kDocked});
    r.records.push_back({i, "b", i == 0 ? Outcome::kLateral : Outcome::kDocked});
  }
  const std::vector<PolicySummary> s = Summarise(r);
  const cv::Mat success = PlotSuccessAndTime(s), cross = PlotCrossRangeAtDocking(sc), cal = PlotCalibration(s);
  for (const cv::Mat* m : {&success, &cross, &cal}) {
    ASSERT_EQ(m->type(), CV_8UC3);
    // Something beyond the white background was drawn.
    EXPECT_LT(cv::mean(*m)[0], 254.0);
  }
}

}  // namespace
}  // namespace palletdock::mission
