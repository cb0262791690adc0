// The chi-square functions, and the estimator's consistency (NEES) in simulation
// without rendering: observations sampled from the measurement model at the truth.
#include "palletdock/estimator/consistency.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

namespace palletdock::estimator {
namespace {

// Closed forms: dof 1: erf(sqrt(x/2)); dof 2: 1 - exp(-x/2); dof 3: erf(sqrt(x/2)) -
// sqrt(2x/pi) exp(-x/2). The series / continued fraction agree to round-off.
TEST(ChiSquareCdf, MatchesClosedFormsForOneTwoAndThreeDof) {
  for (const double x : {0.01, 0.5, 1.0, 2.9, 3.1, 7.8, 16.0, 40.0}) {
    EXPECT_NEAR(ChiSquareCdf(x, 1.0), std::erf(std::sqrt(x / 2.0)), 1e-14) << x;
    EXPECT_NEAR(ChiSquareCdf(x, 2.0), -std::expm1(-x / 2.0), 1e-14) << x;
    EXPECT_NEAR(ChiSquareCdf(x, 3.0),
                std::erf(std::sqrt(x / 2.0)) - std::sqrt(2.0 * x / M_PI) * std::exp(-x / 2.0), 1e-14)
        << x;
  }
}

// Table values (Abramowitz & Stegun 26.8, and the usual 9-digit tables).
TEST(ChiSquareQuantile, MatchesTablesAndInvertsTheCdf) {
  EXPECT_NEAR(ChiSquareQuantile(0.95, 3), 7.814727903, 1e-8);
  EXPECT_NEAR(ChiSquareQuantile(0.999, 3), 16.26623620, 1e-7);
  EXPECT_NEAR(ChiSquareQuantile(0.975, 1), 5.023886187, 1e-8);
  EXPECT_NEAR(ChiSquareQuantile(0.025, 10), 3.246972780, 1e-8);
  EXPECT_NEAR(ChiSquareQuantile(0.975, 10), 20.48317735, 1e-7);
  EXPECT_NEAR(ChiSquareQuantile(0.025, 100), 74.22192747, 1e-7);
  EXPECT_NEAR(ChiSquareQuantile(0.975, 100), 129.5611972, 1e-6);
  // Up to p = 0.999: nearer 1 the quantile is ill-conditioned in p itself (dx = dp / pdf).
  for (const double p : {1e-9, 0.001, 0.025, 0.5, 0.975, 0.999})
    EXPECT_NEAR(ChiSquareQuantile(p, 2.0), -2.0 * std::log1p(-p), 1e-10 * (1.0 - 2.0 * std::log1p(-p))) << p;
  for (const double dof : {3.0, 30.0, 600.0, 6000.0})
    for (const double p : {0.025, 0.5, 0.975}) {
      const double q = ChiSquareQuantile(p, dof);
      EXPECT_NEAR(ChiSquareCdf(q, dof), p, 1e-12) << dof << " " << p;
      // Wilson-Hilferty is accurate to O(1/dof^1.5) relative: 1e-3 from 30 dof up.
      if (dof >= 30.0) {
        EXPECT_NEAR(ChiSquareQuantileWilsonHilferty(p, dof) / q, 1.0, 1e-3) << dof << " " << p;
      }
    }
  EXPECT_NEAR(NormalQuantile(0.975), 1.959963985, 1e-9);
  EXPECT_THROW(ChiSquareQuantile(1.0, 3.0), ValidationError);
}

TEST(MeanChiSquareBand, IsTheQuantilesOfTheSumOverTheSampleCount) {
  const auto band = MeanChiSquareBand(0.95, 3.0, 200);
  EXPECT_NEAR(band[0], ChiSquareQuantile(0.025, 600) / 200, 1e-15);
  EXPECT_NEAR(band[1], ChiSquareQuantile(0.975, 600) / 200, 1e-15);
  EXPECT_GT(band[0], 2.5);  // about 3 -+ 1.96 sqrt(6/200)
  EXPECT_LT(band[1], 3.5);
}

void Print(const char* name, const ConsistencyReport& r) {
  std::printf("%s: nees_mean %.3f (mixture %.3f) band [%.3f, %.3f] in band %.2f true top %.3f lost %d\n", name,
              r.nees_mean, r.nees_mixture_mean, r.nees_band[0], r.nees_band[1], r.fraction_in_band,
              r.true_association_top_rate, r.lost_trials);
  for (const auto& s : r.steps)
    std::printf("  step %d  r %.2f m  nees %.3f  mix %.3f  top %.3f  rms %.2e %.2e %.2e\n", s.step, s.distance_m,
                s.nees_top, s.nees_mixture, s.true_association_top_rate, s.rms.x(), s.rms.y(), s.rms.z());
}

// 200 trials x 6 stops x 3 frames on the default scenario, calibration error drawn
// once per trial. Every step's mean NEES is a mean of 200 values; if the filter is
// consistent each is ~ chi2(600)/200, and the mean over the steps (correlated within a
// trial) has a distribution no wider, so the 95 % band of chi2(600)/200 holds it with
// at least 95 % probability. The run is seeded: the assertion is reproducible.
TEST(Consistency, ConsiderFilterNeesLiesInTheNinetyFivePercentBand) {
  const Scenario scenario;
  const MeasurementModel model = scenario.MakeMeasurementModel();
  ModelObservationSource source(model, ModelObservationSource::Options{});
  const ConsistencyReport r = RunConsistency(scenario, EstimatorOptions{}, ConsistencyOptions{}, source);
  Print("consider", r);
  EXPECT_GE(r.nees_mean, r.nees_band[0]);
  EXPECT_LE(r.nees_mean, r.nees_band[1]);
  EXPECT_GE(r.nees_mixture_mean, r.nees_band[0]);
  EXPECT_LE(r.nees_mixture_mean, r.nees_band[1]);
  EXPECT_GE(r.true_association_top_rate, 0.99);
  EXPECT_EQ(r.lost_trials, 0);
  // Consistent, a trial ends beyond the 0.999 quantile with probability 1e-3: about
  // Poisson(0.2) of 200, P(3 or more) ~ 1e-3. The others' mean NEES: chi2(3) truncated
  // there, mean ~2.98, std of a 200-trial mean ~sqrt(6 / 200) = 0.17; 4 stds.
  EXPECT_LE(r.final_outlier_trials, 2);
  EXPECT_NEAR(r.final_nees_mean_without_outliers, 3.0, 4.0 * std::sqrt(6.0 / 200.0));
  const nlohmann::json j = nlohmann::json::parse(ConsistencyReportToJson(r));
  EXPECT_EQ(j["final_outlier_trials"].get<int>(), r.final_outlier_trials);
  EXPECT_EQ(j["nees_mean"].get<double>(), r.nees_mean);
  EXPECT_EQ(j["nees_band"][1].get<double>(), r.nees_band[1]);
  EXPECT_EQ(j["true_association_top_rate"].get<double>(), r.true_association_top_rate);
  ASSERT_EQ(j["steps"].size(), r.steps.size());
  EXPECT_EQ(j["steps"][2]["nees_top"].get<double>(), r.steps[2].nees_top);
  // Every trial's end, in order; they add up to the report's end-of-trial figures.
  ASSERT_EQ(r.trial_ends.size(), static_cast<std::size_t>(r.trials));
  int true_top = 0, outliers = 0;
  for (std::size_t t = 0; t < r.trial_ends.size(); ++t) {
    const TrialEnd& e = r.trial_ends[t];
    EXPECT_EQ(e.trial, static_cast<int>(t));
    EXPECT_GE(e.true_weight, e.true_association ? e.top_weight - 1e-12 : 0.0);
    EXPECT_LE(e.true_weight, 1.0 + 1e-12);
    true_top += e.true_association;
    outliers += e.nees > ChiSquareQuantile(0.999, 3.0);
  }
  EXPECT_EQ(true_top, static_cast<int>(std::lround(r.true_association_top_rate * r.trials)));
  EXPECT_EQ(outliers, r.final_outlier_trials);
  ASSERT_EQ(j["trial_ends"].size(), r.trial_ends.size());
  EXPECT_EQ(j["trial_ends"][7]["nees"].get<double>(), r.trial_ends[7].nees);
}

// The same trials with the calibration term treated as independent between frames
// (kWhite) or ignored: the filter averages away an error that does not average out,
// and the NEES leaves the band on the high side. The consider filter's NEES above is
// what the calibration term's correct treatment buys.
TEST(Consistency, WhiteOrIgnoredCalibrationTermIsOverconfident) {
  const Scenario scenario;
  const MeasurementModel model = scenario.MakeMeasurementModel();
  for (const SystematicNoise t : {SystematicNoise::kWhite, SystematicNoise::kIgnore}) {
    ModelObservationSource source(model, ModelObservationSource::Options{});
    EstimatorOptions o;
    o.systematic = t;
    ConsistencyOptions c;
    c.trials = 100;
    const ConsistencyReport r = RunConsistency(scenario, o, c, source);
    Print(ToString(t), r);
    EXPECT_GT(r.nees_mean, r.nees_band[1]) << ToString(t);
  }
}

// Truth from the Gaussian prior: its tails reach beyond the 0.999 gate, so a trial may
// start with every frame gated out; the association stays right in >= 99 % of trials.
TEST(Consistency, GaussianPriorTruthKeepsTheTrueAssociationOnTop) {
  const Scenario scenario;
  const MeasurementModel model = scenario.MakeMeasurementModel();
  ModelObservationSource source(model, ModelObservationSource::Options{});
  ConsistencyOptions c;
  c.truth = ConsistencyOptions::Truth::kGaussianPrior;
  const ConsistencyReport r = RunConsistency(scenario, EstimatorOptions{}, c, source);
  Print("gaussian-prior truth", r);
  EXPECT_GE(r.true_association_top_rate, 0.99);
}

}  // namespace
}  // namespace palletdock::estimator
