#include "palletdock/perception/front_fit.h"

#include <ceres/ceres.h>

#include <cmath>
#include <deque>
#include <limits>
#include <memory>

#include "palletdock/model/gaussian.h"

namespace palletdock::perception {

void FrontFitOptions::Validate(const std::string& name) const {
  if (!std::isfinite(huber_scale) || huber_scale <= 0.0)
    throw ValidationError(name + ".huber_scale", "must be > 0 (" + std::to_string(huber_scale) + ")");
  if (!std::isfinite(width_prior_sigma_m) || width_prior_sigma_m < 0.0)
    throw ValidationError(name + ".width_prior_sigma_m", "must be >= 0 (" + std::to_string(width_prior_sigma_m) + ")");
  if (!std::isfinite(bevel_prior_sigma_m) || bevel_prior_sigma_m < 0.0)
    throw ValidationError(name + ".bevel_prior_sigma_m", "must be >= 0 (" + std::to_string(bevel_prior_sigma_m) + ")");
  if (max_iterations < 1)
    throw ValidationError(name + ".max_iterations", "must be >= 1 (" + std::to_string(max_iterations) + ")");
}

namespace {

/// The nominal camera's constants, for templated projection.
struct CameraConst {
  double f, cx, cy, h, cos_phi, sin_phi, mx, my, cos_yaw, sin_yaw;
  explicit CameraConst(const RangeCamera& c)
      : f(c.params().focal_px),
        cx(c.params().cx_px),
        cy(c.params().cy_px),
        h(c.params().baseline_m),
        cos_phi(std::cos(c.params().tilt_rad)),
        sin_phi(std::sin(c.params().tilt_rad)),
        mx(c.params().mount_x_m),
        my(c.params().mount_y_m),
        cos_yaw(std::cos(c.params().mount_yaw_rad)),
        sin_yaw(std::sin(c.params().mount_yaw_rad)) {}

  // (u, v) of a laser-plane point in the vehicle frame (Project of camera.h).
  template <typename T>
  void Project(const T& px, const T& py, T* u, T* v) const {
    const T dx = px - mx, dy = py - my;
    const T xu = cos_yaw * dx + sin_yaw * dy;
    const T yu = -sin_yaw * dx + cos_yaw * dy;
    const T xc = xu * cos_phi + h * sin_phi;
    if (u) *u = cx - f * yu / xc;
    if (v) *v = cy + f * (h * cos_phi - xu * sin_phi) / xc;
  }
};

/// The stripe row where column ray o + t d meets the face line through the pallet's
/// origin along its y axis (every front block's face lies on it), and d(row)/d(pose).
/// The face line is a + q e, a = (x, y), e = (-sin theta, cos theta), so
/// t = ((x - ox) c + (y - oy) s) / (dx c + dy s); the row's derivative along the ray is
/// -f h k / xc^2, k the ray direction's x in the camera's unrotated frame. False only
/// where it is undefined (the ray parallel to the face, or the point in the camera's
/// focal plane); a pose that puts the face behind the camera gets its finite residual,
/// so that the solver can walk back from a poor start.
bool StripeRowAndJacobian(const CameraConst& cam, double ox, double oy, double dx, double dy, const double* pose,
                          double c, double s, double* v, double* dv_dpose, double* t_out = nullptr) {
  const double den = dx * c + dy * s;
  if (std::abs(den) < 1e-12) return false;
  const double wx = pose[0] - ox, wy = pose[1] - oy;
  const double num = wx * c + wy * s;
  const double t = num / den;
  const double px = ox + t * dx - cam.mx, py = oy + t * dy - cam.my;
  const double xu = cam.cos_yaw * px + cam.sin_yaw * py;
  const double xc = xu * cam.cos_phi + cam.h * cam.sin_phi;
  if (std::abs(xc) < 1e-12) return false;
  if (t_out != nullptr) *t_out = t;
  *v = cam.cy + cam.f * (cam.h * cam.cos_phi - xu * cam.sin_phi) / xc;
  if (dv_dpose != nullptr) {
    const double k = cam.cos_yaw * dx + cam.sin_yaw * dy;
    const double dv_dt = -cam.f * cam.h * k / (xc * xc);
    const double dt_dtheta = ((wy * c - wx * s) * den - num * (dy * c - dx * s)) / (den * den);
    dv_dpose[0] = dv_dt * c / den;
    dv_dpose[1] = dv_dt * s / den;
    dv_dpose[2] = dv_dt * dt_dtheta;
  }
  return true;
}

/// One laser sample's column ray (o, d) and observed row, whitened by inv_sigma.
struct StripeRay {
  double v_obs, ox, oy, dx, dy, inv_sigma;

  /// (v_obs - v_pred) / sigma at `pose` (cos/sin of its heading given) and, when
  /// `jacobian` is set, its derivative; false where the ray misses the face.
  bool Residual(const CameraConst& cam, const double* pose, double c, double s, double* r, double* jacobian) const {
    double v = 0.0, J[3];
    if (!StripeRowAndJacobian(cam, ox, oy, dx, dy, pose, c, s, &v, jacobian ? J : nullptr)) return false;
    r[0] = (v_obs - v) * inv_sigma;
    if (jacobian != nullptr)
      for (int k = 0; k < 3; ++k) jacobian[k] = -inv_sigma * J[k];
    return true;
  }
};

/// Stripe row residual of one sample on a block's flat face with the analytic Jacobian
/// of StripeRowAndJacobian (front_fit_test checks it against central differences of
/// PredictedStripeRow).
class StripeCost final : public ceres::SizedCostFunction<1, 3> {
 public:
  StripeCost(const CameraConst* cam, const StripeRay& ray) : cam_(cam), ray_(ray) {}

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const double* pose = parameters[0];
    return ray_.Residual(*cam_, pose, std::cos(pose[2]), std::sin(pose[2]), residuals,
                         jacobians != nullptr ? jacobians[0] : nullptr);
  }

 private:
  const CameraConst* cam_;
  StripeRay ray_;
};

/// Edge column residual of one block edge; the block's width and that side's bevel are
/// parameters. The edge point is (depth_per_bevel * bevel, c -+ (w/2 - inset_per_bevel *
/// bevel)) in the pallet frame (EdgeOffsets).
struct EdgeCost {
  CameraConst cam;
  double u_obs, center_y, sign, depth_per_bevel, inset_per_bevel, inv_sigma;

  template <typename T>
  bool operator()(const T* pose, const T* width, const T* bevel, T* r) const {
    using std::cos;
    using std::sin;
    const T c = cos(pose[2]), s = sin(pose[2]);
    const T depth = depth_per_bevel * bevel[0];
    const T yp = center_y + sign * (0.5 * width[0] - inset_per_bevel * bevel[0]);
    T u_pred;
    cam.Project(pose[0] + c * depth - s * yp, pose[1] + s * depth + c * yp, &u_pred, static_cast<T*>(nullptr));
    r[0] = (u_obs - u_pred) * inv_sigma;
    return true;
  }
};

/// A block size (width or bevel) about its nominal value.
struct SizePrior {
  double w0, inv_sigma;
  template <typename T>
  bool operator()(const T* w, T* r) const {
    r[0] = (w[0] - w0) * inv_sigma;
    return true;
  }
};

// (depth along x, inset from the outer side) of an edge kind, per unit of its bevel.
std::pair<double, double> EdgeOffsets(EdgeKind kind) {
  switch (kind) {
    case EdgeKind::kOuterCorner:
      return {0.0, 0.0};
    case EdgeKind::kBevelOuter:
      return {1.0, 0.0};
    case EdgeKind::kFlatEnd:
      return {0.0, 1.0};
    case EdgeKind::kEitherEnd:
      return {0.5, 0.5};
  }
  return {0.0, 0.0};
}

}  // namespace

Eigen::Vector2d EdgePoint_P(const Block& block, double width_m, double bevel_m, int side, EdgeKind kind) {
  const auto [depth, inset] = EdgeOffsets(kind);
  return {depth * bevel_m, block.center_y_m + (side == 0 ? -1.0 : 1.0) * (0.5 * width_m - inset * bevel_m)};
}

double PredictedStripeRow(const RangeCamera& camera, const PalletDescription& pallet, const Pose2& X_VP, int block,
                          double u) {
  const auto [o, d] = camera.ColumnRay(u);
  const Eigen::Vector2d a = X_VP.TransformPoint({0.0, pallet.front_blocks.at(block).center_y_m});
  const Eigen::Vector2d e = X_VP.RotateVector({0.0, 1.0});
  const double den = d.x() * e.y() - d.y() * e.x();
  if (std::abs(den) < 1e-12) return std::numeric_limits<double>::quiet_NaN();
  const double t = ((a - o).x() * e.y() - (a - o).y() * e.x()) / den;
  if (t <= 0.0) return std::numeric_limits<double>::quiet_NaN();
  const auto uv = camera.Project(o + t * d);
  return uv ? uv->y() : std::numeric_limits<double>::quiet_NaN();
}

std::optional<std::pair<double, Eigen::RowVector3d>> StripeRowJacobian(const RangeCamera& camera, const Pose2& X_VP,
                                                                        double u) {
  const CameraConst cam(camera);
  const auto [o, d] = camera.ColumnRay(u);
  const double pose[3] = {X_VP.x, X_VP.y, X_VP.theta};
  double v = 0.0, J[3], t = 0.0;
  if (!StripeRowAndJacobian(cam, o.x(), o.y(), d.x(), d.y(), pose, std::cos(X_VP.theta), std::sin(X_VP.theta), &v, J,
                            &t) ||
      t <= 0.0 || !camera.Project(o + t * d))
    return std::nullopt;
  return std::make_pair(v, Eigen::RowVector3d(J[0], J[1], J[2]));
}

FrontFitResult FitPalletFront(const RangeCamera& camera, const PalletDescription& pallet, const SensorNoise& noise,
                              const std::vector<StripeSample>& samples, const std::vector<EdgeFeature>& edges,
                              const Pose2& initial, const FrontFitOptions& options) {
  options.Validate();
  const int n_blocks = static_cast<int>(pallet.front_blocks.size());
  for (std::size_t i = 0; i < samples.size(); ++i)
    if (samples[i].block < 0 || samples[i].block >= n_blocks)
      throw ValidationError("samples[" + std::to_string(i) + "].block",
                            "no such block (" + std::to_string(samples[i].block) + ")");
  for (std::size_t i = 0; i < edges.size(); ++i)
    if (edges[i].block < 0 || edges[i].block >= n_blocks || edges[i].side < 0 || edges[i].side > 1)
      throw ValidationError("edges[" + std::to_string(i) + "]", "no such block edge (block " +
                                                                    std::to_string(edges[i].block) + ", side " +
                                                                    std::to_string(edges[i].side) + ")");
  FrontFitResult out;
  out.X_VP = initial;
  out.block_widths_m.resize(n_blocks);
  out.block_bevels_m.resize(n_blocks);
  for (int j = 0; j < n_blocks; ++j) {
    out.block_widths_m[j] = pallet.front_blocks[j].width_m;
    out.block_bevels_m[j] = {pallet.front_blocks[j].bevel_m, pallet.front_blocks[j].bevel_m};
  }
  if (samples.size() < 3) {
    out.message = "only " + std::to_string(samples.size()) + " laser samples assigned to blocks";
    return out;
  }

  const CameraConst cam(camera);
  double pose[3] = {initial.x, initial.y, initial.theta};
  std::vector<double> widths = out.block_widths_m;
  std::vector<std::array<double, 2>> bevels = out.block_bevels_m;
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  // Owned here (the stripe costs in one array rather than one allocation per sample),
  // declared before the problem that refers to them.
  std::vector<std::unique_ptr<ceres::CostFunction>> owned_costs;  // the edges' and priors'
  std::deque<StripeCost> stripe_costs;
  ceres::Problem problem(problem_options);
  ceres::HuberLoss loss(options.huber_scale);
  problem.AddParameterBlock(pose, 3);
  // Each edge whitened by the edge std at its block's optical depth (SensorNoise::EdgeSigmaPx).
  // kEitherEnd adds half the columns between the bevel's two ends at the initial pose.
  // An edge's column std: its noise, and for an either-end edge half the spread between
  // the two ends it may be.
  auto edge_sigma_of = [&](const EdgeFeature& e) -> std::pair<double, double> {
    const Block& b = pallet.front_blocks[e.block];
    if (e.sigma_px > 0.0) return {e.sigma_px, 0.0};
    const double sigma = noise.EdgeSigmaPx(camera.OpticalDepth(initial.TransformPoint({0.0, b.center_y_m})));
    if (e.kind != EdgeKind::kEitherEnd) return {sigma, 0.0};
    const auto u_out = camera.Project(initial.TransformPoint(EdgePoint_P(b, b.width_m, b.bevel_m, e.side, EdgeKind::kBevelOuter)));
    const auto u_flat = camera.Project(initial.TransformPoint(EdgePoint_P(b, b.width_m, b.bevel_m, e.side, EdgeKind::kFlatEnd)));
    return {sigma, u_out && u_flat ? 0.5 * std::abs(u_out->x() - u_flat->x()) : 0.0};
  };
  auto inv_edge_of = [&](const EdgeFeature& e) {
    const auto [sigma, half] = edge_sigma_of(e);
    return 1.0 / std::hypot(sigma, half);
  };
  // Each sample whitened by the row std at its own optical depth (SensorNoise::RowSigmaPx).
  std::vector<double> inv_row(samples.size());
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const auto p = camera.Triangulate({samples[i].u_px, samples[i].v_px});
    inv_row[i] = 1.0 / noise.RowSigmaPx(p ? camera.OpticalDepth(*p) : 0.0);
  }
  // The residual blocks in the order added (the order Problem::Evaluate reports them).
  std::vector<ceres::ResidualBlockId> stripe_ids, edge_ids, prior_ids;
  auto stripe_ray = [&](const RangeCamera& c, std::size_t i) {
    const StripeSample& s = samples[i];
    const auto [o, d] = c.ColumnRay(s.u_px);
    return StripeRay{s.v_px, o.x(), o.y(), d.x(), d.y(), inv_row[i]};
  };
  for (std::size_t i = 0; i < samples.size(); ++i) {
    stripe_costs.emplace_back(&cam, stripe_ray(camera, i));
    stripe_ids.push_back(problem.AddResidualBlock(&stripe_costs.back(), &loss, pose));
  }
  // A block's width is a parameter where it has an edge, a side's bevel where an edge
  // is read on the bevel (its outer end or the flat face's end); fitted with their
  // priors, or held at nominal.
  std::vector<bool> has_edge(n_blocks, false);
  std::vector<std::array<bool, 2>> has_bevel(n_blocks, {false, false});
  for (const EdgeFeature& e : edges) {
    has_edge[e.block] = true;
    if (e.kind != EdgeKind::kOuterCorner) has_bevel[e.block][e.side] = true;
  }
  const bool fit_widths = options.width_prior_sigma_m > 0.0;
  const bool fit_bevels = options.bevel_prior_sigma_m > 0.0;
  std::vector<double*> size_params;  // the fitted sizes, in the order of prior_ids
  std::vector<double> size_nominal, size_sigma;
  std::vector<int> size_column;  // PoseHypothesis::size_sensitivity's column of each
  auto add_size = [&](double* v, double nominal, double sigma, bool fit, int column) {
    problem.AddParameterBlock(v, 1);
    if (!fit) {
      problem.SetParameterBlockConstant(v);
      return;
    }
    problem.SetParameterLowerBound(v, 0, 0.0);
    owned_costs.push_back(std::make_unique<ceres::AutoDiffCostFunction<SizePrior, 1, 1>>(new SizePrior{nominal, 1.0 / sigma}));
    prior_ids.push_back(problem.AddResidualBlock(owned_costs.back().get(), nullptr, v));
    size_params.push_back(v);
    size_nominal.push_back(nominal);
    size_sigma.push_back(sigma);
    size_column.push_back(column);
  };
  for (int j = 0; j < n_blocks; ++j) {
    if (has_edge[j])
      add_size(&widths[j], pallet.front_blocks[j].width_m, options.width_prior_sigma_m, fit_widths,
               SizeWidthColumn(j));
    for (int side = 0; side < 2; ++side)
      if (has_edge[j])  // a bevel block for every edge's cost; constant unless read
        add_size(&bevels[j][side], pallet.front_blocks[j].bevel_m, options.bevel_prior_sigma_m,
                 fit_bevels && has_bevel[j][side], SizeBevelColumn(j, side));
  }
  auto edge_cost = [&](const CameraConst& cc, const EdgeFeature& e) {
    const Block& b = pallet.front_blocks[e.block];
    const auto [depth, inset] = EdgeOffsets(e.kind);
    return EdgeCost{cc, e.u_px, b.center_y_m, e.side == 0 ? -1.0 : 1.0, depth, inset, inv_edge_of(e)};
  };
  for (const EdgeFeature& e : edges) {
    owned_costs.push_back(
        std::make_unique<ceres::AutoDiffCostFunction<EdgeCost, 1, 3, 1, 1>>(new EdgeCost(edge_cost(cam, e))));
    edge_ids.push_back(problem.AddResidualBlock(owned_costs.back().get(), &loss, pose, &widths[e.block],
                                                &bevels[e.block][e.side]));
  }

  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = options.max_iterations;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  so.num_threads = 1;
  so.function_tolerance = 1e-10;
  so.parameter_tolerance = 1e-12;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  out.iterations = static_cast<int>(summary.iterations.size());
  out.X_VP = {pose[0], pose[1], WrapAngle(pose[2])};
  out.block_widths_m = widths;
  out.block_bevels_m = bevels;
  for (std::size_t k = 0; k < size_params.size(); ++k) {
    const double r = (*size_params[k] - size_nominal[k]) / size_sigma[k];
    out.log_size_prior -= 0.5 * r * r;
  }
  out.cost = summary.final_cost;
  out.samples_used = static_cast<int>(samples.size());
  out.edges_used = static_cast<int>(edges.size());
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const StripeSample& s = samples[i];
    const double r = (s.v_px - PredictedStripeRow(camera, pallet, out.X_VP, s.block, s.u_px)) * inv_row[i];
    out.chi2_samples += std::isfinite(r) ? r * r : 1e6;
  }
  for (const EdgeFeature& e : edges) {
    const Eigen::Vector2d p =
        out.X_VP.TransformPoint(EdgePoint_P(pallet.front_blocks[e.block], widths[e.block], bevels[e.block][e.side], e.side, e.kind));
    double u_pred = 0.0;
    cam.Project(p.x(), p.y(), &u_pred, static_cast<double*>(nullptr));
    const double r = (e.u_px - u_pred) * inv_edge_of(e);
    out.chi2_edges += r * r;
  }
  if (!summary.IsSolutionUsable() || !std::isfinite(summary.final_cost)) {
    out.status = FrontFitStatus::kNoConvergence;
    out.message = "the fit did not converge: " + summary.message;
    return out;
  }

  if (!options.uncertainty) {
    out.status = FrontFitStatus::kOk;
    out.message = "ok (pose only)";
    return out;
  }
  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  co.num_threads = 1;
  ceres::Covariance covariance(co);
  const std::vector<std::pair<const double*, const double*>> blocks{{pose, pose}};
  if (!covariance.Compute(blocks, &problem)) {
    out.status = FrontFitStatus::kUnobservable;
    out.message = "ceres::Covariance failed: the features do not determine the pose (" +
                  std::to_string(samples.size()) + " samples, " + std::to_string(edges.size()) + " edges)";
    return out;
  }
  double c[9];
  covariance.GetCovarianceBlock(pose, pose, c);
  out.covariance = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(c);
  out.covariance = 0.5 * (out.covariance + out.covariance.transpose()).eval();

  // d(pose estimate)/d(calibration), the measurement model's CalibrationSensitivity
  // for this fit. The features came from the true camera c + delta and are fitted with
  // the nominal c; to first order the error depends on delta only through the fit's
  // camera minus the true one, so S = -d(pose)/d(fit camera), and one Gauss-Newton
  // step of the fit's (Huber-weighted) normal equations gives
  // d(params)/d(fit camera) = -(J^T W J)^-1 J^T W dr/dc, with the residuals' dr/dc
  // by central differences at the solution.
  {
    std::vector<double*> blocks{pose};
    blocks.insert(blocks.end(), size_params.begin(), size_params.end());
    std::vector<ceres::ResidualBlockId> ids = stripe_ids;
    ids.insert(ids.end(), edge_ids.begin(), edge_ids.end());
    ids.insert(ids.end(), prior_ids.begin(), prior_ids.end());
    ceres::Problem::EvaluateOptions eo;
    eo.parameter_blocks = blocks;
    eo.residual_blocks = ids;
    eo.apply_loss_function = false;
    std::vector<double> r0;
    ceres::CRSMatrix crs;
    if (problem.Evaluate(eo, nullptr, &r0, nullptr, &crs)) {
      const int m = crs.num_rows, n = crs.num_cols;
      Eigen::MatrixXd J = Eigen::MatrixXd::Zero(m, n);
      for (int row = 0; row < m; ++row)
        for (int k = crs.rows[row]; k < crs.rows[row + 1]; ++k) J(row, crs.cols[k]) = crs.values[k];
      // IRLS weights of the Huber loss (the size priors have none).
      Eigen::VectorXd w = Eigen::VectorXd::Ones(m);
      const std::size_t robust = stripe_ids.size() + edge_ids.size();
      for (std::size_t i = 0; i < robust; ++i)
        if (std::abs(r0[i]) > options.huber_scale) w(static_cast<Eigen::Index>(i)) = options.huber_scale / std::abs(r0[i]);
      const Eigen::MatrixXd JtW = J.transpose() * w.asDiagonal();
      const Eigen::LDLT<Eigen::MatrixXd> normal(JtW * J);
      auto residuals = [&](const RangeCamera& c) {
        Eigen::VectorXd r = Eigen::VectorXd::Zero(m);
        const CameraConst cc(c);
        const double p[3] = {pose[0], pose[1], pose[2]};
        const double cos_t = std::cos(p[2]), sin_t = std::sin(p[2]);
        for (std::size_t i = 0; i < samples.size(); ++i)
          if (!stripe_ray(c, i).Residual(cc, p, cos_t, sin_t, &r(static_cast<Eigen::Index>(i)), nullptr))
            r(static_cast<Eigen::Index>(i)) = std::numeric_limits<double>::quiet_NaN();
        for (std::size_t k = 0; k < edges.size(); ++k)
          edge_cost(cc, edges[k])(p, &widths[edges[k].block], &bevels[edges[k].block][edges[k].side],
                                  &r(static_cast<Eigen::Index>(samples.size() + k)));
        return r;  // the size priors do not depend on the camera
      };
      const double eps[4] = {1e-5, 1e-6, 1e-3, 1e-6};
      bool finite = true;
      for (int k = 0; k < 4; ++k) {
        CameraParams plus = camera.params(), minus = camera.params();
        double* fp[4] = {&plus.baseline_m, &plus.tilt_rad, &plus.focal_px, &plus.mount_yaw_rad};
        double* fm[4] = {&minus.baseline_m, &minus.tilt_rad, &minus.focal_px, &minus.mount_yaw_rad};
        *fp[k] += eps[k];
        *fm[k] -= eps[k];
        const Eigen::VectorXd dr = (residuals(RangeCamera(plus)) - residuals(RangeCamera(minus))) / (2.0 * eps[k]);
        const Eigen::VectorXd dp = normal.solve(JtW * dr);
        finite = finite && dp.allFinite();
        out.calibration_sensitivity.col(k) = dp.head<3>();
      }
      out.has_calibration_sensitivity = finite;
      // The posture's common part: each edge row's whitened residual has variance 1, of
      // which (share sigma^2 + half^2) / (sigma^2 + half^2) stays from frame to frame;
      // its image in the parameters is N^-1 J_e^T W_e D W_e J_e N^-1.
      {
        const Eigen::Index first = static_cast<Eigen::Index>(samples.size());
        Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
        for (std::size_t k = 0; k < edges.size(); ++k) {
          const auto [sigma, half] = edge_sigma_of(edges[k]);
          const double share =
              (noise.edge_pose_share * sigma * sigma + half * half) / (sigma * sigma + half * half);
          const Eigen::Index row = first + static_cast<Eigen::Index>(k);
          const Eigen::VectorXd g = w(row) * J.row(row).transpose();
          A += share * g * g.transpose();
        }
        const Eigen::MatrixXd N_inv = normal.solve(Eigen::MatrixXd::Identity(n, n));
        const Eigen::Matrix3d B = (N_inv * A * N_inv).topLeftCorner<3, 3>();
        const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(0.5 * (B + B.transpose()));
        out.posture_covariance = es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).asDiagonal() * es.eigenvectors().transpose();
        out.posture_covariance = 0.5 * (out.posture_covariance + out.posture_covariance.transpose()).eval();
        out.has_posture_covariance = out.posture_covariance.allFinite();
        if (!out.has_posture_covariance) out.posture_covariance.setZero();
      }
      if (!finite) out.calibration_sensitivity.setZero();
      // Row errors shared by a block's samples (StripeSample::common_row_sigma_px,
      // common_tilt_sigma_px): an offset a and an end-to-end tilt t move sample i's
      // whitened residual by inv_row_i (a + t (u_i - u_mid) / span), the parameters by
      // N^-1 J^T W of that; their covariance, the same at every frame of a posture, is
      // added to the pose's and to the posture's.
      {
        Eigen::Matrix3d extra = Eigen::Matrix3d::Zero();
        for (int j = 0; j < n_blocks; ++j) {
          double u_lo = std::numeric_limits<double>::infinity(), u_hi = -u_lo, sa = 0.0, st = 0.0;
          for (const StripeSample& smp : samples)
            if (smp.block == j) {
              u_lo = std::min(u_lo, smp.u_px), u_hi = std::max(u_hi, smp.u_px);
              sa = std::max(sa, smp.common_row_sigma_px), st = std::max(st, smp.common_tilt_sigma_px);
            }
          if (!(sa > 0.0 || st > 0.0)) continue;
          const double mid = 0.5 * (u_lo + u_hi), span = std::max(1.0, u_hi - u_lo);
          Eigen::VectorXd ga = Eigen::VectorXd::Zero(n), gt = Eigen::VectorXd::Zero(n);
          for (std::size_t i = 0; i < samples.size(); ++i) {
            if (samples[i].block != j) continue;
            const Eigen::Index row = static_cast<Eigen::Index>(i);
            const Eigen::VectorXd g = w(row) * inv_row[i] * J.row(row).transpose();
            ga += g;
            gt += ((samples[i].u_px - mid) / span) * g;
          }
          const Eigen::VectorXd da = normal.solve(ga), dt = normal.solve(gt);
          extra += sa * sa * da.head<3>() * da.head<3>().transpose() + st * st * dt.head<3>() * dt.head<3>().transpose();
        }
        if (extra.allFinite()) {
          out.covariance += 0.5 * (extra + extra.transpose());
          out.posture_covariance += 0.5 * (extra + extra.transpose());
        }
      }
      // d(pose)/d(true size): features drawn with a size off nominal by delta are the
      // fit's residuals moved by -J_s delta on the data rows (the priors stay at
      // nominal), so d(params)/d(delta) = (J^T W J)^-1 J^T W [J_s; 0].
      if (!size_params.empty()) {
        bool size_finite = true;
        const Eigen::Index data_rows = static_cast<Eigen::Index>(robust);
        for (std::size_t k = 0; k < size_params.size(); ++k) {
          Eigen::VectorXd js = J.col(3 + static_cast<Eigen::Index>(k));
          js.tail(m - data_rows).setZero();
          const Eigen::VectorXd dp = normal.solve(JtW * js);
          size_finite = size_finite && dp.allFinite();
          out.size_sensitivity.col(size_column[k]) = dp.head<3>();
        }
        out.has_size_sensitivity = size_finite;
        if (!size_finite) out.size_sensitivity.setZero();
      }
    }
  }
  out.status = FrontFitStatus::kOk;
  out.message = "ok";
  return out;
}

}  // namespace palletdock::perception
