/// @file
/// The pallet-front model fitted with Ceres (BRIEF section 5, step 7): the pose of the
/// pallet (and, with a prior, the front blocks' actual widths) from image features
/// assigned to the front blocks by one association hypothesis:
///  - laser samples (u, v) on a block's flat face: residual (v - v_pred(u)) / row_sigma_px,
///    v_pred(u) the row where column u's laser-plane ray meets the block's face line;
///  - block edges (u) in the intensity image: residual (u - u_pred) / edge_sigma_px,
///    u_pred the column of the edge's point on the laser plane (EdgeKind): the block's
///    outer corner (0, c -+ w/2) in the pallet frame (the measurement model's feature),
///    the outer end of the bevel (bevel, c -+ w/2) where the chamfer meets the side, or
///    the end of the flat face (0, c -+ (w/2 - bevel)) when the bevel was missed.
/// These are the features of MeasurementModel::CramerRaoBound, so with Gaussian noise
/// the fit is the maximum-likelihood estimate and reaches that bound.
#pragma once

#include <Eigen/Core>
#include <array>
#include <optional>
#include <utility>
#include <string>
#include <vector>

#include "palletdock/model/camera.h"
#include "palletdock/model/measurement_model.h"
#include "palletdock/model/observation.h"
#include "palletdock/model/pallet.h"
#include "palletdock/model/se2.h"

namespace palletdock::perception {

/// One laser sample assigned to a front block.
struct StripeSample {
  double u_px{0.0};
  double v_px{0.0};
  int block{0};  ///< index into PalletDescription::front_blocks
  /// A row error every sample of this block shares (> 0: its std, px): the rows of a
  /// stripe under a background step are shifted together, which the per-sample noise
  /// does not hold. The fit's covariance adds what it moves the pose by.
  double common_row_sigma_px{0.0};
  /// And a tilt shared the same way: the std of the difference between the shared row
  /// errors at the block's two outermost samples, linear between them.
  double common_tilt_sigma_px{0.0};
};

/// Which physical point of a block's vertical edge an image edge is taken to be.
enum class EdgeKind {
  kOuterCorner,  ///< (0, c -+ w/2): face plane meets side plane (MeasurementModel's feature)
  kBevelOuter,   ///< (bevel, c -+ w/2): the chamfer meets the side face
  kFlatEnd,      ///< (0, c -+ (w/2 - bevel)): the flat face ends (a missed bevel)
  /// A side's only edge, either of the two above: the chamfer's midpoint
  /// (bevel/2, c -+ (w/2 - bevel/2)), with half the two ends' distance in the image
  /// added to its std (a point at one of two places half that far either side).
  kEitherEnd,
};

/// One block edge seen in the intensity image.
struct EdgeFeature {
  double u_px{0.0};
  int block{0};
  int side{0};  ///< 0: right edge (c - w/2), 1: left edge (c + w/2)
  EdgeKind kind{EdgeKind::kOuterCorner};
  double sigma_px{0.0};  ///< > 0: this std instead of the noise model's edge std (a stripe end)
};

/// The laser-plane point (pallet frame) of an edge of `block` with width `width_m` and,
/// on that side, bevel `bevel_m`.
Eigen::Vector2d EdgePoint_P(const Block& block, double width_m, double bevel_m, int side, EdgeKind kind);

struct FrontFitOptions {
  double huber_scale{3.0};          ///< robust loss threshold, in whitened units (sigmas)
  double width_prior_sigma_m{0.0};  ///< > 0: fit each observed block's width with this prior std
  /// > 0: fit each bevel an edge is read on (kBevelOuter, kFlatEnd) with this prior std
  /// about the block's nominal bevel; 0 holds the bevels at nominal.
  double bevel_prior_sigma_m{0.0};
  int max_iterations{50};
  /// false: the pose (and sizes) alone, for a fit whose features may still change. The
  /// covariance, the sensitivities and the posture covariance are left zero and the
  /// unobservable check is skipped (status kOk once converged). The pipeline fits so
  /// until a hypothesis's features are final, then once more with them.
  bool uncertainty{true};

  /// @throws ValidationError naming the field.
  void Validate(const std::string& name = "front_fit") const;
};

enum class FrontFitStatus { kOk, kTooFewFeatures, kNoConvergence, kUnobservable };

struct FrontFitResult {
  FrontFitStatus status{FrontFitStatus::kTooFewFeatures};
  std::string message{};
  Pose2 X_VP{};
  Eigen::Matrix3d covariance{Eigen::Matrix3d::Zero()};  ///< of (x_m, y_m, theta_rad)
  /// d(pose estimate)/d(calibration error) of this fit, columns (baseline, tilt, focal,
  /// mount yaw) as MeasurementModel::CalibrationSensitivity: the bias a unit error of
  /// the camera's calibration causes in the pose this fit reports.
  Eigen::Matrix<double, 3, 4> calibration_sensitivity{Eigen::Matrix<double, 3, 4>::Zero()};
  bool has_calibration_sensitivity{false};
  /// d(pose estimate)/d(true size - nominal), columns as PoseHypothesis::size_sensitivity
  /// (kSizeParameters): the bias a block's actual width or bevel causes in the pose, the
  /// fit's priors included. Zero columns for sizes the fit does not estimate (without a
  /// prior, or no edge read on them). Computed when a size prior is set.
  Eigen::Matrix<double, 3, 9> size_sensitivity{Eigen::Matrix<double, 3, 9>::Zero()};
  bool has_size_sensitivity{false};
  /// The part of `covariance` that every frame taken at this posture shares: the edges'
  /// (and stripe ends') noise part, of which SensorNoise::edge_pose_share stays while the
  /// vehicle stands (the edge's sub-pixel position against the pixel grid), and all of an
  /// either-end edge's spread between its two ends (the same end in every frame).
  /// Computed with the sensitivities.
  Eigen::Matrix3d posture_covariance{Eigen::Matrix3d::Zero()};
  bool has_posture_covariance{false};
  std::vector<double> block_widths_m{};                 ///< fitted (or given) widths
  /// Fitted (or nominal) bevels, [block][side], side 0 right, 1 left.
  std::vector<std::array<double, 2>> block_bevels_m{};
  /// sum of -0.5 ((fitted - nominal) / prior std)^2 over the fitted widths and bevels:
  /// what the sizes the features asked for cost under their priors.
  double log_size_prior{0.0};
  double cost{0.0};                                     ///< 0.5 sum rho(r^2), whitened, at the solution
  double chi2_samples{0.0};                             ///< sum of squared whitened stripe residuals (unrobustified)
  double chi2_edges{0.0};
  int samples_used{0};
  int edges_used{0};
  int iterations{0};
};

/// The predicted stripe row at column `u` for block `block` of `pallet` at `X_VP`, or NaN
/// when the column's ray does not meet the face line in front of the camera.
double PredictedStripeRow(const RangeCamera& camera, const PalletDescription& pallet, const Pose2& X_VP, int block,
                          double u);

/// The row PredictedStripeRow gives (any block: every front face lies on one line) and
/// its derivative with respect to (x_m, y_m, theta_rad) of X_VP, in closed form: the
/// fit's stripe residuals use it. nullopt where the ray misses the face.
std::optional<std::pair<double, Eigen::RowVector3d>> StripeRowJacobian(const RangeCamera& camera, const Pose2& X_VP,
                                                                        double u);

/// Fits the pallet front to `samples` and `edges` from `initial`. Sample and edge block
/// indices must be valid for `pallet` (@throws ValidationError otherwise).
FrontFitResult FitPalletFront(const RangeCamera& camera, const PalletDescription& pallet, const SensorNoise& noise,
                              const std::vector<StripeSample>& samples, const std::vector<EdgeFeature>& edges,
                              const Pose2& initial, const FrontFitOptions& options = {});

}  // namespace palletdock::perception
