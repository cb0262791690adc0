/// @file
/// The range camera renderer (BRIEF sections 4 and 8, docs/sim-render.md): one RGB
/// frame of the sheet-of-light camera looking at a Scene with the pallet at the true
/// relative pose X_VP, and the truth that goes with it.
///
/// Laser stripe: for every image column u, RangeCamera::ColumnRay(u) of the TRUE camera
/// is intersected with the laser-plane cross-section of the scene; the first hit p_V
/// projects (RangeCamera::Project) to the stripe's centre row v0(u). The red channel
/// gets a pixel-integrated Gaussian across-stripe profile of std stripe_sigma_px and
/// peak  A = peak_at_1m (1 m / r)^range_falloff_exponent cos(incidence) reflectance,
/// modulated by a multiplicative speckle field (contrast speckle_contrast, Gaussian
/// autocorrelation of std speckle_correlation_px along and across the stripe), plus
/// Gaussian read noise (read_noise_dn) in every channel, saturated at 255 and rounded
/// to 8 bits. The green and blue channels show the scene in ambient light (faces shaded
/// by their normal, the pockets dark) and a small laser cross-talk.
///
/// The frame is a cv::Mat of type CV_8UC3 in OpenCV's channel order: B, G, R.
///
/// Calibration error: the renderer's camera is a TrueCamera drawn once per trial
/// (DrawTrueCamera) and kept for all the trial's frames.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <limits>
#include <vector>

#include "palletdock/model/camera.h"
#include "palletdock/model/scenario.h"
#include "palletdock/model/se2.h"
#include "palletdock/sim/scene.h"

namespace palletdock::sim {

/// The camera the simulator renders with: the nominal one plus a seeded calibration error.
struct TrueCamera {
  CameraParams params{};
  double baseline_error_m{0.0};  ///< true - nominal
  double tilt_error_rad{0.0};
  double focal_error_px{0.0};
  double yaw_error_rad{0.0};
};

/// Draws the true camera of one trial: baseline, tilt, focal length and mounting yaw off
/// the nominal values by N(0, sigma^2) amounts of `noise` (baseline_sigma_m,
/// tilt_sigma_rad, focal_sigma_px, yaw_sigma_rad), from `trial_seed`. The nominal camera
/// when noise.calibration_error is false.
/// @throws ValidationError if the nominal camera or the noise is invalid.
TrueCamera DrawTrueCamera(const CameraParams& nominal, const SensorNoise& noise, std::uint64_t trial_seed);

/// What one column of the frame sees.
struct ColumnTruth {
  SurfaceLabel label{SurfaceLabel::kNone};
  int block{-1};                 ///< front-block index for block_face / bevel / block_side
  Eigen::Vector2d p_V{0, 0};     ///< true laser hit, vehicle frame (valid when label != kNone)
  double row_px{0.0};            ///< true stripe centre row (Project of p_V by the true camera)
  double range_m{0.0};           ///< distance from the laser unit to the hit
  double peak_dn{0.0};           ///< noise-free stripe peak A before speckle (red channel DN)
  bool occluded{false};          ///< the camera's line of sight to the hit is blocked (deck, load)
  bool drawn{false};             ///< visible and the stripe centre lies inside the image
  /// The rows of the stripe's band over which the camera sees the lit face
  /// (RenderParams::occluders_cut_stripe): [visible_from_px, visible_to_px], the centre's
  /// side where a nearer surface's edge crosses the band; NaN when none is seen.
  double visible_from_px{std::numeric_limits<double>::quiet_NaN()};
  double visible_to_px{std::numeric_limits<double>::quiet_NaN()};
};

/// The outer edges of one true front block (where its face plane meets its sides).
struct BlockEdgeTruth {
  int block{0};
  Eigen::Vector2d edge_V[2]{};   ///< right, left; laser plane, vehicle frame
  Eigen::Vector2d edge_uv[2]{};  ///< the same, image coordinates of the true camera
  bool in_image[2]{false, false};
};

struct FrameTruth {
  Pose2 X_VP{};
  TrueCamera camera{};
  std::vector<ColumnTruth> columns{};  ///< one per image column
  std::vector<BlockEdgeTruth> block_edges{};
  PalletDescription true_pallet{};     ///< the worn front row (TruePallet of the scene)
};

struct RenderedFrame {
  cv::Mat image{};  ///< CV_8UC3, BGR
  FrameTruth truth{};
};

class Renderer {
 public:
  /// Renders `scene` as seen by `camera` with the stripe and noise of `render`.
  /// @throws ValidationError if a parameter is invalid.
  Renderer(const Scene& scene, const TrueCamera& camera, const RenderParams& render);

  /// One frame with the pallet at `X_VP` (pallet pose in the vehicle frame); `frame_seed`
  /// seeds speckle and read noise. Same inputs -> the same bytes.
  RenderedFrame Render(const Pose2& X_VP, std::uint64_t frame_seed) const;

  /// The laser truth only (no image): the ray casts of Render.
  FrameTruth Truth(const Pose2& X_VP) const;

  const TrueCamera& camera() const { return camera_; }
  const RenderParams& render_params() const { return render_; }

 private:
  void DrawAmbient(const Pose2& X_VP, cv::Mat* image) const;

  Scene scene_;
  TrueCamera camera_;
  RangeCamera range_camera_;
  RenderParams render_;
  std::vector<float> noise_table_{};  ///< N(0, 1) samples for the background read noise
};

}  // namespace palletdock::sim
