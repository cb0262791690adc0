#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

#include "palletdock/perception/stripe.h"

namespace palletdock::perception {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

// A filtered ROI image with a Gaussian stripe (sigma 1.2 px) along the line
// rho = -(u - u0) sin(b) + (v - v0) cos(b) about the image centre, read noise, and a
// red blob beside it (a distractor).
cv::Mat StripeImage(int cols, int rows, double b, double rho, double amplitude, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 2.0);
  cv::Mat img(rows, cols, CV_8U);
  const double u0 = 0.5 * (cols - 1), v0 = 0.5 * (rows - 1);
  for (int v = 0; v < rows; ++v)
    for (int u = 0; u < cols; ++u) {
      const double d = -(u - u0) * std::sin(b) + (v - v0) * std::cos(b) - rho;
      const double value = amplitude * std::exp(-0.5 * d * d / (1.2 * 1.2)) + noise(rng);
      img.at<std::uint8_t>(v, u) = cv::saturate_cast<std::uint8_t>(value);
    }
  cv::circle(img, {cols / 5, rows / 4}, 9, cv::Scalar(120), cv::FILLED);
  return img;
}

struct Case {
  double angle_deg, rho_px;
  int cols, rows;
};

class RadonAgainstOpenCV : public ::testing::TestWithParam<Case> {};

TEST_P(RadonAgainstOpenCV, FindsTheSameLineAsOpenCVWithinOneBinAndOnePixel) {
  const Case c = GetParam();
  const cv::Mat img = StripeImage(c.cols, c.rows, c.angle_deg * kDeg, c.rho_px, 150.0, 7);
  RadonOptions o;
  const StripeLine own = RadonLine(img, o);
  const StripeLine ref = RadonLineOpenCV(img, o);
  ASSERT_TRUE(own.found);
  ASSERT_TRUE(ref.found);
  EXPECT_LE(std::abs(own.angle_rad - ref.angle_rad), o.angle_step_rad + 1e-12);
  EXPECT_LE(std::abs(own.rho_px - ref.rho_px), 1.0);
  // Both against the line drawn: the angle within one bin, the offset within a pixel
  // (a bin of the angle moves the line by 0.5 * step * cols / 2 px at most at the ends,
  // not at the reference point).
  EXPECT_LE(std::abs(own.angle_rad - c.angle_deg * kDeg), o.angle_step_rad);
  EXPECT_LE(std::abs(own.rho_px - c.rho_px), 1.0);
  EXPECT_LE(std::abs(ref.rho_px - c.rho_px), 1.0);
}

INSTANTIATE_TEST_SUITE_P(Lines, RadonAgainstOpenCV,
                         ::testing::Values(Case{0.0, 0.0, 640, 120}, Case{2.4, -17.3, 640, 120},
                                           Case{-4.1, 23.6, 400, 160}, Case{5.3, 8.2, 321, 97}));

TEST(Radon, FindsNothingInABlackImage) {
  const cv::Mat img(100, 200, CV_8U, cv::Scalar(0));
  EXPECT_FALSE(RadonLine(img).found);
  EXPECT_FALSE(RadonLineOpenCV(img).found);
}

TEST(Radon, RejectsAnEmptyAngleBand) {
  RadonOptions o;
  o.angle_max_rad = o.angle_min_rad;
  try {
    o.Validate();
    FAIL() << "expected ValidationError";
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), "radon.angle_min_rad");
  }
}

// The ridge heights keep a thin line's height and remove a flat surface and a step.
TEST(RidgeFilter, KeepsAThinLineAndRemovesFlatRedAndSteps) {
  const int gap = 8;
  cv::Mat img(120, 60, CV_8U, cv::Scalar(0));
  img.rowRange(0, 50).setTo(105);        // a lit red face above ...
  img.rowRange(50, 120).setTo(40);       // ... a dimmer floor: a step at row 50
  img.row(80) = cv::Scalar(70);          // the stripe, 3 px wide, on the floor, dimmer than the face
  img.row(79) = cv::Scalar(55);
  img.row(81) = cv::Scalar(55);
  const cv::Mat r = RidgeFilter(img, gap);
  ASSERT_EQ(r.size(), img.size());
  for (int u = 0; u < img.cols; ++u) {
    EXPECT_EQ(r.at<std::uint8_t>(80, u), 70 - 40);  // the line above the floor
    EXPECT_EQ(r.at<std::uint8_t>(79, u), 55 - 40);
    for (int v = 0; v < img.rows; ++v) {
      if (std::abs(v - 80) > 1) {
        EXPECT_EQ(r.at<std::uint8_t>(v, u), 0) << "row " << v;  // flat, step, border
      }
    }
  }
  // With the ridge heights the Radon line is the stripe, not the face's rows; on the
  // plain filtered image it lies on the brighter face's rows, beyond the peak search's
  // +-6 px of the stripe.
  const StripeLine on_ridge = RadonLine(r);
  ASSERT_TRUE(on_ridge.found);
  EXPECT_NEAR(on_ridge.RowAt(30.0), 80.0, 1.0);
  const StripeLine on_plain = RadonLine(img);
  ASSERT_TRUE(on_plain.found);
  EXPECT_GT(std::abs(on_plain.RowAt(30.0) - 80.0), 6.0);
}

TEST(RidgeFilter, RejectsAGapBelowOne) {
  const cv::Mat img(10, 10, CV_8U, cv::Scalar(0));
  EXPECT_THROW(RidgeFilter(img, 0), ValidationError);
  PeakOptions o;
  o.ridge_gap_px = 1;
  try {
    o.Validate();
    FAIL() << "expected ValidationError";
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), "peaks.ridge_gap_px");
  }
}

}  // namespace
}  // namespace palletdock::perception
