#include "palletdock/sim/renderer.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>
#include <random>

namespace palletdock::sim {

namespace {

constexpr std::size_t kNoiseTableSize = std::size_t{1} << 20;
constexpr double kLaserCrosstalkGreen = 0.06;  // red laser leaking into the green pixels
constexpr double kLaserCrosstalkBlue = 0.03;
constexpr double kMaxRayDistanceM = 30.0;
constexpr double kNearClipM = 0.05;

// The ambient light's direction (towards the light), pallet frame: from above, in
// front and to the left, so the front faces, the two bevels and the sides differ.
const Eigen::Vector3d kLight = Eigen::Vector3d(-0.6, 0.45, 0.65).normalized();

std::uint8_t Saturate(double v) { return static_cast<std::uint8_t>(std::clamp(std::lround(v), 0L, 255L)); }

// Maps scene points (pallet frame, z up from the floor) to camera coordinates of the
// true camera: X right, Y down, Z along the optical axis (camera.h's geometry in 3-D).
class CameraMap {
 public:
  CameraMap(const CameraParams& c, const Pose2& X_VP) : c_(c) {
    X_UP_ = Compose(Inverse(c.X_VU()), X_VP);
    cos_phi_ = std::cos(c.tilt_rad);
    sin_phi_ = std::sin(c.tilt_rad);
    const Eigen::Vector2d centre_P = Inverse(X_UP_).TransformPoint({0.0, 0.0});
    centre_P_ = {centre_P.x(), centre_P.y(), c.laser_height_m + c.baseline_m};
  }
  Eigen::Vector3d ToCamera(const Eigen::Vector3d& p_P) const {
    const Eigen::Vector2d p_U = X_UP_.TransformPoint(p_P.head<2>());
    const double a = c_.baseline_m - (p_P.z() - c_.laser_height_m);  // pinhole height above the point
    return {-p_U.y(), a * cos_phi_ - p_U.x() * sin_phi_, p_U.x() * cos_phi_ + a * sin_phi_};
  }
  cv::Point2d Pixel(const Eigen::Vector3d& p_C) const {
    return {c_.cx_px + c_.focal_px * p_C.x() / p_C.z(), c_.cy_px + c_.focal_px * p_C.y() / p_C.z()};
  }
  const Eigen::Vector3d& centre_P() const { return centre_P_; }

 private:
  CameraParams c_;
  Pose2 X_UP_;
  double cos_phi_{1.0}, sin_phi_{0.0};
  Eigen::Vector3d centre_P_;
};

cv::Scalar Shade(const Eigen::Vector3d& albedo_bgr, double shadow, const Eigen::Vector3d& normal_P, double ambient) {
  const double light = shadow * (0.3 + 0.7 * std::max(0.0, normal_P.dot(kLight)));
  const double g = 2.0 * 255.0 * ambient * light;
  return {g * albedo_bgr.x(), g * albedo_bgr.y(), g * albedo_bgr.z()};
}

// The convex polygon `poly` (image coordinates) with every edge line moved inwards by
// 0.5 (|n_u| + |n_v|), n its unit normal; empty when nothing is left.
std::vector<Eigen::Vector2d> ShrinkForPixelCentres(const std::vector<Eigen::Vector2d>& poly) {
  const std::size_t n = poly.size();
  double area2 = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d& a = poly[i];
    const Eigen::Vector2d& b = poly[(i + 1) % n];
    area2 += a.x() * b.y() - a.y() * b.x();
  }
  if (std::abs(area2) < 1e-12) return {};
  const double orient = area2 > 0.0 ? 1.0 : -1.0;
  // Edge i from poly[i] to poly[i+1]: inward unit normal and the moved line (point, direction).
  std::vector<Eigen::Vector2d> point, dir, normal;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d d = poly[(i + 1) % n] - poly[i];
    const double len = d.norm();
    if (len < 1e-9) continue;
    const Eigen::Vector2d e = d / len;
    const Eigen::Vector2d in = orient * Eigen::Vector2d(-e.y(), e.x());
    const double offset = 0.5 * (std::abs(in.x()) + std::abs(in.y()));
    point.push_back(poly[i] + offset * in);
    dir.push_back(e);
    normal.push_back(in);
  }
  const std::size_t m = point.size();
  if (m < 3) return {};
  std::vector<Eigen::Vector2d> out;
  out.reserve(m);
  for (std::size_t i = 0; i < m; ++i) {
    const std::size_t j = (i + 1) % m;  // vertex between moved edges i and j
    const double cross = dir[i].x() * dir[j].y() - dir[i].y() * dir[j].x();
    if (std::abs(cross) < 1e-9) {
      out.push_back(point[j]);
      continue;
    }
    const Eigen::Vector2d r = point[j] - point[i];
    const double t = (r.x() * dir[j].y() - r.y() * dir[j].x()) / cross;
    out.push_back(point[i] + t * dir[i]);
  }
  // Shrunk past nothing: a moved edge runs the wrong way, or a vertex is outside an edge.
  for (std::size_t i = 0; i < m; ++i) {
    const Eigen::Vector2d d = out[i] - out[(i + m - 1) % m];  // the shrunk edge i
    if (d.dot(dir[i]) < 0.0) return {};
    for (std::size_t k = 0; k < m; ++k)
      if ((out[k] - point[i]).dot(normal[i]) < -1e-6) return {};
  }
  return out;
}

// Fills a planar polygon given in the pallet frame, after clipping it to the near plane.
void FillPolygon(const CameraMap& cam, const std::vector<Eigen::Vector3d>& corners_P, const cv::Scalar& colour,
                 cv::Mat* image) {
  constexpr int kShift = 4;
  std::vector<Eigen::Vector3d> in;
  in.reserve(corners_P.size());
  for (const Eigen::Vector3d& p : corners_P) in.push_back(cam.ToCamera(p));
  std::vector<Eigen::Vector3d> out;
  for (std::size_t i = 0; i < in.size(); ++i) {  // Sutherland-Hodgman against Z >= near
    const Eigen::Vector3d& a = in[i];
    const Eigen::Vector3d& b = in[(i + 1) % in.size()];
    const bool a_in = a.z() >= kNearClipM, b_in = b.z() >= kNearClipM;
    if (a_in) out.push_back(a);
    if (a_in != b_in) out.push_back(a + (kNearClipM - a.z()) / (b.z() - a.z()) * (b - a));
  }
  if (out.size() < 3) return;
  std::vector<Eigen::Vector2d> px;
  px.reserve(out.size());
  for (const Eigen::Vector3d& p : out) {
    const cv::Point2d q = cam.Pixel(p);
    px.emplace_back(q.x, q.y);
  }
  // cv::fillConvexPoly fills every pixel whose centre lies within half a pixel of the
  // polygon (a 10 px wide face covers 11 px), so a face shared with a later-drawn one
  // moved half a pixel into it. Fill the polygon shrunk by that half pixel (each edge
  // line moved inwards by 0.5 (|n_u| + |n_v|), the square's support), so the pixels
  // filled are those whose centre lies inside the polygon.
  px = ShrinkForPixelCentres(px);
  if (px.size() < 3) return;
  std::vector<cv::Point> pts;
  pts.reserve(px.size());
  for (const Eigen::Vector2d& q : px)
    pts.emplace_back(static_cast<int>(std::lround(q.x() * (1 << kShift))), static_cast<int>(std::lround(q.y() * (1 << kShift))));
  cv::fillConvexPoly(*image, pts.data(), static_cast<int>(pts.size()), colour, cv::LINE_8, kShift);
}

bool FacesCamera(const CameraMap& cam, const Eigen::Vector3d& point_P, const Eigen::Vector3d& normal_P) {
  return normal_P.dot(cam.centre_P() - point_P) > 0.0;
}

void DrawPrism(const CameraMap& cam, const Prism& p, double ambient, cv::Mat* image) {
  const std::size_t n = p.outline_P.size();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d& a = p.outline_P[i];
    const Eigen::Vector2d& b = p.outline_P[(i + 1) % n];
    const Eigen::Vector2d e = b - a;
    const Eigen::Vector3d normal = Eigen::Vector3d(e.y(), -e.x(), 0.0).normalized();
    const Eigen::Vector3d mid(0.5 * (a.x() + b.x()), 0.5 * (a.y() + b.y()), 0.5 * (p.z_min_m + p.z_max_m));
    if (!FacesCamera(cam, mid, normal)) continue;
    FillPolygon(cam,
                {{a.x(), a.y(), p.z_min_m}, {b.x(), b.y(), p.z_min_m}, {b.x(), b.y(), p.z_max_m}, {a.x(), a.y(), p.z_max_m}},
                Shade(p.albedo_bgr, p.shadow, normal, ambient), image);
  }
  if (p.draw_top && cam.centre_P().z() > p.z_max_m) {
    std::vector<Eigen::Vector3d> top;
    for (const Eigen::Vector2d& v : p.outline_P) top.emplace_back(v.x(), v.y(), p.z_max_m);
    FillPolygon(cam, top, Shade(p.albedo_bgr, p.shadow, Eigen::Vector3d::UnitZ(), ambient), image);
  }
}

double Distance(const CameraMap& cam, const Eigen::Vector3d& p_P) { return (p_P - cam.centre_P()).norm(); }

// 1-D Gaussian smoothing weights of std `sigma` scaled to unit sum of squares, so
// white unit-variance noise smoothed by them keeps unit variance.
std::vector<float> UnitPowerKernel(double sigma) {
  const int r = static_cast<int>(std::ceil(3.0 * sigma));
  std::vector<float> w(static_cast<std::size_t>(2 * r + 1));
  double ss = 0.0;
  for (int i = -r; i <= r; ++i) {
    const double g = std::exp(-0.5 * i * i / (sigma * sigma));
    w[static_cast<std::size_t>(i + r)] = static_cast<float>(g);
    ss += g * g;
  }
  for (float& x : w) x = static_cast<float>(x / std::sqrt(ss));
  return w;
}

}  // namespace

TrueCamera DrawTrueCamera(const CameraParams& nominal, const SensorNoise& noise, std::uint64_t trial_seed) {
  nominal.Validate();
  noise.Validate();
  TrueCamera t;
  t.params = nominal;
  if (!noise.calibration_error) return t;
  std::mt19937_64 rng(trial_seed ^ 0xca11b7a7e5eedULL);
  std::normal_distribution<double> n(0.0, 1.0);
  t.baseline_error_m = noise.baseline_sigma_m * n(rng);
  t.tilt_error_rad = noise.tilt_sigma_rad * n(rng);
  t.focal_error_px = noise.focal_sigma_px * n(rng);
  t.yaw_error_rad = noise.yaw_sigma_rad * n(rng);
  t.params.baseline_m += t.baseline_error_m;
  t.params.tilt_rad += t.tilt_error_rad;
  t.params.focal_px += t.focal_error_px;
  t.params.mount_yaw_rad += t.yaw_error_rad;
  t.params.Validate("true_camera");
  return t;
}

Renderer::Renderer(const Scene& scene, const TrueCamera& camera, const RenderParams& render)
    : scene_(scene), camera_(camera), range_camera_(camera.params), render_(render) {
  render_.Validate();
  // A fixed bank of N(0, 1) samples; each frame reads every image row from a seeded
  // random offset into it (docs/sim-render.md, "Read noise").
  std::mt19937_64 rng(0x0b5e7ab1eULL);
  std::normal_distribution<float> n(0.0f, 1.0f);
  noise_table_.resize(kNoiseTableSize);
  for (float& x : noise_table_) x = n(rng);
}

FrameTruth Renderer::Truth(const Pose2& X_VP) const {
  const CameraParams& c = camera_.params;
  FrameTruth truth;
  truth.X_VP = X_VP;
  truth.camera = camera_;
  truth.true_pallet = scene_.TruePallet();
  truth.columns.resize(static_cast<std::size_t>(c.width_px));
  const Pose2 X_PV = Inverse(X_VP);
  const Eigen::Vector2d unit_V(c.mount_x_m, c.mount_y_m);
  const Eigen::Vector2d pinhole_xy_P = X_PV.TransformPoint(unit_V);
  const Eigen::Vector3d pinhole_P(pinhole_xy_P.x(), pinhole_xy_P.y(), c.laser_height_m + c.baseline_m);
  for (int u = 0; u < c.width_px; ++u) {
    const auto [o_V, d_V] = range_camera_.ColumnRay(u);
    const Eigen::Vector2d o_P = X_PV.TransformPoint(o_V);
    const Eigen::Vector2d d_P = X_PV.RotateVector(d_V);
    const RayHit hit = scene_.CastRay(o_P, d_P, kMaxRayDistanceM);
    ColumnTruth& col = truth.columns[static_cast<std::size_t>(u)];
    if (hit.label == SurfaceLabel::kNone) continue;
    col.label = hit.label;
    col.block = hit.block;
    col.p_V = X_VP.TransformPoint(hit.p_P);
    const auto uv = range_camera_.Project(col.p_V);
    if (!uv) {
      col.label = SurfaceLabel::kNone;
      continue;
    }
    col.row_px = uv->y();
    col.range_m = (col.p_V - unit_V).norm();
    const double cos_incidence = std::max(0.0, -hit.normal_P.dot(d_P));
    col.peak_dn = render_.peak_at_1m * std::pow(1.0 / std::max(col.range_m, 0.05), render_.range_falloff_exponent) *
                  cos_incidence * hit.laser_reflectance;
    col.occluded = scene_.Occluded(pinhole_P, {hit.p_P.x(), hit.p_P.y(), c.laser_height_m});
    col.drawn = !col.occluded && col.row_px >= 0.0 && col.row_px <= c.height_px - 1.0;
    // The rows of the stripe's band where the lit face is seen: the face is vertical at
    // the hit, so row r looks at height (r - row) / (dv/dh) on it; a nearer surface's
    // edge crossing the band is found by bisection (one crossing a side).
    const double reach = std::ceil(4.0 * render_.stripe_sigma_px) + 3.0;  // past the drawn band (Render)
    if (!render_.occluders_cut_stripe) {
      if (!col.occluded) col.visible_from_px = col.row_px - reach, col.visible_to_px = col.row_px + reach;
      continue;
    }
    const auto up = range_camera_.ProjectAbovePlane(col.p_V, 1e-3);
    if (!up || !(std::abs(up->y() - col.row_px) > 1e-9)) {
      if (!col.occluded) col.visible_from_px = col.row_px - reach, col.visible_to_px = col.row_px + reach;
      continue;
    }
    const double dv_dh = (up->y() - col.row_px) / 1e-3;
    auto seen = [&](double row) {
      const double h = (row - col.row_px) / dv_dh;
      return !scene_.Occluded(pinhole_P, {hit.p_P.x(), hit.p_P.y(), c.laser_height_m + h});
    };
    auto boundary = [&](double a, double b) {  // seen(a) != seen(b)
      const bool sa = seen(a);
      for (int it = 0; it < 12; ++it) {
        const double m = 0.5 * (a + b);
        (seen(m) == sa ? a : b) = m;
      }
      return 0.5 * (a + b);
    };
    const double top = col.row_px - reach, bottom = col.row_px + reach;
    const bool s_top = seen(top), s_bottom = seen(bottom), s_mid = !col.occluded;
    if (s_mid) {
      col.visible_from_px = s_top ? top : boundary(top, col.row_px);
      col.visible_to_px = s_bottom ? bottom : boundary(col.row_px, bottom);
    } else if (s_bottom) {
      col.visible_from_px = boundary(col.row_px, bottom), col.visible_to_px = bottom;
    } else if (s_top) {
      col.visible_from_px = top, col.visible_to_px = boundary(top, col.row_px);
    }
  }
  for (const TrueBlock& b : scene_.TrueBlocks()) {
    if (b.row != 0) continue;
    BlockEdgeTruth e;
    e.block = b.index;
    const Eigen::Vector2d edges_P[2] = {b.RightEdge(), b.LeftEdge()};
    for (int k = 0; k < 2; ++k) {
      e.edge_V[k] = X_VP.TransformPoint(edges_P[k]);
      const auto uv = range_camera_.Project(e.edge_V[k]);
      if (uv) e.edge_uv[k] = *uv;
      e.in_image[k] = uv && range_camera_.InImage(*uv);
    }
    truth.block_edges.push_back(e);
  }
  return truth;
}

void Renderer::DrawAmbient(const Pose2& X_VP, cv::Mat* image) const {
  const CameraParams& c = camera_.params;
  const double ambient = render_.ambient;
  const double red = render_.red_in_scene;
  const CameraMap cam(c, X_VP);
  // Background: a dim far wall above the floor's horizon, the floor below it.
  const Eigen::Vector3d floor_albedo = Eigen::Vector3d(0.40, 0.42, 0.42 + 0.15 * red).cwiseMin(1.0);
  const Eigen::Vector3d wall_albedo = Eigen::Vector3d(0.20, 0.22, 0.22 + 0.10 * red).cwiseMin(1.0);
  const double horizon = c.cy_px - c.focal_px * std::tan(c.tilt_rad);
  const int h_row = std::clamp(static_cast<int>(std::ceil(horizon)), 0, c.height_px);
  if (h_row > 0) (*image)(cv::Rect(0, 0, c.width_px, h_row)).setTo(Shade(wall_albedo, 1.0, -Eigen::Vector3d::UnitX(), ambient));
  if (h_row < c.height_px)
    (*image)(cv::Rect(0, h_row, c.width_px, c.height_px - h_row)).setTo(Shade(floor_albedo, 1.0, Eigen::Vector3d::UnitZ(), ambient));

  // Painter's algorithm: objects far to near; inside an object its patches, its prisms
  // far to near, then its covers. Faces turned away from the camera are skipped.
  const auto& objects = scene_.Objects();
  std::vector<std::size_t> order(objects.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return Distance(cam, objects[a].center_P) > Distance(cam, objects[b].center_P);
  });
  for (std::size_t oi : order) {
    const SceneObject& o = objects[oi];
    for (const Patch& p : o.patches)
      if (FacesCamera(cam, p.corners_P[0], p.normal_P)) FillPolygon(cam, p.corners_P, Shade(p.albedo_bgr, p.shadow, p.normal_P, ambient), image);
    std::vector<std::pair<double, const Prism*>> prisms;
    for (const Prism& p : o.prisms) {
      Eigen::Vector2d m = Eigen::Vector2d::Zero();
      for (const Eigen::Vector2d& v : p.outline_P) m += v;
      m /= static_cast<double>(p.outline_P.size());
      prisms.emplace_back(Distance(cam, {m.x(), m.y(), 0.5 * (p.z_min_m + p.z_max_m)}), &p);
    }
    std::stable_sort(prisms.begin(), prisms.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
    for (const auto& [d, p] : prisms) DrawPrism(cam, *p, ambient, image);
    for (const Prism& p : o.covers) DrawPrism(cam, p, ambient, image);
  }

  // Glints: saturated spots with a Gaussian fall-off, drawn over the scene.
  for (const Glint& g : scene_.Glints()) {
    const Eigen::Vector3d p_C = cam.ToCamera(g.p_P);
    if (p_C.z() < kNearClipM) continue;
    const cv::Point2d px = cam.Pixel(p_C);
    const double r = std::max(0.8, c.focal_px * g.radius_m / p_C.z());
    const int x0 = static_cast<int>(std::floor(px.x - 3 * r)), x1 = static_cast<int>(std::ceil(px.x + 3 * r));
    const int y0 = static_cast<int>(std::floor(px.y - 3 * r)), y1 = static_cast<int>(std::ceil(px.y + 3 * r));
    for (int y = std::max(0, y0); y <= std::min(c.height_px - 1, y1); ++y) {
      cv::Vec3b* row = image->ptr<cv::Vec3b>(y);
      for (int x = std::max(0, x0); x <= std::min(c.width_px - 1, x1); ++x) {
        const double d2 = ((x - px.x) * (x - px.x) + (y - px.y) * (y - px.y)) / (r * r);
        const double add = 600.0 * std::exp(-0.5 * d2);
        for (int k = 0; k < 3; ++k) row[x][k] = Saturate(row[x][k] + add);
      }
    }
  }
}

RenderedFrame Renderer::Render(const Pose2& X_VP, std::uint64_t frame_seed) const {
  const CameraParams& c = camera_.params;
  const int W = c.width_px, H = c.height_px;
  RenderedFrame frame;
  frame.truth = Truth(X_VP);
  frame.image.create(H, W, CV_8UC3);
  DrawAmbient(X_VP, &frame.image);

  std::mt19937_64 rng(frame_seed ^ 0xf7a3e5eedULL);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  const double sigma = render_.stripe_sigma_px;
  const int K = static_cast<int>(std::ceil(4.0 * sigma)) + 1;  // band half-height, rows
  const int band = 2 * K + 1;

  // Speckle: white N(0, 1) on (columns x band rows), smoothed separably by a Gaussian
  // of std L / sqrt(2) (autocorrelation of std L = speckle_correlation_px), unit variance.
  std::vector<float> speckle(static_cast<std::size_t>(W) * band, 0.0f);
  if (render_.speckle_contrast > 0.0) {
    const double L = render_.speckle_correlation_px;
    if (L < 0.3) {
      for (float& s : speckle) s = normal(rng);
    } else {
      const std::vector<float> w = UnitPowerKernel(L / std::numbers::sqrt2);
      const int r = static_cast<int>(w.size() / 2);
      const int Wp = W + 2 * r, Bp = band + 2 * r;
      std::vector<float> white(static_cast<std::size_t>(Wp) * Bp);
      for (float& s : white) s = normal(rng);
      std::vector<float> along(static_cast<std::size_t>(W) * Bp, 0.0f);  // smoothed along u
      for (int k = 0; k < Bp; ++k)
        for (int u = 0; u < W; ++u) {
          float acc = 0.0f;
          for (int j = 0; j <= 2 * r; ++j) acc += w[static_cast<std::size_t>(j)] * white[static_cast<std::size_t>(k) * Wp + u + j];
          along[static_cast<std::size_t>(k) * W + u] = acc;
        }
      for (int u = 0; u < W; ++u)
        for (int k = 0; k < band; ++k) {
          float acc = 0.0f;
          for (int j = 0; j <= 2 * r; ++j) acc += w[static_cast<std::size_t>(j)] * along[static_cast<std::size_t>(k + j) * W + u];
          speckle[static_cast<std::size_t>(u) * band + k] = acc;
        }
    }
  }

  // The stripe band's noise-free ambient values, before the background noise pass.
  struct BandPixel {
    int row;
    float base_r;
    float stripe;
  };
  std::vector<BandPixel> band_pixels;
  band_pixels.reserve(static_cast<std::size_t>(W) * band);
  std::vector<int> band_start(static_cast<std::size_t>(W) + 1, 0);
  const double inv = 1.0 / (std::numbers::sqrt2 * sigma);
  const double norm = std::sqrt(2.0 * std::numbers::pi) * sigma;  // peak of the integrated profile -> ~A
  for (int u = 0; u < W; ++u) {
    band_start[static_cast<std::size_t>(u)] = static_cast<int>(band_pixels.size());
    const ColumnTruth& col = frame.truth.columns[static_cast<std::size_t>(u)];
    if (col.label == SurfaceLabel::kNone || !std::isfinite(col.visible_from_px) || col.row_px < -K ||
        col.row_px > H - 1 + K)
      continue;
    const int r0 = static_cast<int>(std::floor(col.row_px)) - K;
    for (int k = 0; k < band; ++k) {
      const int row = r0 + k;
      if (row < 0 || row >= H) continue;
      // Pixel-integrated Gaussian: the mean of the profile over [row - 1/2, row + 1/2],
      // of its part on the seen face.
      const double lo = std::max(row - 0.5, col.visible_from_px), hi = std::min(row + 0.5, col.visible_to_px);
      if (!(hi > lo)) continue;
      const double profile = 0.5 * (std::erf((hi - col.row_px) * inv) - std::erf((lo - col.row_px) * inv)) * norm;
      const double m = std::max(0.0, 1.0 + render_.speckle_contrast * speckle[static_cast<std::size_t>(u) * band + k]);
      band_pixels.push_back({row, static_cast<float>(frame.image.at<cv::Vec3b>(row, u)[2]),
                             static_cast<float>(col.peak_dn * profile * m)});
    }
  }
  band_start[static_cast<std::size_t>(W)] = static_cast<int>(band_pixels.size());

  // Read noise on every pixel of the background, read from the bank at a random offset per row.
  const float read = static_cast<float>(render_.read_noise_dn);
  if (read > 0.0f) {
    const std::size_t n = static_cast<std::size_t>(W) * 3;
    std::uniform_int_distribution<std::size_t> offset(0, kNoiseTableSize - n);
    for (int y = 0; y < H; ++y) {
      std::uint8_t* row = frame.image.ptr<std::uint8_t>(y);
      const float* t = noise_table_.data() + offset(rng);
      for (std::size_t i = 0; i < n; ++i) {
        const int v = static_cast<int>(static_cast<float>(row[i]) + read * t[i] + 0.5f);
        row[i] = static_cast<std::uint8_t>(std::clamp(v, 0, 255));
      }
    }
  }

  // The stripe: red = ambient + stripe + fresh read noise; green and blue get the cross-talk.
  for (int u = 0; u < W; ++u) {
    for (int i = band_start[static_cast<std::size_t>(u)]; i < band_start[static_cast<std::size_t>(u) + 1]; ++i) {
      const BandPixel& p = band_pixels[static_cast<std::size_t>(i)];
      cv::Vec3b& px = frame.image.at<cv::Vec3b>(p.row, u);
      const double noise = read > 0.0f ? read * normal(rng) : 0.0;
      px[2] = Saturate(p.base_r + p.stripe + noise);
      px[1] = Saturate(px[1] + kLaserCrosstalkGreen * p.stripe);
      px[0] = Saturate(px[0] + kLaserCrosstalkBlue * p.stripe);
    }
  }
  return frame;
}

}  // namespace palletdock::sim
