// Moment-preserving merging and Runnalls' cost.
#include "palletdock/estimator/mixture_reduction.h"

#include <gtest/gtest.h>

#include <random>

#include "palletdock/model/se2.h"

namespace palletdock::estimator {
namespace {

GaussianMixture RandomMixture(std::mt19937_64& rng, int n, double theta0) {
  std::normal_distribution<double> n01;
  std::uniform_real_distribution<double> u(0.1, 1.0);
  GaussianMixture m;
  for (int i = 0; i < n; ++i) {
    Eigen::Matrix3d a;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) a(r, c) = n01(rng);
    MixtureComponent comp;
    comp.weight = u(rng);
    comp.gaussian.mean = Eigen::Vector3d(3.0 + 0.05 * n01(rng), 0.05 * n01(rng), WrapAngle(theta0 + 0.02 * n01(rng)));
    comp.gaussian.covariance = 1e-4 * (a * a.transpose() + 0.1 * Eigen::Matrix3d::Identity());
    comp.label = std::string(1, static_cast<char>('a' + i));
    m.components.push_back(comp);
  }
  m.Normalize();
  return m;
}

void ExpectSameMoments(const Gaussian3& a, const Gaussian3& b) {
  // Both are sums of a few O(1) and O(1e-4) terms: 1e-12 is ~1e4 times round-off.
  Eigen::Vector3d d = a.mean - b.mean;
  d.z() = WrapAngle(d.z());
  EXPECT_LT(d.cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((a.covariance - b.covariance).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(MergeComponents, PreservesTheMixtureMeanAndCovariance) {
  std::mt19937_64 rng(3);
  for (const double theta0 : {0.1, 3.13}) {  // also across the +-pi wrap
    const GaussianMixture before = RandomMixture(rng, 4, theta0);
    GaussianMixture after = before;
    after.components[1] = MergeComponents(before.components[1], before.components[3]);
    after.components.erase(after.components.begin() + 3);
    EXPECT_NEAR(after.components[1].weight, before.components[1].weight + before.components[3].weight, 1e-15);
    ExpectSameMoments(before.MomentMatched(), after.MomentMatched());
  }
}

TEST(ReduceMixture, ToOneComponentGivesTheMomentMatchedGaussian) {
  std::mt19937_64 rng(4);
  const GaussianMixture before = RandomMixture(rng, 6, -3.13);
  GaussianMixture after = before;
  std::vector<ConsiderCross> cross(6);
  ConsiderCross expected_cross = ConsiderCross::Zero();
  for (int i = 0; i < 6; ++i) {
    cross[i] = ConsiderCross::Random();
    expected_cross += before.components[i].weight * cross[i];
  }
  ReductionOptions o;
  o.prune_weight = 0.0;
  o.max_components = 1;
  const ReductionSummary s = ReduceMixture(o, &after, &cross);
  EXPECT_EQ(s.merged, 5);
  ASSERT_EQ(after.components.size(), 1u);
  EXPECT_NEAR(after.components[0].weight, 1.0, 1e-15);
  ExpectSameMoments(before.MomentMatched(), after.components[0].gaussian);
  EXPECT_LT((cross[0] - expected_cross).cwiseAbs().maxCoeff(), 1e-14);
}

TEST(ReduceMixture, CapMergesTheCheapestPairFirstAndKeepsMomentsAtEveryCap) {
  std::mt19937_64 rng(5);
  const GaussianMixture before = RandomMixture(rng, 7, 0.0);
  for (int cap = 6; cap >= 2; --cap) {
    GaussianMixture after = before;
    ReductionOptions o;
    o.prune_weight = 0.0;
    o.merge_cost = 0.0;
    o.max_components = cap;
    ReduceMixture(o, &after);
    ASSERT_EQ(static_cast<int>(after.components.size()), cap);
    for (std::size_t i = 1; i < after.components.size(); ++i)
      EXPECT_GE(after.components[i - 1].weight, after.components[i].weight);
    ExpectSameMoments(before.MomentMatched(), after.MomentMatched());
  }
}

TEST(RunnallsCost, IsZeroForIdenticalComponentsAndGrowsWithSeparation) {
  MixtureComponent a{0.5, {{3.0, 0.0, 0.0}, Eigen::Vector3d(1e-4, 1e-4, 1e-4).asDiagonal()}, "a"};
  EXPECT_NEAR(RunnallsCost(a, a), 0.0, 1e-12);
  double last = 0.0;
  for (const double dy : {0.001, 0.01, 0.03, 0.1}) {
    MixtureComponent b = a;
    b.gaussian.mean.y() = dy;
    const double cost = RunnallsCost(a, b);
    EXPECT_GT(cost, last);
    EXPECT_NEAR(cost, RunnallsCost(b, a), 1e-12);
    // Equal weights and covariances: B = 0.5 * (w_a + w_b) * log(1 + dy^2 / (4 s^2)).
    EXPECT_NEAR(cost, 0.5 * std::log(1.0 + dy * dy / (4.0 * 1e-4)), 1e-12);
    last = cost;
  }
}

TEST(ReduceMixture, PrunesSmallWeightsButNeverTheMostLikely) {
  GaussianMixture m;
  const Eigen::Matrix3d c = Eigen::Matrix3d::Identity() * 1e-4;
  m.components = {{0.6, {{3.0, 0.0, 0.0}, c}, "a"}, {0.39995, {{3.0, 0.3, 0.0}, c}, "b"},
                  {0.00005, {{3.0, -0.3, 0.0}, c}, "c"}};
  const ReductionSummary s = ReduceMixture(ReductionOptions{}, &m);
  EXPECT_EQ(s.pruned, 1);
  ASSERT_EQ(m.components.size(), 2u);
  EXPECT_EQ(m.components[0].label, "a");
  EXPECT_NEAR(m.components[0].weight, 0.6 / 0.99995, 1e-15);
  std::string error;
  ReductionOptions bad;
  bad.max_components = 0;
  EXPECT_FALSE(bad.IsValid(&error));
  EXPECT_EQ(error, "reduction.max_components: must be >= 1 (0)");
}

}  // namespace
}  // namespace palletdock::estimator
