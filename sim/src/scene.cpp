#include "palletdock/sim/scene.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "palletdock/model/se2.h"

namespace palletdock::sim {

namespace {

double Cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

Eigen::Vector3d Clamp01(const Eigen::Vector3d& c) { return c.cwiseMax(0.0).cwiseMin(1.0); }

// The outline of a block, counter-clockwise from above: front face (travelling -y),
// right bevel, right side, back, left side, left bevel.
Prism BlockPrism(const TrueBlock& b, double height_m) {
  Prism p;
  const double x0 = b.front_x_m, x1 = b.front_x_m + b.depth_m;
  p.outline_P = {{x0, b.left_y_m - b.bevel_left_m}, {x0, b.right_y_m + b.bevel_right_m}, {x0 + b.bevel_right_m, b.right_y_m},
                 {x1, b.right_y_m},                 {x1, b.left_y_m},                      {x0 + b.bevel_left_m, b.left_y_m}};
  if (b.row == 0) {
    p.edge_labels = {SurfaceLabel::kBlockFace, SurfaceLabel::kBevel,     SurfaceLabel::kBlockSide,
                     SurfaceLabel::kBlockSide, SurfaceLabel::kBlockSide, SurfaceLabel::kBevel};
    p.block = b.index;
  } else {
    p.edge_labels.assign(6, SurfaceLabel::kDeeperBlock);
  }
  p.z_min_m = 0.0;
  p.z_max_m = height_m;
  p.draw_top = false;
  return p;
}

// An axis-aligned (in P) box's outline, counter-clockwise from above.
std::vector<Eigen::Vector2d> RectOutline(double x0, double x1, double y0, double y1) {
  return {{x0, y1}, {x0, y0}, {x1, y0}, {x1, y1}};
}

}  // namespace

const char* ToString(SurfaceLabel label) {
  switch (label) {
    case SurfaceLabel::kNone: return "none";
    case SurfaceLabel::kBlockFace: return "block_face";
    case SurfaceLabel::kBevel: return "bevel";
    case SurfaceLabel::kBlockSide: return "block_side";
    case SurfaceLabel::kDeeperBlock: return "deeper_block";
    case SurfaceLabel::kLoad: return "load";
    case SurfaceLabel::kDistractor: return "distractor";
  }
  return "none";
}

Scene::Scene(const Scenario& scenario, std::uint64_t seed)
    : laser_height_m_(scenario.camera.laser_height_m), nominal_(scenario.pallet) {
  scenario.Validate();
  std::mt19937_64 rng(seed ^ 0x5ce9e5eedULL);
  std::normal_distribution<double> normal(0.0, 1.0);
  auto uniform = [&rng](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
  const SceneParams& sp = scenario.scene;
  const RenderParams& rp = scenario.render;
  const PalletDescription& pal = scenario.pallet;
  const double wear = sp.wear_sigma_m;
  const double block_h = pal.block_height_m;
  const double deck_top = pal.block_height_m + pal.deck_thickness_m;
  const double red = rp.red_in_scene;
  const Eigen::Vector3d wood = Clamp01({0.48, 0.60, 0.60 + 0.35 * red});
  const Eigen::Vector3d floor_colour = Clamp01({0.40, 0.42, 0.42 + 0.15 * red});

  // The true blocks: every row has the front row's lateral layout; a worn block's
  // width and each bevel are off nominal by N(0, wear^2) (centre kept, bevel >= 1 mm,
  // flat face >= 10 mm).
  for (std::size_t row = 0; row < pal.row_x_m.size(); ++row) {
    for (std::size_t i = 0; i < pal.front_blocks.size(); ++i) {
      const Block& nb = pal.front_blocks[i];
      TrueBlock b;
      b.row = static_cast<int>(row);
      b.index = static_cast<int>(i);
      b.front_x_m = pal.row_x_m[row];
      b.depth_m = pal.block_depth_m;
      const double w = nb.width_m + wear * normal(rng);
      b.right_y_m = nb.center_y_m - 0.5 * w;
      b.left_y_m = nb.center_y_m + 0.5 * w;
      const double max_bevel = std::max(0.001, 0.5 * (w - 0.01));
      b.bevel_right_m = std::clamp(nb.bevel_m + wear * normal(rng), 0.001, max_bevel);
      b.bevel_left_m = std::clamp(nb.bevel_m + wear * normal(rng), 0.001, max_bevel);
      blocks_.push_back(b);
    }
  }

  // The pallet: dark floor under it and dark pocket back, the blocks, the deck over them.
  SceneObject pallet;
  const double hw = 0.5 * pal.width_m, len = pal.length_m;
  pallet.center_P = {0.5 * len, 0.0, 0.5 * deck_top};
  pallet.patches.push_back({{{0.0, -hw, 0.0}, {len, -hw, 0.0}, {len, hw, 0.0}, {0.0, hw, 0.0}}, {0.0, 0.0, 1.0},
                            floor_colour, 0.25});
  pallet.patches.push_back({{{len, hw, 0.0}, {len, -hw, 0.0}, {len, -hw, block_h}, {len, hw, block_h}}, {-1.0, 0.0, 0.0},
                            wood, 0.15});
  for (const TrueBlock& b : blocks_) {
    Prism p = BlockPrism(b, block_h);
    p.albedo_bgr = wood;
    p.shadow = b.row == 0 ? 1.0 : 0.45;
    pallet.prisms.push_back(p);
  }
  Prism deck;
  deck.outline_P = RectOutline(0.0, len, -hw, hw);
  deck.edge_labels.assign(4, SurfaceLabel::kNone);  // above the laser plane
  deck.z_min_m = block_h;
  deck.z_max_m = deck_top;
  deck.albedo_bgr = wood;
  pallet.covers.push_back(deck);
  objects_.push_back(pallet);

  // Load boxes: one per lateral slot of the deck. Half of them overhang the front edge
  // by U(0, load_overhang_max_m); an overhanging front may hang U(0, load_drop_max_m)
  // below the deck top, and crosses the laser plane when it reaches below it.
  const int n_boxes = sp.load_boxes;
  struct BoxFace {
    double x, y0, y1, z0, z1;
  };
  std::vector<BoxFace> faces;
  for (int i = 0; i < n_boxes; ++i) {
    const double slot = pal.width_m / n_boxes;
    const double w = slot * uniform(0.75, 0.97);
    const double y0 = -hw + i * slot + uniform(0.0, slot - w);
    const bool overhang = sp.load_overhang_max_m > 0.0 && uniform(0.0, 1.0) < 0.5;
    const double front = overhang ? -uniform(0.0, sp.load_overhang_max_m) : uniform(0.0, 0.15);
    const double depth = std::min(uniform(0.3, 1.0), len - front);
    const double height = uniform(0.15, 0.5);
    const Eigen::Vector3d colour =
        Clamp01(Eigen::Vector3d(0.33, 0.50, 0.55 + 0.4 * red) + 0.06 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)));
    SceneObject obj;
    Prism box;
    box.outline_P = RectOutline(front, front + depth, y0, y0 + w);
    box.edge_labels.assign(4, SurfaceLabel::kLoad);
    box.z_min_m = deck_top;
    box.z_max_m = deck_top + height;
    box.albedo_bgr = colour;
    box.laser_reflectance = uniform(0.6, 0.9);
    obj.prisms.push_back(box);
    if (front < -1e-3 && sp.load_drop_max_m > 0.0) {
      Prism hang = box;
      hang.outline_P = RectOutline(front, 0.0, y0, y0 + w);
      hang.z_min_m = deck_top - uniform(0.0, sp.load_drop_max_m);
      hang.z_max_m = deck_top;
      hang.draw_top = false;
      obj.prisms.push_back(hang);
    }
    obj.center_P = {front + 0.5 * depth, y0 + 0.5 * w, deck_top + 0.5 * height};
    faces.push_back({front, y0, y0 + w, deck_top, deck_top + height});
    objects_.push_back(obj);
  }

  // Red distractors: boxes standing on the floor beside the pallet (inner side at
  // |y| in [0.5, 0.9] m, x in [-0.3, 1.0] m), randomly turned.
  for (int i = 0; i < sp.red_distractors; ++i) {
    const double side = uniform(0.0, 1.0) < 0.5 ? -1.0 : 1.0;
    const double sx = uniform(0.08, 0.3), sy = uniform(0.08, 0.3);
    const double yaw = uniform(-0.5, 0.5);
    const double half_extent_y = 0.5 * (std::abs(std::sin(yaw)) * sx + std::cos(yaw) * sy);
    const Eigen::Vector2d c(uniform(-0.3, 1.0), side * (uniform(hw + 0.1, hw + 0.5) + half_extent_y));
    const double height = uniform(0.15, 0.6);
    Prism d;
    const Eigen::Matrix2d r = Rotation2(yaw);
    for (const Eigen::Vector2d& v : RectOutline(-0.5 * sx, 0.5 * sx, -0.5 * sy, 0.5 * sy)) d.outline_P.push_back(c + r * v);
    d.edge_labels.assign(4, SurfaceLabel::kDistractor);
    d.z_min_m = 0.0;
    d.z_max_m = height;
    d.albedo_bgr = Clamp01(Eigen::Vector3d(0.08, 0.10, 0.85) + 0.04 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)));
    d.laser_reflectance = uniform(0.7, 1.0);
    SceneObject obj;
    obj.prisms.push_back(d);
    obj.center_P = {c.x(), c.y(), 0.5 * height};
    objects_.push_back(obj);
  }

  // Glints: on the front face of a load box or on the floor in front of the pallet.
  for (int i = 0; i < sp.glints; ++i) {
    Glint g;
    g.radius_m = uniform(0.003, 0.01);
    if (!faces.empty() && uniform(0.0, 1.0) < 0.5) {
      const BoxFace& f = faces[std::uniform_int_distribution<std::size_t>(0, faces.size() - 1)(rng)];
      g.p_P = {f.x - 1e-3, uniform(f.y0, f.y1), uniform(f.z0, f.z1)};
    } else {
      g.p_P = {uniform(-1.2, -0.15), uniform(-0.6, 0.6), 0.0};
    }
    glints_.push_back(g);
  }

  for (const SceneObject& o : objects_)
    for (const Prism& p : o.prisms)
      if (p.z_min_m <= laser_height_m_ && p.z_max_m >= laser_height_m_) section_.push_back(p);
}

PalletDescription Scene::TruePallet() const {
  PalletDescription p = nominal_;
  for (const TrueBlock& b : blocks_) {
    if (b.row != 0) continue;
    Block& nb = p.front_blocks[static_cast<std::size_t>(b.index)];
    nb.center_y_m = b.center_y_m();
    nb.width_m = b.width_m();
    nb.bevel_m = 0.5 * (b.bevel_left_m + b.bevel_right_m);
  }
  return p;
}

RayHit Scene::CastRay(const Eigen::Vector2d& o, const Eigen::Vector2d& dir, double max_distance_m) const {
  RayHit best;
  double best_t = max_distance_m;
  for (const Prism& p : section_) {
    const std::size_t n = p.outline_P.size();
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector2d& a = p.outline_P[i];
      const Eigen::Vector2d e = p.outline_P[(i + 1) % n] - a;
      const Eigen::Vector2d normal = Eigen::Vector2d(e.y(), -e.x()).normalized();
      if (normal.dot(dir) >= 0.0) continue;  // only faces turned towards the ray
      const double denom = Cross(dir, e);
      if (std::abs(denom) < 1e-15) continue;
      const double t = Cross(a - o, e) / denom;
      const double s = Cross(a - o, dir) / denom;
      if (t <= 0.0 || t >= best_t || s < 0.0 || s > 1.0) continue;
      best_t = t;
      best.label = p.edge_labels[i];
      best.block = (best.label == SurfaceLabel::kBlockFace || best.label == SurfaceLabel::kBevel ||
                    best.label == SurfaceLabel::kBlockSide)
                       ? p.block
                       : -1;
      best.distance_m = t;
      best.p_P = o + t * dir;
      best.normal_P = normal;
      best.laser_reflectance = p.laser_reflectance;
    }
  }
  return best;
}

bool Scene::Occluded(const Eigen::Vector3d& from_P, const Eigen::Vector3d& to_P) const {
  const Eigen::Vector3d d = to_P - from_P;
  constexpr double kEnd = 1.0 - 1e-6;  // the hit itself lies on a surface: stop just before it
  auto blocks = [&](const Prism& p) {
    // Cyrus-Beck: clip t in [0, kEnd] by the z slab and the outline's half-planes.
    double t0 = 0.0, t1 = kEnd;
    auto clip = [&](double num, double den) {  // keep t with num + t den <= 0
      if (std::abs(den) < 1e-15) return num <= 0.0;
      const double t = -num / den;
      if (den > 0.0) t1 = std::min(t1, t);
      else t0 = std::max(t0, t);
      return t0 < t1;
    };
    if (!clip(p.z_min_m - from_P.z(), -d.z()) || !clip(from_P.z() - p.z_max_m, d.z())) return false;
    const std::size_t n = p.outline_P.size();
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector2d& a = p.outline_P[i];
      const Eigen::Vector2d e = p.outline_P[(i + 1) % n] - a;
      const Eigen::Vector2d normal(e.y(), -e.x());  // outward
      if (!clip(normal.dot(from_P.head<2>() - a), normal.dot(d.head<2>()))) return false;
    }
    return t1 - t0 > 1e-9;
  };
  for (const SceneObject& o : objects_) {
    for (const Prism& p : o.prisms)
      if (blocks(p)) return true;
    for (const Prism& p : o.covers)
      if (blocks(p)) return true;
  }
  return false;
}

}  // namespace palletdock::sim
