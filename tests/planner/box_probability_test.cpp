// Tests of the box probability against independent methods: exact 1-D products for a
// diagonal covariance, a nested adaptive quadrature of the density after a Cholesky
// change of variables (separation of variables, not Plackett's reduction), a Monte
// Carlo of 1e7 samples, and Plackett's derivative identity for smoothness.
#include "palletdock/planner/box_probability.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <numbers>
#include <random>
#include <string>

namespace palletdock::planner {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

std::string Sci(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

double Phi(double x) { return 0.5 * std::erfc(-x / std::numbers::sqrt2); }
double Pdf(double x) { return std::exp(-0.5 * x * x) / std::sqrt(2.0 * std::numbers::pi); }
// Phi(b) - Phi(a) without cancellation in either tail.
double PhiInterval(double a, double b) {
  if (b <= a) return 0.0;
  return (a > 0.0) ? Phi(-a) - Phi(-b) : Phi(b) - Phi(a);
}

// 16-point Gauss-Legendre nodes on [-1, 1] (Newton on the Legendre recurrence).
struct Gl16 {
  std::array<double, 16> x{}, w{};
  Gl16() {
    const int n = 16;
    for (int i = 0; i < n; ++i) {
      double z = std::cos(std::numbers::pi * (i + 0.75) / (n + 0.5));
      for (int it = 0; it < 100; ++it) {
        double p0 = 1.0, p1 = z;
        for (int k = 2; k <= n; ++k) {
          const double p2 = ((2.0 * k - 1.0) * z * p1 - (k - 1.0) * p0) / k;
          p0 = p1;
          p1 = p2;
        }
        const double dp = n * (z * p1 - p0) / (z * z - 1.0);
        z -= p1 / dp;
        if (it > 5 && std::abs(p1 / dp) < 1e-16) {
          x[i] = z;
          w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
          break;
        }
      }
    }
  }
};
const Gl16 kGl;

// Recursive adaptive Gauss-Legendre (16 points against the two halves) of f on [a, b]:
// a segment is accepted when the two agree to tol_per_unit * length (or to rounding,
// rel_floor of the segment's absolute integral), at most 18 bisections deep.
template <typename F>
double IntegrateRec(const F& f, double a, double b, double coarse, double tol_per_unit, double rel_floor, int depth) {
  auto rule = [&](double lo, double hi, double* abs_v) {
    const double half = 0.5 * (hi - lo);
    double s = 0.0, sa = 0.0;
    for (int i = 0; i < 16; ++i) {
      const double v = f(lo + half * (kGl.x[i] + 1.0));
      s += kGl.w[i] * v;
      sa += kGl.w[i] * std::abs(v);
    }
    *abs_v = sa * half;
    return s * half;
  };
  const double m = 0.5 * (a + b);
  double al = 0.0, ar = 0.0;
  const double left = rule(a, m, &al), right = rule(m, b, &ar);
  const double fine = left + right;
  if (std::abs(fine - coarse) <= std::max(tol_per_unit * (b - a), rel_floor * (al + ar)) || depth >= 18) return fine;
  return IntegrateRec(f, a, m, left, tol_per_unit, rel_floor, depth + 1) +
         IntegrateRec(f, m, b, right, tol_per_unit, rel_floor, depth + 1);
}

template <typename F>
double Integrate(const F& f, double a, double b, double abs_tol, double rel_floor = 1e-15) {
  const double half = 0.5 * (b - a);
  double s = 0.0;
  for (int i = 0; i < 16; ++i) s += kGl.w[i] * f(a + half * (kGl.x[i] + 1.0));
  return IntegrateRec(f, a, b, s * half, abs_tol / (b - a), rel_floor, 0);
}

struct Reference {
  double inside{0.0};
  double outside{0.0};
};

// P and 1 - P by separation of variables: X = mean + L z with L the Cholesky factor,
// the box becomes z1 in [al1, be1], z2 in [al2(z1), be2(z1)], z3 in [al3(z1,z2), be3(z1,z2)];
// the innermost integral is exact and the outer two are nested adaptive quadratures.
// The outside probability is summed from its own (positive) terms, never as 1 - P.
Reference NestedQuadrature(const Eigen::Vector3d& mean, const Eigen::Matrix3d& cov, const Eigen::Vector3d& lower,
                           const Eigen::Vector3d& upper, double scale) {
  const Eigen::Matrix3d L = cov.llt().matrixL();
  const double z_cap = 12.0;  // |z| > 12 carries < 1e-32 of the mass
  auto bounds = [&](int i, double shift) {
    return std::pair<double, double>{(lower(i) - mean(i) - shift) / L(i, i), (upper(i) - mean(i) - shift) / L(i, i)};
  };
  const double tol = 1e-14 * scale;
  auto [al1, be1] = bounds(0, 0.0);
  Reference r;
  auto inner = [&](double z1, bool outside) {
    auto [al2, be2] = bounds(1, L(1, 0) * z1);
    const double lo = std::max(al2, -z_cap), hi = std::min(be2, z_cap);
    double v = outside ? Phi(al2) + Phi(-be2) : 0.0;
    if (hi > lo) {
      v += Integrate(
          [&](double z2) {
            auto [al3, be3] = bounds(2, L(2, 0) * z1 + L(2, 1) * z2);
            return Pdf(z2) * (outside ? Phi(al3) + Phi(-be3) : PhiInterval(al3, be3));
          },
          lo, hi, 1e-2 * tol, 1e-15);
    }
    return v;
  };
  const double lo = std::max(al1, -z_cap), hi = std::min(be1, z_cap);
  r.outside = Phi(al1) + Phi(-be1);
  if (hi > lo) {
    // The outer integrand carries the inner quadrature's error (~1e-15 relative), so the
    // outer acceptance floor is 1e-13 relative.
    r.inside = Integrate([&](double z1) { return Pdf(z1) * inner(z1, false); }, lo, hi, tol, 1e-13);
    r.outside += Integrate([&](double z1) { return Pdf(z1) * inner(z1, true); }, lo, hi, tol, 1e-13);
  }
  return r;
}

struct Case {
  Eigen::Vector3d mean, lower, upper;
  Eigen::Matrix3d cov;
};

// Random covariance with correlations up to |rho| = max_rho, random mean and box.
Case RandomCase(std::mt19937_64& rng, double max_rho) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_real_distribution<double> s(0.3, 2.0);
  Case c;
  Eigen::Matrix3d R;
  while (true) {
    const double r12 = max_rho * u(rng), r13 = max_rho * u(rng), r23 = max_rho * u(rng);
    R << 1, r12, r13, r12, 1, r23, r13, r23, 1;
    if (R.determinant() > 1e-6) break;
  }
  const Eigen::Vector3d sigma(s(rng), s(rng), s(rng));
  c.cov = sigma.asDiagonal() * R * sigma.asDiagonal();
  for (int i = 0; i < 3; ++i) {
    c.mean(i) = u(rng);
    const double lo = c.mean(i) + sigma(i) * 2.5 * (u(rng) - 0.4);
    c.lower(i) = lo;
    c.upper(i) = lo + sigma(i) * (0.2 + 2.0 * (u(rng) + 1.0));
  }
  return c;
}

TEST(BivariateNormalUpper, MatchesOneDimensionalQuadratureIncludingTails) {
  // L(h,k;r) = int_h^inf phi(x) Phi((r x - k)/sqrt(1 - r^2)) dx, adaptive to 1e-17 relative.
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int n = 0; n < 200; ++n) {
    const double h = 4.0 * u(rng), k = 4.0 * u(rng);
    const double r = (n % 4 == 0) ? 0.9999 * u(rng) : 0.98 * u(rng);
    const double s = std::sqrt((1.0 - r) * (1.0 + r));
    const double ref =
        Integrate([&](double x) { return Pdf(x) * Phi((r * x - k) / s); }, h, 12.0, 1e-18) +
        Integrate([&](double x) { return Pdf(x) * Phi((r * x - k) / s); }, std::max(h, 12.0), 40.0, 1e-18);
    EXPECT_NEAR(BivariateNormalUpper(h, k, r), ref, 2e-15) << h << " " << k << " " << r;
  }
  // Positive correlation in the upper tail keeps relative accuracy.
  for (double r : {0.2, 0.6, 0.9, 0.95, 0.999}) {
    const double h = 5.0, k = 5.5, s = std::sqrt((1.0 - r) * (1.0 + r));
    const double ref = Integrate([&](double x) { return Pdf(x) * Phi((r * x - k) / s); }, h, 40.0, 1e-40);
    EXPECT_NEAR(BivariateNormalUpper(h, k, r) / ref, 1.0, 1e-12) << r;
  }
}

TEST(BoxProbability, MatchesNestedQuadratureOnRandomCorrelatedCases) {
  std::mt19937_64 rng(2026);
  double worst = 0.0;
  for (int n = 0; n < 60; ++n) {
    const Case c = RandomCase(rng, n % 3 == 0 ? 0.999 : 0.9);
    const Reference ref = NestedQuadrature(c.mean, c.cov, c.lower, c.upper, 1.0);
    const double p = BoxProbability(c.mean, c.cov, c.lower, c.upper);
    const double q = BoxFailure(c.mean, c.cov, c.lower, c.upper);
    // The reference's quadrature tolerance is 1e-15 per level; 1e-12 is the contract.
    EXPECT_NEAR(p, ref.inside, 1e-12) << "case " << n;
    EXPECT_NEAR(q, ref.outside, 1e-12) << "case " << n;
    EXPECT_NEAR(p + q, 1.0, 1e-14) << "case " << n;
    worst = std::max({worst, std::abs(p - ref.inside), std::abs(q - ref.outside)});
  }
  RecordProperty("worst_abs_error", Sci(worst));
}

TEST(BoxProbability, StronglyCorrelatedNearSingularCovarianceStaysAccurate) {
  // |rho| = 0.99999 on one pair and 0.999 on another: smallest eigenvalue ~ 1e-5.
  const Eigen::Vector3d sigma(0.01, 0.02, 0.015);
  Eigen::Matrix3d R;
  R << 1, 0.99999, 0.2, 0.99999, 1, 0.2, 0.2, 0.2, 1;
  const Eigen::Matrix3d cov = sigma.asDiagonal() * R * sigma.asDiagonal();
  for (const double shift : {-0.01, 0.0, 0.004, 0.02}) {
    const Eigen::Vector3d mean(shift, 0.0, 0.003);
    const Eigen::Vector3d lower(-0.01, -0.02, -0.02), upper(0.012, 0.03, 0.02);
    const Reference ref = NestedQuadrature(mean, cov, lower, upper, 1.0);
    EXPECT_NEAR(BoxProbability(mean, cov, lower, upper), ref.inside, 1e-12) << shift;
    EXPECT_NEAR(BoxFailure(mean, cov, lower, upper), ref.outside, 1e-12) << shift;
  }
}

TEST(BoxFailure, KeepsRelativeAccuracyForDiagonalCovarianceAtOneInAMillionAndBillion) {
  // Independent axes: 1 - P = 1 - prod(1 - q_i), q_i = Phi(a_i) + Phi(-b_i), exactly
  // -expm1(sum log1p(-q_i)) with every term relative-accurate.
  const Eigen::Vector3d sigma(0.003, 0.002, 0.004);
  const Eigen::Matrix3d cov = sigma.cwiseProduct(sigma).asDiagonal();
  for (const double half_sigmas : {4.9, 6.1, 7.0, 8.0}) {  // failures ~1e-6, 1e-9, 1e-11, 1e-15
    const Eigen::Vector3d mean(0.001, -0.0005, 0.0);
    const Eigen::Vector3d lower = -half_sigmas * sigma, upper = half_sigmas * sigma;
    double s = 0.0;
    for (int i = 0; i < 3; ++i) {
      const double q = Phi((lower(i) - mean(i)) / sigma(i)) + Phi(-(upper(i) - mean(i)) / sigma(i));
      s += std::log1p(-q);
    }
    const double exact = -std::expm1(s);
    const double q = BoxFailure(mean, cov, lower, upper);
    EXPECT_NEAR(q / exact, 1.0, 1e-12) << "failure " << exact;
    RecordProperty("rel_error_at_" + Sci(exact), Sci(std::abs(q / exact - 1.0)));
    EXPECT_NEAR(LogBoxFailure(mean, cov, lower, upper), std::log(exact), 1e-12) << "failure " << exact;
  }
}

TEST(BoxFailure, KeepsRelativeAccuracyForCorrelatedSmallFailures) {
  // Correlated covariance like a docking error (y and theta strongly coupled), box at
  // 5..7 sigma: the failure, 1e-6 down to 1e-11, against the nested quadrature of its
  // own positive terms (tolerance relative to the failure).
  const Eigen::Vector3d sigma(0.002, 0.0018, 0.003);
  Eigen::Matrix3d R;
  R << 1, 0.3, 0.2, 0.3, 1, 0.95, 0.2, 0.95, 1;
  const Eigen::Matrix3d cov = sigma.asDiagonal() * R * sigma.asDiagonal();
  for (const double k : {4.8, 5.5, 6.2, 7.0}) {
    const Eigen::Vector3d mean(0.0005, -0.0003, 0.0004);
    const Eigen::Vector3d lower = -k * sigma, upper = k * sigma;
    const double q = BoxFailure(mean, cov, lower, upper);
    const Reference ref = NestedQuadrature(mean, cov, lower, upper, q);
    EXPECT_NEAR(q / ref.outside, 1.0, 1e-10) << "failure " << ref.outside;
    RecordProperty("rel_error_at_" + Sci(ref.outside), Sci(std::abs(q / ref.outside - 1.0)));
  }
}

TEST(BoxProbability, MatchesMonteCarloWithinFourSigma) {
  // 1e7 samples: the estimate's std is sqrt(p(1-p)/n) ~ 1.6e-4; 4 sigma is a false
  // alarm rate of 6e-5 (and the seed is fixed).
  const Eigen::Vector3d mean(0.1, -0.2, 0.05);
  Eigen::Matrix3d cov;
  cov << 0.04, 0.018, -0.006, 0.018, 0.09, 0.02, -0.006, 0.02, 0.01;
  const Eigen::Vector3d lower(-0.1, -0.4, -kInf), upper(0.3, 0.1, 0.1);
  const Eigen::Matrix3d L = cov.llt().matrixL();
  std::mt19937_64 rng(7);
  std::normal_distribution<double> z;
  const int n = 10'000'000;
  long hits = 0;
  for (int s = 0; s < n; ++s) {
    const Eigen::Vector3d x = mean + L * Eigen::Vector3d(z(rng), z(rng), z(rng));
    hits += (x.array() >= lower.array()).all() && (x.array() <= upper.array()).all();
  }
  const double p_mc = static_cast<double>(hits) / n;
  const double p = BoxProbability(mean, cov, lower, upper);
  EXPECT_NEAR(p_mc, p, 4.0 * std::sqrt(p * (1.0 - p) / n));
}

TEST(BoxProbability, InfiniteBoundsReduceToLowerDimensions) {
  Eigen::Matrix3d cov;
  cov << 1.0, 0.5, 0.3, 0.5, 2.0, -0.4, 0.3, -0.4, 0.5;
  const Eigen::Vector3d mean(0.2, -0.1, 0.3);
  // Axis 2 unbounded: the bivariate box of axes 0, 1 from four orthants.
  const double s0 = 1.0, s1 = std::sqrt(2.0), r01 = 0.5 / (s0 * s1);
  const double a0 = (-0.5 - 0.2) / s0, b0 = (1.0 - 0.2) / s0, a1 = (-1.0 + 0.1) / s1, b1 = (0.7 + 0.1) / s1;
  const double p2 = BivariateNormalUpper(a0, a1, r01) - BivariateNormalUpper(b0, a1, r01) -
                    BivariateNormalUpper(a0, b1, r01) + BivariateNormalUpper(b0, b1, r01);
  EXPECT_NEAR(BoxProbability(mean, cov, {-0.5, -1.0, -kInf}, {1.0, 0.7, kInf}), p2, 1e-15);
  // Everything unbounded: probability one, failure zero.
  EXPECT_EQ(BoxProbability(mean, cov, Eigen::Vector3d::Constant(-kInf), Eigen::Vector3d::Constant(kInf)), 1.0);
  EXPECT_EQ(BoxFailure(mean, cov, Eigen::Vector3d::Constant(-kInf), Eigen::Vector3d::Constant(kInf)), 0.0);
  // A lower orthant equals the trivariate CDF of the standardised limits.
  const Eigen::Vector3d up(0.4, 0.2, 0.1);
  const Eigen::Vector3d sig = cov.diagonal().cwiseSqrt();
  const Eigen::Vector3d h = (up - mean).cwiseQuotient(sig);
  EXPECT_NEAR(BoxProbability(mean, cov, Eigen::Vector3d::Constant(-kInf), up),
              TrivariateNormalCdf(h, 0.5 / (sig(0) * sig(1)), 0.3 / (sig(0) * sig(2)), -0.4 / (sig(1) * sig(2))),
              1e-16);
  const Reference ref = NestedQuadrature(mean, cov, Eigen::Vector3d::Constant(-kInf), up, 1.0);
  EXPECT_NEAR(BoxProbability(mean, cov, Eigen::Vector3d::Constant(-kInf), up), ref.inside, 1e-12);
}

// dP/dr_ij by Plackett's identity: each corner's lower orthant has derivative
// phi2(h_i, h_j; r_ij) Phi((h_k - mu_k|ij) / sigma_k|ij); corners signed as in the box.
double PlackettDerivative(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Matrix3d& R, int i,
                          int j) {
  const int k = 3 - i - j;
  double d = 0.0;
  for (int corner = 0; corner < 8; ++corner) {
    Eigen::Vector3d h;
    int n_lower = 0;
    for (int m = 0; m < 3; ++m) {
      const bool up = (corner >> m) & 1;
      h(m) = up ? b(m) : a(m);
      n_lower += up ? 0 : 1;
    }
    const double r = R(i, j), om = 1.0 - r * r;
    const double phi2 = std::exp(-(h(i) * h(i) - 2 * r * h(i) * h(j) + h(j) * h(j)) / (2 * om)) /
                        (2 * std::numbers::pi * std::sqrt(om));
    const double mu = ((R(k, i) - r * R(k, j)) * h(i) + (R(k, j) - r * R(k, i)) * h(j)) / om;
    const double var = 1.0 - (R(k, i) * R(k, i) - 2 * r * R(k, i) * R(k, j) + R(k, j) * R(k, j)) / om;
    const double v = phi2 * Phi((h(k) - mu) / std::sqrt(var));
    d += (n_lower % 2 == 0) ? v : -v;
  }
  return d;
}

TEST(BoxProbability, IsSmoothAcrossInternalBranchSwitches) {
  // Sweep r23 through 0.925 (the bivariate formula's switch) and r12 through |r23|
  // (the trivariate reordering): the central difference with step 1e-5 must match
  // Plackett's derivative. Its truncation error is ~1e-10 and its rounding error
  // ~1e-15/1e-5 = 1e-10, so 1e-8 would reveal any jump in P larger than ~1e-13.
  const Eigen::Vector3d a(-1.2, -0.8, -1.5), b(0.9, 1.3, 0.6);
  const double step = 1e-5;
  auto prob = [&](const Eigen::Matrix3d& R) { return BoxProbability(Eigen::Vector3d::Zero(), R, a, b); };
  for (double r23 = 0.90; r23 <= 0.95; r23 += 0.0025) {
    Eigen::Matrix3d R;
    R << 1, 0.3, 0.2, 0.3, 1, r23, 0.2, r23, 1;
    Eigen::Matrix3d Rp = R, Rm = R;
    Rp(1, 2) = Rp(2, 1) = r23 + step;
    Rm(1, 2) = Rm(2, 1) = r23 - step;
    EXPECT_NEAR((prob(Rp) - prob(Rm)) / (2 * step), PlackettDerivative(a, b, R, 1, 2), 1e-8) << "r23 " << r23;
  }
  for (double r12 = 0.55; r12 <= 0.65; r12 += 0.005) {  // crosses |r23| = 0.6 and |r13| = 0.6
    Eigen::Matrix3d R;
    R << 1, r12, 0.6 + 1e-9, r12, 1, 0.6 - 1e-9, 0.6 + 1e-9, 0.6 - 1e-9, 1;
    Eigen::Matrix3d Rp = R, Rm = R;
    Rp(0, 1) = Rp(1, 0) = r12 + step;
    Rm(0, 1) = Rm(1, 0) = r12 - step;
    EXPECT_NEAR((prob(Rp) - prob(Rm)) / (2 * step), PlackettDerivative(a, b, R, 0, 1), 1e-8) << "r12 " << r12;
  }
}

TEST(BoxFailure, LogIsSmoothInTheMean) {
  // d log Q / d mu_0 by central differences at two steps agrees (Richardson: the
  // difference is O(step^2)); a jump of relative size 1e-12 would break it.
  const Eigen::Vector3d sigma(0.002, 0.0018, 0.003);
  Eigen::Matrix3d R;
  R << 1, 0.3, 0.2, 0.3, 1, 0.95, 0.2, 0.95, 1;
  const Eigen::Matrix3d cov = sigma.asDiagonal() * R * sigma.asDiagonal();
  const Eigen::Vector3d lower = -6.0 * sigma, upper = 6.0 * sigma;
  for (double m0 = -0.004; m0 <= 0.004; m0 += 0.0005) {
    auto f = [&](double m) { return LogBoxFailure({m, 0.0, 0.0}, cov, lower, upper); };
    const double h = 2e-7;
    const double d1 = (f(m0 + h) - f(m0 - h)) / (2 * h);
    const double d2 = (f(m0 + 2 * h) - f(m0 - 2 * h)) / (4 * h);
    EXPECT_NEAR(d1, d2, 1e-6 * (1.0 + std::abs(d1))) << "mean " << m0;
  }
}

TEST(MixtureFailure, IsTheWeightedSumOfComponentFailuresAndMatchesMonteCarlo) {
  GaussianMixture mix;
  Eigen::Matrix3d c1, c2;
  c1 << 4e-5, 1e-5, 0.0, 1e-5, 3e-5, 2e-5, 0.0, 2e-5, 5e-5;
  c2 << 9e-5, -2e-5, 1e-5, -2e-5, 4e-5, 0.0, 1e-5, 0.0, 2e-5;
  mix.components.push_back({0.7, {Eigen::Vector3d(0.002, -0.001, 0.001), c1}, "a"});
  mix.components.push_back({0.3, {Eigen::Vector3d(-0.004, 0.003, -0.002), c2}, "b"});
  const Eigen::Vector3d goal = Eigen::Vector3d::Zero(), half(0.01, 0.01, 0.0175);
  const double p_fail = MixtureFailure(mix, goal, half);
  double expected = 0.0;
  for (const auto& c : mix.components)
    expected += c.weight * (1.0 - BoxProbability(c.gaussian.mean, c.gaussian.covariance, goal - half, goal + half));
  EXPECT_NEAR(p_fail, expected, 1e-14);
  EXPECT_NEAR(LogMixtureFailure(mix, goal, half), std::log(p_fail), 1e-15);
  // Monte Carlo, 2e6 samples: std sqrt(p(1-p)/n); 4 sigma.
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> uw;
  std::normal_distribution<double> z;
  const Eigen::Matrix3d L1 = c1.llt().matrixL(), L2 = c2.llt().matrixL();
  const int n = 2'000'000;
  long fails = 0;
  for (int s = 0; s < n; ++s) {
    const bool first = uw(rng) < 0.7;
    const auto& g = mix.components[first ? 0 : 1].gaussian;
    const Eigen::Vector3d x = g.mean + (first ? L1 : L2) * Eigen::Vector3d(z(rng), z(rng), z(rng));
    fails += ((x - goal).cwiseAbs().array() > half.array()).any();
  }
  EXPECT_NEAR(static_cast<double>(fails) / n, p_fail, 4.0 * std::sqrt(p_fail * (1.0 - p_fail) / n));
}

TEST(MixtureFailure, SmallFailureKeepsRelativeAccuracyInLogSpace) {
  // Two tight components at ~6 sigma: P_fail ~ 1e-9, far below 1 - P's rounding.
  GaussianMixture mix;
  const Eigen::Vector3d sigma(0.0015, 0.0015, 0.0025);
  const Eigen::Matrix3d cov = sigma.cwiseProduct(sigma).asDiagonal();
  mix.components.push_back({0.5, {Eigen::Vector3d::Zero(), cov}, "a"});
  mix.components.push_back({0.5, {Eigen::Vector3d(0.0005, 0.0, 0.0), cov}, "b"});
  const Eigen::Vector3d half = 6.5 * sigma;
  double exact = 0.0;
  for (const auto& c : mix.components) {
    double s = 0.0;
    for (int i = 0; i < 3; ++i)
      s += std::log1p(-(Phi((-half(i) - c.gaussian.mean(i)) / sigma(i)) + Phi((-half(i) + c.gaussian.mean(i)) / sigma(i))));
    exact += 0.5 * -std::expm1(s);
  }
  EXPECT_LT(exact, 1e-8);
  EXPECT_NEAR(LogMixtureFailure(mix, Eigen::Vector3d::Zero(), half), std::log(exact), 1e-12);
}

void ExpectField(const std::function<void()>& f, const std::string& field) {
  try {
    f();
    ADD_FAILURE() << "no ValidationError for " << field;
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), field) << e.what();
  }
}

TEST(BoxProbability, RejectsBadInputNamingTheField) {
  const Eigen::Matrix3d cov = Eigen::Matrix3d::Identity();
  const Eigen::Vector3d m = Eigen::Vector3d::Zero(), lo = -Eigen::Vector3d::Ones(), hi = Eigen::Vector3d::Ones();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  ExpectField([&] { BoxProbability({0, nan, 0}, cov, lo, hi); }, "mean[1]");
  ExpectField([&] { BoxProbability(m, cov, {0, 0, nan}, hi); }, "lower[2]");
  ExpectField([&] { BoxFailure(m, cov, lo, {1, 1, -2}); }, "lower[2]");
  Eigen::Matrix3d zero_var = cov;
  zero_var(1, 1) = 0.0;
  ExpectField([&] { BoxProbability(m, zero_var, lo, hi); }, "covariance[1][1]");
  Eigen::Matrix3d singular;
  singular << 1, 1 - 1e-13, 0, 1 - 1e-13, 1, 0, 0, 0, 1;
  ExpectField([&] { BoxFailure(m, singular, lo, hi); }, "covariance");
  Eigen::Matrix3d not_pd;
  not_pd << 1, 0.9, 0.9, 0.9, 1, -0.9, 0.9, -0.9, 1;
  ExpectField([&] { BoxProbability(m, not_pd, lo, hi); }, "covariance");
  GaussianMixture mix;
  mix.components.push_back({1.0, {m, cov}, "a"});
  ExpectField([&] { MixtureFailure(mix, m, {0.01, 0.0, 0.01}); }, "half_width[1]");
  ExpectField([&] { MixtureFailure(mix, {nan, 0, 0}, hi); }, "goal[0]");
  mix.components[0].weight = 0.5;
  ExpectField([&] { MixtureFailure(mix, m, hi); }, "mixture.components[].weight");
}

}  // namespace
}  // namespace palletdock::planner
