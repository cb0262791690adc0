#include "palletdock/nodes/sim_vehicle_node.h"

#include <algorithm>
#include <cmath>

#include "palletdock/nodes/perception_node.h"

namespace palletdock::nodes {
namespace v1 = palletdock::v1;

void SimVehicleNodeOptions::Validate() const {
  auto positive = [](double v, const char* field) {
    if (!std::isfinite(v) || v <= 0.0)
      throw ValidationError(std::string("vehicle.") + field, "must be positive and finite (" + FormatNumber(v) + ")");
  };
  positive(fps, "fps");
  positive(time_scale, "time_scale");
  if (!std::isfinite(stop_overhead_s) || stop_overhead_s < 0.0)
    throw ValidationError("vehicle.stop_overhead_s", "must be >= 0 (" + FormatNumber(stop_overhead_s) + ")");
  if (first_frames < 0) throw ValidationError("vehicle.first_frames", "must be >= 0 (" + std::to_string(first_frames) + ")");
}

SimVehicleNode::SimVehicleNode(zmq::context_t& context, NodeOptions options, SimVehicleNodeOptions vehicle_options,
                               const SimVehicleNodeEndpoints& e, const sim::Renderer& renderer, sim::Vehicle& vehicle,
                               const Pose2& X_WP, std::function<std::uint64_t(std::uint64_t)> frame_seed)
    : options_((vehicle_options.Validate(), vehicle_options)),
      renderer_(renderer),
      vehicle_(vehicle),
      X_WP_(X_WP),
      frame_seed_(std::move(frame_seed)),
      node_(context, std::move(options)) {
  frames_.emplace(node_.Advertise<v1::Frame>(streams::Frames(), e.frames));
  odometry_.emplace(node_.Advertise<proto::OdometryReading>(streams::Odometry(), e.odometry));
  if (!e.heartbeats.empty()) node_.EnableHeartbeat(e.heartbeats);
  if (!e.commands.empty())
    node_.Subscribe<v1::PostureCommand>(streams::PostureCommands(), e.commands, [this](const v1::PostureCommand& c) {
      ++commands_received_;
      pending_ = c;
    });
  frames_left_ = options_.first_frames;
}

cv::Mat SimVehicleNode::TakeFrame(double time_s) {
  const sim::RenderedFrame f = renderer_.Render(vehicle_.TrueRelativePose(X_WP_), frame_seed_(frame_sequence_));
  frames_->Publish(MakeFrame(f.image, ++frame_sequence_, time_s));
  return f.image;
}

std::optional<v1::PostureCommand> SimVehicleNode::TakeCommand() {
  std::optional<v1::PostureCommand> c;
  c.swap(pending_);
  return c;
}

sim::DriveResult SimVehicleNode::Execute(const v1::PostureCommand& c) {
  ++commands_executed_;
  executed_belief_ = {c.belief_sequence(), c.belief_time_s()};
  const bool moves = c.decision() == v1::DECISION_MEASURE || c.decision() == v1::DECISION_BACK_UP ||
                     c.decision() == v1::DECISION_DOCK;
  if (!moves) {
    sim::DriveResult standing;
    standing.status = sim::DriveStatus::kInvalidCommand;
    standing.reason = "not a motion command (" + std::string(v1::Decision_Name(c.decision())) + "): standing";
    standing.X_W_start = standing.X_W_end = vehicle_.TruePose();
    return standing;
  }
  return vehicle_.Drive(proto::FromProto(c.posture().target()));
}

void SimVehicleNode::PublishOdometry(const sim::DriveResult& d, double time_s, double duration_s) {
  proto::OdometryReading r;
  r.sequence = ++odometry_sequence_;
  r.time_s = time_s;
  r.u = d.odometry;
  r.covariance = d.odometry_covariance;
  r.path_length_m = d.path_length_m;
  r.duration_s = duration_s;
  odometry_->Publish(r);
}

void SimVehicleNode::Look(int frames, double now_s) {
  frames_left_ = frames;
  next_s_ = now_s;
  state_ = State::kLooking;
  if (frames == 0) {
    state_ = State::kWaiting;
    pending_.reset();
  }
}

void SimVehicleNode::Tick() {
  const double now = node_.Now();
  const double frame_period = 1.0 / options_.fps;
  switch (state_) {
    case State::kLooking:
      if (now < next_s_) return;
      TakeFrame(now);
      next_s_ = now + frame_period / (options_.drive ? options_.time_scale : 1.0);
      if (!options_.drive) return;  // a camera only: frames for ever
      if (--frames_left_ <= 0) {
        state_ = State::kWaiting;
        pending_.reset();
      }
      return;
    case State::kWaiting: {
      if (!pending_) return;
      const v1::PostureCommand c = *TakeCommand();
      if (c.decision() == v1::DECISION_STOP) {
        ++commands_executed_;
        moving_.reset();
        next_s_ = now + options_.stop_overhead_s / options_.time_scale;
        state_ = State::kMoving;
        return;
      }
      if (c.decision() == v1::DECISION_ABORT) {
        ++commands_executed_;
        docking_ = {true, "aborted: " + c.reason(), Eigen::Vector3d::Zero()};
        state_ = State::kOver;
        return;
      }
      // A motion command from a belief without the latest frame, or planned on the
      // belief the last executed command came from, is not for now.
      if (c.belief_sequence() < frame_sequence_) return;
      if (executed_belief_ && *executed_belief_ == std::make_pair(c.belief_sequence(), c.belief_time_s())) return;
      const sim::DriveResult d = Execute(c);
      moving_docks_ = c.decision() == v1::DECISION_DOCK;
      const int frames_there = moving_docks_ ? 0 : static_cast<int>(c.posture().frames());
      if (!d.ok()) {
        // Refused by the vehicle controller: it stands and looks as asked.
        if (moving_docks_) {
          docking_ = {true, "dock refused: " + d.reason, Eigen::Vector3d::Zero()};
          state_ = State::kOver;
          return;
        }
        Look(std::max(1, frames_there), now);  // look again, or it would wait for a command already given
        return;
      }
      moving_ = d;
      frames_left_ = frames_there;
      next_s_ = now + (d.duration_s + options_.stop_overhead_s) / options_.time_scale;
      state_ = State::kMoving;
      return;
    }
    case State::kMoving:
      if (now < next_s_) return;
      if (!moving_) {  // a stop: look once more
        Look(1, now);
        return;
      }
      PublishOdometry(*moving_, now, moving_->duration_s / options_.time_scale);
      moving_.reset();
      if (moving_docks_) {
        docking_ = {true, "docked", Inverse(vehicle_.TrueRelativePose(X_WP_)).Vector()};
        state_ = State::kOver;
        return;
      }
      Look(frames_left_, now);
      return;
    case State::kOver: return;
  }
}

}  // namespace palletdock::nodes
