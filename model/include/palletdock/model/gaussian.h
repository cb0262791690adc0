/// @file
/// Gaussians and Gaussian mixtures over the relative posture (x, y, theta), with
/// validation that names what is wrong. Every belief the estimator keeps and every
/// prediction the planner makes is one of these.
#pragma once

#include <Eigen/Core>
#include <stdexcept>
#include <string>
#include <vector>

namespace palletdock {

/// Bad input from a caller: a message that names the field and the value.
class ValidationError : public std::invalid_argument {
 public:
  ValidationError(std::string field, const std::string& problem);
  const std::string& field() const { return field_; }

 private:
  std::string field_;
};

/// A 3-D Gaussian over (x_m, y_m, theta_rad).
struct Gaussian3 {
  Eigen::Vector3d mean{Eigen::Vector3d::Zero()};
  Eigen::Matrix3d covariance{Eigen::Matrix3d::Identity()};

  /// @throws ValidationError (field `<name>.mean[i]` or `<name>.covariance...`) if
  /// a number is not finite, the covariance is not symmetric (relative 1e-9) or not
  /// positive definite.
  void Validate(const std::string& name = "gaussian") const;

  /// Squared Mahalanobis distance of `x` from the mean (theta difference wrapped).
  double Mahalanobis2(const Eigen::Vector3d& x) const;

  /// log N(x; mean, covariance), theta difference wrapped.
  double LogDensity(const Eigen::Vector3d& x) const;
};

/// A number as error messages print it (9 significant digits).
std::string FormatNumber(double v, int precision = 9);

/// Checks a 3x3 covariance: finite, symmetric (relative 1e-9), positive definite (or,
/// with `semidefinite_ok`, eigenvalues >= -1e-12 of the largest entry).
/// @throws ValidationError naming `field`.
void ValidateCovariance(const Eigen::Matrix3d& covariance, const std::string& field, bool semidefinite_ok = false);

/// One weighted component of a mixture; `label` names its association history.
struct MixtureComponent {
  double weight{1.0};
  Gaussian3 gaussian{};
  std::string label{};
};

/// A Gaussian mixture whose weights sum to one.
struct GaussianMixture {
  std::vector<MixtureComponent> components{};

  /// @throws ValidationError if empty, a weight is negative/non-finite, the weights
  /// do not sum to 1 (within 1e-6), or a component is invalid.
  void Validate(const std::string& name = "mixture") const;

  /// The moment-matched single Gaussian (mean and covariance of the mixture).
  /// Angles are averaged relative to the first component's angle.
  Gaussian3 MomentMatched() const;

  /// Index of the component with the largest weight. Precondition: not empty.
  std::size_t MostLikely() const;

  /// Rescales the weights to sum to one. Precondition: positive total.
  void Normalize();
};

}  // namespace palletdock
