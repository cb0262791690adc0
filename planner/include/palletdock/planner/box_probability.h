/// @file
/// The probability that a trivariate normal lies in an axis-aligned box, and its
/// complement (the docking failure probability), by Genz's method (A. Genz, "Numerical
/// computation of rectangular bivariate and trivariate normal and t probabilities",
/// Statistics and Computing 14, 2004): the bivariate orthant by the Drezner-Wesolowsky
/// / Genz Gauss-Legendre formulas, the trivariate orthant by Plackett's reduction to a
/// one-dimensional integral of bivariate densities. The complement is summed from the
/// regions outside the box, never as 1 - P, so a failure of 1e-9 keeps its relative
/// accuracy and its logarithm is accurate. See docs/box-probability.md.
#pragma once

#include <Eigen/Core>

#include "palletdock/model/gaussian.h"

namespace palletdock::planner {

/// Standard normal CDF Phi(x), relative accuracy in both tails (x may be +-inf).
double NormalCdf(double x);

/// Upper bivariate orthant L(h, k; r) = P(X > h, Y > k) for standard normals with
/// correlation r in [-1, 1] (h, k may be +-inf). Absolute error below 1e-15; in the
/// tails the error scales with Phi(-min(h, k)), not with 1.
double BivariateNormalUpper(double h, double k, double r);

/// Lower trivariate orthant P(X1 < h1, X2 < h2, X3 < h3) for standard normals with
/// correlations r12, r13, r23 (h may hold +-inf). Precondition: the correlation matrix
/// is positive definite (checked by the box functions, asserted here).
double TrivariateNormalCdf(const Eigen::Vector3d& h, double r12, double r13, double r23);

/// P(lower <= X <= upper) for X ~ N(mean, covariance). Bounds may be +-inf.
/// Absolute error below 1e-13 (docs/box-probability.md gives the measured figures).
/// @throws palletdock::ValidationError naming `mean[i]`, `lower[i]`, `upper[i]` (NaN,
///   lower > upper), `covariance[i][i]` (zero or negative variance) or `covariance`
///   (not symmetric / not positive definite, or a correlation matrix so close to
///   singular, smallest eigenvalue below kMinCorrelationEigenvalue, that no double
///   computation of it is meaningful).
double BoxProbability(const Eigen::Vector3d& mean, const Eigen::Matrix3d& covariance,
                      const Eigen::Vector3d& lower, const Eigen::Vector3d& upper);

/// 1 - BoxProbability, computed as the probability of the union of the six half-spaces
/// outside the box (inclusion-exclusion over tails, every term a tail probability):
/// measured relative error below 1e-14 for failures from 1e-5 down to 1e-14; designed
/// to keep that down to ~1e-290.
/// @throws palletdock::ValidationError as BoxProbability.
double BoxFailure(const Eigen::Vector3d& mean, const Eigen::Matrix3d& covariance,
                  const Eigen::Vector3d& lower, const Eigen::Vector3d& upper);

/// log(BoxFailure); -inf only when the failure underflows the double range.
/// @throws palletdock::ValidationError as BoxProbability.
double LogBoxFailure(const Eigen::Vector3d& mean, const Eigen::Matrix3d& covariance,
                     const Eigen::Vector3d& lower, const Eigen::Vector3d& upper);

/// Smallest eigenvalue of the correlation matrix accepted by the box functions.
inline constexpr double kMinCorrelationEigenvalue = 1e-10;

/// P_fail = 1 - sum_i w_i P_i(A) of a Gaussian mixture over (x_m, y_m, theta_rad)
/// against the tolerance box A = goal +- half_width (theta difference wrapped to
/// (-pi, pi]), summed as sum_i w_i (1 - P_i(A)) with the weights renormalised, each
/// term from BoxFailure: relative accuracy kept for small failures.
/// @throws palletdock::ValidationError naming `mixture...` (GaussianMixture::Validate),
///   `goal[i]` (not finite) or `half_width[i]` (not finite and > 0).
double MixtureFailure(const GaussianMixture& mixture, const Eigen::Vector3d& goal,
                      const Eigen::Vector3d& half_width);

/// log(MixtureFailure), accurate for small values.
/// @throws palletdock::ValidationError as MixtureFailure.
double LogMixtureFailure(const GaussianMixture& mixture, const Eigen::Vector3d& goal,
                         const Eigen::Vector3d& half_width);

}  // namespace palletdock::planner
