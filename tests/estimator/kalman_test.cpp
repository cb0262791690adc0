// The estimator's EKF against a closed-form linear Kalman filter, and its mixture
// weights against the closed-form predictive likelihood.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <cmath>
#include <random>

#include "palletdock/estimator/estimator.h"
#include "palletdock/model/scenario.h"

namespace palletdock::estimator {
namespace {

Eigen::Matrix3d RandomSpd(std::mt19937_64& rng, double scale) {
  std::normal_distribution<double> n01;
  Eigen::Matrix3d a;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) a(i, j) = n01(rng);
  return scale * (a * a.transpose() + 0.5 * Eigen::Matrix3d::Identity());
}

EstimatorOptions LinearOptions() {
  EstimatorOptions o;
  o.systematic = SystematicNoise::kIgnore;
  o.gate_probability = 1.0 - 1e-12;  // no gating in the closed-form comparison
  // The linear measurement z = x + v: the anchored update restates a reading whose
  // position is correlated with its heading at its centre of rotation, which is not
  // linear in x.
  o.anchored_update = false;
  return o;
}

// With phi = 0 and no heading variance in Q_u, F = I and G Q_u G^T = blockdiag(Q_xy, 0)
// whatever the state, so the EKF is the linear Kalman filter x' = x - T, z = x + v.
// Both run in double precision with the same operations up to reassociation: 1e-9
// relative is many orders above round-off (~1e-15 per step, 20 steps).
TEST(Estimator, MatchesClosedFormKalmanFilterOnALinearGaussianCase) {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> n01;
  const Gaussian3 prior{{3.0, 0.2, 0.05}, RandomSpd(rng, 1e-3)};
  Estimator est(LinearOptions(), prior);
  Eigen::Vector3d x = prior.mean;
  Eigen::Matrix3d P = prior.covariance;
  for (int k = 0; k < 20; ++k) {
    const Control u{0.1, 0.02 * (k % 3 - 1), 0.0};
    Eigen::Matrix3d Q_u = Eigen::Matrix3d::Zero();
    Q_u.topLeftCorner<2, 2>() = RandomSpd(rng, 1e-5).topLeftCorner<2, 2>();
    const Eigen::Matrix3d Q_w = RandomSpd(rng, 1e-7);
    est.Predict(u, Q_u, 0.5, Q_w);
    x -= u.Vector();
    P += Q_u + Q_w;

    const Eigen::Matrix3d R = RandomSpd(rng, 1e-5);
    const Eigen::Vector3d z = x + 0.01 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
    Observation obs;
    obs.sequence = static_cast<std::uint64_t>(k);
    obs.time_s = est.belief().time_s;
    obs.status = ObservationStatus::kOk;
    obs.hypotheses.push_back({Pose2::FromVector(z), R, -1.0, "R-M-L", {0, 1, 2}});
    const UpdateSummary s = est.Update(obs);
    ASSERT_EQ(s.outcome, UpdateSummary::Outcome::kUpdated) << s.message;

    const Eigen::Matrix3d K = P * (P + R).inverse();
    x += K * (z - x);
    const Eigen::Matrix3d I_K = Eigen::Matrix3d::Identity() - K;
    P = I_K * P * I_K.transpose() + K * R * K.transpose();

    const auto& c = est.belief().mixture.components;
    ASSERT_EQ(c.size(), 1u);
    EXPECT_NEAR(c[0].weight, 1.0, 1e-15);
    EXPECT_LT((c[0].gaussian.mean - x).norm(), 1e-9 * x.norm()) << "step " << k;
    EXPECT_LT((c[0].gaussian.covariance - P).norm(), 1e-9 * P.norm()) << "step " << k;
    EXPECT_EQ(est.belief().sequence, static_cast<std::uint64_t>(k));
  }
  EXPECT_NEAR(est.belief().time_s, 20 * 0.5, 1e-12);
  EXPECT_EQ(est.belief().mixture.components[0].label.substr(0, 13), "prior|R-M-L|R");
}

// With rotation the prediction is the model's first-order propagation (eq. 5) per
// component, the calibration cross-covariance moves with F, and the cross with the
// posture's common measurement error ends with the move.
TEST(Estimator, PredictIsTheModelsFirstOrderPropagationAndMovesTheCrossCovariance) {
  const MeasurementModel model(CameraParams{}, PalletDescription{}, SensorNoise{});
  Estimator est(EstimatorOptions{}, std::nullopt, &model);
  Observation obs;
  obs.status = ObservationStatus::kOk;
  obs.hypotheses = {{{3.0, 0.1, 0.2}, Eigen::Vector3d(1e-6, 2e-6, 1e-5).asDiagonal(), 0.0, "R-M-L", {}}};
  est.Update(obs);
  const Gaussian3 before = est.belief().mixture.components[0].gaussian;
  const ConsiderCross cross = est.consider_cross()[0];
  const Control u{0.4, -0.1, 0.15};
  const Eigen::Matrix3d q_u = ControlCovariance(MotionNoise{}, u);
  est.Predict(u, q_u, 2.0);
  const Gaussian3 expected = PropagateMotion(before, u, q_u);
  const Gaussian3& got = est.belief().mixture.components[0].gaussian;
  EXPECT_LT((got.mean - expected.mean).norm(), 1e-15);
  EXPECT_LT((got.covariance - expected.covariance).norm(), 1e-15 * expected.covariance.norm() + 1e-18);
  EXPECT_FALSE(cross.rightCols<3>().isZero());  // the first frame's posture error is carried
  EXPECT_LT((est.consider_cross()[0].leftCols<4>() - MotionJacobianState(before.mean, u) * cross.leftCols<4>()).norm(),
            1e-15);
  EXPECT_TRUE(est.consider_cross()[0].rightCols<3>().isZero());
  EXPECT_EQ(est.belief().roi.mean, got.mean);
}

// Two components (from a first observation with two hypotheses) and one measurement:
// the posterior weights are w_i N(z; m_i, P_i + R) / sum, computed here directly.
TEST(Estimator, WeightsFollowThePredictiveLikelihood) {
  EstimatorOptions o = LinearOptions();
  o.reduction.merge_cost = 0.0;
  o.reduction.prune_weight = 0.0;
  Estimator est(o, std::nullopt);
  const Eigen::Matrix3d R1 = Eigen::Vector3d(4e-4, 9e-4, 1e-3).asDiagonal();
  Observation first;
  first.status = ObservationStatus::kAmbiguous;
  first.hypotheses = {{{3.0, 0.00, 0.02}, R1, -0.2, "a", {}}, {{3.0, 0.05, 0.0}, R1, -0.9, "b", {}}};
  ASSERT_EQ(est.Update(first).outcome, UpdateSummary::Outcome::kInitialised);
  const double w_a0 = std::exp(-0.2) / (std::exp(-0.2) + std::exp(-0.9));
  ASSERT_EQ(est.belief().mixture.components.size(), 2u);
  EXPECT_NEAR(est.belief().mixture.components[0].weight, w_a0, 1e-15);
  EXPECT_EQ(est.belief().mixture.components[0].label, "a");

  const Eigen::Matrix3d R2 = Eigen::Vector3d(1e-4, 1e-4, 2e-4).asDiagonal();
  const Eigen::Vector3d z(3.01, 0.02, 0.01);
  Observation second;
  second.time_s = 0.1;
  second.status = ObservationStatus::kOk;
  second.hypotheses = {{Pose2::FromVector(z), R2, 0.0, "c", {}}};
  ASSERT_EQ(est.Update(second).outcome, UpdateSummary::Outcome::kUpdated);
  const double la = std::log(w_a0) + Gaussian3{{3.0, 0.0, 0.02}, R1 + R2}.LogDensity(z);
  const double lb = std::log(1.0 - w_a0) + Gaussian3{{3.0, 0.05, 0.0}, R1 + R2}.LogDensity(z);
  const double w_a = 1.0 / (1.0 + std::exp(lb - la));
  const auto& c = est.belief().mixture.components;
  ASSERT_EQ(c.size(), 2u);
  const auto& ca = c[0].label == "a|c" ? c[0] : c[1];
  EXPECT_NEAR(ca.weight, w_a, 1e-12);
  EXPECT_NEAR(c[0].weight + c[1].weight, 1.0, 1e-15);
  // The ROI is the moment-matched posterior.
  const Gaussian3 mm = est.belief().mixture.MomentMatched();
  EXPECT_LT((est.belief().roi.mean - mm.mean).norm(), 1e-15);
}

// The prior of the track tests, and an unambiguous pose far outside its gate.
Gaussian3 TrackPrior() { return {{4.0, 0.0, 0.0}, Eigen::Vector3d(0.01, 0.01, 0.04).asDiagonal()}; }
Observation FarPose() {
  Observation far;
  far.status = ObservationStatus::kOk;
  far.hypotheses = {{{6.0, 1.0, 0.5}, Eigen::Matrix3d::Identity() * 1e-4, 0.0, "R-M-L", {}}};
  return far;
}

TEST(Estimator, FramesWithoutAPalletPredictOnlyAndFlagTheTrackLostAfterNMisses) {
  EstimatorOptions o = LinearOptions();
  o.max_consecutive_misses = 3;
  const Gaussian3 prior = TrackPrior();
  Estimator est(o, prior);
  Observation none;
  none.status = ObservationStatus::kNoPalletInView;
  none.message = "no stripe";
  for (int k = 0; k < 2; ++k) {
    none.time_s = k;
    const UpdateSummary s = est.Update(none);
    EXPECT_EQ(s.outcome, UpdateSummary::Outcome::kPredictOnly);
    EXPECT_EQ(s.message, "no pose: no_pallet_in_view (no stripe)");
    EXPECT_FALSE(est.belief().lost);
  }
  EXPECT_EQ(est.belief().mixture.components[0].gaussian.mean, prior.mean);
  none.time_s = 2.0;
  est.Update(none);
  EXPECT_TRUE(est.belief().lost);
  EXPECT_EQ(est.belief().lost_reason, "3 consecutive frames without an update (last: no_pallet_in_view)");

  // A pose far outside the gate: still lost; then a pose reinitialises the track.
  Observation far = FarPose();
  far.time_s = 3.0;
  o.reinitialise_when_lost = false;
  o.reinitialise_after_gated = 0;
  Estimator est2(o, prior);
  for (int k = 0; k < 3; ++k) {
    far.time_s = k;
    EXPECT_EQ(est2.Update(far).outcome, UpdateSummary::Outcome::kAllGated);
  }
  EXPECT_TRUE(est2.belief().lost);
  EXPECT_NE(est2.belief().lost_reason.find("3 consecutive frames without an update (last: every hypothesis (1) gated out"),
            std::string::npos)
      << est2.belief().lost_reason;
  far.time_s = 4.0;
  EXPECT_EQ(est.Update(far).outcome, UpdateSummary::Outcome::kInitialised);
  EXPECT_FALSE(est.belief().lost);
  EXPECT_EQ(est.belief().mixture.components[0].label, "R-M-L");
  EXPECT_EQ(est.belief().mixture.components[0].gaussian.mean, Eigen::Vector3d(6.0, 1.0, 0.5));
}

// Unambiguous poses gated out reinitialise_after_gated times in a row, at two postures
// at least, restart the track from the last of them; frames at one posture alone do not
// (a misreading repeats there), an ambiguous one is gated without counting, and an
// update in between resets the count.
TEST(Estimator, ReinitialisesAfterConsecutiveGatedOutObservations) {
  EstimatorOptions o = LinearOptions();
  o.reinitialise_after_gated = 2;
  Estimator est(o, TrackPrior());
  Observation far = FarPose();
  Observation near = far;
  near.hypotheses[0].X_VP = {4.0, 0.0, 0.0};
  far.time_s = 0.0;
  EXPECT_EQ(est.Update(far).outcome, UpdateSummary::Outcome::kAllGated);
  near.time_s = 1.0;
  EXPECT_EQ(est.Update(near).outcome, UpdateSummary::Outcome::kUpdated);  // resets the count
  far.time_s = 2.0;
  EXPECT_EQ(est.Update(far).outcome, UpdateSummary::Outcome::kAllGated);
  far.time_s = 2.5;
  EXPECT_EQ(est.Update(far).outcome, UpdateSummary::Outcome::kAllGated);  // the same posture: not yet
  Observation ambiguous = far;
  ambiguous.status = ObservationStatus::kAmbiguous;
  ambiguous.time_s = 3.0;
  EXPECT_EQ(est.Update(ambiguous).outcome, UpdateSummary::Outcome::kAllGated);  // not counted
  // A move of 1 mm (the far pose moves with it, still far outside the gate).
  est.Predict(Control{0.001, 0.0, 0.0}, Eigen::Matrix3d::Identity() * 1e-12, 0.5);
  far.time_s = 4.0;
  const UpdateSummary s = est.Update(far);
  EXPECT_EQ(s.outcome, UpdateSummary::Outcome::kReinitialised);
  EXPECT_NE(s.message.find("3 observations in a row: reinitialised from 1 hypotheses"), std::string::npos) << s.message;
  ASSERT_EQ(est.belief().mixture.components.size(), 1u);
  EXPECT_EQ(est.belief().mixture.components[0].label, "R-M-L");
  EXPECT_EQ(est.belief().mixture.components[0].gaussian.mean, Eigen::Vector3d(6.0, 1.0, 0.5));
  // The restarted track is updated by the next frame near it.
  far.time_s = 5.0;
  EXPECT_EQ(est.Update(far).outcome, UpdateSummary::Outcome::kUpdated);

  EstimatorOptions bad = o;
  bad.reinitialise_after_gated = -1;
  std::string error;
  EXPECT_FALSE(bad.IsValid(&error));
  EXPECT_EQ(error, "reinitialise_after_gated: must be >= 0 (-1)");
}

// Without a prior the first observation initialises: one component per hypothesis,
// weighted by the softmax of the log-likelihoods, covariance R (+ the calibration's
// S Sigma_c S^T with a model and kConsider, with cross-covariance -S Sigma_c).
TEST(Estimator, InitialisesFromTheFirstObservationWithTheCalibrationTerm) {
  const MeasurementModel model(CameraParams{}, PalletDescription{}, SensorNoise{});
  Estimator est(EstimatorOptions{}, std::nullopt, &model);
  EXPECT_FALSE(est.initialised());
  est.Predict(Control{0.2, 0.0, 0.0}, Eigen::Matrix3d::Identity() * 1e-6, 1.0);  // nothing to move yet
  const Eigen::Matrix3d R = Eigen::Vector3d(1e-6, 4e-6, 1e-5).asDiagonal();
  Observation obs;
  obs.time_s = 1.0;
  obs.status = ObservationStatus::kOk;
  obs.hypotheses = {{{2.0, 0.05, 0.03}, R, 0.0, "R-M-L", {0, 1, 2}}};
  est.Update(obs);
  ASSERT_TRUE(est.initialised());
  const Eigen::Matrix<double, 3, 4> S = model.CalibrationSensitivity({2.0, 0.05, 0.03});
  const Eigen::Matrix3d expected = R + model.Predict({2.0, 0.05, 0.03}).systematic;
  EXPECT_LT((est.belief().mixture.components[0].gaussian.covariance - expected).norm(), 1e-12 * expected.norm());
  const SensorNoise& n = model.noise();
  const Eigen::Vector4d var(n.baseline_sigma_m * n.baseline_sigma_m, n.tilt_sigma_rad * n.tilt_sigma_rad,
                            n.focal_sigma_px * n.focal_sigma_px, n.yaw_sigma_rad * n.yaw_sigma_rad);
  EXPECT_LT((est.consider_cross()[0].leftCols<4>() + S * var.asDiagonal()).norm(), 1e-15);
}

// A hypothesis that carries its fit's own calibration sensitivity is fused with that,
// not with the model's: the calibration term and the cross-covariance follow it.
TEST(Estimator, UsesTheHypothesisOwnCalibrationSensitivity) {
  const MeasurementModel model(CameraParams{}, PalletDescription{}, SensorNoise{});
  const Eigen::Matrix3d R = Eigen::Vector3d(1e-6, 4e-6, 1e-5).asDiagonal();
  Observation obs;
  obs.time_s = 1.0;
  obs.status = ObservationStatus::kOk;
  obs.hypotheses = {{{2.0, 0.05, 0.03}, R, 0.0, "R-M-L", {0, 1, 2}}};
  Estimator with_model(EstimatorOptions{}, std::nullopt, &model);
  with_model.Update(obs);
  const Eigen::Matrix<double, 3, 4> S = model.CalibrationSensitivity({2.0, 0.05, 0.03});
  Eigen::Matrix<double, 3, 4> own = 1.5 * S;
  own(1, 1) = 4.0;  // a tilt that moves y, which the model's sensitivity does not say
  obs.hypotheses[0].calibration_sensitivity = own;
  Estimator with_own(EstimatorOptions{}, std::nullopt, &model);
  with_own.Update(obs);
  const SensorNoise& n = model.noise();
  const Eigen::Vector4d var(n.baseline_sigma_m * n.baseline_sigma_m, n.tilt_sigma_rad * n.tilt_sigma_rad,
                            n.focal_sigma_px * n.focal_sigma_px, n.yaw_sigma_rad * n.yaw_sigma_rad);
  const Eigen::Matrix3d expected_change =
      own * var.asDiagonal() * own.transpose() - S * var.asDiagonal() * S.transpose();
  const Eigen::Matrix3d change = with_own.belief().mixture.components[0].gaussian.covariance -
                                 with_model.belief().mixture.components[0].gaussian.covariance;
  EXPECT_LT((change - expected_change).norm(), 1e-12 * expected_change.norm());
  EXPECT_LT((with_own.consider_cross()[0].leftCols<4>() + own * var.asDiagonal()).norm(), 1e-15);
  // A non-finite sensitivity is refused, naming the field.
  obs.hypotheses[0].calibration_sensitivity->operator()(2, 3) = std::nan("");
  Estimator bad(EstimatorOptions{}, std::nullopt, &model);
  try {
    bad.Update(obs);
    FAIL() << "accepted a NaN sensitivity";
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), "observation.hypotheses[0].calibration_sensitivity");
  }
  EXPECT_FALSE(bad.initialised());
}


// A worn pallet's block sizes are the same for every frame: k frames at k postures,
// each reporting R = R_own + S Sigma_s S^T with the same size sensitivity S, carry the
// batch posterior of z_i = x + S s + v_i with s ~ N(0, Sigma_s) shared, v_i ~ N(0, R_own)
// independent: R_own / k + S Sigma_s S^T (the first frame initialises, as a flat prior
// would). Fusing R whole as independent, as without the sensitivity, would give R / k.
// Both are linear-Gaussian, so 1e-9 relative is round-off's margin.
TEST(Estimator, ConsidersTheBlockSizesAcrossFramesOfOnePallet) {
  PalletDescription worn;
  worn.wear_sigma_m = 0.004;
  SensorNoise noise;
  noise.calibration_error = false;  // the sizes alone
  const MeasurementModel model(CameraParams{}, worn, noise);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n01;
  Eigen::Matrix<double, 3, 9> S;
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 9; ++k) S(r, k) = 0.3 * n01(rng) / (r == 2 ? 0.35 : 1.0);
  const Eigen::Matrix3d R_own = Eigen::Vector3d(1e-6, 4e-7, 1e-5).asDiagonal();
  const Eigen::Matrix3d shared = worn.wear_sigma_m * worn.wear_sigma_m * S * S.transpose();
  EstimatorOptions o;
  o.gate_probability = 1.0 - 1e-12;
  o.anchored_update = false;  // the linear z = x + S s + v (random S turns the pose about a point)
  Estimator est(o, std::nullopt, &model);
  Estimator white(o, std::nullopt, &model);  // the same frames without their sensitivity
  const int k = 4;
  for (int i = 0; i < k; ++i) {
    if (i > 0) {  // a nanometre's move without motion noise: a new posture (F = I)
      est.Predict(Control{1e-9, 0.0, 0.0}, Eigen::Matrix3d::Zero(), 0.0);
      white.Predict(Control{1e-9, 0.0, 0.0}, Eigen::Matrix3d::Zero(), 0.0);
    }
    Observation obs;
    obs.time_s = 1.0 + i;
    obs.sequence = static_cast<std::uint64_t>(i + 1);
    obs.status = ObservationStatus::kOk;
    obs.hypotheses = {{{2.0, 0.0, 0.0}, R_own + shared, 0.0, "R-M-L", {0, 1, 2}}};
    white.Update(obs);
    obs.hypotheses[0].size_sensitivity = S;
    est.Update(obs);
  }
  const Eigen::Matrix3d expected = R_own / k + shared;
  const Eigen::Matrix3d P = est.belief().mixture.components.front().gaussian.covariance;
  EXPECT_LT((P - expected).norm(), 1e-9 * expected.norm()) << P << "\n\n" << expected;
  const Eigen::Matrix3d P_white = white.belief().mixture.components.front().gaussian.covariance;
  EXPECT_LT((P_white - (R_own + shared) / k).norm(), 1e-9 * expected.norm());
  // The cross-covariance with the sizes: -S Sigma_s, which no frame changes.
  EXPECT_LT((est.consider_cross()[0].middleCols<9>(4) + worn.wear_sigma_m * worn.wear_sigma_m * S).norm(),
            1e-9 * S.norm() * worn.wear_sigma_m * worn.wear_sigma_m);
}

// Frames at one posture share the part of their error that the pixel grid fixes
// (MeasurementPrediction::per_posture, B): k of them, each with covariance R, carry the
// information of one measurement with (R - B) / k + B, not R / k. After a move the next
// frame's common error is new, and it counts in full again.
TEST(Estimator, FramesAtOnePostureShareTheirCommonErrorAndAMoveEndsIt) {
  SensorNoise noise;
  noise.calibration_error = false;
  const MeasurementModel model(CameraParams{}, PalletDescription{}, noise);
  const Pose2 X{2.0, 0.05, 0.03};
  const MeasurementPrediction m = model.Predict(X, 16);
  ASSERT_TRUE(m.valid);
  const Eigen::Matrix3d R = m.random, B = m.per_posture;
  ASSERT_GT(B(1, 1), 0.5 * R(1, 1));  // the cross range comes from the edges
  Gaussian3 prior{X.Vector(), Eigen::Vector3d(1e-4, 1e-4, 1e-3).asDiagonal()};
  Estimator est(EstimatorOptions{}, prior, &model);
  Observation o;
  o.status = ObservationStatus::kOk;
  o.hypotheses = {{X, R, 0.0, "R-M-L", {}}};
  const int k = 3;
  for (int f = 0; f < k; ++f) {
    o.time_s = 0.1 * f;
    est.Update(o);
  }
  // The batch posterior from the frames' mean. The filter considers b without
  // estimating it (Schmidt), so its covariance is its own estimate's: at least the batch
  // one, and here within 1e-4 of it.
  const Eigen::Matrix3d R_mean = (R - B) / k + B;
  const Eigen::Matrix3d expected = (prior.covariance.inverse() + R_mean.inverse()).inverse();
  const Eigen::Matrix3d& got = est.belief().mixture.components[0].gaussian.covariance;
  EXPECT_LT((got - expected).norm(), 1e-4 * expected.norm()) << got << "\n" << expected;
  EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(got - expected).eigenvalues()(0), -1e-12 * expected.norm());
  // Treated as independent, the y variance would be well below the truth.
  const Eigen::Matrix3d naive = (prior.covariance.inverse() + k * R.inverse()).inverse();
  EXPECT_GT(got(1, 1), 1.5 * naive(1, 1));

  // A move (identity motion with its noise): the next frame's common error is new.
  const Eigen::Matrix3d Q = Eigen::Vector3d(1e-12, 1e-12, 1e-12).asDiagonal();
  est.Predict(Control{1e-9, 0.0, 0.0}, Q, 1.0);
  const Eigen::Matrix3d before = est.belief().mixture.components[0].gaussian.covariance;
  o.time_s = 2.0;
  est.Update(o);
  const Eigen::Matrix3d after = (before.inverse() + R.inverse()).inverse();
  EXPECT_LT((est.belief().mixture.components[0].gaussian.covariance - after).norm(), 1e-6 * after.norm());
}

// A producer that knows its own split (perception: its edges' part of the fit's
// covariance) gives it as the hypothesis's posture_covariance; the filter then takes
// that instead of the model's split of its own covariance.
TEST(Estimator, TakesThePostureCommonPartFromTheHypothesisWhenItCarriesOne) {
  SensorNoise noise;
  noise.calibration_error = false;
  const MeasurementModel model(CameraParams{}, PalletDescription{}, noise);
  const Pose2 X{3.5, 0.05, 0.2};
  // A hypothesis covariance unlike the model's, with a common part of its own.
  const Eigen::Matrix3d R = Eigen::Matrix3d(Eigen::Vector3d(2e-7, 1e-6, 9e-6).asDiagonal());
  Eigen::Matrix3d B = 0.3 * R;
  B(1, 1) = 0.9 * R(1, 1);
  B(1, 2) = B(2, 1) = 0.5 * std::sqrt(B(1, 1) * B(2, 2));
  const Gaussian3 prior{X.Vector(), Eigen::Vector3d(1e-4, 1e-4, 1e-3).asDiagonal()};
  auto run = [&](bool carry) {
    Estimator est(EstimatorOptions{}, prior, &model);
    Observation o;
    o.status = ObservationStatus::kOk;
    o.hypotheses = {{X, R, 0.0, "R-M-L", {}}};
    if (carry) o.hypotheses[0].posture_covariance = B;
    for (int f = 0; f < 3; ++f) {
      o.time_s = 0.1 * f;
      est.Update(o);
    }
    return Eigen::Matrix3d(est.belief().mixture.components[0].gaussian.covariance);
  };
  const Eigen::Matrix3d expected = (prior.covariance.inverse() + ((R - B) / 3 + B).inverse()).inverse();
  // The filter considers b without estimating it (Schmidt): at least the batch
  // posterior, and here within 1 % of it.
  const Eigen::Matrix3d got = run(true);
  EXPECT_LT((got - expected).norm(), 1e-2 * expected.norm()) << got << "\n" << expected;
  EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(got - expected).eigenvalues()(0), -1e-12 * expected.norm());
  // Without it the model's split is carried onto R: a different posterior.
  EXPECT_GT((run(false) - expected).norm(), 0.1 * expected.norm()) << run(false);
}

// The calibration is the same for every frame at a posture, but perception's reported
// sensitivity differs a little from frame to frame and between assignments (the fitted
// pose, the blocks used). Given as exact, those differences let the filter read the
// calibration out of the frames and shrink the pose's covariance below the
// calibration's own part (rendered frames at 4 m: x std 19 -> 10 mm in three frames,
// e^2/P 1.7). Each history keeps the sensitivity it took at the posture's first frame:
// three frames whose S differ by 20 % give exactly what three with the first S give; a
// move ends the posture and the next frame's S is used.
TEST(Estimator, FramesAtOnePostureKeepTheFirstFramesCalibrationSensitivity) {
  const Scenario sc;
  const MeasurementModel model = sc.MakeMeasurementModel();
  ASSERT_TRUE(sc.sensor_noise.calibration_error);
  const Pose2 X{4.0, 0.05, 0.1};
  const Eigen::Matrix<double, 3, 4> S = model.CalibrationSensitivity(X);
  const Eigen::Matrix3d R = model.Predict(X, 16).random;
  auto run = [&](const std::vector<double>& theta_scale, bool move_before_last) {
    EstimatorOptions o;
    o.gate_probability = 1.0 - 1e-12;
    Estimator est(o, std::nullopt, &model);
    for (std::size_t f = 0; f < theta_scale.size(); ++f) {
      if (f > 0) {
        const bool move = move_before_last && f + 1 == theta_scale.size();
        est.Predict(move ? Control{1e-9, 0.0, 0.0} : Control{}, Eigen::Matrix3d::Zero(), 0.1);
      }
      Observation obs;
      obs.time_s = 0.1 * static_cast<double>(f);
      obs.sequence = f + 1;
      obs.status = ObservationStatus::kOk;
      Eigen::Matrix<double, 3, 4> Sf = S;
      Sf.row(2) *= theta_scale[f];
      obs.hypotheses = {{X, R, 0.0, "R-M-L", {0, 1, 2}}};
      obs.hypotheses[0].calibration_sensitivity = Sf;
      est.Update(obs);
    }
    return Eigen::Matrix3d(est.belief().mixture.components.front().gaussian.covariance);
  };
  const Eigen::Matrix3d same = run({1.0, 1.0, 1.0}, false);
  const Eigen::Matrix3d varied = run({1.0, 1.2, 0.8}, false);
  EXPECT_LT((varied - same).norm(), 1e-12 * same.norm()) << varied << "\n\n" << same;
  // x keeps its calibration part (18 mm at 4 m): the frames average only the rest.
  const auto& n = sc.sensor_noise;
  const Eigen::Vector4d var(n.baseline_sigma_m * n.baseline_sigma_m, n.tilt_sigma_rad * n.tilt_sigma_rad,
                            n.focal_sigma_px * n.focal_sigma_px, n.yaw_sigma_rad * n.yaw_sigma_rad);
  const double calibration_xx = (S * var.asDiagonal() * S.transpose())(0, 0);
  EXPECT_GE(same(0, 0), calibration_xx);
  // After a move the third frame's own sensitivity counts: not the same as the first's.
  const Eigen::Matrix3d moved_same = run({1.0, 1.0, 1.0}, true);
  const Eigen::Matrix3d moved_varied = run({1.0, 1.0, 0.8}, true);
  EXPECT_GT((moved_varied - moved_same).norm(), 1e-6 * moved_same.norm());
}

// A reading whose position is uncorrelated with its heading is centred on the origin:
// the anchored update restates it at the origin itself (M = I, no curvature), and is
// the direct one to round-off, with the consider parameters and the posture's common
// error as in every run.
TEST(Estimator, AReadingCentredOnTheOriginUpdatesAsADirectMeasurement) {
  const MeasurementModel model(CameraParams{}, PalletDescription{}, SensorNoise{});
  const Pose2 X{2.5, 0.04, -0.05};
  const Gaussian3 prior{X.Vector() + Eigen::Vector3d(0.02, -0.01, 0.03),
                        Eigen::Vector3d(4e-4, 4e-4, 4e-3).asDiagonal()};
  EstimatorOptions direct;
  direct.anchored_update = false;
  Estimator anchored(EstimatorOptions{}, prior, &model), plain(direct, prior, &model);
  for (int k = 0; k < 3; ++k) {
    Observation o;
    o.time_s = 1.0 + k;
    o.status = ObservationStatus::kOk;
    o.hypotheses = {{{X.x + 0.001 * k, X.y - 0.0005 * k, X.theta + 0.002 * k},
                     Eigen::Vector3d(1e-6, 2e-6, 1e-5).asDiagonal(), 0.0, "L-M-R", {0, 1, 2}}};
    ASSERT_EQ(anchored.Update(o).outcome, plain.Update(o).outcome);
    const Gaussian3& a = anchored.belief().mixture.components.front().gaussian;
    const Gaussian3& b = plain.belief().mixture.components.front().gaussian;
    EXPECT_LT((a.mean - b.mean).norm(), 1e-12) << "frame " << k;
    EXPECT_LT((a.covariance - b.covariance).norm(), 1e-12 * b.covariance.norm()) << "frame " << k;
  }
}

// A covariance whose heading is known far better than the position tied to it puts the
// centre of rotation kilometres away: no point of the pallet. Such a reading is fused
// as the direct measurement (finite, and the same to round-off).
TEST(Estimator, AReadingWithoutAPlausibleCentreUpdatesAsADirectMeasurement) {
  const Gaussian3 prior{{3.0, 0.0, 0.0}, Eigen::Vector3d(1e-2, 1e-2, 1e-2).asDiagonal()};
  Eigen::Matrix3d R = Eigen::Vector3d(1e-4, 1e-4, 1e-16).asDiagonal();
  R(0, 2) = R(2, 0) = 0.9e-10;  // correlation 0.9: c = 0.9e-10 / 1e-16 m = 900 km
  EstimatorOptions direct = LinearOptions();
  EstimatorOptions anchored = direct;
  anchored.anchored_update = true;
  Estimator a(anchored, prior), b(direct, prior);
  Observation o;
  o.time_s = 1.0;
  o.status = ObservationStatus::kOk;
  o.hypotheses = {{{3.01, 0.02, 0.01}, R, 0.0, "L-_-_", {-1, -1, 0}}};
  ASSERT_EQ(a.Update(o).outcome, UpdateSummary::Outcome::kUpdated);
  ASSERT_EQ(b.Update(o).outcome, UpdateSummary::Outcome::kUpdated);
  const Gaussian3& ga = a.belief().mixture.components.front().gaussian;
  const Gaussian3& gb = b.belief().mixture.components.front().gaussian;
  ASSERT_TRUE(ga.mean.allFinite() && ga.covariance.allFinite());
  EXPECT_LT((ga.mean - gb.mean).norm(), 1e-12);
  EXPECT_LT((ga.covariance - gb.covariance).norm(), 1e-12 * gb.covariance.norm());
}

// Three frames of a block read alone, 0.35 m beside the origin: each is Gaussian in the
// block's own pose (2 mm, 1.8 mm, heading std 0.1 rad, independent), and perception
// reports it at the origin with the covariance linearised at its own heading. The
// truth is drawn from the prior. Fused as direct measurements of the origin, the track
// takes the frames' heading errors for the origin's lateral position (NEES ~11); fused
// about the block, the mean NEES is 3 within its Monte Carlo tolerance: over n = 1000
// trials a consistent filter's mean NEES is 3 with a std of sqrt(2 * 3 / n) = 0.077;
// 4 of them is 0.31.
TEST(Estimator, LoneBlockReadingsFuseConsistentlyAboutTheirBlock) {
  const int trials = 1000, frames = 3;
  const Eigen::Vector2d block(0.0, 0.35);
  const Eigen::Vector3d block_sd(0.002, 0.0018, 0.1);
  Eigen::Matrix2d S;
  S << 0.0, -1.0, 1.0, 0.0;
  const auto mean_nees = [&](bool anchored) {
    std::mt19937_64 rng(7);
    std::normal_distribution<double> n01;
    double sum = 0.0;
    for (int t = 0; t < trials; ++t) {
      const Eigen::Vector3d prior_sd(0.087, 0.087, 0.2);
      const Eigen::Vector3d truth = Eigen::Vector3d(4.0, 0.05, 0.02) +
                                    prior_sd.cwiseProduct(Eigen::Vector3d(n01(rng), n01(rng), n01(rng)));
      EstimatorOptions o;
      o.systematic = SystematicNoise::kIgnore;
      o.use_none_likelihood = false;
      o.gate_probability = 1.0 - 1e-12;  // every frame fused: the filters, not the gate, compared
      o.anchored_update = anchored;
      Estimator est(o, Gaussian3{{4.0, 0.05, 0.02}, prior_sd.cwiseAbs2().asDiagonal()});
      for (int f = 0; f < frames; ++f) {
        const Eigen::Vector3d e = block_sd.cwiseProduct(Eigen::Vector3d(n01(rng), n01(rng), n01(rng)));
        const Eigen::Vector2d block_p = truth.head<2>() + Rotation2(truth.z()) * block + e.head<2>();
        const double theta = truth.z() + e.z();
        // The origin 0.35 m from the block read, and its covariance linearised there.
        Eigen::Matrix3d J = Eigen::Matrix3d::Identity();
        J.block<2, 1>(0, 2) = -Rotation2(theta) * S * block;
        const Eigen::Vector2d origin = block_p - Rotation2(theta) * block;
        Observation obs;
        obs.time_s = f + 1.0;
        obs.status = ObservationStatus::kOk;
        obs.hypotheses = {{{origin.x(), origin.y(), theta},
                           J * Eigen::Matrix3d(block_sd.cwiseAbs2().asDiagonal()) * J.transpose(), 0.0, "L-_-_", {-1, -1, 0}}};
        EXPECT_EQ(est.Update(obs).outcome, UpdateSummary::Outcome::kUpdated);
      }
      const Gaussian3& g = est.belief().mixture.components.front().gaussian;
      Eigen::Vector3d err = g.mean - truth;
      err.z() = WrapAngle(err.z());
      sum += err.dot(g.covariance.ldlt().solve(err));
    }
    return sum / trials;
  };
  const double tolerance = 4.0 * std::sqrt(2.0 * 3.0 / trials);
  const double anchored = mean_nees(true), direct = mean_nees(false);
  EXPECT_NEAR(anchored, 3.0, tolerance) << "direct " << direct;
  EXPECT_GT(direct, 3.0 + 10.0 * tolerance) << "anchored " << anchored;
}

}  // namespace
}  // namespace palletdock::estimator
