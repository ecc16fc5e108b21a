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
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "sightline/sim/controller.hpp"
#include "sightline/sim/metrics.hpp"
#include "sightline/sim/multirotor_plant.hpp"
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

/// Moves the plant during a flight, for robustness tests that put the vehicle where it did not
/// fly (the soak's teleports, and its rescues after a crash: sim/soak.hpp). Asked at the start
/// of every control step, after the step's goal is given and before anything is measured.
class PlantDisturbance {
 public:
  virtual ~PlantDisturbance() = default;
  /// The state to put the plant in at control step `step`, or nothing to leave it.
  [[nodiscard]] virtual std::optional<MultirotorState> move(std::int64_t step, const Goal& goal,
                                                           const MultirotorPlant& plant) = 0;
};

/// How run() keeps what it records.
struct FlightRunOptions {
  /// Hold every StepRecord in FlightLog::steps (256 bytes a step). Without, the steps
  /// go to the observers only (e.g. FlightCsvWriter streaming them to a file) and the log
  /// keeps the goals, the spawns and the metrics, which are the same either way; the flight
  /// then holds 8 bytes a step (the compute times, for the percentiles).
  bool keep_steps = true;
  /// Stop after this many control steps (< 0: fly every goal). The metrics are those of the
  /// steps flown; a goal whose period was not over is not a timeout.
  std::int64_t max_steps = -1;
  /// Stop at the first failure (a flight's verdict). Without, the flight goes on through
  /// failures, as a soak does: the log's failure is still the first, a non-finite command is
  /// replaced by the hover command for the plant, and nothing brings back a vehicle that
  /// crashed or drifted away unless a PlantDisturbance does.
  bool stop_at_failure = true;
};

/// One flight of a scenario with a seed. Construct, then run() once.
class Flight {
 public:
  /// Validates the scenario (InvalidArgument naming the field), draws its scene from the seed
  /// when scene.sampler is random (scenario_for_flight) and builds the paper's NMPC.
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
  /// `disturbance` may move the plant at every control step of run(); it must outlive run().
  /// One at most: a second call replaces the first.
  void set_disturbance(PlantDisturbance& disturbance);
  /// Flies every goal (or options.max_steps); stops at the first failure. Returns the log
  /// with its metrics (and its steps, unless options.keep_steps is off).
  FlightLog run(const FlightRunOptions& options = {});
  /// Control steps run() flies when nothing fails: goals x goals.period / control_period.
  [[nodiscard]] std::int64_t planned_steps() const noexcept;
  /// The scenario as flown: a random scene's boxes as drawn, as a fixed obstacles list.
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

/// Legal but suspicious tunings, told apart by what a flight measured: more than
/// kFallbackWarnFraction of the steps not from their own QP, or the target's average image
/// error beyond the image's half-diagonal (out of view most of the time). One sentence each,
/// naming the fields to look at; empty when nothing stands out. Not errors: the flight is legal.
[[nodiscard]] std::vector<std::string> tuning_warnings(const Scenario& scenario, const FlightMetrics& metrics);
inline constexpr double kFallbackWarnFraction = 0.05;

/// Flies the first kPreflightSteps control steps of the flight `seed` (the paper's NMPC, or
/// `factory`'s controller) and warns if any of them did not come from its own QP: a weight or
/// a step length that makes the first solves fail shows before a long flight or campaign.
[[nodiscard]] std::vector<std::string> preflight_warnings(const Scenario& scenario, std::uint64_t seed,
                                                          const ControllerFactory& factory = {});
inline constexpr std::int64_t kPreflightSteps = 10;

/// The header line of flight_csv() (with its newline).
[[nodiscard]] std::string flight_csv_header();
/// Appends one step's line of flight_csv() to `out`; `goal` is the step's goal.
void append_flight_csv_row(std::string& out, const StepRecord& step, const Goal& goal);

/// Streams the per-step log to a file as the flight runs: the same bytes as flight_csv(),
/// for flights too long to hold (FlightRunOptions::keep_steps = false). Throws
/// std::runtime_error naming the path when it cannot be opened or written.
class FlightCsvWriter final : public FlightObserver {
 public:
  explicit FlightCsvWriter(const std::string& path);
  ~FlightCsvWriter() override;
  FlightCsvWriter(const FlightCsvWriter&) = delete;
  FlightCsvWriter& operator=(const FlightCsvWriter&) = delete;
  void on_goal(const GoalRecord& goal) override;
  void on_step(const StepRecord& step) override;
  /// Writes what is buffered and closes the file; throws if any write failed.
  void close();

 private:
  static constexpr std::size_t kFlushBytes = std::size_t{1} << 20;
  std::string path_;
  std::FILE* file_ = nullptr;
  std::string buffer_;
  Goal goal_{};  // the goal given last: every step is of it
  bool failed_ = false;
  void flush();
};

/// One line: the flight's verdict and metrics.
[[nodiscard]] std::string flight_summary(const FlightLog& log);

}  // namespace sightline
