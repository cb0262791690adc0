#include "palletdock/planner/monte_carlo.h"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <random>

#include "palletdock/model/docking.h"
#include "palletdock/model/motion.h"
#include "palletdock/model/reeds_shepp.h"

namespace palletdock::planner {

namespace {
Eigen::Vector3d Sample(std::mt19937_64& rng, const Eigen::Matrix3d& cov) {
  std::normal_distribution<double> n;
  const Eigen::LLT<Eigen::Matrix3d> llt(cov + 1e-18 * Eigen::Matrix3d::Identity());
  return llt.matrixL() * Eigen::Vector3d(n(rng), n(rng), n(rng));
}

struct Trial {
  const PlanPredictor& predictor;
  std::mt19937_64& rng;
  Eigen::Vector4d calibration;  // (h, phi, f, yaw) error of this trial
  Eigen::Vector4d cal_var;      // its variances as the estimator assumes them
  Eigen::Vector3d truth;        // X_VP
  Eigen::Vector3d est;          // the vehicle's estimate of X_VP
  Eigen::Matrix3d P;
  // The estimator's cross-covariance of its error (truth - estimate) with the
  // calibration (a consider parameter, estimator::SystematicNoise::kConsider).
  Eigen::Matrix<double, 3, 4> C{Eigen::Matrix<double, 3, 4>::Zero()};

  const Scenario& sc() const { return predictor.world().scenario; }

  // Commands the move to `target_P` (pallet frame) from the estimate.
  void MoveTo(const Pose2& target_P) {
    const Pose2 t = Compose(Pose2::FromVector(est), target_P);
    const double len = ReedsSheppDistance(Pose2{}, t, sc().vehicle.min_turn_radius_m);
    if (len < sc().vehicle.min_step_m) return;  // the vehicle refuses a too-short command
    const Control u{t.x, t.y, t.theta};
    const Eigen::Vector3d u_true = u.Vector() + Sample(rng, ControlCovariance(sc().execution_noise, u, len));
    truth = MoveRelativePose(truth, Control::FromVector(u_true));
    const Eigen::Matrix3d Qo = ControlCovariance(sc().odometry_noise, Control::FromVector(u_true), len);
    const Eigen::Vector3d u_odo = u_true + Sample(rng, Qo);
    const Control uo = Control::FromVector(u_odo);
    const Eigen::Matrix3d F = MotionJacobianState(est, uo), G = MotionJacobianControl(est, uo);
    est = MoveRelativePose(est, uo);
    P = F * P * F.transpose() + G * Qo * G.transpose();
    C = F * C;
  }

  void Measure(int frames) {
    const MeasurementModel& m = predictor.world().measurement;
    const MeasurementPrediction at_truth = m.Predict(Pose2::FromVector(truth));
    if (!at_truth.valid) return;
    const Eigen::Matrix<double, 3, 4> sens = m.CalibrationSensitivity(Pose2::FromVector(truth));
    // The frames' mean noise: the per-posture part is drawn once per posture.
    Eigen::Vector3d z = truth + Sample(rng, (at_truth.random - at_truth.per_posture) / frames + at_truth.per_posture);
    if (m.noise().calibration_error) z += sens * calibration;
    const MeasurementPrediction at_est = m.Predict(Pose2::FromVector(est));
    const MeasurementPrediction& model = at_est.valid ? at_est : at_truth;
    // The estimator's Schmidt-Kalman update with the frames' mean random noise.
    const Eigen::Matrix3d R = (model.random - model.per_posture) / frames + model.per_posture;
    const Eigen::Matrix<double, 3, 4> S =
        m.noise().calibration_error ? m.CalibrationSensitivity(Pose2::FromVector(at_est.valid ? est : truth))
                                    : Eigen::Matrix<double, 3, 4>::Zero();
    const Eigen::Matrix<double, 3, 4> S_sigma = S * cal_var.asDiagonal();
    const Eigen::Matrix3d P_xz = P + C * S.transpose();
    Eigen::Matrix3d S_inn = P + R + C * S.transpose() + S * C.transpose() + S_sigma * S.transpose();
    S_inn = 0.5 * (S_inn + S_inn.transpose());
    const Eigen::Matrix3d K = P_xz * S_inn.inverse();
    Eigen::Vector3d innov = z - est;
    innov.z() = WrapAngle(innov.z());
    est += K * innov;
    P = P - K * P_xz.transpose() - P_xz * K.transpose() + K * S_inn * K.transpose();
    P = 0.5 * (P + P.transpose());
    C = C - K * (C + S_sigma);
    P = 0.5 * (P + P.transpose());
  }
};
}  // namespace

MonteCarloResult SimulatePlan(const PlanPredictor& predictor, const GaussianMixture& belief, const PlanSpec& spec,
                              std::int64_t samples, std::uint64_t seed) {
  const Scenario& sc = predictor.world().scenario;
  const auto& nav = belief.components[belief.MostLikely()].gaussian;
  const Pose2 dock = DockingPose(sc.docking_distance_m);
  const SensorNoise& noise = predictor.world().measurement.noise();
  const Eigen::Vector4d cal_sd(noise.baseline_sigma_m, noise.tilt_sigma_rad, noise.focal_sigma_px, noise.yaw_sigma_rad);
  std::vector<double> weights;
  for (const auto& c : belief.components) weights.push_back(c.weight);
  std::discrete_distribution<std::size_t> pick(weights.begin(), weights.end());
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01;
  MonteCarloResult r;
  r.samples = samples;
  for (std::int64_t i = 0; i < samples; ++i) {
    const auto& comp = belief.components[pick(rng)].gaussian;
    Trial t{predictor, rng, {}, cal_sd.array().square().matrix(), comp.mean + Sample(rng, comp.covariance), nav.mean,
            nav.covariance};
    for (int k = 0; k < 4; ++k) t.calibration(k) = cal_sd(k) * n01(rng);
    for (const Stop& s : spec.stops) {
      t.MoveTo(s.X_PV);
      t.Measure(s.frames);
    }
    t.MoveTo(dock);
    if (spec.check_at_dock) {
      t.Measure(spec.dock_frames);
      GaussianMixture b;
      b.components.push_back({1.0, {t.est, t.P}, "vehicle"});
      const bool accepted = spec.check_sigmas > 0.0
                                ? predictor.SigmaRuleAccepts(Pose2::FromVector(t.est), t.P, spec.check_sigmas)
                                : predictor.FailureIfDockingNow(b) <= (spec.dock_risk > 0 ? spec.dock_risk : predictor.DockRisk());
      if (!accepted) continue;  // backs up: not docked
    }
    ++r.accepted;
    const double drive = t.est.x();
    const Control u{drive, 0.0, 0.0};
    const Eigen::Vector3d u_true = u.Vector() + Sample(rng, ControlCovariance(sc.execution_noise, u, drive));
    const Eigen::Vector3d error = Compose(Inverse(Pose2::FromVector(t.truth)), Pose2::FromVector(u_true)).Vector();
    if (!sc.tolerance.Contains(error)) ++r.failures;
  }
  return r;
}

}  // namespace palletdock::planner
