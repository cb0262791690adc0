// palletdock: the command-line entry point. Each subcommand lives in apps/commands/.
#include <CLI/CLI.hpp>
#include <glog/logging.h>

#include <exception>
#include <iostream>

#include "command_registry.h"

int main(int argc, char** argv) {
  // Ceres logs through glog; its one message in normal use is ceres::Covariance's "near
  // rank deficient" when a hypothesis's features do not determine its pose, which
  // perception already reports (status unobservable, with the reason). Fatal only.
  FLAGS_minloglevel = google::GLOG_FATAL;
  google::InitGoogleLogging(argv[0]);
  CLI::App app{"palletdock: tolerance-controlled docking of a forklift into a pallet seen by a range camera"};
  app.require_subcommand(1);
  int exit_code = 0;
  palletdock::apps::SetupCommands(app, &exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::cerr << "palletdock: error: " << e.what() << "\n";
    return 1;
  }
  return exit_code;
}
