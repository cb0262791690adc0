#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "palletdock/estimator/consistency.h"
#include "palletdock/mission/rendered_source.h"

namespace palletdock::mission {
namespace {

Scenario Default() { return LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json"); }

// The default scenario's frame straight in front of the pallet at 2.5 m (scene and
// camera 5, render seed 11), read with a prior at the truth: every block in view.
struct ReadFrame {
  sim::RenderedFrame f;
  perception::PerceptionDetails d;
  Observation obs;
};
ReadFrame FrameAt2p5m() {
  const Scenario sc = Default();
  const sim::Scene scene(sc, 5);
  const sim::Renderer renderer(scene, sim::DrawTrueCamera(sc.camera, sc.sensor_noise, 5), sc.render);
  const perception::Perception perception(sc.camera, sc.pallet, sc.sensor_noise);
  const Pose2 X_VP{2.5, 0.0, 0.0};
  ReadFrame r{renderer.Render(X_VP, 11), {}, {}};
  Gaussian3 prior;
  prior.mean = X_VP.Vector();
  prior.covariance = Eigen::Vector3d(0.03 * 0.03, 0.03 * 0.03, 0.035 * 0.035).asDiagonal();
  r.obs = perception.Process(r.f.image, prior, &r.d);
  return r;
}

TEST(RenderedConsistency, TheSimulatorsVehicleIsConsistentWithTheFiltersMotionModel) {
  // Model-sampled measurements (no decoys) and the simulator's vehicle: the only thing
  // that differs from the estimator's own consistency test is the motion, so the NEES
  // checks that the vehicle's odometry error matches the Q_u it reports. 200 trials:
  // the overall mean is of 200 x 6 NEES values, its 95 % band for 3 x 200 dof is
  // [2.67, 3.35] (conservative for a mean over correlated stops).
  const Scenario sc = Default();
  const MeasurementModel model = sc.MakeMeasurementModel();
  estimator::ModelObservationSource::Options so;
  so.decoy_probability = 0.0;
  estimator::ModelObservationSource source(model, so);
  SimVehicleMotionSource motion(sc);
  estimator::ConsistencyOptions co;
  co.trials = 200;
  co.seed = 7;
  const estimator::ConsistencyReport r = estimator::RunConsistency(sc, estimator::EstimatorOptions{}, co, source, motion);
  EXPECT_EQ(motion.refused(), 0);
  EXPECT_GE(r.nees_mean, r.nees_band[0]);
  EXPECT_LE(r.nees_mean, r.nees_band[1]);
  EXPECT_EQ(r.true_association_top_rate, 1.0);
  // The vehicle did approach: the last stop is near the docking distance (execution
  // error of a few cm at most, the filter's estimate good to about a centimetre).
  EXPECT_NEAR(r.steps.back().distance_m, sc.docking_distance_m, 0.1);
}

TEST(RenderedConsistency, RendersEveryFrameWithTheBeliefsRoiAndIsReproducible) {
  const Scenario sc = Default();
  estimator::ConsistencyOptions co;
  co.trials = 2;
  co.steps = 3;
  co.frames_per_step = 2;
  co.seed = 3;
  auto run = [&](RenderedSourceCounts* counts) {
    RenderedObservationSource source(sc);
    SimVehicleMotionSource motion(sc);
    const estimator::ConsistencyReport r =
        estimator::RunConsistency(sc, estimator::EstimatorOptions{}, co, source, motion);
    *counts = source.counts();
    return r;
  };
  RenderedSourceCounts a_counts, b_counts;
  const estimator::ConsistencyReport a = run(&a_counts), b = run(&b_counts);
  EXPECT_EQ(a_counts.frames, 2 * 3 * 2);
  // The estimator starts from the prior, so every frame gets a region of interest.
  EXPECT_EQ(a_counts.with_prior, a_counts.frames);
  EXPECT_LE(a_counts.true_best, a_counts.true_offered);
  EXPECT_LE(a_counts.true_offered, a_counts.with_pose);
  ASSERT_EQ(a.steps.size(), 3u);
  for (std::size_t k = 0; k < a.steps.size(); ++k) {
    EXPECT_TRUE(std::isfinite(a.steps[k].nees_top));
    EXPECT_GE(a.steps[k].nees_top, 0.0);
    // Same seed, same frames, same filter: bit for bit.
    EXPECT_EQ(a.steps[k].nees_top, b.steps[k].nees_top);
    EXPECT_EQ(a.steps[k].nees_mixture, b.steps[k].nees_mixture);
  }
  EXPECT_EQ(a_counts.with_pose, b_counts.with_pose);
}

TEST(RenderedConsistency, TrueAssociationRejectsAShiftedAssignment) {
  // A frame straight in front of the pallet at 2.5 m: the best hypothesis is the true
  // association, and the same segments shifted by one block (right segment taken for
  // the middle block, and so on) is not.
  const auto& [f, d, obs] = FrameAt2p5m();
  ASSERT_TRUE(obs.HasPose()) << obs.message;
  const PoseHypothesis& best = obs.hypotheses.front();
  ASSERT_EQ(best.segment_of_block.size(), 3u);
  EXPECT_TRUE(TrueAssociation(best, d, f.truth));
  PoseHypothesis shifted = best;
  shifted.segment_of_block = {-1, best.segment_of_block[0], best.segment_of_block[1]};
  EXPECT_FALSE(TrueAssociation(shifted, d, f.truth));
  PoseHypothesis hidden = best;
  hidden.segment_of_block[1] = -1;  // the middle block's face is in view: not hidden
  EXPECT_FALSE(TrueAssociation(hidden, d, f.truth));
  EXPECT_TRUE(TrueAssociation(hidden, d, f.truth, /*allow_missed_blocks=*/true));
  // One block taken rightly, the others left out: true once missed blocks are allowed
  // (it claims no more than the missed child), never complete; one block taken as
  // another is false either way.
  PoseHypothesis one = best;
  one.segment_of_block = {best.segment_of_block[0], -1, -1};
  EXPECT_TRUE(TrueAssociation(one, d, f.truth, /*allow_missed_blocks=*/true));
  EXPECT_FALSE(TrueAssociation(one, d, f.truth));
  PoseHypothesis one_shifted = best;
  one_shifted.segment_of_block = {-1, best.segment_of_block[0], -1};
  EXPECT_FALSE(TrueAssociation(one_shifted, d, f.truth, /*allow_missed_blocks=*/true));
}

TEST(RenderedConsistency, ClassifiesWhyTheBestReadingIsNotTrue) {
  // FrameAt2p5m (every block in view, the best hypothesis true), its best
  // hypothesis altered into each kind of misassociation that `palletdock accuracy`
  // counts, and the segments altered into the ways a left-out block can be segmented.
  const auto& [f, d, obs] = FrameAt2p5m();
  ASSERT_TRUE(obs.HasPose()) << obs.message;
  ASSERT_TRUE(BestReadingIsTrue(obs, d, f.truth));
  using Kind = Misassociation::Kind;
  using Seg = Misassociation::Segmentation;
  EXPECT_EQ(ClassifyMisassociation(obs, d, f.truth).kind, Kind::kNone);
  const PoseHypothesis& best = obs.hypotheses.front();
  auto with_best = [&](const PoseHypothesis& h) {
    Observation o = obs;
    o.hypotheses = {h, best};  // the true reading still offered, second
    return o;
  };

  // "None" ranked first with blocks in view.
  {
    perception::PerceptionDetails dn = d;
    dn.none_rank = dn.best_rank + 1.0;
    const Misassociation m = ClassifyMisassociation(obs, dn, f.truth);
    EXPECT_EQ(m.kind, Kind::kNoneFirst);
    EXPECT_TRUE(m.true_offered);
  }
  // The right block's segment given to the middle block, and so on: the first block
  // (right to left) with a segment not its own is the middle one, its segment the right
  // block's face.
  {
    PoseHypothesis shifted = best;
    shifted.segment_of_block = {-1, best.segment_of_block[0], best.segment_of_block[1]};
    const Misassociation m = ClassifyMisassociation(with_best(shifted), d, f.truth);
    EXPECT_EQ(m.kind, Kind::kWrongSegment);
    EXPECT_EQ(m.block, 1);
    EXPECT_EQ(m.surface, "block_face0");
    EXPECT_TRUE(m.true_offered);
  }
  // The middle block left out, its segment whole.
  PoseHypothesis hidden = best;
  hidden.segment_of_block[1] = -1;
  {
    const Misassociation m = ClassifyMisassociation(with_best(hidden), d, f.truth);
    EXPECT_EQ(m.kind, Kind::kBlockLeftOut);
    EXPECT_EQ(m.block, 1);
    EXPECT_EQ(m.segmentation, Seg::kOneSegment);
    Observation alone = obs;
    alone.hypotheses = {hidden};
    EXPECT_FALSE(ClassifyMisassociation(alone, d, f.truth).true_offered);
  }
  const int k = best.segment_of_block[1];
  const perception::Segment middle = d.segments[static_cast<std::size_t>(k)];
  ASSERT_GE(middle.Samples(), 20);
  // ... its segment cut in two halves ...
  {
    perception::PerceptionDetails ds = d;
    perception::Segment a = middle, b = middle;
    a.last = middle.first + middle.Samples() / 2 - 1;
    b.first = a.last + 1;
    ds.segments[static_cast<std::size_t>(k)] = a;
    ds.segments.push_back(b);
    EXPECT_EQ(ClassifyMisassociation(with_best(hidden), ds, f.truth).segmentation, Seg::kSplit);
  }
  // ... or run on over both neighbours' samples and everything between: over a
  // quarter of it other surfaces' samples.
  {
    perception::PerceptionDetails dm = d;
    const perception::Segment& left = d.segments[static_cast<std::size_t>(best.segment_of_block[2])];
    const perception::Segment& right = d.segments[static_cast<std::size_t>(best.segment_of_block[0])];
    ASSERT_LT(left.last, middle.first);  // the left block is on the image's left
    ASSERT_GT(right.first, middle.last);
    perception::Segment merged = middle;
    merged.first = left.first;
    merged.last = right.last;
    dm.segments[static_cast<std::size_t>(k)] = merged;
    EXPECT_EQ(ClassifyMisassociation(with_best(hidden), dm, f.truth).segmentation, Seg::kMerged);
  }
  // No block in view is a separate kind; a frame whose best pose is read there is
  // "pose_with_no_block" (accuracy's clutter frames), not a wrong segment.
  EXPECT_STREQ(ToString(Kind::kPoseWithNoBlock), "pose_with_no_block");
  EXPECT_STREQ(ToString(Seg::kMerged), "merged");
}

// Clutter consistency trial seed 19, its first frame (3.9 m, the prior's region of
// interest): the right block is in view, a load box hangs before the hidden middle
// block, its bottom edge just under its own stripe, nearer than the below-stripe band
// reads. With its stripe read at its true depth (the two-surface peaks) the box passed
// for the middle block beside the right one. The stripe's surface ending inside the
// centre of gravity's window (StripePeak::surface_edge) is that edge: with it the right
// block alone ranks first. (Since stop 25 the walk out to a stripe end crosses a column
// without a peak, and the right block's end found that way ranks it first without the
// window's edge too; both readings here walk as before, stopping at the first gap.)
// Since stop 36 a background boundary less than half a pixel below the stripe's centre
// is an outcome of its own (PerceptionOptions::boundary_at_centre_px), ten times likelier
// under a load than under a block; this box's boundary lies there, and that alone
// also ranks the right block first. Without the window's edge that outcome is off too.
TEST(RenderedConsistency, LoadsBottomEdgeJustUnderItsStripeTellsItFromABlock) {
  const Scenario sc = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/clutter.json");
  // The draws of RunConsistency's trial: the scene and camera (BeginTrial), the truth
  // (uniform over the prior's box), the vehicle (SimVehicleMotionSource), the frame.
  std::mt19937_64 rng(19);
  const std::uint64_t scene_seed = rng(), camera_seed = rng();
  const Gaussian3 prior = sc.initial.Prior();
  Eigen::Vector3d truth = prior.mean;
  std::uniform_real_distribution<double> u11(-1.0, 1.0);
  for (int i = 0; i < 3; ++i) truth(i) += sc.initial.half_range(i) * u11(rng);
  rng();  // the vehicle's seed
  const std::uint64_t frame_seed = rng();
  const sim::Scene scene(sc, scene_seed);
  const sim::Renderer renderer(scene, sim::DrawTrueCamera(sc.camera, sc.sensor_noise, camera_seed), sc.render);
  const sim::RenderedFrame f = renderer.Render(Pose2::FromVector(truth), frame_seed);
  ASSERT_NEAR(truth.x(), 3.895, 1e-3);
  ASSERT_FALSE(FaceInView(1, f.truth));  // the middle block is hidden
  ASSERT_TRUE(FaceInView(0, f.truth));   // the right one is in view
  perception::PerceptionOptions with;
  with.stripe_end_across_gaps = false;
  perception::PerceptionOptions without = with;
  without.below_stripe_window_fraction = 0.0;
  without.boundary_at_centre_px = 0.0;
  for (const bool on : {true, false}) {
    SCOPED_TRACE(on ? "with the window's edge" : "without it");
    const perception::Perception perception(sc.camera, sc.pallet, sc.sensor_noise, on ? with : without);
    perception::PerceptionDetails d;
    const Observation o = perception.Process(f.image, prior, &d);
    ASSERT_TRUE(o.HasPose()) << o.message;
    const PoseHypothesis& h = o.hypotheses.front();
    EXPECT_EQ(TrueAssociation(h, d, f.truth, /*allow_missed_blocks=*/true), on) << h.label;
    if (!on) {
      // The box read as the middle block: its segment's samples on a surface that ends
      // just below the stripe.
      const int k = h.segment_of_block[1];
      ASSERT_GE(k, 0) << h.label;
      EXPECT_GE(d.surface_ends_below[static_cast<std::size_t>(k)], 0.25);
      EXPECT_EQ(d.surface_ends_below[static_cast<std::size_t>(h.segment_of_block[0])], 0.0);
    }
  }
}

}  // namespace
}  // namespace palletdock::mission
