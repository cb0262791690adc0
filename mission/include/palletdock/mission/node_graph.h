/// @file
/// The closed loop wired as palletdock's ZeroMQ node graph (issue 8): the simulated
/// vehicle, perception, estimator and planner nodes of palletdock::nodes, connected
/// over inproc:// endpoints in one process, exchanging the protobuf messages of
/// docs/protocol.md:
///
///     vehicle --Frame--> perception --Observation--> estimator --Belief--> planner
///        ^                   ^  (ROI prior)               |  ^                |
///        |                   +-------- Belief ------------+  +-- Odometry --+ |
///        +------------------------------ PostureCommand ---------------------+
///
/// The graph runs in deterministic lockstep on the simulated mission clock: each
/// message is waited for before the next one is sent, so every node sees exactly the
/// inputs the direct-call wiring (RunMission) gives its library, in the same order. The
/// mission's bookkeeping (steps, limits, verdict on the truth) is the same code as
/// RunMission's, and for the same scenario and seed the two give the same trajectory
/// and outcome bit for bit (tests/mission/node_graph_test.cpp). The step records'
/// observations are those that travelled, without perception's laser points (which the
/// wire does not carry).
#pragma once

#include <chrono>
#include <cstdint>

#include "palletdock/mission/mission.h"

namespace palletdock::mission {

struct NodeGraphOptions {
  MissionOptions mission{};
  /// The planner node's belief deadline in mission seconds. In the loop the newest
  /// belief at a plan is one frame period old, or one stop overhead plus a frame period
  /// after a posture without frames; beyond this the planner commands a stop.
  double belief_deadline_s{5.0};
  /// How long the graph waits (wall clock) for one message before it gives up with an
  /// error: a message lost between two nodes is a failure, never a silent difference.
  std::chrono::milliseconds message_timeout{10000};
};

/// Statistics of the messages the graph's nodes exchanged.
struct NodeGraphStats {
  std::uint64_t frames{0};
  std::uint64_t observations{0};
  std::uint64_t beliefs{0};
  std::uint64_t commands{0};
  std::uint64_t plans{0};
  std::uint64_t odometry{0};
  std::uint64_t rejected{0};  ///< inbound messages any node rejected (0 in a correct run)
};

/// Runs one docking from the scenario's initial uncertainty, trial `seed`, over the node
/// graph. `stats`, when given, receives the message counts.
/// @throws ValidationError for a bad policy name or options; std::runtime_error if a
/// message does not arrive within options.message_timeout.
MissionResult RunMissionOnNodeGraph(const Scenario& scenario, std::uint64_t seed, const NodeGraphOptions& options,
                                    NodeGraphStats* stats = nullptr);

}  // namespace palletdock::mission
