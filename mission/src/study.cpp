#include "palletdock/mission/study.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "palletdock/model/docking.h"
#include "palletdock/model/gaussian.h"
#include "palletdock/model/measurement_model.h"

namespace palletdock::mission {

std::array<double, 2> WilsonInterval(int successes, int trials, double z) {
  if (trials <= 0) return {0.0, 1.0};
  const double n = trials, p = successes / n, d = 1.0 + z * z / n;
  const double c = (p + z * z / (2.0 * n)) / d;
  const double h = z * std::sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / d;
  return {std::max(0.0, c - h), std::min(1.0, c + h)};
}

std::string ScenarioFingerprint(const Scenario& scenario) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (const unsigned char c : ScenarioToJson(scenario)) {
    h ^= c;
    h *= 0x100000001b3ull;
  }
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(h));
  return text;
}

void StudyOptions::Validate() const {
  auto fail = [](const std::string& f, const std::string& what) { throw ValidationError("study." + f, what); };
  if (policies.empty()) fail("policies", "must name at least one policy");
  std::set<std::string> seen;
  for (const std::string& p : policies) {
    if (p.empty()) fail("policies", "contains an empty name");
    if (!seen.insert(p).second) fail("policies", "names '" + p + "' twice");
  }
  if (trials < 1) fail("trials", "must be >= 1 (" + std::to_string(trials) + ")");
  if (shard_count < 1) fail("shard_count", "must be >= 1 (" + std::to_string(shard_count) + ")");
  if (shard_index < 0 || shard_index >= shard_count)
    fail("shard_index", "must be in [0, " + std::to_string(shard_count) + ") (" + std::to_string(shard_index) + ")");
  if (threads < 1) fail("threads", "must be >= 1 (" + std::to_string(threads) + ")");
}

void ParseShard(const std::string& text, StudyOptions* options, const std::string& field) {
  const std::size_t slash = text.find('/');
  auto bad = [&] {
    throw ValidationError(field, "must be i/n with integers 0 <= i < n ('" + text + "')");
  };
  if (slash == std::string::npos) bad();
  const std::string a = text.substr(0, slash), b = text.substr(slash + 1);
  auto digits = [](const std::string& s) {
    return !s.empty() && s.size() < 10 && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
  };
  if (!digits(a) || !digits(b)) bad();
  const int i = std::stoi(a), n = std::stoi(b);
  if (n < 1 || i >= n) bad();
  options->shard_index = i;
  options->shard_count = n;
}

std::vector<int> ShardTrials(int trials, int index, int count) {
  std::vector<int> out;
  for (int i = index; i < trials; i += count) out.push_back(i);
  return out;
}

StudyResult RunStudy(const Scenario& scenario, const StudyOptions& options, const StudyProgress& progress) {
  options.Validate();
  scenario.Validate();
  StudyResult result;
  result.scenario_name = scenario.name;
  result.scenario_fingerprint = ScenarioFingerprint(scenario);
  result.policies = options.policies;
  result.trials = options.trials;
  result.seed = options.seed;
  result.shard_count = options.shard_count;
  result.shards = {options.shard_index};
  result.mission = options.mission;
  result.mission.policy.clear();
  result.mission.keep_frames = false;

  const std::vector<int> trials = ShardTrials(options.trials, options.shard_index, options.shard_count);
  const int n_policies = static_cast<int>(options.policies.size());
  const int total = static_cast<int>(trials.size()) * n_policies;
  result.records.resize(static_cast<std::size_t>(total));
  std::atomic<int> next{0}, done{0};
  std::mutex mutex;
  std::exception_ptr error;
  auto worker = [&] {
    for (int i = next++; i < total; i = next++) {
      const int trial = trials[static_cast<std::size_t>(i / n_policies)];
      MissionOptions mo = options.mission;
      mo.keep_frames = false;
      mo.policy = options.policies[static_cast<std::size_t>(i % n_policies)];
      try {
        const MissionResult r = RunMission(scenario, options.seed + static_cast<std::uint64_t>(trial), mo);
        TrialRecord& rec = result.records[static_cast<std::size_t>(i)];
        rec = {trial,    mo.policy, r.outcome,  r.final_error,   r.stops,
               r.backups, r.reacquisitions, r.time_s, r.path_m, r.first_predicted_failure};
      } catch (const std::exception& e) {
        // Named by the trial's seed and policy, so that `palletdock demo --seed S
        // --policy P` replays it.
        std::lock_guard<std::mutex> lock(mutex);
        if (!error)
          error = std::make_exception_ptr(std::runtime_error(
              "trial seed " + std::to_string(options.seed + static_cast<std::uint64_t>(trial)) + ", policy " +
              mo.policy + ": " + e.what()));
        next = total;
        return;
      } catch (...) {
        std::lock_guard<std::mutex> lock(mutex);
        if (!error) error = std::current_exception();
        next = total;
        return;
      }
      const int d = ++done;
      if (progress) {
        std::lock_guard<std::mutex> lock(mutex);
        progress(d, total);
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < std::min(options.threads, std::max(1, total)); ++t) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
  return result;
}

namespace {
const Outcome kFailures[] = {Outcome::kLateral,     Outcome::kHeading,      Outcome::kDepth,    Outcome::kLostPallet,
                             Outcome::kBackupLimit, Outcome::kPlannerError, Outcome::kStepLimit};
}  // namespace

std::vector<PolicySummary> Summarise(const StudyResult& result) {
  std::vector<PolicySummary> out;
  for (const std::string& name : result.policies) {
    PolicySummary s;
    s.name = name;
    for (const Outcome o : kFailures) s.failures_by_cause[ToString(o)] = 0;
    double time = 0.0, path = 0.0, pred = 0.0;
    long stops = 0;
    for (const TrialRecord& r : result.records) {
      if (r.policy != name) continue;
      ++s.trials;
      if (r.outcome == Outcome::kDocked)
        ++s.successes;
      else
        ++s.failures_by_cause[ToString(r.outcome)];
      stops += r.stops;
      s.backups += r.backups;
      time += r.time_s;
      path += r.path_m;
      pred += r.first_predicted_failure;
    }
    const double n = std::max(1, s.trials);
    s.failure_rate = s.trials > 0 ? 1.0 - static_cast<double>(s.successes) / s.trials : 0.0;
    s.success_interval95 = WilsonInterval(s.successes, s.trials);
    s.failure_upper95 = 1.0 - s.success_interval95[0];
    s.mean_time_s = time / n;
    s.mean_path_m = path / n;
    s.mean_stops = static_cast<double>(stops) / n;
    s.mean_backups = s.backups / n;
    s.mean_predicted_failure = pred / n;
    out.push_back(s);
  }
  return out;
}

namespace {

Outcome OutcomeFromString(const std::string& s, const std::string& field) {
  for (int i = 0; i <= static_cast<int>(Outcome::kStepLimit); ++i)
    if (s == ToString(static_cast<Outcome>(i))) return static_cast<Outcome>(i);
  throw ValidationError(field, "unknown outcome '" + s + "'");
}

nlohmann::json MissionJson(const MissionOptions& m) {
  return {{"max_steps", m.max_steps},
          {"max_backups", m.max_backups},
          {"max_reacquisitions", m.max_reacquisitions},
          {"max_time_s", m.max_time_s}};
}

template <typename T>
T Get(const nlohmann::json& j, const std::string& key, const std::string& field) {
  if (!j.is_object() || !j.contains(key)) throw ValidationError(field + "." + key, "missing");
  try {
    return j.at(key).get<T>();
  } catch (const nlohmann::json::exception& e) {
    throw ValidationError(field + "." + key, std::string("malformed: ") + e.what());
  }
}

}  // namespace

nlohmann::json StudyToJson(const StudyResult& result) {
  nlohmann::json policies = nlohmann::json::array();
  for (const PolicySummary& s : Summarise(result))
    policies.push_back({{"name", s.name},
                        {"trials", s.trials},
                        {"successes", s.successes},
                        {"failure_rate", s.failure_rate},
                        {"success_interval95", s.success_interval95},
                        {"failure_upper95", s.failure_upper95},
                        {"mean_time_s", s.mean_time_s},
                        {"mean_path_m", s.mean_path_m},
                        {"mean_stops", s.mean_stops},
                        {"backups", s.backups},
                        {"mean_backups", s.mean_backups},
                        {"mean_predicted_failure", s.mean_predicted_failure},
                        {"failures_by_cause", s.failures_by_cause}});
  nlohmann::json records = nlohmann::json::array();
  for (const TrialRecord& r : result.records)
    records.push_back({{"trial", r.trial},
                       {"policy", r.policy},
                       {"outcome", ToString(r.outcome)},
                       {"final_error", {r.final_error.x(), r.final_error.y(), r.final_error.z()}},
                       {"stops", r.stops},
                       {"backups", r.backups},
                       {"reacquisitions", r.reacquisitions},
                       {"time_s", r.time_s},
                       {"path_m", r.path_m},
                       {"first_predicted_failure", r.first_predicted_failure}});
  return {{"scenario", result.scenario_name},
          {"scenario_fingerprint", result.scenario_fingerprint},
          {"trials", result.trials},
          {"seed", result.seed},
          {"shard_count", result.shard_count},
          {"shards", result.shards},
          {"complete", result.Complete()},
          {"mission", MissionJson(result.mission)},
          {"policy_names", result.policies},
          {"policies", policies},
          {"records", records}};
}

StudyResult StudyFromJson(const nlohmann::json& j, const std::string& origin) {
  StudyResult r;
  r.scenario_name = Get<std::string>(j, "scenario", origin);
  r.scenario_fingerprint = Get<std::string>(j, "scenario_fingerprint", origin);
  r.trials = Get<int>(j, "trials", origin);
  r.seed = Get<std::uint64_t>(j, "seed", origin);
  r.shard_count = Get<int>(j, "shard_count", origin);
  r.shards = Get<std::vector<int>>(j, "shards", origin);
  r.policies = Get<std::vector<std::string>>(j, "policy_names", origin);
  const nlohmann::json m = Get<nlohmann::json>(j, "mission", origin);
  r.mission.max_steps = Get<int>(m, "max_steps", origin + ".mission");
  r.mission.max_backups = Get<int>(m, "max_backups", origin + ".mission");
  r.mission.max_reacquisitions = Get<int>(m, "max_reacquisitions", origin + ".mission");
  r.mission.max_time_s = Get<double>(m, "max_time_s", origin + ".mission");
  r.mission.policy.clear();
  const nlohmann::json recs = Get<nlohmann::json>(j, "records", origin);
  if (!recs.is_array()) throw ValidationError(origin + ".records", "must be an array");
  for (std::size_t i = 0; i < recs.size(); ++i) {
    const nlohmann::json& e = recs[i];
    const std::string f = origin + ".records[" + std::to_string(i) + "]";
    TrialRecord t;
    t.trial = Get<int>(e, "trial", f);
    t.policy = Get<std::string>(e, "policy", f);
    t.outcome = OutcomeFromString(Get<std::string>(e, "outcome", f), f + ".outcome");
    const auto fe = Get<std::vector<double>>(e, "final_error", f);
    if (fe.size() != 3) throw ValidationError(f + ".final_error", "must have 3 numbers (" + std::to_string(fe.size()) + ")");
    t.final_error = {fe[0], fe[1], fe[2]};
    t.stops = Get<int>(e, "stops", f);
    t.backups = Get<int>(e, "backups", f);
    t.reacquisitions = Get<int>(e, "reacquisitions", f);
    t.time_s = Get<double>(e, "time_s", f);
    t.path_m = Get<double>(e, "path_m", f);
    t.first_predicted_failure = Get<double>(e, "first_predicted_failure", f);
    if (t.trial < 0 || t.trial >= r.trials)
      throw ValidationError(f + ".trial", "outside [0, " + std::to_string(r.trials) + ") (" + std::to_string(t.trial) + ")");
    if (std::find(r.policies.begin(), r.policies.end(), t.policy) == r.policies.end())
      throw ValidationError(f + ".policy", "'" + t.policy + "' is not one of the study's policies");
    r.records.push_back(t);
  }
  for (const int s : r.shards)
    if (s < 0 || s >= r.shard_count)
      throw ValidationError(origin + ".shards", "index " + std::to_string(s) + " outside [0, " +
                                                    std::to_string(r.shard_count) + ")");
  return r;
}

StudyResult MergeShards(const std::vector<StudyResult>& shards, bool allow_incomplete) {
  if (shards.empty()) throw ValidationError("merge.shards", "no shard given");
  const StudyResult& a = shards.front();
  StudyResult out = a;
  out.shards.clear();
  out.records.clear();
  std::set<int> held;
  auto mismatch = [](std::size_t i, const std::string& field, const std::string& first, const std::string& other) {
    throw ValidationError("merge.shards[" + std::to_string(i) + "]." + field,
                          "'" + other + "' differs from the first shard's '" + first + "': not the same study");
  };
  for (std::size_t i = 0; i < shards.size(); ++i) {
    const StudyResult& b = shards[i];
    if (b.scenario_fingerprint != a.scenario_fingerprint)
      mismatch(i, "scenario_fingerprint", a.scenario_name + " " + a.scenario_fingerprint,
               b.scenario_name + " " + b.scenario_fingerprint);
    if (b.seed != a.seed) mismatch(i, "seed", std::to_string(a.seed), std::to_string(b.seed));
    if (b.trials != a.trials) mismatch(i, "trials", std::to_string(a.trials), std::to_string(b.trials));
    if (b.shard_count != a.shard_count)
      mismatch(i, "shard_count", std::to_string(a.shard_count), std::to_string(b.shard_count));
    if (b.policies != a.policies) {
      auto join = [](const std::vector<std::string>& v) {
        std::string s;
        for (const auto& p : v) {
          if (!s.empty()) s += ",";
          s += p;
        }
        return s;
      };
      mismatch(i, "policies", join(a.policies), join(b.policies));
    }
    if (MissionJson(b.mission) != MissionJson(a.mission))
      mismatch(i, "mission", MissionJson(a.mission).dump(), MissionJson(b.mission).dump());
    for (const int s : b.shards) {
      if (!held.insert(s).second)
        throw ValidationError("merge.shards[" + std::to_string(i) + "].shards",
                              "shard " + std::to_string(s) + "/" + std::to_string(a.shard_count) + " given twice");
      out.shards.push_back(s);
    }
    out.records.insert(out.records.end(), b.records.begin(), b.records.end());
  }
  std::sort(out.shards.begin(), out.shards.end());
  if (!allow_incomplete && !out.Complete()) {
    std::string missing;
    for (int s = 0; s < a.shard_count; ++s)
      if (!held.count(s)) {
        if (!missing.empty()) missing += ", ";
        missing += std::to_string(s);
      }
    throw ValidationError("merge.shards", "missing shard(s) " + missing + " of " + std::to_string(a.shard_count));
  }
  // Trial order, then the study's policy order: the order a single run keeps.
  auto rank = [&](const std::string& p) { return std::find(a.policies.begin(), a.policies.end(), p) - a.policies.begin(); };
  std::sort(out.records.begin(), out.records.end(), [&](const TrialRecord& x, const TrialRecord& y) {
    return x.trial != y.trial ? x.trial < y.trial : rank(x.policy) < rank(y.policy);
  });
  for (std::size_t i = 1; i < out.records.size(); ++i)
    if (out.records[i].trial == out.records[i - 1].trial && out.records[i].policy == out.records[i - 1].policy)
      throw ValidationError("merge.records", "trial " + std::to_string(out.records[i].trial) + " of policy " +
                                                 out.records[i].policy + " appears twice");
  for (const TrialRecord& r : out.records)
    if (!held.count(r.trial % a.shard_count))
      throw ValidationError("merge.records", "trial " + std::to_string(r.trial) + " does not belong to the shards held");
  const std::size_t expected = [&] {
    std::size_t n = 0;
    for (const int s : out.shards) n += ShardTrials(a.trials, s, a.shard_count).size();
    return n * a.policies.size();
  }();
  if (out.records.size() != expected)
    throw ValidationError("merge.records", std::to_string(out.records.size()) + " records where the shards hold " +
                                               std::to_string(expected));
  return out;
}

std::string StudyCsv(const StudyResult& result) {
  std::ostringstream csv;
  csv.precision(17);
  csv << "trial,seed,policy,outcome,error_x_m,error_y_m,error_theta_rad,stops,backups,reacquisitions,time_s,path_m,"
         "first_predicted_failure\n";
  for (const TrialRecord& r : result.records)
    csv << r.trial << "," << result.seed + static_cast<std::uint64_t>(r.trial) << "," << r.policy << ","
        << ToString(r.outcome) << "," << r.final_error.x() << "," << r.final_error.y() << "," << r.final_error.z()
        << "," << r.stops << "," << r.backups << "," << r.reacquisitions << "," << r.time_s << "," << r.path_m << ","
        << r.first_predicted_failure << "\n";
  return csv.str();
}

std::string StudyTable(const StudyResult& result) {
  char line[512];
  std::string out;
  std::snprintf(line, sizeof line, "palletdock study: scenario %s, %d trials per policy, seeds %llu..%llu",
                result.scenario_name.c_str(), result.trials, static_cast<unsigned long long>(result.seed),
                static_cast<unsigned long long>(result.seed + result.trials - 1));
  out += line;
  if (!result.Complete()) {
    std::string s;
    for (const int i : result.shards) {
      if (!s.empty()) s += ",";
      s += std::to_string(i);
    }
    std::snprintf(line, sizeof line, ", shard(s) %s of %d only", s.c_str(), result.shard_count);
    out += line;
  }
  out += "\n\n";
  std::snprintf(line, sizeof line, "%-10s %6s %7s %15s %9s | %4s %4s %5s %4s %4s %4s %5s | %5s %7s %6s %6s | %9s\n",
                "policy", "trials", "success", "95% Wilson", "fail up95", "lat", "head", "depth", "lost", "bkup",
                "plan", "steps", "stops", "backups", "path m", "time s", "pred fail");
  out += line;
  for (const PolicySummary& s : Summarise(result)) {
    auto c = [&](Outcome o) { return s.failures_by_cause.at(ToString(o)); };
    std::snprintf(line, sizeof line,
                  "%-10s %6d %7.4f %7.4f-%7.4f %9.2e | %4d %4d %5d %4d %4d %4d %5d | %5.2f %7.2f %6.2f %6.1f | %9.2e\n",
                  s.name.c_str(), s.trials, 1.0 - s.failure_rate, s.success_interval95[0], s.success_interval95[1],
                  s.failure_upper95, c(Outcome::kLateral), c(Outcome::kHeading), c(Outcome::kDepth),
                  c(Outcome::kLostPallet), c(Outcome::kBackupLimit), c(Outcome::kPlannerError),
                  c(Outcome::kStepLimit), s.mean_stops, s.mean_backups, s.mean_path_m, s.mean_time_s,
                  s.mean_predicted_failure);
    out += line;
  }
  out += "\nfail up95 = upper end of the 95% Wilson interval of the failure rate; pred fail = mean of the first\n"
         "plan's predicted failure probability (before moving)\n";
  return out;
}

// ---------------------------------------------------------------------------------
// Plots

namespace {

const cv::Scalar kInk(40, 40, 40), kGrid(225, 225, 225), kBlue(180, 110, 30), kOrange(30, 130, 230),
    kRed(50, 50, 200), kGreen(60, 150, 60);

void Text(cv::Mat& img, const std::string& s, cv::Point p, double size = 0.45, const cv::Scalar& c = kInk,
          int align = 0) {
  int base = 0;
  const cv::Size sz = cv::getTextSize(s, cv::FONT_HERSHEY_SIMPLEX, size, 1, &base);
  if (align == 1) p.x -= sz.width / 2;
  if (align == 2) p.x -= sz.width;
  cv::putText(img, s, p, cv::FONT_HERSHEY_SIMPLEX, size, c, 1, cv::LINE_AA);
}

std::string Num(double v, const char* fmt) {
  char b[32];
  std::snprintf(b, sizeof b, fmt, v);
  return b;
}

/// A rectangular plot area with linear or log10 axes.
struct Axes {
  cv::Rect area;
  double x0, x1, y0, y1;
  bool log_x{false}, log_y{false};
  double Tx(double x) const { return log_x ? std::log10(x) : x; }
  double Ty(double y) const { return log_y ? std::log10(y) : y; }
  cv::Point P(double x, double y) const {
    const double fx = (Tx(x) - Tx(x0)) / (Tx(x1) - Tx(x0)), fy = (Ty(y) - Ty(y0)) / (Ty(y1) - Ty(y0));
    return {area.x + static_cast<int>(std::lround(fx * area.width)),
            area.y + area.height - static_cast<int>(std::lround(fy * area.height))};
  }
  void Frame(cv::Mat& img, const std::string& title, const std::string& x_label, const std::string& y_label,
             const std::vector<double>& x_ticks, const std::vector<double>& y_ticks, const char* x_fmt,
             const char* y_fmt) const {
    for (const double t : x_ticks) {
      cv::line(img, P(t, y0), P(t, y1), kGrid, 1);
      Text(img, Num(t, x_fmt), P(t, y0) + cv::Point(0, 18), 0.4, kInk, 1);
    }
    for (const double t : y_ticks) {
      cv::line(img, P(x0, t), P(x1, t), kGrid, 1);
      Text(img, Num(t, y_fmt), P(x0, t) + cv::Point(-6, 5), 0.4, kInk, 2);
    }
    cv::rectangle(img, area, kInk, 1);
    Text(img, title, {area.x + area.width / 2, area.y - 12}, 0.5, kInk, 1);
    Text(img, x_label, {area.x + area.width / 2, area.y + area.height + 56}, 0.45, kInk, 1);
    // The y label above the axis (OpenCV has no rotated text).
    Text(img, y_label, {area.x - 50, area.y - 12 + 0}, 0.4, kInk, 0);
  }
};

void ErrorBar(cv::Mat& img, cv::Point lo, cv::Point hi, const cv::Scalar& c) {
  cv::line(img, lo, hi, c, 2, cv::LINE_AA);
  cv::line(img, lo + cv::Point(-6, 0), lo + cv::Point(6, 0), c, 2, cv::LINE_AA);
  cv::line(img, hi + cv::Point(-6, 0), hi + cv::Point(6, 0), c, 2, cv::LINE_AA);
}

std::vector<double> LinearTicks(double lo, double hi, int target) {
  const double raw = (hi - lo) / target, mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double step = raw / mag < 2 ? 2 * mag : raw / mag < 5 ? 5 * mag : 10 * mag;
  std::vector<double> t;
  for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + 1e-9 * step; v += step)
    t.push_back(std::abs(v) < 1e-9 * step ? 0.0 : v);
  return t;
}

}  // namespace

cv::Mat PlotSuccessAndTime(const std::vector<PolicySummary>& summary) {
  cv::Mat img(480, 1100, CV_8UC3, cv::Scalar(255, 255, 255));
  const int n = static_cast<int>(summary.size());
  double lo = 1.0, t_max = 1.0;
  for (const PolicySummary& s : summary) {
    lo = std::min(lo, s.success_interval95[0]);
    t_max = std::max(t_max, s.mean_time_s);
  }
  lo = std::max(0.0, std::floor((lo - 0.02) * 20.0) / 20.0);
  if (lo > 0.95) lo = 0.95;
  const Axes a{{90, 50, 420, 350}, -0.5, n - 0.5, lo, 1.0};
  a.Frame(img, "success rate, 95% Wilson interval", "policy", "success", {}, LinearTicks(lo, 1.0, 5), "%.0f", "%.2f");
  const std::vector<double> t_ticks = LinearTicks(0.0, t_max * 1.15, 5);
  const double t_top = std::max(t_ticks.back(), t_max * 1.15);
  const Axes b{{640, 50, 420, 350}, -0.5, n - 0.5, 0.0, t_top};
  b.Frame(img, "mean time per docking", "policy", "time s", {}, t_ticks, "%.0f", "%.0f");
  for (int i = 0; i < n; ++i) {
    const PolicySummary& s = summary[static_cast<std::size_t>(i)];
    ErrorBar(img, a.P(i, s.success_interval95[0]), a.P(i, s.success_interval95[1]), kBlue);
    cv::circle(img, a.P(i, 1.0 - s.failure_rate), 5, kBlue, cv::FILLED, cv::LINE_AA);
    Text(img, Num(1.0 - s.failure_rate, "%.4f"), a.P(i, 1.0 - s.failure_rate) + cv::Point(10, 4), 0.4);
    Text(img, s.name, a.P(i, lo) + cv::Point(0, 18), 0.45, kInk, 1);
    Text(img, "n=" + std::to_string(s.trials), a.P(i, lo) + cv::Point(0, 34), 0.35, kInk, 1);
    cv::rectangle(img, b.P(i - 0.3, 0.0), b.P(i + 0.3, s.mean_time_s), kOrange, cv::FILLED);
    Text(img, Num(s.mean_time_s, "%.1f"), b.P(i, s.mean_time_s) + cv::Point(0, -6), 0.4, kInk, 1);
    Text(img, s.name, b.P(i, 0.0) + cv::Point(0, 18), 0.45, kInk, 1);
  }
  return img;
}

cv::Mat PlotCrossRangeAtDocking(const Scenario& scenario) {
  const MeasurementModel model = scenario.MakeMeasurementModel();
  const double d = scenario.docking_distance_m;
  std::vector<double> r, dock_mm, pallet_mm;
  for (double x = scenario.camera.min_range_m; x <= scenario.camera.max_range_m + 1e-9; x += 0.05) {
    const MeasurementPrediction m = model.Predict(Pose2{x, 0.0, 0.0});
    if (!m.valid) continue;
    const Eigen::Matrix3d dock = DockingPointCovariance(Pose2{x, 0.0, 0.0}, m.Covariance(1), d);
    const Eigen::Matrix3d at = AfterStraightDrive(dock, d);
    r.push_back(x);
    dock_mm.push_back(1e3 * std::sqrt(std::max(0.0, dock(1, 1))));
    pallet_mm.push_back(1e3 * std::sqrt(std::max(0.0, at(1, 1))));
  }
  cv::Mat img(520, 760, CV_8UC3, cv::Scalar(255, 255, 255));
  if (r.empty()) {
    Text(img, "no measurable range in this scenario", {380, 260}, 0.6, kRed, 1);
    return img;
  }
  double y_max = 1e3 * scenario.tolerance.y_m;
  for (const double v : pallet_mm) y_max = std::max(y_max, v);
  const std::vector<double> yt = LinearTicks(0.0, y_max * 1.1, 6);
  const double y_top = std::max(yt.back(), y_max * 1.1);
  const Axes a{{90, 50, 620, 390}, r.front(), r.back(), 0.0, y_top};
  a.Frame(img, "cross-range std at docking after one frame (seed Fig. 7), scenario " + scenario.name,
          "measurement distance m", "std mm", LinearTicks(r.front(), r.back(), 6), yt, "%.1f", "%.0f");
  auto curve = [&](const std::vector<double>& y, const cv::Scalar& c) {
    for (std::size_t i = 1; i < r.size(); ++i) cv::line(img, a.P(r[i - 1], y[i - 1]), a.P(r[i], y[i]), c, 2, cv::LINE_AA);
  };
  curve(dock_mm, kBlue);
  curve(pallet_mm, kOrange);
  const double tol = 1e3 * scenario.tolerance.y_m;
  cv::line(img, a.P(r.front(), tol), a.P(r.back(), tol), kRed, 1, cv::LINE_AA);
  Text(img, "tolerance +-" + Num(tol, "%.0f") + " mm", a.P(r.back(), tol) + cv::Point(-8, -6), 0.4, kRed, 2);
  const int legend_y = a.area.y + a.area.height / 3;
  Text(img, "at the docking point (" + Num(d, "%.2f") + " m before the pallet)", {a.area.x + 10, legend_y}, 0.45, kBlue);
  Text(img, "after the straight drive into the pallet", {a.area.x + 10, legend_y + 20}, 0.45, kOrange);
  return img;
}

cv::Mat PlotCalibration(const std::vector<PolicySummary>& summary) {
  cv::Mat img(600, 640, CV_8UC3, cv::Scalar(255, 255, 255));
  const double lo = 1e-4, hi = 1.0;
  const Axes a{{100, 50, 480, 460}, lo, hi, lo, hi, true, true};
  a.Frame(img, "predicted against observed failure (95% Wilson bars)", "mean predicted P_fail", "observed",
          {1e-4, 1e-3, 1e-2, 1e-1, 1.0}, {1e-4, 1e-3, 1e-2, 1e-1, 1.0}, "%.0e", "%.0e");
  cv::line(img, a.P(lo, lo), a.P(hi, hi), kInk, 1, cv::LINE_AA);
  cv::line(img, a.P(lo, 2 * lo), a.P(hi / 2, hi), kGrid * 0.7, 1, cv::LINE_AA);
  cv::line(img, a.P(2 * lo, lo), a.P(hi, hi / 2), kGrid * 0.7, 1, cv::LINE_AA);
  Text(img, "lines: equal, factor 2", {a.area.x + 10, a.area.y + 20}, 0.4);
  auto clamp = [&](double v) { return std::clamp(v, lo, hi); };
  const cv::Scalar colours[] = {kBlue, kOrange, kGreen, kRed};
  int k = 0;
  for (const PolicySummary& s : summary) {
    const cv::Scalar c = colours[k % 4];
    const double x = clamp(s.mean_predicted_failure);
    const double y_lo = clamp(1.0 - s.success_interval95[1]), y_hi = clamp(1.0 - s.success_interval95[0]);
    ErrorBar(img, a.P(x, y_lo), a.P(x, y_hi), c);
    const double y = clamp(s.failure_rate);
    cv::circle(img, a.P(x, y), 5, c, s.failure_rate > 0 ? cv::FILLED : 2, cv::LINE_AA);
    const bool right_half = a.P(x, y).x > a.area.x + a.area.width / 2;
    Text(img, s.name + (s.failure_rate > 0 ? "" : " (0 failures)"), a.P(x, y) + cv::Point(right_half ? -9 : 9, -8), 0.4,
         c, right_half ? 2 : 0);
    ++k;
  }
  return img;
}

std::vector<std::string> WriteStudyPlots(const Scenario& scenario, const StudyResult& result,
                                         const std::string& directory) {
  std::error_code ec;
  std::filesystem::create_directories(directory, ec);
  if (ec) throw ValidationError("plots", "cannot create '" + directory + "': " + ec.message());
  const std::vector<PolicySummary> summary = Summarise(result);
  const std::vector<std::pair<std::string, cv::Mat>> plots = {{"success_time.png", PlotSuccessAndTime(summary)},
                                                              {"cross_range.png", PlotCrossRangeAtDocking(scenario)},
                                                              {"calibration.png", PlotCalibration(summary)}};
  std::vector<std::string> written;
  for (const auto& [name, img] : plots) {
    const std::string path = (std::filesystem::path(directory) / name).string();
    if (!cv::imwrite(path, img)) throw ValidationError("plots", "cannot write '" + path + "'");
    written.push_back(path);
  }
  return written;
}

}  // namespace palletdock::mission
