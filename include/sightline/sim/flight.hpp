#pragma once
// The closed-loop flight: a Controller (by default the paper's NMPC, RtiSolver on PaperOcp) at
// controller.control_period (100 Hz), the attitude controller and the rigid-body plant at
// durations.plant_dt (1 kHz) between control steps, goals given every goals.period, the
// dynamic obstacle spawned on the planned path, noise on the state estimate and on every
// obstacle detection. Everything random comes from the flight's seed, so a flight is
// reproducible bit for bit (its compute times are not). Protocol: docs/experiments.md.
// Compiled into libsightline (src/sim/flight.cpp), so including this header does not
// instantiate the solver.

#include <cstdint>
#include <memory>
#include <string>

#include "sightline/sim/controller.hpp"
#include "sightline/sim/metrics.hpp"
#include "sightline/sim/scenario.hpp"
#include "sightline/sim/scenario_problem.hpp"

namespace sightline {

/// Sees the flight as it happens (each call after the loop has recorded the event in the log).
class FlightObserver {
 public:
  virtual ~FlightObserver() = default;
  virtual void on_goal(const GoalRecord& goal) { (void)goal; }
  virtual void on_spawn(const SpawnRecord& spawn) { (void)spawn; }
  virtual void on_step(const StepRecord& step) { (void)step; }
};

/// One flight of a scenario with a seed. Construct, then run() once.
class Flight {
 public:
  /// Validates the scenario (InvalidArgument naming the field) and builds the paper's NMPC.
  Flight(const Scenario& scenario, std::uint64_t seed);
  /// The same with another controller (not null; InvalidArgument otherwise).
  Flight(const Scenario& scenario, std::uint64_t seed, std::unique_ptr<Controller> controller);
  ~Flight();
  Flight(Flight&&) noexcept;
  Flight& operator=(Flight&&) noexcept;
  Flight(const Flight&) = delete;
  Flight& operator=(const Flight&) = delete;

  /// `observer` is told of every goal, spawn and step of run(); it must outlive run().
  void add_observer(FlightObserver& observer);
  /// Flies every goal; stops at the first failure. Returns the log with its metrics.
  FlightLog run();
  [[nodiscard]] const Scenario& scenario() const noexcept;
  [[nodiscard]] Controller& controller() noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// One flight of `scenario` with `seed`: the paper's NMPC, or the controller `factory` builds
/// for the scenario.
[[nodiscard]] FlightLog fly(const Scenario& scenario, std::uint64_t seed);
[[nodiscard]] FlightLog fly(const Scenario& scenario, std::uint64_t seed, const ControllerFactory& factory);

/// The per-step log as CSV (one header line, one line per step). Compute times make it
/// differ between runs; everything else is a function of the scenario and the seed.
[[nodiscard]] std::string flight_csv(const FlightLog& log);

/// One line: the flight's verdict and metrics.
[[nodiscard]] std::string flight_summary(const FlightLog& log);

}  // namespace sightline
