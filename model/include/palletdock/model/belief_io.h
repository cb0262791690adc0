/// @file
/// The belief file (JSON) that `palletdock plan` reads and the demo writes:
///   {"components": [{"weight": 1.0, "mean": [x_m, y_m, theta_rad],
///                    "covariance": [[..3..], [..3..], [..3..]], "label": "optional"}]}
/// The mixture is the pallet's pose in the vehicle frame. docs/planner.md documents it.
#pragma once

#include <string>

#include "palletdock/model/gaussian.h"

namespace palletdock {

/// @throws ValidationError naming the origin and the field (e.g.
/// "b.json: components[0].covariance[1][2]: must be a number").
GaussianMixture ParseBeliefJson(const std::string& text, const std::string& origin);
GaussianMixture LoadBeliefJson(const std::string& file);
std::string BeliefToJson(const GaussianMixture& mixture);

}  // namespace palletdock
