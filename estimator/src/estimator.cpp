#include "palletdock/estimator/estimator.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>
#include <tuple>

#include "palletdock/estimator/consistency.h"
#include "palletdock/model/se2.h"

namespace palletdock::estimator {

namespace {


void ValidateFinite(double v, const std::string& field) {
  if (!std::isfinite(v)) throw ValidationError(field, "not finite (" + FormatNumber(v) + ")");
}

Eigen::Matrix3d Symmetric(const Eigen::Matrix3d& m) { return 0.5 * (m + m.transpose()); }

// log(sum(exp(v))).
double LogSumExp(const std::vector<double>& v) {
  double m = -std::numeric_limits<double>::infinity();
  for (const double x : v) m = std::max(m, x);
  if (!std::isfinite(m)) return m;
  double s = 0.0;
  for (const double x : v) s += std::exp(x - m);
  return m + std::log(s);
}

// The hypotheses' own log-probabilities (softmax of their log-likelihoods, or uniform),
// and last that of "none of them" when `none` (the observation's none_log_likelihood)
// is given, normalised with them.
std::vector<double> HypothesisLogProbabilities(const Observation& o, bool use_likelihood,
                                               std::optional<double> none) {
  std::vector<double> lp(o.hypotheses.size());
  for (std::size_t j = 0; j < lp.size(); ++j) lp[j] = use_likelihood ? o.hypotheses[j].log_likelihood : 0.0;
  if (none) lp.push_back(*none);
  const double lse = LogSumExp(lp);
  for (double& v : lp) v -= lse;
  return lp;
}

// At a restart: each hypothesis's log-probability plus its log-density under the track
// with the std multiplied by `inflation` and the hypothesis's own covariance added
// (unchanged when inflation is 0).
std::vector<double> WeighedByTrack(const Observation& o, std::vector<double> log_q, const Gaussian3& track,
                                   double inflation) {
  if (inflation <= 0.0) return log_q;
  const double k2 = inflation * inflation;
  for (std::size_t j = 0; j < o.hypotheses.size(); ++j) {
    const Gaussian3 g{track.mean, Symmetric(k2 * track.covariance + o.hypotheses[j].covariance)};
    log_q[j] += g.LogDensity(o.hypotheses[j].X_VP.Vector());
  }
  return log_q;
}

// Whether "none of them" (log_p_none, normalised with the hypotheses' log_p) outweighs
// every hypothesis as a restart from `track` would weigh them (WeighedByTrack with
// `inflation`): its probability times clutter_density, as the update weighs the missed
// child, against each hypothesis's probability times its density under the inflated
// track. With inflation 0 (the restart ignores the track) the probabilities alone.
bool NoneOutweighsRestart(const Observation& o, const std::vector<double>& log_p, double log_p_none,
                          double clutter_density, const Gaussian3& track, double inflation) {
  if (!std::isfinite(log_p_none)) return false;
  if (inflation <= 0.0) return log_p_none > *std::max_element(log_p.begin(), log_p.end());
  const std::vector<double> weighed = WeighedByTrack(o, log_p, track, inflation);
  return log_p_none + std::log(clutter_density) >= *std::max_element(weighed.begin(), weighed.end());
}

// The point of the pallet frame (pallet coordinates) about which a reading's heading
// error turns it: where the reading's position is uncorrelated with its heading. For a
// block read alone it is that block's front, 0.35 m from the origin.
// A centre further than kMaxCentreM from the origin is no point of the pallet's front
// (0.4 m to either side): such a covariance (a heading known far better than the
// position it is tied to) is fused as the direct measurement, c = 0.
constexpr double kMaxCentreM = 1.0;
Eigen::Vector2d CentreOfRotation(const Eigen::Vector3d& z, const Eigen::Matrix3d& P) {
  // Cov(p + R(theta) c, theta) = P_p,theta + R(theta) S c var(theta) = 0, S = [[0,-1],[1,0]],
  // S^-1 = -S.
  Eigen::Matrix2d S;
  S << 0.0, -1.0, 1.0, 0.0;
  const Eigen::Vector2d c = S * Rotation2(-z.z()) * P.block<2, 1>(0, 2) / P(2, 2);
  return c.allFinite() && c.norm() <= kMaxCentreM ? c : Eigen::Vector2d::Zero();
}

// A reading z (pose at the origin, covariance P from its fit at z's heading) restated
// at heading theta_l: the reading is Gaussian in its pose at its centre of rotation c,
// z_c = (p + R(theta) c, theta); the filter's measurement function there,
// g(x) = (x_p + R(x_theta) c, x_theta), linearised at heading theta_l with Jacobian
// H, turns into the direct measurement z' = x_l + H^-1 (z_c - g(x_l)) with error
// M e, M = H^-1 J (J: g's Jacobian at z). Returns z' and M; theta_l = z's heading gives
// z and I.
std::pair<Eigen::Vector3d, Eigen::Matrix3d> Relinearised(const Eigen::Vector3d& z, const Eigen::Vector2d& c,
                                                          double theta_l) {
  Eigen::Matrix2d S;
  S << 0.0, -1.0, 1.0, 0.0;
  const Eigen::Matrix2d Ro = Rotation2(z.z()), Rl = Rotation2(theta_l);
  const double dtheta = WrapAngle(z.z() - theta_l);
  Eigen::Vector3d zl = z;
  zl.head<2>() += (Ro - Rl) * c - Rl * S * c * dtheta;
  Eigen::Matrix3d M = Eigen::Matrix3d::Identity();
  M.block<2, 1>(0, 2) = (Ro - Rl) * S * c;
  return {zl, M};
}

void ValidateObservation(const Observation& o, double belief_time_s) {
  ValidateFinite(o.time_s, "observation.time_s");
  if (o.time_s < belief_time_s)
    throw ValidationError("observation.time_s", FormatNumber(o.time_s) + " is earlier than the belief's time " +
                                                    FormatNumber(belief_time_s) + " (negative time step)");
  if (o.status == ObservationStatus::kOk && o.hypotheses.empty())
    throw ValidationError("observation.hypotheses", "empty although the status is ok");
  if (!o.HasPose()) return;
  if (o.none_log_likelihood) ValidateFinite(*o.none_log_likelihood, "observation.none_log_likelihood");
  for (std::size_t j = 0; j < o.hypotheses.size(); ++j) {
    const PoseHypothesis& h = o.hypotheses[j];
    const std::string f = "observation.hypotheses[" + std::to_string(j) + "]";
    ValidateFinite(h.X_VP.x, f + ".X_VP.x");
    ValidateFinite(h.X_VP.y, f + ".X_VP.y");
    ValidateFinite(h.X_VP.theta, f + ".X_VP.theta");
    ValidateFinite(h.log_likelihood, f + ".log_likelihood");
    ValidateCovariance(h.covariance, f + ".covariance");
    if (h.calibration_sensitivity && !h.calibration_sensitivity->allFinite())
      throw ValidationError(f + ".calibration_sensitivity", "has a non-finite value");
    if (h.size_sensitivity && !h.size_sensitivity->allFinite())
      throw ValidationError(f + ".size_sensitivity", "has a non-finite value");
    if (h.posture_covariance) ValidateCovariance(*h.posture_covariance, f + ".posture_covariance", /*semidefinite_ok=*/true);
    if (h.anchor_covariance) ValidateCovariance(*h.anchor_covariance, f + ".anchor_covariance");
    // A history is its hypotheses' labels joined by '|' (ChildLabel): a label holding
    // '|', or two hypotheses of one frame with one label, would make two histories one.
    if (h.label.find('|') != std::string::npos)
      throw ValidationError(f + ".label", "'" + h.label + "' holds '|', the history separator");
    const std::string child = ChildLabel("", h.label, j);
    for (std::size_t i = 0; i < j; ++i)
      if (ChildLabel("", o.hypotheses[i].label, i) == child)
        throw ValidationError(f + ".label", "'" + child + "' is also hypotheses[" + std::to_string(i) +
                                                "]'s: every hypothesis of a frame needs its own label");
  }
}

}  // namespace

const char* ToString(SystematicNoise t) {
  switch (t) {
    case SystematicNoise::kIgnore: return "ignore";
    case SystematicNoise::kWhite: return "white";
    case SystematicNoise::kConsider: return "consider";
  }
  return "unknown";
}

const char* ToString(UpdateSummary::Outcome o) {
  switch (o) {
    case UpdateSummary::Outcome::kUpdated: return "updated";
    case UpdateSummary::Outcome::kInitialised: return "initialised";
    case UpdateSummary::Outcome::kPredictOnly: return "predict_only";
    case UpdateSummary::Outcome::kAllGated: return "all_gated";
    case UpdateSummary::Outcome::kReinitialised: return "reinitialised";
  }
  return "unknown";
}

bool EstimatorOptions::IsValid(std::string* error) const {
  std::ostringstream os;
  std::string reduction_error;
  if (!(gate_probability > 0.0 && gate_probability < 1.0))
    os << "gate_probability: must be in (0, 1) (" << gate_probability << ")";
  else if (!reduction.IsValid(&reduction_error))
    os << reduction_error;
  else if (!(std::isfinite(clutter_probability) && clutter_probability >= 0.0 && clutter_probability < 1.0))
    os << "clutter_probability: must be in [0, 1) (" << clutter_probability << ")";
  else if (!(std::isfinite(clutter_density) && clutter_density > 0.0))
    os << "clutter_density: must be finite and > 0 (" << clutter_density << ")";
  else if (anchored_iterations < 0 || anchored_iterations > 20)
    os << "anchored_iterations: must be in [0, 20] (" << anchored_iterations << ")";
  else if (max_consecutive_misses < 1)
    os << "max_consecutive_misses: must be >= 1 (" << max_consecutive_misses << ")";
  else if (reinitialise_after_gated < 0)
    os << "reinitialise_after_gated: must be >= 0 (" << reinitialise_after_gated << ")";
  else if (!(std::isfinite(reinitialise_prior_inflation) && reinitialise_prior_inflation >= 0.0))
    os << "reinitialise_prior_inflation: must be finite and >= 0 (" << reinitialise_prior_inflation << ")";
  else if (!(std::isfinite(lost_prior_inflation) && lost_prior_inflation >= 0.0))
    os << "lost_prior_inflation: must be finite and >= 0 (" << lost_prior_inflation << ")";
  else if (reinitialise_after_contradicted < 0)
    os << "reinitialise_after_contradicted: must be >= 0 (" << reinitialise_after_contradicted << ")";
  else if (!(std::isfinite(contradiction_nats) && contradiction_nats > 0.0))
    os << "contradiction_nats: must be finite and > 0 (" << contradiction_nats << ")";
  else if (!(std::isfinite(contradiction_prior_inflation) && contradiction_prior_inflation >= 0.0))
    os << "contradiction_prior_inflation: must be finite and >= 0 (" << contradiction_prior_inflation << ")";
  else if (!(contradiction_max_offset_m > 0.0))
    os << "contradiction_max_offset_m: must be > 0 (" << contradiction_max_offset_m << ")";
  else if (systematic != SystematicNoise::kIgnore && systematic != SystematicNoise::kWhite &&
           systematic != SystematicNoise::kConsider)
    os << "systematic: unknown treatment (" << static_cast<int>(systematic) << ")";
  else
    for (int i = 0; i < 3; ++i)
      if (!(std::isfinite(process_noise_per_s(i)) && process_noise_per_s(i) >= 0.0)) {
        os << "process_noise_per_s[" << i << "]: must be finite and >= 0 (" << process_noise_per_s(i) << ")";
        break;
      }
  if (os.str().empty()) return true;
  if (error != nullptr) *error = os.str();
  return false;
}

void EstimatorOptions::Validate() const {
  std::string error;
  if (IsValid(&error)) return;
  const auto colon = error.find(": ");
  throw ValidationError("estimator_options." + error.substr(0, colon), error.substr(colon + 2));
}

std::string ChildLabel(const std::string& parent, const std::string& hypothesis, std::size_t index) {
  std::string h = hypothesis;
  if (h.empty()) h.append("h").append(std::to_string(index));
  if (parent.empty()) return h;
  std::string out = parent;
  out.append("|").append(h);
  return out;
}

Estimator::Estimator(const EstimatorOptions& options, const std::optional<Gaussian3>& prior,
                     const MeasurementModel* model, double time_s)
    : options_(options), model_(model) {
  options_.Validate();
  ValidateFinite(time_s, "time_s");
  if (options_.systematic != SystematicNoise::kIgnore && model_ == nullptr)
    throw ValidationError("estimator_options.systematic",
                          std::string("treatment '") + ToString(options_.systematic) + "' needs a measurement model");
  if (model_ != nullptr && model_->noise().calibration_error) {
    const SensorNoise& n = model_->noise();
    consider_variance_.head<4>() << n.baseline_sigma_m * n.baseline_sigma_m, n.tilt_sigma_rad * n.tilt_sigma_rad,
        n.focal_sigma_px * n.focal_sigma_px, n.yaw_sigma_rad * n.yaw_sigma_rad;
  }
  if (model_ != nullptr && options_.systematic == SystematicNoise::kConsider)
    consider_variance_.tail<kSizeParameters>().setConstant(model_->pallet().wear_sigma_m * model_->pallet().wear_sigma_m);
  gate_d2_ = ChiSquareQuantile(options_.gate_probability, 3.0);
  state_.belief.time_s = time_s;
  if (prior) {
    prior->Validate("prior");
    state_.belief.mixture.components.push_back({1.0, *prior, "prior"});
    state_.cross.push_back(ConsiderCross::Zero());
    state_.belief.roi = *prior;
  }
}

namespace {
// The symmetric square root of a positive semi-definite matrix, and its inverse.
Eigen::Matrix3d SqrtPsd(const Eigen::Matrix3d& a, bool inverse) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(Symmetric(a));
  Eigen::Vector3d d = es.eigenvalues().cwiseMax(1e-300).cwiseSqrt();
  if (inverse) d = d.cwiseInverse();
  return es.eigenvectors() * d.asDiagonal() * es.eigenvectors().transpose();
}
}  // namespace

const Eigen::Matrix3d& Estimator::PostureB(const Observation& o, State* s) const {
  if (!s->posture_b) {
    s->posture_b = Eigen::Matrix3d::Zero();
    if (!o.hypotheses.empty()) {
      const PoseHypothesis& h = o.hypotheses.front();
      s->posture_b_at = {h.X_VP.Vector(), CentreOfRotation(h.X_VP.Vector(), h.covariance)};
    }
    if (!o.hypotheses.empty() && o.hypotheses.front().posture_covariance) {
      // The producer's own split (perception's: its edges' common part).
      s->posture_b = *o.hypotheses.front().posture_covariance;
    } else if (model_ != nullptr && !o.hypotheses.empty()) {
      // The model's split of its own one-frame covariance R_m into the common part B_m,
      // carried onto the hypothesis's R in whitened coordinates:
      // B = R^1/2 M R^1/2, M = R_m^-1/2 B_m R_m^-1/2 (eigenvalues in [0, edge_pose_share]),
      // so that R - B >= (1 - edge_pose_share) R stays positive definite and B = B_m
      // when perception reports the model's covariance.
      const PoseHypothesis& h = o.hypotheses.front();
      const MeasurementPrediction p = model_->Predict(h.X_VP, /*max_columns_per_block=*/16);
      if (p.valid && !p.per_posture.isZero()) {
        const Eigen::Matrix3d Wm = SqrtPsd(p.random, /*inverse=*/true);
        const Eigen::Matrix3d M = Symmetric(Wm * p.per_posture * Wm);
        const Eigen::Matrix3d Rh = SqrtPsd(OwnCovariance(h, Sensitivity(h)), /*inverse=*/false);
        s->posture_b = Symmetric(Rh * M * Rh);
      }
    }
  }
  return *s->posture_b;
}

Eigen::Matrix3d Estimator::FrameCovariance(const Eigen::Matrix3d& R, const Eigen::Matrix3d& B) {
  if (B.isZero()) return R;
  // B plus the positive part of R - B: R where it holds the common part, more where the
  // hypothesis reports less than the model says every frame at the posture shares.
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(Symmetric(R - B));
  const Eigen::Matrix3d rest =
      es.eigenvectors() * es.eigenvalues().cwiseMax(1e-6 * es.eigenvalues().cwiseAbs().maxCoeff()).asDiagonal() *
      es.eigenvectors().transpose();
  return Symmetric(B + rest);
}

Estimator::Sensitivities Estimator::Sensitivity(const PoseHypothesis& h) const {
  Sensitivities S = Sensitivities::Zero();
  if (options_.systematic != SystematicNoise::kIgnore && !consider_variance_.head<4>().isZero())
    S.leftCols<4>() = h.calibration_sensitivity ? *h.calibration_sensitivity : model_->CalibrationSensitivity(h.X_VP);
  // Block sizes only as consider parameters (their variances are zero otherwise).
  if (h.size_sensitivity && !consider_variance_.tail<kSizeParameters>().isZero())
    S.rightCols<kSizeParameters>() = *h.size_sensitivity;
  return S;
}

namespace {
// Whether history `label` ("a|b|c") is history `key` or one that extends it.
bool ExtendsHistory(const std::string& label, const std::string& key) {
  return label.compare(0, key.size(), key) == 0 && (label.size() == key.size() || label[key.size()] == '|');
}
}  // namespace

const Estimator::PostureSensitivityEntry* Estimator::PostureSensitivity(const std::string& label, const State& s) {
  const PostureSensitivityEntry* found = nullptr;
  std::size_t longest = 0;
  for (const auto& [key, e] : s.posture_s)
    if (key.size() >= longest && ExtendsHistory(label, key)) found = &e, longest = key.size();
  return found;
}

Eigen::Matrix3d Estimator::OwnCovariance(const PoseHypothesis& h, const Sensitivities& S) const {
  const auto S_s = S.rightCols<kSizeParameters>();
  if (S_s.isZero()) return h.covariance;
  // R - S_s Sigma_s S_s^T is positive semi-definite for a linear fit (the MAP
  // estimate's error is its noise part plus its prior part); its eigenvalues are kept
  // above 1e-6 of R's largest against the rounding of a non-linear one.
  const Eigen::Matrix3d shared = S_s * consider_variance_.tail<kSizeParameters>().asDiagonal() * S_s.transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(Symmetric(h.covariance - shared));
  const double floor = 1e-6 * Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(h.covariance).eigenvalues().maxCoeff();
  return Symmetric(es.eigenvectors() * es.eigenvalues().cwiseMax(floor).asDiagonal() * es.eigenvectors().transpose());
}

void Estimator::Predict(const Control& u, const Eigen::Matrix3d& Q_u, double dt_s, const Eigen::Matrix3d& Q_w) {
  ValidateFinite(u.tx_m, "control.tx_m");
  ValidateFinite(u.ty_m, "control.ty_m");
  ValidateFinite(u.phi_rad, "control.phi_rad");
  ValidateCovariance(Q_u, "Q_u", /*semidefinite_ok=*/true);
  ValidateCovariance(Q_w, "Q_w", /*semidefinite_ok=*/true);
  ValidateFinite(dt_s, "dt_s");
  if (dt_s < 0.0) throw ValidationError("dt_s", "negative time step (" + FormatNumber(dt_s) + ")");

  State next = state_;
  const Eigen::Matrix3d q_w = Q_w + Eigen::Matrix3d(options_.process_noise_per_s.asDiagonal()) * dt_s;
  const bool moved = u.tx_m != 0.0 || u.ty_m != 0.0 || u.phi_rad != 0.0 || !Q_u.isZero();
  for (std::size_t i = 0; i < next.belief.mixture.components.size(); ++i) {
    Gaussian3& g = next.belief.mixture.components[i].gaussian;
    const Eigen::Matrix3d F = MotionJacobianState(g.mean, u);
    const Eigen::Matrix3d G = MotionJacobianControl(g.mean, u);
    g.mean = MoveRelativePose(g.mean, u);
    g.covariance = Symmetric(F * g.covariance * F.transpose() + G * Q_u * G.transpose() + q_w);
    next.cross[i] = F * next.cross[i];
    // A move ends the posture: the next frames' common error is a new, independent one.
    if (moved) next.cross[i].rightCols<3>().setZero();
  }
  if (moved) next.posture_b.reset(), next.posture_s.clear();
  if (moved && next.gated_streak > 0) next.gated_streak_moved = true;
  if (moved && next.contradicted_streak > 0) next.contradicted_streak_moved = true;
  next.belief.time_s += dt_s;
  if (!next.belief.mixture.components.empty()) next.belief.roi = next.belief.mixture.MomentMatched();
  state_ = std::move(next);
}

void Estimator::Miss(const std::string& why, State* s) const {
  ++s->misses;
  if (s->misses >= options_.max_consecutive_misses && !s->belief.lost) {
    s->belief.lost = true;
    s->belief.lost_reason = std::to_string(s->misses) + " consecutive frames without an update (last: " + why + ")";
  }
}

void Estimator::Initialise(const Observation& o, const std::vector<double>& log_p, State* s) const {
  // Normalised in the log domain: at a restart the hypotheses' log-densities under the
  // track can all lie hundreds of nats down, where exp() underflows to 0.
  const double lse = LogSumExp(std::vector<double>(log_p.begin(), log_p.begin() + static_cast<std::ptrdiff_t>(
                                                                                       o.hypotheses.size())));
  GaussianMixture mixture;
  std::vector<ConsiderCross> cross;
  for (std::size_t j = 0; j < o.hypotheses.size(); ++j) {
    const PoseHypothesis& h = o.hypotheses[j];
    const Eigen::Vector3d z = h.X_VP.Vector();
    const Sensitivities S = Sensitivity(h);
    const Sensitivities S_sigma = S * consider_variance_.asDiagonal();
    // x = z - S c - b - v: P = R + S Sigma_c S^T, P_xc = -S Sigma_c (kWhite: the first,
    // no cross), P_xb = -B (b the posture's common error, B its part of R).
    const Eigen::Matrix3d B = PostureB(o, s);
    Gaussian3 g{z, Symmetric(FrameCovariance(OwnCovariance(h, S), B) + S_sigma * S.transpose())};
    const double w = std::isfinite(lse) ? std::exp(log_p[j] - lse) : 1.0;  // none finite: alike
    mixture.components.push_back({w, g, ChildLabel("", h.label, j)});
    s->posture_s.emplace_back(mixture.components.back().label,
                              PostureSensitivityEntry{S, {z, CentreOfRotation(z, h.covariance)}});
    ConsiderCross cr = ConsiderCross::Zero();
    if (options_.systematic == SystematicNoise::kConsider) cr.leftCols<kConsiderParameters>() = -S_sigma;
    cr.rightCols<3>() = -B;
    cross.push_back(cr);
  }
  mixture.Normalize();
  ReduceMixture(options_.reduction, &mixture, &cross);
  s->belief.mixture = std::move(mixture);
  s->cross = std::move(cross);
  s->belief.lost = false;
  s->belief.lost_reason.clear();
  s->misses = 0;
  s->gated_streak = 0;
  s->gated_streak_moved = false;
  s->contradicted_streak = 0;
  s->contradicted_streak_moved = false;
}

UpdateSummary Estimator::Update(const Observation& o) {
  ValidateObservation(o, state_.belief.time_s);
  State next = state_;
  next.belief.sequence = o.sequence;
  next.belief.time_s = o.time_s;
  UpdateSummary summary;

  if (!o.HasPose()) {
    summary.outcome = UpdateSummary::Outcome::kPredictOnly;
    summary.message = std::string("no pose: ") + ToString(o.status) + (o.message.empty() ? "" : " (" + o.message + ")");
    if (initialised()) Miss(ToString(o.status), &next);
    state_ = std::move(next);
    return summary;
  }

  // "None of the hypotheses true" from the observation itself, or from the fixed
  // clutter probability.
  const bool none_model = options_.use_none_likelihood && o.none_log_likelihood.has_value() &&
                          options_.use_hypothesis_likelihood;
  std::vector<double> log_p = HypothesisLogProbabilities(o, options_.use_hypothesis_likelihood,
                                                         none_model ? o.none_log_likelihood : std::nullopt);
  const double log_p_none = none_model ? log_p.back() : -std::numeric_limits<double>::infinity();
  if (none_model) log_p.pop_back();
  const bool none_likelier = none_model && log_p_none > *std::max_element(log_p.begin(), log_p.end());
  // A lost track restarts from the observation unless "none of them" outweighs every
  // hypothesis there: a frame that sees no block (its readings a load's faces) must not
  // restart the track on a false reading; it is one more miss.
  if (initialised() && next.belief.lost && options_.reinitialise_when_lost && none_model &&
      NoneOutweighsRestart(o, log_p, log_p_none, options_.clutter_density, next.belief.mixture.MomentMatched(),
                           options_.lost_prior_inflation)) {
    summary.outcome = UpdateSummary::Outcome::kPredictOnly;
    summary.message = "track lost; not restarted: no block seen is likelier than every hypothesis";
    Miss(summary.message, &next);
    state_ = std::move(next);
    return summary;
  }
  if (!initialised() || (next.belief.lost && options_.reinitialise_when_lost)) {
    // A lost track still says where the pallet can be: its covariance has grown with
    // the motion over the misses (lost_prior_inflation; 0: the observation alone).
    std::vector<double> log_q = HypothesisLogProbabilities(o, options_.use_hypothesis_likelihood, std::nullopt);
    if (initialised())
      log_q = WeighedByTrack(o, log_q, next.belief.mixture.MomentMatched(), options_.lost_prior_inflation);
    Initialise(o, log_q, &next);
    summary.outcome = UpdateSummary::Outcome::kInitialised;
    summary.children = static_cast<int>(o.hypotheses.size());
    summary.message = "initialised from " + std::to_string(o.hypotheses.size()) + " hypotheses";
    next.belief.roi = next.belief.mixture.MomentMatched();
    state_ = std::move(next);
    return summary;
  }

  const double log_2pi = std::log(2.0 * std::numbers::pi);
  const bool missed_child = none_model || options_.clutter_probability > 0.0;
  const double log_clutter =
      none_model ? log_p_none + std::log(options_.clutter_density)
                 : (options_.clutter_probability > 0.0
                        ? std::log(options_.clutter_probability * options_.clutter_density)
                        : 0.0);
  const double log_detect = none_model ? 0.0 : std::log1p(-options_.clutter_probability);
  std::vector<MixtureComponent> children;
  std::vector<ConsiderCross> child_cross;
  std::vector<double> log_w;
  double smallest_d2 = std::numeric_limits<double>::infinity();
  const bool consider = options_.systematic == SystematicNoise::kConsider;
  // The calibration sensitivity is linearised at each hypothesis's pose, which lies
  // within the measurement error of the truth, rather than at a component's
  // prediction, which at the first update may be off by the prior's spread; S varies
  // with the posture enough (theta) for that to matter (docs/estimator.md).
  std::vector<Sensitivities> sensitivity;
  std::vector<Eigen::Matrix3d> own;
  std::vector<Eigen::Vector2d> centre;
  for (const PoseHypothesis& h : o.hypotheses) {
    sensitivity.push_back(Sensitivity(h));
    own.push_back(OwnCovariance(h, sensitivity.back()));
    centre.push_back(CentreOfRotation(h.X_VP.Vector(), h.covariance));
  }
  std::vector<std::pair<std::string, PostureSensitivityEntry>> new_posture_s;
  const Eigen::Matrix3d B = PostureB(o, &next);
  const auto& parents = next.belief.mixture.components;
  std::vector<bool> accepted(o.hypotheses.size(), false);  // by some component
  for (std::size_t i = 0; i < parents.size(); ++i) {
    const MixtureComponent& parent = parents[i];
    const Eigen::Vector3d& m = parent.gaussian.mean;
    const Eigen::Matrix3d& P = parent.gaussian.covariance;
    const ConsiderCross& C = next.cross[i];
    const double log_w_parent = std::log(parent.weight);
    const PostureSensitivityEntry* posture_S = PostureSensitivity(parent.label, next);
    for (std::size_t j = 0; j < o.hypotheses.size(); ++j) {
      const PoseHypothesis& h = o.hypotheses[j];
      const Sensitivities& S_h = posture_S != nullptr ? posture_S->S : sensitivity[j];
      const Sensitivities C_c = C.leftCols<kConsiderParameters>();
      // The reading restated at heading theta_l (anchored_update): z' = x + M (S c + b + v);
      // M = I and z' = z without it.
      Eigen::Vector3d z, nu;
      Eigen::Matrix3d Mj, P_xz, S_inn;
      Sensitivities S;
      ConsiderCross P_zc;
      std::optional<Eigen::LLT<Eigen::Matrix3d>> llt;
      const auto linearise = [&](double theta_l) {
        // The common error b and the consider sensitivity are those of the posture's
        // readings that fixed them, as those readings' fits linearised them: restated
        // through those readings, so that every frame at the posture sees the same b.
        z = h.X_VP.Vector();
        Mj.setIdentity();
        Eigen::Matrix3d M_b = Mj, M_s = Mj;
        if (options_.anchored_update) {
          std::tie(z, Mj) = Relinearised(z, centre[j], theta_l);
          M_b = Relinearised(next.posture_b_at.pose, next.posture_b_at.centre, theta_l).second;
          M_s = posture_S != nullptr ? Relinearised(posture_S->at.pose, posture_S->at.centre, theta_l).second : Mj;
        }
        S = M_s * S_h;
        const Sensitivities S_sigma = S * consider_variance_.asDiagonal();
        const Eigen::Matrix3d C_b = C.rightCols<3>() * M_b.transpose();
        // Cov(x, z) and Cov(z): z = x + S c + b + v, b the posture's common error (its
        // covariance B is part of the hypothesis's R; its cross with x is C_b).
        P_xz = P + C_b;
        S_inn = P + FrameCovariance(Mj * own[j] * Mj.transpose(), M_b * B * M_b.transpose()) + C_b + C_b.transpose();
        if (consider) {
          P_xz += C_c * S.transpose();
          S_inn += C_c * S.transpose() + S * C_c.transpose() + S_sigma * S.transpose();
        } else if (options_.systematic == SystematicNoise::kWhite) {
          S_inn += S_sigma * S.transpose();
        }
        // Second order in the component's heading (the measurement function's
        // curvature, d2g/dtheta2 = -R(theta) c; a second-order EKF's terms): E[g(x)] =
        // g(m) - R c P_tt / 2, and Cov(g(x)) gains (R c)(R c)^T P_tt^2 / 2. Both lie in
        // the position rows, which H^-1 leaves as they are.
        if (options_.anchored_update) {
          const Eigen::Vector2d rc = Rotation2(theta_l) * centre[j];
          z.head<2>() += 0.5 * P(2, 2) * rc;
          S_inn.topLeftCorner<2, 2>() += 0.5 * P(2, 2) * P(2, 2) * rc * rc.transpose();
        }
        S_inn = Symmetric(S_inn);
        // Cov(z, [c b])^T = [C_c + S Sigma_c, C_b + M B]: what the update takes from the
        // cross-covariance.
        P_zc.leftCols<kConsiderParameters>() = C_c + S_sigma;
        P_zc.rightCols<3>() = C.rightCols<3>() + M_b * B;
        nu = z - m;
        nu.z() = WrapAngle(nu.z());
        llt.emplace(S_inn);
        assert(llt->info() == Eigen::Success);  // P and R are positive definite
      };
      // Iterated: each pass re-linearises at the heading the last one updated to (the
      // iterated EKF's Gauss-Newton steps on prior and reading).
      linearise(m.z());
      for (int it = 0; options_.anchored_update && it < options_.anchored_iterations; ++it) {
        const Eigen::Matrix3d K = llt->solve(P_xz.transpose()).transpose();
        const Eigen::Vector3d x = m + K * nu;
        linearise(WrapAngle(x.z()));
      }
      const double d2 = nu.dot(llt->solve(nu));
      smallest_d2 = std::min(smallest_d2, d2);
      if (!(d2 <= gate_d2_)) {
        ++summary.gated;
        continue;
      }
      accepted[j] = true;
      // The weight scores the pose against the prediction with the covariance of what the
      // hypothesis's log-likelihood left unscored (its first block alone), where given:
      // the fit's covariance in its place, their difference added where it is positive.
      double d2_w = d2, log_det = 2.0 * llt->matrixL().toDenseMatrix().diagonal().array().log().sum();
      if (options_.anchor_scoring && h.anchor_covariance) {
        const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(
            Symmetric(Mj * (*h.anchor_covariance - h.covariance) * Mj.transpose()));
        const Eigen::Matrix3d extra =
            es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).asDiagonal() * es.eigenvectors().transpose();
        const Eigen::LLT<Eigen::Matrix3d> llt_w(Symmetric(S_inn + extra));
        d2_w = nu.dot(llt_w.solve(nu));
        log_det = 2.0 * llt_w.matrixL().toDenseMatrix().diagonal().array().log().sum();
      }
      const Eigen::Matrix3d K = llt->solve(P_xz.transpose()).transpose();  // P_xz S^-1
      MixtureComponent child;
      child.gaussian.mean = m + K * nu;
      child.gaussian.mean.z() = WrapAngle(child.gaussian.mean.z());
      // General form, valid for any gain: P - K P_xz^T - P_xz K^T + K S K^T.
      child.gaussian.covariance =
          Symmetric(P - K * P_xz.transpose() - P_xz * K.transpose() + K * S_inn * K.transpose());
      child.label = ChildLabel(parent.label, h.label, j);
      if (posture_S == nullptr)
        new_posture_s.emplace_back(child.label, PostureSensitivityEntry{S_h, {h.X_VP.Vector(), centre[j]}});
      children.push_back(std::move(child));
      ConsiderCross child_c = C - K * P_zc;
      if (!consider) child_c.leftCols<kConsiderParameters>().setZero();
      child_cross.push_back(child_c);
      log_w.push_back(log_w_parent + log_detect - 0.5 * (d2_w + log_det + 3.0 * log_2pi) + log_p[j]);
    }
    if (missed_child) {
      children.push_back({0.0, parent.gaussian, parent.label + "|-"});
      child_cross.push_back(C);
      log_w.push_back(log_w_parent + log_clutter);
    }
  }

  // Every hypothesis gated out by every component (and no clutter child): a miss.
  if (summary.gated == static_cast<int>(parents.size() * o.hypotheses.size())) {
    summary.outcome = UpdateSummary::Outcome::kAllGated;
    summary.message = "every hypothesis (" + std::to_string(o.hypotheses.size()) + ") gated out (smallest d2 " +
                      FormatNumber(smallest_d2) + " > gate " + FormatNumber(gate_d2_) + ")";
    // A frame that sees no block (its "none" outweighs every hypothesis as the restart
    // would weigh them) is no evidence against the track.
    if (o.status == ObservationStatus::kOk &&
        !(none_model && NoneOutweighsRestart(o, log_p, log_p_none, options_.clutter_density,
                                             next.belief.mixture.MomentMatched(),
                                             options_.reinitialise_prior_inflation)))
      ++next.gated_streak;
    if (options_.reinitialise_after_gated > 0 && next.gated_streak >= options_.reinitialise_after_gated &&
        next.gated_streak_moved) {
      const int streak = next.gated_streak;
      // Where the track was still says where the pallet can be: each hypothesis is
      // weighed by its density under the track's moment-matched Gaussian with the
      // covariance inflated (several sigma off is what the restart is for; a reading
      // a block spacing away from a track of millimetres is not).
      Initialise(o, WeighedByTrack(o, log_p, next.belief.mixture.MomentMatched(), options_.reinitialise_prior_inflation),
                 &next);
      summary.outcome = UpdateSummary::Outcome::kReinitialised;
      summary.children = static_cast<int>(o.hypotheses.size());
      summary.message += "; " + std::to_string(streak) + " observations in a row: reinitialised from " +
                         std::to_string(o.hypotheses.size()) + " hypotheses";
      next.belief.roi = next.belief.mixture.MomentMatched();
      state_ = std::move(next);
      return summary;
    }
    Miss(summary.message, &next);
    state_ = std::move(next);
    return summary;
  }

  // The track contradicted: its likeliest reading gated out, the ones it accepts far less likely.
  {
    std::size_t best = 0;
    double best_accepted = -std::numeric_limits<double>::infinity();
    for (std::size_t j = 0; j < o.hypotheses.size(); ++j) {
      if (o.hypotheses[j].log_likelihood > o.hypotheses[best].log_likelihood) best = j;
      if (accepted[j]) best_accepted = std::max(best_accepted, o.hypotheses[j].log_likelihood);
    }
    // A frame whose "none of them" is likelier than its best reading (no block seen)
    // contradicts nothing, as it counts toward no gated streak either.
    bool contradicted = o.status == ObservationStatus::kOk && !none_likelier && !accepted[best] &&
                        best_accepted < o.hypotheses[best].log_likelihood - options_.contradiction_nats;
    // ... and within the gate of the track with its std multiplied by
    // contradiction_prior_inflation, and within contradiction_max_offset_m of its mean: a
    // reading a block spacing away is no contradiction.
    const Gaussian3 track = next.belief.mixture.MomentMatched();
    const double k2 = options_.contradiction_prior_inflation * options_.contradiction_prior_inflation;
    if (contradicted) {
      const Gaussian3 g{track.mean, Symmetric(k2 * track.covariance + o.hypotheses[best].covariance)};
      contradicted = g.Mahalanobis2(o.hypotheses[best].X_VP.Vector()) <= gate_d2_ &&
                     (o.hypotheses[best].X_VP.Vector().head<2>() - track.mean.head<2>()).norm() <=
                         options_.contradiction_max_offset_m;
    }
    if (contradicted) {
      ++next.contradicted_streak;
    } else {
      next.contradicted_streak = 0;
      next.contradicted_streak_moved = false;
    }
    if (contradicted && options_.reinitialise_after_contradicted > 0 &&
        next.contradicted_streak >= options_.reinitialise_after_contradicted && next.contradicted_streak_moved) {
      const int streak = next.contradicted_streak;
      const std::string best_label = o.hypotheses[best].label;
      const double margin = o.hypotheses[best].log_likelihood - best_accepted;
      Initialise(o,
                 WeighedByTrack(o, HypothesisLogProbabilities(o, options_.use_hypothesis_likelihood, std::nullopt),
                                track, options_.contradiction_prior_inflation),
                 &next);
      summary.outcome = UpdateSummary::Outcome::kReinitialised;
      summary.children = static_cast<int>(o.hypotheses.size());
      summary.message = "the likeliest reading (" + best_label + ") gated out, the accepted ones " +
                        FormatNumber(margin) + " nats less likely; " + std::to_string(streak) +
                        " observations in a row: reinitialised from " + std::to_string(o.hypotheses.size()) +
                        " hypotheses";
      next.belief.roi = next.belief.mixture.MomentMatched();
      state_ = std::move(next);
      return summary;
    }
  }

  const double lse = LogSumExp(log_w);
  GaussianMixture mixture;
  for (std::size_t k = 0; k < children.size(); ++k) {
    children[k].weight = std::exp(log_w[k] - lse);
    mixture.components.push_back(std::move(children[k]));
  }
  summary.children = static_cast<int>(mixture.components.size());
  const ReductionSummary reduced = ReduceMixture(options_.reduction, &mixture, &child_cross);
  summary.pruned = reduced.pruned;
  summary.merged = reduced.merged;
  summary.outcome = UpdateSummary::Outcome::kUpdated;
  summary.message = std::to_string(summary.children) + " children, " + std::to_string(summary.gated) + " gated, " +
                    std::to_string(summary.pruned) + " pruned, " + std::to_string(summary.merged) + " merged";
  next.belief.mixture = std::move(mixture);
  next.cross = std::move(child_cross);
  // The posture's sensitivities of the histories that survived.
  for (auto& e : new_posture_s) next.posture_s.push_back(std::move(e));
  std::erase_if(next.posture_s, [&](const auto& e) {
    return std::none_of(next.belief.mixture.components.begin(), next.belief.mixture.components.end(),
                        [&](const MixtureComponent& c) { return ExtendsHistory(c.label, e.first); });
  });
  next.belief.roi = next.belief.mixture.MomentMatched();
  next.misses = 0;
  next.gated_streak = 0;
  next.gated_streak_moved = false;
  next.belief.lost = false;
  next.belief.lost_reason.clear();
  state_ = std::move(next);
  return summary;
}

}  // namespace palletdock::estimator
