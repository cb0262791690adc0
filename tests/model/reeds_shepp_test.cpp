#include "palletdock/model/reeds_shepp.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <numbers>
#include <ompl/base/spaces/ReedsSheppStateSpace.h>
#include <random>
#include <set>
#include <string>

#include "palletdock/model/gaussian.h"

namespace palletdock {
namespace {

using ompl::base::ReedsSheppStateSpace;

double OmplDistance(const Pose2& a, const Pose2& b, double radius) {
  const auto space = std::make_shared<ReedsSheppStateSpace>(radius);
  ompl::base::State* sa = space->allocState();
  ompl::base::State* sb = space->allocState();
  sa->as<ReedsSheppStateSpace::StateType>()->setXY(a.x, a.y);
  sa->as<ReedsSheppStateSpace::StateType>()->setYaw(a.theta);
  sb->as<ReedsSheppStateSpace::StateType>()->setXY(b.x, b.y);
  sb->as<ReedsSheppStateSpace::StateType>()->setYaw(b.theta);
  const double d = space->distance(sa, sb);
  space->freeState(sa);
  space->freeState(sb);
  return d;
}

// The signed word without lengths, e.g. "L+R-S-L-": which of the 48 words a path is.
std::string WordOf(const ReedsSheppPath& p) {
  std::string w;
  for (const ReedsSheppSegment& s : p.segments()) {
    w += s.steer == ReedsSheppSteer::kLeft ? 'L' : (s.steer == ReedsSheppSteer::kRight ? 'R' : 'S');
    w += s.length_m < 0.0 ? '-' : '+';
  }
  return w;
}

double PoseError(const Pose2& a, const Pose2& b) {
  return std::max(std::hypot(a.x - b.x, a.y - b.y), std::abs(WrapAngle(a.theta - b.theta)));
}

TEST(ReedsShepp, LengthsMatchOmplOnRandomPosePairs) {
  // 4000 pairs: half spread over +-6 m (long CSC paths), half within +-1.5 m of a
  // 1.3 m radius (the manoeuvring cases: CCC, CCCC, CCSC, CCSCC words with cusps).
  // Both implementations evaluate the same closed-form words in double precision,
  // so the lengths agree to roundoff; 1e-6 relative is the stated acceptance.
  std::mt19937_64 rng(2026);
  std::uniform_real_distribution<double> wide(-6.0, 6.0), near(-1.5, 1.5), yaw(-std::numbers::pi, std::numbers::pi),
      radius(0.5, 2.5);
  std::set<std::string> words;
  for (int i = 0; i < 4000; ++i) {
    const bool is_near = i % 2 == 1;
    auto pos = [&] { return is_near ? near(rng) : wide(rng); };
    const Pose2 a{pos(), pos(), yaw(rng)};
    const Pose2 b{pos(), pos(), yaw(rng)};
    const double r = i % 4 < 2 ? 1.3 : radius(rng);
    const double expect = OmplDistance(a, b, r);
    const ReedsSheppPath path = ShortestReedsShepp(a, b, r);
    ASSERT_NEAR(path.Length(), expect, 1e-6 * expect) << "pair " << i << " word " << path.Describe();
    ASSERT_NEAR(ReedsSheppDistance(a, b, r), path.Length(), 1e-12 * (1.0 + expect));
    // The path's end is the goal: exact arc geometry, so roundoff only.
    ASSERT_LT(PoseError(path.End(), b), 1e-6) << "pair " << i << " word " << path.Describe();
    const std::vector<Pose2> samples = path.Sample(0.05);
    ASSERT_LT(PoseError(samples.back(), b), 1e-6) << "pair " << i;
    ASSERT_LT(PoseError(samples.front(), a), 1e-12);
    words.insert(WordOf(path));
  }
  // The 48 signed words of Reeds & Shepp (CSC 8, CCC 12, CCCC 8, CCSC 16, CCSCC 4)
  // each occur at least once for this seed, and no other word does: a family lost, or
  // a symmetry with a wrong sign, would change the count.
  EXPECT_EQ(words.size(), 48u);
}

TEST(ReedsShepp, SimpleMotionsGiveTheirObviousWords) {
  const double r = 1.3;
  const ReedsSheppPath fwd = ShortestReedsShepp({0, 0, 0}, {2.0, 0, 0}, r);
  ASSERT_EQ(fwd.num_segments(), 1);
  EXPECT_EQ(fwd.segment(0).steer, ReedsSheppSteer::kStraight);
  EXPECT_NEAR(fwd.segment(0).length_m, 2.0, 1e-12);
  const ReedsSheppPath back = ShortestReedsShepp({0, 0, 0}, {-0.7, 0, 0}, r);
  ASSERT_EQ(back.num_segments(), 1);
  EXPECT_NEAR(back.segment(0).length_m, -0.7, 1e-12);
  EXPECT_EQ(back.Cusps(), 0);
  // A quarter circle to the left: L+ of length pi R / 2.
  const ReedsSheppPath quarter = ShortestReedsShepp({0, 0, 0}, {r, r, std::numbers::pi / 2}, r);
  ASSERT_EQ(quarter.num_segments(), 1);
  EXPECT_EQ(quarter.segment(0).steer, ReedsSheppSteer::kLeft);
  EXPECT_NEAR(quarter.segment(0).length_m, std::numbers::pi * r / 2, 1e-9);
  // A pure sideways offset needs reversing: at least one cusp.
  EXPECT_GE(ShortestReedsShepp({0, 0, 0}, {0, 0.3, 0}, r).Cusps(), 1);
  EXPECT_EQ(ShortestReedsShepp({1, 2, 3}, {1, 2, 3}, r).Length(), 0.0);
}

TEST(ReedsShepp, SamplesAreAtMostOneStepApartAlongThePath) {
  const ReedsSheppPath path = ShortestReedsShepp({0, 0, 0.2}, {0.4, -1.1, 2.5}, 1.3);
  const double step = 0.07;
  const std::vector<Pose2> samples = path.Sample(step);
  // Chord <= arc <= step between consecutive samples, and their number covers the length.
  for (std::size_t i = 1; i < samples.size(); ++i)
    EXPECT_LE(std::hypot(samples[i].x - samples[i - 1].x, samples[i].y - samples[i - 1].y), step + 1e-12);
  EXPECT_GE(static_cast<double>(samples.size() - 1), path.Length() / step);
  // PoseAt agrees with the samples at a segment boundary.
  const double s0 = std::abs(path.segment(0).length_m);
  const Pose2 boundary = AdvanceAlongSegment(path.start(), path.segment(0).steer, path.segment(0).length_m, 1.3);
  EXPECT_LT(PoseError(path.PoseAt(s0), boundary), 1e-12);
}

TEST(ReedsShepp, RejectsBadInputNamingTheField) {
  try {
    ShortestReedsShepp({0, 0, 0}, {1, 0, 0}, 0.0);
    FAIL() << "radius 0 accepted";
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), "turning_radius_m");
  }
  try {
    ReedsSheppDistance({0, 0, 0}, {std::nan(""), 0, 0}, 1.0);
    FAIL() << "NaN goal accepted";
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), "X_WB");
  }
  EXPECT_THROW(ShortestReedsShepp({0, 0, 0}, {1, 0, 0}, 1.0).Sample(0.0), ValidationError);
}

}  // namespace
}  // namespace palletdock
