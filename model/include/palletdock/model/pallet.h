/// @file
/// The pallet's geometry as data (BRIEF section 4): a EUR 1200 x 800 pallet approached
/// on its 800 mm side. Pallet frame P: origin at the middle of the middle front block's
/// front face, x into the pallet (the direction the forks go in), y to the left along
/// the front face, z up from the floor.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace palletdock {

/// One front block: centred at lateral offset `center_y_m`, `width_m` wide across the
/// front (bevels included), its two vertical front edges chamfered at 45 degrees by
/// `bevel_m`.
struct Block {
  double center_y_m{0.0};
  double width_m{0.1};
  double bevel_m{0.01};

  double FlatHalfWidth() const { return 0.5 * width_m - bevel_m; }
};

struct PalletDescription {
  std::vector<Block> front_blocks{{-0.35, 0.100, 0.010}, {0.0, 0.145, 0.010}, {0.35, 0.100, 0.010}};
  double block_height_m{0.078};
  double block_depth_m{0.145};                 ///< along x
  std::vector<double> row_x_m{0.0, 0.5275, 1.055};  ///< front faces of the block rows
  double deck_thickness_m{0.022};
  double length_m{1.2};  ///< along x
  double width_m{0.8};   ///< along y
  /// The std of a front block's width and of each of its bevels about nominal, in the
  /// pallets the system meets (worn or repaired wood). Perception fits the widths and
  /// bevels it sees with this prior; 0 takes the nominal sizes as exact. The simulator's
  /// scene.wear_sigma_m is what it renders, kept apart so that a study can mismatch them.
  double wear_sigma_m{0.0};
  /// The probability that a front block in view is hidden behind a load's face hanging
  /// over the pallet's front edge into the laser plane, in the pallets the system meets
  /// (loaded or not, how far loads overhang). Perception takes its log as the prior of
  /// reading a block as hidden by a block-sized surface standing just in front of it,
  /// unless its options set that prior themselves. The simulator's scene.load_* are what
  /// it renders, kept apart as the wear is.
  double load_cover_probability{0.01};

  /// @throws ValidationError naming the field if a size is not positive, blocks overlap
  /// or a bevel is not smaller than half a block.
  void Validate(const std::string& name = "pallet") const;

  /// The block edge points on the laser plane, in the pallet frame: for block i the
  /// outer corners (0, c - w/2) and (0, c + w/2), right then left.
  std::vector<Eigen::Vector2d> FrontEdgePoints() const;
};

}  // namespace palletdock
