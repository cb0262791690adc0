#include "palletdock/model/reeds_shepp.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>

#include "palletdock/model/gaussian.h"

namespace palletdock {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kHalfPi = 0.5 * std::numbers::pi;
// Tolerance on the sign conditions of the base formulas (normalised units), as in
// OMPL: a segment that should be >= 0 may come out as -1e-15 by roundoff.
constexpr double kZero = 10.0 * std::numeric_limits<double>::epsilon();

using Steer = ReedsSheppSteer;

// Angle to [-pi, pi] (the base formulas' mod 2 pi).
double Mod2Pi(double a) {
  // Arguments are sums of a few angles, so a loop is cheaper than fmod.
  while (a > kPi) a -= 2.0 * kPi;
  while (a < -kPi) a += 2.0 * kPi;
  return a;
}

void Polar(double x, double y, double& r, double& theta) {
  r = std::hypot(x, y);
  theta = std::atan2(y, x);
}

// Reeds & Shepp's tau and omega for the CCCC words (paper section 8).
void TauOmega(double u, double v, double xi, double eta, double phi, double& tau, double& omega) {
  const double delta = Mod2Pi(u - v);
  const double a = std::sin(u) - std::sin(delta);
  const double b = std::cos(u) - std::cos(delta) - 1.0;
  const double t1 = std::atan2(eta * a - xi * b, xi * a + eta * b);
  const double t2 = 2.0 * (std::cos(delta) - std::cos(v) - std::cos(u)) + 3.0;
  tau = t2 < 0.0 ? Mod2Pi(t1 + kPi) : Mod2Pi(t1);
  omega = Mod2Pi(tau - u + v - phi);
}

// The base formulas, for the goal (x, y, phi) in units of the turning radius. Each
// returns the parameters (t, u, v) of its word in the L-first orientation.

// 8.1: L+ S+ L+.
bool LpSpLp(double x, double y, double phi, double sp, double cp, double& t, double& u, double& v) {
  Polar(x - sp, y - 1.0 + cp, u, t);
  if (t < -kZero) return false;
  v = Mod2Pi(phi - t);
  return v >= -kZero;
}

// 8.2: L+ S+ R+.
bool LpSpRp(double x, double y, double phi, double sp, double cp, double& t, double& u, double& v) {
  double r, t1;
  Polar(x + sp, y - 1.0 - cp, r, t1);
  const double r2 = r * r;
  if (r2 < 4.0) return false;
  u = std::sqrt(r2 - 4.0);
  t = Mod2Pi(t1 + std::atan2(2.0, u));
  v = Mod2Pi(t - phi);
  return t >= -kZero && v >= -kZero;
}

// 8.3 / 8.4 (with the paper's typo corrected): L+ R- L.
bool LpRmL(double x, double y, double phi, double sp, double cp, double& t, double& u, double& v) {
  double r, theta;
  Polar(x - sp, y - 1.0 + cp, r, theta);
  if (r > 4.0) return false;
  u = -2.0 * std::asin(0.25 * r);
  t = Mod2Pi(theta + 0.5 * u + kPi);
  v = Mod2Pi(phi - t + u);
  return t >= -kZero && u <= kZero;
}

// 8.7: L+ R+u L-u R-.
bool LpRupLumRm(double x, double y, double phi, double sp, double cp, double& t, double& u, double& v) {
  const double xi = x + sp, eta = y - 1.0 - cp;
  const double rho = 0.25 * (2.0 + std::hypot(xi, eta));
  if (rho > 1.0) return false;
  u = std::acos(rho);
  TauOmega(u, -u, xi, eta, phi, t, v);
  return t >= -kZero && v <= kZero;
}

// 8.8: L+ R-u L-u R+.
bool LpRumLumRp(double x, double y, double phi, double sp, double cp, double& t, double& u, double& v) {
  const double xi = x + sp, eta = y - 1.0 - cp;
  const double rho = (20.0 - xi * xi - eta * eta) / 16.0;
  if (rho < 0.0 || rho > 1.0) return false;
  u = -std::acos(rho);
  if (u < -kHalfPi) return false;
  TauOmega(u, u, xi, eta, phi, t, v);
  return t >= -kZero && v >= -kZero;
}

// 8.9: L+ R-(pi/2) S- L-.
bool LpRmSmLm(double x, double y, double phi, double sp, double cp, double& t, double& u, double& v) {
  double rho, theta;
  Polar(x - sp, y - 1.0 + cp, rho, theta);
  if (rho < 2.0) return false;
  const double r = std::sqrt(rho * rho - 4.0);
  u = 2.0 - r;
  t = Mod2Pi(theta + std::atan2(r, -2.0));
  v = Mod2Pi(phi - kHalfPi - t);
  return t >= -kZero && u <= kZero && v <= kZero;
}

// 8.10: L+ R-(pi/2) S- R-.
bool LpRmSmRm(double x, double y, double phi, double sp, double cp, double& t, double& u, double& v) {
  const double xi = x + sp, eta = y - 1.0 - cp;
  double rho, theta;
  Polar(-eta, xi, rho, theta);
  if (rho < 2.0) return false;
  t = theta;
  u = 2.0 - rho;
  v = Mod2Pi(t + kHalfPi - phi);
  return t >= -kZero && u <= kZero && v <= kZero;
}

// 8.11 (with the paper's typo corrected): L+ R-(pi/2) S- L-(pi/2) R+.
bool LpRmSLmRp(double x, double y, double phi, double sp, double cp, double& t, double& u, double& v) {
  const double xi = x + sp, eta = y - 1.0 - cp;
  double rho, theta;
  Polar(xi, eta, rho, theta);
  if (rho < 2.0) return false;
  u = 4.0 - std::sqrt(rho * rho - 4.0);
  if (u > kZero) return false;
  t = Mod2Pi(std::atan2((4.0 - u) * xi - 2.0 * eta, -2.0 * xi + (u - 4.0) * eta));
  v = Mod2Pi(t - phi);
  return t >= -kZero && v >= -kZero;
}

// A word in normalised units (lengths in turning radii).
struct Word {
  std::array<Steer, 5> steer{};
  std::array<double, 5> len{};
  int n{0};
  double Length() const {
    double s = 0.0;
    for (int i = 0; i < n; ++i) s += std::abs(len[static_cast<std::size_t>(i)]);
    return s;
  }
};

// Arguments: goal x, y, phi and sin(phi), cos(phi) (computed once per search).
using BaseFormula = bool (*)(double, double, double, double, double, double&, double&, double&);
// Builds the L-first word of a base formula from its (t, u, v).
using WordBuilder = Word (*)(double, double, double);

constexpr Steer L = Steer::kLeft, S = Steer::kStraight, R = Steer::kRight;

Word Make3(Steer a, Steer b, Steer c, double la, double lb, double lc) { return {{a, b, c}, {la, lb, lc}, 3}; }
Word Make4(Steer a, Steer b, Steer c, Steer d, double la, double lb, double lc, double ld) {
  return {{a, b, c, d}, {la, lb, lc, ld}, 4};
}

Word BuildLSL(double t, double u, double v) { return Make3(L, S, L, t, u, v); }
Word BuildLSR(double t, double u, double v) { return Make3(L, S, R, t, u, v); }
Word BuildLRL(double t, double u, double v) { return Make3(L, R, L, t, u, v); }
Word BuildLRLRSame(double t, double u, double v) { return Make4(L, R, L, R, t, u, -u, v); }
Word BuildLRLRFlip(double t, double u, double v) { return Make4(L, R, L, R, t, u, u, v); }
Word BuildLRSL(double t, double u, double v) { return Make4(L, R, S, L, t, -kHalfPi, u, v); }
Word BuildLRSR(double t, double u, double v) { return Make4(L, R, S, R, t, -kHalfPi, u, v); }
Word BuildLRSLR(double t, double u, double v) { return {{L, R, S, L, R}, {t, -kHalfPi, u, -kHalfPi, v}, 5}; }

// The time-flip (drive the word in reverse) and reflection (swap left and right)
// symmetries of Reeds & Shepp section 8, and the backwards word (segments reversed).
Word TimeFlip(Word w) {
  for (double& l : w.len) l = -l;  // unused entries are 0
  return w;
}
Word Reflect(Word w) {
  for (Steer& s : w.steer) s = s == L ? R : (s == R ? L : S);  // unused entries are never read
  return w;
}
Word Backwards(Word w) {
  std::reverse(w.steer.begin(), w.steer.begin() + w.n);
  std::reverse(w.len.begin(), w.len.begin() + w.n);
  return w;
}

struct Search {
  double x, y, phi;     // the goal, normalised
  double sp, cp;        // sin(phi), cos(phi)
  double xb, yb;        // the goal seen by the backwards words
  Word best{};
  double best_length{std::numeric_limits<double>::infinity()};

  void Offer(const Word& w) {
    const double l = w.Length();
    if (l < best_length) {
      best_length = l;
      best = w;
    }
  }

  // The four symmetric variants of one base formula, for the goal (gx, gy, phi).
  void TryAll(BaseFormula f, WordBuilder build, double gx, double gy, bool backwards) {
    double t, u, v;
    auto finish = [&](Word w) { Offer(backwards ? Backwards(w) : w); };
    if (f(gx, gy, phi, sp, cp, t, u, v)) finish(build(t, u, v));
    if (f(-gx, gy, -phi, -sp, cp, t, u, v)) finish(TimeFlip(build(t, u, v)));
    if (f(gx, -gy, -phi, -sp, cp, t, u, v)) finish(Reflect(build(t, u, v)));
    if (f(-gx, -gy, phi, sp, cp, t, u, v)) finish(Reflect(TimeFlip(build(t, u, v))));
  }

  void Run() {
    // CSC (8 words)
    TryAll(LpSpLp, BuildLSL, x, y, false);
    TryAll(LpSpRp, BuildLSR, x, y, false);
    // CCC (C|C|C, C|CC, CC|C: 12 words)
    TryAll(LpRmL, BuildLRL, x, y, false);
    TryAll(LpRmL, BuildLRL, xb, yb, true);
    // CCCC (CC|CC, C|CC|C: 8 words)
    TryAll(LpRupLumRm, BuildLRLRSame, x, y, false);
    TryAll(LpRumLumRp, BuildLRLRFlip, x, y, false);
    // CCSC and CSCC (16 words)
    TryAll(LpRmSmLm, BuildLRSL, x, y, false);
    TryAll(LpRmSmRm, BuildLRSR, x, y, false);
    TryAll(LpRmSmLm, BuildLRSL, xb, yb, true);
    TryAll(LpRmSmRm, BuildLRSR, xb, yb, true);
    // CCSCC (4 words)
    TryAll(LpRmSLmRp, BuildLRSLR, x, y, false);
  }
};

bool Finite(const Pose2& p) { return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.theta); }

void CheckInputs(const Pose2& X_WA, const Pose2& X_WB, double radius) {
  if (!std::isfinite(radius) || radius <= 0.0)
    throw ValidationError("turning_radius_m", "must be finite and > 0 (" + std::to_string(radius) + ")");
  if (!Finite(X_WA)) throw ValidationError("X_WA", "pose is not finite");
  if (!Finite(X_WB)) throw ValidationError("X_WB", "pose is not finite");
}

Word SolveNormalised(const Pose2& X_WA, const Pose2& X_WB, double radius) {
  const Pose2 X_AB = Relative(X_WA, X_WB);
  const double x = X_AB.x / radius, y = X_AB.y / radius, phi = X_AB.theta;
  const double c = std::cos(phi), s = std::sin(phi);
  Search search{x, y, phi, s, c, x * c + y * s, x * s - y * c};
  search.Run();
  return search.best;
}

}  // namespace

double ReedsSheppSegment::Curvature(double turning_radius_m) const {
  switch (steer) {
    case Steer::kLeft:
      return 1.0 / turning_radius_m;
    case Steer::kRight:
      return -1.0 / turning_radius_m;
    case Steer::kStraight:
      break;
  }
  return 0.0;
}

Pose2 AdvanceAlongSegment(const Pose2& X_WA, ReedsSheppSteer steer, double length_m, double turning_radius_m) {
  const double kappa = ReedsSheppSegment{steer, length_m}.Curvature(turning_radius_m);
  const double turn = kappa * length_m;  // signed heading change
  const double half = 0.5 * turn;
  // Chord of the arc: length * sinc(turn / 2), along the mean heading.
  const double sinc = std::abs(half) < 1e-8 ? 1.0 - half * half / 6.0 : std::sin(half) / half;
  const double chord = length_m * sinc;
  const double dir = X_WA.theta + half;
  return {X_WA.x + chord * std::cos(dir), X_WA.y + chord * std::sin(dir), WrapAngle(X_WA.theta + turn)};
}

ReedsSheppPath::ReedsSheppPath(const Pose2& X_WA, double turning_radius_m,
                               const std::vector<ReedsSheppSegment>& segments)
    : X_WA_(X_WA), radius_m_(turning_radius_m) {
  CheckInputs(X_WA, X_WA, turning_radius_m);
  if (segments.size() > static_cast<std::size_t>(kMaxSegments))
    throw ValidationError("segments", "at most 5 segments (" + std::to_string(segments.size()) + ")");
  for (const ReedsSheppSegment& s : segments) {
    if (!std::isfinite(s.length_m)) throw ValidationError("segments.length_m", "not finite");
    segments_[static_cast<std::size_t>(count_++)] = s;
  }
}

std::vector<ReedsSheppSegment> ReedsSheppPath::segments() const {
  return {segments_.begin(), segments_.begin() + count_};
}

double ReedsSheppPath::Length() const {
  double s = 0.0;
  for (int i = 0; i < count_; ++i) s += std::abs(segment(i).length_m);
  return s;
}

int ReedsSheppPath::Cusps() const {
  int cusps = 0;
  for (int i = 1; i < count_; ++i)
    if ((segment(i).length_m < 0.0) != (segment(i - 1).length_m < 0.0)) ++cusps;
  return cusps;
}

Pose2 ReedsSheppPath::PoseAt(double s_m) const {
  Pose2 pose = X_WA_;
  double left = std::max(0.0, s_m);
  for (int i = 0; i < count_ && left > 0.0; ++i) {
    const ReedsSheppSegment& seg = segment(i);
    const double take = std::min(left, std::abs(seg.length_m));
    pose = AdvanceAlongSegment(pose, seg.steer, std::copysign(take, seg.length_m), radius_m_);
    left -= take;
  }
  return pose;
}

std::vector<Pose2> ReedsSheppPath::Sample(double step_m) const {
  if (!std::isfinite(step_m) || step_m <= 0.0)
    throw ValidationError("step_m", "must be finite and > 0 (" + std::to_string(step_m) + ")");
  std::vector<Pose2> out{X_WA_};
  Pose2 seg_start = X_WA_;
  for (int i = 0; i < count_; ++i) {
    const ReedsSheppSegment& seg = segment(i);
    const int n = std::max(1, static_cast<int>(std::ceil(std::abs(seg.length_m) / step_m - 1e-9)));
    // Every sample from the segment's start, so errors do not accumulate along it.
    for (int k = 1; k <= n; ++k)
      out.push_back(AdvanceAlongSegment(seg_start, seg.steer, seg.length_m * k / n, radius_m_));
    seg_start = out.back();
  }
  return out;
}

std::string ReedsSheppPath::Describe() const {
  std::string out;
  for (int i = 0; i < count_; ++i) {
    const ReedsSheppSegment& seg = segment(i);
    char buf[32];
    const char letter = seg.steer == Steer::kLeft ? 'L' : (seg.steer == Steer::kRight ? 'R' : 'S');
    std::snprintf(buf, sizeof buf, "%s%c%c%.3f", i ? " " : "", letter, seg.length_m < 0.0 ? '-' : '+',
                  std::abs(seg.length_m));
    out += buf;
  }
  return out.empty() ? "(empty)" : out;
}

ReedsSheppPath ShortestReedsShepp(const Pose2& X_WA, const Pose2& X_WB, double turning_radius_m) {
  CheckInputs(X_WA, X_WB, turning_radius_m);
  const Word w = SolveNormalised(X_WA, X_WB, turning_radius_m);
  std::vector<ReedsSheppSegment> segments;
  for (int i = 0; i < w.n; ++i) {
    const double len = w.len[static_cast<std::size_t>(i)] * turning_radius_m;
    if (std::abs(len) > 1e-12 * turning_radius_m) segments.push_back({w.steer[static_cast<std::size_t>(i)], len});
  }
  return ReedsSheppPath(X_WA, turning_radius_m, segments);
}

double ReedsSheppDistance(const Pose2& X_WA, const Pose2& X_WB, double turning_radius_m) {
  CheckInputs(X_WA, X_WB, turning_radius_m);
  return SolveNormalised(X_WA, X_WB, turning_radius_m).Length() * turning_radius_m;
}

}  // namespace palletdock
