/// @file
/// Perception end to end (BRIEF section 5): one BGR frame (and optionally the predicted
/// pallet pose from the belief) -> an Observation: the pose hypotheses of the pallet,
/// one per plausible association of stripe segments to front blocks, each refined by
/// the Ceres pallet-front fit (front_fit.h) with its covariance and log-likelihood.
///
/// Steps: colour filter and ROI, Radon line, per-column sub-pixel peaks (stripe.h);
/// triangulation with covariance R_i and a weighted regression of the front line;
/// segments at range jumps, gaps, bends and stripe brightness jumps; vertical edges
/// of the intensity (green + blue) image where the hypothesis predicts a block's sides; association hypotheses (every
/// order-preserving assignment of candidate segments to the blocks, hidden blocks allowed, plus missed bevels); a fit
/// per hypothesis; the hypotheses ranked by log-likelihood.
///
/// Log-likelihood of a hypothesis, relative to every candidate segment being clutter (the
/// same data under every hypothesis, so they compare). Each hypothesis explains every
/// segment's samples by a line, so the per-sample terms cancel and the comparison is
/// between the segments' summaries (each one's line at its centroid, with covariance):
///   for each assigned segment: log p(width | its block) - log p(width | clutter)
///     (flat over the face with or without bevels, Gaussian shoulders; clutter uniform
///     over the candidate widths)
/// + for each assigned segment after the first: log N of its spacing from its
///   neighbour, against a clutter segment placed uniformly over the ROI's lateral and
///   depth spans and directions; and for all assigned segments jointly, the log-density
///   of their lines' offsets and directions about one common front line (coplanarity
///   and parallelism: the others given the first, each line's variance plus half the
///   systematic terms)
/// + for each edge the fit used: log N(r; sqrt(edge sigma^2 + edge_systematic_px^2))
///   against lying anywhere in its gate (for an edge read as either end of a bevel,
///   the std adds half the bevel's image length and the window its whole length)
/// + log_hidden per block left unassigned although it would be in the image, or
///   log_occluded when a nearer surface covers most of its columns, or, when likelier,
///   log_occluder_prior with an unassigned block-sized segment over its columns scored as
///   the occluder (at its face or up to occluder_depth_span_m in front, parallel to it)
///   instead of as clutter
/// + log_missed_bevel per block side whose only edge is the flat face's end
/// + log_missing_edge per assigned block side without an image edge
/// + per assigned block's inner side, log P(deck edge at the side, only beyond it, or
///   none | block) - log P(. | clutter) (not read where a load covers the board over the
///   segment), per assigned block's side found or not for the floor band, and per
///   occluder's side both with P(. | load) (deck_band_evidence, floor_band_evidence)
/// + with two or more assigned segments, their appearance: each one's reflectance and
///   face colour against the medoid segment's (appearance_evidence).
/// The first assigned segment's place is the pose itself: the estimator scores it
/// against its prediction. Hypotheses are ranked by this log-likelihood plus, when a
/// prior is given, the log-density of their pose under it; log_likelihood itself never
/// contains the prior, so that the estimator does not count it twice.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "palletdock/model/camera.h"
#include "palletdock/model/gaussian.h"
#include "palletdock/model/measurement_model.h"
#include "palletdock/model/observation.h"
#include "palletdock/model/pallet.h"
#include "palletdock/perception/front_fit.h"
#include "palletdock/perception/stripe.h"

namespace palletdock::perception {

/// The weighted regression x = a + b y of laser points (vehicle frame) with
/// per-point covariances: the front's distance and orientation (BRIEF step 4).
struct FrontLine {
  bool valid{false};
  double distance_m{0.0};                               ///< a: x at y = 0
  double slope{0.0};                                    ///< b = dx/dy
  double theta_rad{0.0};                                ///< the front's orientation as the pallet's theta: -atan(b)
  Eigen::Matrix2d covariance{Eigen::Matrix2d::Zero()};  ///< of (a, b)
};
FrontLine FitFrontLine(const std::vector<Eigen::Vector2d>& points_V, const std::vector<Eigen::Matrix2d>& covariances);

/// The angle between the pallet's front normal (towards the vehicle) and the line of
/// sight from the camera at camera_V to the front block centred at block_center_y_m
/// (pallet frame), under the pose X_VP: 0 when the block faces the camera.
double FrontViewAngleRad(const Pose2& X_VP, double block_center_y_m, const Eigen::Vector2d& camera_V);

/// An intensity edge near a segment end.
struct ImageEdge {
  bool found{false};
  double u_px{0.0};
  double strength{0.0};  ///< |horizontal gradient| summed over the band of rows
};

/// A run of neighbouring stripe samples without a range jump: a candidate block face.
struct Segment {
  int first{0};  ///< index of its first (leftmost, smallest u) peak
  int last{0};   ///< and its last
  double u_left_px{0.0};
  double u_right_px{0.0};
  double width_m{0.0};    ///< distance between its end points
  double depth_m{0.0};    ///< mean forward distance (vehicle x)
  bool truncated{false};  ///< cut by the ROI's or the image's side
  bool candidate{false};  ///< of a block's size, and not truncated
  int Samples() const { return last - first + 1; }
};

struct PerceptionOptions {
  double red_gain{2.0};  ///< k of k R - G - B
  RadonOptions radon{};
  PeakOptions peaks{};
  double roi_n_sigma{3.0};
  int min_points{10};          ///< fewer stripe samples: too_few_points
  int max_lines{3};            ///< Radon lines searched for the stripe (surfaces at several ranges)
  /// With a prior, the stripe's line on the pallet front at the prior's mean is searched
  /// too, unless a Radon line runs within prior_line_merge_px of it over the front's
  /// columns: loads' stripes before the pallet can pull every Radon line off the front's.
  bool search_prior_stripe_line{true};
  double prior_line_merge_px{2.0};
  /// A jump of forward distance between neighbours splits a segment when larger than
  /// this and than gate_sigmas stds of the two samples' range difference.
  double range_jump_m{0.03};
  double amplitude_jump{3.0};  ///< a stripe brightness ratio between neighbours splitting a segment (side faces)
  double bend_chi2{50.0};      ///< a run is split where two lines fit better by this (in range variances)
  double bend_min_rad{0.35};   ///< and differ in direction by more than this (bevels 45 deg, sides 90 deg)
  /// The bend test adds the t^2 of the change in mean log stripe amplitude at the split
  /// (a side face, lit at a grazing angle, is dimmer than the front face).
  bool bend_amplitude_evidence{true};
  int max_column_gap{2};       ///< missing columns tolerated inside a segment
  /// Drop a lone column whose range jumps from both neighbours (beyond the split's
  /// threshold, the same way) while they agree: a peak's outlier, not a surface.
  bool drop_lone_spikes{true};
  double min_segment_m{0.03};  ///< shorter segments cannot be a block's face
  double max_segment_m{0.25};
  double edge_min_strength{60.0};  ///< of the summed gradient (DN x rows)
  /// A segment's width about its block's: this (bevels seen in part) and width_sigma_px
  /// of the ends' footprint at the segment's depth, in quadrature, and the pallet's
  /// wear (width_wear_sigma_m), which moves the width and each bevel: once at the full
  /// width, three times in quadrature at the flat face's.
  double width_sigma_m{0.005};
  double width_sigma_px{1.5};
  double width_wear_sigma_m{-1.0};  ///< negative: the pallet's wear_sigma_m
  /// Each hypothesis carries the covariance of the pose its first assigned block gives
  /// alone (PoseHypothesis::anchor_covariance), and the ranking scores the pose under
  /// the prior with it: the log-likelihood already scores the other blocks given that
  /// one, and the fit's covariance would count them again, rigidly.
  bool anchor_scoring{true};
  double spacing_sigma_m{0.015};   ///< a segment midpoint's distance to another about theirs
  /// The systematic part of a segment's offset from its neighbour's line (saturation,
  /// calibration), added to the variance of the two lines' summaries.
  double coplanar_sigma_m{0.005};
  double parallel_sigma_rad{0.02};  ///< the same for the angle between the two lines
  double gate_sigmas{4.0};
  double log_hidden{-4.6};        ///< log P(a block in view is not seen, nothing in front of it)
  double log_occluded{-0.5};      ///< log P(a block in view is not seen behind a nearer surface)
  /// How far in front of the pallet's front an occluder's face (a hanging load, an
  /// object) may stand; its depth is taken as uniform over this span.
  double occluder_depth_span_m{0.10};
  /// log P(a block in view is hidden behind a block-sized surface standing within
  /// occluder_depth_span_m in front of it) (log_occluded is for the surfaces that
  /// the block's own face cannot explain). NaN: the log of the pallet description's
  /// load_cover_probability (0.01 unless the scenario says otherwise).
  double log_occluder_prior{std::numeric_limits<double>::quiet_NaN()};
  double log_missed_bevel{-0.7};  ///< log P(a bevel's outer edge is not found) (a dark bevel often is not)
  /// A block side with one image edge: fit it as either end of the bevel
  /// (EdgeKind::kEitherEnd) instead of choosing one reading per hypothesis.
  bool either_end_for_single_edges{true};
  /// Such an edge is scored at its residual with half the span between the nominal
  /// bevel's two ends in quadrature, as the fit weighs it (false: the fitted bevel's
  /// span, which a bevel fitted to nothing makes zero, scoring the edge it was fitted
  /// with as an outlier by up to hundreds of nats).
  bool either_end_nominal_spread{true};
  /// Fit each assigned block's stripe ends (where the laser leaves its chamfers, the
  /// bevels' outer ends) as features of std stripe_end_sigma_px.
  bool stripe_end_features{true};
  double stripe_end_sigma_px{0.5};
  /// The walk out to a stripe end crosses up to max_column_gap columns without a sample
  /// on the block (no peak, a lone outlier dropped, another surface's peak); false: it
  /// stops at the first.
  bool stripe_end_across_gaps{true};
  /// Where the stripe leaves the block's depth at its end (no sample within range_jump_m
  /// of it in the next max_column_gap + 1 columns), an image edge read on that side
  /// further out than the end by more than this is not the block's: the laser leaves the
  /// block at its bevel's outer end. A large value turns this off. Only where the end
  /// sample's range std is at most stripe_end_gate_max_range_sigma_m: on a noisy sensor
  /// the walk to the end stops short at samples scattered off the chamfer's depth.
  double stripe_end_edge_gate_px{2.0};
  /// 0.005 until stop 35: this sensor's range std passes it below about 3.2 m, and at
  /// 3.5-4 m on a worn pallet an outer block's side face's far edge (3.8 px outside its
  /// corner at 4 m, as far as the nominal bevel's two ends are apart) was read as the
  /// bevel's outer end (worn accuracy at 3.5 m: 27 of 500 frames with y more than 4 stds
  /// off, 1 with 0.010).
  double stripe_end_gate_max_range_sigma_m{0.010};
  /// Where the sample next to a stripe's end is a lone one (off the end's depth by more
  /// than range_jump_m and unlike the sample after it), whether the stripe goes on is
  /// read from the sample after it (within 2.5 px of the end). false: from the lone one.
  bool stripe_end_skips_lone_sample{true};
  double log_missing_edge{-2.0};  ///< log P(no image edge at an assigned block's side)
  /// Evidence of a horizontal band of the image at each side of an assigned block or an
  /// occluder: a vertical edge is found there when the mean over the band's rows of
  /// |d/du (G + B)| (Sobel / 8, DN) reaches band_edge_min within band_edge_half_window_px
  /// of the side's column (the segment's end, moved by the image's drift of a vertical
  /// edge), and is scored as log P(found or not | block or load) - log P(. | clutter),
  /// with the rates below (measured, docs/perception.md).
  double band_edge_min{5.0};
  int band_edge_half_window_px{4};
  /// The deck's front board (block top to deck top) runs over the blocks: above a
  /// block's inner side it shows no vertical edge, above a load hanging in front of the
  /// pallet its sides' edges. A block's side at the board's end (the outer blocks' outer
  /// sides) carries no such evidence and is skipped.
  /// An edge within deck_near_half_window_px of the side's column is the side's own
  /// (rates deck_edge_rate_*); one only further out, within band_edge_half_window_px, a
  /// neighbour's side, such as a load's beside a block (rates deck_far_edge_rate_*).
  /// A near window as wide as the whole makes it the two outcomes, found or not.
  bool deck_band_evidence{true};
  int deck_near_half_window_px{2};
  double deck_edge_rate_block{0.04};
  double deck_edge_rate_load{0.9};
  double deck_edge_rate_clutter{0.7};
  double deck_far_edge_rate_block{0.04};
  double deck_far_edge_rate_load{0.015};
  double deck_far_edge_rate_clutter{0.03};
  /// The rates of a segment whose stripe another surface covers just above
  /// (above_stripe_covered_fraction): that surface, not the segment's, hangs over the
  /// board, and its sides may lie anywhere (measured, docs/perception.md). The far rate
  /// of a covered load is deck_far_edge_rate_load.
  double deck_edge_rate_block_covered{0.25};
  double deck_far_edge_rate_block_covered{0.07};
  double deck_edge_rate_load_covered{0.5};
  /// An edge beyond the near window is read as the side's own where the segment's
  /// surface runs on past its end (the stripe within range_jump_m of its depth in one of
  /// the next two columns): the segment was split there, not ended at a side.
  bool deck_far_own_where_surface_runs_on{true};
  /// The board is read only where it is seen: where a horizontal edge (at
  /// above_stripe_edge_min) shows over a segment's middle half between the stripe and
  /// board_cover_margin_m under the deck's top, something hangs over the board above
  /// the segment (a load's bottom), and the band at its sides shows that object's sides:
  /// no deck evidence is read there.
  bool board_seen_check{true};
  double board_cover_margin_m{0.008};
  /// The floor band (floor_band_bottom_m to floor_band_top_m above the floor, below any
  /// hanging load's bottom): a block's sides reach the floor, a load's do not.
  bool floor_band_evidence{true};
  double floor_band_bottom_m{0.002};
  double floor_band_top_m{0.016};
  double floor_edge_rate_block{0.95};
  double floor_edge_rate_load{0.4};
  double floor_edge_rate_clutter{0.7};
  /// A load hiding a block hangs over the block's face, which reaches the floor below it:
  /// an occluder's end within band_edge_half_window_px of the hidden block's side shows
  /// that side in the floor band, scored with the block's rate instead of the load's.
  bool floor_band_at_hidden_sides{true};
  /// Below the stripe: a block's face runs unbroken from the floor to the deck, while a
  /// load hanging across the laser plane ends a little below it, over whatever stands
  /// behind (a hidden block's face, a pocket, the floor). Per candidate segment, over the
  /// middle half of its columns, the rows from below_stripe_clearance_px under the stripe
  /// down to floor_band_top_m above the floor, resampled to one count per column: the
  /// mean of G + B per row, and the largest change between the rows one apart on either
  /// side, halved. A horizontal edge is found when that reaches below_stripe_edge_min
  /// (DN), read where the band spans at least below_stripe_min_rows rows, and scored as
  /// log P(found or not | block or load) - log P(. | clutter) with the rates below
  /// (measured, docs/perception.md): per assigned segment with the block's rate, per
  /// occluder with the load's. An edge nearer the stripe than the clearance is found
  /// too when at least below_stripe_window_fraction (0: never) of the middle half's
  /// samples lie on a surface that ends below the stripe within the centre of gravity's
  /// window (StripePeak::surface_edge +1, PeakOptions::two_surface_min): a load whose
  /// bottom edge runs just under its own stripe, which at 3-4 m is most of the loads the
  /// band below misses.
  /// A block's stripe under a background step: a load's bottom edge or other surface
  /// boundary running just above or below the stripe shifts the peaks' rows (up to 2-3
  /// px at 4 m, where the clean rows are within 0.03 px), by the same amount along the
  /// whole face, which the rows' noise model does not hold. Per candidate segment, the
  /// median over its samples of |mean G + B over background_step_rows rows from
  /// background_step_gap_px above the peak - the same below|; at background_step_min
  /// (DN) or more that segment's stripe carries its shared row error in every fit (below).
  bool background_step_exclusion{true};
  int background_step_gap_px{4};
  int background_step_rows{3};
  double background_step_min{20.0};
  /// Stops 22-26: a hypothesis's fit left a stepped stripe's samples out (its edges
  /// stay) when another block it assigns has a clean stripe. Without that stripe an
  /// outer block's depth is the edges' alone and a pair's heading can be far off with a
  /// small reported std (clutter consistency trial seed 17 at 4 m: 193 mrad against 20);
  /// kept with its shared row error (below) the pose holds it (19 mrad against 65).
  bool stepped_stripe_left_out{false};
  /// A stepped stripe's rows' shared error is fitted as its own: an offset and an
  /// end-to-end tilt with these stds (StripeSample::common_row_sigma_px,
  /// common_tilt_sigma_px), as measured on block faces under a step against the frames'
  /// truth (docs/perception.md).
  double stepped_row_sigma_px{0.3};
  double stepped_tilt_sigma_px{0.25};
  bool below_stripe_evidence{true};
  int below_stripe_clearance_px{4};
  int below_stripe_min_rows{4};
  double below_stripe_edge_min{3.0};
  double below_edge_rate_block{0.02};
  double below_edge_rate_load{0.8};
  double below_edge_rate_clutter{0.7};
  double below_stripe_window_fraction{0.25};
  /// Above the stripe: a block's face ends at the deck's top (the board over it is flush
  /// and of the same wood), where the deck's top face, a load standing back on it or the
  /// background begins; a load hanging across the laser plane runs on unbroken to its
  /// box's top, at least 0.15 m higher. Per candidate segment, as below the stripe but
  /// over the rows from below_stripe_clearance_px above the stripe up to
  /// above_stripe_margin_m over the deck's top: an edge is found at above_stripe_edge_min
  /// (DN) and scored with the rates below (measured, docs/perception.md).
  bool above_stripe_evidence{true};
  double above_stripe_margin_m{0.012};
  double above_stripe_edge_min{3.0};
  double above_edge_rate_block{0.93};
  double above_edge_rate_load{0.08};
  double above_edge_rate_clutter{0.12};
  /// A segment whose stripe lies under another surface's end (StripePeak::surface_edge
  /// -1) in at least this fraction of its middle half's samples (> 1: never) sees that
  /// surface above the stripe, a load hanging in front of it, not its own: the
  /// evidence above the stripe says nothing of what the segment is and is not scored,
  /// and the deck's board at its sides is read with the covered rates
  /// (deck_edge_rate_*_covered).
  double above_stripe_covered_fraction{0.5};
  /// Such a segment's appearance: its face's colour, read above the stripe, is not
  /// read, and its reflectance's ridge is taken against the row below the peak alone
  /// (false: as any segment's).
  bool covered_appearance_below{true};
  /// The stripe lies under another surface's end also where the background's green +
  /// blue alone changes above the stripe's centre (StripePeak::background_edge_px < 0):
  /// a load whose face filters as the block's under it does not split the centre of
  /// gravity, and so sets no surface_edge, but hangs over the board and the face all
  /// the same.
  bool covered_by_background_edge{true};
  /// A background boundary just below the stripe's centre, by less than this (0 <=
  /// StripePeak::background_edge_px < it; 0: never), does not tell which surface the
  /// stripe lies on: a load's bottom edge along a block's stripe centre (the default
  /// renderer spills the stripe's light onto the load's rows, docs/sim-render.md) and
  /// a load's own stripe just over its bottom edge look alike. Such samples do not count
  /// as on a surface ending below the stripe (below_stripe_window_fraction). A segment
  /// with at least above_stripe_covered_fraction of its middle half's samples so is not
  /// scored above the stripe (the rows there are the load's under either reading), read
  /// as a block its deck's board has the covered rates (that load hangs over it), and
  /// below the stripe it is a third outcome, with the rates centre_boundary_rate_*
  /// (measured on clutter frames at 2.5-4 m: 0.002 of block faces, 0.020 of loads;
  /// docs/perception.md). Above the centre the two are as often seen (0.0075 and
  /// 0.0068) and the stripe is read as under the load (covered_by_background_edge).
  double boundary_at_centre_px{0.5};
  double centre_boundary_rate_block{0.002};
  double centre_boundary_rate_load{0.02};
  double centre_boundary_rate_clutter{0.02};
  /// The bands read for a horizontal edge above and below the stripe (and over the
  /// board) leave out the columns where a glint clips green and blue, and those within
  /// this many columns of one (negative: off): a glint's flank on a load's face reads as
  /// the face's top edge (docs/perception.md step 11).
  int band_glint_margin_px{3};
  /// Appearance: the front blocks of one pallet are the same wood under the same laser,
  /// so the segments a hypothesis assigns to blocks should look alike, while a load or
  /// other clutter taken for a block need not. Per assigned segment, two features: the
  /// stripe's reflectance (log of the median ridge height of its unsaturated peaks times
  /// their range) and the face's colour in ambient light just above the stripe (medians
  /// of log B/G and log R/G), each scored about the assigned segments' median as
  /// (1 - outlier) N(r; sigma) + outlier N(r; clutter) against N(r; clutter); no
  /// evidence with fewer than two segments. Rates measured, docs/perception.md.
  bool appearance_evidence{true};
  double colour_sigma{0.03};               ///< of a block face's log B/G and log R/G about another's
  double colour_clutter_sigma{0.3};        ///< of clutter's about a block's
  double colour_outlier_rate{0.07};        ///< a block face's colour covered by a load above the stripe
  double reflectance_sigma{0.05};          ///< of a block's log reflectance (floor; plus its samples' scatter)
  double reflectance_clutter_sigma{0.4};   ///< of clutter's about a block's
  double reflectance_outlier_rate{0.03};
  int colour_stripe_clearance_px{4};       ///< colour read from this many rows above the stripe's centre
  double edge_gate_px{1.5};       ///< an image edge is associated within this of its prediction
  /// Added in quadrature to the edge noise when an edge's residual scores its hypothesis.
  double edge_systematic_px{0.5};
  int max_hypotheses{12};         ///< fitted association hypotheses (before bevel variants)
  /// With two or more blocks assigned, the fit starts from the heading of their
  /// segments' common front line (fixed over the blocks' spacing) instead of the front
  /// line through the samples kept, which may be one short segment's.
  bool start_heading_from_segment_lines{true};
  double plausible_nats{30.0};    ///< hypotheses further below the best are not fitted
  /// A fitted pose that turns an assigned block's front further than this from the
  /// camera (the angle between the face's normal and the line of sight to it) is not a
  /// reading of the pallet's front: a stripe that foreshortened would not be block-wide.
  double max_view_angle_rad{1.309};  // 75 deg
  double ambiguity_nats{2.3};     ///< best less than this above the second: ambiguous
  /// 1/(m^2 rad): the density of a false reading's pose about the pallet (a load taken
  /// for a block), as EstimatorOptions::clutter_density. With a prior, "none of them"
  /// is ranked against the hypotheses' ranks (their log-likelihoods plus their poses'
  /// log-densities under the prior) with it (PerceptionDetails::none_rank).
  double false_reading_density{30.0};
  /// "None of them" takes the best hypothesis's pose for a false reading made by its
  /// first assigned segment, the one that pose rests on, and the consumer adds that
  /// reading's density (false_reading_density, EstimatorOptions::clutter_density). That
  /// segment read as a load hiding a block has its placement density in
  /// none_log_likelihood already. So with this set, the segment read that way takes
  /// log_place_clutter less log false_reading_density with it (its placement in place of
  /// the false reading's density), and "none" is the likelier of that and the segment not
  /// an occluder. false: both densities counted.
  bool none_anchor_once{true};
  /// Where a block's side face is in view and the stripe runs on from its face onto it
  /// (two or more samples beyond the segment's end, deeper than the face by more than
  /// the bevel plus 3 wears and 5 mm, and by less than the block's depth plus 2 cm), the
  /// last of them marks where that face is seen to end: an image edge outside it, or
  /// nearer to it than to both predicted bevel ends, is not taken for the side's bevel
  /// or flat end. false: the pose's prediction of that far end alone (until stop 28).
  bool side_face_samples_bound_edges{true};
  /// The stripe's end on a block side (EdgeKind::kBevelOuter) is walked outward over the
  /// samples on the block's chamfer; a segment split off at a bend that runs along the
  /// block's depth (five or more samples whose depth changes by more than 2.414 times
  /// their lateral change, 5 mm and 4 range stds) is the side face's, and the walk stops
  /// before it: the stripe runs on there, so no end is read. false: the side face's
  /// samples pass the chamfer's depth test and their far end is read as the bevel's outer
  /// end (clutter 1 m: a worn block read 6.7 mm too wide with 2.0 and 2.4 cm bevels, at
  /// 9 nats of size prior, and left out).
  bool side_face_stops_stripe_end{true};
  /// A stripe end is not read where the stripe runs on, hidden from the camera, under a
  /// nearer surface: the green + blue this many rows above and below the stripe over
  /// the end's last four samples differ by 20 DN or more, and the mean green + blue
  /// 2-5 columns beyond the end, at the row the last samples' slope runs on to, is
  /// within a quarter of that difference of the one above. A load's face hanging just
  /// over the laser plane in front of a block hides the stripe where it climbs the
  /// bevel (deeper, so higher in the image) above the face's bottom edge (clutter 1 m
  /// frame 6: the end read 14 px inside the block's side, y 4.8 mm off against a std of
  /// 0.31 mm). 0: off.
  int stripe_end_occlusion_rows{4};
  /// With a prior whose heading variance is below the fit's (one far block read), the
  /// blocks a hypothesis leaves unassigned are scored (hidden, occluded by a segment, or
  /// behind a nearer surface) at the pose the fit and the prior give together, the two
  /// combined by their information, instead of at the fit's own pose. Clutter 4 m frame
  /// 31: the right block alone fits 292 mrad off (std 117); at that heading its
  /// neighbours' places miss the loads hiding them, cost 9.2 nats as hidden, and "none"
  /// ranks first. The observation's poses and covariances are the fits'. false: the fit's
  /// pose (until stop 29).
  bool score_unassigned_with_prior{true};
  FrontFitOptions fit{};

  /// @throws ValidationError naming the field.
  void Validate(const std::string& name = "perception") const;
};

/// What the pipeline saw on the way, for tests and studies.
/// A hypothesis's log-likelihood (relative to every candidate segment being clutter)
/// term by term, as docs/perception.md step 11 lists them; `Sum()` is the
/// hypothesis's `log_likelihood`.
struct LikelihoodTerms {
  double geometry = 0.0;       ///< widths, spacings and the common front line
  double size_prior = 0.0;     ///< the fitted sizes' log prior
  double edges = 0.0;          ///< the fit's image edges at their residuals
  double missing_edges = 0.0;  ///< assigned sides without an edge
  double deck = 0.0;           ///< the deck's board over assigned inner sides
  double floor = 0.0;          ///< the floor band at assigned sides
  double below = 0.0;          ///< the face below the stripe of assigned segments
  double above = 0.0;          ///< the face above the stripe of assigned segments
  double appearance = 0.0;     ///< reflectance and colour of the assigned segments
  double unseen = 0.0;         ///< blocks left unassigned: log_hidden or log_occluded
  double occluders = 0.0;      ///< blocks left unassigned, explained by an occluder
  double missed_bevels = 0.0;  ///< sides seen only at their flat end
  double Sum() const {
    return geometry + size_prior + edges + missing_edges + deck + floor + below + above + appearance + unseen +
           occluders + missed_bevels;
  }
};

struct PerceptionDetails {
  Roi roi{};
  std::vector<StripeLine> lines{};  ///< the Radon lines searched, strongest first, frame coordinates
  std::vector<StripePeak> peaks{};
  std::vector<Eigen::Vector2d> points_V{};  ///< triangulated peaks (NaN where above the horizon)
  int dropped_spikes{0};  ///< lone outlier columns taken out of peaks (drop_lone_spikes)
  FrontLine front{};
  std::vector<Segment> segments{};
  std::vector<FrontFitResult> fits{};  ///< parallel to the observation's hypotheses
  std::vector<std::vector<EdgeFeature>> edges{};  ///< the image edges each fit used, parallel to fits
  std::vector<LikelihoodTerms> terms{};            ///< each hypothesis's log-likelihood by term, parallel to fits
  LikelihoodTerms none_terms{};                    ///< the same for "none of them" (Observation::none_log_likelihood)
  /// The first hypothesis's rank (its log-likelihood plus, with a prior, its pose's
  /// log-density under it less 1.5 log 2 pi), and "none of them"'s on the same scale
  /// (PerceptionOptions::false_reading_density); NaN until ranked.
  double best_rank{std::numeric_limits<double>::quiet_NaN()};
  double none_rank{std::numeric_limits<double>::quiet_NaN()};
  /// Per segment, the strongest horizontal edge of the face below the stripe
  /// (PerceptionOptions::below_stripe_evidence; DN of G + B per row); NaN where not read.
  std::vector<double> below_stripe_edge{};
  /// Per segment, the fraction of its middle half's samples on a surface that ends just
  /// below the stripe (StripePeak::surface_edge +1); NaN where not read.
  std::vector<double> surface_ends_below{};
  /// Per segment, the fraction of its middle half's samples on a surface under another's
  /// end just above the stripe (StripePeak::surface_edge -1); NaN where not read.
  std::vector<double> surface_ends_above{};
  /// Per segment, the fraction of its middle half's samples with a background boundary
  /// just below the stripe's centre (PerceptionOptions::boundary_at_centre_px); NaN where
  /// not read.
  std::vector<double> boundary_at_centre{};
  /// Per segment, the strongest horizontal edge of the face from above the stripe to
  /// just over the deck's top (PerceptionOptions::above_stripe_evidence); NaN where not read.
  std::vector<double> above_stripe_edge{};
  /// Per segment, the strongest horizontal edge of the face from above the stripe to
  /// board_cover_margin_m under the deck's top (PerceptionOptions::board_seen_check);
  /// NaN where not read.
  std::vector<double> board_cover_edge{};
  /// Per segment, the median |background step| across its stripe (DN of G + B;
  /// PerceptionOptions::background_step_exclusion); NaN where not read.
  std::vector<double> background_step{};
};

class Perception {
 public:
  /// @throws ValidationError if a description or the options are invalid.
  Perception(const CameraParams& camera, const PalletDescription& pallet, const SensorNoise& noise,
             const PerceptionOptions& options = {});

  /// One frame -> one observation; never throws on image content (a bad image is a
  /// status). `prior` (vehicle frame) sets the ROI.
  /// @throws ValidationError if `prior` is given and invalid.
  Observation Process(const cv::Mat& bgr, const std::optional<Gaussian3>& prior = std::nullopt,
                      PerceptionDetails* details = nullptr) const;

  const RangeCamera& camera() const { return camera_; }
  const PalletDescription& pallet() const { return pallet_; }
  const PerceptionOptions& options() const { return options_; }

 private:
  RangeCamera camera_;
  PalletDescription pallet_;
  SensorNoise noise_;
  PerceptionOptions options_;
};

}  // namespace palletdock::perception
