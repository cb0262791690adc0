#include "palletdock/model/measurement_model.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <cmath>

#include "palletdock/model/gaussian.h"

namespace palletdock {

void SensorNoise::Validate(const std::string& name) const {
  const std::pair<const char*, double> fields[] = {{"row_sigma_px", row_sigma_px},
                                                    {"edge_sigma_px", edge_sigma_px},
                                                    {"row_sigma_per_m_px", row_sigma_per_m_px},
                                                    {"edge_sigma_depth_exponent", edge_sigma_depth_exponent},
                                                    {"baseline_sigma_m", baseline_sigma_m},
                                                    {"tilt_sigma_deg", tilt_sigma_rad},
                                                    {"focal_sigma_px", focal_sigma_px},
                                                    {"yaw_sigma_deg", yaw_sigma_rad}};
  for (const auto& [field, v] : fields)
    if (!std::isfinite(v) || v < 0.0)
      throw ValidationError(name + "." + field, "must be finite and >= 0 (" + std::to_string(v) + ")");
  if (row_sigma_px <= 0.0) throw ValidationError(name + ".row_sigma_px", "must be > 0");
  if (edge_sigma_px <= 0.0) throw ValidationError(name + ".edge_sigma_px", "must be > 0");
  if (!(std::isfinite(edge_pose_share) && edge_pose_share >= 0.0 && edge_pose_share < 1.0))
    throw ValidationError(name + ".edge_pose_share", "must be in [0, 1) (" + std::to_string(edge_pose_share) + ")");
  if (!(std::isfinite(edge_sigma_ref_depth_m) && edge_sigma_ref_depth_m > 0.0))
    throw ValidationError(name + ".edge_sigma_ref_depth_m",
                          "must be finite and > 0 (" + std::to_string(edge_sigma_ref_depth_m) + ")");
}

double SensorNoise::RowSigmaPx(double optical_depth_m) const {
  const double g = row_sigma_per_m_px * optical_depth_m;
  return std::sqrt(row_sigma_px * row_sigma_px + g * g);
}

double SensorNoise::EdgeSigmaPx(double optical_depth_m) const {
  if (edge_sigma_depth_exponent == 0.0) return edge_sigma_px;
  return edge_sigma_px * std::pow(std::max(optical_depth_m, 1e-3) / edge_sigma_ref_depth_m, edge_sigma_depth_exponent);
}

int FrameView::Samples() const {
  int n = 0;
  for (const auto& b : blocks) n += static_cast<int>(b.columns.size());
  return n;
}

double FrameView::RealSamples() const {
  double n = 0;
  for (const auto& b : blocks) n += b.column_weight * static_cast<double>(b.columns.size());
  return n;
}

Eigen::Matrix3d MeasurementPrediction::Covariance(int frames) const {
  return (random - per_posture) / static_cast<double>(frames < 1 ? 1 : frames) + per_posture + systematic;
}

std::optional<double> IntersectLines(const Eigen::Vector2d& o, const Eigen::Vector2d& d, const Eigen::Vector2d& a,
                                     const Eigen::Vector2d& e) {
  // o + t d = a + s e  ->  [d, -e] [t; s] = a - o
  const double det = -d.x() * e.y() + d.y() * e.x();
  if (std::abs(det) < 1e-12) return std::nullopt;
  const Eigen::Vector2d r = a - o;
  return (d.x() * r.y() - d.y() * r.x()) / det;
}

MeasurementModel::MeasurementModel(const CameraParams& camera, const PalletDescription& pallet,
                                   const SensorNoise& noise)
    : camera_(camera), pallet_(pallet), noise_(noise) {
  pallet_.Validate();
  noise_.Validate();
}

namespace {
struct FaceLine {
  Eigen::Vector2d a;  // right end of the flat face, vehicle frame
  Eigen::Vector2d e;  // unit direction along the face, to the left
  Eigen::Vector2d n;  // unit outward normal (towards the approaching vehicle)
  double length;
};

FaceLine Face(const Block& b, const Pose2& X_VP) {
  const double fw = b.FlatHalfWidth();
  return {X_VP.TransformPoint({0.0, b.center_y_m - fw}), X_VP.RotateVector({0.0, 1.0}),
          X_VP.RotateVector({-1.0, 0.0}), 2.0 * fw};
}

std::string Name(int i) { return "block " + std::to_string(i); }
}  // namespace

FrameView MeasurementModel::View(const Pose2& X_VP, int max_columns_per_block) const {
  FrameView view;
  const auto& cp = camera_.params();
  const Eigen::Vector2d mount(cp.mount_x_m, cp.mount_y_m);
  for (int i = 0; i < static_cast<int>(pallet_.front_blocks.size()); ++i) {
    const Block& b = pallet_.front_blocks[i];
    const FaceLine face = Face(b, X_VP);
    auto fail = [&](const std::string& why) {
      if (view.reason.empty()) view.reason = Name(i) + ": " + why;
    };
    if ((mount - face.a).dot(face.n) <= 0.0) {
      fail("its front face turns away from the camera");
      continue;
    }
    BlockView bv;
    bv.block = i;
    bool edges_ok = true;
    const double ys[2] = {b.center_y_m - 0.5 * b.width_m, b.center_y_m + 0.5 * b.width_m};
    for (int k = 0; k < 2; ++k) {
      bv.edge_V[k] = X_VP.TransformPoint({0.0, ys[k]});
      const auto uv = camera_.Project(bv.edge_V[k]);
      if (!uv || !camera_.InImage(*uv)) {
        edges_ok = false;
        break;
      }
      bv.edge_uv[k] = *uv;
    }
    if (!edges_ok) {
      fail("an edge is outside the image");
      continue;
    }
    const auto ua = camera_.Project(face.a);
    const auto ub = camera_.Project(face.a + face.length * face.e);
    if (!ua || !ub) {
      fail("behind the camera");
      continue;
    }
    const double lo = std::ceil(std::min(ua->x(), ub->x()));
    const double hi = std::floor(std::max(ua->x(), ub->x()));
    const double span = hi - lo + 1.0;
    double stride = 1.0;
    if (max_columns_per_block > 0 && span > max_columns_per_block) {
      stride = span / max_columns_per_block;
      bv.column_weight = stride;
    }
    for (double k = 0.0; lo + std::floor(k * stride + 0.5 * (stride - 1.0)) <= hi; k += 1.0) {
      const double u = lo + std::floor(k * stride + 0.5 * (stride - 1.0));
      const auto [o, d] = camera_.ColumnRay(u);
      const auto s = IntersectLines(o, d, face.a, face.e);
      if (!s || *s < 0.0 || *s > face.length) continue;
      const Eigen::Vector2d p = face.a + *s * face.e;
      const auto uv = camera_.Project(p);
      if (!uv || !camera_.InImage(*uv)) continue;
      bv.columns.push_back(u);
      bv.points_V.push_back(p);
      bv.rows.push_back(uv->y());
    }
    if (bv.columns.size() < 3) {
      fail("only " + std::to_string(bv.columns.size()) + " laser samples on its face");
      continue;
    }
    view.blocks.push_back(std::move(bv));
  }
  view.all_blocks_visible = view.blocks.size() == pallet_.front_blocks.size();
  return view;
}

bool MeasurementModel::Features(const RangeCamera& camera, const FrameView& view, const Pose2& X_VP,
                                Eigen::VectorXd* z) const {
  const int n = view.Samples() + 2 * static_cast<int>(view.blocks.size());
  z->resize(n);
  int k = 0;
  for (const BlockView& bv : view.blocks) {
    const Block& b = pallet_.front_blocks[bv.block];
    const FaceLine face = Face(b, X_VP);
    for (double u : bv.columns) {
      const auto [o, d] = camera.ColumnRay(u);
      const auto s = IntersectLines(o, d, face.a, face.e);
      if (!s) return false;
      const auto uv = camera.Project(face.a + *s * face.e);
      if (!uv) return false;
      (*z)(k++) = uv->y();
    }
  }
  for (const BlockView& bv : view.blocks) {
    const Block& b = pallet_.front_blocks[bv.block];
    const double ys[2] = {b.center_y_m - 0.5 * b.width_m, b.center_y_m + 0.5 * b.width_m};
    for (double y : ys) {
      const auto uv = camera.Project(X_VP.TransformPoint({0.0, y}));
      if (!uv) return false;
      (*z)(k++) = uv->x();
    }
  }
  return true;
}

Eigen::MatrixXd MeasurementModel::FeatureJacobian(const FrameView& view, const Pose2& X_VP) const {
  const double step[3] = {1e-6, 1e-6, 1e-7};
  Eigen::VectorXd zp, zm;
  Eigen::MatrixXd j;
  for (int c = 0; c < 3; ++c) {
    Eigen::Vector3d xp = X_VP.Vector(), xm = X_VP.Vector();
    xp(c) += step[c];
    xm(c) -= step[c];
    const bool ok = Features(camera_, view, Pose2::FromVector(xp), &zp) &&
                    Features(camera_, view, Pose2::FromVector(xm), &zm);
    if (!ok) return {};
    if (c == 0) j.resize(zp.size(), 3);
    j.col(c) = (zp - zm) / (2.0 * step[c]);
  }
  return j;
}

Eigen::VectorXd MeasurementModel::FeatureSigmas(const FrameView& view) const {
  // Effective sigmas: a thinned column standing for w columns carries w times the
  // information, i.e. sigma / sqrt(w).
  Eigen::VectorXd s(view.Samples() + 2 * static_cast<int>(view.blocks.size()));
  int k = 0;
  for (const BlockView& bv : view.blocks)
    for (std::size_t j = 0; j < bv.columns.size(); ++j)
      s(k++) = noise_.RowSigmaPx(camera_.OpticalDepth(bv.points_V[j])) / std::sqrt(bv.column_weight);
  for (const BlockView& bv : view.blocks)
    for (int e = 0; e < 2; ++e) s(k++) = noise_.EdgeSigmaPx(camera_.OpticalDepth(bv.edge_V[e]));
  return s;
}

MeasurementPrediction MeasurementModel::CramerRaoBound(const Pose2& X_VP) const {
  MeasurementPrediction out;
  const FrameView view = View(X_VP);
  out.blocks_visible = static_cast<int>(view.blocks.size());
  out.samples = view.Samples();
  out.reason = view.reason;
  if (view.blocks.empty()) return out;
  const Eigen::MatrixXd j = FeatureJacobian(view, X_VP);
  if (j.size() == 0) {
    out.reason = "a feature left the view under a small perturbation";
    return out;
  }
  const Eigen::VectorXd w = FeatureSigmas(view).array().square().inverse();
  const Eigen::Matrix3d fisher = j.transpose() * w.asDiagonal() * j;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(fisher);
  if (!(es.eigenvalues()(0) > 1e-12 * es.eigenvalues()(2))) {
    out.reason = "the Fisher information is singular";
    return out;
  }
  out.random = fisher.inverse();
  out.random = 0.5 * (out.random + out.random.transpose());
  out.valid = true;
  return out;
}

Eigen::Matrix<double, 3, 4> MeasurementModel::CalibrationSensitivity(const Pose2& X_VP,
                                                                    int max_columns_per_block) const {
  return CalibrationSensitivity(View(X_VP, max_columns_per_block), X_VP);
}

Eigen::Matrix<double, 3, 4> MeasurementModel::CalibrationSensitivity(const FrameView& view, const Pose2& X_VP) const {
  Eigen::Matrix<double, 3, 4> sens = Eigen::Matrix<double, 3, 4>::Zero();
  if (view.blocks.empty()) return sens;
  const Eigen::MatrixXd j = FeatureJacobian(view, X_VP);
  if (j.size() == 0) return sens;
  const Eigen::VectorXd w = FeatureSigmas(view).array().square().inverse();
  const Eigen::Matrix3d fisher = j.transpose() * w.asDiagonal() * j;
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(fisher);
  const double eps[4] = {1e-5, 1e-6, 1e-3, 1e-6};
  for (int k = 0; k < 4; ++k) {
    CameraParams plus = camera_.params(), minus = camera_.params();
    double* fp[4] = {&plus.baseline_m, &plus.tilt_rad, &plus.focal_px, &plus.mount_yaw_rad};
    double* fm[4] = {&minus.baseline_m, &minus.tilt_rad, &minus.focal_px, &minus.mount_yaw_rad};
    *fp[k] += eps[k];
    *fm[k] -= eps[k];
    Eigen::VectorXd zp, zm;
    if (!Features(RangeCamera(plus), view, X_VP, &zp) || !Features(RangeCamera(minus), view, X_VP, &zm)) continue;
    const Eigen::VectorXd dz = (zp - zm) / (2.0 * eps[k]);
    sens.col(k) = ldlt.solve(j.transpose() * w.asDiagonal() * dz);
  }
  return sens;
}

MeasurementPrediction MeasurementModel::Predict(const Pose2& X_VP, int max_columns_per_block) const {
  MeasurementPrediction out;
  const FrameView view = View(X_VP, max_columns_per_block);
  out.blocks_visible = static_cast<int>(view.blocks.size());
  out.samples = static_cast<int>(std::lround(view.RealSamples()));
  out.reason = view.reason;
  if (view.blocks.empty()) return out;

  Eigen::Matrix3d info_P = Eigen::Matrix3d::Zero();  // pallet-local perturbation coordinates
  // The per-posture part of the edges' noise, weighted as the fit weighs it:
  // Cov = info^-1 (sum J^T W R_posture W J) info^-1, W R_posture W = share / var_y on y.
  Eigen::Matrix3d posture_P = Eigen::Matrix3d::Zero();
  for (const BlockView& bv : view.blocks) {
    const Block& b = pallet_.front_blocks[bv.block];
    const FaceLine face = Face(b, X_VP);
    const Eigen::Vector2d centre = X_VP.TransformPoint({0.0, b.center_y_m});
    // Eqs. 9-11: weighted line fit over the block's samples. Each sample's error is
    // along its column ray; only its component along the face normal moves the fit.
    Eigen::Matrix2d info_da = Eigen::Matrix2d::Zero();  // (depth, orientation)
    for (std::size_t j = 0; j < bv.columns.size(); ++j) {
      const Eigen::Matrix2d r = camera_.PointCovariance({bv.columns[j], bv.rows[j]}, 0.0,
                                                        noise_.RowSigmaPx(camera_.OpticalDepth(bv.points_V[j])));
      const double var_n = face.n.dot(r * face.n);
      const double t = face.e.dot(bv.points_V[j] - centre);
      const Eigen::Vector2d g(1.0, -t);  // normal displacement = d - alpha t
      info_da += bv.column_weight * g * g.transpose() / var_n;
    }
    // Eq. 12: the midpoint's cross-range from the two edges: an edge column error du
    // moves the ray's hit along the face by ds = (ds/du) du.
    double var_y = 0.0;
    for (int k = 0; k < 2; ++k) {
      const double u = bv.edge_uv[k].x();
      const auto [o1, d1] = camera_.ColumnRay(u - 0.5);
      const auto [o2, d2] = camera_.ColumnRay(u + 0.5);
      const auto s1 = IntersectLines(o1, d1, face.a, face.e);
      const auto s2 = IntersectLines(o2, d2, face.a, face.e);
      const double ds_du = (s1 && s2) ? (*s2 - *s1) : 0.0;
      const double se = noise_.EdgeSigmaPx(camera_.OpticalDepth(bv.edge_V[k]));
      var_y += 0.25 * ds_du * ds_du * se * se;
    }
    Eigen::Matrix3d info_B = Eigen::Matrix3d::Zero();
    info_B(0, 0) = info_da(0, 0);
    info_B(0, 2) = info_B(2, 0) = info_da(0, 1);
    info_B(2, 2) = info_da(1, 1);
    info_B(1, 1) = 1.0 / var_y;
    // Eqs. 14-15: to the pallet origin, delta_P = J delta_B, J = [[1,0,w],[0,1,0],[0,0,1]].
    Eigen::Matrix3d j_inv = Eigen::Matrix3d::Identity();
    j_inv(0, 2) = -b.center_y_m;
    info_P += j_inv.transpose() * info_B * j_inv;  // eq. 16
    Eigen::Matrix3d posture_B = Eigen::Matrix3d::Zero();
    posture_B(1, 1) = noise_.edge_pose_share / var_y;
    posture_P += j_inv.transpose() * posture_B * j_inv;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(info_P);
  if (!(es.eigenvalues()(0) > 1e-12 * es.eigenvalues()(2))) {
    out.reason = "the blocks in view do not determine the pose";
    return out;
  }
  Eigen::Matrix3d a = Eigen::Matrix3d::Identity();
  a.topLeftCorner<2, 2>() = Rotation2(X_VP.theta);
  const Eigen::Matrix3d cov_P = info_P.inverse();
  out.random = a * cov_P * a.transpose();
  out.random = 0.5 * (out.random + out.random.transpose());
  out.per_posture = a * cov_P * posture_P * cov_P * a.transpose();
  out.per_posture = 0.5 * (out.per_posture + out.per_posture.transpose());
  if (noise_.calibration_error) {
    const Eigen::Matrix<double, 3, 4> s = CalibrationSensitivity(view, X_VP);
    const Eigen::Vector4d var(noise_.baseline_sigma_m * noise_.baseline_sigma_m,
                              noise_.tilt_sigma_rad * noise_.tilt_sigma_rad,
                              noise_.focal_sigma_px * noise_.focal_sigma_px,
                              noise_.yaw_sigma_rad * noise_.yaw_sigma_rad);
    out.systematic = s * var.asDiagonal() * s.transpose();
    out.systematic = 0.5 * (out.systematic + out.systematic.transpose());
  }
  out.valid = true;
  return out;
}

}  // namespace palletdock
