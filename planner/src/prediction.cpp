#include "palletdock/planner/prediction.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <numbers>

#include "palletdock/model/docking.h"
#include "palletdock/model/motion.h"
#include "palletdock/model/reeds_shepp.h"
#include "palletdock/planner/box_probability.h"

namespace palletdock::planner {

namespace {
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Vec9 = Eigen::Matrix<double, 9, 1>;
constexpr int kN = 10;  // s = [e (3); d (3); c (4)]
using VecN = Eigen::Matrix<double, kN, 1>;
using MatN = Eigen::Matrix<double, kN, kN>;

// The prediction's state: the true joint of (e, d, c) and the filter's own covariance
// P (the filter believes each measurement's calibration error independent; the true
// c is one draw per trial, so its effect on d is carried in the joint exactly).
struct Joint {
  VecN m{VecN::Zero()};
  MatN S{MatN::Zero()};
  // The filter's own model, as the estimator runs it (Schmidt-Kalman, calibration as
  // consider parameters): its covariance P and its cross-covariance C of its error
  // (truth - estimate) with the calibration error, whose variances are cal_var.
  Eigen::Matrix3d P{Eigen::Matrix3d::Identity()};
  Eigen::Matrix<double, 3, 4> C{Eigen::Matrix<double, 3, 4>::Zero()};
  Eigen::Vector4d cal_var{Eigen::Vector4d::Zero()};
};

Pose2 Add(const Pose2& a, const Eigen::Vector3d& d) { return {a.x + d.x(), a.y + d.y(), WrapAngle(a.theta + d.z())}; }

Eigen::Vector3d Diff(const Pose2& a, const Pose2& b) {
  Eigen::Vector3d v = a.Vector() - b.Vector();
  v.z() = WrapAngle(v.z());
  return v;
}

// Central differences of a map R^N -> R^3 at zero.
template <int N, class F>
Eigen::Matrix<double, 3, N> JacobianAtZero(const F& f) {
  Eigen::Matrix<double, 3, N> j;
  const double h = 1e-6;
  for (int c = 0; c < N; ++c) {
    Eigen::Matrix<double, N, 1> z = Eigen::Matrix<double, N, 1>::Zero();
    z(c) = h;
    const Eigen::Vector3d a = f(z);
    z(c) = -h;
    const Eigen::Vector3d b = f(z);
    j.col(c) = (a - b) / (2.0 * h);
  }
  return j;
}

double NormalTwoSidedOutside(double mean, double sd, double half) {
  // P(|N(mean, sd^2)| > half), without cancellation.
  return 0.5 * std::erfc((half - mean) / (sd * std::numbers::sqrt2)) +
         0.5 * std::erfc((half + mean) / (sd * std::numbers::sqrt2));
}

double NormalInside(double mean, double sd, double half) {
  return 0.5 * (std::erf((half - mean) / (sd * std::numbers::sqrt2)) + std::erf((half + mean) / (sd * std::numbers::sqrt2)));
}

// Move from planned posture A to planned posture B (pallet frame) commanded from the
// estimate; path of length len. The linearisation is the same for every component.
struct MoveLinearisation {
  MatN phi{MatN::Identity()};
  MatN noise{MatN::Zero()};
  Eigen::Matrix3d F{Eigen::Matrix3d::Identity()};
  Eigen::Matrix3d odometry{Eigen::Matrix3d::Zero()};  // G Q_o G^T
};

MoveLinearisation LineariseMove(const WorldModel& w, const Pose2& A, const Pose2& B, double len) {
  auto end = [&](const Vec9& z) -> Eigen::Vector3d {
    const Pose2 X_PV = Add(A, z.segment<3>(0));
    const Pose2 X_VP = Inverse(X_PV);
    const Pose2 est = Add(X_VP, z.segment<3>(3));
    const Pose2 target = Compose(est, B);
    const Pose2 u = Add(target, z.segment<3>(6));
    return Diff(Compose(X_PV, u), B);
  };
  const Eigen::Matrix<double, 3, 9> J = JacobianAtZero<9>(end);
  const Pose2 X_VP_A = Inverse(A);
  const Pose2 t = Compose(X_VP_A, B);
  const Control u{t.x, t.y, t.theta};
  MoveLinearisation m;
  m.F = MotionJacobianState(X_VP_A.Vector(), u);
  const Eigen::Matrix3d G = MotionJacobianControl(X_VP_A.Vector(), u);
  const Eigen::Matrix3d Qe = ControlCovariance(w.scenario.execution_noise, u, len);
  const Eigen::Matrix3d Qo = ControlCovariance(w.scenario.odometry_noise, u, len);
  m.phi.block<3, 3>(0, 0) = J.block<3, 3>(0, 0);
  m.phi.block<3, 3>(0, 3) = J.block<3, 3>(0, 3);
  m.phi.block<3, 3>(3, 3) = m.F;
  m.odometry = G * Qo * G.transpose();
  m.noise.block<3, 3>(0, 0) = J.block<3, 3>(0, 6) * Qe * J.block<3, 3>(0, 6).transpose();
  m.noise.block<3, 3>(3, 3) = m.odometry;
  return m;
}

void MoveStage(const MoveLinearisation& m, Joint* j) {
  j->m = m.phi * j->m;
  j->S = m.phi * j->S * m.phi.transpose() + m.noise;
  j->P = m.F * j->P * m.F.transpose() + m.odometry;
  j->C = m.F * j->C;
}

// Kalman update of the estimate error with `frames` frames taken at a posture whose
// measurement model is `z`.
void MeasureStage(const PostureMeasurement& z, int frames, Joint* j, Eigen::Matrix3d* posterior) {
  // The filter's gain from its own model; the true error: d+ = (I - K) d + K (S c + v),
  // v the frames' mean random noise.
  const double n = static_cast<double>(std::max(frames, 1));
  // The frames' mean random noise: its per-frame part averages over the frames, the
  // per-posture part (edges against the pixel grid) does not.
  const Eigen::Matrix3d mean_random = (z.random - z.per_posture) / n + z.per_posture;
  // The filter (estimator::Estimator, kConsider): z = x + S c + v with the calibration
  // c a consider parameter: P_xz = P + C S^T, innovation covariance
  // P + R + C S^T + S C^T + S Sigma_c S^T, C+ = C - K (C + S Sigma_c). Treating c as
  // white noise instead would average it over the stops: a filter that believes too
  // much after many stops and steers worse than the estimator does.
  const Eigen::Matrix<double, 3, 4> S_sigma = z.sensitivity * j->cal_var.asDiagonal();
  const Eigen::Matrix3d calibration = S_sigma * z.sensitivity.transpose();
  const Eigen::Matrix3d R = mean_random + (z.systematic - calibration);  // other systematic terms
  const Eigen::Matrix3d P_xz = j->P + j->C * z.sensitivity.transpose();
  Eigen::Matrix3d S_inn = j->P + R + j->C * z.sensitivity.transpose() + z.sensitivity * j->C.transpose() + calibration;
  S_inn = 0.5 * (S_inn + S_inn.transpose());
  const Eigen::Matrix3d K = P_xz * S_inn.inverse();
  MatN phi = MatN::Identity();
  phi.block<3, 3>(3, 3) = Eigen::Matrix3d::Identity() - K;
  phi.block<3, 4>(3, 6) = K * z.sensitivity;
  MatN noise = MatN::Zero();
  noise.block<3, 3>(3, 3) = K * mean_random * K.transpose();
  j->m = phi * j->m;
  j->S = phi * j->S * phi.transpose() + noise;
  j->S = 0.5 * (j->S + j->S.transpose());
  j->P = j->P - K * P_xz.transpose() - P_xz * K.transpose() + K * S_inn * K.transpose();
  j->P = 0.5 * (j->P + j->P.transpose());
  j->C = j->C - K * (j->C + S_sigma);
  *posterior = j->P;
}

// Straight drive in from planned posture A: the vehicle drives its estimate of the
// distance to the pallet's face. Returns d(final error)/d(s, drive noise).
Eigen::Matrix<double, 3, 9> DriveJacobian(const Pose2& A) {
  auto fin = [&](const Vec9& z) -> Eigen::Vector3d {
    const Pose2 X_PV = Add(A, z.segment<3>(0));
    const Pose2 X_VP = Inverse(X_PV);
    const double drive = X_VP.x + z(3);
    const Pose2 u{drive + z(6), z(7), z(8)};
    return Compose(X_PV, u).Vector();
  };
  return JacobianAtZero<9>(fin);
}

// The vehicle's own prediction of its final error, from its estimate: d/ds.
Eigen::Matrix<double, 3, 6> EstimatedFinalJacobian(const Pose2& A) {
  auto fhat = [&](const Vec6& z) -> Eigen::Vector3d {
    const Pose2 X_PV = Add(A, z.segment<3>(0));
    const Pose2 est_VP = Add(Inverse(X_PV), z.segment<3>(3));
    const Pose2 est_PV = Inverse(est_VP);
    return Compose(est_PV, Pose2{est_VP.x, 0.0, 0.0}).Vector();
  };
  return JacobianAtZero<6>(fhat);
}

// d(here.y)/d(X_VP): the vehicle's cross range in the pallet frame against the estimate.
Eigen::RowVector3d CrossRangeGradient(const Pose2& nav_VP) {
  const double c = std::cos(nav_VP.theta), sn = std::sin(nav_VP.theta);
  return {sn, -c, nav_VP.x * c + nav_VP.y * sn};
}

// Cross-range bound of the check: the largest |estimated final y| at which the
// probability of leaving +-tol given the estimate (std sd_c) is at most `risk`.
double AcceptBound(double tol, double sd_c, double risk) {
  if (NormalTwoSidedOutside(0.0, sd_c, tol) > risk) return 0.0;
  double lo = 0.0, hi = tol;
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    (NormalTwoSidedOutside(mid, sd_c, tol) > risk ? hi : lo) = mid;
  }
  return lo;
}

Eigen::Matrix<double, 6, 3> StateFromEstimateError(const Pose2& nav_VP) {
  // d = estimate - truth; e = inv(truth) - inv(estimate) = -J_inv d to first order.
  auto inv = [&](const Eigen::Vector3d& x) { return Inverse(Pose2::FromVector(x)).Vector(); };
  Eigen::Matrix3d j_inv;
  for (int c = 0; c < 3; ++c) {
    Eigen::Vector3d h = Eigen::Vector3d::Zero();
    h(c) = 1e-6;
    Eigen::Vector3d a = inv(nav_VP.Vector() + h) - inv(nav_VP.Vector() - h);
    a.z() = WrapAngle(a.z());
    j_inv.col(c) = a / 2e-6;
  }
  Eigen::Matrix<double, 6, 3> t;
  t.topRows<3>() = -j_inv;
  t.bottomRows<3>() = Eigen::Matrix3d::Identity();
  return t;
}

Joint InitialJoint(const Gaussian3& component, const Gaussian3& nav, const SensorNoise& noise) {
  const Eigen::Matrix<double, 6, 3> t = StateFromEstimateError(Pose2::FromVector(nav.mean));
  Eigen::Vector3d md = nav.mean - component.mean;
  md.z() = WrapAngle(md.z());
  Joint j;
  j.m.head<6>() = t * md;
  j.S.topLeftCorner<6, 6>() = t * component.covariance * t.transpose();
  if (noise.calibration_error)
    j.S.bottomRightCorner<4, 4>() =
        Eigen::Vector4d(noise.baseline_sigma_m, noise.tilt_sigma_rad, noise.focal_sigma_px, noise.yaw_sigma_rad)
            .array()
            .square()
            .matrix()
            .asDiagonal();
  j.cal_var = j.S.bottomRightCorner<4, 4>().diagonal();
  j.P = nav.covariance;
  return j;
}
}  // namespace

MoveCost MoveBetween(const WorldModel& world, const Pose2& from_P, const Pose2& to_P) {
  const ReedsSheppPath path = ShortestReedsShepp(from_P, to_P, world.scenario.vehicle.min_turn_radius_m);
  MoveCost c;
  c.length_m = path.Length();
  for (int i = 0; i < path.num_segments(); ++i)
    if (path.segment(i).length_m < 0.0) c.reverse_m -= path.segment(i).length_m;
  c.cusps = path.Cusps();
  c.time_s = (c.length_m - c.reverse_m) / world.scenario.vehicle.speed_forward_mps +
             c.reverse_m / world.scenario.vehicle.speed_reverse_mps;
  return c;
}

Pose2 LookingPosture(double d_m, double y_m, double dpsi_rad) {
  return {-d_m, y_m, WrapAngle(std::atan2(-y_m, d_m) + dpsi_rad)};
}

namespace {
SensorNoise WithoutCalibration(SensorNoise n) {
  n.calibration_error = false;
  return n;
}
}  // namespace

PlanPredictor::PlanPredictor(const WorldModel& world, int min_blocks_in_view)
    : world_(world),
      random_only_(world.measurement.camera().params(), world.measurement.pallet(),
                   WithoutCalibration(world.measurement.noise())),
      dock_(DockingPose(world.scenario.docking_distance_m)),
      min_blocks_(min_blocks_in_view) {
  if (min_blocks_ < 2 || min_blocks_ > 3)
    throw ValidationError("min_blocks_in_view", "must be 2 or 3 (" + std::to_string(min_blocks_in_view) + ")");
  dock_measurement_ = Measure(dock_);
  const Scenario& sc = world_.scenario;
  const Pose2 retreat = LookingPosture(sc.docking_distance_m + 1.0, 0.0, 0.0);
  retry_base_s_ = MoveBetween(world_, dock_, retreat).time_s + MoveBetween(world_, retreat, dock_).time_s +
                  2.0 * sc.vehicle.stop_overhead_s;
}

namespace {
bool SamePose(const Pose2& a, const Pose2& b) { return a.x == b.x && a.y == b.y && a.theta == b.theta; }
}  // namespace

const PostureMeasurement* MeasurementCache::Find(const Pose2& X_PV) const {
  for (int i = 0; i < used_; ++i)
    if (SamePose(key_[i], X_PV)) {
      ++hits_;
      return &value_[i];
    }
  ++misses_;
  return nullptr;
}

void MeasurementCache::Insert(const Pose2& X_PV, const PostureMeasurement& z) {
  key_[next_] = X_PV;
  value_[next_] = z;
  next_ = (next_ + 1) % kSize;
  used_ = std::min(used_ + 1, kSize);
}

PostureMeasurement PlanPredictor::MeasureAt(const Pose2& X_PV, MeasurementCache* cache) const {
  if (SamePose(X_PV, dock_)) return dock_measurement_;
  if (cache) {
    if (const PostureMeasurement* z = cache->Find(X_PV)) return *z;
    PostureMeasurement z = Measure(X_PV);
    cache->Insert(X_PV, z);
    return z;
  }
  return Measure(X_PV);
}

PostureMeasurement PlanPredictor::Measure(const Pose2& X_PV) const {
  PostureMeasurement z;
  const Pose2 X_VP = Inverse(X_PV);
  const auto& cam = world_.scenario.camera;
  if (X_VP.x < cam.min_range_m - 1e-9 || X_VP.x > cam.max_range_m + 1e-9) {
    z.reason = "outside the camera's working range (" + std::to_string(X_VP.x) + " m)";
    return z;
  }
  // The random part from the model without calibration error; the systematic part
  // composed here from the sensitivity, as MeasurementModel::Predict composes it,
  // so the sensitivity (the model's costliest piece) is evaluated once.
  const MeasurementPrediction pred = random_only_.Predict(X_VP);
  if (!pred.valid || pred.blocks_visible < min_blocks_) {
    z.reason = (min_blocks_ == 3 ? std::string("not all three blocks in view: ") : std::string("fewer than two blocks in view: ")) +
               (pred.valid ? std::to_string(pred.blocks_visible) + " visible" : pred.reason);
    return z;
  }
  z.valid = true;
  z.random = pred.random;
  z.per_posture = pred.per_posture;
  z.systematic = pred.systematic;
  const SensorNoise& noise = world_.measurement.noise();
  if (noise.calibration_error) {
    z.sensitivity = world_.measurement.CalibrationSensitivity(X_VP);
    const Eigen::Vector4d var(noise.baseline_sigma_m * noise.baseline_sigma_m, noise.tilt_sigma_rad * noise.tilt_sigma_rad,
                              noise.focal_sigma_px * noise.focal_sigma_px, noise.yaw_sigma_rad * noise.yaw_sigma_rad);
    Eigen::Matrix3d sys = z.sensitivity * var.asDiagonal() * z.sensitivity.transpose();
    z.systematic += 0.5 * (sys + sys.transpose());
  }
  return z;
}

PlanPrediction PlanPredictor::Predict(const GaussianMixture& belief, const PlanSpec& spec,
                                      MeasurementCache* cache) const {
  PlanPrediction out;
  const Scenario& sc = world_.scenario;
  const Pose2 nav_VP = Pose2::FromVector(belief.components[belief.MostLikely()].gaussian.mean);
  const Pose2 start = Inverse(nav_VP);
  const Pose2& dock = dock_;
  const double min_step = sc.vehicle.min_step_m;
  const double fps = sc.camera.fps;
  const Eigen::Vector3d tol = sc.tolerance.Vector();

  // Geometry and time of the plan (the same for every component).
  std::vector<Pose2> postures{start};
  for (const Stop& s : spec.stops) postures.push_back(s.X_PV);
  std::vector<MoveCost> moves;
  double time = 0.0;
  for (std::size_t k = 1; k < postures.size(); ++k) {
    moves.push_back(MoveBetween(world_, postures[k - 1], postures[k]));
    if (moves.back().length_m < min_step - 1e-9) {
      out.reason = "stop " + std::to_string(k) + " is " + std::to_string(moves.back().length_m) +
                   " m from the previous posture, under the smallest step";
      return out;
    }
    time += moves.back().time_s + sc.vehicle.stop_overhead_s + spec.stops[k - 1].frames / fps;
  }
  const MoveCost to_dock = MoveBetween(world_, postures.back(), dock);
  const bool move_to_dock = to_dock.length_m >= min_step - 1e-9;
  if (!move_to_dock && !spec.stops.empty()) {
    out.reason = "the last stop is " + std::to_string(to_dock.length_m) + " m from the docking point, under the smallest step";
    return out;
  }
  if (move_to_dock) time += to_dock.time_s + sc.vehicle.stop_overhead_s;
  if (spec.check_at_dock) time += spec.dock_frames / fps;
  const Pose2 final_posture = move_to_dock ? dock : postures.back();
  time += std::abs(Inverse(final_posture).x) / sc.vehicle.speed_forward_mps;
  out.path_length_m = std::abs(Inverse(final_posture).x);
  for (const auto& m : moves) out.path_length_m += m.length_m;
  if (move_to_dock) out.path_length_m += to_dock.length_m;

  const Eigen::Matrix<double, 3, 9> JF = DriveJacobian(final_posture);
  const Eigen::Matrix<double, 3, 6> JF6 = JF.leftCols<6>();
  const Eigen::Matrix<double, 3, 3> JFe = JF.rightCols<3>();
  const double drive = std::abs(Inverse(final_posture).x);
  const Eigen::Matrix3d Qd = ControlCovariance(sc.execution_noise, {drive, 0.0, 0.0}, drive);
  const Eigen::Matrix<double, 3, 6> JH = EstimatedFinalJacobian(final_posture);
  // The nominal final error: zero from the docking point, non-zero when the vehicle
  // stands too close to it to move and drives in from where it is.
  const Eigen::Vector3d f0 = Compose(final_posture, Pose2{drive, 0.0, 0.0}).Vector();

  // What every component shares: the measurement model at each stop and at the check
  // (validated in the plan's order), and the linearised moves.
  std::vector<PostureMeasurement> at_stop;
  at_stop.reserve(spec.stops.size());
  for (std::size_t k = 0; k < spec.stops.size(); ++k) {
    at_stop.push_back(MeasureAt(spec.stops[k].X_PV, cache));
    if (!at_stop.back().valid) {
      out.reason = "stop " + std::to_string(k + 1) + ": " + at_stop.back().reason;
      return out;
    }
  }
  PostureMeasurement at_check;
  if (spec.check_at_dock) {
    at_check = MeasureAt(final_posture);
    if (!at_check.valid) {
      out.reason = "check at the docking point: " + at_check.reason;
      return out;
    }
  }
  std::vector<MoveLinearisation> lin;
  lin.reserve(postures.size());
  for (std::size_t k = 1; k < postures.size(); ++k)
    lin.push_back(LineariseMove(world_, postures[k - 1], postures[k], moves[k - 1].length_m));
  if (move_to_dock) lin.push_back(LineariseMove(world_, postures.back(), dock, to_dock.length_m));

  // Propagate each component.
  struct Result {
    double weight, accept, accept_and_fail, log_fail;
  };
  std::vector<Result> results;
  double accept_bound = -1.0;
  const Gaussian3& nav = belief.components[belief.MostLikely()].gaussian;
  const SensorNoise& noise = world_.measurement.noise();
  for (std::size_t i = 0; i < belief.components.size(); ++i) {
    const auto& comp = belief.components[i];
    if (comp.weight <= 0.0) continue;
    Joint j = InitialJoint(comp.gaussian, nav, noise);
    Eigen::Matrix3d post = j.P;
    const bool record = i == belief.MostLikely();
    for (std::size_t k = 1; k < postures.size(); ++k) {
      MoveStage(lin[k - 1], &j);
      MeasureStage(at_stop[k - 1], spec.stops[k - 1].frames, &j, &post);
      if (record) out.stop_covariance.push_back(post);
    }
    if (move_to_dock) MoveStage(lin.back(), &j);
    if (spec.check_at_dock) MeasureStage(at_check, spec.dock_frames, &j, &post);
    const Eigen::Matrix<double, 6, 6> S6 = j.S.topLeftCorner<6, 6>();
    const Vec6 m6 = j.m.head<6>();
    const Eigen::Vector3d f_mean = f0 + JF6 * m6;
    const Eigen::Matrix3d f_cov = JF6 * S6 * JF6.transpose() + JFe * Qd * JFe.transpose();
    out.final_error.components.push_back({comp.weight, {f_mean, 0.5 * (f_cov + f_cov.transpose())}, comp.label});
    Result r{comp.weight, 1.0, 0.0, 0.0};
    if (!spec.check_at_dock) {
      r.log_fail = LogBoxFailure(f_mean, f_cov, -tol, tol);
      r.accept_and_fail = std::exp(r.log_fail);
    } else {
      // Joint of (estimated final y, true final y, true final theta).
      Eigen::Matrix<double, 3, 6> M;
      M.row(0) = JH.row(1);
      M.row(1) = JF6.row(1);
      M.row(2) = JF6.row(2);
      Eigen::Matrix3d N = Eigen::Matrix3d::Zero();
      N.row(1) = JFe.row(1);
      N.row(2) = JFe.row(2);
      const Eigen::Vector3d z_mean = M * m6 + Eigen::Vector3d(f0.y(), f0.y(), f0.z());
      Eigen::Matrix3d z_cov = M * S6 * M.transpose() + N * Qd * N.transpose();
      z_cov = 0.5 * (z_cov + z_cov.transpose());
      if (accept_bound < 0.0 && spec.check_sigmas > 0.0) {
        // The seed's rule: |estimated final y| + k sd <= tol, sd the estimate's current
        // cross-range std (its heading condition is not modelled: at the docking point
        // the heading std is a small fraction of the tolerance).
        const Eigen::RowVector3d dy = CrossRangeGradient(Inverse(final_posture));
        const double sd = std::sqrt(std::max(1e-18, (dy * post * dy.transpose())(0, 0)));
        accept_bound = tol.y() - spec.check_sigmas * sd;
        if (accept_bound <= 0.0) {
          out.reason = "the check at the docking point can never pass: " + std::to_string(spec.check_sigmas) +
                       " sigma of the cross range left after it is " + std::to_string(1e3 * spec.check_sigmas * sd) + " mm";
          return out;
        }
      }
      if (accept_bound < 0.0) {
        // The vehicle's own uncertainty of its final y given its estimate (its filter's
        // covariance), the rule FailureIfDockingNow applies in closed loop.
        const Eigen::Matrix<double, 6, 3> t = StateFromEstimateError(Inverse(final_posture));
        const Eigen::Matrix3d own = JF6 * t * post * t.transpose() * JF6.transpose() + JFe * Qd * JFe.transpose();
        const double var_c = own(1, 1);
        accept_bound = AcceptBound(tol.y(), std::sqrt(std::max(var_c, 1e-18)), spec.dock_risk > 0 ? spec.dock_risk : DockRisk());
        if (accept_bound <= 0.0) {
          out.reason = "the check at the docking point can never pass: the cross-range error left after it is " +
                       std::to_string(1e3 * std::sqrt(var_c)) + " mm (1 sigma)";
          return out;
        }
      }
      const double sd_hat = std::sqrt(z_cov(0, 0));
      r.accept = NormalInside(z_mean(0), sd_hat, accept_bound);
      const double inside = BoxProbability(z_mean, z_cov, Eigen::Vector3d(-accept_bound, -tol.y(), -tol.z()),
                                           Eigen::Vector3d(accept_bound, tol.y(), tol.z()));
      const double fail_x = NormalTwoSidedOutside(f_mean.x(), std::sqrt(f_cov(0, 0)), tol.x());
      r.accept_and_fail = std::max(0.0, r.accept - inside) + inside * fail_x;
    }
    results.push_back(r);
  }
  double accept = 0.0, accept_and_fail = 0.0, total = 0.0;
  for (const Result& r : results) {
    total += r.weight;
    accept += r.weight * r.accept;
    accept_and_fail += r.weight * r.accept_and_fail;
  }
  accept /= total;
  accept_and_fail /= total;
  out.accept_probability = accept;
  if (spec.check_at_dock) {
    if (accept < 1e-9) {
      out.reason = "the check at the docking point would almost never pass";
      return out;
    }
    out.failure = std::min(1.0, accept_and_fail / accept);
    const double retry = retry_base_s_ + 2.0 * spec.dock_frames / fps;
    time += (1.0 / accept - 1.0) * retry;
  } else {
    out.failure = std::min(1.0, accept_and_fail);
  }
  out.log_failure = std::log(std::max(out.failure, 1e-300));
  out.expected_time_s = time;
  out.final_error.Normalize();
  out.feasible = true;
  return out;
}

bool PlanPredictor::SigmaRuleAccepts(const Pose2& nav_VP, const Eigen::Matrix3d& P, double sigmas) const {
  const Scenario& sc = world_.scenario;
  const Eigen::RowVector3d dy = CrossRangeGradient(nav_VP);
  const double sd_y = std::sqrt(std::max(1e-12, (dy * P * dy.transpose())(0, 0)));
  const double sd_t = std::sqrt(std::max(0.0, P(2, 2)));
  const Eigen::Vector3d f_hat = FinalError(nav_VP, nav_VP.x);
  return std::abs(f_hat.y()) + sigmas * sd_y <= sc.tolerance.y_m &&
         std::abs(f_hat.z()) + sigmas * sd_t <= sc.tolerance.theta_rad;
}

double PlanPredictor::FailureIfDockingNow(const GaussianMixture& belief) const {
  const Scenario& sc = world_.scenario;
  const Pose2 nav_VP = Pose2::FromVector(belief.components[belief.MostLikely()].gaussian.mean);
  const Pose2 here = Inverse(nav_VP);
  const Eigen::Matrix<double, 3, 9> JF = DriveJacobian(here);
  const double drive = std::abs(nav_VP.x);
  const Eigen::Matrix3d Qd = ControlCovariance(sc.execution_noise, {drive, 0.0, 0.0}, drive);
  const Eigen::Vector3d tol = sc.tolerance.Vector();
  double fail = 0.0, total = 0.0;
  const Eigen::Matrix<double, 6, 3> t = StateFromEstimateError(nav_VP);
  for (const auto& comp : belief.components) {
    Eigen::Vector3d md = nav_VP.Vector() - comp.gaussian.mean;
    md.z() = WrapAngle(md.z());
    const Vec6 m6 = t * md;
    const Eigen::Matrix<double, 6, 6> S6 = t * comp.gaussian.covariance * t.transpose();
    // Where the vehicle truly ends: its true offset from `here` drives in with it.
    const Eigen::Vector3d f_nom = FinalError(nav_VP, drive);
    const Eigen::Vector3d mean = f_nom + JF.leftCols<6>() * m6;
    const Eigen::Matrix3d cov = JF.leftCols<6>() * S6 * JF.leftCols<6>().transpose() +
                                JF.rightCols<3>() * Qd * JF.rightCols<3>().transpose();
    fail += comp.weight * BoxFailure(mean, 0.5 * (cov + cov.transpose()), -tol, tol);
    total += comp.weight;
  }
  return fail / total;
}

}  // namespace palletdock::planner
