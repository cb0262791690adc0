#include "command_registry.h"

#include <cmath>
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

}  // namespace palletdock::apps
