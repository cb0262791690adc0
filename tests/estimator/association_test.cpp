// Association: two hypotheses per frame, one true, and how fast the true one's
// weight goes to one.
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "palletdock/estimator/estimator.h"

namespace palletdock::estimator {
namespace {

// Frames of a static vehicle: the true hypothesis z_T = truth + v, v ~ N(0, R), and a
// wrong association z_F = z_T + delta (a block spacing sideways) whose own
// log-likelihood is lower by gap. Initialised from the first frame, the two components
// have equal covariances and means exactly delta apart, so both see the same
// innovation, the same P + R, and the same gain: the predictive likelihoods cancel and
// each update adds exactly `gap` to log(w_T / w_F). The cross pairings (component T
// with z_F and vice versa) sit |delta| = 0.35 m away with sqrt(P + R) ~ 14 mm: squared
// Mahalanobis ~ 600 against the 0.999 gate of 16.3, so they are gated out. Hence after
// the initialisation and n updates log(w_T / w_F) = (n + 1) gap, and w_T >= 1 - eps
// once n >= ceil(log((1 - eps) / eps) / gap) - 1: that is the bound asserted.
struct TwoHypothesisFrames {
  std::mt19937_64 rng{5};
  Eigen::Vector3d truth{2.5, -0.04, 0.06};
  Eigen::Matrix3d R{Eigen::Vector3d(1e-4, 1e-4, 4e-4).asDiagonal()};
  Eigen::Vector3d delta{0.0, 0.35, 0.0};
  double gap{1.0};
  Observation Next(double time_s) {
    std::normal_distribution<double> n01;
    const Eigen::Vector3d z =
        truth + R.diagonal().cwiseSqrt().cwiseProduct(Eigen::Vector3d(n01(rng), n01(rng), n01(rng)));
    Observation o;
    o.time_s = time_s;
    o.status = ObservationStatus::kAmbiguous;
    o.hypotheses = {{Pose2::FromVector(z + delta), R, -gap, "M-L-x", {}}, {Pose2::FromVector(z), R, 0.0, "R-M-L", {}}};
    return o;
  }
};

double TrueWeight(const Estimator& est) {
  double w = 0.0;
  for (const auto& c : est.belief().mixture.components)
    if (c.label.rfind("R-M-L", 0) == 0 && c.label.find("M-L-x") == std::string::npos) w += c.weight;
  return w;
}

TEST(Association, TrueHypothesisGainsExactlyItsLogLikelihoodGapPerUpdate) {
  EstimatorOptions o;
  o.systematic = SystematicNoise::kIgnore;
  o.reduction.prune_weight = 0.0;  // watch the ratio, do not prune it away
  TwoHypothesisFrames frames;
  Estimator est(o, std::nullopt);
  est.Update(frames.Next(0.0));
  const double eps = 1e-6;
  const int bound = static_cast<int>(std::ceil(std::log((1.0 - eps) / eps) / frames.gap)) - 1;  // 13
  for (int n = 1; n <= bound; ++n) {
    const UpdateSummary s = est.Update(frames.Next(0.1 * n));
    ASSERT_EQ(s.outcome, UpdateSummary::Outcome::kUpdated);
    EXPECT_EQ(s.gated, 2) << "the cross pairings must be gated out";
    ASSERT_EQ(est.belief().mixture.components.size(), 2u);
    const double w_t = TrueWeight(est);
    // Round-off in the weights' log-sum-exp: ~1e-15 per update.
    EXPECT_NEAR(std::log(w_t / (1.0 - w_t)), (n + 1) * frames.gap, 1e-9) << "update " << n;
  }
  EXPECT_GE(TrueWeight(est), 1.0 - eps);
  const auto& top = est.belief().mixture.components[est.belief().mixture.MostLikely()];
  EXPECT_EQ(top.label.substr(0, 17), "R-M-L|R-M-L|R-M-L");
  EXPECT_LT((top.gaussian.mean - frames.truth).norm(), 0.02);
}

// With the default pruning (1e-4) the wrong component is removed once its weight is
// below it: by the same argument, after ceil(log(1/1e-4 - 1) / gap) - 1 = 9 updates,
// and the true weight is then exactly one.
TEST(Association, TrueHypothesisReachesWeightOneWithDefaultPruningWithinTheBound) {
  EstimatorOptions o;
  o.systematic = SystematicNoise::kIgnore;
  TwoHypothesisFrames frames;
  Estimator est(o, std::nullopt);
  est.Update(frames.Next(0.0));
  const int bound = static_cast<int>(std::ceil(std::log(1.0 / o.reduction.prune_weight - 1.0) / frames.gap)) - 1;
  for (int n = 1; n < bound; ++n) {
    est.Update(frames.Next(0.1 * n));
    EXPECT_EQ(est.belief().mixture.components.size(), 2u) << "pruned earlier than the bound allows, update " << n;
  }
  est.Update(frames.Next(0.1 * bound));
  ASSERT_EQ(est.belief().mixture.components.size(), 1u);
  EXPECT_EQ(est.belief().mixture.components[0].weight, 1.0);
  EXPECT_EQ(TrueWeight(est), 1.0);
}

// A clutter child keeps the prediction when the hypotheses are all false: with a
// single wrong hypothesis far from a confident prediction, clutter wins.
TEST(Association, ClutterChildKeepsThePredictionAgainstAnImplausibleHypothesis) {
  EstimatorOptions o;
  o.systematic = SystematicNoise::kIgnore;
  o.clutter_probability = 0.05;
  o.clutter_density = 1.0;
  o.gate_probability = 1.0 - 1e-9;
  const Gaussian3 prior{{3.0, 0.0, 0.0}, Eigen::Vector3d(1e-4, 1e-4, 1e-4).asDiagonal()};
  Estimator est(o, prior);
  Observation obs;
  obs.status = ObservationStatus::kOk;
  obs.hypotheses = {{{3.0, 0.08, 0.0}, Eigen::Matrix3d::Identity() * 1e-4, 0.0, "R-M-L", {}}};
  est.Update(obs);
  const auto& c = est.belief().mixture.components;
  ASSERT_EQ(c.size(), 2u);
  // Hypothesis: 0.95 N(z; m, P + R), d2 = 0.08^2 / 2e-4 = 32 (inside the 1 - 1e-9
  // gate, ~44); clutter: 0.05 * density 1.
  const double l_h = std::log(0.95) - 0.5 * (32.0 + std::log(8e-12) + 3.0 * std::log(2.0 * M_PI));
  const double l_c = std::log(0.05);
  EXPECT_EQ(c[0].label, "prior|-");
  EXPECT_NEAR(c[0].weight, 1.0 / (1.0 + std::exp(l_h - l_c)), 1e-12);
  EXPECT_GT(c[0].weight, 0.9);
  EXPECT_EQ(c[0].gaussian.mean, prior.mean);
  EXPECT_EQ(c[1].label, "prior|R-M-L");
}

// Two readings of one frame with equal log-likelihoods at the predicted pose: one
// block alone (covariance A), and that block with a second one fitted rigidly
// (covariance R, tighter), whose log-likelihood already scored the second block given
// the first. With anchor scoring the second carries A as its anchor_covariance: both
// are scored against the prediction with P + A, so their weights are equal. Without it
// the rigid fit's P + R gains 0.5 log(det(P + A) / det(P + R)), counting the second
// block twice. Either way the update fuses each pose with its own covariance.
TEST(Association, AnchorCovarianceScoresTheRigidFitAsItsFirstBlockAlone) {
  const Gaussian3 prior{{2.0, 0.01, 0.02}, Eigen::Vector3d(4e-6, 4e-6, 1e-5).asDiagonal()};
  const Eigen::Matrix3d A = Eigen::Vector3d(1e-4, 4e-6, 9e-4).asDiagonal();
  const Eigen::Matrix3d R = Eigen::Vector3d(1e-6, 1e-6, 4e-6).asDiagonal();
  Observation obs;
  obs.status = ObservationStatus::kOk;
  obs.hypotheses = {{Pose2::FromVector(prior.mean), R, 0.0, "_-M-R", {}},
                    {Pose2::FromVector(prior.mean), A, 0.0, "_-_-R", {}}};
  obs.hypotheses[0].anchor_covariance = A;
  for (const bool anchor : {true, false}) {
    EstimatorOptions o;
    o.systematic = SystematicNoise::kIgnore;
    o.use_none_likelihood = false;
    o.reduction.merge_cost = 0.0;  // keep the two children apart
    o.anchor_scoring = anchor;
    Estimator est(o, prior);
    est.Update(obs);
    const auto& c = est.belief().mixture.components;
    ASSERT_EQ(c.size(), 2u);
    const MixtureComponent& rigid = c[0].label == "prior|_-M-R" ? c[0] : c[1];
    const MixtureComponent& alone = c[0].label == "prior|_-M-R" ? c[1] : c[0];
    const double expected =
        anchor ? 0.0 : 0.5 * std::log((prior.covariance + A).determinant() / (prior.covariance + R).determinant());
    EXPECT_NEAR(std::log(rigid.weight / alone.weight), expected, 1e-9) << "anchor scoring " << anchor;
    // The update: P - P (P + R)^-1 P for the rigid fit.
    const Eigen::Matrix3d P = prior.covariance;
    EXPECT_LT((rigid.gaussian.covariance - (P - P * (P + R).inverse() * P)).norm(), 1e-15);
  }
}

// The observation's own "none of them" alternative (none_log_likelihood) in place of
// a fixed clutter probability: the hypothesis's and the missed child's probabilities
// are the softmax of their log-likelihoods, the missed child's times clutter_density.
TEST(Association, NoneLikelihoodWeighsTheMissedChildByTheObservationsOwnOdds) {
  EstimatorOptions o;
  o.systematic = SystematicNoise::kIgnore;
  o.gate_probability = 1.0 - 1e-9;
  o.clutter_density = 2.0;
  o.reduction.prune_weight = 0.0;
  o.reduction.merge_cost = 0.0;  // keep both children to read their weights
  const Gaussian3 prior{{3.0, 0.0, 0.0}, Eigen::Vector3d(1e-4, 1e-4, 1e-4).asDiagonal()};
  for (const double none_ll : {-5.0, 3.0}) {
    Estimator est(o, prior);
    Observation obs;
    obs.status = ObservationStatus::kOk;
    obs.hypotheses = {{{3.0, 0.02, 0.0}, Eigen::Matrix3d::Identity() * 1e-4, 1.0, "R-M-L", {}}};
    obs.none_log_likelihood = none_ll;
    est.Update(obs);
    const auto& c = est.belief().mixture.components;
    ASSERT_EQ(c.size(), 2u) << none_ll;
    // d2 = 0.02^2 / 2e-4 = 2; P + R = 2e-4 I.
    const double lse = std::log(std::exp(1.0) + std::exp(none_ll));
    const double l_h = (1.0 - lse) - 0.5 * (2.0 + std::log(8e-12) + 3.0 * std::log(2.0 * M_PI));
    const double l_m = (none_ll - lse) + std::log(2.0);
    const double w_missed = 1.0 / (1.0 + std::exp(l_h - l_m));
    for (const MixtureComponent& k : c) {
      if (k.label == "prior|-") {
        EXPECT_NEAR(k.weight, w_missed, 1e-12) << none_ll;
        EXPECT_EQ(k.gaussian.mean, prior.mean);
      } else {
        EXPECT_EQ(k.label, "prior|R-M-L");
        EXPECT_NEAR(k.weight, 1.0 - w_missed, 1e-12) << none_ll;
      }
    }
  }
  // Without the alternative (and no clutter probability) no missed child is spawned.
  Estimator est(o, prior);
  Observation obs;
  obs.status = ObservationStatus::kOk;
  obs.hypotheses = {{{3.0, 0.02, 0.0}, Eigen::Matrix3d::Identity() * 1e-4, 1.0, "R-M-L", {}}};
  est.Update(obs);
  ASSERT_EQ(est.belief().mixture.components.size(), 1u);
  EXPECT_EQ(est.belief().mixture.components[0].label, "prior|R-M-L");
}

// Frames gated out at two postures reinitialise the track (reinitialise_after_gated),
// unless each says that no block is seen is likelier than its hypotheses: a frame that
// sees only clutter is no evidence that the track is wrong.
TEST(Association, GatedFramesThatSeeNoBlockDoNotRestartTheTrack) {
  EstimatorOptions o;
  o.systematic = SystematicNoise::kIgnore;
  const Gaussian3 prior{{3.0, 0.0, 0.0}, Eigen::Vector3d(1e-4, 1e-4, 1e-4).asDiagonal()};
  for (const double none_ll : {-20.0, 5.0}) {
    Estimator est(o, prior);
    UpdateSummary last;
    for (int k = 0; k < 2; ++k) {
      // A move between the two frames: two postures.
      est.Predict(Control{0.1, 0.0, 0.0}, Eigen::Matrix3d::Identity() * 1e-8, 1.0);
      Observation obs;
      obs.time_s = 1.0 + k;
      obs.status = ObservationStatus::kOk;
      obs.hypotheses = {{{2.9, 0.35, 0.0}, Eigen::Matrix3d::Identity() * 1e-4, 0.0, "R-M-L", {}}};
      obs.none_log_likelihood = none_ll;
      last = est.Update(obs);
      if (k == 0) {
        EXPECT_EQ(last.outcome, UpdateSummary::Outcome::kAllGated) << none_ll;
      }
    }
    if (none_ll < 0.0) {
      EXPECT_EQ(last.outcome, UpdateSummary::Outcome::kReinitialised) << last.message;
      EXPECT_NEAR(est.belief().mixture.components[0].gaussian.mean.y(), 0.35, 1e-12);
    } else {
      EXPECT_EQ(last.outcome, UpdateSummary::Outcome::kAllGated) << last.message;
      EXPECT_NEAR(est.belief().mixture.components[0].gaussian.mean.y(), 0.0, 1e-12);
    }
  }
}

// The weight a restart gives hypothesis j of `obs`: log q_i = ll_i + log N(z_i; track
// mean, k2 P_track + R_i), normalised over the hypotheses.
double RestartWeight(const Observation& obs, const Gaussian3& track, double k2, std::size_t j) {
  std::vector<double> lq;
  for (const PoseHypothesis& h : obs.hypotheses) {
    const Gaussian3 g{track.mean, k2 * track.covariance + h.covariance};
    lq.push_back(h.log_likelihood + g.LogDensity(h.X_VP.Vector()));
  }
  double sum = 0.0;
  for (const double v : lq) sum += std::exp(v - lq[j]);
  return 1.0 / sum;
}

double WeightOf(const Estimator& est, const std::string& label) {
  double w = 0.0;
  for (const MixtureComponent& c : est.belief().mixture.components)
    if (c.label == label) w += c.weight;
  return w;
}

// Options that keep every component (no pruning, no merging), calibration ignored.
EstimatorOptions KeepEveryComponent() {
  EstimatorOptions o;
  o.systematic = SystematicNoise::kIgnore;
  o.reduction.prune_weight = 0.0;
  o.reduction.merge_cost = 0.0;
  return o;
}

// Two observations at two postures (a small move before each), their hypotheses made by
// `make` from the track's moment-matched Gaussian just before each update.
struct TwoPostures {
  UpdateSummary first, second;
  Gaussian3 track_before_second;
  Observation second_observation;
};
TwoPostures UpdateAtTwoPostures(Estimator* est, double move_variance,
                                const std::function<std::vector<PoseHypothesis>(const Gaussian3&)>& make) {
  TwoPostures r;
  for (int k = 0; k < 2; ++k) {
    est->Predict(Control{0.1, 0.0, 0.0}, Eigen::Matrix3d::Identity() * move_variance, 1.0);
    const Gaussian3 track = est->belief().mixture.MomentMatched();
    Observation obs;
    obs.status = ObservationStatus::kOk;
    obs.time_s = 1.0 + k;
    obs.hypotheses = make(track);
    (k == 0 ? r.first : r.second) = est->Update(obs);
    if (k == 1) r.track_before_second = track, r.second_observation = obs;
  }
  return r;
}

// The second update restarted the track, and the component `label` (hypothesis j) holds
// the weight a restart with the track's std multiplied by sqrt(k2) gives it, above `min`.
void ExpectRestartedOnto(const Estimator& est, const TwoPostures& r, const std::string& label, std::size_t j, double k2,
                         double min) {
  ASSERT_EQ(r.second.outcome, UpdateSummary::Outcome::kReinitialised) << r.second.message;
  const double got = WeightOf(est, label);
  EXPECT_NEAR(got, RestartWeight(r.second_observation, r.track_before_second, k2, j), 1e-9);
  EXPECT_GT(got, min);
}

// A restart onto readings thousands of nats down under the track (a track of 0.1 mm,
// readings of 1 mm a block spacing off): their weights are normalised in the log
// domain, where exp() of each alone underflows to 0 (paper study trial seed 109 of
// `reaim` stopped on the NaN weights that gave).
TEST(Association, RestartFarFromTheTrackKeepsFiniteWeights) {
  Estimator est(KeepEveryComponent(), Gaussian3{{3.0, 0.0, 0.0}, Eigen::Vector3d(1e-8, 1e-8, 1e-8).asDiagonal()});
  const Eigen::Matrix3d R = Eigen::Matrix3d::Identity() * 1e-6;
  const TwoPostures r = UpdateAtTwoPostures(&est, 1e-12, [&](const Gaussian3& track) {
    return std::vector<PoseHypothesis>{{{track.mean.x(), 0.35, 0.0}, R, 0.0, "R-M-L", {}},
                                       {{track.mean.x(), 0.36, 0.0}, R, -1.0, "M-L-x", {}}};
  });
  ExpectRestartedOnto(est, r, "R-M-L", 0, 100.0, 0.5);
  for (const MixtureComponent& c : est.belief().mixture.components) EXPECT_TRUE(std::isfinite(c.weight)) << c.label;
  EXPECT_NO_THROW(est.belief().mixture.Validate("belief"));
}

// A restart after frames gated out at two postures weighs each hypothesis by its own
// log-likelihood and by its density under the track with its std multiplied by
// reinitialise_prior_inflation (10): a reading 8 cm from a track of 1 cm std is taken
// over one a block spacing away that perception itself prefers by 3 nats.
TEST(Association, RestartWeighsTheHypothesesByWhereTheTrackWas) {
  const Eigen::Matrix3d R = Eigen::Vector3d(1e-4, 1e-4, 1e-4).asDiagonal();
  Estimator est(KeepEveryComponent(), Gaussian3{{3.0, 0.0, 0.0}, R});
  const TwoPostures r = UpdateAtTwoPostures(&est, 1e-8, [&](const Gaussian3& track) {
    return std::vector<PoseHypothesis>{{{track.mean.x(), 0.08, 0.0}, R, 0.0, "R-M-L", {}},
                                       {{track.mean.x(), 0.35, 0.0}, R, 3.0, "M-L-x", {}}};
  });
  EXPECT_EQ(r.first.outcome, UpdateSummary::Outcome::kAllGated) << r.first.message;
  ExpectRestartedOnto(est, r, "R-M-L", 0, 100.0, 0.9);
}

// An estimator with `o` (max_consecutive_misses set to 3) from `prior`, after three
// frames without a pallet (times 0, 1, 2): its track is lost.
Estimator LostAfterThreeEmptyFrames(EstimatorOptions o, const Gaussian3& prior) {
  o.max_consecutive_misses = 3;
  Estimator est(o, prior);
  Observation nothing;
  nothing.status = ObservationStatus::kNoPalletInView;
  for (int f = 0; f < 3; ++f) {
    nothing.time_s = f;
    est.Update(nothing);
  }
  return est;
}

// A track lost after frames without a pallet reinitialises from the next observation,
// each hypothesis weighed by its density under the lost track (lost_prior_inflation, 1):
// of two readings a block spacing apart, the one 2 cm from a track of 10 cm std wins
// although perception prefers the other by 3 nats; with 0 the observation alone decides.
// (Clutter consistency trial seed 1001: a track still as wide as the prior, lost after
// five frames of loads, restarted on the left block's reading of the right block.)
TEST(Association, LostTrackReinitialisesWhereItWas) {
  const Gaussian3 prior{{3.0, 0.0, 0.0}, Eigen::Vector3d(0.01, 0.01, 0.01).asDiagonal()};
  const Eigen::Matrix3d R = Eigen::Vector3d(1e-4, 1e-4, 1e-4).asDiagonal();
  Observation obs;
  obs.status = ObservationStatus::kOk;
  obs.time_s = 3.0;
  obs.hypotheses = {{{3.0, 0.02, 0.0}, R, 0.0, "_-_-R", {}}, {{3.0, -0.68, 0.0}, R, 3.0, "L-_-_", {}}};
  for (const double k : {1.0, 0.0}) {
    EstimatorOptions o = KeepEveryComponent();
    o.lost_prior_inflation = k;
    Estimator est = LostAfterThreeEmptyFrames(o, prior);
    ASSERT_TRUE(est.belief().lost);
    const Gaussian3 track = est.belief().mixture.MomentMatched();
    EXPECT_EQ(est.Update(obs).outcome, UpdateSummary::Outcome::kInitialised);
    if (k > 0.0) {
      EXPECT_NEAR(WeightOf(est, "_-_-R"), RestartWeight(obs, track, k * k, 0), 1e-9);
      EXPECT_GT(WeightOf(est, "_-_-R"), 0.99);
    } else {
      EXPECT_NEAR(WeightOf(est, "_-_-R"), 1.0 / (1.0 + std::exp(3.0)), 1e-9);
    }
  }
}

// Whether a gated frame sees no block is judged as the restart would weigh its
// readings: "none"'s probability times clutter_density against each reading's
// probability times its density under the track with the std multiplied by
// reinitialise_prior_inflation (10). Here a track of 12.7 mm std in x is offered a load's
// face 56 mm short of it (read as the middle block, 14 nats less likely than "none") and
// the same face a block spacing to the side (3 nats likelier than "none"). The second is
// no restart's choice, so these frames see no block and do not restart the track; with
// "none" 40 nats down they do, onto the first. (Clutter study, paper policy, trial seed
// 14: the restart onto the load's face docked 57 mm short.)
TEST(Association, GatedFramesRestartOnlyWhenAReadingTheRestartWouldTakeBeatsNone) {
  const Gaussian3 prior{{1.5, 0.0, 0.0}, Eigen::Vector3d(0.0127 * 0.0127, 0.003 * 0.003, 0.035 * 0.035).asDiagonal()};
  const Eigen::Matrix3d R = Eigen::Vector3d(1e-8, 1e-7, 1e-6).asDiagonal();
  for (const double none_ll : {-10.4, -40.0}) {
    SCOPED_TRACE(none_ll);
    EstimatorOptions o = KeepEveryComponent();
    Estimator est(o, prior);
    UpdateSummary last;
    for (int k = 0; k < 2; ++k) {
      est.Predict(Control{0.1, 0.0, 0.0}, Eigen::Matrix3d::Identity() * 1e-10, 1.0);
      const Gaussian3 track = est.belief().mixture.MomentMatched();
      Observation obs;
      obs.time_s = 1.0 + k;
      obs.status = ObservationStatus::kOk;
      obs.hypotheses = {{{track.mean.x() - 0.056, 0.006, 0.0}, R, -24.0, "_-M-_ a", {}},
                        {{track.mean.x() - 0.03, 0.32, 0.0}, R, -7.0, "_-M-_ b", {}}};
      obs.none_log_likelihood = none_ll;
      last = est.Update(obs);
      if (k == 0) {
        EXPECT_EQ(last.outcome, UpdateSummary::Outcome::kAllGated) << last.message;
      }
    }
    if (none_ll > -20.0) {
      EXPECT_EQ(last.outcome, UpdateSummary::Outcome::kAllGated) << last.message;
      EXPECT_NEAR(est.belief().mixture.MomentMatched().mean.y(), 0.0, 1e-9);
    } else {
      ASSERT_EQ(last.outcome, UpdateSummary::Outcome::kReinitialised) << last.message;
      EXPECT_GT(WeightOf(est, "_-M-_ a"), 0.99);
    }
  }
}

// A lost track does not restart from a frame whose "none of them", times
// clutter_density, outweighs each reading times its density under the lost track
// (lost_prior_inflation): the frame is one more miss and the track stays lost. A frame
// whose reading outweighs "none" restarts it.
TEST(Association, LostTrackDoesNotRestartFromAFrameThatSeesNoBlock) {
  const Gaussian3 prior{{3.0, 0.0, 0.0}, Eigen::Vector3d(0.01, 0.01, 0.01).asDiagonal()};
  const Eigen::Matrix3d R = Eigen::Vector3d(1e-4, 1e-4, 1e-4).asDiagonal();
  for (const double none_ll : {10.0, -30.0}) {
    SCOPED_TRACE(none_ll);
    Estimator est = LostAfterThreeEmptyFrames(KeepEveryComponent(), prior);
    ASSERT_TRUE(est.belief().lost);
    Observation obs;
    obs.status = ObservationStatus::kOk;
    obs.time_s = 3.0;
    obs.hypotheses = {{{2.95, 0.02, 0.0}, R, 0.0, "_-M-_", {}}};
    obs.none_log_likelihood = none_ll;
    const UpdateSummary s = est.Update(obs);
    if (none_ll > 0.0) {
      EXPECT_EQ(s.outcome, UpdateSummary::Outcome::kPredictOnly) << s.message;
      EXPECT_TRUE(est.belief().lost);
      EXPECT_EQ(est.consecutive_misses(), 4);
      EXPECT_NEAR(est.belief().mixture.MomentMatched().mean.x(), 3.0, 1e-12);
    } else {
      EXPECT_EQ(s.outcome, UpdateSummary::Outcome::kInitialised) << s.message;
      EXPECT_FALSE(est.belief().lost);
      EXPECT_NEAR(est.belief().mixture.MomentMatched().mean.x(), 2.95, 1e-12);
    }
  }
}

// An observation contradicts the track when its likeliest reading is gated out while the
// readings the track accepts are more than contradiction_nats (5) less likely, and the
// likeliest lies within the gate of the track with its std multiplied by
// contradiction_prior_inflation (30). Two such observations at two postures restart the
// track, each hypothesis weighed as at a restart after gated frames with that inflation.
// Here a track 50 mrad off with 1 mrad std keeps being offered its own reading at 10
// nats below one at the true heading (a load read as a block beside a hidden one, then
// the block alone); a reading a block spacing to the side is no contradiction.
TEST(Association, ContradictingFramesAtTwoPosturesRestartTheTrack) {
  const Gaussian3 prior{{3.0, 0.0, -0.05}, Eigen::Vector3d(1e-6, 1e-6, 1e-6).asDiagonal()};
  const Eigen::Matrix3d R_tight = Eigen::Vector3d(1e-6, 1e-6, 1e-6).asDiagonal();
  const Eigen::Matrix3d R_block = Eigen::Vector3d(1e-6, 1e-6, 1.2e-5).asDiagonal();
  for (const bool to_the_side : {false, true}) {
    Estimator est(KeepEveryComponent(), prior);
    const TwoPostures r = UpdateAtTwoPostures(&est, 1e-10, [&](const Gaussian3& track) {
      const Pose2 other = to_the_side ? Pose2{track.mean.x(), track.mean.y() + 0.35, track.mean.z()}
                                      : Pose2{track.mean.x(), track.mean.y(), 0.0};
      return std::vector<PoseHypothesis>{{Pose2::FromVector(track.mean), R_tight, -5.0, "R-M-_", {}},
                                         {other, R_block, 5.0, "R-_-_", {}}};
    });
    EXPECT_EQ(r.first.outcome, UpdateSummary::Outcome::kUpdated) << r.first.message;
    EXPECT_EQ(r.first.gated, 1) << r.first.message;
    if (!to_the_side) {
      ExpectRestartedOnto(est, r, "R-_-_", 1, 900.0, 0.99);
      continue;
    }
    EXPECT_EQ(r.second.outcome, UpdateSummary::Outcome::kUpdated) << r.second.message;
    EXPECT_EQ(r.second.gated, 1) << r.second.message;
    EXPECT_NEAR(est.belief().mixture.MomentMatched().mean.z(), -0.05, 1e-3);
  }
}

// A track of 6 mm std, a block spacing away from the likeliest reading of two frames: the
// gate of the track with its std multiplied by 30 (18 cm) holds that reading, but a
// reading further than contradiction_max_offset_m (half the spacing) from the track is no
// contradiction (clutter study trial seed 177 restarted onto a block read as its
// neighbour's twice over, 0.7 m to the side, and docked there). Without the bound the
// track restarts.
TEST(Association, ReadingABlockSpacingAwayIsNoContradictionOfAWideTrack) {
  const Eigen::Matrix3d R_wide = Eigen::Vector3d(3.6e-5, 3.6e-5, 3.6e-5).asDiagonal();
  const Gaussian3 prior{{3.0, 0.0, 0.0}, R_wide};
  for (const bool bounded : {true, false}) {
    EstimatorOptions o = KeepEveryComponent();
    if (!bounded) o.contradiction_max_offset_m = std::numeric_limits<double>::infinity();
    Estimator est(o, prior);
    const TwoPostures r = UpdateAtTwoPostures(&est, 1e-10, [&](const Gaussian3& track) {
      return std::vector<PoseHypothesis>{{Pose2::FromVector(track.mean), R_wide, -5.0, "L-_-_", {}},
                                         {{track.mean.x(), track.mean.y() + 0.35, track.mean.z()}, R_wide, 5.0, "_-M-_", {}}};
    });
    EXPECT_EQ(r.first.gated, 1) << r.first.message;
    if (bounded) {
      EXPECT_EQ(r.second.outcome, UpdateSummary::Outcome::kUpdated) << r.second.message;
      EXPECT_NEAR(est.belief().mixture.MomentMatched().mean.y(), 0.0, 1e-3);
    } else {
      ASSERT_EQ(r.second.outcome, UpdateSummary::Outcome::kReinitialised) << r.second.message;
      EXPECT_NEAR(est.belief().mixture.MomentMatched().mean.y(), 0.35, 0.01);
    }
  }
}

// The options are checked.
TEST(Association, ContradictionOptionsOutOfRangeAreNamed) {
  auto error_of = [](const EstimatorOptions& o) {
    std::string e;
    EXPECT_FALSE(o.IsValid(&e));
    return e;
  };
  EstimatorOptions o;
  o.contradiction_nats = 0.0;
  EXPECT_EQ(error_of(o).rfind("contradiction_nats:", 0), 0u) << error_of(o);
  o = {};
  o.reinitialise_after_contradicted = -1;
  EXPECT_EQ(error_of(o).rfind("reinitialise_after_contradicted:", 0), 0u) << error_of(o);
  o = {};
  o.contradiction_prior_inflation = std::numeric_limits<double>::infinity();
  EXPECT_EQ(error_of(o).rfind("contradiction_prior_inflation:", 0), 0u) << error_of(o);
  o = {};
  o.contradiction_max_offset_m = 0.0;
  EXPECT_EQ(error_of(o).rfind("contradiction_max_offset_m:", 0), 0u) << error_of(o);
  o = {};
  o.lost_prior_inflation = -1.0;
  EXPECT_EQ(error_of(o).rfind("lost_prior_inflation:", 0), 0u) << error_of(o);
  o = {};
  std::string e;
  EXPECT_TRUE(o.IsValid(&e)) << e;
}

}  // namespace
}  // namespace palletdock::estimator
