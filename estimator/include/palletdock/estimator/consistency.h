/// @file
/// Consistency of the estimator, measured: Monte Carlo trials along random approaches
/// (truth sampled from the prior, the vehicle moved with sampled execution error,
/// odometry with its own noise into Predict, one observation per frame from a
/// pluggable source), reporting the normalised estimation error squared (NEES) per
/// step and overall against the two-sided chi-square band, the rate at which the true
/// association holds the top weight, and the RMS error. The source may sample from the
/// measurement model (ModelObservationSource, no rendering) or render frames and run
/// perception. Also: the chi-square distribution function and its quantile.
#pragma once

#include <array>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "palletdock/estimator/estimator.h"
#include "palletdock/model/belief.h"
#include "palletdock/model/measurement_model.h"
#include "palletdock/model/motion.h"
#include "palletdock/model/observation.h"
#include "palletdock/model/scenario.h"

namespace palletdock::estimator {

/// P(X <= x) for X ~ chi-square(dof): the regularised lower incomplete gamma
/// P(dof/2, x/2) (series below a+1, Lentz continued fraction above; ~1e-14 relative).
/// @throws ValidationError if dof <= 0 or x is not finite.
double ChiSquareCdf(double x, double dof);

/// The p-quantile of chi-square(dof): the x with ChiSquareCdf(x, dof) = p, by
/// safeguarded Newton iteration from the Wilson-Hilferty guess (to ~1e-12 relative).
/// @throws ValidationError if p is not in (0, 1) or dof <= 0.
double ChiSquareQuantile(double p, double dof);

/// The Wilson-Hilferty approximation of the same quantile:
/// dof (1 - 2/(9 dof) + z sqrt(2/(9 dof)))^3, z the standard normal p-quantile.
double ChiSquareQuantileWilsonHilferty(double p, double dof);

/// The standard normal p-quantile (Acklam's rational approximation, refined by one
/// Halley step; ~1e-15 relative).
double NormalQuantile(double p);

/// Two-sided `probability` band of the mean of `samples` independent chi-square(dof)
/// variables: [q((1-p)/2, n dof), q((1+p)/2, n dof)] / n.
std::array<double, 2> MeanChiSquareBand(double probability, double dof, int samples);

/// What the source is told about one frame.
struct FrameContext {
  int trial{0};
  int step{0};              ///< stop along the approach
  int frame{0};             ///< frame index at the stop
  std::uint64_t sequence{0};
  double time_s{0.0};
  Pose2 true_X_VP{};        ///< the truth (for a simulator, never for the filter)
  const Belief* belief{nullptr};  ///< the predicted belief (roi) before the update
};

/// One frame's observation and which hypothesis is the true association (-1: none).
struct SourcedObservation {
  Observation observation{};
  int true_hypothesis{-1};
  /// Every hypothesis that is a true association, when several are (e.g. the same
  /// blocks with and without a missed bevel); empty: just true_hypothesis. A component
  /// holds the true association when each step of its history is one of these.
  std::vector<int> true_hypotheses{};
};

class ObservationSource {
 public:
  virtual ~ObservationSource() = default;
  /// Called before each trial, e.g. to draw the trial's calibration error.
  virtual void BeginTrial(int trial, std::mt19937_64& rng) = 0;
  virtual SourcedObservation Observe(const FrameContext& frame, std::mt19937_64& rng) = 0;
};

/// Samples observations from the measurement model at the true pose, without
/// rendering: z = X + S(X) delta_c + b + v, b ~ N(0, Predict(X).per_posture) drawn at each
/// stop's first frame and kept for its others, v ~ N(0, random - per_posture) per frame,
/// delta_c ~ N(0, Sigma_c) drawn once per trial (zero if the model's noise has
/// calibration_error false); the hypothesis covariance reported is Predict(X).random.
/// With probability decoy_probability a frame also carries a wrong association: the
/// pose shifted by +-decoy_shift_m along the pallet's y axis (an outer block taken for
/// the middle one), log-likelihood lower by decoy_log_likelihood_gap; order shuffled.
class ModelObservationSource final : public ObservationSource {
 public:
  struct Options {
    double decoy_probability{0.5};
    double decoy_shift_m{0.35};
    double decoy_log_likelihood_gap{0.0};
  };
  /// `model` must outlive the source.
  ModelObservationSource(const MeasurementModel& model, const Options& options);
  void BeginTrial(int trial, std::mt19937_64& rng) override;
  SourcedObservation Observe(const FrameContext& frame, std::mt19937_64& rng) override;

 private:
  const MeasurementModel& model_;
  Options options_;
  Eigen::Vector4d calibration_error_{Eigen::Vector4d::Zero()};
  Eigen::Vector3d posture_error_{Eigen::Vector3d::Zero()};  ///< drawn at a stop's first frame
};

/// What happened to one commanded move along the approach.
struct SourcedMotion {
  bool moved{false};        ///< false: the command was refused; the truth and the filter stay
  std::string reason{};     ///< why it was refused
  Pose2 true_X_VP{};        ///< the truth after the move: the pallet in the new vehicle frame
  Control odometry{};       ///< what odometry reports, given to Predict
  Eigen::Matrix3d odometry_covariance{Eigen::Matrix3d::Zero()};  ///< its Q_u
  double duration_s{0.0};   ///< time the move took (the filter's dt)
};

/// Moves the vehicle along the approach: executes a command with execution error and
/// reports odometry. The default (ModelMotionSource) samples the scenario's Q_u; a
/// simulator can drive its own vehicle.
class MotionSource {
 public:
  virtual ~MotionSource() = default;
  /// Called before each trial with the trial's initial truth.
  virtual void BeginTrial(int trial, const Pose2& true_X_VP, std::mt19937_64& rng) = 0;
  /// Executes `command` (the target posture in the current vehicle frame as a Control,
  /// ControlTo of it) from the truth `true_X_VP`.
  virtual SourcedMotion Move(const Pose2& true_X_VP, const Control& command, std::mt19937_64& rng) = 0;
};

/// u_true = u_cmd + e, e ~ N(0, ControlCovariance(execution_noise, u_cmd)); the truth
/// moved by MoveRelativePose(truth, u_true); odometry u_true + w, w ~ N(0,
/// ControlCovariance(odometry_noise, u_cmd)), reported with ControlCovariance(odometry_noise,
/// odometry); duration |T| / speed_forward + stop_overhead.
class ModelMotionSource final : public MotionSource {
 public:
  /// `scenario` must outlive the source.
  explicit ModelMotionSource(const Scenario& scenario) : scenario_(scenario) {}
  void BeginTrial(int /*trial*/, const Pose2& /*true_X_VP*/, std::mt19937_64& /*rng*/) override {}
  SourcedMotion Move(const Pose2& true_X_VP, const Control& command, std::mt19937_64& rng) override;

 private:
  const Scenario& scenario_;
};

struct ConsistencyOptions {
  /// Where the true initial pose comes from: the scenario's own uniform distribution
  /// (InitialUncertainty: nominal +- half_range), or the Gaussian prior the estimator
  /// starts from (whose tails reach beyond the gate: about 1 trial in 1000 starts with
  /// every frame gated out, is lost and reinitialises from a frame).
  enum class Truth { kUniform, kGaussianPrior };
  Truth truth{Truth::kUniform};
  int trials{200};
  int steps{6};            ///< stops along the approach, the first at the start
  int frames_per_step{3};  ///< frames fused at each stop
  double final_distance_m{-1.0};  ///< distance of the last stop; < 0: scenario.docking_distance_m
  double frame_period_s{0.1};
  double band_probability{0.95};
  std::uint64_t seed{1};
  int worst{10};           ///< how many of the largest single NEES values to report (>= 0)
  /// @throws ValidationError naming the field.
  void Validate() const;
};

struct StepStatistics {
  int step{0};
  int samples{0};                ///< trials contributing
  double distance_m{0.0};        ///< mean true distance to the pallet at the stop
  double nees_top{0.0};          ///< mean NEES of the highest-weight component
  double nees_mixture{0.0};      ///< mean NEES of the moment-matched mixture
  std::array<double, 2> band{};  ///< band of the mean for 3 * samples dof
  bool in_band{false};           ///< nees_top inside the band
  double true_association_top_rate{0.0};
  Eigen::Vector3d rms{Eigen::Vector3d::Zero()};  ///< of the top component's error (m, m, rad)
  /// Per axis, the mean of e_i^2 / P_ii of the top component (each 1 when consistent):
  /// with the NEES, tells a wrong variance from a wrong correlation.
  Eigen::Vector3d nees_axes{Eigen::Vector3d::Zero()};
  /// Mean NEES of the top component over the trials whose top carries the true
  /// association history (separates a covariance error from an association error);
  /// 0 when there is none.
  double nees_top_true_association{0.0};
  int true_association_samples{0};
};

/// One stop of one trial, kept when its NEES is among the largest: where to look when
/// a mean NEES is out of its band (a few trials can carry most of it).
struct WorstStop {
  int trial{0};
  std::uint64_t seed{0};    ///< the trial's seed (options.seed + trial)
  int step{0};
  double distance_m{0.0};   ///< true distance to the pallet
  double nees{0.0};         ///< of the top component
  Eigen::Vector3d error{Eigen::Vector3d::Zero()};  ///< truth - top mean (m, m, rad)
  Eigen::Vector3d std{Eigen::Vector3d::Zero()};    ///< sqrt of the top component's P_ii
  std::string label{};      ///< the top component's association history
  bool true_association{false};
};

/// How one trial ended: its last stop's top component, and how much of the mixture's
/// weight the true association histories hold there (0 when none survived).
struct TrialEnd {
  int trial{0};
  std::uint64_t seed{0};
  double distance_m{0.0};   ///< true distance at the last stop
  double nees{0.0};         ///< of the top component
  double top_weight{0.0};
  bool true_association{false};  ///< the top component's history is a true one
  double true_weight{0.0};  ///< summed weight of the components with a true history
  int components{0};
  std::string label{};      ///< the top component's association history
};

struct ConsistencyReport {
  std::vector<StepStatistics> steps{};
  int trials{0};
  /// Mean over steps of the per-step mean NEES of the top component; every step mean
  /// is over `trials` NEES values, so the band is that of 3 * trials dof (conservative
  /// for the mean over correlated steps).
  double nees_mean{0.0};
  double nees_mixture_mean{0.0};
  std::array<double, 2> nees_band{};
  double fraction_in_band{0.0};            ///< of the steps
  double true_association_top_rate{0.0};   ///< of the trials, at the last step
  Eigen::Vector3d rms{Eigen::Vector3d::Zero()};  ///< over all steps and trials
  int lost_trials{0};                      ///< trials that ended with the track lost
  int reinitialisations{0};                ///< frames gated out again that restarted the track
  /// Trials whose top component's NEES at the last stop exceeds chi-square(3)'s 0.999
  /// quantile (16.27): gross failures (a wrong association held with a small
  /// covariance), which a mean NEES over a few hundred trials cannot tell from a
  /// covariance too small everywhere; and the mean NEES at the last stop of the others.
  int final_outlier_trials{0};
  double final_nees_mean_without_outliers{0.0};
  /// Mean over steps of StepStatistics::nees_top_true_association (steps with samples).
  double nees_true_association_mean{0.0};
  /// The options.worst largest NEES values over all stops and trials, largest first.
  std::vector<WorstStop> worst{};
  /// Every trial's end, in trial order.
  std::vector<TrialEnd> trial_ends{};
};

/// Runs options.trials seeded trials (trial t uses mt19937_64(seed + t)): the
/// truth X_VP drawn as options.truth says, the estimator started from
/// scenario.initial.Prior(); at each stop the estimator fuses
/// frames_per_step observations from `source`, the NEES of its top component and of its
/// moment-matched mixture are recorded, and the vehicle moves toward the posture in
/// front of the estimated pallet (distance decreasing linearly to final_distance_m,
/// heading along the pallet's axis), with an execution error ~ N(0,
/// ControlCovariance(execution_noise, u)) and an odometry reading with error ~ N(0,
/// ControlCovariance(odometry_noise, u)) given to Predict with that Q_u.
/// The true association history is "prior" followed by the label of each frame's true
/// hypothesis (any of true_hypotheses when given) or "-" (a "missed" child's: the
/// prediction kept, nothing associated); it holds the top at the end when the top
/// component's label is such a history.
/// @throws ValidationError if the options or the scenario are invalid.
ConsistencyReport RunConsistency(const Scenario& scenario, const EstimatorOptions& estimator_options,
                                 const ConsistencyOptions& options, ObservationSource& source);

/// The same with the vehicle moved by `motion` (the form above uses ModelMotionSource).
/// A refused move leaves the truth and the filter where they were.
ConsistencyReport RunConsistency(const Scenario& scenario, const EstimatorOptions& estimator_options,
                                 const ConsistencyOptions& options, ObservationSource& source,
                                 MotionSource& motion);

/// The report as JSON: `nees_mean`, `nees_mixture_mean`, `nees_band: [lo, hi]`,
/// `fraction_in_band`, `true_association_top_rate`, `rms: [x_m, y_m, theta_rad]`,
/// `trials`, `lost_trials`, and `steps[]` with the per-step fields of StepStatistics.
std::string ConsistencyReportToJson(const ConsistencyReport& report);

}  // namespace palletdock::estimator
