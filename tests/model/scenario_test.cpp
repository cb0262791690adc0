#include "palletdock/model/scenario.h"

#include <gtest/gtest.h>

#include <cmath>

namespace palletdock {
namespace {

std::string ErrorOf(const std::string& text) {
  try {
    ParseScenario(text, "s.json");
  } catch (const ScenarioError& e) {
    return e.what();
  }
  return "";
}

TEST(Scenario, ShippedDefaultLoadsWithTheBriefsValues) {
  const Scenario s = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json");
  EXPECT_EQ(s.name, "default");
  EXPECT_EQ(s.camera.width_px, 1280);
  EXPECT_DOUBLE_EQ(s.camera.focal_px, 1400.0);
  EXPECT_NEAR(s.camera.tilt_rad, 5.0 * M_PI / 180.0, 1e-12);
  EXPECT_DOUBLE_EQ(s.pallet.front_blocks[1].width_m, 0.145);
  EXPECT_DOUBLE_EQ(s.vehicle.min_step_m, 0.2);
  EXPECT_NEAR(s.initial.half_range.z(), 20.0 * M_PI / 180.0, 1e-12);
  EXPECT_DOUBLE_EQ(s.accepted_failure_probability, 1e-3);
  EXPECT_NEAR(s.tolerance.theta_rad, M_PI / 180.0, 1e-12);
}

TEST(Scenario, EmptyObjectGivesTheDefaults) {
  const Scenario s = ParseScenario("{}", "inline");
  EXPECT_DOUBLE_EQ(s.camera.baseline_m, 0.15);
  EXPECT_DOUBLE_EQ(s.docking_distance_m, 1.0);
}

TEST(Scenario, RoundTripsThroughJson) {
  Scenario a = ParseScenario(R"({"camera": {"focal_px": 1500}, "vehicle": {"min_step_m": 0.25}})", "inline");
  const Scenario b = ParseScenario(ScenarioToJson(a), "dump");
  EXPECT_DOUBLE_EQ(b.camera.focal_px, 1500.0);
  EXPECT_DOUBLE_EQ(b.vehicle.min_step_m, 0.25);
  EXPECT_EQ(ScenarioToJson(a), ScenarioToJson(b));
  // The stripe cut by occluders is written only when set (the default frames' text, and
  // so their studies' fingerprint, is as before it existed), and read back.
  EXPECT_EQ(ScenarioToJson(a).find("occluders_cut_stripe"), std::string::npos);
  Scenario cut = ParseScenario(R"({"render": {"occluders_cut_stripe": true}})", "inline");
  EXPECT_TRUE(cut.render.occluders_cut_stripe);
  EXPECT_TRUE(ParseScenario(ScenarioToJson(cut), "dump").render.occluders_cut_stripe);
}

TEST(Scenario, UnknownFieldIsAnError) {
  EXPECT_EQ(ErrorOf(R"({"camera": {"focal_pix": 1400}})"), "s.json: camera.focal_pix: unknown field");
  EXPECT_EQ(ErrorOf(R"({"colour": 1})"), "s.json: colour: unknown field");
}

TEST(Scenario, WrongTypeNamesTheField) {
  EXPECT_EQ(ErrorOf(R"({"camera": {"focal_px": "big"}})"), "s.json: camera.focal_px: must be a number, got \"big\"");
  EXPECT_EQ(ErrorOf(R"({"camera": {"width_px": 12.5}})"), "s.json: camera.width_px: must be an integer, got 12.5");
  EXPECT_EQ(ErrorOf(R"({"initial": {"nominal": [4, 0]}})"),
            "s.json: initial.nominal: must be an array of 3 numbers, got [4,0]");
}

TEST(Scenario, OutOfRangeValueNamesTheField) {
  EXPECT_EQ(ErrorOf(R"({"vehicle": {"speed_forward_mps": -0.3}})"),
            "s.json: vehicle.speed_forward_mps: must be > 0 (-0.300000)");
  EXPECT_EQ(ErrorOf(R"({"accepted_failure_probability": 2})"),
            "s.json: accepted_failure_probability: must be in (0, 1) (2.000000)");
  EXPECT_EQ(ErrorOf(R"({"pallet": {"blocks": [{"y_m": 0, "width_m": 0.1, "bevel_m": 0.06}]}})"),
            "s.json: pallet.blocks: need exactly 3 front blocks, got 1");
}

TEST(Scenario, ShippedWornPalletModelsTheWearItRenders) {
  const Scenario s = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/worn.json");
  EXPECT_DOUBLE_EQ(s.scene.wear_sigma_m, 0.004);
  EXPECT_DOUBLE_EQ(s.pallet.wear_sigma_m, s.scene.wear_sigma_m);
  // otherwise the default scenario
  const Scenario d = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json");
  EXPECT_EQ(s.scene.load_boxes, d.scene.load_boxes);
  EXPECT_DOUBLE_EQ(s.scene.load_overhang_max_m, d.scene.load_overhang_max_m);
  const Scenario c = LoadScenario(std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/clutter.json");
  EXPECT_DOUBLE_EQ(c.pallet.wear_sigma_m, c.scene.wear_sigma_m);
  EXPECT_DOUBLE_EQ(ParseScenario("{}", "inline").pallet.wear_sigma_m, 0.0);
  EXPECT_EQ(ErrorOf(R"({"pallet": {"wear_sigma_m": -0.001}})"),
            "s.json: pallet.wear_sigma_m: must be in [0, 0.02) (-0.001000)");
  // The rate of blocks hidden behind hanging loads: 0.01 unless said, a quarter in clutter.
  EXPECT_DOUBLE_EQ(d.pallet.load_cover_probability, 0.01);
  EXPECT_DOUBLE_EQ(c.pallet.load_cover_probability, 0.25);
  EXPECT_EQ(ErrorOf(R"({"pallet": {"load_cover_probability": 0}})"),
            "s.json: pallet.load_cover_probability: must be in (0, 1) (0.000000)");
}

TEST(Scenario, BadJsonAndMissingFileAreReported) {
  EXPECT_NE(ErrorOf("{ not json").find("s.json: (json): not valid JSON"), std::string::npos);
  try {
    LoadScenario("/nonexistent/x.json");
    FAIL();
  } catch (const ScenarioError& e) {
    EXPECT_EQ(std::string(e.what()), "/nonexistent/x.json: (file): cannot be opened");
  }
}

}  // namespace
}  // namespace palletdock
