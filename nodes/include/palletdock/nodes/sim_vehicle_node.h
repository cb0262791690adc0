/// @file
/// The simulated-vehicle node: a thin adapter over the simulator's Vehicle and
/// Renderer, standing in for the forklift and its range camera. It publishes the
/// camera's Frames and, after every motion, the vehicle's Odometry, and executes the
/// PostureCommands of the planner:
///  - DECISION_MEASURE / BACK_UP: drive to the posture (sim::Vehicle::Drive), then take
///    the posture's frames there; DECISION_DOCK: drive straight in, and the docking is over;
///  - DECISION_STOP: stand, and look once more after the stop overhead (a stop for a lost
///    track or a stale belief is followed by a new look, so the loop can recover);
///  - DECISION_ABORT: stand; the docking is over.
/// A command is executed once: a motion command only if it was computed from a belief
/// that includes the vehicle's latest frame (belief_sequence >= that frame's sequence)
/// and from another belief than the command executed last.
///
/// Two ways to run it: Tick() runs the vehicle on the node's clock (a service, with the
/// simulation time_scale times faster than real time), or a lockstep caller uses
/// TakeFrame(), TakeCommand(), Execute() and PublishOdometry() on its own clock.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <opencv2/core.hpp>
#include <string>
#include <zmq.hpp>

#include "palletdock/nodes/node.h"
#include "palletdock/sim/renderer.h"
#include "palletdock/sim/vehicle.h"

namespace palletdock::nodes {

struct SimVehicleNodeOptions {
  double fps{30.0};             ///< camera frame rate
  double stop_overhead_s{2.0};  ///< to stop, settle and start again at a posture
  double time_scale{1.0};       ///< Tick(): simulated seconds per real second
  bool drive{true};             ///< false: stand still and stream frames at fps (a camera only)
  int first_frames{1};          ///< frames taken where the vehicle starts

  /// @throws ValidationError naming the field (vehicle.fps, ...).
  void Validate() const;
};

struct SimVehicleNodeEndpoints {
  std::string commands{};    ///< connect: the planner's PostureCommand stream; empty: none (a camera only)
  std::string frames{};      ///< bind: the camera's Frame stream
  std::string odometry{};    ///< bind: the Odometry stream
  std::string heartbeats{};  ///< bind: Heartbeats; empty: none
};

/// How a docking the node drove ended (Tick() mode).
struct SimDockingState {
  bool over{false};
  std::string how{};                                  ///< "docked", "aborted"
  Eigen::Vector3d final_error{Eigen::Vector3d::Zero()};  ///< vehicle in the pallet frame after docking
};

class SimVehicleNode {
 public:
  /// `renderer` and `vehicle` must outlive the node. `X_WP` is the true pallet in the
  /// world; `frame_seed(i)` seeds the i-th frame's noise (i = 0, 1, ...).
  SimVehicleNode(zmq::context_t& context, NodeOptions options, SimVehicleNodeOptions vehicle_options,
                 const SimVehicleNodeEndpoints& endpoints, const sim::Renderer& renderer, sim::Vehicle& vehicle,
                 const Pose2& X_WP, std::function<std::uint64_t(std::uint64_t)> frame_seed);

  // ---- lockstep
  /// Renders the frame at the true pose, publishes it (sequence = frames so far + 1) and
  /// returns the image.
  cv::Mat TakeFrame(double time_s);
  /// The newest command received and not yet taken.
  std::optional<palletdock::v1::PostureCommand> TakeCommand();
  /// Drives for a motion command (a refused drive leaves the vehicle where it is); for
  /// stop and abort returns a refused result with the reason and does not move.
  sim::DriveResult Execute(const palletdock::v1::PostureCommand& command);
  /// Publishes the odometry of a driven motion, ending at `time_s`.
  void PublishOdometry(const sim::DriveResult& drive, double time_s, double duration_s);

  // ---- service
  /// Advances the vehicle's state machine on the node's clock (looking, waiting for a
  /// command, moving, over).
  void Tick();

  Node& node() { return node_; }
  const sim::Vehicle& vehicle() const { return vehicle_; }
  const Pose2& X_WP() const { return X_WP_; }
  std::uint64_t frames() const { return frame_sequence_; }
  std::uint64_t commands_received() const { return commands_received_; }
  std::uint64_t commands_executed() const { return commands_executed_; }
  const SimDockingState& docking() const { return docking_; }

 private:
  enum class State { kLooking, kWaiting, kMoving, kOver };
  void Look(int frames, double now_s);

  SimVehicleNodeOptions options_;
  const sim::Renderer& renderer_;
  sim::Vehicle& vehicle_;
  Pose2 X_WP_;
  std::function<std::uint64_t(std::uint64_t)> frame_seed_;
  Node node_;
  std::optional<Publisher<palletdock::v1::Frame>> frames_{};
  std::optional<Publisher<proto::OdometryReading>> odometry_{};
  std::optional<palletdock::v1::PostureCommand> pending_{};
  std::uint64_t frame_sequence_{0};
  std::uint64_t odometry_sequence_{0};
  std::uint64_t commands_received_{0};
  std::uint64_t commands_executed_{0};
  std::optional<std::pair<std::uint64_t, double>> executed_belief_{};
  // Tick() state
  State state_{State::kLooking};
  int frames_left_{0};
  double next_s_{0.0};
  std::optional<sim::DriveResult> moving_{};
  bool moving_docks_{false};
  SimDockingState docking_{};
};

}  // namespace palletdock::nodes
