#pragma once
// The interface the closed loop flies (sim/flight.hpp): anything that turns an observation
// into a multirotor command. The paper's NMPC is one (NmpcController, sim/nmpc_controller.hpp);
// a user's controller, or the NMPC on a user's problem, flies the same scenarios, campaigns
// and tools by implementing it.

#include <functional>
#include <memory>
#include <optional>
#include <span>

#include "sightline/core/environment.hpp"
#include "sightline/core/types.hpp"
#include "sightline/models/quadrotor_model.hpp"
#include "sightline/sim/scenario.hpp"
#include "sightline/solvers/solver_status.hpp"

namespace sightline {

/// What the controller is told at one control step. The spans point into the loop's storage
/// and are valid for the call only.
struct Observation {
  double t = 0.0;  ///< [s] time of the measurement
  /// The state estimate: noisy, and predicted over the compute delay when the scenario
  /// compensates (controller.delay_compensation).
  QuadrotorModel::State state = QuadrotorModel::State::Zero();
  Goal goal{};                       ///< the active goal
  bool new_goal = false;             ///< the goal changed at this step
  Vector3 target = Vector3::Zero();  ///< [m] target of interest
  /// This step's detections: the scenario's boxes in order, then the moving cube once seen.
  std::span<const Obstacle> obstacles;
};

/// What it answers. The command is applied to the plant as it is (a non-finite one ends the
/// flight as non_finite_command).
struct ControlResult {
  /// (t [m/s^2], roll and pitch commands [rad], yaw rate [rad/s])
  QuadrotorModel::Input command = QuadrotorModel::Input::Zero();
  SolverStatus status = SolverStatus::solved;
  CommandSource source = CommandSource::optimal;
  int qp_iterations = 0;     ///< [-] 0 for controllers without a QP
  SolverTimings timing{};    ///< [us] the controller's own breakdown, if it has one
  /// The start whose plan gave this step's command when the controller re-solved for an
  /// emergency (NmpcController with controller.emergency), none otherwise.
  EmergencyGuess emergency = EmergencyGuess::none;
};

class Controller {
 public:
  virtual ~Controller() = default;
  /// Before the first step of a flight, with the first observation (its goal is the start).
  virtual void reset(const Observation& first) = 0;
  /// One control step. Must not throw; must be allocation-free if the flight is to be.
  virtual const ControlResult& step(const Observation& obs) = 0;
  /// Where the controller plans to be `lead_time` seconds ahead, if it has a plan: the moving
  /// cube is spawned there (sim/scenario.hpp, DynamicObstacleSettings). Without one the loop
  /// uses the current position.
  [[nodiscard]] virtual std::optional<Vector3> planned_position(double lead_time) const {
    (void)lead_time;
    return std::nullopt;
  }
};

/// Builds a scenario's controller; campaigns call it once per flight (on worker threads).
using ControllerFactory = std::function<std::unique_ptr<Controller>(const Scenario&)>;

}  // namespace sightline
