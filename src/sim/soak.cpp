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

#include <memory>
#include <optional>
#include <span>

#include <fmt/format.h>

#include "sightline/sim/flight.hpp"
#include "sightline/sim/multirotor_plant.hpp"
#include "sightline/sim/nmpc_controller.hpp"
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

namespace {

using M = QuadrotorModel;
using State = M::State;
using Input = M::Input;

const Input kHover(kGravity, 0.0, 0.0, 0.0);

// The scenario the soak flies: the settings' scene and tuning, a sampled goal every
// goals.period from a sampled start, for `steps` control steps.
Scenario soak_scenario(const SoakSettings& set) {
  Scenario s = set.scenario;
  s.goals.list.clear();
  s.goals.start_at_random_goal = true;
  const auto per_goal = std::max<std::int64_t>(1, std::lround(s.goals.period / s.controller.control_period));
  s.goals.count = static_cast<int>((set.steps + per_goal - 1) / per_goal);
  return s;
}

// The paper's NMPC with the soak's solver settings (Ipopt fallback, time budget).
std::unique_ptr<Controller> soak_nmpc(const SoakSettings& set, const Scenario& s) {
  RtiSettings rs = scenario_rti_settings(s);
  rs.ipopt_fallback = set.ipopt_fallback;
  rs.time_budget_us = set.budget_us;
  return std::make_unique<NmpcController<PaperOcp>>(make_scenario_ocp(s), rs);
}

// The faults that need the solver itself; injected only into the paper's NMPC.
constexpr bool solver_fault(SoakFault k) {
  return k == SoakFault::tiny_budget || k == SoakFault::qp_failure || k == SoakFault::qp_and_fallback_failure;
}

}  // namespace

// The soak is two halves of one state: a PlantDisturbance that starts the faults (at the start
// of a normal step) and carries out teleports and rescues, and a Controller wrapped around the
// flown one that puts the fault into what it is told (or into its solver) and checks what it
// answers. Both fly in the closed loop of sim/flight.hpp, which does the rest (goals, noise,
// detections, the plant).
struct Soak::Impl final : PlantDisturbance {
 public:
  explicit Impl(const SoakSettings& settings)
      : set_(validated(settings)),
        s_(soak_scenario(set_)),
        camera_(s_.camera.params()),
        fault_rng_(Rng::derive(set_.seed, 11)) {
    std::unique_ptr<Controller> inner = set_.controller ? set_.controller(s_) : soak_nmpc(set_, s_);
    if (!inner) throw InvalidArgument("SoakSettings.controller", "null", "the factory must build a controller");
    nmpc_ = dynamic_cast<NmpcController<PaperOcp>*>(inner.get());
    for (int k = 0; k < kSoakFaultKinds; ++k)
      if (nmpc_ != nullptr || !solver_fault(static_cast<SoakFault>(k))) kinds_.push_back(static_cast<SoakFault>(k));
    obstacles_.reserve(static_cast<std::size_t>(kMaxObstacles) + 2);
    flight_ = std::make_unique<Flight>(s_, set_.seed, std::make_unique<Guard>(*this, std::move(inner)));
    flight_->set_disturbance(*this);
  }

  SoakReport run() {
    rep_ = SoakReport{};
    rep_.recovery_bound = set_.recovery_bound;
    rep_.budget_us = set_.budget_us;
    rep_.fingerprint = 1469598103934665603ULL;
    times_.clear();
    times_.reserve(static_cast<std::size_t>(set_.steps));
    (void)flight_->run({.keep_steps = false, .max_steps = set_.steps, .stop_at_failure = false});
    rep_.step_us = soak_percentiles(std::move(times_));
    rep_.fallback_need_us = nmpc_ != nullptr ? nmpc_->solver().fallback_need_us() : 0.0;
    return rep_;
  }

  [[nodiscard]] const SoakSettings& settings() const noexcept { return set_; }

  // Start of a control step: the rescue of the last step's crash or drift, then maybe a fault.
  std::optional<MultirotorState> move(std::int64_t step, const Goal& goal, const MultirotorPlant& plant) override {
    std::optional<MultirotorState> to;
    if (step > 0 && (plant.below_ground(0.0) || !plant.position().allFinite() ||
                     (plant.position() - goal_.position).norm() > set_.rescue_distance)) {
      to = plant.hover_state(goal_.position, goal_.yaw);
      ++rep_.rescues;
    }
    goal_ = goal;
    if (!active_ && recovering_ < 0 && fault_rng_.uniform() < set_.fault_rate) {
      active_ = true;
      kind_ = kinds_[static_cast<std::size_t>(fault_rng_.next() % kinds_.size())];
      remaining_ = kind_ == SoakFault::teleport
                       ? 1
                       : 1 + static_cast<int>(fault_rng_.next() % static_cast<std::uint64_t>(set_.max_fault_steps));
      first_step_ = true;
      entry_ = static_cast<int>(fault_rng_.next() % 9);
      const double sign = fault_rng_.uniform() < 0.5 ? -1.0 : 1.0;
      absurd_ = sign * std::pow(10.0, fault_rng_.uniform(2.0, 20.0));
      offset_ = Vector3(fault_rng_.uniform(-1.0, 1.0), fault_rng_.uniform(-1.0, 1.0), fault_rng_.uniform(-1.0, 1.0));
      ++rep_.faults[static_cast<std::size_t>(kind_)];
      if (kind_ == SoakFault::teleport) to = teleport(plant);
      start_solver_fault();
    }
    if (active_) ++rep_.fault_steps[static_cast<std::size_t>(kind_)];
    return to;
  }

 private:
  // The flown controller inside the soak: the fault into its observation, the checks on its
  // answer, and the exception it must not throw caught and counted.
  class Guard final : public Controller {
   public:
    Guard(Impl& soak, std::unique_ptr<Controller> inner) : soak_(soak), inner_(std::move(inner)) {}
    void reset(const Observation& first) override { inner_->reset(first); }
    const ControlResult& step(const Observation& obs) override {
      if (obs.new_goal) ++soak_.rep_.goals;
      Observation o = obs;
      soak_.corrupt(o);
      result_ = ControlResult{};
      result_.command = kHover;
      result_.status = SolverStatus::invalid_input;
      result_.source = CommandSource::hover;
      bool threw = false;
      const auto t0 = std::chrono::steady_clock::now();
      try {
        result_ = inner_->step(o);
      } catch (const std::exception& e) {
        threw = true;
        soak_.violate(SoakViolation::exception, e.what());
      } catch (...) {
        threw = true;
        soak_.violate(SoakViolation::exception, "unknown exception");
      }
      const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
      soak_.check(result_, us, threw);
      return result_;
    }
    [[nodiscard]] std::optional<Vector3> planned_position(double lead_time) const override {
      return inner_->planned_position(lead_time);
    }

   private:
    Impl& soak_;
    std::unique_ptr<Controller> inner_;
    ControlResult result_{};
  };

  static const SoakSettings& validated(const SoakSettings& s) {
    s.validate();
    return s;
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
  // An extra detection of a box of `size` at p, shaped like the scenario's boxes.
  [[nodiscard]] Obstacle extra_obstacle(const Vector3& p, const Vector3& size) const {
    Obstacle o;
    o.position = p;
    o.size = size;
    o.uncertainty = s_.noise.obstacle;
    o.d_min = s_.controller.d_min;
    o.weight = s_.controller.static_weight;
    return o;
  }

  MultirotorState teleport(const MultirotorPlant& plant) {
    MultirotorState st = plant.hover_state(Vector3::Zero());
    st.position = goal_.position + Vector3(fault_rng_.uniform(-5.0, 5.0), fault_rng_.uniform(-5.0, 5.0),
                                           fault_rng_.uniform(-1.0, 3.0));
    st.position.z() = std::max(st.position.z(), 0.3);
    st.velocity = Vector3(fault_rng_.uniform(-3.0, 3.0), fault_rng_.uniform(-3.0, 3.0), fault_rng_.uniform(-2.0, 2.0));
    st.attitude = quaternion_from_euler_zyx(fault_rng_.uniform(-0.5, 0.5), fault_rng_.uniform(-0.5, 0.5),
                                            fault_rng_.uniform(-3.14, 3.14));
    st.body_rates = Vector3(fault_rng_.uniform(-1.0, 1.0), fault_rng_.uniform(-1.0, 1.0), fault_rng_.uniform(-1.0, 1.0));
    return st;
  }
  void start_solver_fault() {
    if (nmpc_ == nullptr) return;
    ShootingSolver<PaperOcp>& solver = nmpc_->solver();
    switch (kind_) {
      case SoakFault::tiny_budget:
        solver.set_time_budget_us(1.0);
        inject_failures(solver, 1, 0);
        break;
      case SoakFault::qp_failure: inject_failures(solver, remaining_, 0); break;
      case SoakFault::qp_and_fallback_failure: inject_failures(solver, remaining_, remaining_); break;
      default: break;
    }
  }
  void end_fault() {
    if (nmpc_ != nullptr && kind_ == SoakFault::tiny_budget) nmpc_->solver().set_time_budget_us(set_.budget_us);
  }

  // The active fault into the observation: the state estimate, the detections (copied into
  // obstacles_ first) or the target.
  void corrupt(Observation& o) {
    if (!active_) return;
    const SoakFault k = kind_;
    if (k == SoakFault::nan_state || k == SoakFault::inf_state || k == SoakFault::absurd_state) {
      o.state[entry_] = k == SoakFault::nan_state ? std::numeric_limits<double>::quiet_NaN()
                        : k == SoakFault::inf_state ? std::copysign(std::numeric_limits<double>::infinity(), absurd_)
                                                    : absurd_;
      return;
    }
    const Vector3 p = o.state.segment<3>(M::kPx);
    if (k == SoakFault::target_behind) o.target = camera_centre(o.state) - 3.0 * camera_axis(o.state);
    if (k == SoakFault::target_at_camera) o.target = camera_centre(o.state);
    obstacles_.assign(o.obstacles.begin(), o.obstacles.end());
    switch (k) {
      case SoakFault::obstacle_on_vehicle: obstacles_.push_back(extra_obstacle(p, Vector3::Constant(0.3))); break;
      case SoakFault::obstacle_in_ellipsoid: {
        Obstacle inside = extra_obstacle(p, Vector3::Constant(0.3));
        const Vector3 a = s_.controller.shaping.semi_axes(inside);
        inside.position = p + 0.6 * a.cwiseProduct(offset_) / std::sqrt(3.0);  // d'Wd <= 0.36
        obstacles_.push_back(inside);
        break;
      }
      case SoakFault::obstacles_none: obstacles_.clear(); break;
      case SoakFault::obstacles_max: {
        for (auto i = static_cast<int>(obstacles_.size()); i < kMaxObstacles; ++i) {
          const double ang = 2.0 * std::numbers::pi * i / kMaxObstacles;
          const double r = 0.5 + 1.5 * (0.5 + 0.5 * offset_.x());
          obstacles_.push_back(extra_obstacle(p + Vector3(r * std::cos(ang), r * std::sin(ang), 0.3 * offset_.z()),
                                              Vector3::Constant(0.2 + 0.1 * i)));
        }
        break;
      }
      case SoakFault::obstacle_invalid:
        if (obstacles_.empty()) obstacles_.push_back(extra_obstacle(p, Vector3::Constant(0.3)));
        obstacles_[0].position[entry_ % 3] = std::numeric_limits<double>::quiet_NaN();
        break;
      default: break;
    }
    o.obstacles = std::span<const Obstacle>(obstacles_.data(), obstacles_.size());
  }

  // Every step's checks; then the recovery count and the end of the fault.
  void check(ControlResult& r, double us, bool threw) {
    const bool active = active_;
    const SoakFault k = kind_;
    times_.push_back(us);
    const bool tiny = active && k == SoakFault::tiny_budget;
    if (set_.budget_us > 0.0 && !tiny && us > set_.budget_us) {
      ++rep_.budget_hits;
      rep_.budget_overrun_max_us = std::max(rep_.budget_overrun_max_us, us - set_.budget_us);
    }
    const Input& u = r.command;
    ++rep_.status_counts[static_cast<std::size_t>(r.status)];
    ++rep_.source_counts[static_cast<std::size_t>(r.source)];
    mix(rep_.fingerprint, u, r.status, r.source);
    const Input& lb = s_.controller.u_lb;
    const Input& ub = s_.controller.u_ub;
    if (!u.allFinite()) {
      violate(SoakViolation::non_finite_command, fmt::format("u = ({}, {}, {}, {})", u[0], u[1], u[2], u[3]));
      r.command = kHover;
    } else if ((u.array() < lb.array()).any() || (u.array() > ub.array()).any()) {
      violate(SoakViolation::out_of_bounds, fmt::format("u = ({}, {}, {}, {})", u[0], u[1], u[2], u[3]));
    }
    if (active && k == SoakFault::obstacle_invalid && !threw) {
      // The controller must refuse the detection, and the NMPC's problem must not hold it.
      const bool refused = r.status == SolverStatus::invalid_input;
      const bool clean = nmpc_ == nullptr || all_valid(nmpc_->solver().ocp().environment().obstacles);
      if (!refused || !clean)
        violate(SoakViolation::setter_accepted,
                fmt::format("a NaN detection {} (status {})", refused ? "reached the problem" : "was accepted",
                            to_string(r.status)));
    }
    if (!threw) {
      const bool beyond_limit = active && k == SoakFault::absurd_state && nmpc_ != nullptr &&
                                std::abs(absurd_) > nmpc_->solver().settings().state_limit;
      const std::string_view why = status_problem(active ? &k : nullptr, first_step_, beyond_limit, r.status, r.source);
      if (!why.empty())
        violate(SoakViolation::wrong_status,
                fmt::format("{} (status {}, source {})", why, to_string(r.status), to_string(r.source)));
    }
    const bool normal = usable(r.status) && r.source == CommandSource::optimal;
    if (recovering_ >= 0) {
      if (normal) {
        rep_.recovery_steps.push_back(recovering_);
        int& worst = rep_.recovery_max[static_cast<std::size_t>(k)];
        worst = std::max(worst, recovering_);
        recovering_ = -1;
      } else if (++recovering_ > set_.recovery_bound) {
        violate(SoakViolation::not_recovered,
                fmt::format("status {}, source {}", to_string(r.status), to_string(r.source)), false);
        rep_.recovery_steps.push_back(recovering_);
        recovering_ = -1;
      }
    }
    first_step_ = false;
    if (active && --remaining_ == 0) {  // the fault clears after this step
      active_ = false;
      end_fault();
      recovering_ = 0;
    }
    ++rep_.steps;
    ++step_;
  }

  // The controller's own answer to its problem: converged (the RTI: its QP solved), or an
  // SQP's iterate at its iteration cap or time budget.
  static constexpr bool usable(SolverStatus st) {
    return st == SolverStatus::solved || st == SolverStatus::max_iterations || st == SolverStatus::time_budget;
  }
  static bool all_valid(const ObstacleSet& obstacles) {
    for (int i = 0; i < obstacles.size(); ++i)
      if (!obstacles[i].is_valid()) return false;
    return true;
  }

  /// Empty when status and source are consistent and say what the fault implies.
  static std::string_view status_problem(const SoakFault* k, bool first, bool beyond_limit, SolverStatus st,
                                         CommandSource src) {
    const bool failed = st == SolverStatus::qp_failed || st == SolverStatus::infeasible;
    const bool stored = src == CommandSource::previous_plan || src == CommandSource::hover;
    // A refused detection: the command is solved on the problem as it last was.
    const bool refused_detection = k != nullptr && *k == SoakFault::obstacle_invalid &&
                                   st == SolverStatus::invalid_input && src == CommandSource::optimal;
    // solved means this step's own answer; an own answer is solved or an SQP's capped iterate.
    if ((st == SolverStatus::solved && src != CommandSource::optimal) ||
        (src == CommandSource::optimal && !usable(st) && !refused_detection))
      return "status and source disagree";
    if (st == SolverStatus::invalid_input && !stored && !refused_detection) return "invalid_input without plan/hover";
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
        // The Ipopt fallback cannot fit in 1 us: the plan or hover, whether the forced QP
        // failure or the budget (an SQP's, before its first QP) ended the step.
        return !first || stored ? std::string_view{} : "fallback ran beyond the time budget";
      default: return {};
    }
  }

  void violate(SoakViolation v, std::string_view what, bool during = true) {
    ++rep_.violations[static_cast<std::size_t>(v)];
    if (rep_.first_violations.size() < 20)
      rep_.first_violations.push_back(fmt::format("step {}: {} ({} {}): {}", step_, to_string(v),
                                                  during && active_ ? "during" : "after", to_string(kind_), what));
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
  CameraParams camera_;
  Rng fault_rng_;
  NmpcController<PaperOcp>* nmpc_ = nullptr;  // the flown controller when it is the paper's NMPC
  std::vector<SoakFault> kinds_;              // the faults this controller can be given
  std::unique_ptr<Flight> flight_;
  std::vector<Obstacle> obstacles_;  // a corrupted step's detections, sized once
  std::vector<double> times_;
  SoakReport rep_;
  Goal goal_{};
  std::int64_t step_ = 0;
  bool active_ = false;   // a fault is active
  int remaining_ = 0;     // its steps left, including this one
  int recovering_ = -1;   // steps since the fault cleared; -1: not recovering
  bool first_step_ = false;  // this is the fault's first step
  SoakFault kind_ = SoakFault::nan_state;
  double absurd_ = 0.0;
  int entry_ = 0;
  Vector3 offset_ = Vector3::Zero();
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
    o += "| Ipopt fallback | off |\n";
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
