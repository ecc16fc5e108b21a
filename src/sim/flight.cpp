// The closed-loop flight of sim/flight.hpp, compiled once into libsightline: every program
// that flies a scenario links this instead of instantiating the solver again. The loop knows
// the Controller interface only; the paper's NMPC is built by make_paper_controller().
#include "sightline/sim/flight.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <ctime>
#include <iterator>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "sightline/models/rk4.hpp"
#include "sightline/sim/attitude_controller.hpp"
#include "sightline/sim/multirotor_plant.hpp"
#include "sightline/sim/nmpc_controller.hpp"
#include "sightline/solvers/paper_rti_solver.hpp"

namespace sightline {

std::unique_ptr<Controller> make_paper_controller(const Scenario& s) {
  return std::make_unique<NmpcController<PaperOcp>>(make_scenario_ocp(s), s);
}

namespace {

// This thread's CPU time [us]: the controller's own work, without the time the operating
// system gave other threads (which the wall time includes).
double thread_cpu_us() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return 1e6 * static_cast<double>(ts.tv_sec) + 1e-3 * static_cast<double>(ts.tv_nsec);
}

std::unique_ptr<Controller> checked(std::unique_ptr<Controller> c) {
  if (!c) throw InvalidArgument("Flight.controller", "null", "must be a controller");
  return c;
}
}  // namespace

struct Flight::Impl {
 public:
  Impl(const Scenario& scenario, std::uint64_t seed, std::unique_ptr<Controller> controller)
      : s_(scenario_for_flight(validated(scenario), seed)),  // a random scene drawn from the seed
        seed_(seed),
        controller_(controller ? std::move(controller) : make_paper_controller(s_)),
        plant_(s_.vehicle.params, s_.durations.plant_dt),
        attitude_(s_.vehicle.params, s_.vehicle.attitude),
        camera_(s_.camera.params()),
        goal_rng_(Rng::derive(seed, 1)),
        noise_rng_(Rng::derive(seed, 2)),
        spawn_rng_(Rng::derive(seed, 3)),
        nominal_model_(s_.controller.attitude_model.params()) {
    detections_.resize(s_.obstacles.size() + 1);  // the boxes, then the cube
  }

  /// Flies every goal; stops at the first failure. Returns the log with its metrics.
  FlightLog run(const FlightRunOptions& options) {
    using M = QuadrotorModel;
    FlightLog log;
    log.seed = seed_;
    log.body = s_.vehicle.body();
    log.obstacles = s_.obstacles;
    const double tc = s_.controller.control_period;
    const int sub = std::max(1, static_cast<int>(std::lround(tc / s_.durations.plant_dt)));
    const double h = tc / sub;
    const int steps_per_goal = std::max(1, static_cast<int>(std::lround(s_.goals.period / tc)));
    delay_substeps_ = std::min(sub, static_cast<int>(std::lround(s_.controller.compute_delay / h)));
    delay_ = delay_substeps_ * h;

    // Goals: the start (optionally one more sampled goal), then the list or the sampler, each
    // made when it is given (the goal stream draws nothing else, so the order is the same as
    // drawing them all first, and a flight of a million goals does not hold them).
    Goal start{s_.vehicle.start, s_.vehicle.start_yaw};
    if (s_.goals.start_at_random_goal) start = sample_goal(s_, goal_rng_);
    std::size_t goals_made = 0;
    const auto next_goal = [&] {
      const std::size_t i = goals_made++;
      return s_.goals.list.empty() ? sample_goal(s_, goal_rng_)
                                   : goal_facing_target(s_.goals.list[i], s_.target.position, s_.camera.pitch);
    };
    Goal goal = next_goal();
    const std::int64_t planned = planned_steps();
    const std::int64_t total = options.max_steps >= 0 ? std::min(planned, options.max_steps) : planned;
    if (options.keep_steps) log.steps.reserve(static_cast<std::size_t>(total));
    MetricsAccumulator metrics(log.body.bounding_radius());

    plant_.reset(plant_.hover_state(start.position, start.yaw));
    const int n_static = static_cast<int>(s_.obstacles.size());
    {
      // The first detections, then the first estimate (the noise streams' order).
      for (int i = 0; i < n_static; ++i) detections_[static_cast<std::size_t>(i)] = detect_static(i);
      Observation first;
      first.state = estimate();
      first.goal = goal;
      first.new_goal = true;
      first.target = s_.target.position;
      first.obstacles = std::span<const Obstacle>(detections_.data(), static_cast<std::size_t>(n_static));
      controller_->reset(first);
    }
    applied_ = M::Input(kGravity, 0.0, 0.0, 0.0);  // the hover command

    bool airborne = false, dyn_scheduled = false, dyn_present = false;
    double t_goal = 0.0, t_spawn = 0.0, t_appeared = -kInf;
    Vector3 dyn_pos = Vector3::Zero(), dyn_vel = Vector3::Zero();
    Vector3 dyn_pending_pos = Vector3::Zero(), dyn_pending_vel = Vector3::Zero();
    SpawnDraw dyn_draw;
    Vector3 previous_goal = start.position;
    for (std::int64_t step = 0; step < total; ++step) {
      const double t = static_cast<double>(step) * tc;
      const int gi = static_cast<int>(step / steps_per_goal);
      if (step % steps_per_goal == 0) {  // a new goal
        if (step > 0) goal = next_goal();
        log.goals.push_back(GoalRecord{goal, t});
        for (FlightObserver* o : observers_) o->on_goal(log.goals.back());
        t_goal = t;
        if (s_.dynamic_obstacle.enabled &&
            (goal.position - previous_goal).norm() >= s_.dynamic_obstacle.min_goal_jump) {
          dyn_scheduled = true;
          t_spawn = t + s_.dynamic_obstacle.delay;
          draw_spawn(goal.position - previous_goal, dyn_draw);
          if (s_.dynamic_obstacle.placement == SpawnPlacement::at_goal) place_spawn(dyn_draw, dyn_pending_pos, dyn_pending_vel);
        }
        previous_goal = goal.position;
      }
      if (disturbance_ != nullptr)
        if (const std::optional<MultirotorState> moved = disturbance_->move(step, goal, plant_)) plant_.reset(*moved);
      if (dyn_scheduled && t >= t_spawn - 1e-9) {
        dyn_scheduled = false;
        if (s_.dynamic_obstacle.placement == SpawnPlacement::at_appearance)
          place_spawn(dyn_draw, dyn_pending_pos, dyn_pending_vel);
        dyn_pos = dyn_pending_pos;
        dyn_vel = dyn_pending_vel;
        keep_clear_of_vehicle(dyn_pos);
        dyn_present = true;
        t_appeared = t;
        log.spawns.push_back(SpawnRecord{t, dyn_pos, dyn_vel, s_.dynamic_obstacle.size});
        for (FlightObserver* o : observers_) o->on_spawn(log.spawns.back());
      }
      // Fresh detections every step: the controller sees every obstacle with sigma noise.
      for (int i = 0; i < n_static; ++i) detections_[static_cast<std::size_t>(i)] = detect_static(i);
      if (dyn_present) detections_[static_cast<std::size_t>(n_static)] = detect_dynamic(dyn_pos, dyn_vel);

      StepRecord r;
      r.t = t;
      r.goal = gi;
      r.phase = dyn_present && t - t_appeared < s_.durations.emergency_window - 1e-9 ? FlightPhase::emergency
                : t - t_goal < s_.durations.planning_window - 1e-9                   ? FlightPhase::planning
                                                                                     : FlightPhase::steady;
      const M::State x_true = true_state();
      Observation obs;
      obs.t = t;
      obs.goal = goal;
      obs.new_goal = step % steps_per_goal == 0;
      obs.target = s_.target.position;
      obs.obstacles = std::span<const Obstacle>(detections_.data(), static_cast<std::size_t>(n_static + dyn_present));
      const M::State x_hat = estimate();
      const double cpu0 = thread_cpu_us();
      const auto t0 = std::chrono::steady_clock::now();
      obs.state = compensated(x_hat);
      const ControlResult& sum = controller_->step(obs);
      r.compute_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
      r.compute_cpu_us = thread_cpu_us() - cpu0;
      r.command = sum.command;
      r.status = sum.status;
      r.source = sum.source;
      r.qp_iterations = sum.qp_iterations;
      r.emergency = sum.emergency;
      r.position = x_true.segment<3>(M::kPx);
      r.velocity = x_true.segment<3>(M::kVx);
      r.euler = x_true.segment<3>(M::kRoll);
      const TargetProjection pr = project_target(camera_, x_true, s_.target.position, kTargetProjectionExtension);
      r.pixel = pr.s;
      r.target_depth = pr.p_CL.z();
      r.thrust_g = r.command[M::kThrust] / kGravity;
      r.static_distance = nearest_box_distance(s_.obstacles, r.position);
      const Matrix3 R = plant_.attitude().toRotationMatrix();
      r.static_clearance = nearest_box_clearance(log.body, s_.obstacles, r.position, R);
      r.ground_clearance = log.body.ground_clearance(r.position, R);
      if (dyn_present) {
        const Vector3 cube = Vector3::Constant(s_.dynamic_obstacle.size);
        r.dynamic_distance = box_distance(dyn_pos, cube, r.position);
        r.dynamic_clearance = log.body.box_clearance(r.position, R, dyn_pos, cube);
        r.dynamic_position = dyn_pos;
      }
      r.goal_distance = (r.position - goal.position).norm();
      GoalRecord& gr = log.goals.back();
      if (!std::isfinite(gr.t_reached) && r.goal_distance <= s_.goals.reach_tolerance) gr.t_reached = t;

      FailureReason fail =
          r.command.allFinite() ? collision_of(r, airborne) : FailureReason::non_finite_command;
      airborne = airborne || r.position.z() > log.body.bounding_radius();
      if (fail == FailureReason::none || !options.stop_at_failure) {
        // Flying on through a failure, a non-finite command is not applied: the hover command is.
        const M::Input command = r.command.allFinite() ? r.command : M::Input(kGravity, 0.0, 0.0, 0.0);
        double torque = 0.0;
        for (int k = 0; k < sub; ++k) {
          // The previous command stays applied for the compute delay.
          const M::Input& u = k < delay_substeps_ ? applied_ : command;
          const AttitudeControllerOutput out = attitude_.compute(u, plant_.attitude(), plant_.body_rates());
          torque += out.torque.norm();
          plant_.step(out.rotor_speed_commands, h);
          dyn_pos += h * dyn_vel;
        }
        r.torque_norm = torque / sub;
        applied_ = command;
      }
      metrics.add(r);
      if (options.keep_steps) log.steps.push_back(r);
      for (FlightObserver* o : observers_) o->on_step(r);
      if (fail == FailureReason::none && (step + 1) % steps_per_goal == 0 && !std::isfinite(gr.t_reached))
        fail = FailureReason::goal_timeout;
      if (fail != FailureReason::none && log.failure == FailureReason::none) {
        log.failure = fail;
        log.failure_time = fail == FailureReason::goal_timeout ? t + tc : t;
      }
      if (fail != FailureReason::none && options.stop_at_failure) break;
    }
    log.metrics = metrics.finish(log.goals, s_.goals.period, log.failure, log.failure_time);
    return log;
  }

  [[nodiscard]] std::int64_t planned_steps() const noexcept {
    const double tc = s_.controller.control_period;
    const std::int64_t n_goals =
        s_.goals.list.empty() ? s_.goals.count : static_cast<std::int64_t>(s_.goals.list.size());
    return n_goals * std::max(1, static_cast<int>(std::lround(s_.goals.period / tc)));
  }
  [[nodiscard]] const Scenario& scenario() const noexcept { return s_; }
  [[nodiscard]] Controller& controller() noexcept { return *controller_; }
  void add_observer(FlightObserver& o) { observers_.push_back(&o); }
  void set_disturbance(PlantDisturbance& d) { disturbance_ = &d; }

 private:

  static const Scenario& validated(const Scenario& s) {
    s.validate();
    return s;
  }
  // The state the command will start from: the measurement predicted over the compute delay
  // with the NMPC's model (controller.attitude_model's QuadrotorModel) under the command still applied (when
  // compensating).
  [[nodiscard]] QuadrotorModel::State compensated(const QuadrotorModel::State& x_hat) const {
    if (!s_.controller.delay_compensation || !(delay_ > 0.0)) return x_hat;
    QuadrotorModel::State x_pred;
    predictor_.integrate(nominal_model_, x_hat, applied_, delay_, x_pred);
    return x_pred;
  }

  [[nodiscard]] QuadrotorModel::State true_state() const {
    QuadrotorModel::State x;
    x << plant_.position(), plant_.velocity(), plant_.euler_zyx();
    return x;
  }
  QuadrotorModel::State estimate() {
    QuadrotorModel::State x = true_state();
    const NoiseSettings& n = s_.noise;
    for (int i = 0; i < 9; ++i) {
      const double sigma = i < 3 ? n.position : i < 6 ? n.velocity : n.attitude;
      if (sigma > 0.0) x[i] += sigma * noise_rng_.normal();
    }
    return x;
  }
  Vector3 noisy(const Vector3& p) {
    const double sigma = s_.noise.obstacle;
    if (!(sigma > 0.0)) return p;
    const double a = noise_rng_.normal(), b = noise_rng_.normal(), c = noise_rng_.normal();
    return p + sigma * Vector3(a, b, c);
  }
  Obstacle detect_static(int i) {
    const BoxObstacle& b = s_.obstacles[static_cast<std::size_t>(i)];
    return static_detection(s_, b, noisy(b.center));
  }
  Obstacle detect_dynamic(const Vector3& p, const Vector3& v) {
    Obstacle o;
    o.position = noisy(p);
    o.velocity = v;
    o.size = Vector3::Constant(s_.dynamic_obstacle.size);
    o.uncertainty = s_.noise.obstacle;
    o.d_min = s_.controller.d_min;
    o.weight = s_.dynamic_obstacle.weight;
    return o;
  }

  // Moves the cube centre p away from the vehicle until its surface is min_appear_distance
  // from the vehicle's centre (along the line from the vehicle through p).
  void keep_clear_of_vehicle(Vector3& p) const {
    const double d_min = s_.dynamic_obstacle.min_appear_distance;
    const Vector3 size = Vector3::Constant(s_.dynamic_obstacle.size);
    const Vector3 me = plant_.position();
    if (box_distance(p, size, me) >= d_min) return;
    Vector3 dir = p - me;
    dir = dir.norm() > 1e-9 ? Vector3(dir.normalized()) : Vector3::UnitX();
    double lo = 0.0, hi = d_min + size.norm();  // bisection on the distance along dir
    for (int i = 0; i < 50; ++i) {
      const double mid = 0.5 * (lo + hi);
      (box_distance(me + mid * dir, size, me) < d_min ? lo : hi) = mid;
    }
    p = me + hi * dir;
  }

  // The spawner's random draws, taken when the goal is given (whatever the placement, so that
  // both placements fly the same draws on a seed).
  struct SpawnDraw {
    Vector3 jump = Vector3::Zero();    // the goal jump
    Vector3 jitter = Vector3::Zero();  // [m]
    Vector3 velocity = Vector3::Zero();  // per_axis, sphere: the velocity; towards_vehicle: unused
  };
  void draw_spawn(const Vector3& jump, SpawnDraw& draw) {
    const DynamicObstacleSettings& d = s_.dynamic_obstacle;
    draw.jump = jump;
    const double jx = spawn_rng_.uniform(-1.0, 1.0), jy = spawn_rng_.uniform(-1.0, 1.0),
                 jz = spawn_rng_.uniform(-1.0, 1.0);
    draw.jitter = d.jitter * Vector3(jx, jy, jz);
    switch (d.direction) {
      case DirectionRule::per_axis: {
        const double vx = spawn_rng_.uniform(-1.0, 1.0), vy = spawn_rng_.uniform(-1.0, 1.0),
                     vz = spawn_rng_.uniform(-1.0, 1.0);
        draw.velocity = d.speed * Vector3(vx, vy, vz);
        break;
      }
      case DirectionRule::sphere: {
        Vector3 u;
        do {
          const double ux = spawn_rng_.normal(), uy = spawn_rng_.normal(), uz = spawn_rng_.normal();
          u = Vector3(ux, uy, uz);
        } while (u.norm() < 1e-9);
        draw.velocity = d.speed * u.normalized();
        break;
      }
      case DirectionRule::towards_vehicle: draw.velocity.setZero(); break;
    }
  }

  // Where the cube will appear and how it moves, from the plan as it is now (when the goal is
  // given, or when the cube appears): the planned position lead_time ahead (linear between
  // nodes), plus jump_fraction of the goal jump, plus the jitter.
  void place_spawn(const SpawnDraw& draw, Vector3& p, Vector3& v) const {
    const DynamicObstacleSettings& d = s_.dynamic_obstacle;
    p = controller_->planned_position(d.lead_time).value_or(plant_.position());
    p += d.jump_fraction * draw.jump + draw.jitter;
    v = draw.velocity;
    if (d.direction == DirectionRule::towards_vehicle) {
      const Vector3 to = plant_.position() - p;
      v = to.norm() > 1e-9 ? Vector3(d.speed * to.normalized()) : Vector3::Zero();
    }
  }

  Scenario s_;
  std::uint64_t seed_;
  std::unique_ptr<Controller> controller_;
  std::vector<FlightObserver*> observers_;
  PlantDisturbance* disturbance_ = nullptr;
  std::vector<Obstacle> detections_;  // this step's, sized once
  MultirotorPlant plant_;
  AttitudeController attitude_;
  CameraParams camera_;
  Rng goal_rng_, noise_rng_, spawn_rng_;
  QuadrotorModel nominal_model_;                   // delay compensation: the NMPC's model
  Rk4<QuadrotorModel> predictor_{};
  QuadrotorModel::Input applied_ = QuadrotorModel::Input::Zero();  // command the plant runs on
  int delay_substeps_ = 0;                         // plant steps on the previous command
  double delay_ = 0.0;                             // [s] compute delay as simulated
};

Flight::Flight(const Scenario& scenario, std::uint64_t seed) : impl_(std::make_unique<Impl>(scenario, seed, nullptr)) {}
Flight::Flight(const Scenario& scenario, std::uint64_t seed, std::unique_ptr<Controller> controller)
    : impl_(std::make_unique<Impl>(scenario, seed, checked(std::move(controller)))) {}
Flight::~Flight() = default;
Flight::Flight(Flight&&) noexcept = default;
Flight& Flight::operator=(Flight&&) noexcept = default;
FlightLog Flight::run(const FlightRunOptions& options) { return impl_->run(options); }
std::int64_t Flight::planned_steps() const noexcept { return impl_->planned_steps(); }
const Scenario& Flight::scenario() const noexcept { return impl_->scenario(); }
Controller& Flight::controller() noexcept { return impl_->controller(); }
void Flight::add_observer(FlightObserver& observer) { impl_->add_observer(observer); }
void Flight::set_disturbance(PlantDisturbance& disturbance) { impl_->set_disturbance(disturbance); }

FlightLog fly(const Scenario& scenario, std::uint64_t seed) {
  return Flight(scenario, seed).run();
}
FlightLog fly(const Scenario& scenario, std::uint64_t seed, const ControllerFactory& factory) {
  if (!factory) return fly(scenario, seed);
  scenario.validate();
  return Flight(scenario, seed, factory(scenario)).run();
}

std::string flight_csv_header() {
  return "t,goal,phase,px,py,pz,vx,vy,vz,roll,pitch,yaw,cmd_thrust,cmd_roll,cmd_pitch,cmd_yaw_rate,status,source,"
         "qp_iterations,compute_us,pixel_u,pixel_v,pixel_error,target_depth,torque_norm,thrust_g,static_distance,"
         "dynamic_distance,goal_distance,goal_x,goal_y,goal_z,dyn_x,dyn_y,dyn_z,static_clearance,dynamic_clearance,"
         "ground_clearance,emergency\n";
}

void append_flight_csv_row(std::string& o, const StepRecord& s, const Goal& g) {
  fmt::format_to(
      std::back_inserter(o),
      "{:.3f},{},{},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{},{},"
      "{},{:.1f},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},"
      "{:.6g},{:.6g},{:.6g},{:.6g},{}\n",
      s.t, s.goal, to_string(s.phase), s.position.x(), s.position.y(), s.position.z(), s.velocity.x(), s.velocity.y(),
      s.velocity.z(), s.euler.x(), s.euler.y(), s.euler.z(), s.command[0], s.command[1], s.command[2], s.command[3],
      to_string(s.status), to_string(s.source), s.qp_iterations, s.compute_us, s.pixel.x(), s.pixel.y(),
      s.pixel.norm(), s.target_depth, s.torque_norm, s.thrust_g, s.static_distance, s.dynamic_distance,
      s.goal_distance, g.position.x(), g.position.y(), g.position.z(), s.dynamic_position.x(),
      s.dynamic_position.y(), s.dynamic_position.z(), s.static_clearance, s.dynamic_clearance, s.ground_clearance,
      to_string(s.emergency));
}

std::string flight_csv(const FlightLog& log) {
  std::string o = flight_csv_header();
  for (const StepRecord& s : log.steps) append_flight_csv_row(o, s, log.goals[static_cast<std::size_t>(s.goal)].goal);
  return o;
}

FlightCsvWriter::FlightCsvWriter(const std::string& path) : path_(path), file_(std::fopen(path.c_str(), "wb")) {
  if (file_ == nullptr) throw std::runtime_error(fmt::format("cannot write {}", path_));
  buffer_ = flight_csv_header();
  buffer_.reserve(kFlushBytes + 1024);
}
FlightCsvWriter::~FlightCsvWriter() {
  if (file_ != nullptr) std::fclose(file_);
}
void FlightCsvWriter::on_goal(const GoalRecord& goal) { goal_ = goal.goal; }
void FlightCsvWriter::on_step(const StepRecord& step) {
  append_flight_csv_row(buffer_, step, goal_);
  if (buffer_.size() >= kFlushBytes) flush();
}
void FlightCsvWriter::flush() {
  if (file_ != nullptr && !buffer_.empty() && std::fwrite(buffer_.data(), 1, buffer_.size(), file_) != buffer_.size())
    failed_ = true;
  buffer_.clear();
}
void FlightCsvWriter::close() {
  flush();
  if (file_ != nullptr && std::fclose(file_) != 0) failed_ = true;
  file_ = nullptr;
  if (failed_) throw std::runtime_error(fmt::format("writing {} failed", path_));
}

std::vector<std::string> tuning_warnings(const Scenario& s, const FlightMetrics& m) {
  std::vector<std::string> w;
  if (m.steps > 0 && m.fallback_count > kFallbackWarnFraction * m.steps)
    w.push_back(fmt::format("{} of {} control steps ({:.1f} %) did not come from their own QP (fallbacks): check the "
                            "controller weights (controller.q_stage, r_input, perception_h) and controller.dt",
                            m.fallback_count, m.steps, 100.0 * m.fallback_count / m.steps));
  const double half_diagonal = 0.5 * std::hypot(s.camera.cols, s.camera.rows);
  if (m.steps > 0 && m.avg_pixel_error > half_diagonal)
    w.push_back(fmt::format("the target's average image error {:.0f} px exceeds the image's half-diagonal {:.0f} px: "
                            "it was out of view most of the time; check controller.perception_h against the other "
                            "weights (controller.static_weight, dynamic_obstacle.weight)",
                            m.avg_pixel_error, half_diagonal));
  return w;
}

std::vector<std::string> preflight_warnings(const Scenario& s, std::uint64_t seed, const ControllerFactory& factory) {
  s.validate();
  Flight flight = factory ? Flight(s, seed, factory(s)) : Flight(s, seed);
  const FlightLog log = flight.run({.keep_steps = true, .max_steps = kPreflightSteps});
  std::vector<std::string> w;
  for (const StepRecord& r : log.steps)
    if (r.source != CommandSource::optimal) {
      w.push_back(fmt::format("control step {} of the first {} (t = {:.2f} s) did not come from its own QP (status "
                              "{}, command from {}): a weight or controller.dt may make the problem unsolvable",
                              static_cast<int>(std::lround(r.t / s.controller.control_period)), kPreflightSteps, r.t,
                              to_string(r.status), to_string(r.source)));
      break;
    }
  return w;
}

std::string flight_summary(const FlightLog& log) {
  const FlightMetrics& m = log.metrics;
  return fmt::format(
      "{} (seed {}): {:.2f} s, goals {}/{}, failure {}{}, pixel error avg {:.1f} max {:.1f} px, torque {:.4f} N m, "
      "thrust {:.3f} g, min clearance {:.3f} m, fallbacks {}, non-solved steps {}, compute median {:.0f}/{:.0f}/{:.0f} "
      "us (planning/steady/emergency)",
      m.failed() ? "FAILED" : "ok", log.seed, log.steps.empty() ? 0.0 : log.steps.back().t, m.goals_reached,
      m.goals_given, to_string(m.failure),
      m.failed() ? fmt::format(" at {:.2f} s", m.failure_time) : std::string(), m.avg_pixel_error,
      m.max_pixel_error, m.avg_torque, m.avg_thrust_g, m.min_clearance, m.fallback_count, m.failed_qp_count,
      m.timing[0].median_us, m.timing[1].median_us, m.timing[2].median_us);
}

}  // namespace sightline
