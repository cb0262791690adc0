// palletdock accuracy: perception against the physical limit (issue 4). Renders frames
// of the pallet at known poses over the working range, runs perception on each, and
// compares the best hypothesis' errors with the measurement model, the Cramer-Rao
// bound and the covariance perception itself reported; then fits std ~ range^k.
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "command_registry.h"
#include "palletdock/mission/rendered_source.h"
#include "palletdock/model/scenario.h"
#include "palletdock/perception/pipeline.h"
#include "palletdock/sim/renderer.h"

namespace palletdock::apps {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

struct Options : PosedFramesOptions {
  Options() : PosedFramesOptions("1,1.5,2,2.5,3,3.5,4", 200, 1) {}
  std::string roi{"prior"};
  bool calibration_error{false};
  double jitter_m{0.003};
  int scenes{1};
};

double LogSlope(const std::vector<double>& x, const std::vector<double>& y) {
  double mx = 0, my = 0;
  const double n = static_cast<double>(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) mx += std::log(x[i]) / n, my += std::log(y[i]) / n;
  double sxy = 0, sxx = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    sxy += (std::log(x[i]) - mx) * (std::log(y[i]) - my);
    sxx += (std::log(x[i]) - mx) * (std::log(x[i]) - mx);
  }
  return sxx > 0 ? sxy / sxx : std::nan("");
}

nlohmann::json Xyt(const Eigen::Vector3d& v) { return {{"x_m", v(0)}, {"y_m", v(1)}, {"theta_rad", v(2)}}; }

// The misassociated frames of one range by cause (mission::ClassifyMisassociation).
struct CauseCounts {
  int none_first{0}, pose_with_no_block{0};
  int segment_of_load{0}, segment_of_other_block{0}, segment_of_other{0};
  int left_out_one_segment{0}, left_out_split{0}, left_out_merged{0}, left_out_no_samples{0};
  int true_offered{0}, total{0};

  void Add(const mission::Misassociation& m) {
    using K = mission::Misassociation::Kind;
    using S = mission::Misassociation::Segmentation;
    ++total;
    true_offered += m.true_offered;
    switch (m.kind) {
      case K::kNone: break;
      case K::kNoneFirst: ++none_first; break;
      case K::kPoseWithNoBlock: ++pose_with_no_block; break;
      case K::kWrongSegment:
        if (m.surface == "load")
          ++segment_of_load;
        else if (m.surface.rfind("block_face", 0) == 0 || m.surface.rfind("bevel", 0) == 0)
          ++segment_of_other_block;
        else
          ++segment_of_other;
        break;
      case K::kBlockLeftOut:
        left_out_one_segment += m.segmentation == S::kOneSegment;
        left_out_split += m.segmentation == S::kSplit;
        left_out_merged += m.segmentation == S::kMerged;
        left_out_no_samples += m.segmentation == S::kNoSamples;
        break;
    }
  }
  nlohmann::json Json() const {
    return {{"misassociated", total},
            {"none_first", none_first},
            {"pose_with_no_block", pose_with_no_block},
            {"wrong_segment", {{"load", segment_of_load}, {"other_block", segment_of_other_block}, {"other", segment_of_other}}},
            {"block_left_out",
             {{"one_segment", left_out_one_segment},
              {"split", left_out_split},
              {"merged", left_out_merged},
              {"no_samples", left_out_no_samples}}},
            {"true_offered", true_offered}};
  }
};

int Run(const Options& o) {
  Scenario s = LoadScenario(o.scenario);
  s.sensor_noise.calibration_error = o.calibration_error;
  const std::vector<double> ranges = ParseRanges(o.ranges, "--ranges");
  const MeasurementModel model = s.MakeMeasurementModel();
  const perception::Perception perception(s.camera, s.pallet, s.sensor_noise);
  std::printf(
      "palletdock accuracy: scenario %s (%s), %d frames per range, lateral %.3f m, yaw %.1f deg, seed %llu,\n"
      "  roi %s, jitter %.1f mm, calibration error %s, %d scene(s) per range; errors of the best\n"
      "  hypothesis against the truth\n",
      s.name.c_str(), o.scenario.c_str(), o.frames, o.lateral_m, o.yaw_deg, static_cast<unsigned long long>(o.seed),
      o.roi.c_str(), 1e3 * o.jitter_m, o.calibration_error ? "on" : "off", o.scenes);
  std::printf("  std/crlb and reported/std per component; mm for x and y, mrad for theta\n\n");
  std::printf("%5s %5s | %7s %7s %7s | %6s %6s %7s | %6s %6s %7s | %5s %5s %5s | %5s %5s %5s | %6s %6s %6s %6s %6s %6s | %6s | %6s\n",
              "range", "valid", "bias x", "bias y", "bias th", "std x", "std y", "std th", "crlb x", "crlb y",
              "crlb th", "s/c x", "s/c y", "s/c t", "r/s x", "r/s y", "r/s t", "misas", "absent", "wrong", "hidden", "none1",
              "row px", "ms", "NEES");
  nlohmann::json rows = nlohmann::json::array();
  std::vector<std::pair<double, CauseCounts>> cause_rows;
  std::vector<double> rs, sx, sy, st;
  for (std::size_t ri = 0; ri < ranges.size(); ++ri) {
    const double r = ranges[ri];
    const Pose2 X{r, o.lateral_m, o.yaw_deg * kDeg};
    const std::uint64_t trial = o.seed * 1000 + ri;
    // Scene k (of --scenes) and its camera from trial + 100000 k; frame f in scene f mod K.
    std::unique_ptr<sim::Scene> scene;
    std::unique_ptr<sim::Renderer> renderer;
    int scene_index = -1;
    auto renderer_for = [&](int f) -> const sim::Renderer& {
      const int k = f % o.scenes;
      if (k != scene_index) {
        const std::uint64_t seed = trial + 100000ULL * static_cast<std::uint64_t>(k);
        renderer.reset();
        scene = std::make_unique<sim::Scene>(s, seed);
        renderer = std::make_unique<sim::Renderer>(*scene, sim::DrawTrueCamera(s.camera, s.sensor_noise, seed), s.render);
        scene_index = k;
      }
      return *renderer;
    };
    const MeasurementPrediction pred = model.Predict(X);
    const MeasurementPrediction crlb = model.CramerRaoBound(X);
    Gaussian3 prior;
    prior.mean = X.Vector();
    prior.covariance = Eigen::Vector3d(0.03 * 0.03, 0.03 * 0.03, 2.0 * kDeg * 2.0 * kDeg).asDiagonal();
    std::vector<Eigen::Vector3d> errors;
    Eigen::Vector3d reported = Eigen::Vector3d::Zero();
    double nees = 0.0;  // of the best hypothesis's reported covariance, summed over frames
    // Best not true; and then no hypothesis true; best not true even with blocks in view
    // left unassigned allowed (a segment given to the wrong block: the pose moves).
    int misassociated = 0, true_absent = 0, wrong = 0;
    // Frames with no block in view (loads or the image's sides hide all three), and
    // frames whose best reading is perception's "none" (no block seen).
    int hidden = 0, none_first = 0;
    CauseCounts causes;
    double row2 = 0.0;
    int rown = 0;
    std::vector<double> times;
    int valid = 0;  // frames with a pose hypothesis; `errors` holds those whose best reading is one
    nlohmann::json per_frame = nlohmann::json::array();  // the frames with a pose, in order
    std::mt19937_64 rng(trial);
    std::normal_distribution<double> n01(0.0, 1.0);
    for (int f = 0; f < o.frames; ++f) {
      // Each frame's pose jittered by a few pixels' footprint, so the edges' pixel
      // quantisation varies from frame to frame as over real poses.
      std::uniform_real_distribution<double> jit(-o.jitter_m, o.jitter_m);
      const Pose2 Xf{X.x + jit(rng), X.y + jit(rng), X.theta + jit(rng) / 0.35};
      const sim::RenderedFrame frame = renderer_for(f).Render(Xf, trial * 100000 + f);
      perception::PerceptionDetails d;
      std::optional<Gaussian3> p;
      if (o.roi == "prior") {  // a prediction off the truth by its own covariance, as a filter's would be
        p = prior;
        p->mean = Xf.Vector();
        for (int k = 0; k < 3; ++k) p->mean(k) += std::sqrt(prior.covariance(k, k)) * n01(rng);
      }
      const Observation obs = perception.Process(frame.image, p, &d);
      times.push_back(obs.processing_time_s);
      for (const perception::StripePeak& pk : d.peaks) {
        const sim::ColumnTruth& c = frame.truth.columns[static_cast<std::size_t>(pk.u_px)];
        if (c.label != sim::SurfaceLabel::kBlockFace || pk.saturated || std::abs(pk.v_px - c.row_px) > 1.0) continue;
        row2 += (pk.v_px - c.row_px) * (pk.v_px - c.row_px);
        ++rown;
      }
      if (!obs.HasPose()) continue;
      ++valid;
      const PoseHypothesis& h = obs.hypotheses.front();
      const Eigen::Vector3d e(h.X_VP.x - Xf.x, h.X_VP.y - Xf.y, WrapAngle(h.X_VP.theta - Xf.theta));
      const double frame_nees = e.dot(h.covariance.ldlt().solve(e));
      // A frame whose best reading is "none" (no block seen) reports no pose: its first
      // hypothesis's error is no error of the pose readings.
      if (!mission::NoneRanksFirst(obs, d)) {
        errors.push_back(e);
        reported += h.covariance.diagonal().cwiseSqrt();
        nees += frame_nees;
      }
      bool any_in_view = false;
      for (int j = 0; j < 3; ++j) any_in_view = any_in_view || mission::FaceInView(j, frame.truth);
      hidden += !any_in_view;
      none_first += mission::NoneRanksFirst(obs, d);
      const bool best_true = mission::BestReadingIsTrue(obs, d, frame.truth);
      nlohmann::json record{{"frame", f},
                            {"label", h.label},
                            {"error", Xyt(e)},
                            {"reported_std", Xyt(h.covariance.diagonal().cwiseSqrt())},
                            {"nees", frame_nees},
                            {"none_first", mission::NoneRanksFirst(obs, d)},
                            {"best_true", best_true}};
      if (!best_true) {
        const mission::Misassociation why = mission::ClassifyMisassociation(obs, d, frame.truth);
        record["cause"] = {{"kind", mission::ToString(why.kind)},
                           {"block", why.block},
                           {"surface", why.surface},
                           {"segmentation", mission::ToString(why.segmentation)},
                           {"true_offered", why.true_offered}};
        causes.Add(why);
        ++misassociated;
        // With no block in view the true reading is "none", which perception offers.
        true_absent += !why.true_offered;
        wrong += !mission::NoneRanksFirst(obs, d) && !mission::TrueAssociation(h, d, frame.truth, true);
      }
      per_frame.push_back(std::move(record));
    }
    const int readings = static_cast<int>(errors.size());
    Eigen::Vector3d bias = Eigen::Vector3d::Zero(), sd = Eigen::Vector3d::Zero();
    for (const auto& e : errors) bias += e / std::max(1, readings);
    for (const auto& e : errors) sd += (e - bias).cwiseAbs2() / std::max(1, readings - 1);
    sd = sd.cwiseSqrt();
    reported /= std::max(1, readings);
    const Eigen::Vector3d model_sd = pred.Covariance(1).diagonal().cwiseSqrt();
    const Eigen::Vector3d crlb_sd = crlb.random.diagonal().cwiseSqrt();
    std::sort(times.begin(), times.end());
    const double median_ms = times.empty() ? 0.0 : 1e3 * times[times.size() / 2];
    const double mis_rate = valid > 0 ? static_cast<double>(misassociated) / valid : 0.0;
    const double absent_rate = valid > 0 ? static_cast<double>(true_absent) / valid : 0.0;
    const double wrong_rate = valid > 0 ? static_cast<double>(wrong) / valid : 0.0;
    const double hidden_rate = valid > 0 ? static_cast<double>(hidden) / valid : 0.0;
    const double none_first_rate = valid > 0 ? static_cast<double>(none_first) / valid : 0.0;
    const double row_rms = rown > 0 ? std::sqrt(row2 / rown) : 0.0;
    nees /= std::max(1, readings);
    std::printf(
        "%5.2f %5d | %7.3f %7.3f %7.3f | %6.3f %6.3f %7.3f | %6.3f %6.3f %7.3f | %5.2f %5.2f %5.2f | %5.2f %5.2f %5.2f "
        "| %6.3f %6.3f %6.3f %6.3f %6.3f %6.3f | %6.2f | %6.2f\n",
        r, valid, 1e3 * bias(0), 1e3 * bias(1), 1e3 * bias(2), 1e3 * sd(0), 1e3 * sd(1), 1e3 * sd(2), 1e3 * crlb_sd(0),
        1e3 * crlb_sd(1), 1e3 * crlb_sd(2), sd(0) / crlb_sd(0), sd(1) / crlb_sd(1), sd(2) / crlb_sd(2),
        reported(0) / sd(0), reported(1) / sd(1), reported(2) / sd(2), mis_rate, absent_rate, wrong_rate, hidden_rate,
        none_first_rate, row_rms,
        median_ms, nees);
    rows.push_back({{"range_m", r},
                    {"frames", o.frames},
                    {"valid", valid},
                    {"pose_readings", readings},
                    {"bias", Xyt(bias)},
                    {"std", Xyt(sd)},
                    {"model_std", Xyt(model_sd)},
                    {"crlb_std", Xyt(crlb_sd)},
                    {"reported_std", Xyt(reported)},
                    {"misassociation_rate", mis_rate},
                    {"true_absent_rate", absent_rate},
                    {"wrong_assignment_rate", wrong_rate},
                    {"no_block_in_view_rate", hidden_rate},
                    {"none_first_rate", none_first_rate},
                    {"nees_mean", nees},
                    {"row_rms_px", row_rms},
                    {"median_time_s", median_ms * 1e-3},
                    {"causes", causes.Json()},
                    {"frames_with_pose", std::move(per_frame)}});
    cause_rows.push_back({r, causes});
    if (readings > 1) rs.push_back(r), sx.push_back(sd(0)), sy.push_back(sd(1)), st.push_back(sd(2));
  }
  // Why the best reading was not the true one, frame by frame, from the column truth.
  std::printf(
      "\nmisassociated frames by cause (counts): none1 = \"none\" first with a block in view; no blk = a pose\n"
      "read with no block in view; a block given a segment mostly of a load / another block / anything else;\n"
      "a block in view left out, its samples in one segment of their own / split over segments / merged\n"
      "into a segment over a quarter of which is other surfaces' / not sampled; offered = the true reading\n"
      "among those offered\n\n");
  std::printf("%5s %5s | %5s %6s | %5s %5s %5s | %5s %5s %6s %5s | %7s\n", "range", "misas", "none1", "no blk",
              "load", "block", "other", "one", "split", "merged", "none", "offered");
  for (const auto& [r, c] : cause_rows)
    std::printf("%5.2f %5d | %5d %6d | %5d %5d %5d | %5d %5d %6d %5d | %7d\n", r, c.total, c.none_first,
                c.pose_with_no_block, c.segment_of_load, c.segment_of_other_block, c.segment_of_other,
                c.left_out_one_segment, c.left_out_split, c.left_out_merged, c.left_out_no_samples, c.true_offered);
  const double ex = LogSlope(rs, sx), ey = LogSlope(rs, sy), et = LogSlope(rs, st);
  std::printf("\nexponents of std against range: x %.2f, y %.2f, theta %.2f (seed: r^2, r, r^2.5)\n", ex, ey, et);
  std::printf(
      "(model std = the measurement model's one-frame std incl. its calibration term when on; misas = rate of\n"
      " frames whose best reading is not the true association (perception's \"none\" when it ranks first, true\n"
      " when no block is in view); absent = of frames whose none is; wrong = of frames whose best gives a segment\n"
      " to the wrong block (a block in view left unassigned allowed); hidden = rate of frames with no block in\n"
      " view; none1 = rate of frames whose best reading is \"none\"; row px = rms\n"
      " stripe-row error of the block-face columns against the truth; ms = median processing time; NEES = mean\n"
      " e^T P^-1 e of the best hypothesis with its reported covariance P, 3 when consistent; bias, std, reported std\n"
      " and NEES are over the frames whose best reading is a pose, not \"none\")\n");
  if (!o.json_out.empty()) {
    const nlohmann::json out{{"scenario", s.name},       {"frames", o.frames},
                             {"lateral_m", o.lateral_m}, {"yaw_rad", o.yaw_deg * kDeg},
                             {"seed", o.seed},           {"calibration_error", o.calibration_error},
                             {"scenes", o.scenes},
                             {"ranges", rows},           {"exponents", {{"x", ex}, {"y", ey}, {"theta", et}}}};
    WriteOutputFile(o.json_out, out.dump(2) + "\n", "--json");
  }
  return 0;
}

const CommandRegistration kRegistration("accuracy", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("accuracy", "perception on rendered frames against the Cramer-Rao bound");
  AddPosedFramesOptions(cmd, opts.get(), "frames per range", "seed of scenes, cameras and noise");
  cmd->add_option("--roi", opts->roi,
                  "prior: ROI from a prediction off the truth by N(0, diag(3 cm, 3 cm, 2 deg)^2); "
                  "band: the whole 1-4 m band")
      ->capture_default_str()
      ->check(CLI::IsMember({"prior", "band"}));
  cmd->add_option("--jitter", opts->jitter_m, "per-frame pose jitter half-width, m (theta: this over 0.35 m)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--scenes", opts->scenes,
                  "distinct scenes (layouts of loads, distractors, wear) per range, frame f in scene f mod N; "
                  "above 1 the misassociation rate is over layouts, not one layout's")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--calibration-error", opts->calibration_error,
                "render with the scenario's calibration error (off: the CRLB study)");
  cmd->callback([opts, exit_code] { *exit_code = Run(*opts); });
});

}  // namespace
}  // namespace palletdock::apps
