#include "palletdock/model/scenario.h"

#include <cmath>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <numbers>
#include <set>
#include <sstream>

namespace palletdock {

namespace {
constexpr double kDeg = std::numbers::pi / 180.0;
using nlohmann::json;

void Finite(const std::string& name, const std::string& field, double v, bool ok, const std::string& why) {
  if (!std::isfinite(v) || !ok)
    throw ValidationError(name.empty() ? field : name + "." + field, why + " (" + std::to_string(v) + ")");
}

// A strict view of one JSON object: every key must be consumed, types must match.
class Reader {
 public:
  Reader(const json& j, std::string path, const std::string& file) : j_(j), path_(std::move(path)), file_(file) {
    if (!j_.is_object()) throw ScenarioError(file_, path_.empty() ? "(top level)" : path_, "must be a JSON object");
  }
  std::string Field(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

  void Number(const char* key, double* out, double scale = 1.0) {
    if (!Has(key)) return;
    const json& v = j_.at(key);
    if (!v.is_number()) throw ScenarioError(file_, Field(key), "must be a number, got " + v.dump());
    *out = v.get<double>() * scale;
  }
  void Integer(const char* key, int* out) {
    if (!Has(key)) return;
    const json& v = j_.at(key);
    if (!v.is_number_integer()) throw ScenarioError(file_, Field(key), "must be an integer, got " + v.dump());
    *out = v.get<int>();
  }
  void Unsigned(const char* key, std::uint64_t* out) {
    if (!Has(key)) return;
    const json& v = j_.at(key);
    if (!v.is_number_unsigned()) throw ScenarioError(file_, Field(key), "must be a non-negative integer, got " + v.dump());
    *out = v.get<std::uint64_t>();
  }
  void Bool(const char* key, bool* out) {
    if (!Has(key)) return;
    const json& v = j_.at(key);
    if (!v.is_boolean()) throw ScenarioError(file_, Field(key), "must be true or false, got " + v.dump());
    *out = v.get<bool>();
  }
  void String(const char* key, std::string* out) {
    if (!Has(key)) return;
    const json& v = j_.at(key);
    if (!v.is_string()) throw ScenarioError(file_, Field(key), "must be a string, got " + v.dump());
    *out = v.get<std::string>();
  }
  void Numbers(const char* key, std::vector<double>* out, std::size_t n, const std::vector<double>& scale) {
    if (!Has(key)) return;
    const json& v = j_.at(key);
    if (!v.is_array() || (n > 0 && v.size() != n))
      throw ScenarioError(file_, Field(key),
                          "must be an array" + (n > 0 ? " of " + std::to_string(n) + " numbers" : std::string()) +
                              ", got " + v.dump());
    out->clear();
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (!v[i].is_number())
        throw ScenarioError(file_, Field(key) + "[" + std::to_string(i) + "]", "must be a number, got " + v[i].dump());
      out->push_back(v[i].get<double>() * (scale.empty() ? 1.0 : scale[i]));
    }
  }
  void Object(const char* key, const std::function<void(Reader&)>& read) {
    if (!Has(key)) return;
    Reader child(j_.at(key), Field(key), file_);
    read(child);
    child.Finish();
  }
  void Array(const char* key, const std::function<void(Reader&, std::size_t)>& read, std::size_t* count) {
    if (!Has(key)) return;
    const json& v = j_.at(key);
    if (!v.is_array()) throw ScenarioError(file_, Field(key), "must be an array, got " + v.dump());
    *count = v.size();
    for (std::size_t i = 0; i < v.size(); ++i) {
      Reader child(v[i], Field(key) + "[" + std::to_string(i) + "]", file_);
      read(child, i);
      child.Finish();
    }
  }
  void Finish() const {
    for (auto it = j_.begin(); it != j_.end(); ++it)
      if (!used_.count(it.key())) throw ScenarioError(file_, Field(it.key()), "unknown field");
  }

 private:
  bool Has(const char* key) {
    if (!j_.contains(key)) return false;
    used_.insert(key);
    return true;
  }
  const json& j_;
  std::string path_;
  const std::string& file_;
  std::set<std::string> used_;
};

void ReadMotionNoise(Reader& r, MotionNoise* n) {
  r.Number("along_fraction", &n->along_fraction);
  r.Number("lateral_per_command_m", &n->lateral_per_command_m);
  r.Number("lateral_fraction", &n->lateral_fraction);
  r.Number("heading_per_command_deg", &n->heading_per_command_rad, kDeg);
  r.Number("heading_per_m_deg", &n->heading_per_m_rad, kDeg);
  r.Number("heading_fraction_of_turn", &n->heading_fraction_of_turn);
}

json MotionNoiseJson(const MotionNoise& n) {
  return {{"along_fraction", n.along_fraction},
          {"lateral_per_command_m", n.lateral_per_command_m},
          {"lateral_fraction", n.lateral_fraction},
          {"heading_per_command_deg", n.heading_per_command_rad / kDeg},
          {"heading_per_m_deg", n.heading_per_m_rad / kDeg},
          {"heading_fraction_of_turn", n.heading_fraction_of_turn}};
}
}  // namespace

ScenarioError::ScenarioError(const std::string& file, const std::string& field, const std::string& problem)
    : ValidationError(file + ": " + field, problem) {}

void VehicleParams::Validate(const std::string& name) const {
  Finite(name, "wheelbase_m", wheelbase_m, wheelbase_m > 0.0, "must be > 0");
  Finite(name, "min_turn_radius_m", min_turn_radius_m, min_turn_radius_m > 0.0, "must be > 0");
  Finite(name, "speed_forward_mps", speed_forward_mps, speed_forward_mps > 0.0, "must be > 0");
  Finite(name, "speed_reverse_mps", speed_reverse_mps, speed_reverse_mps > 0.0, "must be > 0");
  Finite(name, "min_step_m", min_step_m, min_step_m >= 0.0, "must be >= 0");
  Finite(name, "stop_overhead_s", stop_overhead_s, stop_overhead_s >= 0.0, "must be >= 0");
}

void RenderParams::Validate(const std::string& name) const {
  Finite(name, "stripe_sigma_px", stripe_sigma_px, stripe_sigma_px > 0.2 && stripe_sigma_px < 20.0,
         "must be in (0.2, 20)");
  Finite(name, "peak_at_1m", peak_at_1m, peak_at_1m > 0.0, "must be > 0");
  Finite(name, "range_falloff_exponent", range_falloff_exponent, range_falloff_exponent >= 0.0, "must be >= 0");
  Finite(name, "speckle_contrast", speckle_contrast, speckle_contrast >= 0.0 && speckle_contrast < 1.0,
         "must be in [0, 1)");
  Finite(name, "speckle_correlation_px", speckle_correlation_px, speckle_correlation_px >= 0.0, "must be >= 0");
  Finite(name, "read_noise_dn", read_noise_dn, read_noise_dn >= 0.0, "must be >= 0");
  Finite(name, "ambient", ambient, ambient >= 0.0 && ambient <= 1.0, "must be in [0, 1]");
  Finite(name, "red_in_scene", red_in_scene, red_in_scene >= 0.0 && red_in_scene <= 1.0, "must be in [0, 1]");
}

void SceneParams::Validate(const std::string& name) const {
  Finite(name, "load_boxes", load_boxes, load_boxes >= 0 && load_boxes <= 50, "must be in [0, 50]");
  Finite(name, "load_overhang_max_m", load_overhang_max_m, load_overhang_max_m >= 0.0 && load_overhang_max_m < 0.5,
         "must be in [0, 0.5)");
  Finite(name, "load_drop_max_m", load_drop_max_m, load_drop_max_m >= 0.0 && load_drop_max_m < 0.1,
         "must be in [0, 0.1)");
  Finite(name, "red_distractors", red_distractors, red_distractors >= 0 && red_distractors <= 20, "must be in [0, 20]");
  Finite(name, "glints", glints, glints >= 0 && glints <= 50, "must be in [0, 50]");
  Finite(name, "wear_sigma_m", wear_sigma_m, wear_sigma_m >= 0.0 && wear_sigma_m < 0.02, "must be in [0, 0.02)");
}

Gaussian3 InitialUncertainty::Prior() const {
  Gaussian3 g;
  g.mean = nominal_X_VP.Vector();
  g.covariance = (half_range.array().square() / 3.0).matrix().asDiagonal();
  return g;
}

void InitialUncertainty::Validate(const std::string& name) const {
  const double v[3] = {half_range.x(), half_range.y(), half_range.z()};
  const char* f[3] = {"half_range[0]", "half_range[1]", "half_range[2]"};
  for (int i = 0; i < 3; ++i) Finite(name, f[i], v[i], v[i] > 0.0, "must be > 0");
  Finite(name, "nominal[0]", nominal_X_VP.x, nominal_X_VP.x > 0.0, "the pallet must lie ahead (x > 0)");
  Finite(name, "nominal[1]", nominal_X_VP.y, true, "");
  Finite(name, "nominal[2]", nominal_X_VP.theta, std::abs(nominal_X_VP.theta) < std::numbers::pi / 2, "|yaw| < 90 deg");
}

void Scenario::Validate() const {
  camera.Validate("camera");
  sensor_noise.Validate("sensor_noise");
  render.Validate("render");
  scene.Validate("scene");
  pallet.Validate("pallet");
  vehicle.Validate("vehicle");
  execution_noise.Validate("execution_noise");
  odometry_noise.Validate("odometry_noise");
  initial.Validate("initial");
  tolerance.Validate("goal.tolerance");
  Finite("goal", "docking_distance_m", docking_distance_m, docking_distance_m >= camera.min_range_m,
         "must be at least camera.min_range_m");
  Finite("", "accepted_failure_probability", accepted_failure_probability,
         accepted_failure_probability > 0.0 && accepted_failure_probability < 1.0, "must be in (0, 1)");
  Finite("", "max_frames_per_stop", max_frames_per_stop, max_frames_per_stop >= 1 && max_frames_per_stop <= 100,
         "must be in [1, 100]");
}

Scenario ParseScenario(const std::string& text, const std::string& origin) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    throw ScenarioError(origin, "(json)", std::string("not valid JSON: ") + e.what());
  }
  Scenario s;
  Reader r(j, "", origin);
  r.String("name", &s.name);
  r.Unsigned("seed", &s.seed);
  r.Object("camera", [&](Reader& c) {
    CameraParams& p = s.camera;
    c.Integer("width_px", &p.width_px);
    c.Integer("height_px", &p.height_px);
    c.Number("fps", &p.fps);
    c.Number("focal_px", &p.focal_px);
    bool cx = false, cy = false;
    double cxv = 0, cyv = 0;
    c.Number("cx_px", &cxv);
    c.Number("cy_px", &cyv);
    cx = j["camera"].contains("cx_px");
    cy = j["camera"].contains("cy_px");
    p.cx_px = cx ? cxv : 0.5 * (p.width_px - 1);
    p.cy_px = cy ? cyv : 0.5 * (p.height_px - 1);
    c.Number("baseline_m", &p.baseline_m);
    c.Number("tilt_deg", &p.tilt_rad, kDeg);
    c.Number("laser_height_m", &p.laser_height_m);
    c.Number("mount_x_m", &p.mount_x_m);
    c.Number("mount_y_m", &p.mount_y_m);
    c.Number("mount_yaw_deg", &p.mount_yaw_rad, kDeg);
    c.Number("min_range_m", &p.min_range_m);
    c.Number("max_range_m", &p.max_range_m);
  });
  r.Object("sensor_noise", [&](Reader& c) {
    SensorNoise& n = s.sensor_noise;
    c.Number("row_sigma_px", &n.row_sigma_px);
    c.Number("row_sigma_per_m_px", &n.row_sigma_per_m_px);
    c.Number("edge_sigma_px", &n.edge_sigma_px);
    c.Number("edge_sigma_depth_exponent", &n.edge_sigma_depth_exponent);
    c.Number("edge_sigma_ref_depth_m", &n.edge_sigma_ref_depth_m);
    c.Number("edge_pose_share", &n.edge_pose_share);
    c.Bool("calibration_error", &n.calibration_error);
    c.Object("calibration_sigma", [&](Reader& k) {
      k.Number("baseline_m", &n.baseline_sigma_m);
      k.Number("tilt_deg", &n.tilt_sigma_rad, kDeg);
      k.Number("focal_px", &n.focal_sigma_px);
      k.Number("yaw_deg", &n.yaw_sigma_rad, kDeg);
    });
  });
  r.Object("render", [&](Reader& c) {
    RenderParams& p = s.render;
    c.Number("stripe_sigma_px", &p.stripe_sigma_px);
    c.Number("peak_at_1m", &p.peak_at_1m);
    c.Number("range_falloff_exponent", &p.range_falloff_exponent);
    c.Number("speckle_contrast", &p.speckle_contrast);
    c.Number("speckle_correlation_px", &p.speckle_correlation_px);
    c.Number("read_noise_dn", &p.read_noise_dn);
    c.Number("ambient", &p.ambient);
    c.Number("red_in_scene", &p.red_in_scene);
    c.Bool("occluders_cut_stripe", &p.occluders_cut_stripe);
  });
  r.Object("scene", [&](Reader& c) {
    SceneParams& p = s.scene;
    c.Integer("load_boxes", &p.load_boxes);
    c.Number("load_overhang_max_m", &p.load_overhang_max_m);
    c.Number("load_drop_max_m", &p.load_drop_max_m);
    c.Integer("red_distractors", &p.red_distractors);
    c.Integer("glints", &p.glints);
    c.Number("wear_sigma_m", &p.wear_sigma_m);
  });
  r.Object("pallet", [&](Reader& c) {
    PalletDescription& p = s.pallet;
    std::size_t n = p.front_blocks.size();
    std::vector<Block> blocks = p.front_blocks;
    c.Array(
        "blocks",
        [&](Reader& b, std::size_t i) {
          if (blocks.size() <= i) blocks.resize(i + 1);
          b.Number("y_m", &blocks[i].center_y_m);
          b.Number("width_m", &blocks[i].width_m);
          b.Number("bevel_m", &blocks[i].bevel_m);
        },
        &n);
    blocks.resize(n);
    p.front_blocks = blocks;
    c.Number("block_height_m", &p.block_height_m);
    c.Number("block_depth_m", &p.block_depth_m);
    c.Numbers("row_x_m", &p.row_x_m, 0, {});
    c.Number("deck_thickness_m", &p.deck_thickness_m);
    c.Number("length_m", &p.length_m);
    c.Number("width_m", &p.width_m);
    c.Number("wear_sigma_m", &p.wear_sigma_m);
    c.Number("load_cover_probability", &p.load_cover_probability);
  });
  r.Object("vehicle", [&](Reader& c) {
    VehicleParams& v = s.vehicle;
    c.Number("wheelbase_m", &v.wheelbase_m);
    c.Number("min_turn_radius_m", &v.min_turn_radius_m);
    c.Number("speed_forward_mps", &v.speed_forward_mps);
    c.Number("speed_reverse_mps", &v.speed_reverse_mps);
    c.Number("min_step_m", &v.min_step_m);
    c.Number("stop_overhead_s", &v.stop_overhead_s);
  });
  r.Object("execution_noise", [&](Reader& c) { ReadMotionNoise(c, &s.execution_noise); });
  r.Object("odometry_noise", [&](Reader& c) { ReadMotionNoise(c, &s.odometry_noise); });
  r.Object("initial", [&](Reader& c) {
    std::vector<double> v;
    c.Numbers("nominal", &v, 3, {1.0, 1.0, kDeg});
    if (!v.empty()) s.initial.nominal_X_VP = {v[0], v[1], v[2]};
    v.clear();
    c.Numbers("half_range", &v, 3, {1.0, 1.0, kDeg});
    if (!v.empty()) s.initial.half_range = {v[0], v[1], v[2]};
  });
  r.Object("goal", [&](Reader& c) {
    c.Number("docking_distance_m", &s.docking_distance_m);
    c.Object("tolerance", [&](Reader& t) {
      t.Number("x_m", &s.tolerance.x_m);
      t.Number("y_m", &s.tolerance.y_m);
      t.Number("theta_deg", &s.tolerance.theta_rad, kDeg);
    });
  });
  r.Number("accepted_failure_probability", &s.accepted_failure_probability);
  r.Integer("max_frames_per_stop", &s.max_frames_per_stop);
  r.Finish();
  try {
    s.Validate();
  } catch (const ValidationError& e) {
    throw ScenarioError(origin, e.field(), std::string(e.what()).substr(e.field().size() + 2));
  }
  return s;
}

Scenario LoadScenario(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw ScenarioError(file.string(), "(file)", "cannot be opened");
  std::stringstream ss;
  ss << in.rdbuf();
  return ParseScenario(ss.str(), file.string());
}

std::string ScenarioToJson(const Scenario& s) {
  json blocks = json::array();
  for (const Block& b : s.pallet.front_blocks)
    blocks.push_back({{"y_m", b.center_y_m}, {"width_m", b.width_m}, {"bevel_m", b.bevel_m}});
  const auto& c = s.camera;
  const auto& n = s.sensor_noise;
  const auto& rp = s.render;
  const auto& sc = s.scene;
  const auto& v = s.vehicle;
  json j = {
      {"name", s.name},
      {"seed", s.seed},
      {"camera",
       {{"width_px", c.width_px}, {"height_px", c.height_px}, {"fps", c.fps}, {"focal_px", c.focal_px},
        {"cx_px", c.cx_px}, {"cy_px", c.cy_px}, {"baseline_m", c.baseline_m}, {"tilt_deg", c.tilt_rad / kDeg},
        {"laser_height_m", c.laser_height_m}, {"mount_x_m", c.mount_x_m}, {"mount_y_m", c.mount_y_m},
        {"mount_yaw_deg", c.mount_yaw_rad / kDeg}, {"min_range_m", c.min_range_m}, {"max_range_m", c.max_range_m}}},
      {"sensor_noise",
       {{"row_sigma_px", n.row_sigma_px},
        {"row_sigma_per_m_px", n.row_sigma_per_m_px},
        {"edge_sigma_px", n.edge_sigma_px},
        {"edge_sigma_depth_exponent", n.edge_sigma_depth_exponent},
        {"edge_sigma_ref_depth_m", n.edge_sigma_ref_depth_m},
        {"edge_pose_share", n.edge_pose_share},
        {"calibration_error", n.calibration_error},
        {"calibration_sigma",
         {{"baseline_m", n.baseline_sigma_m}, {"tilt_deg", n.tilt_sigma_rad / kDeg}, {"focal_px", n.focal_sigma_px},
          {"yaw_deg", n.yaw_sigma_rad / kDeg}}}}},
      {"render",
       {{"stripe_sigma_px", rp.stripe_sigma_px}, {"peak_at_1m", rp.peak_at_1m},
        {"range_falloff_exponent", rp.range_falloff_exponent}, {"speckle_contrast", rp.speckle_contrast},
        {"speckle_correlation_px", rp.speckle_correlation_px}, {"read_noise_dn", rp.read_noise_dn},
        {"ambient", rp.ambient}, {"red_in_scene", rp.red_in_scene}}},
      {"scene",
       {{"load_boxes", sc.load_boxes}, {"load_overhang_max_m", sc.load_overhang_max_m},
        {"load_drop_max_m", sc.load_drop_max_m}, {"red_distractors", sc.red_distractors}, {"glints", sc.glints},
        {"wear_sigma_m", sc.wear_sigma_m}}},
      {"pallet",
       {{"blocks", blocks}, {"block_height_m", s.pallet.block_height_m}, {"block_depth_m", s.pallet.block_depth_m},
        {"row_x_m", s.pallet.row_x_m}, {"deck_thickness_m", s.pallet.deck_thickness_m},
        {"length_m", s.pallet.length_m}, {"width_m", s.pallet.width_m},
        {"wear_sigma_m", s.pallet.wear_sigma_m}, {"load_cover_probability", s.pallet.load_cover_probability}}},
      {"vehicle",
       {{"wheelbase_m", v.wheelbase_m}, {"min_turn_radius_m", v.min_turn_radius_m},
        {"speed_forward_mps", v.speed_forward_mps}, {"speed_reverse_mps", v.speed_reverse_mps},
        {"min_step_m", v.min_step_m}, {"stop_overhead_s", v.stop_overhead_s}}},
      {"execution_noise", MotionNoiseJson(s.execution_noise)},
      {"odometry_noise", MotionNoiseJson(s.odometry_noise)},
      {"initial",
       {{"nominal", {s.initial.nominal_X_VP.x, s.initial.nominal_X_VP.y, s.initial.nominal_X_VP.theta / kDeg}},
        {"half_range", {s.initial.half_range.x(), s.initial.half_range.y(), s.initial.half_range.z() / kDeg}}}},
      {"goal",
       {{"docking_distance_m", s.docking_distance_m},
        {"tolerance", {{"x_m", s.tolerance.x_m}, {"y_m", s.tolerance.y_m}, {"theta_deg", s.tolerance.theta_rad / kDeg}}}}},
      {"accepted_failure_probability", s.accepted_failure_probability},
      {"max_frames_per_stop", s.max_frames_per_stop}};
  // Written only when set: the default frames keep the fingerprint they had before it.
  if (rp.occluders_cut_stripe) j["render"]["occluders_cut_stripe"] = true;
  return j.dump(2);
}

}  // namespace palletdock
