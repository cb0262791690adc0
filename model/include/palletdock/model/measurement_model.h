/// @file
/// The one measurement model of palletdock (BRIEF section 4, seed eqs. 8-16): the
/// covariance of one frame's pallet-pose measurement (x, y, theta of the pallet in the
/// vehicle frame) as a function of the relative pose. Used by the estimator as its
/// measurement noise, by the planner to predict future beliefs, and by tests that
/// compare it with perception's errors on rendered frames.
///
/// Structure (docs/design.md, "Measurement model"):
///  - which image columns see each block's flat front face (the laser samples) and
///    where the block's outer edges fall (the edge observations);
///  - per block, a weighted line fit over its samples gives depth and orientation, the
///    two edges give the cross-range of its midpoint (seed eqs. 9-12);
///  - each block's estimate moves to the pallet origin with its lever arm w
///    (eqs. 14-15) and the blocks' information adds (eq. 16);
///  - a systematic term from the calibration error (h, phi, f, mounting yaw), which
///    does not average out over frames taken at the same posture.
/// Beside it, the Cramer-Rao bound of the same pose from the same samples and edges,
/// computed from the exact Fisher information of the image features.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "palletdock/model/camera.h"
#include "palletdock/model/pallet.h"
#include "palletdock/model/se2.h"

namespace palletdock {

/// Noise of the image features and of the calibration.
struct SensorNoise {
  /// Effective std of one column's stripe-centre row at zero range (eq. 8, s_q): the
  /// std that independent rows would need to give a fit over a block the variance that
  /// the real, neighbour-correlated rows give, sigma_col sqrt(1 + 2 sum_k rho_k)
  /// (docs/design.md, "Measurement model"; the speckle correlates neighbouring columns).
  double row_sigma_px{0.1};
  /// The part of the row noise that grows with the sample's optical depth x_c: the
  /// stripe dims as 1/r against constant read noise, so its centre's read-noise error
  /// grows as r. Row std: RowSigmaPx(x_c) = sqrt(row_sigma_px^2 + (row_sigma_per_m_px x_c)^2).
  /// The default is that of the default render (RenderParams' defaults): read noise
  /// 1.5 DN on k R - G - B (k = 2) over the 7-pixel centre-of-gravity window of a 1.2 px
  /// stripe of 220 DN at 1 m (docs/design.md, "Measurement model").
  double row_sigma_per_m_px{0.016};
  double edge_sigma_px{0.285};  ///< std of a block edge's column at edge_sigma_ref_depth_m (s_p)
  /// A block edge is located over the face's rows below the stripe, f 0.042 m / x_c of
  /// them, so its column's std grows at least as sqrt(x_c): EdgeSigmaPx(x_c) =
  /// edge_sigma_px (x_c / edge_sigma_ref_depth_m)^edge_sigma_depth_exponent (0: constant).
  /// The defaults are fitted to the rendered frames' edge noise, 0.11 px at 1 m and 0.285
  /// px at 4 m (docs/design.md, "Edges"): exponent 0.69, the row count's 0.5 and the
  /// face's contrast falling with range.
  double edge_sigma_depth_exponent{0.69};
  double edge_sigma_ref_depth_m{4.0};
  /// The share of an edge's column variance that stays the same over the frames taken at
  /// one posture (the edge's sub-pixel position against the pixel grid does not change
  /// while the vehicle stands still); the rest is new in every frame. Measured on
  /// rendered frames: with the pose held fixed (`palletdock accuracy --jitter 0`) the
  /// frame-to-frame y std is 0.27-0.30 of the std over poses, a share of 0.91-0.93.
  double edge_pose_share{0.9};
  /// One-sigma calibration error: the camera's true values differ from the nominal
  /// ones by a seeded amount constant within a trial (BRIEF section 8).
  double baseline_sigma_m{0.0001};
  double tilt_sigma_rad{0.01 * 3.14159265358979323846 / 180.0};
  double focal_sigma_px{1.0};
  double yaw_sigma_rad{0.05 * 3.14159265358979323846 / 180.0};
  bool calibration_error{true};  ///< false: the simulator renders with the nominal camera

  /// The effective row std of a laser sample at optical depth `optical_depth_m`.
  double RowSigmaPx(double optical_depth_m) const;
  /// The column std of a block edge at optical depth `optical_depth_m`.
  double EdgeSigmaPx(double optical_depth_m) const;

  /// @throws ValidationError naming the field.
  void Validate(const std::string& name = "sensor_noise") const;
};

/// What one frame sees of one front block.
struct BlockView {
  int block{0};                      ///< index into PalletDescription::front_blocks
  std::vector<double> columns{};     ///< integer image columns hitting the flat face
  std::vector<Eigen::Vector2d> points_V{};  ///< the laser hit of each column, vehicle frame
  std::vector<double> rows{};        ///< the stripe row of each column
  /// How many real columns each listed column stands for (1 unless the view was
  /// thinned, see MeasurementModel::View).
  double column_weight{1.0};
  Eigen::Vector2d edge_uv[2]{};      ///< right and left outer edge, image coordinates
  Eigen::Vector2d edge_V[2]{};       ///< the same edges on the laser plane, vehicle frame
};

struct FrameView {
  std::vector<BlockView> blocks{};  ///< the visible blocks (flat face samples and both edges in view)
  bool all_blocks_visible{false};
  std::string reason{};  ///< why a block is not visible, when one is not
  int Samples() const;        ///< listed columns
  double RealSamples() const;  ///< image columns they stand for
};

/// One frame's predicted measurement covariance, vehicle frame (x_m, y_m, theta_rad).
struct MeasurementPrediction {
  bool valid{false};       ///< false: too little is visible to measure the pose
  std::string reason{};
  int blocks_visible{0};
  int samples{0};
  Eigen::Matrix3d random{Eigen::Matrix3d::Zero()};      ///< pixel noise, one frame
  /// The part of `random` common to every frame at one posture (SensorNoise::edge_pose_share
  /// of the edges' variance); independent between postures.
  Eigen::Matrix3d per_posture{Eigen::Matrix3d::Zero()};
  Eigen::Matrix3d systematic{Eigen::Matrix3d::Zero()};  ///< calibration error

  /// Covariance of the mean of `frames` frames at one posture:
  /// (random - per_posture) / frames + per_posture + systematic.
  Eigen::Matrix3d Covariance(int frames = 1) const;
};

class MeasurementModel {
 public:
  /// @throws ValidationError if a description is invalid.
  MeasurementModel(const CameraParams& camera, const PalletDescription& pallet, const SensorNoise& noise);

  const RangeCamera& camera() const { return camera_; }
  const PalletDescription& pallet() const { return pallet_; }
  const SensorNoise& noise() const { return noise_; }

  /// The laser samples and edges the camera would see with the pallet at `X_VP`.
  /// @param max_columns_per_block if > 0, each block's columns are thinned to at most
  /// this many, evenly spread, each standing for the columns it replaces
  /// (BlockView::column_weight); the information sums then change by well under 1 %
  /// (the integrand is smooth along a face) at a fraction of the cost.
  FrameView View(const Pose2& X_VP, int max_columns_per_block = 0) const;

  /// The seed-structured model: per-block estimates, lever arms, information sum, plus
  /// the calibration term (zero when noise.calibration_error is false). Evaluated on
  /// a view thinned to `max_columns_per_block` (0: every column).
  MeasurementPrediction Predict(const Pose2& X_VP, int max_columns_per_block = 16) const;

  /// The Cramer-Rao bound of one frame (random pixel noise only) from the exact Fisher
  /// information of the flat-face stripe rows and the six edge columns. Zero-filled
  /// (and `valid` false) when the Fisher matrix is singular.
  MeasurementPrediction CramerRaoBound(const Pose2& X_VP) const;

  /// d(pose estimate)/d(calibration) for the four calibration parameters (h, phi, f,
  /// yaw), columns in that order: the bias a unit calibration error causes.
  Eigen::Matrix<double, 3, 4> CalibrationSensitivity(const Pose2& X_VP, int max_columns_per_block = 16) const;

 private:
  Eigen::Matrix<double, 3, 4> CalibrationSensitivity(const FrameView& view, const Pose2& X_VP) const;
  // Image features (stripe rows at the view's columns, then edge columns) predicted
  // for pose `X_VP` seen by `camera`; nullopt if a feature leaves the view.
  bool Features(const RangeCamera& camera, const FrameView& view, const Pose2& X_VP, Eigen::VectorXd* z) const;
  Eigen::MatrixXd FeatureJacobian(const FrameView& view, const Pose2& X_VP) const;
  Eigen::VectorXd FeatureSigmas(const FrameView& view) const;

  RangeCamera camera_;
  PalletDescription pallet_;
  SensorNoise noise_;
};

/// Intersection of the line through `origin` along `dir` with the line through `a`
/// along `e`; returns the parameter s along e (point a + s e). nullopt if parallel.
std::optional<double> IntersectLines(const Eigen::Vector2d& origin, const Eigen::Vector2d& dir,
                                     const Eigen::Vector2d& a, const Eigen::Vector2d& e);

}  // namespace palletdock
