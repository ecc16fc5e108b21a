// The fault-injection soak of sim/soak.hpp, compiled once into libsightline.
#include "sightline/sim/soak.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <exception>
#include <limits>
#include <numbers>
#include <string>
#include <string_view>
#include <vector>

#include <fmt/format.h>

#include <memory>

#include "sightline/sim/attitude_controller.hpp"
#include "sightline/sim/flight.hpp"
#include "sightline/sim/multirotor_plant.hpp"
#include "sightline/solvers/fault_injection.hpp"
#include "sightline/solvers/paper_rti_solver.hpp"

namespace sightline {

SoakPercentiles soak_percentiles(std::vector<double> v) {
  SoakPercentiles p;
  if (v.empty()) return p;
  std::sort(v.begin(), v.end());
  auto at = [&](double q) {
    const auto i = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size())));
    return v[std::min(v.size() - 1, i == 0 ? 0 : i - 1)];
  };
  p.p50 = at(0.5);
  p.p99 = at(0.99);
  p.p999 = at(0.999);
  p.max = v.back();
  return p;
}

struct Soak::Impl {
 public:
  using M = QuadrotorModel;
  using State = M::State;
  using Input = M::Input;

  explicit Impl(const SoakSettings& settings)
      : set_(validated(settings)),
        s_(set_.scenario),
        solver_(make_scenario_ocp(s_), rti_settings(set_)),
        plant_(s_.vehicle.params, s_.durations.plant_dt),
        attitude_(s_.vehicle.params, s_.vehicle.attitude),
        camera_(s_.camera.params()),
        fault_rng_(Rng::derive(set_.seed, 11)),
        goal_rng_(Rng::derive(set_.seed, 12)),
        noise_rng_(Rng::derive(set_.seed, 13)) {}

  SoakReport run() {
    SoakReport rep;
    rep.recovery_bound = set_.recovery_bound;
    rep.budget_us = set_.budget_us;
    std::vector<double> times;
    times.reserve(static_cast<std::size_t>(set_.steps));
    const double tc = s_.controller.control_period;
    const int sub = std::max(1, static_cast<int>(std::lround(tc / s_.durations.plant_dt)));
    const double h = tc / sub;
    const auto steps_per_goal = std::max<std::int64_t>(1, std::lround(s_.goals.period / tc));
    const Input lb = s_.controller.u_lb, ub = s_.controller.u_ub;
    rep.fingerprint = 1469598103934665603ULL;

    goal_ = sample_goal(s_, goal_rng_);
    plant_.reset(plant_.hover_state(goal_.position, goal_.yaw));
    PaperOcp& ocp = solver_.ocp();
    solver_.reset(true_state());

    bool active = false;       // a fault is active
    int remaining = 0;         // its steps left, including this one
    int recovering = -1;       // steps since the fault cleared; -1: not recovering
    int first_step = 0;        // the fault's first step
    SoakFault kind = SoakFault::nan_state;
    double absurd = 0.0;
    int entry = 0;
    Vector3 offset = Vector3::Zero();

    for (std::int64_t step = 0; step < set_.steps; ++step) {
      if (step % steps_per_goal == 0) {
        goal_ = sample_goal(s_, goal_rng_);
        ocp.term<NavigationCost>().set_reference(hover_state(goal_.position, goal_.yaw));
        ++rep.goals;
      }
      // A new fault only at a normal step.
      if (!active && recovering < 0 && fault_rng_.uniform() < set_.fault_rate) {
        active = true;
        kind = static_cast<SoakFault>(fault_rng_.next() % kSoakFaultKinds);
        remaining = kind == SoakFault::teleport ? 1 : 1 + static_cast<int>(fault_rng_.next() % static_cast<std::uint64_t>(set_.max_fault_steps));
        first_step = 1;
        entry = static_cast<int>(fault_rng_.next() % 9);
        const double sign = fault_rng_.uniform() < 0.5 ? -1.0 : 1.0;
        absurd = sign * std::pow(10.0, fault_rng_.uniform(2.0, 20.0));
        offset = Vector3(fault_rng_.uniform(-1.0, 1.0), fault_rng_.uniform(-1.0, 1.0), fault_rng_.uniform(-1.0, 1.0));
        ++rep.faults[static_cast<std::size_t>(kind)];
        start_fault(kind, remaining);
      }
      const SoakFault k = kind;
      if (active) ++rep.fault_steps[static_cast<std::size_t>(k)];

      // Detections of this step: the scenario's boxes, then the fault's changes.
      const State x_true = true_state();
      State x_hat = x_true;
      ocp.clear_obstacles();
      for (const BoxObstacle& b : s_.obstacles) ocp.add_obstacle(detect(b.center, b.size));
      ocp.set_target(s_.target.position);
      if (active) corrupt_environment(k, x_true, offset, rep, step);
      if (active && (k == SoakFault::nan_state || k == SoakFault::inf_state || k == SoakFault::absurd_state)) {
        x_hat[entry] = k == SoakFault::nan_state ? std::numeric_limits<double>::quiet_NaN()
                       : k == SoakFault::inf_state ? std::copysign(std::numeric_limits<double>::infinity(), absurd)
                                                   : absurd;
      }

      // The control step.
      Input u = ocp.hover();
      SolverStatus status = SolverStatus::invalid_input;
      CommandSource source = CommandSource::hover;
      const auto t0 = std::chrono::steady_clock::now();
      bool threw = false;
      try {
        solver_.prepare();
        if (active && k == SoakFault::target_at_camera) {
          // At the very point the QP is linearised at: the projection's singular point.
          ocp.set_target(camera_centre(solver_.states()[0]));
          solver_.prepare();
        }
        const auto& sum = solver_.feedback(x_hat);
        u = sum.command;
        status = sum.status;
        source = sum.source;
      } catch (const std::exception& e) {
        threw = true;
        violate(rep, SoakViolation::exception, step, active, k, e.what());
      } catch (...) {
        threw = true;
        violate(rep, SoakViolation::exception, step, active, k, "unknown exception");
      }
      const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
      times.push_back(us);
      const bool tiny = active && k == SoakFault::tiny_budget;
      if (set_.budget_us > 0.0 && !tiny && us > set_.budget_us) {
        ++rep.budget_hits;
        rep.budget_overrun_max_us = std::max(rep.budget_overrun_max_us, us - set_.budget_us);
      }

      // Checks.
      ++rep.status_counts[static_cast<std::size_t>(status)];
      ++rep.source_counts[static_cast<std::size_t>(source)];
      mix(rep.fingerprint, u, status, source);
      if (!u.allFinite()) {
        violate(rep, SoakViolation::non_finite_command, step, active, k, fmt::format("u = ({}, {}, {}, {})", u[0], u[1], u[2], u[3]));
        u = ocp.hover();
      } else if ((u.array() < lb.array()).any() || (u.array() > ub.array()).any()) {
        violate(rep, SoakViolation::out_of_bounds, step, active, k, fmt::format("u = ({}, {}, {}, {})", u[0], u[1], u[2], u[3]));
      }
      const bool normal = status == SolverStatus::solved && source == CommandSource::optimal;
      if (!threw) {
        const std::string_view why = status_problem(active ? &k : nullptr, first_step != 0,
                                                  active && k == SoakFault::absurd_state && std::abs(absurd) > solver_.settings().state_limit,
                                                  status, source);
        if (!why.empty())
          violate(rep, SoakViolation::wrong_status, step, active, k,
                  fmt::format("{} (status {}, source {})", why, to_string(status), to_string(source)));
      }
      if (recovering >= 0) {
        if (normal) {
          rep.recovery_steps.push_back(recovering);
          int& worst = rep.recovery_max[static_cast<std::size_t>(k)];
          worst = std::max(worst, recovering);
          recovering = -1;
        } else if (++recovering > set_.recovery_bound) {
          violate(rep, SoakViolation::not_recovered, step, false, k,
                  fmt::format("status {}, source {}", to_string(status), to_string(source)));
          rep.recovery_steps.push_back(recovering);
          recovering = -1;
        }
      }
      first_step = 0;
      if (active && --remaining == 0) {  // the fault clears after this step
        active = false;
        end_fault(k);
        recovering = 0;
      }

      // The plant, with a rescue after a crash or a drift.
      for (int i = 0; i < sub; ++i) {
        const AttitudeControllerOutput out = attitude_.compute(u, plant_.attitude(), plant_.body_rates());
        plant_.step(out.rotor_speed_commands, h);
      }
      if (plant_.below_ground(0.0) || (plant_.position() - goal_.position).norm() > set_.rescue_distance ||
          !plant_.position().allFinite()) {
        plant_.reset(plant_.hover_state(goal_.position, goal_.yaw));
        ++rep.rescues;
      }
      ++rep.steps;
    }
    rep.step_us = soak_percentiles(std::move(times));
    rep.fallback_need_us = solver_.fallback_need_us();
    return rep;
  }

  [[nodiscard]] const SoakSettings& settings() const noexcept { return set_; }

 private:
  static const SoakSettings& validated(const SoakSettings& s) {
    s.validate();
    return s;
  }
  static RtiSettings rti_settings(const SoakSettings& s) {
    RtiSettings rs;
    rs.control_period = s.scenario.controller.control_period;
    rs.ipopt_fallback = s.ipopt_fallback;
    rs.time_budget_us = s.budget_us;
    return rs;
  }

  [[nodiscard]] State true_state() const {
    State x;
    x << plant_.position(), plant_.velocity(), plant_.euler_zyx();
    return x;
  }
  Obstacle detect(const Vector3& p, const Vector3& size) {
    Obstacle o;
    const double sigma = s_.noise.obstacle;
    const double a = noise_rng_.normal(), b = noise_rng_.normal(), c = noise_rng_.normal();
    o.position = p + sigma * Vector3(a, b, c);
    o.size = size;
    o.uncertainty = sigma;
    o.d_min = s_.controller.d_min;
    o.weight = s_.controller.static_weight;
    return o;
  }
  /// Camera centre and optical axis in the world for state x.
  [[nodiscard]] Vector3 camera_centre(const State& x) const {
    const Matrix3 R = quaternion_from_euler_zyx(x[M::kRoll], x[M::kPitch], x[M::kYaw]).toRotationMatrix();
    return x.segment<3>(M::kPx) + R * camera_.p_BC;
  }
  [[nodiscard]] Vector3 camera_axis(const State& x) const {
    const Matrix3 R = quaternion_from_euler_zyx(x[M::kRoll], x[M::kPitch], x[M::kYaw]).toRotationMatrix();
    return R * camera_.R_BC.col(2);
  }

  void start_fault(SoakFault k, int steps) {
    switch (k) {
      case SoakFault::teleport: {
        MultirotorState st = plant_.hover_state(Vector3::Zero());
        st.position = goal_.position + Vector3(fault_rng_.uniform(-5.0, 5.0), fault_rng_.uniform(-5.0, 5.0),
                                               fault_rng_.uniform(-1.0, 3.0));
        st.position.z() = std::max(st.position.z(), 0.3);
        st.velocity = Vector3(fault_rng_.uniform(-3.0, 3.0), fault_rng_.uniform(-3.0, 3.0), fault_rng_.uniform(-2.0, 2.0));
        st.attitude = quaternion_from_euler_zyx(fault_rng_.uniform(-0.5, 0.5), fault_rng_.uniform(-0.5, 0.5),
                                                fault_rng_.uniform(-3.14, 3.14));
        st.body_rates = Vector3(fault_rng_.uniform(-1.0, 1.0), fault_rng_.uniform(-1.0, 1.0), fault_rng_.uniform(-1.0, 1.0));
        plant_.reset(st);
        break;
      }
      case SoakFault::tiny_budget:
        solver_.set_time_budget_us(1.0);
        inject_failures(solver_, 1, 0);
        break;
      case SoakFault::qp_failure: inject_failures(solver_, steps, 0); break;
      case SoakFault::qp_and_fallback_failure: inject_failures(solver_, steps, steps); break;
      default: break;
    }
  }
  void end_fault(SoakFault k) {
    if (k == SoakFault::tiny_budget) solver_.set_time_budget_us(set_.budget_us);
  }

  void corrupt_environment(SoakFault k, const State& x, const Vector3& offset, SoakReport& rep, std::int64_t step) {
    PaperOcp& ocp = solver_.ocp();
    const Vector3 p = x.segment<3>(M::kPx);
    switch (k) {
      case SoakFault::obstacle_on_vehicle: ocp.add_obstacle(detect(p, Vector3::Constant(0.3))); break;
      case SoakFault::obstacle_in_ellipsoid: {
        const Obstacle o = detect(p, Vector3::Constant(0.3));
        const Vector3 a = ocp.environment().obstacles.shaping().semi_axes(o);
        Obstacle inside = o;
        inside.position = p + 0.6 * a.cwiseProduct(offset) / std::sqrt(3.0);  // d'Wd <= 0.36
        ocp.add_obstacle(inside);
        break;
      }
      case SoakFault::obstacles_none: ocp.clear_obstacles(); break;
      case SoakFault::obstacles_max: {
        for (int i = ocp.environment().obstacles.size(); i < kMaxObstacles; ++i) {
          const double ang = 2.0 * std::numbers::pi * i / kMaxObstacles;
          const double r = 0.5 + 1.5 * (0.5 + 0.5 * offset.x());
          ocp.add_obstacle(detect(p + Vector3(r * std::cos(ang), r * std::sin(ang), 0.3 * offset.z()),
                                  Vector3::Constant(0.2 + 0.1 * i)));
        }
        break;
      }
      case SoakFault::obstacle_invalid: {
        Obstacle bad = detect(p, Vector3::Constant(0.3));
        bad.position[static_cast<Eigen::Index>(step % 3)] = std::numeric_limits<double>::quiet_NaN();
        const int before = ocp.environment().obstacles.size();
        bool threw = false;
        try {
          ocp.set_obstacle(0, bad);
        } catch (const InvalidArgument&) {
          threw = true;
        }
        if (!threw || ocp.environment().obstacles.size() != before || !ocp.environment().obstacles[0].is_valid())
          violate(rep, SoakViolation::setter_accepted, step, true, k, "Ocp::set_obstacle accepted a NaN obstacle");
        break;
      }
      case SoakFault::target_behind: ocp.set_target(camera_centre(x) - 3.0 * camera_axis(x)); break;
      default: break;
    }
  }

  /// Empty when status and source are consistent and say what the fault implies.
  static std::string_view status_problem(const SoakFault* k, bool first, bool beyond_limit, SolverStatus st,
                                         CommandSource src) {
    const bool failed = st == SolverStatus::qp_failed || st == SolverStatus::infeasible;
    const bool stored = src == CommandSource::previous_plan || src == CommandSource::hover;
    if ((st == SolverStatus::solved) != (src == CommandSource::optimal)) return "status and source disagree";
    if (st == SolverStatus::invalid_input && !stored) return "invalid_input without plan/hover";
    if (!k) return {};
    if (beyond_limit && st != SolverStatus::invalid_input) return "state beyond RtiSettings::state_limit accepted";
    switch (*k) {
      case SoakFault::nan_state:
      case SoakFault::inf_state:
        return st == SolverStatus::invalid_input ? std::string_view{} : "non-finite state not reported as invalid_input";
      case SoakFault::qp_failure:
        return failed ? std::string_view{} : "forced QP failure not reported";
      case SoakFault::qp_and_fallback_failure:
        return failed && stored ? std::string_view{} : "forced QP + fallback failure not reported";
      case SoakFault::tiny_budget:
        return !first || (failed && stored) ? std::string_view{} : "fallback ran beyond the time budget";
      default: return {};
    }
  }

  static void violate(SoakReport& rep, SoakViolation v, std::int64_t step, bool active, SoakFault k,
                      std::string_view what) {
    ++rep.violations[static_cast<std::size_t>(v)];
    if (rep.first_violations.size() < 20)
      rep.first_violations.push_back(fmt::format("step {}: {} ({} {}): {}", step, to_string(v),
                                                 active ? "during" : "after", to_string(k), what));
  }

  static void mix(std::uint64_t& h, const Input& u, SolverStatus st, CommandSource src) {
    auto byte = [&h](unsigned char b) { h = (h ^ b) * 1099511628211ULL; };
    for (int i = 0; i < u.size(); ++i) {
      std::uint64_t bits = 0;
      const double v = u[i];
      std::memcpy(&bits, &v, sizeof bits);
      for (int j = 0; j < 8; ++j) byte(static_cast<unsigned char>(bits >> (8 * j)));
    }
    byte(static_cast<unsigned char>(st));
    byte(static_cast<unsigned char>(src));
  }

  SoakSettings set_;
  Scenario s_;
  RtiSolver<PaperOcp> solver_;
  MultirotorPlant plant_;
  AttitudeController attitude_;
  CameraParams camera_;
  Rng fault_rng_, goal_rng_, noise_rng_;
  Goal goal_{};
};

Soak::Soak(const SoakSettings& settings) : impl_(std::make_unique<Impl>(settings)) {}
Soak::~Soak() = default;
Soak::Soak(Soak&&) noexcept = default;
Soak& Soak::operator=(Soak&&) noexcept = default;
SoakReport Soak::run() { return impl_->run(); }
const SoakSettings& Soak::settings() const noexcept { return impl_->settings(); }

std::string soak_markdown(const SoakReport& r) {
  std::string o;
  o += fmt::format("| figure | value |\n|---|---|\n");
  o += fmt::format("| control steps | {} |\n", r.steps);
  o += fmt::format("| faults injected | {} |\n", r.total_faults());
  o += fmt::format("| violations | {} |\n", r.total_violations());
  for (int v = 0; v < kSoakViolationKinds; ++v)
    if (r.violations[static_cast<std::size_t>(v)] > 0)
      o += fmt::format("| - {} | {} |\n", to_string(static_cast<SoakViolation>(v)), r.violations[static_cast<std::size_t>(v)]);
  o += fmt::format("| recovery bound | {} steps |\n", r.recovery_bound);
  o += fmt::format("| recovery steps, median / max | {} / {} |\n", r.recovery_median(), r.recovery_worst());
  o += fmt::format("| step time p50 / p99 / p99.9 / max | {:.1f} / {:.1f} / {:.1f} / {:.1f} us |\n", r.step_us.p50,
                   r.step_us.p99, r.step_us.p999, r.step_us.max);
  if (r.budget_us > 0.0)
    o += fmt::format("| budget {:.0f} us: steps over it / worst overrun | {} / {:.1f} us |\n", r.budget_us,
                     r.budget_hits, r.budget_overrun_max_us);
  if (r.fallback_need_us > 0.0)
    o += fmt::format("| Ipopt fallback runs if this much budget is left | {:.0f} us |\n", r.fallback_need_us);
  else
    o += "| budget | none |\n";
  o += fmt::format("| plant rescues (crash or drift) | {} |\n", r.rescues);
  o += fmt::format("| goals | {} |\n", r.goals);
  std::string st, src;
  for (int i = 0; i < 6; ++i)
    st += fmt::format("{}{} {}", i ? ", " : "", to_string(static_cast<SolverStatus>(i)), r.status_counts[static_cast<std::size_t>(i)]);
  for (int i = 0; i < 4; ++i)
    src += fmt::format("{}{} {}", i ? ", " : "", to_string(static_cast<CommandSource>(i)), r.source_counts[static_cast<std::size_t>(i)]);
  o += fmt::format("| status counts | {} |\n| source counts | {} |\n", st, src);
  o += fmt::format("| fingerprint | {:016x} |\n\n", r.fingerprint);
  o += "| fault | injected | steps active | worst recovery [steps] |\n|---|---|---|---|\n";
  for (int k = 0; k < kSoakFaultKinds; ++k) {
    const auto i = static_cast<std::size_t>(k);
    o += fmt::format("| {} | {} | {} | {} |\n", to_string(static_cast<SoakFault>(k)), r.faults[i], r.fault_steps[i],
                     r.recovery_max[i]);
  }
  return o;
}

std::string soak_csv(const SoakReport& r) {
  std::string o = "figure,value\n";
  o += fmt::format("steps,{}\nfaults,{}\nviolations,{}\n", r.steps, r.total_faults(), r.total_violations());
  for (int v = 0; v < kSoakViolationKinds; ++v)
    o += fmt::format("violations.{},{}\n", to_string(static_cast<SoakViolation>(v)), r.violations[static_cast<std::size_t>(v)]);
  o += fmt::format("recovery_bound,{}\nrecovery_median,{}\nrecovery_max,{}\n", r.recovery_bound, r.recovery_median(),
                   r.recovery_worst());
  o += fmt::format("step_us_p50,{:.2f}\nstep_us_p99,{:.2f}\nstep_us_p999,{:.2f}\nstep_us_max,{:.2f}\n", r.step_us.p50,
                   r.step_us.p99, r.step_us.p999, r.step_us.max);
  o += fmt::format("budget_us,{}\nbudget_hits,{}\nbudget_overrun_max_us,{:.2f}\nfallback_need_us,{:.2f}\n", r.budget_us,
                   r.budget_hits, r.budget_overrun_max_us, r.fallback_need_us);
  o += fmt::format("rescues,{}\ngoals,{}\nfingerprint,{:016x}\n", r.rescues, r.goals, r.fingerprint);
  for (int i = 0; i < 6; ++i)
    o += fmt::format("status.{},{}\n", to_string(static_cast<SolverStatus>(i)), r.status_counts[static_cast<std::size_t>(i)]);
  for (int i = 0; i < 4; ++i)
    o += fmt::format("source.{},{}\n", to_string(static_cast<CommandSource>(i)), r.source_counts[static_cast<std::size_t>(i)]);
  for (int k = 0; k < kSoakFaultKinds; ++k) {
    const auto i = static_cast<std::size_t>(k);
    const auto name = to_string(static_cast<SoakFault>(k));
    o += fmt::format("faults.{},{}\nfault_steps.{},{}\nrecovery_max.{},{}\n", name, r.faults[i], name, r.fault_steps[i],
                     name, r.recovery_max[i]);
  }
  return o;
}

}  // namespace sightline
