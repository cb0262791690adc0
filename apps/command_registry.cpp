#include "command_registry.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>

#include "palletdock/model/gaussian.h"

namespace palletdock::apps {
namespace {
std::map<std::string, CommandSetup>& Registry() {
  static std::map<std::string, CommandSetup> registry;
  return registry;
}
}  // namespace

CommandRegistration::CommandRegistration(const std::string& name, CommandSetup setup) {
  Registry().emplace(name, std::move(setup));
}

void SetupCommands(CLI::App& app, int* exit_code) {
  for (auto& [name, setup] : Registry()) setup(app, exit_code);
}

std::vector<double> ParseRanges(const std::string& text, const std::string& field) {
  std::vector<double> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    double v = std::nan("");
    try {
      v = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != item.size() || !std::isfinite(v) || v <= 0.0)
      throw ValidationError(field, "\"" + item + "\" is not a positive range in metres");
    out.push_back(v);
  }
  if (out.empty()) throw ValidationError(field, "empty");
  return out;
}

void AddPosedFramesOptions(CLI::App* cmd, PosedFramesOptions* o, const std::string& frames_help,
                           const std::string& seed_help) {
  cmd->add_option("--scenario", o->scenario, "scenario file")->capture_default_str();
  cmd->add_option("--ranges", o->ranges, "comma-separated ranges, m")->capture_default_str();
  cmd->add_option("--frames", o->frames, frames_help)->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--lateral", o->lateral_m, "lateral offset of the pallet, m")->capture_default_str();
  cmd->add_option("--yaw", o->yaw_deg, "pallet yaw, deg")->capture_default_str();
  cmd->add_option("--seed", o->seed, seed_help)->capture_default_str();
  cmd->add_option("--json", o->json_out, "also write the results as JSON");
}

void WriteOutputFile(const std::string& path, const std::string& text, const std::string& field) {
  std::ofstream out(path);
  out << text;
  if (!out) throw ValidationError(field, "cannot write '" + path + "'");
  std::printf("wrote %s\n", path.c_str());
}

}  // namespace palletdock::apps
