#include "palletdock/model/belief_io.h"

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

namespace palletdock {

namespace {
using nlohmann::json;

[[noreturn]] void Fail(const std::string& origin, const std::string& field, const std::string& problem) {
  throw ValidationError(origin + ": " + field, problem);
}

double Number(const json& j, const std::string& origin, const std::string& field) {
  if (!j.is_number()) Fail(origin, field, "must be a number, got " + j.dump());
  return j.get<double>();
}
}  // namespace

GaussianMixture ParseBeliefJson(const std::string& text, const std::string& origin) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    Fail(origin, "(json)", std::string("not valid JSON: ") + e.what());
  }
  if (!j.is_object()) Fail(origin, "(top level)", "must be a JSON object");
  for (auto it = j.begin(); it != j.end(); ++it)
    if (it.key() != "components") Fail(origin, it.key(), "unknown field");
  if (!j.contains("components") || !j["components"].is_array()) Fail(origin, "components", "must be an array");
  GaussianMixture m;
  const json& cs = j["components"];
  for (std::size_t i = 0; i < cs.size(); ++i) {
    const std::string f = "components[" + std::to_string(i) + "]";
    const json& c = cs[i];
    if (!c.is_object()) Fail(origin, f, "must be an object");
    for (auto it = c.begin(); it != c.end(); ++it)
      if (it.key() != "weight" && it.key() != "mean" && it.key() != "covariance" && it.key() != "label")
        Fail(origin, f + "." + it.key(), "unknown field");
    MixtureComponent comp;
    if (!c.contains("weight")) Fail(origin, f + ".weight", "missing");
    comp.weight = Number(c["weight"], origin, f + ".weight");
    if (!c.contains("mean") || !c["mean"].is_array() || c["mean"].size() != 3)
      Fail(origin, f + ".mean", "must be an array of 3 numbers [x_m, y_m, theta_rad]");
    for (int k = 0; k < 3; ++k) comp.gaussian.mean(k) = Number(c["mean"][k], origin, f + ".mean[" + std::to_string(k) + "]");
    if (!c.contains("covariance") || !c["covariance"].is_array() || c["covariance"].size() != 3)
      Fail(origin, f + ".covariance", "must be a 3x3 array of numbers");
    for (int r = 0; r < 3; ++r) {
      const json& row = c["covariance"][r];
      if (!row.is_array() || row.size() != 3) Fail(origin, f + ".covariance[" + std::to_string(r) + "]", "must be 3 numbers");
      for (int k = 0; k < 3; ++k)
        comp.gaussian.covariance(r, k) =
            Number(row[k], origin, f + ".covariance[" + std::to_string(r) + "][" + std::to_string(k) + "]");
    }
    if (c.contains("label")) {
      if (!c["label"].is_string()) Fail(origin, f + ".label", "must be a string");
      comp.label = c["label"].get<std::string>();
    }
    m.components.push_back(comp);
  }
  try {
    m.Validate("belief");
  } catch (const ValidationError& e) {
    throw ValidationError(origin + ": " + e.field(), std::string(e.what()).substr(e.field().size() + 2));
  }
  return m;
}

GaussianMixture LoadBeliefJson(const std::string& file) {
  std::ifstream in(file);
  if (!in) Fail(file, "(file)", "cannot be opened");
  std::stringstream ss;
  ss << in.rdbuf();
  return ParseBeliefJson(ss.str(), file);
}

std::string BeliefToJson(const GaussianMixture& m) {
  json cs = json::array();
  for (const auto& c : m.components) {
    json cov = json::array();
    for (int r = 0; r < 3; ++r)
      cov.push_back({c.gaussian.covariance(r, 0), c.gaussian.covariance(r, 1), c.gaussian.covariance(r, 2)});
    json item = {{"weight", c.weight}, {"mean", {c.gaussian.mean(0), c.gaussian.mean(1), c.gaussian.mean(2)}}, {"covariance", cov}};
    if (!c.label.empty()) item["label"] = c.label;
    cs.push_back(item);
  }
  return json{{"components", cs}}.dump(2);
}

}  // namespace palletdock
