/// @file
/// Subcommands of the `palletdock` CLI register themselves here, one file each in
/// apps/commands/, so the executable stays thin: parse, load, call the libraries.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

namespace palletdock::apps {

/// Adds its subcommand to the app; the callback it sets runs the command and returns
/// the process exit code through `exit_code`.
using CommandSetup = std::function<void(CLI::App& app, int* exit_code)>;

/// Registers a subcommand at static-initialisation time.
struct CommandRegistration {
  CommandRegistration(const std::string& name, CommandSetup setup);
};

/// Adds every registered subcommand, in name order.
void SetupCommands(CLI::App& app, int* exit_code);

/// "1,1.5,2" -> {1, 1.5, 2}: comma-separated positive ranges in metres.
/// @throws ValidationError naming `field` and the item that is not one.
std::vector<double> ParseRanges(const std::string& text, const std::string& field);

}  // namespace palletdock::apps
