#include "palletdock/model/camera.h"

#include <cmath>

#include "palletdock/model/gaussian.h"

namespace palletdock {

void CameraParams::Validate(const std::string& name) const {
  auto check = [&](const char* field, double v, bool ok) {
    if (!std::isfinite(v) || !ok) throw ValidationError(name + "." + field, "out of range (" + std::to_string(v) + ")");
  };
  check("width_px", width_px, width_px >= 16 && width_px <= 16384);
  check("height_px", height_px, height_px >= 16 && height_px <= 16384);
  check("fps", fps, fps > 0.0);
  check("focal_px", focal_px, focal_px > 0.0);
  check("cx_px", cx_px, cx_px >= 0.0 && cx_px <= width_px);
  check("cy_px", cy_px, cy_px >= 0.0 && cy_px <= height_px);
  check("baseline_m", baseline_m, baseline_m > 0.0);
  check("tilt_deg", tilt_rad, tilt_rad > 0.0 && tilt_rad < 1.5);
  check("laser_height_m", laser_height_m, laser_height_m > 0.0);
  check("mount_x_m", mount_x_m, true);
  check("mount_y_m", mount_y_m, true);
  check("mount_yaw_deg", mount_yaw_rad, std::abs(mount_yaw_rad) < 1.6);
  check("min_range_m", min_range_m, min_range_m > 0.0);
  check("max_range_m", max_range_m, max_range_m > min_range_m);
}

RangeCamera::RangeCamera(const CameraParams& params)
    : params_(params),
      cos_phi_(std::cos(params.tilt_rad)),
      sin_phi_(std::sin(params.tilt_rad)),
      r_VU_(Rotation2(params.mount_yaw_rad)),
      t_VU_(params.mount_x_m, params.mount_y_m) {
  params_.Validate();
}

std::optional<Eigen::Vector2d> RangeCamera::ProjectAbovePlane(const Eigen::Vector2d& p_V, double height_m) const {
  const Eigen::Vector2d p_U = r_VU_.transpose() * (p_V - t_VU_);
  const double h = params_.baseline_m - height_m, f = params_.focal_px;
  const double xc = p_U.x() * cos_phi_ + h * sin_phi_;
  if (xc <= 1e-3) return std::nullopt;
  return Eigen::Vector2d(params_.cx_px - f * p_U.y() / xc, params_.cy_px + f * (h * cos_phi_ - p_U.x() * sin_phi_) / xc);
}

std::optional<Eigen::Vector2d> RangeCamera::Project(const Eigen::Vector2d& p_V, Eigen::Matrix2d* J) const {
  const Eigen::Matrix2d r_UV = r_VU_.transpose();
  const Eigen::Vector2d p_U = r_UV * (p_V - t_VU_);
  const double h = params_.baseline_m, f = params_.focal_px;
  const double xc = p_U.x() * cos_phi_ + h * sin_phi_;
  if (xc <= 1e-3) return std::nullopt;
  const Eigen::Vector2d uv(params_.cx_px - f * p_U.y() / xc, params_.cy_px + f * (h * cos_phi_ - p_U.x() * sin_phi_) / xc);
  if (J) {
    Eigen::Matrix2d j_U;
    j_U << f * p_U.y() * cos_phi_ / (xc * xc), -f / xc,  //
        -f * h / (xc * xc), 0.0;
    *J = j_U * r_UV;
  }
  return uv;
}

std::optional<Eigen::Vector2d> RangeCamera::Triangulate(const Eigen::Vector2d& uv, Eigen::Matrix2d* J) const {
  const double h = params_.baseline_m, f = params_.focal_px;
  const double q = uv.y() - params_.cy_px;
  const double p = params_.cx_px - uv.x();
  const double denom = q * cos_phi_ + f * sin_phi_;
  if (denom <= 1e-9) return std::nullopt;
  const double x = h * (f * cos_phi_ - q * sin_phi_) / denom;
  const double xc = x * cos_phi_ + h * sin_phi_;
  if (xc <= 1e-3) return std::nullopt;
  const double y = p * xc / f;
  const Eigen::Matrix2d& r_VU = r_VU_;
  const Eigen::Vector2d p_V = t_VU_ + r_VU * Eigen::Vector2d(x, y);
  if (J) {
    const double dx_dq = -h * f / (denom * denom);
    Eigen::Matrix2d j_U;  // d(x, y) / d(u, v)
    j_U << 0.0, dx_dq,  //
        -xc / f, p * cos_phi_ * dx_dq / f;
    *J = r_VU * j_U;
  }
  return p_V;
}

Eigen::Matrix2d RangeCamera::PointCovariance(const Eigen::Vector2d& uv, double s_u, double s_v) const {
  Eigen::Matrix2d j;
  const auto p = Triangulate(uv, &j);
  (void)p;
  return j * Eigen::Vector2d(s_u * s_u, s_v * s_v).asDiagonal() * j.transpose();
}

double RangeCamera::OpticalDepth(const Eigen::Vector2d& p_V) const {
  const Eigen::Vector2d p_U = r_VU_.transpose() * (p_V - t_VU_);
  return p_U.x() * cos_phi_ + params_.baseline_m * sin_phi_;
}

double RangeCamera::RowAtForwardDistance(double x) const {
  const double h = params_.baseline_m;
  return params_.cy_px + params_.focal_px * (h * cos_phi_ - x * sin_phi_) / (x * cos_phi_ + h * sin_phi_);
}

std::pair<Eigen::Vector2d, Eigen::Vector2d> RangeCamera::ColumnRay(double u) const {
  const double k = (params_.cx_px - u) / params_.focal_px;
  const Eigen::Vector2d origin = t_VU_ + r_VU_ * Eigen::Vector2d(0.0, k * params_.baseline_m * sin_phi_);
  const Eigen::Vector2d dir = (r_VU_ * Eigen::Vector2d(1.0, k * cos_phi_)).normalized();
  return {origin, dir};
}

bool RangeCamera::InImage(const Eigen::Vector2d& uv) const {
  return uv.x() >= 0.0 && uv.x() <= params_.width_px - 1.0 && uv.y() >= 0.0 && uv.y() <= params_.height_px - 1.0;
}

}  // namespace palletdock
