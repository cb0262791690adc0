#include "palletdock/perception/pipeline.h"

#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <numeric>
#include <tuple>
#include <opencv2/imgproc.hpp>

namespace palletdock::perception {
namespace {

constexpr double kLog2Pi = 1.8378770664093453;

std::string Fmt(double v, int digits = 3) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

std::string BlockName(int j, int n) {
  if (n == 3) return j == 0 ? "R" : (j == 1 ? "M" : "L");
  std::string name(1, 'B');
  name.append(std::to_string(j));
  return name;
}

}  // namespace

double FrontViewAngleRad(const Pose2& X_VP, double block_center_y_m, const Eigen::Vector2d& camera_V) {
  const Eigen::Vector2d centre = X_VP.TransformPoint({0.0, block_center_y_m});
  const Eigen::Vector2d normal(-std::cos(X_VP.theta), -std::sin(X_VP.theta));
  return std::acos(std::clamp(normal.dot((camera_V - centre).normalized()), -1.0, 1.0));
}

FrontLine FitFrontLine(const std::vector<Eigen::Vector2d>& p, const std::vector<Eigen::Matrix2d>& cov) {
  FrontLine out;
  if (p.size() < 2 || cov.size() != p.size()) return out;
  // x_i = a + b y_i, weights 1 / var(x_i): the points' errors lie almost along x.
  Eigen::Matrix2d info = Eigen::Matrix2d::Zero();
  Eigen::Vector2d rhs = Eigen::Vector2d::Zero();
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double w = 1.0 / std::max(cov[i](0, 0), 1e-12);
    const Eigen::Vector2d g(1.0, p[i].y());
    info += w * g * g.transpose();
    rhs += w * p[i].x() * g;
  }
  if (std::abs(info.determinant()) < 1e-12 * info.trace() * info.trace()) return out;
  const Eigen::Vector2d ab = info.inverse() * rhs;
  out.valid = true;
  out.distance_m = ab(0);
  out.slope = ab(1);
  out.theta_rad = -std::atan(ab(1));
  out.covariance = info.inverse();
  return out;
}

void PerceptionOptions::Validate(const std::string& name) const {
  auto positive = [&](const char* field, double v) {
    if (!std::isfinite(v) || v <= 0.0)
      throw ValidationError(name + "." + field, "must be > 0 (" + std::to_string(v) + ")");
  };
  positive("red_gain", red_gain);
  positive("roi_n_sigma", roi_n_sigma);
  positive("range_jump_m", range_jump_m);
  positive("prior_line_merge_px", prior_line_merge_px);
  positive("stripe_end_edge_gate_px", stripe_end_edge_gate_px);
  positive("stripe_end_gate_max_range_sigma_m", stripe_end_gate_max_range_sigma_m);
  positive("min_segment_m", min_segment_m);
  positive("max_segment_m", max_segment_m);
  positive("width_sigma_m", width_sigma_m);
  positive("width_sigma_px", width_sigma_px);
  if (!std::isfinite(width_wear_sigma_m) || width_wear_sigma_m >= 0.02)
    throw ValidationError(name + ".width_wear_sigma_m",
                          "must be negative (the pallet's) or in [0, 0.02) (" + std::to_string(width_wear_sigma_m) + ")");
  positive("spacing_sigma_m", spacing_sigma_m);
  positive("gate_sigmas", gate_sigmas);
  positive("ambiguity_nats", ambiguity_nats);
  positive("false_reading_density", false_reading_density);
  positive("plausible_nats", plausible_nats);
  if (!std::isfinite(log_missing_edge) || log_missing_edge > 0.0)
    throw ValidationError(name + ".log_missing_edge",
                          "must be a log-probability <= 0 (" + std::to_string(log_missing_edge) + ")");
  positive("coplanar_sigma_m", coplanar_sigma_m);
  positive("parallel_sigma_rad", parallel_sigma_rad);
  positive("occluder_depth_span_m", occluder_depth_span_m);
  if (!std::isnan(log_occluder_prior) && (!std::isfinite(log_occluder_prior) || log_occluder_prior > 0.0))
    throw ValidationError(name + ".log_occluder_prior",
                          "must be NaN (the pallet's) or a log-probability <= 0 (" + std::to_string(log_occluder_prior) + ")");
  if (!std::isfinite(edge_systematic_px) || edge_systematic_px < 0.0)
    throw ValidationError(name + ".edge_systematic_px", "must be >= 0 (" + std::to_string(edge_systematic_px) + ")");
  if (!(max_segment_m > min_segment_m))
    throw ValidationError(name + ".max_segment_m",
                          "must be > min_segment_m (" + std::to_string(max_segment_m) + " <= " + std::to_string(min_segment_m) + ")");
  if (!(amplitude_jump > 1.0))
    throw ValidationError(name + ".amplitude_jump", "must be > 1 (" + std::to_string(amplitude_jump) + ")");
  for (const auto& [field, rate] : {std::pair{"colour_outlier_rate", colour_outlier_rate},
                                    std::pair{"reflectance_outlier_rate", reflectance_outlier_rate}})
    if (!(rate > 0.0 && rate < 1.0))
      throw ValidationError(name + "." + field, "must be in (0, 1) (" + std::to_string(rate) + ")");
  positive("colour_sigma", colour_sigma);
  positive("colour_clutter_sigma", colour_clutter_sigma);
  positive("reflectance_sigma", reflectance_sigma);
  positive("reflectance_clutter_sigma", reflectance_clutter_sigma);
  if (colour_stripe_clearance_px < 1 || colour_stripe_clearance_px > 20)
    throw ValidationError(name + ".colour_stripe_clearance_px",
                          "must be in 1..20 (" + std::to_string(colour_stripe_clearance_px) + ")");
  positive("band_edge_min", band_edge_min);
  positive("below_stripe_edge_min", below_stripe_edge_min);
  positive("above_stripe_edge_min", above_stripe_edge_min);
  if (!(board_cover_margin_m >= 0.0 && board_cover_margin_m < 0.05))
    throw ValidationError(name + ".board_cover_margin_m",
                          "must be in [0, 0.05) m (" + FormatNumber(board_cover_margin_m) + ")");
  if (!(above_stripe_margin_m >= 0.0 && above_stripe_margin_m <= 0.1))
    throw ValidationError(name + ".above_stripe_margin_m",
                          "must be in [0, 0.1] m (" + FormatNumber(above_stripe_margin_m) + ")");
  if (!(above_stripe_covered_fraction > 0.0))
    throw ValidationError(name + ".above_stripe_covered_fraction",
                          "must be > 0 (" + FormatNumber(above_stripe_covered_fraction) + ")");
  for (const auto& [field, rate] : {std::pair{"centre_boundary_rate_block", centre_boundary_rate_block},
                                    std::pair{"centre_boundary_rate_load", centre_boundary_rate_load},
                                    std::pair{"centre_boundary_rate_clutter", centre_boundary_rate_clutter}})
    if (!(rate > 0.0 && rate < 0.5))
      throw ValidationError(name + "." + field, "must be in (0, 0.5) (" + FormatNumber(rate) + ")");
  if (band_glint_margin_px > 50)
    throw ValidationError(name + ".band_glint_margin_px",
                          "must be <= 50 px, negative: off (" + std::to_string(band_glint_margin_px) + ")");
  if (!(boundary_at_centre_px >= 0.0 && boundary_at_centre_px <= 5.0))
    throw ValidationError(name + ".boundary_at_centre_px",
                          "must be in [0, 5] px (" + FormatNumber(boundary_at_centre_px) + ")");
  if (!(below_stripe_window_fraction >= 0.0 && below_stripe_window_fraction <= 1.0))
    throw ValidationError(name + ".below_stripe_window_fraction",
                          "must be in [0, 1] (" + FormatNumber(below_stripe_window_fraction) + ")");
  positive("background_step_min", background_step_min);
  if (!(std::isfinite(stepped_row_sigma_px) && stepped_row_sigma_px >= 0.0))
    throw ValidationError(name + ".stepped_row_sigma_px", "must be finite and >= 0 (" + std::to_string(stepped_row_sigma_px) + ")");
  if (!(std::isfinite(stepped_tilt_sigma_px) && stepped_tilt_sigma_px >= 0.0))
    throw ValidationError(name + ".stepped_tilt_sigma_px", "must be finite and >= 0 (" + std::to_string(stepped_tilt_sigma_px) + ")");
  if (background_step_gap_px < 1 || background_step_gap_px > 50)
    throw ValidationError(name + ".background_step_gap_px",
                          "must be in 1..50 (" + std::to_string(background_step_gap_px) + ")");
  if (background_step_rows < 1 || background_step_rows > 50)
    throw ValidationError(name + ".background_step_rows", "must be in 1..50 (" + std::to_string(background_step_rows) + ")");
  if (below_stripe_clearance_px < 0 || below_stripe_clearance_px > 50)
    throw ValidationError(name + ".below_stripe_clearance_px",
                          "must be in 0..50 (" + std::to_string(below_stripe_clearance_px) + ")");
  if (below_stripe_min_rows < 2 || below_stripe_min_rows > 100)
    throw ValidationError(name + ".below_stripe_min_rows",
                          "must be in 2..100 (" + std::to_string(below_stripe_min_rows) + ")");
  if (band_edge_half_window_px < 1 || band_edge_half_window_px > 10)
    throw ValidationError(name + ".band_edge_half_window_px",
                          "must be in 1..10 (" + std::to_string(band_edge_half_window_px) + ")");
  if (!(floor_band_bottom_m >= 0.0 && floor_band_top_m > floor_band_bottom_m))
    throw ValidationError(name + ".floor_band_top_m", "must exceed floor_band_bottom_m >= 0 (" +
                                                          std::to_string(floor_band_top_m) + ", " +
                                                          std::to_string(floor_band_bottom_m) + ")");
  if (deck_near_half_window_px < 0 || deck_near_half_window_px > 10)
    throw ValidationError(name + ".deck_near_half_window_px",
                          "must be in 0..10 (" + std::to_string(deck_near_half_window_px) + ")");
  for (const auto& [field, near, far] :
       {std::tuple{"deck_far_edge_rate_block", deck_edge_rate_block, deck_far_edge_rate_block},
        std::tuple{"deck_far_edge_rate_load", deck_edge_rate_load, deck_far_edge_rate_load},
        std::tuple{"deck_far_edge_rate_block_covered", deck_edge_rate_block_covered, deck_far_edge_rate_block_covered},
        std::tuple{"deck_far_edge_rate_clutter", deck_edge_rate_clutter, deck_far_edge_rate_clutter}})
    if (!(far > 0.0 && near + far < 1.0))
      throw ValidationError(name + "." + field, "must be in (0, 1 - the near rate " + FormatNumber(near) + ") (" +
                                                    FormatNumber(far) + ")");
  for (const auto& [field, rate] : {std::pair{"deck_edge_rate_block", deck_edge_rate_block},
                                    std::pair{"deck_edge_rate_load", deck_edge_rate_load},
                                    std::pair{"deck_edge_rate_clutter", deck_edge_rate_clutter},
                                    std::pair{"deck_edge_rate_block_covered", deck_edge_rate_block_covered},
                                    std::pair{"deck_edge_rate_load_covered", deck_edge_rate_load_covered},
                                    std::pair{"floor_edge_rate_block", floor_edge_rate_block},
                                    std::pair{"floor_edge_rate_load", floor_edge_rate_load},
                                    std::pair{"floor_edge_rate_clutter", floor_edge_rate_clutter},
                                    std::pair{"below_edge_rate_block", below_edge_rate_block},
                                    std::pair{"below_edge_rate_load", below_edge_rate_load},
                                    std::pair{"below_edge_rate_clutter", below_edge_rate_clutter},
                                    std::pair{"above_edge_rate_block", above_edge_rate_block},
                                    std::pair{"above_edge_rate_load", above_edge_rate_load},
                                    std::pair{"above_edge_rate_clutter", above_edge_rate_clutter}})
    if (!(rate > 0.0 && rate < 1.0))
      throw ValidationError(name + "." + field, "must be in (0, 1) (" + std::to_string(rate) + ")");
  if (!(deck_edge_rate_load_covered + deck_far_edge_rate_load < 1.0))
    throw ValidationError(name + ".deck_edge_rate_load_covered",
                          "must be below 1 - deck_far_edge_rate_load " + FormatNumber(deck_far_edge_rate_load) + " (" +
                              FormatNumber(deck_edge_rate_load_covered) + ")");
  if (min_points < 3) throw ValidationError(name + ".min_points", "must be >= 3 (" + std::to_string(min_points) + ")");
  positive("bend_chi2", bend_chi2);
  positive("bend_min_rad", bend_min_rad);
  if (max_lines < 1 || max_lines > 16)
    throw ValidationError(name + ".max_lines", "must be in 1..16 (" + std::to_string(max_lines) + ")");
  if (max_column_gap < 0 || max_column_gap > 50)
    throw ValidationError(name + ".max_column_gap", "must be in 0..50 (" + std::to_string(max_column_gap) + ")");
  if (stripe_end_occlusion_rows < 0 || stripe_end_occlusion_rows > 20)
    throw ValidationError(name + ".stripe_end_occlusion_rows",
                          "must be in 0..20 (" + std::to_string(stripe_end_occlusion_rows) + ")");
  if (!std::isfinite(edge_min_strength) || edge_min_strength < 0.0)
    throw ValidationError(name + ".edge_min_strength", "must be >= 0 (" + std::to_string(edge_min_strength) + ")");
  if (!std::isfinite(log_occluded) || log_occluded > 0.0)
    throw ValidationError(name + ".log_occluded", "must be a log-probability <= 0 (" + std::to_string(log_occluded) + ")");
  if (!std::isfinite(log_hidden) || log_hidden > 0.0)
    throw ValidationError(name + ".log_hidden", "must be a log-probability <= 0 (" + std::to_string(log_hidden) + ")");
  if (!std::isfinite(log_missed_bevel) || log_missed_bevel > 0.0)
    throw ValidationError(name + ".log_missed_bevel",
                          "must be a log-probability <= 0 (" + std::to_string(log_missed_bevel) + ")");
  if (!(max_view_angle_rad > 0.0 && max_view_angle_rad <= 0.5 * std::numbers::pi))
    throw ValidationError(name + ".max_view_angle_rad",
                          "must be in (0, pi/2] (" + std::to_string(max_view_angle_rad) + ")");
  if (max_hypotheses < 1 || max_hypotheses > 100)
    throw ValidationError(name + ".max_hypotheses", "must be in 1..100 (" + std::to_string(max_hypotheses) + ")");
  if (red_gain != peaks.red_gain)
    throw ValidationError(name + ".peaks.red_gain", "must equal red_gain (" + std::to_string(peaks.red_gain) + ")");
  radon.Validate(name + ".radon");
  peaks.Validate(name + ".peaks");
  fit.Validate(name + ".fit");
}

Perception::Perception(const CameraParams& camera, const PalletDescription& pallet, const SensorNoise& noise,
                       const PerceptionOptions& options)
    : camera_(camera), pallet_(pallet), noise_(noise), options_(options) {
  pallet_.Validate();
  noise_.Validate();
  // A worn pallet's widths and bevels are fitted with its wear as their prior, unless
  // the options set the fit's priors themselves.
  if (options_.fit.width_prior_sigma_m == 0.0) options_.fit.width_prior_sigma_m = pallet_.wear_sigma_m;
  if (options_.fit.bevel_prior_sigma_m == 0.0) options_.fit.bevel_prior_sigma_m = pallet_.wear_sigma_m;
  // And a block hidden behind a hanging load with the pallets' rate of that.
  if (std::isnan(options_.log_occluder_prior)) options_.log_occluder_prior = std::log(pallet_.load_cover_probability);
  options_.Validate();
}

namespace {

// d/du of the intensity image G + B over `box` of the frame (3x3 Sobel, CV_32F; its
// outer rows and columns see OpenCV's border extrapolation and are not to be read).
cv::Mat IntensityGradientU(const cv::Mat& bgr, const cv::Rect& box) {
  cv::Mat gb(box.height, box.width, CV_16S);
  for (int r = 0; r < box.height; ++r) {
    const std::uint8_t* p = bgr.ptr<std::uint8_t>(box.y + r) + 3 * box.x;
    std::int16_t* q = gb.ptr<std::int16_t>(r);
    for (int c = 0; c < box.width; ++c) q[c] = static_cast<std::int16_t>(p[3 * c] + p[3 * c + 1]);
  }
  cv::Mat dx;
  cv::Sobel(gb, dx, CV_32F, 1, 0, 3);
  return dx;
}

// The peaks of |d/du (G + B)| (Sobel, summed over the face's rows below the stripe)
// in columns [u_lo, u_hi] at the block whose stripe is at row v_stripe, optical depth xc.
// A vertical edge of the scene is not vertical in the image: the camera is tilted by
// phi, so vertical lines meet at the vanishing point (cx, cy + f cot(phi)) and an edge
// drifts by (u - cx) / (v_vp - v) px per row (1.8 px over the 60 rows of a block at 1 m
// near the image's side). Each row's gradient is read along that line, so the summed
// edge is the edge's column at the stripe row, where the fit predicts it.
std::vector<ImageEdge> FindEdges(const cv::Mat& bgr, int u_lo, int u_hi, double v_stripe, double xc,
                                 const PerceptionOptions& o, const CameraParams& cp) {
  std::vector<ImageEdge> out;
  const double px_per_m = cp.focal_px / std::max(xc, 0.1);
  u_lo = std::max(u_lo, 2);
  u_hi = std::min(u_hi, bgr.cols - 3);
  // Rows of the block's face below the stripe (the laser plane is 0.06 m above the floor).
  const int r_lo = static_cast<int>(std::lround(v_stripe)) + 3;
  const int r_hi = std::min(bgr.rows - 2, r_lo + std::max(3, static_cast<int>(0.7 * 0.06 * px_per_m)));
  if (u_hi - u_lo < 3 || r_hi <= r_lo || r_lo < 1) return out;
  const double v_vp = cp.cy_px + cp.focal_px / std::tan(std::max(cp.tilt_rad, 1e-6));
  const double drift = (cp.cx_px - 0.5 * (u_lo + u_hi)) / (v_vp - v_stripe);  // du per row below the stripe
  const int margin = static_cast<int>(std::ceil(std::abs(drift) * (r_hi - v_stripe))) + 1;
  const int b_lo = std::max(1, u_lo - margin), b_hi = std::min(bgr.cols - 2, u_hi + margin);
  const cv::Rect box(b_lo - 1, r_lo - 1, b_hi - b_lo + 3, r_hi - r_lo + 3);
  const cv::Mat dx = IntensityGradientU(bgr, box);
  const int n = u_hi - u_lo + 1;
  std::vector<double> d(static_cast<std::size_t>(n), 0.0);
  for (int r = 1; r < box.height - 1; ++r) {
    const float* q = dx.ptr<float>(r);
    const double shift = drift * (box.y + r - v_stripe);
    for (int i = 0; i < n; ++i) {
      const double x = u_lo + i + shift - box.x;  // column in the box
      const int x0 = static_cast<int>(std::floor(x));
      if (x0 < 1 || x0 + 1 >= box.width - 1) continue;
      const double t = x - x0;
      d[static_cast<std::size_t>(i)] += (1.0 - t) * q[x0] + t * q[x0 + 1];
    }
  }
  for (double& v : d) v = std::abs(v) / 8.0;  // Sobel's weights sum to 8 for a unit step per pixel
  const double dmax = *std::max_element(d.begin(), d.end());
  const double threshold = std::max(o.edge_min_strength, 0.3 * dmax);
  for (int i = 1; i + 1 < n; ++i) {
    if (d[i] < threshold || d[i] < d[i - 1] || d[i] < d[i + 1]) continue;
    const double a = d[i - 1], b = d[i], c = d[i + 1];
    const double den = a - 2.0 * b + c;
    const double frac = den < 0.0 ? std::clamp(0.5 * (a - c) / den, -0.5, 0.5) : 0.0;
    out.push_back({true, u_lo + i + frac, b});
  }
  return out;
}

// The strongest vertical edge of the intensity (G + B) image within u0 +- half columns,
// over the rows strictly between v_top and v_bottom less a pixel at each end: the mean
// over those rows of |d/du| (Sobel / 8), the largest over the columns. NaN when the
// band holds no row or column inside the image. With `near`, also the largest within
// u0 +- near_half columns (NaN when none of them is inside the image).
double BandEdgeStrength(const cv::Mat& bgr, double u0, double v_top, double v_bottom, int half, int near_half = 0,
                        double* near = nullptr) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (near) *near = nan;
  if (!std::isfinite(u0) || !std::isfinite(v_top) || !std::isfinite(v_bottom)) return nan;
  const int r0 = std::max(1, static_cast<int>(std::ceil(v_top)) + 1);
  const int r1 = std::min(bgr.rows - 2, static_cast<int>(std::floor(v_bottom)) - 1);
  const int c0 = std::max(1, static_cast<int>(std::lround(u0)) - half);
  const int c1 = std::min(bgr.cols - 2, static_cast<int>(std::lround(u0)) + half);
  if (r1 < r0 || c1 < c0) return nan;
  const cv::Rect box(c0 - 1, r0 - 1, c1 - c0 + 3, r1 - r0 + 3);
  const cv::Mat dx = IntensityGradientU(bgr, box);
  const int centre = static_cast<int>(std::lround(u0));
  double best = 0.0, best_near = nan;
  for (int c = 1; c < box.width - 1; ++c) {
    double sum = 0.0;
    for (int r = 1; r < box.height - 1; ++r) sum += dx.at<float>(r, c);
    const double strength = std::abs(sum) / (8.0 * (box.height - 2));
    best = std::max(best, strength);
    if (std::abs(c0 - 1 + c - centre) <= near_half)
      best_near = std::isfinite(best_near) ? std::max(best_near, strength) : strength;
  }
  if (near) *near = best_near;
  return best;
}

}  // namespace

namespace {

struct Assignment {
  std::vector<int> segment_of_block;  // index into segments or -1
  double prescore{0.0};
  double geometry{0.0};  // the width, spacing and coplanarity terms (log-likelihood)
  // With two or more blocks, the assigned segments' common front line x = a + b y.
  std::optional<Eigen::Vector2d> front_ab;
};

struct Candidate {
  double geometry{0.0};
  double rank{0.0};  // log_likelihood plus the log-density of the pose under the prior
  PoseHypothesis hypothesis;
  FrontFitResult fit;
  std::vector<StripeSample> samples;
  std::vector<EdgeFeature> edges;
  // A segment that may not be read as an occluder ("none of them"'s false reading).
  int not_occluder{-1};
  // Set by each scoring: per segment, whether it was read as an occluder.
  mutable std::vector<bool> occluding{};
};

// The segment of a hypothesis's first assigned block (the one its pose rests on), or -1.
int FirstAssignedSegment(const PoseHypothesis& h) {
  for (int k : h.segment_of_block)
    if (k >= 0) return k;
  return -1;
}

}  // namespace

Observation Perception::Process(const cv::Mat& bgr, const std::optional<Gaussian3>& prior,
                                PerceptionDetails* details) const {
  const auto t0 = std::chrono::steady_clock::now();
  Observation obs;
  PerceptionDetails local;
  PerceptionDetails& det = details ? *details : local;
  det = PerceptionDetails{};
  auto finish = [&](ObservationStatus status, std::string message) {
    obs.status = status;
    obs.message = std::move(message);
    obs.processing_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return obs;
  };
  const auto& cp = camera_.params();
  if (bgr.empty()) return finish(ObservationStatus::kBadImage, "empty image");
  if (bgr.depth() != CV_8U || bgr.channels() != 3)
    return finish(ObservationStatus::kBadImage, "expected an 8-bit 3-channel BGR image, got " +
                                                    std::to_string(bgr.channels()) + " channel(s) of depth " +
                                                    std::to_string(bgr.depth()));
  if (bgr.cols != cp.width_px || bgr.rows != cp.height_px)
    return finish(ObservationStatus::kBadImage, "image is " + std::to_string(bgr.cols) + "x" +
                                                    std::to_string(bgr.rows) + ", the camera's is " +
                                                    std::to_string(cp.width_px) + "x" + std::to_string(cp.height_px));

  // 1-2. ROI and colour filter.
  det.roi = prior ? RoiFromPrior(camera_, pallet_, *prior, options_.roi_n_sigma) : RoiWithoutPrior(camera_);
  if (det.roi.Empty())
    return finish(ObservationStatus::kNoPalletInView, "the predicted pallet front is outside the image");
  const cv::Mat filtered = RedFilter(bgr, options_.red_gain, det.roi.Rect());

  // 3. The stripe's line and the per-column peaks.
  std::vector<StripeLine> lines = RadonLines(RidgeFilter(filtered, options_.peaks.ridge_gap_px), options_.radon,
                                             options_.max_lines);
  if (lines.empty()) {
    double max_all = 0.0;
    cv::minMaxLoc(bgr(det.roi.Rect()).reshape(1), nullptr, &max_all);
    if (max_all == 0.0) return finish(ObservationStatus::kBadImage, "the image is black in the region of interest");
    return finish(ObservationStatus::kNoPalletInView, "no laser stripe in the region of interest");
  }
  for (StripeLine& l : lines) {
    l.u0_px += det.roi.col_min;
    l.v0_px += det.roi.row_min;
  }
  if (prior && options_.search_prior_stripe_line) {
    double u_end = 0.0;
    const StripeLine predicted = PredictedStripeLine(camera_, pallet_, Pose2::FromVector(prior->mean), &u_end);
    if (predicted.found) {
      // Compared over the front's columns at the prior's mean, within the ROI.
      auto clip = [&](double u) {
        return std::clamp(u, static_cast<double>(det.roi.col_min), static_cast<double>(det.roi.col_max));
      };
      const double u_a = clip(predicted.u0_px), u_b = clip(u_end);
      bool near = false;
      for (const StripeLine& l : lines)
        near = near || (std::abs(l.RowAt(u_a) - predicted.RowAt(u_a)) <= options_.prior_line_merge_px &&
                        std::abs(l.RowAt(u_b) - predicted.RowAt(u_b)) <= options_.prior_line_merge_px);
      if (!near) lines.push_back(predicted);
    }
  }
  det.lines = lines;
  det.peaks = FindStripePeaks(bgr, det.roi, lines, options_.peaks);
  if (static_cast<int>(det.peaks.size()) < options_.min_points)
    return finish(ObservationStatus::kTooFewPoints, "only " + std::to_string(det.peaks.size()) +
                                                        " stripe samples (at least " +
                                                        std::to_string(options_.min_points) + " needed)");

  // 4. Triangulation.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  det.points_V.reserve(det.peaks.size());
  for (const StripePeak& p : det.peaks) {
    const auto q = camera_.Triangulate({p.u_px, p.v_px});
    det.points_V.push_back(q ? *q : Eigen::Vector2d(nan, nan));
  }

  // The effective row std of peak i at its triangulated optical depth.
  auto row_sigma = [&](int i) {
    const Eigen::Vector2d& p = det.points_V[static_cast<std::size_t>(i)];
    return noise_.RowSigmaPx(std::isfinite(p.x()) ? camera_.OpticalDepth(p) : 0.0);
  };

  // A jump of forward distance between neighbours j and j + 1 splits a segment when it
  // exceeds range_jump_m and gate_sigmas times the std of the difference of the two
  // samples' ranges (noisy sensors: 2.6 px of row noise is 4 cm of range at 1 m).
  auto pair_jump_threshold = [&](int a, int b) {
    double var = 0.0;
    for (int i : {a, b})
      var += camera_.PointCovariance({det.peaks[i].u_px, det.peaks[i].v_px}, 0.0, row_sigma(i))(0, 0);
    return std::max(options_.range_jump_m, options_.gate_sigmas * std::sqrt(var));
  };
  auto jump_threshold = [&](int j) { return pair_jump_threshold(j, j + 1); };

  // A lone column whose range jumps away from both neighbours, which agree with each
  // other, is an outlier of its peak (0.8 px of row is 7 cm of range at 4 m), not a
  // surface one column wide: it is dropped, leaving a one-column gap, so that it does
  // not split its face's segment.
  if (options_.drop_lone_spikes) {
    std::vector<char> spike(det.peaks.size(), 0);
    const auto n = static_cast<int>(det.peaks.size());
    for (int i = 1; i + 1 < n; ++i) {
      const Eigen::Vector2d &l = det.points_V[i - 1], &c = det.points_V[i], &r = det.points_V[i + 1];
      if (!l.allFinite() || !c.allFinite() || !r.allFinite()) continue;
      if (det.peaks[i + 1].u_px - det.peaks[i - 1].u_px > options_.max_column_gap + 1) continue;
      const double dl = c.x() - l.x(), dr = c.x() - r.x();
      if (dl * dr > 0.0 && std::abs(dl) > jump_threshold(i - 1) && std::abs(dr) > jump_threshold(i) &&
          std::abs(r.x() - l.x()) <= pair_jump_threshold(i - 1, i + 1))
        spike[static_cast<std::size_t>(i)] = 1;
    }
    std::size_t w = 0;
    for (std::size_t i = 0; i < det.peaks.size(); ++i) {
      if (spike[i]) {
        ++det.dropped_spikes;
        continue;
      }
      det.peaks[w] = det.peaks[i];
      det.points_V[w] = det.points_V[i];
      ++w;
    }
    det.peaks.resize(w);
    det.points_V.resize(w);
  }

  // 5. Segments: split at column gaps and range jumps.
  for (int i = 0; i < static_cast<int>(det.peaks.size());) {
    if (!std::isfinite(det.points_V[i].x())) {
      ++i;
      continue;
    }
    int j = i;
    while (j + 1 < static_cast<int>(det.peaks.size()) && std::isfinite(det.points_V[j + 1].x()) &&
           det.peaks[j + 1].u_px - det.peaks[j].u_px <= options_.max_column_gap + 1 &&
           std::abs(det.points_V[j + 1].x() - det.points_V[j].x()) <= jump_threshold(j) &&
           std::max(det.peaks[j + 1].amplitude, det.peaks[j].amplitude) <=
               options_.amplitude_jump * std::max(1.0f, std::min(det.peaks[j + 1].amplitude, det.peaks[j].amplitude)))
      ++j;
    // Split the run where it bends (a side face turned towards the camera, a bevel seen
    // close up): the split into two straight lines that most reduces the sum of squared
    // perpendicular distances, kept when that reduction exceeds bend_chi2 in units of the
    // points' range variance and the lines differ by more than bend_min_rad; recursively.
    std::vector<std::pair<int, int>> pieces;
    auto sse = [&](int a, int b) {  // total least squares line through points a..b
      Eigen::Vector2d m = Eigen::Vector2d::Zero();
      for (int k = a; k <= b; ++k) m += det.points_V[k];
      m /= (b - a + 1);
      Eigen::Matrix2d c = Eigen::Matrix2d::Zero();
      for (int k = a; k <= b; ++k) c += (det.points_V[k] - m) * (det.points_V[k] - m).transpose();
      const double h = 0.5 * (c(0, 0) + c(1, 1)),
                   d = std::sqrt(0.25 * (c(0, 0) - c(1, 1)) * (c(0, 0) - c(1, 1)) + c(0, 1) * c(0, 1));
      const double ang = 0.5 * std::atan2(2.0 * c(0, 1), c(0, 0) - c(1, 1));  // major axis angle
      return std::make_pair(h - d, ang);
    };
    std::function<void(int, int, int)> split = [&](int a, int b, int depth) {
      const int min_piece = 3;
      if (depth < 4 && b - a + 1 >= 2 * min_piece) {
        const double all = sse(a, b).first;
        double var = 0.0;
        for (int k = a; k <= b; k += std::max(1, (b - a) / 8))
          var = std::max(
              var, camera_.PointCovariance({det.peaks[k].u_px, det.peaks[k].v_px}, 0.0, row_sigma(k))(0, 0));
        // The stripe's brightness: a face turned from the laser returns less light, so
        // a change of the mean log amplitude where the run bends is evidence of the bend
        // (its t^2 added to the geometric gain), which the range noise alone may hide.
        std::vector<double> la_sum(1, 0.0), la_sq(1, 0.0);
        if (options_.bend_amplitude_evidence)
          for (int k = a; k <= b; ++k) {
            const double l = std::log(std::max(1.0f, det.peaks[k].amplitude));
            la_sum.push_back(la_sum.back() + l);
            la_sq.push_back(la_sq.back() + l * l);
          }
        auto amplitude_t2 = [&](int m) {
          if (!options_.bend_amplitude_evidence) return 0.0;
          const double nl = m - a + 1, nr = b - m, n = nl + nr;
          const double sl = la_sum[m - a + 1], sr = la_sum[b - a + 1] - sl;
          const double ql = la_sq[m - a + 1], qr = la_sq[b - a + 1] - ql;
          const double ss = (ql - sl * sl / nl) + (qr - sr * sr / nr);
          const double pooled = std::max(ss / std::max(n - 2.0, 1.0), 1e-6);
          const double d = sl / nl - sr / nr;
          return nl * nr / n * d * d / pooled;
        };
        int best = -1;
        double best_gain = 0.0;
        for (int m = a + min_piece - 1; m <= b - min_piece; ++m) {
          const auto l = sse(a, m), r = sse(m + 1, b);
          double dang = std::abs(l.second - r.second);
          dang = std::min(dang, 3.14159265358979323846 - dang);
          const double gain = (all - l.first - r.first) / std::max(var, 1e-12) + amplitude_t2(m);
          if (dang > options_.bend_min_rad && gain > best_gain) best_gain = gain, best = m;
        }
        if (best >= 0 && best_gain > options_.bend_chi2) {
          split(a, best, depth + 1);
          split(best + 1, b, depth + 1);
          return;
        }
      }
      pieces.push_back({a, b});
    };
    split(i, j, 0);
    for (const auto& [a, b] : pieces) {
      Segment s;
      s.first = a;
      s.last = b;
      s.u_left_px = det.peaks[a].u_px;
      s.u_right_px = det.peaks[b].u_px;
      // The width along the run's weighted line: the end points' range noise (along x,
      // several cm per sample on a noisy sensor) would lengthen the chord between them.
      {
        std::vector<Eigen::Vector2d> pts;
        std::vector<Eigen::Matrix2d> covs;
        for (int k = a; k <= b; ++k) {
          pts.push_back(det.points_V[k]);
          covs.push_back(camera_.PointCovariance({det.peaks[k].u_px, det.peaks[k].v_px}, 0.0, row_sigma(k)));
        }
        const FrontLine fl = FitFrontLine(pts, covs);
        const Eigen::Vector2d chord = det.points_V[b] - det.points_V[a];
        s.width_m = fl.valid ? std::abs(chord.dot(Eigen::Vector2d(fl.slope, 1.0).normalized())) : chord.norm();
      }
      double depth = 0.0;
      for (int k = a; k <= b; ++k) depth += det.points_V[k].x();
      s.depth_m = depth / (b - a + 1);
      // A run cut by the ROI's or the image's side has an unknown width and midpoint: it
      // cannot be matched to a block (it is neither a candidate nor counted as clutter).
      s.truncated = s.u_left_px < det.roi.col_min + 1.5 || s.u_right_px > det.roi.col_max - 1.5;
      s.candidate = !s.truncated && s.Samples() >= 3 && s.width_m >= options_.min_segment_m &&
                    s.width_m <= options_.max_segment_m;
      det.segments.push_back(s);
    }
    i = j + 1;
  }
  std::vector<int> cand;  // candidate segments, right (large u) to left
  for (int k = static_cast<int>(det.segments.size()) - 1; k >= 0; --k)
    if (det.segments[k].candidate) cand.push_back(k);
  if (cand.empty())
    return finish(ObservationStatus::kNoPalletInView,
                  "no block-sized stripe segment (" + std::to_string(det.segments.size()) + " segments)");

  // The weighted regression of the front over the candidate segments.
  {
    std::vector<Eigen::Vector2d> pts;
    std::vector<Eigen::Matrix2d> covs;
    for (int k : cand)
      for (int i = det.segments[k].first; i <= det.segments[k].last; ++i) {
        pts.push_back(det.points_V[i]);
        covs.push_back(camera_.PointCovariance({det.peaks[i].u_px, det.peaks[i].v_px}, 0.0, row_sigma(i)));
      }
    det.front = FitFrontLine(pts, covs);
  }

  // 7. Association hypotheses: order-preserving assignments, gated on widths, spacings,
  // coplanarity and parallelism.
  const int n_blocks = static_cast<int>(pallet_.front_blocks.size());
  // The row and edge std at the candidates' median optical depth stand for every
  // sample's and edge's in the likelihood's normalisation (the same for every
  // hypothesis of the frame).
  double frame_edge_sigma = noise_.edge_sigma_px;
  {
    std::vector<double> xc;
    for (int k : cand)
      for (int i = det.segments[k].first; i <= det.segments[k].last; ++i) xc.push_back(camera_.OpticalDepth(det.points_V[i]));
    if (!xc.empty()) {
      std::nth_element(xc.begin(), xc.begin() + xc.size() / 2, xc.end());
      frame_edge_sigma = noise_.EdgeSigmaPx(xc[xc.size() / 2]);
    }
  }
  const double edge_assoc_sigma = std::hypot(frame_edge_sigma, options_.edge_systematic_px);
  // An image edge is associated within this of its prediction: edge_gate_px, or 2.5 edge
  // stds where the edges are noisier than that (a gate narrower than the noise turns
  // found edges into missing ones, and makes every found edge count against its block).
  const double edge_gate = std::max(options_.edge_gate_px, 2.5 * frame_edge_sigma);
  auto midpoint = [&](const Segment& s) { return 0.5 * (det.points_V[s.first] + det.points_V[s.last]); };
  std::vector<Eigen::Matrix2d> sample_cov(det.peaks.size(), Eigen::Matrix2d::Identity());
  for (int k : cand)
    for (int i = det.segments[k].first; i <= det.segments[k].last; ++i)
      sample_cov[i] = camera_.PointCovariance({det.peaks[i].u_px, det.peaks[i].v_px}, 0.0, row_sigma(i));
  // Each candidate's own line over the middle half of its samples (clear of the bevels),
  // summarised at its centroid: depth x at lateral y with its variance, and the slope
  // dx/dy with its variance (uncorrelated there). The association compares these
  // summaries, not the samples: every hypothesis explains every segment's samples by a
  // line, so the per-sample terms are the same under all of them and cancel.
  struct SegmentLine {
    bool valid{false};
    double y{0.0}, x{0.0}, var_x{0.0}, slope{0.0}, var_slope{0.0};
  };
  std::vector<SegmentLine> seg_lines(det.segments.size());
  for (int k : cand) {
    const Segment& s = det.segments[k];
    const int trim = s.Samples() >= 8 ? s.Samples() / 4 : 0;
    std::vector<Eigen::Vector2d> pts;
    std::vector<Eigen::Matrix2d> covs;
    for (int i = s.first + trim; i <= s.last - trim; ++i) {
      pts.push_back(det.points_V[i]);
      covs.push_back(sample_cov[i]);
    }
    const FrontLine fl = FitFrontLine(pts, covs);
    if (!fl.valid || !(fl.covariance(1, 1) > 0.0)) continue;
    SegmentLine& l = seg_lines[k];
    const Eigen::Matrix2d& C = fl.covariance;
    l.valid = true;
    l.y = -C(0, 1) / C(1, 1);
    l.x = fl.distance_m + fl.slope * l.y;
    l.var_x = std::max(C(0, 0) - C(0, 1) * C(0, 1) / C(1, 1), 1e-12);
    l.slope = fl.slope;
    l.var_slope = C(1, 1);
  }
  // What an unassigned segment's width, place and direction are under the clutter
  // alternative: uniform over the candidate widths, the ROI's lateral and depth spans
  // at the segments' depth, and the directions.
  double lateral_span_m = 1.0, depth_span_m = 1.0;
  {
    double depth = 0.0;
    for (int k : cand) depth += det.segments[k].depth_m;
    depth /= static_cast<double>(cand.size());
    lateral_span_m = std::max(0.1, (det.roi.col_max - det.roi.col_min + 1) * depth / cp.focal_px);
    const auto near = camera_.Triangulate({cp.cx_px, static_cast<double>(det.roi.row_max)});
    const auto far = camera_.Triangulate({cp.cx_px, static_cast<double>(det.roi.row_min)});
    if (near && far) depth_span_m = std::max(0.1, std::abs(far->x() - near->x()));
  }
  const double log_width_clutter = -std::log(options_.max_segment_m - options_.min_segment_m);
  const double log_place_clutter = -std::log(lateral_span_m) - std::log(depth_span_m) - std::log(std::numbers::pi);
  auto log_normal = [](double r, double sigma) { return -0.5 * r * r / (sigma * sigma) - std::log(sigma) - 0.5 * kLog2Pi; };
  // A band of the image over plane point p_V, from h_lo to h_hi above the laser plane,
  // about the column u_stripe has at the stripe (moved by the image's drift of a vertical
  // edge between the stripe and the band): whether a vertical edge shows there, scored
  // as the log-ratio of its rate under the reading (`rate`: block or load) to its rate
  // `rc` above clutter; 0 when the band is outside the image. Three outcomes where
  // near_half is less than the window's half: an edge within near_half columns (rates
  // `near`), one only further out (`far`), none.
  struct EdgeRates {
    double near, far;
  };
  auto band_evidence = [&](const Eigen::Vector2d& p_V, double u_stripe, double h_lo, double h_hi, EdgeRates rate,
                           EdgeRates rc, int near_half, bool far_is_near = false) {
    if (!p_V.allFinite()) return 0.0;
    const auto top = camera_.ProjectAbovePlane(p_V, h_hi), bottom = camera_.ProjectAbovePlane(p_V, h_lo);
    const auto mid = camera_.ProjectAbovePlane(p_V, 0.5 * (h_lo + h_hi)), at = camera_.Project(p_V);
    if (!top || !bottom || !mid || !at) return 0.0;
    const int half = options_.band_edge_half_window_px;
    double near = 0.0;
    const double strength =
        BandEdgeStrength(bgr, u_stripe + mid->x() - at->x(), top->y(), bottom->y(), half, near_half, &near);
    if (!std::isfinite(strength)) return 0.0;
    if (strength < options_.band_edge_min) return std::log((1.0 - rate.near - rate.far) / (1.0 - rc.near - rc.far));
    if (near_half >= half || far_is_near || (std::isfinite(near) && near >= options_.band_edge_min))
      return std::log(rate.near / rc.near);
    return std::log(rate.far / rc.far);
  };
  // The deck's front board (block top to deck top) and the floor band at a side.
  const double board_lo = pallet_.block_height_m - cp.laser_height_m;
  const double board_hi = board_lo + pallet_.deck_thickness_m;
  const double floor_lo = options_.floor_band_bottom_m - cp.laser_height_m;
  const double floor_hi = options_.floor_band_top_m - cp.laser_height_m;
  // The deck's board: an edge at the side's own column, or only beyond it (a neighbour's
  // side: a load beside a block), or none.
  const int deck_near = std::min(options_.deck_near_half_window_px, options_.band_edge_half_window_px);
  const EdgeRates deck_block{options_.deck_edge_rate_block, deck_near < options_.band_edge_half_window_px
                                                                ? options_.deck_far_edge_rate_block
                                                                : 0.0};
  const EdgeRates deck_load{options_.deck_edge_rate_load, deck_near < options_.band_edge_half_window_px
                                                              ? options_.deck_far_edge_rate_load
                                                              : 0.0};
  const EdgeRates deck_block_covered{options_.deck_edge_rate_block_covered,
                                     deck_near < options_.band_edge_half_window_px
                                         ? options_.deck_far_edge_rate_block_covered
                                         : 0.0};
  const EdgeRates deck_load_covered{options_.deck_edge_rate_load_covered, deck_load.far};
  const EdgeRates deck_clutter{options_.deck_edge_rate_clutter, deck_near < options_.band_edge_half_window_px
                                                                    ? options_.deck_far_edge_rate_clutter
                                                                    : 0.0};
  // Whether segment k's surface runs on past its end (0 left, 1 right): the stripe in
  // one of the next two columns within range_jump_m of the end's depth (a segment split
  // by a change of brightness, not at a surface's side). An edge beyond such an end may
  // be the surface's own side, and is read as one.
  auto runs_on = [&](int k, int end) {
    const Segment& sk = det.segments[k];
    const int i = end == 0 ? sk.first : sk.last, step = end == 0 ? -1 : 1;
    for (int n = 1; n <= 2; ++n) {
      const int j = i + n * step;
      if (j < 0 || j >= static_cast<int>(det.peaks.size())) break;
      if (std::abs(det.peaks[static_cast<std::size_t>(j)].u_px - det.peaks[static_cast<std::size_t>(i)].u_px) > 2.5)
        break;
      const Eigen::Vector2d& q = det.points_V[static_cast<std::size_t>(j)];
      if (q.allFinite() && std::abs(q.x() - det.points_V[static_cast<std::size_t>(i)].x()) < options_.range_jump_m)
        return true;
    }
    return false;
  };
  // Whether the rows just above segment k's stripe are another surface's, which ends
  // there (PerceptionOptions::above_stripe_covered_fraction; filled below).
  auto covered_above = [&](int k) {
    const double c = det.surface_ends_above[static_cast<std::size_t>(k)];
    return std::isfinite(c) && c >= options_.above_stripe_covered_fraction;
  };
  // Whether a background boundary runs along segment k's stripe centre, so that which
  // surface the stripe lies on is not known (PerceptionOptions::boundary_at_centre_px).
  auto boundary_at_centre = [&](int k) {
    const double c = det.boundary_at_centre[static_cast<std::size_t>(k)];
    return std::isfinite(c) && c >= options_.above_stripe_covered_fraction;
  };
  // Not read at segment k's sides where something hangs over the board above it; read
  // with the covered rates where it hangs just above the stripe (or at its centre, for a
  // block: a load ending there hangs over the board).
  auto deck_evidence = [&](int k, int end, const Eigen::Vector2d& p_V, double u, bool as_block) {
    const bool covered = covered_above(k) || (as_block && boundary_at_centre(k));
    const EdgeRates& rate = as_block ? (covered ? deck_block_covered : deck_block)
                                     : (covered ? deck_load_covered : deck_load);
    const double cover = det.board_cover_edge[static_cast<std::size_t>(k)];
    if (!options_.deck_band_evidence || (std::isfinite(cover) && cover >= options_.above_stripe_edge_min)) return 0.0;
    return band_evidence(p_V, u, board_lo, board_hi, rate, deck_clutter, deck_near,
                         options_.deck_far_own_where_surface_runs_on && runs_on(k, end));
  };
  auto floor_evidence = [&](const Eigen::Vector2d& p_V, double u, double rate) {
    return options_.floor_band_evidence
               ? band_evidence(p_V, u, floor_lo, floor_hi, {rate, 0.0}, {options_.floor_edge_rate_clutter, 0.0},
                               options_.band_edge_half_window_px)
               : 0.0;
  };
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  // Per candidate segment, the fraction of its middle half's samples on a surface that
  // ends just below the stripe (PerceptionOptions::below_stripe_window_fraction), and
  // the fraction under another surface's end just above it (above_stripe_covered_fraction).
  det.below_stripe_edge.assign(det.segments.size(), kNaN);
  det.surface_ends_below.assign(det.segments.size(), kNaN);
  det.surface_ends_above.assign(det.segments.size(), kNaN);
  det.boundary_at_centre.assign(det.segments.size(), kNaN);
  for (int k : cand) {
    const Segment& sk = det.segments[k];
    const int trim = sk.Samples() >= 8 ? sk.Samples() / 4 : 0;
    int below = 0, above = 0, centre = 0, n = 0;
    for (int i = sk.first + trim; i <= sk.last - trim; ++i, ++n) {
      const StripePeak& pk = det.peaks[static_cast<std::size_t>(i)];
      // false when NaN
      const bool at_centre = pk.background_edge_px >= 0.0 && pk.background_edge_px < options_.boundary_at_centre_px;
      centre += at_centre;
      below += pk.surface_edge > 0 && !at_centre;
      above += pk.surface_edge < 0 || (options_.covered_by_background_edge && pk.background_edge_px < 0.0);
    }
    if (n == 0) continue;
    if (options_.below_stripe_evidence) det.surface_ends_below[static_cast<std::size_t>(k)] = static_cast<double>(below) / n;
    det.surface_ends_above[static_cast<std::size_t>(k)] = static_cast<double>(above) / n;
    det.boundary_at_centre[static_cast<std::size_t>(k)] = static_cast<double>(centre) / n;
  }
  // Per candidate segment, its appearance (PerceptionOptions::appearance_evidence).
  struct Appearance {
    double reflectance{kNaN}, reflectance_sigma{kNaN};  // log(ridge height x range)
    double log_bg{kNaN}, log_rg{kNaN};                  // the face's ambient colour
  };
  std::vector<Appearance> appearance(det.segments.size());
  if (options_.appearance_evidence) {
    const double face_top = pallet_.block_height_m - cp.laser_height_m - 0.002;
    const int stripe_clear_px = options_.colour_stripe_clearance_px;
    const Eigen::Vector2d unit_V(cp.mount_x_m, cp.mount_y_m);
    auto red = [&](int u, int v) { return static_cast<double>(bgr.ptr<std::uint8_t>(v)[3 * u + 2]); };
    auto median = [](std::vector<double>* v) {
      std::nth_element(v->begin(), v->begin() + static_cast<std::ptrdiff_t>(v->size() / 2), v->end());
      return (*v)[v->size() / 2];
    };
    const int gap = options_.peaks.ridge_gap_px;
    for (int k : cand) {
      const Segment& sk = det.segments[k];
      // the rows above the stripe are the covering surface's
      const bool covered = options_.covered_appearance_below && covered_above(k);
      std::vector<double> refl, bg, rg;
      for (int i = sk.first; i <= sk.last; ++i) {
        const StripePeak& pk = det.peaks[static_cast<std::size_t>(i)];
        const Eigen::Vector2d& q = det.points_V[static_cast<std::size_t>(i)];
        if (!q.allFinite()) continue;
        const int u = static_cast<int>(std::lround(pk.u_px)), v = static_cast<int>(std::lround(pk.v_px));
        if (u < 0 || u >= bgr.cols || v - gap < 0 || v + gap >= bgr.rows) continue;
        const double f = red(u, v);
        if (!pk.saturated && f < 250.0) {
          const double ridge = f - (covered ? red(u, v + gap) : std::max(red(u, v - gap), red(u, v + gap)));
          if (ridge > 1.0) refl.push_back(std::log(ridge * (q - unit_V).norm()));
        }
        const auto top = camera_.ProjectAbovePlane(q, face_top);
        if (!top || covered) continue;
        for (int row = std::max(0, static_cast<int>(std::lround(top->y()))); row <= v - stripe_clear_px; ++row) {
          const auto* px = bgr.ptr<std::uint8_t>(row) + 3 * u;
          if (px[1] < 8) continue;
          bg.push_back(std::log((px[0] + 0.5) / (px[1] + 0.5)));
          rg.push_back(std::log((px[2] + 0.5) / (px[1] + 0.5)));
        }
      }
      Appearance& a = appearance[static_cast<std::size_t>(k)];
      if (refl.size() >= 5) {
        a.reflectance = median(&refl);
        double ss = 0.0;
        for (double x : refl) ss += (x - a.reflectance) * (x - a.reflectance);
        // the samples' scatter (speckle), correlated over neighbouring columns: about
        // two columns per independent sample; plus the floor
        const double sample_sd = std::sqrt(ss / static_cast<double>(refl.size() - 1));
        a.reflectance_sigma = std::hypot(options_.reflectance_sigma, sample_sd * std::sqrt(2.0 / refl.size()));
      }
      if (bg.size() >= 5) {
        a.log_bg = median(&bg);
        a.log_rg = median(&rg);
      }
    }
  }
  // Per candidate segment, the strongest horizontal edge of the face in a band of rows
  // above or below its stripe, in G + B (the below- and above-stripe evidence).
  {
    auto intensity = [&](int u, double v) {  // G + B, linear between rows
      const int r = static_cast<int>(std::floor(v));
      const double t = v - r;
      const auto* a = bgr.ptr<std::uint8_t>(r) + 3 * u;
      const auto* b = bgr.ptr<std::uint8_t>(r + 1) + 3 * u;
      return (1.0 - t) * (a[0] + a[1]) + t * (b[0] + b[1]);
    };
    // The band at each sample of the segment's middle half runs from the stripe's row,
    // `clearance` rows towards the band, to the row of `height` (above the laser plane)
    // at the sample's point, following the image's drift of a vertical line; resampled
    // to the median row count of the columns. NaN where fewer than
    // below_stripe_min_rows rows or three columns are read.
    auto band_edge = [&](const Segment& sk, double height, bool below) {
      const int trim = sk.Samples() >= 8 ? sk.Samples() / 4 : 0;
      struct Column {
        double u_top, u_bottom, v_top, v_bottom;
      };
      std::vector<Column> cols;
      std::vector<double> rows;
      const double clearance = options_.below_stripe_clearance_px;
      for (int i = sk.first + trim; i <= sk.last - trim; ++i) {
        const Eigen::Vector2d& q = det.points_V[static_cast<std::size_t>(i)];
        if (!q.allFinite()) continue;
        const auto end = camera_.ProjectAbovePlane(q, height);
        const auto at = camera_.Project(q);
        if (!end || !at) continue;
        const StripePeak& pk = det.peaks[static_cast<std::size_t>(i)];
        const double u_end = pk.u_px + end->x() - at->x();
        const Column c = below ? Column{pk.u_px, u_end, pk.v_px + clearance, end->y()}
                               : Column{u_end, pk.u_px, end->y(), pk.v_px - clearance};
        if (!(c.v_bottom > c.v_top) || c.v_top < 0.0 || c.v_bottom > bgr.rows - 2.0 ||
            std::min(c.u_top, c.u_bottom) < 0.0 || std::max(c.u_top, c.u_bottom) > bgr.cols - 1.0)
          continue;
        cols.push_back(c);
      }
      if (options_.band_glint_margin_px >= 0) {
        // A glint (green and blue clipped, which the red laser alone never clips) and
        // the columns within the margin of it are left out: its flanks are no edge.
        auto glinted = [&](const Column& c) {
          for (int v = static_cast<int>(std::floor(c.v_top)); v <= static_cast<int>(std::ceil(c.v_bottom)); ++v) {
            const double t = (v - c.v_top) / (c.v_bottom - c.v_top);
            const int u = static_cast<int>(std::lround(c.u_top + std::clamp(t, 0.0, 1.0) * (c.u_bottom - c.u_top)));
            const auto* px = bgr.ptr<std::uint8_t>(v) + 3 * u;
            if (px[0] >= 250 && px[1] >= 250) return true;
          }
          return false;
        };
        std::vector<double> glints;
        for (const Column& c : cols)
          if (glinted(c)) glints.push_back(0.5 * (c.u_top + c.u_bottom));
        if (!glints.empty()) {
          const double margin = options_.band_glint_margin_px;
          std::erase_if(cols, [&](const Column& c) {
            const double u = 0.5 * (c.u_top + c.u_bottom);
            return std::any_of(glints.begin(), glints.end(), [&](double g) { return std::abs(u - g) <= margin; });
          });
        }
      }
      for (const Column& c : cols) rows.push_back(c.v_bottom - c.v_top);
      if (cols.size() < 3) return kNaN;
      std::nth_element(rows.begin(), rows.begin() + static_cast<std::ptrdiff_t>(rows.size() / 2), rows.end());
      const int n = static_cast<int>(std::lround(rows[rows.size() / 2]));
      if (n < options_.below_stripe_min_rows) return kNaN;
      std::vector<double> profile(static_cast<std::size_t>(n + 1), 0.0);
      for (const Column& c : cols)
        for (int r = 0; r <= n; ++r) {
          const double t = static_cast<double>(r) / n;
          const int u = static_cast<int>(std::lround(c.u_top + t * (c.u_bottom - c.u_top)));
          profile[static_cast<std::size_t>(r)] += intensity(u, c.v_top + t * (c.v_bottom - c.v_top));
        }
      double strongest = 0.0;
      for (int r = 1; r < n; ++r)
        strongest = std::max(strongest, std::abs(profile[static_cast<std::size_t>(r + 1)] -
                                                 profile[static_cast<std::size_t>(r - 1)]) /
                                            (2.0 * static_cast<double>(cols.size())));
      return strongest;
    };
    if (options_.below_stripe_evidence)
      for (int k : cand)
        det.below_stripe_edge[static_cast<std::size_t>(k)] =
            band_edge(det.segments[k], options_.floor_band_top_m - cp.laser_height_m, true);
    det.above_stripe_edge.assign(det.segments.size(), kNaN);
    if (options_.above_stripe_evidence)
      for (int k : cand)
        det.above_stripe_edge[static_cast<std::size_t>(k)] = band_edge(
            det.segments[k], pallet_.block_height_m + pallet_.deck_thickness_m + options_.above_stripe_margin_m -
                                 cp.laser_height_m,
            false);
    det.board_cover_edge.assign(det.segments.size(), kNaN);
    if (options_.deck_band_evidence && options_.board_seen_check)
      for (int k : cand)
        det.board_cover_edge[static_cast<std::size_t>(k)] = band_edge(
            det.segments[k], pallet_.block_height_m + pallet_.deck_thickness_m - options_.board_cover_margin_m -
                                 cp.laser_height_m,
            false);
  }
  // Per candidate segment, the evidence of both its ends for its being a load.
  // The floor band's part is kept apart too: an occluder's end that lies where the block
  // it hides has a side shows that side below the load's bottom, as a block's (below).
  std::vector<double> load_band_evidence(det.segments.size(), 0.0);
  std::vector<std::array<double, 2>> load_floor_evidence(det.segments.size(), {0.0, 0.0});
  for (int k : cand) {
    const Segment& sk = det.segments[k];
    int end = 0;
    for (const auto& [i, u] : {std::pair{sk.first, sk.u_left_px}, std::pair{sk.last, sk.u_right_px}}) {
      load_floor_evidence[k][end++] = floor_evidence(det.points_V[i], u, options_.floor_edge_rate_load);
      load_band_evidence[k] += deck_evidence(k, end - 1, det.points_V[i], u, false) +
                               load_floor_evidence[k][end - 1];
    }
  }
  // Per candidate segment, the background step across its stripe
  // (PerceptionOptions::background_step_exclusion).
  det.background_step.assign(det.segments.size(), kNaN);
  if (options_.background_step_exclusion) {
    const int gap = options_.background_step_gap_px, rows = options_.background_step_rows;
    for (int k : cand) {
      const Segment& sk = det.segments[k];
      std::vector<double> steps;
      for (int i = sk.first; i <= sk.last; ++i) {
        const StripePeak& pk = det.peaks[static_cast<std::size_t>(i)];
        const int u = static_cast<int>(std::lround(pk.u_px)), v = static_cast<int>(std::lround(pk.v_px));
        if (u < 0 || u >= bgr.cols || v - gap - rows + 1 < 0 || v + gap + rows - 1 >= bgr.rows) continue;
        double above = 0.0, below = 0.0;
        for (int r = 0; r < rows; ++r) {
          const auto* a = bgr.ptr<std::uint8_t>(v - gap - r) + 3 * u;
          const auto* b = bgr.ptr<std::uint8_t>(v + gap + r) + 3 * u;
          above += a[0] + a[1];
          below += b[0] + b[1];
        }
        steps.push_back(std::abs(above - below) / rows);
      }
      if (steps.size() < 3) continue;
      std::nth_element(steps.begin(), steps.begin() + static_cast<std::ptrdiff_t>(steps.size() / 2), steps.end());
      det.background_step[static_cast<std::size_t>(k)] = steps[steps.size() / 2];
    }
  }
  // rate, centre_rate: of an edge found below the stripe, of a boundary just below its
  // centre (and none found), for what segment k is read as.
  auto below_evidence = [&](int k, double rate, double centre_rate) {
    const double s = det.below_stripe_edge[static_cast<std::size_t>(k)];
    const double f = det.surface_ends_below[static_cast<std::size_t>(k)];
    const bool in_window = options_.below_stripe_window_fraction > 0.0 && std::isfinite(f) &&
                           f >= options_.below_stripe_window_fraction;
    const bool centre = options_.below_stripe_evidence && boundary_at_centre(k);
    if (!std::isfinite(s) && !in_window && !centre) return 0.0;
    // the third outcome only where it is read
    const bool three = options_.boundary_at_centre_px > 0.0;
    const double rc = options_.below_edge_rate_clutter, cc = three ? options_.centre_boundary_rate_clutter : 0.0;
    const double cr = three ? centre_rate : 0.0;
    if (in_window || s >= options_.below_stripe_edge_min) return std::log(rate / rc);
    if (centre) return std::log(cr / cc);
    return std::log((1.0 - rate - cr) / (1.0 - rc - cc));
  };
  auto above_evidence = [&](int k, double rate) {
    const double s = det.above_stripe_edge[static_cast<std::size_t>(k)];
    if (!std::isfinite(s)) return 0.0;
    if (covered_above(k)) return 0.0;
    if (boundary_at_centre(k)) return 0.0;
    const double rc = options_.above_edge_rate_clutter;
    return s >= options_.above_stripe_edge_min ? std::log(rate / rc) : std::log((1.0 - rate) / (1.0 - rc));
  };
  for (int k : cand)
    load_band_evidence[static_cast<std::size_t>(k)] +=
        below_evidence(k, options_.below_edge_rate_load, options_.centre_boundary_rate_load) +
        above_evidence(k, options_.above_edge_rate_load);
  // The appearance evidence of a hypothesis's assigned segments: per feature, the
  // segments' medoid (the one nearest all others) is the pallet's reference, and each
  // other segment's difference from it is scored, k - 1 contrasts for k segments.
  auto appearance_evidence = [&](const std::vector<int>& seg_of_block) {
    if (!options_.appearance_evidence) return 0.0;
    // One feature (a vector) of the assigned segments that have it: the medoid is the
    // reference; each other's difference d, with per-component std s (the two
    // segments' in quadrature), is scored as (1 - eps) N(d; s) + eps N(d; s_c) against
    // N(d; s_c).
    auto feature = [&](auto value, double eps, double clutter_sigma) {
      std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> v;  // value, std (unused components 0)
      for (int k : seg_of_block) {
        if (k < 0) continue;
        const auto x = value(appearance[static_cast<std::size_t>(k)]);
        if (x.first.allFinite()) v.push_back(x);
      }
      if (v.size() < 2) return 0.0;
      std::size_t ref = 0;
      double best = std::numeric_limits<double>::infinity();
      for (std::size_t i = 0; i < v.size(); ++i) {
        double d = 0.0;
        for (const auto& w : v) d += (w.first - v[i].first).norm();
        if (d < best) best = d, ref = i;
      }
      double sum = 0.0;
      for (std::size_t i = 0; i < v.size(); ++i) {
        if (i == ref) continue;
        double lb = std::log1p(-eps), lc = 0.0;
        for (int m = 0; m < 2; ++m) {
          if (!(v[i].second[m] > 0.0)) continue;
          const double r = v[i].first[m] - v[ref].first[m];
          lb += log_normal(r, std::hypot(v[i].second[m], v[ref].second[m]));
          lc += log_normal(r, clutter_sigma);
        }
        const double lo = std::log(eps) + lc;
        sum += std::max(lb, lo) + std::log1p(std::exp(-std::abs(lb - lo))) - lc;
      }
      return sum;
    };
    const double cs = options_.colour_sigma;
    return feature(
               [](const Appearance& a) {
                 return std::pair{Eigen::Vector2d(a.reflectance, 0.0), Eigen::Vector2d(a.reflectance_sigma, 0.0)};
               },
               options_.reflectance_outlier_rate, options_.reflectance_clutter_sigma) +
           feature([&](const Appearance& a) { return std::pair{Eigen::Vector2d(a.log_bg, a.log_rg), Eigen::Vector2d(cs, cs)}; },
                   options_.colour_outlier_rate, options_.colour_clutter_sigma);
  };
  // The assigned segments' lines (each one's offset at its centroid and slope, with
  // their variances plus half the systematic terms each) about one common front line
  // x = a + b y: the log-density of the others given the first (flat prior on a, b),
  // false when a segment's standardised residual is beyond the gate. Jointly, so that a
  // third block is held to the direction that the outer two fix over their whole
  // spacing, not to what its neighbour's short line allows.
  auto coplanar = [&](const std::vector<int>& seg_of_block, double& geometry, std::optional<Eigen::Vector2d>& ab_out) {
    std::vector<const SegmentLine*> ls;
    for (int k : seg_of_block)
      if (k >= 0) ls.push_back(&seg_lines[k]);
    const int n = static_cast<int>(ls.size());
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(2 * n, 2);
    Eigen::VectorXd z(2 * n), w(2 * n);
    double log_det_obs = 0.0;
    for (int i = 0; i < n; ++i) {
      const SegmentLine& l = *ls[i];
      H(2 * i, 0) = 1.0, H(2 * i, 1) = l.y, H(2 * i + 1, 1) = 1.0;
      z(2 * i) = l.x, z(2 * i + 1) = l.slope;
      const double ps = options_.parallel_sigma_rad * (1.0 + l.slope * l.slope);  // in slope
      w(2 * i) = l.var_x + 0.5 * options_.coplanar_sigma_m * options_.coplanar_sigma_m;
      w(2 * i + 1) = l.var_slope + 0.5 * ps * ps;
      log_det_obs += std::log(2.0 * std::numbers::pi * w(2 * i)) + std::log(2.0 * std::numbers::pi * w(2 * i + 1));
      if (i > 0) geometry += std::log(1.0 + l.slope * l.slope);  // slope -> angle density
    }
    const Eigen::MatrixXd Wi = w.cwiseInverse().asDiagonal();
    const Eigen::Matrix2d info = H.transpose() * Wi * H;
    const Eigen::Matrix2d P = info.inverse();
    const Eigen::Vector2d ab = P * (H.transpose() * Wi * z);
    const Eigen::VectorXd r = z - H * ab;
    const Eigen::MatrixXd Sr = Eigen::MatrixXd(w.asDiagonal()) - H * P * H.transpose();
    for (int i = 0; i < 2 * n; ++i)
      if (Sr(i, i) > 0.0 && std::abs(r(i)) > options_.gate_sigmas * std::sqrt(Sr(i, i))) return false;
    const double chi2 = r.dot(Wi * r);
    geometry += -0.5 * chi2 - 0.5 * log_det_obs + 0.5 * std::log(std::pow(2.0 * std::numbers::pi, 2) * P.determinant());
    ab_out = ab;
    return true;
  };
  std::vector<Assignment> assignments;
  std::vector<int> current(n_blocks, -1);
  std::function<void(int, int)> enumerate = [&](int block, int next_cand) {
    if (block == n_blocks) {
      Assignment a;
      a.segment_of_block = current;
      int assigned = 0, prev = -1;
      for (int j = 0; j < n_blocks; ++j) {
        if (current[j] < 0) continue;
        ++assigned;
        const Segment& s = det.segments[current[j]];
        // A segment spans the flat face, with or without its bevels: a flat density over
        // that range with Gaussian shoulders, against the clutter's uniform width.
        const Block& bj = pallet_.front_blocks[j];
        const double lo = bj.width_m - 2.0 * bj.bevel_m, hi = bj.width_m;
        // The width's std: the block's own variation, and the ends' pixel footprint.
        // The pallet's wear moves the width and each bevel by its std: the full width by
        // one, the flat face by three in quadrature.
        const double sw = std::hypot(options_.width_sigma_m, options_.width_sigma_px * s.depth_m / cp.focal_px);
        const double wear = options_.width_wear_sigma_m < 0.0 ? pallet_.wear_sigma_m : options_.width_wear_sigma_m;
        const double s_lo = std::sqrt(sw * sw + 3.0 * wear * wear), s_hi = std::hypot(sw, wear);
        const double rw = s.width_m < lo ? (s.width_m - lo) / s_lo : (s.width_m > hi ? (s.width_m - hi) / s_hi : 0.0);
        if (std::abs(rw) > options_.gate_sigmas) return;
        a.geometry += -0.5 * rw * rw -
                      std::log(hi - lo + 0.5 * std::sqrt(2.0 * std::numbers::pi) * (s_lo + s_hi)) - log_width_clutter;
        if (prev >= 0) {
          // Placed as a block beside its neighbour instead of anywhere: the spacing of the
          // midpoints (the offsets and directions are scored jointly below).
          const Segment& sp = det.segments[current[prev]];
          if (!seg_lines[current[j]].valid || !seg_lines[current[prev]].valid) return;
          const double d = (midpoint(s) - midpoint(sp)).norm();
          const double rs = d - std::abs(bj.center_y_m - pallet_.front_blocks[prev].center_y_m);
          if (std::abs(rs) > options_.gate_sigmas * options_.spacing_sigma_m) return;
          a.geometry += log_normal(rs, options_.spacing_sigma_m) - log_place_clutter;
        }
        prev = j;
      }
      if (assigned == 0) return;
      if (assigned >= 2 && !coplanar(current, a.geometry, a.front_ab)) return;
      a.prescore = a.geometry + (n_blocks - assigned) * options_.log_hidden;
      assignments.push_back(a);
      return;
    }
    current[block] = -1;
    enumerate(block + 1, next_cand);
    for (int c = next_cand; c < static_cast<int>(cand.size()); ++c) {
      current[block] = cand[c];
      enumerate(block + 1, c + 1);
    }
    current[block] = -1;
  };
  enumerate(0, 0);
  if (assignments.empty())
    return finish(ObservationStatus::kNoPalletInView,
                  "no assignment of the " + std::to_string(cand.size()) +
                      " block-sized segments fits the pallet's block widths and spacing");
  std::sort(assignments.begin(), assignments.end(),
            [](const Assignment& a, const Assignment& b) { return a.prescore > b.prescore; });
  // The plausible ones: within plausible_nats of the best (a block worth of samples
  // left unexplained costs hundreds of nats, so those drop out when the blocks fit).
  const double best_prescore = assignments.front().prescore;
  assignments.erase(
      std::remove_if(assignments.begin(), assignments.end(),
                     [&](const Assignment& a) { return a.prescore < best_prescore - options_.plausible_nats; }),
      assignments.end());
  if (static_cast<int>(assignments.size()) > options_.max_hypotheses) assignments.resize(options_.max_hypotheses);

  // 8. A fit per hypothesis.
  // An edge's predicted column with a fit's sizes, or the nominal ones (fit null).
  auto edge_u_pred = [&](const Pose2& X, const EdgeFeature& e, const FrontFitResult* fit, EdgeKind kind) {
    const Block& b = pallet_.front_blocks[e.block];
    const bool sized = fit != nullptr && fit->block_widths_m.size() == static_cast<std::size_t>(n_blocks) &&
                       fit->block_bevels_m.size() == static_cast<std::size_t>(n_blocks);
    const double w = sized ? fit->block_widths_m[e.block] : b.width_m;
    const double bev = sized ? fit->block_bevels_m[e.block][e.side] : b.bevel_m;
    const auto uv = camera_.Project(X.TransformPoint(EdgePoint_P(b, w, bev, e.side, kind)));
    return uv ? uv->x() : nan;
  };
  // How far a worn block's flat face end can lie inside its nominal one: 2.5 stds of
  // half the width's and the bevel's deviations.
  const double wear_trim_m = 2.5 * pallet_.wear_sigma_m * std::sqrt(1.25);
  auto stepped = [&](int k) {
    const double s = det.background_step[static_cast<std::size_t>(k)];
    return std::isfinite(s) && s >= options_.background_step_min;
  };
  auto flat_samples = [&](const std::vector<int>& seg_of_block, const Pose2* X) {
    std::vector<StripeSample> out;
    // A stripe under a background step carries its shared row error; with
    // stepped_stripe_left_out it is left out instead when another block's is clean.
    const bool any_clean = options_.stepped_stripe_left_out &&
                           std::any_of(seg_of_block.begin(), seg_of_block.end(),
                                       [&](int k) { return k >= 0 && !stepped(k); });
    for (int j = 0; j < n_blocks; ++j) {
      const int k = seg_of_block[j];
      if (k < 0 || (any_clean && stepped(k))) continue;
      const Segment& s = det.segments[k];
      const Block& b = pallet_.front_blocks[j];
      double u_min = -1e9, u_max = 1e9;
      if (X) {  // the flat face's columns under the pose, less a pixel at each end
        const double half = b.FlatHalfWidth() - wear_trim_m;
        const auto ur = camera_.Project(X->TransformPoint({0.0, b.center_y_m - half}));
        const auto ul = camera_.Project(X->TransformPoint({0.0, b.center_y_m + half}));
        if (ur && ul) u_min = std::min(ur->x(), ul->x()) + 1.0, u_max = std::max(ur->x(), ul->x()) - 1.0;
      } else {  // trim the bevels and a pixel from the segment's ends
        const double xc = camera_.OpticalDepth(midpoint(s));
        const double trim = (b.bevel_m + wear_trim_m + 0.002) * cp.focal_px / xc + 1.0;
        u_min = s.u_left_px + trim;
        u_max = s.u_right_px - trim;
      }
      const bool shared = stepped(k);
      for (int i = s.first; i <= s.last; ++i)
        if (det.peaks[i].u_px >= u_min && det.peaks[i].u_px <= u_max)
          out.push_back({det.peaks[i].u_px, det.peaks[i].v_px, j, shared ? options_.stepped_row_sigma_px : 0.0,
                         shared ? options_.stepped_tilt_sigma_px : 0.0});
    }
    return out;
  };
  auto side_edges = [](const std::vector<EdgeFeature>& edges, int block, int side) {
    return static_cast<int>(std::count_if(edges.begin(), edges.end(),
                                          [&](const EdgeFeature& e) { return e.block == block && e.side == side; }));
  };
  auto log_likelihood = [&](const Candidate& c, LikelihoodTerms* terms = nullptr) {
    LikelihoodTerms t;
    // Relative to every candidate segment being clutter: the association's geometry,
    // and each edge the fit used at its residual under the fitted pose against lying
    // anywhere in its gate. The residual's std here adds a systematic part to the edge
    // noise: edges of blocks far apart disagree with one rigid pose by a few tenths of a
    // pixel, which would otherwise count against every block a hypothesis adds.
    t.geometry = c.geometry;
    t.size_prior = c.fit.log_size_prior;
    for (const EdgeFeature& e : c.edges) {
      if (e.sigma_px > 0.0) continue;  // stripe ends: the segments' widths already score them
      const double r = e.u_px - edge_u_pred(c.fit.X_VP, e, &c.fit, e.kind);
      double sigma = edge_assoc_sigma, window = 2.0 * edge_gate;
      if (e.kind == EdgeKind::kEitherEnd) {
        // plus half the bevel's two ends' distance (either_end_nominal_spread)
        const FrontFitResult* sizes = options_.either_end_nominal_spread ? nullptr : &c.fit;
        const double half = 0.5 * std::abs(edge_u_pred(c.fit.X_VP, e, sizes, EdgeKind::kBevelOuter) -
                                           edge_u_pred(c.fit.X_VP, e, sizes, EdgeKind::kFlatEnd));
        sigma = std::hypot(sigma, half);
        window += 2.0 * half;  // it was searched for about both ends
      }
      t.edges += std::isfinite(r) && std::isfinite(sigma) ? log_normal(r, sigma) + std::log(window) : 0.0;
    }
    // An assigned block's side without any image edge where the hypothesis puts one.
    for (int j = 0; j < n_blocks; ++j)
      if (c.hypothesis.segment_of_block[j] >= 0)
        for (int side = 0; side < 2; ++side)
          if (side_edges(c.edges, j, side) == 0) t.missing_edges += options_.log_missing_edge;
    // The deck's board above each assigned block's inner sides (its outer sides at the
    // board's ends show the board's own end), and the floor band at every side. Read at
    // the assigned segment's end nearer to the side: where the side is if the segment is
    // the block, a load's side if it is a load.
    for (int j = 0; j < n_blocks; ++j) {
      if (c.hypothesis.segment_of_block[j] < 0) continue;
      const Block& b = pallet_.front_blocks[j];
      const Segment& sj = det.segments[c.hypothesis.segment_of_block[j]];
      for (int side = 0; side < 2; ++side) {
        const double y = b.center_y_m + (side == 0 ? -0.5 : 0.5) * b.width_m;
        const Eigen::Vector2d p_V = c.fit.X_VP.TransformPoint({0.0, y});
        const auto at = camera_.Project(p_V);
        if (!at) continue;
        const bool left = std::abs(sj.u_left_px - at->x()) < std::abs(sj.u_right_px - at->x());
        const double u_end = left ? sj.u_left_px : sj.u_right_px;
        if (std::abs(y) <= 0.5 * pallet_.width_m - 0.01)
          t.deck += deck_evidence(c.hypothesis.segment_of_block[j], left ? 0 : 1, p_V, u_end, true);
        t.floor += floor_evidence(p_V, u_end, options_.floor_edge_rate_block);
      }
      t.below += below_evidence(c.hypothesis.segment_of_block[j], options_.below_edge_rate_block,
                                options_.centre_boundary_rate_block);
      t.above += above_evidence(c.hypothesis.segment_of_block[j], options_.above_edge_rate_block);
    }
    t.appearance = appearance_evidence(c.hypothesis.segment_of_block);
    // The pose at which the unassigned blocks are scored: with a prior looser than the
    // fit's heading (a lone far block's heading std is 0.1-0.4 rad), the fit's and the
    // prior's information combined, so that the blocks left out sit where the pallet
    // most likely puts them (at the fit's own heading they miss the loads hiding them).
    // The observation's pose stays the fit's.
    Pose2 X_sc = c.fit.X_VP;
    Eigen::Matrix3d P_sc = c.fit.covariance;
    if (options_.score_unassigned_with_prior && prior && c.fit.covariance.allFinite() &&
        c.fit.covariance(2, 2) > prior->covariance(2, 2) && c.fit.covariance.determinant() > 0.0) {
      const Eigen::Matrix3d If = c.fit.covariance.inverse(), Ip = prior->covariance.inverse();
      Eigen::Vector3d xp = prior->mean;
      const Eigen::Vector3d xf = c.fit.X_VP.Vector();
      xp.z() = xf.z() + WrapAngle(xp.z() - xf.z());
      P_sc = (If + Ip).inverse();
      const Eigen::Vector3d x = P_sc * (If * xf + Ip * xp);
      X_sc = Pose2::FromVector(x);
    }
    const Pose2 X_PV = Inverse(X_sc);
    std::vector<bool> used_occluders(det.segments.size(), false);
    for (int j = 0; j < n_blocks; ++j) {
      if (c.hypothesis.segment_of_block[j] >= 0) continue;
      // A block left unassigned costs only if it would be in the image: log_occluded
      // when most of its columns see a surface nearer than its face (a load or an
      // object in front), log_hidden when not.
      const Block& b = pallet_.front_blocks[j];
      const auto ur = camera_.Project(X_sc.TransformPoint({0.0, b.center_y_m - 0.5 * b.width_m}));
      const auto ul = camera_.Project(X_sc.TransformPoint({0.0, b.center_y_m + 0.5 * b.width_m}));
      if (!(ur && ul && camera_.InImage(*ur) && camera_.InImage(*ul))) continue;
      const double u_lo = std::min(ur->x(), ul->x()), u_hi = std::max(ur->x(), ul->x());
      // Nearer by the jump threshold and by three stds of the face's predicted depth (a
      // pose from one block can put the others' faces centimetres off; their own
      // surfaces are then not occluders).
      const double face_x = X_sc.TransformPoint({0.0, b.center_y_m}).x();
      const Eigen::RowVector3d J(1.0, 0.0, -std::cos(X_sc.theta) * b.center_y_m);
      const double margin =
          options_.range_jump_m + 3.0 * std::sqrt(std::max(0.0, (J * P_sc * J.transpose())(0, 0)));
      // A block-sized segment this hypothesis leaves unassigned, over most of the block's
      // columns, at its face or in front of it (within occluder_depth_span_m) and
      // parallel to it: the load or object hiding it. Scored as that occluder (placed
      // uniformly over the depth span and the laterals at which it covers the block,
      // parallel as a block is) instead of as clutter placed anywhere; a flush load face
      // then no longer has only "it is the block" to explain it.
      double occluder = -std::numeric_limits<double>::infinity();
      int occluder_k = -1;
      for (int k : cand) {
        const SegmentLine& l = seg_lines[k];
        if (!l.valid || used_occluders[k] || k == c.not_occluder ||
            std::find(c.hypothesis.segment_of_block.begin(), c.hypothesis.segment_of_block.end(), k) !=
                c.hypothesis.segment_of_block.end())
          continue;
        const Segment& sk = det.segments[k];
        if (2.0 * (std::min(sk.u_right_px, u_hi) - std::max(sk.u_left_px, u_lo)) < u_hi - u_lo) continue;
        const Eigen::Vector2d p_P = X_PV.TransformPoint({l.x, l.y});
        const double sd = std::sqrt(l.var_x + (J * P_sc * J.transpose())(0, 0));
        if (p_P.x() > 3.0 * sd + options_.coplanar_sigma_m || p_P.x() < -options_.occluder_depth_span_m) continue;
        const double ra = std::atan(l.slope) + X_sc.theta;
        // Parallel to the front within the segment line's, the slack's and the pose's
        // heading std (a hypothesis of one block has its heading from that block alone).
        const double sa = std::sqrt(l.var_slope / std::pow(1.0 + l.slope * l.slope, 2) +
                                    options_.parallel_sigma_rad * options_.parallel_sigma_rad +
                                    std::max(0.0, P_sc(2, 2)));
        if (std::abs(ra) > options_.gate_sigmas * sa) continue;
        double gain = -std::log(options_.occluder_depth_span_m) - std::log(sk.width_m + b.width_m) +
                      log_normal(ra, sa) - log_place_clutter + load_band_evidence[k];
        if (options_.floor_band_at_hidden_sides) {
          int end = 0;
          for (const auto& [i, u] : {std::pair{sk.first, sk.u_left_px}, std::pair{sk.last, sk.u_right_px}}) {
            const double off = std::min(std::abs(u - u_lo), std::abs(u - u_hi));
            if (off <= options_.band_edge_half_window_px)
              gain += floor_evidence(det.points_V[i], u, options_.floor_edge_rate_block) - load_floor_evidence[k][end];
            ++end;
          }
        }
        if (gain > occluder) occluder = gain, occluder_k = k;
      }
      int nearer = 0;
      for (std::size_t i = 0; i < det.peaks.size(); ++i)
        if (det.peaks[i].u_px >= u_lo && det.peaks[i].u_px <= u_hi && det.points_V[i].x() < face_x - margin) ++nearer;
      const double unseen = 2 * nearer > u_hi - u_lo ? options_.log_occluded : options_.log_hidden;
      // The likelier of the two explanations (they exclude each other).
      if (occluder_k >= 0 && options_.log_occluder_prior + occluder > unseen) {
        used_occluders[occluder_k] = true;
        t.occluders += options_.log_occluder_prior + occluder;
      } else {
        t.unseen += unseen;
      }
    }
    for (const EdgeFeature& e : c.edges)
      if (e.kind == EdgeKind::kFlatEnd && side_edges(c.edges, e.block, e.side) == 1)
        t.missed_bevels += options_.log_missed_bevel;
    c.occluding = used_occluders;
    if (terms) *terms = t;
    return t.Sum();
  };
  // The covariance of the pose that the first assigned block's segment gives alone: its
  // line's depth and slope with half the coplanarity and parallelism slack each, and its
  // midpoint along the line with half the spacing's variance, as the geometry terms take
  // them (they score the other blocks given this one). Through the block's place on the
  // front: theta = -atan(slope), the pallet's origin c_j back along the face from the
  // midpoint. The fit's covariance instead where the segment has no line.
  auto anchor_covariance = [&](const Candidate& c) -> Eigen::Matrix3d {
    int j0 = -1;
    for (int j = 0; j < n_blocks && j0 < 0; ++j)
      if (c.hypothesis.segment_of_block[static_cast<std::size_t>(j)] >= 0) j0 = j;
    if (j0 < 0) return c.fit.covariance;
    const int k = c.hypothesis.segment_of_block[static_cast<std::size_t>(j0)];
    const SegmentLine& l = seg_lines[static_cast<std::size_t>(k)];
    if (!l.valid) return c.fit.covariance;
    const double cy = pallet_.front_blocks[static_cast<std::size_t>(j0)].center_y_m;
    const double y_mid = midpoint(det.segments[static_cast<std::size_t>(k)]).y();
    auto pose = [&](const Eigen::Vector3d& q) {  // q: depth at l.y, slope, place along the line
      const double b = q(1), y = y_mid + q(2) / std::sqrt(1.0 + b * b);
      const Eigen::Vector2d m(q(0) + b * (y - l.y), y);
      const double th = -std::atan(b);
      return Eigen::Vector3d(m.x() + cy * std::sin(th), m.y() - cy * std::cos(th), th);
    };
    const Eigen::Vector3d q0(l.x, l.slope, 0.0);
    const double ps = options_.parallel_sigma_rad * (1.0 + l.slope * l.slope);
    const Eigen::Vector3d var(l.var_x + 0.5 * options_.coplanar_sigma_m * options_.coplanar_sigma_m,
                              l.var_slope + 0.5 * ps * ps, 0.5 * options_.spacing_sigma_m * options_.spacing_sigma_m);
    Eigen::Matrix3d J;
    for (int i = 0; i < 3; ++i) {
      const double h = 1e-6 * std::max(1.0, std::abs(q0(i)));
      Eigen::Vector3d a = q0, b = q0;
      a(i) += h, b(i) -= h;
      J.col(i) = (pose(a) - pose(b)) / (2.0 * h);
    }
    const Eigen::Matrix3d A = J * var.asDiagonal() * J.transpose();
    return 0.5 * (A + A.transpose());
  };
  // The pose's log-density under the prior (its covariance plus the first block's
  // alone, as the estimator scores it), for ranking.
  auto log_prior = [&](const Candidate& c) {
    if (!prior) return 0.0;
    Gaussian3 g = *prior;
    g.covariance += options_.anchor_scoring ? anchor_covariance(c) : c.fit.covariance;
    const double d2 = g.Mahalanobis2(c.fit.X_VP.Vector());
    return -0.5 * d2 - 0.5 * std::log(g.covariance.determinant());
  };
  auto label = [&](const std::vector<int>& seg_of_block, const std::vector<EdgeFeature>& edges) {
    std::string l, hidden;
    for (int j = n_blocks - 1; j >= 0; --j) {  // as seen in the image, left to right
      if (!l.empty()) l += "-";
      l += seg_of_block[j] >= 0 ? BlockName(j, n_blocks) : "_";
      if (seg_of_block[j] < 0) {
        if (!hidden.empty()) hidden += ",";
        hidden += BlockName(j, n_blocks);
      }
    }
    if (!hidden.empty()) l += " (" + hidden + " not seen)";
    for (const EdgeFeature& e : edges)
      if (e.kind == EdgeKind::kFlatEnd && side_edges(edges, e.block, e.side) == 1)
        l += " (bevel missed: " + BlockName(e.block, n_blocks) + (e.side == 0 ? " right" : " left") + ")";
    return l;
  };
  // Fits while a hypothesis's features change are of the pose alone; `final_fit` then
  // adds the covariance and sensitivities (about a fifth of a fit's cost each) once.
  FrontFitOptions pose_only = options_.fit;
  pose_only.uncertainty = false;
  auto run_fit = [&](Candidate& c, const Pose2& start) {
    c.fit = FitPalletFront(camera_, pallet_, noise_, c.samples, c.edges, start, pose_only);
    if (c.fit.status != FrontFitStatus::kOk) return;
    // Re-select the flat-face samples under the fitted pose and refit once.
    std::vector<StripeSample> again = flat_samples(c.hypothesis.segment_of_block, &c.fit.X_VP);
    if (again.size() >= 3 && again.size() != c.samples.size()) {
      c.samples = std::move(again);
      c.fit = FitPalletFront(camera_, pallet_, noise_, c.samples, c.edges, c.fit.X_VP, pose_only);
    }
  };
  auto final_fit = [&](Candidate& c) {
    if (c.fit.status != FrontFitStatus::kOk) return;
    FrontFitOptions full = options_.fit;
    full.uncertainty = true;
    c.fit = FitPalletFront(camera_, pallet_, noise_, c.samples, c.edges, c.fit.X_VP, full);
  };

  // Each assigned block side: the detected edge nearest to the predicted column of its
  // bevel's outer end, and the one nearest to the flat face's end, within `gate` px (an
  // image edge serves one of them, the nearer).
  // The column of block j's side face's far end, (block depth, c -+ w/2), where that
  // face is in view (the camera beyond its plane): there the face meets what lies
  // behind, an image edge a bevel or so outside the bevel's outer end. NaN when hidden.
  auto side_back_u = [&](const Pose2& X, int j, int side, const FrontFitResult* sizes) {
    const Block& b = pallet_.front_blocks[j];
    const double sign = side == 0 ? -1.0 : 1.0;
    const bool sized = sizes != nullptr && sizes->block_widths_m.size() == static_cast<std::size_t>(n_blocks);
    const double y_side = b.center_y_m + sign * 0.5 * (sized ? sizes->block_widths_m[j] : b.width_m);
    const Eigen::Vector2d cam_P = Inverse(X).TransformPoint({camera_.params().mount_x_m, camera_.params().mount_y_m});
    if (!(sign * (cam_P.y() - y_side) > 0.0)) return nan;
    const auto uv = camera_.Project(X.TransformPoint({pallet_.block_depth_m, y_side}));
    return uv ? uv->x() : nan;
  };
  auto associate_edges = [&](const std::vector<int>& seg_of_block, const Pose2& X, const FrontFitResult* sizes,
                             double gate) {
    std::vector<EdgeFeature> out;
    for (int j = 0; j < n_blocks; ++j) {
      if (seg_of_block[j] < 0) continue;
      const Block& b = pallet_.front_blocks[j];
      const Eigen::Vector2d centre = X.TransformPoint({0.0, b.center_y_m});
      const auto uv_c = camera_.Project(centre);
      if (!uv_c) continue;
      const double xc = camera_.OpticalDepth(centre);
      for (int side = 0; side < 2; ++side) {
        const EdgeKind kinds[2] = {EdgeKind::kBevelOuter, EdgeKind::kFlatEnd};
        double pred[2];
        for (int k = 0; k < 2; ++k) pred[k] = edge_u_pred(X, {0.0, j, side, kinds[k]}, sizes, kinds[k]);
        if (!std::isfinite(pred[0]) || !std::isfinite(pred[1])) continue;
        const int u_lo = static_cast<int>(std::floor(std::min(pred[0], pred[1]) - gate)) - 1;
        const int u_hi = static_cast<int>(std::ceil(std::max(pred[0], pred[1]) + gate)) + 1;
        const double v_stripe = PredictedStripeRow(camera_, pallet_, X, j, 0.5 * (u_lo + u_hi));
        const std::vector<ImageEdge> found =
            FindEdges(bgr, u_lo, u_hi, std::isfinite(v_stripe) ? v_stripe : uv_c->y(), xc, options_, cp);
        // An edge nearer to the side face's far end than to both bevel ends is that one.
        const double pred_back = side_back_u(X, j, side, sizes);
        // Where that side face is in view and the stripe runs on from the face's end onto
        // it (two or more samples beyond the segment's end, deeper than the face by more
        // than the bevel can be and by less than the block's depth), the last of them is
        // where the side face is seen to end: it stands for the predicted far end, and an
        // edge outside it is not this side's (clutter 2.5 m frame 120: the side's far end
        // 10 px outside the corner was read as the bevel's outer end from a pose 7 px
        // off, and the pose's y went 6.9 mm off against a std of 0.26 mm).
        double u_side = nan;
        int dir = 0;
        if (options_.side_face_samples_bound_edges && std::isfinite(pred_back)) {
          const Segment& sj = det.segments[static_cast<std::size_t>(seg_of_block[j])];
          dir = 0.5 * (pred[0] + pred[1]) < 0.5 * (sj.u_left_px + sj.u_right_px) ? -1 : 1;
          const int i_end = dir < 0 ? sj.first : sj.last;
          const double x_ref = det.points_V[static_cast<std::size_t>(i_end)].x();
          const double lo = b.bevel_m + 3.0 * pallet_.wear_sigma_m + 0.005, hi = pallet_.block_depth_m + 0.02;
          int run = 0;
          double u_prev = det.peaks[static_cast<std::size_t>(i_end)].u_px, u_last = nan;
          for (int i = i_end + dir; i >= 0 && i < static_cast<int>(det.peaks.size()); i += dir) {
            const double u = det.peaks[static_cast<std::size_t>(i)].u_px;
            if (std::abs(u - u_prev) > options_.max_column_gap + 1) break;
            u_prev = u;
            const double dx = det.points_V[static_cast<std::size_t>(i)].x() - x_ref;
            if (!std::isfinite(dx) || dx > hi) break;
            if (dx > lo) {
              ++run, u_last = u;
            } else if (run > 0) {
              break;
            }
          }
          if (run >= 2) u_side = u_last;
        }
        int pick[2] = {-1, -1};
        double dist[2] = {gate, gate};
        for (int e = 0; e < static_cast<int>(found.size()); ++e) {
          const double u = found[e].u_px;
          const double d0 = std::abs(u - pred[0]), d1 = std::abs(u - pred[1]);
          if (std::isfinite(u_side) ? dir * (u - u_side) > 0.5 || std::abs(u - u_side) < std::min(d0, d1)
                                    : std::abs(u - pred_back) < std::min(d0, d1))
            continue;
          const int k = d0 <= d1 ? 0 : 1;
          const double dk = k == 0 ? d0 : d1;
          if (dk < dist[k]) dist[k] = dk, pick[k] = e;
        }
        const bool single = (pick[0] >= 0) != (pick[1] >= 0);
        for (int k = 0; k < 2; ++k)
          if (pick[k] >= 0)
            out.push_back({found[pick[k]].u_px, j, side,
                           single && options_.either_end_for_single_edges ? EdgeKind::kEitherEnd : kinds[k]});
      }
    }
    return out;
  };

  // The stripe's ends on each assigned block: from the segment's end outward through
  // the next columns' samples that lie on the block (within its fitted width plus the
  // wear, and within its chamfer's depth) to the last one. The laser leaves the block at
  // the bevel's outer end, (b, c -+ w/2), between that column and the next. Kept only
  // where the stripe then stops or falls behind (not where a nearer surface cuts it, nor
  // at the ROI's side).
  // `clear`, when given, receives per end whether the stripe leaves the block's depth
  // there: no sample in the next max_column_gap + 1 columns within range_jump_m of it.
  auto stripe_ends = [&](const std::vector<int>& seg_of_block, const FrontFitResult& fit,
                         std::vector<bool>* clear = nullptr) {
    std::vector<EdgeFeature> out;
    const Pose2 X_PV = Inverse(fit.X_VP);
    for (int j = 0; j < n_blocks; ++j) {
      const int k = seg_of_block[j];
      if (k < 0 || fit.block_widths_m.size() != static_cast<std::size_t>(n_blocks) ||
          fit.block_bevels_m.size() != static_cast<std::size_t>(n_blocks))
        continue;
      const Segment& sg = det.segments[k];
      const Block& b = pallet_.front_blocks[j];
      const double w = fit.block_widths_m[j];
      for (int dir : {-1, 1}) {  // toward smaller u (the block's left side, +y), larger u (right)
        const int side = dir < 0 ? 1 : 0;
        const double bevel = fit.block_bevels_m[j][side];
        int i = dir < 0 ? sg.first : sg.last;
        auto on_block = [&](int q) {
          const Eigen::Vector2d& p = det.points_V[q];
          if (!p.allFinite()) return false;
          const Eigen::Vector2d v = X_PV.TransformPoint(p);
          const double lateral = std::abs(v.y() - b.center_y_m);
          return lateral <= 0.5 * w + 3.0 * pallet_.wear_sigma_m + 0.002 && v.x() > -0.01 &&
                 v.x() < bevel + 3.0 * pallet_.wear_sigma_m + 0.01;
        };
        const int inner = dir < 0 ? sg.last : sg.first;
        while (i != inner && !on_block(i)) i -= dir;  // a side face's samples in the segment
        if (!on_block(i)) continue;
        // A side face's samples (a segment split off at a bend that runs along the
        // block's depth) are not the bevel's: the laser leaves the chamfer before them.
        auto side_face = [&](int q) {
          if (!options_.side_face_stops_stripe_end) return false;
          for (const Segment& o : det.segments) {
            if (q < o.first || q > o.last) continue;
            if (&o == &sg || o.Samples() < 5) return false;
            const Eigen::Vector2d a = X_PV.TransformPoint(det.points_V[o.first]),
                                  z = X_PV.TransformPoint(det.points_V[o.last]);
            if (!a.allFinite() || !z.allFinite()) return false;
            const double sd = std::sqrt(std::max(
                0.0, camera_.PointCovariance({det.peaks[o.last].u_px, det.peaks[o.last].v_px}, 0.0, row_sigma(o.last))(0, 0)));
            return std::abs(z.x() - a.x()) > std::max(0.005, 2.414 * std::abs(z.y() - a.y())) + 4.0 * sd;
          }
          return false;
        };
        // Outward over the block's samples, across up to max_column_gap columns without
        // one on it (no peak, a lone outlier dropped or another surface's peak there).
        while (true) {
          int step = -1;
          const double reach = options_.stripe_end_across_gaps ? options_.max_column_gap + 1.5 : 1.5;
          for (int q = i + dir; q >= 0 && q < static_cast<int>(det.peaks.size()) &&
                                std::abs(det.peaks[q].u_px - det.peaks[i].u_px) <= reach;
               q += dir)
            if (on_block(q) && !side_face(q)) {
              step = q;
              break;
            }
          if (step < 0) break;
          i = step;
        }
        int next = i + dir;
        const auto in_range = [&](int q) { return q >= 0 && q < static_cast<int>(det.peaks.size()); };
        double next_reach = 1.5;
        // A lone sample next to the end (nearer or farther than the end by more than
        // range_jump_m and unlike the sample after it: a peak triangulated off, such as
        // the laser grazing a side face) says nothing of where the stripe goes; the one
        // after it does, a column further out (worn 4 m frames: a sample 0.84 m in front
        // of the block took its stripe end away, and an edge of the side face's far end
        // was read as the bevel's outer end, y 4 mm off against a std of 0.5 mm).
        if (options_.stripe_end_skips_lone_sample && in_range(next) && in_range(i) &&
            det.points_V[next].allFinite() && det.points_V[i].allFinite() &&
            std::abs(det.points_V[next].x() - det.points_V[i].x()) > options_.range_jump_m) {
          const int after = next + dir;
          const bool lone = !(in_range(after) && std::abs(det.peaks[after].u_px - det.peaks[next].u_px) <= 1.5 &&
                              det.points_V[after].allFinite() &&
                              std::abs(det.points_V[after].x() - det.points_V[next].x()) <= options_.range_jump_m);
          if (lone) next = after, next_reach = 2.5;
        }
        bool valid = true;
        if (in_range(next) && std::abs(det.peaks[next].u_px - det.peaks[i].u_px) <= next_reach) {
          // the stripe goes on: valid only if it falls behind the block (a deeper surface)
          valid = det.points_V[next].allFinite() && det.points_V[i].allFinite() &&
                  det.points_V[next].x() > det.points_V[i].x() + options_.range_jump_m;
        }
        const double u_end = det.peaks[i].u_px + 0.5 * dir;
        if (u_end <= det.roi.col_min + 1.0 || u_end >= det.roi.col_max - 1.0) valid = false;
        if (valid && options_.stripe_end_occlusion_rows > 0) {
          // Where a nearer surface just above the laser plane (a load's face) hides the
          // stripe's continuation from the camera, the stripe ends at that surface's
          // edge, not at the bevel's: the scene (green + blue) beyond the end, at the row
          // the stripe's last samples run on to, is that surface's, which lies above the
          // stripe over the end's last samples (and differs from what lies below it).
          auto gb = [&](int u, int v) {
            if (u < 0 || u >= bgr.cols || v < 0 || v >= bgr.rows) return std::numeric_limits<double>::quiet_NaN();
            const cv::Vec3b px = bgr.at<cv::Vec3b>(v, u);
            return static_cast<double>(px[0]) + px[1];
          };
          const int off = options_.stripe_end_occlusion_rows;
          double above = 0.0, below = 0.0, beyond = 0.0;
          int na = 0, nb = 0;
          for (int q = i, n = 0; n < 4 && q >= 0 && q < static_cast<int>(det.peaks.size()); q -= dir, ++n) {
            const int u = static_cast<int>(std::lround(det.peaks[q].u_px)), v = static_cast<int>(std::lround(det.peaks[q].v_px));
            const double a = gb(u, v - off), b = gb(u, v + off);
            if (std::isfinite(a) && std::isfinite(b)) above += a, below += b, ++na;
          }
          // The stripe's row extrapolated beyond the end along its last samples' slope.
          double su = 0, sv = 0, suu = 0, suv = 0;
          int ns = 0;
          for (int q = i, n = 0; n < 4 && q >= 0 && q < static_cast<int>(det.peaks.size()); q -= dir, ++n) {
            const double u = det.peaks[q].u_px - det.peaks[i].u_px, v = det.peaks[q].v_px;
            su += u, sv += v, suu += u * u, suv += u * v, ++ns;
          }
          const double den = ns * suu - su * su;
          const double slope = ns >= 3 && den > 0 ? (ns * suv - su * sv) / den : 0.0;
          const double v0 = ns > 0 ? (sv - slope * su) / ns : det.peaks[i].v_px;
          for (int d = 2; d <= 5; ++d) {
            const double g = gb(static_cast<int>(std::lround(det.peaks[i].u_px)) + dir * d,
                                static_cast<int>(std::lround(v0 + slope * dir * d)));
            if (std::isfinite(g)) beyond += g, ++nb;
          }
          if (na > 0 && nb > 0) {
            above /= na, below /= na, beyond /= nb;
            if (std::abs(above - below) >= 20.0 && std::abs(beyond - above) < 0.25 * std::abs(above - below)) valid = false;
          }
        }
        if (!valid) continue;
        out.push_back({u_end, j, side, EdgeKind::kBevelOuter, options_.stripe_end_sigma_px});
        if (clear) {
          // Trusted over an image edge only where the end sample's range is precise
          // against the chamfer's depth, which decides whether a sample is on the block
          // (a noisy sensor's walk stops short at samples scattered off it).
          const double range_sd = std::sqrt(std::max(
              0.0, camera_.PointCovariance({det.peaks[i].u_px, det.peaks[i].v_px}, 0.0, row_sigma(i))(0, 0)));
          bool runs_on = !(range_sd <= options_.stripe_end_gate_max_range_sigma_m);
          for (int q = i + dir; q >= 0 && q < static_cast<int>(det.peaks.size()) &&
                                std::abs(det.peaks[q].u_px - det.peaks[i].u_px) <= options_.max_column_gap + 1.5;
               q += dir)
            runs_on = runs_on || (det.points_V[q].allFinite() && det.points_V[i].allFinite() &&
                                  std::abs(det.points_V[q].x() - det.points_V[i].x()) <= options_.range_jump_m);
          clear->push_back(!runs_on);
        }
      }
    }
    return out;
  };

  std::vector<Candidate> fitted;
  std::vector<std::string> failures;
  for (const Assignment& a : assignments) {
    Candidate c;
    c.geometry = a.geometry;
    c.hypothesis.segment_of_block = a.segment_of_block;
    c.samples = flat_samples(a.segment_of_block, nullptr);
    // The starting pose: the direction of the assigned segments' common front line where
    // two or more blocks are assigned (fixed over their spacing), else the weighted front
    // line of the assigned samples; the lateral position from the segments' midpoints.
    std::vector<Eigen::Vector2d> pts;
    std::vector<Eigen::Matrix2d> covs;
    for (const StripeSample& s : c.samples) {
      const auto q = camera_.Triangulate({s.u_px, s.v_px});
      pts.push_back(*q);
      covs.push_back(camera_.PointCovariance({s.u_px, s.v_px}, 0.0, noise_.RowSigmaPx(camera_.OpticalDepth(*q))));
    }
    const FrontLine fl = FitFrontLine(pts, covs);
    const bool joint = a.front_ab.has_value() && options_.start_heading_from_segment_lines;
    const double theta = joint ? -std::atan((*a.front_ab)(1)) : (fl.valid ? fl.theta_rad : 0.0);
    const Eigen::Vector2d e_y(-std::sin(theta), std::cos(theta));
    Eigen::Vector2d origin = Eigen::Vector2d::Zero();
    int n = 0;
    for (int j = 0; j < n_blocks; ++j) {
      if (a.segment_of_block[j] < 0) continue;
      const Segment& s = det.segments[a.segment_of_block[j]];
      origin += midpoint(s) - pallet_.front_blocks[j].center_y_m * e_y;
      ++n;
    }
    origin /= n;
    // Edges: the laser-only pose is not enough for the lateral position when the front
    // faces the camera squarely, so associate edges to their predictions at the start
    // pose with a wide gate, fit, and associate again with the tight gate.
    const Pose2 start{origin.x(), origin.y(), theta};
    double bevel_px = 0.0;
    for (int j = 0; j < n_blocks; ++j)
      if (a.segment_of_block[j] >= 0)
        bevel_px = std::max(bevel_px, pallet_.front_blocks[j].bevel_m * cp.focal_px /
                                          camera_.OpticalDepth(midpoint(det.segments[a.segment_of_block[j]])));
    // The segment ends can be off by a bevel (or more where a segment was cut short):
    // slide the start along the front by up to 1.5 bevels to where the predicted edges
    // best meet the image's edges, found once in windows that wide.
    Pose2 start_shifted = start;
    {
      const double reach = 1.5 * bevel_px + 3.0;
      std::vector<std::vector<ImageEdge>> found;
      std::vector<std::pair<int, int>> sides;
      for (int j = 0; j < n_blocks; ++j) {
        if (a.segment_of_block[j] < 0) continue;
        const Block& b = pallet_.front_blocks[j];
        const Eigen::Vector2d centre = start.TransformPoint({0.0, b.center_y_m});
        const auto uv_c = camera_.Project(centre);
        if (!uv_c) continue;
        for (int side = 0; side < 2; ++side) {
          const double p0 = edge_u_pred(start, {0.0, j, side, EdgeKind::kBevelOuter}, nullptr, EdgeKind::kBevelOuter);
          if (!std::isfinite(p0)) continue;
          found.push_back(FindEdges(bgr, static_cast<int>(std::floor(p0 - reach)),
                                    static_cast<int>(std::ceil(p0 + reach)), uv_c->y(), camera_.OpticalDepth(centre),
                                    options_, cp));
          sides.push_back({j, side});
        }
      }
      const double m_per_px = camera_.OpticalDepth(start.Translation()) / cp.focal_px;
      const double max_shift = 1.5 * bevel_px * m_per_px;
      const double gate2 = edge_gate * edge_gate;
      double best_score = std::numeric_limits<double>::infinity();
      for (double shift = -max_shift; shift <= max_shift + 1e-12; shift += 0.25 * m_per_px) {
        const Pose2 X{start.x - std::sin(start.theta) * shift, start.y + std::cos(start.theta) * shift, start.theta};
        double score = 0.0;
        for (std::size_t q = 0; q < sides.size(); ++q) {
          const auto [j, side] = sides[q];
          // The side face's far end where it is in view: else its edge, a bevel outside
          // the outer end, and the outer end's edge read as the bevel's two ends pull
          // the start a bevel outward.
          const double back = side_back_u(X, j, side, nullptr);
          const double pred[3] = {edge_u_pred(X, {0.0, j, side, EdgeKind::kBevelOuter}, nullptr, EdgeKind::kBevelOuter),
                                  edge_u_pred(X, {0.0, j, side, EdgeKind::kFlatEnd}, nullptr, EdgeKind::kFlatEnd), back};
          for (int k = 0; k < (std::isnan(back) ? 2 : 3); ++k) {
            double best = gate2;
            for (const ImageEdge& e : found[q]) best = std::min(best, (e.u_px - pred[k]) * (e.u_px - pred[k]));
            score += best;
          }
        }
        if (score < best_score - 1e-9 || (std::abs(score - best_score) <= 1e-9 && std::abs(shift) < 1e-12)) {
          best_score = score;
          start_shifted = X;
        }
      }
    }
    c.edges = associate_edges(a.segment_of_block, start_shifted, nullptr, 2.0 * edge_gate);
    run_fit(c, start_shifted);
    if (c.fit.status == FrontFitStatus::kOk) {
      std::vector<EdgeFeature> again =
          associate_edges(a.segment_of_block, c.fit.X_VP, &c.fit, edge_gate);
      if (again.size() >= 2) {
        c.edges = std::move(again);
        run_fit(c, c.fit.X_VP);
      }
    }
    if (c.fit.status == FrontFitStatus::kOk && options_.stripe_end_features) {
      std::vector<bool> clear;
      std::vector<EdgeFeature> ends = stripe_ends(a.segment_of_block, c.fit, &clear);
      if (!ends.empty()) {
        // The laser leaves the block at its bevel's outer end: where the stripe leaves
        // the block's depth there, an image edge read on the same side further out is
        // another surface's (a pocket's far side, a neighbour's), not the block's.
        std::erase_if(c.edges, [&](const EdgeFeature& e) {
          if (e.sigma_px > 0.0) return false;
          for (std::size_t m = 0; m < ends.size(); ++m) {
            const EdgeFeature& end = ends[m];
            if (clear[m] && end.block == e.block && end.side == e.side &&
                (e.side == 0 ? e.u_px - end.u_px : end.u_px - e.u_px) > options_.stripe_end_edge_gate_px)
              return true;
          }
          return false;
        });
        c.edges.insert(c.edges.end(), ends.begin(), ends.end());
        run_fit(c, c.fit.X_VP);
      }
    }
    final_fit(c);
    if (c.fit.status != FrontFitStatus::kOk) {
      failures.push_back(label(a.segment_of_block, c.edges) + ": " + c.fit.message);
      continue;
    }
    {
      double worst = 0.0;
      for (int j = 0; j < n_blocks; ++j)
        if (a.segment_of_block[j] >= 0)
          worst = std::max(worst, FrontViewAngleRad(c.fit.X_VP, pallet_.front_blocks[j].center_y_m,
                                                    {cp.mount_x_m, cp.mount_y_m}));
      if (worst > options_.max_view_angle_rad) {
        failures.push_back(label(a.segment_of_block, c.edges) + ": the fitted front is turned " +
                           std::to_string(worst * 180.0 / std::numbers::pi) +
                           " deg from the line of sight (max_view_angle_rad)");
        continue;
      }
    }
    c.hypothesis.label = label(a.segment_of_block, c.edges);
    c.hypothesis.log_likelihood = log_likelihood(c);
    c.rank = c.hypothesis.log_likelihood + log_prior(c);
    fitted.push_back(std::move(c));
  }
  if (fitted.empty()) {
    const bool unobservable = !failures.empty() && failures.front().find("ceres::Covariance") != std::string::npos;
    return finish(unobservable ? ObservationStatus::kUnobservable : ObservationStatus::kTooFewPoints,
                  "no hypothesis could be fitted: " + failures.front());
  }
  std::sort(fitted.begin(), fitted.end(), [](const Candidate& a, const Candidate& b) { return a.rank > b.rank; });

  // Missed bevels: for the best assignment, each edge read as the flat face's end
  // instead where that reading is plausible at the fitted pose; greedily, so that
  // several missed bevels are found one after the other.
  {
    Candidate base = fitted.front();
    std::vector<bool> tried(base.edges.size(), false);
    for (int round = 0; round < static_cast<int>(base.edges.size()); ++round) {
      bool improved = false;
      Candidate best_variant;
      std::size_t best_k = 0;
      for (std::size_t k = 0; k < base.edges.size(); ++k) {
        const EdgeFeature& e = base.edges[k];
        if (tried[k] || side_edges(base.edges, e.block, e.side) != 1 || e.kind == EdgeKind::kEitherEnd) continue;
        const EdgeKind other = e.kind == EdgeKind::kFlatEnd ? EdgeKind::kBevelOuter : EdgeKind::kFlatEnd;
        const double r =
            (e.u_px - edge_u_pred(base.fit.X_VP, e, &base.fit, e.kind)) / frame_edge_sigma;
        const double ra =
            (e.u_px - edge_u_pred(base.fit.X_VP, e, &base.fit, other)) / frame_edge_sigma;
        const double approx = base.hypothesis.log_likelihood - 0.5 * (ra * ra - r * r) + options_.log_missed_bevel;
        if (!(approx > fitted.front().hypothesis.log_likelihood - options_.plausible_nats)) continue;
        tried[k] = true;
        Candidate c = base;
        c.edges[k].kind = other;
        run_fit(c, base.fit.X_VP);
        final_fit(c);
        if (c.fit.status != FrontFitStatus::kOk) continue;
        c.hypothesis.label = label(c.hypothesis.segment_of_block, c.edges);
        c.hypothesis.log_likelihood = log_likelihood(c);
        c.rank = c.hypothesis.log_likelihood + log_prior(c);
        if (c.hypothesis.log_likelihood > base.hypothesis.log_likelihood &&
            (!improved || c.hypothesis.log_likelihood > best_variant.hypothesis.log_likelihood)) {
          improved = true;
          best_variant = c;
          best_k = k;
        }
        fitted.push_back(std::move(c));
      }
      if (!improved) break;
      base = best_variant;
      tried[best_k] = true;
    }
    std::sort(fitted.begin(), fitted.end(), [](const Candidate& a, const Candidate& b) { return a.rank > b.rank; });
    // The same reading (assignment and edge reading) reached along two paths is one
    // hypothesis: the better ranked one is kept.
    std::vector<Candidate> unique;
    for (Candidate& c : fitted)
      if (std::none_of(unique.begin(), unique.end(), [&](const Candidate& u) {
            return u.hypothesis.label == c.hypothesis.label &&
                   u.hypothesis.segment_of_block == c.hypothesis.segment_of_block;
          }))
        unique.push_back(std::move(c));
    fitted = std::move(unique);
  }
  // Two assignments that take different segments for the blocks can read alike ("L-M-R"
  // twice): their labels then name the segments, so that every hypothesis of a frame
  // has its own label (the estimator's histories are built from them).
  {
    std::vector<std::string> plain;
    for (const Candidate& c : fitted) plain.push_back(c.hypothesis.label);
    for (std::size_t i = 0; i < fitted.size(); ++i) {
      if (std::count(plain.begin(), plain.end(), plain[i]) < 2) continue;
      std::string segs;
      for (int j = n_blocks - 1; j >= 0; --j) {
        const int k = fitted[i].hypothesis.segment_of_block[static_cast<std::size_t>(j)];
        if (!segs.empty()) segs.push_back(',');
        segs.append(k >= 0 ? std::to_string(k) : std::string("_"));
      }
      std::string& l = fitted[i].hypothesis.label;
      l.append(" (segments ").append(segs).append(")");
    }
  }

  for (Candidate& c : fitted) {
    c.hypothesis.X_VP = c.fit.X_VP;
    c.hypothesis.covariance = c.fit.covariance;
    if (c.fit.has_calibration_sensitivity) c.hypothesis.calibration_sensitivity = c.fit.calibration_sensitivity;
    if (c.fit.has_size_sensitivity) c.hypothesis.size_sensitivity = c.fit.size_sensitivity;
    if (c.fit.has_posture_covariance) c.hypothesis.posture_covariance = c.fit.posture_covariance;
    if (options_.anchor_scoring) c.hypothesis.anchor_covariance = anchor_covariance(c);
    obs.hypotheses.push_back(c.hypothesis);
    det.fits.push_back(c.fit);
    det.edges.push_back(c.edges);
    if (details) log_likelihood(c, &det.terms.emplace_back());
  }
  for (const StripeSample& s : fitted.front().samples) {
    const auto q = camera_.Triangulate({s.u_px, s.v_px});
    obs.points.push_back({s.u_px, s.v_px, *q});
  }
  // None of them true: the best one's pose with no block seen. Without a prior "none"
  // ranks with its log-likelihood whatever it reads as occluders, as the hypotheses
  // rank with theirs.
  double none_any_occluder = 0.0;
  {
    Candidate none = fitted.front();
    none.geometry = 0.0;
    none.fit.log_size_prior = 0.0;
    none.edges.clear();
    std::fill(none.hypothesis.segment_of_block.begin(), none.hypothesis.segment_of_block.end(), -1);
    LikelihoodTerms occ_terms;
    none_any_occluder = log_likelihood(none, &occ_terms);
    // The best hypothesis's pose is, under "none", a false reading made by its first
    // assigned segment, whose density (false_reading_density) the consumer adds. That
    // segment read as an occluder instead has its placement density in the
    // log-likelihood already (against clutter's, log_place_clutter); scored as the
    // false reading's too it would count twice. So "none" is the likelier of: that
    // segment not an occluder, the false reading; or that segment an occluder, its
    // placement in place of the false reading's density.
    const int anchor = FirstAssignedSegment(fitted.front().hypothesis);
    if (options_.none_anchor_once && anchor >= 0 && none.occluding[static_cast<std::size_t>(anchor)]) {
      Candidate as_false = none;
      as_false.not_occluder = anchor;
      LikelihoodTerms false_terms;
      const double ll_false = log_likelihood(as_false, &false_terms);
      const double ll_occ = none_any_occluder + log_place_clutter - std::log(options_.false_reading_density);
      obs.none_log_likelihood = std::max(ll_false, ll_occ);
      if (details) det.none_terms = ll_false >= ll_occ ? false_terms : occ_terms;
    } else {
      obs.none_log_likelihood = none_any_occluder;
      if (details) det.none_terms = occ_terms;
    }
  }
  // Ranked as the hypotheses are: with a prior, each hypothesis's rank adds its pose's
  // log-density under the prior (less the constant 1.5 log 2 pi), and "none" adds that
  // of a false reading's pose, false_reading_density (as the estimator's missed child
  // is weighed, EstimatorOptions::clutter_density). Without a prior, the
  // log-likelihoods.
  det.best_rank = fitted.front().rank;
  det.none_rank = prior ? *obs.none_log_likelihood + std::log(options_.false_reading_density) +
                              1.5 * std::log(2.0 * std::numbers::pi)
                        : none_any_occluder;
  const PoseHypothesis& h0 = obs.hypotheses.front();
  std::string msg = std::to_string(obs.hypotheses.size()) + " hypotheses; best '" + h0.label + "' (" +
                    std::to_string(fitted.front().fit.samples_used) + " samples, " +
                    std::to_string(fitted.front().fit.edges_used) + " edges)";
  if (obs.hypotheses.size() > 1) {
    const double lead = fitted[0].rank - fitted[1].rank;
    msg += ", ahead of '" + obs.hypotheses[1].label + "' by " + Fmt(lead, 1) + " nats" + (prior ? " with the prior" : "");
  }
  if (det.none_rank > det.best_rank)
    msg += "; no block seen is likelier, by " + Fmt(det.none_rank - det.best_rank, 1) + " nats" +
           (prior ? " with the prior" : "");
  if (obs.hypotheses.size() > 1 && fitted[0].rank - fitted[1].rank < options_.ambiguity_nats)
    return finish(ObservationStatus::kAmbiguous, msg);
  return finish(ObservationStatus::kOk, msg);
}

}  // namespace palletdock::perception
