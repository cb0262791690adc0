#include <cmath>
#include <opencv2/imgproc.hpp>

#include <Eigen/Eigenvalues>

#include "palletdock/mission/mission.h"

namespace palletdock::mission {

namespace {
struct View {
  double x0, y0, scale;  // world metres -> pixels: u = (y0 - y) * scale, v = (x0 - x) * scale (x up)
  cv::Point P(double x, double y) const {
    return {static_cast<int>(std::lround((y0 - y) * scale)), static_cast<int>(std::lround((x0 - x) * scale))};
  }
};

void DrawPose(cv::Mat& img, const View& v, const Pose2& X, const cv::Scalar& c, double len = 0.25) {
  const Eigen::Vector2d tip = X.TransformPoint({len, 0.0});
  cv::arrowedLine(img, v.P(X.x, X.y), v.P(tip.x(), tip.y()), c, 2, cv::LINE_AA, 0, 0.3);
}
}  // namespace

cv::Mat DrawTopView(const Scenario& sc, const MissionResult& r) {
  // World frame W = the vehicle's start frame; the pallet at r.X_WP.
  const double xmin = -0.8, xmax = r.X_WP.x + sc.pallet.length_m + 0.3;
  const double half_w = 1.6;
  const double scale = 900.0 / (xmax - xmin);
  const View v{xmax, half_w, scale};
  cv::Mat img(static_cast<int>((xmax - xmin) * scale), static_cast<int>(2 * half_w * scale), CV_8UC3,
              cv::Scalar(250, 250, 250));
  // Grid every 0.5 m.
  for (double x = std::ceil(xmin * 2) / 2; x <= xmax; x += 0.5)
    cv::line(img, v.P(x, half_w), v.P(x, -half_w), cv::Scalar(225, 225, 225), 1);
  for (double y = -1.5; y <= 1.5; y += 0.5) cv::line(img, v.P(xmin, y), v.P(xmax, y), cv::Scalar(225, 225, 225), 1);
  // Pallet: outline and blocks.
  auto poly = [&](const std::vector<Eigen::Vector2d>& pts_P, const cv::Scalar& c, bool fill) {
    std::vector<cv::Point> q;
    for (const auto& p : pts_P) {
      const Eigen::Vector2d w = r.X_WP.TransformPoint(p);
      q.push_back(v.P(w.x(), w.y()));
    }
    if (fill) cv::fillConvexPoly(img, q, c, cv::LINE_AA);
    else cv::polylines(img, q, true, c, 1, cv::LINE_AA);
  };
  const double L = sc.pallet.length_m, W = sc.pallet.width_m;
  poly({{0, -W / 2}, {L, -W / 2}, {L, W / 2}, {0, W / 2}}, cv::Scalar(120, 150, 180), false);
  for (double row : sc.pallet.row_x_m)
    for (const Block& b : sc.pallet.front_blocks)
      poly({{row, b.center_y_m - b.width_m / 2}, {row + sc.pallet.block_depth_m, b.center_y_m - b.width_m / 2},
            {row + sc.pallet.block_depth_m, b.center_y_m + b.width_m / 2}, {row, b.center_y_m + b.width_m / 2}},
           cv::Scalar(60, 100, 150), true);
  // The pallet's axis and the docking point.
  const Eigen::Vector2d axis_far = r.X_WP.TransformPoint({-4.5, 0.0});
  const Eigen::Vector2d origin = r.X_WP.Translation();
  cv::line(img, v.P(axis_far.x(), axis_far.y()), v.P(origin.x(), origin.y()), cv::Scalar(180, 180, 180), 1, cv::LINE_AA);
  const Pose2 X_WD = Compose(r.X_WP, Pose2{-sc.docking_distance_m, 0.0, 0.0});
  cv::circle(img, v.P(X_WD.x, X_WD.y), 5, cv::Scalar(0, 140, 0), 2, cv::LINE_AA);
  // Paths driven (true), then each stop: true pose, estimated pose, 3-sigma ellipse.
  for (const StepRecord& s : r.steps)
    for (std::size_t i = 1; i < s.drive.driven.size(); ++i) {
      const Pose2& a = s.drive.driven[i - 1].X_WV;
      const Pose2& b = s.drive.driven[i].X_WV;
      cv::line(img, v.P(a.x, a.y), v.P(b.x, b.y), cv::Scalar(200, 80, 40), 2, cv::LINE_AA);
    }
  for (const StepRecord& s : r.steps) {
    if (s.frames == 0 || s.belief.mixture.components.empty()) continue;
    DrawPose(img, v, s.true_X_WV, cv::Scalar(30, 30, 30));
    // The estimate says where the vehicle is relative to the pallet; drawn in W
    // through the true pallet: X_WV_est = X_WP * inverse(X_VP_est).
    const Gaussian3 g = s.belief.mixture.components[s.belief.mixture.MostLikely()].gaussian;
    const Pose2 X_WV_est = Compose(r.X_WP, Inverse(Pose2::FromVector(g.mean)));
    DrawPose(img, v, X_WV_est, cv::Scalar(0, 0, 220));
    // Position covariance of the vehicle in W (first order: rotate the pallet-frame
    // covariance of the vehicle position, amplified x10 for visibility).
    const Eigen::Matrix2d R = Rotation2(X_WV_est.theta);
    const Eigen::Matrix2d cov = R * g.covariance.topLeftCorner<2, 2>() * R.transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(cov);
    const double ang = std::atan2(es.eigenvectors()(1, 1), es.eigenvectors()(0, 1));
    const double a = 3.0 * std::sqrt(std::max(es.eigenvalues()(1), 0.0)) * 10.0;
    const double b = 3.0 * std::sqrt(std::max(es.eigenvalues()(0), 0.0)) * 10.0;
    cv::ellipse(img, v.P(X_WV_est.x, X_WV_est.y), cv::Size(std::max(1, int(a * scale)), std::max(1, int(b * scale))),
                -(ang * 180.0 / M_PI) - 90.0, 0, 360, cv::Scalar(0, 0, 220), 1, cv::LINE_AA);
  }
  const std::string verdict = std::string(r.Success() ? "DOCKED" : "FAILED") + " (" + ToString(r.outcome) + ")";
  cv::putText(img, verdict, {10, 25}, cv::FONT_HERSHEY_SIMPLEX, 0.7, r.Success() ? cv::Scalar(0, 130, 0) : cv::Scalar(0, 0, 200), 2);
  char buf[160];
  std::snprintf(buf, sizeof buf, "final error: x %+.1f mm  y %+.1f mm  yaw %+.2f deg", 1e3 * r.final_error.x(),
                1e3 * r.final_error.y(), r.final_error.z() * 180.0 / M_PI);
  cv::putText(img, buf, {10, 50}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(40, 40, 40), 1);
  std::snprintf(buf, sizeof buf, "%d stops, %d back-ups, %.1f s, %.2f m driven", r.stops, r.backups, r.time_s, r.path_m);
  cv::putText(img, buf, {10, 72}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(40, 40, 40), 1);
  cv::putText(img, "black: true pose  red: estimate, 3-sigma x10  blue: path  green: docking point",
              {10, img.rows - 12}, cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(60, 60, 60), 1);
  return img;
}

}  // namespace palletdock::mission
