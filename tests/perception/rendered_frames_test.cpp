// Perception on the simulator's rendered frames: accuracy against the frame's truth,
// the peak estimators compared on real stripes, and the robustness cases of issue 4.
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <limits>
#include <cstdio>
#include <functional>
#include <opencv2/imgproc.hpp>
#include <random>

#include "palletdock/mission/mission.h"
#include "palletdock/mission/rendered_source.h"
#include "palletdock/model/scenario.h"
#include "palletdock/perception/pipeline.h"
#include "palletdock/sim/renderer.h"

namespace palletdock::perception {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

Scenario Default() {
  Scenario s = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json");
  s.sensor_noise.calibration_error = false;  // the nominal camera renders: no systematic error
  return s;
}

struct Rig {
  Scenario scenario;
  sim::Scene scene;
  sim::Renderer renderer;
  Perception perception;
  explicit Rig(const Scenario& s, std::uint64_t seed = 3)
      : scenario(s),
        scene(s, seed),
        renderer(scene, sim::DrawTrueCamera(s.camera, s.sensor_noise, seed), s.render),
        perception(s.camera, s.pallet, s.sensor_noise) {}
};

// The hypothesis assigns each block it takes the segment that covers its truth
// columns (blocks may be left out; at least one taken).
bool AssignmentIsTrue(const PoseHypothesis& h, const PerceptionDetails& d, const sim::FrameTruth& truth) {
  return mission::TrueAssociation(h, d, truth, /*allow_missed_blocks=*/true);
}

// The pose error against the reported covariance: squared Mahalanobis distance. For a
// consistent estimate it is chi-square with 3 dof; 16.3 is its 0.999 quantile.
double Nees(const PoseHypothesis& h, const Pose2& truth) {
  const Eigen::Vector3d e(h.X_VP.x - truth.x, h.X_VP.y - truth.y, WrapAngle(h.X_VP.theta - truth.theta));
  return e.dot(h.covariance.inverse() * e);
}

class RenderedPose : public ::testing::TestWithParam<Pose2> {};

TEST_P(RenderedPose, FindsTheTrueAssociationAndAPoseConsistentWithItsCovariance) {
  Rig rig(Default());
  const Pose2 truth = GetParam();
  const sim::RenderedFrame f = rig.renderer.Render(truth, 17);
  PerceptionDetails d;
  const Observation o = rig.perception.Process(f.image, std::nullopt, &d);
  ASSERT_TRUE(o.HasPose()) << ToString(o.status) << ": " << o.message;
  const PoseHypothesis& h = o.hypotheses.front();
  EXPECT_TRUE(AssignmentIsTrue(h, d, f.truth)) << h.label;
  for (int j = 0; j < 3; ++j) EXPECT_GE(h.segment_of_block[j], 0) << "block " << j << " in view but unassigned";
  // Rendered noise is a little above the model's row_sigma_px (speckle), so allow the
  // chi-square 0.999 quantile scaled by (1.25)^2.
  EXPECT_LT(Nees(h, truth), 16.3 * 1.25 * 1.25)
      << h.label << " x " << h.X_VP.x << " y " << h.X_VP.y << " theta " << h.X_VP.theta;
  EXPECT_FALSE(o.points.empty());
  EXPECT_GT(o.processing_time_s, 0.0);
}

INSTANTIATE_TEST_SUITE_P(WorkingRange, RenderedPose,
                         ::testing::Values(Pose2{1.2, 0.03, 5 * kDeg}, Pose2{2.0, 0.0, 0.0},
                                           Pose2{2.5, -0.1, -12 * kDeg}, Pose2{3.0, -0.1, 20 * kDeg},
                                           Pose2{4.0, 0.1, -15 * kDeg}));

TEST(RenderedFrames, PriorRoiGivesTheSamePoseAsTheFullBand) {
  Rig rig(Default());
  const Pose2 truth{2.6, 0.05, 8 * kDeg};
  const sim::RenderedFrame f = rig.renderer.Render(truth, 5);
  Gaussian3 prior;
  prior.mean = Eigen::Vector3d(2.62, 0.04, 7 * kDeg);
  prior.covariance = Eigen::Vector3d(0.02 * 0.02, 0.02 * 0.02, 2 * kDeg * 2 * kDeg).asDiagonal();
  PerceptionDetails with, without;
  const Observation a = rig.perception.Process(f.image, prior, &with);
  const Observation b = rig.perception.Process(f.image, std::nullopt, &without);
  ASSERT_TRUE(a.HasPose()) << a.message;
  ASSERT_TRUE(b.HasPose()) << b.message;
  EXPECT_LT(with.roi.Rect().area(), without.roi.Rect().area() / 2);
  // The same stripe samples and edges: the same estimate up to the solver's tolerance.
  EXPECT_NEAR(a.hypotheses[0].X_VP.x, b.hypotheses[0].X_VP.x, 1e-4);
  EXPECT_NEAR(a.hypotheses[0].X_VP.y, b.hypotheses[0].X_VP.y, 1e-4);
  EXPECT_NEAR(a.hypotheses[0].X_VP.theta, b.hypotheses[0].X_VP.theta, 1e-4);
}

// The estimators on the rendered stripe (pixel-integrated profile, speckle and read
// noise, clipping at 1 m) against the truth rows of the block-face columns, saturated
// columns included (the pipeline uses them).
TEST(RenderedFrames, WideCentreOfGravityHasTheSmallestRowErrorOnBlockFaces) {
  Rig rig(Default());
  const PeakEstimator all[4] = {PeakEstimator::kCentreOfGravity, PeakEstimator::kGaussian3, PeakEstimator::kBlaisRioux,
                                PeakEstimator::kCentreOfGravityWide};
  double sum2[4] = {0, 0, 0, 0};
  int n[4] = {0, 0, 0, 0};
  for (double range : {1.2, 2.0, 3.0, 4.0}) {
    for (std::uint64_t seed = 1; seed <= 3; ++seed) {
      const Pose2 truth{range, 0.0, 0.0};
      const sim::RenderedFrame f = rig.renderer.Render(truth, seed);
      PerceptionDetails d;
      rig.perception.Process(f.image, std::nullopt, &d);
      ASSERT_FALSE(d.lines.empty());
      for (int k = 0; k < 4; ++k) {
        PeakOptions po;
        po.estimator = all[k];
        for (const StripePeak& p : FindStripePeaks(f.image, d.roi, d.lines, po)) {
          const sim::ColumnTruth& c = f.truth.columns[static_cast<std::size_t>(p.u_px)];
          if (c.label != sim::SurfaceLabel::kBlockFace) continue;
          const double e = p.v_px - c.row_px;
          if (std::abs(e) > 1.0) continue;  // another surface's stripe in that column
          sum2[k] += e * e;
          ++n[k];
        }
      }
    }
  }
  double rms[4];
  for (int k = 0; k < 4; ++k) {
    rms[k] = std::sqrt(sum2[k] / n[k]);
    std::printf("%s: rms row error %.4f px over %d block-face columns\n", ToString(all[k]), rms[k], n[k]);
  }
  // Over ~3000 columns each rms is known to ~1.5 % (1 / sqrt(2n)); the measured margin
  // is ~25 % (0.08 against 0.11 px), so 10 % cannot fail by chance.
  for (int k = 0; k < 3; ++k) EXPECT_LT(rms[3], 0.9 * rms[k]) << ToString(all[k]);
  EXPECT_EQ(PeakOptions{}.estimator, PeakEstimator::kCentreOfGravityWide);
}

// The per-frame window of the wide centre of gravity: on the seed's speckled sensor
// (scenarios/paper.json, 2.6 px rows) at 1 m the window the rows' local scatter picks
// (about twice the stripe's width) lowers the face rows' error; on the default sensor
// it changes little. Row errors against the truth over block-face columns, each frame's
// own scene; the rms of n correlated errors (neighbour correlation 0.65 on paper) is known
// to about 1 / sqrt(n / 3), 4 % over the ~2000 columns here, against a measured margin of
// 29 % (1.24 against 1.74 px on 60 frames, scratch harness).
TEST(RenderedFrames, ChosenCentreOfGravityWindowLowersSpeckledRowsError) {
  auto rms = [](const std::string& name, double range, bool choose) {
    Scenario s = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/" + name + ".json");
    s.sensor_noise.calibration_error = false;
    double sum2 = 0.0;
    int n = 0;
    for (std::uint64_t k = 1; k <= 10; ++k) {
      Rig rig(s, k);
      const sim::RenderedFrame f = rig.renderer.Render({range, 0.0, 0.0}, 100 + k);
      PerceptionDetails d;
      rig.perception.Process(f.image, std::nullopt, &d);
      if (d.lines.empty()) continue;
      PeakOptions po;
      po.choose_window = choose;
      for (const StripePeak& p : FindStripePeaks(f.image, d.roi, d.lines, po)) {
        const sim::ColumnTruth& c = f.truth.columns[static_cast<std::size_t>(p.u_px)];
        if (c.label != sim::SurfaceLabel::kBlockFace || !c.drawn) continue;
        const double e = p.v_px - c.row_px;
        if (std::abs(e) > 15.0) continue;  // another surface's stripe in that column
        sum2 += e * e;
        ++n;
      }
    }
    EXPECT_GT(n, 500) << name;
    return std::sqrt(sum2 / std::max(n, 1));
  };
  const double paper_on = rms("paper", 1.0, true), paper_off = rms("paper", 1.0, false);
  const double default_on = rms("default", 2.5, true), default_off = rms("default", 2.5, false);
  std::printf("paper at 1 m: %.3f px chosen, %.3f px fixed; default at 2.5 m: %.4f, %.4f px\n", paper_on, paper_off,
              default_on, default_off);
  EXPECT_LT(paper_on, 0.85 * paper_off);
  EXPECT_NEAR(default_on, default_off, 0.05 * default_off);
}

// The covariance perception reports describes its scatter on rendered frames: the
// effective row noise (SensorNoise::RowSigmaPx, correlation and range term included)
// and the edge noise (EdgeSigmaPx) are those of the rendered sensor.
TEST(RenderedFrames, ReportedStdMatchesTheScatterOverFrames) {
  const Scenario s = Default();
  for (double range : {1.5, 3.5}) {
    Rig rig(s, 5);
    std::vector<Eigen::Vector3d> err;
    Eigen::Vector3d reported = Eigen::Vector3d::Zero();
    std::mt19937_64 rng(static_cast<std::uint64_t>(10 * range));
    std::uniform_real_distribution<double> jitter(-0.003, 0.003);
    for (int f = 0; f < 40; ++f) {
      // Jittered by a few pixels' footprint, so that the edges' pixel quantisation varies
      // from frame to frame as over real poses (as palletdock accuracy does).
      const Pose2 truth{range + jitter(rng), jitter(rng), jitter(rng) / 0.35};
      const sim::RenderedFrame frame = rig.renderer.Render(truth, 100 + static_cast<std::uint64_t>(f));
      Gaussian3 prior;
      prior.mean = truth.Vector();
      prior.covariance = Eigen::Vector3d(1e-4, 1e-4, 1e-3).asDiagonal();
      const Observation o = rig.perception.Process(frame.image, prior);
      ASSERT_TRUE(o.HasPose()) << o.message;
      const PoseHypothesis& h = o.hypotheses.front();
      err.emplace_back(h.X_VP.x - truth.x, h.X_VP.y - truth.y, WrapAngle(h.X_VP.theta - truth.theta));
      reported += h.covariance.diagonal().cwiseSqrt() / 40.0;
    }
    Eigen::Vector3d mean = Eigen::Vector3d::Zero(), var = Eigen::Vector3d::Zero();
    for (const auto& e : err) mean += e / 40.0;
    for (const auto& e : err) var += (e - mean).cwiseAbs2() / 39.0;
    const Eigen::Vector3d ratio = reported.cwiseQuotient(var.cwiseSqrt());
    std::printf("range %.1f m: reported / measured std x %.2f y %.2f theta %.2f\n", range, ratio(0), ratio(1), ratio(2));
    // 40 frames: a std is known to 1 / sqrt(2 * 39) = 11 %; 3 of those either side.
    for (int k = 0; k < 3; ++k) {
      EXPECT_GT(ratio(k), 0.67) << range << " " << k;
      EXPECT_LT(ratio(k), 1.5) << range << " " << k;
    }
  }
}

// A worn pallet (every block's width and bevels off nominal by N(0, 4 mm^2)) faced
// squarely at 1 m: its bevels' outer ends are dark in the image, and only the flat
// faces' ends are found, whose places carry the bevels' wear. The stripe's ends on each
// block (the laser leaving the chamfers at the outer ends) do not: with them the
// reported y std stays under 1 mm, and without them it is about 1.9 mm. Over 40 pallets
// the y error must stay consistent with what is reported: the mean of e_y^2 / P_yy is 1
// with std sqrt(2 / 40) = 0.22 for a Gaussian error; 0.3-2.0 allows the non-Gaussian
// wear draws (clamped bevels) and the small sample.
TEST(RenderedFrames, WornPalletSeenSquarelyIsMeasuredByItsStripeEnds) {
  Scenario s = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/worn.json");
  s.sensor_noise.calibration_error = false;
  for (bool ends : {true, false}) {
    PerceptionOptions o;
    o.stripe_end_features = ends;
    const Perception perception(s.camera, s.pallet, s.sensor_noise, o);
    double reported = 0.0, nees_y = 0.0;
    const int n = 40;
    for (int t = 0; t < n; ++t) {
      const sim::Scene scene(s, 500 + static_cast<std::uint64_t>(t));
      const sim::Renderer renderer(scene, sim::DrawTrueCamera(s.camera, s.sensor_noise, 1), s.render);
      const Pose2 truth{1.0 + 0.002 * (t % 3), 0.001 * (t % 5), 0.0};
      const sim::RenderedFrame frame = renderer.Render(truth, 900 + static_cast<std::uint64_t>(t));
      Gaussian3 prior;
      prior.mean = truth.Vector();
      prior.covariance = Eigen::Vector3d(1e-4, 1e-4, 1e-3).asDiagonal();
      const Observation obs = perception.Process(frame.image, prior);
      ASSERT_TRUE(obs.HasPose()) << obs.message;
      const PoseHypothesis& h = obs.hypotheses.front();
      const double ey = h.X_VP.y - truth.y;
      reported += std::sqrt(h.covariance(1, 1)) / n;
      nees_y += ey * ey / h.covariance(1, 1) / n;
    }
    std::printf("stripe ends %s: reported y std %.2f mm, mean e_y^2 / P_yy %.2f\n", ends ? "on" : "off",
                1e3 * reported, nees_y);
    if (ends) {
      EXPECT_LT(reported, 1e-3);
      EXPECT_GT(nees_y, 0.3);
      EXPECT_LT(nees_y, 2.0);
    } else {
      EXPECT_GT(reported, 1.2e-3) << "without the stripe ends the bevels' wear should show";
    }
  }
}

// At 4 m the stripe breaks into many segments, and two assignments often read alike
// (a shift by one block leaves "L-M-_" twice). The estimator builds its histories from
// the labels, so every hypothesis of a frame has its own: such labels name the segments.
TEST(RenderedFrames, EveryHypothesisOfAFrameHasItsOwnLabel) {
  Rig rig(Default());
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int frames_with_alike = 0;
  for (int i = 0; i < 20; ++i) {
    const Pose2 truth{4.0 + 0.1 * u(rng), 0.1 * u(rng), 0.3 * u(rng)};
    const Observation o = rig.perception.Process(rig.renderer.Render(truth, 100 + i).image);
    ASSERT_TRUE(o.HasPose()) << o.message;
    bool alike = false;
    for (std::size_t a = 0; a < o.hypotheses.size(); ++a) {
      const PoseHypothesis& h = o.hypotheses[a];
      for (std::size_t b = 0; b < a; ++b) EXPECT_NE(h.label, o.hypotheses[b].label) << "frame " << i;
      const auto at = h.label.find(" (segments ");
      if (at == std::string::npos) continue;
      alike = true;
      std::string segments;  // as the label lists them: left, middle, right
      for (int j = 2; j >= 0; --j) {
        const int k = h.segment_of_block[static_cast<std::size_t>(j)];
        if (j < 2) segments.push_back(',');
        segments.append(k >= 0 ? std::to_string(k) : std::string("_"));
      }
      EXPECT_EQ(h.label.substr(at), " (segments " + segments + ")") << "frame " << i;
    }
    frames_with_alike += alike;
  }
  // 33 of 60 such frames had two alike assignments when this was written.
  EXPECT_GE(frames_with_alike, 4);
}

// A block's side face in view ends, a block depth behind, in an image edge a few pixels
// outside the bevel's outer end (5 px at 3.4 m on the outer blocks' inner faces). With
// a calibration error the range's scale is off, no rigid pose meets every edge, and the
// start's lateral search took that far end and the outer end for the bevel's two ends, a
// bevel outward (y 5 mm off at 0.35 mm std). Perception predicts the far end where the
// face is in view and sets its edge aside. 40 frames at 3.36 m, nearly square, with a
// tilt error of 2.68 sigma (a trial of the consistency check): the far end was read as a
// bevel end in 16 before, 5 now (0 and 1 at 2 sigma).
TEST(RenderedFrames, SideFacesFarEndIsNotTakenForTheBevel) {
  Scenario sc = Default();
  sim::TrueCamera camera;
  camera.params = sc.camera;
  camera.tilt_error_rad = 2.68 * sc.sensor_noise.tilt_sigma_rad;
  camera.params.tilt_rad += camera.tilt_error_rad;
  const Perception perception(sc.camera, sc.pallet, sc.sensor_noise);
  int misread = 0, frames = 0;
  for (int seed = 1; seed <= 40; ++seed) {
    const sim::Scene scene(sc, static_cast<std::uint64_t>(seed));
    const sim::Renderer renderer(scene, camera, sc.render);
    const Pose2 truth{3.36, -0.025 + 0.002 * (seed % 5), (-0.35 + 0.1 * (seed % 7)) * kDeg};
    PerceptionDetails d;
    const Observation o = perception.Process(renderer.Render(truth, 100 + seed).image, std::nullopt, &d);
    ASSERT_TRUE(o.HasPose()) << o.message;
    ++frames;
    bool far_end = false;
    for (const EdgeFeature& e : d.edges[0]) {
      if (e.sigma_px > 0.0) continue;  // a stripe end
      const Block& b = sc.pallet.front_blocks[e.block];
      const double y_side = b.center_y_m + (e.side == 0 ? -0.5 : 0.5) * b.width_m;
      const double u_back = perception.camera().Project(truth.TransformPoint({sc.pallet.block_depth_m, y_side}))->x();
      double u_bevel = std::numeric_limits<double>::infinity();
      for (const EdgeKind kind : {EdgeKind::kBevelOuter, EdgeKind::kFlatEnd}) {
        const double u =
            perception.camera().Project(truth.TransformPoint(EdgePoint_P(b, b.width_m, b.bevel_m, e.side, kind)))->x();
        u_bevel = std::min(u_bevel, std::abs(e.u_px - u));
      }
      far_end = far_end || (std::abs(e.u_px - u_back) < 1.0 && u_bevel > 2.0);
    }
    misread += far_end;
  }
  EXPECT_EQ(frames, 40);
  EXPECT_LE(misread, 8);
}

TEST(RenderedFrames, NoPalletInViewGivesNoPose) {
  Rig rig(Default());
  const sim::RenderedFrame f = rig.renderer.Render({2.0, 3.0, 0.0}, 1);  // 3 m to the side: outside the view
  const Observation o = rig.perception.Process(f.image);
  EXPECT_FALSE(o.HasPose()) << ToString(o.status) << ": " << o.message;
  EXPECT_TRUE(o.status == ObservationStatus::kNoPalletInView || o.status == ObservationStatus::kTooFewPoints)
      << ToString(o.status);
  EXPECT_FALSE(o.message.empty());
}

TEST(RenderedFrames, OneBlockOccludedLeavesItUnassignedAndThePoseGood) {
  Rig rig(Default());
  const Pose2 truth{2.0, 0.0, 0.0};
  sim::RenderedFrame f = rig.renderer.Render(truth, 2);
  // A dark object in front of the right block: cover its columns from the top of the image.
  const auto& e = f.truth.block_edges[0];
  const int u0 = static_cast<int>(std::floor(std::min(e.edge_uv[0].x(), e.edge_uv[1].x()))) - 4;
  const int u1 = static_cast<int>(std::ceil(std::max(e.edge_uv[0].x(), e.edge_uv[1].x()))) + 4;
  cv::rectangle(f.image, cv::Rect(u0, 0, u1 - u0, f.image.rows), cv::Scalar(20, 20, 20), cv::FILLED);
  PerceptionDetails d;
  const Observation o = rig.perception.Process(f.image, std::nullopt, &d);
  ASSERT_TRUE(o.HasPose()) << o.message;
  const PoseHypothesis& h = o.hypotheses.front();
  EXPECT_EQ(h.segment_of_block[0], -1) << h.label;
  EXPECT_GE(h.segment_of_block[1], 0) << h.label;
  EXPECT_GE(h.segment_of_block[2], 0) << h.label;
  EXPECT_NE(h.label.find("R not seen"), std::string::npos) << h.label;
  EXPECT_LT(Nees(h, truth), 16.3 * 1.25 * 1.25);
}

// A clutter frame (scene, camera and noise seeds k + 7000, 9000, 5000) at `truth`, the
// calibration error off, with a prior ROI of 3 cm / 2 deg about the truth.
struct ClutterFrame {
  ClutterFrame(int k, const Pose2& truth, const std::string& name = "clutter")
      : scenario(Load(name)),
        scene(scenario, 7000 + k),
        renderer(scene, sim::DrawTrueCamera(scenario.camera, scenario.sensor_noise, 9000 + k), scenario.render),
        frame(renderer.Render(truth, 5000 + k)) {
    prior.mean = truth.Vector();
    prior.covariance = Eigen::Vector3d(0.03 * 0.03, 0.03 * 0.03, 2.0 * kDeg * 2.0 * kDeg).asDiagonal();
  }
  // A frame of `palletdock accuracy --scenes N`: scene and camera seeded alike, the
  // prior's mean as that command drew it about the truth.
  ClutterFrame(std::uint64_t scene_seed, std::uint64_t render_seed, const Pose2& truth, const Pose2& prior_mean,
               const std::string& name = "clutter")
      : scenario(Load(name)),
        scene(scenario, scene_seed),
        renderer(scene, sim::DrawTrueCamera(scenario.camera, scenario.sensor_noise, scene_seed), scenario.render),
        frame(renderer.Render(truth, render_seed)) {
    prior.mean = prior_mean.Vector();
    prior.covariance = Eigen::Vector3d(0.03 * 0.03, 0.03 * 0.03, 2.0 * kDeg * 2.0 * kDeg).asDiagonal();
  }
  // A frame of a consistency trial (the scene's and the camera's seeds drawn apart) with
  // the belief's region of interest as the prior.
  ClutterFrame(std::uint64_t scene_seed, std::uint64_t camera_seed, std::uint64_t render_seed, const Pose2& truth,
               const Gaussian3& roi_prior, bool calibration_error = false)
      : scenario(Load("clutter", calibration_error)),
        scene(scenario, scene_seed),
        renderer(scene, sim::DrawTrueCamera(scenario.camera, scenario.sensor_noise, camera_seed), scenario.render),
        frame(renderer.Render(truth, render_seed)),
        prior(roi_prior) {}
  // The frame read with options o.
  Observation Read(const PerceptionOptions& o, PerceptionDetails* d) const {
    return Perception(scenario.camera, scenario.pallet, scenario.sensor_noise, o).Process(frame.image, prior, d);
  }
  static Scenario Load(const std::string& name, bool calibration_error = false) {
    Scenario s = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/" + name + ".json");
    s.sensor_noise.calibration_error = s.sensor_noise.calibration_error && calibration_error;
    return s;
  }
  Scenario scenario;
  sim::Scene scene;
  sim::Renderer renderer;
  sim::RenderedFrame frame;
  Gaussian3 prior;
};

// ClutterFrame(k, truth): with `with` the best hypothesis is the true association at a pose
// consistent with its covariance; with `without` it is wrong and, when min_dx_m >= 0,
// off by more than min_dx_m in x (the case the option guards against). True: each
// block taken gets its own segment, and with every_block_in_view no block in view is
// left out.
void ExpectOptionMendsClutterFrame(const ClutterFrame& c, const PerceptionOptions& with,
                                   const PerceptionOptions& without, double min_dx_m,
                                   bool every_block_in_view = false) {
  auto is_true = [&](const PoseHypothesis& h, const PerceptionDetails& d, const sim::FrameTruth& t) {
    return mission::TrueAssociation(h, d, t, /*allow_missed_blocks=*/!every_block_in_view);
  };
  const Pose2& truth = c.frame.truth.X_VP;
  const Scenario& s = c.scenario;
  const sim::RenderedFrame& f = c.frame;
  const Gaussian3& prior = c.prior;
  for (const bool on : {true, false}) {
    const Perception perception(s.camera, s.pallet, s.sensor_noise, on ? with : without);
    PerceptionDetails d;
    const Observation o = perception.Process(f.image, prior, &d);
    ASSERT_TRUE(o.HasPose()) << o.message;
    const PoseHypothesis& h = o.hypotheses.front();
    if (on) {
      EXPECT_TRUE(is_true(h, d, f.truth)) << h.label;
      EXPECT_LT(Nees(h, truth), 16.3 * 1.25 * 1.25) << h.label;
    } else {
      EXPECT_FALSE(is_true(h, d, f.truth)) << h.label;
      if (min_dx_m >= 0.0) {
        EXPECT_GT(std::abs(h.X_VP.x - truth.x), min_dx_m) << h.label;
      }
    }
  }
}

void ExpectOptionMendsClutterFrame(int k, const Pose2& truth, const PerceptionOptions& with,
                                   const PerceptionOptions& without, double min_dx_m,
                                   bool every_block_in_view = false, const std::string& scenario = "clutter") {
  ExpectOptionMendsClutterFrame(ClutterFrame(k, truth, scenario), with, without, min_dx_m, every_block_in_view);
}

// The prior of a block hidden behind a hanging load that the frames below were read with
// when found: a pallet description's default rate, 0.01. scenarios/clutter.json's
// pallets carry hanging loads before a quarter of their blocks (load_cover_probability
// 0.25), and at that rate the prior alone reads five of these frames right whichever
// evidence is off, and in one (the middle block alone at 3.5 m) "none" ranks first
// (docs/perception.md step 11). Each test below shows its own evidence at the default
// rate.
const double kLoadlessOccluderPrior = std::log(0.01);

// Boxes hang before the left and middle blocks; without the occluder explanation the box
// before the middle block is taken for it alone.
TEST(RenderedFrames, LoadHangingJustInFrontOfTheBlocksIsTheirOccluder) {
  PerceptionOptions with;
  with.deck_band_evidence = false;  // the occluder rule alone (the deck's board is tested below)
  with.below_stripe_evidence = false;  // the box's bottom edge mends this frame too
  with.above_stripe_evidence = false;  // and so does its face above the stripe
  PerceptionOptions without = with;
  without.log_occluder_prior = -1000.0;  // the occluder explanation never the likelier
  ExpectOptionMendsClutterFrame(407, {2.2839452077047886, 0.073335501242597106, 8.2602327245268867 * kDeg}, with,
                                without, 0.03);
}

// Frame 136 at 3 m of `palletdock accuracy --scenario scenarios/clutter.json --frames 200
// --scenes 200`: loads hang 2-6 cm before the middle and right blocks, and only the left
// block is in view. At the clutter pallets' rate of hanging loads
// (pallet.load_cover_probability 0.25, the options' prior left NaN) the left block alone
// is the best reading; at a loadless pallet's 0.01 the loads are taken for the middle and
// right blocks and x is 15 mm off against a std of 0.7 mm.
TEST(RenderedFrames, PalletsRateOfHangingLoadsIsTheOccludersPrior) {
  const ClutterFrame c(13601004, 100400136, {2.9998371928064689, 0.0015818638920802632, -0.0081182479679019308},
                       {2.979457459278084, -0.026348677403722692, -0.040502380695978654});
  ASSERT_DOUBLE_EQ(c.scenario.pallet.load_cover_probability, 0.25);
  PerceptionOptions with;
  ASSERT_TRUE(std::isnan(with.log_occluder_prior));
  // As found: a stepped stripe left out of the fit (that of the load read as the right
  // block). Kept with its shared row error, the lone left block is read at 0.01 too.
  with.stepped_stripe_left_out = true;
  PerceptionOptions without = with;
  without.log_occluder_prior = kLoadlessOccluderPrior;
  ExpectOptionMendsClutterFrame(c, with, without, 0.01);
  // NaN is the pallet's rate: the same hypotheses as its log set explicitly.
  PerceptionOptions set = with;
  set.log_occluder_prior = std::log(0.25);
  PerceptionDetails d_nan, d_set;
  const Observation a = c.Read(with, &d_nan), b = c.Read(set, &d_set);
  ASSERT_EQ(a.hypotheses.size(), b.hypotheses.size());
  for (std::size_t i = 0; i < a.hypotheses.size(); ++i) {
    EXPECT_EQ(a.hypotheses[i].label, b.hypotheses[i].label);
    EXPECT_DOUBLE_EQ(a.hypotheses[i].log_likelihood, b.hypotheses[i].log_likelihood);
  }
}

// A load box hangs in front of the pallet, flush with its front and as wide as a block,
// where the middle block would be (the middle and right blocks are hidden). Its sides'
// edges continue up over the deck's front board, which a block's do not: with that
// evidence the left block alone is the answer; without it the box is taken for the
// middle block and the pose is 2 cm off.
TEST(RenderedFrames, LoadsSidesOverTheDecksBoardTellItFromABlock) {
  PerceptionOptions with;
  with.log_occluder_prior = kLoadlessOccluderPrior;  // the clutter pallets' rate mends or breaks it (above)
  with.appearance_evidence = false;  // the deck's board alone (appearance mends this frame too, below)
  with.below_stripe_evidence = false;  // and so does the box's bottom edge
  with.above_stripe_evidence = false;  // and its face above the stripe
  // The peaks with one background level. With two (PeakOptions::two_surface_min) the
  // box's own stripe, under its bottom edge, reads at its true depth, close to the
  // hidden right block's place, and the box is taken for that block with the board's
  // evidence, the appearance evidence (below) or both: this frame is one of the four of
  // the 300-frame harness the two-surface peaks broke (docs/perception.md step 4).
  with.peaks.two_surface_min = 0.0;
  // And so does bounding a side's edges by its side face's samples
  // (side_face_samples_bound_edges): with it the true reading wins without the board's
  // evidence too.
  with.side_face_samples_bound_edges = false;
  PerceptionOptions without = with;
  without.deck_band_evidence = false;
  ExpectOptionMendsClutterFrame(181, {2.2126612343786749, -0.0098035881167726213, 6.412258800389349 * kDeg},
                                with, without, 0.01);
}

// The same frame without the deck's board: the box before the middle block is darker
// under the laser than the left block's face and of another colour, and with the
// appearance evidence the left block alone is again the answer.
TEST(RenderedFrames, LoadsAppearanceTellsItFromABlock) {
  PerceptionOptions with;
  with.log_occluder_prior = kLoadlessOccluderPrior;  // the clutter pallets' rate mends or breaks it (above)
  with.deck_band_evidence = false;
  with.below_stripe_evidence = false;
  with.above_stripe_evidence = false;
  with.peaks.two_surface_min = 0.0;  // as above
  with.side_face_samples_bound_edges = false;  // as above
  PerceptionOptions without = with;
  without.appearance_evidence = false;
  ExpectOptionMendsClutterFrame(181, {2.2126612343786749, -0.0098035881167726213, 6.412258800389349 * kDeg},
                                with, without, 0.01);
}

// At 2.35 m a load box hangs 4 cm in front of the left block, of which 11 columns show.
// The box's segment (0.106 m wide) can pass for the left block, and without the floor
// band that reading wins by 4.4 nats. A block's sides reach the floor, a hanging load's
// do not; with that evidence the left block is left out, as it should be.
TEST(RenderedFrames, BlocksSidesReachingTheFloorKeepItsOwnSegment) {
  PerceptionOptions with;
  with.appearance_evidence = false;  // the floor band alone
  with.above_stripe_evidence = false;  // the deck's top over the block's face keeps it too
  with.peaks.two_surface_min = 0.0;   // the two-surface peaks mend this frame too
  PerceptionOptions without = with;
  without.floor_band_evidence = false;
  ExpectOptionMendsClutterFrame(47, {2.3502351392826752, 0.0075476661589636285, 5.2383340965343539 * kDeg}, with,
                                without, -1.0);
}

// Loads hanging across the laser plane hide all three blocks (scenes 7015 at 3.55 m and
// 7141 at 1.06 m): every hypothesis takes a load for a block, and perception's "none of
// them" (no block seen) ranks first. That is the true reading, and the accuracy
// command's BestReadingIsTrue counts it so; with a block in view it would not be.
TEST(RenderedFrames, WithEveryBlockHiddenNoBlockSeenIsTheTrueReading) {
  // Perception on frame c with the default options, prior ROI at the truth.
  struct Reading {
    PerceptionDetails d;
    Observation o;
  };
  auto read = [](const ClutterFrame& c) {
    Reading r;
    const Perception perception(c.scenario.camera, c.scenario.pallet, c.scenario.sensor_noise);
    r.o = perception.Process(c.frame.image, c.prior, &r.d);
    return r;
  };
  for (const auto& [k, truth] : {std::pair<int, Pose2>{15, {3.5498651599547935, 0.036810706986756342,
                                                            0.42544587148187318 * kDeg}},
                                 std::pair<int, Pose2>{141, {1.0562729093594196, -0.10711478630004916,
                                                             -7.3025125806332625 * kDeg}}}) {
    SCOPED_TRACE("scene " + std::to_string(7000 + k));
    const ClutterFrame c(k, truth);
    for (int j = 0; j < 3; ++j) EXPECT_FALSE(mission::FaceInView(j, c.frame.truth)) << "block " << j;
    const Reading r = read(c);
    ASSERT_TRUE(r.o.HasPose()) << r.o.message;
    for (const PoseHypothesis& h : r.o.hypotheses)
      EXPECT_FALSE(mission::TrueAssociation(h, r.d, c.frame.truth)) << h.label;
    EXPECT_TRUE(mission::NoneRanksFirst(r.o, r.d)) << r.o.message;
    EXPECT_TRUE(mission::BestReadingIsTrue(r.o, r.d, c.frame.truth));
  }
  // All three blocks in view: "none" does not rank first, and the best reading is the
  // first hypothesis.
  const ClutterFrame c(0, {2.5, 0.0, 0.0}, "default");
  for (int j = 0; j < 3; ++j) EXPECT_TRUE(mission::FaceInView(j, c.frame.truth)) << "block " << j;
  const Reading r = read(c);
  ASSERT_TRUE(r.o.HasPose()) << r.o.message;
  EXPECT_FALSE(mission::NoneRanksFirst(r.o, r.d));
  EXPECT_EQ(mission::BestReadingIsTrue(r.o, r.d, c.frame.truth),
            mission::TrueAssociation(r.o.hypotheses.front(), r.d, c.frame.truth));
  EXPECT_TRUE(mission::BestReadingIsTrue(r.o, r.d, c.frame.truth)) << r.o.hypotheses.front().label;
}

// At 1.77 m a load box hangs across the laser plane just before the middle block, as
// wide as it, and is read as the middle block beside the left and right ones. Below the
// stripe the box ends, over the block's own face: a horizontal edge a block's face never
// shows. With that evidence the left and right blocks alone are the answer.
TEST(RenderedFrames, LoadsBottomEdgeBelowTheStripeTellsItFromABlock) {
  PerceptionOptions with;
  with.log_occluder_prior = kLoadlessOccluderPrior;  // the clutter pallets' rate mends or breaks it (above)
  with.peaks.two_surface_min = 0.0;  // the two-surface peaks mend this frame too
  with.above_stripe_evidence = false;  // and so does the box's face above the stripe
  with.deck_near_half_window_px = with.band_edge_half_window_px;  // and so does the board read near the side
  with.deck_edge_rate_block = 0.05;
  with.deck_edge_rate_clutter = 0.75;
  with.width_wear_sigma_m = 0.0;  // and so does the wear in the width's sigma
  with.either_end_nominal_spread = false;  // and so does the either-end edge's spread
  PerceptionOptions without = with;
  without.below_stripe_evidence = false;
  ExpectOptionMendsClutterFrame(197, {1.7693777220702138, 0.11985568159808177, 8.2557870648042737 * kDeg}, with,
                                without, -1.0);
}

// At 2.60 m a load box hangs across the laser plane before the hidden middle block, as
// wide as it and within millimetres of its place, and is read as the middle block
// beside the left and right ones. Above the stripe a block's face ends at the deck's top
// (the deck's top face or a load standing back begins there), while the box's face runs
// on unbroken to its top. With that evidence the outer two blocks alone are the answer.
TEST(RenderedFrames, LoadsFaceRunningOnOverTheDeckTellsItFromABlock) {
  PerceptionOptions with;
  with.log_occluder_prior = kLoadlessOccluderPrior;  // the clutter pallets' rate mends or breaks it (above)
  PerceptionOptions without = with;
  without.above_stripe_evidence = false;
  ExpectOptionMendsClutterFrame(103, {2.6035684020475998, -0.10571105369923639, -0.64578648576048536 * kDeg}, with,
                                without, -1.0);
  // The evidence itself: the outer blocks' faces show the edge, the box's does not (the
  // segments are the same with the term on or off).
  const ClutterFrame c(103, {2.6035684020475998, -0.10571105369923639, -0.64578648576048536 * kDeg});
  PerceptionDetails d, d_without;
  const Observation o = Perception(c.scenario.camera, c.scenario.pallet, c.scenario.sensor_noise, without)
                            .Process(c.frame.image, c.prior, &d_without);
  Perception(c.scenario.camera, c.scenario.pallet, c.scenario.sensor_noise, with).Process(c.frame.image, c.prior, &d);
  ASSERT_TRUE(o.HasPose()) << o.message;
  ASSERT_EQ(d.segments.size(), d_without.segments.size());
  const PoseHypothesis& wrong = o.hypotheses.front();
  for (int j = 0; j < 3; ++j) {
    const int k = wrong.segment_of_block[static_cast<std::size_t>(j)];
    ASSERT_GE(k, 0) << wrong.label;
    const double edge = d.above_stripe_edge[static_cast<std::size_t>(k)];
    if (j == 1) {
      EXPECT_LT(edge, without.above_stripe_edge_min) << "the box taken for the middle block";
    } else {
      EXPECT_GE(edge, without.above_stripe_edge_min) << "block " << j;
    }
  }
}

// Frames 12 and 36 of `palletdock accuracy --scenario scenarios/clutter.json --frames 40
// --scenes 40` at 3.5 m: loads hide the outer blocks and only the middle block is in
// view. With `with` its reading is the best (it ranks above "none of them"). With
// `without` "none" ranked first until stop 34; since "none" counts its anchor's
// placement once (PerceptionOptions::none_anchor_once) the reading still ranks first
// there, but its lead over "none" is smaller.
void ExpectMiddleBlockAloneIsRead(const ClutterFrame& c, const PerceptionOptions& with,
                                  const PerceptionOptions& without) {
  EXPECT_FALSE(mission::FaceInView(0, c.frame.truth));
  EXPECT_TRUE(mission::FaceInView(1, c.frame.truth));
  EXPECT_FALSE(mission::FaceInView(2, c.frame.truth));
  double lead[2] = {0.0, 0.0};
  for (const bool on : {true, false}) {
    SCOPED_TRACE(on ? "with" : "without");
    const Perception perception(c.scenario.camera, c.scenario.pallet, c.scenario.sensor_noise, on ? with : without);
    PerceptionDetails d;
    const Observation o = perception.Process(c.frame.image, c.prior, &d);
    ASSERT_TRUE(o.HasPose()) << o.message;
    EXPECT_TRUE(mission::TrueAssociation(o.hypotheses.front(), d, c.frame.truth)) << o.hypotheses.front().label;
    lead[on ? 0 : 1] = d.best_rank - d.none_rank;
    if (on) {
      EXPECT_FALSE(mission::NoneRanksFirst(o, d)) << o.message;
      EXPECT_TRUE(mission::BestReadingIsTrue(o, d, c.frame.truth)) << o.message;
      EXPECT_LT(Nees(o.hypotheses.front(), c.frame.truth.X_VP), 16.3 * 1.25 * 1.25);
    }
  }
  EXPECT_GT(lead[0], lead[1]) << "the reading's lead over none with and without";
}

// Frame 12: the load in the slot right of the middle block hangs over the deck's board,
// its side 4.5 px (11 mm) outside the block's. Read as found anywhere within 4 px of the
// side, that edge was the block's own and cost it 2.7 nats; an edge only beyond 2 px is
// a neighbour's, about as likely beside a block as beside clutter.
TEST(RenderedFrames, NeighboursSidesOverTheBoardAreNotTheBlocksOwn) {
  const ClutterFrame c(1201005, 100500012, {3.502913693081938, 0.0016521589458210525, -0.0003288981933049815},
                       {3.556588412039253, 0.010173335518650378, 0.019029867859643421});
  PerceptionOptions with;
  with.log_occluder_prior = kLoadlessOccluderPrior;  // the clutter pallets' rate mends or breaks it (above)
  with.score_unassigned_with_prior = false;  // the lone block's neighbours scored with the prior mend it too
  // and so does leaving unscored the face above its stripe, under a load's bottom edge
  with.above_stripe_covered_fraction = 2.0;
  PerceptionOptions without = with;  // found or not within the whole window, as before
  without.deck_near_half_window_px = without.band_edge_half_window_px;
  without.deck_edge_rate_block = 0.05;
  without.deck_edge_rate_clutter = 0.75;
  ExpectMiddleBlockAloneIsRead(c, with, without);
}

// Frame 36: a load standing on the deck over the middle block hangs down in front of the
// board, its sides within 2 px of the block's. The board is not seen there: the face
// above the stripe shows the load's bottom edge under the board's top, and the band at
// the block's sides is not read.
TEST(RenderedFrames, BoardCoveredOverABlockIsNotRead) {
  const ClutterFrame c(3601005, 100500036, {3.4981554505976025, -0.0004945291998940211, -0.002376922416900957},
                       {3.5427508566197443, 0.014425002337796523, 0.012571300413784705});
  PerceptionOptions with;
  PerceptionOptions without = with;
  without.board_seen_check = false;
  ExpectMiddleBlockAloneIsRead(c, with, without);
  PerceptionDetails d;
  const Observation o =
      Perception(c.scenario.camera, c.scenario.pallet, c.scenario.sensor_noise).Process(c.frame.image, c.prior, &d);
  ASSERT_TRUE(o.HasPose()) << o.message;
  const int k = o.hypotheses.front().segment_of_block[1];
  ASSERT_GE(k, 0) << o.hypotheses.front().label;
  EXPECT_GE(d.board_cover_edge[static_cast<std::size_t>(k)], with.above_stripe_edge_min);
}

// Frames 94 at 1 m and 111 at 1.5 m of `palletdock accuracy --scenario
// scenarios/clutter.json --frames 200 --scenes 200`: loads hide two blocks and one is in
// view: a block-like segment is a block or a load at the block's place. The hypotheses
// are ranked with the prior's log-density of their poses; "none", ranked the same way
// with the density of a false reading's pose (false_reading_density), falls below the
// lone block's reading. Since stop 34 the log-likelihoods alone do so too (below).
TEST(RenderedFrames, NoneIsRankedWithThePriorAsTheHypothesesAre) {
  struct Case {
    std::uint64_t scene_seed, render_seed;
    Pose2 truth, prior_mean;
    int in_view;
  };
  for (const Case& k : {Case{9401000, 100000094, {1.0005434695862894, -0.0020429377213899611, 0.0014560285852521361},
                             {1.0086330194709137, -0.04124276735233199, -0.028724163731925174}, 2},
                        Case{11101001, 100100111, {1.5023453967662979, 0.0016246328013853669, -0.0028308972450746248},
                             {1.5266312614107762, 0.01828239850317899, 0.039930240188499035}, 1}}) {
    SCOPED_TRACE("scene " + std::to_string(k.scene_seed));
    const ClutterFrame c(k.scene_seed, k.render_seed, k.truth, k.prior_mean);
    for (int j = 0; j < 3; ++j) EXPECT_EQ(mission::FaceInView(j, c.frame.truth), j == k.in_view) << "block " << j;
    PerceptionDetails d;
    const Observation o = c.Read(PerceptionOptions{}, &d);
    ASSERT_TRUE(o.HasPose()) << o.message;
    ASSERT_TRUE(o.none_log_likelihood.has_value());
    const PoseHypothesis& h = o.hypotheses.front();
    EXPECT_TRUE(mission::TrueAssociation(h, d, c.frame.truth)) << h.label;
    // Until stop 34 the log-likelihoods alone put "none" first here (by 0.4 and 1.2
    // nats): it counted the lone block's placement twice, as the false reading's and as
    // the occluder's (PerceptionOptions::none_anchor_once).
    EXPECT_GT(h.log_likelihood, *o.none_log_likelihood) << "the placement counted once";
    EXPECT_NEAR(d.none_rank,
                *o.none_log_likelihood + std::log(PerceptionOptions{}.false_reading_density) +
                    1.5 * std::log(2.0 * std::numbers::pi),
                1e-9);
    EXPECT_GT(d.best_rank, d.none_rank);
    EXPECT_FALSE(mission::NoneRanksFirst(o, d)) << o.message;
    EXPECT_TRUE(mission::BestReadingIsTrue(o, d, c.frame.truth)) << o.message;
    EXPECT_LT(Nees(h, c.frame.truth.X_VP), 16.3 * 1.25 * 1.25);
  }
}

// The first hypothesis of frame c read with o, which must be a pose whose association
// is true and which has edges; whether one of its edges is `edge`; its y error.
struct FrontReading {
  PoseHypothesis h;
  bool edge_found{false};
  double y_error{0.0};
};
void ReadTrueFront(const ClutterFrame& c, const PerceptionOptions& o,
                   const std::function<bool(const EdgeFeature&)>& edge, FrontReading* out) {
  PerceptionDetails d;
  const Observation obs = c.Read(o, &d);
  ASSERT_TRUE(obs.HasPose()) << obs.message;
  out->h = obs.hypotheses.front();
  ASSERT_TRUE(mission::TrueAssociation(out->h, d, c.frame.truth)) << out->h.label;
  ASSERT_FALSE(d.edges.empty());
  for (const EdgeFeature& e : d.edges.front()) out->edge_found = out->edge_found || edge(e);
  out->y_error = out->h.X_VP.y - c.frame.truth.X_VP.y;
}

// Frame 120 at 2.5 m of `palletdock accuracy --scenario scenarios/clutter.json --frames
// 200 --scenes 200`: the right block's inner side face is in view and the stripe runs
// on it from the corner (u 811.6) out to u 803; the image edge at u 801.9 is where that
// face ends. From the segments' pose, 7 px off, the far end was predicted at u 796 and
// the bevel's outer end at 804, so that edge was taken for the bevel's outer end and the
// pose's y went 6.9 mm off against a std of 0.26 mm. Bounded by the side face's samples
// (side_face_samples_bound_edges) the edge is not the side's and y is within its std.
TEST(RenderedFrames, SideFacesSeenEndIsNotTheBlocksCorner) {
  const ClutterFrame c(12001003, 100300120, {2.4975794567020184, -0.0025221282009628984, 0.0010620243623941754},
                       {2.4853200573194973, 0.051241283937667789, -0.01039289904809911});
  for (int j = 0; j < 3; ++j) EXPECT_TRUE(mission::FaceInView(j, c.frame.truth)) << "block " << j;
  for (const bool on : {true, false}) {
    SCOPED_TRACE(on ? "bounded by the side face" : "the predicted far end alone");
    PerceptionOptions o;
    o.side_face_samples_bound_edges = on;
    FrontReading r;  // the edge: the right block's left side beyond u 803
    ASSERT_NO_FATAL_FAILURE(
        ReadTrueFront(c, o, [](const EdgeFeature& e) { return e.block == 0 && e.side == 1 && e.u_px < 803.0; }, &r));
    const PoseHypothesis& h = r.h;
    const bool far_end_used = r.edge_found;
    const double y_error = r.y_error;
    if (on) {
      EXPECT_FALSE(far_end_used);
      EXPECT_LT(std::abs(y_error), 3.0 * std::sqrt(h.covariance(1, 1))) << y_error;
      EXPECT_LT(Nees(h, c.frame.truth.X_VP), 16.3 * 1.25 * 1.25);
    } else {
      EXPECT_TRUE(far_end_used);
      EXPECT_GT(std::abs(y_error), 0.005) << "the edge pulls the block's side out";
      EXPECT_GT(Nees(h, c.frame.truth.X_VP), 100.0);
    }
  }
}

// Clutter 4 m, frame 31 (`palletdock accuracy --scenario scenarios/clutter.json --frames
// 200 --scenes 200`): only the right block is in view; loads hang in front of the left
// and middle blocks' places. The right block alone fits 292 mrad off in heading (std
// 117 mrad: 34 samples over 94 mm at 4 m), and at that heading its neighbours' places
// miss the loads, so they cost 9.2 nats as hidden and "none" ranks first. Scored at the
// pose the fit and the prior (2 deg) give together, they are the loads' occluded
// blocks, and the right block's reading ranks first; its pose is still the fit's.
TEST(RenderedFrames, LoneFarBlocksNeighboursAreScoredWhereThePriorPutsThem) {
  const ClutterFrame c(3101006, 100600031, {4.0025550316194183, -0.002634817474568416, 0.0057089879434408207},
                       {3.9664846408473697, -0.0076479742069839023, 0.00048497241844779482});
  for (int j = 0; j < 3; ++j) EXPECT_EQ(mission::FaceInView(j, c.frame.truth), j == 0) << "block " << j;
  for (const bool on : {true, false}) {
    SCOPED_TRACE(on ? "scored with the prior" : "scored at the fit's pose");
    PerceptionOptions o;
    o.score_unassigned_with_prior = on;
    PerceptionDetails d;
    const Observation obs = c.Read(o, &d);
    ASSERT_TRUE(obs.HasPose()) << obs.message;
    if (on) {
      EXPECT_FALSE(mission::NoneRanksFirst(obs, d));
      EXPECT_TRUE(mission::BestReadingIsTrue(obs, d, c.frame.truth)) << obs.hypotheses.front().label;
      EXPECT_EQ(obs.hypotheses.front().segment_of_block[1], -1);
      EXPECT_EQ(obs.hypotheses.front().segment_of_block[2], -1);
    } else {
      EXPECT_TRUE(mission::NoneRanksFirst(obs, d));
    }
  }
}

// Clutter 1 m, frame 6 (`palletdock accuracy --scenario scenarios/clutter.json --frames
// 200 --scenes 200`): a load's face lies just above the stripe on the middle block's
// face over u 640-713, and the stripe there is clipped (1 m). One level for both sides
// of the clipped profile read its rows 0.8 px too high there, 1.5 mm of range: the face's
// segment split at u 701, the block's reading took its first part, and the pallet read
// without the middle block ranked first. Each side's own level and the flanks' crossings
// put the rows on the truth's.
TEST(RenderedFrames, ClippedStripeUnderALoadsFaceKeepsItsRow) {
  const ClutterFrame c(601000, 100000006, {1.0011693216382349, -0.0013065655170754059, 0.0037104671364424778},
                       {1.0086562677101434, -0.044978570568733618, 0.01106383859333058});
  for (const bool on : {true, false}) {
    SCOPED_TRACE(on ? "each side's level, the flanks' crossings" : "one level, the centre of gravity");
    PerceptionOptions o;
    o.peaks.saturated_two_surface_crossings = on;
    PerceptionDetails d;
    const Observation obs = c.Read(o, &d);
    ASSERT_TRUE(obs.HasPose()) << obs.message;
    // The rows' mean error over the columns under the load's face: one column's row has
    // a std of about 0.1 px, the mean of 24 (speckle correlated over 0.7 px) about 0.03;
    // read with each side's level it is +0.09 px (the lower side's clip), one level -0.73.
    double sum = 0.0;
    int n = 0;
    for (const StripePeak& p : d.peaks)
      if (p.u_px >= 690.0 && p.u_px <= 713.0) {
        const auto& col = c.frame.truth.columns[static_cast<std::size_t>(std::lround(p.u_px))];
        ASSERT_EQ(col.label, sim::SurfaceLabel::kBlockFace);
        sum += p.v_px - col.row_px, ++n;
      }
    ASSERT_GE(n, 20);
    const double mean = sum / n;
    // The middle block's face (u 553-733 in the truth) in one segment or not.
    bool one_segment = false;
    for (const Segment& s : d.segments) one_segment = one_segment || (s.u_left_px <= 560.0 && s.u_right_px >= 725.0);
    const PoseHypothesis& h = obs.hypotheses.front();
    if (on) {
      EXPECT_LT(std::abs(mean), 0.15) << mean;
      EXPECT_TRUE(one_segment);
      EXPECT_TRUE(mission::TrueAssociation(h, d, c.frame.truth)) << h.label;
      EXPECT_GE(h.segment_of_block[1], 0) << "the middle block is read";
    } else {
      EXPECT_LT(mean, -0.5) << "the rows move toward the load's brighter face";
      EXPECT_FALSE(one_segment);
      EXPECT_LT(h.segment_of_block[1], 0) << h.label;
    }
  }
}

// The same frame: the load's face hides the middle block's left bevel from the camera
// (u 540-552) where the stripe climbs it above the face's bottom edge, so the stripe
// ends 14 px inside the block's side. Read as the bevel's outer end (0.5 px std), that
// end put the pose 4.8 mm off in y against a std of 0.31 mm; beyond it, at the row the
// stripe runs on to, the image shows the load's face, so it is not read.
TEST(RenderedFrames, StripeHiddenByALoadsFaceEndsNoBlock) {
  const ClutterFrame c(601000, 100000006, {1.0011693216382349, -0.0013065655170754059, 0.0037104671364424778},
                       {1.0086562677101434, -0.044978570568733618, 0.01106383859333058});
  for (const int rows : {4, 0}) {
    SCOPED_TRACE(rows > 0 ? "the hidden end not read" : "every stripe end read");
    PerceptionOptions o;
    o.stripe_end_occlusion_rows = rows;
    FrontReading r;  // the edge: the middle block's left stripe end at u 552.5
    ASSERT_NO_FATAL_FAILURE(ReadTrueFront(
        c, o,
        [](const EdgeFeature& e) {
          return e.block == 1 && e.side == 1 && e.kind == EdgeKind::kBevelOuter && e.u_px > 548.0;
        },
        &r));
    const PoseHypothesis& h = r.h;
    const bool hidden_end = r.edge_found;
    const double y_error = r.y_error;
    if (rows > 0) {
      EXPECT_FALSE(hidden_end);
      EXPECT_LT(std::abs(y_error), 3.0 * std::sqrt(h.covariance(1, 1))) << y_error;
    } else {
      EXPECT_TRUE(hidden_end);
      EXPECT_GT(std::abs(y_error), 0.004);
      EXPECT_GT(std::abs(y_error), 10.0 * std::sqrt(h.covariance(1, 1)));
    }
  }
}

// Clutter 1 m, frame 115 (`palletdock accuracy --scenario scenarios/clutter.json --frames
// 200 --scenes 200`): the left block is worn to 91.6 mm with 15.9 and 15.8 mm bevels,
// and the stripe runs on from its right bevel onto its inner side face (u 229-236, a
// segment of its own since the run bends there). Walked over as the chamfer's, the side
// face's far end (u 234.5) was read as the bevel's outer end: the block fitted 98.3 mm
// wide with 19.6 and 23.9 mm bevels, 9.6 nats of size prior, and the pallet read without
// it ranked first. The walk stops before the side face, and the block is read at its
// width. (The side face's stripe climbs under the deck's board past u 234, so the rule
// for hidden stripe ends also drops that end; it is off here, to show this rule alone.)
TEST(RenderedFrames, SideFaceIsNotTheChamfersStripe) {
  const ClutterFrame c(11501000, 100000115, {1.0018645208833523, -0.0021323550071186475, -0.0023762113352396308},
                       {0.98357167513442323, 0.008696987606522065, -0.005644169924028805});
  ASSERT_TRUE(mission::FaceInView(2, c.frame.truth));
  for (const bool on : {true, false}) {
    SCOPED_TRACE(on ? "the walk stops at the side face" : "the walk runs over it");
    PerceptionOptions o;
    o.side_face_stops_stripe_end = on;
    o.stripe_end_occlusion_rows = 0;
    PerceptionDetails d;
    const Observation obs = c.Read(o, &d);
    ASSERT_TRUE(obs.HasPose()) << obs.message;
    // The first hypothesis that reads the left block: its stripe end past u 229 on the
    // block's right side, and its fitted width.
    int with_left = -1;
    for (std::size_t i = 0; i < obs.hypotheses.size() && with_left < 0; ++i)
      if (obs.hypotheses[i].segment_of_block[2] >= 0) with_left = static_cast<int>(i);
    ASSERT_GE(with_left, 0);
    ASSERT_LT(static_cast<std::size_t>(with_left), d.edges.size());
    ASSERT_LT(static_cast<std::size_t>(with_left), d.fits.size());
    bool end_on_side_face = false;
    for (const EdgeFeature& e : d.edges[static_cast<std::size_t>(with_left)])
      end_on_side_face = end_on_side_face || (e.block == 2 && e.side == 0 && e.kind == EdgeKind::kBevelOuter && e.u_px > 229.0);
    const double width = d.fits[static_cast<std::size_t>(with_left)].block_widths_m[2];
    if (on) {
      EXPECT_EQ(with_left, 0) << obs.hypotheses.front().label;
      EXPECT_TRUE(mission::TrueAssociation(obs.hypotheses.front(), d, c.frame.truth));
      EXPECT_FALSE(end_on_side_face);
      EXPECT_NEAR(width, 0.0916, 0.003);  // the width prior's std is 4 mm
    } else {
      EXPECT_GT(with_left, 0) << "the left block's reading ranks below one without it";
      EXPECT_TRUE(end_on_side_face);
      EXPECT_GT(width, 0.0916 + 0.005);
    }
  }
}

// The stripe's peaks as read at stop 24: the filtered change between two surfaces
// tested column by column against 20 DN and six times the pixels' noise, and lone
// outlier columns kept. The frames
// below showed their option's case with these peaks; the peaks read since (the mean
// change over five columns against 10 DN and four times the noise, lone outliers
// dropped) no longer split
// their faces' stripes, and no frame of the command's 1400 (200 layouts per range)
// shows it.
PerceptionOptions Stop24Peaks() {
  PerceptionOptions o;
  o.peaks.two_surface_filtered_min = 20.0;
  o.peaks.two_surface_average_px = 0;
  o.peaks.two_surface_noise_sigmas = 6.0;
  o.drop_lone_spikes = false;
  return o;
}

// Frame 33 at 2 m (`--frames 40 --scenes 40`): loads hide the left and middle blocks. Two
// boxes stand side by side at the same depth before the middle block's place, and the
// stripe over them splits between them. The nearer box's side over the board lies
// beyond the near window of its segment's end, and the stripe runs on at its depth past
// that end: the edge is read as the segment's own side, the box's, and read as the
// middle block it scores 3 nats less (deck -4.5 against -1.3). The right block alone is
// then the best reading; with that edge read as a neighbour's, the box and the right
// block were.
TEST(RenderedFrames, EdgePastASplitSegmentsEndIsItsOwnSide) {
  const ClutterFrame c(3301002, 100200033, {2.0009002147204211, 0.00027505309532564401, -0.0059680174024750281},
                       {2.031646409868106, 0.023500420553436766, -0.013928972040713227});
  PerceptionOptions with;
  with.log_occluder_prior = kLoadlessOccluderPrior;  // the clutter pallets' rate mends or breaks it (above)
  PerceptionOptions without = with;
  without.deck_far_own_where_surface_runs_on = false;
  ExpectOptionMendsClutterFrame(c, with, without, -1.0);
}

// Frame 17 at 2 m of `palletdock accuracy --scenario scenarios/clutter.json --frames 40
// --scenes 40`: the middle block is worn, its bevels 20-25 mm where nominal is 10, and its
// stripe splits at them into a flat face 0.100 m wide, 25 mm under the nominal 0.125.
// With the pallet's wear (4 mm on the width and on each bevel) in the width's std the
// flat face is still the middle block's; without, it is gated out and the right block
// alone is read.
TEST(RenderedFrames, WornBlocksFlatFaceIsStillItsBlocks) {
  const ClutterFrame c(1701002, 100200017, {1.9987848109808706, -0.0013007419718080915, -0.0012135965532479897},
                       {2.0148094063889146, 0.051817065800244366, 0.030543368371424722});
  PerceptionOptions with;
  PerceptionOptions without = with;
  without.width_wear_sigma_m = 0.0;
  ExpectOptionMendsClutterFrame(c, with, without, -1.0, /*every_block_in_view=*/true);
}

// Frame 98 at 4 m with 200 layouts (`--frames 200 --scenes 200`): two loads hide the
// middle block; the outer blocks' stripes are whole (32 and 35 columns). The fit of the
// two started from the front line through the samples kept (the middle halves of the two
// stripes, 16 and 17 columns, each line's direction uncertain by tens of mrad at 4 m)
// ends in another minimum, 0.27 m and 0.65 rad off, 14 nats under; started from the two
// segments' common front line, fixed over the blocks' 0.70 m, it ends 2 mm and 10 mrad
// off and is the best reading by 28 nats.
TEST(RenderedFrames, TwoBlocksFitStartsFromTheirCommonFrontLine) {
  const ClutterFrame c(9801006, 100600098, {4.00196907195701, -0.00051145595875269146, 0.0047921665203429593},
                       {3.9500849498661115, -0.0092263094663130648, 0.071555983070351478});
  PerceptionOptions with;
  // As found, at stop 26: a stepped stripe left out of the fit. With it kept (carrying its
  // shared row error) the start from the kept samples' line ends near the truth too.
  with.stepped_stripe_left_out = true;
  PerceptionOptions without = with;
  without.start_heading_from_segment_lines = false;
  ExpectOptionMendsClutterFrame(c, with, without, -1.0, /*every_block_in_view=*/true);
}

// Frame 134 at 2.5 m with 200 layouts (`--frames 200 --scenes 200`): three loads hide the
// left and middle blocks. The right block alone, the true reading, is not among the
// first eight by its geometry's score (the loads' segments, block-wide, pair and triple
// with it): with 8 fitted hypotheses it is not offered, with 12 it is, and it is the best
// reading by 17 nats.
// (Of that command's 1400 frames, 3 offer the true reading with 12 and not with 8.)
TEST(RenderedFrames, TwelveHypothesesOfferTheLoneBlock) {
  const ClutterFrame c(13401003, 100300134, {2.4977036434443813, 0.00043586369970805613, -0.0051406079257962931},
                       {2.4440195300157228, -0.011137540308540739, 0.021867381123603018});
  for (const int n : {12, 8}) {
    PerceptionOptions o;
    o.max_hypotheses = n;
    PerceptionDetails d;
    const Observation obs = c.Read(o, &d);
    ASSERT_TRUE(obs.HasPose()) << obs.message;
    const bool offered = std::any_of(obs.hypotheses.begin(), obs.hypotheses.end(), [&](const PoseHypothesis& h) {
      return mission::TrueAssociation(h, d, c.frame.truth);
    });
    EXPECT_EQ(offered, n == 12) << n << " hypotheses: " << obs.message;
    if (n == 12) {
      EXPECT_TRUE(mission::BestReadingIsTrue(obs, d, c.frame.truth)) << obs.message;
    }
  }
}

// The view angle is the front's turn plus the block's bearing from the camera.
TEST(RenderedFrames, FrontViewAngleIsTheTurnFromTheLineOfSight) {
  const Eigen::Vector2d camera(0.1, 0.0);
  EXPECT_NEAR(FrontViewAngleRad({2.1, 0.0, 0.0}, 0.0, camera), 0.0, 1e-12);
  EXPECT_NEAR(FrontViewAngleRad({2.1, 0.0, 0.3}, 0.0, camera), 0.3, 1e-12);
  EXPECT_NEAR(FrontViewAngleRad({2.1, 0.0, -0.3}, 0.0, camera), 0.3, 1e-12);
  // The right block at y = -0.35 m, 2 m ahead: its line of sight is atan(0.35 / 2) off
  // the front's normal when the front faces straight back, and that less a turn towards it.
  EXPECT_NEAR(FrontViewAngleRad({2.1, 0.0, 0.0}, -0.35, camera), std::atan(0.35 / 2.0), 1e-12);
  EXPECT_NEAR(FrontViewAngleRad({2.1, 0.0, -0.1}, -0.35, camera),
              std::abs(std::atan2(0.35 * std::cos(0.1), 2.0 + 0.35 * std::sin(-0.1)) - 0.1), 1e-12);
  EXPECT_NEAR(FrontViewAngleRad({2.1, 0.0, 1.6}, 0.0, camera), 1.6, 1e-12);
}

// Frame 46 at 3.5 m of the same command with 200 layouts (`--frames 200 --scenes 200`),
// with the stop-24 peaks: the right block's segment read alone as the left or the right
// block fits a front turned 1.5 rad, 86 degrees from the line of sight, which no
// block-wide stripe could show. Such readings are not offered, and the true reading
// stays the best.
TEST(RenderedFrames, FrontTurnedFromTheCameraIsNotAReading) {
  const ClutterFrame c(4601005, 100500046, {3.5022441163688995, 0.00099609131079647466, 0.00024792857495096923},
                       {3.5109618336436181, 0.0071014296754392274, 0.0037785641740000499});
  const Eigen::Vector2d camera(c.scenario.camera.mount_x_m, c.scenario.camera.mount_y_m);
  for (const double max_angle : {PerceptionOptions{}.max_view_angle_rad, 0.5 * std::numbers::pi}) {
    PerceptionOptions o = Stop24Peaks();
    o.max_view_angle_rad = max_angle;
    PerceptionDetails d;
    const Observation obs = c.Read(o, &d);
    ASSERT_TRUE(obs.HasPose()) << obs.message;
    EXPECT_TRUE(mission::BestReadingIsTrue(obs, d, c.frame.truth)) << obs.message;
    double worst = 0.0;
    for (const PoseHypothesis& h : obs.hypotheses)
      for (int j = 0; j < 3; ++j)
        if (h.segment_of_block[static_cast<std::size_t>(j)] >= 0)
          worst = std::max(worst, FrontViewAngleRad(h.X_VP, c.scenario.pallet.front_blocks[j].center_y_m, camera));
    if (max_angle < 1.5) {
      EXPECT_LE(worst, max_angle) << obs.message;
    } else {
      EXPECT_GT(worst, PerceptionOptions{}.max_view_angle_rad) << obs.message;
    }
  }
}

// Frame 12 at 4 m (`--frames 40 --scenes 40`): a load hides the left block. A load's
// bottom edge runs 1.2 px above the right block's stripe: the green + blue changes by
// 45 DN there, the filtered level by 17-25 DN. Tested column by column against 20 DN
// (the stop-24 peaks), the change splits some columns' windows and not others, and
// those others' rows come out 0.3-0.8 px high (3-7 cm deep): the block's line is turned
// or split, and the middle block alone is the best reading. With the
// mean change over five columns against 10 DN every column of the face is split, and
// the middle and right blocks are.
TEST(RenderedFrames, FaceUnderALoadsEdgeKeepsItsRowsOverEveryColumn) {
  const ClutterFrame c(1201006, 100600012, {4.0024187162975506, 0.0029056276956624591, 0.0042628199209725865},
                       {3.9860517273653988, -0.0053847755580275231, -0.013725848514408591});
  ExpectOptionMendsClutterFrame(c, PerceptionOptions{}, Stop24Peaks(), -1.0, /*every_block_in_view=*/true);
}

// The same frame with the stop-24 peaks: one column of the right block's stripe (u 767)
// reads 0.8 px high, 6.6 cm deeper than its neighbours, which agree. Kept, it splits the
// block's segment in two (22 and 6 columns); dropped as a lone outlier, the segment
// runs over the whole face.
TEST(RenderedFrames, LoneOutlierColumnDoesNotSplitItsFace) {
  const ClutterFrame c(1201006, 100600012, {4.0024187162975506, 0.0029056276956624591, 0.0042628199209725865},
                       {3.9860517273653988, -0.0053847755580275231, -0.013725848514408591});
  for (const bool drop : {true, false}) {
    PerceptionOptions o = Stop24Peaks();
    o.drop_lone_spikes = drop;
    PerceptionDetails d;
    const Observation obs = c.Read(o, &d);
    ASSERT_TRUE(obs.HasPose()) << obs.message;
    const bool spans = std::any_of(d.segments.begin(), d.segments.end(), [](const Segment& g) {
      return g.u_left_px <= 760.0 && g.u_right_px >= 772.0;
    });
    EXPECT_EQ(spans, drop) << (drop ? "dropped" : "kept");
    if (drop) {
      EXPECT_GE(d.dropped_spikes, 1);
    } else {
      EXPECT_EQ(d.dropped_spikes, 0);
    }
  }
}

// The last stop (1.0 m) of clutter consistency trial 74 (`palletdock consistency --scenario
// scenarios/clutter.json --trials 200`; its seeds and region of interest, rendered here
// without the trial's calibration error): the middle block's right bevel is worn to about
// 3 mm, and its stripe ends there with nothing behind it for 13 columns (the pocket). The
// image edge read on that side is the pocket's far side, 13 px further out; read as the
// block's, it pulls the pose 5 mm sideways (7 mm in the trial: NEES 446 at that stop).
// The laser leaves the block at its bevel's outer end: with that edge dropped the pose is
// within 0.1 mm.
TEST(RenderedFrames, ImageEdgePastAClearStripeEndIsNotTheBlocks) {
  Gaussian3 roi;
  roi.mean = Eigen::Vector3d(0.99746065648428905, 0.0010261990793661293, -0.0015699332155690374);
  roi.covariance << 6.5690034093748935e-06, 8.6602910154230647e-08, -6.8247442211598258e-08, 8.6602910154230647e-08,
      2.964018530314782e-06, 1.4971933047095962e-06, -6.8247442211598258e-08, 1.4971933047095962e-06,
      1.1230729956559475e-06;
  const ClutterFrame c(10582471827204892518ULL, 13244372071921977076ULL, 16556491976544962892ULL,
                       {0.99678343127740021, 0.0021094978293607625, 0.00032505900545565236}, roi);
  for (const bool gate : {true, false}) {
    PerceptionOptions o;
    if (!gate) o.stripe_end_edge_gate_px = 1e3;
    PerceptionDetails d;
    const Observation obs = c.Read(o, &d);
    ASSERT_TRUE(obs.HasPose()) << obs.message;
    EXPECT_TRUE(mission::BestReadingIsTrue(obs, d, c.frame.truth)) << obs.message;
    const double dy = obs.hypotheses.front().X_VP.y - c.frame.truth.X_VP.y;
    std::printf("%s: best %s, y error %.2f mm\n", gate ? "gated" : "not gated", obs.hypotheses.front().label.c_str(),
                1e3 * dy);
    if (gate) {
      EXPECT_LT(std::abs(dy), 0.003);
    } else {
      EXPECT_GT(std::abs(dy), 0.005);
    }
  }
}

// Stop 4 (1.59 m), frame 1 of clutter consistency trial 166 (seed 167; its seeds, region
// of interest and calibration error as the trial had them at stop 31): a load hangs 4 mm
// in front of the middle block's face, which only its bevels show. Read without the
// middle block (the true reading), the fit takes the left block's right bevel to
// nothing, and the image edge read on that side as either end of the bevel was scored
// against the two ends of that fitted bevel, which coincide: about 10 px off at a std
// of 0.52 px, -201 nats of edges, and the reading 205 nats below the best. The fit weighs
// such an edge with half the nominal bevel's span; scored so too, the true reading is
// within a few nats of the load read as the middle block (4.7 here; the trial's history
// went the load's way from this frame and ended with it on top).
TEST(RenderedFrames, EitherEndEdgeIsScoredWithTheSpreadTheFitGaveIt) {
  Gaussian3 roi;
  roi.mean = Eigen::Vector3d(1.5930673056476443, 0.001344992507169532, 0.00036308450802616406);
  roi.covariance << 6.1943659964970621e-06, -1.154211569512761e-06, -2.0497840466971341e-07, -1.154211569512761e-06,
      1.8909502465546557e-06, 9.8370116662198306e-07, -2.0497840466971341e-07, 9.8370116662198306e-07,
      6.2737905132638005e-07;
  const ClutterFrame c(12834851533802764123ULL, 9347611585404709262ULL, 3469686456679121643ULL,
                       {1.5913504302645856, -0.0018998977293898794, -0.0016414882474761298}, roi,
                       /*calibration_error=*/true);
  PerceptionDetails d;
  const Observation o = c.Read(PerceptionOptions{}, &d);
  ASSERT_TRUE(o.HasPose()) << o.message;
  ASSERT_EQ(d.terms.size(), o.hypotheses.size());
  int found = 0;
  for (std::size_t i = 0; i < o.hypotheses.size(); ++i) {
    const PoseHypothesis& h = o.hypotheses[i];
    if (!mission::TrueAssociation(h, d, c.frame.truth)) continue;
    ++found;
    EXPECT_GT(d.terms[i].edges, -20.0) << h.label;
    EXPECT_GT(h.log_likelihood, o.hypotheses.front().log_likelihood - 10.0) << h.label;
  }
  EXPECT_EQ(found, 1);
}

// Frame 12 at 1.5 m (`--frames 40 --scenes 40`): the left block's stripe has no peak in
// one column near its left end (u 285), 11 columns inside the block's side. The walk out
// to the stripe's end stopped there and put the bevel's outer end 11 px inside, and the
// middle and right blocks without the left ranked first; across the gap it reaches the
// block's side, and all three blocks are the best reading.
TEST(RenderedFrames, StripeEndIsFoundAcrossAColumnWithoutAPeak) {
  const ClutterFrame c(1201001, 100100012, {1.4978827505330767, -0.0015691068800221556, -0.0076830836958580199},
                       {1.5057278099140152, 0.029489554672701802, -0.037879819212313634});
  PerceptionOptions with;
  PerceptionOptions without = with;
  without.stripe_end_across_gaps = false;
  ExpectOptionMendsClutterFrame(c, with, without, -1.0, /*every_block_in_view=*/true);
}

// Frame 18 at 1.5 m (`--frames 40 --scenes 40`): loads hide the left block. Of the three
// Radon lines, none runs along the pallet front's stripe: the second crosses it at the
// middle block and is 10 px off at the right block, so that block's columns are searched
// away from its stripe and only 26 of its 95 get a peak there. The front's line at the
// prior's mean, searched too, finds them all, and the middle and right blocks are the
// best reading (the middle alone without).
TEST(RenderedFrames, PriorsStripeLineIsSearchedToo) {
  const ClutterFrame c(1801001, 100100018, {1.4976568122813774, -0.001671840214067134, -0.0083357678374067993},
                       {1.48161928505087, 0.018983018555200838, 0.009218910749489816});
  PerceptionOptions with;
  PerceptionOptions without = with;
  without.search_prior_stripe_line = false;
  ExpectOptionMendsClutterFrame(c, with, without, -1.0, /*every_block_in_view=*/true);
}

// At 1.37 m a load box hangs over the middle block with its bottom edge just above the
// stripe: the step in the background pulls the middle block's stripe rows up by 0.47 px
// along the whole face (clean faces: within 0.03 px), and read as noise, with the right
// block's stripe, the fit's heading is 12 mrad off against a std of 0.6 mrad. With that
// stripe's shared row error (an offset and a tilt) in the fit, or with the stripe left
// out (stepped_stripe_left_out, stops 22-26), the covariance holds the error. The
// stripe is clipped there: read with each side's own level (saturated_two_surface_
// crossings), its rows are not pulled, and the pose is consistent without the shared
// error too; the rows pulled (one level for both sides), it is not.
TEST(RenderedFrames, StripeUnderABackgroundStepCarriesItsSharedError) {
  const ClutterFrame c(202, {1.3711973526941261, -0.13300468582633557, 6.3923435587873207 * kDeg});
  PerceptionOptions pulled;
  pulled.peaks.saturated_two_surface_crossings = false;
  PerceptionOptions left_out = pulled;
  left_out.stepped_stripe_left_out = true;
  PerceptionOptions unread = pulled;
  unread.background_step_exclusion = false;
  PerceptionOptions unread_crossings;
  unread_crossings.background_step_exclusion = false;
  const PerceptionOptions options[5] = {PerceptionOptions{}, pulled, left_out, unread, unread_crossings};
  double nees[5] = {0.0, 0.0, 0.0, 0.0, 0.0};
  for (int v = 0; v < 5; ++v) {
    const Perception perception(c.scenario.camera, c.scenario.pallet, c.scenario.sensor_noise, options[v]);
    PerceptionDetails d;
    const Observation o = perception.Process(c.frame.image, c.prior, &d);
    ASSERT_TRUE(o.HasPose()) << o.message;
    const PoseHypothesis& h = o.hypotheses.front();
    ASSERT_TRUE(mission::TrueAssociation(h, d, c.frame.truth, /*allow_missed_blocks=*/true)) << h.label;
    nees[v] = Nees(h, c.frame.truth.X_VP);
  }
  EXPECT_LT(nees[0], 16.3 * 1.25 * 1.25);
  EXPECT_LT(nees[1], 16.3 * 1.25 * 1.25);
  EXPECT_LT(nees[2], 16.3 * 1.25 * 1.25);
  EXPECT_GT(nees[3], 100.0);
  EXPECT_LT(nees[4], 16.3 * 1.25 * 1.25);
}

// The field Validate() names, or "(accepted)".
std::string FieldOf(const PerceptionOptions& o) {
  try {
    o.Validate();
  } catch (const ValidationError& e) {
    return e.field();
  }
  return std::string("(accepted)");
}

// 2.5 m frame 47 of `palletdock accuracy --scenario scenarios/clutter.json --frames 200
// --scenes 200`: a load hangs in front of the left block with its bottom edge a pixel
// above the stripe, and a glint on its face sits over the block's right bevel. The
// glint's lower fringe (green + blue between the glint's and the load's) is a ridge
// over the glint's level, higher than the bevel's dim stripe over the bevel's. Read as
// on the boundary (two_surface_member_fraction) it is no ridge and the bevel's peaks are
// found on the stripe; taken as the glint's surface (0.5, the nearer side whenever
// between) they sit 10-12 px up, the bevel's samples are lost and the block's fitted
// width is 0.075 m (true 0.097).
TEST(RenderedFrames, GlintsFringeBetweenTwoSurfacesIsNoStripe) {
  const ClutterFrame c(4701003, 100300047, {2.4981923738078331, 0.00020092708810092071, 0.0077906788004618041},
                       {2.5019208629086109, -0.038725345614097156, 0.01961675863672158});
  PerceptionOptions nearer;
  nearer.peaks.two_surface_member_fraction = 0.5;
  for (const bool on : {true, false}) {
    PerceptionDetails d;
    const Observation o = c.Read(on ? PerceptionOptions{} : nearer, &d);
    ASSERT_TRUE(o.HasPose()) << o.message;
    int on_bevel = 0, columns = 0;
    for (const StripePeak& pk : d.peaks) {
      const auto u = static_cast<std::size_t>(std::lround(pk.u_px));
      if (u < 463 || u > 467) continue;  // the bevel's columns under the glint
      const sim::ColumnTruth& col = c.frame.truth.columns[u];
      ASSERT_EQ(col.label, sim::SurfaceLabel::kBevel);
      ++columns;
      on_bevel += std::abs(pk.v_px - col.row_px) < 1.5;
    }
    if (on)
      EXPECT_EQ(on_bevel, 5) << columns;
    else
      EXPECT_LE(on_bevel, 1) << columns;
  }
}

// The same frame: with the bevel's peaks the left block's segment is whole, yet its
// stripe lies under the load's bottom edge (StripePeak::surface_edge -1) and above it
// the load's face runs on with no edge, which a block's face (ending at the deck's top)
// would show: scored, that is 2.5 nats for the block's being hidden and the segment a
// load, and the left block is left out. What lies above a stripe under another
// surface's end is that surface's (above_stripe_covered_fraction): unscored, all three
// blocks are read. Either change alone leaves the block out here.
TEST(RenderedFrames, FaceAboveAStripeUnderALoadIsTheLoadsNotTheSegments) {
  const ClutterFrame c(4701003, 100300047, {2.4981923738078331, 0.00020092708810092071, 0.0077906788004618041},
                       {2.5019208629086109, -0.038725345614097156, 0.01961675863672158});
  PerceptionOptions scored;
  scored.above_stripe_covered_fraction = 2.0;
  ExpectOptionMendsClutterFrame(c, PerceptionOptions{}, scored, -1.0, /*every_block_in_view=*/true);
  PerceptionOptions nearer;
  nearer.peaks.two_surface_member_fraction = 0.5;
  ExpectOptionMendsClutterFrame(c, PerceptionOptions{}, nearer, -1.0, /*every_block_in_view=*/true);
  // 2.5 m frame 3: a worn left block (0.091 m wide) under a load's bottom edge, its
  // bevels' peaks kept either way; the evidence above its stripe alone leaves it out
  // (with the either-end edge's spread of the fitted bevel: the nominal's mends it too).
  const ClutterFrame worn(301003, 100300003, {2.4989719544956537, -0.0016620210631267175, 0.00017069894131718704},
                          {2.4773253513945765, 0.020116965082562301, 0.002015350761400156});
  PerceptionOptions fitted_spread;
  fitted_spread.either_end_nominal_spread = false;
  PerceptionOptions fitted_spread_scored = fitted_spread;
  fitted_spread_scored.above_stripe_covered_fraction = 2.0;
  ExpectOptionMendsClutterFrame(worn, fitted_spread, fitted_spread_scored, -1.0, /*every_block_in_view=*/true);
}

// Frames of `palletdock accuracy --scenario scenarios/clutter.json --frames 200
// --scenes 200` with a block in view whose stripe lies under a load's bottom edge
// (above_stripe_covered_fraction). The load, not the block's face, fills the rows above
// that stripe and hangs over the deck's board at the block's sides: the face's colour
// read there is the load's, the ridge's row above the peak is on the load, and the board
// shows the load's sides wherever they fall (an edge at a covered block's inner side in
// 0.25 of 307 sides, against 0.013 of 6177 uncovered ones; docs/perception.md). Read as
// any segment's, the block is left out, hidden behind the load.
TEST(RenderedFrames, ColourAndBoardOverACoveredStripeAreTheLoads) {
  PerceptionOptions uncovered_board;
  uncovered_board.deck_edge_rate_block_covered = uncovered_board.deck_edge_rate_block;
  uncovered_board.deck_far_edge_rate_block_covered = uncovered_board.deck_far_edge_rate_block;
  uncovered_board.deck_edge_rate_load_covered = uncovered_board.deck_edge_rate_load;
  PerceptionOptions uncovered_appearance;
  uncovered_appearance.covered_appearance_below = false;
  // 2.5 m frame 98: the middle block under a load; either change alone leaves it out.
  const ClutterFrame middle(9801003, 100300098, {2.4984468608641492, 0.00072525597855685811, -0.0012266211216466368},
                            {2.4531897341742517, -0.023229603342130957, 0.050048733361395432});
  ExpectOptionMendsClutterFrame(middle, PerceptionOptions{}, uncovered_board, -1.0, /*every_block_in_view=*/true);
  ExpectOptionMendsClutterFrame(middle, PerceptionOptions{}, uncovered_appearance, -1.0,
                                /*every_block_in_view=*/true);
  // 3.5 m frame 139: the board alone; 4 m frame 161: the appearance alone (the right
  // block under the load).
  const ClutterFrame board(13901005, 100500139, {3.4986022822929121, 0.00054360179607656827, -0.0029745512735089227},
                           {3.4982517304089775, 0.03413753090307229, -0.078278050971618884});
  ExpectOptionMendsClutterFrame(board, PerceptionOptions{}, uncovered_board, -1.0, /*every_block_in_view=*/true);
  const ClutterFrame far(16101006, 100600161, {4.0024627607974477, -0.001492708465627544, 0.0081670408350736738},
                         {4.0367518386663832, -0.024941852625045023, 0.035523081551356361});
  ExpectOptionMendsClutterFrame(far, PerceptionOptions{}, uncovered_appearance, -1.0, /*every_block_in_view=*/true);
}

TEST(RenderedFrames, CoveredAndMemberFractionsOutOfRangeAreNamed) {
  PerceptionOptions o;
  o.above_stripe_covered_fraction = 0.0;
  EXPECT_EQ(FieldOf(o), "perception.above_stripe_covered_fraction");
  o = {};
  o.peaks.two_surface_member_fraction = 0.6;
  EXPECT_EQ(FieldOf(o), "perception.peaks.two_surface_member_fraction");
  o.peaks.two_surface_member_fraction = -0.1;
  EXPECT_EQ(FieldOf(o), "perception.peaks.two_surface_member_fraction");
  o = {};
  o.deck_edge_rate_block_covered = -0.1;
  EXPECT_EQ(FieldOf(o), "perception.deck_edge_rate_block_covered");
  o = {};
  o.deck_far_edge_rate_block_covered = 0.8;  // with the near rate 0.25, over 1
  EXPECT_EQ(FieldOf(o), "perception.deck_far_edge_rate_block_covered");
  o = {};
  o.deck_edge_rate_load_covered = 0.0;
  EXPECT_EQ(FieldOf(o), "perception.deck_edge_rate_load_covered");
}

// The seed's noisy sensor (scenarios/paper.json: 2.6 px row noise, about 4 cm of range
// per sample) at 1 m: the right block's front face and the inner side face the camera
// sees stay one run, 0.139 m wide, since against that noise the bend's geometry alone
// does not reach the split threshold. The side face, lit at about 15 deg, returns less
// light; with the change of log amplitude added to the bend test the run splits at the
// corner and all three blocks are found. Without it the right block is left out and the
// heading is 11 mrad off.
TEST(RenderedFrames, DimmerSideFaceSplitsOffItsBlocksFrontFace) {
  PerceptionOptions with;
  PerceptionOptions without = with;
  without.bend_amplitude_evidence = false;
  ExpectOptionMendsClutterFrame(40, {0.99981938635788892, -0.0024480405903192382, -0.2730550619819373 * kDeg}, with,
                                without, -1.0, /*every_block_in_view=*/true, "paper");
}

// Frames 131, 135 and 164 of `palletdock accuracy --scenario scenarios/worn.json
// --frames 200 --scenes 200 --seed 2` at 4 m. The camera sees the right block's inner
// side face, whose far edge lies about 3.8 px outside the block's corner, as far as the
// nominal bevel's two ends are apart; the worn bevel's two ends merge into one edge at
// the corner. Until stop 35 the side face's far edge was read as the bevel's outer end
// and the corner as the flat face's end: the block fitted 5-9 mm too wide and y 2.1-4.1
// mm off against a reported std of 0.4-0.5 mm. The stripe leaves the block at its
// corner, and an edge beyond that by more than stripe_end_edge_gate_px (2 px) is not the
// block's; that test now holds where the range std is up to 1 cm (this sensor to 4 m)
// and over a lone triangulation outlier next to the end.
TEST(RenderedFrames, WornOuterBlocksSideFaceFarEdgeIsNotItsBevel) {
  struct Case {
    std::uint64_t frame;
    Pose2 truth, prior_mean;
  };
  const Case cases[] = {
      {131, {4.0001159590641864, -0.0028827589380207154, 0.0082879835426365733},
       {4.0071321706454501, 0.033598344187247602, 0.020548847772378212}},
      {135, {4.0026093302580321, -0.0017911336175746397, -0.0013636661140798661},
       {3.9922196526555003, 0.018600947301183838, -0.0022749524833667223}},
      {164, {3.9994984385967847, 0.00020818187759091052, -0.0016532244003376933},
       {3.9898081916696904, -0.0001884478211352883, -0.050779721716032317}},
  };
  PerceptionOptions before;
  before.stripe_end_edge_gate_px = 3.0;
  before.stripe_end_gate_max_range_sigma_m = 0.005;
  before.stripe_end_skips_lone_sample = false;
  for (const Case& k : cases) {
    SCOPED_TRACE(k.frame);
    const ClutterFrame c(k.frame * 100000 + 2006, 200600000 + k.frame, k.truth, k.prior_mean, "worn");
    for (const bool now : {true, false}) {
      PerceptionDetails d;
      const Observation o = c.Read(now ? PerceptionOptions{} : before, &d);
      ASSERT_TRUE(o.HasPose()) << o.message;
      const PoseHypothesis& h = o.hypotheses.front();
      ASSERT_TRUE(AssignmentIsTrue(h, d, c.frame.truth)) << h.label;
      const double z = (h.X_VP.y - k.truth.y) / std::sqrt(h.covariance(1, 1));
      if (now) {
        EXPECT_LT(std::abs(z), 2.5) << "y " << h.X_VP.y - k.truth.y;
      } else {
        EXPECT_GT(std::abs(z), 4.0) << "y " << h.X_VP.y - k.truth.y;
      }
    }
  }
}

// A load hanging over the middle block's face, its bottom edge 1.6 px above the block's
// stripe (clutter accuracy seed 5, 3.5 m, frame 254). Its face filters as the wood
// under it (k R - G - B 107 against 105 DN), so the centre of gravity has nothing to
// split and sets no StripePeak::surface_edge, but its green + blue is 25 DN under the
// wood's: the background's boundary (StripePeak::background_edge_px) is read above the
// centre. Counted as covering the stripe, the rows above are the load's and are not
// scored, and the board at the block's sides (the load's own sides there) is read with
// the covered rates; without it the middle block loses 2.5 nats above the stripe and 5.7
// on the board and its own segment passes for the load hiding it.
// With the default options frame c's best reading is true, with `before` it is not; the
// middle block is taken by the best reading now (middle_now) or before (!middle_now).
void ExpectBestTrueOnlyNow(const ClutterFrame& c, const PerceptionOptions& before, bool middle_now = true) {
  for (const bool now : {true, false}) {
    SCOPED_TRACE(now ? "now" : "before");
    PerceptionDetails d;
    const Observation o = c.Read(now ? PerceptionOptions{} : before, &d);
    ASSERT_TRUE(o.HasPose()) << o.message;
    const PoseHypothesis& h = o.hypotheses.front();
    EXPECT_EQ(mission::BestReadingIsTrue(o, d, c.frame.truth), now) << h.label;
    EXPECT_EQ(h.segment_of_block[1] >= 0, now == middle_now) << h.label;
  }
}

TEST(RenderedFrames, LoadFilteringAsTheFaceUnderItStillCoversTheStripe) {
  const ClutterFrame c(25405005, 500500254, {3.4988598569399705, 0.00044556331009403417, -0.00023532764719947554},
                       {3.4946804864439636, 0.0050138631477107216, -0.036769895143282369});
  PerceptionOptions before;
  before.covered_by_background_edge = false;
  ExpectBestTrueOnlyNow(c, before);
}

// A load's bottom edge along a block's stripe centre, within a third of a pixel below it
// (the default renderer spills the stripe's light onto the load's rows,
// docs/sim-render.md): the block's stripe was read as a load's ending just above its
// bottom edge (3.6 nats against the block below the stripe, and 2.5 above, where the
// rows are the load's). In 31 of the 84 clutter accuracy frames at 3-4 m (seeds 2, 4, 5,
// 6) whose block in view was left out with its own segment, that block's boundary lay
// 0.1-0.36 px below the centre. A boundary within boundary_at_centre_px (0.5 px) below
// the centre is now its own outcome, ten times likelier for a load than for a block
// (2.3 nats, not 6.1). Here three of those frames (seed 2 at 3 m frame 779, seed 4 at
// 3 m frame 616, seed 5 at 3.5 m frame 348): every block is taken; with 0, the middle
// block is left out.
TEST(RenderedFrames, BoundaryAtTheStripesCentreDoesNotTellTheSurface) {
  struct Case {
    std::uint64_t scene_seed, render_seed;
    Pose2 truth, prior_mean;
  };
  const Case cases[] = {
      {77902004, 200400779, {3.0019291472674858, -0.0016100795092515337, -0.0036478007160872495},
       {3.0603730821548836, -0.0048130113086456974, -0.014745462677784933}},
      {61604004, 400400616, {2.9978155963973956, -0.001638960284741544, -0.0078928016831514656},
       {2.9872823371323025, 0.011156092257320342, 0.019220604932083961}},
      {34805005, 500500348, {3.4985104967340495, -0.001153897610953321, 0.00085057548211244871},
       {3.4790639212685521, 0.01380944414735033, 0.054518182706338437}},
  };
  PerceptionOptions before;
  before.boundary_at_centre_px = 0.0;
  for (const Case& k : cases) {
    SCOPED_TRACE(k.render_seed);
    ExpectBestTrueOnlyNow(ClutterFrame(k.scene_seed, k.render_seed, k.truth, k.prior_mean), before);
  }
}

// Glints on a load's face at the top of the band above the stripe (clutter accuracy
// seed 7, 4 m, frame 354): a box hangs 20 mm before the hidden middle block, only the
// right block is in view. The glints' flanks read as the face's top edge (38.9 DN over
// the box, a block's sign), and the box passed for the middle block beside the right
// one, 21 mm off in depth against a reported std of 1.6 mm. With the glints' columns
// and 3 on either side left out, the band over the box shows no edge (2.6 DN) and the
// right block alone is the best reading.
TEST(RenderedFrames, GlintsOnALoadsFaceAreNotItsTopEdge) {
  const ClutterFrame c(35407006, 700600354, {4.0028795653259968, -0.00045578386518314255, -0.0050734172406371536},
                       {4.0107505821019673, 0.038161429632152133, -1.8804194229362498e-05});
  PerceptionOptions before;
  before.band_glint_margin_px = -1;
  ExpectBestTrueOnlyNow(c, before, /*middle_now=*/false);
}

// "None of the hypotheses true" (no block seen, each block in view hidden) on the
// hypotheses' scale. Measured on 300 frames each (1-4 m, prior 3 cm / 2 deg): in the
// default scenario every best hypothesis was true and led it by 20 nats or more; in the
// clutter scenario it led 7 of the 39 frames whose best hypothesis was not true, and 6
// of the 261 whose best was. Here a clutter frame (scene 7141) at 1.06 m: the right
// block is cut by the image's side and the middle one hidden by loads but for 4
// columns, so no block is in view; both hypotheses take a load for the middle block,
// 0.16 and 0.33 m off, and no block seen is the likelier reading.
TEST(RenderedFrames, WhenOnlyLoadsAreReadNoBlockSeenIsLikelier) {
  const Pose2 truth{1.0562729093594196, -0.10711478630004916, -7.3025125806332625 * kDeg};
  const ClutterFrame c(141, truth);
  const sim::RenderedFrame& f = c.frame;
  const Perception perception(c.scenario.camera, c.scenario.pallet, c.scenario.sensor_noise);
  PerceptionDetails d;
  const Observation o = perception.Process(f.image, c.prior, &d);
  ASSERT_TRUE(o.HasPose()) << o.message;
  ASSERT_TRUE(o.none_log_likelihood.has_value());
  for (const PoseHypothesis& h : o.hypotheses) {
    EXPECT_FALSE(AssignmentIsTrue(h, d, f.truth)) << h.label;
    EXPECT_GT(std::hypot(h.X_VP.x - truth.x, h.X_VP.y - truth.y), 0.1) << h.label;
    EXPECT_GT(*o.none_log_likelihood, h.log_likelihood) << h.label;
  }
  EXPECT_NE(o.message.find("no block seen is likelier"), std::string::npos) << o.message;
}

TEST(RenderedFrames, WithEveryBlockInViewNoBlockSeenIsFarLessLikely) {
  Rig rig(Default());
  int frames = 0;
  for (const double range : {1.0, 2.0, 3.0, 4.0}) {
    const Pose2 truth{range, 0.05, 5.0 * kDeg};
    const sim::RenderedFrame f = rig.renderer.Render(truth, 40 + frames);
    const Observation o = rig.perception.Process(f.image);
    ASSERT_TRUE(o.HasPose()) << o.message;
    ASSERT_TRUE(o.none_log_likelihood.has_value());
    // 20 nats or more in each of 300 frames measured (above).
    EXPECT_LT(*o.none_log_likelihood, o.hypotheses.front().log_likelihood - 10.0) << "range " << range;
    ++frames;
  }
}

TEST(RenderedFrames, RedDistractorBesideThePalletIsNotTakenForABlock) {
  Rig rig(Default());
  const Pose2 truth{2.5, 0.0, 0.0};
  sim::RenderedFrame f = rig.renderer.Render(truth, 4);
  // A red object as wide as a block at the stripe's rows, 0.2 m beside the left block.
  const double row = f.truth.columns[640].row_px;
  const double u_left = f.truth.block_edges[2].edge_uv[1].x();
  const int w = static_cast<int>(0.1 * 1400 / 2.5);
  cv::rectangle(f.image, cv::Rect(static_cast<int>(u_left) - 110 - w, static_cast<int>(row) - 3, w, 7),
                cv::Scalar(30, 30, 230), cv::FILLED);
  PerceptionDetails d;
  const Observation o = rig.perception.Process(f.image, std::nullopt, &d);
  ASSERT_TRUE(o.HasPose()) << o.message;
  EXPECT_TRUE(AssignmentIsTrue(o.hypotheses.front(), d, f.truth)) << o.hypotheses.front().label;
  EXPECT_LT(Nees(o.hypotheses.front(), truth), 16.3 * 1.25 * 1.25);
}

// Study trial 450 of the default scenario: a red distractor at a block's spacing left
// of the pallet, wider than a block, and the pallet turned by 11 deg at 3.9 m. Scored
// per sample, the hypothesis that took the distractor for the left block (and left the
// right block's fewer samples unexplained) won, and the docking missed by 0.37 m.
TEST(RenderedFrames, DistractorAtABlocksSpacingDoesNotShiftThePallet) {
  const Scenario s = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json");
  const mission::Trial trial(s, 450);
  const Pose2 truth = trial.vehicle.TrueRelativePose(trial.X_WP);
  const sim::RenderedFrame f = trial.renderer.Render(truth, mission::TrialFrameSeed(450, 0));
  const Perception perception(s.camera, s.pallet, s.sensor_noise);
  PerceptionDetails d;
  const Observation o = perception.Process(f.image, s.initial.Prior(), &d);
  ASSERT_TRUE(o.HasPose()) << o.message;
  const PoseHypothesis& h = o.hypotheses.front();
  EXPECT_TRUE(AssignmentIsTrue(h, d, f.truth)) << h.label;
  // The calibration error is on here: allow its few millimetres beside the random std.
  EXPECT_NEAR(h.X_VP.y, truth.y, 0.02) << h.label;
}

TEST(RenderedFrames, SaturatedStripeStillGivesAGoodPose) {
  Scenario s = Default();
  s.render.peak_at_1m = 900.0;  // clipped at 255 over the whole working range
  Rig rig(s);
  const Pose2 truth{1.5, 0.02, 6 * kDeg};
  const sim::RenderedFrame f = rig.renderer.Render(truth, 6);
  PerceptionDetails d;
  const Observation o = rig.perception.Process(f.image, std::nullopt, &d);
  ASSERT_TRUE(o.HasPose()) << o.message;
  int saturated = 0;
  for (const StripePeak& p : d.peaks) saturated += p.saturated;
  EXPECT_GT(saturated, static_cast<int>(d.peaks.size()) / 2);
  EXPECT_TRUE(AssignmentIsTrue(o.hypotheses.front(), d, f.truth));
  // The plateau's centre is coarser than a peak fit: allow 3x the reported std.
  const PoseHypothesis& h = o.hypotheses.front();
  EXPECT_LT(Nees(h, truth), 16.3 * 9.0);
}

TEST(RenderedFrames, BadImagesGiveBadImageWithAMessage) {
  const Scenario s = Default();
  const Perception p(s.camera, s.pallet, s.sensor_noise);
  const Observation empty = p.Process(cv::Mat());
  EXPECT_EQ(empty.status, ObservationStatus::kBadImage);
  EXPECT_EQ(empty.message, "empty image");
  const Observation gray = p.Process(cv::Mat(960, 1280, CV_8UC1, cv::Scalar(10)));
  EXPECT_EQ(gray.status, ObservationStatus::kBadImage);
  EXPECT_EQ(gray.message, "expected an 8-bit 3-channel BGR image, got 1 channel(s) of depth 0");
  const Observation odd = p.Process(cv::Mat(961, 1279, CV_8UC3, cv::Scalar(10, 10, 10)));
  EXPECT_EQ(odd.status, ObservationStatus::kBadImage);
  EXPECT_EQ(odd.message, "image is 1279x961, the camera's is 1280x960");
  const Observation black = p.Process(cv::Mat(960, 1280, CV_8UC3, cv::Scalar(0, 0, 0)));
  EXPECT_EQ(black.status, ObservationStatus::kBadImage);
  EXPECT_EQ(black.message, "the image is black in the region of interest");
  const Observation grey = p.Process(cv::Mat(960, 1280, CV_8UC3, cv::Scalar(90, 90, 90)));
  EXPECT_EQ(grey.status, ObservationStatus::kNoPalletInView);
  EXPECT_EQ(grey.message, "no laser stripe in the region of interest");
  for (const Observation* o : {&empty, &gray, &odd, &black, &grey}) EXPECT_FALSE(o->HasPose());
}

// The appearance evidence's options are checked and named.
TEST(RenderedFrames, AppearanceOptionsOutOfRangeAreNamed) {
  PerceptionOptions o;
  EXPECT_EQ(FieldOf(o), "(accepted)");
  o.colour_outlier_rate = 0.0;
  EXPECT_EQ(FieldOf(o), "perception.colour_outlier_rate");
  o = {};
  o.reflectance_outlier_rate = 1.0;
  EXPECT_EQ(FieldOf(o), "perception.reflectance_outlier_rate");
  o = {};
  o.colour_sigma = -0.03;
  EXPECT_EQ(FieldOf(o), "perception.colour_sigma");
  o = {};
  o.reflectance_clutter_sigma = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(FieldOf(o), "perception.reflectance_clutter_sigma");
  o = {};
  o.colour_stripe_clearance_px = 0;
  EXPECT_EQ(FieldOf(o), "perception.colour_stripe_clearance_px");
}

}  // namespace
}  // namespace palletdock::perception
