// Bad input is rejected with a message naming the field and the value, and the
// estimator's state is unchanged (strong exception guarantee).
#include <gtest/gtest.h>

#include <functional>
#include <limits>

#include "palletdock/estimator/estimator.h"

namespace palletdock::estimator {
namespace {

const double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const ValidationError& e) {
    return e.what();
  }
  return "(no ValidationError)";
}

void ExpectSameBelief(const Belief& a, const Belief& b) {
  EXPECT_EQ(a.sequence, b.sequence);
  EXPECT_EQ(a.time_s, b.time_s);
  EXPECT_EQ(a.lost, b.lost);
  EXPECT_EQ(a.lost_reason, b.lost_reason);
  EXPECT_EQ(a.roi.mean, b.roi.mean);
  EXPECT_EQ(a.roi.covariance, b.roi.covariance);
  ASSERT_EQ(a.mixture.components.size(), b.mixture.components.size());
  for (std::size_t i = 0; i < a.mixture.components.size(); ++i) {
    EXPECT_EQ(a.mixture.components[i].weight, b.mixture.components[i].weight);
    EXPECT_EQ(a.mixture.components[i].label, b.mixture.components[i].label);
    EXPECT_EQ(a.mixture.components[i].gaussian.mean, b.mixture.components[i].gaussian.mean);
    EXPECT_EQ(a.mixture.components[i].gaussian.covariance, b.mixture.components[i].gaussian.covariance);
  }
}

class BadInput : public ::testing::Test {
 protected:
  BadInput() : model_(CameraParams{}, PalletDescription{}, SensorNoise{}), est_(EstimatorOptions{}, Prior(), &model_) {
    // A filter with history: two updates, one motion, one miss.
    Observation o = Good(1.0);
    o.hypotheses[0].X_VP.x = 4.0;
    o.hypotheses.push_back({{4.0, 0.35, 0.0}, Eigen::Matrix3d::Identity() * 1e-4, -0.5, "shifted", {}});
    o.status = ObservationStatus::kAmbiguous;
    est_.Update(o);
    est_.Predict({0.3, 0.0, 0.01}, Eigen::Matrix3d::Identity() * 1e-6, 1.0);
    est_.Update(Good(2.0));
    Observation none;
    none.time_s = 2.5;
    est_.Update(none);
  }
  static Gaussian3 Prior() { return {{4.0, 0.0, 0.0}, Eigen::Vector3d(0.0075, 0.0075, 0.04).asDiagonal()}; }
  static Observation Good(double t) {
    Observation o;
    o.sequence = 7;
    o.time_s = t;
    o.status = ObservationStatus::kOk;
    o.hypotheses = {{{3.7, 0.01, -0.01}, Eigen::Vector3d(4e-4, 1e-4, 1e-3).asDiagonal(), 0.0, "R-M-L", {0, 1, 2}}};
    return o;
  }
  // Runs f, expects `message`, and that nothing changed.
  void ExpectRejected(const std::function<void()>& f, const std::string& message) {
    const Belief before = est_.belief();
    const int misses = est_.consecutive_misses();
    const auto cross = est_.consider_cross();
    EXPECT_EQ(ErrorOf(f), message);
    ExpectSameBelief(before, est_.belief());
    EXPECT_EQ(misses, est_.consecutive_misses());
    ASSERT_EQ(cross.size(), est_.consider_cross().size());
    for (std::size_t i = 0; i < cross.size(); ++i) EXPECT_EQ(cross[i], est_.consider_cross()[i]);
  }
  MeasurementModel model_;
  Estimator est_;
};

TEST_F(BadInput, TheFixtureHasHistory) {
  EXPECT_EQ(est_.consecutive_misses(), 1);
  EXPECT_EQ(est_.belief().time_s, 2.5);
  EXPECT_FALSE(est_.consider_cross()[0].isZero());
}

TEST_F(BadInput, NonPositiveDefiniteHypothesisCovarianceIsRejected) {
  Observation o = Good(3.0);
  o.hypotheses[0].covariance(1, 1) = -1e-4;
  const std::string msg = ErrorOf([&] { Estimator(est_).Update(o); });
  EXPECT_EQ(msg.rfind("observation.hypotheses[0].covariance: not positive definite (smallest eigenvalue -0.0001", 0), 0u)
      << msg;
  ExpectRejected([&] { est_.Update(o); }, msg);
}

TEST_F(BadInput, NaNPoseIsRejected) {
  Observation o = Good(3.0);
  o.hypotheses.push_back(o.hypotheses[0]);
  o.hypotheses[1].X_VP.y = kNaN;
  ExpectRejected([&] { est_.Update(o); }, "observation.hypotheses[1].X_VP.y: not finite (nan)");
}

TEST_F(BadInput, TwoHypothesesWithOneLabelOrALabelWithTheSeparatorAreRejected) {
  // Histories are labels joined by '|': two children of one parent with one label would
  // be one history.
  Observation o = Good(3.0);
  o.hypotheses.push_back(o.hypotheses[0]);
  o.hypotheses[1].X_VP.y = 0.36;
  ExpectRejected([&] { est_.Update(o); },
                 "observation.hypotheses[1].label: 'R-M-L' is also hypotheses[0]'s: every hypothesis of a frame "
                 "needs its own label");
  o.hypotheses[1].label = "R|M";
  ExpectRejected([&] { est_.Update(o); }, "observation.hypotheses[1].label: 'R|M' holds '|', the history separator");
  // Unlabelled hypotheses are told apart by their index.
  o.hypotheses[0].label.clear();
  o.hypotheses[1].label.clear();
  Estimator copy(est_);
  EXPECT_NO_THROW(copy.Update(o));
}

TEST_F(BadInput, PostureCovarianceThatIsNotPositiveSemiDefiniteIsRejected) {
  Observation o = Good(3.0);
  o.hypotheses[0].posture_covariance = Eigen::Vector3d(1e-4, -1e-5, 1e-4).asDiagonal();
  const std::string msg = ErrorOf([&] { Estimator(est_).Update(o); });
  EXPECT_EQ(msg.rfind("observation.hypotheses[0].posture_covariance: not positive semi-definite", 0), 0u) << msg;
  ExpectRejected([&] { est_.Update(o); }, msg);
}

TEST_F(BadInput, NaNLogLikelihoodIsRejected) {
  Observation o = Good(3.0);
  o.hypotheses[0].log_likelihood = kNaN;
  ExpectRejected([&] { est_.Update(o); }, "observation.hypotheses[0].log_likelihood: not finite (nan)");
}

TEST_F(BadInput, NaNNoneLogLikelihoodIsRejected) {
  Observation o = Good(3.0);
  o.none_log_likelihood = kNaN;
  ExpectRejected([&] { est_.Update(o); }, "observation.none_log_likelihood: not finite (nan)");
}

TEST_F(BadInput, EmptyObservationWithStatusOkIsRejected) {
  Observation o = Good(3.0);
  o.hypotheses.clear();
  ExpectRejected([&] { est_.Update(o); }, "observation.hypotheses: empty although the status is ok");
}

TEST_F(BadInput, ObservationEarlierThanTheBeliefIsRejected) {
  ExpectRejected([&] { est_.Update(Good(2.0)); },
                 "observation.time_s: 2 is earlier than the belief's time 2.5 (negative time step)");
  ExpectRejected([&] { est_.Update(Good(kNaN)); }, "observation.time_s: not finite (nan)");
}

TEST_F(BadInput, NegativeOrNonFiniteTimeStepIsRejected) {
  const Eigen::Matrix3d q = Eigen::Matrix3d::Identity() * 1e-6;
  ExpectRejected([&] { est_.Predict({0.1, 0.0, 0.0}, q, -0.1); }, "dt_s: negative time step (-0.1)");
  ExpectRejected([&] { est_.Predict({0.1, 0.0, 0.0}, q, std::numeric_limits<double>::infinity()); },
                 "dt_s: not finite (inf)");
}

TEST_F(BadInput, NaNOdometryIsRejected) {
  const Eigen::Matrix3d q = Eigen::Matrix3d::Identity() * 1e-6;
  ExpectRejected([&] { est_.Predict({0.1, 0.0, kNaN}, q, 1.0); }, "control.phi_rad: not finite (nan)");
  Eigen::Matrix3d bad_q = q;
  bad_q(0, 2) = kNaN;
  ExpectRejected([&] { est_.Predict({0.1, 0.0, 0.0}, bad_q, 1.0); }, "Q_u[0][2]: not finite (nan)");
  bad_q = q;
  bad_q(2, 2) = -1e-3;
  ExpectRejected([&] { est_.Predict({0.1, 0.0, 0.0}, bad_q, 1.0); },
                 "Q_u: not positive semi-definite (smallest eigenvalue -0.001)");
  bad_q = q;
  bad_q(0, 1) = 1e-7;
  ExpectRejected([&] { est_.Predict({0.1, 0.0, 0.0}, q, 1.0, bad_q); },
                 "Q_w: not symmetric: [0][1]=1e-07 but [1][0]=0");
}

TEST(EstimatorOptions, ValidateNamesTheField) {
  EstimatorOptions o;
  o.gate_probability = 1.5;
  std::string error;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_EQ(error, "gate_probability: must be in (0, 1) (1.5)");
  EXPECT_EQ(ErrorOf([&] { o.Validate(); }), "estimator_options.gate_probability: must be in (0, 1) (1.5)");
  o = EstimatorOptions{};
  o.reduction.prune_weight = -1.0;
  EXPECT_EQ(ErrorOf([&] { o.Validate(); }), "estimator_options.reduction.prune_weight: must be in [0, 1) (-1)");
  o = EstimatorOptions{};
  o.anchored_iterations = -1;
  EXPECT_EQ(ErrorOf([&] { o.Validate(); }), "estimator_options.anchored_iterations: must be in [0, 20] (-1)");
  o = EstimatorOptions{};
  o.process_noise_per_s.y() = kNaN;
  EXPECT_EQ(ErrorOf([&] { o.Validate(); }),
            "estimator_options.process_noise_per_s[1]: must be finite and >= 0 (nan)");
  EXPECT_EQ(ErrorOf([&] { Estimator(EstimatorOptions{}, std::nullopt); }),
            "estimator_options.systematic: treatment 'consider' needs a measurement model");
  Gaussian3 bad_prior;
  bad_prior.mean.x() = kNaN;
  EstimatorOptions ignore;
  ignore.systematic = SystematicNoise::kIgnore;
  EXPECT_EQ(ErrorOf([&] { Estimator(ignore, bad_prior); }), "prior.mean[0]: not finite (nan)");
}

}  // namespace
}  // namespace palletdock::estimator
