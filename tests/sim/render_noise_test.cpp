// The rendered stripe's noise against the measurement model's assumption (independent
// N(0, row_sigma_px^2) stripe-centre rows per column): a centre-of-gravity row estimate
// on rendered frames of the default scenario, its std, its correlation between
// neighbouring columns and the effective std a fit over many columns sees.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "palletdock/model/scenario.h"
#include "palletdock/sim/renderer.h"
#include "palletdock/sim/scene.h"

namespace palletdock::sim {
namespace {

// Centre of gravity of the red channel over the brightest row +-ceil(3.3 sigma) (searched
// within +-6 rows of the expected row), background = mean of the two rows on each side
// just outside the rendered band (+-(ceil(4 sigma) + 2, + 3)). Stripe sigma 1.2 px: +-4 rows,
// background at +-7 and +-8.
double CogRow(const cv::Mat& image, int u, double expected_row, double sigma) {
  const int half = static_cast<int>(std::ceil(3.3 * sigma)), out = static_cast<int>(std::ceil(4.0 * sigma)) + 2;
  const int e = static_cast<int>(std::lround(expected_row));
  int peak = e;
  for (int r = e - 6; r <= e + 6; ++r)
    if (image.at<cv::Vec3b>(r, u)[2] > image.at<cv::Vec3b>(peak, u)[2]) peak = r;
  if (peak - out - 1 < 0 || peak + out + 1 >= image.rows) return std::nan("");
  double bg = 0.0;
  for (const int d : {-out - 1, -out, out, out + 1}) bg += 0.25 * image.at<cv::Vec3b>(peak + d, u)[2];
  double sw = 0.0, swr = 0.0;
  for (int r = peak - half; r <= peak + half; ++r) {
    const double w = std::max(0.0, image.at<cv::Vec3b>(r, u)[2] - bg);
    sw += w;
    swr += w * r;
  }
  return sw > 0.0 ? swr / sw : std::nan("");
}

struct NoiseStats {
  int n{0};
  double mean{0.0};
  double sigma{0.0};
  double rho[9]{};      // autocorrelation at lag k columns
  double sigma_eff{0.0};  // sigma * sqrt(sum over lags -8..8 of rho)
};

// Errors of the estimate against the true row, one series per frame (NaN: not a
// front-face column of a block).
NoiseStats Measure(const std::vector<std::vector<double>>& series) {
  NoiseStats st;
  double s = 0.0, ss = 0.0;
  for (const auto& e : series)
    for (const double v : e)
      if (std::isfinite(v)) {
        s += v;
        ss += v * v;
        ++st.n;
      }
  st.mean = s / st.n;
  st.sigma = std::sqrt(ss / st.n - st.mean * st.mean);
  double sum_rho = 1.0;
  for (int k = 1; k <= 8; ++k) {
    double c = 0.0;
    int m = 0;
    for (const auto& e : series)
      for (std::size_t u = 0; u + k < e.size(); ++u)
        if (std::isfinite(e[u]) && std::isfinite(e[u + k])) {
          c += (e[u] - st.mean) * (e[u + k] - st.mean);
          ++m;
        }
    st.rho[k] = c / m / (st.sigma * st.sigma);
    sum_rho += 2.0 * st.rho[k];
  }
  st.rho[0] = 1.0;
  st.sigma_eff = st.sigma * std::sqrt(std::max(0.0, sum_rho));
  return st;
}

// Renders frames of `s` at 1.5, 2.5 and 3.5 m, prints the error statistics per range and
// returns them over all ranges.
NoiseStats MeasureScenario(const Scenario& s) {
  const Scene scene(s, 1);
  const Renderer renderer(scene, DrawTrueCamera(s.camera, s.sensor_noise, 1), s.render);
  std::vector<std::vector<double>> all;
  std::printf("stripe-centre error of a centre-of-gravity estimate, block faces, scenario %s\n", s.name.c_str());
  std::printf("%7s %6s %9s %9s %7s %7s %7s %10s\n", "range", "n", "mean px", "std px", "rho1", "rho2", "rho4", "eff std px");
  for (const double range : {1.5, 2.5, 3.5}) {
    std::vector<std::vector<double>> at_range;
    for (std::uint64_t frame = 0; frame < 10; ++frame) {
      const Pose2 X_VP{range, 0.02 * static_cast<double>(frame % 3) - 0.02, 0.0};
      const RenderedFrame f = renderer.Render(X_VP, 100 + frame);
      std::vector<double> e(static_cast<std::size_t>(f.image.cols), std::nan(""));
      for (int u = 0; u < f.image.cols; ++u) {
        const ColumnTruth& c = f.truth.columns[static_cast<std::size_t>(u)];
        if (!c.drawn || c.label != SurfaceLabel::kBlockFace || c.row_px < 12 || c.row_px > f.image.rows - 12) continue;
        e[static_cast<std::size_t>(u)] = CogRow(f.image, u, c.row_px, s.render.stripe_sigma_px) - c.row_px;
      }
      at_range.push_back(e);
      all.push_back(e);
    }
    const NoiseStats st = Measure(at_range);
    std::printf("%7.2f %6d %9.4f %9.4f %7.3f %7.3f %7.3f %10.4f\n", range, st.n, st.mean, st.sigma, st.rho[1], st.rho[2],
                st.rho[4], st.sigma_eff);
  }
  const NoiseStats st = Measure(all);
  std::printf("%7s %6d %9.4f %9.4f %7.3f %7.3f %7.3f %10.4f   (row_sigma_px = %.3f)\n", "all", st.n, st.mean, st.sigma,
              st.rho[1], st.rho[2], st.rho[4], st.sigma_eff, s.sensor_noise.row_sigma_px);
  return st;
}

// The effective std must match row_sigma_px within the sample-size band: n errors
// correlated over sum(rho) columns are n / sum(rho) independent ones; the std estimate has
// relative std 1/sqrt(2 n_ind), the effective std (through the estimated correlations)
// about twice that; 4 sigma of it, plus 5 % for the tuning of the render parameters.
void ExpectMatchesRowSigma(const Scenario& s, const NoiseStats& st, int min_n) {
  ASSERT_GT(st.n, min_n);
  const double sum_rho = std::pow(st.sigma_eff / st.sigma, 2);
  const double rel = 2.0 / std::sqrt(2.0 * st.n / std::max(1.0, sum_rho));
  EXPECT_NEAR(st.sigma_eff, s.sensor_noise.row_sigma_px, (0.05 + 4.0 * rel) * s.sensor_noise.row_sigma_px);
  // The estimate is unbiased to well below its noise.
  EXPECT_NEAR(st.mean, 0.0, 0.2 * s.sensor_noise.row_sigma_px);
}

TEST(RenderNoise, DefaultStripeCentreNoiseMatchesTheMeasurementModelsRowSigma) {
  const Scenario s;  // the default scenario: its render noise and its row_sigma_px
  ExpectMatchesRowSigma(s, MeasureScenario(s), 4000);
}

TEST(RenderNoise, PaperScenarioStripeCentreNoiseMatchesItsRowSigma) {
  const Scenario s = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/paper.json");
  ExpectMatchesRowSigma(s, MeasureScenario(s), 1000);
}

}  // namespace
}  // namespace palletdock::sim
