/// @file
/// Reduction of a Gaussian mixture over the relative posture: pruning of negligible
/// components and moment-preserving merging of close ones with Runnalls' upper bound
/// on the Kullback-Leibler discrimination the merge causes (A. R. Runnalls, "Kullback-
/// Leibler approach to Gaussian mixture reduction", IEEE T-AES 43(3), 2007). The
/// estimator reduces its mixture after every update; the planner may reuse it.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "palletdock/model/gaussian.h"

namespace palletdock::estimator {

/// Cross-covariance of a component's pose with the estimator's consider parameters (see
/// estimator.h): columns 0-3 the four calibration parameters (baseline, tilt, focal
/// length, mounting yaw), zero when they are not carried; columns 4-12 the pallet's
/// block sizes off nominal (PoseHypothesis::size_sensitivity's, zero for a pallet
/// without wear); columns 13-15 the measurement error common to the frames at the
/// current posture (x, y, theta), zero after a move.
inline constexpr int kConsiderParameters = 13;  ///< calibration and block sizes, fixed for a run
using ConsiderCross = Eigen::Matrix<double, 3, kConsiderParameters + 3>;

struct ReductionOptions {
  double prune_weight{1e-4};  ///< drop components whose normalised weight is below this
  double merge_cost{1e-3};    ///< merge pairs whose Runnalls cost is below this (nats)
  int max_components{8};      ///< then merge the cheapest pairs until at most this many remain

  /// Ceres style: false and a message naming the field when a value is out of range.
  bool IsValid(std::string* error) const;
};

/// The moment-preserving merge of `a` and `b`: weight w_a + w_b, mean and covariance
/// of the two-component mixture (theta of `b` taken relative to `a`'s, result
/// wrapped). The label is the heavier component's (its association history).
/// Precondition: w_a + w_b > 0.
MixtureComponent MergeComponents(const MixtureComponent& a, const MixtureComponent& b);

/// The same merge for the calibration cross-covariances: since every component shares
/// the calibration's zero mean, the merged cross-covariance is the weighted mean.
ConsiderCross MergeCross(double w_a, const ConsiderCross& c_a, double w_b, const ConsiderCross& c_b);

/// Runnalls' cost B(a, b) = 0.5 [(w_a + w_b) log det P_ab - w_a log det P_a - w_b log det P_b],
/// an upper bound on the KL discrimination of the mixture before from after the merge.
/// Weights as stored (normalise the mixture first for costs comparable to `merge_cost`).
double RunnallsCost(const MixtureComponent& a, const MixtureComponent& b);

struct ReductionSummary {
  int pruned{0};
  int merged{0};
};

/// Prunes, renormalises and merges `mixture` in place (components then sorted by
/// decreasing weight). The most likely component is never pruned. `cross`, when not
/// null, holds one cross-covariance per component and is reduced alongside.
/// Precondition: mixture not empty, weights sum to one, options valid.
ReductionSummary ReduceMixture(const ReductionOptions& options, GaussianMixture* mixture,
                               std::vector<ConsiderCross>* cross = nullptr);

}  // namespace palletdock::estimator
