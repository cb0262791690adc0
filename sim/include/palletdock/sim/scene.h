/// @file
/// The simulated world around the pallet (BRIEF section 8, docs/sim-render.md): the
/// true pallet (front blocks with their 45-degree bevels, the deeper block rows, the
/// deck), random load boxes on the deck, red distractor objects beside the pallet and
/// specular glints, all placed from the scenario and a seed. Everything is stored in
/// the pallet frame P (pallet.h: x into the pallet, y left, z up from the floor).
///
/// The scene is a set of vertical prisms (a convex outline in the x-y plane extruded
/// between two heights) plus a few horizontal and vertical patches that only the
/// ambient image shows. The laser plane is horizontal, so what the laser sees is the
/// 2-D cross-section of the prisms that span its height: CastRay intersects a ray of
/// that plane with those outlines.
///
/// A worn pallet (scene.wear_sigma_m > 0) has true block widths and bevels that differ
/// from the nominal PalletDescription; TrueBlocks() returns them.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "palletdock/model/pallet.h"
#include "palletdock/model/scenario.h"

namespace palletdock::sim {

/// What a laser ray hits.
enum class SurfaceLabel {
  kNone,         ///< nothing within range (the plane runs parallel to the floor and misses it)
  kBlockFace,    ///< the flat front face of a front block
  kBevel,        ///< a 45-degree bevel of a front block
  kBlockSide,    ///< a side (or back) face of a front block
  kDeeperBlock,  ///< a block of the second or third row, seen through a fork pocket
  kLoad,         ///< a load box hanging low enough to cross the laser plane
  kDistractor,   ///< a distractor object standing beside the pallet
};

/// Lower-case name of a label, as written in truth files ("block_face", ...).
const char* ToString(SurfaceLabel label);

/// The true geometry of one block (front row or deeper), pallet frame.
struct TrueBlock {
  int row{0};                 ///< 0 = front row
  int index{0};               ///< lateral index, as PalletDescription::front_blocks
  double front_x_m{0.0};      ///< x of the front face
  double depth_m{0.145};      ///< along x
  double right_y_m{0.0};      ///< y of the right side (c - w/2)
  double left_y_m{0.0};       ///< y of the left side (c + w/2)
  double bevel_right_m{0.0};  ///< 45-degree chamfer of the front-right vertical edge
  double bevel_left_m{0.0};   ///< 45-degree chamfer of the front-left vertical edge

  double width_m() const { return left_y_m - right_y_m; }
  double center_y_m() const { return 0.5 * (left_y_m + right_y_m); }
  /// The outer corners (where the face plane meets the side planes) on the front face:
  /// right then left, as PalletDescription::FrontEdgePoints.
  Eigen::Vector2d RightEdge() const { return {front_x_m, right_y_m}; }
  Eigen::Vector2d LeftEdge() const { return {front_x_m, left_y_m}; }
};

/// A vertical prism: convex outline (counter-clockwise seen from above) between two
/// heights. Edge i runs from outline[i] to outline[i + 1] and carries label edge_labels[i].
struct Prism {
  std::vector<Eigen::Vector2d> outline_P{};
  std::vector<SurfaceLabel> edge_labels{};
  double z_min_m{0.0};
  double z_max_m{0.0};
  int block{-1};                       ///< front-block index for front-row blocks, else -1
  Eigen::Vector3d albedo_bgr{0.5, 0.5, 0.5};  ///< ambient colour, blue-green-red, 0..1
  double laser_reflectance{1.0};       ///< relative stripe brightness (red laser)
  double shadow{1.0};                  ///< ambient light reaching it (under the deck: < 1)
  bool draw_top{true};                 ///< false when the top is hidden (blocks under the deck)
};

/// A flat patch that only the ambient image shows (floor under the pallet, the dark
/// back of the pockets, the deck top): a planar convex polygon in 3-D.
struct Patch {
  std::vector<Eigen::Vector3d> corners_P{};
  Eigen::Vector3d normal_P{0.0, 0.0, 1.0};
  Eigen::Vector3d albedo_bgr{0.5, 0.5, 0.5};
  double shadow{1.0};
};

/// A specular glint: a small saturated spot on the floor or on a load box.
struct Glint {
  Eigen::Vector3d p_P{0.0, 0.0, 0.0};
  double radius_m{0.005};
};

/// One object drawn as a unit by the ambient renderer's painter's algorithm.
struct SceneObject {
  std::vector<Patch> patches{};  ///< drawn first, in order (under-deck floor, pocket back)
  std::vector<Prism> prisms{};   ///< drawn next, far to near
  std::vector<Prism> covers{};   ///< drawn last, in order (the deck over the blocks)
  Eigen::Vector3d center_P{0, 0, 0};  ///< sorts the objects far to near
};

/// The result of a laser ray cast in the pallet frame.
struct RayHit {
  SurfaceLabel label{SurfaceLabel::kNone};
  int block{-1};               ///< front-block index for the block labels, else -1
  double distance_m{0.0};      ///< along the ray
  Eigen::Vector2d p_P{0, 0};   ///< hit point
  Eigen::Vector2d normal_P{0, 0};  ///< outward unit normal of the face hit
  double laser_reflectance{0.0};
};

class Scene {
 public:
  /// Builds the scene of `scenario` (pallet, scene parameters, laser height) from `seed`.
  /// @throws ValidationError if the scenario is invalid.
  Scene(const Scenario& scenario, std::uint64_t seed);

  /// The true blocks, front row first (row 0: index as the nominal front_blocks).
  const std::vector<TrueBlock>& TrueBlocks() const { return blocks_; }
  /// The true front row as a PalletDescription (bevel = mean of the two chamfers).
  PalletDescription TruePallet() const;

  /// The pallet (blocks, deck, dark pocket patches) followed by one object per load box
  /// and per distractor.
  const std::vector<SceneObject>& Objects() const { return objects_; }
  const std::vector<Glint>& Glints() const { return glints_; }

  /// The prisms that cross the laser plane (their outlines are the plane's cross-section).
  const std::vector<Prism>& LaserSection() const { return section_; }

  /// The first surface hit by the ray origin + t dir (t > 0, pallet frame, dir unit) of
  /// the laser plane within max_distance_m; label kNone if none.
  RayHit CastRay(const Eigen::Vector2d& origin_P, const Eigen::Vector2d& dir_P, double max_distance_m) const;

  /// True if a prism (block, deck, load box, distractor) blocks the open segment from
  /// `from_P` to `to_P` (3-D, pallet frame): the camera's line of sight to a laser hit.
  bool Occluded(const Eigen::Vector3d& from_P, const Eigen::Vector3d& to_P) const;

  double laser_height_m() const { return laser_height_m_; }

 private:
  double laser_height_m_{0.06};
  PalletDescription nominal_{};
  std::vector<TrueBlock> blocks_{};
  std::vector<SceneObject> objects_{};
  std::vector<Glint> glints_{};
  std::vector<Prism> section_{};
};

}  // namespace palletdock::sim
