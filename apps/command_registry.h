/// @file
/// Subcommands of the `palletdock` CLI register themselves here, one file each in
/// apps/commands/, so the executable stays thin: parse, load, call the libraries.
#pragma once

#include <CLI/CLI.hpp>
#include <cstdint>
#include <functional>
#include <string>
#include <utility>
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

/// The options of a command that renders frames of a posed pallet (accuracy,
/// calibration-response): the scenario, the ranges, frames per range or case, the
/// pallet's lateral offset and yaw, the seed and a JSON output.
struct PosedFramesOptions {
  PosedFramesOptions(std::string default_ranges, int default_frames, std::uint64_t default_seed)
      : ranges(std::move(default_ranges)), frames(default_frames), seed(default_seed) {}
  std::string scenario{"scenarios/default.json"};
  std::string ranges{};
  int frames{1};
  double lateral_m{0.0};
  double yaw_deg{0.0};
  std::uint64_t seed{1};
  std::string json_out{};
};

/// Adds --scenario, --ranges, --frames, --lateral, --yaw, --seed and --json for `o`.
void AddPosedFramesOptions(CLI::App* cmd, PosedFramesOptions* o, const std::string& frames_help,
                           const std::string& seed_help);

/// Writes `text` to `path` and says so on stdout ("wrote PATH").
/// @throws ValidationError naming `field` when the file cannot be written.
void WriteOutputFile(const std::string& path, const std::string& text, const std::string& field);

/// "1,1.5,2" -> {1, 1.5, 2}: comma-separated positive ranges in metres.
/// @throws ValidationError naming `field` and the item that is not one.
std::vector<double> ParseRanges(const std::string& text, const std::string& field);

}  // namespace palletdock::apps
