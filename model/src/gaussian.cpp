#include "palletdock/model/gaussian.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cassert>
#include <cmath>
#include <numbers>
#include <sstream>

#include "palletdock/model/se2.h"

namespace palletdock {

ValidationError::ValidationError(std::string field, const std::string& problem)
    : std::invalid_argument(field + ": " + problem), field_(std::move(field)) {}

std::string FormatNumber(double v, int precision) {
  std::ostringstream os;
  os.precision(precision);
  os << v;
  return os.str();
}

void ValidateCovariance(const Eigen::Matrix3d& c, const std::string& field, bool semidefinite_ok) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (!std::isfinite(c(i, j)))
        throw ValidationError(field + "[" + std::to_string(i) + "][" + std::to_string(j) + "]",
                              "not finite (" + FormatNumber(c(i, j)) + ")");
  const double scale = c.cwiseAbs().maxCoeff();
  for (int i = 0; i < 3; ++i)
    for (int j = i + 1; j < 3; ++j)
      if (std::abs(c(i, j) - c(j, i)) > 1e-9 * scale + 1e-300)
        throw ValidationError(field, "not symmetric: [" + std::to_string(i) + "][" + std::to_string(j) +
                                         "]=" + FormatNumber(c(i, j)) + " but [" + std::to_string(j) + "][" +
                                         std::to_string(i) + "]=" + FormatNumber(c(j, i)));
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(c);
  const double min_ev = es.eigenvalues()(0);
  if (semidefinite_ok) {
    if (min_ev < -1e-12 * scale)
      throw ValidationError(field, "not positive semi-definite (smallest eigenvalue " + FormatNumber(min_ev) + ")");
    return;
  }
  if (!(min_ev > 0.0))
    throw ValidationError(field, "not positive definite (smallest eigenvalue " + FormatNumber(min_ev) + ")");
}

void Gaussian3::Validate(const std::string& name) const {
  for (int i = 0; i < 3; ++i)
    if (!std::isfinite(mean(i)))
      throw ValidationError(name + ".mean[" + std::to_string(i) + "]", "not finite (" + FormatNumber(mean(i)) + ")");
  ValidateCovariance(covariance, name + ".covariance");
}

double Gaussian3::Mahalanobis2(const Eigen::Vector3d& x) const {
  Eigen::Vector3d d = x - mean;
  d.z() = WrapAngle(d.z());
  return d.dot(covariance.ldlt().solve(d));
}

double Gaussian3::LogDensity(const Eigen::Vector3d& x) const {
  const Eigen::LLT<Eigen::Matrix3d> llt(covariance);
  Eigen::Vector3d d = x - mean;
  d.z() = WrapAngle(d.z());
  const Eigen::Vector3d z = llt.matrixL().solve(d);
  const double log_det = 2.0 * llt.matrixL().toDenseMatrix().diagonal().array().log().sum();
  return -0.5 * (z.squaredNorm() + log_det + 3.0 * std::log(2.0 * std::numbers::pi));
}

void GaussianMixture::Validate(const std::string& name) const {
  if (components.empty()) throw ValidationError(name + ".components", "empty");
  double total = 0.0;
  for (std::size_t i = 0; i < components.size(); ++i) {
    const std::string c = name + ".components[" + std::to_string(i) + "]";
    const double w = components[i].weight;
    if (!std::isfinite(w) || w < 0.0) throw ValidationError(c + ".weight", "must be finite and >= 0 (" + FormatNumber(w) + ")");
    total += w;
    components[i].gaussian.Validate(c);
  }
  if (std::abs(total - 1.0) > 1e-6)
    throw ValidationError(name + ".components[].weight", "weights sum to " + FormatNumber(total) + ", not 1");
}

Gaussian3 GaussianMixture::MomentMatched() const {
  assert(!components.empty());
  const double ref = components.front().gaussian.mean.z();
  double total = 0.0;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& c : components) {
    Eigen::Vector3d m = c.gaussian.mean;
    m.z() = ref + WrapAngle(m.z() - ref);
    mean += c.weight * m;
    total += c.weight;
  }
  mean /= total;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& c : components) {
    Eigen::Vector3d d = c.gaussian.mean - mean;
    d.z() = WrapAngle(d.z());
    cov += c.weight * (c.gaussian.covariance + d * d.transpose());
  }
  cov /= total;
  mean.z() = WrapAngle(mean.z());
  return {mean, 0.5 * (cov + cov.transpose())};
}

std::size_t GaussianMixture::MostLikely() const {
  assert(!components.empty());
  std::size_t best = 0;
  for (std::size_t i = 1; i < components.size(); ++i)
    if (components[i].weight > components[best].weight) best = i;
  return best;
}

void GaussianMixture::Normalize() {
  double total = 0.0;
  for (const auto& c : components) total += c.weight;
  assert(total > 0.0);
  for (auto& c : components) c.weight /= total;
}

}  // namespace palletdock
