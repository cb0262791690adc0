// The rendered stripe against the model library's projection, determinism, the true
// camera's calibration error.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <string>

#include "palletdock/model/camera.h"
#include "palletdock/model/scenario.h"
#include "palletdock/sim/renderer.h"
#include "palletdock/sim/scene.h"

namespace palletdock::sim {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

TEST(Renderer, NoiseFreeStripeCentreMatchesProjectionOfTheTrueHit) {
  Scenario s;  // calibration error on: the truth is projected by the true camera
  s.render.read_noise_dn = 0.0;
  s.render.speckle_contrast = 0.0;
  s.render.ambient = 0.0;  // no scene light: the red channel is the stripe alone
  s.scene.glints = 0;
  s.scene.load_boxes = 3;
  s.scene.red_distractors = 2;
  const Scene scene(s, 7);
  const TrueCamera camera = DrawTrueCamera(s.camera, s.sensor_noise, 7);
  const Renderer renderer(scene, camera, s.render);
  const RangeCamera true_cam(camera.params);
  const int K = static_cast<int>(std::ceil(4.0 * s.render.stripe_sigma_px)) + 1;
  int checked = 0, dim = 0;
  for (const Pose2 X_VP : {Pose2{1.5, 0.0, 0.0}, Pose2{2.5, 0.1, 10.0 * kDeg}, Pose2{3.5, -0.12, -15.0 * kDeg}}) {
    const RenderedFrame f = renderer.Render(X_VP, 3);
    for (int u = 0; u < f.image.cols; ++u) {
      const ColumnTruth& c = f.truth.columns[static_cast<std::size_t>(u)];
      if (!c.drawn) continue;
      const auto uv = true_cam.Project(c.p_V);
      ASSERT_TRUE(uv.has_value());
      EXPECT_NEAR(uv->x(), u, 1e-6);  // the hit lies on the column's ray
      EXPECT_NEAR(uv->y(), c.row_px, 1e-9);
      // 8-bit rounding (error std 0.29 DN per row) moves the centroid of a profile with
      // peak A by 0.29 sqrt(sum (r - v0)^2) / sum(profile) ~ 0.29 * 5.3 / (3.0 A) = 0.51 / A px
      // (std); its extreme over ~1000 columns (3.5 std) is below 0.05 px from A = 40 DN.
      if (c.peak_dn < 40.0) {
        ++dim;
        continue;
      }
      const int r0 = static_cast<int>(std::floor(c.row_px)) - K;
      if (r0 < 0 || r0 + 2 * K >= f.image.rows) continue;
      double sw = 0.0, swr = 0.0;
      for (int r = r0; r <= r0 + 2 * K; ++r) {
        const double v = f.image.at<cv::Vec3b>(r, u)[2];
        sw += v;
        swr += v * r;
      }
      ASSERT_GT(sw, 0.0);
      EXPECT_NEAR(swr / sw, c.row_px, 0.05) << "column " << u << " label " << ToString(c.label);
      ++checked;
    }
  }
  EXPECT_GT(checked, 600);
  EXPECT_LT(dim, checked / 4);  // only far, grazing faces are that dim
}

// 2.5 m frame 194 of `palletdock accuracy --scenario scenarios/clutter.json --frames 200
// --scenes 200`: a load hangs in front of the middle block with its bottom edge across
// the block's stripe. With occluders_cut_stripe the rows that look at the load carry no
// laser light and the lit rows' centroid lies below the true centre by most of a pixel;
// without it (the default) the whole profile is drawn about the centre.
TEST(Renderer, NearerSurfaceCutsTheStripeWhereItHidesTheFace) {
  Scenario s = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/clutter.json");
  s.sensor_noise.calibration_error = false;
  s.render.read_noise_dn = 0.0;
  s.render.speckle_contrast = 0.0;
  s.render.ambient = 0.0;  // the red channel is the stripe alone
  s.scene.glints = 0;
  const Scene scene(s, 19401003);
  const Pose2 X_VP{2.5007549280518755, 0.00061398714382133882, 0.0043150789226887032};
  const int K = static_cast<int>(std::ceil(4.0 * s.render.stripe_sigma_px)) + 1;
  auto centroid = [&](const RenderedFrame& f, int u) {
    const ColumnTruth& c = f.truth.columns[static_cast<std::size_t>(u)];
    double sw = 0.0, swr = 0.0;
    for (int r = static_cast<int>(std::floor(c.row_px)) - K; r <= static_cast<int>(std::floor(c.row_px)) + K; ++r) {
      const double v = f.image.at<cv::Vec3b>(r, u)[2];
      sw += v, swr += v * r;
    }
    return sw > 0.0 ? swr / sw : std::numeric_limits<double>::quiet_NaN();
  };
  RenderParams cut = s.render;
  cut.occluders_cut_stripe = true;
  const TrueCamera camera = DrawTrueCamera(s.camera, s.sensor_noise, 19401003);
  const RenderedFrame whole = Renderer(scene, camera, s.render).Render(X_VP, 100300194);
  const RenderedFrame part = Renderer(scene, camera, cut).Render(X_VP, 100300194);
  int cut_columns = 0;
  for (int u = 615; u <= 670; ++u) {  // the middle block's flat face
    const ColumnTruth& w = whole.truth.columns[static_cast<std::size_t>(u)];
    const ColumnTruth& p = part.truth.columns[static_cast<std::size_t>(u)];
    ASSERT_EQ(p.label, SurfaceLabel::kBlockFace) << u;
    ASSERT_TRUE(w.drawn && p.drawn) << u;
    EXPECT_NEAR(centroid(whole, u), w.row_px, 0.05) << u;
    ASSERT_TRUE(std::isfinite(p.visible_from_px)) << u;
    if (!(p.visible_from_px > p.row_px - K)) continue;
    ++cut_columns;
    // The load's edge lies within half a pixel of the centre here: no light above it,
    // the centroid of what is left 0.5-1.2 px low.
    EXPECT_NEAR(p.visible_from_px, p.row_px, 0.5) << u;
    for (int r = static_cast<int>(std::floor(p.row_px)) - K; r + 0.5 <= p.visible_from_px; ++r)
      EXPECT_EQ(part.image.at<cv::Vec3b>(r, u)[2], 0) << u << " row " << r;
    EXPECT_GT(centroid(part, u) - p.row_px, 0.5) << u;
    EXPECT_LT(centroid(part, u) - p.row_px, 1.2) << u;
  }
  EXPECT_GT(cut_columns, 40);
}

TEST(Renderer, AmbientImageShowsFacesBevelsAndDarkPockets) {
  Scenario s;
  s.sensor_noise.calibration_error = false;
  s.scene.glints = 0;
  const Scene scene(s, 2);
  const Renderer renderer(scene, DrawTrueCamera(s.camera, s.sensor_noise, 2), s.render);
  const RangeCamera cam(s.camera);
  const Pose2 X_VP{2.0, 0.0, 0.0};
  const RenderedFrame f = renderer.Render(X_VP, 1);
  // Mean green over rows 6..10 below the stripe row (on the block, below the laser plane)
  // of the column that sees pallet-frame point p_P.
  auto green_below = [&](const Eigen::Vector2d& p_P) {
    const Eigen::Vector2d uv = *cam.Project(X_VP.TransformPoint(p_P));
    const int u = static_cast<int>(std::lround(uv.x())), v = static_cast<int>(std::lround(uv.y()));
    double g = 0.0;
    for (int r = v + 6; r <= v + 10; ++r) g += f.image.at<cv::Vec3b>(r, u)[1] / 5.0;
    return g;
  };
  const Block& mid = s.pallet.front_blocks[1];
  const double yr = mid.center_y_m - 0.5 * mid.width_m, e = mid.bevel_m;
  const double face = green_below({0.0, mid.center_y_m});
  const double right_bevel = green_below({0.5 * e, yr + 0.5 * e});
  const double pocket = green_below({0.0, 0.186});
  // Flat shading (docs/sim-render.md): face 0.73, right bevel 0.35 of the light; the
  // pocket is under the deck (shadow <= 0.45). Differences of tens of DN against a read
  // noise of 1.5 DN (mean of 5 pixels).
  EXPECT_GT(face - pocket, 30.0);
  EXPECT_GT(face - right_bevel, 20.0);
}

TEST(Renderer, SameInputsGiveTheSameBytes) {
  const Scenario s;
  const Pose2 X_VP{2.2, 0.05, 5.0 * kDeg};
  auto render = [&](std::uint64_t scene_seed, std::uint64_t frame_seed) {
    const Scene scene(s, scene_seed);
    const Renderer renderer(scene, DrawTrueCamera(s.camera, s.sensor_noise, scene_seed), s.render);
    return renderer.Render(X_VP, frame_seed).image;
  };
  const cv::Mat a = render(4, 11), b = render(4, 11), c = render(4, 12), d = render(5, 11);
  ASSERT_EQ(a.type(), CV_8UC3);
  ASSERT_TRUE(a.isContinuous() && b.isContinuous());
  EXPECT_EQ(std::memcmp(a.data, b.data, a.total() * a.elemSize()), 0);
  EXPECT_NE(std::memcmp(a.data, c.data, a.total() * a.elemSize()), 0);  // another frame: other noise
  EXPECT_NE(std::memcmp(a.data, d.data, a.total() * a.elemSize()), 0);  // another scene
}

TEST(TrueCamera, NominalWithoutCalibrationErrorAndConstantPerTrialSeed) {
  Scenario s;
  s.sensor_noise.calibration_error = false;
  const TrueCamera nominal = DrawTrueCamera(s.camera, s.sensor_noise, 9);
  EXPECT_EQ(nominal.params.baseline_m, s.camera.baseline_m);
  EXPECT_EQ(nominal.params.tilt_rad, s.camera.tilt_rad);
  EXPECT_EQ(nominal.params.focal_px, s.camera.focal_px);
  EXPECT_EQ(nominal.params.mount_yaw_rad, s.camera.mount_yaw_rad);
  s.sensor_noise.calibration_error = true;
  const TrueCamera a = DrawTrueCamera(s.camera, s.sensor_noise, 9), b = DrawTrueCamera(s.camera, s.sensor_noise, 9);
  EXPECT_EQ(a.params.focal_px, b.params.focal_px);
  EXPECT_NEAR(a.params.focal_px - s.camera.focal_px, a.focal_error_px, 1e-12);
}

TEST(TrueCamera, CalibrationErrorsHaveTheConfiguredSigmas) {
  const Scenario s;
  const SensorNoise& n = s.sensor_noise;
  constexpr int kTrials = 4000;
  double ss[4] = {0, 0, 0, 0}, sum[4] = {0, 0, 0, 0};
  for (int i = 0; i < kTrials; ++i) {
    const TrueCamera t = DrawTrueCamera(s.camera, n, static_cast<std::uint64_t>(i));
    const double e[4] = {t.baseline_error_m / n.baseline_sigma_m, t.tilt_error_rad / n.tilt_sigma_rad,
                         t.focal_error_px / n.focal_sigma_px, t.yaw_error_rad / n.yaw_sigma_rad};
    for (int k = 0; k < 4; ++k) {
      ss[k] += e[k] * e[k];
      sum[k] += e[k];
    }
  }
  // Normalised errors are N(0, 1): the mean has std 1/sqrt(4000) = 0.016, the rms a
  // relative std 1/sqrt(2 * 4000) = 0.011; 4 sigma each.
  for (int k = 0; k < 4; ++k) {
    EXPECT_NEAR(sum[k] / kTrials, 0.0, 4.0 * 0.016) << "parameter " << k;
    EXPECT_NEAR(std::sqrt(ss[k] / kTrials), 1.0, 4.0 * 0.011) << "parameter " << k;
  }
}

}  // namespace
}  // namespace palletdock::sim
