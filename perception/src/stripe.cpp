#include "palletdock/perception/stripe.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <opencv2/ximgproc/radon_transform.hpp>

namespace palletdock::perception {
namespace {
constexpr double kPi = 3.14159265358979323846;
}

cv::Mat RedFilter(const cv::Mat& bgr, double k, const cv::Rect& roi) {
  if (bgr.type() != CV_8UC3)
    throw ValidationError("frame", "must be CV_8UC3 BGR (type " + std::to_string(bgr.type()) + ")");
  if (!std::isfinite(k) || k <= 0.0)
    throw ValidationError("red_gain", "must be finite and > 0 (" + std::to_string(k) + ")");
  if ((roi & cv::Rect(0, 0, bgr.cols, bgr.rows)) != roi)
    throw ValidationError("roi", "leaves the frame (" + std::to_string(roi.x) + "," + std::to_string(roi.y) + " " +
                                     std::to_string(roi.width) + "x" + std::to_string(roi.height) + ")");
  cv::Mat out(roi.height, roi.width, CV_8U);
  // Fixed point: k in 1/256 steps, exact for the usual small integer and half-integer gains.
  const int k256 = static_cast<int>(std::lround(k * 256.0));
  for (int r = 0; r < roi.height; ++r) {
    const std::uint8_t* p = bgr.ptr<std::uint8_t>(roi.y + r) + 3 * roi.x;
    std::uint8_t* o = out.ptr<std::uint8_t>(r);
    for (int c = 0; c < roi.width; ++c, p += 3) {
      const int v = (k256 * p[2] - 256 * (p[0] + p[1])) >> 8;
      o[c] = static_cast<std::uint8_t>(std::clamp(v, 0, 255));
    }
  }
  return out;
}

Roi RoiWithoutPrior(const RangeCamera& camera, int pad_rows) {
  const auto& p = camera.params();
  const double r_near = camera.RowAtForwardDistance(p.min_range_m);
  const double r_far = camera.RowAtForwardDistance(p.max_range_m);
  Roi roi;
  roi.col_min = 0;
  roi.col_max = p.width_px - 1;
  roi.row_min = std::max(0, static_cast<int>(std::floor(std::min(r_near, r_far))) - pad_rows);
  roi.row_max = std::min(p.height_px - 1, static_cast<int>(std::ceil(std::max(r_near, r_far))) + pad_rows);
  return roi;
}

Roi RoiFromPrior(const RangeCamera& camera, const PalletDescription& pallet, const Gaussian3& prior, double n_sigma,
                 int pad_rows, int pad_cols) {
  prior.Validate("prior");
  const Eigen::Matrix3d l = prior.covariance.llt().matrixL();
  double y_lo = std::numeric_limits<double>::infinity(), y_hi = -y_lo;
  for (const Block& b : pallet.front_blocks) {
    y_lo = std::min(y_lo, b.center_y_m - 0.5 * b.width_m);
    y_hi = std::max(y_hi, b.center_y_m + 0.5 * b.width_m);
  }
  double u_lo = std::numeric_limits<double>::infinity(), u_hi = -u_lo, v_lo = u_lo, v_hi = -u_lo;
  for (int i = 0; i < 27; ++i) {
    const Eigen::Vector3d d(i % 3 - 1.0, (i / 3) % 3 - 1.0, i / 9 - 1.0);
    const Eigen::Vector3d x = prior.mean + (d.norm() > 0 ? n_sigma / d.norm() : 0.0) * (l * d);
    const Pose2 X_VP = Pose2::FromVector(x);
    for (double y : {y_lo, 0.5 * (y_lo + y_hi), y_hi}) {
      const auto uv = camera.Project(X_VP.TransformPoint({0.0, y}));
      if (!uv) continue;
      u_lo = std::min(u_lo, uv->x());
      u_hi = std::max(u_hi, uv->x());
      v_lo = std::min(v_lo, uv->y());
      v_hi = std::max(v_hi, uv->y());
    }
  }
  Roi roi;
  const auto& p = camera.params();
  if (!(u_lo <= u_hi)) return roi;
  roi.col_min = std::max(0, static_cast<int>(std::floor(u_lo)) - pad_cols);
  roi.col_max = std::min(p.width_px - 1, static_cast<int>(std::ceil(u_hi)) + pad_cols);
  roi.row_min = std::max(0, static_cast<int>(std::floor(v_lo)) - pad_rows);
  roi.row_max = std::min(p.height_px - 1, static_cast<int>(std::ceil(v_hi)) + pad_rows);
  return roi;
}

StripeLine PredictedStripeLine(const RangeCamera& camera, const PalletDescription& pallet, const Pose2& X_VP,
                               double* u_end_px) {
  StripeLine line;
  double y_lo = std::numeric_limits<double>::infinity(), y_hi = -y_lo;
  for (const Block& b : pallet.front_blocks) {
    y_lo = std::min(y_lo, b.center_y_m - 0.5 * b.width_m);
    y_hi = std::max(y_hi, b.center_y_m + 0.5 * b.width_m);
  }
  if (!(y_lo < y_hi)) return line;
  const auto a = camera.Project(X_VP.TransformPoint({0.0, y_lo}));
  const auto b = camera.Project(X_VP.TransformPoint({0.0, y_hi}));
  if (!a || !b || std::abs(b->x() - a->x()) < 1.0) return line;
  line.found = true;
  line.u0_px = a->x(), line.v0_px = a->y(), line.rho_px = 0.0;
  line.angle_rad = std::atan((b->y() - a->y()) / (b->x() - a->x()));
  if (u_end_px) *u_end_px = b->x();
  return line;
}

double StripeLine::RowAt(double u) const {
  return v0_px + (rho_px + (u - u0_px) * std::sin(angle_rad)) / std::cos(angle_rad);
}

void RadonOptions::Validate(const std::string& name) const {
  if (!(angle_min_rad < angle_max_rad) || angle_min_rad < -0.5 * kPi || angle_max_rad > 0.5 * kPi)
    throw ValidationError(name + ".angle_min_rad", "the band must satisfy -pi/2 <= min < max <= pi/2 (" +
                                                       std::to_string(angle_min_rad) + ", " +
                                                       std::to_string(angle_max_rad) + ")");
  if (!(angle_step_rad > 0.0) || (angle_max_rad - angle_min_rad) / angle_step_rad > 10000)
    throw ValidationError(name + ".angle_step_rad",
                          "must be > 0 and give <= 10000 angles (" + std::to_string(angle_step_rad) + ")");
  if (!(threshold_fraction >= 0.0 && threshold_fraction < 1.0))
    throw ValidationError(name + ".threshold_fraction",
                          "must be in [0, 1) (" + std::to_string(threshold_fraction) + ")");
  if (min_value < 0 || min_value > 254)
    throw ValidationError(name + ".min_value", "must be in 0..254 (" + std::to_string(min_value) + ")");
}

namespace {
int AngleCount(const RadonOptions& o) {
  return static_cast<int>(std::lround((o.angle_max_rad - o.angle_min_rad) / o.angle_step_rad)) + 1;
}

double ParabolaOffset(double a, double b, double c) {
  const double den = a - 2.0 * b + c;
  if (!(den < 0.0)) return 0.0;
  return std::clamp(0.5 * (a - c) / den, -0.5, 0.5);
}
}  // namespace

cv::Mat RidgeFilter(const cv::Mat& filtered, int gap) {
  CV_Assert(filtered.type() == CV_8U);
  if (gap < 1) throw ValidationError("ridge_gap_px", "must be >= 1 (" + std::to_string(gap) + ")");
  cv::Mat out = cv::Mat::zeros(filtered.size(), CV_8U);
  const int n = filtered.rows;
  if (n <= gap) return out;
  // Rows with both neighbours: f - max(above, below), saturated at zero by cv::subtract.
  if (n > 2 * gap) {
    cv::Mat side;
    cv::max(filtered.rowRange(0, n - 2 * gap), filtered.rowRange(2 * gap, n), side);
    cv::Mat mid = out.rowRange(gap, n - gap);
    cv::subtract(filtered.rowRange(gap, n - gap), side, mid);
  }
  // The first and last gap rows have one neighbour (or none).
  for (int v = 0; v < n; ++v) {
    if (v >= gap && v < n - gap) continue;
    const int w = v - gap >= 0 ? v - gap : v + gap;
    if (w < 0 || w >= n) continue;
    cv::Mat o = out.row(v);
    cv::subtract(filtered.row(v), filtered.row(w), o);
  }
  return out;
}

std::vector<StripeLine> RadonLines(const cv::Mat& filtered, const RadonOptions& options, int max_lines,
                                   double min_relative_score, double min_separation_px) {
  options.Validate();
  CV_Assert(filtered.type() == CV_8U);
  std::vector<StripeLine> lines;
  if (filtered.empty() || max_lines < 1) return lines;
  const double u0 = 0.5 * (filtered.cols - 1), v0 = 0.5 * (filtered.rows - 1);
  double max_value = 0.0;
  cv::minMaxLoc(filtered, nullptr, &max_value);
  const int threshold = std::max(options.min_value, static_cast<int>(options.threshold_fraction * max_value));
  // The voters: pixels above the threshold, with their excess as weight.
  std::vector<float> du, dv, w;
  for (int r = 0; r < filtered.rows; ++r) {
    const std::uint8_t* p = filtered.ptr<std::uint8_t>(r);
    for (int c = 0; c < filtered.cols; ++c)
      if (p[c] > threshold) {
        du.push_back(static_cast<float>(c - u0));
        dv.push_back(static_cast<float>(r - v0));
        w.push_back(static_cast<float>(p[c] - threshold));
      }
  }
  if (w.empty()) return lines;
  const int n_angles = AngleCount(options);
  const int half = static_cast<int>(std::ceil(0.5 * std::hypot(filtered.cols, filtered.rows))) + 2;
  const int n_bins = 2 * half + 1;
  std::vector<float> acc(static_cast<std::size_t>(n_angles) * n_bins, 0.0f);
  for (int k = 0; k < n_angles; ++k) {
    const double a = options.angle_min_rad + k * options.angle_step_rad;
    const float s = static_cast<float>(std::sin(a)), c = static_cast<float>(std::cos(a));
    float* row = acc.data() + static_cast<std::size_t>(k) * n_bins + half;
    for (std::size_t i = 0; i < w.size(); ++i) {
      const float rho = -du[i] * s + dv[i] * c;
      row[static_cast<int>(std::lrint(rho))] += w[i];
    }
  }
  // The best bin of each rho over all angles, then peaks in rho with separation.
  std::vector<float> best(static_cast<std::size_t>(n_bins), 0.0f);
  std::vector<int> best_k(static_cast<std::size_t>(n_bins), 0);
  for (int k = 0; k < n_angles; ++k) {
    const float* row = acc.data() + static_cast<std::size_t>(k) * n_bins;
    for (int b = 0; b < n_bins; ++b)
      if (row[b] > best[b]) best[b] = row[b], best_k[b] = k;
  }
  std::vector<bool> taken(static_cast<std::size_t>(n_bins), false);
  const int sep = static_cast<int>(std::ceil(min_separation_px));
  float top = 0.0f;
  while (static_cast<int>(lines.size()) < max_lines) {
    int bin = -1;
    for (int b = 0; b < n_bins; ++b)
      if (!taken[b] && (bin < 0 || best[b] > best[bin])) bin = b;
    if (bin < 0 || best[bin] <= 0.0f || (top > 0.0f && best[bin] < min_relative_score * top)) break;
    if (top == 0.0f) top = best[bin];
    for (int b = std::max(0, bin - sep); b <= std::min(n_bins - 1, bin + sep); ++b) taken[b] = true;
    const int k = best_k[bin];
    const float* row = acc.data() + static_cast<std::size_t>(k) * n_bins;
    const double frac = (bin > 0 && bin + 1 < n_bins) ? ParabolaOffset(row[bin - 1], row[bin], row[bin + 1]) : 0.0;
    StripeLine line;
    line.found = true;
    line.u0_px = u0;
    line.v0_px = v0;
    line.angle_rad = options.angle_min_rad + k * options.angle_step_rad;
    line.rho_px = bin - half + frac;
    line.score = best[bin];
    lines.push_back(line);
  }
  return lines;
}

StripeLine RadonLine(const cv::Mat& filtered, const RadonOptions& options) {
  const std::vector<StripeLine> lines = RadonLines(filtered, options, 1);
  if (!lines.empty()) return lines.front();
  StripeLine none;
  none.u0_px = 0.5 * (filtered.cols - 1);
  none.v0_px = 0.5 * (filtered.rows - 1);
  return none;
}

StripeLine RadonLineOpenCV(const cv::Mat& filtered, const RadonOptions& options) {
  options.Validate();
  CV_Assert(filtered.type() == CV_8U);
  StripeLine line;
  line.u0_px = 0.5 * (filtered.cols - 1);
  line.v0_px = 0.5 * (filtered.rows - 1);
  if (filtered.empty()) return line;
  // OpenCV rotates the transposed image, padded into a D x D square centred on (D/2, D/2),
  // by t degrees and sums each row: a line u cos(b) + ... of the source is a peak at
  // t = 90 deg - b. Its own threshold-free sum over the raw filtered values.
  const double deg = 180.0 / kPi;
  const int n_angles = AngleCount(options);
  const double step = options.angle_step_rad * deg;
  const double start = 90.0 - options.angle_max_rad * deg;
  cv::Mat copy = filtered.clone();
  cv::Mat radon;
  cv::ximgproc::RadonTransform(copy, radon, step, start, start + n_angles * step, false, false);
  double max_value = 0.0;
  cv::Point at;
  cv::minMaxLoc(radon, nullptr, &max_value, nullptr, &at);
  if (max_value <= 0.0) return line;
  const int d = radon.rows;
  const int c = d / 2;
  // Source pixel (u, v) sits at (x', y') = (v + (D - H) / 2, u + (D - W) / 2) of the square.
  const double u0 = c - (d - filtered.cols) / 2, v0 = c - (d - filtered.rows) / 2;
  const double t = start + at.x * step;
  const double b = (90.0 - t) / deg;
  const double rho_cv = at.y - c;
  const double rho_0 = -rho_cv;  // about (u0, v0)
  line.found = true;
  line.angle_rad = b;
  line.rho_px = rho_0 + (-(u0 - line.u0_px) * std::sin(b) + (v0 - line.v0_px) * std::cos(b));
  line.score = max_value;
  return line;
}

const char* ToString(PeakEstimator e) {
  switch (e) {
    case PeakEstimator::kCentreOfGravity:
      return "centre_of_gravity";
    case PeakEstimator::kGaussian3:
      return "gaussian_3_point";
    case PeakEstimator::kBlaisRioux:
      return "blais_rioux";
    case PeakEstimator::kGaussianFit:
      return "gaussian_fit";
    case PeakEstimator::kCentreOfGravityWide:
      return "centre_of_gravity_wide";
  }
  return "unknown";
}

namespace {
double At(const float* f, int i) { return std::max(0.0, static_cast<double>(f[i])); }
}  // namespace

double CentreOfGravityOver(const float* f, int size, int lo, int hi) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (hi <= lo || lo - 1 < 0 || hi + 1 >= size) return nan;
  const double bg = 0.5 * (At(f, lo - 1) + At(f, hi + 1));
  double sw = 0.0, swx = 0.0;
  for (int i = lo; i <= hi; ++i) {
    const double v = std::max(0.0, At(f, i) - bg);
    sw += v;
    swx += v * i;
  }
  return sw > 0.0 ? swx / sw : nan;
}

double WideCentreOfGravity(const float* f, int size, int i0, int w) {
  if (w < 1) return std::numeric_limits<double>::quiet_NaN();
  return CentreOfGravityOver(f, size, i0 - w, i0 + w) - i0;
}

double HalfMaximumWidth(const float* f, int size, int i0) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  double lo_left = At(f, i0), lo_right = At(f, i0);
  for (int i = 0; i < i0; ++i) lo_left = std::min(lo_left, At(f, i));
  for (int i = i0 + 1; i < size; ++i) lo_right = std::min(lo_right, At(f, i));
  const double half = 0.5 * (At(f, i0) + 0.5 * (lo_left + lo_right));
  if (!(At(f, i0) > half)) return nan;
  int i = i0;
  while (i > 0 && At(f, i - 1) > half) --i;
  if (i == 0) return nan;
  const double left = i - (At(f, i) - half) / (At(f, i) - At(f, i - 1));
  i = i0;
  while (i < size - 1 && At(f, i + 1) > half) ++i;
  if (i == size - 1) return nan;
  const double right = i + (At(f, i) - half) / (At(f, i) - At(f, i + 1));
  return right - left;
}

double PeakOffset(const float* f, int size, int i0, PeakEstimator estimator) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (i0 < 2 || i0 >= size - 2) return nan;
  auto at = [&](int i) { return std::max(0.0, static_cast<double>(f[i])); };
  switch (estimator) {
    case PeakEstimator::kCentreOfGravity: {
      // Over the pixels above half the peak, contiguous with it (at most +-3).
      const double half = 0.5 * at(i0);
      double sw = 0.0, swx = 0.0;
      for (int i = i0; i >= std::max(0, i0 - 3) && at(i) > half; --i)
        sw += at(i) - half, swx += (at(i) - half) * (i - i0);
      for (int i = i0 + 1; i <= std::min(size - 1, i0 + 3) && at(i) > half; ++i)
        sw += at(i) - half, swx += (at(i) - half) * (i - i0);
      return sw > 0.0 ? swx / sw : nan;
    }
    case PeakEstimator::kGaussian3: {
      const double a = std::log(std::max(at(i0 - 1), 0.5)), b = std::log(std::max(at(i0), 0.5)),
                   c = std::log(std::max(at(i0 + 1), 0.5));
      const double den = a - 2.0 * b + c;
      if (!(den < 0.0)) return nan;
      return std::clamp(0.5 * (a - c) / den, -1.0, 1.0);
    }
    case PeakEstimator::kBlaisRioux: {
      // g(i) = f(i-2) + f(i-1) - f(i+1) - f(i+2): a 4th-order derivative filter; the
      // peak is its zero crossing, linearly interpolated.
      auto g = [&](int i) {
        if (i < 2 || i >= size - 2) return nan;
        return at(i - 2) + at(i - 1) - at(i + 1) - at(i + 2);
      };
      // g < 0 before the peak, > 0 after it.
      const double g0 = g(i0);
      const int i = g0 <= 0.0 ? i0 : i0 - 1;
      const double ga = g(i), gb = g(i + 1);
      if (!(ga <= 0.0 && gb > 0.0)) return g0 == 0.0 ? 0.0 : nan;
      return (i - i0) + ga / (ga - gb);
    }
    case PeakEstimator::kGaussianFit: {
      if (i0 < 3 || i0 >= size - 3) return nan;
      const double f0 = at(i0);
      if (!(f0 > 0.0)) return nan;
      // Normal equations of log f = a + b t + c t^2, t = i - i0.
      Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
      Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
      int used = 0;
      for (int t = -3; t <= 3; ++t) {
        const double v = at(i0 + t);
        if (!(v > 0.05 * f0)) continue;
        const double rel = kGaussianFitNoiseDn / v;
        const double w = 1.0 / (kGaussianFitSpeckle * kGaussianFitSpeckle + rel * rel);
        const Eigen::Vector3d g(1.0, t, t * t);
        m += w * g * g.transpose();
        rhs += w * std::log(v) * g;
        ++used;
      }
      if (used < 3) return nan;
      const Eigen::Vector3d abc = m.ldlt().solve(rhs);
      if (!(abc(2) < 0.0)) return nan;
      const double off = -0.5 * abc(1) / abc(2);
      return std::abs(off) <= 1.0 ? off : nan;
    }
    case PeakEstimator::kCentreOfGravityWide:
      return WideCentreOfGravity(f, size, i0, 3);
  }
  return nan;
}

void PeakOptions::Validate(const std::string& name) const {
  if (!std::isfinite(red_gain) || red_gain <= 0.0)
    throw ValidationError(name + ".red_gain", "must be finite and > 0 (" + std::to_string(red_gain) + ")");
  if (half_window_px < 1 || half_window_px > 50)
    throw ValidationError(name + ".half_window_px", "must be in 1..50 (" + std::to_string(half_window_px) + ")");
  if (!(relative_amplitude >= 0.0 && relative_amplitude < 1.0))
    throw ValidationError(name + ".relative_amplitude",
                          "must be in [0, 1) (" + std::to_string(relative_amplitude) + ")");
  if (!std::isfinite(min_amplitude) || min_amplitude < 0.0)
    throw ValidationError(name + ".min_amplitude", "must be >= 0 (" + std::to_string(min_amplitude) + ")");
  if (ridge_gap_px < 2 || ridge_gap_px > 12)
    throw ValidationError(name + ".ridge_gap_px", "must be in 2..12 (" + std::to_string(ridge_gap_px) + ")");
  if (!std::isfinite(two_surface_min) || two_surface_min < 0.0)
    throw ValidationError(name + ".two_surface_min", "must be >= 0 (" + std::to_string(two_surface_min) + ")");
  if (!std::isfinite(two_surface_noise_sigmas) || two_surface_noise_sigmas < 0.0)
    throw ValidationError(name + ".two_surface_noise_sigmas",
                          "must be >= 0 (" + std::to_string(two_surface_noise_sigmas) + ")");
  if (two_surface_average_px < 0 || two_surface_average_px > 8)
    throw ValidationError(name + ".two_surface_average_px",
                          "must be in 0..8 (" + std::to_string(two_surface_average_px) + ")");
  if (two_surface_neighbours < 0 || two_surface_neighbours > 4)
    throw ValidationError(name + ".two_surface_neighbours",
                          "must be in 0..4 (" + std::to_string(two_surface_neighbours) + ")");
  if (!std::isfinite(two_surface_filtered_min) || two_surface_filtered_min < 0.0)
    throw ValidationError(name + ".two_surface_filtered_min",
                          "must be >= 0 (" + std::to_string(two_surface_filtered_min) + ")");
  if (!(two_surface_member_fraction >= 0.0 && two_surface_member_fraction <= 0.5))
    throw ValidationError(name + ".two_surface_member_fraction",
                          "must be in [0, 0.5] (" + std::to_string(two_surface_member_fraction) + ")");
}

std::vector<StripePeak> FindStripePeaks(const cv::Mat& bgr, const Roi& roi, const std::vector<StripeLine>& lines,
                                        const PeakOptions& options) {
  options.Validate();
  CV_Assert(bgr.type() == CV_8UC3);
  std::vector<StripePeak> peaks;
  if (roi.Empty() || lines.empty()) return peaks;
  const int hw = options.half_window_px;
  constexpr int kPad = 12;  // rows beyond the search window for the estimators' neighbours
  constexpr int kMaxSize = 128;
  const int max_size = std::min(kMaxSize, 2 * hw + 2 * kPad + 4);
  const float k = static_cast<float>(options.red_gain);
  const int gap = options.ridge_gap_px;
  // Pass 1: per column, the pixel of the largest ridge height near any line, and its profile.
  struct Column {
    int u{0}, a{0}, n{0}, i0{0};
    float ridge{0.0f};
    bool saturated{false};
    float prof[kMaxSize];
    float gb[kMaxSize];  // green + blue: the scene without the laser
    std::uint8_t red[kMaxSize];
  };
  const float two_surface = static_cast<float>(options.two_surface_min);
  // Two background levels a and b (filtered) with green + blue gb_a and gb_b are two
  // surfaces when their green + blue differ by two_surface_min, their filtered levels by
  // two_surface_filtered_min, and the filtered less than twice as much as the green +
  // blue the same way round: a redder surface beside a less red one (opposite ways), or
  // a lit face beside a darker one (both down, the filtered about half as much for
  // wood). More or less laser light (its speckle, a wide stripe's tails, its cross-talk
  // into green and blue) moves the filtered level about 20 times as much as the green +
  // blue.
  const float two_surface_filtered = static_cast<float>(options.two_surface_filtered_min);
  auto two_surfaces = [two_surface, two_surface_filtered](float a, float gb_a, float b, float gb_b) {
    const float dgb = gb_a - gb_b;
    return two_surface > 0.0f && std::abs(dgb) >= two_surface && std::abs(a - b) >= two_surface_filtered &&
           (a - b) / dgb < 2.0f;
  };
  // Of two background levels about pixel i: the level of the surface pixel i belongs to
  // (the nearer green + blue) when they are two surfaces, else the larger.
  // A pixel whose green + blue lies between the two sides' and farther than
  // two_surface_member_fraction of their difference from either is on the boundary (a
  // glint's fringe, the blend of the two), not on one surface: the larger level.
  const float member = static_cast<float>(options.two_surface_member_fraction);
  auto level = [two_surfaces, member](const Column& col, int i, float a, float gb_a, float b, float gb_b) {
    if (two_surfaces(a, gb_a, b, gb_b)) {
      const float da = std::abs(col.gb[i] - gb_a), db = std::abs(col.gb[i] - gb_b);
      const bool between = (col.gb[i] - gb_a) * (col.gb[i] - gb_b) < 0.0f;
      if (!between || std::min(da, db) <= member * std::abs(gb_a - gb_b)) return da < db ? a : b;
    }
    return std::max(a, b);
  };
  // The ridge height of profile pixel i (one side where the other leaves the profile).
  auto ridge = [gap, &level](const Column& col, int i) {
    const bool up = i - gap >= 0, down = i + gap < col.n;
    const float side = up && down ? level(col, i, col.prof[i - gap], col.gb[i - gap], col.prof[i + gap], col.gb[i + gap])
                                  : (up ? col.prof[i - gap] : (down ? col.prof[i + gap] : 0.0f));
    return col.prof[i] - side;
  };
  std::vector<Column> columns;
  columns.reserve(roi.col_max - roi.col_min + 1);
  Column c;
  for (int u = roi.col_min; u <= roi.col_max; ++u) {
    bool have = false;
    Column best;
    for (const StripeLine& line : lines) {
      if (!line.found) continue;
      const double vl = line.RowAt(u);
      if (!std::isfinite(vl)) continue;
      const int lo = std::max(roi.row_min, static_cast<int>(std::floor(vl)) - hw);
      const int hi = std::min(roi.row_max, static_cast<int>(std::ceil(vl)) + hw);
      if (hi < lo) continue;
      const int a = std::max(0, lo - kPad), b = std::min(bgr.rows - 1, hi + kPad);
      const int n = b - a + 1;
      if (n > max_size) continue;
      c.u = u, c.a = a, c.n = n;
      for (int v = a; v <= b; ++v) {
        const std::uint8_t* p = bgr.ptr<std::uint8_t>(v) + 3 * u;
        c.prof[v - a] = k * p[2] - p[0] - p[1];
        c.gb[v - a] = static_cast<float>(p[0] + p[1]);
        c.red[v - a] = p[2];
      }
      c.i0 = lo - a;
      c.ridge = ridge(c, c.i0);
      for (int i = lo - a + 1; i <= hi - a; ++i) {
        const float r = ridge(c, i);
        if (r > c.ridge) c.i0 = i, c.ridge = r;
      }
      if (c.ridge < options.min_amplitude) continue;
      if (!have || c.ridge > best.ridge) best = c;
      have = true;
    }
    if (!have) continue;
    int clipped = 0;
    for (int i = std::max(0, best.i0 - 3); i <= std::min(best.n - 1, best.i0 + 3); ++i) clipped += best.red[i] == 255;
    best.saturated = clipped >= 2;
    columns.push_back(best);
  }
  // The wide centre of gravity's window: the stripe's full width at half maximum, the
  // median over the unsaturated columns (one width per frame: a column's own is noisy).
  int cog_w = 3;
  if (options.estimator == PeakEstimator::kCentreOfGravityWide) {
    std::vector<double> widths;
    for (const Column& col : columns)
      if (!col.saturated) {
        const double w = HalfMaximumWidth(col.prof, col.n, col.i0);
        if (std::isfinite(w)) widths.push_back(w);
      }
    if (widths.size() >= 5) {
      std::nth_element(widths.begin(), widths.begin() + widths.size() / 2, widths.end());
      cog_w = std::clamp(static_cast<int>(std::lround(widths[widths.size() / 2])), 2, kPad - 2);
    }
  }
  // A column's offset by the wide centre of gravity over +-w. On a clipped profile the
  // brightest pixel is the plateau's first: the window is centred on the plateau and
  // widened by the plateau's half length, so that it stays symmetric about the stripe (a
  // window hanging off one end biases the row by up to half the plateau, by an amount
  // that changes with the brightness along a face).
  // Two surfaces about the stripe in the centre of gravity's window +-w: the levels
  // (filtered) of the two sides, each the mean of the two pixels just outside the
  // window, and the split where the green + blue changes from the one side's to the
  // other's (pixels before `split` on side a), the split that fits it best; pixel by
  // pixel the laser's speckled cross-talk into green and blue would flip a wide stripe's
  // pixels from one level to the other. split -1: one surface.
  struct TwoSurfaceSplit {
    int split{-1};
    float a{0.0f}, b{0.0f};
  };
  // The sides' levels of column c's window, and whether they are two surfaces: the sign
  // of the green + blue's change from above to below, 0 when one surface. Per window,
  // the thresholds are also at least two_surface_noise_sigmas times the robust std
  // (1.4826 median absolute deviation) of the sides' changes over the frame's columns,
  // most of which have one surface: on a sensor whose noise (speckled cross-talk of a
  // wide stripe, read noise) moves the sides' few pixels by tens of DN, noise alone
  // would otherwise split one surface.
  struct Sides {
    int ia{0}, ib{0}, sign{0};
    float a{0.0f}, b{0.0f}, gb_a{0.0f}, gb_b{0.0f};
  };
  auto raw_sides = [&](const Column& col, int w) {
    Sides s;
    s.ia = col.i0 - w - 1, s.ib = col.i0 + w + 1;
    if (s.ia - 1 < 0 || s.ib + 1 >= col.n) return s;
    s.a = 0.5f * (col.prof[s.ia] + col.prof[s.ia - 1]), s.gb_a = 0.5f * (col.gb[s.ia] + col.gb[s.ia - 1]);
    s.b = 0.5f * (col.prof[s.ib] + col.prof[s.ib + 1]), s.gb_b = 0.5f * (col.gb[s.ib] + col.gb[s.ib + 1]);
    s.sign = 2;  // read
    return s;
  };
  struct WindowSurfaces {
    int w{0};
    float gb_min{0.0f}, f_min{0.0f}, f_noise{0.0f};
    std::vector<int> sign;
    std::vector<int> gb_sign;  // the green + blue's change alone
  };
  std::vector<WindowSurfaces> surface_cache;
  auto window_surfaces = [&](int w) -> const WindowSurfaces& {
    for (const WindowSurfaces& ws : surface_cache)
      if (ws.w == w) return ws;
    WindowSurfaces ws;
    ws.w = w;
    ws.gb_min = two_surface, ws.f_min = two_surface_filtered;
    std::vector<Sides> all;
    all.reserve(columns.size());
    for (const Column& col : columns) all.push_back(raw_sides(col, w));
    if (options.two_surface_noise_sigmas > 0.0) {
      // The pixels' noise: the robust std of the differences between the two pixels of
      // one side (one surface, whatever the scene's variety), over sqrt 2; the change
      // between two sides' means of two pixels each has that std.
      auto noise_sd = [&](bool green_blue) {
        std::vector<float> d;
        d.reserve(2 * columns.size());
        for (std::size_t i = 0; i < columns.size(); ++i) {
          if (all[i].sign != 2) continue;
          const float* v = green_blue ? columns[i].gb : columns[i].prof;
          d.push_back(v[all[i].ia] - v[all[i].ia - 1]);
          d.push_back(v[all[i].ib + 1] - v[all[i].ib]);
        }
        if (d.size() < 20) return 0.0f;
        const auto mid = d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2);
        for (float& x : d) x = std::abs(x);
        std::nth_element(d.begin(), mid, d.end());
        return 1.4826f * *mid / std::sqrt(2.0f);
      };
      const float k = static_cast<float>(options.two_surface_noise_sigmas);
      ws.gb_min = std::max(ws.gb_min, k * noise_sd(true));
      ws.f_noise = k * noise_sd(false);
    }
    ws.sign.assign(columns.size(), 0);
    // The green + blue's change per column; the filtered change (and the ratio of the
    // two) over the column and those of its neighbours within two_surface_average_px
    // (adjacent in the image) whose green + blue changes the same way: a surface
    // boundary's levels run on along the stripe, the sides' noise does not, and a
    // filtered change near the threshold would otherwise split some columns of a face
    // and not others, biasing the rows of those by up to 0.4 px (7 cm at 4 m).
    const int avg = std::max(0, options.two_surface_average_px);
    auto gb_sign = [&](std::size_t i) {
      const Sides& sd = all[i];
      if (sd.sign != 2) return 0;
      const float dgb = sd.gb_a - sd.gb_b;
      return std::abs(dgb) >= ws.gb_min ? (dgb > 0.0f ? 1 : -1) : 0;
    };
    std::vector<int> gbs(all.size());
    for (std::size_t i = 0; i < all.size(); ++i) gbs[i] = two_surface > 0.0f ? gb_sign(i) : 0;
    ws.gb_sign = gbs;
    for (std::size_t i = 0; i < all.size(); ++i) {
      if (gbs[i] == 0) continue;
      float df = 0.0f, dgb = 0.0f;
      int m = 0;
      for (int d = -avg; d <= avg; ++d) {
        const long j = static_cast<long>(i) + d;
        if (j < 0 || j >= static_cast<long>(all.size())) continue;
        const auto ju = static_cast<std::size_t>(j);
        if (columns[ju].u != columns[i].u + d || gbs[ju] != gbs[i]) continue;
        df += all[ju].a - all[ju].b, dgb += all[ju].gb_a - all[ju].gb_b, ++m;
      }
      df /= static_cast<float>(m), dgb /= static_cast<float>(m);
      if (std::abs(df) >= std::max(ws.f_min, ws.f_noise) && df / dgb < 2.0f) ws.sign[i] = gbs[i];
    }
    surface_cache.push_back(std::move(ws));
    return surface_cache.back();
  };
  // A surface boundary runs along the stripe over neighbouring columns, while noise on
  // the sides' few pixels makes two surfaces of one column alone: column c's sides count
  // as two surfaces when at least two_surface_neighbours of its four nearest columns
  // (+-2, adjacent in the image) see the same change (0: every column by itself).
  const int neighbours_needed = options.two_surface_neighbours;
  auto neighbours_agree = [&](const std::vector<int>& signs, std::size_t c) {
    if (neighbours_needed <= 0) return true;
    int agree = 0;
    for (const int d : {-2, -1, 1, 2}) {
      const long j = static_cast<long>(c) + d;
      if (j < 0 || j >= static_cast<long>(columns.size()) || columns[static_cast<std::size_t>(j)].u != columns[c].u + d)
        continue;
      agree += signs[static_cast<std::size_t>(j)] == signs[c];
    }
    return agree >= neighbours_needed;
  };
  auto sides = [&](std::size_t c, int w) {
    Sides sd = raw_sides(columns[c], w);
    const WindowSurfaces& ws = window_surfaces(w);
    sd.sign = ws.sign[c];
    if (sd.sign != 0 && !neighbours_agree(ws.sign, c)) sd.sign = 0;
    return sd;
  };
  // The split of column c's window where its green + blue changes from the side above's
  // level to the one below's (pixels before it on the upper side): the split that fits
  // the pixels between the sides best.
  auto green_blue_split = [&](const Column& col, const Sides& sd) {
    const int ia = sd.ia, ib = sd.ib;
    const float gb_a = sd.gb_a, gb_b = sd.gb_b;
    int split = ia + 1;
    double cost = 0.0;
    for (int i = ia + 1; i < ib; ++i) cost += std::abs(col.gb[i] - gb_b);
    double best = cost;
    for (int k = ia + 2; k <= ib; ++k) {
      cost += std::abs(col.gb[k - 1] - gb_a) - std::abs(col.gb[k - 1] - gb_b);
      if (cost < best) best = cost, split = k;
    }
    return split;
  };
  auto two_surface_split = [&](std::size_t c, int w) {
    TwoSurfaceSplit t;
    const Sides sd = sides(c, w);
    if (sd.sign == 0) return t;
    t.split = green_blue_split(columns[c], sd), t.a = sd.a, t.b = sd.b;
    return t;
  };
  // Column c's green + blue boundary by its change alone (StripePeak::background_edge_px):
  // the split, or -1 where the sides' green + blue agree or too few neighbours see the
  // same change.
  auto background_split = [&](std::size_t c, int w) {
    const Sides sd = raw_sides(columns[c], w);
    if (sd.sign != 2) return -1;
    const WindowSurfaces& ws = window_surfaces(w);
    if (ws.gb_sign[c] == 0 || !neighbours_agree(ws.gb_sign, c)) return -1;
    return green_blue_split(columns[c], sd);
  };
  auto wide_offset = [&](std::size_t c, int w) {
    const Column& col = columns[c];
    if (!col.saturated) {
      const TwoSurfaceSplit t = two_surface_split(c, w);
      if (t.split >= 0) {
        double sw = 0.0, swx = 0.0;
        for (int i = col.i0 - w; i <= col.i0 + w; ++i) {
          const double e = std::max(0.0f, col.prof[i] - (i < t.split ? t.a : t.b));
          sw += e, swx += e * (i - col.i0);
        }
        return sw > 0.0 ? swx / sw : std::numeric_limits<double>::quiet_NaN();
      }
      return WideCentreOfGravity(col.prof, col.n, col.i0, w);
    }
    int l = col.i0, r = col.i0;
    while (l > 0 && col.red[l - 1] == 255) --l;
    while (r < col.n - 1 && col.red[r + 1] == 255) ++r;
    if (options.saturated_two_surface_crossings) {
      // Two surfaces about a clipped profile: each pixel less its own side's level, the
      // centre of the two flanks' crossings of half the lower clipped height (a symmetric
      // profile's flanks, clipped or not, cross one level symmetrically about its centre).
      const TwoSurfaceSplit t = two_surface_split(c, w);
      if (t.split >= 0) {
        auto e = [&](int i) { return static_cast<double>(col.prof[i] - (i < t.split ? t.a : t.b)); };
        const double half = 0.5 * std::min(e(l), e(r));
        int il = l, ir = r;
        while (il > 0 && e(il - 1) >= half) --il;
        while (ir < col.n - 1 && e(ir + 1) >= half) ++ir;
        if (half > 0.0 && il > 0 && ir < col.n - 1) {
          const double xl = il - (e(il) - half) / (e(il) - e(il - 1));
          const double xr = ir + (e(ir) - half) / (e(ir) - e(ir + 1));
          return 0.5 * (xl + xr) - col.i0;
        }
      }
    }
    return CentreOfGravityOver(col.prof, col.n, l - w, r + w) - col.i0;
  };
  // The window from a few candidates as wide as that width and wider: the one whose rows
  // scatter least about straight lines through runs of 15 neighbouring columns
  // (a face's stripe is straight in the image), by the median of the runs' residual
  // variances. Where the row noise is speckle, a window wider than the stripe averages
  // more of it; where it is read noise, a wider window adds it.
  if (options.estimator == PeakEstimator::kCentreOfGravityWide && options.choose_window) {
    constexpr int kRun = 15;
    std::vector<int> candidates;
    for (const double f : {1.0, 1.5, 2.0, 2.5}) {
      const int w = std::clamp(static_cast<int>(std::lround(f * cog_w)), 2, kPad - 2);
      if (candidates.empty() || w != candidates.back()) candidates.push_back(w);
    }
    double best_score = std::numeric_limits<double>::infinity();
    int best_w = cog_w;
    std::vector<double> scores;
    for (const int w : candidates) {
      scores.clear();
      std::size_t i = 0;
      while (i + kRun <= columns.size()) {
        double su = 0, sv = 0, suu = 0, suv = 0, svv = 0, prev = 0;
        bool ok = true;
        for (int k = 0; k < kRun && ok; ++k) {
          const Column& col = columns[i + k];
          ok = k == 0 || col.u == columns[i + k - 1].u + 1;
          if (!ok) break;
          const double v = col.a + col.i0 + wide_offset(i + k, w);
          ok = std::isfinite(v) && (k == 0 || std::abs(v - prev) < 8.0);
          prev = v;
          const double u = k;
          su += u, sv += v, suu += u * u, suv += u * v, svv += v * v;
        }
        if (!ok) {
          ++i;
          continue;
        }
        const double n = kRun, cuu = suu - su * su / n, cuv = suv - su * sv / n, cvv = svv - sv * sv / n;
        scores.push_back((cvv - cuv * cuv / cuu) / (n - 2.0));
        i += kRun;
      }
      if (scores.size() < 5) break;
      std::nth_element(scores.begin(), scores.begin() + scores.size() / 2, scores.end());
      const double score = scores[scores.size() / 2];
      if (score < best_score) best_score = score, best_w = w;
    }
    cog_w = best_w;
  }
  // Pass 2: the sub-pixel offsets.
  peaks.reserve(columns.size());
  for (std::size_t c = 0; c < columns.size(); ++c) {
    const Column& col = columns[c];
    double off = std::numeric_limits<double>::quiet_NaN();
    if (options.estimator == PeakEstimator::kCentreOfGravityWide) {
      off = wide_offset(c, cog_w);
    } else if (col.saturated) {
      // A clipped profile keeps its symmetric flanks: the Blais-Rioux zero crossing (over
      // +-2 px) still finds its centre; the plateau's centre only when that fails.
      off = PeakOffset(col.prof, col.n, col.i0, PeakEstimator::kBlaisRioux);
      if (!std::isfinite(off)) {
        int l = col.i0, r = col.i0;
        while (l > 0 && col.red[l - 1] == 255) --l;
        while (r < col.n - 1 && col.red[r + 1] == 255) ++r;
        double sw = 0.0, swx = 0.0;
        for (int i = l; i <= r; ++i) sw += col.prof[i], swx += col.prof[i] * i;
        off = (sw > 0.0 ? swx / sw : 0.5 * (l + r)) - col.i0;
      }
    } else {
      off = PeakOffset(col.prof, col.n, col.i0, options.estimator);
    }
    if (!std::isfinite(off)) continue;
    StripePeak pk{static_cast<double>(col.u), col.a + col.i0 + off, col.prof[col.i0], col.saturated};
    if (!col.saturated) {
      const TwoSurfaceSplit t = two_surface_split(c, cog_w);
      // Pixel centre i0 + off lies before the split (the upper side) or not.
      if (t.split >= 0) pk.surface_edge = col.i0 + off + 0.5 < t.split ? +1 : -1;
      // pixel `split` begins the lower side: the boundary lies half a pixel above its centre
      const int b = background_split(c, cog_w);
      if (b >= 0) pk.background_edge_px = b - 0.5 - (col.i0 + off);
    }
    peaks.push_back(pk);
  }
  // Drop the columns whose peak is weak against the stripe's typical one (noise where
  // the laser hits nothing).
  if (!peaks.empty()) {
    std::vector<float> amp;
    amp.reserve(peaks.size());
    for (const StripePeak& p : peaks) amp.push_back(p.amplitude);
    const std::size_t q = amp.size() * 9 / 10;
    std::nth_element(amp.begin(), amp.begin() + q, amp.end());
    const float floor = static_cast<float>(options.relative_amplitude) * amp[q];
    peaks.erase(std::remove_if(peaks.begin(), peaks.end(), [&](const StripePeak& p) { return p.amplitude < floor; }),
                peaks.end());
  }
  return peaks;
}

}  // namespace palletdock::perception
