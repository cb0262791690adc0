/// @file
/// The belief the estimator publishes: the Gaussian mixture over the pallet's pose in
/// the vehicle frame, when it holds, and the region of interest perception should
/// search in the next frame.
#pragma once

#include <cstdint>
#include <string>

#include "palletdock/model/gaussian.h"

namespace palletdock {

struct Belief {
  std::uint64_t sequence{0};
  double time_s{0.0};         ///< the time the belief refers to
  GaussianMixture mixture{};  ///< pallet pose X_VP, vehicle frame
  /// The predicted pose and covariance for perception's region of interest (the
  /// moment-matched mixture, usually).
  Gaussian3 roi{};
  bool lost{false};           ///< the track is lost (too many misses)
  std::string lost_reason{};
};

}  // namespace palletdock
