#pragma once
// The flight replay: one self-contained HTML file that replays a flight in 3D in a browser,
// offline from a file:// URL (three.js r159 inlined): the boxes and their safety ellipsoids,
// the vehicle and its attitude, the planned horizon, the moving cube and its path, the goals,
// the target; the camera image with the target's track; a timeline with each step's figures.
// The page's sources are src/sim/replay/ (embedded into libsightline at build time); what it
// shows and how it is tested: docs/replay.md. Not for the control loop: it allocates freely.

#include <iosfwd>
#include <vector>

#include "sightline/core/types.hpp"
#include "sightline/sim/controller.hpp"
#include "sightline/sim/flight.hpp"
#include "sightline/sim/metrics.hpp"
#include "sightline/sim/scenario.hpp"

namespace sightline {

/// The controller's plan at every control step: `nodes` positions a step, step after step
/// (positions[k * nodes + j] is node j of step k). Steps of a controller without a plan hold
/// NaN. Empty (nodes 0): the replay shows no horizon.
struct FlightPlans {
  int nodes = 0;
  double node_dt = 0.0;              ///< [s] time between nodes
  std::vector<Vector3> positions;    ///< [m]
};

/// Records the plan as a flight flies: after each step, the controller's planned_position()
/// at 0, dt, ..., horizon x dt (the shooting nodes of the scenario's NMPC). Add it to the
/// Flight whose controller it is given (Flight::add_observer); 264 bytes a step for N = 10.
class PlanRecorder final : public FlightObserver {
 public:
  PlanRecorder(const Controller& controller, const Scenario& scenario);
  void on_step(const StepRecord& step) override;
  [[nodiscard]] const FlightPlans& plans() const noexcept { return plans_; }

 private:
  const Controller* controller_;
  FlightPlans plans_;
};

/// Writes the replay page of the flight `log` of `scenario` to `out`, with `plans` (from a
/// PlanRecorder of the same flight, or empty). The log must hold its steps
/// (FlightRunOptions::keep_steps; InvalidArgument naming log.steps otherwise); InvalidArgument
/// naming `plans` if its size does not match the log's steps. Throws std::runtime_error if the
/// stream fails. The page is about 0.7 MB plus 0.4 kB a step (N = 10). The boxes shown are the
/// scenario's, or with scene.sampler random the flight's own (FlightLog::obstacles).
void write_replay_html(std::ostream& out, const Scenario& scenario, const FlightLog& log,
                       const FlightPlans& plans = {});

}  // namespace sightline
