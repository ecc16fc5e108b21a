#pragma once
// The paper's NMPC as a Controller: a multiple-shooting solver on a problem built from the
// scenario (the paper's, or the paper's with a user's extra terms, sim/scenario_problem.hpp),
// fed each step's goal, target and detections. One real-time iteration per step (RtiSolver:
// prepare with the new detections, then feedback), or an SQP capped at
// controller.iterations_per_step (SqpSolver). With controller.emergency, a step where an
// obstacle appears or the plan enters an obstacle's margin is re-solved from several starts
// (EmergencySolver, sim/emergency_solver.hpp) and the RTI continues from the winner.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <memory>
#include <optional>
#include <span>
#include <utility>

#include "sightline/sim/controller.hpp"
#include "sightline/sim/emergency_solver.hpp"
#include "sightline/sim/scenario_problem.hpp"
#include "sightline/solvers/rti_solver.hpp"
#include "sightline/solvers/sqp_solver.hpp"

namespace sightline {

/// The solver settings of a scenario's controller section: its control period, its
/// iterations per step as the iteration cap, and its solver tuning.
[[nodiscard]] inline RtiSettings scenario_rti_settings(const Scenario& s) {
  const SolverTuning& t = s.controller.solver;
  RtiSettings rs;
  rs.control_period = s.controller.control_period;
  rs.max_iterations = s.controller.iterations_per_step;
  rs.tolerance = t.tolerance;
  rs.solve_hessian = t.hessian;
  rs.time_budget_us = t.time_budget_us;
  rs.ipopt_fallback = t.ipopt_fallback;
  rs.ipopt_fallback_budget_s = t.ipopt_fallback_budget_s;
  rs.state_limit = t.state_limit;
  rs.qp_factorization = t.qp_factorization;
  rs.qp_method = t.qp_method;
  return rs;
}

/// OcpT: a quadrotor problem with a NavigationCost (PaperOcp, PaperOcpWith<...>).
template <class OcpT>
class NmpcController final : public Controller {
 public:
  /// The scenario gives the solver settings and the iterations per step; `ocp` is typically
  /// make_scenario_ocp(scenario, extra terms...).
  NmpcController(OcpT ocp, const Scenario& s)
      : NmpcController(std::move(ocp), scenario_rti_settings(s), s.controller.emergency) {}
  /// With the solver's settings given whole: one RTI per step (RtiSolver) when
  /// settings.max_iterations is 1, an SQP capped at it otherwise (SqpSolver).
  /// scenario_rti_settings() is the scenario's choice. `emergency` (enabled: with the RTI only)
  /// adds the multi-start re-solves; InvalidArgument naming controller.emergency's bad field.
  NmpcController(OcpT ocp, const RtiSettings& settings, const EmergencySettings& emergency = {}) {
    if (emergency.enabled) {
      if (settings.max_iterations != 1)
        throw InvalidArgument("controller.emergency.enabled", "true",
                              fmt::format("needs one RTI per step (max_iterations = 1, not {})",
                                          settings.max_iterations));
      emergency_.emplace(ocp, settings, emergency);
    }
    if (settings.max_iterations == 1)
      rti_.emplace(std::move(ocp), settings);
    else
      sqp_.emplace(std::move(ocp), settings);
  }
  NmpcController(const NmpcController&) = delete;
  NmpcController& operator=(const NmpcController&) = delete;

  void reset(const Observation& first) override {
    apply(first);
    solver().reset(first.state);
    seen_obstacles_ = solver().ocp().environment().obstacles.size();
  }

  /// Never throws: an observation whose target or a detection the problem rejects (non-finite,
  /// more than kMaxObstacles) leaves the problem as it last was, and the step reports
  /// invalid_input with the command solved on that problem.
  const ControlResult& step(const Observation& obs) override {
    bool rejected = false;
    try {
      apply(obs);
    } catch (const InvalidArgument&) {
      rejected = true;
    }
    result_.emergency = EmergencyGuess::none;
    if (rti_) {
      const auto t0 = std::chrono::steady_clock::now();
      rti_->prepare();
      const int seen = std::exchange(seen_obstacles_, rti_->ocp().environment().obstacles.size());
      if (emergency_ && !rejected && emergency_step(obs, seen, t0)) return result_;
    }
    const auto& sum = rti_ ? rti_->feedback(obs.state) : sqp_->solve(obs.state);
    result_.command = sum.command;
    result_.status = rejected ? SolverStatus::invalid_input : sum.status;
    result_.source = sum.source;
    result_.qp_iterations = sum.qp_iterations;
    result_.timing = sum.timing;
    return result_;
  }

  /// The emergency re-solves, when controller.emergency is on (null otherwise): its settings
  /// and the last re-solve's result.
  [[nodiscard]] const EmergencySolver<OcpT>* emergency() const noexcept { return emergency_ ? &*emergency_ : nullptr; }

  /// The planned position `lead_time` ahead, linear between the nodes (the last node beyond).
  [[nodiscard]] std::optional<Vector3> planned_position(double lead_time) const override {
    const auto& xs = solver().states();
    const double f = std::min(lead_time / solver().ocp().dt(), static_cast<double>(xs.size() - 1));
    const auto k = static_cast<std::size_t>(std::floor(f));
    const std::size_t k1 = std::min(k + 1, xs.size() - 1);
    const double a = f - static_cast<double>(k);
    return Vector3((1.0 - a) * xs[k].template segment<3>(QuadrotorModel::kPx) +
                   a * xs[k1].template segment<3>(QuadrotorModel::kPx));
  }

  /// The solver flown: its problem, trajectory, settings and failure policy (the RTI's or the
  /// SQP's; rti() and sqp() tell which).
  [[nodiscard]] ShootingSolver<OcpT>& solver() noexcept {
    return rti_ ? static_cast<ShootingSolver<OcpT>&>(*rti_) : *sqp_;
  }
  [[nodiscard]] const ShootingSolver<OcpT>& solver() const noexcept {
    return rti_ ? static_cast<const ShootingSolver<OcpT>&>(*rti_) : *sqp_;
  }
  /// The real-time iteration, when one RTI is flown per step (null otherwise).
  [[nodiscard]] RtiSolver<OcpT>* rti() noexcept { return rti_ ? &*rti_ : nullptr; }
  /// The SQP, when more than one iteration is allowed per step (null otherwise).
  [[nodiscard]] SqpSolver<OcpT>* sqp() noexcept { return sqp_ ? &*sqp_ : nullptr; }

 private:
  /// The goal (when new), the target and this step's detections into the problem; each setter
  /// validates before it changes anything, and the detections are replaced all at once.
  void apply(const Observation& obs) {
    OcpT& ocp = solver().ocp();
    if (obs.new_goal)
      ocp.template term<NavigationCost>().set_reference(hover_state(obs.goal.position, obs.goal.yaw));
    ocp.set_target(obs.target);
    const int n = static_cast<int>(obs.obstacles.size());
    if (n == ocp.environment().obstacles.size()) {
      for (int i = 0; i < n; ++i) obs.obstacles[static_cast<std::size_t>(i)].validate();  // all or nothing
      for (int i = 0; i < n; ++i) ocp.set_obstacle(i, obs.obstacles[static_cast<std::size_t>(i)]);
    } else {
      ocp.set_obstacles(obs.obstacles);
    }
  }

  /// With the RTI prepared on this step's problem: re-solves from several starts when an
  /// obstacle has appeared since the last step (more detections than `seen`) or, with
  /// on_margin, the prepared plan is inside an obstacle's margin. When a start solved, the RTI
  /// adopts the winner, its first input is the command and true is returned; otherwise the RTI
  /// is untouched (still prepared) and the step goes on with its feedback.
  bool emergency_step(const Observation& obs, int seen, std::chrono::steady_clock::time_point t0) {
    const OcpT& ocp = rti_->ocp();
    const std::span<const typename OcpT::State> xs(rti_->states());
    const std::span<const typename OcpT::Input> us(rti_->inputs());
    const bool appeared = ocp.environment().obstacles.size() > seen;
    if (!appeared && !(emergency_->settings().on_margin &&
                       EmergencySolver<OcpT>::nearest_threat(ocp, xs, obs.state).ratio < 1.0))
      return false;
    const auto& r = emergency_->solve(ocp, obs.state, xs, us);
    if (!r.best.solved) return false;
    const SolverTimings prep = rti_->summary().timing;
    rti_->adopt_solution(emergency_->states(), emergency_->inputs(), r.command);
    result_.command = r.command;
    result_.status = r.best.status;
    result_.source = CommandSource::optimal;
    result_.qp_iterations = r.qp_iterations;
    result_.timing = prep;
    result_.timing.total_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    result_.emergency = r.best.guess;
    return true;
  }

  std::optional<RtiSolver<OcpT>> rti_;  // exactly one of the two is engaged
  std::optional<SqpSolver<OcpT>> sqp_;
  std::optional<EmergencySolver<OcpT>> emergency_;  // controller.emergency
  int seen_obstacles_ = 0;  // detections at the last step: more is an obstacle appearing
  ControlResult result_{};
};

/// The paper's NMPC of a scenario (compiled once, in libsightline).
[[nodiscard]] std::unique_ptr<Controller> make_paper_controller(const Scenario& s);

}  // namespace sightline
