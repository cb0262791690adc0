#include "palletdock/model/measurement_model.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include <cmath>
#include <Eigen/LU>
#include <vector>

#include "palletdock/model/docking.h"

namespace palletdock {
namespace {

MeasurementModel Default(bool calibration = true) {
  SensorNoise n;
  n.calibration_error = calibration;
  return {CameraParams{}, PalletDescription{}, n};
}

// The seed's sensor: constant pixel noise (eq. 8), no range term on the rows and edge
// noise that does not grow with depth.
MeasurementModel SeedNoise(bool calibration = true) {
  SensorNoise n;
  n.calibration_error = calibration;
  n.row_sigma_per_m_px = 0.0;
  n.edge_sigma_depth_exponent = 0.0;
  return {CameraParams{}, PalletDescription{}, n};
}

// Least-squares slope of log(y) against log(x).
double LogSlope(const std::vector<double>& x, const std::vector<double>& y) {
  double mx = 0, my = 0;
  for (std::size_t i = 0; i < x.size(); ++i) mx += std::log(x[i]) / x.size(), my += std::log(y[i]) / x.size();
  double sxy = 0, sxx = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    sxy += (std::log(x[i]) - mx) * (std::log(y[i]) - my);
    sxx += (std::log(x[i]) - mx) * (std::log(x[i]) - mx);
  }
  return sxy / sxx;
}

std::vector<double> Ranges() {
  std::vector<double> r;
  for (double x = 1.0; x <= 4.0 + 1e-9; x += 0.25) r.push_back(x);
  return r;
}

TEST(MeasurementModel, SeesAllThreeBlocksOnAxisOverTheWorkingRange) {
  const MeasurementModel m = Default();
  for (double r : Ranges()) {
    const FrameView v = m.View({r, 0.0, 0.0});
    EXPECT_TRUE(v.all_blocks_visible) << r << ": " << v.reason;
    // Samples on the flat faces: about f (sum of flat widths) / x_c (seed's n = f b / x_c).
    const double flat = 0.08 + 0.125 + 0.08;
    EXPECT_NEAR(v.Samples(), 1400.0 * flat / r, 4.0) << r;
  }
}

TEST(MeasurementModel, LosesTheOuterBlockWhenItLeavesTheImage) {
  const MeasurementModel m = Default();
  const FrameView v = m.View({1.0, 0.25, 0.0});
  EXPECT_FALSE(v.all_blocks_visible);
  EXPECT_NE(v.reason.find("outside the image"), std::string::npos) << v.reason;
}

TEST(MeasurementModel, PerSampleRangeResolutionGrowsAsRangeSquared) {
  // |dx/dq| = x_c^2 / (f h): the exponent is 2 up to the h sin(phi) offset in x_c.
  const MeasurementModel m = Default();
  std::vector<double> r, s;
  for (double x : Ranges()) {
    const auto uv = m.camera().Project({x, 0.0});
    r.push_back(x);
    s.push_back(std::sqrt(m.camera().PointCovariance(*uv, 0.0, m.noise().row_sigma_px)(0, 0)));
  }
  EXPECT_NEAR(LogSlope(r, s), 2.0, 0.1);
  const auto uv1 = m.camera().Project({1.0, 0.0}), uv39 = m.camera().Project({3.9, 0.0});
  const double ratio = std::sqrt(m.camera().PointCovariance(*uv39, 0.0, 0.1)(0, 0) /
                                 m.camera().PointCovariance(*uv1, 0.0, 0.1)(0, 0));
  EXPECT_NEAR(ratio, 15.0, 1.0);  // BRIEF: "varies by a factor of about 15"
  EXPECT_NEAR(s.front(), 0.5e-3, 0.05e-3);  // BRIEF: ~0.5 mm at 1 m
}

TEST(MeasurementModel, FrameFollowsTheSeedsLaws) {
  // Random part: cross range ~ r (edges), orientation ~ r^2.5 (n ~ 1/r samples of
  // r^2 resolution, lever arm a); range between 2 and 2.5 (docs/design.md). These laws
  // are those of the seed's constant pixel noise.
  const MeasurementModel m = SeedNoise(false);
  std::vector<double> r, sx, sy, st, vol;
  for (double x : Ranges()) {
    const MeasurementPrediction p = m.Predict({x, 0.0, 0.0});
    ASSERT_TRUE(p.valid);
    r.push_back(x);
    sx.push_back(std::sqrt(p.random(0, 0)));
    sy.push_back(std::sqrt(p.random(1, 1)));
    st.push_back(std::sqrt(p.random(2, 2)));
    vol.push_back(std::sqrt(p.random.determinant()));
  }
  EXPECT_NEAR(LogSlope(r, sy), 1.0, 0.2);
  EXPECT_NEAR(LogSlope(r, st), 2.5, 0.25);
  const double ex = LogSlope(r, sx);
  EXPECT_GE(ex, 2.0 - 0.1);
  EXPECT_LE(ex, 2.5 + 0.1);
  // Uncertainty volume over 1..4 m: the seed's "factor of about 1000". The model's
  // laws give r^(ex+1+2.5) = 4^6 ~ 4000 for independent samples; we accept the order
  // of magnitude, 10^3 +- 0.7 decades.
  const double decades = std::log10(vol.back() / vol.front());
  EXPECT_NEAR(decades, 3.0, 0.7);
}

TEST(MeasurementModel, RenderedSensorsCrossRangeGrowsAsRangeToTheEdgeExponentPlusOne) {
  // Default noise: edges located over f 0.042 m / x_c rows of a face whose contrast
  // falls with range, so their pixel std grows as x_c^0.69 (SensorNoise::EdgeSigmaPx,
  // fitted to the rendered frames) and y, edge-limited, as r^1.69 (docs/design.md).
  const MeasurementModel m = Default(false);
  EXPECT_NEAR(m.noise().EdgeSigmaPx(4.0), 0.285, 1e-12);
  EXPECT_NEAR(m.noise().EdgeSigmaPx(1.0), 0.285 * std::pow(0.25, 0.69), 1e-12);
  EXPECT_NEAR(m.noise().RowSigmaPx(4.0), std::sqrt(0.01 + 0.064 * 0.064), 1e-12);
  std::vector<double> r, sy;
  for (double x : Ranges()) {
    const MeasurementPrediction p = m.Predict({x, 0.0, 0.0});
    ASSERT_TRUE(p.valid);
    r.push_back(x);
    sy.push_back(std::sqrt(p.random(1, 1)));
  }
  EXPECT_NEAR(LogSlope(r, sy), 1.69, 0.2);
}

TEST(MeasurementModel, RandomPartAgreesWithTheCramerRaoBound) {
  // The seed's per-block structure ignores the coupling between an edge's position
  // and the block's depth and the orientation the edges carry; at these poses that
  // changes each std by under 15 %.
  const MeasurementModel m = Default(false);
  for (const Pose2 X : {Pose2{1.0, 0.0, 0.0}, Pose2{2.0, 0.1, 0.2}, Pose2{3.0, -0.2, -0.3}, Pose2{4.0, 0.0, 0.1}}) {
    const MeasurementPrediction p = m.Predict(X), c = m.CramerRaoBound(X);
    ASSERT_TRUE(p.valid && c.valid) << p.reason << c.reason;
    for (int i = 0; i < 3; ++i)
      EXPECT_NEAR(std::sqrt(p.random(i, i) / c.random(i, i)), 1.0, 0.15) << "pose " << X.x << " axis " << i;
  }
}

TEST(MeasurementModel, CalibrationTermDoesNotAverageOutOverFrames) {
  const MeasurementModel m = Default(true);
  const MeasurementPrediction p = m.Predict({2.0, 0.0, 0.0});
  ASSERT_TRUE(p.valid);
  EXPECT_GT(p.systematic(0, 0), 0.0);
  const Eigen::Matrix3d c100 = p.Covariance(100);
  EXPECT_NEAR(c100(0, 0), p.random(0, 0) / 100 + p.systematic(0, 0), 1e-15);
  EXPECT_GE(c100(0, 0), p.systematic(0, 0));
}

// The edges' common error at one posture (edge_pose_share of their variance) is part of
// the one-frame random covariance and does not average over the frames taken there.
TEST(MeasurementModel, EdgesCommonErrorAtAPostureDoesNotAverageOverItsFrames) {
  for (const double share : {0.0, 0.5, 0.9}) {
    SensorNoise n;
    n.calibration_error = false;
    n.edge_pose_share = share;
    const MeasurementModel m(CameraParams{}, PalletDescription{}, n);
    const MeasurementPrediction p = m.Predict({2.5, 0.1, 0.05});
    ASSERT_TRUE(p.valid);
    // PSD, and no more than the random part it belongs to.
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> a(p.per_posture), b(p.random - p.per_posture);
    EXPECT_GE(a.eigenvalues().minCoeff(), -1e-18);
    EXPECT_GE(b.eigenvalues().minCoeff(), -1e-18);
    // The cross range comes from the edges: its common part is close to the share.
    EXPECT_NEAR(p.per_posture(1, 1) / p.random(1, 1), share, 0.1);
    const Eigen::Matrix3d c3 = p.Covariance(3);
    EXPECT_NEAR(c3(1, 1), (p.random(1, 1) - p.per_posture(1, 1)) / 3 + p.per_posture(1, 1), 1e-15);
  }
}

TEST(MeasurementModel, CalibrationSensitivityMatchesARefitWithTheTrueCamera) {
  // Triangulation x = h (f cos - q sin) / (q cos + f sin) is proportional to h at
  // fixed pixels: a true baseline larger by dh makes the nominal estimate shrink by
  // x dh / h. (Exact for the stripe rows alone; with the seed's constant noise the
  // edges' weight is small enough for 2 %.)
  const MeasurementModel m = SeedNoise(true);
  const Eigen::Matrix<double, 3, 4> s = m.CalibrationSensitivity({2.0, 0.0, 0.0});
  EXPECT_NEAR(s(0, 0), -2.0 / 0.15, 0.02 * 2.0 / 0.15);
  // A true mounting yaw d rotates the whole view the other way in the nominal frame:
  // y bias = -x d, theta bias = -d.
  EXPECT_NEAR(s(1, 3), -2.0, 0.05);
  EXPECT_NEAR(s(2, 3), -1.0, 0.02);
}

TEST(Docking, CrossRangeAtTheDockingPointGrowsWithMeasurementRange) {
  // The seed's Fig. 7: a far measurement leaves a larger cross-range error at D.
  const MeasurementModel m = Default(true);
  double last = 0.0;
  for (double r : {1.5, 2.0, 3.0, 4.0}) {
    const MeasurementPrediction p = m.Predict({r, 0.0, 0.0});
    const Eigen::Matrix3d dock = DockingPointCovariance({r, 0.0, 0.0}, p.Covariance(1), 1.0);
    EXPECT_GT(dock(1, 1), last);
    last = dock(1, 1);
  }
}

TEST(Docking, FinalErrorIsZeroWhenAlignedAndDrivenExactly) {
  const Eigen::Vector3d e = FinalError({1.0, 0.0, 0.0}, 1.0);
  EXPECT_NEAR(e.norm(), 0.0, 1e-12);
  // A heading error eps at the docking point: 1 m of straight drive moves the
  // reference point sideways by sin(eps), the seed's 1 mm per mrad.
  const double eps = 0.01;
  const Eigen::Vector3d g = FinalError(Inverse(Pose2{-1.0, 0.0, eps}), 1.0);
  EXPECT_NEAR(g.x(), -1.0 + std::cos(eps), 1e-12);
  EXPECT_NEAR(g.y(), std::sin(eps), 1e-12);
  EXPECT_NEAR(g.z(), eps, 1e-12);
}

}  // namespace
}  // namespace palletdock

namespace palletdock {
namespace {

TEST(MeasurementModel, ThinnedViewGivesTheSameCovarianceWithinOnePercent) {
  const MeasurementModel m = Default(true);
  for (const Pose2 X : {Pose2{1.0, 0.02, 0.1}, Pose2{2.5, -0.1, -0.2}, Pose2{3.8, 0.0, 0.05}}) {
    const MeasurementPrediction full = m.Predict(X, 0), thin = m.Predict(X, 16);
    ASSERT_TRUE(full.valid && thin.valid);
    EXPECT_EQ(full.samples, thin.samples);
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(thin.random(i, i) / full.random(i, i), 1.0, 0.01) << X.x << " axis " << i;
      // 1.5 %: the rows' std now varies along a face with its depth (RowSigmaPx), which the
      // thinned columns sample; measured 1.1 % at worst.
      EXPECT_NEAR(thin.systematic(i, i) / full.systematic(i, i), 1.0, 0.015) << X.x << " axis " << i;
    }
  }
}

}  // namespace
}  // namespace palletdock
