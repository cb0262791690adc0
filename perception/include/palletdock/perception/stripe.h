/// @file
/// The image stage of perception (BRIEF section 5, steps 1-3): the colour filter that
/// makes the red laser stripe stand out, the region of interest where the stripe can
/// be, the stripe's line by a Radon transform restricted to that region and to the
/// plausible angle band, and the stripe's sub-pixel row in every column near that line.
///
/// Image coordinates as camera.h: u = column (right), v = row (down), pixel centres at
/// integers. Frames are CV_8UC3, BGR.
#pragma once

#include <limits>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "palletdock/model/camera.h"
#include "palletdock/model/gaussian.h"
#include "palletdock/model/pallet.h"

namespace palletdock::perception {

/// k R - G - B over `roi` of a CV_8UC3 BGR frame, saturated to 0..255 (CV_8U, roi-sized).
/// @throws ValidationError if the frame is not CV_8UC3, `roi` leaves it, or k is not finite and > 0.
cv::Mat RedFilter(const cv::Mat& bgr, double k, const cv::Rect& roi);

/// The region of interest: rows and columns (inclusive) of the frame.
struct Roi {
  int col_min{0};
  int col_max{-1};
  int row_min{0};
  int row_max{-1};
  bool Empty() const { return col_max < col_min || row_max < row_min; }
  cv::Rect Rect() const { return {col_min, row_min, col_max - col_min + 1, row_max - row_min + 1}; }
};

/// Without a prior: every column, and the rows the stripe reaches on surfaces between
/// the camera's min and max range (RowAtForwardDistance), padded by `pad_rows` px.
Roi RoiWithoutPrior(const RangeCamera& camera, int pad_rows = 12);

/// From a predicted pallet pose (vehicle frame): the image box of the pallet front
/// (outer block corners) over the `n_sigma` ellipsoid of `prior`, padded by `pad_rows`
/// and `pad_cols` px, clipped to the image. Empty when the front cannot be in view.
/// @throws ValidationError if `prior` is invalid.
Roi RoiFromPrior(const RangeCamera& camera, const PalletDescription& pallet, const Gaussian3& prior,
                 double n_sigma = 3.0, int pad_rows = 12, int pad_cols = 16);

/// A line of the image in normal form about a reference point (u0, v0):
///   rho = -(u - u0) sin(angle) + (v - v0) cos(angle),
/// angle = the line's angle to the u axis (positive: the row grows to the right).
struct StripeLine {
  bool found{false};
  double angle_rad{0.0};
  double rho_px{0.0};
  double u0_px{0.0};
  double v0_px{0.0};
  double score{0.0};  ///< the Radon sum at the peak
  /// The line's row at column u.
  double RowAt(double u) const;
};

/// The stripe's line on the pallet front at a predicted pose (vehicle frame): through
/// the images of the front's outer block corners on the laser plane. Not found when
/// either is out of view. `u_end_px`, when given, receives the column of the second
/// corner (the first is the line's u0_px).
StripeLine PredictedStripeLine(const RangeCamera& camera, const PalletDescription& pallet, const Pose2& X_VP,
                               double* u_end_px = nullptr);

struct RadonOptions {
  double angle_min_rad{-6.0 * 3.14159265358979323846 / 180.0};
  double angle_max_rad{6.0 * 3.14159265358979323846 / 180.0};
  double angle_step_rad{0.2 * 3.14159265358979323846 / 180.0};
  /// Pixels below max(min_value, threshold_fraction * roi maximum) do not vote; those
  /// above vote with their excess over that threshold.
  double threshold_fraction{0.3};
  int min_value{12};
  /// @throws ValidationError naming the field.
  void Validate(const std::string& name = "radon") const;
};

/// The ridge heights of the CV_8U image `filtered` (a RedFilter), column by column:
/// out(v, u) = max(0, f(v, u) - max(f(v - gap, u), f(v + gap, u))), one side only in
/// the first and last `gap` rows. A line narrower than 2 gap keeps its height; the
/// red of a lit face or the floor (flat) and the border between two of them (a step)
/// vanish, so that they neither vote for the stripe's line nor pass for its peak.
cv::Mat RidgeFilter(const cv::Mat& filtered, int gap);

/// The strongest line of the CV_8U image `filtered` (the RedFilter of a roi), by a
/// Radon transform over the angle band only, summing the voting pixels along lines
/// (bins of 1 px in rho, refined by a parabola over the neighbouring bins). Reference
/// point: the image centre ((cols-1)/2, (rows-1)/2). found = false when nothing votes.
StripeLine RadonLine(const cv::Mat& filtered, const RadonOptions& options = {});

/// Up to `max_lines` lines from the same transform, strongest first: each further
/// peak at least `min_separation_px` in rho from the ones taken (at any angle) and
/// with at least `min_relative_score` of the strongest's sum. Several surfaces at
/// different ranges (front blocks, deeper blocks, objects behind) make several lines.
std::vector<StripeLine> RadonLines(const cv::Mat& filtered, const RadonOptions& options, int max_lines,
                                   double min_relative_score = 0.15, double min_separation_px = 8.0);

/// The same line from OpenCV's cv::ximgproc::RadonTransform over the same angle band
/// (the reference: it rotates the padded image once per angle). Works on a copy.
StripeLine RadonLineOpenCV(const cv::Mat& filtered, const RadonOptions& options = {});

/// Sub-pixel estimators of a stripe's centre across its profile.
///  - kCentreOfGravity: over the pixels above half the peak (at most +-3);
///  - kGaussian3: the parabola through the logs of the peak pixel and its two neighbours;
///  - kBlaisRioux: the zero crossing of the 4-tap derivative filter f(i-2)+f(i-1)-f(i+1)-f(i+2);
///  - kGaussianFit: the weighted least-squares parabola through the logs of the 7 pixels
///    i0-3..i0+3 (those above 5 % of the peak), weights 1 / var(log f_i) =
///    1 / (c^2 + (s / f_i)^2): speckle multiplies the stripe by (1 + c S), so it adds
///    c S to log f, and additive noise s adds s / f_i (kGaussianFitSpeckle, kGaussianFitNoiseDn).
///  - kCentreOfGravityWide: WideCentreOfGravity with w = 3 px; FindStripePeaks takes w as
///    the frame's median full width at half maximum, rounded (3 px for the 1.2 px stripe,
///    7 px for a 3 px one). Unbiased on a clipped (saturated) symmetric profile too.
enum class PeakEstimator { kCentreOfGravity, kGaussian3, kBlaisRioux, kGaussianFit, kCentreOfGravityWide };
/// The weights' constants of kGaussianFit: relative (speckle) and additive (DN of the
/// filtered value k R - G - B) noise of a profile pixel.
inline constexpr double kGaussianFitSpeckle = 0.15;
inline constexpr double kGaussianFitNoiseDn = 4.0;
const char* ToString(PeakEstimator estimator);

/// The sub-pixel offset of the peak from index `i0` of `profile` (a local maximum,
/// 2 <= i0 < size - 2; kGaussianFit needs 3 and kCentreOfGravityWide 4 pixels each side), by `estimator`; values below zero count as zero.
/// Returns NaN if the estimator is undefined there (e.g. a flat or degenerate profile).
double PeakOffset(const float* profile, int size, int i0, PeakEstimator estimator);

/// The centre of gravity over profile[i0 - w .. i0 + w] above the mean of the two pixels
/// at i0 -+ (w + 1) (negative excesses count as zero), as an offset from i0; NaN if the
/// window leaves the profile or nothing is above the background.
double WideCentreOfGravity(const float* profile, int size, int i0, int w);

/// The centre of gravity over profile[lo .. hi] above the mean of the two pixels at
/// lo - 1 and hi + 1, as an index; NaN as above. A clipped profile's window is its
/// plateau widened by w each side, symmetric about the plateau's centre.
double CentreOfGravityOver(const float* profile, int size, int lo, int hi);

/// The profile's full width at half maximum above its background (the mean of the
/// minima left and right of i0), linearly interpolated at the two crossings; NaN if a
/// crossing is outside the profile.
double HalfMaximumWidth(const float* profile, int size, int i0);

/// One column's stripe centre: the pixel of the largest ridge height (PeakOptions::
/// ridge_gap_px) within half_window_px of any line, refined on the filtered profile.
struct StripePeak {
  double u_px{0.0};
  double v_px{0.0};
  float amplitude{0.0f};  ///< the filtered value at the peak pixel (chosen by its ridge height)
  bool saturated{false};  ///< the red channel is clipped at the peak
  /// Two surfaces about the stripe (PeakOptions::two_surface_min): +1 when the stripe
  /// lies on the upper one, whose end (its green + blue's change) is below the stripe's
  /// centre, within the centre of gravity's window (a load hanging just across the
  /// laser plane); -1 when it lies on the lower one (a block's face under a load's
  /// bottom edge); 0 with one surface.
  int surface_edge{0};
  /// Where the background's green + blue changes from one level to another across the
  /// centre of gravity's window, by its own change alone (two_surface_min, with the
  /// noise and neighbour tests of the two surfaces, but whatever the filtered levels):
  /// the boundary's row less the stripe's centre (px; negative above it), NaN with one
  /// background. A load's bottom edge along the stripe shows here even where the load
  /// and the face under it filter alike, and so do not split the centre of gravity.
  double background_edge_px{std::numeric_limits<double>::quiet_NaN()};
};

struct PeakOptions {
  double red_gain{2.0};        ///< k of the colour filter
  int half_window_px{6};       ///< search +- this many rows about the Radon line
  /// A profile pixel's ridge height: its value less the larger of the values this many
  /// rows above and below (RidgeFilter). The stripe (a few px wide) keeps its height;
  /// a lit surface's flat colour, a step between two surfaces and a broad glint do not.
  int ridge_gap_px{8};
  double min_amplitude{12.0};  ///< of the ridge height at the peak
  /// Peaks below this fraction of the 90th percentile of the columns' peaks are dropped.
  double relative_amplitude{0.3};
  PeakEstimator estimator{PeakEstimator::kCentreOfGravityWide};  ///< chosen by measured error (docs/perception.md)
  /// The wide centre of gravity's window chosen per frame among 1, 1.5, 2 and 2.5 times
  /// the stripe's width, by the rows' scatter about local lines (FindStripePeaks).
  bool choose_window{true};
  /// Two surfaces about the stripe: where the green + blue (the scene without the
  /// laser) of the background above the stripe and below it differ by two_surface_min
  /// (DN; 0: off) and the filtered levels by two_surface_filtered_min, not as more or
  /// less laser light would change them (the filtered under twice the green + blue's
  /// change the same way round), as under a load's bottom edge running along the stripe:
  /// a pixel's ridge height takes the level of the neighbour whose green + blue it
  /// shares, and the centre of gravity's baseline is split where the green + blue
  /// changes, instead of one level for both. A red load's face over a block's stripe
  /// otherwise loses the stripe or pulls its peaks 1-3 px toward the load (0.1-0.3 m of
  /// range at 4 m), and a load's stripe over a block's face 0.3-1 px the other way (its
  /// range 2-6 cm too deep at 3.4-4 m: a load hanging that far in front of a hidden
  /// block reads at the block's place). Columns with one surface about the stripe are
  /// read as without it.
  double two_surface_min{20.0};
  double two_surface_filtered_min{10.0};
  /// A pixel takes one side's level only when its green + blue is within this fraction
  /// of the sides' difference from that side's, or outside the two (a stripe's
  /// cross-talk); between them and farther from both it is on their boundary and takes
  /// the larger level (0.5: the nearer side's whenever between).
  double two_surface_member_fraction{0.25};
  /// The centre of gravity's split also needs: at least two_surface_neighbours of the
  /// column's four nearest columns (+-2, adjacent in the image) to see the same change
  /// (a surface boundary runs along the stripe, noise on the sides' few pixels does not;
  /// 0: each column by itself), and both changes to reach two_surface_noise_sigmas times
  /// the frame's pixel noise in that channel (the robust std of the differences between
  /// the two pixels of one side, over sqrt 2, over the frame's columns; 0: off), so that
  /// on a noisy sensor the thresholds rise with its noise (scenarios/paper.json: 30-42
  /// DN on the filtered levels against the default's 16-17, at 4 times).
  int two_surface_neighbours{2};
  /// The filtered change (and its ratio to the green + blue's) is the mean over the
  /// column and its neighbours within this many columns whose green + blue changes the
  /// same way (0: the column's own).
  int two_surface_average_px{2};
  double two_surface_noise_sigmas{4.0};
  /// A clipped profile between two surfaces (as above): its centre is the midpoint of
  /// its two flanks' crossings of half the lower side's clipped height, each pixel less
  /// its own side's level. The centre of gravity over the clipped plateau less one
  /// level for both sides moves 0.5-0.9 px toward the brighter side (a load's face over
  /// a block's stripe at 1 m: 1.5 mm of range, enough to split the face's segment).
  bool saturated_two_surface_crossings{true};
  void Validate(const std::string& name = "peaks") const;
};

/// In every column of `roi`, the filtered pixel of the largest ridge height within
/// +-half_window of any of `lines` (given in frame coordinates), refined to sub-pixel (a column has at
/// most one laser hit, so one peak). Saturated peaks (two or more clipped red pixels)
/// keep the wide centre of gravity when that is the estimator (the clipped profile stays
/// symmetric); otherwise they use Blais-Rioux, or the clipped plateau's centre where
/// that is undefined.
std::vector<StripePeak> FindStripePeaks(const cv::Mat& bgr, const Roi& roi, const std::vector<StripeLine>& lines,
                                        const PeakOptions& options = {});

}  // namespace palletdock::perception
