#include "command_registry.h"

#include <map>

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

}  // namespace palletdock::apps
