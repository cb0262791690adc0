/// @file
/// Scenarios as data files (JSON): the sensor, the pallet, the vehicle, the noise, the
/// initial uncertainty, the goal and the accepted failure probability. Every field has
/// the default of BRIEF's table (docs/scenarios.md lists them); a file gives only what
/// it changes. Loading is strict: a wrong type, an out-of-range value or an unknown
/// field is an error naming the file and the field.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <string>

#include "palletdock/model/camera.h"
#include "palletdock/model/docking.h"
#include "palletdock/model/gaussian.h"
#include "palletdock/model/measurement_model.h"
#include "palletdock/model/motion.h"
#include "palletdock/model/pallet.h"

namespace palletdock {

/// A scenario file that cannot be used: names the file, the field and the problem.
class ScenarioError : public ValidationError {
 public:
  ScenarioError(const std::string& file, const std::string& field, const std::string& problem);
};

struct VehicleParams {
  double wheelbase_m{1.3};
  double min_turn_radius_m{1.3};
  double speed_forward_mps{0.3};
  double speed_reverse_mps{0.2};
  double min_step_m{0.2};       ///< the smallest motion command
  double stop_overhead_s{2.0};  ///< time to stop, settle and start again at a posture
  void Validate(const std::string& name = "vehicle") const;
};

/// How the simulator renders the laser stripe and the scene's light.
struct RenderParams {
  double stripe_sigma_px{1.2};        ///< across-stripe Gaussian profile
  double peak_at_1m{220.0};           ///< stripe peak (DN, red channel) at 1 m, normal incidence
  double range_falloff_exponent{1.0}; ///< peak ~ (1 m / r)^exponent
  double speckle_contrast{0.15};      ///< std of the multiplicative speckle
  /// Std of the speckle field's Gaussian autocorrelation (along and across the stripe);
  /// 0.7 px with contrast 0.15 gives the stripe-centre noise row_sigma_px = 0.1 px
  /// (docs/sim-render.md, "Stripe-centre noise").
  double speckle_correlation_px{0.7};
  double read_noise_dn{1.5};          ///< sensor read noise std, every channel
  double ambient{0.35};               ///< ambient light level for the scene (0..1)
  double red_in_scene{0.25};          ///< red content of the scene's colours (0..1)
  /// true: the stripe's rows where a nearer surface hides the lit face (a load's bottom
  /// edge across the stripe) get no laser light, the visible part integrated to the
  /// boundary, and a stripe whose centre is hidden shows its visible part; false (the
  /// default, the frames every figure was measured on): the whole profile is drawn
  /// wherever its centre is seen, and none where it is not. Perception does not yet
  /// read a cut stripe's centre without bias (docs/sim-render.md).
  bool occluders_cut_stripe{false};
  void Validate(const std::string& name = "render") const;
};

/// What stands around the pallet.
struct SceneParams {
  int load_boxes{3};              ///< random boxes on the deck
  double load_overhang_max_m{0.03};  ///< how far a box may overhang the front edge
  /// How far the overhanging front of a box (a sagging sack, a bent carton) may hang
  /// below the deck top; it crosses the laser plane when it reaches below
  /// camera.laser_height_m (0: boxes keep their bottoms on the deck top).
  double load_drop_max_m{0.0};
  int red_distractors{1};         ///< red objects in view beside the pallet
  int glints{2};                  ///< specular glints on the floor or load
  double wear_sigma_m{0.0};       ///< std of block width and bevel deviation (worn pallet)
  void Validate(const std::string& name = "scene") const;
};

/// The initial uncertainty: the true pallet pose is uniform within +-half_range of
/// the nominal pose (both in the vehicle frame at the start).
struct InitialUncertainty {
  Pose2 nominal_X_VP{4.0, 0.0, 0.0};
  Eigen::Vector3d half_range{0.15, 0.15, 20.0 * 3.14159265358979323846 / 180.0};
  /// The Gaussian prior with the uniform's mean and covariance (std = half / sqrt 3).
  Gaussian3 Prior() const;
  void Validate(const std::string& name = "initial") const;
};

struct Scenario {
  std::string name{"default"};
  std::uint64_t seed{1};
  CameraParams camera{};
  SensorNoise sensor_noise{};
  RenderParams render{};
  SceneParams scene{};
  PalletDescription pallet{};
  VehicleParams vehicle{};
  MotionNoise execution_noise{};
  MotionNoise odometry_noise{0.001, 0.0002, 0.001, 0.01 * 3.14159265358979323846 / 180.0,
                             0.05 * 3.14159265358979323846 / 180.0, 0.0025};
  InitialUncertainty initial{};
  double docking_distance_m{1.0};
  Tolerance tolerance{};
  double accepted_failure_probability{1e-3};
  int max_frames_per_stop{10};

  /// @throws ValidationError naming the field.
  void Validate() const;
  MeasurementModel MakeMeasurementModel() const { return {camera, pallet, sensor_noise}; }
};

/// Loads a scenario file. @throws ScenarioError naming the file, the field and the problem.
Scenario LoadScenario(const std::filesystem::path& file);

/// Parses scenario JSON text; `origin` names the source in errors.
/// @throws ScenarioError.
Scenario ParseScenario(const std::string& json_text, const std::string& origin);

/// The scenario as JSON with every field (the defaults filled in).
std::string ScenarioToJson(const Scenario& scenario);

}  // namespace palletdock
