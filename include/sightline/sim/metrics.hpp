#pragma once
// What a closed-loop flight records and what is measured from it: the per-step log, the
// collision verdict (the body of sim/collision_body.hpp against boxes and the ground), and the
// per-flight metrics of the paper's Tables I-II and Fig. 6. Definitions: docs/experiments.md.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string_view>
#include <vector>

#include "sightline/core/types.hpp"
#include "sightline/sim/collision_body.hpp"
#include "sightline/sim/scenario.hpp"
#include "sightline/solvers/solver_status.hpp"

namespace sightline {

/// The paper's flight phases (Sec. IV-C, Fig. 6).
enum class FlightPhase {
  planning,   ///< within durations.planning_window after a new goal
  steady,     ///< on the way, nothing new
  emergency,  ///< within durations.emergency_window after the dynamic obstacle appeared (has priority)
};
inline constexpr int kNumFlightPhases = 3;

[[nodiscard]] constexpr std::string_view to_string(FlightPhase p) noexcept {
  switch (p) {
    case FlightPhase::planning: return "planning";
    case FlightPhase::steady: return "steady";
    case FlightPhase::emergency: return "emergency";
  }
  return "unknown";
}

enum class FailureReason {
  none,
  obstacle_collision,  ///< the body sphere touched a static box
  dynamic_collision,   ///< the body sphere touched the moving cube
  ground_collision,    ///< the body sphere touched the ground after take-off (or the centre went below it)
  goal_timeout,        ///< a goal was not reached within goals.period
  non_finite_command,  ///< the controller returned NaN or infinity
};

[[nodiscard]] constexpr std::string_view to_string(FailureReason r) noexcept {
  switch (r) {
    case FailureReason::none: return "none";
    case FailureReason::obstacle_collision: return "obstacle_collision";
    case FailureReason::dynamic_collision: return "dynamic_collision";
    case FailureReason::ground_collision: return "ground_collision";
    case FailureReason::goal_timeout: return "goal_timeout";
    case FailureReason::non_finite_command: return "non_finite_command";
  }
  return "unknown";
}

inline constexpr double kNoObstacle = std::numeric_limits<double>::infinity();

/// One control step: the true state at the measurement, what the controller did, and what
/// the step cost. Distances are from the vehicle's centre to a box's surface.
struct StepRecord {
  double t = 0.0;                           ///< [s] time of the measurement
  int goal = 0;                             ///< index of the active goal
  FlightPhase phase = FlightPhase::steady;
  Vector3 position = Vector3::Zero();       ///< [m] true
  Vector3 velocity = Vector3::Zero();       ///< [m/s] true
  Vector3 euler = Vector3::Zero();          ///< [rad] true roll, pitch, yaw
  Vector<4> command = Vector<4>::Zero();    ///< (t [m/s^2], roll [rad], pitch [rad], yaw rate [rad/s])
  SolverStatus status = SolverStatus::solved;
  CommandSource source = CommandSource::optimal;
  int qp_iterations = 0;                    ///< active-set iterations of the step
  EmergencyGuess emergency = EmergencyGuess::none;  ///< the start of an emergency re-solve that gave the command
  double compute_us = 0.0;                  ///< [us] wall time of the controller (prepare + feedback)
  double compute_cpu_us = 0.0;              ///< [us] its thread's CPU time over the same interval
  Vector2 pixel = Vector2::Zero();          ///< [px] target image point relative to the centre
  double target_depth = 0.0;                ///< [m] target's z in the camera frame
  double torque_norm = 0.0;                 ///< [N m] mean |torque| commanded by the attitude controller
  double thrust_g = 0.0;                    ///< commanded t / g [-]
  double static_distance = kNoObstacle;     ///< [m] to the nearest static box
  double dynamic_distance = kNoObstacle;    ///< [m] to the moving cube (inf before it appears)
  // The collision body's clearances (FlightLog::body, rotated by the true attitude): 0 or less
  // is a contact. For the sphere they are the distances above less its radius.
  double static_clearance = kNoObstacle;    ///< [m] from the nearest static box
  double dynamic_clearance = kNoObstacle;   ///< [m] from the moving cube
  double ground_clearance = kNoObstacle;    ///< [m] of the body's lowest point above the ground
  double goal_distance = 0.0;               ///< [m] to the active goal's position
  Vector3 dynamic_position = Vector3::Constant(std::numeric_limits<double>::quiet_NaN());  ///< [m] true cube centre
};

struct GoalRecord {
  Goal goal{};
  double t_given = 0.0;                                        ///< [s]
  double t_reached = std::numeric_limits<double>::quiet_NaN(); ///< [s] first time within tolerance
};

/// The moving cube as it appeared.
struct SpawnRecord {
  double t = 0.0;                      ///< [s]
  Vector3 position = Vector3::Zero();  ///< [m] centre at the spawn
  Vector3 velocity = Vector3::Zero();  ///< [m/s]
  double size = 0.2;                   ///< [m] edge
};

/// Compute-time statistics of one phase [us]; nearest-rank percentiles.
struct PhaseTiming {
  int steps = 0;
  double mean_us = 0.0;
  double median_us = 0.0;
  double p99_us = 0.0;
  double max_us = 0.0;
};

struct FlightMetrics {
  FailureReason failure = FailureReason::none;
  double failure_time = std::numeric_limits<double>::quiet_NaN();  ///< [s]
  int steps = 0;
  int goals_given = 0;
  int goals_reached = 0;
  double avg_pixel_error = 0.0;   ///< [px] mean |s| over the steps
  double max_pixel_error = 0.0;   ///< [px]
  double avg_torque = 0.0;        ///< [N m] mean of StepRecord::torque_norm
  double avg_thrust_g = 0.0;      ///< [-] mean commanded thrust in g
  double min_clearance = kNoObstacle;  ///< [m] nearest approach of the collision body to any box
  int fallback_count = 0;         ///< steps whose command did not come from this step's QP
  int failed_qp_count = 0;        ///< steps whose QP failed (qp_failed, infeasible, invalid_input)
  int emergency_solves = 0;       ///< steps whose command came from an emergency re-solve (controller.emergency)
  std::array<PhaseTiming, kNumFlightPhases> timing{};  ///< by FlightPhase

  [[nodiscard]] bool failed() const noexcept { return failure != FailureReason::none; }
};

/// A flight: the steps, the goals, the spawns, and the metrics computed from them.
struct FlightLog {
  std::uint64_t seed = 0;
  CollisionBody body{};  ///< the failure test's
  /// The static boxes flown: the scenario's list, or the scene drawn from the seed when
  /// scene.sampler is random (scenario_for_flight)
  std::vector<BoxObstacle> obstacles;
  std::vector<StepRecord> steps;
  std::vector<GoalRecord> goals;
  std::vector<SpawnRecord> spawns;
  FailureReason failure = FailureReason::none;  ///< as the flight loop detected it (it stops there)
  double failure_time = std::numeric_limits<double>::quiet_NaN();
  FlightMetrics metrics{};
};

// ------------------------------------------------------------------ collision geometry

/// Distance from p to the nearest box's surface [m] (inf without boxes).
[[nodiscard]] inline double nearest_box_distance(const std::vector<BoxObstacle>& boxes, const Vector3& p) {
  double d = kNoObstacle;
  for (const BoxObstacle& b : boxes) d = std::min(d, box_distance(b, p));
  return d;
}
/// Clearance of `body` at p with attitude R (body to world) from the nearest box [m] (inf
/// without boxes): boxes whose centre distance less the body's bounding radius cannot beat the
/// best so far are skipped.
[[nodiscard]] inline double nearest_box_clearance(const CollisionBody& body, const std::vector<BoxObstacle>& boxes,
                                                  const Vector3& p, const Matrix3& R) {
  double best = kNoObstacle;
  const double reach = body.bounding_radius();
  for (const BoxObstacle& b : boxes)
    if (box_distance(b, p) - reach < best) best = std::min(best, body.box_clearance(p, R, b.center, b.size));
  return best;
}
/// A sphere of `radius` at p touches a box (distance to its surface <= radius).
[[nodiscard]] inline bool sphere_touches_box(const Vector3& p, double radius, const Vector3& center,
                                             const Vector3& size) {
  return box_distance(center, size, p) <= radius;
}
/// A sphere at height z touches the ground plane at `ground`.
[[nodiscard]] inline bool sphere_touches_ground(double z, double radius, double ground = 0.0) {
  return z - radius <= ground;
}

/// The collision verdict for one step from the body's clearances: the static boxes, the moving
/// cube and the ground. Ground contact counts once the vehicle has been clear of the ground
/// (`airborne`); the centre below the ground always counts.
[[nodiscard]] inline FailureReason collision_of(const StepRecord& s, bool airborne) {
  if (s.static_clearance <= 0.0) return FailureReason::obstacle_collision;
  if (s.dynamic_clearance <= 0.0) return FailureReason::dynamic_collision;
  if (s.position.z() < 0.0 || (airborne && s.ground_clearance <= 0.0)) return FailureReason::ground_collision;
  return FailureReason::none;
}

// ------------------------------------------------------------------ metrics

/// Nearest-rank percentile of `v` (sorted in place), q in [0, 1]; 0 for an empty vector.
[[nodiscard]] inline double percentile(std::vector<double>& v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto rank = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size())));
  return v[std::min(v.size() - 1, rank == 0 ? 0 : rank - 1)];
}

[[nodiscard]] inline PhaseTiming phase_timing(std::vector<double> us) {
  PhaseTiming t;
  t.steps = static_cast<int>(us.size());
  if (us.empty()) return t;
  double sum = 0.0;
  for (double x : us) sum += x;
  t.mean_us = sum / static_cast<double>(us.size());
  t.median_us = percentile(us, 0.5);
  t.p99_us = percentile(us, 0.99);
  t.max_us = us.back();
  return t;
}

/// The metrics of a flight built up one step at a time, so that a flight whose steps are not
/// kept (Flight with FlightRunOptions::keep_steps = false, campaigns) is measured exactly like
/// one whose log is: compute_metrics() is this over the log's steps. It holds the compute time
/// of every step (8 bytes a step) for the percentiles, nothing else per step.
class MetricsAccumulator {
 public:
  /// airborne_height: the centre's height from which on a ground contact counts (the body's
  /// bounding radius).
  explicit MetricsAccumulator(double airborne_height) : airborne_height_(airborne_height) {}

  void add(const StepRecord& s) {
    if (m_.steps == 0) t_first_ = s.t;
    else if (m_.steps == 1) dt_ = s.t - t_first_;
    t_last_ = s.t;
    ++m_.steps;
    if (m_.failure == FailureReason::none) {
      if (!s.command.allFinite()) m_.failure = FailureReason::non_finite_command;
      else m_.failure = collision_of(s, airborne_);
      if (m_.failure != FailureReason::none) m_.failure_time = s.t;
    }
    airborne_ = airborne_ || s.position.z() > airborne_height_;
    const double e = s.pixel.norm();
    pix_ += e;
    m_.max_pixel_error = std::max(m_.max_pixel_error, e);
    torque_ += s.torque_norm;
    thrust_ += s.thrust_g;
    m_.min_clearance = std::min({m_.min_clearance, s.static_clearance, s.dynamic_clearance});
    m_.fallback_count += s.source != CommandSource::optimal;
    m_.failed_qp_count += s.status == SolverStatus::qp_failed || s.status == SolverStatus::infeasible ||
                          s.status == SolverStatus::invalid_input;
    m_.emergency_solves += s.emergency != EmergencyGuess::none;
    times_[static_cast<std::size_t>(s.phase)].push_back(s.compute_us);
  }
  /// Steps added so far.
  [[nodiscard]] int steps() const noexcept { return m_.steps; }

  /// The metrics, given the flight's goals and the loop's own verdict. Failure: the first of
  /// a collision in the steps (see collision_of), a non-finite command, or a goal given at
  /// least goal_period before the end of the steps (or before a recorded failure) and never
  /// reached; the loop's verdict is taken when the steps show none (e.g. a collision between
  /// records).
  [[nodiscard]] FlightMetrics finish(const std::vector<GoalRecord>& goals, double goal_period,
                                     FailureReason loop_failure, double loop_failure_time) const {
    FlightMetrics m = m_;
    m.goals_given = static_cast<int>(goals.size());
    if (m.steps > 0) {
      const double n = m.steps;
      m.avg_pixel_error = pix_ / n;
      m.avg_torque = torque_ / n;
      m.avg_thrust_g = thrust_ / n;
    }
    for (int p = 0; p < kNumFlightPhases; ++p) m.timing[static_cast<std::size_t>(p)] = phase_timing(times_[static_cast<std::size_t>(p)]);
    for (const GoalRecord& g : goals) m.goals_reached += std::isfinite(g.t_reached);
    if (m.failure == FailureReason::none && m.steps > 0) {
      const double t_end = t_last_ + dt_;
      for (const GoalRecord& g : goals) {
        const double deadline = g.t_given + goal_period;
        if (!std::isfinite(g.t_reached) && deadline <= t_end + 1e-9) {
          m.failure = FailureReason::goal_timeout;
          m.failure_time = deadline;
          break;
        }
      }
    }
    if (m.failure == FailureReason::none && loop_failure != FailureReason::none) {
      m.failure = loop_failure;
      m.failure_time = loop_failure_time;
    }
    return m;
  }

 private:
  double airborne_height_;
  FlightMetrics m_{};
  bool airborne_ = false;
  double pix_ = 0.0, torque_ = 0.0, thrust_ = 0.0;
  double t_first_ = 0.0, t_last_ = 0.0, dt_ = 0.0;  // [s] for the end of the flight
  std::array<std::vector<double>, kNumFlightPhases> times_;
};

/// Metrics of a flight from its log alone (MetricsAccumulator over log.steps).
[[nodiscard]] inline FlightMetrics compute_metrics(const FlightLog& log, double goal_period) {
  MetricsAccumulator acc(log.body.bounding_radius());
  for (const StepRecord& s : log.steps) acc.add(s);
  return acc.finish(log.goals, goal_period, log.failure, log.failure_time);
}

}  // namespace sightline
