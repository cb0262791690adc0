#include "palletdock/mission/rendered_source.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

namespace palletdock::mission {

namespace {
// Whether column truth c shows block j's face or bevel.
bool OwnColumn(const sim::ColumnTruth& c, int j) {
  return c.block == j && (c.label == sim::SurfaceLabel::kBlockFace || c.label == sim::SurfaceLabel::kBevel);
}

// The column truth under peak p, or nullptr outside the image.
const sim::ColumnTruth* ColumnOf(const perception::StripePeak& p, const sim::FrameTruth& truth) {
  const auto u = static_cast<std::size_t>(std::lround(p.u_px));
  return u < truth.columns.size() ? &truth.columns[u] : nullptr;
}

// The number of samples of segment `s` whose column shows block j's face or bevel.
int OwnSamples(const perception::Segment& s, int j, const perception::PerceptionDetails& d,
               const sim::FrameTruth& truth) {
  int own = 0;
  for (int i = s.first; i <= s.last; ++i) {
    const sim::ColumnTruth* c = ColumnOf(d.peaks[static_cast<std::size_t>(i)], truth);
    own += c != nullptr && OwnColumn(*c, j);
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

Misassociation ClassifyMisassociation(const Observation& o, const perception::PerceptionDetails& details,
                                      const sim::FrameTruth& truth) {
  Misassociation m;
  if (!o.HasPose() || BestReadingIsTrue(o, details, truth)) return m;
  bool any_in_view = false;
  for (int j = 0; j < 3; ++j) any_in_view = any_in_view || FaceInView(j, truth);
  m.true_offered = !any_in_view && o.none_log_likelihood.has_value();
  for (const PoseHypothesis& g : o.hypotheses) m.true_offered = m.true_offered || TrueAssociation(g, details, truth);
  if (NoneRanksFirst(o, details)) {
    m.kind = Misassociation::Kind::kNoneFirst;
    return m;
  }
  if (!any_in_view) {
    m.kind = Misassociation::Kind::kPoseWithNoBlock;
    return m;
  }
  const PoseHypothesis& h = o.hypotheses.front();
  const int n_blocks = static_cast<int>(h.segment_of_block.size());
  for (int j = 0; j < n_blocks; ++j) {
    const int k = h.segment_of_block[static_cast<std::size_t>(j)];
    if (k < 0 || k >= static_cast<int>(details.segments.size())) continue;
    const perception::Segment& s = details.segments[static_cast<std::size_t>(k)];
    if (2 * OwnSamples(s, j, details, truth) > s.Samples()) continue;
    m.kind = Misassociation::Kind::kWrongSegment;
    m.block = j;
    std::vector<std::pair<std::string, int>> counts;
    for (int i = s.first; i <= s.last; ++i) {
      const sim::ColumnTruth* c = ColumnOf(details.peaks[static_cast<std::size_t>(i)], truth);
      if (c == nullptr || OwnColumn(*c, j)) continue;
      const std::string name = std::string(sim::ToString(c->label)) + (c->block >= 0 ? std::to_string(c->block) : "");
      auto it = std::find_if(counts.begin(), counts.end(), [&](const auto& e) { return e.first == name; });
      if (it == counts.end())
        counts.push_back({name, 1});
      else
        ++it->second;
    }
    const auto top = std::max_element(counts.begin(), counts.end(),
                                      [](const auto& a, const auto& b) { return a.second < b.second; });
    m.surface = top != counts.end() ? top->first : "none";
    return m;
  }
  for (int j = 0; j < n_blocks; ++j) {
    if (h.segment_of_block[static_cast<std::size_t>(j)] >= 0 || !FaceInView(j, truth)) continue;
    m.kind = Misassociation::Kind::kBlockLeftOut;
    m.block = j;
    int total = 0, best_own = 0, best_samples = 0;
    for (const perception::Segment& s : details.segments) {
      const int own = OwnSamples(s, j, details, truth);
      total += own;
      if (own > best_own) best_own = own, best_samples = s.Samples();
    }
    if (total == 0)
      m.segmentation = Misassociation::Segmentation::kNoSamples;
    else if (4 * best_own < 3 * total)
      m.segmentation = Misassociation::Segmentation::kSplit;
    else if (4 * best_own < 3 * best_samples)
      m.segmentation = Misassociation::Segmentation::kMerged;
    else
      m.segmentation = Misassociation::Segmentation::kOneSegment;
    return m;
  }
  return m;  // not reached: BestReadingIsTrue failed for one of the reasons above
}

const char* ToString(Misassociation::Kind kind) {
  switch (kind) {
    case Misassociation::Kind::kNone: return "none";
    case Misassociation::Kind::kNoneFirst: return "none_first";
    case Misassociation::Kind::kPoseWithNoBlock: return "pose_with_no_block";
    case Misassociation::Kind::kWrongSegment: return "wrong_segment";
    case Misassociation::Kind::kBlockLeftOut: return "block_left_out";
  }
  return "none";
}

const char* ToString(Misassociation::Segmentation segmentation) {
  switch (segmentation) {
    case Misassociation::Segmentation::kNotApplicable: return "n/a";
    case Misassociation::Segmentation::kOneSegment: return "one_segment";
    case Misassociation::Segmentation::kSplit: return "split";
    case Misassociation::Segmentation::kMerged: return "merged";
    case Misassociation::Segmentation::kNoSamples: return "no_samples";
  }
  return "n/a";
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
