#include "palletdock/model/camera.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace palletdock {
namespace {

CameraParams Mounted() {
  CameraParams p;  // BRIEF defaults, with a mounting offset and yaw to exercise them
  p.mount_x_m = 0.2;
  p.mount_y_m = -0.05;
  p.mount_yaw_rad = 0.03;
  return p;
}

TEST(RangeCamera, ProjectionFollowsEquation13) {
  const RangeCamera cam(CameraParams{});
  const double phi = 5.0 * M_PI / 180.0, h = 0.15, f = 1400.0;
  const double x = 2.0, y = 0.3;
  const double xc = x * std::cos(phi) + h * std::sin(phi);
  const auto uv = cam.Project({x, y});
  ASSERT_TRUE(uv);
  EXPECT_NEAR(uv->x(), 639.5 - f * y / xc, 1e-9);
  EXPECT_NEAR(uv->y(), 479.5 + f * (h * std::cos(phi) - x * std::sin(phi)) / xc, 1e-9);
}

// A point at the pinhole's height lies on the horizontal ray through it: phi above the
// optical axis, row cy - f tan(phi), at any distance; at height 0 it is Project's.
TEST(RangeCamera, ProjectionAboveThePlaneMeetsItsClosedForms) {
  const RangeCamera cam(Mounted());
  const CameraParams& p = cam.params();
  for (const double x : {1.0, 2.5, 4.0}) {
    const Eigen::Vector2d ahead_V = Eigen::Vector2d(p.mount_x_m, p.mount_y_m) +
                                    x * Eigen::Vector2d(std::cos(p.mount_yaw_rad), std::sin(p.mount_yaw_rad));
    const auto level = cam.ProjectAbovePlane(ahead_V, p.baseline_m);
    ASSERT_TRUE(level);
    EXPECT_NEAR(level->x(), p.cx_px, 1e-9);
    EXPECT_NEAR(level->y(), p.cy_px - p.focal_px * std::tan(p.tilt_rad), 1e-9);
    const Eigen::Vector2d q_V = ahead_V + Eigen::Vector2d(0.1, 0.3);
    const auto on_plane = cam.ProjectAbovePlane(q_V, 0.0), projected = cam.Project(q_V);
    ASSERT_TRUE(on_plane && projected);
    EXPECT_NEAR((*on_plane - *projected).norm(), 0.0, 1e-9);
    const auto above = cam.ProjectAbovePlane(q_V, 0.04);  // higher in the image
    ASSERT_TRUE(above);
    EXPECT_LT(above->y(), projected->y());
  }
}

TEST(RangeCamera, TriangulationInvertsProjectionTo1e9m) {
  const RangeCamera cam(Mounted());
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> xs(0.8, 4.5), ys(-1.0, 1.0);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector2d p(xs(rng), ys(rng));
    const auto uv = cam.Project(p);
    ASSERT_TRUE(uv);
    const auto back = cam.Triangulate(*uv);
    ASSERT_TRUE(back);
    EXPECT_LT((*back - p).norm(), 1e-9);
  }
}

TEST(RangeCamera, ProjectionJacobianMatchesFiniteDifferences) {
  const RangeCamera cam(Mounted());
  for (const Eigen::Vector2d& p : {Eigen::Vector2d(1.0, 0.2), Eigen::Vector2d(2.5, -0.6), Eigen::Vector2d(4.0, 0.9)}) {
    Eigen::Matrix2d j, num;
    ASSERT_TRUE(cam.Project(p, &j));
    for (int c = 0; c < 2; ++c) {
      Eigen::Vector2d h = Eigen::Vector2d::Zero();
      h(c) = 1e-7;
      num.col(c) = (*cam.Project(p + h) - *cam.Project(p - h)) / 2e-7;
    }
    EXPECT_LT((num - j).cwiseAbs().maxCoeff(), 1e-5 * j.cwiseAbs().maxCoeff());
  }
}

TEST(RangeCamera, TriangulationJacobianMatchesFiniteDifferences) {
  const RangeCamera cam(Mounted());
  for (const Eigen::Vector2d& uv : {Eigen::Vector2d(100.0, 560.0), Eigen::Vector2d(640.0, 480.0),
                                   Eigen::Vector2d(1200.0, 400.0)}) {
    Eigen::Matrix2d j, num;
    ASSERT_TRUE(cam.Triangulate(uv, &j));
    for (int c = 0; c < 2; ++c) {
      Eigen::Vector2d h = Eigen::Vector2d::Zero();
      h(c) = 1e-4;
      num.col(c) = (*cam.Triangulate(uv + h) - *cam.Triangulate(uv - h)) / 2e-4;
    }
    EXPECT_LT((num - j).cwiseAbs().maxCoeff(), 1e-6 * j.cwiseAbs().maxCoeff()) << uv.transpose();
  }
}

TEST(RangeCamera, RowsAboveTheHorizonDoNotTriangulate) {
  const RangeCamera cam(CameraParams{});
  const double horizon = 479.5 - 1400.0 * std::tan(5.0 * M_PI / 180.0);
  EXPECT_FALSE(cam.Triangulate({640.0, horizon - 1.0}));
  EXPECT_TRUE(cam.Triangulate({640.0, horizon + 5.0}));
}

TEST(RangeCamera, PointCovarianceMatchesMonteCarloOfPixelNoise) {
  // 2e5 samples; the sample variance's relative std is sqrt(2/n) = 0.32 %, so a 2 %
  // tolerance is > 6 sigma; the map is non-linear in v, which adds O((s_v dv)^2) bias
  // far below that for s_v = 0.5 px.
  const RangeCamera cam(Mounted());
  const Eigen::Vector2d uv(300.0, 470.0);
  const double su = 0.3, sv = 0.5;
  const Eigen::Matrix2d model = cam.PointCovariance(uv, su, sv);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> nu(0.0, su), nv(0.0, sv);
  const int n = 200000;
  std::vector<Eigen::Vector2d> pts(n);
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (int i = 0; i < n; ++i) {
    pts[i] = *cam.Triangulate(uv + Eigen::Vector2d(nu(rng), nv(rng)));
    mean += pts[i] / n;
  }
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (const auto& p : pts) cov += (p - mean) * (p - mean).transpose() / (n - 1);
  EXPECT_NEAR(cov(0, 0) / model(0, 0), 1.0, 0.02);
  EXPECT_NEAR(cov(1, 1) / model(1, 1), 1.0, 0.02);
  const double rho_model = model(0, 1) / std::sqrt(model(0, 0) * model(1, 1));
  const double rho = cov(0, 1) / std::sqrt(cov(0, 0) * cov(1, 1));
  EXPECT_NEAR(rho, rho_model, 0.02);
}

TEST(RangeCamera, RejectsInvalidParametersNamingTheField) {
  CameraParams p;
  p.focal_px = -1.0;
  try {
    RangeCamera cam(p);
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()), "camera.focal_px: out of range (-1.000000)");
  }
}

}  // namespace
}  // namespace palletdock
