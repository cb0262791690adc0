#include "palletdock/estimator/consistency.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <numbers>
#include <sstream>

#include "palletdock/model/motion.h"
#include "palletdock/model/se2.h"

namespace palletdock::estimator {

namespace {


// Regularised lower incomplete gamma P(a, x), a > 0, x >= 0 (Numerical Recipes 6.2).
double RegularisedGammaP(double a, double x) {
  if (x <= 0.0) return 0.0;
  const double log_prefactor = -x + a * std::log(x) - std::lgamma(a);
  if (x < a + 1.0) {
    double ap = a, term = 1.0 / a, sum = term;
    for (int n = 0; n < 100000; ++n) {
      ap += 1.0;
      term *= x / ap;
      sum += term;
      if (std::abs(term) < std::abs(sum) * 1e-17) break;
    }
    return sum * std::exp(log_prefactor);
  }
  // Continued fraction for Q(a, x), modified Lentz.
  const double tiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / tiny, d = 1.0 / b, h = d;
  for (int i = 1; i < 100000; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < tiny) d = tiny;
    c = b + an / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double delta = d * c;
    h *= delta;
    if (std::abs(delta - 1.0) < 1e-17) break;
  }
  return 1.0 - std::exp(log_prefactor) * h;
}

double ChiSquarePdf(double x, double k) {
  if (x <= 0.0) return 0.0;
  return std::exp((0.5 * k - 1.0) * std::log(x) - 0.5 * x - 0.5 * k * std::log(2.0) - std::lgamma(0.5 * k));
}

// A sample of N(0, cov) for a symmetric positive semi-definite cov.
Eigen::Vector3d SampleGaussian(const Eigen::Matrix3d& cov, std::mt19937_64& rng) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  std::normal_distribution<double> n01;
  const Eigen::Vector3d n(n01(rng), n01(rng), n01(rng));
  return es.eigenvectors() * (es.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal() * n);
}

double Nees(const Eigen::Vector3d& truth, const Gaussian3& g) {
  Eigen::Vector3d e = truth - g.mean;
  e.z() = WrapAngle(e.z());
  return e.dot(g.covariance.ldlt().solve(e));
}

}  // namespace

double ChiSquareCdf(double x, double dof) {
  if (!(dof > 0.0) || !std::isfinite(dof)) throw ValidationError("dof", "must be finite and > 0 (" + FormatNumber(dof) + ")");
  if (std::isnan(x)) throw ValidationError("x", "not a number");
  if (x == std::numeric_limits<double>::infinity()) return 1.0;
  return RegularisedGammaP(0.5 * dof, 0.5 * x);
}

double NormalQuantile(double p) {
  if (!(p > 0.0 && p < 1.0)) throw ValidationError("p", "must be in (0, 1) (" + FormatNumber(p) + ")");
  static const double a[] = {-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02,
                             1.383577518672690e+02,  -3.066479806614716e+01, 2.506628277459239e+00};
  static const double b[] = {-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
                             6.680131188771972e+01, -1.328068155288572e+01};
  static const double c[] = {-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
                             -2.549732539343734e+00, 4.374664141464968e+00,  2.938163982698783e+00};
  static const double d[] = {7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
                             3.754408661907416e+00};
  const double p_low = 0.02425;
  double x;
  if (p < p_low || p > 1.0 - p_low) {
    const double q = std::sqrt(-2.0 * std::log(p < p_low ? p : 1.0 - p));
    x = (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
        ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0);
    if (p > 1.0 - p_low) x = -x;
  } else {
    const double q = p - 0.5, r = q * q;
    x = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
        (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0);
  }
  // One Halley step on Phi(x) - p.
  const double e = 0.5 * std::erfc(-x / std::numbers::sqrt2) - p;
  const double u = e * std::sqrt(2.0 * std::numbers::pi) * std::exp(0.5 * x * x);
  return x - u / (1.0 + 0.5 * x * u);
}

double ChiSquareQuantileWilsonHilferty(double p, double dof) {
  if (!(dof > 0.0) || !std::isfinite(dof)) throw ValidationError("dof", "must be finite and > 0 (" + FormatNumber(dof) + ")");
  const double z = NormalQuantile(p);
  const double s = 2.0 / (9.0 * dof);
  const double t = 1.0 - s + z * std::sqrt(s);
  return dof * std::max(t, 0.0) * t * t;
}

double ChiSquareQuantile(double p, double dof) {
  if (!(p > 0.0 && p < 1.0)) throw ValidationError("p", "must be in (0, 1) (" + FormatNumber(p) + ")");
  if (!(dof > 0.0) || !std::isfinite(dof)) throw ValidationError("dof", "must be finite and > 0 (" + FormatNumber(dof) + ")");
  // Bracket [lo, hi] with CDF(lo) <= p <= CDF(hi), then Newton steps kept inside it.
  double lo = 0.0, hi = std::max(dof, 1.0);
  while (ChiSquareCdf(hi, dof) < p) lo = hi, hi *= 2.0;
  double x = ChiSquareQuantileWilsonHilferty(p, dof);
  if (!(x > lo && x < hi)) x = 0.5 * (lo + hi);
  for (int it = 0; it < 200; ++it) {
    const double f = ChiSquareCdf(x, dof) - p;
    if (f == 0.0) return x;
    if (f < 0.0) lo = x; else hi = x;
    const double pdf = ChiSquarePdf(x, dof);
    double next = pdf > 0.0 ? x - f / pdf : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (std::abs(next - x) <= 1e-15 * x || hi - lo <= 1e-15 * hi) return next;
    x = next;
  }
  return x;
}

std::array<double, 2> MeanChiSquareBand(double probability, double dof, int samples) {
  if (!(probability > 0.0 && probability < 1.0))
    throw ValidationError("probability", "must be in (0, 1) (" + FormatNumber(probability) + ")");
  if (samples < 1) throw ValidationError("samples", "must be >= 1 (" + std::to_string(samples) + ")");
  const double n = samples;
  return {ChiSquareQuantile(0.5 * (1.0 - probability), n * dof) / n,
          ChiSquareQuantile(0.5 * (1.0 + probability), n * dof) / n};
}

ModelObservationSource::ModelObservationSource(const MeasurementModel& model, const Options& options)
    : model_(model), options_(options) {
  if (!(options_.decoy_probability >= 0.0 && options_.decoy_probability <= 1.0))
    throw ValidationError("model_source.decoy_probability",
                          "must be in [0, 1] (" + FormatNumber(options_.decoy_probability) + ")");
  if (!std::isfinite(options_.decoy_shift_m))
    throw ValidationError("model_source.decoy_shift_m", "not finite (" + FormatNumber(options_.decoy_shift_m) + ")");
  if (!std::isfinite(options_.decoy_log_likelihood_gap))
    throw ValidationError("model_source.decoy_log_likelihood_gap",
                          "not finite (" + FormatNumber(options_.decoy_log_likelihood_gap) + ")");
}

void ModelObservationSource::BeginTrial(int /*trial*/, std::mt19937_64& rng) {
  const SensorNoise& n = model_.noise();
  std::normal_distribution<double> n01;
  calibration_error_.setZero();
  if (n.calibration_error)
    calibration_error_ << n.baseline_sigma_m * n01(rng), n.tilt_sigma_rad * n01(rng), n.focal_sigma_px * n01(rng),
        n.yaw_sigma_rad * n01(rng);
}

SourcedObservation ModelObservationSource::Observe(const FrameContext& frame, std::mt19937_64& rng) {
  SourcedObservation out;
  out.observation.sequence = frame.sequence;
  out.observation.time_s = frame.time_s;
  const MeasurementPrediction pred = model_.Predict(frame.true_X_VP);
  if (!pred.valid) {
    out.observation.status = ObservationStatus::kNoPalletInView;
    out.observation.message = pred.reason;
    return out;
  }
  if (frame.frame == 0) posture_error_ = SampleGaussian(pred.per_posture, rng);
  Eigen::Vector3d z = frame.true_X_VP.Vector() + posture_error_ + SampleGaussian(pred.random - pred.per_posture, rng);
  if (model_.noise().calibration_error) z += model_.CalibrationSensitivity(frame.true_X_VP) * calibration_error_;
  z.z() = WrapAngle(z.z());
  PoseHypothesis truth{Pose2::FromVector(z), pred.random, 0.0, "R-M-L", {0, 1, 2}};
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  out.observation.status = ObservationStatus::kOk;
  if (u01(rng) < options_.decoy_probability) {
    const double side = u01(rng) < 0.5 ? 1.0 : -1.0;
    PoseHypothesis decoy{Compose(truth.X_VP, Pose2{0.0, side * options_.decoy_shift_m, 0.0}), pred.random,
                         -options_.decoy_log_likelihood_gap, side > 0 ? "shifted+y" : "shifted-y", {}};
    const bool decoy_first = u01(rng) < 0.5;
    out.observation.status = ObservationStatus::kAmbiguous;
    out.observation.hypotheses = decoy_first ? std::vector<PoseHypothesis>{decoy, truth}
                                             : std::vector<PoseHypothesis>{truth, decoy};
    out.true_hypothesis = decoy_first ? 1 : 0;
  } else {
    out.observation.hypotheses = {truth};
    out.true_hypothesis = 0;
  }
  return out;
}

void ConsistencyOptions::Validate() const {
  auto fail = [](const std::string& f, const std::string& what) { throw ValidationError("consistency." + f, what); };
  if (trials < 1) fail("trials", "must be >= 1 (" + std::to_string(trials) + ")");
  if (steps < 1) fail("steps", "must be >= 1 (" + std::to_string(steps) + ")");
  if (frames_per_step < 1) fail("frames_per_step", "must be >= 1 (" + std::to_string(frames_per_step) + ")");
  if (!std::isfinite(final_distance_m)) fail("final_distance_m", "not finite (" + FormatNumber(final_distance_m) + ")");
  if (!(std::isfinite(frame_period_s) && frame_period_s >= 0.0))
    fail("frame_period_s", "must be finite and >= 0 (" + FormatNumber(frame_period_s) + ")");
  if (!(band_probability > 0.0 && band_probability < 1.0))
    fail("band_probability", "must be in (0, 1) (" + FormatNumber(band_probability) + ")");
  if (worst < 0) fail("worst", "must be >= 0 (" + std::to_string(worst) + ")");
}

SourcedMotion ModelMotionSource::Move(const Pose2& true_X_VP, const Control& u_cmd, std::mt19937_64& rng) {
  SourcedMotion m;
  const Control u_true =
      Control::FromVector(u_cmd.Vector() + SampleGaussian(ControlCovariance(scenario_.execution_noise, u_cmd), rng));
  m.true_X_VP = Pose2::FromVector(MoveRelativePose(true_X_VP.Vector(), u_true));
  m.odometry =
      Control::FromVector(u_true.Vector() + SampleGaussian(ControlCovariance(scenario_.odometry_noise, u_cmd), rng));
  m.odometry_covariance = ControlCovariance(scenario_.odometry_noise, m.odometry);
  m.duration_s = Eigen::Vector2d(u_cmd.tx_m, u_cmd.ty_m).norm() / scenario_.vehicle.speed_forward_mps +
                 scenario_.vehicle.stop_overhead_s;
  m.moved = true;
  return m;
}

namespace {
// Whether `label` ("a|b|c", as ChildLabel builds it) takes, at each step, one of the
// accepted labels of that step.
bool IsTrueHistory(const std::string& label, const std::vector<std::vector<std::string>>& accepted) {
  std::size_t start = 0;
  for (std::size_t k = 0; k < accepted.size(); ++k) {
    if (start > label.size()) return false;
    std::size_t end = k + 1 < accepted.size() ? label.find('|', start) : label.size();
    if (end == std::string::npos) return false;
    const std::string token = label.substr(start, end - start);
    if (std::find(accepted[k].begin(), accepted[k].end(), token) == accepted[k].end()) return false;
    start = end + 1;
  }
  return start == label.size() + 1;
}
}  // namespace

ConsistencyReport RunConsistency(const Scenario& scenario, const EstimatorOptions& estimator_options,
                                 const ConsistencyOptions& options, ObservationSource& source) {
  ModelMotionSource motion(scenario);
  return RunConsistency(scenario, estimator_options, options, source, motion);
}

ConsistencyReport RunConsistency(const Scenario& scenario, const EstimatorOptions& estimator_options,
                                 const ConsistencyOptions& options, ObservationSource& source,
                                 MotionSource& motion) {
  options.Validate();
  scenario.Validate();
  estimator_options.Validate();
  const MeasurementModel model = scenario.MakeMeasurementModel();
  const Gaussian3 prior = scenario.initial.Prior();
  const Eigen::LLT<Eigen::Matrix3d> prior_llt(prior.covariance);
  const double final_distance = options.final_distance_m >= 0.0 ? options.final_distance_m : scenario.docking_distance_m;
  const double start_distance = prior.mean.head<2>().norm();

  const int K = options.steps;
  std::vector<double> nees_top(K, 0.0), nees_mix(K, 0.0), distance(K, 0.0), top(K, 0.0), nees_true(K, 0.0);
  std::vector<int> n_true(K, 0);
  std::vector<Eigen::Vector3d> sq_err(K, Eigen::Vector3d::Zero()), axes(K, Eigen::Vector3d::Zero());
  ConsistencyReport report;
  report.trials = options.trials;
  int true_top_end = 0;
  const double outlier_nees = ChiSquareQuantile(0.999, 3.0);  // 16.27
  std::vector<WorstStop> worst;
  const auto keep_worst = [&] {
    const std::size_t n_keep = std::min(worst.size(), static_cast<std::size_t>(options.worst));
    std::partial_sort(worst.begin(), worst.begin() + static_cast<std::ptrdiff_t>(n_keep), worst.end(),
                      [](const WorstStop& a, const WorstStop& b) { return a.nees > b.nees; });
    worst.resize(n_keep);
  };

  for (int t = 0; t < options.trials; ++t) {
    std::mt19937_64 rng(options.seed + static_cast<std::uint64_t>(t));
    source.BeginTrial(t, rng);
    std::normal_distribution<double> n01;
    Eigen::Vector3d truth = prior.mean;
    if (options.truth == ConsistencyOptions::Truth::kGaussianPrior) {
      truth += prior_llt.matrixL() * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
    } else {
      std::uniform_real_distribution<double> u11(-1.0, 1.0);
      for (int i = 0; i < 3; ++i) truth(i) += scenario.initial.half_range(i) * u11(rng);
    }
    truth.z() = WrapAngle(truth.z());
    motion.BeginTrial(t, Pose2::FromVector(truth), rng);
    Estimator estimator(estimator_options, prior, &model, 0.0);
    // The accepted labels of each step of the true association history.
    std::vector<std::vector<std::string>> true_history{{"prior"}};
    std::uint64_t sequence = 0;
    for (int k = 0; k < K; ++k) {
      if (k > 0) {
        // Command: toward the posture at distance d_k in front of the estimated pallet,
        // heading along its axis.
        const auto& best = estimator.belief().mixture.components[estimator.belief().mixture.MostLikely()];
        const Eigen::Vector3d est = best.gaussian.mean;
        const double d_k = start_distance + (final_distance - start_distance) * k / std::max(1, K - 1);
        const Control u_cmd{est.x() - d_k * std::cos(est.z()), est.y() - d_k * std::sin(est.z()), est.z()};
        const SourcedMotion m = motion.Move(Pose2::FromVector(truth), u_cmd, rng);
        if (m.moved) {
          truth = m.true_X_VP.Vector();
          estimator.Predict(m.odometry, m.odometry_covariance, m.duration_s);
        }
      }
      for (int f = 0; f < options.frames_per_step; ++f) {
        if (f > 0) estimator.Predict(Control{}, Eigen::Matrix3d::Zero(), options.frame_period_s);
        FrameContext ctx{t, k, f, sequence++, estimator.belief().time_s, Pose2::FromVector(truth), &estimator.belief()};
        SourcedObservation so = source.Observe(ctx, rng);
        so.observation.sequence = ctx.sequence;
        so.observation.time_s = ctx.time_s;
        const UpdateSummary s = estimator.Update(so.observation);
        if (!so.observation.HasPose()) continue;
        std::vector<int> true_set = so.true_hypotheses;
        if (true_set.empty() && so.true_hypothesis >= 0) true_set.push_back(so.true_hypothesis);
        std::vector<std::string> labels;
        for (const int i : true_set)
          if (i >= 0 && i < static_cast<int>(so.observation.hypotheses.size()))
            labels.push_back(ChildLabel("", so.observation.hypotheses[static_cast<std::size_t>(i)].label,
                                        static_cast<std::size_t>(i)));
        // A "missed" child ("-", the prediction kept) associates nothing: true whether or
        // not the frame offered the true hypothesis.
        labels.push_back("-");
        if (s.outcome == UpdateSummary::Outcome::kReinitialised) ++report.reinitialisations;
        if (s.outcome == UpdateSummary::Outcome::kInitialised || s.outcome == UpdateSummary::Outcome::kReinitialised)
          true_history = {labels};
        else if (s.outcome == UpdateSummary::Outcome::kUpdated)
          true_history.push_back(labels);
      }
      const GaussianMixture& mixture = estimator.belief().mixture;
      const MixtureComponent& best = mixture.components[mixture.MostLikely()];
      const double nees = Nees(truth, best.gaussian);
      nees_top[k] += nees;
      nees_mix[k] += Nees(truth, mixture.MomentMatched());
      Eigen::Vector3d e = truth - best.gaussian.mean;
      e.z() = WrapAngle(e.z());
      sq_err[k] += e.cwiseAbs2();
      axes[k] += e.cwiseAbs2().cwiseQuotient(best.gaussian.covariance.diagonal());
      distance[k] += truth.head<2>().norm();
      const bool true_top = IsTrueHistory(best.label, true_history);
      top[k] += true_top ? 1.0 : 0.0;
      worst.push_back({t, options.seed + static_cast<std::uint64_t>(t), k, truth.head<2>().norm(), nees, e,
                       best.gaussian.covariance.diagonal().cwiseSqrt(), best.label, true_top});
      if (worst.size() > 2 * static_cast<std::size_t>(options.worst) + 64) keep_worst();
      if (true_top) {
        nees_true[k] += nees;
        ++n_true[k];
      }
      if (k == K - 1) {
        true_top_end += true_top ? 1 : 0;
        TrialEnd end{t, options.seed + static_cast<std::uint64_t>(t), truth.head<2>().norm(), nees, best.weight,
                     true_top, 0.0, static_cast<int>(mixture.components.size()), best.label};
        for (const MixtureComponent& c : mixture.components)
          if (IsTrueHistory(c.label, true_history)) end.true_weight += c.weight;
        report.trial_ends.push_back(std::move(end));
        report.lost_trials += estimator.belief().lost ? 1 : 0;
        if (nees > outlier_nees) {
          ++report.final_outlier_trials;
        } else {
          report.final_nees_mean_without_outliers += nees;
        }
      }
    }
  }

  const double n = options.trials;
  const std::array<double, 2> band = MeanChiSquareBand(options.band_probability, 3.0, options.trials);
  int in_band = 0, steps_with_true = 0;
  Eigen::Vector3d total_sq = Eigen::Vector3d::Zero();
  for (int k = 0; k < K; ++k) {
    StepStatistics s;
    s.step = k;
    s.samples = options.trials;
    s.distance_m = distance[k] / n;
    s.nees_top = nees_top[k] / n;
    s.nees_mixture = nees_mix[k] / n;
    s.band = band;
    s.in_band = s.nees_top >= band[0] && s.nees_top <= band[1];
    s.true_association_top_rate = top[k] / n;
    s.rms = (sq_err[k] / n).cwiseSqrt();
    s.nees_axes = axes[k] / n;
    s.true_association_samples = n_true[k];
    s.nees_top_true_association = n_true[k] > 0 ? nees_true[k] / n_true[k] : 0.0;
    if (n_true[k] > 0) {
      report.nees_true_association_mean += s.nees_top_true_association;
      ++steps_with_true;
    }
    in_band += s.in_band ? 1 : 0;
    report.nees_mean += s.nees_top / K;
    report.nees_mixture_mean += s.nees_mixture / K;
    total_sq += sq_err[k];
    report.steps.push_back(s);
  }
  if (steps_with_true > 0) report.nees_true_association_mean /= steps_with_true;
  if (report.final_outlier_trials < options.trials)
    report.final_nees_mean_without_outliers /= options.trials - report.final_outlier_trials;
  report.nees_band = band;
  report.fraction_in_band = static_cast<double>(in_band) / K;
  report.true_association_top_rate = true_top_end / n;
  report.rms = (total_sq / (n * K)).cwiseSqrt();
  keep_worst();
  report.worst = std::move(worst);
  return report;
}

std::string ConsistencyReportToJson(const ConsistencyReport& r) {
  const auto vec = [](const Eigen::Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); };
  nlohmann::json j;
  j["trials"] = r.trials;
  j["nees_mean"] = r.nees_mean;
  j["nees_mixture_mean"] = r.nees_mixture_mean;
  j["nees_band"] = {r.nees_band[0], r.nees_band[1]};
  j["fraction_in_band"] = r.fraction_in_band;
  j["true_association_top_rate"] = r.true_association_top_rate;
  j["rms"] = vec(r.rms);
  j["lost_trials"] = r.lost_trials;
  j["reinitialisations"] = r.reinitialisations;
  j["nees_true_association_mean"] = r.nees_true_association_mean;
  j["final_outlier_trials"] = r.final_outlier_trials;
  j["final_nees_mean_without_outliers"] = r.final_nees_mean_without_outliers;
  j["steps"] = nlohmann::json::array();
  for (const StepStatistics& s : r.steps)
    j["steps"].push_back({{"step", s.step},
                          {"samples", s.samples},
                          {"distance_m", s.distance_m},
                          {"nees_top", s.nees_top},
                          {"nees_mixture", s.nees_mixture},
                          {"band", {s.band[0], s.band[1]}},
                          {"in_band", s.in_band},
                          {"true_association_top_rate", s.true_association_top_rate},
                          {"rms", vec(s.rms)},
                          {"nees_axes", vec(s.nees_axes)},
                          {"nees_top_true_association", s.nees_top_true_association},
                          {"true_association_samples", s.true_association_samples}});
  j["worst"] = nlohmann::json::array();
  for (const WorstStop& w : r.worst)
    j["worst"].push_back({{"trial", w.trial},
                          {"seed", w.seed},
                          {"step", w.step},
                          {"distance_m", w.distance_m},
                          {"nees", w.nees},
                          {"error", vec(w.error)},
                          {"std", vec(w.std)},
                          {"label", w.label},
                          {"true_association", w.true_association}});
  j["trial_ends"] = nlohmann::json::array();
  for (const TrialEnd& e : r.trial_ends)
    j["trial_ends"].push_back({{"trial", e.trial},
                               {"seed", e.seed},
                               {"distance_m", e.distance_m},
                               {"nees", e.nees},
                               {"top_weight", e.top_weight},
                               {"true_association", e.true_association},
                               {"true_weight", e.true_weight},
                               {"components", e.components},
                               {"label", e.label}});
  return j.dump(2);
}

}  // namespace palletdock::estimator
