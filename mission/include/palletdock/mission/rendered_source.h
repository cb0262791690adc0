/// @file
/// The estimator's consistency on rendered frames (issue 5): an ObservationSource that
/// renders the simulator's frame at the true pose and runs perception on it, and a
/// MotionSource that drives the simulator's vehicle (Reeds-Shepp controller, execution
/// error, odometry). They plug into estimator::RunConsistency, which knows neither
/// the simulator nor perception.
///
/// The true associations of a frame: the hypotheses in which every block assigned a
/// segment gets one whose stripe samples lie mostly on that block's face or bevel in
/// the renderer's column truth, at least one block being assigned (TrueAssociation
/// with allow_missed_blocks). A block left unassigned although its face is in view
/// (perception's "M not seen") is not a wrong association: the pose rests on the
/// blocks it did assign, correctly, as the estimator's missed child (nothing
/// associated) rests on none. Hypotheses that differ only in a missed bevel are all
/// true. When no hypothesis qualifies, the frame has no true association.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <random>
#include <string>

#include "palletdock/estimator/consistency.h"
#include "palletdock/model/scenario.h"
#include "palletdock/perception/pipeline.h"
#include "palletdock/sim/renderer.h"
#include "palletdock/sim/scene.h"
#include "palletdock/sim/vehicle.h"

namespace palletdock::mission {

/// Whether hypothesis `h` associates the segments of `details` with the front blocks
/// as the renderer's `truth` says: each assigned segment's samples lie mostly on its
/// block's face or bevel, and (unless allow_missed_blocks) every block in view is
/// assigned; with allow_missed_blocks at least one block must be assigned when one is
/// in view. A block is in view when both its outer edges
/// are inside the image and its face shows the stripe (the laser hits the face and the
/// camera sees the hit) in at least three columns and in at least half the columns
/// between its outer edges: a sliver left by the image's side or by a load, or a face
/// whose stripe the camera cannot see, gives perception nothing to assign.
bool TrueAssociation(const PoseHypothesis& h, const perception::PerceptionDetails& details,
                     const sim::FrameTruth& truth, bool allow_missed_blocks = false);

/// Whether block j (0 right, 1 middle, 2 left) is in view as a block: both its outer
/// edges inside the image, and its face (flat part) showing the stripe in at least three
/// columns and in at least half the columns between its outer edges. A block cut by the
/// image's side, or hidden but for a sliver by a load or an object in front (of the
/// laser's plane or of the camera's view of it), is not: no reading of the stripe can
/// find its width there, so perception cannot be asked to assign it.
bool FaceInView(int j, const sim::FrameTruth& truth);

/// Whether perception's "none of the hypotheses" (Observation::none_log_likelihood:
/// every candidate clutter, no block seen) ranks above its first hypothesis, as
/// perception ranked them (PerceptionDetails::none_rank, best_rank: with the prior
/// when it had one).
bool NoneRanksFirst(const Observation& o, const perception::PerceptionDetails& details);

/// Whether the observation's best reading is the true association: "none" when it
/// ranks first (NoneRanksFirst), true exactly when no block is in view (loads or the
/// image's sides hide them all); otherwise the first hypothesis, true when
/// TrueAssociation (every block in view assigned) holds.
bool BestReadingIsTrue(const Observation& o, const perception::PerceptionDetails& details,
                       const sim::FrameTruth& truth);

/// Why a frame's best reading is not its true association (BestReadingIsTrue false),
/// read from the renderer's column truth: the classes `palletdock accuracy` counts.
struct Misassociation {
  enum class Kind {
    kNone,             ///< the best reading is the true association
    kNoneFirst,        ///< "none" ranks first although a block is in view
    kPoseWithNoBlock,  ///< no block in view, yet a pose reading ranks first
    kWrongSegment,     ///< a block is given a segment whose samples are mostly not its own
    kBlockLeftOut,     ///< a block in view is left unassigned (the others assigned rightly)
  };
  /// kBlockLeftOut: how the left-out block's face and bevel samples were segmented.
  enum class Segmentation {
    kNotApplicable,
    kOneSegment,  ///< 75 % or more of them in one segment, itself 75 % or more theirs
    kSplit,       ///< spread over segments, none holding 75 % of them
    kMerged,      ///< 75 % or more in one segment, over a quarter of it other surfaces' (a flush neighbour)
    kNoSamples,   ///< no stripe sample on them
  };
  Kind kind{Kind::kNone};
  int block{-1};  ///< the block concerned (0 right, 1 middle, 2 left); -1 for the first two kinds
  /// kWrongSegment: what most of the segment's other samples show ("load", "block_face1",
  /// "distractor", ...: sim::ToString of the column label, with the block index).
  std::string surface{};
  Segmentation segmentation{Segmentation::kNotApplicable};
  /// Whether a true reading was among those offered: a hypothesis with TrueAssociation,
  /// or "none" when no block is in view.
  bool true_offered{false};
};

/// The cause of a misassociated frame; kind kNone when BestReadingIsTrue holds. A
/// wrong segment is reported before a left-out block, and of several blocks the
/// first (right to left).
Misassociation ClassifyMisassociation(const Observation& o, const perception::PerceptionDetails& details,
                                      const sim::FrameTruth& truth);

const char* ToString(Misassociation::Kind kind);
const char* ToString(Misassociation::Segmentation segmentation);

/// What the rendered source saw over all its frames.
struct RenderedSourceCounts {
  int frames{0};
  int with_pose{0};          ///< frames whose observation has a pose
  int true_offered{0};       ///< of those, a hypothesis is a true association (missed blocks allowed)
  int true_best{0};          ///< of those, the best-ranked hypothesis is one
  int complete_offered{0};   ///< a hypothesis is true with every block in view assigned
  int with_prior{0};         ///< frames given the belief's region of interest
};

/// Renders each frame at the true pose and runs perception with the predicted belief's
/// region of interest. Per trial (BeginTrial, from the trial's random stream): a new
/// scene (pallet wear, load, distractors) and a true camera with the scenario's
/// calibration error; per frame, the renderer's noise seed.
class RenderedObservationSource final : public estimator::ObservationSource {
 public:
  /// @throws ValidationError if the scenario or the perception options are invalid.
  explicit RenderedObservationSource(const Scenario& scenario, const perception::PerceptionOptions& options = {});
  void BeginTrial(int trial, std::mt19937_64& rng) override;
  estimator::SourcedObservation Observe(const estimator::FrameContext& frame, std::mt19937_64& rng) override;
  const RenderedSourceCounts& counts() const { return counts_; }

 private:
  Scenario scenario_;
  perception::Perception perception_;
  std::unique_ptr<sim::Scene> scene_{};
  std::unique_ptr<sim::Renderer> renderer_{};
  RenderedSourceCounts counts_{};
};

/// Drives the simulator's vehicle: a trial starts with the vehicle at the world origin
/// and the pallet at the trial's initial truth; a command is the target posture in the
/// vehicle frame; the vehicle's own execution and odometry errors apply (their
/// covariance is the scenario's Q_u, sim/vehicle.h); a refused command (too short,
/// infeasible) leaves everything where it was.
class SimVehicleMotionSource final : public estimator::MotionSource {
 public:
  /// @throws ValidationError if the scenario is invalid.
  explicit SimVehicleMotionSource(const Scenario& scenario);
  void BeginTrial(int trial, const Pose2& true_X_VP, std::mt19937_64& rng) override;
  estimator::SourcedMotion Move(const Pose2& true_X_VP, const Control& command, std::mt19937_64& rng) override;
  int refused() const { return refused_; }

 private:
  Scenario scenario_;
  std::optional<sim::Vehicle> vehicle_{};
  Pose2 X_WP_{};
  int refused_{0};
};

}  // namespace palletdock::mission
