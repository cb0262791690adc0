// The scene and the laser truth against analytic geometry: bevels at block corners,
// deeper blocks through the fork pockets (and the deck hiding them from the camera),
// nothing beyond, distractors where placed, low-hanging load in the laser plane, wear.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "palletdock/model/camera.h"
#include "palletdock/model/scenario.h"
#include "palletdock/sim/renderer.h"
#include "palletdock/sim/scene.h"

namespace palletdock::sim {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// The default scenario with the nominal camera and nothing beside the pallet.
Scenario BareScenario() {
  Scenario s;
  s.sensor_noise.calibration_error = false;
  s.scene.load_boxes = 0;
  s.scene.red_distractors = 0;
  s.scene.glints = 0;
  return s;
}

// The column whose ray passes closest to the pallet-frame point p_P (laser plane).
int ColumnOf(const RangeCamera& cam, const Pose2& X_VP, const Eigen::Vector2d& p_P) {
  const auto uv = cam.Project(X_VP.TransformPoint(p_P));
  EXPECT_TRUE(uv.has_value());
  return static_cast<int>(std::lround(uv->x()));
}

TEST(SceneLabels, BevelsFacesAndSidesWhereTheGeometrySays) {
  const Scenario s = BareScenario();
  const Scene scene(s, 1);
  const Renderer renderer(scene, DrawTrueCamera(s.camera, s.sensor_noise, 1), s.render);
  const RangeCamera cam(s.camera);
  for (const Pose2 X_VP : {Pose2{2.0, 0.0, 0.0}, Pose2{1.5, 0.05, 10.0 * kDeg}, Pose2{3.0, -0.1, -12.0 * kDeg}}) {
    const FrameTruth t = renderer.Truth(X_VP);
    for (const Block& b : s.pallet.front_blocks) {
      const int block = static_cast<int>(&b - s.pallet.front_blocks.data());
      const double yr = b.center_y_m - 0.5 * b.width_m, yl = b.center_y_m + 0.5 * b.width_m, e = b.bevel_m;
      const ColumnTruth& face = t.columns[ColumnOf(cam, X_VP, {0.0, b.center_y_m})];
      EXPECT_EQ(face.label, SurfaceLabel::kBlockFace) << "block " << block;
      EXPECT_EQ(face.block, block);
      EXPECT_NEAR(Inverse(X_VP).TransformPoint(face.p_V).x(), 0.0, 1e-9);  // on the face plane
      // The middle of each 45-degree bevel: the hit lies on the bevel line x = e - (y - yr).
      for (const Eigen::Vector2d& mid : {Eigen::Vector2d(0.5 * e, yr + 0.5 * e), Eigen::Vector2d(0.5 * e, yl - 0.5 * e)}) {
        const int u = ColumnOf(cam, X_VP, mid);
        const ColumnTruth& bevel = t.columns[u];
        ASSERT_EQ(bevel.label, SurfaceLabel::kBevel) << "block " << block << " column " << u;
        const Eigen::Vector2d p = Inverse(X_VP).TransformPoint(bevel.p_V);
        const double on_line = mid.y() < b.center_y_m ? p.x() - (e - (p.y() - yr)) : p.x() - (e - (yl - p.y()));
        EXPECT_NEAR(on_line, 0.0, 1e-9);
      }
    }
  }
}

TEST(SceneLabels, DeeperBlocksThroughThePocketsAndHiddenByTheDeckWhenClose) {
  const Scenario s = BareScenario();
  const Scene scene(s, 1);
  const Renderer renderer(scene, DrawTrueCamera(s.camera, s.sensor_noise, 1), s.render);
  const RangeCamera cam(s.camera);
  const double x1 = s.pallet.row_x_m[1], deck_bottom = s.pallet.block_height_m;
  const double h = s.camera.baseline_m, laser = s.camera.laser_height_m;
  for (const double range : {2.0, 4.0}) {
    const Pose2 X_VP{range, 0.0, 0.0};
    const FrameTruth t = renderer.Truth(X_VP);
    // A point of the second-row outer block's flat face whose ray passes the whole depth
    // of the front row in the pocket (y there = 0.32 (range + x) / (range + x1) < 0.30).
    const Eigen::Vector2d p_P(x1, 0.32);
    const ColumnTruth& c = t.columns[ColumnOf(cam, X_VP, p_P)];
    ASSERT_EQ(c.label, SurfaceLabel::kDeeperBlock) << "range " << range;
    EXPECT_NEAR(Inverse(X_VP).TransformPoint(c.p_V).x(), x1, 1e-9);
    // The camera's sight line to it crosses the deck's front (x = 0) at this height;
    // above the deck's bottom the deck hides the laser spot.
    const double z_at_front = laser + h * x1 / (range + x1);
    EXPECT_EQ(c.occluded, z_at_front > deck_bottom) << "range " << range << " z " << z_at_front;
    // Mid-pocket between the middle and the left block: nothing in the plane behind it.
    const ColumnTruth& gap = t.columns[ColumnOf(cam, X_VP, {0.0, 0.186})];
    EXPECT_EQ(gap.label, SurfaceLabel::kNone) << "range " << range;
    EXPECT_FALSE(gap.drawn);
  }
}

TEST(SceneLabels, DistractorWherePlaced) {
  Scenario s = BareScenario();
  s.scene.red_distractors = 1;
  const RangeCamera cam(s.camera);
  const Pose2 X_VP{2.5, 0.0, 0.0};
  int checked = 0;
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    const Scene scene(s, seed);
    const Prism& d = scene.Objects().back().prisms.front();
    Eigen::Vector2d c = Eigen::Vector2d::Zero();
    for (const Eigen::Vector2d& v : d.outline_P) c += v;
    c /= 4.0;
    const auto uv = cam.Project(X_VP.TransformPoint(c));
    if (!uv || !cam.InImage(*uv)) continue;  // this seed placed it out of view
    const Renderer renderer(scene, DrawTrueCamera(s.camera, s.sensor_noise, seed), s.render);
    const ColumnTruth& col = renderer.Truth(X_VP).columns[static_cast<std::size_t>(std::lround(uv->x()))];
    EXPECT_EQ(col.label, SurfaceLabel::kDistractor) << "seed " << seed;
    ++checked;
  }
  EXPECT_GE(checked, 5);
}

TEST(SceneLabels, LowHangingLoadCrossesTheLaserPlaneAndIsHit) {
  Scenario s = BareScenario();
  s.scene.load_boxes = 4;
  s.scene.load_overhang_max_m = 0.08;
  s.scene.load_drop_max_m = 0.09;
  const RangeCamera cam(s.camera);
  const Pose2 X_VP{2.0, 0.0, 0.0};
  int crossing = 0;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    const Scene scene(s, seed);
    const Renderer renderer(scene, DrawTrueCamera(s.camera, s.sensor_noise, seed), s.render);
    const FrameTruth t = renderer.Truth(X_VP);
    for (const Prism& p : scene.LaserSection()) {
      if (p.edge_labels[0] != SurfaceLabel::kLoad) continue;
      ++crossing;
      EXPECT_LT(p.z_min_m, s.camera.laser_height_m);
      // The middle of its front face (x = front, the outline's first edge).
      const Eigen::Vector2d mid = 0.5 * (p.outline_P[0] + p.outline_P[1]);
      const ColumnTruth& col = t.columns[ColumnOf(cam, X_VP, mid)];
      EXPECT_EQ(col.label, SurfaceLabel::kLoad) << "seed " << seed;
      EXPECT_NEAR(Inverse(X_VP).TransformPoint(col.p_V).x(), mid.x(), 1e-9);
    }
  }
  EXPECT_GE(crossing, 3);  // about a quarter of the 40 boxes overhang and hang low enough
  s.scene.load_drop_max_m = 0.0;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    const Scene scene(s, seed);
    for (const Prism& p : scene.LaserSection()) EXPECT_NE(p.edge_labels[0], SurfaceLabel::kLoad);
  }
}

TEST(SceneWear, BlockWidthsAndBevelsScatterWithTheConfiguredSigma) {
  Scenario s = BareScenario();
  const Scene unworn(s, 3);
  for (const TrueBlock& b : unworn.TrueBlocks()) {
    const Block& nb = s.pallet.front_blocks[static_cast<std::size_t>(b.index)];
    EXPECT_DOUBLE_EQ(b.width_m(), nb.width_m);
    EXPECT_DOUBLE_EQ(b.bevel_left_m, nb.bevel_m);
  }
  s.scene.wear_sigma_m = 0.003;
  double ss_w = 0.0, ss_b = 0.0;
  int n = 0;
  for (std::uint64_t seed = 1; seed <= 300; ++seed) {
    const Scene worn(s, seed);
    for (const TrueBlock& b : worn.TrueBlocks()) {
      const Block& nb = s.pallet.front_blocks[static_cast<std::size_t>(b.index)];
      ss_w += std::pow(b.width_m() - nb.width_m, 2);
      ss_b += std::pow(b.bevel_right_m - nb.bevel_m, 2);
      ++n;
    }
  }
  // n = 2700 draws: the std estimate has relative std 1/sqrt(2n) = 1.4 %; 4 sigma = 5.5 %.
  // (The bevel is clipped at 1 mm, 3 sigma below nominal: a negligible effect.)
  EXPECT_NEAR(std::sqrt(ss_w / n), 0.003, 0.055 * 0.003);
  EXPECT_NEAR(std::sqrt(ss_b / n), 0.003, 0.055 * 0.003);
}

// scenarios/clutter.json tells perception that a quarter of the front blocks in view are
// hidden behind a load hanging over the front edge into the laser plane
// (pallet.load_cover_probability 0.25: per slot, half the boxes overhang and half of
// those hang below the plane). The scenes its simulator draws cover them at that rate:
// over 1000 scenes, a load's section over at least half a block's width, its face
// within 0.1 m in front of the block's. 3000 blocks, the slots drawn independently:
// within 4 binomial stds.
TEST(SceneLoads, HangingLoadsCoverTheBlocksAtTheRateTheScenarioTellsPerception) {
  const Scenario s = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/clutter.json");
  const int scenes = 1000;
  int covered = 0, blocks = 0;
  for (int k = 0; k < scenes; ++k) {
    const Scene scene(s, 40000 + k);
    for (const TrueBlock& b : scene.TrueBlocks()) {
      if (b.row != 0) continue;
      ++blocks;
      for (const Prism& p : scene.LaserSection()) {
        if (p.edge_labels.empty() || p.edge_labels.front() != SurfaceLabel::kLoad) continue;
        double x0 = 1e9, y0 = 1e9, y1 = -1e9;
        for (const Eigen::Vector2d& v : p.outline_P) x0 = std::min(x0, v.x()), y0 = std::min(y0, v.y()), y1 = std::max(y1, v.y());
        const double overlap = std::min(y1, b.left_y_m) - std::max(y0, b.right_y_m);
        if (2.0 * overlap >= b.width_m() && x0 <= b.front_x_m && x0 > b.front_x_m - 0.1) {
          ++covered;
          break;
        }
      }
    }
  }
  ASSERT_EQ(blocks, 3 * scenes);
  const double q = s.pallet.load_cover_probability;
  EXPECT_DOUBLE_EQ(q, 0.25);
  EXPECT_NEAR(static_cast<double>(covered) / blocks, q, 4.0 * std::sqrt(q * (1.0 - q) / blocks));
}

}  // namespace
}  // namespace palletdock::sim
