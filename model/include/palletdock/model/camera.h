/// @file
/// The sheet-of-light range camera (BRIEF section 4, seed eq. 13): a horizontal laser
/// plane and a pinhole camera a baseline h above it, its optical axis tilted down by
/// phi towards the plane. The laser unit (camera + laser) is mounted on the vehicle at
/// (mount_x, mount_y) with yaw mount_yaw; frame U is the unit's frame on the laser plane
/// (origin below the pinhole, x forward along the horizontal projection of the optical
/// axis, y left). Image coordinates (u, v): column to the right, row down, pixels.
///
/// For a point (x, y) of the laser plane in U:
///   x_c = x cos(phi) + h sin(phi)            (eq. 13)
///   v   = cy + f (h cos(phi) - x sin(phi)) / x_c
///   u   = cx - f y / x_c
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>

#include "palletdock/model/se2.h"

namespace palletdock {

struct CameraParams {
  int width_px{1280};
  int height_px{960};
  double fps{30.0};
  double focal_px{1400.0};
  double cx_px{639.5};
  double cy_px{479.5};
  double baseline_m{0.15};   ///< h: pinhole to laser plane
  double tilt_rad{5.0 * 3.14159265358979323846 / 180.0};  ///< phi: optical axis to plane
  double laser_height_m{0.06};  ///< laser plane above the floor
  double mount_x_m{0.0};        ///< unit origin in the vehicle frame
  double mount_y_m{0.0};
  double mount_yaw_rad{0.0};
  double min_range_m{1.0};  ///< working range of the range camera
  double max_range_m{4.0};

  /// @throws ValidationError naming the field.
  void Validate(const std::string& name = "camera") const;
  Pose2 X_VU() const { return {mount_x_m, mount_y_m, mount_yaw_rad}; }
};

class RangeCamera {
 public:
  /// @throws ValidationError if `params` is invalid.
  explicit RangeCamera(const CameraParams& params);

  const CameraParams& params() const { return params_; }

  /// Projects a point of the laser plane given in the vehicle frame to (u, v).
  /// @param J if not null, receives d(u, v) / d(p_V).
  /// @return nullopt when the point lies behind the camera (x_c <= 1 mm).
  std::optional<Eigen::Vector2d> Project(const Eigen::Vector2d& p_V, Eigen::Matrix2d* J = nullptr) const;

  /// Projects the point `height_m` above the laser plane over plane point p_V (vehicle
  /// frame): the pinhole is then baseline - height above it. Height 0 is Project.
  /// @return nullopt when the point lies behind the camera.
  std::optional<Eigen::Vector2d> ProjectAbovePlane(const Eigen::Vector2d& p_V, double height_m) const;

  /// Triangulates image point (u, v) (on the laser stripe) to the laser plane, vehicle
  /// frame. @param J if not null, receives d(p_V) / d(u, v).
  /// @return nullopt when the row lies at or above the horizon of the plane.
  std::optional<Eigen::Vector2d> Triangulate(const Eigen::Vector2d& uv, Eigen::Matrix2d* J = nullptr) const;

  /// Covariance of the triangulated point from pixel noise N(0, s_u^2), N(0, s_v^2)
  /// (seed eq. 8): J diag(s_u^2, s_v^2) J^T. Precondition: Triangulate succeeds.
  Eigen::Matrix2d PointCovariance(const Eigen::Vector2d& uv, double sigma_u_px, double sigma_v_px) const;

  /// x_c of eq. 13 for a point of the laser plane in the vehicle frame.
  double OpticalDepth(const Eigen::Vector2d& p_V) const;

  /// The image row of the stripe on a plane point at unit-frame forward distance x.
  double RowAtForwardDistance(double x_U_m) const;

  /// The line of plane points that project to column u, in the vehicle frame: returns
  /// (point, direction) with direction of unit length pointing away from the camera.
  std::pair<Eigen::Vector2d, Eigen::Vector2d> ColumnRay(double u) const;

  bool InImage(const Eigen::Vector2d& uv) const;

 private:
  CameraParams params_;
  double cos_phi_;
  double sin_phi_;
  Eigen::Matrix2d r_VU_;  ///< R(mount_yaw)
  Eigen::Vector2d t_VU_;  ///< mount position
};

}  // namespace palletdock
