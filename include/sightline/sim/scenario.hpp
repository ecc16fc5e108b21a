#pragma once
// A closed-loop experiment as data: vehicle, camera, target, static boxes, goals, the
// dynamic-obstacle spawner, noise, controller tuning and durations. default_scenario() is the
// paper's reference scene (PARAMETERS.md); load_scenario() reads the same thing from YAML
// (src/scenario_io.cpp, the only file that sees yaml-cpp). Protocol: docs/experiments.md.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <string_view>
#include <tuple>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "sightline/core/camera.hpp"
#include "sightline/core/environment.hpp"
#include "sightline/core/error.hpp"
#include "sightline/core/projection.hpp"
#include "sightline/core/types.hpp"
#include "sightline/constraints/path_constraint.hpp"
#include "sightline/models/quadrotor_model.hpp"
#include "sightline/ocp/paper_problem.hpp"  // the tuning's defaults
#include "sightline/sim/attitude_controller.hpp"
#include "sightline/sim/collision_body.hpp"
#include "sightline/solvers/solver_settings.hpp"  // the solver tuning's defaults
#include "sightline/sim/multirotor_plant.hpp"

namespace sightline {

/// An axis-aligned box: the physical shape of an obstacle.
struct BoxObstacle {
  std::string name;                      ///< label in logs and plots
  Vector3 center = Vector3::Zero();      ///< [m] world frame
  Vector3 size = Vector3::Constant(0.2); ///< [m] full extents along world x, y, z
};

/// Distance from p to the box's surface [m]; 0 inside.
[[nodiscard]] inline double box_distance(const Vector3& center, const Vector3& size, const Vector3& p) {
  return ((p - center).cwiseAbs() - 0.5 * size).cwiseMax(0.0).norm();
}
[[nodiscard]] inline double box_distance(const BoxObstacle& b, const Vector3& p) {
  return box_distance(b.center, b.size, p);
}

/// The camera as a scenario states it: intrinsics, p_BC, and the pitch that makes R_BC.
struct CameraSettings {
  double fx = 448.1;                 ///< [px]
  double fy = 448.1;                 ///< [px]
  double cols = 752;                 ///< [px] image width
  double rows = 480;                 ///< [px] image height
  double cx = 376.5;                 ///< [px]
  double cy = 240.5;                 ///< [px]
  Vector3 p_BC{0.1, 0.055, -0.05};   ///< [m] camera position in the body frame
  double pitch = 0.21;               ///< [rad] downward pitch of the forward-looking camera

  [[nodiscard]] CameraParams params() const {
    CameraParams c;
    c.fx = fx;
    c.fy = fy;
    c.cols = cols;
    c.rows = rows;
    c.cx = cx;
    c.cy = cy;
    c.p_BC = p_BC;
    c.R_BC = forward_camera_rotation(pitch);
    return c;
  }
};

struct TargetSettings {
  Vector3 position{10.0, 0.0, 1.0};  ///< [m] p_WL, the AprilTag's centre
  double size = 0.81;                ///< [m] tag edge (plots only)
};

/// [rad] The extension angle of the target's projection as flights log it and as
/// Scenario::validate_feasibility checks it (inside the image the projection is the pinhole one).
inline constexpr double kTargetProjectionExtension = 1.2;

/// The longest flight a scenario may ask for, in control steps (goals x goals.period /
/// controller.control_period): 1e7, a day at 100 Hz. Held, its log would take 2.6 GB (256 bytes
/// a step); sightline_fly streams logs of more than 2e5 steps (FlightRunOptions::keep_steps).
inline constexpr double kMaxFlightSteps = 1e7;

/// Hover goals: an explicit list, or `count` goals drawn from the flight's seed.
/// Either way each goal's height and yaw are derived from the target (goal_facing_target).
struct GoalSettings {
  std::vector<Vector2> list;         ///< [m] (x, y) of each goal; empty = random sampler
  int count = 1;                     ///< random goals per flight [-]
  double x_min = -5.0, x_max = 5.0;  ///< [m] sampler range of x
  double y_min = -3.0, y_max = 3.0;  ///< [m] sampler range of y
  double obstacle_margin = 0.5;      ///< [m] samples closer than this to a box are redrawn
  bool start_at_random_goal = true;  ///< hover-to-hover: start hovering at one more sampled goal, not at vehicle.start
  double period = 10.0;              ///< [s] time given to each goal before the next one
  double reach_tolerance = 0.3;      ///< [m] a goal is reached within this distance
};

/// Where a flight's static boxes come from.
enum class SceneSampler {
  fixed,   ///< the scenario's obstacles list, the same in every flight
  random,  ///< drawn per flight from its seed (sample_scene): poles, bars and boxes
};

[[nodiscard]] constexpr std::string_view to_string(SceneSampler s) noexcept {
  switch (s) {
    case SceneSampler::fixed: return "fixed";
    case SceneSampler::random: return "random";
  }
  return "unknown";
}

/// The scene sampler of the paper's "randomly changing the obstacles setup" (Sec. IV): with
/// `sampler: random` every flight draws its own boxes from its seed (sample_scene), uniformly
/// over the goal sampler's x/y ranges and up to the goals' highest point; the obstacles list
/// must then be empty. Defaults mimic the paper scene: two poles, two bars, no box, of its sizes.
struct SceneSettings {
  SceneSampler sampler = SceneSampler::fixed;  ///< fixed: the obstacles list; random: drawn per flight
  int poles = 2;                    ///< [-] tall thin boxes standing on the ground
  int bars = 2;                     ///< [-] horizontal bars along world x or y
  int boxes = 0;                    ///< [-] boxes, anywhere up to the goals' height
  Vector2 pole_width{0.1, 0.2};     ///< [m] [min, max] of a pole's square cross-section edge
  Vector2 pole_height{3.0, 4.5};    ///< [m] [min, max] of a pole's height
  Vector2 bar_thickness{0.1, 0.2};  ///< [m] [min, max] of a bar's square cross-section edge
  Vector2 bar_length{2.0, 3.0};     ///< [m] [min, max] of a bar's length
  Vector2 box_size{0.3, 0.8};       ///< [m] [min, max] of each edge of a box
  double target_margin = 1.0;       ///< [m] every box at least this far from target.position
  /// [m] surface-to-surface distance between any two boxes at least this; 0: they may touch,
  /// not overlap
  double min_gap = 0.0;
  /// [-] a scene is redrawn unless at least this fraction of a 21 x 21 grid over the goal
  /// ranges gives goals clear of every box by goals.obstacle_margin
  double min_free_fraction = 0.25;
};

/// How the dynamic obstacle's direction is drawn.
enum class DirectionRule {
  sphere,           ///< uniform on the unit sphere, times `speed`
  per_axis,         ///< each axis uniform in [-speed, speed] (the reference implementation)
  towards_vehicle,  ///< straight at the vehicle's position when the spawn point is placed, times `speed`
};

[[nodiscard]] constexpr std::string_view to_string(DirectionRule r) noexcept {
  switch (r) {
    case DirectionRule::sphere: return "sphere";
    case DirectionRule::per_axis: return "per_axis";
    case DirectionRule::towards_vehicle: return "towards_vehicle";
  }
  return "unknown";
}

/// When the moving cube's spawn point is taken from the plan.
enum class SpawnPlacement {
  at_goal,        ///< when the goal is given (the reference's spawner: the old hover plan)
  at_appearance,  ///< when the cube appears, `delay` later: on the plan then being flown
};

[[nodiscard]] constexpr std::string_view to_string(SpawnPlacement p) noexcept {
  switch (p) {
    case SpawnPlacement::at_goal: return "at_goal";
    case SpawnPlacement::at_appearance: return "at_appearance";
  }
  return "unknown";
}

/// The moving cube of the paper's dynamic-obstacle experiments (the reference's spawner).
/// When a new goal is given, its spawn point is fixed on the vehicle's currently planned path:
/// the plan's position `lead_time` ahead, plus `jump_fraction` of the goal jump, plus jitter.
/// It appears there, to the world and to the controller at once, `delay` seconds later, then
/// moves at constant velocity. The longer the delay, the nearer the vehicle is when it appears.
/// With `placement: at_appearance` the plan (and, for towards_vehicle, the vehicle's position)
/// is read when the cube appears instead, so the cube is put in the way of the path being
/// flown; the random draws are the same, taken when the goal is given.
struct DynamicObstacleSettings {
  bool enabled = false;        ///< spawn at all
  double delay = 0.2;          ///< [s] after the new goal
  double speed = 0.4;          ///< [m/s] (per_axis: the bound of each axis)
  DirectionRule direction = DirectionRule::per_axis;
  double size = 0.2;           ///< [m] cube edge
  double lead_time = 2.0;      ///< [s] how far along the planned path (2 s: the horizon's end)
  double jump_fraction = 0.25; ///< [-] fraction of the goal jump added towards the new goal
  SpawnPlacement placement = SpawnPlacement::at_goal;  ///< when the plan gives the spawn point
  /// [m] if, when it appears, the cube's surface is nearer than this to the vehicle's centre,
  /// it is moved away from the vehicle to this distance (no collisions that nothing can avoid)
  double min_appear_distance = 1.0;
  double jitter = 0.15;        ///< [m] uniform jitter per axis of the spawn point
  double min_goal_jump = 0.0;  ///< [m] spawn only when the goal moves at least this far
  double weight = 50.0;        ///< avoidance-cost weight of this obstacle [-]
};

/// Zero-mean Gaussian noise, standard deviations.
struct NoiseSettings {
  double position = 0.0;   ///< [m] on the position estimate
  double velocity = 0.0;   ///< [m/s] on the velocity estimate
  double attitude = 0.0;   ///< [rad] on roll, pitch and yaw estimates
  double obstacle = 0.02;  ///< [m] on every detected obstacle position, every control step (paper: 2 cm)
};

/// The solver's settings a scenario chooses (controller.solver): those of RtiSettings
/// (solvers/solver_settings.hpp), whose defaults these are; scenario_rti_settings()
/// (sim/nmpc_controller.hpp) maps them back. The control period and the iteration cap are
/// the controller section's own (control_period, iterations_per_step).
struct SolverTuning {
  /// SQP (iterations_per_step > 1): bound on infeasibility and on the reduced gradient [-]
  double tolerance = RtiSettings{}.tolerance;
  /// SQP: exact or gauss_newton (the real-time iteration is always Gauss-Newton)
  HessianModel hessian = RtiSettings{}.solve_hessian;
  /// Wall-clock budget of a control step [us]; 0 = none. The SQP stops its iterations at it;
  /// both skip the Ipopt fallback when it would not fit.
  double time_budget_us = RtiSettings{}.time_budget_us;
  bool ipopt_fallback = RtiSettings{}.ipopt_fallback;  ///< Ipopt on the full NLP when a QP fails
  double ipopt_fallback_budget_s = RtiSettings{}.ipopt_fallback_budget_s;  ///< its CPU-time limit [s]
  /// A state-estimate entry beyond +-this is invalid_input, like a non-finite one [state units]
  double state_limit = RtiSettings{}.state_limit;
  QpFactorization qp_factorization = RtiSettings{}.qp_factorization;  ///< riccati or dense
  QpMethod qp_method = RtiSettings{}.qp_method;  ///< automatic, condensed or stagewise
};

/// The attitude constants of the NMPC's model (controller.attitude_model), roll' = (k_roll
/// roll_cmd - roll) / tau_roll and the same in pitch: QuadrotorParams' (the reference's) by
/// default. `sightline_identify_attitude` fits them to the plant and its attitude controller
/// (sim/attitude_identification.hpp) and prints them as this section.
struct AttitudeModelTuning {
  double tau_roll = QuadrotorParams{}.tau_roll;    ///< [s]
  double tau_pitch = QuadrotorParams{}.tau_pitch;  ///< [s]
  double k_roll = QuadrotorParams{}.k_roll;        ///< [-]
  double k_pitch = QuadrotorParams{}.k_pitch;      ///< [-]

  /// The model's parameters with these constants (gravity: the model's own).
  [[nodiscard]] QuadrotorParams params() const {
    QuadrotorParams p;
    p.tau_roll = tau_roll;
    p.tau_pitch = tau_pitch;
    p.k_roll = k_roll;
    p.k_pitch = k_pitch;
    return p;
  }
};

/// The starts an emergency re-solve tries (sim/emergency_solver.hpp), in this order; `none`
/// marks a step without one (ControlResult::emergency, StepRecord, log.csv's `emergency`).
enum class EmergencyGuess {
  none,     ///< no emergency re-solve at this step
  current,  ///< the current plan (the RTI's, shifted)
  left,     ///< the current plan bent round the threatening obstacle to the left of the motion
  right,    ///< ... to the right
  over,     ///< ... above it
  under,    ///< ... below it
  brake,    ///< a braking plan: the velocity decays from the measured one, no other motion
};
inline constexpr int kMaxEmergencyGuesses = 6;  ///< the starts after `none`

[[nodiscard]] constexpr std::string_view to_string(EmergencyGuess g) noexcept {
  switch (g) {
    case EmergencyGuess::none: return "none";
    case EmergencyGuess::current: return "current";
    case EmergencyGuess::left: return "left";
    case EmergencyGuess::right: return "right";
    case EmergencyGuess::over: return "over";
    case EmergencyGuess::under: return "under";
    case EmergencyGuess::brake: return "brake";
  }
  return "unknown";
}

/// Emergency re-solves (controller.emergency; sim/emergency_solver.hpp): at a step where an
/// obstacle appears (the detections grow) or, with on_margin, where the current plan comes
/// within an obstacle's d_min at some node, the NLP is solved by the SQP from several starts
/// and the best result (feasible first, then the lowest objective) becomes the RTI's
/// trajectory; the step's command is its first input. Off by default. Capped by iterations, so
/// flights stay deterministic; the wall-clock guard is off unless set.
struct EmergencySettings {
  bool enabled = false;   ///< re-solve in emergencies at all (needs iterations_per_step = 1)
  int guesses = kMaxEmergencyGuesses;  ///< [-] the first this many of current, left, right, over, under, brake
  int max_iterations = 10;  ///< [-] SQP iterations per start
  bool on_margin = true;    ///< also when the plan is inside an obstacle's d_min, not only when one appears
  double offset = 0.8;      ///< [m] how far the left/right/over/under starts pass the obstacle's plan point
  double brake_time = 0.5;  ///< [s] the braking start's velocity time constant
  /// [-] a start's result counts as feasible when its largest slack, defect and row violation
  /// are at most this
  double feasibility_tolerance = 1e-4;
  /// [us] wall-clock guard on one emergency step (no further start, and the SQP stops at it);
  /// 0 = none, the default: with it a loaded machine would fly other flights
  double time_budget_us = 0.0;

  /// Throws InvalidArgument naming the key under `prefix` (controller.emergency.guesses, ...).
  void validate(std::string_view prefix = "controller.emergency") const {
    if (guesses < 1 || guesses > kMaxEmergencyGuesses)
      throw InvalidArgument(fmt::format("{}.guesses", prefix), fmt::format("{}", guesses),
                            fmt::format("must lie in [1, {}]", kMaxEmergencyGuesses));
    if (max_iterations < 1 || max_iterations > 100)
      throw InvalidArgument(fmt::format("{}.max_iterations", prefix), fmt::format("{}", max_iterations),
                            "must lie in [1, 100]");
    check::positive(fmt::format("{}.offset", prefix), offset);
    check::positive(fmt::format("{}.brake_time", prefix), brake_time);
    check::positive(fmt::format("{}.feasibility_tolerance", prefix), feasibility_tolerance);
    check::non_negative(fmt::format("{}.time_budget_us", prefix), time_budget_us);
  }
};

/// The ellipsoid shaping the scenarios fly: the problem's (EllipsoidShaping{}) with the
/// vertical padding at half the horizontal one (ControllerTuning::shaping).
[[nodiscard]] inline EllipsoidShaping scenario_shaping() {
  EllipsoidShaping s;
  s.body_aspect = 0.5;
  return s;
}

/// The NMPC's tuning. Defaults: the problem's own (OcpSettings, NavigationCost, ActionCost,
/// PerceptionParams, QuadrotorModel, ObstacleDistanceSettings: the reference implementation's,
/// PARAMETERS.md), read from there so that there is one source; the scenario's own choices are
/// marked. make_scenario_ocp() (sim/scenario_problem.hpp) maps the fields back.
struct ControllerTuning {
  int horizon = OcpSettings<QuadrotorModel>{}.horizon;  ///< N [-]
  double dt = OcpSettings<QuadrotorModel>{}.dt;         ///< [s] shooting interval
  double control_period = RtiSettings{}.control_period;  ///< [s] 100 Hz
  int iterations_per_step = 1;      ///< 1: one RTI (prepare + feedback); > 1: SQP capped at this many
  /// [s] simulated compute delay: the new command reaches the attitude controller this long
  /// after the state was measured (the previous command is held meanwhile); a fixed figure,
  /// not the measured wall time, so flights stay deterministic. In [0, control_period].
  double compute_delay = 0.0;
  /// Predicts the measured state forward by compute_delay with the NMPC's model under the
  /// command still being applied, and controls from that prediction.
  bool delay_compensation = false;
  Vector<9> q_stage = NavigationCost::default_Q().diagonal();      ///< diag Q on (p, v, roll, pitch, yaw)
  Vector<9> q_terminal = NavigationCost::default_QN().diagonal();  ///< diag Q_N
  Vector<4> r_input = ActionCost::default_R().diagonal();          ///< diag R on (t, roll, pitch, yaw rate) commands
  double perception_h = PerceptionParams{}.h;                      ///< [1/px] h at stage nodes
  double perception_h_terminal = PerceptionParams{}.h_terminal;    ///< [1/px] h at the terminal node
  Vector<4> u_lb = QuadrotorModel::input_lower_bound();            ///< input lower bounds
  Vector<4> u_ub = QuadrotorModel::input_upper_bound();            ///< input upper bounds
  ConstraintMode obstacle_mode = ObstacleDistanceSettings{}.mode;  ///< minimum-distance rows
  /// When soft. Three times the problem's default (ObstacleDistanceSettings{}.penalty, 1e3/1e2):
  /// of l1 = 1e3 ... 1e5 (l2 = l1 / 10) on Table I with the firefly body, 1,000 flights a row,
  /// 3e3 failed least (11 flights of 6,000, against 85 at 1e3 and 16-23 at 1e4-1e5;
  /// docs/experiments.md, "Lever 0").
  SlackPenalty obstacle_penalty{3e3, 3e2};
  /// Rows bound the closest approach between nodes: the scenario's choice (the problem's
  /// default is the paper's node rows).
  bool obstacle_sweep = true;
  /// kappa [s] of the rows' speed margin (ObstacleDistanceSettings::speed_margin): the row bounds
  /// d'Wd predicted kappa seconds ahead at its closing rate; 0 = off (the default).
  double speed_margin = ObstacleDistanceSettings{}.speed_margin;
  /// The avoidance cost's residual: inverse (w/q, the paper's, the default) or inverse_squared
  /// (w/q^2, the reference implementation's least squares).
  AvoidanceShape avoidance_shape = AvoidanceShape::inverse;
  double d_min = Obstacle{}.d_min;          ///< d'Wd >= d_min for every obstacle [-]
  double static_weight = Obstacle{}.weight;  ///< avoidance-cost weight of each static obstacle [-]
  /// How box size, speed and uncertainty shape W. The scenarios' choice: the vertical padding
  /// half the horizontal one (body_aspect 0.5; the problem's default is 1, a sphere), for the
  /// firefly's flat body: on Table I at 1,000 flights a row it fails 5 flights of 6,000 against
  /// 11 (docs/experiments.md, "The ellipsoid's padding per axis").
  EllipsoidShaping shaping = scenario_shaping();
  SolverTuning solver{};             ///< the solver's own settings
  AttitudeModelTuning attitude_model{};  ///< the model's roll and pitch response (the reference's)
  EmergencySettings emergency{};     ///< multi-start re-solves in emergencies (off)
};

struct DurationSettings {
  double plant_dt = 0.001;          ///< [s] plant RK4 step (1 kHz) and attitude-controller period
  double planning_window = 0.5;     ///< [s] steps after a new goal labelled "planning"
  double emergency_window = 0.5;    ///< [s] steps after the dynamic obstacle appears labelled "emergency"
};

struct VehicleSettings {
  MultirotorParams params{};            ///< the plant (RotorS firefly)
  AttitudeControllerParams attitude{};  ///< the low-level controller's gains
  /// The failure test's body (sim/collision_body.hpp): the firefly's collision model, or a
  /// sphere of body_radius. Goals and the start are checked against the sphere.
  BodyShape collision_body = BodyShape::firefly;
  double body_radius = 0.32;            ///< [m] collision sphere (and the clearance of goals from boxes)
  [[nodiscard]] CollisionBody body() const {
    CollisionBody b;
    b.shape = collision_body;
    b.radius = body_radius;
    return b;
  }
  Vector3 start{1.0, 0.0, 0.1};         ///< [m] hover start (unless goals.start_at_random_goal)
  double start_yaw = 0.0;               ///< [rad]
};

/// The space the vehicle may be sent to: the start and every goal must lie inside it.
struct FlightVolume {
  Vector3 min{-50.0, -50.0, 0.0};  ///< [m] world frame
  Vector3 max{50.0, 50.0, 10.0};   ///< [m]
  [[nodiscard]] bool contains(const Vector3& p) const {
    return (p.array() >= min.array()).all() && (p.array() <= max.array()).all();
  }
};

struct Scenario {
  std::string name = "paper";
  std::uint64_t seed = 1;   ///< base seed of goals, spawns and noise
  VehicleSettings vehicle{};
  CameraSettings camera{};
  TargetSettings target{};
  FlightVolume volume{};
  SceneSettings scene{};                ///< where the boxes come from
  std::vector<BoxObstacle> obstacles;   ///< the static boxes (scene.sampler fixed; empty when random)
  GoalSettings goals{};
  DynamicObstacleSettings dynamic_obstacle{};
  NoiseSettings noise{};
  ControllerTuning controller{};
  DurationSettings durations{};

  /// Throws InvalidArgument naming the bad key by its YAML path (e.g. "vehicle.body_radius").
  void validate() const;
  /// The part of validate() that checks the scene can be flown: the start and the goals above
  /// ground, clear of the boxes, inside the volume, and the target in view from every goal.
  void validate_feasibility() const;
};

/// A static box as the flight loop's controller sees it, detected at `position` (its centre
/// plus the detection noise in a flight, the centre itself elsewhere): its size, the scenario's
/// detection uncertainty, d_min and avoidance weight. One definition for the loop, the replay
/// page's ellipsoids and hand-made observations.
[[nodiscard]] inline Obstacle static_detection(const Scenario& s, const BoxObstacle& b, const Vector3& position) {
  Obstacle o;
  o.position = position;
  o.size = b.size;
  o.uncertainty = s.noise.obstacle;
  o.d_min = s.controller.d_min;
  o.weight = s.controller.static_weight;
  return o;
}

/// The paper's reference scene: two poles, two bars, the target at (10, 0, 1), start near
/// (1, 0, 0.1), one random goal per 10 s, no dynamic obstacle, 2 cm detection noise.
[[nodiscard]] inline Scenario default_scenario() {
  Scenario s;
  s.obstacles = {{"pole_left", Vector3(1.0, 0.45, 2.0), Vector3(0.15, 0.15, 4.0)},
                 {"pole_right", Vector3(2.0, -0.45, 2.0), Vector3(0.15, 0.15, 4.0)},
                 {"bar_low", Vector3(1.5, 0.0, 2.6), Vector3(0.15, 3.0, 0.15)},
                 {"bar_high", Vector3(1.5, 0.0, 3.7), Vector3(0.15, 3.0, 0.15)}};
  return s;
}

/// A bad scenario file: what() is "<file>: <key>: <what was expected, and what was found>".
class ScenarioError : public std::runtime_error {
 public:
  ScenarioError(std::string file, std::string key, const std::string& message)
      : std::runtime_error(message), file_(std::move(file)), key_(std::move(key)) {}
  [[nodiscard]] const std::string& file() const noexcept { return file_; }
  /// Dotted YAML path of the offending key ("" when the file itself is unreadable).
  [[nodiscard]] const std::string& key() const noexcept { return key_; }

 private:
  std::string file_, key_;
};

/// Reads a YAML scenario. Keys left out keep default_scenario()'s values; an unknown key, a
/// wrong type or an out-of-range value throws ScenarioError naming the file and the key.
/// Returns only a complete, validated scenario.
[[nodiscard]] Scenario load_scenario(const std::string& path);
/// The same from a string; `origin` names it in messages.
[[nodiscard]] Scenario parse_scenario(const std::string& yaml, const std::string& origin = "<string>");
/// Every field, with units in comments; parse_scenario(to_yaml(s)) reproduces s exactly.
[[nodiscard]] std::string to_yaml(const Scenario& s);

/// A hover pose.
struct Goal {
  Vector3 position = Vector3::Zero();  ///< [m]
  double yaw = 0.0;                    ///< [rad]
};

/// The goal at (x, y) from which the level vehicle's pitched-down camera looks at the target:
/// yaw = atan2 of the horizontal offset, height = target height + horizontal distance * tan(pitch).
[[nodiscard]] inline Goal goal_facing_target(const Vector2& xy, const Vector3& target, double camera_pitch) {
  Goal g;
  const Vector2 off = target.head<2>() - xy;
  g.position = Vector3(xy.x(), xy.y(), target.z() + off.norm() * std::tan(camera_pitch));
  g.yaw = std::atan2(off.y(), off.x());
  return g;
}

/// Deterministic random numbers, identical on every platform and thread count:
/// SplitMix64 bits, 53-bit uniforms, Box-Muller normals (no std::*_distribution).
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : state_(seed) {}
  std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }
  /// Uniform in [0, 1).
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /// Standard normal.
  double normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = 1.0 - uniform();  // (0, 1]
    const double u2 = uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(2.0 * std::numbers::pi * u2);
    has_spare_ = true;
    return r * std::cos(2.0 * std::numbers::pi * u2);
  }
  /// Seed of stream `index` derived from `base` (flights, rows).
  [[nodiscard]] static std::uint64_t derive(std::uint64_t base, std::uint64_t index) {
    Rng r(base ^ (0xD1B54A32D192ED03ULL * (index + 1)));
    return r.next();
  }

 private:
  std::uint64_t state_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

/// One goal from the sampler: x ~ U[x_min, x_max], y ~ U[y_min, y_max], redrawn while the
/// goal position is closer than obstacle_margin to any box (at most 1000 draws).
[[nodiscard]] inline Goal sample_goal(const Scenario& s, Rng& rng) {
  for (int attempt = 0; attempt < 1000; ++attempt) {
    const Vector2 xy(rng.uniform(s.goals.x_min, s.goals.x_max), rng.uniform(s.goals.y_min, s.goals.y_max));
    const Goal g = goal_facing_target(xy, s.target.position, s.camera.pitch);
    bool clear = true;
    for (const BoxObstacle& b : s.obstacles) clear = clear && box_distance(b, g.position) >= s.goals.obstacle_margin;
    if (clear) return g;
  }
  throw InvalidArgument("goals", "(sampler)", "no goal clear of the obstacles in 1000 draws");
}

/// The stream of a flight's seed its random scene is drawn from (Rng::derive(seed, kSceneStream));
/// the flight's goals, noise and spawns use streams 1, 2 and 3.
inline constexpr std::uint64_t kSceneStream = 4;
/// Whole scenes a random scene is drawn at most before sample_scene gives up.
inline constexpr int kMaxSceneDraws = 1000;
/// Places a box is drawn at most within one scene before the scene is drawn again.
inline constexpr int kMaxBoxDraws = 100;

namespace detail {
/// Two boxes closer (surface to surface) than min_gap; with min_gap 0, overlapping.
[[nodiscard]] inline bool boxes_too_close(const BoxObstacle& a, const BoxObstacle& b, double min_gap) {
  const Vector3 gaps = (a.center - b.center).cwiseAbs() - 0.5 * (a.size + b.size);
  if (!(min_gap > 0.0)) return gaps.maxCoeff() < 0.0;
  return gaps.cwiseMax(0.0).norm() < min_gap;
}
/// [m] The goals' highest point over the goal ranges (at the corner farthest from the target).
[[nodiscard]] inline double highest_goal(const Scenario& s) {
  double z = -std::numeric_limits<double>::infinity();
  for (const double x : {s.goals.x_min, s.goals.x_max})
    for (const double y : {s.goals.y_min, s.goals.y_max})
      z = std::max(z, goal_facing_target(Vector2(x, y), s.target.position, s.camera.pitch).position.z());
  return z;
}
/// A drawn scene leaves the flight possible: the fixed start and the listed goals clear of it
/// by the body radius (as validate_feasibility asks of a fixed scene), and without a list at
/// least min_free_fraction of a grid over the goal ranges clear by goals.obstacle_margin (so
/// that sample_goal finds its goals as it does in the fixed scene).
[[nodiscard]] inline bool scene_leaves_goals(const Scenario& s, const std::vector<BoxObstacle>& boxes) {
  const auto clear = [&](const Vector3& p, double margin) {
    for (const BoxObstacle& b : boxes)
      if (box_distance(b, p) < margin) return false;
    return true;
  };
  if (!s.goals.start_at_random_goal && !clear(s.vehicle.start, s.vehicle.body_radius)) return false;
  for (const Vector2& xy : s.goals.list)
    if (!clear(goal_facing_target(xy, s.target.position, s.camera.pitch).position, s.vehicle.body_radius)) return false;
  if (!s.goals.list.empty()) return true;
  constexpr int kGrid = 21;
  int free_points = 0;
  for (int i = 0; i < kGrid; ++i)
    for (int j = 0; j < kGrid; ++j) {
      const Vector2 xy(s.goals.x_min + (s.goals.x_max - s.goals.x_min) * i / (kGrid - 1.0),
                       s.goals.y_min + (s.goals.y_max - s.goals.y_min) * j / (kGrid - 1.0));
      free_points += clear(goal_facing_target(xy, s.target.position, s.camera.pitch).position, s.goals.obstacle_margin);
    }
  return free_points >= s.scene.min_free_fraction * kGrid * kGrid;
}
}  // namespace detail

/// A random scene (scene.sampler random) from `rng`: scene.poles poles standing on the ground,
/// scene.bars bars along x or y, scene.boxes boxes, each of sizes uniform in the settings' ranges,
/// centred uniformly over the goal ranges in x and y and, bars and boxes, between the ground and
/// the goals' highest point in z. A box nearer the target than scene.target_margin or nearer
/// another box than scene.min_gap is drawn again (at most kMaxBoxDraws times, then the whole
/// scene), and so is a scene that leaves no start or goals (detail::scene_leaves_goals). Throws
/// InvalidArgument naming `scene` after kMaxSceneDraws scenes. Names: pole0, bar0, box0, ...
[[nodiscard]] inline std::vector<BoxObstacle> sample_scene(const Scenario& s, Rng& rng) {
  const SceneSettings& c = s.scene;
  const GoalSettings& g = s.goals;
  const double z_top = detail::highest_goal(s);
  const auto in = [&](const Vector2& r) { return rng.uniform(r[0], r[1]); };
  std::vector<BoxObstacle> boxes;
  for (int draw = 0; draw < kMaxSceneDraws; ++draw) {
    boxes.clear();
    bool placed = true;
    for (int k = 0; k < c.poles + c.bars + c.boxes && placed; ++k) {
      placed = false;
      for (int attempt = 0; attempt < kMaxBoxDraws && !placed; ++attempt) {
        BoxObstacle b;
        const double x = rng.uniform(g.x_min, g.x_max), y = rng.uniform(g.y_min, g.y_max);
        if (k < c.poles) {
          const double w = in(c.pole_width), h = in(c.pole_height);
          b.name = fmt::format("pole{}", k);
          b.size = Vector3(w, w, h);
          b.center = Vector3(x, y, 0.5 * h);
        } else if (k < c.poles + c.bars) {
          const double t = in(c.bar_thickness), l = in(c.bar_length);
          const bool along_x = rng.uniform() < 0.5;
          b.name = fmt::format("bar{}", k - c.poles);
          b.size = along_x ? Vector3(l, t, t) : Vector3(t, l, t);
          b.center = Vector3(x, y, rng.uniform(0.5 * t, std::max(0.5 * t, z_top)));
        } else {
          const double sx = in(c.box_size), sy = in(c.box_size), sz = in(c.box_size);
          b.name = fmt::format("box{}", k - c.poles - c.bars);
          b.size = Vector3(sx, sy, sz);
          b.center = Vector3(x, y, rng.uniform(0.5 * sz, std::max(0.5 * sz, z_top)));
        }
        bool ok = box_distance(b, s.target.position) >= c.target_margin;
        for (const BoxObstacle& o : boxes) ok = ok && !detail::boxes_too_close(b, o, c.min_gap);
        if (ok) {
          boxes.push_back(std::move(b));
          placed = true;
        }
      }
    }
    if (placed && detail::scene_leaves_goals(s, boxes)) return boxes;
  }
  throw InvalidArgument("scene", fmt::format("{} poles, {} bars, {} boxes", c.poles, c.bars, c.boxes),
                        fmt::format("no scene in {} draws keeps its boxes scene.target_margin = {} m from the target "
                                    "and scene.min_gap = {} m apart and leaves goals clear of them (scene."
                                    "min_free_fraction = {} of the goal ranges, goals.obstacle_margin = {} m): fewer "
                                    "or smaller boxes, or wider goal ranges",
                                    kMaxSceneDraws, c.target_margin, c.min_gap, c.min_free_fraction,
                                    g.obstacle_margin));
}

/// The scenario a flight of `seed` flies: `s` itself with a fixed scene; with a random one, `s`
/// with the boxes drawn from the seed's scene stream as its obstacles list and the sampler
/// fixed. Flown, logged and written (to_yaml) is thus the scene actually flown, and the
/// written scenario flies the same flight again with the same seed.
[[nodiscard]] inline Scenario scenario_for_flight(const Scenario& s, std::uint64_t seed) {
  if (s.scene.sampler != SceneSampler::random) return s;
  Scenario f = s;
  Rng rng(Rng::derive(seed, kSceneStream));
  f.obstacles = sample_scene(s, rng);
  f.scene.sampler = SceneSampler::fixed;
  return f;
}

// ------------------------------------------------------------------ validation
inline void Scenario::validate() const {
  const MultirotorParams& v = vehicle.params;
  check::positive("vehicle.mass", v.mass);
  check::positive("vehicle.inertia", v.inertia);
  check::positive("vehicle.arm_length", v.arm_length);
  check::finite("vehicle.rotor0_angle", v.rotor0_angle);
  check::positive("vehicle.thrust_constant", v.thrust_constant);
  check::positive("vehicle.moment_constant", v.moment_constant);
  check::positive("vehicle.max_rotor_speed", v.max_rotor_speed);
  check::positive("vehicle.motor_time_constant_up", v.motor_time_constant_up);
  check::positive("vehicle.motor_time_constant_down", v.motor_time_constant_down);
  if (!(v.hover_rotor_speed() < v.max_rotor_speed))
    throw InvalidArgument("vehicle.max_rotor_speed", fmt::format("{}", v.max_rotor_speed),
                          fmt::format("must exceed the hover rotor speed {} (the vehicle cannot hover)",
                                      v.hover_rotor_speed()));
  const AttitudeControllerParams& a = vehicle.attitude;
  check::positive("vehicle.attitude.command_gain", a.command_gain);
  check::positive("vehicle.attitude.roll_pitch_kp", a.roll_pitch_kp);
  check::positive("vehicle.attitude.roll_pitch_kd", a.roll_pitch_kd);
  check::positive("vehicle.attitude.yaw_rate_kp", a.yaw_rate_kp);
  check::positive("vehicle.body_radius", vehicle.body_radius);
  if (vehicle.collision_body != BodyShape::sphere && vehicle.collision_body != BodyShape::firefly)
    throw InvalidArgument("vehicle.collision_body", fmt::format("{}", static_cast<int>(vehicle.collision_body)),
                          "must be firefly or sphere");
  check::finite("vehicle.start", vehicle.start);
  check::finite("vehicle.start_yaw", vehicle.start_yaw);
  check::positive("camera.fx", camera.fx);
  check::positive("camera.fy", camera.fy);
  check::positive("camera.cols", camera.cols);
  check::positive("camera.rows", camera.rows);
  check::finite("camera.cx", camera.cx);
  check::finite("camera.cy", camera.cy);
  check::finite("camera.p_BC", camera.p_BC);
  check::in_range("camera.pitch", camera.pitch, -1.5, 1.5);
  check::finite("target.position", target.position);
  check::finite("volume.min", volume.min);
  check::finite("volume.max", volume.max);
  for (int i = 0; i < 3; ++i)
    if (!(volume.min[i] < volume.max[i]))
      throw InvalidArgument(fmt::format("volume.min[{}]", i), fmt::format("{}", volume.min[i]),
                            fmt::format("must be below volume.max[{}] = {}", i, volume.max[i]));
  check::positive("target.size", target.size);
  check::at_most("obstacles", static_cast<long>(obstacles.size()) + (dynamic_obstacle.enabled ? 1 : 0),
                 kMaxObstacles);
  if (scene.sampler != SceneSampler::fixed && scene.sampler != SceneSampler::random)
    throw InvalidArgument("scene.sampler", fmt::format("{}", static_cast<int>(scene.sampler)),
                          "must be fixed or random");
  for (const auto& [field, n] : {std::pair{"scene.poles", scene.poles}, std::pair{"scene.bars", scene.bars},
                                 std::pair{"scene.boxes", scene.boxes}}) {
    if (n < 0) throw InvalidArgument(field, fmt::format("{}", n), "must be >= 0");
    check::at_most(field, n, kMaxObstacles);
  }
  for (const auto& [field, r] : {std::pair{"scene.pole_width", scene.pole_width},
                                 std::pair{"scene.pole_height", scene.pole_height},
                                 std::pair{"scene.bar_thickness", scene.bar_thickness},
                                 std::pair{"scene.bar_length", scene.bar_length},
                                 std::pair{"scene.box_size", scene.box_size}})
    if (!(std::isfinite(r[0]) && std::isfinite(r[1]) && r[0] > 0.0 && r[0] <= r[1]))
      throw InvalidArgument(field, fmt::format("[{}, {}]", r[0], r[1]), "must be [min, max] with 0 < min <= max");
  check::positive("scene.target_margin", scene.target_margin);
  check::non_negative("scene.min_gap", scene.min_gap);
  check::in_range("scene.min_free_fraction", scene.min_free_fraction, 0.0, 1.0);
  if (scene.sampler == SceneSampler::random) {
    if (!obstacles.empty())
      throw InvalidArgument("obstacles", fmt::format("{} box(es)", obstacles.size()),
                            "must be empty (obstacles: []) with scene.sampler random: the sampler draws the boxes");
    const int dyn = dynamic_obstacle.enabled ? 1 : 0;
    if (const int n = scene.poles + scene.bars + scene.boxes; n + dyn > kMaxObstacles)
      throw InvalidArgument("scene", fmt::format("{} poles + {} bars + {} boxes", scene.poles, scene.bars, scene.boxes),
                            fmt::format("must be at most {} boxes{}", kMaxObstacles - dyn,
                                        dyn ? " (the moving cube takes one of the controller's obstacles)" : ""));
  }
  for (std::size_t i = 0; i < obstacles.size(); ++i) {
    check::finite(fmt::format("obstacles[{}].center", i), obstacles[i].center);
    check::positive(fmt::format("obstacles[{}].size", i), obstacles[i].size);
  }
  if (goals.count < 1) throw InvalidArgument("goals.count", fmt::format("{}", goals.count), "must be >= 1");
  for (std::size_t i = 0; i < goals.list.size(); ++i) check::finite(fmt::format("goals.list[{}]", i), goals.list[i]);
  check::finite("goals.x_range", Vector2(goals.x_min, goals.x_max));
  check::finite("goals.y_range", Vector2(goals.y_min, goals.y_max));
  if (!(goals.x_max >= goals.x_min))
    throw InvalidArgument("goals.x_range", fmt::format("[{}, {}]", goals.x_min, goals.x_max), "must be [min, max] with min <= max");
  if (!(goals.y_max >= goals.y_min))
    throw InvalidArgument("goals.y_range", fmt::format("[{}, {}]", goals.y_min, goals.y_max), "must be [min, max] with min <= max");
  check::non_negative("goals.obstacle_margin", goals.obstacle_margin);
  check::positive("goals.period", goals.period);
  check::positive("goals.reach_tolerance", goals.reach_tolerance);
  check::non_negative("dynamic_obstacle.delay", dynamic_obstacle.delay);
  check::non_negative("dynamic_obstacle.speed", dynamic_obstacle.speed);
  check::positive("dynamic_obstacle.size", dynamic_obstacle.size);
  check::non_negative("dynamic_obstacle.lead_time", dynamic_obstacle.lead_time);
  check::non_negative("dynamic_obstacle.jitter", dynamic_obstacle.jitter);
  check::in_range("dynamic_obstacle.jump_fraction", dynamic_obstacle.jump_fraction, 0.0, 1.0);
  check::non_negative("dynamic_obstacle.min_appear_distance", dynamic_obstacle.min_appear_distance);
  check::non_negative("dynamic_obstacle.min_goal_jump", dynamic_obstacle.min_goal_jump);
  check::non_negative("dynamic_obstacle.weight", dynamic_obstacle.weight);
  check::non_negative("noise.position", noise.position);
  check::non_negative("noise.velocity", noise.velocity);
  check::non_negative("noise.attitude", noise.attitude);
  check::non_negative("noise.obstacle", noise.obstacle);
  const ControllerTuning& c = controller;
  if (c.horizon < 1 || c.horizon > 100)
    throw InvalidArgument("controller.horizon", fmt::format("{}", c.horizon), "must lie in [1, 100]");
  check::positive("controller.dt", c.dt);
  check::positive("controller.control_period", c.control_period);
  if (c.iterations_per_step < 1 || c.iterations_per_step > 100)
    throw InvalidArgument("controller.iterations_per_step", fmt::format("{}", c.iterations_per_step),
                          "must lie in [1, 100]");
  check::non_negative("controller.compute_delay", c.compute_delay);
  if (c.compute_delay > c.control_period)
    throw InvalidArgument("controller.compute_delay", fmt::format("{}", c.compute_delay),
                          fmt::format("must not exceed controller.control_period = {}", c.control_period));
  check::non_negative("controller.q_stage", c.q_stage);
  check::non_negative("controller.q_terminal", c.q_terminal);
  check::non_negative("controller.r_input", c.r_input);
  check::non_negative("controller.perception_h", c.perception_h);
  check::non_negative("controller.perception_h_terminal", c.perception_h_terminal);
  check::finite("controller.u_lb", c.u_lb);
  check::finite("controller.u_ub", c.u_ub);
  for (int i = 0; i < 4; ++i)
    if (!(c.u_lb[i] <= c.u_ub[i]))
      throw InvalidArgument(fmt::format("controller.u_lb[{}]", i), fmt::format("{}", c.u_lb[i]),
                            fmt::format("must not exceed controller.u_ub[{}] = {}", i, c.u_ub[i]));
  check::non_negative("controller.obstacle_penalty.l1", c.obstacle_penalty.l1);
  check::positive("controller.obstacle_penalty.l2", c.obstacle_penalty.l2);
  check::non_negative("controller.speed_margin", c.speed_margin);
  if (c.avoidance_shape != AvoidanceShape::inverse && c.avoidance_shape != AvoidanceShape::inverse_squared)
    throw InvalidArgument("controller.avoidance_shape", fmt::format("{}", static_cast<int>(c.avoidance_shape)),
                          "must be inverse or inverse_squared");
  check::positive("controller.d_min", c.d_min);
  check::non_negative("controller.static_weight", c.static_weight);
  check::positive("controller.shaping.box_scale", c.shaping.box_scale);
  check::non_negative("controller.shaping.body_radius", c.shaping.body_radius);
  check::non_negative("controller.shaping.body_aspect", c.shaping.body_aspect);
  check::non_negative("controller.shaping.uncertainty_gain", c.shaping.uncertainty_gain);
  check::non_negative("controller.shaping.velocity_time", c.shaping.velocity_time);
  check::positive("controller.attitude_model.tau_roll", c.attitude_model.tau_roll);
  check::positive("controller.attitude_model.tau_pitch", c.attitude_model.tau_pitch);
  check::positive("controller.attitude_model.k_roll", c.attitude_model.k_roll);
  check::positive("controller.attitude_model.k_pitch", c.attitude_model.k_pitch);
  check::positive("controller.solver.tolerance", c.solver.tolerance);
  if (c.solver.hessian != HessianModel::exact && c.solver.hessian != HessianModel::gauss_newton)
    throw InvalidArgument("controller.solver.hessian", fmt::format("{}", static_cast<int>(c.solver.hessian)),
                          "must be exact or gauss_newton");
  check::non_negative("controller.solver.time_budget_us", c.solver.time_budget_us);
  if (c.solver.ipopt_fallback && !SIGHTLINE_HAS_IPOPT)
    throw InvalidArgument("controller.solver.ipopt_fallback", "true", "needs Sightline built with Ipopt");
  check::positive("controller.solver.ipopt_fallback_budget_s", c.solver.ipopt_fallback_budget_s);
  check::positive("controller.solver.state_limit", c.solver.state_limit);
  if (c.solver.qp_factorization != QpFactorization::riccati && c.solver.qp_factorization != QpFactorization::dense)
    throw InvalidArgument("controller.solver.qp_factorization",
                          fmt::format("{}", static_cast<int>(c.solver.qp_factorization)), "must be riccati or dense");
  if (c.solver.qp_method != QpMethod::automatic && c.solver.qp_method != QpMethod::condensed &&
      c.solver.qp_method != QpMethod::stagewise)
    throw InvalidArgument("controller.solver.qp_method", fmt::format("{}", static_cast<int>(c.solver.qp_method)),
                          "must be automatic, condensed or stagewise");
  c.emergency.validate();
  if (c.emergency.enabled && c.iterations_per_step != 1)
    throw InvalidArgument("controller.emergency.enabled", "true",
                          fmt::format("needs controller.iterations_per_step = 1 (it is {}): the re-solves hand "
                                      "their plan to the real-time iteration",
                                      c.iterations_per_step));
  check::positive("durations.plant_dt", durations.plant_dt);
  if (durations.plant_dt > c.control_period)
    throw InvalidArgument("durations.plant_dt", fmt::format("{}", durations.plant_dt),
                          "must not exceed controller.control_period");
  // The loop takes round(control_period / plant_dt) plant steps per control step: a plant_dt
  // that does not divide the control period would be flown as another one.
  if (const double r = c.control_period / durations.plant_dt; std::abs(r - std::round(r)) > 1e-9 * r)
    throw InvalidArgument("durations.plant_dt", fmt::format("{}", durations.plant_dt),
                          fmt::format("must divide controller.control_period = {} exactly", c.control_period));
  // A flight's steps are counted in an int and its log is held in memory: a period of 3e7 s
  // wrapped to a timeout at the first step, 1e9 s or a million goals ended in bad_alloc.
  if (goals.period / c.control_period > kMaxFlightSteps)
    throw InvalidArgument("goals.period", fmt::format("{}", goals.period),
                          fmt::format("must be at most {:g} control periods ({:g} s)", kMaxFlightSteps,
                                      kMaxFlightSteps * c.control_period));
  if (const double n = goals.list.empty() ? goals.count : static_cast<double>(goals.list.size());
      n * std::round(goals.period / c.control_period) > kMaxFlightSteps)
    throw InvalidArgument(goals.list.empty() ? "goals.count" : "goals.list", fmt::format("{:g} goals", n),
                          fmt::format("times goals.period = {} s must be at most {:g} control periods ({:g} s)",
                                      goals.period, kMaxFlightSteps, kMaxFlightSteps * c.control_period));
  check::non_negative("durations.planning_window", durations.planning_window);
  check::non_negative("durations.emergency_window", durations.emergency_window);
  validate_feasibility();
}

/// What can be flown at all (issue 27): the start and the listed goals above ground, clear of
/// every box by the body radius and inside the volume; random goals, whose height follows from
/// the target and the camera pitch, above ground and inside the volume over the whole sampling
/// range; and the target in the image from every goal. Such scenes used to pass and fail at
/// 0.00 s, or fly to a goal 94 m up.
inline void Scenario::validate_feasibility() const {
  const auto xyz = [](const Vector3& p) { return fmt::format("({:.6g}, {:.6g}, {:.6g})", p.x(), p.y(), p.z()); };
  const std::string box_text = fmt::format("volume [{}, {}]", xyz(volume.min), xyz(volume.max));
  const auto clear_of_boxes = [&](const std::string& field, const Vector3& p) {
    for (std::size_t i = 0; i < obstacles.size(); ++i)
      if (box_distance(obstacles[i], p) < vehicle.body_radius)
        throw InvalidArgument(field, xyz(p),
                              fmt::format("must be clear of obstacles[{}] by vehicle.body_radius = {} m", i,
                                          vehicle.body_radius));
  };
  const auto inside_volume = [&](const std::string& field, const std::string& what, const Vector3& p) {
    if (!volume.contains(p))
      throw InvalidArgument(field, what, fmt::format("puts the vehicle at {}, outside the {}", xyz(p), box_text));
  };
  // At a goal the vehicle hovers level, yawed to the target: the target must be in front of
  // the camera and inside the image there.
  const CameraParams cam = camera.params();
  const auto target_in_view = [&](const std::string& field, const std::string& what, const Goal& g) {
    QuadrotorModel::State x = QuadrotorModel::State::Zero();
    x.segment<3>(QuadrotorModel::kPx) = g.position;
    x[QuadrotorModel::kYaw] = g.yaw;
    const TargetProjection pr = project_target(cam, x, target.position, kTargetProjectionExtension);
    if (!(pr.p_CL.z() > 0.0))
      throw InvalidArgument(field, what,
                            fmt::format("leaves target.position behind the camera (depth {:.3g} m) at the goal {}",
                                        pr.p_CL.z(), xyz(g.position)));
    if (!(std::abs(pr.s.x()) <= 0.5 * camera.cols && std::abs(pr.s.y()) <= 0.5 * camera.rows))
      throw InvalidArgument(field, what,
                            fmt::format("puts target.position outside the {} x {} px image (at ({:.0f}, {:.0f}) px "
                                        "from its centre) at the goal {}",
                                        camera.cols, camera.rows, pr.s.x(), pr.s.y(), xyz(g.position)));
  };
  if (!goals.start_at_random_goal) {
    if (vehicle.start.z() < 0.0)
      throw InvalidArgument("vehicle.start", fmt::format("z = {}", vehicle.start.z()), "must be >= 0 (above ground)");
    clear_of_boxes("vehicle.start", vehicle.start);
    inside_volume("vehicle.start", xyz(vehicle.start), vehicle.start);
  }
  for (std::size_t i = 0; i < goals.list.size(); ++i) {
    const Goal g = goal_facing_target(goals.list[i], target.position, camera.pitch);
    const std::string field = fmt::format("goals.list[{}]", i);
    const std::string what = fmt::format("({}, {})", goals.list[i].x(), goals.list[i].y());
    if (!(g.position.z() > 0.0))
      throw InvalidArgument(field, fmt::format("z = {} m (from target.position and camera.pitch)", g.position.z()),
                            "must be above ground");
    clear_of_boxes(field, g.position);
    inside_volume(field, what, g.position);
    target_in_view(field, what, g);
  }
  if (goals.list.empty()) {
    for (const auto& [field, lo, hi, axis] : {std::tuple{"goals.x_range", goals.x_min, goals.x_max, 0},
                                               std::tuple{"goals.y_range", goals.y_min, goals.y_max, 1}})
      if (lo < volume.min[axis] || hi > volume.max[axis])
        throw InvalidArgument(field, fmt::format("[{}, {}]", lo, hi),
                              fmt::format("must lie inside the {}", box_text));
    // Height = target z + distance * tan(pitch): extreme at the range's nearest and farthest
    // points from the target. The camera's offset from the body centre matters most nearest.
    const Vector2 t = target.position.head<2>();
    const Vector2 nearest(std::clamp(t.x(), goals.x_min, goals.x_max), std::clamp(t.y(), goals.y_min, goals.y_max));
    const Vector2 farthest(std::abs(goals.x_min - t.x()) > std::abs(goals.x_max - t.x()) ? goals.x_min : goals.x_max,
                           std::abs(goals.y_min - t.y()) > std::abs(goals.y_max - t.y()) ? goals.y_min : goals.y_max);
    for (const Vector2& xy : {nearest, farthest}) {
      const Goal g = goal_facing_target(xy, target.position, camera.pitch);
      const double z = g.position.z();
      const std::string where = fmt::format(
          "puts the goal at ({}, {}) of goals.x_range/y_range at z = {:.6g} m, {} (the goal's height is "
          "target.position.z + distance * tan(pitch))",
          xy.x(), xy.y(), z, z > 0.0 ? fmt::format("outside the {}", box_text) : std::string("under ground"));
      if (!(z > 0.0) || z < volume.min.z() || z > volume.max.z())
        throw InvalidArgument("camera.pitch", fmt::format("{}", camera.pitch), where);
    }
    target_in_view("goals.x_range",
                   fmt::format("({}, {}), the point of goals.x_range/y_range nearest target.position", nearest.x(),
                               nearest.y()),
                   goal_facing_target(nearest, target.position, camera.pitch));
  }
  // A random scene must be drawable: the scenario's own seed's scene (sample_scene throws
  // naming `scene` when the settings leave no scene at all).
  if (scene.sampler == SceneSampler::random) {
    Rng rng(Rng::derive(seed, kSceneStream));
    (void)sample_scene(*this, rng);
  }
}

}  // namespace sightline
