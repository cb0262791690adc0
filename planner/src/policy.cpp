#include "palletdock/planner/policy.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <nlopt.hpp>

#include "palletdock/model/docking.h"
#include "palletdock/model/reeds_shepp.h"

namespace palletdock::planner {

void OptimisedOptions::Validate() const {
  if (max_stops < 0 || max_stops > 6) throw ValidationError("max_stops", "must be in [0, 6] (" + std::to_string(max_stops) + ")");
  if (frame_choices.empty()) throw ValidationError("frame_choices", "empty");
  for (int f : frame_choices)
    if (f < 1 || f > 100) throw ValidationError("frame_choices", "each must be in [1, 100] (" + std::to_string(f) + ")");
  if (dock_frames < 1 || dock_frames > 100) throw ValidationError("dock_frames", "must be in [1, 100]");
  if (max_evaluations_cold < 1 || max_evaluations_warm < 1) throw ValidationError("max_evaluations", "must be >= 1");
  if (algorithm != "cobyla" && algorithm != "bobyqa")
    throw ValidationError("algorithm", "must be cobyla or bobyqa (" + algorithm + ")");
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
  static constexpr double kDockMargin = 0.1;  // m, see Decode

 public:
  OptimisedPolicy(const WorldModel& w, const OptimisedOptions& o) : world_(w), predictor_(w), options_(o) {
    options_.Validate();
  }
  std::string Name() const override { return "optimised"; }
  void Reset() override { previous_.reset(); }

  Plan MakePlan(const GaussianMixture& belief) override {
    const Situation s = Situate(world_, belief);
    const double p_r = world_.scenario.accepted_failure_probability;
    if (s.at_dock) {
      const double now = predictor_.FailureIfDockingNow(belief);
      if (now <= predictor_.DockRisk()) {
        Plan p = DockNow(s, now, Name(), "at the docking point; failure if docking now " + Sci(now) + " <= " +
                                             Sci(predictor_.DockRisk()));
        p.expected_time_s = s.nav_VP.x / world_.scenario.vehicle.speed_forward_mps;
        previous_.reset();
        return p;
      }
      // Back up: the best plan whose first stop lies behind the vehicle.
      Plan p = Search(belief, s, /*min_first_distance=*/s.distance() + world_.scenario.vehicle.min_step_m);
      p.reason = "at the docking point but failure if docking now is " + Sci(now) + " > " + Sci(predictor_.DockRisk()) +
                 "; " + p.reason;
      if (!p.spec.stops.empty()) p.decision = Decision::kBackUp;
      return p;
    }
    Plan p = Search(belief, s, 0.0);
    (void)p_r;
    return p;
  }

 private:
  static std::string Sci(double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.2e", v);
    return b;
  }

  struct Candidate {
    PlanSpec spec;
    PlanPrediction pred;
  };

  // Decision vector for K stops: per stop (gap_k, y_k, dpsi_k); distances from the
  // docking point outwards: d_K = d_D + step + gap_K, d_k = d_{k+1} + step + gap_k.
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

  struct Eval {
    OptimisedPolicy* self;
    const GaussianMixture* belief;
    int k;
    int frames;
    double min_first;
    double log_pr;
  };

  double Objective(const Eval& e, const std::vector<double>& x) const {
    const PlanSpec spec = Decode(x, e.k, e.frames);
    if (e.k > 0 && -spec.stops.front().X_PV.x < e.min_first - 1e-9) return 1e4;
    const PlanPrediction p = predictor_.Predict(*e.belief, spec);
    if (!p.feasible) return 1e4;
    // Expected time, plus a steep penalty in log space beyond P_r (the penalty form
    // keeps the search informative where the constraint is violated).
    const double excess = std::max(0.0, p.log_failure - e.log_pr);
    return p.expected_time_s + 200.0 * excess;
  }

  Candidate Optimise(const GaussianMixture& belief, const Situation& s, int k, int frames, double min_first,
                     const std::vector<double>* warm) {
    Candidate best;
    const Scenario& sc = world_.scenario;
    std::vector<double> x = warm ? *warm : InitialGuess(s, k, min_first);
    if (k > 0) {
      Eval e{this, &belief, k, frames, min_first, std::log(sc.accepted_failure_probability)};
      nlopt::opt opt(options_.algorithm == "bobyqa" ? nlopt::LN_BOBYQA : nlopt::LN_COBYLA, 3 * k);
      std::vector<double> lo(3 * k), hi(3 * k);
      for (int i = 0; i < k; ++i) {
        lo[3 * i] = 0.0;
        hi[3 * i] = sc.camera.max_range_m - sc.docking_distance_m;
        lo[3 * i + 1] = -1.2;
        hi[3 * i + 1] = 1.2;
        lo[3 * i + 2] = -0.35;
        hi[3 * i + 2] = 0.35;
      }
      for (std::size_t i = 0; i < x.size(); ++i) x[i] = std::clamp(x[i], lo[i], hi[i]);
      opt.set_lower_bounds(lo);
      opt.set_upper_bounds(hi);
      opt.set_min_objective(
          [](const std::vector<double>& v, std::vector<double>&, void* data) {
            const Eval* ev = static_cast<const Eval*>(data);
            return ev->self->Objective(*ev, v);
          },
          &e);
      opt.set_xtol_abs(1e-3);
      opt.set_ftol_abs(1e-3);
      opt.set_maxeval(warm ? options_.max_evaluations_warm : options_.max_evaluations_cold);
      std::vector<double> step(3 * k);
      for (int i = 0; i < k; ++i) step[3 * i] = 0.3, step[3 * i + 1] = 0.1, step[3 * i + 2] = 0.05;
      opt.set_initial_step(step);
      double f = 0.0;
      try {
        opt.optimize(x, f);
      } catch (const nlopt::roundoff_limited&) {
        // x holds the best point found; it is re-checked below.
      } catch (const std::exception&) {
      }
    }
    best.spec = Decode(x, k, frames);
    // Check the result ourselves: NLopt can stop on an infeasible point.
    best.pred = predictor_.Predict(belief, best.spec);
    if (k > 0 && -best.spec.stops.front().X_PV.x < min_first - 1e-9) {
      best.pred.feasible = false;
      best.pred.reason = "the first stop does not back up far enough";
    }
    return best;
  }

  static bool Better(const Candidate& a, const Candidate& b, double p_r) {
    if (a.pred.feasible != b.pred.feasible) return a.pred.feasible;
    const bool ma = a.pred.failure <= p_r, mb = b.pred.failure <= p_r;
    if (ma != mb) return ma;
    if (ma) return a.pred.expected_time_s < b.pred.expected_time_s;
    return a.pred.log_failure < b.pred.log_failure;
  }

  Plan Search(const GaussianMixture& belief, const Situation& s, double min_first) {
    nlopt::srand(options_.seed);
    const double p_r = world_.scenario.accepted_failure_probability;
    Candidate best;
    best.pred.feasible = false;
    bool have = false;
    const bool warm = previous_.has_value() && min_first == 0.0;
    for (int k = (min_first > 0.0 ? 1 : 0); k <= options_.max_stops; ++k) {
      for (int frames : options_.frame_choices) {
        if (k == 0 && frames != options_.frame_choices.front()) continue;
        std::vector<double> guess;
        const std::vector<double>* start = nullptr;
        if (warm) {
          // Warm start: the previous plan's remaining stops, for the K that matches.
          if (static_cast<int>(previous_->stops.size()) != k + 1 || previous_->stops.front().frames != frames) continue;
          const Scenario& sc = world_.scenario;
          double dist = sc.docking_distance_m + kDockMargin;
          guess.assign(3 * k, 0.0);
          for (int i = k - 1; i >= 0; --i) {
            const Pose2& st = previous_->stops[i + 1].X_PV;
            guess[3 * i] = std::max(0.0, -st.x - dist - sc.vehicle.min_step_m);
            dist = -st.x;
            guess[3 * i + 1] = st.y;
            guess[3 * i + 2] = WrapAngle(st.theta - std::atan2(-st.y, -st.x));
          }
          start = &guess;
        }
        Candidate c = Optimise(belief, s, k, frames, min_first, start);
        if (!have || Better(c, best, p_r)) {
          best = c;
          have = true;
        }
      }
    }
    if (warm && (!have || !best.pred.feasible || best.pred.failure > p_r)) {
      previous_.reset();
      return Search(belief, s, min_first);  // cold search when the warm one fails
    }
    Plan p;
    p.policy = Name();
    p.spec = best.spec;
    Fill(best.pred, world_, &p);
    if (!best.pred.feasible) {
      p.decision = Decision::kAbort;
      p.reason = "no feasible plan: " + best.pred.reason;
      previous_.reset();
      return p;
    }
    Decide(s, world_, &p);
    p.reason = std::to_string(p.spec.stops.size()) + " stop(s) then the check at the docking point; predicted failure " +
               Sci(p.predicted_failure) + (p.status == PlanStatus::kOk ? " <= " : " > ") + Sci(p_r);
    previous_ = p.spec;
    return p;
  }

  const WorldModel& world_;
  PlanPredictor predictor_;
  OptimisedOptions options_;
  std::optional<PlanSpec> previous_;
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
      const Eigen::Vector3d f_hat = FinalError(s.nav_VP, s.nav_VP.x);
      const double sd_y = std::sqrt(std::max(1e-12, (dy * g.covariance * dy.transpose())(0, 0)));
      const double sd_t = std::sqrt(g.covariance(2, 2));
      if (std::abs(f_hat.y()) + 3.0 * sd_y <= sc.tolerance.y_m && std::abs(f_hat.z()) + 3.0 * sd_t <= sc.tolerance.theta_rad) {
        Plan p = DockNow(s, now, Name(), "3-sigma cross range and heading inside the tolerance");
        p.expected_time_s = s.nav_VP.x / sc.vehicle.speed_forward_mps;
        return p;
      }
      Plan p;
      p.policy = Name();
      p.decision = Decision::kBackUp;
      p.spec.stops.push_back({LookingPosture(distances_.front() < 2.0 ? distances_.front() : 2.0, 0.0, 0.0), 1});
      p.spec.check_at_dock = true;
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
    if (std::abs(y) > 3.0 * sigma_y) y = std::copysign(3.0 * sigma_y, y);
    {
      // Too close to steer there going forward: back up to the first predefined
      // distance behind the vehicle from which it can.
      const Pose2 target = next > sc.docking_distance_m + 1e-9 ? LookingPosture(next, y, 0.0) : s.dock;
      if (MoveBetween(world_, s.here, target).reverse_m > 1e-6) {
        double back = distances_.front();
        for (double d : distances_)
          if (d >= s.distance() + sc.vehicle.min_step_m - 1e-9) back = d;
        p.spec.stops.push_back({LookingPosture(back, 0.0, 0.0), 1});
        p.spec.check_at_dock = true;
        p.spec.dock_risk = 2.7e-3;
        Fill(predictor_.Predict(belief, p.spec), world_, &p);
        Decide(s, world_, &p);
        p.decision = Decision::kBackUp;
        p.reason = "too close to steer to the next posture going forward: back up to " + std::to_string(back).substr(0, 4) + " m";
        return p;
      }
    }
    if (next > sc.docking_distance_m + 1e-9) p.spec.stops.push_back({LookingPosture(next, y, 0.0), 1});
    for (double d : distances_)
      if (d < next - 1e-9 && d > sc.docking_distance_m + 1e-9) p.spec.stops.push_back({LookingPosture(d, 0.0, 0.0), 1});
    p.spec.check_at_dock = true;
    p.spec.dock_frames = 1;
    p.spec.dock_risk = 2.7e-3;  // the 3-sigma rule's two-sided tail
    Fill(predictor_.Predict(belief, p.spec), world_, &p);
    Decide(s, world_, &p);
    p.reason = "predefined distance " + std::to_string(next).substr(0, 4) + " m, cross range to the 3-sigma limit";
    return p;
  }

 private:
  const WorldModel& world_;
  PlanPredictor predictor_;
  std::vector<double> distances_{3.0, 2.0, 1.5};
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
  explicit ReaimPolicy(const WorldModel& w) : world_(w), predictor_(w) {}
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
    PlanPrediction pred = predictor_.Predict(belief, p.spec);
    if (!pred.feasible) {
      // Stops that lose sight of the pallet still make the vehicle re-aim; predict the
      // straight plan for the figure.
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
