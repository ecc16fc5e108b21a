#pragma once
// sightline::Soak: the closed-loop flight of sim/flight.hpp (by default the paper's NMPC, the
// attitude controller and the rigid-body plant) with faults injected at random times from a
// seeded Rng, checking every control step: the command is finite and inside [u_lb, u_ub], no
// exception escapes the controller, the status and the command source name what happened,
// and after a fault clears the controller is back to normal (solved, optimal) within
// SoakSettings::recovery_bound steps. Policy and figures: docs/reliability.md.
//
// The soak flies the same loop as a flight or a campaign: its faults enter through a wrapper
// around the controller (the state estimate, the detections, the target) and a
// PlantDisturbance (teleports, and the rescue of a vehicle that crashed or drifted away).
// Any Controller can be soaked (SoakSettings::controller); the faults that need the solver
// itself (tiny_budget, qp_failure, qp_and_fallback_failure) are given to the paper's NMPC only.
//
// Faults start only while the controller is normal (no fault active, recovery done), so every
// recovery is measured on its own. Everything except the step times is a function of the
// settings and the seed (with ipopt_fallback off and budget_us = 0: docs/reliability.md).
// Compiled into libsightline (src/sim/soak.cpp), so including this header does not
// instantiate the solver.

#include <algorithm>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <fmt/format.h>

#include "sightline/config.hpp"
#include "sightline/core/error.hpp"
#include "sightline/sim/controller.hpp"
#include "sightline/sim/scenario.hpp"
#include "sightline/solvers/solver_status.hpp"  // SoakReport counts per SolverStatus and CommandSource

namespace sightline {

/// What the soak injects. Durations in control steps are drawn per fault.
enum class SoakFault {
  nan_state,              ///< one state-estimate entry is NaN
  inf_state,              ///< one state-estimate entry is +-Inf
  absurd_state,           ///< one state-estimate entry is finite but absurd, +-10^[2, 20]
  obstacle_on_vehicle,    ///< an extra obstacle detected at the vehicle's centre
  obstacle_in_ellipsoid,  ///< an extra obstacle whose safety ellipsoid contains the vehicle
  obstacles_none,         ///< the obstacle count drops to 0
  obstacles_max,          ///< the obstacle count jumps to kMaxObstacles (boxes around the vehicle)
  obstacle_invalid,       ///< the detector reports a NaN obstacle: the setter must reject it
  target_behind,          ///< the target 3 m behind the camera
  target_at_camera,       ///< the target at the camera centre of the state estimate
  teleport,               ///< the plant jumps to a random pose and velocity (one step)
  tiny_budget,            ///< the solver's time budget is 1 us and the first QP fails
  qp_failure,             ///< every QP reports failure (inject_failures, solvers/fault_injection.hpp)
  qp_and_fallback_failure,///< every QP and every Ipopt fallback report failure
};
inline constexpr int kSoakFaultKinds = 14;

[[nodiscard]] constexpr std::string_view to_string(SoakFault f) noexcept {
  switch (f) {
    case SoakFault::nan_state: return "nan_state";
    case SoakFault::inf_state: return "inf_state";
    case SoakFault::absurd_state: return "absurd_state";
    case SoakFault::obstacle_on_vehicle: return "obstacle_on_vehicle";
    case SoakFault::obstacle_in_ellipsoid: return "obstacle_in_ellipsoid";
    case SoakFault::obstacles_none: return "obstacles_none";
    case SoakFault::obstacles_max: return "obstacles_max";
    case SoakFault::obstacle_invalid: return "obstacle_invalid";
    case SoakFault::target_behind: return "target_behind";
    case SoakFault::target_at_camera: return "target_at_camera";
    case SoakFault::teleport: return "teleport";
    case SoakFault::tiny_budget: return "tiny_budget";
    case SoakFault::qp_failure: return "qp_failure";
    case SoakFault::qp_and_fallback_failure: return "qp_and_fallback_failure";
  }
  return "unknown";
}

/// What a step can get wrong; each counts as a violation.
enum class SoakViolation {
  non_finite_command,  ///< a NaN or Inf entry in the command
  out_of_bounds,       ///< a command entry outside [u_lb, u_ub]
  exception,           ///< the controller's step threw
  wrong_status,        ///< status/source inconsistent, or not what the fault implies
  not_recovered,       ///< not solved + optimal within recovery_bound steps after a fault cleared
  setter_accepted,     ///< an invalid detection was not refused (invalid_input), or reached the problem
};
inline constexpr int kSoakViolationKinds = 6;

[[nodiscard]] constexpr std::string_view to_string(SoakViolation v) noexcept {
  switch (v) {
    case SoakViolation::non_finite_command: return "non_finite_command";
    case SoakViolation::out_of_bounds: return "out_of_bounds";
    case SoakViolation::exception: return "exception";
    case SoakViolation::wrong_status: return "wrong_status";
    case SoakViolation::not_recovered: return "not_recovered";
    case SoakViolation::setter_accepted: return "setter_accepted";
  }
  return "unknown";
}

struct SoakSettings {
  std::int64_t steps = 1000000;   ///< control steps [-]
  std::uint64_t seed = 1;         ///< faults, goals, noise and teleports
  double fault_rate = 0.05;       ///< probability that a fault starts at a normal step [-]
  int max_fault_steps = 20;       ///< a fault lasts 1..this many control steps [-]
  int recovery_bound = 50;        ///< steps after a fault clears within which the step must be normal [-]
  double budget_us = 0.0;         ///< wall-clock budget per control step [us] (RtiSettings::time_budget_us); 0 = none
  bool ipopt_fallback = SIGHTLINE_HAS_IPOPT;  ///< RtiSettings::ipopt_fallback
  double rescue_distance = 20.0;  ///< [m] from the goal: the plant is reset to hover at the goal
  Scenario scenario = default_scenario();  ///< vehicle, camera, target, boxes, tuning, goal sampler
  /// The controller to soak, built once for `scenario` as the soak flies it (goals sampled);
  /// empty: the paper's NMPC with budget_us and ipopt_fallback.
  ControllerFactory controller;

  void validate() const {
    if (steps < 1) throw InvalidArgument("SoakSettings.steps", fmt::format("{}", steps), "must be >= 1");
    check::in_range("SoakSettings.fault_rate", fault_rate, 0.0, 1.0);
    if (max_fault_steps < 1)
      throw InvalidArgument("SoakSettings.max_fault_steps", fmt::format("{}", max_fault_steps), "must be >= 1");
    if (recovery_bound < 0)
      throw InvalidArgument("SoakSettings.recovery_bound", fmt::format("{}", recovery_bound), "must be >= 0");
    check::non_negative("SoakSettings.budget_us", budget_us);
    check::positive("SoakSettings.rescue_distance", rescue_distance);
    scenario.validate();
  }
};

/// Percentiles of a sample (nearest rank); all zero for an empty sample.
struct SoakPercentiles {
  double p50 = 0.0, p99 = 0.0, p999 = 0.0, max = 0.0;
};

[[nodiscard]] SoakPercentiles soak_percentiles(std::vector<double> v);

struct SoakReport {
  std::int64_t steps = 0;
  std::array<std::int64_t, kSoakFaultKinds> faults{};       ///< injected, per kind
  std::array<std::int64_t, kSoakFaultKinds> fault_steps{};  ///< control steps with the fault active
  std::array<int, kSoakFaultKinds> recovery_max{};          ///< worst recovery per kind [steps]
  std::array<std::int64_t, kSoakViolationKinds> violations{};
  std::vector<std::string> first_violations;  ///< the first few, with step and fault
  std::vector<int> recovery_steps;            ///< one per cleared fault: steps until normal
  std::array<std::int64_t, 6> status_counts{};  ///< per SolverStatus
  std::array<std::int64_t, 4> source_counts{};  ///< per CommandSource
  std::int64_t rescues = 0;       ///< plant reset to hover after a crash or drift
  std::int64_t goals = 0;         ///< goals given
  int recovery_bound = 0;
  double budget_us = 0.0;
  std::int64_t budget_hits = 0;   ///< steps (outside tiny_budget faults) longer than budget_us
  double budget_overrun_max_us = 0.0;  ///< worst step time beyond budget_us [us]
  /// What the Ipopt fallback needed of the budget at the end (ShootingSolver::fallback_need_us)
  double fallback_need_us = 0.0;
  SoakPercentiles step_us;        ///< wall time of the controller's step (the NMPC: prepare() + feedback()) [us]
  std::uint64_t fingerprint = 0;  ///< FNV-1a of every command's bits, status and source

  [[nodiscard]] std::int64_t total_violations() const {
    std::int64_t n = 0;
    for (auto v : violations) n += v;
    return n;
  }
  [[nodiscard]] std::int64_t total_faults() const {
    std::int64_t n = 0;
    for (auto v : faults) n += v;
    return n;
  }
  [[nodiscard]] int recovery_median() const {
    if (recovery_steps.empty()) return 0;
    std::vector<int> r = recovery_steps;
    std::nth_element(r.begin(), r.begin() + static_cast<std::ptrdiff_t>(r.size() / 2), r.end());
    return r[r.size() / 2];
  }
  [[nodiscard]] int recovery_worst() const {
    return recovery_steps.empty() ? 0 : *std::max_element(recovery_steps.begin(), recovery_steps.end());
  }
};

/// The soak. Construct (validates, builds the solver), then run() once.
class Soak {
 public:
  /// Validates the settings (InvalidArgument naming the field) and builds the controller.
  explicit Soak(const SoakSettings& settings);
  ~Soak();
  Soak(Soak&&) noexcept;
  Soak& operator=(Soak&&) noexcept;
  Soak(const Soak&) = delete;
  Soak& operator=(const Soak&) = delete;

  /// Runs every step and returns the counts.
  SoakReport run();
  [[nodiscard]] const SoakSettings& settings() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The report as Markdown: the headline figures, then one row per fault kind.
[[nodiscard]] std::string soak_markdown(const SoakReport& r);

/// The report as CSV: `figure,value` lines, one per figure and fault kind.
[[nodiscard]] std::string soak_csv(const SoakReport& r);

}  // namespace sightline
