#include "palletdock/model/pallet.h"

#include <cmath>

#include "palletdock/model/gaussian.h"

namespace palletdock {

void PalletDescription::Validate(const std::string& name) const {
  auto positive = [&](const std::string& field, double v) {
    if (!std::isfinite(v) || v <= 0.0)
      throw ValidationError(name + "." + field, "must be finite and > 0 (" + std::to_string(v) + ")");
  };
  if (front_blocks.size() != 3)
    throw ValidationError(name + ".blocks", "need exactly 3 front blocks, got " + std::to_string(front_blocks.size()));
  for (std::size_t i = 0; i < front_blocks.size(); ++i) {
    const std::string b = "blocks[" + std::to_string(i) + "]";
    positive(b + ".width_m", front_blocks[i].width_m);
    if (!std::isfinite(front_blocks[i].center_y_m))
      throw ValidationError(name + "." + b + ".y_m", "not finite");
    if (!std::isfinite(front_blocks[i].bevel_m) || front_blocks[i].bevel_m < 0.0 ||
        front_blocks[i].bevel_m >= 0.5 * front_blocks[i].width_m)
      throw ValidationError(name + "." + b + ".bevel_m", "must be in [0, width/2) (" +
                                                             std::to_string(front_blocks[i].bevel_m) + ")");
    if (i > 0) {
      const Block& a = front_blocks[i - 1];
      const Block& c = front_blocks[i];
      if (c.center_y_m - 0.5 * c.width_m <= a.center_y_m + 0.5 * a.width_m)
        throw ValidationError(name + "." + b + ".y_m", "blocks must be ordered right to left and not overlap");
    }
  }
  positive("block_height_m", block_height_m);
  positive("block_depth_m", block_depth_m);
  positive("deck_thickness_m", deck_thickness_m);
  positive("length_m", length_m);
  positive("width_m", width_m);
  if (!std::isfinite(wear_sigma_m) || wear_sigma_m < 0.0 || wear_sigma_m >= 0.02)
    throw ValidationError(name + ".wear_sigma_m", "must be in [0, 0.02) (" + std::to_string(wear_sigma_m) + ")");
  if (!(load_cover_probability > 0.0 && load_cover_probability < 1.0))
    throw ValidationError(name + ".load_cover_probability",
                          "must be in (0, 1) (" + std::to_string(load_cover_probability) + ")");
  if (row_x_m.empty() || row_x_m.front() != 0.0)
    throw ValidationError(name + ".row_x_m", "the first block row must be at x = 0 (the front face)");
  for (std::size_t i = 1; i < row_x_m.size(); ++i)
    if (!(row_x_m[i] > row_x_m[i - 1] + block_depth_m) || row_x_m[i] + block_depth_m > length_m + 1e-9)
      throw ValidationError(name + ".row_x_m[" + std::to_string(i) + "]",
                            "rows must be increasing, not overlap and end within length_m (" +
                                std::to_string(row_x_m[i]) + ")");
}

std::vector<Eigen::Vector2d> PalletDescription::FrontEdgePoints() const {
  std::vector<Eigen::Vector2d> out;
  for (const Block& b : front_blocks) {
    out.emplace_back(0.0, b.center_y_m - 0.5 * b.width_m);
    out.emplace_back(0.0, b.center_y_m + 0.5 * b.width_m);
  }
  return out;
}

}  // namespace palletdock
