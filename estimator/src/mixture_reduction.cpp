#include "palletdock/estimator/mixture_reduction.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>

#include "palletdock/model/se2.h"

namespace palletdock::estimator {

namespace {

double LogDet(const Eigen::Matrix3d& p) {
  const Eigen::LLT<Eigen::Matrix3d> llt(p);
  assert(llt.info() == Eigen::Success);
  return 2.0 * llt.matrixL().toDenseMatrix().diagonal().array().log().sum();
}

}  // namespace

bool ReductionOptions::IsValid(std::string* error) const {
  std::ostringstream os;
  if (!(std::isfinite(prune_weight) && prune_weight >= 0.0 && prune_weight < 1.0))
    os << "reduction.prune_weight: must be in [0, 1) (" << prune_weight << ")";
  else if (!(std::isfinite(merge_cost) && merge_cost >= 0.0))
    os << "reduction.merge_cost: must be finite and >= 0 (" << merge_cost << ")";
  else if (max_components < 1)
    os << "reduction.max_components: must be >= 1 (" << max_components << ")";
  if (os.str().empty()) return true;
  if (error != nullptr) *error = os.str();
  return false;
}

MixtureComponent MergeComponents(const MixtureComponent& a, const MixtureComponent& b) {
  const double w = a.weight + b.weight;
  assert(w > 0.0);
  const double fa = a.weight / w, fb = b.weight / w;
  Eigen::Vector3d mb = b.gaussian.mean;
  mb.z() = a.gaussian.mean.z() + WrapAngle(mb.z() - a.gaussian.mean.z());
  const Eigen::Vector3d mean = fa * a.gaussian.mean + fb * mb;
  const Eigen::Vector3d da = a.gaussian.mean - mean, db = mb - mean;
  Eigen::Matrix3d cov = fa * (a.gaussian.covariance + da * da.transpose()) +
                        fb * (b.gaussian.covariance + db * db.transpose());
  cov = 0.5 * (cov + cov.transpose());
  MixtureComponent out;
  out.weight = w;
  out.gaussian.mean = mean;
  out.gaussian.mean.z() = WrapAngle(mean.z());
  out.gaussian.covariance = cov;
  out.label = a.weight >= b.weight ? a.label : b.label;
  return out;
}

ConsiderCross MergeCross(double w_a, const ConsiderCross& c_a, double w_b, const ConsiderCross& c_b) {
  return (w_a * c_a + w_b * c_b) / (w_a + w_b);
}

double RunnallsCost(const MixtureComponent& a, const MixtureComponent& b) {
  const MixtureComponent m = MergeComponents(a, b);
  return 0.5 * (m.weight * LogDet(m.gaussian.covariance) - a.weight * LogDet(a.gaussian.covariance) -
                b.weight * LogDet(b.gaussian.covariance));
}

ReductionSummary ReduceMixture(const ReductionOptions& options, GaussianMixture* mixture,
                               std::vector<ConsiderCross>* cross) {
  assert(mixture != nullptr && !mixture->components.empty());
  auto& c = mixture->components;
  assert(cross == nullptr || cross->size() == c.size());
  ReductionSummary summary;

  // Sort by decreasing weight (stable: ties keep their order, so runs reproduce).
  std::vector<std::size_t> order(c.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t i, std::size_t j) { return c[i].weight > c[j].weight; });
  std::vector<MixtureComponent> comps;
  std::vector<ConsiderCross> crosses;
  for (std::size_t k = 0; k < order.size(); ++k) {
    const std::size_t i = order[k];
    if (k > 0 && c[i].weight < options.prune_weight) {
      ++summary.pruned;
      continue;
    }
    comps.push_back(c[i]);
    if (cross != nullptr) crosses.push_back((*cross)[i]);
  }
  double total = 0.0;
  for (const auto& m : comps) total += m.weight;
  for (auto& m : comps) m.weight /= total;

  // Greedy Runnalls reduction: merge the cheapest pair while it is cheaper than
  // merge_cost or there are more components than allowed.
  while (comps.size() > 1) {
    double best = std::numeric_limits<double>::infinity();
    std::size_t bi = 0, bj = 0;
    for (std::size_t i = 0; i < comps.size(); ++i)
      for (std::size_t j = i + 1; j < comps.size(); ++j) {
        const double cost = RunnallsCost(comps[i], comps[j]);
        if (cost < best) best = cost, bi = i, bj = j;
      }
    if (!(best < options.merge_cost) && static_cast<int>(comps.size()) <= options.max_components) break;
    if (cross != nullptr) crosses[bi] = MergeCross(comps[bi].weight, crosses[bi], comps[bj].weight, crosses[bj]);
    comps[bi] = MergeComponents(comps[bi], comps[bj]);
    comps.erase(comps.begin() + static_cast<std::ptrdiff_t>(bj));
    if (cross != nullptr) crosses.erase(crosses.begin() + static_cast<std::ptrdiff_t>(bj));
    ++summary.merged;
  }
  // Merges change the weights' order.
  order.resize(comps.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t i, std::size_t j) { return comps[i].weight > comps[j].weight; });
  c.clear();
  if (cross != nullptr) cross->clear();
  for (const std::size_t i : order) {
    c.push_back(std::move(comps[i]));
    if (cross != nullptr) cross->push_back(crosses[i]);
  }
  return summary;
}

}  // namespace palletdock::estimator
