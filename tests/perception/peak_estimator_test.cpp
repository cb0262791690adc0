// The three sub-pixel stripe-centre estimators compared by measured error on synthetic
// Gaussian profiles (sigma 1.2 px, the renderer's), pixel-integrated, with read noise
// and 8-bit quantisation; the comparison that chose PeakOptions' default estimator.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include <opencv2/core.hpp>

#include "palletdock/perception/stripe.h"

namespace palletdock::perception {
namespace {

// A Gaussian of unit peak and std sigma (px) centred at `centre`, averaged over pixel i
// (the pixel's area average, as the renderer integrates it).
double PixelGaussian(int i, double centre, double sigma) {
  const double a = (i - 0.5 - centre) / (std::sqrt(2.0) * sigma), b = (i + 0.5 - centre) / (std::sqrt(2.0) * sigma);
  return sigma * std::sqrt(3.14159265358979323846 / 2.0) * (std::erf(b) - std::erf(a));
}

// The stripe line through row `row0` at column 0 with slope dv/du.
StripeLine LineThrough(double row0, double slope) {
  StripeLine line;
  line.found = true;
  line.angle_rad = std::atan(slope);
  line.u0_px = 0.0;
  line.v0_px = 0.0;
  line.rho_px = row0 * std::cos(line.angle_rad);
  return line;
}

struct Error {
  double bias{0.0}, rms{0.0};
  int failed{0};
};

// n profiles with a true centre uniform in [-0.5, 0.5) px about pixel 8 of 17.
Error Measure(PeakEstimator e, double amplitude, double noise_dn, int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> centre(-0.5, 0.5);
  std::normal_distribution<double> noise(0.0, noise_dn);
  const double sigma = 1.2;
  Error out;
  double sum = 0.0, sum2 = 0.0;
  int ok = 0;
  for (int k = 0; k < n; ++k) {
    const double c = 8.0 + centre(rng);
    float f[17];
    for (int i = 0; i < 17; ++i) {
      // Pixel-integrated Gaussian (the pixel's area average).
      const double value = amplitude * PixelGaussian(i, c, sigma);
      f[i] = static_cast<float>(std::clamp(std::round(value + noise(rng)), 0.0, 255.0));
    }
    int i0 = 2;
    for (int i = 2; i < 15; ++i)
      if (f[i] > f[i0]) i0 = i;
    const double off = PeakOffset(f, 17, i0, e);
    if (!std::isfinite(off)) {
      ++out.failed;
      continue;
    }
    const double err = i0 + off - c;
    sum += err;
    sum2 += err * err;
    ++ok;
  }
  out.bias = sum / ok;
  out.rms = std::sqrt(sum2 / ok);
  return out;
}

TEST(PeakEstimator, BlaisRiouxHasTheSmallestWorstCaseErrorOnGaussianProfiles) {
  const PeakEstimator all[3] = {PeakEstimator::kCentreOfGravity, PeakEstimator::kGaussian3, PeakEstimator::kBlaisRioux};
  // Peak levels of the stripe from beyond 4 m (about 40 DN) to 1 m (about 220 DN), read noise 1.5 DN.
  for (double amplitude : {40.0, 80.0, 160.0, 220.0}) {
    Error err[3];
    for (int k = 0; k < 3; ++k) err[k] = Measure(all[k], amplitude, 1.5, 20000, 11);
    std::printf("amplitude %5.0f DN:", amplitude);
    for (int k = 0; k < 3; ++k)
      std::printf("  %s rms %.4f bias %+.4f (failed %d)", ToString(all[k]), err[k].rms, err[k].bias, err[k].failed);
    std::printf("\n");
    // 20000 profiles: each rms is known to ~0.5 % (1 / sqrt(2n)); the margins below are larger.
    const double best = std::min({err[0].rms, err[1].rms, err[2].rms});
    if (amplitude <= 160.0) {
      // Where the stripe is weak (far away) and the error matters, Blais-Rioux is best.
      EXPECT_LT(err[2].rms, 0.97 * err[0].rms) << amplitude;
      EXPECT_LT(err[2].rms, 0.97 * err[1].rms) << amplitude;
    }
    // Everywhere within 15 % of the best (at 220 DN the 3-point Gaussian is ~12 % better).
    EXPECT_LT(err[2].rms, 1.15 * best) << amplitude;
    EXPECT_EQ(err[2].failed, 0);
    for (int k = 0; k < 3; ++k) EXPECT_LT(std::abs(err[k].bias), 0.005) << ToString(all[k]) << " " << amplitude;
    // Its error stays below the row noise the measurement model assumes (0.1 px).
    EXPECT_LT(err[2].rms, 0.1) << amplitude;
  }
}

TEST(PeakEstimator, ReturnsNaNAtTheProfileBorder) {
  const float f[7] = {0, 1, 2, 3, 2, 1, 0};
  EXPECT_TRUE(std::isnan(PeakOffset(f, 7, 1, PeakEstimator::kGaussian3)));
  for (PeakEstimator e : {PeakEstimator::kCentreOfGravity, PeakEstimator::kGaussian3, PeakEstimator::kBlaisRioux})
    EXPECT_NEAR(PeakOffset(f, 7, 3, e), 0.0, 1e-12) << ToString(e);
  // A profile with its peak a quarter pixel right of index 3: each estimator moves right.
  const float g[7] = {0, 10, 60, 100, 80, 20, 0};
  for (PeakEstimator e : {PeakEstimator::kCentreOfGravity, PeakEstimator::kGaussian3, PeakEstimator::kBlaisRioux}) {
    const double off = PeakOffset(g, 7, 3, e);
    EXPECT_GT(off, 0.05) << ToString(e);
    EXPECT_LT(off, 0.5) << ToString(e);
  }
}


// A stripe bright enough to clip over a plateau of several rows, its centre drifting
// down across the columns: the wide centre of gravity must stay centred on the plateau
// (centred on the first clipped pixel, its window hung off the plateau's end and biased
// the row by up to half the plateau, by an amount that followed the brightness).
TEST(PeakEstimator, SaturatedPlateauKeepsItsCentre) {
  const int rows = 80, cols = 240;
  cv::Mat bgr(rows, cols, CV_8UC3, cv::Scalar(20, 20, 20));
  const double sigma = 1.2;
  std::vector<double> truth(cols);
  for (int u = 0; u < cols; ++u) {
    truth[u] = 38.0 + 0.013 * u;                // 3.1 px of drift over the image
    const double amplitude = 600.0 + 6.0 * u;   // plateaus of about 3 to 5 clipped rows
    for (int v = 0; v < rows; ++v) {
      const double value = amplitude * PixelGaussian(v, truth[u], sigma);
      bgr.at<cv::Vec3b>(v, u)[2] = static_cast<std::uint8_t>(std::clamp(std::round(20.0 + value), 0.0, 255.0));
    }
  }
  Roi roi{0, cols - 1, 10, rows - 11};
  const StripeLine line = LineThrough(38.0, 0.013);
  ASSERT_NEAR(line.RowAt(100.0), truth[100], 1e-6);
  const std::vector<StripePeak> peaks = FindStripePeaks(bgr, roi, {line}, PeakOptions{});
  ASSERT_GT(peaks.size(), static_cast<std::size_t>(cols * 9 / 10));
  int saturated = 0;
  double worst = 0.0;
  for (const StripePeak& p : peaks) {
    saturated += p.saturated;
    worst = std::max(worst, std::abs(p.v_px - truth[static_cast<int>(p.u_px)]));
  }
  EXPECT_EQ(saturated, static_cast<int>(peaks.size()));
  // Noise-free and symmetric: only the window's pixel quantisation remains.
  EXPECT_LT(worst, 0.1);
}

// A block's stripe on grey-brown wood, 200 columns, rows 41 + 0.004 u, and in the
// columns `load_over(u)` a red load's face (orange: bright under k R - G - B) ending
// 1.5 px above the stripe (as under a load's bottom edge hanging just over the laser
// plane, scene 7045); `noise_dn` of Gaussian noise per channel and pixel.
struct LoadEdgeFrame {
  static constexpr int kRows = 80, kCols = 200;
  cv::Mat bgr;
  std::vector<double> truth;
};
template <typename LoadOver>
LoadEdgeFrame RenderLoadEdge(LoadOver load_over, double noise_dn = 0.0, unsigned seed = 1,
                             cv::Vec3b load = {52, 94, 167}) {
  LoadEdgeFrame f;
  const cv::Vec3b wood(89, 111, 149);  // B, G, R as rendered
  f.bgr.create(LoadEdgeFrame::kRows, LoadEdgeFrame::kCols, CV_8UC3);
  f.truth.resize(LoadEdgeFrame::kCols);
  const double sigma = 1.2, amplitude = 70.0;
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_dn);
  for (int u = 0; u < LoadEdgeFrame::kCols; ++u) {
    f.truth[u] = 41.0 + 0.004 * u;  // 0.8 px of drift: the rows' pixel phase varies
    const double edge = load_over(u) ? f.truth[u] - 1.5 : -1.0;  // the load's bottom edge
    for (int v = 0; v < LoadEdgeFrame::kRows; ++v) {
      // Unit area times amplitude: about 23 DN of red at the peak.
      const double laser = amplitude * PixelGaussian(v, f.truth[u], sigma) / (sigma * std::sqrt(2.0 * 3.14159265358979323846));
      // The pixel's share of each surface (the edge inside a pixel mixes them).
      const double w_load = std::clamp(edge - (v - 0.5), 0.0, 1.0);
      cv::Vec3b& px = f.bgr.at<cv::Vec3b>(v, u);
      for (int ch = 0; ch < 3; ++ch) {
        const double base = w_load * load[ch] + (1.0 - w_load) * wood[ch];
        const double n = noise_dn > 0.0 ? noise(rng) : 0.0;
        px[ch] = static_cast<std::uint8_t>(std::clamp(std::round(base + (ch == 2 ? laser : 0.0) + n), 0.0, 255.0));
      }
    }
  }
  return f;
}

std::vector<StripePeak> Peaks(const LoadEdgeFrame& f, const PeakOptions& o) {
  const Roi roi{0, LoadEdgeFrame::kCols - 1, 10, LoadEdgeFrame::kRows - 11};
  return FindStripePeaks(f.bgr, roi, {LineThrough(41.0, 0.004)}, o);
}

// With one background level for both surfaces the ridge and the centre of gravity are
// pulled toward the load; with the level of the surface each pixel belongs to (by its
// green + blue), the row is the stripe's.
TEST(PeakEstimator, StripeJustUnderARedSurfaceKeepsItsRow) {
  const LoadEdgeFrame f = RenderLoadEdge([](int) { return true; });
  // The columns found and their mean row error.
  auto measure = [&](const PeakOptions& o) {
    const std::vector<StripePeak> peaks = Peaks(f, o);
    double sum = 0.0;
    for (const StripePeak& p : peaks) sum += p.v_px - f.truth[static_cast<int>(p.u_px)];
    return std::pair<int, double>(static_cast<int>(peaks.size()), peaks.empty() ? 0.0 : sum / peaks.size());
  };
  PeakOptions one_level;
  one_level.two_surface_min = 0.0;
  const auto [n_with, with] = measure(PeakOptions{});
  const auto [n_without, without] = measure(one_level);
  std::printf("two surfaces: %d columns, mean row error %.3f px; one level: %d columns, %.3f px\n", n_with, with,
              n_without, without);
  const int cols = LoadEdgeFrame::kCols;
  EXPECT_GT(n_with, cols * 9 / 10);
  EXPECT_LT(std::abs(with), 0.15);
  // One level: the ridge over wood is the stripe less the load's level, under the
  // amplitude floor in most columns, and the rest are pulled toward the load (above).
  EXPECT_LT(n_without, cols / 2);
  EXPECT_LT(without, -0.5);
}

// The centre of gravity's split needs a boundary running along the stripe and a step
// above the sensor's noise. A load's edge in every fifth column alone is not split
// (two_surface_neighbours); with each column by itself it is. Under 10 DN of noise per
// channel (the filtered level's pixel noise about 25 DN), the 90 DN step over every
// column is under four times the noise and not split (two_surface_noise_sigmas); without
// that condition the noise splits it in most columns.
TEST(PeakEstimator, IsolatedOrNoisyColumnsKeepOneLevel) {
  auto split = [](const std::vector<StripePeak>& peaks) {
    return static_cast<int>(std::count_if(peaks.begin(), peaks.end(), [](const StripePeak& p) { return p.surface_edge != 0; }));
  };
  const LoadEdgeFrame isolated = RenderLoadEdge([](int u) { return u % 5 == 0; });
  PeakOptions each_column;
  each_column.two_surface_neighbours = 0;
  const int split_isolated = split(Peaks(isolated, PeakOptions{}));
  const int split_each = split(Peaks(isolated, each_column));
  EXPECT_EQ(split_isolated, 0);
  EXPECT_GE(split_each, LoadEdgeFrame::kCols / 5 * 8 / 10);  // most of the 40 load columns

  const LoadEdgeFrame noisy = RenderLoadEdge([](int) { return true; }, 10.0);
  PeakOptions no_gate;
  no_gate.two_surface_noise_sigmas = 0.0;
  const std::vector<StripePeak> gated = Peaks(noisy, PeakOptions{}), ungated = Peaks(noisy, no_gate);
  std::printf("isolated: %d split (each column by itself %d); noisy: %d of %zu split (without the noise gate %d of %zu)\n",
              split_isolated, split_each, split(gated), gated.size(), split(ungated), ungated.size());
  EXPECT_LT(split(gated), static_cast<int>(gated.size()) / 20);
  EXPECT_GT(split(ungated), static_cast<int>(ungated.size()) / 2);
}

// A shaded surface over the stripe (a load's bottom edge 1.5 px above it): its green +
// blue 47 DN under the wood's, its filtered level only 17 DN over it, as under the
// clutter's loads at 3-4 m. One level for both (the mean of the window's sides) pulls
// the rows toward the load by about half a pixel; the filtered change, under a 20 DN
// threshold column by column, is over 10 DN as the mean of the five columns about each.
TEST(PeakEstimator, SmallFilteredStepOverAFaceIsStillTwoSurfaces) {
  const LoadEdgeFrame f = RenderLoadEdge([](int) { return true; }, 0.0, 1, cv::Vec3b(60, 93, 134));
  auto measure = [&](const PeakOptions& o) {
    const std::vector<StripePeak> peaks = Peaks(f, o);
    double sum = 0.0;
    int split = 0;
    for (const StripePeak& p : peaks) {
      sum += p.v_px - f.truth[static_cast<int>(p.u_px)];
      split += p.surface_edge != 0;
    }
    return std::tuple<int, int, double>(static_cast<int>(peaks.size()), split, peaks.empty() ? 0.0 : sum / peaks.size());
  };
  PeakOptions stop24;
  stop24.two_surface_filtered_min = 20.0;
  stop24.two_surface_average_px = 0;
  const auto [n_with, split_with, with] = measure(PeakOptions{});
  const auto [n_without, split_without, without] = measure(stop24);
  std::printf("averaged: %d columns, %d split, mean row error %.3f px; per column at 20 DN: %d, %d, %.3f px\n", n_with,
              split_with, with, n_without, split_without, without);
  const int cols = LoadEdgeFrame::kCols;
  EXPECT_GT(n_with, cols * 9 / 10);
  EXPECT_GT(split_with, n_with * 9 / 10);
  EXPECT_LT(std::abs(with), 0.1);
  EXPECT_LT(split_without, n_without / 10);
  EXPECT_LT(without, -0.3);

  // Under 1.4 DN of noise per channel the filtered change's noise gate (four times the
  // pixels' noise) is near the 17 DN step: column by column the sides' noise leaves some
  // columns under it, unsplit and biased; their mean over five columns splits them all.
  const LoadEdgeFrame noisy = RenderLoadEdge([](int) { return true; }, 1.4, 3, cv::Vec3b(60, 93, 134));
  PeakOptions own_column;
  own_column.two_surface_average_px = 0;
  auto split_of = [&](const PeakOptions& o) {
    const std::vector<StripePeak> peaks = Peaks(noisy, o);
    return std::pair<int, int>(
        static_cast<int>(std::count_if(peaks.begin(), peaks.end(), [](const StripePeak& p) { return p.surface_edge != 0; })),
        static_cast<int>(peaks.size()));
  };
  const auto [split_avg, n_avg] = split_of(PeakOptions{});
  const auto [split_own, n_own] = split_of(own_column);
  std::printf("noisy: averaged %d of %d split, own column %d of %d\n", split_avg, n_avg, split_own, n_own);
  EXPECT_GE(split_avg, n_avg * 95 / 100);
  EXPECT_LE(split_own, n_own * 90 / 100);
}

// A load whose face filters as the wood under it (k R - G - B within 1 DN) but whose
// green + blue is 25 DN under the wood's, its bottom edge 1.5 px above the stripe (a
// load hanging just over a block's stripe, as in clutter accuracy frame 254 at 3.5 m
// of seed 5): the centre of gravity keeps one level (there is nothing to split), but
// the background's boundary is found above the centre, where it is; with no load, no
// boundary is found.
TEST(PeakEstimator, BackgroundBoundaryIsFoundWhereTheFilteredLevelsAgree) {
  const LoadEdgeFrame f = RenderLoadEdge([](int) { return true; }, 0.0, 1, cv::Vec3b(64, 111, 136));
  const std::vector<StripePeak> peaks = Peaks(f, PeakOptions{});
  int split = 0, found = 0, placed = 0;
  for (const StripePeak& p : peaks) {
    split += p.surface_edge != 0;
    if (!std::isfinite(p.background_edge_px)) continue;
    ++found;
    // the edge lies 1.5 px above the true centre; the boundary is read to a pixel's split
    const double truth = -1.5 - (p.v_px - f.truth[static_cast<int>(p.u_px)]);
    placed += std::abs(p.background_edge_px - truth) <= 0.5;
  }
  const LoadEdgeFrame clean = RenderLoadEdge([](int) { return false; });
  const std::vector<StripePeak> clean_peaks = Peaks(clean, PeakOptions{});
  const int clean_found = static_cast<int>(std::count_if(clean_peaks.begin(), clean_peaks.end(), [](const StripePeak& p) {
    return std::isfinite(p.background_edge_px);
  }));
  std::printf("load filtering as wood: %zu columns, %d split, %d with a background boundary, %d within 0.5 px of it; "
              "no load: %d of %zu\n",
              peaks.size(), split, found, placed, clean_found, clean_peaks.size());
  const int n = static_cast<int>(peaks.size());
  EXPECT_GT(n, LoadEdgeFrame::kCols * 9 / 10);
  EXPECT_EQ(split, 0);
  EXPECT_GT(found, n * 9 / 10);
  EXPECT_GT(placed, found * 9 / 10);
  EXPECT_EQ(clean_found, 0);
}

}  // namespace
}  // namespace palletdock::perception
