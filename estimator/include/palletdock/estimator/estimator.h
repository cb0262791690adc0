/// @file
/// The palletdock estimator (BRIEF section 6): an extended Kalman filter on the
/// relative posture x = X_VP = (x_m, y_m, theta_rad) of the pallet in the vehicle
/// frame, run as a Gaussian mixture with one component per surviving association
/// history. Predict uses the motion model of model/motion.h with the odometry's Q_u;
/// update uses each of an observation's pose hypotheses as a measurement of the pose at
/// the hypothesis's centre of rotation (EstimatorOptions::anchored_update; without it
/// the direct pose measurement z = x + v, H = I, theta innovation wrapped).
/// docs/estimator.md gives the equations.
///
/// Measurement noise. Perception reports, per hypothesis, the covariance of the
/// frame's random (pixel) noise. The calibration error of the camera (the model's
/// systematic term) is the same in every frame of a run, so it does not average out;
/// `EstimatorOptions::systematic` says how the filter treats it:
///  - kIgnore: R = hypothesis covariance. Overconfident whenever calibration matters.
///  - kWhite: R = hypothesis covariance + S Sigma_c S^T (the model's systematic term at
///    the component's predicted pose), as if it were independent between frames.
///    Consistent for a single frame; with k frames the filter divides the calibration
///    error by k and the NEES grows with k.
///  - kConsider (default): the four calibration parameters c ~ N(0, Sigma_c) are
///    consider parameters of a Schmidt-Kalman filter: z = x + S(x) c + v_random, the
///    filter keeps each component's cross-covariance P_xc, never updates c and so
///    models the calibration error as fully correlated across all frames of a run,
///    at one posture and across postures (with the posture-dependent sensitivity S).
///    The pose covariance then includes what the calibration error contributes, and
///    the NEES stays at its nominal value however many frames are fused.
/// kWhite and kConsider need the measurement model. S is the hypothesis's own
/// calibration_sensitivity when perception reports it (the sensitivity of the fit that
/// produced the pose), otherwise the model's CalibrationSensitivity at the pose.
///
/// A worn pallet's block sizes (PalletDescription::wear_sigma_m > 0) are consider
/// parameters the same way under kConsider: they are the same for every frame of the
/// pallet, and a hypothesis's size_sensitivity S_s says how they move its pose. Its
/// covariance R already holds their part S_s Sigma_s S_s^T (perception fits the sizes
/// with their priors), so the frame's own noise is R minus that part, and the filter
/// adds the sizes back as consider parameters. kIgnore and kWhite fuse R whole.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "palletdock/estimator/mixture_reduction.h"
#include "palletdock/model/belief.h"
#include "palletdock/model/gaussian.h"
#include "palletdock/model/measurement_model.h"
#include "palletdock/model/motion.h"
#include "palletdock/model/observation.h"

namespace palletdock::estimator {

enum class SystematicNoise { kIgnore, kWhite, kConsider };

/// "ignore", "white" or "consider".
const char* ToString(SystematicNoise treatment);

struct EstimatorOptions {
  /// Gate: a hypothesis is used by a component only if its squared Mahalanobis
  /// distance from the prediction is below the chi-square (3 dof) quantile of this.
  double gate_probability{0.999};
  ReductionOptions reduction{};
  /// Multiply each child's weight by the hypothesis's own probability, its
  /// log_likelihood normalised over the observation's hypotheses (softmax). false:
  /// every hypothesis of an observation is a priori equally likely.
  bool use_hypothesis_likelihood{true};
  /// Score a hypothesis's pose against a component's prediction with its
  /// anchor_covariance (the first block's alone) where the observation gives one: its
  /// log_likelihood scores the other blocks given that one already. false: with its
  /// covariance (every block counted again, rigidly). The update itself always fuses
  /// the pose with its covariance.
  bool anchor_scoring{true};
  /// Probability that an observation's hypotheses are all false (clutter, a reflection
  /// taken for the pallet). When > 0, each component also spawns a "missed" child
  /// (label suffix "|-") that keeps its prediction, weighted by clutter_probability *
  /// clutter_density against (1 - clutter_probability) * likelihood for the others.
  double clutter_probability{0.0};
  /// Density of a false pose measurement, 1/(m^2 rad): where false readings fall, not
  /// over the whole search region. With perception's "none" counting its anchor
  /// segment's placement once (PerceptionOptions::none_anchor_once), a false reading
  /// left unexplained is a load flush with a block's place read as that block: within
  /// about 0.04 m x 0.7 m x 0.08 rad of the true pose, some 3600; 1e4 measured best
  /// (docs/estimator.md).
  double clutter_density{1.0e4};
  /// When an observation reports none_log_likelihood (none of its hypotheses true: no
  /// block seen), the hypotheses' probabilities are normalised together with that
  /// alternative, and each component spawns a "missed" child (label suffix "|-") that
  /// keeps its prediction, weighted by the alternative's probability times
  /// clutter_density (in place of clutter_probability). An observation in which the
  /// alternative is likelier than every hypothesis does not count towards
  /// reinitialise_after_gated.
  bool use_none_likelihood{true};
  /// A lost track is flagged after this many consecutive frames that did not update
  /// (no pallet in view, or every hypothesis gated out).
  int max_consecutive_misses{5};
  /// When the track is lost, the next observation with a pose reinitialises from it.
  bool reinitialise_when_lost{true};
  /// ... each hypothesis weighed by its density under the lost track's moment-matched
  /// Gaussian with its std multiplied by this (and the hypothesis's own covariance
  /// added): a track lost after misses has grown with the motion since its last update
  /// and still says where the pallet can be, so that of two one-block readings a block
  /// spacing apart the one where the track is wins. 0: the observation's hypotheses
  /// alone.
  double lost_prior_inflation{1.0};
  /// Reinitialise from the observation when every hypothesis of this many consecutive
  /// unambiguous observations (status ok), taken at two postures at least (a move in
  /// between), was gated out: the track, not perception, is then the likelier to be
  /// wrong (a calibration error the linear sensitivity does not describe can carry it
  /// several sigma off, docs/estimator.md). A misreading of the scene repeats at one
  /// posture, so frames from one posture alone do not count. 0: never.
  int reinitialise_after_gated{2};
  /// At such a restart each hypothesis is also weighed by its density under the track's
  /// moment-matched Gaussian with its std multiplied by this (and the hypothesis's own
  /// covariance added): a track several sigma off is restarted where the frames are,
  /// but a reading a block spacing away from a track of millimetres (a block read as
  /// another, loads read as blocks) does not take it over. 0: the observation's
  /// hypotheses alone.
  double reinitialise_prior_inflation{10.0};
  /// An observation contradicts the track when its likeliest hypothesis (by
  /// log_likelihood) is gated out by every component while every hypothesis a component
  /// accepts is more than contradiction_nats less likely, and the observation's "none
  /// of them" (none_log_likelihood, when used) is not likelier than that hypothesis: a
  /// frame that sees no block contradicts nothing. After this many such
  /// observations in a row, taken at two postures at least, the track, not perception,
  /// is taken to be wrong: it restarts from the observation as after gated frames, each
  /// hypothesis weighed by its density under the track with the std multiplied by
  /// contradiction_prior_inflation (a track confidently on a wrong association is many
  /// of its own sigma off). 0: never.
  int reinitialise_after_contradicted{2};
  double contradiction_nats{5.0};
  double contradiction_prior_inflation{30.0};
  /// ... and a likeliest reading whose position lies further than this from the track's
  /// mean contradicts nothing, whatever the track's std: half the pallet's 0.35 m block
  /// spacing, so that a block read as its neighbour (what the mixture's association
  /// hypotheses are for) never restarts a track, which the inflated gate alone allows
  /// once the track's lateral std passes a few millimetres. +inf: no bound.
  double contradiction_max_offset_m{0.175};
  /// Fuse each hypothesis as a measurement of the pose at its centre of rotation (the
  /// point of the pallet about which its heading error turns it, where its position is
  /// uncorrelated with its heading: a lone block's front, 0.35 m from the origin),
  /// z_c = g(x) + e with g(x) = (x_p + R(x_theta) c, x_theta), linearised at each
  /// component's heading (iterated, anchored_iterations) and with g's second-order term
  /// in the component's heading variance (a second-order EKF). false: the direct
  /// measurement z = x + v of the origin, linearised by perception at the fit's heading.
  /// The two agree for a reading centred on the origin (every block read) and for one
  /// whose heading the component already knows. A lone far block's heading is 0.1-0.3
  /// rad uncertain; its fit's covariance, linearised at that heading, ties the origin's
  /// position to the heading along the wrong direction, and the origin's displacement
  /// is second order in the heading error (0.35 m d^2 / 2) where the direct update has
  /// none: docs/estimator.md.
  bool anchored_update{true};
  /// ... re-linearised this many times more, each at the heading the last pass updated
  /// the component to (iterated EKF); 0: at the component's predicted heading alone.
  int anchored_iterations{1};
  SystematicNoise systematic{SystematicNoise::kConsider};
  /// Extra process noise added per second of prediction, diagonal (m^2/s, m^2/s, rad^2/s).
  Eigen::Vector3d process_noise_per_s{Eigen::Vector3d::Zero()};

  /// Ceres style: false and a message naming the field and the value if invalid.
  bool IsValid(std::string* error) const;
  /// @throws ValidationError (field `estimator_options.<name>`) if invalid.
  void Validate() const;
};

/// What one Update did.
struct UpdateSummary {
  enum class Outcome {
    kUpdated,       ///< at least one hypothesis used
    kInitialised,   ///< the mixture was (re)initialised from the hypotheses
    kPredictOnly,   ///< no pose in the observation, or a lost track's frame that sees no block: the prediction stands
    kAllGated,      ///< every hypothesis was gated out by every component
    kReinitialised, ///< gated out or contradicted again (reinitialise_after_gated, reinitialise_after_contradicted): restarted from the hypotheses
  };
  Outcome outcome{Outcome::kPredictOnly};
  int children{0};  ///< components spawned (before reduction)
  int gated{0};     ///< (component, hypothesis) pairs rejected by the gate
  int pruned{0};
  int merged{0};
  std::string message{};
};

const char* ToString(UpdateSummary::Outcome outcome);

class Estimator {
 public:
  /// `prior`: the initial belief (e.g. scenario.initial.Prior()); nullopt: initialise
  /// from the first observation with a pose. `model` must outlive the estimator; it
  /// may be null only with SystematicNoise::kIgnore.
  /// @throws ValidationError if the options, the prior or the time are invalid, or
  /// the systematic treatment needs a model and none is given.
  Estimator(const EstimatorOptions& options, const std::optional<Gaussian3>& prior,
            const MeasurementModel* model = nullptr, double time_s = 0.0);

  /// Moves every component through the motion model with the odometry control `u`
  /// (vehicle frame at the start of the motion) and its covariance Q_u
  /// (ControlCovariance(scenario.odometry_noise, u, path_length)), adds Q_w and
  /// options.process_noise_per_s * dt_s, and advances the time by dt_s.
  /// @throws ValidationError (fields `control.*`, `Q_u`, `Q_w`, `dt_s`) if a number is not
  /// finite, a covariance is not symmetric positive semi-definite or dt_s < 0; the
  /// estimator is then unchanged.
  void Predict(const Control& u, const Eigen::Matrix3d& Q_u, double dt_s,
               const Eigen::Matrix3d& Q_w = Eigen::Matrix3d::Zero());

  /// Fuses one frame's observation (already predicted to its time).
  /// @throws ValidationError (fields `observation.*`) if its time is not finite or earlier
  /// than the belief's, status ok with no hypothesis, or a hypothesis has a non-finite
  /// pose or log-likelihood or a covariance that is not positive definite, or its
  /// none_log_likelihood is not finite; the estimator is then unchanged.
  UpdateSummary Update(const Observation& observation);

  const Belief& belief() const { return state_.belief; }
  bool initialised() const { return !state_.belief.mixture.components.empty(); }
  int consecutive_misses() const { return state_.misses; }
  /// Per component (same order as belief().mixture), the cross-covariance of the pose
  /// with the consider parameters: calibration (columns 0-3) and block sizes (4-12),
  /// zero unless SystematicNoise::kConsider, and the current posture's common
  /// measurement error (columns 13-15, MeasurementPrediction::per_posture; zero after a
  /// move).
  const std::vector<ConsiderCross>& consider_cross() const { return state_.cross; }
  const EstimatorOptions& options() const { return options_; }

 private:
  // Where a reading's fit linearised the origin's error it reports: the reading's pose
  // and its centre of rotation (anchored_update restates such an error at another
  // heading through them).
  struct LinearisedAt {
    Eigen::Vector3d pose{Eigen::Vector3d::Zero()};
    Eigen::Vector2d centre{Eigen::Vector2d::Zero()};
  };
  struct PostureSensitivityEntry {
    Eigen::Matrix<double, 3, kConsiderParameters> S{};
    LinearisedAt at{};
  };
  struct State {
    Belief belief{};
    std::vector<ConsiderCross> cross{};
    // The covariance of the current posture's common measurement error, fixed at the
    // posture's first frame (the same error for every frame there) and cleared by a move.
    std::optional<Eigen::Matrix3d> posture_b{};
    LinearisedAt posture_b_at{};  // the reading posture_b was fixed at
    // The consider sensitivity of each association history at the current posture: the
    // hypothesis's that updated it first there, keyed by the child's label; its later
    // children at the posture take it over. Cleared by a move.
    std::vector<std::pair<std::string, PostureSensitivityEntry>> posture_s{};
    int misses{0};
    int gated_streak{0};         // consecutive ok observations gated out entirely
    bool gated_streak_moved{false};  // a move happened within the streak
    int contradicted_streak{0};      // consecutive observations contradicting the track
    bool contradicted_streak_moved{false};
  };
  // Components from an observation's hypotheses alone.
  void Initialise(const Observation& observation, const std::vector<double>& log_p, State* s) const;
  void Miss(const std::string& why, State* s) const;
  using Sensitivities = Eigen::Matrix<double, 3, kConsiderParameters>;
  // d(pose)/d(consider parameters) of a hypothesis: calibration, then block sizes.
  Sensitivities Sensitivity(const PoseHypothesis& h) const;
  // The consider sensitivity that a component with history `label` took at the
  // current posture (State::posture_s: the entry whose key is `label` or a history it
  // extends), or null at the posture's first update of that history. The calibration
  // and the blocks are the same for every frame at a posture; perception's sensitivity
  // differs a little from frame to frame and from one assignment to another (its fitted
  // pose, the blocks it used), and a filter given those differences as exact reads the
  // calibration out of them and shrinks its covariance below the calibration's part
  // (docs/estimator.md).
  static const PostureSensitivityEntry* PostureSensitivity(const std::string& label, const State& s);
  // The hypothesis's covariance less what the consider parameters it reports already
  // put into it (its block sizes' part, under kConsider).
  Eigen::Matrix3d OwnCovariance(const PoseHypothesis& h, const Sensitivities& S) const;
  // The covariance of the error common to the frames at one posture: the model's
  // per-posture part (MeasurementPrediction::per_posture) at the posture's first frame's
  // best hypothesis, kept in `s` until the next move.
  const Eigen::Matrix3d& PostureB(const Observation& o, State* s) const;
  // The covariance a frame's hypothesis is fused with: B plus the positive part of R - B.
  static Eigen::Matrix3d FrameCovariance(const Eigen::Matrix3d& R, const Eigen::Matrix3d& B);

  EstimatorOptions options_;
  const MeasurementModel* model_{nullptr};
  // Variances of the consider parameters: calibration, then block sizes.
  Eigen::Matrix<double, kConsiderParameters, 1> consider_variance_{Eigen::Matrix<double, kConsiderParameters, 1>::Zero()};
  double gate_d2_{0.0};
  State state_{};
};

/// The label of a child: `parent|hypothesis` ("h<index>" for an unnamed hypothesis).
std::string ChildLabel(const std::string& parent, const std::string& hypothesis, std::size_t index);

}  // namespace palletdock::estimator
