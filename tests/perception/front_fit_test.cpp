#include "palletdock/perception/front_fit.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <random>

#include "palletdock/model/gaussian.h"
#include "palletdock/model/measurement_model.h"

namespace palletdock::perception {
namespace {

MeasurementModel Model() {
  SensorNoise n;
  n.calibration_error = false;  // the bound covers the random pixel noise only
  return {CameraParams{}, PalletDescription{}, n};
}

// Features of MeasurementModel::View at X_VP with N(0, RowSigmaPx(x_c)^2) and
// N(0, EdgeSigmaPx(x_c)^2) noise: the fit's own input when the image stage is exact up
// to pixel noise.
void Sample(const MeasurementModel& m, const FrameView& view, std::mt19937_64& rng, std::vector<StripeSample>* s,
            std::vector<EdgeFeature>* e) {
  std::normal_distribution<double> unit(0.0, 1.0);
  s->clear();
  e->clear();
  for (const BlockView& bv : view.blocks) {
    for (std::size_t j = 0; j < bv.columns.size(); ++j) {
      const double sigma = m.noise().RowSigmaPx(m.camera().OpticalDepth(bv.points_V[j]));
      s->push_back({bv.columns[j], bv.rows[j] + sigma * unit(rng), bv.block});
    }
    for (int k = 0; k < 2; ++k) {
      const double sigma = m.noise().EdgeSigmaPx(m.camera().OpticalDepth(bv.edge_V[k]));
      e->push_back({bv.edge_uv[k].x() + sigma * unit(rng), bv.block, k, EdgeKind::kOuterCorner});
    }
  }
}

TEST(FrontFit, RecoversTheExactPoseFromNoiseFreeFeatures) {
  const MeasurementModel m = Model();
  const Pose2 truth{2.3, 0.05, 0.2};
  const FrameView view = m.View(truth);
  std::vector<StripeSample> s;
  std::vector<EdgeFeature> e;
  for (const BlockView& bv : view.blocks) {
    for (std::size_t j = 0; j < bv.columns.size(); ++j) s.push_back({bv.columns[j], bv.rows[j], bv.block});
    for (int k = 0; k < 2; ++k) e.push_back({bv.edge_uv[k].x(), bv.block, k, EdgeKind::kOuterCorner});
  }
  const FrontFitResult r = FitPalletFront(m.camera(), m.pallet(), m.noise(), s, e, {2.2, 0.0, 0.1});
  ASSERT_EQ(r.status, FrontFitStatus::kOk) << r.message;
  // Noise-free features: the solution is exact up to the solver's tolerance.
  EXPECT_NEAR(r.X_VP.x, truth.x, 1e-7);
  EXPECT_NEAR(r.X_VP.y, truth.y, 1e-7);
  EXPECT_NEAR(r.X_VP.theta, truth.theta, 1e-8);
  EXPECT_LT(r.chi2_samples + r.chi2_edges, 1e-6);
}

// The closed-form stripe-row Jacobian (the fit's stripe residuals) against central
// differences of PredictedStripeRow, an independent route through RangeCamera::Project.
// Step h: truncation error ~h^2 |v'|, rounding ~1e-16 |v| / h; with h = 1e-6 (m, rad)
// and |v| < 1e3 px both are below 1e-6 px per unit, far inside the 1e-5 relative bound.
TEST(FrontFit, StripeRowJacobianMatchesCentralDifferences) {
  const MeasurementModel m = Model();
  int checked = 0;
  for (const Pose2 X : {Pose2{1.0, 0.0, 0.0}, Pose2{2.3, 0.12, 0.25}, Pose2{3.9, -0.1, -0.3}}) {
    for (const BlockView& bv : m.View(X).blocks) {
      for (std::size_t j = 0; j < bv.columns.size(); j += 7) {
        const double u = bv.columns[j];
        const auto vj = StripeRowJacobian(m.camera(), X, u);
        ASSERT_TRUE(vj.has_value()) << "u " << u;
        EXPECT_NEAR(vj->first, PredictedStripeRow(m.camera(), m.pallet(), X, bv.block, u), 1e-9);
        const double h = 1e-6;
        for (int k = 0; k < 3; ++k) {
          Eigen::Vector3d plus = X.Vector(), minus = X.Vector();
          plus(k) += h;
          minus(k) -= h;
          const double numeric = (PredictedStripeRow(m.camera(), m.pallet(), Pose2::FromVector(plus), bv.block, u) -
                                  PredictedStripeRow(m.camera(), m.pallet(), Pose2::FromVector(minus), bv.block, u)) /
                                 (2.0 * h);
          EXPECT_NEAR(vj->second(k), numeric, 1e-5 * std::abs(numeric) + 1e-6) << "u " << u << " k " << k;
        }
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 30);
}

// A pose-only fit (uncertainty off) reaches the same pose as the full one and reports
// no covariance; a full fit from its pose (what the pipeline does) gives the covariance.
TEST(FrontFit, PoseOnlyFitFindsTheSamePoseWithoutUncertainty) {
  const MeasurementModel m = Model();
  std::mt19937_64 rng(11);
  const Pose2 truth{2.7, -0.04, 0.1};
  std::vector<StripeSample> s;
  std::vector<EdgeFeature> e;
  Sample(m, m.View(truth), rng, &s, &e);
  FrontFitOptions pose_only;
  pose_only.uncertainty = false;
  const FrontFitResult a = FitPalletFront(m.camera(), m.pallet(), m.noise(), s, e, {2.6, 0.0, 0.0}, pose_only);
  const FrontFitResult b = FitPalletFront(m.camera(), m.pallet(), m.noise(), s, e, {2.6, 0.0, 0.0});
  ASSERT_EQ(a.status, FrontFitStatus::kOk) << a.message;
  ASSERT_EQ(b.status, FrontFitStatus::kOk) << b.message;
  EXPECT_NEAR(a.X_VP.x, b.X_VP.x, 1e-9);
  EXPECT_NEAR(a.X_VP.y, b.X_VP.y, 1e-9);
  EXPECT_NEAR(a.X_VP.theta, b.X_VP.theta, 1e-10);
  EXPECT_TRUE(a.covariance.isZero(0.0));
  EXPECT_FALSE(a.has_calibration_sensitivity);
  EXPECT_GT(b.covariance.trace(), 0.0);
  const FrontFitResult c = FitPalletFront(m.camera(), m.pallet(), m.noise(), s, e, a.X_VP);
  ASSERT_EQ(c.status, FrontFitStatus::kOk) << c.message;
  // The edges are whitened at the start pose's depth (2.6 against about 2.7 m here, so
  // sqrt(2.7 / 2.6) - 1 = 1.9 % in an edge's std): the covariances agree to a few %.
  EXPECT_NEAR(c.X_VP.y, b.X_VP.y, 1e-6);
  for (int k = 0; k < 3; ++k)
    EXPECT_NEAR(std::sqrt(c.covariance(k, k)), std::sqrt(b.covariance(k, k)), 0.04 * std::sqrt(b.covariance(k, k)));
}

// Over n noisy samples the std of the pose error must match the Cramer-Rao bound, and
// the covariance the fit reports must match the empirical one. The sample std of n
// draws has relative std 1/sqrt(2n) (4.1 % for n = 300); the tolerance is 4 of those.
class FrontFitBound : public ::testing::TestWithParam<Pose2> {};

TEST_P(FrontFitBound, PoseErrorStdReachesTheCramerRaoBoundAndMatchesTheReportedCovariance) {
  const MeasurementModel m = Model();
  const Pose2 truth = GetParam();
  const FrameView view = m.View(truth);
  ASSERT_TRUE(view.all_blocks_visible) << view.reason;
  const MeasurementPrediction crlb = m.CramerRaoBound(truth);
  ASSERT_TRUE(crlb.valid);
  const int n = 300;
  std::mt19937_64 rng(42);
  std::vector<StripeSample> s;
  std::vector<EdgeFeature> e;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d sum2 = Eigen::Matrix3d::Zero(), reported = Eigen::Matrix3d::Zero();
  for (int i = 0; i < n; ++i) {
    Sample(m, view, rng, &s, &e);
    const Pose2 start{truth.x + 0.02, truth.y - 0.02, truth.theta + 0.03};
    const FrontFitResult r = FitPalletFront(m.camera(), m.pallet(), m.noise(), s, e, start);
    ASSERT_EQ(r.status, FrontFitStatus::kOk) << r.message;
    const Eigen::Vector3d err(r.X_VP.x - truth.x, r.X_VP.y - truth.y, WrapAngle(r.X_VP.theta - truth.theta));
    sum += err;
    sum2 += err * err.transpose();
    reported += r.covariance / n;
  }
  const Eigen::Vector3d mean = sum / n;
  const Eigen::Matrix3d cov = (sum2 - n * mean * mean.transpose()) / (n - 1);
  const double tol = 4.0 / std::sqrt(2.0 * n);
  for (int k = 0; k < 3; ++k) {
    const double sd = std::sqrt(cov(k, k)), bound = std::sqrt(crlb.random(k, k));
    EXPECT_NEAR(sd / bound, 1.0, tol) << "component " << k << " std " << sd << " bound " << bound;
    EXPECT_NEAR(std::sqrt(reported(k, k)) / sd, 1.0, tol) << "component " << k;
    // Unbiased: the mean error within 4 standard errors.
    EXPECT_LT(std::abs(mean(k)), 4.0 * sd / std::sqrt(n)) << "component " << k;
  }
}

INSTANTIATE_TEST_SUITE_P(WorkingRange, FrontFitBound,
                         ::testing::Values(Pose2{1.2, 0.0, 0.0}, Pose2{2.5, 0.05, 0.15}, Pose2{3.8, -0.1, -0.2}));

TEST(FrontFit, FitsBlockWidthsWithAPriorWithoutBiasingThePose) {
  const MeasurementModel m = Model();
  PalletDescription worn = m.pallet();
  worn.front_blocks[1].width_m = 0.150;  // the truth differs from the nominal description by 5 mm
  const MeasurementModel truth_model(m.camera().params(), worn, m.noise());
  const Pose2 truth{1.5, 0.0, 0.1};
  const FrameView view = truth_model.View(truth);
  std::vector<StripeSample> s;
  std::vector<EdgeFeature> e;
  for (const BlockView& bv : view.blocks) {
    for (std::size_t j = 0; j < bv.columns.size(); ++j) s.push_back({bv.columns[j], bv.rows[j], bv.block});
    for (int k = 0; k < 2; ++k) e.push_back({bv.edge_uv[k].x(), bv.block, k, EdgeKind::kOuterCorner});
  }
  FrontFitOptions o;
  o.width_prior_sigma_m = 0.01;
  const FrontFitResult r = FitPalletFront(m.camera(), m.pallet(), m.noise(), s, e, truth, o);
  ASSERT_EQ(r.status, FrontFitStatus::kOk) << r.message;
  // Noise-free edges pin the middle width: the prior (1 cm) pulls it by a fraction
  // (edge information per width ~ (f / x_c / 0.3 px)^2 / 2 >> 1 / 1 cm^2), well under 1 mm.
  EXPECT_NEAR(r.block_widths_m[1], 0.150, 1e-3);
  EXPECT_NEAR(r.X_VP.y, truth.y, 5e-4);
  // With the width held at the nominal value instead, the middle block's edges pull y
  // off by a fraction of the 5 mm: the fitted width removes that.
  const FrontFitResult fixed = FitPalletFront(m.camera(), m.pallet(), m.noise(), s, e, truth);
  EXPECT_LT(std::abs(r.X_VP.y - truth.y), std::abs(fixed.X_VP.y - truth.y) + 1e-9);
}

// The fit's calibration sensitivity predicts what a calibration error does to it:
// noise-free features drawn through a camera off by one sigma of each calibration
// parameter (and all four together), fitted with the nominal camera, move the pose by
// S delta up to the second-order term. That term is the first-order one times about
// delta / (the parameter's scale): under 1e-3 of it for these sigmas (tilt 1.7e-4 rad
// against the 5-degree view, baseline 1e-4 of 0.15 m, focal 1 of 1400 px); the
// tolerance is 2 % of |S delta| plus 1e-7 (the solver's) plus the mount yaw's own
// second-order term, x delta_yaw^2 / 2, where its first-order one is zero (x).
class FrontFitCalibration : public ::testing::TestWithParam<Pose2> {};

TEST_P(FrontFitCalibration, SensitivityPredictsThePoseChangeACalibrationErrorCauses) {
  const MeasurementModel m = Model();
  const Pose2 truth = GetParam();
  const SensorNoise sigmas;  // the default calibration sigmas
  const double sd[4] = {sigmas.baseline_sigma_m, sigmas.tilt_sigma_rad, sigmas.focal_sigma_px, sigmas.yaw_sigma_rad};
  for (int k = 0; k <= 4; ++k) {  // each parameter alone, then all four
    Eigen::Vector4d delta = Eigen::Vector4d::Zero();
    for (int q = 0; q < 4; ++q)
      if (k == 4 || q == k) delta(q) = (q % 2 == 0 ? 1.0 : -1.0) * sd[q];
    CameraParams true_camera = m.camera().params();
    true_camera.baseline_m += delta(0);
    true_camera.tilt_rad += delta(1);
    true_camera.focal_px += delta(2);
    true_camera.mount_yaw_rad += delta(3);
    const MeasurementModel seen(true_camera, m.pallet(), m.noise());
    const FrameView view = seen.View(truth);
    ASSERT_TRUE(view.all_blocks_visible) << view.reason;
    std::vector<StripeSample> s;
    std::vector<EdgeFeature> e;
    for (const BlockView& bv : view.blocks) {
      for (std::size_t j = 0; j < bv.columns.size(); ++j) s.push_back({bv.columns[j], bv.rows[j], bv.block});
      for (int side = 0; side < 2; ++side) e.push_back({bv.edge_uv[side].x(), bv.block, side, EdgeKind::kOuterCorner});
    }
    const FrontFitResult r = FitPalletFront(m.camera(), m.pallet(), m.noise(), s, e, truth);
    ASSERT_EQ(r.status, FrontFitStatus::kOk) << r.message;
    ASSERT_TRUE(r.has_calibration_sensitivity);
    const Eigen::Vector3d predicted = r.calibration_sensitivity * delta;
    const Eigen::Vector3d actual = r.X_VP.Vector() - truth.Vector();
    for (int a = 0; a < 3; ++a)
      EXPECT_NEAR(actual(a), predicted(a), 0.02 * std::abs(predicted(a)) + 1e-7 + truth.x * delta(3) * delta(3))
          << "parameter " << k << ", axis " << a << " at " << truth.x << " m";
  }
}

INSTANTIATE_TEST_SUITE_P(WorkingRange, FrontFitCalibration,
                         ::testing::Values(Pose2{1.2, 0.0, 0.0}, Pose2{2.5, 0.05, 0.15}, Pose2{3.8, -0.1, -0.2}));

// The fit's size sensitivity predicts what a worn pallet does to it: noise-free
// features of a pallet whose widths and bevels are off nominal by delta (about one
// wear sigma each), fitted with the nominal sizes and their wear priors, move the pose
// by S_size delta. Each block shows its left bevel's two edges and its right flat
// face's end: the edges alone cannot tell the sizes from the lateral position, so the
// priors share in the answer and the pose moves by millimetres. The response is linear in delta up to the geometry's second
// order, about delta / (the depth, 1-4 m) times the first: 1 % of it plus the solver's
// tolerance covers it. For a linear fit the MAP estimate's error is its
// noise part plus its prior part, so the reported covariance minus S Sigma S^T must
// stay positive semi-definite.
class FrontFitSizes : public ::testing::TestWithParam<Pose2> {};

TEST_P(FrontFitSizes, SensitivityPredictsThePoseChangeWornBlocksCause) {
  const MeasurementModel m = Model();
  const Pose2 truth = GetParam();
  const double wear = 0.004;
  const double delta[9] = {-0.005, 0.003, 0.004, 0.003, -0.004, -0.002, 0.005, 0.004, -0.003};
  std::vector<StripeSample> s;
  std::vector<EdgeFeature> e;
  const FrameView view = m.View(truth);
  ASSERT_TRUE(view.all_blocks_visible) << view.reason;
  for (const BlockView& bv : view.blocks)  // the faces do not depend on the sizes
    for (std::size_t j = 0; j < bv.columns.size(); ++j)
      if (std::abs(bv.points_V[j].y() - truth.TransformPoint({0.0, m.pallet().front_blocks[bv.block].center_y_m}).y()) <
          0.02)
        s.push_back({bv.columns[j], bv.rows[j], bv.block});
  for (int j = 0; j < 3; ++j) {
    const Block& b = m.pallet().front_blocks[j];
    const double w = b.width_m + delta[SizeWidthColumn(j)];
    auto edge = [&](int side, EdgeKind kind) {
      const double bevel = b.bevel_m + delta[SizeBevelColumn(j, side)];
      const auto uv = m.camera().Project(truth.TransformPoint(EdgePoint_P(b, w, bevel, side, kind)));
      ASSERT_TRUE(uv.has_value());
      e.push_back({uv->x(), j, side, kind});
    };
    edge(0, EdgeKind::kFlatEnd);
    edge(1, EdgeKind::kBevelOuter);
    edge(1, EdgeKind::kFlatEnd);
  }
  FrontFitOptions o;
  o.width_prior_sigma_m = wear;
  o.bevel_prior_sigma_m = wear;
  const FrontFitResult r = FitPalletFront(m.camera(), m.pallet(), m.noise(), s, e, truth, o);
  ASSERT_EQ(r.status, FrontFitStatus::kOk) << r.message;
  ASSERT_TRUE(r.has_size_sensitivity);
  Eigen::Matrix<double, 9, 1> d;
  for (int k = 0; k < 9; ++k) d(k) = delta[k];
  const Eigen::Vector3d predicted = r.size_sensitivity * d;
  const Eigen::Vector3d actual = r.X_VP.Vector() - truth.Vector();
  EXPECT_GT(predicted.head<2>().norm(), 1e-4) << "the worn sizes should move the pose";
  // x and y: 1 % of the predicted displacement's length (x is its small part when the
  // pallet faces the camera); theta: 1 % of its own.
  const double shift = predicted.head<2>().norm();
  for (int a = 0; a < 2; ++a) EXPECT_NEAR(actual(a), predicted(a), 0.01 * shift + 2e-7) << "axis " << a << " at " << truth.x;
  EXPECT_NEAR(actual(2), predicted(2), 0.01 * std::abs(predicted(2)) + 1e-7) << "theta at " << truth.x;
  const Eigen::Matrix3d rest = r.covariance - wear * wear * r.size_sensitivity * r.size_sensitivity.transpose();
  EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(rest).eigenvalues().minCoeff(),
            -1e-9 * r.covariance.norm());
  EXPECT_LT(r.log_size_prior, 0.0);
}

INSTANTIATE_TEST_SUITE_P(WorkingRange, FrontFitSizes,
                         ::testing::Values(Pose2{1.2, 0.0, 0.0}, Pose2{2.5, 0.05, 0.15}, Pose2{3.8, -0.1, -0.2}));

// A side's only edge is at one end of its bevel or the other; read as either end
// (kEitherEnd: the chamfer's midpoint, half the ends' distance added to its std) the
// fit's covariance covers it. Each block shows both ends of its right bevel and one end
// of its left, drawn 50/50, with pixel noise; for a linear fit whose weights match the
// errors' second moments E[e^T P^-1 e] = 3, and the mean of n = 400 draws has std
// sqrt(6 / n) = 0.12 (chi-square, 3 dof), so 4 stds: 0.5. Read as the bevel's outer end
// always, the same frames give a NEES far above that (7.3).
TEST(FrontFit, EitherEndEdgesKeepTheFitConsistent) {
  const MeasurementModel m = Model();
  const Pose2 truth{2.0, 0.03, 0.1};
  const FrameView view = m.View(truth);
  ASSERT_TRUE(view.all_blocks_visible) << view.reason;
  std::mt19937_64 rng(17);
  std::normal_distribution<double> unit(0.0, 1.0);
  std::bernoulli_distribution coin(0.5);
  const int n = 400;
  double nees_either = 0.0, nees_outer = 0.0;
  for (int t = 0; t < n; ++t) {
    std::vector<StripeSample> s;
    std::vector<EdgeFeature> either, outer;
    for (const BlockView& bv : view.blocks)
      for (std::size_t j = 0; j < bv.columns.size(); ++j) {
        const double sigma = m.noise().RowSigmaPx(m.camera().OpticalDepth(bv.points_V[j]));
        s.push_back({bv.columns[j], bv.rows[j] + sigma * unit(rng), bv.block});
      }
    for (int j = 0; j < 3; ++j) {
      const Block& b = m.pallet().front_blocks[j];
      const double sigma = m.noise().EdgeSigmaPx(m.camera().OpticalDepth(truth.TransformPoint({0.0, b.center_y_m})));
      auto column = [&](int side, EdgeKind kind) {
        return m.camera().Project(truth.TransformPoint(EdgePoint_P(b, b.width_m, b.bevel_m, side, kind)))->x() +
               sigma * unit(rng);
      };
      for (EdgeKind kind : {EdgeKind::kBevelOuter, EdgeKind::kFlatEnd}) {
        const EdgeFeature e{column(0, kind), j, 0, kind};
        either.push_back(e);
        outer.push_back(e);
      }
      const double u = column(1, coin(rng) ? EdgeKind::kBevelOuter : EdgeKind::kFlatEnd);
      either.push_back({u, j, 1, EdgeKind::kEitherEnd});
      outer.push_back({u, j, 1, EdgeKind::kBevelOuter});
    }
    for (int k = 0; k < 2; ++k) {
      const FrontFitResult r = FitPalletFront(m.camera(), m.pallet(), m.noise(), s, k == 0 ? either : outer, truth);
      ASSERT_EQ(r.status, FrontFitStatus::kOk) << r.message;
      Eigen::Vector3d e = r.X_VP.Vector() - truth.Vector();
      (k == 0 ? nees_either : nees_outer) += e.dot(r.covariance.ldlt().solve(e)) / n;
    }
  }
  EXPECT_NEAR(nees_either, 3.0, 0.5);
  EXPECT_GT(nees_outer, 5.0) << "(3 + 16 of the mean's stds)";
}

// Frames taken at one posture share most of their edges' error (SensorNoise::
// edge_pose_share: the edge against the pixel grid does not move), so averaging K frames
// leaves posture_covariance + (covariance - posture_covariance) / K. Over M postures of
// K frames each, with each edge's error drawn as a common part (share sigma^2) and a
// fresh one, the std of the K-frame mean must match that on every axis; the sample std
// of M draws has relative std 1/sqrt(2M) (4.1 % for M = 300), the tolerance is 4 of them.
TEST(FrontFit, PostureCovarianceIsThePartThatFramesAtOnePostureDoNotAverageAway) {
  const MeasurementModel m = Model();
  const Pose2 truth{3.5, 0.05, 0.2};
  const FrameView view = m.View(truth);
  ASSERT_TRUE(view.all_blocks_visible) << view.reason;
  const double share = m.noise().edge_pose_share;
  ASSERT_GT(share, 0.5);
  const int postures = 300, frames = 3;
  std::mt19937_64 rng(23);
  std::normal_distribution<double> unit(0.0, 1.0);
  Eigen::Matrix3d sum2 = Eigen::Matrix3d::Zero(), R = Eigen::Matrix3d::Zero(), B = Eigen::Matrix3d::Zero();
  for (int p = 0; p < postures; ++p) {
    std::vector<double> common;
    for (const BlockView& bv : view.blocks)
      for (int k = 0; k < 2; ++k)
        common.push_back(std::sqrt(share) * m.noise().EdgeSigmaPx(m.camera().OpticalDepth(bv.edge_V[k])) * unit(rng));
    Eigen::Vector3d mean_error = Eigen::Vector3d::Zero();
    for (int f = 0; f < frames; ++f) {
      std::vector<StripeSample> s;
      std::vector<EdgeFeature> e;
      for (const BlockView& bv : view.blocks) {
        for (std::size_t j = 0; j < bv.columns.size(); ++j)
          s.push_back({bv.columns[j], bv.rows[j] + m.noise().RowSigmaPx(m.camera().OpticalDepth(bv.points_V[j])) * unit(rng),
                       bv.block});
        for (int k = 0; k < 2; ++k) {
          const double fresh = std::sqrt(1.0 - share) * m.noise().EdgeSigmaPx(m.camera().OpticalDepth(bv.edge_V[k]));
          e.push_back({bv.edge_uv[k].x() + common[e.size()] + fresh * unit(rng), bv.block, k, EdgeKind::kOuterCorner});
        }
      }
      const FrontFitResult r = FitPalletFront(m.camera(), m.pallet(), m.noise(), s, e, truth);
      ASSERT_EQ(r.status, FrontFitStatus::kOk) << r.message;
      ASSERT_TRUE(r.has_posture_covariance);
      mean_error += Eigen::Vector3d(r.X_VP.x - truth.x, r.X_VP.y - truth.y, WrapAngle(r.X_VP.theta - truth.theta)) / frames;
      R += r.covariance / (postures * frames);
      B += r.posture_covariance / (postures * frames);
    }
    sum2 += mean_error * mean_error.transpose() / postures;
  }
  // The common part is a part: covariance - posture_covariance stays positive semi-definite.
  EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(R - B).eigenvalues()(0), -1e-12 * R.norm());
  const Eigen::Matrix3d predicted = B + (R - B) / frames, naive = R / frames;
  const double tol = 4.0 / std::sqrt(2.0 * postures);
  for (int k = 0; k < 3; ++k)
    EXPECT_NEAR(std::sqrt(sum2(k, k) / predicted(k, k)), 1.0, tol) << "axis " << k;
  // The cross range comes from the edges: averaged as if independent, its std would be
  // well below what the frames give.
  EXPECT_LT(std::sqrt(naive(1, 1) / sum2(1, 1)), 1.0 - tol);
}

// A stripe under a background step: every row of a block's face shifted by one offset
// and tilted by one end-to-end difference, drawn once per frame with the stds the
// samples carry (StripeSample::common_row_sigma_px, common_tilt_sigma_px), on top of
// the per-sample noise. With one block alone the tilt turns the pose; the reported
// covariance must hold it: over n frames the std of each pose component against the
// reported one within 4 / sqrt(2 n); the same samples without the shared stds report a
// theta std well under what the frames give.
TEST(FrontFit, SharedRowErrorOfASteppedStripeIsInTheCovariance) {
  const MeasurementModel m = Model();
  const Pose2 truth{2.0, 0.05, 0.1};
  const FrameView view = m.View(truth);
  ASSERT_TRUE(view.all_blocks_visible) << view.reason;
  const BlockView& bv = view.blocks.front();
  const double sa = 0.3, st = 0.25;
  const double u_lo = *std::min_element(bv.columns.begin(), bv.columns.end());
  const double u_hi = *std::max_element(bv.columns.begin(), bv.columns.end());
  const double mid = 0.5 * (u_lo + u_hi), span = u_hi - u_lo;
  const int n = 300;
  std::mt19937_64 rng(57);
  std::normal_distribution<double> unit(0.0, 1.0);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d sum2 = Eigen::Matrix3d::Zero(), reported = Eigen::Matrix3d::Zero(), plain = Eigen::Matrix3d::Zero(),
                  posture = Eigen::Matrix3d::Zero();
  for (int i = 0; i < n; ++i) {
    const double a = sa * unit(rng), t = st * unit(rng);
    std::vector<StripeSample> s, s_plain;
    std::vector<EdgeFeature> e;
    for (std::size_t j = 0; j < bv.columns.size(); ++j) {
      const double sigma = m.noise().RowSigmaPx(m.camera().OpticalDepth(bv.points_V[j]));
      const double v = bv.rows[j] + a + t * (bv.columns[j] - mid) / span + sigma * unit(rng);
      s.push_back({bv.columns[j], v, bv.block, sa, st});
      s_plain.push_back({bv.columns[j], v, bv.block});
    }
    for (int k = 0; k < 2; ++k)
      e.push_back({bv.edge_uv[k].x() + m.noise().EdgeSigmaPx(m.camera().OpticalDepth(bv.edge_V[k])) * unit(rng),
                   bv.block, k, EdgeKind::kOuterCorner});
    const FrontFitResult r = FitPalletFront(m.camera(), m.pallet(), m.noise(), s, e, truth);
    const FrontFitResult rp = FitPalletFront(m.camera(), m.pallet(), m.noise(), s_plain, e, truth);
    ASSERT_EQ(r.status, FrontFitStatus::kOk) << r.message;
    ASSERT_EQ(rp.status, FrontFitStatus::kOk) << rp.message;
    // The shared stds change what is reported, not the estimate.
    ASSERT_NEAR(r.X_VP.theta, rp.X_VP.theta, 1e-12);
    const Eigen::Vector3d err(r.X_VP.x - truth.x, r.X_VP.y - truth.y, WrapAngle(r.X_VP.theta - truth.theta));
    sum += err;
    sum2 += err * err.transpose();
    reported += r.covariance / n;
    plain += rp.covariance / n;
    posture += (r.posture_covariance - rp.posture_covariance) / n;
  }
  const Eigen::Vector3d mean = sum / n;
  const Eigen::Matrix3d cov = (sum2 - n * mean * mean.transpose()) / (n - 1);
  const double tol = 4.0 / std::sqrt(2.0 * n);
  for (int k = 0; k < 3; ++k)
    EXPECT_NEAR(std::sqrt(reported(k, k) / cov(k, k)), 1.0, tol) << "component " << k;
  EXPECT_LT(std::sqrt(plain(2, 2) / cov(2, 2)), 1.0 - tol);
  // The shared error stays while the vehicle stands: the posture's part grows by it.
  EXPECT_NEAR(posture(2, 2), reported(2, 2) - plain(2, 2), 1e-9 * reported(2, 2));
}

TEST(FrontFit, ReportsUnobservableWhenOneBlockFaceHasNoEdges) {
  const MeasurementModel m = Model();
  const Pose2 truth{2.0, 0.0, 0.0};
  const FrameView view = m.View(truth);
  std::vector<StripeSample> s;
  for (const BlockView& bv : view.blocks)
    if (bv.block == 1)
      for (std::size_t j = 0; j < bv.columns.size(); ++j) s.push_back({bv.columns[j], bv.rows[j], bv.block});
  // Facing the camera squarely, a face line alone says nothing about the lateral position.
  const FrontFitResult r = FitPalletFront(m.camera(), m.pallet(), m.noise(), s, {}, truth);
  EXPECT_EQ(r.status, FrontFitStatus::kUnobservable);
  EXPECT_NE(r.message.find("do not determine"), std::string::npos) << r.message;
}

TEST(FrontFit, RejectsAnUnknownBlockIndex) {
  const MeasurementModel m = Model();
  std::vector<StripeSample> s{{600, 500, 0}, {601, 500, 0}, {602, 500, 7}};
  try {
    FitPalletFront(m.camera(), m.pallet(), m.noise(), s, {}, {2.0, 0.0, 0.0});
    FAIL() << "expected ValidationError";
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), "samples[2].block");
  }
}

}  // namespace
}  // namespace palletdock::perception
