/// @file
/// Reeds-Shepp curves: the shortest path of a car-like vehicle that drives forward and
/// in reverse with a bounded curvature (Reeds & Shepp, "Optimal paths for a car that
/// goes both forwards and backwards", Pacific J. Math. 1990). The 48 words are found
/// from the paper's base formulas 8.1-8.11 (families CSC, CCC, CCCC, CCSC, CCSCC) and
/// their time-flip, reflection and backwards symmetries, as OMPL's
/// ReedsSheppStateSpace organises them. Used by the simulated vehicle's controller and
/// by the planner's kinematic costs. docs/sim-vehicle.md gives the equations.
///
/// Frames: poses are X_WA (the start) and X_WB (the goal) in any common frame W; the
/// vehicle frame has x forward, y left, and the path's reference point is the
/// vehicle's controlled point (mid load-wheel axis).
#pragma once

#include <array>
#include <string>
#include <vector>

#include "palletdock/model/se2.h"

namespace palletdock {

/// Steering of one Reeds-Shepp segment: a left arc (curvature +1/R), a straight, a
/// right arc (curvature -1/R).
enum class ReedsSheppSteer { kLeft, kStraight, kRight };

/// One segment: its steering and its signed length along the path in metres
/// (negative: driven in reverse).
struct ReedsSheppSegment {
  ReedsSheppSteer steer{ReedsSheppSteer::kStraight};
  double length_m{0.0};
  /// Signed curvature of the segment, 1/m (+1/R left, -1/R right, 0 straight).
  double Curvature(double turning_radius_m) const;
};

/// A Reeds-Shepp path from a start pose: at most five segments.
class ReedsSheppPath {
 public:
  static constexpr int kMaxSegments = 5;

  ReedsSheppPath() = default;
  /// @throws ValidationError if the radius is not finite and > 0, the start is not
  /// finite, or more than kMaxSegments segments are given.
  ReedsSheppPath(const Pose2& X_WA, double turning_radius_m, const std::vector<ReedsSheppSegment>& segments);

  const Pose2& start() const { return X_WA_; }
  double turning_radius_m() const { return radius_m_; }
  int num_segments() const { return count_; }
  const ReedsSheppSegment& segment(int i) const { return segments_[static_cast<std::size_t>(i)]; }
  std::vector<ReedsSheppSegment> segments() const;

  /// Total driven length, metres (sum of |segment lengths|).
  double Length() const;
  /// Number of changes of driving direction (cusps) along the path.
  int Cusps() const;
  /// The pose after driving `s_m` metres of path (0 <= s_m <= Length(); clamped), in W.
  Pose2 PoseAt(double s_m) const;
  /// The end pose, in W.
  Pose2 End() const { return PoseAt(Length()); }
  /// Poses along the path in W, at most `step_m` apart in path length, including the
  /// start, every segment boundary and the end.
  /// @throws ValidationError if step_m is not finite and > 0.
  std::vector<Pose2> Sample(double step_m) const;
  /// The word with signs, e.g. "L+0.52 S-1.10 R+0.31" (lengths in metres).
  std::string Describe() const;

 private:
  Pose2 X_WA_{};
  double radius_m_{1.0};
  std::array<ReedsSheppSegment, kMaxSegments> segments_{};
  int count_{0};
};

/// The pose reached from X_WA after one segment of signed length `length_m` with
/// steering `steer` on a turning radius `turning_radius_m` (exact arc geometry).
Pose2 AdvanceAlongSegment(const Pose2& X_WA, ReedsSheppSteer steer, double length_m, double turning_radius_m);

/// The shortest Reeds-Shepp path from X_WA to X_WB for the minimum turning radius.
/// Zero-length segments are dropped; identical poses give an empty path.
/// @throws ValidationError (field "turning_radius_m", "X_WA" or "X_WB") if the radius is
/// not finite and > 0 or a pose is not finite.
ReedsSheppPath ShortestReedsShepp(const Pose2& X_WA, const Pose2& X_WB, double turning_radius_m);

/// The length of that path in metres, without building it (the planner's cost).
/// @throws ValidationError as ShortestReedsShepp.
double ReedsSheppDistance(const Pose2& X_WA, const Pose2& X_WB, double turning_radius_m);

}  // namespace palletdock
