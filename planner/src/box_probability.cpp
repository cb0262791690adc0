#include "palletdock/planner/box_probability.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "palletdock/model/se2.h"

namespace palletdock::planner {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kTwoPi = 2.0 * std::numbers::pi;


std::string Idx(const std::string& name, int i) { return name + "[" + std::to_string(i) + "]"; }

// Gauss-Legendre rule of order N on [-1, 1], nodes by Newton's method on the Legendre
// three-term recurrence (converged to machine precision).
template <int N>
struct GaussLegendre {
  std::array<double, N> x{};
  std::array<double, N> w{};
  // P_N(z) and P_N'(z) by the three-term recurrence.
  static std::pair<double, double> Legendre(double z) {
    double p0 = 1.0;
    double p1 = z;
    for (int n = 2; n <= N; ++n) {
      const double p2 = ((2.0 * n - 1.0) * z * p1 - (n - 1.0) * p0) / n;
      p0 = p1;
      p1 = p2;
    }
    return {p1, N * (z * p1 - p0) / (z * z - 1.0)};
  }

  GaussLegendre() {
    for (int i = 0; i < N; ++i) {
      double z = std::cos(std::numbers::pi * (i + 0.75) / (N + 0.5));
      for (int iter = 0; iter < 100; ++iter) {
        const auto [p, d] = Legendre(z);
        const double dz = p / d;
        z -= dz;
        if (std::abs(dz) < 1e-17) break;
      }
      // The derivative at the converged node, for the weight.
      const double dp = Legendre(z).second;
      x[i] = z;
      w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
  }
};

const GaussLegendre<20>& Gl20() {
  static const GaussLegendre<20> g;
  return g;
}
const GaussLegendre<10>& Gl10() {
  static const GaussLegendre<10> g;
  return g;
}

// Sum over a rule of f((x+1)/2 * s) weights w; `f(theta_fraction)` with fraction in (0,1).
template <int N, typename F>
double SumRule(const GaussLegendre<N>& g, F&& f) {
  double s = 0.0;
  for (int i = 0; i < N; ++i) s += g.w[i] * f(0.5 * (g.x[i] + 1.0));
  return s;
}

// Drezner-Wesolowsky / Genz upper bivariate orthant for finite h, k and |r| <= 1.
template <int N>
double BvnFinite(const GaussLegendre<N>& g, double h, double k, double r) {
  double hk = h * k;
  double bvn = 0.0;
  if (std::abs(r) < 0.925) {
    // L = Phi(-h)Phi(-k) + 1/(2 pi) int_0^{asin r} exp(-(h^2+k^2-2hk sin t)/(2 cos^2 t)) dt
    const double hs = 0.5 * (h * h + k * k);
    const double asr = std::asin(r);
    bvn = SumRule(g, [&](double u) {
      const double sn = std::sin(asr * u);
      return std::exp((sn * hk - hs) / (1.0 - sn * sn));
    });
    return bvn * asr / (4.0 * std::numbers::pi) + NormalCdf(-h) * NormalCdf(-k);
  }
  // |r| near one: integrate in x = sqrt(1 - r^2) with the singular part of the
  // integrand removed analytically (Drezner-Wesolowsky, as extended by Genz).
  if (r < 0.0) {
    k = -k;
    hk = -hk;
  }
  if (std::abs(r) < 1.0) {
    const double as = (1.0 - r) * (1.0 + r);
    double a = std::sqrt(as);
    const double bs = (h - k) * (h - k);
    const double c = (4.0 - hk) / 8.0;
    const double d = (12.0 - hk) / 16.0;
    bvn = a * std::exp(-0.5 * (bs / as + hk)) *
          (1.0 - c * (bs - as) * (1.0 - d * bs / 5.0) / 3.0 + c * d * as * as / 5.0);
    const double b = std::sqrt(bs);
    const double tail = NormalCdf(-b / a);
    if (tail > 0.0) {
      // exp(-hk/2) can overflow where tail underflows; combine in log space.
      bvn -= std::exp(-0.5 * hk + std::log(tail)) * std::sqrt(kTwoPi) * b *
             (1.0 - c * bs * (1.0 - d * bs / 5.0) / 3.0);
    }
    a *= 0.5;
    bvn += a * SumRule(g, [&](double u) {
             const double xs = (2.0 * a * u) * (2.0 * a * u);
             const double rs = std::sqrt(1.0 - xs);
             const double e = -0.5 * (bs / xs + hk);
             return std::exp(e - hk * (1.0 - rs) / (2.0 * (1.0 + rs))) / rs -
                    std::exp(e) * (1.0 + c * xs * (1.0 + d * xs));
           });
    bvn = -bvn / kTwoPi;
  }
  if (r > 0.0) return bvn + NormalCdf(-std::max(h, k));
  bvn = -bvn;
  if (k > h) bvn += (h < 0.0) ? NormalCdf(k) - NormalCdf(h) : NormalCdf(-h) - NormalCdf(-k);
  return bvn;
}

// Bivariate normal density phi2(x, y; r) for |r| < 1.
double BivariateDensity(double x, double y, double r, double one_minus_r2) {
  return std::exp(-(x * x - 2.0 * r * x * y + y * y) / (2.0 * one_minus_r2)) /
         (kTwoPi * std::sqrt(one_minus_r2));
}

// Adaptive Gauss-Legendre (10 points against the two halves) on [0, 1] of f, which
// returns {value, magnitude} (magnitude: the sum of |terms| of the value, the scale
// of its rounding error); a segment is accepted when the two estimates agree to
// rel_tol * scale * length, where scale is `offset` plus the integral of the magnitude
// (so the error is relative to the size of the quantity the integral is part of, down
// to tail values near 1e-300), or to 1e-13 of its own magnitude (rounding).
template <typename F>
double AdaptiveIntegral01(F&& f, double offset, double rel_tol) {
  const auto& g = Gl10();
  auto rule = [&](double a, double b, double* abs_sum) {
    const double half = 0.5 * (b - a);
    double s = 0.0;
    double sa = 0.0;
    for (int i = 0; i < 10; ++i) {
      const auto [v, magnitude] = f(a + half * (g.x[i] + 1.0));
      s += g.w[i] * v;
      sa += g.w[i] * magnitude;
    }
    if (abs_sum) *abs_sum = sa * half;
    return s * half;
  };
  struct Segment {
    double a, b, value;
    int depth;
  };
  double abs_root = 0.0;
  const double root = rule(0.0, 1.0, &abs_root);
  const double tol = rel_tol * (std::abs(offset) + abs_root);
  // Depth and segment budget bound the work when the tolerance is below what rounding
  // allows; the rounding floor ends it earlier: 1e-13 of the segment's magnitude, as
  // exp(-x) of an argument x ~ 100 in the tails carries a relative error ~ x * 1e-16.
  constexpr int kMaxDepth = 30;
  constexpr int kMaxSegments = 4000;
  std::array<Segment, kMaxDepth + 2> stack{};
  int top = 0;
  stack[top++] = {0.0, 1.0, root, 0};
  double total = 0.0;
  int segments = 0;
  while (top > 0) {
    const Segment s = stack[--top];
    const double m = 0.5 * (s.a + s.b);
    double abs_left = 0.0, abs_right = 0.0;
    const double left = rule(s.a, m, &abs_left);
    const double right = rule(m, s.b, &abs_right);
    const double fine = left + right;
    const double err = std::abs(fine - s.value);
    ++segments;
    // 1e-290: below it values are subnormal-adjacent and carry no relative precision.
    if (err <= tol * (s.b - s.a) || err <= 1e-13 * (abs_left + abs_right) || err <= 1e-290 || s.depth >= kMaxDepth ||
        segments >= kMaxSegments) {
      total += fine;
    } else {
      stack[top++] = {s.a, m, left, s.depth + 1};
      stack[top++] = {m, s.b, right, s.depth + 1};
    }
  }
  return total;
}

// Correlation matrix of a covariance plus the standardised box; validated.
struct Standardized {
  Eigen::Vector3d a{};  // (lower - mean) / sigma
  Eigen::Vector3d b{};  // (upper - mean) / sigma
  double r12{0.0}, r13{0.0}, r23{0.0};
};

Standardized Standardize(const Eigen::Vector3d& mean, const Eigen::Matrix3d& cov, const Eigen::Vector3d& lower,
                         const Eigen::Vector3d& upper) {
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(mean(i))) throw ValidationError(Idx("mean", i), "not finite (" + FormatNumber(mean(i)) + ")");
    if (std::isnan(lower(i))) throw ValidationError(Idx("lower", i), "is NaN");
    if (std::isnan(upper(i))) throw ValidationError(Idx("upper", i), "is NaN");
    if (lower(i) > upper(i))
      throw ValidationError(Idx("lower", i), "greater than upper[" + std::to_string(i) + "] (" + FormatNumber(lower(i)) +
                                                 " > " + FormatNumber(upper(i)) + ")");
    if (!(cov(i, i) > 0.0) || !std::isfinite(cov(i, i)))
      throw ValidationError("covariance[" + std::to_string(i) + "][" + std::to_string(i) + "]",
                            "variance must be finite and > 0 (" + FormatNumber(cov(i, i)) + ")");
  }
  ValidateCovariance(cov, "covariance");
  Standardized s;
  const Eigen::Vector3d sigma = cov.diagonal().cwiseSqrt();
  for (int i = 0; i < 3; ++i) {
    s.a(i) = (lower(i) - mean(i)) / sigma(i);
    s.b(i) = (upper(i) - mean(i)) / sigma(i);
  }
  s.r12 = std::clamp(cov(0, 1) / (sigma(0) * sigma(1)), -1.0, 1.0);
  s.r13 = std::clamp(cov(0, 2) / (sigma(0) * sigma(2)), -1.0, 1.0);
  s.r23 = std::clamp(cov(1, 2) / (sigma(1) * sigma(2)), -1.0, 1.0);
  Eigen::Matrix3d corr;
  corr << 1.0, s.r12, s.r13, s.r12, 1.0, s.r23, s.r13, s.r23, 1.0;
  const double min_ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(corr, Eigen::EigenvaluesOnly).eigenvalues()(0);
  if (!(min_ev >= kMinCorrelationEigenvalue))
    throw ValidationError("covariance", "correlation matrix numerically singular (smallest eigenvalue " + FormatNumber(min_ev) +
                                            " < " + FormatNumber(kMinCorrelationEigenvalue) +
                                            "; correlations r12=" + FormatNumber(s.r12) + " r13=" + FormatNumber(s.r13) +
                                            " r23=" + FormatNumber(s.r23) + ")");
  return s;
}

double BoxFailureStandardized(const Standardized& s) {
  // Tail events: axis i below a_i (sign -1, threshold -a_i) or above b_i (sign +1,
  // threshold b_i); each is {sign * Z_i > threshold}. The failure is the union.
  struct Tail {
    int axis;
    double sign;
    double c;
  };
  std::array<std::vector<Tail>, 3> tails;
  for (int i = 0; i < 3; ++i) {
    if (-s.a(i) < kInf) tails[i].push_back({i, -1.0, -s.a(i)});
    if (s.b(i) < kInf) tails[i].push_back({i, 1.0, s.b(i)});
  }
  const double r[3][3] = {{1.0, s.r12, s.r13}, {s.r12, 1.0, s.r23}, {s.r13, s.r23, 1.0}};
  double singles = 0.0;
  double pairs = 0.0;
  double triples = 0.0;
  for (int i = 0; i < 3; ++i)
    for (const Tail& t : tails[i]) singles += NormalCdf(-t.c);
  for (int i = 0; i < 3; ++i)
    for (int j = i + 1; j < 3; ++j)
      for (const Tail& ti : tails[i])
        for (const Tail& tj : tails[j]) pairs += BivariateNormalUpper(ti.c, tj.c, ti.sign * tj.sign * r[i][j]);
  for (const Tail& t0 : tails[0])
    for (const Tail& t1 : tails[1])
      for (const Tail& t2 : tails[2])
        triples += TrivariateNormalCdf(Eigen::Vector3d(-t0.c, -t1.c, -t2.c), t0.sign * t1.sign * s.r12,
                                       t0.sign * t2.sign * s.r13, t1.sign * t2.sign * s.r23);
  return std::clamp(singles - pairs + triples, 0.0, 1.0);
}

}  // namespace

double NormalCdf(double x) { return 0.5 * std::erfc(-x / std::numbers::sqrt2); }

double BivariateNormalUpper(double h, double k, double r) {
  assert(std::abs(r) <= 1.0);
  if (h == kInf || k == kInf) return 0.0;
  if (h == -kInf) return NormalCdf(-k);
  if (k == -kInf) return NormalCdf(-h);
  // Genz uses 6 and 12 points below |r| = 0.3 and 0.75 for 1e-15 absolute accuracy;
  // the 20-point rule everywhere also keeps the tails' relative accuracy (~1e-15 at
  // h, k ~ 5-8, where 6 points give 1e-11), which the failure probability needs.
  const double v = BvnFinite(Gl20(), h, k, r);
  return std::clamp(v, 0.0, 1.0);
}

double TrivariateNormalCdf(const Eigen::Vector3d& h_in, double r12_in, double r13_in, double r23_in) {
  std::array<double, 3> h{h_in(0), h_in(1), h_in(2)};
  double r[3][3] = {{1.0, r12_in, r13_in}, {r12_in, 1.0, r23_in}, {r13_in, r23_in, 1.0}};
  // Infinite limits reduce the dimension.
  std::array<int, 3> finite{};
  int n_finite = 0;
  for (int i = 0; i < 3; ++i) {
    if (h[i] == -kInf) return 0.0;
    if (h[i] < kInf) finite[n_finite++] = i;
  }
  if (n_finite == 0) return 1.0;
  if (n_finite == 1) return NormalCdf(h[finite[0]]);
  if (n_finite == 2) {
    const int i = finite[0], j = finite[1];
    return BivariateNormalUpper(-h[i], -h[j], r[i][j]);
  }
  // Order so that variable 0 is the one outside the most correlated pair (1, 2):
  // the integration path then starts from a well-conditioned matrix.
  int p0 = 0;
  if (std::abs(r[0][1]) >= std::abs(r[1][2]) && std::abs(r[0][1]) >= std::abs(r[0][2]))
    p0 = 2;
  else if (std::abs(r[0][2]) >= std::abs(r[1][2]))
    p0 = 1;
  const int p1 = (p0 + 1) % 3, p2 = (p0 + 2) % 3;
  const double h1 = h[p0], h2 = h[p1], h3 = h[p2];
  const double rho12 = r[p0][p1], rho13 = r[p0][p2], r23 = r[p1][p2];
  // Plackett: with R(t) = R with r12, r13 scaled by t, R(0) makes X1 independent of
  // (X2, X3), and d/dt Phi3 = rho12 phi2(h1,h2; t rho12) Phi(u12) + rho13 phi2(h1,h3; t rho13) Phi(u13),
  // u the standardised conditional limit of the third variable. R(t) is a convex
  // combination of R(0) and R(1), so positive definite along the whole path.
  const double p_start = NormalCdf(h1) * BivariateNormalUpper(-h2, -h3, r23);
  if (rho12 == 0.0 && rho13 == 0.0) return p_start;
  const double d0 = (1.0 - r23) * (1.0 + r23);
  const double q = rho12 * rho12 + rho13 * rho13 - 2.0 * rho12 * rho13 * r23;
  const double det1 = std::max(d0 - q, 0.0);
  assert(det1 > 0.0);
  auto integrand = [&](double t) {
    const double r12 = t * rho12, r13 = t * rho13;
    const double det = det1 + (1.0 - t) * (1.0 + t) * q;
    double v = 0.0;
    double magnitude = 0.0;
    if (rho12 != 0.0) {
      const double om = (1.0 - r12) * (1.0 + r12);
      const double u = (h3 * om - (r13 - r12 * r23) * h1 - (r23 - r12 * r13) * h2) / std::sqrt(om * det);
      const double term = rho12 * BivariateDensity(h1, h2, r12, om) * NormalCdf(u);
      v += term;
      magnitude += std::abs(term);
    }
    if (rho13 != 0.0) {
      const double om = (1.0 - r13) * (1.0 + r13);
      const double u = (h2 * om - (r12 - r13 * r23) * h1 - (r23 - r13 * r12) * h3) / std::sqrt(om * det);
      const double term = rho13 * BivariateDensity(h1, h3, r13, om) * NormalCdf(u);
      v += term;
      magnitude += std::abs(term);
    }
    return std::pair<double, double>{v, magnitude};
  };
  const double p = p_start + AdaptiveIntegral01(integrand, p_start, 1e-14);
  return std::clamp(p, 0.0, 1.0);
}

double BoxProbability(const Eigen::Vector3d& mean, const Eigen::Matrix3d& covariance, const Eigen::Vector3d& lower,
                      const Eigen::Vector3d& upper) {
  const Standardized s = Standardize(mean, covariance, lower, upper);
  // Inclusion-exclusion over the eight corners of lower orthants.
  double p = 0.0;
  for (int corner = 0; corner < 8; ++corner) {
    Eigen::Vector3d h;
    int n_lower = 0;
    bool empty = false;
    for (int i = 0; i < 3; ++i) {
      const bool use_upper = (corner >> i) & 1;
      h(i) = use_upper ? s.b(i) : s.a(i);
      if (!use_upper) ++n_lower;
      if (h(i) == -kInf) empty = true;
    }
    if (empty) continue;
    const double v = TrivariateNormalCdf(h, s.r12, s.r13, s.r23);
    p += (n_lower % 2 == 0) ? v : -v;
  }
  return std::clamp(p, 0.0, 1.0);
}

double BoxFailure(const Eigen::Vector3d& mean, const Eigen::Matrix3d& covariance, const Eigen::Vector3d& lower,
                  const Eigen::Vector3d& upper) {
  return BoxFailureStandardized(Standardize(mean, covariance, lower, upper));
}

double LogBoxFailure(const Eigen::Vector3d& mean, const Eigen::Matrix3d& covariance, const Eigen::Vector3d& lower,
                     const Eigen::Vector3d& upper) {
  return std::log(BoxFailure(mean, covariance, lower, upper));
}

double MixtureFailure(const GaussianMixture& mixture, const Eigen::Vector3d& goal, const Eigen::Vector3d& half_width) {
  mixture.Validate("mixture");
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(goal(i))) throw ValidationError(Idx("goal", i), "not finite (" + FormatNumber(goal(i)) + ")");
    if (!std::isfinite(half_width(i)) || !(half_width(i) > 0.0))
      throw ValidationError(Idx("half_width", i), "must be finite and > 0 (" + FormatNumber(half_width(i)) + ")");
  }
  double total_weight = 0.0;
  for (const auto& c : mixture.components) total_weight += c.weight;
  double failure = 0.0;
  for (std::size_t k = 0; k < mixture.components.size(); ++k) {
    const auto& c = mixture.components[k];
    if (c.weight == 0.0) continue;
    // Box in error coordinates relative to the component mean: goal - mean +- half width.
    Eigen::Vector3d d = goal - c.gaussian.mean;
    d(2) = WrapAngle(d(2));
    try {
      failure += (c.weight / total_weight) *
                 BoxFailure(Eigen::Vector3d::Zero(), c.gaussian.covariance, d - half_width, d + half_width);
    } catch (const ValidationError& e) {
      std::string problem = e.what();
      problem.erase(0, e.field().size() + 2);  // drop "<field>: "
      throw ValidationError("mixture.components[" + std::to_string(k) + "]." + e.field(), problem);
    }
  }
  return std::clamp(failure, 0.0, 1.0);
}

double LogMixtureFailure(const GaussianMixture& mixture, const Eigen::Vector3d& goal,
                         const Eigen::Vector3d& half_width) {
  return std::log(MixtureFailure(mixture, goal, half_width));
}

}  // namespace palletdock::planner
