#include "palletdock/model/gaussian.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace palletdock {
namespace {

Eigen::Matrix3d Spd() {
  Eigen::Matrix3d c;
  c << 4e-4, 1e-5, 2e-5, 1e-5, 9e-4, -3e-5, 2e-5, -3e-5, 1e-2;
  return c;
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const ValidationError& e) {
    return e.what();
  }
  return "";
}

TEST(Gaussian3, AcceptsASymmetricPositiveDefiniteCovariance) {
  Gaussian3 g{{1.0, 0.0, 0.1}, Spd()};
  EXPECT_NO_THROW(g.Validate("belief"));
}

TEST(Gaussian3, RejectsNaNMeanNamingTheEntry) {
  Gaussian3 g{{1.0, std::numeric_limits<double>::quiet_NaN(), 0.1}, Spd()};
  EXPECT_EQ(ErrorOf([&] { g.Validate("belief"); }), "belief.mean[1]: not finite (nan)");
}

TEST(Gaussian3, RejectsAsymmetricCovariance) {
  Eigen::Matrix3d c = Spd();
  c(0, 1) += 1e-6;
  Gaussian3 g{{1.0, 0.0, 0.0}, c};
  EXPECT_NE(ErrorOf([&] { g.Validate("b"); }).find("b.covariance: not symmetric"), std::string::npos);
}

TEST(Gaussian3, RejectsIndefiniteCovariance) {
  Eigen::Matrix3d c = Spd();
  c(2, 2) = -1e-3;
  Gaussian3 g{{1.0, 0.0, 0.0}, c};
  EXPECT_NE(ErrorOf([&] { g.Validate("b"); }).find("b.covariance: not positive definite"), std::string::npos);
}

TEST(Gaussian3, LogDensityMatchesClosedForm) {
  const Gaussian3 g{{0.0, 0.0, 0.0}, Eigen::Vector3d(1.0, 4.0, 9.0).asDiagonal()};
  const double expect = -0.5 * (1.0 + 0.25 + 0.0) - 0.5 * std::log(36.0) - 1.5 * std::log(2.0 * M_PI);
  EXPECT_NEAR(g.LogDensity({1.0, 1.0, 0.0}), expect, 1e-12);
  EXPECT_NEAR(g.Mahalanobis2({1.0, 1.0, 0.0}), 1.25, 1e-12);
}

TEST(GaussianMixture, RejectsWeightsNotSummingToOne) {
  GaussianMixture m;
  m.components.push_back({0.5, {{1, 0, 0}, Spd()}, "a"});
  m.components.push_back({0.4, {{1, 0.1, 0}, Spd()}, "b"});
  EXPECT_EQ(ErrorOf([&] { m.Validate("belief"); }), "belief.components[].weight: weights sum to 0.9, not 1");
}

TEST(GaussianMixture, RejectsEmptyAndNegativeWeights) {
  GaussianMixture m;
  EXPECT_EQ(ErrorOf([&] { m.Validate("belief"); }), "belief.components: empty");
  m.components.push_back({-0.5, {{1, 0, 0}, Spd()}, "a"});
  EXPECT_EQ(ErrorOf([&] { m.Validate("belief"); }), "belief.components[0].weight: must be finite and >= 0 (-0.5)");
}

TEST(GaussianMixture, MomentMatchedKeepsMeanAndSpread) {
  GaussianMixture m;
  const Eigen::Matrix3d c = Eigen::Matrix3d::Identity() * 1e-4;
  m.components.push_back({0.25, {{1.0, 0.0, 0.0}, c}, "a"});
  m.components.push_back({0.75, {{1.0, 0.2, 0.0}, c}, "b"});
  const Gaussian3 g = m.MomentMatched();
  EXPECT_NEAR(g.mean.y(), 0.15, 1e-12);
  // Var = E[var] + var of means = 1e-4 + 0.25*0.75*0.2^2.
  EXPECT_NEAR(g.covariance(1, 1), 1e-4 + 0.25 * 0.75 * 0.04, 1e-12);
  EXPECT_NEAR(g.covariance(0, 0), 1e-4, 1e-15);
  EXPECT_EQ(m.MostLikely(), 1u);
}

}  // namespace
}  // namespace palletdock
