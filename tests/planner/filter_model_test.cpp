// The predictor's model of the vehicle's filter is the estimator itself: the
// Schmidt-Kalman filter with the calibration as consider parameters.
#include <gtest/gtest.h>

#include "palletdock/estimator/estimator.h"
#include "palletdock/model/docking.h"
#include "palletdock/model/motion.h"
#include "palletdock/model/scenario.h"
#include "palletdock/planner/prediction.h"

namespace palletdock::planner {
namespace {

// Along a plan of single-frame stops, with every measurement at the truth and the
// estimate on the plan, the covariance the predictor says the filter will hold at each
// stop is the covariance estimator::Estimator reaches: the same gain, the same
// cross-covariance with the calibration, the same odometry noise. The tolerance, 1e-3
// of each variance, covers the two linearisations (the predictor's at the planned
// postures, the estimator's at its mean, which here is the plan's).
TEST(FilterModel, PredictedStopCovariancesAreTheEstimators) {
  const Scenario sc = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json");
  const WorldModel w(sc);
  const PlanPredictor pred(w);
  const Pose2 start_VP{4.0, 0.05, 0.1};
  const Gaussian3 prior{start_VP.Vector(), Eigen::Vector3d(2e-4, 1e-5, 4e-5).asDiagonal()};
  GaussianMixture b;
  b.components.push_back({1.0, prior, "start"});
  PlanSpec spec;
  spec.check_at_dock = false;
  for (double d : {3.2, 2.5, 1.9, 1.4}) spec.stops.push_back({LookingPosture(d, 0.0, 0.0), 1});
  const PlanPrediction p = pred.Predict(b, spec);
  ASSERT_TRUE(p.feasible) << p.reason;
  ASSERT_EQ(p.stop_covariance.size(), spec.stops.size());

  estimator::Estimator est(estimator::EstimatorOptions{}, prior, &w.measurement);
  Pose2 here = Inverse(start_VP);  // the vehicle in the pallet frame
  double t = 0.0;
  for (std::size_t k = 0; k < spec.stops.size(); ++k) {
    const Pose2& next = spec.stops[k].X_PV;
    const Pose2 move = Compose(Inverse(here), next);  // X_VT in the current vehicle frame
    const Control u{move.x, move.y, move.theta};
    const double len = MoveBetween(w, here, next).length_m;
    est.Predict(u, ControlCovariance(sc.odometry_noise, u, len), 1.0);
    here = next;
    t += 1.0;
    const Pose2 X_VP = Inverse(here);
    const MeasurementPrediction m = w.measurement.Predict(X_VP, 16);
    ASSERT_TRUE(m.valid);
    Observation o;
    o.time_s = t;
    o.status = ObservationStatus::kOk;
    o.hypotheses = {{X_VP, m.random, 0.0, "R-M-L", {0, 1, 2}}};
    ASSERT_EQ(est.Update(o).outcome, estimator::UpdateSummary::Outcome::kUpdated);
    const Eigen::Matrix3d& P = est.belief().mixture.components[0].gaussian.covariance;
    const Eigen::Matrix3d& Q = p.stop_covariance[k];
    for (int i = 0; i < 3; ++i)
      EXPECT_NEAR(Q(i, i), P(i, i), 1e-3 * P(i, i)) << "stop " << k << ", axis " << i;
  }
}

}  // namespace
}  // namespace palletdock::planner
