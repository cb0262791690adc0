// palletdock scenario: loads a scenario file strictly and prints it with every
// default filled in, so a user sees exactly what a run will use.
#include <iostream>

#include "command_registry.h"
#include "palletdock/model/scenario.h"

namespace palletdock::apps {
namespace {

const CommandRegistration kRegistration("scenario", [](CLI::App& app, int* exit_code) {
  auto file = std::make_shared<std::string>("scenarios/default.json");
  CLI::App* cmd = app.add_subcommand("scenario", "check a scenario file and print it with every default filled in");
  cmd->add_option("--scenario", *file, "scenario file")->capture_default_str();
  cmd->callback([file, exit_code] {
    std::cout << ScenarioToJson(LoadScenario(*file)) << "\n";
    *exit_code = 0;
  });
});

}  // namespace
}  // namespace palletdock::apps
