#include "palletdock/planner/policy.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <nlopt.hpp>
#include <optional>
#include <stdexcept>

#include "palletdock/model/docking.h"
#include "palletdock/model/reeds_shepp.h"

namespace palletdock::planner {

const char* ToString(Objective o) {
  switch (o) {
    case Objective::kTime: return "time";
    case Objective::kFailure: return "failure";
    case Objective::kLambda: return "lambda";
  }
  return "unknown";
}

Objective ParseObjective(const std::string& name) {
  if (name == "time") return Objective::kTime;
  if (name == "failure") return Objective::kFailure;
  if (name == "lambda") return Objective::kLambda;
  throw ValidationError("objective", "must be time, failure or lambda ('" + name + "')");
}

std::vector<std::string> OptimiserAlgorithms() { return {"cobyla", "bobyqa", "slsqp", "mma", "mlsl"}; }

void OptimisedOptions::Validate() const {
  if (max_stops < 0 || max_stops > 6) throw ValidationError("max_stops", "must be in [0, 6] (" + std::to_string(max_stops) + ")");
  if (frame_choices.empty()) throw ValidationError("frame_choices", "empty");
  for (int f : frame_choices)
    if (f < 1 || f > 100) throw ValidationError("frame_choices", "each must be in [1, 100] (" + std::to_string(f) + ")");
  if (dock_frames < 1 || dock_frames > 100) throw ValidationError("dock_frames", "must be in [1, 100]");
  if (max_evaluations_cold < 1 || max_evaluations_warm < 1) throw ValidationError("max_evaluations", "must be >= 1");
  const auto names = OptimiserAlgorithms();
  if (std::find(names.begin(), names.end(), algorithm) == names.end())
    throw ValidationError("algorithm", "must be cobyla, bobyqa, slsqp, mma or mlsl (" + algorithm + ")");
  if (objective != Objective::kTime && objective != Objective::kFailure && objective != Objective::kLambda)
    throw ValidationError("objective", "unknown value " + std::to_string(static_cast<int>(objective)));
  if (!std::isfinite(lambda) || lambda < 0.0)
    throw ValidationError("lambda", "must be finite and >= 0 (" + FormatNumber(lambda) + ")");
}

namespace {

// Where the vehicle stands, as it believes.
struct Situation {
  Pose2 nav_VP;  // estimate of X_VP (most likely component)
  Pose2 here;    // the vehicle's posture in the pallet frame
  Pose2 dock;
  bool at_dock;  // too close to the docking point to move there
  double distance() const { return -here.x; }
};

Situation Situate(const WorldModel& w, const GaussianMixture& belief) {
  belief.Validate("belief");
  Situation s;
  s.nav_VP = Pose2::FromVector(belief.components[belief.MostLikely()].gaussian.mean);
  s.here = Inverse(s.nav_VP);
  s.dock = DockingPose(w.scenario.docking_distance_m);
  s.at_dock = MoveBetween(w, s.here, s.dock).length_m < w.scenario.vehicle.min_step_m;
  return s;
}

void Fill(const PlanPrediction& p, const WorldModel& w, Plan* plan) {
  plan->predicted_failure = p.feasible ? p.failure : 1.0;
  plan->log10_failure = p.feasible ? p.log_failure / std::log(10.0) : 0.0;
  plan->accept_probability = p.accept_probability;
  plan->expected_time_s = p.expected_time_s;
  plan->path_length_m = p.path_length_m;
  plan->status = !p.feasible ? PlanStatus::kInfeasible
                 : p.failure <= w.scenario.accepted_failure_probability ? PlanStatus::kOk
                                                                          : PlanStatus::kToleranceNotMet;
}

// The decision that follows from a plan's first stop (or the docking point).
void Decide(const Situation& s, const WorldModel& w, Plan* plan) {
  if (plan->spec.stops.empty()) {
    plan->decision = Decision::kMeasure;
    plan->next_target_V = Compose(s.nav_VP, s.dock);
    plan->next_frames = plan->spec.check_at_dock ? plan->spec.dock_frames : 0;
    return;
  }
  const Stop& first = plan->spec.stops.front();
  plan->next_target_V = Compose(s.nav_VP, first.X_PV);
  plan->next_frames = first.frames;
  const bool farther = -first.X_PV.x > s.distance() + 1e-9;
  plan->decision = farther ? Decision::kBackUp : Decision::kMeasure;
  (void)w;
}

Plan DockNow(const Situation& s, double failure, const std::string& policy, const std::string& reason) {
  Plan p;
  p.status = PlanStatus::kOk;
  p.decision = Decision::kDock;
  p.next_target_V = {s.nav_VP.x, 0.0, 0.0};
  p.next_frames = 0;
  p.predicted_failure = failure;
  p.log10_failure = std::log10(std::max(failure, 1e-300));
  p.expected_time_s = s.nav_VP.x;  // replaced by the caller with speeds
  p.path_length_m = s.nav_VP.x;
  p.policy = policy;
  p.reason = reason;
  return p;
}

// ------------------------------------------------------------------ optimised ----

class OptimisedPolicy : public Policy {
  static constexpr double kDockMargin = 0.1;      // m, see Decode
  static constexpr double kInfeasibleCost = 1e4;  // objective value of an infeasible plan
  static constexpr double kPenaltyPerLog = 200.0; // s per unit of ln P_fail beyond ln P_r
  static constexpr double kGradientStep = 1e-4;   // m or rad, forward differences

 public:
  OptimisedPolicy(const WorldModel& w, const OptimisedOptions& o) : world_(w), predictor_(w), options_(o) {
    options_.Validate();
  }
  std::string Name() const override { return "optimised"; }
  void Reset() override {
    previous_.reset();
    last_stops_.clear();
  }

  Plan MakePlan(const GaussianMixture& belief) override {
    const Situation s = Situate(world_, belief);
    if (s.at_dock) {
      const double now = predictor_.FailureIfDockingNow(belief);
      if (now <= predictor_.DockRisk()) {
        Plan p = DockNow(s, now, Name(), "at the docking point; failure if docking now " + Sci(now) + " <= " +
                                             Sci(predictor_.DockRisk()));
        p.expected_time_s = s.nav_VP.x / world_.scenario.vehicle.speed_forward_mps;
        Reset();  // docking: the next plan begins a new approach
        return p;
      }
      // Back up: the best plan whose first stop lies behind the vehicle.
      Plan p = Search(belief, s, /*min_first=*/s.distance() + world_.scenario.vehicle.min_step_m);
      p.reason = "at the docking point but failure if docking now is " + Sci(now) + " > " + Sci(predictor_.DockRisk()) +
                 "; " + p.reason;
      if (!p.spec.stops.empty()) p.decision = Decision::kBackUp;
      return p;
    }
    return Search(belief, s, 0.0);
  }

 private:
  static std::string Sci(double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.2e", v);
    return b;
  }

  struct Candidate {
    int k{0};
    int frames{1};
    std::vector<double> x{};
    PlanSpec spec{};
    PlanPrediction pred{};
  };

  // Decision vector for K stops: per stop (gap_k, y_k, dpsi_k); distances from the
  // docking point outwards: d_K = d_D + margin + step + gap_K, d_k = d_{k+1} + step + gap_k.
  PlanSpec Decode(const std::vector<double>& x, int k, int frames) const {
    const Scenario& sc = world_.scenario;
    PlanSpec spec;
    spec.check_at_dock = true;
    spec.dock_frames = options_.dock_frames;
    std::vector<double> d(k);
    // The last stop keeps a margin beyond the smallest step from the docking point, so
    // that the move there stays possible with the arrival errors of the move before.
    double dist = sc.docking_distance_m + kDockMargin;
    for (int i = k - 1; i >= 0; --i) {
      dist += sc.vehicle.min_step_m + x[3 * i];
      d[i] = dist;
    }
    for (int i = 0; i < k; ++i) spec.stops.push_back({LookingPosture(d[i], x[3 * i + 1], x[3 * i + 2]), frames});
    return spec;
  }

  // The inverse of Decode for given stops.
  std::vector<double> Encode(const std::vector<Stop>& stops) const {
    const Scenario& sc = world_.scenario;
    const int k = static_cast<int>(stops.size());
    std::vector<double> x(3 * k, 0.0);
    double dist = sc.docking_distance_m + kDockMargin;
    for (int i = k - 1; i >= 0; --i) {
      const Pose2& st = stops[i].X_PV;
      x[3 * i] = std::max(0.0, -st.x - dist - sc.vehicle.min_step_m);
      dist = -st.x;
      x[3 * i + 1] = st.y;
      x[3 * i + 2] = WrapAngle(st.theta - std::atan2(-st.y, -st.x));
    }
    return x;
  }

  std::vector<double> InitialGuess(const Situation& s, int k, double min_first) const {
    const Scenario& sc = world_.scenario;
    const double d_first = std::clamp(std::max(s.distance() - sc.vehicle.min_step_m, min_first),
                                      sc.docking_distance_m + k * sc.vehicle.min_step_m, sc.camera.max_range_m);
    std::vector<double> x(3 * k);
    const double span = d_first - sc.docking_distance_m - kDockMargin - k * sc.vehicle.min_step_m;
    for (int i = 0; i < k; ++i) {
      x[3 * i] = std::max(0.0, span / k);
      const double frac = static_cast<double>(k - i) / (k + 1);  // stops move towards the axis
      x[3 * i + 1] = std::clamp(s.here.y * frac, -1.0, 1.0);
      x[3 * i + 2] = 0.0;
    }
    return x;
  }

  // A start for K stops from a K-1 stop result: a new first stop half-way between
  // the vehicle and the old first stop.
  std::vector<double> Extend(const Situation& s, const std::vector<double>& x_prev) const {
    const Scenario& sc = world_.scenario;
    const int k_prev = static_cast<int>(x_prev.size()) / 3;
    const PlanSpec prev = Decode(x_prev, k_prev, 1);
    const double d1 = k_prev > 0 ? -prev.stops.front().X_PV.x : sc.docking_distance_m + kDockMargin;
    const double y1 = k_prev > 0 ? prev.stops.front().X_PV.y : 0.0;
    std::vector<double> x{std::max(0.0, 0.5 * (s.distance() - d1) - sc.vehicle.min_step_m), 0.5 * (s.here.y + y1), 0.0};
    x.insert(x.end(), x_prev.begin(), x_prev.end());
    return x;
  }

  // A lower bound of the expected time of any plan with k stops of `frames` frames:
  // the straight-line distance at the faster speed, the overheads, the frames and the
  // drive in, no retries (Predict's time is a sum of these and non-negative terms).
  double TimeLowerBound(const Situation& s, int k, int frames) const {
    const Scenario& sc = world_.scenario;
    const double v = std::max(sc.vehicle.speed_forward_mps, sc.vehicle.speed_reverse_mps);
    const double straight = std::hypot(s.here.x - s.dock.x, s.here.y - s.dock.y);
    return straight / v + (k + 1) * sc.vehicle.stop_overhead_s + (k * frames + options_.dock_frames) / sc.camera.fps +
           sc.docking_distance_m / sc.vehicle.speed_forward_mps;
  }

  // The objective's value of a predicted plan (smaller is better).
  double Score(const PlanPrediction& p) const {
    if (!p.feasible) return kInfeasibleCost;
    switch (options_.objective) {
      case Objective::kTime:
        return p.expected_time_s +
               kPenaltyPerLog * std::max(0.0, p.log_failure - std::log(world_.scenario.accepted_failure_probability));
      case Objective::kFailure: return p.log_failure;
      case Objective::kLambda: return p.log_failure + options_.lambda * p.expected_time_s;
    }
    return kInfeasibleCost;
  }

  struct Problem {
    const OptimisedPolicy* self;
    const GaussianMixture* belief;
    int k;
    int frames;
    double min_first;
    int* evaluations;
    // Gradient algorithms: the objective callback computes the constraint and its
    // gradient at the same point; the constraint callback reads them.
    std::vector<double> at{};
    double constraint{0.0};
    std::vector<double> constraint_grad{};
  };

  PlanPrediction Evaluate(const Problem& pr, const std::vector<double>& x) const {
    ++*pr.evaluations;
    const PlanSpec spec = Decode(x, pr.k, pr.frames);
    PlanPrediction p;
    if (pr.k > 0 && -spec.stops.front().X_PV.x < pr.min_first - 1e-9) {
      p.reason = "the first stop does not back up far enough";
      return p;
    }
    return predictor_.Predict(*pr.belief, spec, &cache_);
  }

  // Gradient algorithms in the time objective minimise the time with ln P_fail <=
  // ln P_r as a constraint; otherwise they minimise Score.
  bool Constrained() const {
    return options_.objective == Objective::kTime && (options_.algorithm == "slsqp" || options_.algorithm == "mma");
  }
  double SmoothValue(const PlanPrediction& p) const {
    if (!Constrained()) return Score(p);
    return p.feasible ? p.expected_time_s : kInfeasibleCost;
  }
  double ConstraintValue(const PlanPrediction& p) const {
    return p.feasible ? p.log_failure - std::log(world_.scenario.accepted_failure_probability) : kInfeasibleCost;
  }

  static double ObjectiveCallback(const std::vector<double>& x, std::vector<double>& grad, void* data) {
    Problem* pr = static_cast<Problem*>(data);
    const OptimisedPolicy& self = *pr->self;
    const PlanPrediction p = self.Evaluate(*pr, x);
    const double f = self.SmoothValue(p);
    if (grad.empty()) return f;
    pr->at = x;
    pr->constraint = self.ConstraintValue(p);
    pr->constraint_grad.assign(x.size(), 0.0);
    std::vector<double> xh = x;
    for (std::size_t i = 0; i < x.size(); ++i) {
      xh[i] = x[i] + kGradientStep;
      const PlanPrediction ph = self.Evaluate(*pr, xh);
      grad[i] = (self.SmoothValue(ph) - f) / kGradientStep;
      pr->constraint_grad[i] = (self.ConstraintValue(ph) - pr->constraint) / kGradientStep;
      xh[i] = x[i];
    }
    return f;
  }

  static double ConstraintCallback(const std::vector<double>& x, std::vector<double>& grad, void* data) {
    Problem* pr = static_cast<Problem*>(data);
    if (x != pr->at) {  // not the objective's last point: evaluate it with the gradients
      std::vector<double> g(x.size());
      ObjectiveCallback(x, g, data);
    }
    if (!grad.empty()) grad = pr->constraint_grad;
    return pr->constraint;
  }

  static nlopt::algorithm Algorithm(const std::string& name) {
    if (name == "bobyqa") return nlopt::LN_BOBYQA;
    if (name == "slsqp") return nlopt::LD_SLSQP;
    if (name == "mma") return nlopt::LD_MMA;
    if (name == "mlsl") return nlopt::G_MLSL_LDS;
    return nlopt::LN_COBYLA;
  }

  Candidate Optimise(const GaussianMixture& belief, int k, int frames, double min_first, std::vector<double> x,
                     bool warm, int* evaluations) const {
    Candidate best;
    best.k = k;
    best.frames = frames;
    const Scenario& sc = world_.scenario;
    if (k > 0) {
      Problem pr{this, &belief, k, frames, min_first, evaluations};
      const int n = 3 * k;
      std::vector<double> lo(n), hi(n), step(n);
      for (int i = 0; i < k; ++i) {
        lo[3 * i] = 0.0;
        hi[3 * i] = sc.camera.max_range_m - sc.docking_distance_m;
        lo[3 * i + 1] = -1.2;
        hi[3 * i + 1] = 1.2;
        lo[3 * i + 2] = -0.35;
        hi[3 * i + 2] = 0.35;
        step[3 * i] = warm ? 0.1 : 0.3;
        step[3 * i + 1] = warm ? 0.03 : 0.1;
        step[3 * i + 2] = warm ? 0.02 : 0.05;
      }
      for (int i = 0; i < n; ++i) x[i] = std::clamp(x[i], lo[i], hi[i]);
      // One nlopt::opt per call (never shared between threads); seeded for MLSL.
      nlopt::srand(options_.seed);
      nlopt::opt opt(Algorithm(options_.algorithm), n);
      opt.set_lower_bounds(lo);
      opt.set_upper_bounds(hi);
      opt.set_min_objective(&OptimisedPolicy::ObjectiveCallback, &pr);
      if (Constrained()) opt.add_inequality_constraint(&OptimisedPolicy::ConstraintCallback, &pr, 1e-6);
      // Tolerances well above the predictions' round-off (1e-12 relative), so that the
      // searches stop on them and not with ROUNDOFF_LIMITED.
      opt.set_xtol_abs(1e-3);
      opt.set_ftol_abs(1e-3);
      opt.set_maxeval(warm ? options_.max_evaluations_warm : options_.max_evaluations_cold);
      if (options_.algorithm == "mlsl") {
        nlopt::opt local(nlopt::LN_COBYLA, n);
        local.set_xtol_abs(1e-3);
        local.set_ftol_abs(1e-3);
        local.set_initial_step(step);
        opt.set_local_optimizer(local);
      } else {
        opt.set_initial_step(step);
      }
      double f = 0.0;
      try {
        opt.optimize(x, f);
      } catch (const nlopt::roundoff_limited&) {
        // x holds the best point found; it is re-checked below.
      } catch (const nlopt::forced_stop&) {
      } catch (const std::runtime_error&) {
        // NLopt's generic failure (e.g. SLSQP's line search): x is re-checked below.
      }
    }
    best.x = x;
    best.spec = Decode(x, k, frames);
    // Check the result ourselves: NLopt can report success at an infeasible point.
    ++*evaluations;
    best.pred = predictor_.Predict(belief, best.spec, &cache_);
    if (k > 0 && -best.spec.stops.front().X_PV.x < min_first - 1e-9) {
      best.pred.feasible = false;
      best.pred.reason = "the first stop does not back up far enough";
    }
    return best;
  }

  bool Better(const Candidate& a, const Candidate& b) const {
    if (a.pred.feasible != b.pred.feasible) return a.pred.feasible;
    if (options_.objective != Objective::kTime) return Score(a.pred) < Score(b.pred);
    const double p_r = world_.scenario.accepted_failure_probability;
    const bool ma = a.pred.failure <= p_r, mb = b.pred.failure <= p_r;
    if (ma != mb) return ma;
    if (ma) return a.pred.expected_time_s < b.pred.expected_time_s;
    return a.pred.log_failure < b.pred.log_failure;
  }

  bool Meets(const Candidate& c) const {
    return c.pred.feasible && c.pred.failure <= world_.scenario.accepted_failure_probability;
  }

  // The cheaper of two starts (one prediction each).
  std::vector<double> BetterStart(const GaussianMixture& belief, int k, int frames, double min_first,
                                  const std::vector<double>& a, const std::vector<double>& b, int* evaluations) const {
    Problem pr{this, &belief, k, frames, min_first, evaluations};
    return Score(Evaluate(pr, a)) <= Score(Evaluate(pr, b)) ? a : b;
  }

  Plan Search(const GaussianMixture& belief, const Situation& s, double min_first) {
    const double p_r = world_.scenario.accepted_failure_probability;
    int evaluations = 0;
    Candidate best;
    bool have = false;
    auto consider = [&](const Candidate& c) {
      if (!have || Better(c, best)) {
        best = c;
        have = true;
      }
    };
    // Only the time objective has a bound to prune with: a plan with more stops cannot
    // be faster than the time lower bound of its K.
    auto pruned = [&](int k, int frames) {
      return options_.objective == Objective::kTime && have && Meets(best) &&
             TimeLowerBound(s, k, frames) >= best.pred.expected_time_s;
    };
    // Warm start from the previous plan: going on, its remaining stops (the first was
    // just reached); backing up from the docking point, the last stop it measured at.
    std::vector<Stop> warm_stops;
    bool warm = false;
    if (min_first == 0.0 && previous_.has_value() && !previous_->stops.empty()) {
      warm_stops.assign(previous_->stops.begin() + 1, previous_->stops.end());
      warm = true;
    } else if (min_first > 0.0 && !last_stops_.empty()) {
      warm_stops = {last_stops_.back()};
      warm = true;
    }
    if (warm) {
      const int k = static_cast<int>(warm_stops.size());
      const int frames = previous_.has_value() && !previous_->stops.empty() ? previous_->stops.front().frames
                                                                            : warm_stops.front().frames;
      consider(Optimise(belief, k, frames, min_first, Encode(warm_stops), /*warm=*/true, &evaluations));
      // One more stop only when the remaining ones no longer reach the bound.
      const bool enough = best.pred.feasible && (options_.objective != Objective::kTime || Meets(best));
      if (!enough && k < options_.max_stops)
        consider(Optimise(belief, k + 1, frames, min_first, Extend(s, best.x), true, &evaluations));
      if (!best.pred.feasible || (options_.objective == Objective::kTime && !Meets(best))) have = false;
    }
    if (!have) {
      Candidate prev_k;
      bool have_prev_k = false;
      for (int k = (min_first > 0.0 ? 1 : 0); k <= options_.max_stops; ++k) {
        bool have_k = false;
        Candidate best_k;
        Candidate first_frames;
        bool have_first_frames = false;
        for (int frames : options_.frame_choices) {
          if (k == 0 && frames != options_.frame_choices.front()) continue;
          if (pruned(k, frames)) continue;
          std::vector<double> start;
          if (have_first_frames && first_frames.pred.feasible) {
            start = first_frames.x;  // the same postures with other frames
          } else if (k > 0) {
            // The best of: the stops spread towards D, packed next to D (where the
            // fastest plans usually stop), and the K-1 result with a stop added.
            start = BetterStart(belief, k, frames, min_first, InitialGuess(s, k, min_first),
                                std::vector<double>(3 * k, 0.0), &evaluations);
            if (k >= 2 && have_prev_k && prev_k.pred.feasible)
              start = BetterStart(belief, k, frames, min_first, start, Extend(s, prev_k.x), &evaluations);
          }
          Candidate c = Optimise(belief, k, frames, min_first, start, /*warm=*/false, &evaluations);
          if (!have_first_frames) first_frames = c, have_first_frames = true;
          if (!have_k || Better(c, best_k)) best_k = c, have_k = true;
          consider(c);
        }
        if (have_k) prev_k = best_k, have_prev_k = true;
      }
    }
    Plan p;
    p.policy = Name();
    p.spec = best.spec;
    p.evaluations = evaluations;
    Fill(best.pred, world_, &p);
    if (!best.pred.feasible) {
      p.decision = Decision::kAbort;
      p.reason = "no feasible plan: " + best.pred.reason;
      previous_.reset();
      return p;
    }
    Decide(s, world_, &p);
    p.reason = std::to_string(p.spec.stops.size()) + " stop(s) then the check at the docking point; predicted failure " +
               Sci(p.predicted_failure) + (p.predicted_failure <= p_r ? " <= " : " > ") + Sci(p_r) + " (" +
               ToString(options_.objective) + " objective)";
    previous_ = p.spec;
    if (!p.spec.stops.empty()) last_stops_ = p.spec.stops;
    return p;
  }

  const WorldModel& world_;
  PlanPredictor predictor_;
  OptimisedOptions options_;
  std::optional<PlanSpec> previous_;
  std::vector<Stop> last_stops_;    // the stops of the last plan that had any
  mutable MeasurementCache cache_;  // this policy's optimiser only
};

// ------------------------------------------------------------------ baselines ----

// The seed's law: predefined distances; at each step move to the next distance,
// moving across to the closest 3-sigma limit of the pallet's axis when outside it;
// at the docking point dock if the 3-sigma cross-range and heading fit the tolerance,
// else back up.
class PaperPolicy : public Policy {
 public:
  explicit PaperPolicy(const WorldModel& w) : world_(w), predictor_(w) {}
  std::string Name() const override { return "paper"; }

  Plan MakePlan(const GaussianMixture& belief) override {
    const Situation s = Situate(world_, belief);
    const Scenario& sc = world_.scenario;
    const Gaussian3 g = belief.MomentMatched();
    // The vehicle's cross-range in the pallet frame and its std (first order).
    const double c = std::cos(s.nav_VP.theta), sn = std::sin(s.nav_VP.theta);
    const Eigen::RowVector3d dy(sn, -c, s.nav_VP.x * c + s.nav_VP.y * sn);  // d(here.y)/d(X_VP)
    const double sigma_y = std::sqrt(std::max(1e-12, (dy * g.covariance * dy.transpose())(0, 0)));
    if (s.at_dock) {
      const double now = predictor_.FailureIfDockingNow(belief);
      if (predictor_.SigmaRuleAccepts(s.nav_VP, g.covariance, kSigmas)) {
        Plan p = DockNow(s, now, Name(), "3-sigma cross range and heading inside the tolerance");
        p.expected_time_s = s.nav_VP.x / sc.vehicle.speed_forward_mps;
        return p;
      }
      Plan p;
      p.policy = Name();
      p.decision = Decision::kBackUp;
      const double back = distances_.front() < 2.0 ? distances_.front() : 2.0;
      p.spec.stops.push_back({LookingPosture(back, 0.0, 0.0), 1});
      AppendStopsCloserThan(back, &p.spec);
      p.spec.check_at_dock = true;
      p.spec.check_sigmas = kSigmas;
      Fill(predictor_.Predict(belief, p.spec), world_, &p);
      Decide(s, world_, &p);
      p.decision = Decision::kBackUp;
      p.reason = "too close to steer and the 3-sigma error does not fit the tolerance: back up";
      return p;
    }
    // Next predefined distance at least one smallest step closer.
    double next = sc.docking_distance_m;
    for (double d : distances_)
      if (d <= s.distance() - sc.vehicle.min_step_m + 1e-9 && d > sc.docking_distance_m + 1e-9) {
        next = d;
        break;
      }
    Plan p;
    p.policy = Name();
    double y = s.here.y;
    if (std::abs(y) > kSigmas * sigma_y) y = std::copysign(kSigmas * sigma_y, y);
    {
      // Too close to steer there going forward: back up to the first predefined
      // distance behind the vehicle from which it can.
      const Pose2 target = next > sc.docking_distance_m + 1e-9 ? LookingPosture(next, y, 0.0) : s.dock;
      if (MoveBetween(world_, s.here, target).reverse_m > 1e-6) {
        double back = distances_.front();
        for (double d : distances_)
          if (d >= s.distance() + sc.vehicle.min_step_m - 1e-9) back = d;
        p.spec.stops.push_back({LookingPosture(back, 0.0, 0.0), 1});
        AppendStopsCloserThan(back, &p.spec);
        p.spec.check_at_dock = true;
        p.spec.check_sigmas = kSigmas;
        Fill(predictor_.Predict(belief, p.spec), world_, &p);
        Decide(s, world_, &p);
        p.decision = Decision::kBackUp;
        p.reason = "too close to steer to the next posture going forward: back up to " + std::to_string(back).substr(0, 4) + " m";
        return p;
      }
    }
    if (next > sc.docking_distance_m + 1e-9) p.spec.stops.push_back({LookingPosture(next, y, 0.0), 1});
    AppendStopsCloserThan(next, &p.spec);
    p.spec.check_at_dock = true;
    p.spec.dock_frames = 1;
    p.spec.check_sigmas = kSigmas;  // the seed's rule, as the check applies it above
    Fill(predictor_.Predict(belief, p.spec), world_, &p);
    Decide(s, world_, &p);
    p.reason = "predefined distance " + std::to_string(next).substr(0, 4) + " m, cross range to the 3-sigma limit";
    return p;
  }

 private:
  const WorldModel& world_;
  PlanPredictor predictor_;
  // The predefined stops the policy will make after one at `distance` (on the axis:
  // it aims at the axis from the first), so that a plan predicts what it does.
  void AppendStopsCloserThan(double distance, PlanSpec* spec) const {
    for (double d : distances_)
      if (d < distance - 1e-9 && d > world_.scenario.docking_distance_m + 1e-9)
        spec->stops.push_back({LookingPosture(d, 0.0, 0.0), 1});
  }

  std::vector<double> distances_{3.0, 2.0, 1.5};
  static constexpr double kSigmas = 3.0;  // the seed's 3-sigma docking rule
};

// One measurement where it stands, then straight to the docking point and in.
class StraightPolicy : public Policy {
 public:
  explicit StraightPolicy(const WorldModel& w) : world_(w), predictor_(w) {}
  std::string Name() const override { return "straight"; }
  Plan MakePlan(const GaussianMixture& belief) override {
    const Situation s = Situate(world_, belief);
    if (s.at_dock) {
      Plan p = DockNow(s, predictor_.FailureIfDockingNow(belief), Name(), "at the docking point: dock");
      p.expected_time_s = s.nav_VP.x / world_.scenario.vehicle.speed_forward_mps;
      return p;
    }
    Plan p;
    p.policy = Name();
    p.spec.check_at_dock = false;
    Fill(predictor_.Predict(belief, p.spec), world_, &p);
    Decide(s, world_, &p);
    p.next_frames = 0;
    p.reason = "straight to the docking point";
    return p;
  }

 private:
  const WorldModel& world_;
  PlanPredictor predictor_;
};

// Measure at every smallest step along the path to the docking point, re-aiming at it
// from the latest estimate; dock on arrival.
class ReaimPolicy : public Policy {
 public:
  // Its re-aims measure whatever the camera sees; from two blocks perception gives a pose too.
  explicit ReaimPolicy(const WorldModel& w) : world_(w), predictor_(w, /*min_blocks_in_view=*/2) {}
  std::string Name() const override { return "reaim"; }
  Plan MakePlan(const GaussianMixture& belief) override {
    const Situation s = Situate(world_, belief);
    const Scenario& sc = world_.scenario;
    if (s.at_dock) {
      Plan p = DockNow(s, predictor_.FailureIfDockingNow(belief), Name(), "at the docking point: dock");
      p.expected_time_s = s.nav_VP.x / sc.vehicle.speed_forward_mps;
      return p;
    }
    const ReedsSheppPath path = ShortestReedsShepp(s.here, s.dock, sc.vehicle.min_turn_radius_m);
    const double step = std::max(sc.vehicle.min_step_m, 0.25);
    Plan p;
    p.policy = Name();
    p.spec.check_at_dock = false;
    for (double at = step; at < path.Length() - step + 1e-9; at += step) p.spec.stops.push_back({path.PoseAt(at), 1});
    // Predicted with its re-aims as measurement stops where the camera sees at least two
    // blocks (elsewhere it re-aims on what it last saw, which the prediction's move to
    // the next such stop stands for); the plan itself keeps every step.
    PlanSpec seen = p.spec;
    seen.stops.clear();
    for (const Stop& st : p.spec.stops)
      if (predictor_.MeasureAt(st.X_PV).valid) seen.stops.push_back(st);
    PlanPrediction pred = predictor_.Predict(belief, seen);
    if (!pred.feasible) {
      // No stop sees the pallet or a move is infeasible: predict the straight plan for
      // the figure.
      PlanSpec none;
      none.check_at_dock = false;
      pred = predictor_.Predict(belief, none);
    }
    Fill(pred, world_, &p);
    Decide(s, world_, &p);
    p.reason = "re-aim at the docking point, " + std::to_string(p.spec.stops.size()) + " step(s) to go";
    return p;
  }

 private:
  const WorldModel& world_;
  PlanPredictor predictor_;
};

}  // namespace

std::vector<std::string> PolicyNames() { return {"optimised", "paper", "straight", "reaim"}; }

std::unique_ptr<Policy> MakePolicy(const std::string& name, const WorldModel& world, const OptimisedOptions& options) {
  if (name == "optimised") return std::make_unique<OptimisedPolicy>(world, options);
  if (name == "paper") return std::make_unique<PaperPolicy>(world);
  if (name == "straight") return std::make_unique<StraightPolicy>(world);
  if (name == "reaim") return std::make_unique<ReaimPolicy>(world);
  throw ValidationError("policy", "unknown policy '" + name + "' (optimised, paper, straight, reaim)");
}

}  // namespace palletdock::planner
