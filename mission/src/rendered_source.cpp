#include "palletdock/mission/rendered_source.h"

#include <algorithm>
#include <cmath>

namespace palletdock::mission {

namespace {
// The number of samples of segment `s` whose column shows block j's face or bevel.
int OwnSamples(const perception::Segment& s, int j, const perception::PerceptionDetails& d,
               const sim::FrameTruth& truth) {
  int own = 0;
  for (int i = s.first; i <= s.last; ++i) {
    const auto u = static_cast<std::size_t>(std::lround(d.peaks[static_cast<std::size_t>(i)].u_px));
    if (u >= truth.columns.size()) continue;
    const sim::ColumnTruth& c = truth.columns[u];
    own += c.block == j && (c.label == sim::SurfaceLabel::kBlockFace || c.label == sim::SurfaceLabel::kBevel);
  }
  return own;
}
}  // namespace

bool FaceInView(int j, const sim::FrameTruth& truth) {
  int face_columns = 0;
  for (const sim::ColumnTruth& c : truth.columns)
    face_columns += c.block == j && c.label == sim::SurfaceLabel::kBlockFace && c.drawn;
  if (face_columns < 3) return false;
  for (const sim::BlockEdgeTruth& e : truth.block_edges) {
    if (e.block != j) continue;
    if (!e.in_image[0] || !e.in_image[1]) return false;
    return 2.0 * face_columns >= std::abs(e.edge_uv[0].x() - e.edge_uv[1].x());
  }
  return true;
}

bool TrueAssociation(const PoseHypothesis& h, const perception::PerceptionDetails& d, const sim::FrameTruth& truth,
                     bool allow_missed_blocks) {
  int assigned = 0, visible = 0;
  for (int j = 0; j < static_cast<int>(h.segment_of_block.size()); ++j) {
    const bool in_view = FaceInView(j, truth);
    visible += in_view;
    const int k = h.segment_of_block[static_cast<std::size_t>(j)];
    if (k < 0) {
      if (in_view && !allow_missed_blocks) return false;
      continue;
    }
    ++assigned;
    if (k >= static_cast<int>(d.segments.size())) return false;
    const perception::Segment& s = d.segments[static_cast<std::size_t>(k)];
    if (2 * OwnSamples(s, j, d, truth) <= s.Samples()) return false;
  }
  // With missed blocks allowed, one assigned block suffices: a hypothesis that takes
  // one block rightly and leaves the others out claims no more than the missed child
  // (nothing associated), which is true whatever the frame shows.
  return !allow_missed_blocks || assigned >= std::min(1, visible);
}

bool BestReadingIsTrue(const Observation& o, const perception::PerceptionDetails& details,
                       const sim::FrameTruth& truth) {
  if (!o.HasPose()) return false;
  bool any_in_view = false;
  for (int j = 0; j < 3; ++j) any_in_view = any_in_view || FaceInView(j, truth);
  if (NoneRanksFirst(o, details)) return !any_in_view;
  return TrueAssociation(o.hypotheses.front(), details, truth);
}

bool NoneRanksFirst(const Observation& o, const perception::PerceptionDetails& details) {
  return o.HasPose() && o.none_log_likelihood && details.none_rank > details.best_rank;
}

RenderedObservationSource::RenderedObservationSource(const Scenario& scenario,
                                                     const perception::PerceptionOptions& options)
    : scenario_(scenario), perception_(scenario.camera, scenario.pallet, scenario.sensor_noise, options) {
  scenario_.Validate();
}

void RenderedObservationSource::BeginTrial(int /*trial*/, std::mt19937_64& rng) {
  const std::uint64_t scene_seed = rng(), camera_seed = rng();
  const sim::Scene scene(scenario_, scene_seed);
  renderer_ = std::make_unique<sim::Renderer>(
      scene, sim::DrawTrueCamera(scenario_.camera, scenario_.sensor_noise, camera_seed), scenario_.render);
}

estimator::SourcedObservation RenderedObservationSource::Observe(const estimator::FrameContext& frame,
                                                                 std::mt19937_64& rng) {
  estimator::SourcedObservation out;
  const sim::RenderedFrame f = renderer_->Render(frame.true_X_VP, rng());
  std::optional<Gaussian3> prior;
  if (frame.belief != nullptr && !frame.belief->mixture.components.empty()) prior = frame.belief->roi;
  perception::PerceptionDetails details;
  out.observation = perception_.Process(f.image, prior, &details);
  ++counts_.frames;
  counts_.with_prior += prior.has_value();
  if (!out.observation.HasPose()) return out;
  ++counts_.with_pose;
  bool complete = false;
  for (std::size_t i = 0; i < out.observation.hypotheses.size(); ++i) {
    const PoseHypothesis& h = out.observation.hypotheses[i];
    if (!TrueAssociation(h, details, f.truth, /*allow_missed_blocks=*/true)) continue;
    out.true_hypotheses.push_back(static_cast<int>(i));
    complete = complete || TrueAssociation(h, details, f.truth);
  }
  if (!out.true_hypotheses.empty()) {
    out.true_hypothesis = out.true_hypotheses.front();
    ++counts_.true_offered;
    counts_.true_best += out.true_hypothesis == 0;
  }
  counts_.complete_offered += complete;
  return out;
}

SimVehicleMotionSource::SimVehicleMotionSource(const Scenario& scenario) : scenario_(scenario) {
  scenario_.Validate();
}

void SimVehicleMotionSource::BeginTrial(int /*trial*/, const Pose2& true_X_VP, std::mt19937_64& rng) {
  vehicle_.emplace(scenario_, Pose2{}, rng());
  X_WP_ = true_X_VP;  // the vehicle starts at the world origin
}

estimator::SourcedMotion SimVehicleMotionSource::Move(const Pose2& /*true_X_VP*/, const Control& command,
                                                      std::mt19937_64& /*rng*/) {
  estimator::SourcedMotion m;
  const sim::DriveResult d = vehicle_->Drive(Pose2{command.tx_m, command.ty_m, command.phi_rad});
  m.true_X_VP = vehicle_->TrueRelativePose(X_WP_);
  if (!d.ok()) {
    ++refused_;
    m.reason = std::string(sim::ToString(d.status)) + ": " + d.reason;
    return m;
  }
  m.moved = true;
  m.odometry = d.odometry;
  m.odometry_covariance = d.odometry_covariance;
  m.duration_s = d.duration_s;
  return m;
}

}  // namespace palletdock::mission
